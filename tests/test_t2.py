"""Every T2 check is shown to FAIL on a deliberately wrong implementation or input."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

import theorems
from theorems.stats import cp_upper
import theorems.t2_filter as t2
from theorems.claims import Verdict, run_claim
from topogates.carrier import dual_filter, knn_candidates

pytestmark = pytest.mark.ctx(max_examples=25)

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _verdict(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


def random_pairs_knn(X, k):
    """Candidates joining random pairs: arbitrarily long edges (breaks locality)."""
    a, b, length, kd = knn_candidates(X, k)
    rng = np.random.default_rng(0)
    b2 = rng.integers(0, len(X), size=a.size)
    return a, b2, np.linalg.norm(X[a] - X[b2], axis=1), kd


def inverted_filter(coords, xy, a, b, kd, *, k, ratio, length=None, **kw):
    keep, st = dual_filter(coords, xy, a, b, kd, k=k, ratio=ratio, length=length)
    return ~keep, st


def delete_everything(coords, xy, a, b, kd, *, k, ratio, length=None, **kw):
    return np.zeros(a.size, bool), {}


def wall_blind_graph(xy):
    """Every pair within distance 1.0 joined, walls ignored: shortcuts never vanish."""
    tree = cKDTree(xy)
    pairs = tree.query_pairs(1.0, output_type="ndarray")
    w = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1)
    n = len(xy)
    return sp.coo_matrix((np.r_[w, w], (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]])),
                         shape=(n, n)).tocsr()


@pytest.mark.claim("T2.filter.locality", expect="FAIL")
@pytest.mark.claim("T2.filter.locality", expect="PASS")
def test_locality_passes_and_fails_on_random_pairs(ctx):
    assert _verdict("T2.filter.locality", ctx).verdict is Verdict.PASS
    assert _verdict("T2.filter.locality", ctx, knn=random_pairs_knn).verdict is Verdict.FAIL


@pytest.mark.claim("T2.filter.fidelity", expect="FAIL")
def test_fidelity_fails_on_inverted_ratio_test(ctx):
    r = _verdict("T2.filter.fidelity", ctx, filter_fn=inverted_filter)
    assert r.verdict is Verdict.FAIL
    assert isinstance(r.evidence.control["discriminates"], bool)          # the control rides along


@pytest.mark.claim("T2.filter.soundness", expect="FAIL")
@pytest.mark.claim("T2.filter.soundness", expect="INCONCLUSIVE")
def test_soundness_inconclusive_vacuous_and_fails_when_pin_stops_refuting(ctx):
    """Issue #14: lem:filter (iii) is w.h.p.; its budget P^{1-c_k/16} = P e^{-k/16} is >= 1 at
    k = 12 for every P >= 3, so the pinned surviving crossing cannot refute it."""
    r = _verdict("T2.filter.soundness", ctx)
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "vacuous"
    assert r.evidence.counterexample is not None                     # the pin is kept as information
    ok, why = t2.confirm_soundness_counterexample(r.evidence.counterexample)
    assert ok, why
    budget = r.evidence.details["budget"]
    assert budget and all(not b["nonvacuous"] and b["budget"] >= 1 for b in budget)
    assert r.evidence.details["revised_after_data"]["what"]
    probe = r.evidence.details["nonvacuous_probe"]["rows"]
    assert all(p["budget"] < 1 for p in probe) and not t2.probe_refutes(probe)
    assert r.evidence.control["discriminates"] and "positive control" in r.evidence.control["what"]
    # a filter that deletes every edge no longer lets the pinned crossing through -> FAIL
    assert _verdict("T2.filter.soundness", ctx, filter_fn=delete_everything).verdict is Verdict.FAIL


@pytest.mark.claim("T2.filter.soundness.depth", expect="FAIL")
@pytest.mark.claim("T2.filter.soundness.depth", expect="REFUTED")
def test_depth_refuted_and_fails_on_misplaced_probes(ctx):
    r = _verdict("T2.filter.soundness.depth", ctx)
    assert r.verdict is Verdict.REFUTED
    pin = r.evidence.counterexample
    assert pin["R_k"] < pin["h"] and pin["h"] >= pin["w_min"] / 8
    # what is refuted is the proof's deterministic step, not the lemma; premise met, true bound holds
    assert "not lem:filter (iii)" in r.evidence.details["refutes"]
    assert "not the lemma" in r.evidence.explanation
    prem = r.evidence.details["premise"]
    assert prem["tubular-neighbourhood premise (asm:wall) satisfiable"]
    assert prem["R_k >= dist(p*, F) (the deterministic bound that does hold)"]
    # probes bunched at one end: eq:depth (h >= w_min/8) fails on some crossing -> FAIL
    bad = _verdict("T2.filter.soundness.depth", ctx, probes=(0.02, 0.04, 0.06))
    assert bad.verdict is Verdict.FAIL


@pytest.mark.claim("T2.consistency", "T2.label", expect="FAIL")
@pytest.mark.claim("T2.label", expect="INCONCLUSIVE")
@pytest.mark.claim("T2.consistency", expect="PASS")
def test_consistency_and_label_fail_on_wall_blind_graph(ctx):
    assert _verdict("T2.consistency", ctx).verdict is Verdict.PASS
    assert _verdict("T2.consistency", ctx, graph_fn=wall_blind_graph).verdict is Verdict.FAIL
    assert _verdict("T2.label", ctx, graph_fn=wall_blind_graph).verdict is Verdict.FAIL
    # T2.label's shrink rule also passes on the glued-wall (wall-blind) control graph, whose
    # eps_label plateaus near 0.2: the check cannot discriminate, the harness says so
    r = _verdict("T2.label", ctx)
    assert r.verdict is Verdict.INCONCLUSIVE
    assert r.evidence.inconclusive["category"] == "cannot_discriminate"
    assert r.evidence.passed and r.evidence.control["discriminates"] is False


@pytest.fixture(scope="module")
def op_ctx(pointmaze_ctx):
    """T2.operating_point reads the PointMaze gate carriers of both backends (issue 15)."""
    return pointmaze_ctx


@pytest.mark.claim("T2.operating_point", expect="FAIL")
@pytest.mark.claim("T2.operating_point", expect="PASS")
def test_operating_point_fails_when_the_carrier_changes(op_ctx, monkeypatch):
    """The synthetic carriers rebuilt with ratio 0.7 (gymnasium-robotics' registry holds them)
    no longer re-derive: the second backend's FAIL fails the claim, OGBench's side PASSes."""
    assert _verdict("T2.operating_point", op_ctx).verdict is Verdict.PASS
    real = t2.build_carrier
    monkeypatch.setattr(t2, "build_carrier", lambda trajs, **kw: real(trajs, **{**kw, "ratio": 0.7}))
    r = _verdict("T2.operating_point", op_ctx)
    assert r.verdict is Verdict.FAIL
    per = r.evidence.details["backends"]
    assert per["gymrobotics"]["verdict"] == "FAIL" and per["ogbench"]["verdict"] == "PASS"


@pytest.mark.claim("T2.operating_point", expect="FAIL")
def test_operating_point_fails_on_a_changed_pointmaze_carrier(op_ctx, monkeypatch):
    """A PointMaze gate carrier that claims one more deleted edge than its filter made (the
    carrier read back with its counts edited): OGBench's side FAILs, naming the carrier."""
    import dataclasses as dc
    real = t2._pointmaze_operating_points

    def edited(ctx):
        out = real(ctx)
        name = sorted(out)[0]
        c = out[name]
        out[name] = dc.replace(c, filter_stats=dc.replace(c.filter_stats, deleted=c.filter_stats.deleted + 1))
        return out
    monkeypatch.setattr(t2, "_pointmaze_operating_points", edited)
    r = _verdict("T2.operating_point", op_ctx)
    assert r.verdict is Verdict.FAIL
    og = r.evidence.details["backends"]["ogbench"]
    assert og["verdict"] == "FAIL" and "pointmaze/giant/1.deleted" in f"{og['measured']!r}", og["measured"]


def test_operating_point_counts_the_pointmaze_carriers(op_ctx):
    """Both backends' registries hold the 15 gate carriers; the pooled count is reported
    beside the paper's 0 / 420 292; only gymnasium-robotics' holds the synthetic carriers."""
    for name in ("t2_operating_point", "ogbench_t2_operating_point"):
        v = t2.read_registry(name, registry_dir=op_ctx.registry_dir).values
        pm = [n for n in v if n.startswith(t2.POINTMAZE)]
        assert len(pm) == 15 and all(v[n]["reaches_goal"] for n in pm)
        assert ("two_rooms_200traj" in v) == (name == "t2_operating_point")
        pooled = t2.pointmaze_pooled(v)
        assert pooled["carriers"] == 15 and pooled["candidates"] > 0
        assert pooled["cp95"] == pytest.approx(cp_upper(pooled["deleted"], pooled["candidates"]))
    r = _verdict("T2.operating_point", op_ctx)
    for label, m in r.evidence.measured.items():
        if label != "backends":
            assert m["ours"]["PointMaze gate carriers (pooled)"]["carriers"] == 15
    assert t2.pointmaze_pooled({"two_rooms": {"deleted": 0, "candidates": 5}}) is None


def test_filter_budget_vacuous_at_k12_and_probe_rule():
    rows = t2.filter_budget_rows([3, 200, 4000])
    assert all(not r["nonvacuous"] for r in rows)                     # P e^{-12/16} >= 1 for P >= 3
    assert t2.filter_budget(2.0)["budget"] < 1
    assert rows[1]["k_nonvacuous"] == 85                              # 16 ln 200 = 84.77
    assert t2.nonvacuous_k(400) == 107 and t2.filter_budget(400.0, 107)["budget"] <= 0.5
    sig = lambda P, v, n=5: dict(P=P, violating_instances=v, instances=n, significant=v == n)
    assert t2.probe_refutes([sig(400, 5), sig(1600, 5)])             # significant, not falling
    assert not t2.probe_refutes([sig(400, 5), sig(6400, 0)])         # approaches compliance


def test_paper_arithmetic_for_the_operating_point():
    assert cp_upper(0, 420292) == pytest.approx(1 - 0.05 ** (1 / 420292), rel=1e-9)
    b = t2.filter_budget(6e4)
    assert b["c_k"] == pytest.approx(12 / np.log(6e4))
    assert b["k_nonvacuous"] == 177          # the paper prints 178
    assert 16 * np.log(6e4) < 177 and 16 * np.log(6e4) > 176


# ------------------------------------------------------------------ controls
def _control(ev):
    c = ev.control
    assert c is not None and {"what", "result", "discriminates"} <= set(c)
    assert isinstance(c["discriminates"], bool) and c["what"]
    return c


@pytest.mark.claim("T2.filter.locality", expect=("INCONCLUSIVE", "PASS"))
def test_locality_control_present_and_flips(ctx, monkeypatch):
    r = _verdict("T2.filter.locality", ctx)
    c = _control(r.evidence)
    assert r.verdict is Verdict.PASS and c["discriminates"]
    assert c["result"]["max(max_len/δ_P)"] > 1.0                       # density floor violated -> fails
    cases = t2._sweep_cases(ctx, (250, 500, 1000, 2000))
    uniform = t2.locality_control(ctx, cases, keep=1.0)                # no thinning: statement holds
    assert uniform["discriminates"] is False and uniform["result"]["max(max_len/δ_P)"] <= 1.0
    # a control that cannot fail makes the harness report INCONCLUSIVE (cannot discriminate)
    monkeypatch.setattr(t2, "LOCALITY_CONTROL_KEEP", 1.0)
    r2 = _verdict("T2.filter.locality", ctx)
    assert r2.verdict is Verdict.INCONCLUSIVE and r2.evidence.inconclusive["category"] == "cannot_discriminate"


def test_fidelity_control_discriminates_and_flips(ctx):
    c = t2.fidelity_control(ctx)                         # what the claim attaches with the default filter
    assert c["discriminates"] and c["result"]["instances failing"] >= 1
    # the control's one change flips the same per-instance test on the same audited instance
    case = next(k for k in t2._sweep_cases(ctx, (4000,)) if k.wall_width == 1.0 and k.n_nuisance == 4)
    A = t2.audit_case(case)
    assert t2._fidelity_audit(A, A["free"])[0]                                     # true free chords: holds
    assert not t2._fidelity_audit(A, np.ones(A["a"].size, bool))[0]               # walls erased: fails


def test_soundness_positive_control_and_flip(ctx, monkeypatch):
    pin = t2.read_registry("t2_filter", registry_dir=ctx.registry_dir).values["counterexample"]
    pos = t2.soundness_control(ctx, pin, positive=True)
    assert pos["discriminates"] and "0/" in pos["result"]["pinned case"]
    neg = t2.soundness_control(ctx, pin, positive=False)                 # no filter: survivors found
    assert neg["discriminates"] and not neg["result"]["pinned case"].startswith("0/")
    # if the "ground-truth" filter kept the crossings, the positive control must say so
    monkeypatch.setattr(t2, "wall_aware_filter", lambda dom: t2.keep_all_filter)
    assert t2.soundness_control(ctx, pin, positive=True)["discriminates"] is False


def test_depth_positive_control_and_flip(ctx, monkeypatch):
    pin = t2.read_registry("t2_filter", registry_dir=ctx.registry_dir).values["depth_counterexample"]
    pos = t2.depth_control(ctx, pin, positive=True)
    assert pos["discriminates"] and pos["result"]["complete crossings"] > 0 and pos["result"]["R_k < h"] == 0
    neg = t2.depth_control(ctx, None, positive=False)                    # data enter the walls
    assert neg["discriminates"] and neg["result"]["R_k < h"] > 0
    monkeypatch.setattr(t2, "doorless", lambda case: case)                # doors left open: the pin's R_k < h
    flipped = t2.depth_control(ctx, pin, positive=True)
    assert flipped["discriminates"] is False and flipped["result"]["R_k < h"] >= 1


@pytest.mark.claim("T2.filter.soundness.depth", expect="REFUTED")
def test_soundness_and_depth_evidence_carry_controls(ctx):
    r = _verdict("T2.filter.soundness.depth", ctx)
    assert r.verdict is Verdict.REFUTED and _control(r.evidence)["discriminates"]
    assert "positive control" in r.evidence.control["what"]


@pytest.mark.claim("T2.consistency", expect="PASS")
def test_consistency_control_present_and_flips(ctx):
    r = _verdict("T2.consistency", ctx)
    c = _control(r.evidence)
    assert r.verdict is Verdict.PASS and c["discriminates"] and c["result"]["rule passes"] is False
    Ps = (500, 1000, 2000, 4000)
    assert t2.consistency_control(ctx, "eps", Ps, graph_fn=None)["discriminates"] is False   # true graph
    assert t2.consistency_control(ctx, "eps", Ps)["discriminates"] is True


@pytest.mark.claim("T2.operating_point", expect="PASS")
def test_operating_point_control_present_and_flips(op_ctx):
    ctx = op_ctx
    r = _verdict("T2.operating_point", ctx)
    c = _control(r.evidence)
    assert r.verdict is Verdict.PASS and c["discriminates"] and c["result"]["unedited copy accepted"]
    assert all(v.startswith("rejected") for k, v in c["result"].items() if k != "unedited copy accepted")
    # the same acceptance rule, the frozen values standing in for their (matching) recomputation
    doc = t2.read_registry("t2_operating_point", registry_dir=ctx.registry_dir)
    fresh = doc.values
    assert t2._operating_point_accepts(doc.values, fresh, doc.tolerances, True)[0]
    for edited in t2._perturbed_operating_points(doc.values).values():
        assert not t2._operating_point_accepts(edited, fresh, doc.tolerances, True)[0]
    assert not t2._operating_point_accepts(doc.values, fresh, doc.tolerances, False)[0]   # config differs
