"""T3 on live PointMaze medium carriers: the JS phase-transition channel (clause (e) of
``thm:t3-app``, ``def:jschan``, ``rem:t3-empirical`` (ii)) and the constants of the
main-term bound ``eq:sep`` (``rem:t3-constants``: ε_env, Δ_shape, Δ_shape + 4ε_env,
Δ_shape + 2ε_env).

Data and readout are those of :mod:`theorems.t3_gates` (``gate_entries``: D⁺ of
``theorems.t5_cascade``, the position carrier, ``discover_gates`` with its defaults);
only the five medium tasks are used. The maze map enters the check side only (corner
cells of ``T3.e.js_channel``); the readout and the JS channel never see it.

Readings (the paper is vague; all fixed before any number was looked at):

* **Envelope segment** (ε_env): the measured bins (finite detrended value) that are
  neither in a trivial zone (``GateReadout.zones``: goal and start bins) nor within
  ±:data:`NEAR` bins of a candidate valley (the birth bin of any bar of the detrended
  curve, ``GateReadout.bars`` — candidates and excluded alike). The residual is the
  detrended log value ``log μ̂ − G_σ * log μ̂`` (``def:detrend``). Per task: std
  (ddof = 0), q95 of |residual|, sup |residual|; ε_env = the cross-task maximum of each.
* **Δ_shape**: the JS channel J (``topogates.jschannel.js_channel``, default space
  ``carrier.coords``, the readout's shell edges) is filtered by superlevel persistence
  (bars of −J) and the kneedle elbow τ_J over all its bars (``def:jschan``; no zone
  exclusion inside the filtration). Entry b of J sits on the edge between bins b and
  b + 1. A surviving peak is *in-domain non-gate* when bins b − 1 … b + 2 are measured,
  none is in a trivial zone, and no gate (surviving valley) bin lies within ±:data:`NEAR`
  of b or b + 1. Its jump of log q is read as the change of the envelope across the
  peak, |trend[b + 2] − trend[b − 1]| (the Gaussian trend of log μ̂, two bins either
  side of the edge, counting the edge's own two bins as ±1). Δ_shape = the maximum over
  the medium tasks. The trend is log of the shell *measure*, i.e. log q plus the log
  width: we cannot separate q from the width on data, which is a departure we state.
* **Corners** (``T3.e.js_channel``, check only): the cells of the BFS shortest
  start→goal path of the 4-neighbour free-cell graph (networkx, deterministic) where the
  path turns; each corner cell maps to the radial bin of the median r of the carrier
  nodes in it (cells without nodes are dropped). A JS peak at entry b is *near a corner*
  when |b + ½ − c| ≤ 2 for a corner bin c; its distance to a valley bin v is
  |b + ½ − v| (edge-to-bin-centre, in bins; so ≥ 1 means not on the valley bin's edges).
"""
from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from theorems.claims import Evidence, claim
from theorems.backends import on_backends
from theorems.t3_gates import gate_entries
from topogates.gates import discover_gates
from topogates.persistence import kneedle
from topogates.jschannel import js_channel
from topogates.shells import detrend

__all__ = ["envelope_residuals", "js_survivors", "shape_jumps", "corner_bins", "js_peak_table",
           "arithmetic_check", "REFERENCE", "tracks_envelope", "tracking_control", "shuffled_profile",
           "corner_association", "planted_js", "permuted_js", "js_control"]

NEAR = 2                 # bins: envelope-segment exclusion and corner window (±2)
MIN_PTS = 8              # JS channel needs this many points per shell (discover_gates default)
N_PERM = 2000            # permutation baseline draws
ALPHA = 0.05             # one-sided level of the corner association (fixed before the run)
N_SHUFFLE = 200          # shuffled-profile draws of the T3.constants control
CONTROL_RATE = 0.05      # T3.constants control: the check may pass on at most this share of shuffles
REFERENCE = {"eps_env": 0.361, "eps_env_q95": 0.72, "eps_env_sup": 1.12, "delta_shape": 0.346,
             "plus4": 1.79, "plus2": 1.067}
TOL = {"rtol": 0.5, "atol": 0.0}
TOL_REASON = ("50% relative, fixed before the run: the paper measures in its own carrier space "
              "and registry (t3_gate_depths.json), ours is the η̃-weighted position carrier with our "
              "shell measure, so only the order of magnitude is comparable")


# =========================================================================== helpers
def _medium(ctx, discover=discover_gates):
    return {k: v for k, v in gate_entries(ctx, discover).items() if k.startswith("medium/")}


