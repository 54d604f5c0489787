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
from topogates.envs.grid import (E1_SEED, REGIMES, SWAP_SEED, GridLayout, bfs_distance,
                                 covered_cell_graph, e1_layout, e1_readout, executor_swap,
                                 generate_regime, mechanism_mask)
from topogates.gates import TIE_FACTOR, elbow_tied
from topogates.persistence import kneedle_elbow
from topogates.shells import shell_assign

__all__ = ["PRIMARY", "SENSITIVITY_AXES", "PAPER_E1", "PAPER_SWAP", "kneed_elbow", "goal_nodes",
           "regime_data", "e1_table", "sensitivity_grid", "detected_waypoint", "load_bearing",
           "e1_statement", "OpenRoomLayout", "open_room_readouts", "e1_no_neck_control",
           "SWAP_CONTROL_WAYPOINTS", "swap_control", "is_cut_cell", "open_room_layout"]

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
    # stored field: the paper's literal reading (strictly above τ); the claim counts
    # load-bearing survivors with topogates.gates.elbow_tied (see load_bearing below)
    row["load_bearing"] = bool(R.strongest.persistence > R.tau)
    row["persistences"] = sorted(float(b.persistence) for b in R.bars)
    return row


_READOUTS: dict = {}


def readout(config: dict, regime: str, *, radial=radial_coordinate, elbow=None):
    """The E1 readout of one regime under ``config``; memoised in-process for the default
    pieces (deterministic data, pure readout), recomputed whenever one is injected."""
    key = (tuple(sorted(config.items())), regime) if (radial is radial_coordinate
                                                      and elbow is None) else None
    if key is not None and key in _READOUTS:
        return _READOUTS[key]
    layout, _, _, _, cells, graph = regime_data(config["layout"], regime)
    R = _readout_of(layout, cells, graph, config, radial=radial, elbow=elbow)
    if key is not None:
        _READOUTS[key] = R
    return R


def _readout_of(layout, cells, graph, config, *, radial=radial_coordinate, elbow=None):
    return e1_readout(cells, graph, goal_nodes(layout, cells, config["r_from"]), layout.neck,
                      bins=BINS, sigma_bins=config["sigma_bins"], domain=config["domain"],
                      min_pts=MIN_PTS, radial=radial,
                      elbow=elbow if elbow is not None else ELBOWS[config["knee"]])


# ------------------------------------------------------------------ load-bearing survivors
#: tie factors reported beside the default (``topogates.gates.TIE_FACTOR``'s comment)
TIE_FACTORS_REPORTED = (1.5, 3.0)


def load_bearing(R, *, rule: str = "tie", tie_factor: float = TIE_FACTOR) -> dict:
    """``lem:mech-inv`` (b) on one E1 readout: the load-bearing survivors (``pers >= τ``,
    minus the elbow-tied marginals of :func:`topogates.gates.elbow_tied`, the project's one
    definition; ``below_max`` = the largest candidate persistence below τ) and the neck
    valley's separation.

    Every H0 bar of the curve is a candidate (E1 has no trivial zones). The *neck valley*
    is the bar of largest persistence born within ±1 bin of the neck's shell (the paper's
    adjacent hit level); ``neck / next`` divides its persistence by the largest persistence
    of every other bar (the paper's τ is such an elbow-tied second valley,
    ``rem:mech-inv-scope`` (iii)). ``sole_neck``: the load-bearing set is exactly the neck
    valley."""
    bars = list(R.bars)
    pers = np.array([b.persistence for b in bars], dtype=float)
    tau = float(R.tau)
    surv = [i for i in range(len(bars)) if pers[i] >= tau]
    below = pers[pers < tau]
    below_max = float(below.max()) if below.size else None
    lb = [i for i in surv if not elbow_tied(float(pers[i]), tau, below_max, rule=rule,
                                            tie_factor=tie_factor)]
    near = [i for i, b in enumerate(bars) if abs(int(b.birth_index) - int(R.neck_bin)) <= 1]
    neck = max(near, key=lambda i: (pers[i], -int(bars[i].birth_index))) if near else None
    others = [float(pers[i]) for i in range(len(bars)) if i != neck]
    nxt = max(others) if others else None
    neck_p = float(pers[neck]) if neck is not None else None
    return dict(rule=rule, tie_factor=float(tie_factor),
                load_bearing_bins=sorted(int(bars[i].birth_index) for i in lb),
                marginal_bins=sorted(int(bars[i].birth_index) for i in surv if i not in lb),
                tau=_finite_or_none(tau), below_max=below_max, neck_bin=int(R.neck_bin),
                neck_valley_bin=None if neck is None else int(bars[neck].birth_index),
                neck_persistence=neck_p,
                neck_load_bearing=bool(neck is not None and neck in lb),
                sole_neck=bool(neck is not None and lb == [neck]),
                neck_over_tau=(neck_p / tau if neck_p is not None and tau > 0 and math.isfinite(tau)
                               else None),
                neck_over_next=(neck_p / nxt if neck_p is not None and nxt else None))


