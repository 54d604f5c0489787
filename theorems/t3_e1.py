"""T3 — E1 mechanism invariance on the two-corridor grid (``app:strategic``, ``tab:e1``,
``fig:mechinv``, ``lem:mech-inv``, ``rem:mech-inv-scope`` (ii)–(iii)).

The paper's experiment, as specified in ``app:strategic``: a 20 × 20 grid whose goal room
is entered only through the single-cell neck (10, 15), reached by two disjoint,
equal-length corridors; four regimes (M mixed, A left only, B right only, BLK left
corridor walled off), 200 trajectories each with 25 % random-neighbour noise
(seed 20260819); the main-chain filtration on the covered-cell graph (multi-source
Dijkstra r, shell cardinality, min_pts = 1, 64 bins, Gaussian detrending, sublevel
persistence, kneedle elbow); hits at ±1 bin; then the executor swap (50 trials per
condition, 5 % slip, seed 20260820).

What the text leaves open and how it is settled here (primary = "literal reading"):

=================  ========================  =============================================
open choice        primary (literal)         varied in the sensitivity grid
=================  ========================  =============================================
layout details     one-row halls             two-row halls (``topogates.envs.grid``)
r measured from    the goal room (its        the goal cell (10, 18)
                   covered cells: the
                   "multi-source" sources;
                   only then is the neck
                   shell of cardinality one,
                   as ``tab:e1`` states)
σ (bins)           4 (rem:t3-empirical (iii)) 2, 8
filtered values    m̂_det (def:persist)       log m̂_det (the project's main-chain default)
knee rule          topogates kneedle:        kneed's knee (``kneed.KneeLocator``): τ = the
                   τ = smallest survivor      last point before the jump (lower edge)
                   (upper edge of the gap)
=================  ========================  =============================================

Bars entering the elbow: all H0 bars of the curve, the essential one (sea-level
convention) included; no trivial zones (``app:strategic`` names none, and the project's
goal-funnel zone -- the first two measured shells -- would exclude the neck shell by rule).

What follows from the construction and is therefore *not* evidence:

* B == BLK bit-for-bit: the B mechanism's cells are exactly the BLK world's free cells
  and every regime draws the same random numbers (``topogates.envs.grid``); the
  readout of identical data is identical. Asserted, reported, not counted.
* The executor-swap counts: with the left corridor walled off the left executor has no
  path (0/50 by construction); with a path, 5 % slip and a 200-step budget a 31-step
  route does not fail (50/50). The only thing the swap tests is that the detected
  waypoint lies on both routes.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from theorems.claims import Evidence, claim, within
from theorems.rederive import as_registry_json, compare_values, describe
from theorems.store import RegistryPayload, arrays_sha256, read_registry, registry_writer
from topogates.carrier import radial_coordinate
from topogates.envs.grid import (E1_SEED, REGIMES, SWAP_SEED, covered_cell_graph, e1_layout,
                                 e1_readout, executor_swap, generate_regime)
from topogates.persistence import kneedle_elbow
from topogates.shells import shell_assign

__all__ = ["PRIMARY", "SENSITIVITY_AXES", "PAPER_E1", "PAPER_SWAP", "kneed_elbow", "goal_nodes",
           "regime_data", "e1_table", "sensitivity_grid", "detected_waypoint"]

N_TRAJ = 200
BINS = 64
MIN_PTS = 1
#: the primary ("literal") configuration; see the module docstring
PRIMARY = dict(layout="literal", r_from="room", sigma_bins=4.0, domain="linear", knee="kneedle")
SENSITIVITY_AXES = dict(layout=("literal", "thick"), r_from=("room", "cell"),
                        sigma_bins=(2.0, 4.0, 8.0), domain=("linear", "log"),
                        knee=("kneedle", "kneed"))

#: tab:e1 as printed
PAPER_E1 = {"M": dict(persistence=3.74, tau=0.45, ratio=8.3, verdict="neck shell, adjacent"),
            "A": dict(persistence=4.16, tau=0.68, ratio=6.1, verdict="neck shell, adjacent"),
            "B": dict(persistence=5.07, tau=0.60, ratio=8.5, verdict="neck shell, adjacent"),
            "BLK": dict(persistence=5.07, tau=0.60, ratio=8.5, verdict="neck shell, adjacent")}
PAPER_RATIOS = {k: v["ratio"] for k, v in PAPER_E1.items()}
#: fixed before the first run: the paper's noise realization (RNG stream, tie-breaking)
#: and layout details are not reproducible, so digits cannot be expected to match; a
#: ratio within 25 % is read as "the same" (the substance is "an order of magnitude
#: above the elbow", rem:mech-inv-scope (iii))
RATIO_TOL = {"rtol": 0.25}
PAPER_SWAP = {"left/open": 50, "left/blocked": 0, "right/blocked": 50}
REG_TOL = {"**": {"atol": 1e-12, "rtol": 1e-9}}


# ------------------------------------------------------------------ pieces
def kneed_elbow(lifetimes) -> float:
    """The knee of ``kneed.KneeLocator`` on the sorted lifetimes (convex, increasing,
    offline, S = 1): the *last point before the jump*. Survivors stay ``pers >= τ``, so
    the knee point itself survives as an elbow-tied marginal. ``+inf`` if kneed finds
    no knee. (The sensitivity variant of the knee rule.)"""
    from kneed import KneeLocator
    s = np.sort(np.asarray(lifetimes, dtype=float))
    if s.size < 3:
        return kneedle_elbow(s)
    kl = KneeLocator(np.arange(s.size), s, curve="convex", direction="increasing",
                     online=False, S=1.0)
    return float(kl.knee_y) if kl.knee_y is not None else float("inf")


ELBOWS = {"kneedle": kneedle_elbow, "kneed": kneed_elbow}


def goal_nodes(layout, cells, r_from: str) -> np.ndarray:
    """Sources of the multi-source Dijkstra: the covered goal-room cells (``"room"``) or
    the goal cell (``"cell"``). Uses the goal region's definition only, never the walls."""
    cells = np.asarray(cells)
    if r_from == "room":
        (x0, x1), (y0, y1) = layout.goal_room
        m = (cells[:, 0] >= x0) & (cells[:, 0] <= x1) & (cells[:, 1] >= y0) & (cells[:, 1] <= y1)
    elif r_from == "cell":
        m = (cells[:, 0] == layout.goal[0]) & (cells[:, 1] == layout.goal[1])
    else:
        raise ValueError(f"r_from: expected 'room' or 'cell', got {r_from!r}")
    out = np.flatnonzero(m)
    if out.size == 0:
        raise ValueError("r_from: no covered cell in the goal region")
    return out


