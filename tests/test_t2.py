"""Every T2 check is shown to FAIL on a deliberately wrong implementation or input."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

import theorems
import theorems.t2_filter as t2
from theorems.claims import Context, Verdict, run_claim
from topogates.carrier import dual_filter, knn_candidates

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture
def ctx(tmp_path):
    return Context(seed=0, mode="quick", max_examples=25, registry_dir=ROOT / "registries",
                   cache_dir=tmp_path, quiet=True)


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


def test_locality_passes_and_fails_on_random_pairs(ctx):
    assert _verdict("T2.filter.locality", ctx).verdict is Verdict.PASS
    assert _verdict("T2.filter.locality", ctx, knn=random_pairs_knn).verdict is Verdict.FAIL


def test_fidelity_fails_on_inverted_ratio_test(ctx):
    assert _verdict("T2.filter.fidelity", ctx, filter_fn=inverted_filter).verdict is Verdict.FAIL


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
    # a filter that deletes every edge no longer lets the pinned crossing through -> FAIL
    assert _verdict("T2.filter.soundness", ctx, filter_fn=delete_everything).verdict is Verdict.FAIL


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


def test_consistency_and_label_fail_on_wall_blind_graph(ctx):
    assert _verdict("T2.consistency", ctx).verdict is Verdict.PASS
    assert _verdict("T2.consistency", ctx, graph_fn=wall_blind_graph).verdict is Verdict.FAIL
    assert _verdict("T2.label", ctx, graph_fn=wall_blind_graph).verdict is Verdict.FAIL
    assert _verdict("T2.label", ctx).verdict is Verdict.PASS


def test_operating_point_fails_when_the_carrier_changes(ctx, monkeypatch):
    assert _verdict("T2.operating_point", ctx).verdict is Verdict.PASS
    real = t2.build_carrier
    monkeypatch.setattr(t2, "build_carrier", lambda trajs, **kw: real(trajs, **{**kw, "ratio": 0.7}))
    assert _verdict("T2.operating_point", ctx).verdict is Verdict.FAIL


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
    assert t2.clopper_pearson_upper(0, 420292) == pytest.approx(1 - 0.05 ** (1 / 420292), rel=1e-9)
    b = t2.filter_budget(6e4)
    assert b["c_k"] == pytest.approx(12 / np.log(6e4))
    assert b["k_nonvacuous"] == 177          # the paper prints 178
    assert 16 * np.log(6e4) < 177 and 16 * np.log(6e4) > 176
