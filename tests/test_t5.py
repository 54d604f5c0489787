"""Every T5 / δ-closure / T1-descent check PASSes (or REFUTEs) on a tiny frozen world and is
shown to FAIL on a deliberately wrong implementation (STYLE.md §8).

The tiny world: medium task 3, |D⁺| = 20, 2 seed groups × 3 episodes, both conditions,
registries regenerated into tmp_path by the real writers (module globals FULL / LIVE
patched), live set = seed group 0, episodes 0–1.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import theorems
import theorems.pointmaze_data as pmd
import theorems.t5_cascade as t5
from theorems import backends as bk
from theorems import store
from theorems.claims import Context, Verdict, run_claim

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]
T5_IDS = ["T5.success", "T1.empirical.descent", "T5.delta.threestate", "T5.delta.closure",
          "T5.delta.rivals", "T5.delta.per_traj", "T5.delta.wallcross", "T5.p_anchor",
          "T5.net_progress", "T5.lem.advance", "T5.lem.martingale"]
TINY = pmd.Experiment(mazes=("medium",), tasks=(3,), seeds=(0, 1), episodes=3, n_success=20,
                     horizon=(("medium", 600),), workers=1)
TINY_LIVE = pmd.Experiment(mazes=("medium",), tasks=(3,), seeds=(0,), episodes=2, n_success=20,
                          horizon=(("medium", 600),), workers=1)
#: the same tiny world on OGBench's PointMaze (position only; OGBench's own horizons)
TINY_OGB = pmd.Experiment(mazes=("medium",), tasks=(3,), seeds=(0, 1), episodes=3, n_success=20,
                          conditions=("position",), backend="ogbench", workers=1)
TINY_LIVE_OGB = pmd.Experiment(mazes=("medium",), tasks=(3,), seeds=(0,), episodes=2, n_success=20,
                               conditions=("position",), backend="ogbench", workers=1)
T5_REGISTRIES = ["pointmaze_success", "delta_closure", "anchoring",
                 "ogbench_pointmaze_success", "ogbench_delta_closure", "ogbench_anchoring"]


def _patch_world(mp):
    mp.setattr(t5, "FULL", TINY)
    mp.setattr(t5, "LIVE", TINY_LIVE)
    mp.setattr(t5, "FULL_OGBENCH", TINY_OGB)
    mp.setattr(t5, "LIVE_OGBENCH", TINY_LIVE_OGB)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    base = tmp_path_factory.mktemp("t5world")
    (base / "registries" / "schemas").mkdir(parents=True)
    for f in (ROOT / "registries" / "schemas").glob("*.json"):
        shutil.copy(f, base / "registries" / "schemas" / f.name)
    mp = pytest.MonkeyPatch()
    _patch_world(mp)
    reg = Context(seed=0, mode="regenerate", registry_dir=base / "registries", cache_dir=base / "cache", quiet=True)
    store.regenerate(T5_REGISTRIES, reg, registry=CLAIMS)
    yield Context(seed=0, mode="all", max_examples=4, registry_dir=base / "registries",
                  cache_dir=base / "cache", quiet=True)
    mp.undo()


def _run(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


def test_every_claim_is_registered_with_its_registry():
    for cid in T5_IDS:
        assert cid in CLAIMS
    assert {CLAIMS[c].registry for c in T5_IDS} == {"pointmaze_success", "delta_closure", "anchoring", None}
    assert set(T5_REGISTRIES) <= set(CLAIMS.writers)


def test_regeneration_is_bit_identical(world, tmp_path):
    """Same commit, same cache: a second regeneration writes the same bytes."""
    first = {n: (world.registry_dir / f"{n}.json").read_bytes() for n in T5_REGISTRIES}
    shutil.copytree(world.registry_dir / "schemas", tmp_path / "schemas")
    ctx = Context(seed=0, mode="regenerate", registry_dir=tmp_path, cache_dir=world.cache_dir, quiet=True)
    mp = pytest.MonkeyPatch()
    _patch_world(mp)
    try:
        store.regenerate(T5_REGISTRIES, ctx, registry=CLAIMS)
    finally:
        mp.undo()
    import json
    for n, data in first.items():
        new = (tmp_path / f"{n}.json").read_bytes()
        a, b = json.loads(data), json.loads(new)
        if a["provenance"]["git_commit"] == b["provenance"]["git_commit"]:
            assert new == data                           # same commit: same bytes
        for d in (a, b):                                 # the lead may commit in between
            d["provenance"].pop("git_commit"), d["provenance"].pop("git_dirty")
        assert a == b


#: claims whose verdict on the tiny world is INCONCLUSIVE by design, with the category
EXPECTED_INCONCLUSIVE = {"T5.success": "vacuous"}     # π̄ ≤ ℓ − 2ε_T2 < 0 there too
#: δ claims that may be INCONCLUSIVE (issue #14): the premise (Delaunay-adjacent switches)
#: is not met on the tiny world either, so a failed closure is no refutation there
MAY_BE_INCONCLUSIVE = {"T5.delta.closure": {"premise", "not_significant", "cannot_discriminate"},
                       "T5.delta.rivals": {"premise", "cannot_discriminate"},
                       "T5.delta.per_traj": {"premise", "cannot_discriminate"},
                       # 2 live rollouts: the two undirected random walks of the control may both descend
                       "T1.empirical.descent": {"cannot_discriminate"}}
#: every claim here but the property claim carries a control (CLAIMS.md kinds E, E/A)
CONTROLLED = [c for c in T5_IDS if c != "T5.lem.martingale"]


@pytest.mark.claim("T1.empirical.descent", "T5.delta.closure", "T5.delta.per_traj", "T5.delta.rivals", "T5.success", expect="INCONCLUSIVE")
@pytest.mark.claim("T5.delta.threestate", "T5.delta.wallcross", "T5.lem.advance", "T5.lem.martingale", "T5.net_progress", "T5.p_anchor", expect="PASS")
def test_all_claims_hold_or_refute_on_the_tiny_world(world):
    for cid in T5_IDS:
        r = _run(cid, world)
        if cid in EXPECTED_INCONCLUSIVE:
            assert r.verdict is Verdict.INCONCLUSIVE, (cid, r.verdict, r.error, r.evidence.measured)
            assert r.evidence.inconclusive["category"] == EXPECTED_INCONCLUSIVE[cid]
            continue
        if cid in MAY_BE_INCONCLUSIVE and r.verdict is Verdict.INCONCLUSIVE:
            assert r.evidence.inconclusive["category"] in MAY_BE_INCONCLUSIVE[cid], (cid, r.evidence.inconclusive)
            continue
        assert r.verdict in (Verdict.PASS, Verdict.REFUTED), (cid, r.verdict, r.error, r.evidence.measured)
        if r.verdict is Verdict.REFUTED:
            assert r.evidence.counterexample is not None and r.evidence.explanation
        if r.verdict is Verdict.PASS and cid in CONTROLLED:
            assert r.evidence.control["discriminates"] is True, (cid, r.evidence.control)


@pytest.mark.claim("T1.empirical.descent", "T5.delta.closure", "T5.delta.per_traj", "T5.delta.rivals", "T5.success", expect="INCONCLUSIVE")
@pytest.mark.claim("T5.delta.threestate", "T5.delta.wallcross", "T5.lem.advance", "T5.net_progress", "T5.p_anchor", expect="PASS")
def test_every_empirical_claim_carries_a_control(world):
    for cid in CONTROLLED:
        r = _run(cid, world)
        ctl = r.evidence.control
        assert ctl is not None, cid
        assert {"what", "result", "discriminates"} <= set(ctl) and isinstance(ctl["discriminates"], bool), (cid, ctl)
        assert ctl["what"] and ctl["result"] is not None, cid


@pytest.mark.claim("T5.success", expect=("INCONCLUSIVE", "SKIP"))
def test_quick_mode_skips_without_cached_data(world, tmp_path):
    quick = Context(seed=0, mode="quick", registry_dir=world.registry_dir, cache_dir=tmp_path, quiet=True)
    r = _run("T5.success", quick)
    assert r.verdict is Verdict.SKIP and "cached" in r.evidence.skip_reason
    quick_cached = Context(seed=0, mode="quick", registry_dir=world.registry_dir, cache_dir=world.cache_dir, quiet=True)
    r = _run("T5.success", quick_cached)                                 # the live cache exists: no MuJoCo
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "vacuous"


@pytest.mark.claim("T5.success", expect="FAIL")
def test_live_experiment_must_be_a_subset_of_the_frozen_one(world):
    bigger = pmd.Experiment(mazes=("medium",), tasks=(3,), seeds=(0,), episodes=9, n_success=20,
                           horizon=(("medium", 600),), workers=1)
    r = _run("T5.success", world, experiment=bigger)
    assert r.verdict is Verdict.FAIL and "subset" in str(r.evidence.measured)


# ---------------------------------------------------------------- broken implementations
def always_dock(radial, parent, goal_nodes, ell):
    """No lookahead at all: steer straight at the goal (walls in the way)."""
    return np.full(len(radial), -1, dtype=np.int64)


def one_hop(radial, parent, goal_nodes, ell):
    """The parent as waypoint: an r-drop far below ℓ."""
    return np.where(parent >= 0, parent, -1)


def negated_increments(radial, anchors):
    return -np.diff(np.asarray(radial)[np.asarray(anchors)])


def jittered_increments(radial, anchors):
    d = np.diff(np.asarray(radial)[np.asarray(anchors)])
    return d + 1e-9 * np.random.default_rng(0).standard_normal(d.size)


def random_pairs(xy):
    rng = np.random.default_rng(0)
    n = len(xy)
    a, b = rng.integers(0, n, 4 * n), rng.integers(0, n, 4 * n)
    keep = a != b
    return np.unique(np.sort(np.column_stack([a[keep], b[keep]]), axis=1), axis=0)


def crosses_everything(p, q):
    return np.ones(len(np.atleast_2d(p)), dtype=bool)


@pytest.mark.claim("T5.success", expect="FAIL")
def test_success_fails_when_the_waypoint_rule_is_wrong(world, must_fail):
    must_fail("T5.success", world, waypoints=always_dock)


@pytest.mark.claim("T1.empirical.descent", expect="FAIL")
def test_descent_fails_on_negated_increments(world, must_fail):
    must_fail("T1.empirical.descent", world, increments=negated_increments)


@pytest.mark.claim("T5.delta.threestate", expect="FAIL")
def test_threestate_fails_when_the_plateau_atom_is_smeared(world, must_fail):
    must_fail("T5.delta.threestate", world, increments=jittered_increments)


@pytest.mark.claim("T5.delta.closure", expect="FAIL")
def test_closure_fails_on_a_wrong_pair_prior(world, must_fail):
    must_fail("T5.delta.closure", world, pairs_fn=random_pairs)


@pytest.mark.claim("T5.delta.per_traj", "T5.delta.rivals", expect="FAIL")
def test_rivals_and_per_traj_fail_on_negated_increments(world, must_fail):
    must_fail("T5.delta.rivals", world, increments=negated_increments)
    must_fail("T5.delta.per_traj", world, increments=negated_increments)


@pytest.mark.claim("T5.delta.wallcross", expect="FAIL")
def test_wallcross_fails_on_a_broken_crossing_test(world, must_fail):
    must_fail("T5.delta.wallcross", world, crosses=crosses_everything)


@pytest.mark.claim("T5.p_anchor", expect="FAIL")
def test_p_anchor_fails_on_a_broken_bound_or_crossing_test(world, must_fail):
    must_fail("T5.p_anchor", world, cp=lambda x, n: 0.0)
    must_fail("T5.p_anchor", world, crosses=crosses_everything)


@pytest.mark.claim("T5.net_progress", expect="FAIL")
def test_net_progress_fails_on_negated_increments(world, must_fail):
    must_fail("T5.net_progress", world, increments=negated_increments)


@pytest.mark.claim("T5.lem.advance", expect="FAIL")
def test_advance_fails_when_the_waypoint_drop_is_below_ell(world, must_fail):
    r = must_fail("T5.lem.advance", world, waypoints=one_hop)
    assert r.evidence.counterexample


@pytest.mark.claim("T5.lem.martingale", expect="FAIL")
def test_martingale_fails_on_unbounded_increments(world, must_fail):
    must_fail("T5.lem.martingale", world, families=("gaussian_unbounded",))


def test_azuma_frequency_is_below_alpha_for_bounded_differences():
    out = t5.azuma_frequency(np.random.default_rng(1), 50, 1.0, 0.05, "rademacher", reps=4000)
    assert out["rate"] <= 0.05
    bad = t5.azuma_frequency(np.random.default_rng(1), 50, 1.0, 0.05, "gaussian_unbounded", reps=4000)
    assert bad["cp_lower"] > 0.05
    with pytest.raises(ValueError, match="family"):
        t5.azuma_frequency(np.random.default_rng(1), 5, 1.0, 0.05, "cauchy")


def test_manifold_metric_pair_distances_are_exact_geodesics():
    """Exact corner-graph d_M against the visibility-graph oracle of topogates.envs.walled."""
    from topogates.envs.pointmaze import MazeGeometry
    from topogates.envs.walled import visibility_geodesic
    g = MazeGeometry.of("medium")
    m = t5.ManifoldMetric(g, (0.9, 0.7), np.array([[2.5, -2.5]]))
    rng = np.random.default_rng(0)
    cells = g.free_cells()
    a = g.cell_center(cells[rng.integers(0, len(cells), 12)]) + rng.uniform(-0.3, 0.3, (12, 2))
    b = g.cell_center(cells[rng.integers(0, len(cells), 12)]) + rng.uniform(-0.3, 0.3, (12, 2))
    ours = m.dist(a, b)
    ref = np.array([visibility_geodesic(m.dom, m.tr(a[i:i + 1])[0], m.tr(b[i:i + 1]))[0] for i in range(12)])
    np.testing.assert_allclose(ours, ref, rtol=1e-6)
    # the grid field R is within its declared error of the exact geodesic to the goal
    R = m.R(a)
    exact = m.dist(a, np.repeat([[2.5, -2.5]], 12, axis=0))
    assert np.all(R >= exact - 2 * t5.GRID_H) and np.all(R <= (1 + t5.GRID_RTOL) * exact + 3 * t5.GRID_H)


def test_load_run_with_a_task_subset_computes_every_task_on_a_cache_miss(tmp_path):
    """The rollouts are cached per experiment: a cold cache and ``tasks=(3,)`` used to
    crash (KeyError: no planner for the other tasks; found by a cold-cache
    ``verify.py --regenerate``). Now the miss runs every task, the subset is kept
    downstream, and the other task's rollouts come from the cache afterwards."""
    exp = pmd.Experiment(mazes=("medium",), tasks=(3, 4), seeds=(0,), episodes=1, n_success=8,
                        conditions=("position",), horizon=(("medium", 600),), workers=1)
    ctx = Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "cache",
                  quiet=True)
    run = pmd.load_run(ctx, exp, allow_compute=True, tasks=(3,))
    assert set(run.episodes) == {("medium", 3, "position")}
    assert set(run.carriers) == {("medium", 3, "position")}
    other = pmd.load_run(ctx, exp, allow_compute=False, tasks=(4,))
    assert set(other.episodes) == {("medium", 4, "position")} and other.rollout_sha == run.rollout_sha