def e1_statement(readouts: dict, *, rule: str = "tie", tie_factor: float = TIE_FACTOR) -> dict:
    """The claim's criterion on one world's four readouts (``{regime: E1Readout}``): in
    every regime the strongest valley is within ±1 bin of the neck shell *and* the
    load-bearing survivor set is exactly that neck valley (hence the same, geometry-defined
    set for every mechanism, ``lem:mech-inv`` (b))."""
    per = {}
    for reg, R in readouts.items():
        lb = load_bearing(R, rule=rule, tie_factor=tie_factor)
        per[reg] = dict(lb, strongest_bin=int(R.strongest.birth_index), hit=bool(R.hit),
                        ok=bool(R.hit and lb["sole_neck"]))
    return dict(rule=rule, tie_factor=float(tie_factor), rows=per,
                ok=bool(per and all(r["ok"] for r in per.values())))


# ------------------------------------------------------------------ the no-neck control
class OpenRoomLayout(GridLayout):
    """Control world: the E1 grid with the goal room's bottom wall opened over the room's
    full width (row ``y = neck_y``, ``x`` over the room), so the room has five entrances and
    the neck cell is an ordinary cell of a 5-cell-wide doorway row. Corridors, halls, start
    zone, goal room and goal are the E1 grid's; both routes stay 31 steps. Built by opening
    cells of a valid E1 layout (whose invariants hold first); the control's own invariants
    (no cut cell at the neck, equal-length routes) are asserted."""

    def __post_init__(self):
        super().__post_init__()                   # the E1 grid, neck invariants asserted
        free = self.free.copy()
        (x0, x1), _ = self.goal_room
        free[x0:x1 + 1, self.neck[1]] = True
        object.__setattr__(self, "free", free)
        no_neck = free.copy()
        no_neck[self.neck] = False
        if not np.isfinite(bfs_distance(no_neck, [self.goal])[tuple(self.start_cells.T)]).all():
            raise ValueError("open-room control: the neck cell must not be a cut cell")
        centre = (int(np.mean(self.start_zone[0])), self.start_zone[1][0])
        lengths = {side: bfs_distance(mechanism_mask(self, free, side), [self.goal])[centre]
                   for side in ("left", "right")}
        if not lengths["left"] == lengths["right"] == self.route_length:
            raise ValueError(f"open-room control: routes must stay {self.route_length} steps, got {lengths}")


def open_room_layout(variant: str = "literal") -> OpenRoomLayout:
    return OpenRoomLayout(halls=e1_layout(variant).halls, variant=f"open-room/{variant}")


def open_room_readouts(config: dict = PRIMARY, *, radial=radial_coordinate, elbow=None) -> dict:
    """The four regimes' readouts in the open-room world, under ``config``: the same
    generator (200 trajectories, 25 % noise, the E1 seed: every trajectory draws the same
    random numbers as in the E1 grid, so the worlds differ only by the opened wall), the
    same covered-cell graph and readout. Data memoised in-process."""
    out = {}
    for reg in REGIMES:
        key = ("open-room", config["layout"], reg)
        if key not in _DATA:
            layout = open_room_layout(config["layout"])
            trajs, mechs, world = generate_regime(layout, reg, n=N_TRAJ, seed=E1_SEED)
            cells, graph = covered_cell_graph(trajs, layout.size)
            _DATA[key] = (layout, trajs, mechs, world, cells, graph)
        layout, _, _, _, cells, graph = _DATA[key]
        out[reg] = _readout_of(layout, cells, graph, config, radial=radial, elbow=elbow)
    return out


