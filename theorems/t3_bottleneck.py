"""T3 on one-dimensional profiles: the filtration primitives and the lemmas of
``sec:t3`` that are statements about curves (``def:persist``, ``lem:gate-valley``,
``lem:noise-tail``, ``lem:elbow``, ``rem:elbow-robust``, ``lem:coord-stab``,
``rem:cascade``, ``app:detector-control``).

Curves are drawn by hypothesis; the readout pieces (detrending, persistence, elbow)
are the project's own and can be replaced through keyword overrides.
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, strategies as st
from hypothesis.extra import numpy as hnp

from theorems.claims import Evidence, claim
from theorems.oracles import kneedle_convex_plain, kneedle_plain
from theorems.properties import run_property
from theorems.store import RegistryPayload, read_registry, registry_writer
from topogates.persistence import kneedle_elbow, prominence, sublevel_persistence
from topogates.shells import detrend, shell_profile

__all__ = ["persistence_exact", "detector_prominence", "gate_valley", "write_t3_elbow", "lem_elbow",
           "lem_elbow_strict", "rem_elbow_conservative", "coord_stab", "cascade", "noise_tail",
           "NOISE_TAIL_CONTROLS", "noise_tail_control"]

BINS, SIGMA = 64, 4.0           # the paper's 64 bins and ≈4-bin envelope (rem:t3-empirical)

_f = dict(allow_nan=False, allow_infinity=False)


def _ev(out, measured, what="hypothesis examples", **kw):
    return Evidence(passed=out.passed, measured=measured if out.passed else out.message,
                    tried=f"{out.n_examples} {what}" if out.passed else out.tried,
                    counterexample=out.counterexample, **kw)


# ------------------------------------------------------------------ strategies
def curves(min_size=1, max_size=80):
    """Adversarial 1D curves: small integer alphabets (ties, plateaus) or floats."""
    ints = hnp.arrays(np.float64, st.integers(min_size, max_size), elements=st.integers(0, 4).map(float))
    flts = hnp.arrays(np.float64, st.integers(min_size, max_size), elements=st.floats(-1e3, 1e3, **_f))
    return st.one_of(ints, flts)


# ------------------------------------------------------------------ exactness vs GUDHI
def _gudhi_h0(values):
    import gudhi
    cc = gudhi.CubicalComplex(top_dimensional_cells=np.asarray(values, float))
    pairs = [p for d, p in cc.persistence(homology_coeff_field=2, min_persistence=-1) if d == 0]
    finite = sorted((float(b), float(d)) for b, d in pairs if np.isfinite(d) and d > b)
    essential = [float(b) for b, d in pairs if not np.isfinite(d)]
    return finite, essential


@claim("T3.persistence.exact", kind="P", paper="def:persist",
       statement="union-find + elder-rule 1D sublevel persistence equals GUDHI's cubical persistence on the same array (finite bars, to machine precision)",
       code=("topogates.persistence.sublevel_persistence",),
       node="def:persist")
def persistence_exact(ctx, *, persistence=sublevel_persistence):
    def prop(v):
        bars = persistence(v)
        ours = sorted((b.birth, b.death) for b in bars if not b.essential)
        ess = [b.birth for b in bars if b.essential]
        ref, ref_ess = _gudhi_h0(v)
        ok = ours == ref and ess == ref_ess
        return ok, {"ours": ours[:6], "gudhi": ref[:6], "essential": (ess, ref_ess)}
    out = run_property(curves(), prop, ctx=ctx, tag="T3.persistence.exact")
    return _ev(out, "finite bars and the essential birth identical to GUDHI", what="curves")


@claim("T3.detector.prominence", kind="P", paper="app:detector-control",
       statement="H0 persistence of every valley equals its topographic prominence (key-col rule, sea-level convention for the deepest)",
       code=("topogates.persistence.prominence", "topogates.persistence.sublevel_persistence"),
       node="app:detector-control", uses=("def:persist",))
def detector_prominence(ctx, *, prominence=prominence, persistence=sublevel_persistence):
    """Our prominence is written independently of the union-find; where scipy's
    conventions coincide (strict interior minima with a deeper point on both sides, all
    values distinct) ``scipy.signal.peak_prominences(-f)`` is a second oracle."""
    from scipy.signal import find_peaks, peak_prominences

    def prop(v):
        bars = persistence(v)
        prom = prominence(v)
        mine = {b.birth_index: b.persistence for b in bars if b.persistence > 0}
        theirs = {int(i): float(p) for i, p in enumerate(prom) if p > 0}
        ok = mine == theirs
        info = {"union-find": dict(list(mine.items())[:5]), "prominence": dict(list(theirs.items())[:5])}
        if ok and len(set(v.tolist())) == v.size and v.size >= 3:
            pk, _ = find_peaks(-v)
            sp = peak_prominences(-v, pk)[0]
            for i, p in zip(pk, sp):
                left, right = v[:i], v[i + 1:]
                if left.size and right.size and left.min() < v[i] and right.min() < v[i]:
                    ok &= bool(np.isclose(p, mine.get(int(i), -1.0), rtol=0, atol=1e-9))
        return ok, info
    out = run_property(curves(), prop, ctx=ctx, tag="T3.detector.prominence")
    return _ev(out, "every valley: persistence == prominence (and == scipy where comparable)",
               what="curves")


# ------------------------------------------------------------------ lem:gate-valley
@st.composite
def waist_profiles(draw):
    """A (w0, w1)-waist on a slowly varying envelope and shape factor (log domain):
    log μ̂ = log env + log q + log μ, with log μ = log w1 except log w0 on the waist."""
    rho = np.arange(BINS, dtype=float)
    c = draw(st.integers(14, BINS - 15))                 # waist well inside the profile
    width = draw(st.integers(1, 2))                      # ξ_gate ≪ σ (asm:shell (ii))
    depth = draw(st.floats(0.3, 3.0))                    # log(w1/w0)
    a1 = draw(st.floats(-0.5, 0.5))
    a2 = draw(st.floats(-0.3, 0.3))
    per = draw(st.floats(40.0, 200.0))                   # envelope period ≫ σ
    ph = draw(st.floats(0.0, 2 * math.pi))
    lq = draw(st.floats(-0.01, 0.01))                    # shape factor: slope L_q per bin
    log_env = a1 * rho / BINS + a2 * np.sin(2 * math.pi * rho / per + ph)
    log_q = lq * rho
    pulse = np.zeros(BINS)
    pulse[c:c + width] = -depth
    return dict(c=c, width=width, depth=depth, lq=lq, log_env=log_env, log_q=log_q, pulse=pulse)


@claim("T3.lem.gate_valley", kind="P", paper="lem:gate-valley (eq:gate-depth)",
       statement="a (w0,w1)-waist gives a valley of persistence ≥ log(w1/w0) − ε_sep − 2ε_env − L_q δ_gate",
       code=("topogates.shells.detrend", "topogates.persistence.sublevel_persistence"),
       node="lem:gate-valley", proof_uses=("lem:noise-tail",))
def gate_valley(ctx, *, detrend_fn=None, persistence=sublevel_persistence):
    """ε_env, ε_sep are measured as the lemma defines them, with the reference
    detrending (σ = 4 bins) applied to each component of log μ̂ separately (the trend is
    linear in log μ̂): ε_env = sup |E − trend(E)| for E = log env + log q; ε_sep = the
    pulse's attenuation at the waist, |trend(pulse)| there; L_q δ_gate with δ_gate = the
    waist half-width + 1 bin. The readout (``detrend_fn``) can be overridden."""
    detrend_fn = detrend_fn or (lambda p: detrend(p, SIGMA))
    ref = lambda logp: detrend(np.exp(logp), SIGMA)[1]   # reference trend operator

    def prop(w):
        logmu = w["log_env"] + w["log_q"] + w["pulse"]
        det, _ = detrend_fn(np.exp(logmu))
        bars = persistence(det)
        sl = range(w["c"], w["c"] + w["width"])
        mine = [b for b in bars if b.birth_index in sl]
        E = w["log_env"] + w["log_q"]
        eps_env = float(np.max(np.abs(E - ref(E))))
        eps_sep = float(np.max(np.abs(ref(w["pulse"])[list(sl)])))
        delta_gate = w["width"] / 2 + 1
        bound = w["depth"] - eps_sep - 2 * eps_env - abs(w["lq"]) * delta_gate
        pers = max((b.persistence for b in mine), default=0.0)
        return pers >= bound - 1e-9, {"persistence": pers, "bound": bound, "eps_env": eps_env,
                                      "eps_sep": eps_sep, "depth": w["depth"]}
    out = run_property(waist_profiles(), prop, ctx=ctx, tag="T3.lem.gate_valley")
    return _ev(out, "pers(waist) ≥ Δ_true on every draw", what="waist profiles")


# ------------------------------------------------------------------ lem:elbow and rem:elbow-robust
@st.composite
def bimodal_sets(draw):
    """A persistence set split into m short-lived (≤ Δ_false) and t long-lived
    (≥ Δ_true > Δ_false) values: the lemma's bimodal separation."""
    m = draw(st.integers(1, 12))
    t = draw(st.integers(1, 8))
    d_false = draw(st.floats(0.01, 1.0))
    gap = draw(st.floats(0.01, 3.0))
    spread = draw(st.floats(0.0, 5.0))
    fl = sorted(draw(st.lists(st.floats(0.0, 1.0), min_size=m, max_size=m)))
    tr = sorted(draw(st.lists(st.floats(0.0, 1.0), min_size=t, max_size=t)))
    false = [d_false * u for u in fl]
    true = [d_false + gap + spread * u for u in tr]
    return false, true