# ---------------------------------------------------------------- lem:advance with local bridging errors
def _corridor(waypoint_drop_nodes: int, far_error: float = 0.0, ell: float = 0.5):
    """A 1-D corridor toward the goal at x = 0: nodes every 0.1, r_G = R + 0.01 (small local
    bridging errors) except one far node with error ``far_error`` (it sets the global sup).
    The agent at the node x_u moves 0.05 toward the goal per step; its waypoint is
    ``waypoint_drop_nodes`` nodes ahead. Returns the eq:advance terms of 20 steps."""
    x = 0.1 * np.arange(60)
    err = np.full(x.size, 0.01)
    err[-1] = far_error
    u = np.arange(30, 50)
    w = u - waypoint_drop_nodes
    s0, s1 = x[u], x[u] - 0.05
    terms = dict(R0=s0, R1=s1, delta=np.abs(s1 - x[w]), kappa=np.zeros(u.size), eps_u=np.abs(err[u]),
                 eps_w=np.abs(err[w]), drop=(x[u] + err[u]) - (x[w] + err[w]), slack=np.zeros(u.size))
    return terms, float(np.max(np.abs(err))), ell


def test_advance_holds_with_small_local_errors_and_the_control_breaks_it():
    terms, sup, ell = _corridor(waypoint_drop_nodes=5, far_error=2.0)      # drop 0.5 = ℓ
    ok = t5.advance_inequality(terms, ell)
    assert ok["violations"] == 0 and ok["drop_short"] == 0 and ok["min_margin"] >= 0
    ctl, _, _ = _corridor(waypoint_drop_nodes=1, far_error=2.0)            # one edge: drop 0.1 < ℓ
    broken = t5.advance_inequality(ctl, ell)
    assert broken["violations"] == ctl["R0"].size and broken["drop_short"] == ctl["R0"].size
    # the printed global 2ε_T2 (= 4 here, one far node) absorbs the broken premise: no violation
    assert t5.advance_inequality(ctl, ell, eps_global=sup)["violations"] == 0
    assert t5.advance_inequality(terms, ell, eps_global=sup)["min_margin"] > ok["min_margin"]


