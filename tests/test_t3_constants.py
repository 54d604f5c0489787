"""T3.constants and T3.e.js_channel (theorems.t3_constants): each claim is shown to FAIL on
a deliberately wrong implementation, and the JS check is shown to PASS on a planted
positive control (so its REFUTED verdict on the data is not built in). Reads the cached
D⁺ / carriers of the repository's data cache (``python verify.py --all`` once); skipped
when it is absent."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import theorems
import theorems.t3_constants as t3c
import theorems.t3_gates as t3g
from theorems.claims import Verdict, run_claim
from topogates.persistence import sublevel_persistence

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ctx(pointmaze_ctx):
    return pointmaze_ctx


def _v(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


# ------------------------------------------------------------------ paper arithmetic
def test_paper_arithmetic():
    a = t3c.arithmetic_check()
    assert a["plus4"] == pytest.approx(1.79) and a["plus2"] == pytest.approx(1.068)
    assert a["plus4_matches_1_79"] and not a["plus2_matches_1_067"]
    assert a["rounding_explains_1_067"]      # e.g. Δ = 0.3455, ε = 0.3606 gives 1.0667 and 1.7879


# ------------------------------------------------------------------ T3.constants
def no_detrend(profile, sigma):
    """Wrong: the 'residual' is the raw log measure (no envelope removed)."""
    lp = np.log(np.asarray(profile, float))
    return lp, np.zeros_like(lp)


def test_constants_pass_and_fail_without_detrending(ctx):
    ok = _v("T3.constants", ctx)
    assert ok.verdict is Verdict.PASS, ok.evidence.measured
    m = ok.evidence.measured
    for k in ("eps_env", "eps_env_q95", "eps_env_sup", "delta_shape", "plus4", "plus2"):
        assert np.isfinite(m[k])
    assert m["eps_env"] <= m["eps_env_q95"] <= m["eps_env_sup"]
    bad = _v("T3.constants", ctx, detrender=no_detrend)
    assert bad.verdict is Verdict.FAIL


def test_envelope_segment_rule(ctx):
    e, ro, _ = t3g._entries(ctx)["medium/1"]
    env = t3c.envelope_residuals(ro)
    zone = set(ro.zones["goal_bins"]) | set(ro.zones["start_bins"])
    for b in env["bins"]:
        assert b not in zone and all(abs(b - bar.birth_index) > t3c.NEAR for bar in ro.bars)
    with pytest.raises(ValueError):
        t3c.envelope_residuals(ro, near=-1)


# ------------------------------------------------------------------ T3.e.js_channel
def planted(offset_from_valley: bool = True, shuffle: bool = False):
    """A JS override with unit bumps at corner-window entries (displaced ≥ 1 bin from every
    surviving valley, or exactly on valley bins); ``shuffle`` permutes the curve's entries
    (the JS of shuffled shells: peaks land anywhere)."""
    def js(ctx, D, ro):
        nb = ro.edges.size - 1
        cb = t3c.corner_bins(D, ro)["bins"]
        valleys = [g.bin for g in ro.gates]
        curve = 0.01 * np.random.default_rng(3).random(nb - 1)   # small background wiggles
        if offset_from_valley:
            pos = [b for b in range(nb - 1) if t3c._near_corner(b, cb)
                   and all(abs(b + 0.5 - v) >= 1 for v in valleys)][::3]
        else:
            pos = [v for v in valleys if v < nb - 1 and t3c._near_corner(v, cb)]
        curve[pos] = 1.0 + 0.05 * np.arange(len(pos))
        if shuffle:
            curve = curve[np.random.default_rng(7).permutation(curve.size)]
        return curve, sublevel_persistence(-curve)
    return js


def test_js_channel_refuted_on_data(ctx):
    r = _v("T3.e.js_channel", ctx)
    assert r.verdict is Verdict.REFUTED
    assert r.evidence.counterexample["rechecked"]


def test_js_channel_positive_control_passes(ctx):
    r = _v("T3.e.js_channel", ctx, js=planted(), n_perm=300)
    assert r.verdict is Verdict.PASS, r.evidence.measured


def test_js_channel_fails_on_shuffled_shells(ctx):
    r = _v("T3.e.js_channel", ctx, js=planted(shuffle=True), n_perm=300)
    assert r.verdict is Verdict.FAIL


def test_js_channel_fails_when_peaks_sit_on_valleys(ctx):
    r = _v("T3.e.js_channel", ctx, js=planted(offset_from_valley=False), n_perm=300)
    assert r.verdict is Verdict.FAIL


def test_js_channel_bad_input(ctx):
    with pytest.raises(ValueError):
        t3c.t3_js_channel(ctx, n_perm=0)