def elbow_in_gap(false, true, elbow=kneedle_elbow):
    tau = elbow(false + true)
    return tau == min(true), tau


def search_elbow(ctx, elbow=kneedle_elbow, kind="lem", max_examples=None):
    def prop(ft):
        false, true = ft
        # a counterexample must refute the rule under both readings of "farthest from the
        # diagonal": ours (two-sided) and the one-sided convex one (kneed-like)
        taus = (elbow(false + true), kneedle_convex_plain(false + true))
        if kind == "lem":
            bad = all(t != min(true) for t in taus)
        else:  # rem:elbow-robust (i): a failing elbow may only drift into the long-lived cluster
            bad = all(t <= max(false) for t in taus)
        return not bad, {"tau (ours, convex)": taus, "min true": min(true), "max false": max(false)}
    return run_property(bimodal_sets(), prop, ctx=ctx, max_examples=max_examples,
                        tag=f"T3.elbow:{kind}")


@registry_writer("t3_elbow", description="pinned counterexamples to lem:elbow and rem:elbow-robust (i)")
def write_t3_elbow(ctx):
    from theorems.claims import Context
    fixed = Context(seed=20260819, mode="regenerate", max_examples=2000, quiet=True,
                    registry_dir=ctx.registry_dir, cache_dir=ctx.cache_dir)
    pins = {}
    for kind in ("lem", "rem"):
        out = search_elbow(fixed, kind=kind)
        if not out.passed:
            false, true = out.raw_counterexample
            tau = float(kneedle_elbow(false + true))
            pins[kind] = dict(false=[float(v) for v in false], true=[float(v) for v in true],
                              tau=tau if math.isfinite(tau) else None)   # None: no survivor
        else:
            pins[kind] = None
    return RegistryPayload(values=dict(elbow_counterexample=pins["lem"],
                                       conservative_counterexample=pins["rem"]),
                           config=dict(search_seed=20260819, max_examples=2000), seeds=[20260819])