def test_parent_waypoints_is_one_tree_edge():
    class C:
        parent = np.array([-1, 0, 1, 2])
    np.testing.assert_array_equal(t5.parent_waypoints(C, np.array([3, 2, 0]), np.array([0, 0, 0])), [2, 1, 0])


@pytest.mark.claim("T5.lem.advance", expect="INCONCLUSIVE")
def test_advance_is_inconclusive_when_the_control_cannot_fail(world):
    """A 'control' that keeps the planner's own waypoints breaks nothing: the check cannot
    show it could fail, so the verdict is INCONCLUSIVE (cannot_discriminate), not PASS."""
    r = _run("T5.lem.advance", world, control=lambda c, anchors, waypoints: waypoints)
    assert r.verdict is Verdict.INCONCLUSIVE, (r.verdict, r.evidence.measured)
    assert r.evidence.inconclusive["category"] == "cannot_discriminate"
    assert r.evidence.control["discriminates"] is False


@pytest.mark.claim("T5.lem.advance", expect="PASS")
def test_advance_control_discriminates_on_the_tiny_world(world):
    r = _run("T5.lem.advance", world)
    assert r.verdict is Verdict.PASS and r.evidence.control["discriminates"] is True
    assert r.evidence.control["result"]["violations (local errors)"] > 0


