"""T3 — H1 route forking (``app:h1``): cubical persistent H1 of the coverage, the
winding-number signature, and the route lock.

* ``T3.h1.annulus`` — synthetic annulus coverage → one dominant finite H1 bar, born at 0,
  lifetime ≈ the inner radius (hypothesis draws radii, width, noise, sampling density,
  centre and a scale that triggers the 30,000-cell budget rescaling).
* ``T3.h1.maze`` — coverage of a walled domain whose two routes fork around a central
  rectangular obstacle (:class:`topogates.envs.walled.WalledDomain`) → dominant finite
  bar, localized on the obstacle, retained under 70 % trajectory subsampling × seeds 1–3.
* ``T3.h1.winding`` — property: the winding number of a closed path is an integer,
  invariant under perturbations that keep away from the hole point, and changes by
  exactly ±k when k loops around the hole are inserted (0 for loops that do not enclose
  it). Route lock: the paper's evidence is live Humanoid rollouts; here it is encoded
  on synthetic noisy paths that dither at the fork: the half-turn-hysteresis winding lock
  makes zero route switches where the nearest-waypoint lock (1.5-unit hysteresis)
  switches, and switches exactly once on paths that really take the other side.

The hole point, the route classes and the route references come from the coverage only
(H1 readout → death-cell location; classes = winding signatures; references =
class-wise median paths); the walls are used by the checks only (is the hole on the
obstacle?) and to generate the synthetic paths.
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from theorems.claims import Evidence, claim
from theorems.properties import run_property
from topogates.envs.walled import WalledDomain
from topogates.homology import (count_switches, cumulative_winding, geometric_lock, h1_barcode,
                                route_signature, winding_lock, winding_number)

__all__ = ["MAZE", "ROUTES", "annulus_points", "maze_trajectories", "route_references",
           "dither_paths", "maze_data"]

DOMINANCE = 2.0          # top lifetime >= 2 × second (H1Barcode.dominant; paper t4: 2.236/0.944)
SUBSAMPLE, SUB_SEEDS = 0.7, (1, 2, 3)
GEO_MARGIN, HYSTERESIS = 1.5, 0.5

#: a box with a central rectangular obstacle; two routes pass it above and below
OBSTACLE = (4.0, 2.5, 8.0, 5.5)
ROUTES = (((3.0, 6.5), (6.0, 6.75), (9.0, 6.5)),      # above the obstacle
          ((3.0, 1.5), (6.0, 1.25), (9.0, 1.5)))      # below
_BOX = dict(width=12.0, height=8.0, walls=(OBSTACLE,), start_box=(0.3, 3.0, 1.3, 5.0),
            goal=(11.2, 4.0), goal_radius=0.4)
MAZE = WalledDomain(**_BOX, routes=ROUTES)
FORK = (3.0, 4.0)        # left of the obstacle, where the two routes separate
STEP = 0.15


# ------------------------------------------------------------------ annulus
def annulus_points(rng, r_in, width, noise, density, centre=(0.0, 0.0), scale=1.0):
    """Uniform samples of the annulus r_in·s ≤ |p − c| ≤ (r_in + width)·s plus isotropic
    Gaussian noise (σ = noise·s); ``density`` points per 0.5 × 0.5 cell of the raster the
    budget will choose (so rescaled rasters are as well covered as unscaled ones)."""
    ri, ro = r_in * scale, (r_in + width) * scale
    h_eff = max(0.5, 2 * ro / math.sqrt(30_000))
    n = int(math.ceil(density * math.pi * (ro ** 2 - ri ** 2) / h_eff ** 2))
    r = np.sqrt(rng.uniform(ri ** 2, ro ** 2, n))
    a = rng.uniform(0.0, 2 * np.pi, n)
    p = np.column_stack([r * np.cos(a), r * np.sin(a)]) + np.asarray(centre)
    return p + rng.normal(0.0, noise * scale, p.shape)


@st.composite
def annulus_cases(draw):
    return dict(r_in=draw(st.floats(2.0, 10.0)), width=draw(st.floats(0.75, 4.0)),
                noise=draw(st.floats(0.0, 0.15)), density=draw(st.floats(2.0, 8.0)),
                centre=(draw(st.floats(-20, 20)), draw(st.floats(-20, 20))),
                scale=draw(st.sampled_from([1.0, 1.0, 1.0, 6.0])),
                seed=draw(st.integers(0, 2**31 - 1)))


def cut_annulus_points(rng, r_in, width, noise, density, gap, centre=(0.0, 0.0), scale=1.0):
    """:func:`annulus_points` with the wedge of angle ``gap`` (radians, from angle 0 about
    ``centre``) removed: a C-shaped band, simply connected (no hole) when the wedge is wider
    than the raster's dilation."""
    p = annulus_points(rng, r_in, width, noise, density, centre, scale)
    ang = np.mod(np.arctan2(p[:, 1] - centre[1], p[:, 0] - centre[0]), 2 * np.pi)
    return p[ang >= gap]


