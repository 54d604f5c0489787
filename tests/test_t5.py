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
import theorems.t5_cascade as t5
from theorems import store
from theorems.claims import Context, Verdict, run_claim

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]
T5_IDS = ["T5.success", "T1.empirical.descent", "T5.delta.threestate", "T5.delta.closure",
          "T5.delta.rivals", "T5.delta.per_traj", "T5.delta.wallcross", "T5.p_anchor",
          "T5.net_progress", "T5.lem.advance", "T5.lem.martingale"]
TINY = t5.Experiment(mazes=("medium",), tasks=(3,), seeds=(0, 1), episodes=3, n_success=20,
                     horizon=(("medium", 600),), workers=1)
TINY_LIVE = t5.Experiment(mazes=("medium",), tasks=(3,), seeds=(0,), episodes=2, n_success=20,
                          horizon=(("medium", 600),), workers=1)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    base = tmp_path_factory.mktemp("t5world")
    (base / "registries" / "schemas").mkdir(parents=True)
    for f in (ROOT / "registries" / "schemas").glob("*.json"):
        shutil.copy(f, base / "registries" / "schemas" / f.name)
    mp = pytest.MonkeyPatch()
    mp.setattr(t5, "FULL", TINY)
    mp.setattr(t5, "LIVE", TINY_LIVE)
    reg = Context(seed=0, mode="regenerate", registry_dir=base / "registries", cache_dir=base / "cache", quiet=True)
    store.regenerate(["pointmaze_success", "delta_closure", "anchoring"], reg, registry=CLAIMS)
    yield Context(seed=0, mode="all", max_examples=4, registry_dir=base / "registries",
                  cache_dir=base / "cache", quiet=True)
    mp.undo()


def _run(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


def _fails(cid, ctx, **ov):
    r = _run(cid, ctx, **ov)
    assert r.verdict is Verdict.FAIL, (cid, r.verdict, r.evidence and r.evidence.measured, r.error)
    return r


def test_every_claim_is_registered_with_its_registry():
    for cid in T5_IDS:
        assert cid in CLAIMS
    assert {CLAIMS[c].registry for c in T5_IDS} == {"pointmaze_success", "delta_closure", "anchoring", None}
    assert {"pointmaze_success", "delta_closure", "anchoring"} <= set(CLAIMS.writers)


def test_regeneration_is_bit_identical(world, tmp_path):
    """Same commit, same cache: a second regeneration writes the same bytes."""
    first = {n: (world.registry_dir / f"{n}.json").read_bytes() for n in ("pointmaze_success", "delta_closure", "anchoring")}
    shutil.copytree(world.registry_dir / "schemas", tmp_path / "schemas")
    ctx = Context(seed=0, mode="regenerate", registry_dir=tmp_path, cache_dir=world.cache_dir, quiet=True)
    mp = pytest.MonkeyPatch()
    mp.setattr(t5, "FULL", TINY)
    try:
        store.regenerate(["pointmaze_success", "delta_closure", "anchoring"], ctx, registry=CLAIMS)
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


def test_all_claims_hold_or_refute_on_the_tiny_world(world):
    for cid in T5_IDS:
        r = _run(cid, world)
        assert r.verdict in (Verdict.PASS, Verdict.REFUTED), (cid, r.verdict, r.error, r.evidence.measured)
        if r.verdict is Verdict.REFUTED:
            assert r.evidence.counterexample is not None and r.evidence.explanation


def test_quick_mode_skips_without_cached_data(world, tmp_path):
    quick = Context(seed=0, mode="quick", registry_dir=world.registry_dir, cache_dir=tmp_path, quiet=True)
    r = _run("T5.success", quick)
    assert r.verdict is Verdict.SKIP and "cached" in r.evidence.skip_reason
    quick_cached = Context(seed=0, mode="quick", registry_dir=world.registry_dir, cache_dir=world.cache_dir, quiet=True)
    assert _run("T5.success", quick_cached).verdict is Verdict.PASS      # the live cache exists: no MuJoCo


def test_live_experiment_must_be_a_subset_of_the_frozen_one(world):
    bigger = t5.Experiment(mazes=("medium",), tasks=(3,), seeds=(0,), episodes=9, n_success=20,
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


def test_success_fails_when_the_waypoint_rule_is_wrong(world):
    _fails("T5.success", world, waypoints=always_dock)


def test_descent_fails_on_negated_increments(world):
    _fails("T1.empirical.descent", world, increments=negated_increments)


def test_threestate_fails_when_the_plateau_atom_is_smeared(world):
    _fails("T5.delta.threestate", world, increments=jittered_increments)


def test_closure_fails_on_a_wrong_pair_prior(world):
    _fails("T5.delta.closure", world, pairs_fn=random_pairs)


def test_rivals_and_per_traj_fail_on_negated_increments(world):
    _fails("T5.delta.rivals", world, increments=negated_increments)
    _fails("T5.delta.per_traj", world, increments=negated_increments)


def test_wallcross_fails_on_a_broken_crossing_test(world):
    _fails("T5.delta.wallcross", world, crosses=crosses_everything)


def test_p_anchor_fails_on_a_broken_bound_or_crossing_test(world):
    _fails("T5.p_anchor", world, cp=lambda x, n: 0.0)
    _fails("T5.p_anchor", world, crosses=crosses_everything)


def test_net_progress_fails_on_negated_increments(world):
    _fails("T5.net_progress", world, increments=negated_increments)


def test_advance_fails_when_the_waypoint_drop_is_below_ell(world):
    r = _fails("T5.lem.advance", world, waypoints=one_hop)
    assert r.evidence.counterexample


def test_martingale_fails_on_unbounded_increments(world):
    _fails("T5.lem.martingale", world, families=("gaussian_unbounded",))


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
    exp = t5.Experiment(mazes=("medium",), tasks=(3, 4), seeds=(0,), episodes=1, n_success=8,
                        conditions=("position",), horizon=(("medium", 600),), workers=1)
    ctx = Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "cache",
                  quiet=True)
    run = t5.load_run(ctx, exp, allow_compute=True, tasks=(3,))
    assert set(run.episodes) == {("medium", 3, "position")}
    assert set(run.carriers) == {("medium", 3, "position")}
    other = t5.load_run(ctx, exp, allow_compute=False, tasks=(4,))
    assert set(other.episodes) == {("medium", 4, "position")} and other.rollout_sha == run.rollout_sha