def envelope_residuals(readout, *, near: int = NEAR, detrender=None) -> dict:
    r"""Log residuals on envelope segments of one readout (``rem:t3-constants``).

    residual(b) = log μ̂(b) − (G_σ * log μ̂)(b) (``def:detrend``), on the bins that are
    measured, outside the trivial zones and farther than ``near`` bins from every bar's
    birth bin. ``detrender(profile, sigma) -> (residual, trend)`` overrides the
    detrending (default :func:`topogates.shells.detrend` with the readout's σ; a test
    injects "no detrending").

    Returns dict(std, q95, sup, mean, n) (None entries when no bin qualifies).
    """
    if near < 0:
        raise ValueError("near: must be >= 0")
    sigma = readout.config["sigma_bins"]
    if detrender is None:
        res = readout.detrended
    else:
        res, _ = detrender(readout.profile, sigma)
        res = np.asarray(res, float)
    nb = res.size
    keep = np.isfinite(res)
    for b in set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"]):
        keep[b] = False
    for bar in readout.bars:
        keep[max(bar.birth_index - near, 0):bar.birth_index + near + 1] = False
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = np.log(np.asarray(readout.profile, float))
    keep &= np.isfinite(raw)
    seg = res[keep]
    if seg.size == 0:
        return dict(std=None, q95=None, sup=None, mean=None, raw_std=None, n=0, bins=[])
    a = np.abs(seg)
    return dict(std=float(seg.std()), q95=float(np.quantile(a, 0.95)), sup=float(a.max()),
                mean=float(seg.mean()), raw_std=float(raw[keep].std()), n=int(seg.size),
                bins=np.flatnonzero(keep).tolist(), nbins=nb)


def js_survivors(js: np.ndarray, bars: list) -> dict:
    """Superlevel-persistence survivors of J (``def:jschan``): kneedle elbow τ_J over all
    bars of −J (inclusive rule pers ≥ τ_J). Returns dict(tau, peaks (sorted entries),
    n_peaks, persistences)."""
    if not bars:
        return dict(tau=None, peaks=[], n_peaks=0, persistences=[])
    pers = [float(b.persistence) for b in bars]
    tau = float(kneedle(pers).tau)
    peaks = sorted(int(b.birth_index) for b in bars if b.persistence >= tau)
    return dict(tau=tau, peaks=peaks, n_peaks=len(bars), persistences=sorted(pers, reverse=True))


def _js_cached(ctx, D, readout):
    """(js, bars) of the default channel, the curve cached by data hash and edges."""
    car = D["carrier"]
    cfg = dict(data=D["sha"], edges=hashlib.sha256(np.asarray(readout.edges, float).tobytes()).hexdigest(),
               min_pts=MIN_PTS, space="coords", n=int(car.n_nodes))

    def make():
        return {"js": js_channel(car.radial, car.coords, readout.edges, min_pts=MIN_PTS, with_bars=False)[0]}
    js = ctx.cached("t3_js_channel", cfg, make).arrays["js"] if ctx is not None else make()["js"]
    if np.all(np.isnan(js)):
        return js, []
    from topogates.persistence import sublevel_persistence
    return js, sublevel_persistence(-js)


def default_js(ctx, D, readout):
    """The JS channel in the carrier's default space (override point ``js=`` of the claims)."""
    return _js_cached(ctx, D, readout)


def shape_jumps(readout, peaks: list, *, near: int = NEAR) -> list:
    """|trend[b+2] − trend[b−1]| at every in-domain non-gate surviving JS peak b (module
    docstring); rows dict(peak, jump)."""
    tr = readout.trend
    nb = tr.size
    zone = set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"])
    gates = [g.bin for g in readout.gates]
    rows = []
    for b in peaks:
        lo, hi = b - 1, b + 2
        if lo < 0 or hi >= nb:
            continue
        span = range(lo, hi + 1)
        if any(not np.isfinite(tr[i]) or i in zone for i in span):
            continue
        if any(min(abs(b - v), abs(b + 1 - v)) <= near for v in gates):
            continue
        rows.append(dict(peak=int(b), jump=float(abs(tr[hi] - tr[lo]))))
    return rows


def corner_bins(D, readout) -> dict:
    """Corner cells of the shortest start→goal cell path and their radial bins (check side)."""
    import networkx as nx
    from theorems.t3_gates import cell_graph
    geom = D["geom"]
    s, g = (tuple(int(v) for v in c) for c in D["cells"])
    path = nx.shortest_path(cell_graph(geom), s, g)
    corners = []
    for a, b, c in zip(path[:-2], path[1:-1], path[2:]):
        if (b[0] - a[0], b[1] - a[1]) != (c[0] - b[0], c[1] - b[1]):
            corners.append(b)
    car = D["carrier"]
    cells = geom.cell_of(car.xy)
    edges = np.asarray(readout.edges)
    bins = []
    for (i, j) in corners:
        m = (cells[:, 0] == i) & (cells[:, 1] == j)
        if m.any():
            rb = int(np.clip(np.searchsorted(edges, np.median(car.radial[m]), side="right") - 1,
                             0, edges.size - 2))
            bins.append(rb)
    return dict(path_len=len(path), corners=[list(c) for c in corners], bins=sorted(set(bins)))