# ---------------------------------------------------------------- eq:t5 vacuity
def _decomp(sr=1.0, eps_term=0.0, premise=True):
    return dict(eps_plan=0.0, alpha=0.05, eps_term=eps_term, bound=1 - 0.1 - eps_term, sr=sr, premise=premise,
                holds=(sr >= 0.9 - eps_term) if premise else None)


def test_eq_t5_is_vacuous_where_ell_minus_two_eps_t2_is_not_positive():
    assert t5.netprog_upper(0.5, 0.72) == pytest.approx(-0.94)
    decomp = {"position/medium/1": _decomp(), "position/medium/2": _decomp(sr=0.5),
              "position/medium/3": _decomp(), "state/medium/1": _decomp(sr=0.0, premise=False)}
    adv = {"position/medium/1": dict(ell=0.5, eps_t2=0.72), "position/medium/2": dict(ell=0.5, eps_t2=4.44),
           "position/medium/3": dict(ell=0.5, eps_t2=0.25)}        # exactly ℓ − 2ε_T2 = 0: vacuous
    cells = t5.eq_t5_cells(decomp, adv)
    assert set(cells) == set(adv)                                   # no measured ε_T2: not a cell
    dec = t5.eq_t5_decision(cells)
    # SR 0.5 < bound 0.9 on medium/2, but the bound guarantees nothing there: not a violation
    assert dec["all_vacuous"] and dec["vacuous"] == sorted(adv) and not dec["checked"] and not dec["violated"]
    adv["position/medium/1"]["eps_t2"] = 0.1                        # π̄ ≤ 0.3: the bound is tested
    adv["position/medium/2"]["eps_t2"] = 0.1
    dec = t5.eq_t5_decision(t5.eq_t5_cells(decomp, adv))
    assert dec["checked"] == ["position/medium/1", "position/medium/2"] and dec["violated"] == ["position/medium/2"]
    assert dec["vacuous"] == ["position/medium/3"] and not dec["all_vacuous"]
    decomp["position/medium/1"] = _decomp(premise=False)            # measured progress ≤ 0: undetermined
    dec = t5.eq_t5_decision(t5.eq_t5_cells(decomp, adv))
    assert dec["undetermined"] == ["position/medium/1"]


@pytest.mark.claim("T5.success", expect="INCONCLUSIVE")
def test_success_reports_the_vacuity_with_its_numbers(world):
    r = _run("T5.success", world)
    reason = r.evidence.inconclusive["reason"]
    assert "ℓ − 2ε_T2" in reason and "Measured beside it: SR" in reason
    assert r.evidence.agrees is not None                            # the paper comparison stays
    cells = r.evidence.details["eq:t5 terms"]
    assert cells and all(c["pi_upper"] <= 0 and c["vacuous"] for c in cells.values())


# ---------------------------------------------------------------- δ-closure at the paper's premise (issue #14)
def test_count_test_is_significant_only_with_enough_counts():
    """Predicted vs observed tail steps: an exact prediction is inside the band; a 0.69×
    miss is significant at the frozen set's size (649 observed, 447 predicted) but not at
    a tenth of it; K = 0 with λ > 0 is ratio +∞."""
    ok = t5.count_test(500, 500.0)
    assert ok["ratio"] == 1.0 and not ok["outside_band"] and not ok["significant"]
    big = t5.count_test(649, 447.3)
    assert big["significant"] and big["outside_band"] and big["ratio_ci"][1] < 1 / t5.PAPER_BAND
    small = t5.count_test(65, 44.7)
    assert not small["outside_band"] and small["ratio_ci"][0] < 1 / t5.PAPER_BAND < small["ratio_ci"][1]
    zero = t5.count_test(0, 3.0)
    assert zero["ratio"] == float("inf") and not zero["outside_band"]       # CI reaches up to +∞
    # the band is the paper's (1.14×: its kNN-edge prior is "not 1.0×-level"), not the 1.25 of the data commit
    assert t5.PAPER_BAND == 1.14 and t5._in_band(1.06) and not t5._in_band(1.14) and not t5._in_band(1 / 1.2)
    assert t5._band(1 / 1.2) and {"what", "reason"} <= set(t5.BAND_REVISED)


