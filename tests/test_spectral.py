"""Unit tests of topogates.spectral with independent oracles (STYLE.md §5, §9): the
activity spectrum, rank readings and λ₊ estimators on planted Jacobian arrays (numpy only).
"""
from __future__ import annotations

import numpy as np
import pytest

from topogates.spectral import (ESTIMATORS, activity_spectrum, gram_matrix, input_shares,
                                lambda_plus_bulk, lambda_plus_gap, lambda_plus_isotropic,
                                m_eff_estimates, mp_edge, noise_floor, numerical_rank,
                                pointwise_ranks, sorted_eigenvalues, span_dimension)


# ------------------------------------------------------------------ the spectrum
def test_gram_matrix_equals_plain_loop():
    J = np.random.default_rng(1).normal(size=(9, 4, 3))
    ref = sum(j @ j.T for j in J) / 9
    np.testing.assert_allclose(gram_matrix(J), ref, rtol=1e-12, atol=1e-14)
    w = np.arange(1.0, 10.0)
    np.testing.assert_allclose(gram_matrix(J, w), sum(wi * j @ j.T for wi, j in zip(w, J)) / w.sum(),
                               rtol=1e-12, atol=1e-14)


def test_activity_spectrum_sorted_and_reconstructs():
    J = np.random.default_rng(2).normal(size=(30, 6, 4))
    sp = activity_spectrum(J)
    assert np.all(np.diff(sp.eigenvalues) <= 0)
    np.testing.assert_allclose((sp.eigenvectors * sp.eigenvalues) @ sp.eigenvectors.T, sp.G, atol=1e-12)
    np.testing.assert_allclose(sorted_eigenvalues(sp.G), sp.eigenvalues, atol=1e-12)


# ------------------------------------------------------------------ ranks
@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_span_dimension_against_matrix_rank(k):
    rng = np.random.default_rng(k)
    m, D, P = 6, 4, 11
    U = np.linalg.qr(rng.normal(size=(m, m)))[0][:, :k]           # every image inside span(U)
    J = np.einsum("ak,pkd->pad", U, rng.normal(size=(P, k, D))) if k else np.zeros((P, m, D))
    stacked = np.transpose(J, (1, 0, 2)).reshape(m, -1)
    assert span_dimension(J) == np.linalg.matrix_rank(stacked) == k
    assert numerical_rank(activity_spectrum(J).eigenvalues) == k


def test_pointwise_rank_vs_span_rotating_images():
    """Each J(x) has rank 1 but the images rotate: the span is 3-dimensional."""
    J = np.zeros((3, 3, 2))
    for i in range(3):
        J[i, i, 0] = 1.0
    assert list(pointwise_ranks(J)) == [1, 1, 1]
    assert span_dimension(J) == 3


def test_input_shares_linear_map():
    """ψ(x) = W x: J ≡ W; for eigenvector u_i of W Wᵀ the share of input d is (Wᵀu_i)_d²/λ_i."""
    rng = np.random.default_rng(4)
    W = rng.normal(size=(3, 5))
    J = np.repeat(W[None], 8, axis=0)
    sp = activity_spectrum(J)
    sh = input_shares(J, sp)
    np.testing.assert_allclose(sh.sum(1), 1.0, atol=1e-12)
    ref = (W.T @ sp.eigenvectors[:, 0]) ** 2 / sp.eigenvalues[0]
    np.testing.assert_allclose(sh[0], ref, atol=1e-12)


# ------------------------------------------------------------------ λ₊ estimators
def test_mp_edge_formula_and_errors():
    assert mp_edge(2.0, 0.25) == pytest.approx(2.0 * 1.5 ** 2)
    with pytest.raises(ValueError, match="mp_edge"):
        mp_edge(-1.0, 0.1)


def test_estimators_on_planted_spike():
    lam = np.r_[10.0, np.ones(15)]
    iso = lambda_plus_isotropic(lam, 1000)
    assert iso["sigma2"] == pytest.approx(25 / 16) and iso["gamma"] == pytest.approx(16 / 1000)
    assert iso["m_eff"] == 1
    bulk = lambda_plus_bulk(lam, 1000)
    assert bulk["m_eff"] == 1 and bulk["sigma2"] == pytest.approx(1.0)
    assert lambda_plus_gap(lam)["m_eff"] == 1
    assert lambda_plus_isotropic(np.ones(16), 1000)["m_eff"] == 0          # flat: nothing above the edge


def test_bulk_of_exact_zeros_counts_the_numerical_rank():
    lam = np.r_[3.0, 2.0, np.zeros(6), 1e-17]
    assert lambda_plus_bulk(lam, 500)["m_eff"] == 2
    assert lambda_plus_gap(lam)["m_eff"] == 1      # 3/2 is the only gap among non-zero eigenvalues
    assert numerical_rank(lam) == 2


@pytest.mark.parametrize("bad", [0, -3, float("nan"), "10"])
def test_estimators_reject_bad_n_samples(bad):
    with pytest.raises(ValueError, match="n_samples"):
        lambda_plus_isotropic(np.ones(4), bad)


def test_noise_floor_equals_plain_block_bootstrap():
    rng = np.random.default_rng(6)
    J = rng.normal(size=(40, 3, 2))
    groups = np.repeat(np.arange(8), 5)
    out = noise_floor(J, groups, n_boot=30, seed=11)
    # oracle: draw the same multinomial counts, then resample the groups explicitly
    c = np.random.default_rng(11).multinomial(8, np.full(8, 1 / 8), size=30)
    G = gram_matrix(J)
    eps = []
    for row in c:
        idx = np.concatenate([np.flatnonzero(groups == t).repeat(0) if n == 0 else
                              np.tile(np.flatnonzero(groups == t), n) for t, n in enumerate(row)])
        eps.append(np.linalg.norm(gram_matrix(J[idx]) - G, 2))
    assert out["lambda_plus"] == pytest.approx(np.quantile(eps, 0.95), rel=1e-10)
    same = np.repeat(J[:1], 40, axis=0)
    assert noise_floor(same, groups, n_boot=10)["lambda_plus"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="groups"):
        noise_floor(J, groups[:-1])


def test_m_eff_estimates_reports_every_estimator():
    J = np.random.default_rng(7).normal(size=(60, 5, 3))
    sp = activity_spectrum(J)
    est = m_eff_estimates(sp.eigenvalues, n_samples=60, J=J, groups=np.repeat(np.arange(6), 10))
    assert set(ESTIMATORS) <= set(est)
    for e in ESTIMATORS:
        assert est[e]["m_eff"] == int(np.sum(np.where(sp.eigenvalues > 1e-10 * sp.eigenvalues[0],
                                                      sp.eigenvalues, 0) > est[e]["lambda_plus"]))