def _case_points(case):
    rng = np.random.default_rng(case["seed"])
    if case.get("gap"):
        return cut_annulus_points(rng, case["r_in"], case["width"], case["noise"], case["density"],
                                  case["gap"], case["centre"], case["scale"])
    return annulus_points(rng, case["r_in"], case["width"], case["noise"], case["density"],
                          case["centre"], case["scale"])


def _annulus_ok(case, barcode_fn):
    pts = _case_points(case)
    B = barcode_fn(pts)
    h = B.raster.h
    ri, sig = case["r_in"] * case["scale"], case["noise"] * case["scale"]
    life, birth = B.top, (float(B.intervals[0, 0]) if len(B.intervals) else None)
    loc = B.locations[0] if len(B.locations) else np.array([np.nan, np.nan])
    # death ≈ inradius of the hole after one-cell dilation: r_in − (dilation + raster) − noise
    lo_, hi_ = ri - 2.5 * h - 5.0 * sig, ri + h
    ok = bool(B.dominant(DOMINANCE) and birth == 0.0 and lo_ <= life <= hi_
              and np.isfinite(loc).all() and np.linalg.norm(loc - np.asarray(case["centre"])) < ri)
    return ok, dict(n_points=len(pts), h=h, top=life, second=B.second, birth=birth,
                    expected=[lo_, hi_], n_bars=int(len(B.lifetimes)), n_essential=B.n_essential)


def annulus_control_cases(rng, k=3):
    """``k`` filled discs (the annulus's outer radius, no hole) and ``k`` cut annuli (a wedge
    of 90°–180° removed: C-shaped, no hole), other parameters drawn from the ranges of
    :func:`annulus_cases` with ``rng``."""
    cases = []
    for kind in ("disc", "cut annulus"):
        for _ in range(k):
            r_in, width = float(rng.uniform(2.0, 10.0)), float(rng.uniform(0.75, 4.0))
            case = dict(kind=kind, noise=float(rng.uniform(0.0, 0.15)),
                        density=float(rng.uniform(2.0, 8.0)),
                        centre=(float(rng.uniform(-20, 20)), float(rng.uniform(-20, 20))),
                        scale=float(rng.choice([1.0, 1.0, 1.0, 6.0])),
                        seed=int(rng.integers(0, 2**31 - 1)))
            if kind == "disc":
                case.update(r_in=0.0, width=r_in + width)
            else:
                case.update(r_in=r_in, width=width, gap=float(rng.uniform(0.5 * np.pi, np.pi)))
            cases.append(case)
    return cases