def _confirm_elbow(pin, elbow, kind):
    false, true = pin["false"], pin["true"]
    if not (max(false) < min(true)):
        return False, "pinned set is not bimodally separated"
    tau, tau_plain = elbow(false + true), kneedle_plain(false + true)
    tau_convex = kneedle_convex_plain(false + true)
    if tau != tau_plain:
        return False, f"elbow {tau} disagrees with the plain oracle {tau_plain}"
    if kind == "lem":
        ok = tau != min(true) and tau_convex != min(true)
        return ok, f"τ = {tau} (convex reading {tau_convex}) vs smallest long-lived {min(true)}"
    ok = tau <= max(false) and tau_convex <= max(false)
    return ok, f"τ = {tau} (convex reading {tau_convex}) ≤ largest short-lived {max(false)}"


def rederive_elbow(ctx, doc, key):
    """The stored values of ``t3_elbow`` the claim on pin ``key`` rests on, re-derived:
    the pin's τ recomputed from its pinned spectrum with the plain second implementation
    (``theorems.oracles.kneedle_plain``; every mode); in mode "all" also the writer's
    seeded search re-run and the whole registry compared (about 1 s, once per process).
    Returns (Diff, how)."""
    from theorems.rederive import compare_values, full_check
    pin = doc.values.get(key)
    fresh = None
    if pin is not None:
        tau = float(kneedle_plain(list(pin["false"]) + list(pin["true"])))
        fresh = dict(pin, tau=tau if math.isfinite(tau) else None)
    diff = compare_values(doc.values, {key: fresh}, doc.tolerances)
    how = f"τ of {key} recomputed from its pinned spectrum (plain oracle)"
    if diff.ok and not ctx.quick:
        diff = full_check("t3_elbow", ctx).diff
        how = f"{how}, then the writer's seeded search re-run and the whole registry compared"
    return diff, how