_DATA: dict = {}


def regime_data(layout_variant: str, regime: str):
    """(layout, trajectories, mechanisms, world, cells, graph) for one regime; memoised
    in-process (deterministic: fixed seed, no ctx dependence)."""
    key = (layout_variant, regime)
    if key not in _DATA:
        layout = e1_layout(layout_variant)
        trajs, mechs, world = generate_regime(layout, regime, n=N_TRAJ, seed=E1_SEED)
        cells, graph = covered_cell_graph(trajs, layout.size)
        _DATA[key] = (layout, trajs, mechs, world, cells, graph)
    return _DATA[key]


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _row(R) -> dict:
    row = R.row()
    row["tau"] = _finite_or_none(row["tau"])
    row["ratio"] = _finite_or_none(row["ratio"])
    row["survives"] = bool(R.tau is not None and R.strongest.persistence >= R.tau)
    row["load_bearing"] = bool(R.strongest.persistence > R.tau)
    row["persistences"] = sorted(float(b.persistence) for b in R.bars)
    return row


def readout(config: dict, regime: str, *, radial=radial_coordinate, elbow=None):
    layout, _, _, _, cells, graph = regime_data(config["layout"], regime)
    return e1_readout(cells, graph, goal_nodes(layout, cells, config["r_from"]), layout.neck,
                      bins=BINS, sigma_bins=config["sigma_bins"], domain=config["domain"],
                      min_pts=MIN_PTS, radial=radial,
                      elbow=elbow if elbow is not None else ELBOWS[config["knee"]])


