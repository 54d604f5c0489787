"""Every T3 profile check is shown to FAIL on a deliberately wrong implementation."""
from __future__ import annotations

import numpy as np
import pytest

import theorems
import theorems.t3_bottleneck as t3
from theorems.claims import Context, Verdict, run_claim
from theorems.oracles import kneedle_convex_plain, kneedle_plain
from topogates.persistence import Bar, kneedle_elbow, prominence, sublevel_persistence
from topogates.shells import detrend

pytestmark = pytest.mark.ctx(max_examples=80)

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _v(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov).verdict


def sea_level_for_all(values):
    """Every valley dies at the curve maximum (no elder rule)."""
    bars = sublevel_persistence(values)
    top = max(b.death for b in bars) if bars else 0.0
    return [Bar(b.birth_index, b.death_index, b.birth, top, top - b.birth, b.essential) for b in bars]


def max_col_prominence(values):
    """Key-col rule broken: the *higher* of the two side cols."""
    v = np.asarray(values, float)
    out = np.zeros_like(v)
    for i in range(v.size):
        cols = []
        for side in (range(i - 1, -1, -1), range(i + 1, v.size)):
            hi = v[i]
            for j in side:
                hi = max(hi, v[j])
                deeper = v[j] <= v[i] if j < i else v[j] < v[i]
                if deeper:
                    cols.append(hi)
                    break
        out[i] = (max(cols) if cols else v.max()) - v[i]
    return out


def largest_gap_elbow(lifetimes):
    s = sorted(lifetimes)
    if len(s) < 2:
        return s[0]
    g = np.diff(s)
    return s[int(len(g) - 1 - np.argmax(g[::-1])) + 1]


def lower_edge_elbow(lifetimes):
    """kneed-style: τ = the knee point itself (the largest sub-threshold value)."""
    s = sorted(lifetimes)
    tau = kneedle_elbow(lifetimes)
    below = [v for v in s if v < tau]
    return below[-1] if below else tau


@pytest.mark.claim("T3.persistence.exact", expect="FAIL")
def test_persistence_exact_fails_without_elder_rule(ctx):
    assert _v("T3.persistence.exact", ctx, persistence=sea_level_for_all) is Verdict.FAIL


@pytest.mark.claim("T3.detector.prominence", expect="FAIL")
def test_prominence_fails_on_max_col(ctx):
    assert _v("T3.detector.prominence", ctx, prominence=max_col_prominence) is Verdict.FAIL


@pytest.mark.claim("T3.lem.gate_valley", expect="FAIL")
def test_gate_valley_fails_on_too_narrow_envelope(ctx):
    assert _v("T3.lem.gate_valley", ctx, detrend_fn=lambda p: detrend(p, 0.5)) is Verdict.FAIL


@pytest.mark.claim("T3.lem.elbow", "T3.rem.elbow_conservative", expect="FAIL")
@pytest.mark.claim("T3.lem.elbow", "T3.rem.elbow_conservative", expect="REFUTED")
def test_elbow_claims_refuted_and_fail_with_another_elbow(ctx):
    for cid in ("T3.lem.elbow", "T3.rem.elbow_conservative"):
        r = run_claim(CLAIMS[cid], ctx)
        assert r.verdict is Verdict.REFUTED
        pin = r.evidence.counterexample
        assert max(pin["false"]) < min(pin["true"])        # bimodally separated
        allv = pin["false"] + pin["true"]
        assert kneedle_plain(allv) == kneedle_elbow(allv)
        assert _v(cid, ctx, elbow=largest_gap_elbow) is Verdict.FAIL


@pytest.mark.claim("T3.rem.elbow_conservative", expect="REFUTED")
def test_conservative_counterexample_is_a_false_positive_in_both_readings(ctx):
    pin = run_claim(CLAIMS["T3.rem.elbow_conservative"], ctx).evidence.counterexample
    allv = pin["false"] + pin["true"]
    assert kneedle_elbow(allv) <= max(pin["false"]) and kneedle_convex_plain(allv) <= max(pin["false"])


@pytest.mark.claim("T3.lem.elbow.strict", expect="FAIL")
@pytest.mark.claim("T3.lem.elbow.strict", expect="PASS")
def test_elbow_strict_fails_on_lower_edge_rule(ctx):
    assert _v("T3.lem.elbow.strict", ctx) is Verdict.PASS
    assert _v("T3.lem.elbow.strict", ctx, elbow=lower_edge_elbow) is Verdict.FAIL


@pytest.mark.claim("T3.lem.coord_stab", expect="FAIL")
def test_coord_stab_fails_on_an_expansive_detrend(ctx):
    bad = lambda p: tuple(3.0 * x for x in detrend(p, 4.0, boundary="nearest"))
    assert _v("T3.lem.coord_stab", ctx, detrend_fn=bad) is Verdict.FAIL


@pytest.mark.claim("T3.rem.cascade", expect="FAIL")
def test_cascade_fails_when_only_the_deepest_survives(ctx):
    assert _v("T3.rem.cascade", ctx, elbow=lambda ls: max(ls)) is Verdict.FAIL


@pytest.mark.claim("T3.lem.noise_tail", expect="FAIL")
@pytest.mark.claim("T3.lem.noise_tail", expect="PASS")
def test_noise_tail_fails_when_fluctuations_do_not_shrink(ctx):
    assert _v("T3.lem.noise_tail", ctx) is Verdict.PASS
    assert _v("T3.lem.noise_tail", ctx, shell_scale=lambda rng: rng.lognormal(0.0, 0.3)) is Verdict.FAIL


@pytest.mark.claim("T3.lem.noise_tail", expect="PASS")
def test_noise_tail_control_present_and_discriminates(ctx):
    r = run_claim(CLAIMS["T3.lem.noise_tail"], ctx)
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is True
    assert set(ctl["result"]) == set(t3.NOISE_TAIL_CONTROLS)
    assert not any(v["passed"] for v in ctl["result"].values())


def test_noise_tail_control_flips_on_noise_that_meets_the_premise(ctx):
    """The control helper on a small grid: premise-violating noise fails the check; plain
    Gaussian-entropy noise (the premise holds) passes it, so that 'control' does not
    discriminate."""
    ns, reps = (25, 50, 100, 200), 5
    assert t3.noise_tail_control(ctx, ns, reps)["discriminates"] is True
    plain = t3.noise_tail_control(ctx, ns, reps, controls={"no extra noise": lambda n: None})
    assert plain["discriminates"] is False and plain["result"]["no extra noise"]["passed"] is True


def test_t3_elbow_registry_regenerates_to_its_frozen_values(tmp_path):
    """The pinned elbow counterexamples come from a seeded, derandomized search: its
    writer must give the committed values (the frozen file had gone stale once: it was
    written from an uncommitted version of the search)."""
    from theorems import store
    reg_ctx = Context(seed=0, mode="regenerate", registry_dir=ROOT / "registries",
                      cache_dir=tmp_path, quiet=True)
    fresh = store.recompute("t3_elbow", reg_ctx, registry=CLAIMS)
    frozen = store.read_registry("t3_elbow", registry_dir=ROOT / "registries")
    assert store.to_registry_json(dict(fresh.values), frozen.path, "$.values") == frozen.values