def _pinned_elbow_claim(ctx, key, kind, elbow, explanation):
    from theorems.rederive import mismatch_evidence, stamp
    doc = read_registry("t3_elbow", registry_dir=ctx.registry_dir)
    pin = doc.values.get(key)
    diff, how = rederive_elbow(ctx, doc, key)
    if not diff.ok:
        return mismatch_evidence(diff, registry="t3_elbow", how=how, counterexample=pin)
    stored = stamp(diff, how=how) + ("" if not ctx.quick else
                                     "; quick mode: the writer's search is not re-run")
    live = search_elbow(ctx, elbow, kind=kind)
    if pin is None:
        return Evidence(passed=live.passed, measured={"pinned": "no counterexample pinned",
                                                      "stored values": stored},
                        tried=live.tried, counterexample=live.counterexample)
    ok, why = _confirm_elbow(pin, elbow, kind)
    if not ok:
        return Evidence(passed=False, measured=f"pinned counterexample no longer refutes: {why}",
                        tried="1 pinned counterexample", counterexample=pin)
    # the pin alone cannot tell an elbow rule that happens to agree on it from ours: the
    # rule under test must also agree with the plain second implementation on the sets
    # the lemma is about
    agree = run_property(bimodal_sets(), lambda ft: elbow(ft[0] + ft[1]) == kneedle_plain(ft[0] + ft[1]),
                         ctx=ctx, tag=f"T3.elbow:{kind}:oracle")
    if not agree.passed:
        return Evidence(passed=False, tried=agree.tried, counterexample=agree.counterexample,
                        measured="the elbow rule disagrees with the plain second implementation")
    return Evidence(passed=False, refuted=True, counterexample=pin, explanation=explanation,
                    measured={"pinned": why, "live search": "counterexample found" if not live.passed
                              else "none found in this run", "stored values": stored},
                    tried=f"pinned counterexample re-checked (ours, a plain second implementation, and "
                          f"the one-sided convex reading); live search {live.tried}")


@claim("T3.lem.elbow", kind="P", paper="lem:elbow",
       statement="bimodal persistence set with gap > 2C√(log n/n) ⇒ kneedle elbow in the gap; survivors = true set; inclusive rule: τ = min survivor",
       code=("topogates.persistence.kneedle_elbow",), registry="t3_elbow",
       node="lem:elbow")
def lem_elbow(ctx, *, elbow=kneedle_elbow):
    return _pinned_elbow_claim(ctx, "elbow_counterexample", "lem", elbow,
                               "A bimodally separated spectrum need not bend at its gap: evenly spaced "
                               "values lie on the chord (no knee at all), and an internally spread cluster "
                               "moves the farthest point inside it. The proof compares segment slopes with "
                               "the jump's average slope, but the knee is decided against the chord's slope "
                               "(see T3.lem.elbow.strict for the condition that does suffice).")


@claim("T3.lem.elbow.strict", kind="P", paper="lem:elbow (proof, corrected condition)",
       statement="if every within-cluster step of the normalised sorted spectrum is flatter than the chord and the jump steeper, the elbow is exactly the smallest long-lived value",
       code=("topogates.persistence.kneedle_elbow",), depends=("T3.lem.elbow",),
       node="lem:elbow")
