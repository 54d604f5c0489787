"""Tests of topogates.shells: shells, MVEE, shell measures, detrending, JS channel.

Oracles are independent of the code under test wherever possible: the plain Khachiyan
reference, analytic MVEEs (cube -> ball of radius sqrt(d), points on an ellipsoid ->
the ellipsoid), affine equivariance, numpy's covariance, scipy's gaussian_kde and
gaussian_filter1d, and closed-form smoothing attenuation.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import gaussian_filter1d
from scipy.special import gammaln
from scipy.stats import gaussian_kde

from topogates import shells as S
from topogates.shells import (detrend, js_channel, kde_js_divergence, mvee, mvee_fit,
                              mvee_log_volume, mvee_volume, shell_assign, shell_edges,
                              shell_measure, shell_profile)

LOG2 = math.log(2.0)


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


# ----------------------------------------------------------------------------- shells
def test_shell_edges_equal_width_and_ignore_inf():
    r = np.array([0.5, 3.0, np.inf, 2.0, 10.0, np.inf])
    e = shell_edges(r, bins=4)
    np.testing.assert_allclose(e, [0, 2.5, 5, 7.5, 10])
    assert shell_edges(r).shape == (65,)


@pytest.mark.parametrize("bad, match", [(0, "bins"), (-3, "bins"), (2.5, "bins"), (True, "bins")])
def test_shell_edges_bad_bins(bad, match):
    with pytest.raises(ValueError, match=match):
        shell_edges([0.0, 1.0], bins=bad)


@pytest.mark.parametrize("radial, match", [
    ([np.inf, np.inf], "no finite"),
    ([], "no finite"),
    ([0.0, 0.0], "positive"),
    ([1.0, -1.0], "non-negative"),
    ([[1.0, 2.0]], "1-D"),
    ([1.0, np.nan], "NaN"),
])
def test_shell_edges_bad_radial(radial, match):
    with pytest.raises(ValueError, match=match):
        shell_edges(radial, bins=4)


def test_shell_assign_half_open_last_closed():
    e = np.array([0.0, 1.0, 2.0, 3.0])
    r = np.array([0.0, 0.999, 1.0, 2.5, 3.0, 3.0001, -0.1, np.inf, np.nan, 2.0])
    np.testing.assert_array_equal(shell_assign(r, e), [0, 0, 1, 2, 2, -1, -1, -1, -1, 2])


def test_shell_assign_matches_brute_force():
    rng = np.random.default_rng(0)
    r = rng.uniform(0, 7, 500)
    r[::17] = np.inf
    e = shell_edges(r, bins=13)
    got = shell_assign(r, e)
    for x, g in zip(r, got):
        if not np.isfinite(x):
            assert g == -1
            continue
        want = [b for b in range(13) if e[b] <= x < e[b + 1] or (b == 12 and x == e[-1])]
        assert [g] == want


@pytest.mark.parametrize("edges, match", [([1.0], "at least 2"), ([0, 2, 1], "increasing"),
                                          ([0, np.inf], "finite")])
def test_shell_assign_bad_edges(edges, match):
    with pytest.raises(ValueError, match=match):
        shell_assign([0.5], edges)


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
    _, _, lv_plain, _ = S._khachiyan_plain(P, 1e-6)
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
    _, _, lv_plain, _ = S._khachiyan_plain(P, tp)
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


# ----------------------------------------------------------------------------- measures
def test_entropy_volume_closed_form_and_consistency():
    rng = np.random.default_rng(10)
    d = 3
    Lc = rng.standard_normal((d, d)) + 2 * np.eye(d)
    Sigma = Lc @ Lc.T
    P = rng.multivariate_normal(np.zeros(d), Sigma, size=20_000)
    H_hat = 0.5 * (d * math.log(2 * math.pi * math.e) + np.linalg.slogdet(np.cov(P.T))[1])
    assert shell_measure(P, "entropy") == pytest.approx(math.exp(H_hat), rel=1e-10)
    assert shell_measure(P, "entropy", log=True) == pytest.approx(H_hat, rel=1e-12)
    H_true = 0.5 * (d * math.log(2 * math.pi * math.e) + np.linalg.slogdet(Sigma)[1])
    assert abs(H_hat - H_true) < 0.03


def test_entropy_volume_affine_and_degenerate():
    rng = np.random.default_rng(11)
    P = rng.standard_normal((100, 3))
    M = rng.standard_normal((3, 3))
    assert (shell_measure(P @ M.T, "entropy") / shell_measure(P, "entropy")
            == pytest.approx(abs(np.linalg.det(M)), rel=1e-8))
    line = np.outer(rng.standard_normal(50), [1.0, 1.0, 0.0])
    v = shell_measure(line, "entropy")
    assert np.isfinite(v) and 0 < v < 1e-6
    assert shell_measure(P[:1], "entropy") > 0


def test_cardinality_and_bad_measure():
    assert shell_measure(np.zeros((7, 2)), "cardinality") == 7.0
    with pytest.raises(ValueError, match="measure"):
        shell_measure(np.zeros((7, 2)), "kde")
    assert shell_measure(np.eye(3) * 2, "mvee") == pytest.approx(mvee_volume(np.eye(3) * 2))


# ----------------------------------------------------------------------------- profile
def _toy_carrier(seed=0, n=3000, m=3):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0, 10, n)
    sp = rng.standard_normal((n, m)) * (1 + 0.1 * r)[:, None]
    return r, sp


def test_shell_profile_matches_per_shell_measure_and_nans():
    r, sp = _toy_carrier()
    r[:5] = np.inf
    e = shell_edges(r, 12)
    idx = shell_assign(r, e)
    keep = ~((idx == 3) & (np.arange(r.size) % 20 != 0))  # thin out shell 3
    r, sp, idx = r[keep], sp[keep], idx[keep]
    for meas in ("mvee", "entropy", "cardinality"):
        prof = shell_profile(r, sp, e, measure=meas, min_pts=20)
        assert prof.shape == (12,)
        for b in range(12):
            pts = sp[idx == b]
            if pts.shape[0] < 20:
                assert np.isnan(prof[b])
            else:
                assert prof[b] == pytest.approx(shell_measure(pts, meas), rel=1e-12)
    card = shell_profile(r, sp, e, measure="cardinality", min_pts=1)
    np.testing.assert_array_equal(card, np.bincount(idx[idx >= 0], minlength=12))
    assert np.isnan(shell_profile(r, sp, e, measure="cardinality", min_pts=20)[3])


def test_shell_profile_validation():
    r, sp = _toy_carrier(n=200)
    e = shell_edges(r, 4)
    with pytest.raises(ValueError, match="rows"):
        shell_profile(r[:-1], sp, e)
    with pytest.raises(ValueError, match="space"):
        shell_profile(r, sp[None], e)
    with pytest.raises(ValueError, match="measure"):
        shell_profile(r, sp, e, measure="volume")
    with pytest.raises(ValueError, match="min_pts"):
        shell_profile(r, sp, e, min_pts=0)
    with pytest.raises(ValueError, match="radial"):
        shell_profile(r[None], sp, e)
    bad = sp.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="space"):
        shell_profile(r, bad, e)
    assert shell_profile(r, sp[:, 0], e).shape == (4,)  # 1-D space read as m = 1


# ----------------------------------------------------------------------------- detrend
def _kernel(sigma, truncate=4.0):
    R = int(truncate * sigma + 0.5)
    w = np.exp(-0.5 * (np.arange(-R, R + 1) / sigma) ** 2)
    return w / w.sum(), R


def test_detrend_exponential_profile_is_zero_everywhere():
    x = np.arange(64)
    prof = 3.0 * np.exp(0.08 * x)
    d, trend = detrend(prof, 4.0)
    np.testing.assert_allclose(d, 0, atol=1e-10)
    np.testing.assert_allclose(trend, np.log(prof), atol=1e-10)
    # 'nearest' is exact away from the ends and manufactures a dip at the low end
    dn, _ = detrend(prof, 4.0, boundary="nearest")
    _, R = _kernel(4.0)
    np.testing.assert_allclose(dn[R:-R], 0, atol=1e-10)
    assert dn[0] < -0.05


def test_detrend_interior_equals_gaussian_convolution():
    rng = np.random.default_rng(12)
    f = rng.standard_normal(80)
    d, trend = detrend(np.exp(f), 3.0)
    ref = gaussian_filter1d(f, 3.0, mode="constant", truncate=4.0)
    _, R = _kernel(3.0)
    np.testing.assert_allclose(trend[R:-R], ref[R:-R], atol=1e-12)
    np.testing.assert_allclose(d, f - trend, atol=1e-12)
    d2, t2 = detrend(f, 3.0, log_input=True)
    np.testing.assert_allclose(d2, d)


def test_detrend_smooth_profile_near_zero():
    x = np.arange(64)
    logp = 0.3 * np.sin(2 * np.pi * x / 64) + 0.02 * x
    d, _ = detrend(np.exp(logp), 4.0)
    assert np.max(np.abs(d)) < 0.05


@pytest.mark.parametrize("width", [1, 2])
def test_detrend_planted_dip_survives_with_exact_attenuation(width):
    x = np.arange(64)
    depth = 1.2
    logp = 0.05 * x + 1.0
    i0 = 30
    logp[i0:i0 + width] -= depth
    d, _ = detrend(np.exp(logp), 4.0)
    w, R = _kernel(4.0)
    atten = sum(w[R + o] for o in range(width))  # kernel mass on the dip seen from i0
    assert d[i0] == pytest.approx(-depth * (1 - atten), abs=1e-10)
    assert d[i0] < -0.8 * depth
    assert np.argmin(d) in range(i0, i0 + width)


def test_detrend_nan_handling():
    x = np.arange(50, dtype=float)
    prof = np.exp(0.1 * x)
    prof[[0, 1, 20, 21, 22, 49]] = np.nan
    d, trend = detrend(prof, 4.0)
    nan = np.isnan(prof)
    assert np.all(np.isnan(d[nan])) and np.all(np.isnan(trend[nan]))
    np.testing.assert_allclose(d[~nan], 0, atol=1e-10)  # linear-in-log despite the gaps
    assert np.all(np.isnan(detrend(np.full(5, np.nan))[0]))


@pytest.mark.parametrize("prof, match", [([1.0, 0.0, 2.0], "profile"), ([1.0, -1.0], "profile"),
                                         ([1.0, np.inf], "profile"), ([[1.0]], "profile")])
def test_detrend_bad_profile(prof, match):
    with pytest.raises(ValueError, match=match):
        detrend(prof)


def test_detrend_bad_args():
    with pytest.raises(ValueError, match="sigma_bins"):
        detrend([1.0, 2.0], sigma_bins=0)
    with pytest.raises(ValueError, match="boundary"):
        detrend([1.0, 2.0], boundary="wrap")


# ----------------------------------------------------------------------------- JS
def test_kde_matches_scipy_gaussian_kde():
    rng = np.random.default_rng(13)
    A = rng.standard_normal((200, 3)) @ rng.standard_normal((3, 3))
    x = rng.standard_normal((40, 3))
    L = S._kde_chol(A, None)
    np.testing.assert_allclose(S._kde_logpdf(A, L, x), gaussian_kde(A.T).logpdf(x.T),
                               rtol=1e-10, atol=1e-10)
    Ls = S._kde_chol(A, "silverman")
    np.testing.assert_allclose(S._kde_logpdf(A, Ls, x),
                               gaussian_kde(A.T, bw_method="silverman").logpdf(x.T), rtol=1e-10)


def test_js_identical_and_separated():
    rng = np.random.default_rng(14)
    A = rng.standard_normal((150, 3))
    assert kde_js_divergence(A, A) == pytest.approx(0.0, abs=1e-12)
    assert kde_js_divergence(A, A + 100.0) == pytest.approx(LOG2, abs=1e-9)
    assert kde_js_divergence(A, A + 100.0, bandwidth=0.5) == pytest.approx(LOG2, abs=1e-9)
    B = rng.standard_normal((150, 3))
    same = kde_js_divergence(A, B)
    shifted = kde_js_divergence(A, B + [2.0, 0, 0])
    assert 0 <= same < 0.15 < shifted < LOG2
    assert kde_js_divergence(A, B, leave_one_out=True) < same


def test_js_translation_and_scale_invariant():
    rng = np.random.default_rng(18)
    A, B = rng.standard_normal((120, 3)), rng.standard_normal((130, 3)) + [0.8, 0, 0]
    ref = kde_js_divergence(A, B)
    assert kde_js_divergence(A + 1e7, B + 1e7) == pytest.approx(ref, abs=1e-8)
    assert kde_js_divergence(1e-4 * A, 1e-4 * B) == pytest.approx(ref, abs=1e-10)


def test_js_resubstitution_formula():
    rng = np.random.default_rng(15)
    A, B = rng.standard_normal((60, 2)), rng.standard_normal((70, 2)) + 0.7
    kA, kB = gaussian_kde(A.T), gaussian_kde(B.T)

    def term(X, k):
        pa, pb = kA(X.T), kB(X.T)
        return np.mean(np.log(k(X.T) / (0.5 * (pa + pb))))

    want = 0.5 * term(A, kA) + 0.5 * term(B, kB)
    assert kde_js_divergence(A, B) == pytest.approx(want, rel=1e-9)


def _js_carrier(seed=16):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0, 10, 4000)
    sp = rng.standard_normal((4000, 2))
    sp[r >= 5.0] += [6.0, 0.0]  # phase transition at r = 5 (an edge of 10 equal bins)
    return r, sp


def test_js_channel_peak_at_transition_and_nans():
    r, sp = _js_carrier()
    e = shell_edges(r, 10)
    keep = ~((shell_assign(r, e) == 8) & (np.arange(r.size) % 50 != 0))  # shell 8 sparse
    js, bars = js_channel(r[keep], sp[keep], e, min_pts=20, with_bars=False)
    assert js.shape == (9,) and bars is None
    assert np.argmax(np.nan_to_num(js)) == 4
    assert js[4] > 0.6
    assert np.isnan(js[7]) and np.isnan(js[8])
    assert np.nanmax(np.delete(js, 4)) < 0.2
    assert np.all((js[~np.isnan(js)] >= 0) & (js[~np.isnan(js)] <= LOG2))


def test_js_channel_bars_are_prominences():
    pytest.importorskip("topogates.persistence")
    r, sp = _js_carrier()
    e = shell_edges(r, 10)
    try:
        js, bars = js_channel(r, sp, e)
    except NotImplementedError:
        pytest.skip("topogates.persistence.sublevel_persistence not implemented yet")
    assert len(bars) >= 1
    top = max(bars, key=lambda b: b.persistence)
    assert top.birth_index == 4
    assert top.birth == pytest.approx(-js[4])


def test_js_channel_validation():
    r, sp = _js_carrier()
    e = shell_edges(r, 10)
    with pytest.raises(ValueError, match="rows"):
        js_channel(r, sp[:-1], e)
    with pytest.raises(ValueError, match="min_pts"):
        js_channel(r, sp, e, min_pts=0)
    with pytest.raises(ValueError, match="bandwidth"):
        js_channel(r, sp, e, bandwidth=-1.0)
    with pytest.raises(ValueError, match="bandwidth"):
        js_channel(r, sp, e, bandwidth="huge")
    with pytest.raises(ValueError, match="dimension"):
        kde_js_divergence(np.zeros((5, 2)), np.zeros((5, 3)))
    js, bars = js_channel(r, sp, e, min_pts=10_000)
    assert np.all(np.isnan(js)) and bars == []