def test_per_traj_counts_bounce_but_no_tail_trajectories_as_infinite():
    eps = {"k": {"success": [1, 1, 1, 1, 0], "bounce": [4, 2, 3, 0, 5], "tail": [2, 1, 0, 0, 1]}}
    r = t5.per_traj_ratios(eps, {"k": {"prior_voronoi": 0.5}}, ["k"])
    assert r["finite"] == [1.0, 1.0] and r["bounce_no_tail"] == 1 and r["undefined"] == 1
    assert r["with_inf"] == [1.0, 1.0, float("inf")]
    s = t5._traj_summary(r["with_inf"])
    assert s["median"] == 1.0 and s["q75"] == float("inf") and s["n"] == 3


def test_voronoi_ridge_oracle_matches_the_delaunay_pairs():
    from topogates.planner import voronoi_pairs
    xy = np.random.default_rng(3).uniform(0, 1, (400, 2))
    np.testing.assert_array_equal(t5.voronoi_ridge_pairs(xy), voronoi_pairs(xy))


def test_nn_spacing_of_a_lattice():
    g = np.stack(np.meshgrid(np.arange(10) * 0.01, np.arange(10) * 0.01), -1).reshape(-1, 2)
    assert t5.nn_spacing(g) == pytest.approx(0.01)


@pytest.mark.claim("T5.delta.closure", expect="INCONCLUSIVE")
@pytest.mark.parametrize("backend", bk.BACKENDS)
def test_closure_reports_the_sweep_the_premise_and_the_revised_band(world, backend):
    r = _run("T5.delta.closure", bk.with_backend(world, backend))
    ev = r.evidence
    sweep = ev.details["sweep"]
    assert sweep["labels"][-1] == t5.CURRENT_TOL and set(sweep["premise_labels"]) == {"1x spacing", "2x spacing", "5x spacing"}
    for lab in sweep["labels"]:
        row = sweep["pooled"][lab]
        assert row["bounces_delaunay"] <= row["bounces"]
        for v in ("literal", "delaunay"):
            assert {"observed", "predicted", "ratio_ci", "p_value", "outside_band"} <= set(row[v])
    # 1×, 2×, 5× the carrier's own median nearest-node spacing
    for k, c in sweep["cells"].items():
        assert c["tols"]["2x spacing"]["tol"] == pytest.approx(2 * c["spacing"], abs=2e-6)   # both stored at 6 digits
    assert ev.details["revised_after_data"] == t5.BAND_REVISED and ev.details["band"] == t5.PAPER_BAND
    share = ev.measured["anchor switches between Delaunay neighbours (frozen / live)"][0]
    if r.verdict is Verdict.INCONCLUSIVE and share < t5.PREMISE_SHARE:
        assert ev.inconclusive["category"] == "premise" and "Delaunay" in ev.inconclusive["reason"]
        assert ev.counterexample["frozen_count_test"]                     # kept as information
    if r.verdict is Verdict.REFUTED and share < t5.PREMISE_SHARE:       # judged only under the premise
        assert all(sweep["pooled"][lab]["delaunay"]["outside_band"] for lab in sweep["premise_labels"])
        assert "recheck_voronoi_ridges" in ev.counterexample


@pytest.mark.claim("T5.delta.per_traj", expect="INCONCLUSIVE")
@pytest.mark.parametrize("backend", bk.BACKENDS)
def test_per_traj_reports_both_medians(world, backend):
    r = _run("T5.delta.per_traj", bk.with_backend(world, backend))
    m = r.evidence.measured
    assert "frozen, bounce-but-no-tail trajectories as +∞" in m and "per maze, with +∞" in m
    assert r.evidence.details["revised_after_data"] == t5.BAND_REVISED


@pytest.mark.claim("T5.delta.closure", "T5.delta.per_traj", expect="INCONCLUSIVE")
def test_premise_failure_is_inconclusive_not_refuted(world, monkeypatch):
    """With the premise threshold above any reachable share and a band nothing misses, a
    failed literal closure is INCONCLUSIVE (premise), and so is the per-trajectory median."""
    monkeypatch.setattr(t5, "PREMISE_SHARE", 1.01)
    monkeypatch.setattr(t5, "_in_band", lambda ratio, band=None: False)   # every ratio is "outside"
    monkeypatch.setattr(t5, "count_test", lambda K, lam, **kw: {**_REAL_COUNT_TEST(K, lam, **kw), "outside_band": False})
    r = _run("T5.delta.closure", world)
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "premise", r.evidence.measured
    r = _run("T5.delta.per_traj", world)
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "premise"


_REAL_COUNT_TEST = t5.count_test



# ---------------------------------------------------------------- controls (a PASS must have been able to fail)
def _tiny_run(world):
    return pmd.load_run(world, TINY_LIVE, allow_compute=False)


def keep_anchors(carrier, ep, rng):
    """A 'control' that changes nothing: the rollout itself."""
    return np.asarray(ep["anchor"], np.int64)