def lem_elbow_strict(ctx, *, elbow=kneedle_elbow):
    """Corrected statement (provable): with x_i = i/(n−1), y_i normalised, if
    y_{i+1} − y_i < 1/(n−1) inside both clusters and > 1/(n−1) across the jump, then
    x − y increases up to the gap, drops across it and increases to 0 after, so the
    farthest point is one of the two gap ends and τ = ℓ_(m) either way."""
    def prop(ft):
        false, true = ft
        s = sorted(false + true)
        n, m = len(s), len(false)
        assume(n >= 3 and s[-1] > s[0])
        y = [(v - s[0]) / (s[-1] - s[0]) for v in s]
        steps = [y[i + 1] - y[i] for i in range(n - 1)]
        chord = 1 / (n - 1)
        assume(all(steps[i] < chord - 1e-9 for i in range(n - 1) if i != m - 1) and steps[m - 1] > chord + 1e-9)
        ok, tau = elbow_in_gap(false, true, elbow)
        return ok, {"tau": tau, "min true": min(true)}
    out = run_property(bimodal_sets(), prop, ctx=ctx, tag="T3.lem.elbow.strict")
    return _ev(out, "τ = min long-lived value on every set meeting the condition", what="spectra")


@claim("T3.rem.elbow_conservative", kind="P", paper="rem:elbow-robust (i)",
       statement="when kneedle fails it only drifts into the long-lived cluster (recall loss, never a false positive)",
       code=("topogates.persistence.kneedle_elbow",), registry="t3_elbow", depends=("T3.lem.elbow",),
       node="rem:elbow-robust", proof_uses=("lem:elbow",))
def rem_elbow_conservative(ctx, *, elbow=kneedle_elbow):
    return _pinned_elbow_claim(ctx, "conservative_counterexample", "rem", elbow,
                               "When the short-lived cluster has an internal jump of its own (a sub-cluster "
                               "of moderately shallow valleys), the farthest point from the chord sits at "
                               "that inner jump and τ falls inside the short-lived cluster: false positives, "
                               "not recall loss.")


# ------------------------------------------------------------------ lem:coord-stab
def _bottleneck(b1, b2):
    import gudhi
    d1 = [(b.birth, b.death) for b in b1]
    d2 = [(b.birth, b.death) for b in b2]
    return float(gudhi.bottleneck_distance(d1, d2))


@claim("T3.lem.coord_stab", kind="P", paper="lem:coord-stab",
       statement="bottleneck distance between diagrams ≤ sup-norm difference of the curves; ‖log μ′−log μ‖∞ ≤ τ ⇒ detrended curves within 2τ, persistence moves ≤ 4τ",
       code=("topogates.shells.detrend", "topogates.persistence.sublevel_persistence"),
       node="lem:coord-stab", proof_uses=("thm:t2",))
def coord_stab(ctx, *, detrend_fn=None, persistence=sublevel_persistence):
    """The lemma's chain with the paper's operator, trend = G_σ * log μ̂ as a normalised
    Gaussian convolution (``detrend(boundary='nearest')``: positive weights summing to 1,
    hence non-expansive). The project's default detrending (local-linear at the ends)
    departs from this at the boundary; its sup-norm amplification on the same draws is
    reported in the details, not asserted."""
    detrend_fn = detrend_fn or (lambda p: detrend(p, SIGMA, boundary="nearest"))
    amp = {"max |Δdet| / τ (default local-linear detrend)": 0.0}

    def prop(arg):
        logmu, h = arg
        tau = float(np.max(np.abs(h)))
        assume(tau > 0)
        d1, _ = detrend_fn(np.exp(logmu))
        d2, _ = detrend_fn(np.exp(logmu + h))
        sup = float(np.max(np.abs(d1 - d2)))
        b1, b2 = persistence(d1), persistence(d2)
        db = _bottleneck(b1, b2)
        dl1, _ = detrend(np.exp(logmu), SIGMA)
        dl2, _ = detrend(np.exp(logmu + h), SIGMA)
        key = "max |Δdet| / τ (default local-linear detrend)"
        amp[key] = max(amp[key], float(np.max(np.abs(dl1 - dl2))) / tau)
        fl = 1e-12 * (1 + float(np.max(np.abs(logmu))))   # float slack: exp/log round trips
        ok = sup <= 2 * tau * (1 + 1e-9) + fl and db <= sup * (1 + 1e-9) + fl
        return ok, {"tau": tau, "sup|Δdet|": sup, "d_B": db}
    arr = hnp.arrays(np.float64, BINS, elements=st.floats(-3, 3, **_f))
    pert = st.floats(1e-4, 0.5).flatmap(lambda e: hnp.arrays(np.float64, BINS, elements=st.floats(-e, e, **_f)))
    out = run_property(st.tuples(arr, pert), prop, ctx=ctx, tag="T3.lem.coord_stab")
    return _ev(out, {"held": "sup|Δdet| ≤ 2τ and d_B ≤ sup|Δdet| on every draw", **{k: round(v, 3) for k, v in amp.items()}},
               what="curve pairs")


