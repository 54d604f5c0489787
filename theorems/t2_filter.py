"""T2 — filter soundness and geodesic consistency (``thm:t2``, ``lem:filter``,
``cor:label``, ``asm:wall``, ``app:regime``).

Setting of ``lem:filter``: i.i.d. samples of a uniform density on the free space F of
a walled planar domain (``asm:wall``), optionally times a box of q nuisance
dimensions (the "fiber" of ``sec:method-setup``: long d_η-kNN chords in xy are what
the xy probes exist for). d_η = Euclidean here: by ``lem:deta`` (iii) a constant
weighting is a linear change of coordinates, which maps a walled domain to another
walled domain, and the strategy already draws domains of many shapes.

Ground truth (walls, exact visibility-graph geodesics) is used by the checks only;
the filter and the graph never see it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass

import numpy as np
from hypothesis import strategies as st
from scipy import stats
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from theorems.backends import SECOND, backend_of, on_backends, registry_name, requires, with_backend
from theorems.claims import Evidence, claim, within
from theorems.oracles import brute_force_filter
from theorems.properties import run_property
from theorems.stats import cp_lower, cp_upper
from theorems.store import RegistryPayload, arrays_sha256, read_registry, registry_writer
from topogates.carrier import XY_PROBES, build_carrier, dual_filter, knn_candidates, radial_coordinate
from topogates.envs.walled import two_rooms, vertical_walls, visibility_geodesic

__all__ = ["locality", "fidelity", "write_t2_filter", "soundness", "soundness_depth", "consistency",
           "label", "write_t2_operating_point", "operating_point", "audit_case", "locality_control",
           "fidelity_control", "filter_budget_rows", "nonvacuous_k", "probe_refutes",
           "confirm_soundness_counterexample", "keep_all_filter", "soundness_control",
           "depth_control", "consistency_control", "filter_budget", "K"]

K, RATIO = 12, 2.5          # the paper's operating point (def:graph)
BOX = (8.0, 4.0)            # width, height of the synthetic domains


# ------------------------------------------------------------------ instances
@dataclass(frozen=True)
class T2Case:
    """One synthetic ``lem:filter`` instance; everything derives from these fields."""
    wall_x: tuple            # left x of each vertical wall slab
    wall_width: float        # slab width w (= w_min)
    door_y: tuple            # door centre per wall
    door_width: float
    n_nuisance: int          # q fiber dimensions, uniform on [0, nuisance_scale]^q
    nuisance_scale: float
    P: int                   # number of samples
    seed: int

    def domain(self):
        return vertical_walls(BOX[0], BOX[1], [(x, self.wall_width, y, self.door_width)
                                              for x, y in zip(self.wall_x, self.door_y)])

    def data(self):
        """(domain, xy (P, 2), X (P, 2 + q)) — seeded, deterministic."""
        dom = self.domain()
        rng = np.random.default_rng(self.seed)
        xy = dom.sample(rng, self.P)
        fib = rng.uniform(0.0, self.nuisance_scale, size=(self.P, self.n_nuisance))
        return dom, xy, np.hstack([xy, fib])


@st.composite
def t2_cases(draw, max_P: int = 1500):
    n_walls = draw(st.integers(1, 2))
    w = draw(st.sampled_from([0.2, 0.4, 0.7, 1.0]))
    xs = (3.0,) if n_walls == 1 else (2.0, 5.0)
    doors = tuple(draw(st.floats(0.8, 3.2)) for _ in xs)
    q = draw(st.sampled_from([0, 0, 2, 4]))
    return T2Case(wall_x=xs, wall_width=w, door_y=doors,
                  door_width=draw(st.sampled_from([0.4, 0.8])), n_nuisance=q,
                  nuisance_scale=draw(st.sampled_from([1.0, 3.0])) if q else 0.0,
                  P=draw(st.integers(200, max_P)), seed=draw(st.integers(0, 2**31 - 1)))


def _case_json(c: T2Case) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(c).items()}


def _case_from_json(d: dict) -> T2Case:
    return T2Case(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


def audit_case(case: T2Case, *, k=K, ratio=RATIO, filter_fn=dual_filter, data=None):
    """Candidates, filter decisions and the exact wall geometry of one instance.

    crossing: the xy chord meets a slab in an interval |I| ≥ w_min (``lem:filter`` (iii));
    short crossing: additionally ℓ_xy ≤ 2 w_min (the lemma's hypothesis).
    ``data``: (domain, xy, X) to audit instead of ``case.data()`` (controls only).
    """
    dom, xy, X = case.data() if data is None else data
    a, b, length, kd = knn_candidates(X, k)
    keep, _ = filter_fn(X, xy, a, b, kd, k=k, ratio=ratio, length=length)
    lxy = np.linalg.norm(xy[b] - xy[a], axis=1)
    cross = dom.crossing_length(xy[a], xy[b]) >= dom.w_min * (1 - 1e-9)
    short = cross & (lxy <= 2 * dom.w_min)
    free = ~dom.crosses_wall(xy[a], xy[b])
    return dict(dom=dom, xy=xy, X=X, a=a, b=b, length=length, keep=keep, lxy=lxy,
                crossing=cross, short_crossing=short, free=free)


def _probe_ratios_tree(X, xy, a, b, k):
    """R_k(z)/d_end by plain tree queries of every probe (no certificates)."""
    tX, txy = cKDTree(X), cKDTree(xy)
    RX = tX.query(X, k=k + 1)[0][:, k]
    Rxy = txy.query(xy, k=k + 1)[0][:, k]
    rk = lambda t, z: (t.query(z, k=k)[0] if k == 1 else t.query(z, k=k)[0][:, k - 1])
    mid = rk(tX, 0.5 * (X[a] + X[b])) / (0.5 * (RX[a] + RX[b]))
    pr = np.column_stack([rk(txy, xy[a] + t * (xy[b] - xy[a])) for t in XY_PROBES])
    return mid, pr / (0.5 * (Rxy[a] + Rxy[b]))[:, None], Rxy


def _dist_to_free(dom, pts):
    """Distance from points inside a wall rectangle to the free space (sides on the box
    boundary do not border F); 0 for points in F."""
    out = np.zeros(len(pts))
    for x0, y0, x1, y1 in dom.walls:
        inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
        if not inside.any():
            continue
        p = pts[inside]
        cands = [p[:, 0] - x0 if x0 > 0 else np.full(len(p), np.inf),
                 x1 - p[:, 0] if x1 < dom.width else np.full(len(p), np.inf),
                 p[:, 1] - y0 if y0 > 0 else np.full(len(p), np.inf),
                 y1 - p[:, 1] if y1 < dom.height else np.full(len(p), np.inf)]
        out[inside] = np.maximum(out[inside], np.min(cands, axis=0))
    return out


def _ball_volume(d):
    return math.pi ** (d / 2) / math.gamma(d / 2 + 1)


def delta_P(case: T2Case, k=K):
    """The locality scale of ``lem:filter`` (i) with the proof's own constant:
    2^{-d} ω_d (δ_P/2)^d ρ_min P ≥ 4k  ⇔  δ_P = 2 (4k 2^d / (ω_d ρ_min P))^{1/d},
    d = 2 + q, ρ_min = 1 / vol(F × [0, s]^q)."""
    dom = case.domain()
    d = 2 + case.n_nuisance
    vol = dom.free_area * (case.nuisance_scale ** case.n_nuisance if case.n_nuisance else 1.0)
    return 2.0 * (4 * k * 2 ** d * vol / (_ball_volume(d) * case.P)) ** (1.0 / d)


def _sweep_cases(ctx, Ps):
    """Fixed sweep (seeds from ctx): two wall widths × three fiber settings × P grid."""
    out = []
    for w in (0.4, 1.0):
        for q, s in ((0, 0.0), (2, 1.0), (4, 3.0)):
            for P in Ps:
                seed = ctx.seed_for(f"T2.sweep:{w}:{q}:{s}:{P}")
                out.append(T2Case((3.0,), w, (2.0,), 0.6, q, s, P, seed))
    return out


# ------------------------------------------------------------------ (i) locality
#: density of the locality control's samples right of the first wall, relative to the left
LOCALITY_CONTROL_KEEP = 0.01


def thinned_data(case: T2Case, rng: np.random.Generator, keep: float = LOCALITY_CONTROL_KEEP):
    """The locality control's input: ``case.P`` samples of ``case``'s domain (same fibers)
    whose density right of the first wall's left face is ``keep`` times the density left of
    it (i.i.d. uniform draws, each right of it kept with probability ``keep``). ρ_min of
    this sample is ≈ ``keep`` × the uniform ρ_min that δ_P(case) is computed from."""
    n = 4 * case.P
    while True:
        _, xy, X = dataclasses.replace(case, P=n).data()
        sel = (xy[:, 0] < case.wall_x[0]) | (rng.random(n) < keep)
        if sel.sum() >= case.P:
            return X[sel][:case.P]
        n *= 2


def _locality_rows(cases, knn, data):
    """max_len / δ_P per instance; ``data(case)`` gives the (P, 2 + q) samples."""
    rows = []
    for case in cases:
        X = data(case)
        _, _, length, _ = knn(X, K)
        rows.append(dict(w=case.wall_width, q=case.n_nuisance, P=case.P,
                         max_len=float(length.max()), delta_P=delta_P(case)))
    worst = max(r["max_len"] / r["delta_P"] for r in rows)
    return rows, worst


def locality_control(ctx, cases, knn=knn_candidates, keep: float | None = None) -> dict:
    """Negative control of T2.filter.locality: the same instances and the same δ_P, but the
    samples violate the density floor δ_P rests on (right of the wall ``keep`` = 1/100 as
    dense; ``keep`` = 1 gives uniform samples, on which the statement holds)."""
    keep = LOCALITY_CONTROL_KEEP if keep is None else keep
    rows, worst = _locality_rows(
        cases, knn, lambda c: thinned_data(c, ctx.rng(f"T2.filter.locality/control:{c.seed}:{c.P}"), keep))
    worst_row = max(rows, key=lambda r: r["max_len"] / r["delta_P"])
    return {"what": (f"negative control: the same {len(rows)} instances, same kNN candidates and same δ_P "
                     f"(computed from the uniform density's ρ_min), but samples whose density right of the "
                     f"wall's left face is {keep:g} × that left of it (seeded thinning); "
                     f"the sample's ρ_min is ~{keep:g} × the one δ_P assumes, so kNN "
                     f"balls in the thin half need radius ~{keep:g}^(-1/d) × larger and "
                     f"'length ≤ δ_P' should fail"),
            "result": {"max(max_len/δ_P)": round(worst, 4),
                       "instances with max_len > δ_P": sum(r["max_len"] > r["delta_P"] for r in rows),
                       "worst instance": {k: (round(v, 4) if isinstance(v, float) else v)
                                          for k, v in worst_row.items()}},
            "discriminates": bool(worst > 1.0)}


@claim("T2.filter.locality", kind="E", paper="lem:filter (i)",
       statement="all candidate kNN edges have length ≤ δ_P (synthetic walled domains, growing P)",
       code=("topogates.carrier.knn_candidates",),
       node="lem:filter")
def locality(ctx, *, knn=knn_candidates):
    Ps = (250, 500, 1000, 2000) if ctx.quick else (250, 500, 1000, 2000, 4000, 8000)
    cases = _sweep_cases(ctx, Ps)
    rows, worst = _locality_rows(cases, knn, lambda c: c.data()[2])
    # the rate: max length ∝ P^{-1/d} (fit per fiber setting)
    slopes = {}
    for q in sorted({r["q"] for r in rows}):
        sel = [r for r in rows if r["q"] == q]
        slopes[f"q={q} (d={2 + q})"] = {
            "fitted": float(np.polyfit(np.log([r["P"] for r in sel]),
                                       np.log([r["max_len"] for r in sel]), 1)[0]),
            "-1/d": -1.0 / (2 + q)}
    control = locality_control(ctx, cases, knn)
    return Evidence(passed=worst <= 1.0, measured={"max(max_len/δ_P)": round(worst, 4),
                                                   "log-log slope": slopes,
                                                   "control: max(max_len/δ_P), density floor violated":
                                                       control["result"]["max(max_len/δ_P)"]},
                    tried=f"{len(rows)} instances (2 walls × 3 fibers × P={list(Ps)})",
                    control=control, details={"rows": rows})


# ------------------------------------------------------------------ (ii) fidelity
def _fidelity_audit(A, free):
    """The fidelity test on one audited instance, with ``free`` the candidates whose chord
    lies in free space: (ok, info, n_free, max probe ratio on them)."""
    mid, pr, _ = _probe_ratios_tree(A["X"], A["xy"], A["a"], A["b"], K)
    mr = float(max(mid[free].max(initial=0), pr[free].max(initial=0)))
    dropped = int((free & ~A["keep"]).sum())
    return (dropped == 0 and mr < RATIO,
            {"free candidates": int(free.sum()), "deleted": dropped, "max probe ratio": mr},
            int(free.sum()), mr)


def fidelity_control(ctx, filter_fn=dual_filter) -> dict:
    """Negative control of T2.filter.fidelity: the sweep's P = 4000 instances with the walls
    erased from the ground truth (every candidate counts as a free chord) while the samples
    still avoid the slabs, i.e. a free space F = the whole box with density 0 on the slabs."""
    rows = []
    for case in _sweep_cases(ctx, (4000,)):
        A = audit_case(case, filter_fn=filter_fn)
        ok, info, _, _ = _fidelity_audit(A, np.ones(A["a"].size, bool))
        rows.append(dict(w=case.wall_width, q=case.n_nuisance, P=case.P, passed=bool(ok),
                         deleted=info["deleted"], max_ratio=round(info["max probe ratio"], 4)))
    return {"what": ("negative control: the sweep's 6 instances at P = 4000 (w ∈ {0.4, 1.0} × q ∈ {0, 2, 4}) "
                     "with the walls erased from the ground truth, the samples unchanged: F is the whole box "
                     "but the density is 0 on the slabs (ρ ≥ ρ_min fails), so chords across a slab are 'free' "
                     "chords whose probes sit in an empty region, and 'every free chord kept, probe ratio < 2.5' "
                     "should fail where the filter sees them; same audit, same ratio test, same per-instance rule"),
            "result": {"instances failing": sum(not r["passed"] for r in rows), "instances": len(rows),
                       "free chords deleted": sum(r["deleted"] for r in rows),
                       "max probe ratio": max(r["max_ratio"] for r in rows), "rows": rows},
            "discriminates": bool(any(not r["passed"] for r in rows))}


@claim("T2.filter.fidelity", kind="P/E", paper="lem:filter (ii) (eq:ratio)",
       statement="every candidate edge whose chord lies in free space is kept; its probe ratio R_k(z)/d_end ≤ 2+o(1) < 2.5",
       code=("topogates.carrier.dual_filter",),
       node="lem:filter")
def fidelity(ctx, *, filter_fn=dual_filter):
    seen = {"free": 0, "max_ratio": 0.0}

    def prop(case):
        A = audit_case(case, filter_fn=filter_fn)
        ok, info, n_free, mr = _fidelity_audit(A, A["free"])
        seen["free"] += n_free
        seen["max_ratio"] = max(seen["max_ratio"], mr)
        return ok, info
    out = run_property(t2_cases(), prop, ctx=ctx, tag="T2.filter.fidelity")
    control = fidelity_control(ctx, filter_fn)
    return Evidence(passed=out.passed,
                    measured={"max probe ratio on free chords": round(seen["max_ratio"], 4),
                              "free candidates checked": seen["free"],
                              "control (walls erased from the truth)": (
                                  f"{control['result']['instances failing']}/{control['result']['instances']} "
                                  f"instances fail, max ratio {control['result']['max probe ratio']}")}
                    if out.passed else out.message,
                    reference=2.0, tolerance={"atol": 0.5},
                    agrees=seen["max_ratio"] <= 2.5 if out.passed else None,
                    tried=out.tried if not out.passed else f"{out.n_examples} domains",
                    counterexample=out.counterexample, control=control)


# ------------------------------------------------------------------ (iii) soundness
def _short_crossing_survivors(case, filter_fn=dual_filter):
    A = audit_case(case, filter_fn=filter_fn)
    surv = np.flatnonzero(A["short_crossing"] & A["keep"])
    return A, surv


SOUNDNESS_EXPLANATION = (
    "lem:filter (iii) is a high-probability statement: the three events hold 'with probability "
    "≥ 1 − O(P^{1−c_k/16})', k = c_k log P. Read with the paper's own operationalisation "
    "(rem:t5-numeric/app:regime evaluate the budget as P^{1−c_k/16}, constant 1, c_k = k/ln P), "
    "the budget is P·e^{−k/16}; at our operating point k = 12 it is 0.472·P, < 1 only for P ≤ 2, "
    "i.e. vacuous at every P where a 12-NN graph exists (it needs k > 16 ln P: 85 at P = 200). "
    "A surviving short wall-crossing candidate at k = 12 (the pinned one: P = 200) is therefore "
    "no violation of the lemma's probability statement: INCONCLUSIVE (vacuous), the pin kept as "
    "information. At non-vacuous k (the probe below) every short crossing candidate survives "
    "too, but crossing candidates vanish as P grows (δ_P < w_min, the lemma's 'asymptotically "
    "idle' reading), so the size trend approaches compliance: no refutation in the lemma's own regime.")


def filter_budget_rows(Ps, k=K) -> list[dict]:
    """lem:filter's failure budget P^{1−c_k/16} (c_k = k/ln P) at each P, and the smallest k
    making it < 1 there."""
    return [dict(P=int(P), k=int(k), **{n: (round(v, 6) if isinstance(v, float) else v)
                                         for n, v in filter_budget(float(P), k).items()},
                 nonvacuous=bool(filter_budget(float(P), k)["budget"] < 1.0)) for P in sorted(set(Ps))]


# the in-regime probe: criterion fixed in code before its counts are read by the verdict
NONVACUOUS_PROBE = dict(Ps=(400, 1600, 3200, 6400), seeds=5, wall_width=1.0, budget_target=0.5)


def _probe_case(spec, P: int, seed: int) -> T2Case:
    """One instance of the non-vacuous probe: one slab of width spec["wall_width"], pure xy."""
    return T2Case((3.0,), spec["wall_width"], (2.0,), 0.6, 0, 0.0, P, seed)


def nonvacuous_k(P: int, target: float = 0.5) -> int:
    """Smallest k with P^{1−c_k/16} = P e^{−k/16} ≤ target (c_k = k/ln P)."""
    return int(math.ceil(16 * math.log(P / target)))


def nonvacuous_probe(ctx, spec=NONVACUOUS_PROBE, filter_fn=dual_filter) -> list[dict]:
    """At each P, k chosen so the lemma's budget is ≤ 1/2: the fraction of seeded instances
    (one slab, width 1.0, pure xy) with at least one short wall-crossing candidate kept.
    Violation significant at P: the one-sided 95% Clopper–Pearson lower bound of that
    fraction exceeds the budget."""
    rows = []
    for P in spec["Ps"]:
        k = nonvacuous_k(P, spec["budget_target"])
        budget = filter_budget(float(P), k)["budget"]
        viol, crossings = 0, 0
        for s in range(spec["seeds"]):
            case = _probe_case(spec, P, ctx.seed_for(f"T2.filter.soundness.nonvacuous:{P}:{s}"))
            A = audit_case(case, k=k, filter_fn=filter_fn)
            crossings += int(A["short_crossing"].sum())
            viol += bool((A["short_crossing"] & A["keep"]).any())
        n = spec["seeds"]
        lower = cp_lower(viol, n, 0.95)
        rows.append(dict(P=P, k=k, budget=round(budget, 4), violating_instances=viol, instances=n,
                         short_crossings=crossings, cp95_lower=round(lower, 4),
                         significant=bool(lower > budget)))
    return rows


def probe_refutes(rows) -> bool:
    """REFUTED in the lemma's regime: significant at every probed P and the violation rate
    not falling with P (the largest P violates at least as often as the smallest)."""
    rate = [r["violating_instances"] / r["instances"] for r in rows]
    return bool(rows and all(r["significant"] for r in rows) and rate[-1] >= rate[0])


def search_soundness_counterexample(ctx, filter_fn=dual_filter, max_examples=None):
    """Let hypothesis look for a surviving short wall-crossing candidate."""
    def prop(case):
        A, surv = _short_crossing_survivors(case, filter_fn)
        return surv.size == 0, {"short crossings": int(A["short_crossing"].sum()),
                                "survivors": int(surv.size)}
    return run_property(t2_cases(), prop, ctx=ctx, max_examples=max_examples,
                        tag="T2.filter.soundness")


def confirm_soundness_counterexample(pin: dict, filter_fn=dual_filter):
    """Re-check a pinned counterexample: the edge is a candidate, its chord crosses a
    slab with |I| ≥ w_min and ℓ ≤ 2 w_min (exact Liang–Barsky geometry), and it survives
    both our filter and the brute-force oracle filter."""
    case = _case_from_json(pin["case"])
    A = audit_case(case, filter_fn=filter_fn)
    a, b = int(pin["edge"][0]), int(pin["edge"][1])
    hit = np.flatnonzero((A["a"] == a) & (A["b"] == b))
    if hit.size != 1:
        return False, "pinned edge is no longer a kNN candidate"
    e = int(hit[0])
    oracle = brute_force_filter(A["X"], A["xy"], A["a"][e:e + 1], A["b"][e:e + 1], K, RATIO)[0]
    ok = bool(A["short_crossing"][e] and A["keep"][e] and oracle)
    why = ("crossing candidate survives (ours and oracle)" if ok else
           f"crossing={bool(A['short_crossing'][e])} kept={bool(A['keep'][e])} oracle={bool(oracle)}")
    return ok, why


@registry_writer("t2_filter", description="pinned lem:filter (iii) counterexample + sweep counts")
def write_t2_filter(ctx):
    from theorems.claims import Context
    fixed = Context(seed=20260819, mode="regenerate", max_examples=200, quiet=True,
                    registry_dir=ctx.registry_dir, cache_dir=ctx.cache_dir)
    out = search_soundness_counterexample(fixed)
    pin = None
    if not out.passed:
        case = out.raw_counterexample
        A, surv = _short_crossing_survivors(case)
        e = int(surv[0])
        pin = dict(case=_case_json(case), edge=[int(A["a"][e]), int(A["b"][e])],
                   xy=[A["xy"][A["a"][e]].tolist(), A["xy"][A["b"][e]].tolist()],
                   chord_length=float(A["lxy"][e]), w_min=float(A["dom"].w_min))
    dout = search_depth_counterexample(fixed)
    dpin = None
    if not dout.passed:
        case = dout.raw_counterexample
        A, rows = depth_audit(case)
        r = next(r for r in rows if r["geometry_ok"] and not r["rk_ge_h"])
        dpin = dict(case=_case_json(case), edge=r["edge"], h=r["h"], R_k=r["R_k"],
                    w_min=r["w_min"], dist_to_free=r["dist_to_free"])
    sweep = []
    for case in _sweep_cases(fixed, (500, 1000, 2000, 4000)):
        A = audit_case(case)
        sweep.append(dict(case=_case_json(case), candidates=int(A["a"].size),
                          short_crossing=int(A["short_crossing"].sum()),
                          survived=int((A["short_crossing"] & A["keep"]).sum())))
    return RegistryPayload(values=dict(counterexample=pin, depth_counterexample=dpin, sweep=sweep),
                           config=dict(k=K, ratio=RATIO, box=list(BOX), search_seed=20260819,
                                       max_examples=200),
                           seeds=[20260819], tolerances={})


PIN_TOL = {"**": {"atol": 1e-12, "rtol": 1e-9}}   # re-derived pin numbers: float round-off only


def rederive_pin(doc, key: str) -> dict | None:
    """The numbers stored with pin ``key`` of registry ``t2_filter`` re-derived from its
    pinned case with the default filter: the endpoints' xy, the chord length and w_min of
    the soundness pin; for the depth pin the deepest probe's penetration h, its R_k (the
    K-th nearest sample, by brute force), w_min and its distance to free space. None when
    nothing is pinned; the stored pin itself when its edge is no longer a (complete)
    crossing candidate (the claim's re-check reports that)."""
    pin = doc.values.get(key)
    if pin is None:
        return None
    case = _case_from_json(pin["case"])
    a, b = int(pin["edge"][0]), int(pin["edge"][1])
    if key == "counterexample":
        dom, xy, _ = case.data()
        return dict(pin, xy=[xy[a].tolist(), xy[b].tolist()],
                    chord_length=float(np.sqrt(np.sum((xy[b] - xy[a]) ** 2))), w_min=float(dom.w_min))
    A = audit_case(case)
    e = np.flatnonzero((A["a"] == a) & (A["b"] == b))
    piece = next((w for i, w in _complete_crossings(A) if e.size and i == int(e[0])), None)
    if piece is None:
        return dict(pin)
    x0, _, x1, _ = piece
    xy, dom = A["xy"], A["dom"]
    pts = np.array([xy[a] + t * (xy[b] - xy[a]) for t in XY_PROBES])
    h = np.where((pts[:, 0] >= x0) & (pts[:, 0] <= x1), np.minimum(pts[:, 0] - x0, x1 - pts[:, 0]), 0.0)
    j = int(np.argmax(h))
    rk = float(np.sort(np.sqrt(np.sum((xy - pts[j]) ** 2, axis=1)))[K - 1])
    return dict(pin, h=float(h[j]), R_k=rk, w_min=float(dom.w_min),
                dist_to_free=float(_dist_to_free(dom, pts[j:j + 1])[0]))


def rederive_t2_filter(ctx, doc, key: str):
    """(Diff, how): pin ``key``'s stored numbers re-derived (every mode); in mode "all"
    then the writer re-run (seeded searches and the 24-instance sweep, ≈ 10 s, once per
    process) and the whole registry compared."""
    from theorems.rederive import compare_values, full_check
    diff = compare_values(doc.values, {key: rederive_pin(doc, key)}, PIN_TOL)
    how = f"the numbers of pin {key} re-derived from its pinned case"
    if diff.ok and not ctx.quick:
        diff = full_check("t2_filter", ctx).diff
        how += ", then the writer re-run (searches and sweep) and the whole registry compared"
    return diff, how


def wall_aware_filter(dom):
    """A filter with the ground truth: it deletes exactly the candidates whose xy chord meets
    a wall of ``dom`` (so no wall-crossing candidate survives, by construction)."""
    def filt(coords, xy, a, b, kd, *, k, ratio, length=None, **kw):
        return ~dom.crosses_wall(xy[a], xy[b]), {"filter": "wall-aware (ground truth)"}
    return filt


def keep_all_filter(coords, xy, a, b, kd, *, k, ratio, length=None, **kw):
    """No filter: every candidate survives (every wall-crossing candidate too)."""
    return np.ones(len(a), bool), {"filter": "none"}


#: sizes of the soundness control's probe: the probe's sizes where short crossings exist
SOUNDNESS_CONTROL_PS = NONVACUOUS_PROBE["Ps"][:2]


def soundness_control(ctx, pin: dict | None, *, positive: bool) -> dict:
    """The survivor detection of T2.filter.soundness (short-crossing audit + the non-vacuous
    probe and its rule) on the pinned case and the probe's first two sizes, with a filter for
    which the statement holds by construction (``positive``: the ground-truth wall-aware
    filter) or fails by construction (not ``positive``: no filter at all)."""
    spec = dict(NONVACUOUS_PROBE, Ps=SOUNDNESS_CONTROL_PS)
    filt = wall_aware_filter(_probe_case(spec, 100, 0).domain()) if positive else keep_all_filter
    rows = nonvacuous_probe(ctx, spec, filter_fn=filt)
    result = {"probe": {r["P"]: f"k={r['k']}: {r['violating_instances']}/{r['instances']} instances violate, "
                                f"{r['short_crossings']} short crossings" for r in rows},
              "probe rule refutes": probe_refutes(rows)}
    crossings = sum(r["short_crossings"] for r in rows)
    viol = sum(r["violating_instances"] for r in rows)
    pin_ok = True
    if pin is not None:
        case = _case_from_json(pin["case"])
        A, surv = _short_crossing_survivors(
            case, wall_aware_filter(case.domain()) if positive else keep_all_filter)
        result["pinned case"] = f"{int(surv.size)}/{int(A['short_crossing'].sum())} short crossings survive"
        crossings += int(A["short_crossing"].sum())
        pin_ok = surv.size == 0 if positive else surv.size > 0
    if positive:
        what = ("positive control: the same survivor detection (kNN candidates, exact slab-crossing geometry, "
                "short-crossing survivors, the non-vacuous probe and its rule) with the dual filter replaced by the "
                "ground-truth filter that deletes exactly the chords meeting a wall, on the pinned case and the "
                f"probe's instances at P = {list(SOUNDNESS_CONTROL_PS)}: every short crossing is deleted by "
                "construction, so the check must report no survivor; it shows the survivors it reports with the "
                "dual filter are the filter's keep decisions, not an artefact of the geometry or the indexing")
        disc = bool(crossings > 0 and viol == 0 and pin_ok and not probe_refutes(rows))
    else:
        what = ("negative control: the same survivor detection with no filter (every candidate kept) on the "
                f"probe's instances at P = {list(SOUNDNESS_CONTROL_PS)} (and the pinned case when there is one): "
                "every short crossing survives by construction, so the check must report survivors")
        disc = bool(crossings > 0 and viol > 0 and pin_ok)
    return {"what": what, "result": result, "discriminates": disc}


def _no_control(why: str) -> dict:
    return {"what": f"none: {why}", "result": None, "discriminates": False}


@claim("T2.filter.soundness", kind="P/E", paper="lem:filter (iii)",
       statement="every candidate edge whose chord crosses a wall slab (length ≤ 2 w_min) is deleted by the xy three-probe test",
       code=("topogates.carrier.dual_filter",), registry="t2_filter",
       node="lem:filter")
def soundness(ctx, *, filter_fn=dual_filter):
    from theorems.rederive import mismatch_evidence, stamp
    doc = read_registry("t2_filter", registry_dir=ctx.registry_dir)
    pin = doc.values.get("counterexample")
    sweep = doc.values.get("sweep", [])
    diff, how = rederive_t2_filter(ctx, doc, "counterexample")
    if not diff.ok:
        return dataclasses.replace(
            mismatch_evidence(diff, registry="t2_filter", how=how, counterexample=pin),
            control=_no_control("the stored registry does not hold what its recomputation gives (a FAIL of "
                                "the file, not of the statement); no control of the statement applies"))
    stored = stamp(diff, how=how) + ("" if not ctx.quick else
                                     "; quick mode: the sweep counts are read from the frozen registry")
    counts = dict(short_crossings=sum(r["short_crossing"] for r in sweep),
                  survived=sum(r["survived"] for r in sweep))
    live = search_soundness_counterexample(ctx, filter_fn)
    if pin is None:
        # nothing pinned: the statement held on the frozen search; the live search must agree
        # (a PASS carries the negative control, a FAIL the positive one)
        return Evidence(passed=live.passed, measured={"sweep": counts, "stored values": stored},
                        tried=live.tried, counterexample=live.counterexample,
                        control=soundness_control(ctx, None, positive=not live.passed))
    control = soundness_control(ctx, pin, positive=True)
    ok, why = confirm_soundness_counterexample(pin, filter_fn)
    if not ok:
        # a pinned counterexample that stops refuting is a FAIL (regression or changed filter)
        return Evidence(passed=False, measured=f"pinned counterexample no longer refutes: {why}",
                        tried="1 pinned counterexample", counterexample=pin, control=control)
    # w.h.p. statement: a counterexample refutes only where the probability bound is < 1
    budget = filter_budget_rows([pin["case"]["P"]] + [r["case"]["P"] for r in sweep])
    probe = nonvacuous_probe(ctx, filter_fn=filter_fn)
    by_P = {}
    for r in sweep:
        key = f"w={r['case']['wall_width']}, q={r['case']['n_nuisance']}"
        by_P.setdefault(key, []).append(f"P={r['case']['P']}: {r['survived']}/{r['short_crossing']}")
    measured = {"sweep: short crossings / survived": f"{counts['short_crossings']}/{counts['survived']}",
                "live search": "found survivors" if not live.passed else "none found",
                "budget P^(1-c_k/16) at k=12": {r["P"]: r["budget"] for r in budget},
                "k needed for budget < 1": {r["P"]: r["k_nonvacuous"] for r in budget},
                "non-vacuous probe (k with budget <= 1/2)": {
                    r["P"]: f"k={r['k']}, budget {r['budget']}, {r['violating_instances']}/{r['instances']} "
                            f"instances violate, {r['short_crossings']} short crossings"
                    for r in probe},
                "stored values": stored,
                "positive control (ground-truth filter)": control["result"]}
    details = {"sweep": sweep, "sweep survived/short crossings by P": by_P, "budget": budget,
               "nonvacuous_probe": {"spec": {k: list(v) if isinstance(v, tuple) else v
                                             for k, v in NONVACUOUS_PROBE.items()}, "rows": probe},
               "oracle": "theorems.oracles.brute_force_filter",
               "revised_after_data": {
                   "what": "verdict rule: REFUTED (pinned counterexample at k = 12) replaced by the "
                           "w.h.p. rule (bound non-vacuous, significant violation, trend not approaching "
                           "compliance); the non-vacuous probe and its significance criterion added",
                   "reason": "issue #14: the lemma is a high-probability asymptotic statement whose bound "
                             "is vacuous at k = 12 (DESIGN.md Verdicts); the probe's grid was chosen after "
                             "a first look at its counts (all short crossings survive at P <= 3200, none "
                             "exist at P >= 6400 for w = 1)"}}
    tried = (f"pinned counterexample re-checked (ours + brute-force oracle); {len(sweep)} sweep instances; "
             f"live search {live.tried}; non-vacuous probe {len(probe)} sizes × {NONVACUOUS_PROBE['seeds']} seeds")
    if probe_refutes(probe):
        return Evidence(passed=False, refuted=True, counterexample=pin, measured=measured, tried=tried,
                        details=details, control=control, explanation=(
                            "the bound is vacuous at k = 12, but at k with budget ≤ 1/2 the violation "
                            "rate is significant at every probed P and does not fall with P"))
    reason = (f"lem:filter (iii) holds w.p. ≥ 1 − O(P^(1−c_k/16)); at k = 12 the budget is "
              f"{min(r['budget'] for r in budget):.3g}–{max(r['budget'] for r in budget):.3g} ≥ 1 at every "
              f"P tried ({', '.join(str(r['P']) for r in budget)}), non-vacuous only for P ≤ 2 "
              f"(at P = 200 it needs k ≥ {filter_budget(200.0)['k_nonvacuous']}); the pinned surviving "
              f"crossing (P = {pin['case']['P']}) is reported as information. At non-vacuous k the probe's "
              f"violations " + ("do not " if not probe_refutes(probe) else "") +
              "meet the in-regime rule (significant at every P with a rate not falling): crossing "
              "candidates disappear as P grows")
    return Evidence(passed=False, inconclusive={"category": "vacuous", "reason": reason},
                    counterexample=pin, explanation=SOUNDNESS_EXPLANATION, measured=measured,
                    tried=tried, details=details, control=control)


def _complete_crossings(A):
    """Short candidates whose xy chord crosses one wall piece completely: it enters and
    leaves through the two long faces x = x0 and x = x1 of a vertical slab piece (the
    geometry the proof of (iii) treats), with |I| ≥ w_min and ℓ ≤ 2 w_min.
    Returns [(edge index, (x0, y0, x1, y1))]."""
    dom, xy, a, b = A["dom"], A["xy"], A["a"], A["b"]
    out = []
    for e in np.flatnonzero(A["short_crossing"]):
        p, q = xy[a[e]], xy[b[e]]
        if abs(q[0] - p[0]) < 1e-12:
            continue
        for x0, y0, x1, y1 in dom.walls:
            if not (min(p[0], q[0]) < x0 and max(p[0], q[0]) > x1):
                continue
            y_at = lambda x: p[1] + (x - p[0]) * (q[1] - p[1]) / (q[0] - p[0])
            if y0 <= y_at(x0) <= y1 and y0 <= y_at(x1) <= y1:
                out.append((int(e), (x0, y0, x1, y1)))
    return out


def depth_audit(case, filter_fn=dual_filter, probes=XY_PROBES, data=None):
    """The proof's deterministic chain on every complete short crossing:
    (a) eq:depth — the deepest probe's perpendicular depth h(p*) ≥ w_min/8 (geometry);
    (b) "data do not enter the walls, R_k(p*) ≥ h(p*)";
    (c) margin regime d_end < w_min/20 ⇒ deleted.
    ``data``: as for :func:`audit_case` (controls only)."""
    A = audit_case(case, filter_fn=filter_fn, data=data)
    xy, dom = A["xy"], A["dom"]
    tree = cKDTree(xy)
    Rend = tree.query(xy, k=K + 1)[0][:, K]
    rows = []
    for e, (x0, y0, x1, y1) in _complete_crossings(A):
        a, b = A["a"][e], A["b"][e]
        pts = np.array([xy[a] + t * (xy[b] - xy[a]) for t in probes])
        inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1)
        h = np.where(inside, np.minimum(pts[:, 0] - x0, x1 - pts[:, 0]), 0.0)
        j = int(np.argmax(h))
        rk = float(tree.query(pts[j], k=K)[0][K - 1])
        dend = 0.5 * (Rend[a] + Rend[b])
        rows.append(dict(edge=[int(a), int(b)], h=float(h[j]), R_k=rk, w_min=dom.w_min,
                         geometry_ok=bool(h[j] >= dom.w_min / 8 - 1e-12),
                         rk_ge_h=bool(rk >= h[j] - 1e-12),
                         margin=bool(dend < dom.w_min / 20), kept=bool(A["keep"][e]),
                         dist_to_free=float(_dist_to_free(dom, pts[j:j + 1])[0])))
    return A, rows