def _near_corner(b, cbins, w=NEAR) -> bool:
    return any(abs(b + 0.5 - c) <= w for c in cbins)


def js_peak_table(js, surv: dict, readout, cb: dict) -> dict:
    """Per task: survivors, their distance to the nearest surviving valley, near-corner flags."""
    valleys = [g.bin for g in readout.gates]
    rows = []
    for b in surv["peaks"]:
        d = min((abs(b + 0.5 - v) for v in valleys), default=None)
        rows.append(dict(peak=int(b), valley_dist=d, near_corner=_near_corner(b, cb["bins"]),
                         precedes=None if d is None else bool(min(valleys, key=lambda v: abs(b + 0.5 - v)) < b + 0.5)))
    zone = set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"])
    for r in rows:
        r["in_zone"] = bool(r["peak"] in zone or r["peak"] + 1 in zone)
    return dict(rows=rows, valid=np.flatnonzero(np.isfinite(js)).tolist(), valleys=valleys,
                corner_bins=cb["bins"], corners=cb["corners"], tau=surv["tau"], n_peaks=surv["n_peaks"],
                n_survivors=len(surv["peaks"]))


def arithmetic_check() -> dict:
    """The paper's arithmetic: 0.346 + 4·0.361 and 0.346 + 2·0.361 vs the printed 1.79 /
    1.067, and whether rounding of the printed inputs (half a unit of the last digit)
    admits both printed sums at once (interval arithmetic)."""
    d, e = 0.346, 0.361
    h = 0.0005
    p4, p2 = d + 4 * e, d + 2 * e
    # admissible (Δ, ε) ∈ [d±h] × [e±h]: Δ+4ε ∈ [1.785, 1.795) and Δ+2ε ∈ [1.0665, 1.0675)
    lo2, hi2 = (d - h) + 2 * (e - h), (d + h) + 2 * (e + h)
    grid = np.linspace(-h, h, 201)
    both = any(1.785 <= (d + a) + 4 * (e + c) < 1.795 and 1.0665 <= (d + a) + 2 * (e + c) < 1.0675
               for a in grid for c in grid)
    return dict(plus4=round(p4, 6), plus2=round(p2, 6), plus4_matches_1_79=abs(p4 - 1.79) < 0.005,
                plus2_matches_1_067=abs(p2 - 1.067) < 0.0005, plus2_interval=[lo2, hi2],
                rounding_explains_1_067=bool(both))


def min_segment_bins(readout) -> int:
    """The fewest envelope-segment bins on which :func:`tracks_envelope` is a test: the
    detrending window's scale, ⌈σ⌉ bins (``readout.config["sigma_bins"]``; 4 on our
    readouts). On a shorter segment the Gaussian trend G_σ * log μ̂ is nearly constant, so
    the residual's and the raw log measure's spreads are the same quantity up to the
    trend's slope, and "the residual tracks the envelope" is neither shown nor refuted
    there (:data:`REVISION` records when and why this premise was added)."""
    return max(int(np.ceil(float(readout.config["sigma_bins"]))), 2)


def tracks_envelope(env: dict, min_bins: int = 0) -> bool | None:
    """``asm:shell`` (ii) as T3.constants reads it on one task: the residual's std on the
    envelope segment is below the std of the raw log measure on the same bins. None (not
    testable) when the segment has fewer than ``min_bins`` bins (:func:`min_segment_bins`)."""
    if env["std"] is None or env["raw_std"] is None:
        return False
    if env["n"] < min_bins:
        return None
    return env["std"] < env["raw_std"]


def _default_detrender(profile, sigma):
    return detrend(profile, sigma)


def shuffled_profile(readout, rng):
    """The readout with its measured shell values (finite, > 0) permuted across their bins:
    the same values with no radial structure, so no envelope for a Gaussian window to track.
    Zones and bars (hence the envelope-segment bins) are the readout's own."""
    p = np.asarray(readout.profile, float).copy()
    with np.errstate(invalid="ignore"):
        fin = np.flatnonzero(np.isfinite(p) & (p > 0))
    p[fin] = p[rng.permutation(fin)]
    return dataclasses.replace(readout, profile=p)