def annulus_control(ctx, *, barcode=h1_barcode, check=None) -> dict:
    """The same per-case check (:func:`_annulus_ok`) on coverages without a hole: a filled
    disc and a C-shaped cut annulus. ``discriminates`` is True iff it fails on every one."""
    check = check or _annulus_ok
    rows = []
    for case in annulus_control_cases(ctx.rng("T3.h1.annulus/control")):
        ok, info = check(case, barcode)
        rows.append(dict(kind=case["kind"], passed=bool(ok), top=info["top"], second=info["second"],
                         n_bars=info["n_bars"], expected_lifetime=info["expected"]))
    return {"what": ("negative control: the same per-case check (one dominant finite H1 bar, born at "
                     "0, lifetime ≈ the inner radius, located inside) on 3 filled discs (the annulus's "
                     "outer radius, no hole) and 3 C-shaped annuli (a 90°–180° wedge removed), other "
                     "parameters from the property's ranges (seeded from ctx). The coverage has no "
                     "loop, so the statement should fail on every one (a cut annulus can still give a "
                     "late-born bar once the thickening bridges the cut; the check's birth-at-0 and "
                     "lifetime ≈ r_in conditions are what reject it)."),
            "result": {"passed (cases)": f"{sum(r['passed'] for r in rows)}/{len(rows)}",
                       "cases": rows},
            "discriminates": not any(r["passed"] for r in rows)}


@claim("T3.h1.annulus", kind="P/E", paper="app:h1 (synthetic annulus sanity check)",
       statement="cubical H1 (GUDHI) on a synthetic annulus coverage: one dominant finite bar, born at 0, lifetime ≈ inner radius",
       code=("topogates.homology.h1_barcode", "topogates.homology.cubical_h1"),
       node="app:h1")
def annulus(ctx, *, barcode=h1_barcode):
    seen = {"n": 0, "min dominance": math.inf, "rescaled": 0}

    def prop(case):
        ok, info = _annulus_ok(case, barcode)
        seen["n"] += 1
        if info["second"] > 0:
            seen["min dominance"] = min(seen["min dominance"], info["top"] / info["second"])
        seen["rescaled"] += info["h"] > 0.5
        return ok, info
    out = run_property(annulus_cases(), prop, ctx=ctx, tag="T3.h1.annulus")
    # the fixed case (E): r_in = 5, width 2, density 5, noise 0.05
    fixed = dict(r_in=5.0, width=2.0, noise=0.05, density=5.0, centre=(0.0, 0.0), scale=1.0,
                 seed=ctx.seed_for("T3.h1.annulus/fixed") % 2**32)
    ok_fixed, info_fixed = _annulus_ok(fixed, barcode)
    md = seen["min dominance"]
    control = annulus_control(ctx, barcode=barcode)
    return Evidence(passed=bool(out.passed and ok_fixed), control=control,
                    measured={"property": out.message, "min top/second over draws":
                              (round(md, 2) if math.isfinite(md) else "no second bar"),
                              "draws with budget rescaling": seen["rescaled"],
                              "fixed annulus r_in=5": {k: info_fixed[k] for k in ("top", "second", "birth", "h")}},
                    tried=out.tried + f" + 1 fixed annulus; control: {len(control['result']['cases'])} hole-free coverages", counterexample=out.counterexample,
                    details={"paper": "synthetic annulus bar [0, 4.596] (parameters not given; not a reference)",
                             "dominance rule": f"top ≥ {DOMINANCE} × second, ≥ 2 cells, finite"})


# ------------------------------------------------------------------ maze
def maze_trajectories(rng, n):
    """(n) planar trajectories of MAZE (noisy waypoint followers through either route)."""
    return [t[:, :2] for t in MAZE.trajectories(rng, n, step=STEP)]


def _on_obstacle(p) -> bool:
    x0, y0, x1, y1 = OBSTACLE
    return bool(x0 <= p[0] <= x1 and y0 <= p[1] <= y1)


_MAZE_CACHE: dict = {}


def maze_data(ctx):
    """The maze coverage (80 trajectories quick, 160 otherwise), memoised per (seed, n)."""
    n = 80 if ctx.quick else 160
    key = (ctx.seed, n)
    if key not in _MAZE_CACHE:
        _MAZE_CACHE[key] = maze_trajectories(ctx.rng("T3.h1.maze"), n)
    return _MAZE_CACHE[key]