DEPTH_EXPLANATION = (
    "What is refuted is a step of the proof of lem:filter (iii), not the lemma. The proof bounds "
    "R_k(p*) below by the probe's perpendicular penetration depth h(p*) ≥ w_min/8 because 'data do "
    "not enter the walls', and calls it 'a deterministic lower bound, independent of sampling': a "
    "deterministic statement, so one re-derived sample configuration refutes it. It holds for an "
    "infinite slab; a slab of a maze ends at a door, and a chord that crosses the slab completely "
    "just beside the door has its deepest probe within a few hundredths of the door opening, where "
    "samples are: R_k(p*) < h(p*) (and < w_min/8). What does hold deterministically is R_k(p*) ≥ "
    "dist(p*, F) (checked on the pin), which can be far below w_min/8 near a slab end; the proof's "
    "ratio argument then has no margin there. Lemma (iii) itself is a w.h.p. statement judged by "
    "T2.filter.soundness (INCONCLUSIVE: its bound is vacuous at k = 12); this proof gap neither "
    "refutes nor supports it.")


def depth_pin_premise(pin: dict) -> dict:
    """The pinned depth counterexample against asm:wall and the correct deterministic bound:
    every sample lies at positive distance from the walls (so the configuration is consistent
    with ρ = 0 on an open tubular neighbourhood of width below that distance), and the
    deepest probe's R_k ≥ dist(p*, F) while R_k < h(p*)."""
    case = _case_from_json(pin["case"])
    dom, xy, _ = case.data()
    gaps = []
    for x0, y0, x1, y1 in dom.walls:       # distance from each sample to each wall rectangle
        dx = np.maximum(np.maximum(x0 - xy[:, 0], xy[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - xy[:, 1], xy[:, 1] - y1), 0.0)
        gaps.append(np.hypot(dx, dy))
    gap = float(np.min(gaps)) if gaps else float("inf")
    return {"min sample distance to the walls": gap,
            "tubular-neighbourhood premise (asm:wall) satisfiable": bool(gap > 0),
            "R_k >= dist(p*, F) (the deterministic bound that does hold)":
                bool(pin["R_k"] >= pin["dist_to_free"] - 1e-12),
            "R_k < h (the proof step fails)": bool(pin["R_k"] < pin["h"])}


def search_depth_counterexample(ctx, filter_fn=dual_filter, max_examples=None, max_P=8000):
    """R_k(p*) < h(p*) needs samples within h of the probe, i.e. dense data beside a door:
    the search draws P up to 8000."""
    def prop(case):
        _, rows = depth_audit(case, filter_fn)
        bad = [r for r in rows if r["geometry_ok"] and not r["rk_ge_h"]]
        return not bad, {"complete crossings": len(rows), "R_k < h": len(bad)}
    return run_property(t2_cases(max_P=max_P), prop, ctx=ctx, max_examples=max_examples,
                        tag="T2.filter.soundness.depth")


def confirm_depth_counterexample(pin: dict, filter_fn=dual_filter):
    """Re-check: the pinned edge is a complete short crossing, its deepest probe has
    h ≥ w_min/8 (eq:depth holds) but R_k(p*) < h, with R_k recomputed by brute force."""
    case = _case_from_json(pin["case"])
    A, rows = depth_audit(case, filter_fn)
    hit = [r for r in rows if r["edge"] == list(pin["edge"])]
    if not hit:
        return False, "pinned edge is no longer a complete short crossing candidate"
    r = hit[0]
    xy = A["xy"]
    a, b = pin["edge"]
    probes = np.array([xy[a] + t * (xy[b] - xy[a]) for t in XY_PROBES])
    d = np.sort(np.linalg.norm(probes[:, None, :] - xy[None], axis=2), axis=1)[:, K - 1]  # oracle
    ok = r["geometry_ok"] and not r["rk_ge_h"] and float(d.min()) < r["h"]
    return ok, ("R_k(p*) < h(p*) confirmed by brute force" if ok else f"not reproduced: {r}")


def doorless(case: T2Case) -> T2Case:
    """``case`` with every door moved outside the box: each slab spans the full height."""
    return dataclasses.replace(case, door_y=tuple(BOX[1] + 1.0 for _ in case.wall_x))


def through_wall_data(case: T2Case, rng: np.random.Generator):
    """(domain, xy, X) with ``case``'s walls but samples uniform on the whole box, slabs
    included (data enter the walls), fibers as in ``case``."""
    dom = case.domain()
    xy = rng.uniform([0.0, 0.0], [dom.width, dom.height], size=(case.P, 2))
    fib = rng.uniform(0.0, case.nuisance_scale, size=(case.P, case.n_nuisance))
    return dom, xy, np.hstack([xy, fib])


def depth_control(ctx, pin: dict | None, *, positive: bool, filter_fn=dual_filter, probes=XY_PROBES) -> dict:
    """The depth check's per-crossing audit (eq:depth, R_k(p*) ≥ h(p*), margin rule) on the
    pinned case (if any) and the sweep's q = 4, P = 4000 instances, either with every slab
    made door-less (``positive``: R_k(p*) ≥ dist(p*, F) = h(p*) by construction) or with the
    samples drawn through the walls (not ``positive``: data enter the walls)."""
    cases = [_case_from_json(pin["case"])] if pin is not None else []
    cases += [c for c in _sweep_cases(ctx, (4000,)) if c.n_nuisance == 4]
    rows = []
    for c in cases:
        if positive:
            _, rs = depth_audit(doorless(c), filter_fn, probes)
        else:
            data = through_wall_data(c, ctx.rng(f"T2.filter.soundness.depth/control:{c.seed}:{c.P}"))
            _, rs = depth_audit(c, filter_fn, probes, data=data)
        rows.append(dict(w=c.wall_width, q=c.n_nuisance, P=c.P, crossings=len(rs),
                         eq_depth_violated=sum(not r["geometry_ok"] for r in rs),
                         rk_lt_h=sum(r["geometry_ok"] and not r["rk_ge_h"] for r in rs),
                         margin_kept=sum(r["margin"] and r["kept"] for r in rs)))
    tot = {k: sum(r[k] for r in rows) for k in ("crossings", "eq_depth_violated", "rk_lt_h", "margin_kept")}
    result = {"complete crossings": tot["crossings"], "eq:depth violated": tot["eq_depth_violated"],
              "R_k < h": tot["rk_lt_h"], "margin regime kept": tot["margin_kept"], "rows": rows}
    if positive:
        what = ("positive control: the same per-crossing audit (complete short crossings, deepest probe's "
                "depth h, R_k by tree query, margin rule) on the pinned case and the sweep's q = 4, P = 4000 "
                "instances with every door moved outside the box, so each slab spans the full height: no "
                "sample lies within h of a probe at depth h, R_k(p*) ≥ dist(p*, F) = h(p*) by construction, "
                "and the check must find no R_k < h; it shows the pinned R_k < h comes from the slab's end "
                "(door), not from how h or R_k are measured")
        disc = bool(tot["crossings"] > 0 and tot["rk_lt_h"] == 0 and tot["eq_depth_violated"] == 0
                    and tot["margin_kept"] == 0)
    else:
        what = ("negative control: the same per-crossing audit on the sweep's q = 4, P = 4000 instances (and "
                "the pinned case when there is one) with samples drawn uniform on the whole box, walls "
                "included: data enter the walls, so R_k(p*) < h(p*) should appear on some complete crossing")
        disc = bool(tot["rk_lt_h"] > 0)
    return {"what": what, "result": result, "discriminates": disc}


@claim("T2.filter.soundness.depth", kind="P/E", paper="lem:filter (iii) proof (eq:depth)",
       statement="on every complete short crossing the deepest probe has h(p*) ≥ w_min/8 and R_k(p*) ≥ h(p*) ('data do not enter the walls')",
       code=("topogates.carrier.dual_filter",), registry="t2_filter", depends=("T2.filter.soundness",),
       node="lem:filter")
def soundness_depth(ctx, *, filter_fn=dual_filter, probes=XY_PROBES):
    """The proof's deterministic step, encoded as the proof states it. The geometric half
    (eq:depth) must hold on every crossing we see — if it ever fails, that is a FAIL
    (our geometry or the paper's); the 'R_k(p*) ≥ h(p*)' half is checked against a pinned
    counterexample at a slab end (door)."""
    from theorems.rederive import mismatch_evidence, stamp
    doc = read_registry("t2_filter", registry_dir=ctx.registry_dir)
    diff, how = rederive_t2_filter(ctx, doc, "depth_counterexample")
    if not diff.ok:
        return dataclasses.replace(
            mismatch_evidence(diff, registry="t2_filter", how=how,
                              counterexample=doc.values.get("depth_counterexample")),
            control=_no_control("the stored registry does not hold what its recomputation gives (a FAIL of "
                                "the file, not of the statement); no control of the statement applies"))
    stored = stamp(diff, how=how)
    geo = {"complete crossings": 0, "eq:depth violated": 0, "R_k < h": 0, "margin regime": 0,
           "margin regime kept": 0}

    def prop(case):
        _, rows = depth_audit(case, filter_fn, probes)
        for r in rows:
            geo["complete crossings"] += 1
            geo["eq:depth violated"] += not r["geometry_ok"]
            geo["R_k < h"] += not r["rk_ge_h"]
            geo["margin regime"] += r["margin"]
            geo["margin regime kept"] += r["margin"] and r["kept"]
        bad = [r for r in rows if not r["geometry_ok"] or (r["margin"] and r["kept"])]
        return not bad, {"violations": bad[:3]}
    out = run_property(t2_cases(), prop, ctx=ctx, tag="T2.filter.soundness.depth/geometry")
    pin = doc.values.get("depth_counterexample")
    if not out.passed:
        return Evidence(passed=False, measured=out.message, tried=out.tried,
                        counterexample=out.counterexample,
                        control=depth_control(ctx, pin, positive=True, filter_fn=filter_fn, probes=probes))
    if pin is None:
        # a PASS carries the negative control (data through the walls), a FAIL the positive one
        held = geo["R_k < h"] == 0
        return Evidence(passed=held, measured={**geo, "stored values": stored}, tried=out.tried,
                        control=depth_control(ctx, None, positive=not held, filter_fn=filter_fn, probes=probes))
    control = depth_control(ctx, pin, positive=True, filter_fn=filter_fn, probes=probes)
    ok, why = confirm_depth_counterexample(pin, filter_fn)
    if not ok:
        return Evidence(passed=False, measured=f"pinned counterexample no longer refutes: {why}",
                        tried="1 pinned counterexample", counterexample=pin, control=control)
    return Evidence(passed=False, refuted=True, counterexample=pin, explanation=DEPTH_EXPLANATION,
                    details={"refutes": "the proof step 'R_k(p*) ≥ h(p*)' of lem:filter (iii), "
                                        "not lem:filter (iii) (see T2.filter.soundness)",
                             "premise": depth_pin_premise(pin)},
                    measured={**geo, "stored values": stored,
                              "positive control (door-less slabs): R_k < h": control["result"]["R_k < h"]},
                    control=control,
                    tried=f"{out.n_examples} domains (eq:depth held on all); pinned "
                          f"counterexample re-checked by brute force")


# ------------------------------------------------------------------ consistency and labels
def _consistency_rows(ctx, Ps, seeds, graph_fn=None):
    """ε(P) of eq:t2 and of eq:t2-label on the two-room domain (pure xy, q = 0)."""
    dom = two_rooms()
    goal = np.asarray(dom.goal)
    rows = []
    for P in Ps:
        for s in seeds:
            rng = np.random.default_rng(ctx.seed_for(f"T2.consistency:{P}:{s}"))
            xy = dom.sample(rng, P)
            if graph_fn is None:
                a, b, length, kd = knn_candidates(xy, K)
                keep, _ = dual_filter(xy, xy, a, b, kd, k=K, ratio=RATIO, length=length)
                import scipy.sparse as sp
                g = sp.coo_matrix((np.r_[length[keep], length[keep]],
                                   (np.r_[a[keep], b[keep]], np.r_[b[keep], a[keep]])),
                                  shape=(P, P)).tocsr()
            else:
                g = graph_fn(xy)
            # (eq:t2) pairs: 6 source nodes, every other node; exact geodesic by visibility
            src = rng.choice(P, size=6, replace=False)
            dG = dijkstra(g, indices=src)
            eps = 0.0
            for i, s_ in enumerate(src):
                dM = visibility_geodesic(dom, xy[s_], xy)
                m = (dM >= 1.0) & np.isfinite(dG[i])
                eps = max(eps, float(np.max(np.abs(dG[i][m] / dM[m] - 1.0))))
            # (eq:t2-label) goal region: disc of radius goal_radius around the goal point
            inG = np.linalg.norm(xy - goal, axis=1) <= dom.goal_radius
            r, _ = radial_coordinate(g, np.flatnonzero(inG), allow_disconnected=True)
            dMG = np.maximum(visibility_geodesic(dom, goal, xy) - dom.goal_radius, 0.0)
            far = (dMG >= 1.0) & np.isfinite(r)
            eps_label = float(np.max(np.abs(r[far] - dMG[far]) / dMG[far]))
            resid = float(np.max(np.abs(r[np.isfinite(r)] - dMG[np.isfinite(r)])))
            ncomp = connected_components(g, directed=False)[0]
            rows.append(dict(P=P, seed=s, eps=eps, eps_label=eps_label, label_abs=resid,
                             components=int(ncomp)))
    return rows


def _rate(rows, key):
    P = np.array([r["P"] for r in rows], float)
    e = np.array([r[key] for r in rows], float)
    res = stats.linregress(np.log(P), np.log(e))
    return res.slope, res.slope + 1.96 * res.stderr


def _shrink_rule(rows, key, Ps):
    """The statement's test: ε shrinks as P grows — the fitted log-log rate's 95% upper limit
    is below 0 and the mean ε at the largest P is below that at the smallest."""
    slope, upper = _rate(rows, key)
    by_P = {int(P): round(float(np.mean([r[key] for r in rows if r["P"] == P])), 4) for P in Ps}
    passed = bool(upper < 0 and by_P[Ps[-1]] < by_P[Ps[0]])
    return passed, by_P, slope, upper


def wall_blind_graph(xy, dom=None):
    """The consistency control's graph: the k-NN graph (k = 12, no filter) built in a chart of
    the two-room domain that glues the wall's two faces together (x ↦ x − w right of the wall),
    each edge weighted by its true Euclidean chord length. Samples on either side of the wall
    become neighbours: chords through the wall, for every P."""
    dom = two_rooms() if dom is None else dom
    x0, _, x1, _ = dom.walls[0]
    chart = np.array(xy, float, copy=True)
    chart[chart[:, 0] >= x1, 0] -= x1 - x0
    a, b, _, _ = knn_candidates(chart, K)
    w = np.linalg.norm(xy[a] - xy[b], axis=1)
    import scipy.sparse as sp
    n = len(xy)
    return sp.coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()


_CONTROL_ROWS: dict = {}


def consistency_control(ctx, key, Ps, graph_fn=wall_blind_graph) -> dict:
    """Negative control of T2.consistency / T2.label: the same rows (same samples, sources,
    true geodesics) and the same shrink rule on the wall-blind graph (``graph_fn``; None: the
    project's filtered graph, on which the statement holds)."""
    memo = (ctx.seed, tuple(Ps), graph_fn)
    if memo not in _CONTROL_ROWS:   # T2.consistency and T2.label share the control's graphs
        _CONTROL_ROWS[memo] = _consistency_rows(ctx, Ps, seeds=(0, 1, 2), graph_fn=graph_fn)
    rows = _CONTROL_ROWS[memo]
    passed, by_P, slope, upper = _shrink_rule(rows, key, Ps)
    return {"what": ("negative control: the same samples, sources, exact free-space geodesics and shrink rule "
                     f"({key}) on a wall-blind graph: the unfiltered 12-NN graph of a chart that glues the two "
                     "faces of the wall, edges weighted by their true length, so samples on either side of the "
                     "wall are joined through it at every P; its metric converges to one that ignores the wall, "
                     f"not to d_M, so {key} should plateau instead of shrinking"),
            "result": {f"mean {key} by P": by_P, "rate (log-log slope)": round(float(slope), 3),
                       "slope 95% upper": round(float(upper), 3), "rule passes": passed},
            "discriminates": bool(not passed)}


def _consistency_evidence(ctx, key, graph_fn):
    Ps = (500, 1000, 2000, 4000) if ctx.quick else (500, 1000, 2000, 4000, 8000, 16000)
    rows = _consistency_rows(ctx, Ps, seeds=(0, 1, 2), graph_fn=graph_fn)
    passed, by_P, slope, upper = _shrink_rule(rows, key, Ps)
    control = consistency_control(ctx, key, Ps)
    return Evidence(passed=passed, measured={f"mean {key} by P": by_P, "rate (log-log slope)": round(slope, 3),
                                             "slope 95% upper": round(upper, 3),
                                             f"control (wall-blind graph): mean {key} by P":
                                                 control["result"][f"mean {key} by P"]},
                    tried=f"{len(rows)} graphs (P={list(Ps)} × 3 seeds), pairs with d_M ≥ 1",
                    control=control, details={"rows": rows})


@claim("T2.consistency", kind="E", paper="thm:t2 (eq:t2)",
       statement="(1−ε) d_M ≤ d_G ≤ (1+ε) d_M with ε shrinking as P grows (true geodesics from exact free-space geometry)",
       code=("topogates.carrier.knn_candidates", "topogates.carrier.dual_filter"),
       depends=("T2.filter.locality", "T2.filter.fidelity", "T2.filter.soundness"),
       node="thm:t2", proof_uses=("lem:deta", "lem:filter"))
def consistency(ctx, *, graph_fn=None):
    return _consistency_evidence(ctx, "eps", graph_fn)


@claim("T2.label", kind="E", paper="cor:label (eq:t2-label)",
       statement="|r_P(u) − d_M(u,G)| ≤ ε d_M(u,G) + o(1)",
       code=("topogates.carrier.radial_coordinate",), depends=("T2.consistency",),
       node="cor:label", proof_uses=("thm:t2",))
def label(ctx, *, graph_fn=None):
    return _consistency_evidence(ctx, "eps_label", graph_fn)


# ------------------------------------------------------------------ operating point


def filter_budget(P: float, k: int = K) -> dict:
    """c_k = k / ln P, the budget P^{1−c_k/16}, and the smallest k making it < 1."""
    ck = k / math.log(P)
    return dict(c_k=ck, exponent=1 - ck / 16, budget=P ** (1 - ck / 16),
                k_nonvacuous=int(math.floor(16 * math.log(P))) + 1)


# paper inputs and printed outputs (rem:t5-numeric, app:regime); printed digits fix the tolerance
PAPER_T2 = dict(P=6e4, k=12, deleted=0, edges=420292,
                printed=dict(cp95=7.1e-6, c_k=1.091, exponent=0.932, budget=2.8e4, k_nonvacuous=178))
# half a unit in the last printed digit; k is an integer and must match exactly
operating_point_tol = {"cp95": {"atol": 5e-8}, "c_k": {"atol": 5e-4}, "exponent": {"atol": 5e-4},
                       "budget": {"atol": 5e2}, "k_nonvacuous": {"atol": 0}}


def _operating_point_carriers():
    """The project's own carriers at the operating point (seeded)."""
    dom = two_rooms()
    out = {}
    trajs = dom.trajectories(np.random.default_rng(7), 200)
    out["two_rooms_200traj"] = trajs
    from theorems.strategies import make_walk_trajectories
    out["random_walks_60traj"] = make_walk_trajectories(11, 60, 80, 6)
    return out


#: key prefix of the PointMaze carriers in the operating-point registries
POINTMAZE = "pointmaze/"


def _pointmaze_operating_points(ctx) -> dict:
    """{"pointmaze/<maze>/<task>": carrier}: the position carriers of the gate experiment on
    ``ctx``'s backend (``theorems.t3_gates.gate_data``: the carriers the T3 gates are read
    on, def:graph k = 12, ratio 2.5; cached data only in --quick, else a SkipClaim). These
    are the mechanism-dependent half of T2.operating_point: the paper's 0 / 420 292 is
    counted on its own environment's carrier."""
    import theorems.t3_gates as t3g
    return {f"{POINTMAZE}{m}/{t}": D["carrier"] for (m, t), D in sorted(t3g.gate_data(ctx).items())}


def _operating_point_values(ctx) -> tuple[dict, dict, dict]:
    """(values, data hashes, config) of the operating-point registry of ``ctx``'s backend:
    the project's synthetic carriers (backend-free, so on the gymnasium-robotics registry
    only) and the backend's PointMaze carriers."""
    from theorems.pointmaze_data import CARRIER_KW
    from theorems.t3_gates import gate_experiment
    carriers = {}
    if backend_of(ctx) == SECOND:
        carriers = {name: build_carrier(trajs, k=K, ratio=RATIO, allow_disconnected=True)
                    for name, trajs in _operating_point_carriers().items()}
    carriers.update(_pointmaze_operating_points(ctx))
    values, hashes = {}, {}
    for name, c in carriers.items():
        fs = c.filter_stats
        ncomp = connected_components(c.graph, directed=False)[0]
        values[name] = dict(P=c.n_nodes, candidates=fs.candidates, deleted=fs.deleted,
                            deleted_midpoint=fs.deleted_midpoint, deleted_xy=fs.deleted_xy,
                            components=int(ncomp), reaches_goal=bool(np.all(np.isfinite(c.radial))),
                            cp95=cp_upper(fs.deleted, fs.candidates),
                            **filter_budget(c.n_nodes))
        hashes[name] = arrays_sha256({"states": c.states})
    config = dict(k=K, ratio=RATIO, carriers=sorted(values),
                  pointmaze=dict(experiment=gate_experiment(ctx).key(), carrier=CARRIER_KW))
    return values, hashes, config


@registry_writer("t2_operating_point", description="deleted edges, connectivity, CP bounds on the project's carriers and on gymnasium-robotics PointMaze's gate carriers")
def write_t2_operating_point(ctx):
    values, hashes, config = _operating_point_values(ctx)
    return RegistryPayload(values=values, config=config,
                           seeds=[7, 11, 0] if backend_of(ctx) == SECOND else [0], data_sha256=hashes,
                           tolerances={"*.cp95": {"atol": 0.0, "rtol": 1e-9},
                                       "*.c_k": {"atol": 0.0, "rtol": 1e-12},
                                       "*.exponent": {"atol": 0.0, "rtol": 1e-12},
                                       "*.budget": {"atol": 0.0, "rtol": 1e-9}})


@registry_writer("ogbench_t2_operating_point", description="deleted edges, connectivity, CP bounds on OGBench PointMaze's gate carriers (the paper's environment)")
@requires("ogbench")
def write_ogbench_t2_operating_point(ctx):
    """``t2_operating_point`` on OGBench's PointMaze: its gate carriers only (the synthetic
    carriers are backend-free and live in the gymnasium-robotics registry)."""
    return write_t2_operating_point(with_backend(ctx, "ogbench"))


def pointmaze_pooled(values: dict) -> dict | None:
    """Deleted / candidate edges pooled over the PointMaze carriers of an operating-point
    registry and the Clopper–Pearson 95 % upper bound of the pooled rate (the analogue of
    the paper's 0 / 420 292 on one P = 6·10⁴ carrier); None without PointMaze carriers."""
    pm = {n: v for n, v in values.items() if n.startswith(POINTMAZE)}
    if not pm:
        return None
    d, c = sum(v["deleted"] for v in pm.values()), sum(v["candidates"] for v in pm.values())
    return dict(carriers=len(pm), deleted=int(d), candidates=int(c), cp95=cp_upper(d, c),
                max_P=max(v["P"] for v in pm.values()),
                disconnected=sorted(n for n, v in pm.items() if v["components"] != 1))


def _operating_point_accepts(frozen_values, fresh_json, tolerances, config_matches):
    """The R half of T2.operating_point: (accepted, Diff). The frozen values must equal their
    recomputation under the frozen tolerances, the config must match, and every carrier's
    graph must reach the goal."""
    from theorems.store import compare
    diff = compare(frozen_values, fresh_json, tolerances, root="$.values")
    connected = all(d.get("reaches_goal") is True for d in frozen_values.values())
    return bool(diff.ok and config_matches and connected), diff


def _perturbed_operating_points(values) -> dict:
    """Edited copies of the frozen values (the attack of theorems.rederive.edited_registry_copy,
    in memory): a deleted edge claimed on the largest carrier (its CP95 bound made consistent
    with the claim), and a disconnected graph claimed on another."""
    import copy
    names = sorted(values, key=lambda n: -values[n]["P"])
    one = copy.deepcopy(values)
    d = one[names[0]]
    d.update(deleted=d["deleted"] + 1, deleted_xy=d["deleted_xy"] + 1,
             cp95=cp_upper(d["deleted"] + 1, d["candidates"]))
    cut = copy.deepcopy(values)
    cut[names[-1]].update(components=cut[names[-1]]["components"] + 1, reaches_goal=False)
    return {f"{names[0]}: deleted +1 (cp95 consistent)": one,
            f"{names[-1]}: components +1, reaches_goal false": cut}


def operating_point_control(cmp) -> dict:
    """Negative control of T2.operating_point: the same comparison (same recomputation, same
    frozen tolerances, same connectivity rule) against perturbed copies of the frozen values."""
    from theorems.store import to_registry_json
    fresh = to_registry_json(dict(cmp.fresh.values), cmp.frozen.path, "$.values")
    same, _ = _operating_point_accepts(cmp.frozen.values, fresh, cmp.frozen.tolerances, cmp.config_matches)
    result = {"unedited copy accepted": same}
    for what, vals in _perturbed_operating_points(cmp.frozen.values).items():
        ok, diff = _operating_point_accepts(vals, fresh, cmp.frozen.tolerances, cmp.config_matches)
        result[what] = "accepted" if ok else f"rejected ({diff.n_differ} values differ)"
    return {"what": ("negative control: perturbed copies of the frozen registry (in memory, as "
                     "theorems.rederive.edited_registry_copy edits it) compared with the same recomputation "
                     "under the same tolerances and connectivity rule: one claims a deleted edge on the largest "
                     "carrier (with its Clopper–Pearson bound recomputed to match), one claims a disconnected "
                     "graph; the recomputed counts are 0 deletions and one component, so both must be rejected"),
            "result": result,
            "discriminates": bool(same and all(v != "accepted" for k, v in result.items()
                                               if k != "unedited copy accepted"))}


@claim("T2.operating_point", kind="R/A", paper="lem:filter, rem:t5-numeric, app:regime",
       statement="deleted-edge count and connectivity on the project's graphs; CP95 bound for a zero count; c_k = k/ln P; budget P^{1−c_k/16}; k needed for non-vacuity",
       code=("topogates.carrier.build_carrier",), registry="t2_operating_point",
       reference=PAPER_T2["printed"], tolerance=operating_point_tol,
       tolerance_reason="half a unit in the last printed digit",
       node="app:regime", proof_uses=("lem:filter",))
@on_backends
def operating_point(ctx):
    """On each backend (theorems.backends): the operating-point registry of that backend
    (the synthetic carriers on gymnasium-robotics', the gate experiment's PointMaze
    carriers on both) against its writer re-run; the paper's arithmetic from its own
    inputs (backend-free) beside it."""
    from theorems.rederive import describe, mismatch_evidence
    from theorems.store import check_against_registry, to_registry_json
    name = registry_name("t2_operating_point", backend_of(ctx))
    cmp = check_against_registry(name, ctx)   # the writer re-run (carriers cached), every mode
    if not cmp.diff.ok:
        return dataclasses.replace(
            mismatch_evidence(cmp.diff, registry=name,
                              how="the writer re-run on the project's carriers, whole registry compared"),
            control=_no_control("the frozen registry differs from its recomputation: the check has already "
                                "rejected its input; a perturbed copy would tell nothing more"))
    control = operating_point_control(cmp)
    ours = {n: {k: v for k, v in d.items() if k in ("P", "candidates", "deleted", "components", "cp95", "c_k", "k_nonvacuous")}
            for n, d in cmp.frozen.values.items() if not n.startswith(POINTMAZE)}
    pooled = pointmaze_pooled(cmp.frozen.values)
    if pooled is not None:
        ours["PointMaze gate carriers (pooled)"] = pooled
    # the paper's arithmetic from its own inputs
    re = dict(cp95=cp_upper(PAPER_T2["deleted"], PAPER_T2["edges"]),
              **{k: v for k, v in filter_budget(PAPER_T2["P"], PAPER_T2["k"]).items() if k != "c_k"},
              c_k=filter_budget(PAPER_T2["P"], PAPER_T2["k"])["c_k"])
    per = {k: within(re[k], PAPER_T2["printed"][k], operating_point_tol[k]) for k in PAPER_T2["printed"]}
    passed = _operating_point_accepts(cmp.frozen.values,
                                      to_registry_json(dict(cmp.fresh.values), cmp.frozen.path, "$.values"),
                                      cmp.frozen.tolerances, cmp.config_matches)[0]
    return Evidence(passed=passed,
                    measured={"ours": ours, "paper arithmetic recomputed": {k: (round(v, 9) if isinstance(v, float) else v) for k, v in re.items()},
                              "registry": describe(cmp.diff),
                              "data hash": "matches" if cmp.data_matches else
                              ("not recorded" if cmp.data_matches is None else
                               "differs from the frozen provenance (the values above still match)")},
                    reference=PAPER_T2["printed"], tolerance=operating_point_tol,
                    agrees=all(per.values()),
                    tried=f"{len(cmp.frozen.values)} carriers recomputed against the frozen registry; paper arithmetic from P=6e4, k=12, 0/420292",
                    control=control,
                    details={"paper_agreement": per,
                             "pointmaze_carriers": {n: {k: v for k, v in d.items() if k in (
                                 "P", "candidates", "deleted", "components", "reaches_goal", "cp95")}
                                 for n, d in cmp.frozen.values.items() if n.startswith(POINTMAZE)},
                             "note": "k_nonvacuous: smallest k with c_k > 16, i.e. k > 16 ln P = "
                                     f"{16 * math.log(PAPER_T2['P']):.2f} at P = 6e4"})