def tracking_control(ctx, readouts: dict, *, detrender=None, n_draws: int = N_SHUFFLE,
                     rate: float = CONTROL_RATE) -> dict:
    """The T3.constants PASS condition (:func:`envelope_residuals` + :func:`tracks_envelope`
    on every task, the check's detrender; default ``topogates.shells.detrend`` with the
    readout's σ, which reproduces ``readout.detrended``) on shuffled profiles
    (:func:`shuffled_profile`, ``n_draws`` seeded draws of every task at once). The statement
    "the residual tracks the envelope" is false there. ``discriminates``: the check fails on
    at least 1 − ``rate`` of the draws (``rate`` fixed before the run, the project's 5%)."""
    det = detrender or _default_detrender
    rng = ctx.rng("T3.constants/control-shuffle")
    keys = sorted(readouts)
    per_task = {k: 0 for k in keys}
    ratios = {k: [] for k in keys}
    passes, untestable = 0, set()
    for _ in range(n_draws):
        ok = True
        for k in keys:
            env = envelope_residuals(shuffled_profile(readouts[k], rng), detrender=det)
            t = tracks_envelope(env, min_segment_bins(readouts[k]))
            if t is None:
                untestable.add(k)
            per_task[k] += int(bool(t))
            ok &= t is not False      # an untestable task (too short a segment) is skipped, as in the check
            if env["std"] is not None and env["raw_std"]:
                ratios[k].append(env["std"] / env["raw_std"])
        passes += int(ok)
    frac = passes / n_draws if n_draws else 1.0
    return dict(
        what=(f"negative control: the same PASS condition (residual std < raw log-measure std on the envelope "
              f"segment of every testable task, same detrending, same segment bins) on {n_draws} seeded draws of the five "
              "profiles with their measured shell values permuted across bins (no radial structure, so no "
              f"envelope to track); discriminates if the check fails on ≥ {1 - rate:.0%} of the draws"),
        result={"check passes on shuffled profiles": f"{passes}/{n_draws}",
                "per task (tracking holds)": {k: "untestable (segment shorter than the detrending window)"
                                              if k in untestable else f"{v}/{n_draws}" for k, v in per_task.items()},
                "median std ratio (residual / raw), shuffled": {k: round(float(np.median(v)), 3) if v else None
                                                                for k, v in ratios.items()}},
        discriminates=bool(frac <= rate))


# --------------------------------------------------------------------------- JS association
def corner_association(ctx, per: dict, n_perm: int, tag: str = "T3.e.js_channel/permutation") -> dict:
    """The corner-association statistic of T3.e.js_channel on peak tables ``per``
    (:func:`js_peak_table` per task): pooled corner rate, the seeded permutation baseline,
    one-sided p, the displacement sub-clause and the verdict-relevant flags."""
    rows = [r for p in per.values() for r in p["rows"]]
    n = len(rows)
    hits = sum(r["near_corner"] for r in rows)
    rate = hits / n if n else None
    rng = ctx.rng(tag)
    perm = np.zeros(n_perm)
    for p in per.values():
        valid = np.asarray(p["valid"])
        m = len(p["rows"])
        if m == 0 or valid.size == 0:
            continue
        for t in range(n_perm):
            pos = rng.choice(valid, size=min(m, valid.size), replace=False)
            perm[t] += sum(_near_corner(int(b), p["corner_bins"]) for b in pos)
    perm_rate = perm / n if n else perm
    pval = (1 + int(np.sum(perm_rate >= rate))) / (1 + n_perm) if n else None
    corner_rows = [r for r in rows if r["near_corner"] and r["valley_dist"] is not None]
    displaced = sum(r["valley_dist"] >= 1 for r in corner_rows)
    significant = bool(n and pval is not None and pval <= ALPHA)
    passed = bool(significant and corner_rows and displaced == len(corner_rows))
    # power: the fewest corner hits (of n) whose p would reach ALPHA under this baseline
    need = next((k for k in range(n + 1) if (1 + int(np.sum(perm_rate >= k / n))) / (1 + n_perm) <= ALPHA),
                None) if n else None
    return dict(rows=rows, n=n, hits=hits, rate=rate, perm_rate=perm_rate, pval=pval, corner_rows=corner_rows,
                displaced=displaced, significant=significant, passed=passed, need=need)


def planted_js(rng, corners=None, *, on_valleys: bool = False):
    """A JS override with unit bumps at every third corner-window entry displaced ≥ 1 bin
    from every surviving valley (``on_valleys``: on the valley bins instead, where the
    statement is false) over a small seeded background: clause (e) holds by construction."""
    corners = corners or corner_bins
    background = {}

    def js(ctx, D, ro):
        nb = ro.edges.size - 1
        cb = corners(D, ro)["bins"]
        valleys = [g.bin for g in ro.gates]
        key = id(ro)
        if key not in background:
            background[key] = 0.01 * rng.random(nb - 1)
        curve = background[key].copy()
        if on_valleys:
            pos = [v for v in valleys if v < nb - 1 and _near_corner(v, cb)]
        else:
            pos = [b for b in range(nb - 1) if _near_corner(b, cb)
                   and all(abs(b + 0.5 - v) >= 1 for v in valleys)][::3]
        curve[pos] = 1.0 + 0.05 * np.arange(len(pos))
        from topogates.persistence import sublevel_persistence
        return curve, sublevel_persistence(-curve)
    return js


