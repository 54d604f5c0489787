"""T3.seed_robustness (theorems.t3_seed): the matcher on toy inputs, and the claim shown
to FAIL on a deliberately wrong matcher or on gates of a different task. Reads the cached
D⁺ / carriers of the repository's data cache (``python verify.py --all`` once); skipped
when it is absent (ψθ checkpoints are retrained if missing, ≈ 5 s each)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import theorems
import theorems.t3_seed as t3s
from theorems.claims import Context, SkipClaim, Verdict, run_claim

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ctx():
    pytest.importorskip("torch")
    c = Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=ROOT / ".cache",
                quiet=True)
    try:
        t3s._carriers(c)
    except SkipClaim as e:
        pytest.skip(str(e))
    return c


def test_nearest_deviation_toy():
    d = t3s.nearest_deviation([[0, 0], [1, 1]], [[0, 0.3], [5, 5], [1, 2]])
    np.testing.assert_allclose(d, [0.3, 1.0])
    assert np.all(np.isinf(t3s.nearest_deviation([[0, 0]], [])))
    assert t3s.nearest_deviation([], [[0, 0]]).shape == (0,)
    with pytest.raises(ValueError):
        t3s.nearest_deviation([[np.nan, 0]], [[0, 0]])


def test_relocalization_toy():
    g = lambda xy, m=False: dict(bin=0, persistence=1.0, xy=xy, marginal=m)  # noqa: E731
    base = dict(gates=[g([0, 0]), g([3, 3], True), g([1, 0])])
    other = dict(gates=[g([0, 0.1]), g([1, 0.5])])
    r = t3s.relocalization(base, other, radius=0.375)
    assert r["n_load_bearing"] == 2                      # the marginal gate is not matched
    np.testing.assert_allclose(r["deviation"], [0.1, 0.5])
    np.testing.assert_allclose(r["deviation_ogbench"], [0.4, 2.0])
    assert r["fraction_within"] == 0.5 and not r["all_within"]
    with pytest.raises(ValueError):
        t3s.relocalization(base, other, radius=0.0)


def test_claim_live(ctx):
    res = run_claim(CLAIMS["T3.seed_robustness"], ctx)
    assert res.verdict in (Verdict.PASS, Verdict.REFUTED), res.evidence.measured
    if res.verdict == Verdict.REFUTED:
        pin = res.evidence.counterexample
        assert pin["task"] == t3s.VERDICT_TASK and pin["deviation"] > pin["radius"]


def test_matcher_ignoring_position_fails(ctx):
    # a matcher that ignores xy (every gate "re-localizes" at distance 0)
    blind = lambda ref, other: np.zeros(len(ref))  # noqa: E731
    res = run_claim(CLAIMS["T3.seed_robustness"], ctx, matcher=blind)
    assert res.verdict == Verdict.FAIL, res.evidence.measured


def test_gates_of_another_task_fail(ctx):
    # task 2's seed-0 gates compared against the retrains of task 5
    res = run_claim(CLAIMS["T3.seed_robustness"], ctx, retrain_task={2: 5})
    assert res.verdict == Verdict.FAIL, res.evidence.measured