def _statement_brief(st: dict) -> dict:
    return {reg: dict(strongest_bin=r["strongest_bin"], neck_bin=r["neck_bin"], hit=r["hit"],
                      load_bearing_bins=r["load_bearing_bins"],
                      neck_shell_valley_persistence=(None if r["neck_persistence"] is None
                                                     else round(r["neck_persistence"], 3)),
                      ok=r["ok"])
            for reg, r in st["rows"].items()}


def e1_no_neck_control(config: dict = PRIMARY, *, radial=radial_coordinate, elbow=None,
                       statement=e1_statement) -> dict:
    """The claim's criterion (:func:`e1_statement`, same readout, same elbow, same marginal
    rule) on the open-room world, where there is no neck: it should fail there.
    ``discriminates`` is True iff it does. The thick-hall variant is reported beside."""
    st = statement(open_room_readouts(config, radial=radial, elbow=elbow))
    other = "thick" if config["layout"] == "literal" else "literal"
    st_other = statement(open_room_readouts(dict(config, layout=other), radial=radial, elbow=elbow))
    return {"what": ("negative control: the same check (readout, elbow, elbow_tied 'tie' rule, "
                     "criterion 'strongest valley at the neck shell ±1 bin and the sole load-bearing "
                     "survivor, in all 4 regimes') on an E1 world whose goal room is open over its "
                     "full 5-cell width (no neck: the neck cell is one of five doorway cells; same "
                     "corridors, halls, seed and 200 trajectories per regime). With no neck there is "
                     "no geometry-defined gate at the neck shell, so the statement should fail."),
            "result": {"passed": st["ok"], "per regime": _statement_brief(st),
                       f"{other} halls (reported, not counted)": {
                           "passed": st_other["ok"], "per regime": _statement_brief(st_other)}},
            "discriminates": not st["ok"]}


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


def _load_bearing_summary(grid: list, statement=e1_statement) -> dict:
    """The claim's criterion (sole load-bearing neck, strongest at the neck, all 4 regimes)
    in every sensitivity configuration, under the 'tie' rule and the literal 'exact' one."""
    out = {}
    for rule in ("tie", "exact"):
        oks = [statement({reg: readout(g["config"], reg) for reg in REGIMES}, rule=rule)["ok"]
               for g in grid]
        by_axis = {axis: {str(lv): f"{sum(o for g, o in zip(grid, oks) if g['config'][axis] == lv)}/"
                                   f"{sum(1 for g in grid if g['config'][axis] == lv)}"
                          for lv in levels}
                   for axis, levels in SENSITIVITY_AXES.items()}
        out[rule] = {"configs": f"{sum(oks)}/{len(grid)}", "by axis level": by_axis}
    return out


def _ratios(st: dict) -> dict:
    """Per regime neck/τ and neck/next, and both against the paper under RATIO_TOL."""
    rows = st["rows"]
    out = {}
    for key, label in (("neck_over_tau", "neck persistence / τ"),
                       ("neck_over_next", "neck persistence / largest non-neck candidate")):
        ours = {reg: r[key] for reg, r in rows.items()}
        ok = all(v is not None for v in ours.values()) and within(ours, PAPER_RATIOS, RATIO_TOL)
        out[label] = {"ours": {reg: None if v is None else round(v, 2) for reg, v in ours.items()},
                      "paper": PAPER_RATIOS, "agrees (rtol 0.25)": bool(ok)}
    return out