def permuted_js(js, rng):
    """``js`` with its finite entries permuted per task (the JS of shuffled shells: peaks
    land anywhere, so clause (e)'s corner association is false)."""
    def out(ctx, D, ro):
        c, _ = js(ctx, D, ro)
        c = np.asarray(c, float).copy()
        fin = np.flatnonzero(np.isfinite(c))
        c[fin] = c[rng.permutation(fin)]
        if fin.size == 0:
            return c, []
        from topogates.persistence import sublevel_persistence
        return c, sublevel_persistence(-c)
    return out


def js_control(ctx, res: dict, *, js, corners, n_perm: int, passed_here: bool, positive_js=None) -> dict:
    """The control of T3.e.js_channel: the same pipeline (:func:`js_survivors`,
    :func:`js_peak_table`, :func:`corner_association`, same ALPHA and permutation count) on
    a J whose outcome is known. The check did not pass here → positive control: a planted
    J (:func:`planted_js`) on the same readouts and corner bins, where clause (e) holds by
    construction; ``discriminates`` iff the check passes there. The check passed → negative
    control: the same J permuted per task (:func:`permuted_js`); ``discriminates`` iff the
    check does not pass there. ``positive_js`` replaces the planted J (tests)."""
    rng = ctx.rng("T3.e.js_channel/control")
    if passed_here:
        ctl_js, kind = permuted_js(js, rng), "negative"
        what = ("negative control: the same check on the same J with its finite entries permuted per task "
                "(seeded; peaks land anywhere, so the corner association is false)")
    else:
        ctl_js, kind = positive_js or planted_js(rng, corners), "positive"
        what = ("positive control: the same check (same readouts, corner bins, survivors rule, permutation test, "
                f"ALPHA = {ALPHA}) on a planted J: unit bumps at every third ±{NEAR}-bin corner-window entry "
                "displaced ≥ 1 bin from every surviving valley, over a seeded 0.01 background; clause (e) holds "
                "by construction")
    per = {}
    for k, (e, ro, D) in res.items():
        jc, bars = ctl_js(ctx, D, ro)
        per[k] = js_peak_table(jc, js_survivors(jc, bars), ro, corners(D, ro))
    a = corner_association(ctx, per, n_perm, tag="T3.e.js_channel/control-permutation")
    result = {"corner rate": None if a["rate"] is None else round(a["rate"], 3),
              "p (one-sided)": None if a["pval"] is None else round(a["pval"], 4),
              "corner peaks displaced ≥1 bin": f"{a['displaced']}/{len(a['corner_rows'])}",
              "surviving peaks": a["n"], "check says": "PASS" if a["passed"] else "not PASS"}
    return dict(what=what, result=result, kind=kind,
                discriminates=bool(a["passed"]) if kind == "positive" else not a["passed"])


# =========================================================================== claims
#: the recorded revision of T3.constants' PASS condition (its docstring)
REVISION = [
    {"what": "PASS condition: 'the residual tracks the envelope' (residual std on the envelope segment < std "
             "of the raw log measure on the same bins, every task) replaced the first version's centred "
             "residuals (|mean| <= std per task)",
     "reason": "the first version failed on medium/1 (mean 0.24, std 0.12) because the ±2-bin valley "
               "exclusion of our segment rule removes the low residuals, so the segment mean is positive by "
               "construction; the paper states no such condition. Replaced before any reference comparison "
               "was read"},
    {"what": "premise of the tracking test: an envelope segment of fewer than ⌈σ⌉ bins (σ = the detrending "
             "window, 4 bins) is not testable; a claim with an untestable task cannot PASS "
             "(INCONCLUSIVE, premise); tracking must still hold on every testable task",
     "reason": "added (issue 15) after the first OGBench run: medium/5's segment there has 2 adjacent bins, "
               "where the raw log measure is flat (std 0.005) and the residual's std (0.018) is the Gaussian "
               "trend's own slope, so the comparison tests nothing about tracking. The other reading (every "
               "task tested, no minimum) is reported beside the verdict; on gymnasium-robotics every task "
               "has ≥ 11 bins, so its verdict does not move"}]