def test_lazy_random_walk_stays_on_the_graph_and_keeps_the_switch_rate(world):
    run = _tiny_run(world)
    key = ("medium", 3, "position")
    c, ep = run.carriers[key], run.episodes[key][0]
    w = t5.lazy_random_walk(c, ep, np.random.default_rng(5))
    assert w.shape == ep["anchor"].shape and w[0] == ep["anchor"][0]
    sw = w[1:] != w[:-1]
    g = c.graph.tocsr()
    assert all(g[a, b] > 0 for a, b in zip(w[:-1][sw], w[1:][sw]))             # graph neighbours only
    rate = np.mean(ep["anchor"][1:] != ep["anchor"][:-1])
    assert abs(sw.mean() - rate) < 0.15
    np.testing.assert_array_equal(w, t5.lazy_random_walk(c, ep, np.random.default_rng(5)))   # seeded


def test_descent_test_fails_on_the_time_reversed_rollouts(world):
    run = _tiny_run(world)
    real = {t5._tkey(t5.PRIMARY, "medium", 3): t5._episode_table(run, t5.PRIMARY, "medium", 3)}
    rev = {t5._tkey(t5.PRIMARY, "medium", 3): t5._episode_table(
        run, t5.PRIMARY, "medium", 3, anchors=lambda c, ep: t5.time_reversed(c, ep, None))}
    assert t5.descent_test(real)["passed"]
    out = t5.descent_test(rev)
    assert not out["passed"] and len(out["drift_bad"]) == out["rollouts"] and not out["median_ok"]


@pytest.mark.claim("T1.empirical.descent", expect=("INCONCLUSIVE", "PASS"))
def test_descent_control_flips_with_its_input(world):
    r = _run("T1.empirical.descent", world, controls=(t5.time_reversed,))
    assert r.verdict is Verdict.PASS and r.evidence.control["discriminates"] is True
    assert r.evidence.control["result"]["time_reversed"]["check"] == "fails"
    r = _run("T1.empirical.descent", world, controls=(keep_anchors,))          # the rollouts themselves
    assert r.evidence.control["discriminates"] is False
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


def test_threestate_content_detects_a_missing_atom_and_a_symmetric_split():
    ok = t5.threestate_content(plateau=400, forward=550, bounce=50, n=1000)
    assert ok["passed"] and ok["atom"] and ok["asymmetric"] and ok["atom_cp_lower"] > 0
    no_atom = t5.threestate_content(plateau=0, forward=950, bounce=50, n=1000)
    assert not no_atom["passed"] and not no_atom["atom"] and no_atom["asymmetric"]
    sym = t5.threestate_content(plateau=400, forward=300, bounce=300, n=1000)
    assert not sym["passed"] and sym["atom"] and not sym["asymmetric"]
    # the paper's own shares (37.8 / 54.5 / 7.7 % of 19029 steps) pass
    assert t5.threestate_content(plateau=7193, forward=10371, bounce=1465, n=19029)["passed"]


@pytest.mark.claim("T5.delta.threestate", expect=("INCONCLUSIVE", "PASS"))
def test_threestate_controls_break_the_atom_and_the_asymmetry(world):
    r = _run("T5.delta.threestate", world)
    assert r.verdict is Verdict.PASS
    res = r.evidence.control["result"]
    assert res["continuous_potential"]["atom"] is False and res["sign_symmetrised"]["asymmetric"] is False
    assert r.evidence.control["discriminates"] is True
    same = lambda carrier, planner, eps, deltas, rng: deltas                  # the real increments
    r = _run("T5.delta.threestate", world, controls=(same,))
    assert r.evidence.control["discriminates"] is False
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


@pytest.mark.claim("T5.delta.threestate", expect="FAIL")
def test_threestate_fails_when_the_increments_are_symmetric(world, monkeypatch, must_fail):
    """The content is part of the PASS: with a sign-symmetrised reading of the live increments
    (the frozen counts as stored) the asymmetry test fails and so does the claim."""
    real = t5._live_threestate_counts
    monkeypatch.setattr(t5, "_live_threestate_counts", lambda run, deltas_of: real(
        run, lambda c, pl, eps: t5.sign_symmetrised(c, pl, eps, deltas_of(c, pl, eps), np.random.default_rng(0))))
    r = must_fail("T5.delta.threestate", world)
    assert r.evidence.details["content"]["live"]["asymmetric"] is False


@pytest.mark.claim("T5.net_progress", expect=("INCONCLUSIVE", "PASS"))
def test_net_progress_control_flips_with_its_potential(world):
    r = _run("T5.net_progress", world)
    assert r.verdict is Verdict.PASS and r.evidence.control["discriminates"] is True
    assert r.evidence.control["result"]["median net rate"] < 0
    r = _run("T5.net_progress", world, control_potential=lambda carrier, eps: carrier.radial)   # r itself
    assert r.evidence.control["discriminates"] is False
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


def test_net_progress_test_needs_every_maze_positive():
    t = lambda rates: {"net_rate": rates, "success": [1] * len(rates)}
    ok = t5.net_progress_test({"position/medium/1": t([0.1, 0.2]), "position/large/1": t([0.3, 0.1])})
    assert ok["passed"] and ok["per_maze"] == {"medium": pytest.approx(0.15), "large": pytest.approx(0.2)}
    bad = t5.net_progress_test({"position/medium/1": t([0.1, 0.2]), "position/large/1": t([-0.3, -0.1, 0.5])})
    assert not bad["passed"] and bad["per_maze"]["large"] < 0


def identity_rule(carrier, planner, eps):
    return [np.asarray(ep["anchor"], np.int64) for ep in eps]


