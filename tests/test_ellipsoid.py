"""Tests of topogates.ellipsoid: the minimum-volume enclosing ellipsoid.

Oracles are independent of the code under test wherever possible: the plain Khachiyan
reference, analytic MVEEs (cube -> ball of radius sqrt(d), points on an ellipsoid ->
the ellipsoid) and affine equivariance.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import gammaln

from topogates import ellipsoid as MV
from topogates.ellipsoid import mvee, mvee_fit, mvee_log_volume, mvee_volume




def log_ball(d):
    return 0.5 * d * math.log(math.pi) - gammaln(0.5 * d + 1)


def maha(points, c, A):
    z = np.asarray(points) - c
    return np.einsum("ij,jk,ik->i", z, A, z)


def maha_fit(points, fit):
    """(x - c)^T shape^{-1} (x - c) in the eigenbasis of the shape matrix.  For
    rank-deficient shells A = shape^{-1} has condition ~1e12, so a dense A cannot carry
    its smallest eigenvalue to better than ~1e-4 relative; the shape matrix can."""
    z = np.asarray(points) - fit.center
    s, U = np.linalg.eigh(fit.shape)
    return np.sum((z @ U) ** 2 / s, axis=1)


# ----------------------------------------------------------------------------- MVEE
def random_cloud(rng, n, d):
    return rng.standard_normal((n, d)) @ rng.standard_normal((d, d)) + rng.standard_normal(d)


@pytest.mark.parametrize("d, n, seed", [(2, 12, 0), (2, 40, 1), (3, 30, 2), (3, 100, 3)])
def test_mvee_matches_plain_khachiyan_and_known_ellipsoid(d, n, seed):
    """Points on an ellipsoid surface: plain Khachiyan converges fast here, so the
    full-tolerance comparison (rel 1e-5) is affordable; the ellipsoid itself is known."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) if d == 2 else None
    X = (np.c_[np.cos(ang), np.sin(ang)] if d == 2
         else rng.standard_normal((n, d)))
    X /= np.linalg.norm(X, axis=1)[:, None]
    M = rng.standard_normal((d, d)) + 2 * np.eye(d)
    P = X @ M.T + rng.standard_normal(d)
    _, _, lv_plain, _ = MV._khachiyan_plain(P, 1e-6)
    fit = mvee_fit(P, 1e-6)
    assert abs(np.expm1(fit.log_volume - lv_plain)) < 1e-5
    if d == 2:  # evenly spaced points: the MVEE is the ellipse itself (symmetry)
        truth = log_ball(d) + math.log(abs(np.linalg.det(M)))
        assert abs(np.expm1(fit.log_volume - truth)) < 1e-5


@pytest.mark.parametrize("d, n, seed", [(2, 50, 0), (3, 60, 1), (4, 80, 2)])
def test_mvee_vs_plain_on_clouds_within_duality_bound(d, n, seed):
    """Random clouds (support on a face: plain needs ~1/tol iterations, so it runs at
    tol=1e-4).  Both estimates lie in [V*, V*(1 + (d+1) tol / 2)] (duality gap +
    containment rescale), which gives a two-sided oracle."""
    rng = np.random.default_rng(seed)
    P = random_cloud(rng, n, d)
    tp = 1e-4
    _, _, lv_plain, _ = MV._khachiyan_plain(P, tp)
    lv = mvee_log_volume(P, 1e-6)
    assert lv - 0.5 * (d + 1) * 1e-6 - 1e-12 <= lv_plain <= lv + 0.5 * (d + 1) * tp + 1e-12
    # the fast path at 1e-6 vs itself at 1e-10
    assert 0 <= lv - mvee_log_volume(P, 1e-10) <= 0.5 * (d + 1) * 1e-6 + 1e-12


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5])
def test_mvee_cube_vertices_is_ball_radius_sqrt_d(d):
    V = np.array(list(itertools.product([-1.0, 1.0], repeat=d)))
    fit = mvee_fit(V)
    truth = log_ball(d) + 0.5 * d * math.log(d)
    assert abs(np.expm1(fit.log_volume - truth)) < 1e-5
    np.testing.assert_allclose(fit.center, 0, atol=1e-6)
    np.testing.assert_allclose(fit.A, np.eye(d) / d, atol=1e-5)


def test_mvee_cube_with_interior_points_and_affine_image():
    rng = np.random.default_rng(4)
    d = 3
    V = np.array(list(itertools.product([-1.0, 1.0], repeat=d)))
    P = np.vstack([V, rng.uniform(-0.9, 0.9, (400, d))])
    M = rng.standard_normal((d, d)) + 3 * np.eye(d)
    b = rng.standard_normal(d)
    truth = log_ball(d) + 0.5 * d * math.log(d) + math.log(abs(np.linalg.det(M)))
    assert abs(np.expm1(mvee_log_volume(P @ M.T + b) - truth)) < 1e-5