def _maze_check(trajs, barcode):
    """The claim's check on one coverage: a dominant finite bar located on the obstacle, on
    the full data and on each 70 % trajectory subsample (seeds 1–3)."""
    runs = {}
    for label, keep in [("full", np.arange(len(trajs)))] + [
            (f"70% seed {s}", np.random.default_rng(s).choice(len(trajs), int(round(SUBSAMPLE * len(trajs))),
                                                               replace=False)) for s in SUB_SEEDS]:
        B = barcode(np.vstack([trajs[i] for i in keep]))
        loc = B.locations[0] if len(B.locations) else np.array([np.nan, np.nan])
        runs[label] = dict(top=[float(v) for v in B.intervals[0]] if len(B.intervals) else None,
                           second_lifetime=B.second, dominant=B.dominant(DOMINANCE),
                           location=[round(float(v), 3) for v in loc],
                           on_obstacle=bool(np.isfinite(loc).all() and _on_obstacle(loc)),
                           n_bars=int(len(B.lifetimes)), h=B.raster.h)
    retained = sum(r["dominant"] and r["on_obstacle"] for k, r in runs.items() if k != "full")
    full = runs["full"]
    passed = bool(full["dominant"] and full["on_obstacle"] and retained == len(SUB_SEEDS))
    return passed, runs, retained


def passes_above(traj) -> bool:
    """Does a trajectory pass the obstacle above (mean y over the obstacle's x-range above the
    obstacle's middle)? Ground truth, used to build the control only."""
    x0, y0, x1, y1 = OBSTACLE
    m = (traj[:, 0] >= x0) & (traj[:, 0] <= x1)
    return bool(np.mean(traj[m, 1]) > 0.5 * (y0 + y1))


def maze_control(trajs, *, barcode=h1_barcode, check=None) -> dict:
    """The same check on the one-route coverages of the same data (the trajectories that pass
    above the obstacle; those that pass below): each covers a simply connected band, no loop.
    ``discriminates`` is True iff the check fails on both."""
    check = check or _maze_check
    rows = {}
    for side, want in (("above only", True), ("below only", False)):
        sub = [t for t in trajs if passes_above(t) == want]
        ok, runs, retained = check(sub, barcode)
        rows[side] = dict(n_trajectories=len(sub), passed=bool(ok),
                          full_dominant=runs["full"]["dominant"], full_n_bars=runs["full"]["n_bars"],
                          retained=f"{retained}/{len(SUB_SEEDS)}")
    return {"what": ("negative control: the same check (dominant finite H1 bar on the obstacle, full "
                     "data and 3 × 70% subsamples) on the coverage of the trajectories that pass the "
                     "obstacle on one side only (above; below), taken from the same data: a bent band "
                     "around the obstacle, no loop, so the statement should fail on both."),
            "result": rows, "discriminates": not any(r["passed"] for r in rows.values())}


@claim("T3.h1.maze", kind="E", paper="app:h1 (full-data result, subsampling stability)",
       statement="coverage of a domain whose routes fork around a central obstacle: a dominant finite H1 bar located on the obstacle, retained under 70% trajectory subsampling (seeds 1–3)",
       code=("topogates.homology.h1_barcode",),
       node="app:h1")
def maze(ctx, *, barcode=h1_barcode):
    trajs = maze_data(ctx)
    passed, runs, retained = _maze_check(trajs, barcode)
    control = maze_control(trajs, barcode=barcode)
    full = runs["full"]
    return Evidence(passed=passed, control=control,
                    measured={"full": full, "retained under 70% subsampling": f"{retained}/{len(SUB_SEEDS)}",
                              "subsamples": {k: v for k, v in runs.items() if k != "full"},
                              "one-route coverages (control) pass": {
                                  k: v["passed"] for k, v in control["result"].items()}},
                    tried=f"{len(trajs)} trajectories; full + 3 subsamples; control: the 2 one-route subsets",
                    details={"obstacle": list(OBSTACLE), "paper": "t2/t5: dominant bar in 3/3 subsamples "
                             "(PointMaze/AntMaze coverage; our walled domain is synthetic)"})