# ------------------------------------------------------------------ rem:cascade
@st.composite
def cascade_profiles(draw):
    rho = np.arange(BINS, dtype=float)
    c1 = draw(st.integers(16, 36))
    sep = draw(st.integers(1, 10))            # spacing between the two waists (bins)
    d1, d2 = draw(st.floats(1.0, 2.5)), draw(st.floats(1.0, 2.5))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    logmu = 0.05 * rng.standard_normal(BINS) + 0.2 * np.sin(2 * math.pi * rho / 90)
    logmu[c1] -= d1
    logmu[c1 + sep] -= d2
    return dict(c1=c1, c2=c1 + sep, sep=sep, logmu=logmu)


@claim("T3.rem.cascade", kind="P", paper="rem:cascade",
       statement="two waists closer than the resolution merge into one composite valley (no recall loss); farther apart than ~2–3 bins they are detected separately",
       code=("topogates.shells.detrend", "topogates.persistence.sublevel_persistence", "topogates.persistence.kneedle_elbow"),
       node="rem:cascade", proof_uses=("lem:gate-valley",))
def cascade(ctx, *, detrend_fn=None, persistence=sublevel_persistence, elbow=kneedle_elbow):
    """Recall is read through the whole readout (detrend → persistence → elbow → pers ≥ τ):
    flush waists (spacing ≤ 1 bin): at least one survivor within the composite region;
    spacing ≥ 3 bins: a survivor at each waist (±1 bin)."""
    detrend_fn = detrend_fn or (lambda p: detrend(p, SIGMA))

    def prop(w):
        det, _ = detrend_fn(np.exp(w["logmu"]))
        bars = persistence(det)
        tau = elbow([b.persistence for b in bars])
        surv = [b.birth_index for b in bars if b.persistence >= tau]
        near = lambda c: any(abs(i - c) <= 1 for i in surv)
        if w["sep"] <= 1:
            ok = any(w["c1"] - 1 <= i <= w["c2"] + 1 for i in surv)
        elif w["sep"] >= 3:
            ok = near(w["c1"]) and near(w["c2"])
        else:
            ok = near(w["c1"]) or near(w["c2"])
        return ok, {"survivors": surv, "waists": (w["c1"], w["c2"]), "tau": tau}
    out = run_property(cascade_profiles(), prop, ctx=ctx, tag="T3.rem.cascade")
    return _ev(out, "flush waists: one composite survivor; ≥3 bins apart: both survive",
               what="two-waist profiles")


# ------------------------------------------------------------------ lem:noise-tail
def noise_only_persistence(n, reps, rng, measure="entropy", dim=3, shell_scale=None):
    """Max valley persistence of the detrended log profile of BINS shells of n points
    each drawn from one fixed distribution (no waist): the pure-noise valleys.
    ``shell_scale(rng) -> float`` multiplies each shell's points (default: 1)."""
    out = []
    for _ in range(reps):
        pts = rng.standard_normal((BINS * n, dim))
        if shell_scale is not None:
            pts *= np.repeat([shell_scale(rng) for _ in range(BINS)], n)[:, None]
        radial = np.repeat(np.arange(BINS, dtype=float) + 0.5, n)
        edges = np.arange(BINS + 1, dtype=float)
        prof = shell_profile(radial, pts, edges, measure=measure, min_pts=2)
        det, _ = detrend(prof, SIGMA)
        out.append(max(b.persistence for b in sublevel_persistence(det) if not b.essential))
    return np.asarray(out)


def _noise_tail_rows(ns, reps, rng, measure, scale_for_n):
    """q95 / max of the max noise persistence per shell size n, and the fitted C, the held
    bound and the log-log slope: the claim's check. ``scale_for_n(n)`` gives the
    ``shell_scale`` of :func:`noise_only_persistence` at size n (None: no extra scale)."""
    rows = {}
    for n in ns:
        p = noise_only_persistence(n, reps, rng, measure=measure, shell_scale=scale_for_n(n))
        rows[n] = dict(q95=float(np.quantile(p, 0.95)), max=float(p.max()),
                       scale=math.sqrt(math.log(n) / n))
    half = len(ns) // 2
    C = max(rows[n]["q95"] / rows[n]["scale"] for n in ns[:half + 1])
    held = {n: rows[n]["max"] <= C * rows[n]["scale"] for n in ns[half + 1:]}
    slope = float(np.polyfit(np.log(ns), np.log([rows[n]["q95"] for n in ns]), 1)[0])
    return dict(rows=rows, C=C, held=held, slope=slope, passed=all(held.values()))