def _explanation(rows: dict, grid: list, st: dict, st_exact: dict, ratios: dict,
                 control: dict, lb_grid: dict) -> str:
    """Prose built from the measurements (no number typed in by hand)."""
    room = [g for g in grid if g["config"]["r_from"] == "room"]
    cell = [g for g in grid if g["config"]["r_from"] == "cell"]
    hit_room = sum(g["all_hit"] for g in room)
    hit_cell = sum(g["all_hit"] for g in cell)
    cell_card = sorted({r["neck_cardinality"] for g in cell for r in g["rows"].values()})
    lbb = {reg: r["load_bearing_bins"] for reg, r in st["rows"].items()}
    exb = {reg: r["load_bearing_bins"] for reg, r in st_exact["rows"].items()}
    below = {reg: (None if r["below_max"] is None else round(r["below_max"], 3))
             for reg, r in st["rows"].items()}
    r_tau = ratios["neck persistence / τ"]["ours"]
    r_next = ratios["neck persistence / largest non-neck candidate"]["ours"]
    ctl = control["result"]
    neck_bins = {reg: r["neck_bin"] for reg, r in st["rows"].items()}
    ctl_ok = {k: v["ok"] for k, v in ctl["per regime"].items()}
    return (
        f"Load-bearing survivors (topogates.gates.elbow_tied, rule 'tie', factor {TIE_FACTOR}): "
        f"{lbb} (neck bins {neck_bins}); "
        f"the claim's criterion (strongest at the neck ±1 bin and the sole load-bearing survivor, all "
        f"4 regimes) {'holds' if st['ok'] else 'fails'}. In every regime the neck is the only "
        f"survivor, so kneedle puts τ on it (ratio to τ {r_tau}); it clears the largest "
        f"sub-threshold persistence {below} by {r_next}, so it is not a marginal under the 'tie' "
        f"rule. Under the paper's literal words (rule 'exact': every survivor at τ is marginal) the "
        f"load-bearing sets are {exb}, i.e. no load-bearing gate, and the criterion "
        f"{'holds' if st_exact['ok'] else 'fails'}. Across the 48 sensitivity configurations the "
        f"criterion holds in {lb_grid['tie']['configs']} ('tie') and {lb_grid['exact']['configs']} "
        f"('exact'). The ratios do not reproduce the paper's "
        f"{min(PAPER_RATIOS.values())}–{max(PAPER_RATIOS.values())}: neck/τ {r_tau}, neck over the "
        f"largest non-neck valley (the paper's τ is such an elbow-tied second valley) {r_next}. "
        f"Localization: with r from the goal room the strongest valley is at the neck (±1 bin) in "
        f"all four regimes in {hit_room}/{len(room)} configurations; with r from the goal cell in "
        f"{hit_cell}/{len(cell)} (the neck shell then holds {cell_card} cells, not one). No-neck "
        f"control (goal room open over its full width): the criterion "
        f"{'fails' if not ctl['passed'] else 'still holds'} "
        f"(per regime {ctl_ok}). B = BLK bit-for-bit follows "
        f"from the construction (identical data) and is not counted as evidence.")


# ------------------------------------------------------------------ claims
@claim("T3.mechinv.e1", kind="E", paper="app:strategic, tab:e1, fig:mechinv, lem:mech-inv",
       statement="E1 grid, 4 regimes (M, A, B, BLK): the strongest persistent valley lies within ±1 bin of the neck shell and is the sole load-bearing survivor (lem:mech-inv (b): survivors minus elbow-tied marginals); ratio to the elbow (paper 8.3×/6.1×/8.5×/8.5×)",
       code=("topogates.envs.grid.generate_regime", "topogates.envs.grid.covered_cell_graph",
             "topogates.envs.grid.e1_readout", "topogates.carrier.radial_coordinate",
             "topogates.persistence.kneedle_elbow", "topogates.gates.elbow_tied"),
       registry="e1_grid", reference=PAPER_RATIOS, tolerance=RATIO_TOL,
       tolerance_reason="the paper's noise realization and layout details are not reproducible; 25% relative, fixed before the run (applied to neck/τ and to neck/next alike)",
       node="lem:mech-inv", proof_uses=("thm:t3-app",))