def e1_table(config: dict = PRIMARY, *, radial=radial_coordinate, elbow=None) -> dict:
    """The four rows of ``tab:e1`` under ``config``."""
    rows = {reg: _row(readout(config, reg, radial=radial, elbow=elbow)) for reg in REGIMES}
    return dict(config=dict(config, bins=BINS, min_pts=MIN_PTS), rows=rows,
                all_hit=all(r["hit"] for r in rows.values()),
                all_survive=all(r["survives"] for r in rows.values()))


def sensitivity_grid() -> list:
    out = []
    keys = list(SENSITIVITY_AXES)
    for combo in itertools.product(*SENSITIVITY_AXES.values()):
        cfg = dict(zip(keys, combo))
        t = e1_table(cfg)
        out.append(dict(config=cfg, all_hit=t["all_hit"], all_survive=t["all_survive"],
                        rows={reg: {k: r[k] for k in ("persistence", "tau", "ratio", "strongest_bin",
                                                      "neck_bin", "hit", "survives", "load_bearing",
                                                      "survivors", "neck_cardinality")}
                              for reg, r in t["rows"].items()}))
    return out


def construction_facts() -> dict:
    """Facts of the construction (asserted at layout build time or by identity of data)."""
    out = {}
    for variant in SENSITIVITY_AXES["layout"]:
        layout, _, mechs_M, _, _, _ = regime_data(variant, "M")
        tB = regime_data(variant, "B")[1]
        tBLK = regime_data(variant, "BLK")[1]
        out[variant] = dict(
            route_length=layout.route_length,
            M_split=dict(left=mechs_M.count("left"), right=mechs_M.count("right")),
            B_equals_BLK=bool(len(tB) == len(tBLK) and all(np.array_equal(a, b) for a, b in zip(tB, tBLK))),
            n_covered={reg: int(len(regime_data(variant, reg)[4])) for reg in REGIMES})
    return out


def detected_waypoint(config: dict = PRIMARY, regime: str = "M", *, radial=radial_coordinate,
                      elbow=None) -> tuple:
    """The strategic waypoint: the covered cell of the strongest valley's shell closest
    to the shell's coordinate-wise median (the project's gate-xy rule, ``app:impl``)."""
    layout, _, _, _, cells, _ = regime_data(config["layout"], regime)
    R = readout(config, regime, radial=radial, elbow=elbow)
    shell = np.flatnonzero(shell_assign(R.radial, R.edges) == R.strongest.birth_index)
    med = np.median(cells[shell], axis=0)
    j = shell[int(np.argmin(np.abs(cells[shell] - med).sum(axis=1)))]
    return int(cells[j, 0]), int(cells[j, 1])


def _data_hashes() -> dict:
    out = {}
    for variant in SENSITIVITY_AXES["layout"]:
        for reg in REGIMES:
            trajs = regime_data(variant, reg)[1]
            out[f"{variant}/{reg}"] = arrays_sha256({"cells": np.vstack(trajs),
                                                     "lengths": np.array([len(t) for t in trajs])})
    return out