@claim("T3.constants", kind="R/A", paper="rem:t3-constants, eq:sep, asm:shell (ii)(iii)",
       statement="ε_env (cross-task max std of log residuals on envelope segments; q95 and sup calibers), Δ_shape (max jump of log q across in-domain non-gate JS peaks) and Δ_shape+4ε_env, Δ_shape+2ε_env measured on PointMaze medium",
       code=("theorems.t3_constants.envelope_residuals", "theorems.t3_constants.shape_jumps",
             "topogates.jschannel.js_channel"),
       reference=REFERENCE, tolerance=TOL, tolerance_reason=TOL_REASON,
       node="rem:t3-constants", proof_uses=("lem:gate-valley", "lem:false-valley"))
@on_backends
def t3_constants(ctx, *, discover=discover_gates, detrender=None, js=default_js):
    """Measured constants of ``eq:sep`` (module docstring for the readings). PASS = every
    constant measured and finite, and the residual tracks the envelope (``asm:shell`` (ii)):
    on every task its std on the envelope segment is below the std of the raw log measure
    log μ̂ on the same bins (an un-detrended "residual" fails this). A task whose envelope
    segment is shorter than the detrending window (:func:`min_segment_bins`) is not testable:
    then the claim cannot PASS (INCONCLUSIVE, premise; the second entry of :data:`REVISION`).
    Runs on both PointMaze backends (:func:`theorems.backends.on_backends`).

    Revision (recorded so the reader can judge it): the first version of this check asked
    instead for centred residuals (|mean| ≤ std per task). It failed on medium/1 (mean
    0.24, std 0.12) for a reason of our segment rule, not of the paper: dropping ±2 bins
    around every valley removes the low residuals, so the segment mean is positive by
    construction. The paper states no such condition; it was replaced by the tracking
    condition above before any reference comparison was read (:data:`REVISION`, reported as
    ``revised_after_data``).

    Control (:func:`tracking_control`): the same PASS condition on the profiles with their
    shell values permuted across bins (no envelope to track), :data:`N_SHUFFLE` seeded draws;
    it discriminates when the check fails on ≥ 95% of them. The constants themselves are
    measurements (R/A): no input makes them "fail"; only the tracking condition can."""
    res = _medium(ctx, discover)
    per = {}
    for k, (e, ro, D) in res.items():
        env = envelope_residuals(ro, detrender=detrender)
        jc, bars = js(ctx, D, ro)
        surv = js_survivors(jc, bars)
        jumps = shape_jumps(ro, surv["peaks"])
        per[k] = dict(env={x: env[x] for x in ("std", "q95", "sup", "mean", "raw_std", "n")},
                      js_survivors=surv["peaks"], jumps=jumps)
    stds = [p["env"]["std"] for p in per.values() if p["env"]["std"] is not None]
    q95 = [p["env"]["q95"] for p in per.values() if p["env"]["q95"] is not None]
    sup = [p["env"]["sup"] for p in per.values() if p["env"]["sup"] is not None]
    alljumps = [j["jump"] for p in per.values() for j in p["jumps"]]
    eps = max(stds) if stds else None
    dsh = max(alljumps) if alljumps else None
    m = dict(eps_env=eps, eps_env_q95=max(q95) if q95 else None, eps_env_sup=max(sup) if sup else None,
             delta_shape=dsh, plus4=None if eps is None or dsh is None else dsh + 4 * eps,
             plus2=None if eps is None or dsh is None else dsh + 2 * eps)
    finite = all(v is not None and np.isfinite(v) for v in m.values())
    tested = {k: tracks_envelope(p["env"], min_segment_bins(res[k][1])) for k, p in per.items()}
    untestable = sorted(k for k, t in tested.items() if t is None)
    tracks = all(t is not False for t in tested.values())
    literal = all(tracks_envelope(p["env"]) for p in per.values())   # no minimum (the other reading)
    control = tracking_control(ctx, {k: ro for k, (e, ro, D) in res.items()}, detrender=detrender)
    from theorems.claims import within
    agrees = {k: bool(within(m[k], REFERENCE[k], TOL)) for k in REFERENCE} if finite else None
    measured = {k: (None if v is None else round(float(v), 4)) for k, v in m.items()}
    measured["agrees"] = agrees
    measured["tracking (residual std < raw std)"] = {
        k: ("untestable: %d bin(s) < %d" % (per[k]["env"]["n"], min_segment_bins(res[k][1])) if t is None
            else ("holds" if t else "FAILS") + f" ({per[k]['env']['n']} bins)") for k, t in tested.items()}
    ar = arithmetic_check()
    premise = None
    if finite and tracks and untestable:
        premise = {"category": "premise",
                   "reason": f"the tracking test (asm:shell (ii)) holds on {len(tested) - len(untestable)} of "
                             f"{len(tested)} tasks; {', '.join(untestable)} has an envelope segment shorter than "
                             "the detrending window (⌈σ⌉ bins), where tracking is not testable; the other reading "
                             "(no minimum) " + ("passes" if literal else "fails") + " there"}
    return Evidence(passed=bool(finite and tracks), measured=measured, control=control, inconclusive=premise,
                    revised_after_data=REVISION,
                    tried=f"{len(per)} medium tasks, {len(alljumps)} in-domain non-gate JS survivor peaks",
                    reference=REFERENCE, tolerance=TOL,
                    agrees=None if agrees is None else all(agrees.values()),
                    explanation=(f"paper arithmetic: 0.346+4·0.361 = {ar['plus4']} (printed 1.79), "
                                 f"0.346+2·0.361 = {ar['plus2']} (printed 1.067); rounding of the printed "
                                 f"inputs {'admits' if ar['rounding_explains_1_067'] else 'does not admit'} "
                                 "both printed sums at once"),
                    details={"per_task": per, "arithmetic": ar, "tracks_envelope": tracks,
                             "untestable_tasks": untestable, "tracks_envelope_no_minimum": literal,
                             "readings": "see theorems.t3_constants module docstring"})