# ------------------------------------------------------------------ winding
@st.composite
def closed_paths(draw):
    """(polygon (n, 2), hole (2,), loops k, loop radius factor, perturbation seed)."""
    n = draw(st.integers(3, 25))
    pts = np.array([[draw(st.floats(-10, 10)), draw(st.floats(-10, 10))] for _ in range(n)])
    hole = np.array([draw(st.floats(-8, 8)), draw(st.floats(-8, 8))])
    return dict(path=pts, hole=hole, k=draw(st.integers(-3, 3)), j=draw(st.integers(0, n - 1)),
                rho=draw(st.floats(0.1, 0.9)), seed=draw(st.integers(0, 2**31 - 1)))


def _seg_dist(path, q):
    """Distance from q to the closed polygon ``path``."""
    a, b = path, np.roll(path, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - q, axis=1)))


def _insert_loops(path, j, centre, radius, k, m=24):
    """Insert at vertex j an excursion: out to the circle around ``centre``, k full turns
    (sign = direction), back along the same spoke."""
    if k == 0:
        return path
    ang0 = math.atan2(path[j, 1] - centre[1], path[j, 0] - centre[0])
    ang = ang0 + np.sign(k) * np.linspace(0, 2 * np.pi * abs(k), m * abs(k) + 1)
    loop = np.column_stack([centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang)])
    return np.vstack([path[:j + 1], loop, path[j:]])


def _winding_prop(case, wn):
    path, hole = case["path"], case["hole"]
    dist = _seg_dist(path, hole)
    assume(dist > 1e-3)
    w = wn(path, hole, closed=True)
    integer = abs(w - round(w)) < 1e-9
    # (ii) perturb every vertex by less than dist/2: the straight-line homotopy avoids the hole
    rng = np.random.default_rng(case["seed"])
    d = rng.normal(size=path.shape)
    d *= (0.49 * dist * rng.uniform(0, 1, (len(path), 1))) / np.linalg.norm(d, axis=1, keepdims=True)
    w_pert = wn(path + d, hole, closed=True)
    # (iii) k loops around the hole (circle of radius rho·|v_j − hole| around the hole: the
    # spoke from v_j runs radially and does not cross the hole)
    vj = path[case["j"]]
    R = np.linalg.norm(vj - hole)
    w_loops = wn(_insert_loops(path, case["j"], hole, case["rho"] * R, case["k"]), hole, closed=True)
    # (iv) k loops around a point beside the spoke that the small circle does not enclose
    c2 = vj + 0.25 * dist * np.array([1.0, 0.0])
    w_far = wn(_insert_loops(path, case["j"], c2, 0.2 * dist, case["k"]), hole, closed=True)
    ok = (integer and round(w_pert) == round(w) and abs(w_pert - round(w_pert)) < 1e-9
          and abs(w_loops - (round(w) + case["k"])) < 1e-9 and abs(w_far - round(w)) < 1e-9)
    return ok, dict(w=w, perturbed=w_pert, with_loops=w_loops, k=case["k"], far_loops=w_far)


def route_references(trajs, hole, *, winding=winding_number):
    """Route classes of the coverage (signature relative to the first trajectory), and per
    class the median path (trajectories resampled to 60 points by arc length) and its
    accumulated winding (turns)."""
    def resample(p, K=60):
        s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        s = s / s[-1]
        u = np.linspace(0, 1, K)
        return np.column_stack([np.interp(u, s, p[:, 0]), np.interp(u, s, p[:, 1])])
    sig = np.array([route_signature(t, trajs[0], hole) for t in trajs])
    classes = sorted(set(sig.tolist()))
    refs = [np.median(np.stack([resample(t) for t, s in zip(trajs, sig) if s == c]), axis=0)
            for c in classes]
    return classes, sig, refs, [float(winding(r, hole)) for r in refs]