@pytest.mark.claim("T5.delta.wallcross", "T5.p_anchor", expect=("INCONCLUSIVE", "PASS"))
def test_anchoring_failure_controls_find_failures_and_flip(world):
    run = _tiny_run(world)
    for rule in t5.BLINDED_ANCHORS:
        a = rule(run.carriers[("medium", 3, "position")], run.planners[("medium", 3, "position")],
                 run.episodes[("medium", 3, "position")])
        assert [x.shape for x in a] == [ep["anchor"].shape for ep in run.episodes[("medium", 3, "position")]]
    for cid in ("T5.p_anchor", "T5.delta.wallcross"):
        r = _run(cid, world)
        assert r.verdict is Verdict.PASS and r.evidence.control["discriminates"] is True, (cid, r.evidence.control)
        assert r.evidence.control["result"]["total"] > 0
        r = _run(cid, world, control_rules=(identity_rule,))                # the planner's own anchors: no failure
        assert r.evidence.control["result"]["total"] == 0 and r.evidence.control["discriminates"] is False
        assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


@pytest.mark.claim("T5.delta.wallcross", expect="REFUTED")
def _live_runs(monkeypatch) -> list:
    """Record the live runs the claims load (to alter those and not their controls' runs)."""
    runs, real = [], t5.live_run

    def recording(*a, **kw):
        runs.append(real(*a, **kw))
        return runs[-1]
    monkeypatch.setattr(t5, "live_run", recording)
    return runs


def test_a_certified_wall_crossing_bounce_refutes(world, monkeypatch):
    real = t5.wallcross_events
    live = _live_runs(monkeypatch)
    fake = {"bounces": 9, "wallcross": 1, "events": [{"cell": "position/medium/3", "step": 4}]}
    monkeypatch.setattr(t5, "wallcross_events", lambda run, cond=t5.PRIMARY: fake if any(run is r for r in live)
                        else real(run, cond))                              # the live run only, not the control
    r = _run("T5.delta.wallcross", world)
    assert r.verdict is Verdict.REFUTED and r.evidence.counterexample["live count"] == 1


@pytest.mark.claim("T5.p_anchor", expect="REFUTED")
def test_a_certified_anchoring_failure_refutes(world, monkeypatch):
    real = t5.anchoring_values
    live = _live_runs(monkeypatch)

    def one_failure(run, **kw):
        out = real(run, **kw)
        if any(run is r for r in live):                                  # the live run only, not the control
            out["pooled"] = dict(out["pooled"], failures=1)
        return out
    monkeypatch.setattr(t5, "anchoring_values", one_failure)
    r = _run("T5.p_anchor", world)
    assert r.verdict is Verdict.REFUTED and "frozen per maze" in r.evidence.counterexample
    assert "Anchoring failures observed" in r.evidence.explanation


def _lattice_run(n_side=30, steps=30000, seed=0):
    """A synthetic carrier (lattice nodes, r = distance to a corner + jitter) and one long
    successful 'rollout': a lazy random walk over its Delaunay neighbours."""
    from types import SimpleNamespace
    from topogates.planner import voronoi_pairs
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(n_side), np.arange(n_side)), -1).reshape(-1, 2) * 0.01
    xy = g + rng.uniform(-1e-3, 1e-3, g.shape)
    radial = np.linalg.norm(xy, axis=1) + rng.uniform(0, 1e-3, len(xy))
    pairs = voronoi_pairs(xy)
    nb = [[] for _ in range(len(xy))]
    for a, b in pairs:
        nb[a].append(b), nb[b].append(a)
    u, walk = 0, [0]
    for _ in range(steps):
        if rng.random() < 0.6:
            u = nb[u][rng.integers(len(nb[u]))]
        walk.append(u)
    car = SimpleNamespace(xy=xy, radial=radial, n_nodes=len(xy),
                          edges=lambda: (pairs[:, 0], pairs[:, 1], np.ones(len(pairs))))
    return SimpleNamespace(exp=SimpleNamespace(cells=lambda: [("medium", 1)]),
                           carriers={("medium", 1, "position"): car},
                           episodes={("medium", 1, "position"): [dict(anchor=np.array(walk), success=True)]})


def test_closure_positive_control_passes_by_construction_and_flips(world):
    run = _lattice_run()
    ok = t5.closure_control(world, run, reps=3)
    assert ok["discriminates"] is True and ok["result"]["draws passing"] == "3/3"

    def beyond_every_tolerance(run, rng, *, pairs_fn, increments):        # tail = every bounce: eq:delta-factor false
        return lambda radial, anchors: np.where(increments(radial, anchors) > 0, 1.0, increments(radial, anchors))
    bad = t5.closure_control(world, run, reps=3, magnitudes=beyond_every_tolerance)
    assert bad["discriminates"] is False and bad["result"]["draws passing"] == "0/3"


def test_prior_magnitudes_keep_the_events_and_draw_from_the_prior():
    run = _lattice_run(n_side=12, steps=3000)
    car = run.carriers[("medium", 1, "position")]
    a = run.episodes[("medium", 1, "position")][0]["anchor"]
    from topogates.planner import increments, voronoi_pairs
    inc = t5.prior_magnitudes(run, np.random.default_rng(0), pairs_fn=voronoi_pairs)
    d, real = inc(car.radial, a), increments(car.radial, a)
    np.testing.assert_array_equal(np.sign(d), np.sign(real))               # same plateau / forward / bounce events
    np.testing.assert_array_equal(d[real <= 0], real[real <= 0])
    p = voronoi_pairs(car.xy)
    pool = np.abs(car.radial[p[:, 0]] - car.radial[p[:, 1]])
    assert np.isin(d[real > 0], pool).all()


