"""Tests of topogates.jschannel: the KDE Jensen-Shannon divergence and the JS channel.

Oracles: scipy's gaussian_kde, the resubstitution formula written out, and planted
phase transitions.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import gaussian_kde

from topogates import jschannel as JS
from topogates.jschannel import js_channel, kde_js_divergence
from topogates.shells import shell_assign, shell_edges

LOG2 = math.log(2.0)


# ----------------------------------------------------------------------------- JS
def test_kde_matches_scipy_gaussian_kde():
    rng = np.random.default_rng(13)
    A = rng.standard_normal((200, 3)) @ rng.standard_normal((3, 3))
    x = rng.standard_normal((40, 3))
    L = JS._kde_chol(A, None)
    np.testing.assert_allclose(JS._kde_logpdf(A, L, x), gaussian_kde(A.T).logpdf(x.T),
                               rtol=1e-10, atol=1e-10)
    Ls = JS._kde_chol(A, "silverman")
    np.testing.assert_allclose(JS._kde_logpdf(A, Ls, x),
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