# ------------------------------------------------------------------ registry
@registry_writer("e1_grid", description="E1 grid: tab:e1 under the literal reading, sensitivity grid, executor swap")
def write_e1_grid(ctx):
    wp = detected_waypoint()
    swap = executor_swap(e1_layout(PRIMARY["layout"]), wp, trials=50, seed=SWAP_SEED)
    values = dict(primary=e1_table(), sensitivity=sensitivity_grid(),
                  construction=construction_facts(),
                  swap=dict(waypoint=list(wp), trials=swap.trials, successes=swap.successes,
                            infeasible=swap.infeasible, max_steps=swap.max_steps, slip=0.05))
    config = dict(n_traj=N_TRAJ, bins=BINS, min_pts=MIN_PTS, noise=0.25, primary=PRIMARY,
                  axes={k: list(v) for k, v in SENSITIVITY_AXES.items()}, swap_trials=50,
                  swap_slip=0.05, swap_max_steps=200)
    return RegistryPayload(values=values, config=config, seeds=[E1_SEED, SWAP_SEED],
                           data_sha256=_data_hashes(), tolerances=REG_TOL)


def _side_by_side(rows: dict) -> dict:
    out = {}
    for reg, r in rows.items():
        p = PAPER_E1[reg]
        ours_verdict = ("neck shell" if r["strongest_bin"] == r["neck_bin"] else
                        "neck shell, adjacent" if r["hit"] else
                        f"bin {r['strongest_bin']} (neck bin {r['neck_bin']})")
        out[reg] = {"persistence (ours | paper)": [round(r["persistence"], 3), p["persistence"]],
                    "tau (ours | paper)": [None if r["tau"] is None else round(r["tau"], 3), p["tau"]],
                    "ratio (ours | paper)": [None if r["ratio"] is None else round(r["ratio"], 2), p["ratio"]],
                    "verdict (ours | paper)": [ours_verdict, p["verdict"]],
                    "survivor bins (ours)": r["survivors"]}
    return out


def _ok(g) -> bool:
    """The claim's criterion in one configuration: hit and survival in all 4 regimes."""
    return bool(g["all_hit"] and g["all_survive"])


def _ratio_range(grid, pred) -> list | None:
    vals = [r["ratio"] for g in grid if pred(g) for r in g["rows"].values() if r["ratio"] is not None]
    return [round(min(vals), 2), round(max(vals), 2)] if vals else None


_PATTERN = "of those, the paper's survivor pattern (neck + 1 elbow-tied marginal) in all 4"


def _sensitivity_summary(grid: list) -> dict:
    n = len(grid)
    ok = [g for g in grid if _ok(g)]
    by_axis = {}
    for axis, levels in SENSITIVITY_AXES.items():
        by_axis[axis] = {str(lv): f"{sum(_ok(g) for g in grid if g['config'][axis] == lv)}/"
                                  f"{sum(1 for g in grid if g['config'][axis] == lv)}"
                         for lv in levels}
    two = [g for g in ok if all(len(r["survivors"]) == 2 for r in g["rows"].values())]
    lb = [g for g in ok if all(r["load_bearing"] for r in g["rows"].values())]
    return {"configs where the strongest valley is at the neck (±1 bin) and survives, all 4 regimes":
                f"{len(ok)}/{n}",
            "the same, by axis level": by_axis,
            "ratio range over those configs": _ratio_range(grid, _ok),
            "ratio range, knee rule 'kneedle' / 'kneed'": {
                k: _ratio_range(grid, lambda g, k=k: _ok(g) and g["config"]["knee"] == k)
                for k in SENSITIVITY_AXES["knee"]},
            "of those, strongest load-bearing (pers > τ) in all 4": f"{len(lb)}/{len(ok)}",
            _PATTERN: [g["config"] for g in two]}