def dither_paths(rng, n, final_route, *, amplitude, dithers=2, other_side=False):
    """Noisy paths that go to the fork, dither ``dithers`` times up and down by
    ``amplitude`` along the obstacle's near face, then follow ``final_route`` (the other
    route when ``other_side``) to the goal (WalledDomain waypoint followers)."""
    wps = [FORK]
    for _ in range(dithers):
        wps += [(FORK[0], FORK[1] + amplitude), (FORK[0], FORK[1] - amplitude)]
    wps += [FORK]
    route = ROUTES[1 - final_route] if other_side else ROUTES[final_route]
    dom = WalledDomain(**_BOX, routes=(tuple(wps) + route,))
    return [t[:, :2] for t in dom.trajectories(rng, n, step=STEP)]


def lock_check(dith, gen_paths, hole, a, refs, cls_of, *, lock=winding_lock,
               cumulative=cumulative_winding):
    """The route-lock part of the claim's check. ``dith``: (amplitude, route, path) of
    fork-dithering paths that end on ``route``; ``gen_paths``: (route, path) of paths committed
    to ``route`` that physically take the other one; ``cls_of[route]`` = the data class the
    lock commits to. OK iff the winding lock makes zero switches on ``dith`` where the
    geometric lock switches, and exactly one switch, to the class taken, on ``gen_paths``.
    None when the route windings are not discriminating (the lock would fall back)."""
    rows, gen = [], []
    for amp, route, p in dith:
        c0 = cls_of[route]
        wl = lock(p, hole, a, c0, hysteresis=HYSTERESIS, winding=cumulative)
        if wl is None:
            return None
        gl = geometric_lock(p, refs, c0, margin=GEO_MARGIN)
        rows.append(dict(amplitude=amp, route=route, winding=count_switches(wl),
                         geometric=count_switches(gl)))
    for route, p in gen_paths:   # committed to one route, physically takes the other
        c0 = cls_of[route]
        wl = lock(p, hole, a, c0, hysteresis=HYSTERESIS, winding=cumulative)
        if wl is None:
            return None
        gen.append(dict(route=route, winding=count_switches(wl), final=int(wl[-1]),
                        taken=cls_of[1 - route],
                        geometric=count_switches(geometric_lock(p, refs, c0, margin=GEO_MARGIN))))
    w_total = sum(r["winding"] for r in rows)
    g_total = sum(r["geometric"] for r in rows)
    control_ok = all(g["winding"] == 1 and g["final"] == g["taken"] for g in gen)
    return {"ok": bool(w_total == 0 and g_total > 0 and control_ok and cls_of[0] != cls_of[1]),
            "rows": rows, "control": gen, "winding switches": w_total, "geometric switches": g_total,
            "geometric paths": sum(r["geometric"] > 0 for r in rows), "genuine change ok": control_ok}


def winding_control(dith, gen_paths, hole, a, refs, cls_of, *, lock=winding_lock,
                    cumulative=cumulative_winding, check=None) -> dict:
    """The same lock check on the same paths with the two route labels swapped (every path
    committed to the class of the route it does not take). ``discriminates`` is True iff the
    check fails there."""
    check = check or lock_check
    swapped = [cls_of[1], cls_of[0]]
    L = check(dith, gen_paths, hole, a, refs, swapped, lock=lock, cumulative=cumulative)
    res = ({"passed": False, "note": "route windings not discriminating"} if L is None else
           {"passed": L["ok"], "winding switches on dithering paths": L["winding switches"],
            "genuine-change paths with exactly one switch to the class taken":
                f"{sum(g['winding'] == 1 and g['final'] == g['taken'] for g in L['control'])}/{len(L['control'])}"})
    return {"what": ("negative control: the same route-lock check on the same synthetic paths with the "
                     "route labels swapped (each path committed to the class of the route it does not "
                     "take). A lock committed to the wrong side must switch on the way, so 'zero "
                     "switches on dithering paths, exactly one on genuine side changes' should fail. "
                     "The closed-path property part does not depend on labels and is not re-run."),
            "result": res, "discriminates": not res["passed"]}