def test_mvee_hull_reduction_invariance():
    rng = np.random.default_rng(5)
    P = random_cloud(rng, 300, 4)
    fit = mvee_fit(P)
    c, A = fit.center, fit.A
    # interior points: convex combinations shrunk toward the centre
    w = rng.dirichlet(np.ones(300), size=500)
    inner = c + 0.95 * (w @ P - c)
    assert maha(inner, c, A).max() < 1
    lv_more = mvee_log_volume(np.vstack([P, inner]))
    bound = 0.5 * 5 * 1e-6 + 1e-12
    assert abs(lv_more - fit.log_volume) <= bound
    fit_h = mvee_fit(P, hull=True)
    assert fit_h.n_candidates < 300 and fit.n_candidates == 300
    assert abs(fit_h.log_volume - fit.log_volume) <= bound
    assert abs(mvee_log_volume(np.vstack([P, inner]), hull=True) - fit.log_volume) <= bound


@pytest.mark.parametrize("seed", range(4))
def test_mvee_affine_equivariance(seed):
    rng = np.random.default_rng(seed)
    d = int(rng.integers(2, 5))
    P = random_cloud(rng, 120, d)
    M = rng.standard_normal((d, d))
    b = 10 * rng.standard_normal(d)
    lhs = mvee_log_volume(P @ M.T + b)
    rhs = mvee_log_volume(P) + math.log(abs(np.linalg.det(M)))
    assert abs(lhs - rhs) <= (d + 1) * 1e-6


def test_mvee_thin_but_full_rank_shell_scales_with_thickness():
    rng = np.random.default_rng(6)
    P = rng.uniform(-1, 1, (200, 3))
    D = np.diag([1.0, 1.0, 1e-5])
    assert abs(mvee_log_volume(P @ D) - mvee_log_volume(P) - math.log(1e-5)) < 1e-5


@pytest.mark.parametrize("seed", range(3))
def test_mvee_contains_all_points(seed):
    rng = np.random.default_rng(seed)
    P = random_cloud(rng, 250, 4)
    c, A = mvee(P)
    m = maha(P, c, A)
    assert m.max() <= 1 + 1e-9
    assert m.max() >= 1 - 1e-9  # touches the farthest point
    np.testing.assert_allclose(A, A.T)
    assert np.all(np.linalg.eigvalsh(A) > 0)
    assert np.isclose(mvee_volume(P), math.exp(mvee_log_volume(P)))
    assert np.isclose(mvee_volume(P), math.exp(log_ball(4)) / math.sqrt(np.linalg.det(A)))


@settings(deadline=None)
@given(n=st.integers(1, 40), d=st.integers(1, 4), seed=st.integers(0, 2**31 - 1),
       rank=st.integers(0, 4))
def test_mvee_property_finite_positive_and_contains(n, d, seed, rank):
    rng = np.random.default_rng(seed)
    k = min(rank, d)
    P = rng.standard_normal((n, k)) @ rng.standard_normal((k, d)) + rng.standard_normal(d) \
        if k > 0 else np.repeat(rng.standard_normal((1, d)), n, axis=0)
    fit = mvee_fit(P)
    assert np.isfinite(fit.log_volume)
    assert fit.volume > 0 or fit.log_volume < -700
    assert maha_fit(P, fit).max() <= 1 + 1e-9


def test_mvee_segment_in_3d_is_clipped_exactly():
    """Rank 1: semi-axes L, 1e-6 L, 1e-6 L (eigenvalue clipping at 1e-12 lambda_max)."""
    rng = np.random.default_rng(7)
    u = np.array([1.0, 2.0, 2.0]) / 3
    t = rng.uniform(-2, 2, 60)
    P = 5 + np.outer(t, u)
    fit = mvee_fit(P)
    L = 0.5 * (t.max() - t.min())
    assert fit.rank == 1
    truth = 4 / 3 * math.pi * L ** 3 * 1e-12
    assert abs(fit.volume / truth - 1) < 1e-6
    np.testing.assert_allclose(fit.center, 5 + 0.5 * (t.max() + t.min()) * u, atol=1e-9)


def test_mvee_planar_shell_in_3d_matches_2d_mvee_times_clipped_axis():
    rng = np.random.default_rng(8)
    P2 = random_cloud(rng, 80, 2)
    Rq, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    P3 = np.c_[P2, np.zeros(80)] @ Rq.T + 1.0
    fit2, fit3 = mvee_fit(P2, 1e-9), mvee_fit(P3, 1e-9)
    assert fit3.rank == 2
    a_max2 = np.linalg.eigvalsh(fit2.shape).max()
    truth = log_ball(3) - log_ball(2) + fit2.log_volume + 0.5 * math.log(1e-12 * a_max2)
    assert abs(fit3.log_volume - truth) < 1e-6