def _explanation(rows: dict, grid: list) -> str:
    """Prose built from the measurements (no number typed in by hand)."""
    summ = _sensitivity_summary(grid)
    room = [g for g in grid if g["config"]["r_from"] == "room"]
    cell = [g for g in grid if g["config"]["r_from"] == "cell"]
    hit_room = sum(g["all_hit"] for g in room)
    hit_cell = sum(g["all_hit"] for g in cell)
    ratios = sorted({round(r["ratio"], 2) for r in rows.values() if r["ratio"] is not None})
    kneed = summ["ratio range, knee rule 'kneedle' / 'kneed'"]["kneed"]
    cell_card = sorted({r["neck_cardinality"] for g in cell for r in g["rows"].values()})
    lb = all(r["load_bearing"] for r in rows.values())
    return (
        f"Localization reproduces: with r from the goal room the strongest valley is at the neck "
        f"(±1 bin) in all four regimes in {hit_room}/{len(room)} configurations (layout, σ, value "
        f"domain, knee rule); with r from the goal cell in {hit_cell}/{len(cell)} (the neck shell then "
        f"holds {cell_card} cells, not one). The ratios do not reproduce: primary (project kneedle, "
        f"τ = smallest survivor) ratios {ratios} vs the paper's "
        f"{min(PAPER_RATIOS.values())}–{max(PAPER_RATIOS.values())}; "
        + ("the neck is the sole survivor and elbow-tied (pers = τ), i.e. a marginal instance under "
           "lem:mech-inv (b)'s strict rule; " if not lb else "")
        + f"with kneed's knee (the last point before the jump) the ratios are {kneed} and the "
          f"paper's survivor pattern (neck + one elbow-tied marginal far out) appears in all four "
          f"regimes in {len(summ[_PATTERN])} configurations. B = BLK bit-for-bit follows from the "
          f"construction (identical data) and is not counted as evidence.")


# ------------------------------------------------------------------ claims
@claim("T3.mechinv.e1", kind="E", paper="app:strategic, tab:e1, fig:mechinv, lem:mech-inv",
       statement="E1 grid, 4 regimes (M, A, B, BLK): the strongest persistent valley survives the elbow and lies within ±1 bin of the neck shell; ratio to the elbow (paper 8.3×/6.1×/8.5×/8.5×)",
       code=("topogates.envs.grid.generate_regime", "topogates.envs.grid.covered_cell_graph",
             "topogates.envs.grid.e1_readout", "topogates.carrier.radial_coordinate",
             "topogates.persistence.kneedle_elbow"),
       registry="e1_grid", reference=PAPER_RATIOS, tolerance=RATIO_TOL,
       tolerance_reason="the paper's noise realization and layout details are not reproducible; 25% relative, fixed before the run")
def mechinv_e1(ctx, *, radial=radial_coordinate, elbow=None, goal_from=None):
    """Primary (literal) reading live, compared with the frozen registry; sensitivity grid
    recomputed and compared too. ``radial`` / ``elbow`` / ``goal_from`` are the negative
    tests' injection points (``goal_from`` replaces the primary's r source)."""
    doc = read_registry("e1_grid", registry_dir=ctx.registry_dir)
    cfg = dict(PRIMARY) if goal_from is None else dict(PRIMARY, r_from=goal_from)
    live = e1_table(cfg, radial=radial, elbow=elbow)
    live_json = dict(live, config=dict(live["config"]))
    ctx.log("T3.mechinv.e1: sensitivity grid (48 configurations × 4 regimes)")
    grid = sensitivity_grid()
    cons = construction_facts()
    # every stored value but the swap (T3.mechinv.swap re-runs that) against its live
    # recomputation, under the registry's frozen tolerances
    diff = compare_values(doc.values, as_registry_json({"primary": live_json, "sensitivity": grid,
                                                        "construction": cons}, doc.path),
                          doc.tolerances or REG_TOL)
    rows = live["rows"]
    ours_ratio = {reg: r["ratio"] for reg, r in rows.items()}
    agrees = (all(v is not None for v in ours_ratio.values())
              and within(ours_ratio, PAPER_RATIOS, RATIO_TOL))
    passed = bool(live["all_hit"] and live["all_survive"] and diff.ok
                  and all(c["B_equals_BLK"] for c in cons.values()))
    lb = {reg: r["load_bearing"] for reg, r in rows.items()}
    measured = {"tab:e1 side by side (primary = literal reading)": _side_by_side(rows),
                "hit in all 4 regimes": live["all_hit"],
                "strongest survives the elbow in all 4": live["all_survive"],
                "strongest load-bearing (pers > τ)": lb,
                "neck shell cardinality 1 and global minimum": {reg: bool(r["neck_cardinality"] == 1 and r["neck_is_global_min"]) for reg, r in rows.items()},
                "M split left/right (paper 99/101)": cons[PRIMARY["layout"]]["M_split"],
                "sensitivity": _sensitivity_summary(grid),
                "registry": describe(diff)}
    explanation = _explanation(rows, grid)
    return Evidence(passed=passed, measured=measured, reference=PAPER_RATIOS, tolerance=RATIO_TOL,
                    agrees=bool(agrees),
                    tried=f"4 regimes × {N_TRAJ} trajectories, primary + {len(grid)} sensitivity "
                          f"configurations, against the frozen registry",
                    explanation=explanation,
                    details={"primary rows": rows, "construction (not evidence)": cons,
                             "construction note": "B == BLK: the B mechanism's cells are exactly the "
                             "BLK world's free cells and all regimes draw the same random numbers; "
                             "identical data give identical readouts. Follows from the construction.",
                             "sensitivity grid": grid})