def _frozen_closure(world, bounce_factor=1):
    import copy
    from types import SimpleNamespace
    doc = store.read_registry("delta_closure", registry_dir=world.registry_dir)
    vals = copy.deepcopy(doc.values)
    for t in vals["episodes"].values():
        t["bounce"] = [b * bounce_factor for b in t["bounce"]]
    for c in vals["cells"].values():                # the kNN-edge rival predicts p_bounce · prior_knn
        c["rivals"]["knn_edge_prior"] *= bounce_factor
    return SimpleNamespace(values=vals, provenance=doc.provenance)


def knn_tails(rng, bounce, cell):
    """Tails generated by a rival model: each bounce beyond the tolerance with the
    full-kNN-edge prior's probability."""
    return rng.binomial(np.asarray(bounce, np.int64), cell["prior_knn"])


def double_prior_tails(rng, bounce, cell):
    """Tails generated by a wrong model: twice the Voronoi prior's probability."""
    return rng.binomial(np.asarray(bounce, np.int64), min(1.0, 2 * cell["prior_voronoi"]))


def test_rivals_and_per_traj_positive_controls_flip_with_the_counts(world):
    many = _frozen_closure(world, bounce_factor=300)          # ~500 bounces per trajectory
    assert t5.rivals_control(world, many, reps=40)["discriminates"] is True
    assert t5.per_traj_control(world, many, reps=40)["discriminates"] is True
    # tails from another model: the three-state comparison must not pass
    assert t5.rivals_control(world, many, reps=40, tails=knn_tails)["discriminates"] is False
    assert t5.per_traj_control(world, many, reps=40, tails=double_prior_tails)["discriminates"] is False
    # the measured counts (a few bounces per trajectory): the per-trajectory median cannot discriminate
    few = t5.per_traj_control(world, _frozen_closure(world), reps=40)
    assert few["discriminates"] is False and few["result"]["median bounces per successful trajectory"] < 10


def test_refuted_without_a_passing_positive_control_is_inconclusive():
    ctl = {"discriminates": False, "result": {"draws passing": "1/5"}}
    v = t5._gate_on_positive_control(dict(passed=False, refuted=True, counterexample={"x": 1}, explanation="misses"),
                                     ctl, {"x": 1}, "the test misses by construction too")
    assert "refuted" not in v and v["inconclusive"]["category"] == "cannot_discriminate"
    assert "misses" in v["inconclusive"]["reason"] and "1/5" in v["inconclusive"]["reason"]
    keep = dict(passed=False, refuted=True, counterexample={"x": 1}, explanation="misses")
    assert t5._gate_on_positive_control(keep, {**ctl, "discriminates": True}, {}, "") is keep
    inc = t5._gate_on_positive_control(t5._inconclusive("premise", "no premise", {}), ctl, {}, "blind")
    assert inc["inconclusive"]["category"] == "premise" and "blind" in inc["inconclusive"]["reason"]


@pytest.mark.claim("T5.success", expect="INCONCLUSIVE")
def test_eq_t5_positive_control_holds_by_construction_and_flips(world):
    frozen = store.read_registry("pointmaze_success", registry_dir=world.registry_dir)
    adv = store.read_registry("anchoring", registry_dir=world.registry_dir).values["advance"]
    ok = t5.eq_t5_positive_control(world, frozen, adv)
    assert ok["discriminates"] is True and ok["result"]["tested"] == ok["result"]["of"] >= 1
    assert not ok["result"]["violated"]
    bad = t5.eq_t5_positive_control(world, frozen, adv, docked=False)       # failures never docked: SR < bound
    assert bad["discriminates"] is False and bad["result"]["violated"]
    r = _run("T5.success", world)
    assert r.evidence.control["discriminates"] is True and r.verdict is Verdict.INCONCLUSIVE


# ---------------------------------------------------------------- two backends (issue 15)
@pytest.mark.claim("T5.p_anchor", expect="FAIL")
def test_a_broken_paper_environment_registry_fails_the_claim_whatever_the_second_says(world, tmp_path):
    """The verdict follows OGBench's PointMaze (the paper's environment): a stored value of the
    OGBench registry altered (so its re-derivation fails) FAILs the claim although the
    gymnasium-robotics side passes; the evidence says the two disagree."""
    import json
    shutil.copytree(world.registry_dir, tmp_path / "registries")
    path = tmp_path / "registries" / "ogbench_anchoring.json"
    doc = json.loads(path.read_text())
    doc["values"]["pooled"]["failures"] += 1
    path.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    man = tmp_path / "registries" / "MANIFEST.sha256"          # a hand edit, manifest line refreshed
    man.write_text("".join(f"{store.file_sha256(path)}  {rel}\n" if rel == path.name else f"{h}  {rel}\n"
                           for h, rel in (ln.split("  ", 1) for ln in man.read_text().splitlines())))
    ctx = Context(seed=0, mode="all", max_examples=4, registry_dir=tmp_path / "registries",
                  cache_dir=world.cache_dir, quiet=True)
    r = _run("T5.p_anchor", ctx)
    assert r.verdict is Verdict.FAIL
    assert r.evidence.measured["backends"].startswith("DISAGREE")
    assert r.evidence.details["backends"]["gymrobotics"]["verdict"] == "PASS"


@pytest.mark.claim("T5.delta.threestate", expect="PASS")
def test_each_claim_reports_both_backends_with_the_papers_first(world):
    r = _run("T5.delta.threestate", world)
    m = r.evidence.measured
    assert list(m) == [bk.LABELS["ogbench"], bk.LABELS["gymrobotics"], "backends"]
    assert set(r.evidence.details["backends"]) == {"ogbench", "gymrobotics"}