@pytest.mark.parametrize("n", [1, 2, 3])
def test_mvee_tiny_shells_fallback_finite_positive(n):
    rng = np.random.default_rng(n)
    P = rng.standard_normal((n, 3))
    fit = mvee_fit(P)
    assert fit.method == ("point" if n == 1 else "covariance")
    assert np.isfinite(fit.log_volume) and fit.volume > 0
    assert maha_fit(P, fit).max() <= 1 + 1e-9
    if n == 2:  # segment: semi-axes |x1 - x0| / 2 and two clipped axes
        L = 0.5 * np.linalg.norm(P[1] - P[0])
        assert abs(fit.volume / (4 / 3 * math.pi * L ** 3 * 1e-12) - 1) < 1e-6


def test_mvee_identical_points_and_fallback_shell_volume_monotone():
    assert mvee_volume(np.ones((10, 3))) > 0
    rng = np.random.default_rng(9)
    P = rng.standard_normal((3, 4))  # n <= d: fallback
    assert mvee_volume(2 * P) / mvee_volume(P) == pytest.approx(16, rel=1e-9)


@pytest.mark.parametrize("points, match", [
    (np.zeros((0, 3)), "at least one point"),
    (np.zeros((2, 2, 2)), "2-D"),
    ([[0.0, np.nan]], "finite"),
])
def test_mvee_bad_points(points, match):
    with pytest.raises(ValueError, match=match):
        mvee(points)


def test_mvee_nonconvergence_warns_but_still_contains():
    rng = np.random.default_rng(17)
    P = rng.uniform(-1, 1, (200, 3))
    with pytest.warns(RuntimeWarning, match="stopping rule"):
        fit = mvee_fit(P, 1e-9, max_iter=1, polish=False)
    assert not fit.converged
    assert maha(P, fit.center, fit.A).max() <= 1 + 1e-9
    with pytest.raises(ValueError, match="hull"):
        mvee_fit(P, hull="always")
    with pytest.raises(ValueError, match="max_iter"):
        mvee_fit(P, max_iter=0)


@pytest.mark.parametrize("tol", [0, -1e-6, np.nan, "x"])
def test_mvee_bad_tol(tol):
    with pytest.raises(ValueError, match="tol"):
        mvee(np.eye(3), tol=tol)


# ------------------------------------------------------- the direct LAPACK calls (issue #17)
def _bits_equal(a, b):
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b))


@pytest.mark.parametrize("seed", range(5))
def test_direct_linalg_helpers_are_bit_identical_to_the_public_functions(seed):
    from scipy import linalg as sla
    rng = np.random.default_rng(seed)
    for n in (2, 3, 5):
        B = rng.standard_normal((n + 4, n))
        X = B.T @ B + 1e-3 * np.eye(n)
        b = rng.standard_normal(n)
        assert _bits_equal(MV._eigh(X), np.linalg.eigh(X))
        assert np.array_equal(MV._inv(X), np.linalg.inv(X))
        assert np.array_equal(MV._solve1(X, b), np.linalg.solve(X, b))
        assert _bits_equal(MV._slogdet(X), np.linalg.slogdet(X))
        assert _bits_equal(MV._svd_full(B[:1]), np.linalg.svd(B[:1], full_matrices=True))
        ref = sla.cho_solve(sla.cho_factor(X, lower=True, check_finite=False), np.eye(n), check_finite=False)
        assert np.array_equal(MV._cho_inverse(X), ref)


def test_direct_linalg_helpers_raise_like_the_public_functions():
    S = np.array([[1.0, 2.0], [2.0, 4.0]])          # singular
    with pytest.raises(np.linalg.LinAlgError):
        MV._inv(S)
    with pytest.raises(np.linalg.LinAlgError):
        MV._solve1(S, np.ones(2))
    with pytest.raises(np.linalg.LinAlgError):
        MV._cho_inverse(np.array([[1.0, 0.0], [0.0, -1.0]]))  # not positive definite
    assert _bits_equal(MV._slogdet(S), np.linalg.slogdet(S))


def test_mvee_fit_is_bit_identical_to_the_previous_implementation():
    """benchmarks/bench_hierarchy.py keeps the code before issue #17 as the reference."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    try:
        import bench_hierarchy as bh
    finally:
        sys.path.pop(0)
    sets = bh.null_shells(60, seed=3) + [np.random.default_rng(1).standard_normal((50, 3))]
    with bh.reference():
        ref = [mvee_fit(p) for p in sets]
    assert all(bh.same_fit(a, mvee_fit(p)) for a, p in zip(ref, sets))
