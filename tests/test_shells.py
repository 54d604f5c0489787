"""Tests of topogates.shells: shells, shell measures, shell profiles, detrending.

Oracles are independent of the code under test wherever possible: brute-force binning,
numpy's covariance, scipy's gaussian_filter1d and closed-form smoothing attenuation.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from topogates.ellipsoid import mvee_volume
from topogates.shells import (detrend, shell_assign, shell_edges, shell_measure,
                              shell_profile)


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


# ----------------------------------------------------------------------- readout memo (issue #17)
def test_shell_profile_memo_returns_equal_copies_and_misses_on_any_change():
    import topogates.shells as S
    rng = np.random.default_rng(0)
    r, x = rng.uniform(0, 1, 600), rng.standard_normal((600, 2))
    e = shell_edges(r, 8)
    S._clear_profiles()
    p0 = shell_profile(r, x, e, memo=False)
    assert not S._PROFILES                                  # memo=False stores nothing
    p1 = shell_profile(r, x, e)
    assert len(S._PROFILES) == 1 and np.array_equal(p0, p1)
    p1[:] = -1.0                                            # the caller owns its copy
    p2 = shell_profile(r, x, e)
    assert np.array_equal(p0, p2) and len(S._PROFILES) == 1
    x2 = x.copy()
    x2[0, 0] += 1e-9
    assert not np.array_equal(shell_profile(r, x2, e), p0) or len(S._PROFILES) == 2
    assert len(S._PROFILES) == 2
    shell_profile(r, x, e, measure="entropy")
    assert len(S._PROFILES) == 3
    assert S._PROFILES_BYTES == sum(a.nbytes for v in S._PROFILES.values() for a in v)
    S._clear_profiles()
