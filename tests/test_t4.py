"""Every T4 check is shown to FAIL on a deliberately wrong implementation or input
(STYLE.md §8); the faithful checks are run once each (small sizes) for their verdict.

Budget: tiny nets for the sweep tests; the second-moment tests share one base ψθ
(default config, ~5 s to train) through a module-scoped checkpoint cache.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

import theorems  # noqa: E402
import theorems.t4_rank as t4  # noqa: E402
from theorems.claims import Context, Verdict, run_claim  # noqa: E402

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]
TINY = dict(hidden=(16, 16), max_steps=150, eval_every=25, patience=3, lr=1e-2)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("t4cache")


@pytest.fixture
def ctx(cache):
    return Context(seed=0, mode="quick", max_examples=40, registry_dir=ROOT / "registries",
                   cache_dir=cache, quiet=True)


def _run(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


def _fails(cid, ctx, **ov):
    r = _run(cid, ctx, **ov)
    assert r.verdict is Verdict.FAIL, (cid, r.verdict, r.evidence and r.evidence.measured)
    return r


# ---------------------------------------------------------------- broken implementations
def bound_without_first_layer(Ws):
    """Forgets W_1 in the product: too small whenever ‖W_1‖_op > 1."""
    return float(np.prod([np.linalg.norm(W, 2) for W in Ws[1:]])) if len(Ws) > 1 else 0.0


def max_pointwise_rank(J):
    """'d_ψ' read as the largest rank of a single J(x): misses the rotating images."""
    from topogates.embedding import pointwise_ranks
    return int(pointwise_ranks(J).max())


def lying_rank_case(case):
    """Builds a last-layer rank-(k+1) map but reports rank k (when k+1 fits)."""
    c = dict(case)
    if c["kind"] in ("last_rank_k", "linear_rank_k") and c["k"] < min(c["m"], c["D"]):
        c["k"] += 1
        model, X, _ = t4.build_rank_case(c)
        return model, X, case["k"]
    return t4.build_rank_case(case)


def unsorted_eigvals(A):
    """LAPACK geev order (no sorting): pairs λ_i(Ĝ) with the wrong λ_j(G)."""
    return np.linalg.eigvals(A).real


def untrained(ctx, carrier, cfg):
    """One optimiser step at a negligible learning rate: ψθ stays at its initialisation."""
    return t4.train(ctx, carrier, dataclasses.replace(cfg, max_steps=1, eval_every=1, lr=1e-9,
                                                      hidden=(8,)))


def tiny_train(ctx, carrier, cfg):
    """The sweep's config on a tiny net: L = 2000 steps becomes 150 (2L: 300)."""
    return t4.train(ctx, carrier, dataclasses.replace(cfg, **{**TINY, "max_steps": 150 * cfg.max_steps // 2000}))


TINY_SWEEP = [t4.Sweep("two_rooms", 20, (600, 1200), (0, 1), (2000,), 1200, 5)]


def summed_gram(XX):
    """Σ instead of mean: Ĝ grows with P."""
    return XX.sum(0) / 50.0


def tiny_base(ctx):
    """A small carrier and a tiny ψθ standing in for the base configuration."""
    spec = t4.CarrierSpec("two_rooms", 40, 2000, 7)
    c = t4.make_carrier(spec, ctx)
    return spec, c, t4.train(ctx, c, dataclasses.replace(t4._emb().EmbeddingConfig(), **{**TINY, "max_steps": 400}))


SMALL_MOMENT = t4.MomentDesign(n_bank=60, n_trajs=(4, 16), sizes=(50, 800), reps=16, n_pairs_pts=600, n_bins=20)


# ---------------------------------------------------------------- T4.lem.jac_bound
def test_jac_bound_passes_and_fails_on_wrong_bound(ctx):
    assert _run("T4.lem.jac_bound", ctx, include_trained=False).verdict is Verdict.PASS
    _fails("T4.lem.jac_bound", ctx, include_trained=False, bound_fn=bound_without_first_layer)


def test_jac_bound_needs_its_hypothesis(ctx):
    """Slope-2 activations break |a'| ≤ 1: the same check must then FAIL."""
    _fails("T4.lem.jac_bound", ctx, include_trained=False, activations=(("scaled_relu", 2.0),))


# ---------------------------------------------------------------- T4.a.rank
def test_rank_passes_and_fails_on_pointwise_rank(ctx):
    r = _run("T4.a.rank", ctx, include_trained=False)
    assert r.verdict is Verdict.PASS, r.evidence.measured
    assert r.evidence.measured["d_ψ > max_x rank J(x) (images rotate)"] > 0
    _fails("T4.a.rank", ctx, include_trained=False, span_dim=max_pointwise_rank)


def test_rank_fails_on_a_map_that_misreports_its_rank(ctx):
    _fails("T4.a.rank", ctx, include_trained=False, build_case=lying_rank_case)


def test_rank_reports_the_trained_d_psi(ctx):
    r = run_claim(CLAIMS["T4.a.rank"], dataclasses.replace(ctx, max_examples=5), base_fn=tiny_base)
    assert r.verdict is Verdict.PASS
    tr = r.evidence.details["trained"]
    assert tr["d_psi"] == tr["rank_G"] and tr["d_psi"] > tr["max_x rank J(x)"]


# ---------------------------------------------------------------- T4.b.weyl
def test_weyl_passes_and_fails_on_unsorted_eigenvalues(ctx):
    assert _run("T4.b.weyl", ctx).verdict is Verdict.PASS
    _fails("T4.b.weyl", ctx, eigvals_fn=unsorted_eigvals)


# ---------------------------------------------------------------- T4.b.recovery
def test_recovery_fails_when_psi_is_not_trained(ctx):
    r = _fails("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=untrained)
    assert "precondition" in str(r.evidence.measured)


def test_recovery_runs_a_sweep_and_refutes_an_unstable_count(ctx):
    r = _run("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=tiny_train)
    assert r.verdict in (Verdict.PASS, Verdict.REFUTED), r.evidence.measured
    assert set(r.evidence.details["rows"]["two_rooms"][0]["m_eff"]) == {"isotropic", "bulk", "gap", "noise_floor"}

    def size_dependent(model, carrier, boot_seed=0):   # an MP count that grows with P
        a = t4.analyse(model, carrier, boot_seed=boot_seed, n_boot=20)
        a["m_eff"] = {**a["m_eff"], "isotropic": carrier.n_nodes // 500}
        return a
    r2 = _run("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=tiny_train, analyse_fn=size_dependent)
    assert r2.verdict is Verdict.REFUTED
    cex = r2.evidence.counterexample
    assert cex["estimator"] == "isotropic" and cex["a"]["m_eff"] != cex["b"]["m_eff"]


# ---------------------------------------------------------------- T4.second_moment
def test_second_moment_refuted_with_certificate(ctx):
    r = _run("T4.second_moment", ctx, design=SMALL_MOMENT, base_fn=tiny_base)
    assert r.verdict is Verdict.REFUTED, r.evidence.measured
    sat = r.evidence.counterexample
    assert sat["confirmed"] and sat["P_eff_ratio"] <= 2 and sat["mse_ratio"] >= 4
    assert r.evidence.measured["bound holds"]


def test_second_moment_fails_on_summed_gram(ctx):
    _fails("T4.second_moment", ctx, design=SMALL_MOMENT, base_fn=tiny_base, gram_fn=summed_gram)


def test_second_moment_corrected_passes_and_fails_on_summed_gram(ctx):
    assert _run("T4.second_moment.corrected", ctx, design=SMALL_MOMENT, base_fn=tiny_base).verdict is Verdict.PASS
    _fails("T4.second_moment.corrected", ctx, design=SMALL_MOMENT, base_fn=tiny_base, gram_fn=summed_gram)


def test_s_bar_counts_pairs_with_alpha():
    """S̄ of eq:peff against a plain double loop."""
    rng = np.random.default_rng(0)
    Y = rng.uniform(size=(60, 2))
    edges = np.linspace(0, 0.5, 6)
    alpha = np.array([1.0, 0.8, 0.5, 0.2, 0.0])
    ref = 0.0
    for i in range(60):
        ref += 1.0
        for j in range(60):
            d = np.linalg.norm(Y[i] - Y[j])
            if i != j and d <= 0.5:
                ref += alpha[min(int(np.searchsorted(edges, d, side="right") - 1), 4)]
    assert t4.s_bar(Y, edges, alpha, 0.5) == pytest.approx(ref / 60)