def mechinv_e1(ctx, *, radial=radial_coordinate, elbow=None, goal_from=None,
               statement=e1_statement):
    """Primary (literal) reading live, compared with the frozen registry; sensitivity grid
    recomputed and compared too. ``radial`` / ``elbow`` / ``goal_from`` are the negative
    tests' injection points (``goal_from`` replaces the primary's r source); ``statement``
    is the criterion (:func:`e1_statement`), run on our data and on the no-neck control."""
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
    readouts = {reg: readout(cfg, reg, radial=radial, elbow=elbow) for reg in REGIMES}
    st = statement(readouts)
    st_exact = statement(readouts, rule="exact")
    st_factors = {f: statement(readouts, tie_factor=f)["ok"] for f in TIE_FACTORS_REPORTED}
    ratios = _ratios(st)
    agrees = ratios["neck persistence / τ"]["agrees (rtol 0.25)"]
    ctx.log("T3.mechinv.e1: no-neck control (open goal room, 4 regimes)")
    control = e1_no_neck_control(cfg, radial=radial, elbow=elbow, statement=statement)
    lb_grid = _load_bearing_summary(grid, statement=statement)
    passed = bool(st["ok"] and diff.ok and all(c["B_equals_BLK"] for c in cons.values()))
    measured = {"tab:e1 side by side (primary = literal reading)": _side_by_side(rows),
                "criterion (strongest at the neck ±1 bin and the sole load-bearing survivor, all 4)":
                    {"tie (counted)": st["ok"], "exact (the paper's literal words)": st_exact["ok"],
                     **{f"tie, factor {f}": v for f, v in st_factors.items()}},
                "load-bearing survivor bins (tie | exact)": {
                    reg: [st["rows"][reg]["load_bearing_bins"], st_exact["rows"][reg]["load_bearing_bins"]]
                    for reg in st["rows"]},
                "marginal (elbow-tied) bins, tie": {reg: r["marginal_bins"] for reg, r in st["rows"].items()},
                "separation ratios vs the paper": ratios,
                "hit in all 4 regimes": live["all_hit"],
                "neck shell cardinality 1 and global minimum": {reg: bool(r["neck_cardinality"] == 1 and r["neck_is_global_min"]) for reg, r in rows.items()},
                "M split left/right (paper 99/101)": cons[PRIMARY["layout"]]["M_split"],
                "criterion over the sensitivity grid": lb_grid,
                "sensitivity": _sensitivity_summary(grid),
                "no-neck control": {"passed": control["result"]["passed"],
                                    "discriminates": control["discriminates"]},
                "registry": describe(diff)}
    explanation = _explanation(rows, grid, st, st_exact, ratios, control, lb_grid)
    return Evidence(passed=passed, measured=measured, reference=PAPER_RATIOS, tolerance=RATIO_TOL,
                    agrees=bool(agrees),
                    tried=f"4 regimes × {N_TRAJ} trajectories, primary + {len(grid)} sensitivity "
                          f"configurations, against the frozen registry; no-neck control world "
                          f"(4 regimes × {N_TRAJ})",
                    explanation=explanation, control=control,
                    details={"primary rows": rows, "criterion rows (tie)": st["rows"],
                             "criterion rows (exact)": st_exact["rows"],
                             "ratio tolerance note": "RATIO_TOL (25% relative) was declared with the "
                             "claim before its first run; the same tolerance is applied to both ratio "
                             "readings (neck/τ, neck/next), none chosen after seeing them",
                             "construction (not evidence)": cons,
                             "construction note": "B == BLK: the B mechanism's cells are exactly the "
                             "BLK world's free cells and all regimes draw the same random numbers; "
                             "identical data give identical readouts. Follows from the construction.",
                             "sensitivity grid": grid})


#: control waypoints for the swap: free cells on both executors' routes that are *not* gates
#: (removing one disconnects no start cell from the goal): a goal-room cell beside the neck's
#: column and a top-hall cell on the right route; plus, reported beside, a cell off the
#: surviving route (inside the left corridor)
SWAP_CONTROL_WAYPOINTS = {"goal-room cell (9, 17)": (9, 17), "top-hall cell (15, 14)": (15, 14)}
SWAP_OFF_ROUTE = (2, 8)


def is_cut_cell(layout, cell) -> bool:
    """Does walling off ``cell`` disconnect some start cell from the goal (a must-pass cell
    of the grid's own geometry)? The goal cell and start cells count as cut cells."""
    cell = tuple(int(v) for v in cell)
    if cell == tuple(layout.goal) or any(cell == tuple(c) for c in layout.start_cells):
        return True
    f = layout.free.copy()
    f[cell] = False
    return not bool(np.isfinite(bfs_distance(f, [layout.goal])[tuple(layout.start_cells.T)]).all())


def _swap_pattern(res) -> bool:
    """The claim's count criterion: 50/50, 0/50, 50/50 exactly."""
    return bool(within(res.successes, PAPER_SWAP, {"atol": 0}))