@claim("T3.h1.winding", kind="P/E", paper="app:h1 (winding-number route lock)",
       statement="the winding-number signature is an integer that changes only on circumnavigation; the half-turn-hysteresis winding lock makes zero route switches on fork-dithering paths where the nearest-waypoint lock switches",
       code=("topogates.homology.winding_number", "topogates.homology.cumulative_winding",
             "topogates.homology.winding_lock", "topogates.homology.geometric_lock"),
       depends=("T3.h1.maze",),
       node="app:h1")
def winding(ctx, *, winding_fn=winding_number, cumulative=cumulative_winding, lock=winding_lock):
    out = run_property(closed_paths(), lambda c: _winding_prop(c, winding_fn), ctx=ctx,
                       tag="T3.h1.winding")
    # route lock on synthetic paths; hole and routes from the coverage only
    trajs = maze_data(ctx)
    B = h1_barcode(np.vstack(trajs))
    hole = B.locations[0]
    classes, sig, refs, a = route_references(trajs, hole, winding=winding_fn)
    if len(classes) != 2:
        return Evidence(passed=False, measured=f"expected 2 route classes, found {classes}",
                        tried="route classification of the maze coverage")
    # the planned route ↔ data class: the class whose median path is nearest the route's middle waypoint
    cls_of = [int(np.argmin([np.min(np.linalg.norm(r - np.asarray(R[1]), axis=1)) for r in refs]))
              for R in ROUTES]
    rng = ctx.rng("T3.h1.winding/paths")
    per = 4 if ctx.quick else 10
    dith = [(amp, route, p) for amp in (1.5, 2.0, 2.5) for route in (0, 1)
            for p in dither_paths(rng, per, route, amplitude=amp)]
    gen_paths = [(route, p) for route in (0, 1)
                 for p in dither_paths(rng, per, route, amplitude=1.5, other_side=True)]
    L = lock_check(dith, gen_paths, hole, a, refs, cls_of, lock=lock, cumulative=cumulative)
    if L is None:    # not discriminating: the lock would fall back; counts as failure here
        return Evidence(passed=False, tried=out.tried + "; winding lock on the maze routes",
                        measured={"property": out.message,
                                  "lock": f"route windings {a} not discriminating"},
                        counterexample=out.counterexample)
    rows, gen = L["rows"], L["control"]
    w_total, g_total, g_paths = L["winding switches"], L["geometric switches"], L["geometric paths"]
    passed = bool(out.passed and L["ok"])
    control = winding_control(dith, gen_paths, hole, a, refs, cls_of, lock=lock, cumulative=cumulative)
    return Evidence(
        passed=passed, control=control,
        measured={"property": out.message if not out.passed else f"held on {out.n_examples} closed paths",
                  "route signatures of the coverage": {int(c): int(np.sum(sig == c)) for c in classes},
                  "route windings (turns)": [round(v, 3) for v in a],
                  "fork-dithering paths": len(rows),
                  "route switches, winding lock": w_total,
                  "route switches, geometric lock": f"{g_total} ({g_paths}/{len(rows)} paths switch)",
                  "genuine route change (built-in positive case): winding lock switched exactly once":
                      f"{sum(g['winding'] == 1 and g['final'] == g['taken'] for g in gen)}/{len(gen)}",
                  "swapped route labels (control) pass": control["result"]["passed"]},
        tried=(f"{out.n_examples} hypothesis closed paths; {len(rows)} dithering + {len(gen)} "
               f"genuine-change paths; control: the same paths with swapped route labels"),
        counterexample=out.counterexample,
        explanation=("Zero switches on paths that never pass the hole on the other side is what the "
                     "lock's construction guarantees (their accumulated winding stays within a quarter "
                     "turn of the decision midpoint); the check shows the geometric lock does switch on "
                     "the same paths and that the winding lock still switches on a genuine change of side."),
        details={"hole point (from the H1 readout)": [round(float(v), 3) for v in hole],
                 "rows": rows, "control": gen,
                 "paper": "t4: geometric 17 (4/7/6) / 26 (6/12/8) switches vs 0 for the winding lock "
                          "(live Humanoid rollouts; not reproduced here)"})