@claim("T3.mechinv.swap", kind="E", paper="app:strategic (executor demonstration), fig:mechinv (c)",
       statement="executor swap with the detected neck as sole waypoint: left pre-block 50/50, left post-block 0/50, right post-block 50/50",
       code=("topogates.envs.grid.executor_swap",), registry="e1_grid",
       reference=PAPER_SWAP, tolerance={"atol": 0},
       tolerance_reason="counts of 50 trials; exact", depends=("T3.mechinv.e1",))
def mechinv_swap(ctx, *, waypoint=None, executor=executor_swap):
    """The waypoint is the neck detected by the primary readout (M regime) unless
    ``waypoint`` is injected; ``executor`` is injectable too."""
    doc = read_registry("e1_grid", registry_dir=ctx.registry_dir)
    wps = {reg: detected_waypoint(PRIMARY, reg) for reg in REGIMES}
    wp = wps["M"] if waypoint is None else tuple(waypoint)
    res = executor(e1_layout(PRIMARY["layout"]), wp, trials=50, seed=SWAP_SEED)
    fresh = dict(waypoint=list(res.waypoint), trials=res.trials, successes=res.successes,
                 infeasible=res.infeasible, max_steps=res.max_steps, slip=0.05)
    sdiff = compare_values(doc.values, as_registry_json({"swap": fresh}, doc.path), doc.tolerances or REG_TOL)
    same_as_frozen = sdiff.ok
    counts = {k: f"{v}/{res.trials}" for k, v in res.successes.items()}
    agrees = within(res.successes, PAPER_SWAP, {"atol": 0})
    passed = bool(agrees and same_as_frozen)
    return Evidence(passed=passed,
                    measured={"successes": counts, "no feasible path": res.infeasible,
                              "waypoint": list(res.waypoint),
                              "detected waypoint per regime": {k: list(v) for k, v in wps.items()},
                              "registry": describe(sdiff)},
                    reference=PAPER_SWAP, tolerance={"atol": 0}, agrees=bool(agrees),
                    tried="3 conditions × 50 trials (seed 20260820, 5% slip, 200-step budget)",
                    explanation=(
                        "The counts follow from the construction once the waypoint is the neck: the "
                        "left executor has no path when its corridor is walled off (0/50, every trial "
                        "infeasible), and a feasible 31-step route with 5% slip does not fail in 200 "
                        "steps (50/50). What is tested is the detected waypoint: it is the neck in every "
                        "regime, which lies on both routes; a waypoint off the surviving route fails."))