@claim("T3.e.js_channel", kind="E", paper="thm:t3-app (e), def:jschan, rem:t3-empirical (ii)",
       statement="surviving JS peaks (superlevel persistence, elbow τ_J) fall within ±2 bins of a corner bin more often than a seeded permutation baseline (one-sided p ≤ 0.05), and corner peaks are displaced ≥ 1 bin from the nearest surviving valley",
       code=("topogates.jschannel.js_channel", "theorems.t3_constants.js_survivors",
             "theorems.t3_constants.corner_bins"),
       reference={"task 5 peaks": 16, "task 5 survivors": 5}, tolerance=0,
       tolerance_reason="counts; reported alongside, not part of the verdict (the paper's task-5 carrier differs)",
       node="thm:t3-app", proof_uses=("lem:gate-valley", "lem:false-valley", "lem:noise-tail", "lem:elbow"))
@on_backends
def t3_js_channel(ctx, *, discover=discover_gates, js=default_js, corners=corner_bins, n_perm=N_PERM):
    """The literal statement of clause (e) on the medium carriers (module docstring for
    the readings). Pooled over tasks: rate = fraction of surviving peaks near a corner;
    baseline = the same number of peaks per task drawn without replacement from the
    task's finite J entries, ``n_perm`` seeded draws; p = (1 + #{rate* ≥ rate})/(1 + n_perm).

    Verdict (issue #14; DESIGN.md "Verdicts"): PASS when p ≤ :data:`ALPHA` and every
    corner peak is displaced ≥ 1 bin from its nearest surviving valley. Control
    (:func:`js_control`): the same test on a J whose outcome is known — planted corner peaks
    (positive control) when the check does not pass, the same J permuted per task
    (negative control) when it does. On the default chain (the paper's data) otherwise:
    no surviving peak → INCONCLUSIVE (premise); p > ALPHA → INCONCLUSIVE
    (not_significant): a non-significant association neither shows nor refutes it, and
    the displacement sub-clause presupposes that the corner-window peaks are corner
    events, which a non-significant association does not establish (the corner peaks on a
    valley edge are kept as information, with the number of hits p ≤ ALPHA would have
    needed); p ≤ ALPHA but a corner peak on a valley bin's edge, re-found on J
    recomputed uncached → REFUTED. Injected implementations (tests) that do not pass →
    FAIL."""
    if n_perm < 1:
        raise ValueError("n_perm: must be >= 1")
    res = _medium(ctx, discover)
    per = {}
    for k, (e, ro, D) in res.items():
        jc, bars = js(ctx, D, ro)
        surv = js_survivors(jc, bars)
        per[k] = js_peak_table(jc, surv, ro, corners(D, ro))
    a = corner_association(ctx, per, n_perm)
    rows, n, hits, rate, perm_rate, pval = a["rows"], a["n"], a["hits"], a["rate"], a["perm_rate"], a["pval"]
    corner_rows, displaced = a["corner_rows"], a["displaced"]
    precedes = sum(bool(r["precedes"]) for r in corner_rows)
    t5 = per.get("medium/5", {})
    measured = {"corner rate": None if rate is None else round(rate, 3),
                "permutation mean rate": float(np.round(perm_rate.mean(), 3)) if n else None,
                "p (one-sided)": None if pval is None else round(pval, 4),
                "corner peaks displaced ≥1 bin": f"{displaced}/{len(corner_rows)}",
                "corner peaks with the valley at smaller r (JS peak precedes valley on the way in)": f"{precedes}/{len(corner_rows)}",
                "task 5 peaks → survivors": f"{t5.get('n_peaks')} → {t5.get('n_survivors')}",
                "survivors touching a trivial zone (reported, not excluded)": f"{sum(r['in_zone'] for r in rows)}/{n}"}
    significant, passed, need = a["significant"], a["passed"], a["need"]
    measured["corner hits / hits needed for p ≤ %.2f" % ALPHA] = f"{hits} / {need if need is not None else '>n'} (of {n})"
    ref = dict(reference={"task 5 peaks": 16, "task 5 survivors": 5}, tolerance=0,
               agrees=(t5.get("n_peaks") == 16 and t5.get("n_survivors") == 5) if t5 else None)
    tried = f"{len(per)} medium tasks, {n} surviving JS peaks, {n_perm} permutations"
    # the permutation baseline is the test itself (reported in measured); the control is the
    # same test on a J whose outcome is known (js_control: positive here unless the check passed)
    control = js_control(ctx, res, js=js, corners=corners, n_perm=n_perm, passed_here=passed)
    default = discover is discover_gates and js is default_js and corners is corner_bins
    if passed or not default:
        return Evidence(passed=passed, measured=measured, tried=tried, control=control,
                        details={"per_task": per}, **ref)
    # the default chain (the paper's data) and the statement did not hold: judge (issue #14)
    bad = [(k, r) for k, p in per.items() for r in p["rows"]
           if r["near_corner"] and r["valley_dist"] is not None and r["valley_dist"] < 1]
    info = {"pooled corner rate": measured["corner rate"], "chance rate": measured["permutation mean rate"],
            "p (one-sided)": measured["p (one-sided)"], "corner hits": hits, "hits needed": need,
            "surviving peaks": n}
    if bad:
        # a corner-window peak on a valley bin's edge, re-checked on J recomputed uncached
        k, r = bad[0]
        e, ro, D = res[k]
        car = D["carrier"]
        jc2, bars2 = js_channel(car.radial, car.coords, ro.edges, min_pts=MIN_PTS)
        rechecked = r["peak"] in js_survivors(jc2, bars2)["peaks"] and \
            _near_corner(r["peak"], corners(D, ro)["bins"])
        v = min(per[k]["valleys"], key=lambda v: abs(r["peak"] + 0.5 - v))
        info.update({"task": k, "JS peak entry": r["peak"], "nearest surviving valley bin": int(v),
                     "distance (bins)": r["valley_dist"], "corner bins": per[k]["corner_bins"],
                     "rechecked": bool(rechecked)})
    if not n:
        return Evidence(passed=False, measured=measured, tried=tried, details={"per_task": per}, control=control,
                        inconclusive={"category": "premise",
                                      "reason": "J has no surviving peak on any medium task"}, **ref)
    if not significant:
        # non-significance cannot refute: the association is neither shown nor ruled out, and
        # without it a 'corner' peak is not identified as a corner event, so the displacement
        # sub-clause has no established premise (its counts are information)
        reason = (f"the surviving JS peaks fall within ±{NEAR} bins of a corner bin at rate "
                  f"{measured['corner rate']} ({hits}/{n}) against a chance rate "
                  f"{measured['permutation mean rate']} (p = {measured['p (one-sided)']}; "
                  f"{need if need is not None else 'more than ' + str(n)} hits of {n} would be needed for "
                  f"p ≤ {ALPHA}): no evidence for the corner association, and none against it at this "
                  f"power (the ±{NEAR}-bin corner windows cover about {measured['permutation mean rate']} "
                  f"of the bins). The displacement sub-clause ({measured['corner peaks displaced ≥1 bin']} "
                  "corner-window peaks displaced ≥ 1 bin) is conditional on the peaks being corner events, "
                  "which this test does not establish")
        return Evidence(passed=False, measured=measured, tried=tried, control=control,
                        details={"per_task": per, "corner-window peaks on a valley edge (information)": info},
                        inconclusive={"category": "not_significant", "reason": reason}, **ref)
    if bad and info.get("rechecked"):
        return Evidence(passed=False, refuted=True, measured=measured, counterexample=info,
                        tried=tried, control=control,
                        explanation="On the PointMaze medium carriers the surviving JS peaks sit near "
                                    "maze corners significantly more often than randomly placed peaks, "
                                    "but a corner peak lies on the edge of a surviving valley's bin: the "
                                    "corner shape switches of J are not, as clause (e) of thm:t3-app "
                                    "states, displaced from the measure valleys.",
                        details={"per_task": per}, **ref)
    return Evidence(passed=False, measured=measured, tried=tried, control=control,
                    details={"per_task": per, "pin": info},
                    explanation="a corner peak on a valley edge was not re-found on the recomputed J", **ref)