def swap_control(layout=None, *, executor=executor_swap, waypoints=None) -> dict:
    """The same swap and the same count criterion with a non-gate waypoint on both routes
    (:data:`SWAP_CONTROL_WAYPOINTS`): if the swap certified the waypoint as a gate ("causal,
    not correlational"), the pattern should not appear there. ``discriminates`` is True iff
    the criterion fails on every non-gate waypoint."""
    layout = layout if layout is not None else e1_layout(PRIMARY["layout"])
    waypoints = SWAP_CONTROL_WAYPOINTS if waypoints is None else waypoints
    rows = {}
    for name, wp in {**waypoints, "off-route cell (2, 8) (reported, not counted)": SWAP_OFF_ROUTE}.items():
        res = executor(layout, wp, trials=50, seed=SWAP_SEED)
        rows[name] = dict(waypoint=list(wp), cut_cell=is_cut_cell(layout, wp),
                          successes={k: f"{v}/{res.trials}" for k, v in res.successes.items()},
                          pattern_50_0_50=_swap_pattern(res))
    counted = [rows[n] for n in waypoints]
    if any(r["cut_cell"] for r in counted):
        raise ValueError("swap control: a control waypoint is a cut cell (a gate), not a non-gate")
    disc = not any(r["pattern_50_0_50"] for r in counted)
    return {"what": ("negative control: the same executor swap (seed 20260820, 50 trials, 5% slip) and "
                     "the same count criterion (50/50, 0/50, 50/50) with the sole waypoint a free cell on "
                     "both routes that is not a gate (walling it off disconnects no start from the goal): "
                     "a goal-room cell and a top-hall cell. If the swap showed the located point to be "
                     "causal, the pattern should not appear for a non-gate. It does: the 0/50 comes from "
                     "the walled-off corridor (no feasible path), not from the waypoint, so the swap can "
                     "only tell a waypoint on both routes from one off the surviving route (the "
                     "off-route cell, reported)." if not disc else
                     "negative control: the same executor swap and count criterion with a non-gate "
                     "waypoint on both routes; the pattern should not appear there."),
            "result": rows, "discriminates": bool(disc)}


@claim("T3.mechinv.swap", kind="E", paper="app:strategic (executor demonstration), fig:mechinv (c)",
       statement="executor swap with the detected neck as sole waypoint: left pre-block 50/50, left post-block 0/50, right post-block 50/50",
       code=("topogates.envs.grid.executor_swap",), registry="e1_grid",
       reference=PAPER_SWAP, tolerance={"atol": 0},
       tolerance_reason="counts of 50 trials; exact", depends=("T3.mechinv.e1",),
       node="lem:mech-inv", proof_uses=("thm:t3-app",))
def mechinv_swap(ctx, *, waypoint=None, executor=executor_swap):
    """The waypoint is the neck detected by the primary readout (M regime) unless
    ``waypoint`` is injected; ``executor`` is injectable too (and used by the control)."""
    doc = read_registry("e1_grid", registry_dir=ctx.registry_dir)
    wps = {reg: detected_waypoint(PRIMARY, reg) for reg in REGIMES}
    wp = wps["M"] if waypoint is None else tuple(waypoint)
    res = executor(e1_layout(PRIMARY["layout"]), wp, trials=50, seed=SWAP_SEED)
    fresh = dict(waypoint=list(res.waypoint), trials=res.trials, successes=res.successes,
                 infeasible=res.infeasible, max_steps=res.max_steps, slip=0.05)
    sdiff = compare_values(doc.values, as_registry_json({"swap": fresh}, doc.path), doc.tolerances or REG_TOL)
    same_as_frozen = sdiff.ok
    counts = {k: f"{v}/{res.trials}" for k, v in res.successes.items()}
    agrees = _swap_pattern(res)
    passed = bool(agrees and same_as_frozen)
    control = swap_control(executor=executor)
    return Evidence(passed=passed, control=control,
                    measured={"successes": counts, "no feasible path": res.infeasible,
                              "waypoint": list(res.waypoint),
                              "detected waypoint per regime": {k: list(v) for k, v in wps.items()},
                              "non-gate waypoints give the same pattern (control)": {
                                  n: r["pattern_50_0_50"] for n, r in control["result"].items()},
                              "registry": describe(sdiff)},
                    reference=PAPER_SWAP, tolerance={"atol": 0}, agrees=bool(agrees),
                    tried="3 conditions × 50 trials (seed 20260820, 5% slip, 200-step budget)",
                    explanation=(
                        "The counts follow from the construction once the waypoint is the neck: the "
                        "left executor has no path when its corridor is walled off (0/50, every trial "
                        "infeasible), and a feasible 31-step route with 5% slip does not fail in 200 "
                        "steps (50/50). What is tested is the detected waypoint: it is the neck in every "
                        "regime, which lies on both routes; a waypoint off the surviving route fails. "
                        "The control shows the swap cannot tell the neck from a non-gate cell on both "
                        "routes (the same 50/50, 0/50, 50/50), so it does not certify the located point "
                        "as causal."))