#: control inputs for T3.lem.noise_tail: noise-only shells whose log-domain fluctuation does
#: not shrink like 1/√n (the lemma's sub-Gaussian parameter σ_n/√n_ρ violated): a per-shell
#: log-normal scale with a constant σ = 0.3, and one with σ = 0.3·(25/n)^{1/4}
NOISE_TAIL_CONTROLS = {
    "constant log-scale noise, σ = 0.3": lambda n: (lambda rng: rng.lognormal(0.0, 0.3)),
    "log-scale noise shrinking like n^-1/4, σ = 0.3·(25/n)^(1/4)":
        lambda n: (lambda rng, s=0.3 * (25.0 / n) ** 0.25: rng.lognormal(0.0, s)),
}


def noise_tail_control(ctx, ns, reps, measure="entropy", *, controls=None, check=None) -> dict:
    """The same check (same n grid, reps, C fit on the small half, bound on the large half) on
    noise-only shells whose log fluctuation shrinks slower than the lemma's premise allows.
    ``discriminates`` is True iff the check fails on every control input."""
    controls = NOISE_TAIL_CONTROLS if controls is None else controls
    check = check or _noise_tail_rows
    res = {}
    for name, scale_for_n in controls.items():
        out = check(ns, reps, ctx.rng(f"T3.lem.noise_tail/control/{name}"), measure, scale_for_n)
        res[name] = {"passed": bool(out["passed"]), "C": round(out["C"], 3),
                     "bound held at large n": out["held"], "q95 log-log slope": round(out["slope"], 3)}
    return {"what": ("negative control: the same check (C fitted on the small half of the n grid, "
                     "bound max ≤ C√(log n/n) checked on the large half) on noise-only shells whose "
                     "log-domain fluctuation does not shrink like 1/√n: each shell's points scaled by "
                     "a log-normal factor with σ = 0.3 (constant) and with σ = 0.3·(25/n)^(1/4). The "
                     "persistence then decays slower than √(log n/n) (not at all, or like n^-1/4), so "
                     "the bound with C fitted at small n should fail at large n."),
            "result": res, "discriminates": not any(r["passed"] for r in res.values())}


@claim("T3.lem.noise_tail", kind="E", paper="lem:noise-tail",
       statement="noise-only valleys have persistence ≤ C √(log n/n) w.h.p. (fit C, check the rate)",
       code=("topogates.shells.shell_profile", "topogates.shells.detrend"),
       node="lem:noise-tail")
def noise_tail(ctx, *, measure="entropy", shell_scale=None):
    """Gaussian-entropy shells meet the lemma's sub-Gaussian log-fluctuation premise
    (log det of a sample covariance fluctuates as 1/√n); C is fitted on the smaller
    half of the n grid (q95 of the max noise persistence over √(log n/n)) and the bound
    is checked on the larger half; the log-log rate is reported against −1/2. The control
    (:func:`noise_tail_control`) runs the same check on noise that violates the premise."""
    ns = (25, 50, 100, 200, 400) if ctx.quick else (25, 50, 100, 200, 400, 800, 1600)
    reps = 10 if ctx.quick else 20
    rng = ctx.rng("T3.lem.noise_tail")
    out = _noise_tail_rows(ns, reps, rng, measure, lambda n: shell_scale)
    C, held, slope, rows = out["C"], out["held"], out["slope"], out["rows"]
    control = noise_tail_control(ctx, ns, reps, measure)
    return Evidence(passed=out["passed"], measured={"C (fitted on small n)": round(C, 3),
                                                    "bound held at large n": held,
                                                    "q95 log-log slope": round(slope, 3),
                                                    "premise-violating noise (control) passes": {
                                                        k: v["passed"] for k, v in control["result"].items()}},
                    reference=-0.5, tolerance={"atol": 0.15},
                    agrees=abs(slope + 0.5) <= 0.15, control=control,
                    tried=f"{len(ns)} shell sizes × {reps} noise-only profiles ({measure}); control: "
                          f"{len(control['result'])} premise-violating noise models, same grid",
                    details={"rows": rows})
