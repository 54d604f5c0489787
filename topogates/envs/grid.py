r"""E1 two-corridor grid world (``app:strategic``, ``tab:e1``, ``fig:mechinv``).

The paper's specification (``app:strategic``, "E1: mechanism-invariance grid"):
a 20 × 20 grid; start zone ``x ∈ [8, 12], y = 1``; goal room ``x ∈ [8, 12],
y ∈ [16, 19]`` with goal ``(10, 18)``; the single-cell neck ``(10, 15)`` is the
room's only entrance; left corridor ``x ∈ [1, 3]`` and right corridor
``x ∈ [17, 19]``, ``y ∈ [2, 14]``, disjoint and exactly equal-length (31 steps),
joined by top and bottom halls; 200 start → goal trajectories per regime with
25 % per-step random-neighbour noise, seed 20260819.

Layout of the literal reading (``e1_layout("literal")``), cells ``(x, y)``, ``y`` up,
``#`` wall, ``.`` free::

    y=19  # # # # # # # # . . . . . # # # # # # #      goal room x∈[8,12], y∈[16,19]
    y=16  # # # # # # # # . . . . . # # # # # # #      (goal cell (10,18))
    y=15  # # # # # # # # # # N # # # # # # # # #      N = neck (10,15)
    y=14  # . . . . . . . . . . . . . . . . . . .      top hall (row 14) = corridor tops
    y=13  # L L L # # # # # # # # # # # # # R R R
     ...  # L L L #       central block       # R R R   corridors y∈[2,14]
    y=2   # L L L # # # # # # # # # # # # # R R R
    y=1   # . . . . . . . S S S S S . . . . . . .      bottom hall (row 1), start zone S
    y=0   # # # # # # # # # # # # # # # # # # # #
          x=0                 x=10                x=19

Choices the text leaves open, made here and varied by the harness
(``theorems/t3_e1.py``):

* **Halls.** The text gives no hall geometry. The literal reading uses one-row halls
  on the corridors' own end rows (bottom hall ``y = 1``, which holds the start zone;
  top hall ``y = 14``); with it the shortest start-centre → goal path through either
  corridor is exactly 31 steps (7 + 13 + 7 + 4), the paper's number, which is
  asserted. Variant ``"thick"``: two-row halls (``y ∈ {1, 2}`` and ``y ∈ {13, 14}``),
  also 31 steps.
* **Noise.** "25 % per-step random-neighbour noise": with probability 0.25 a step goes
  to a uniformly drawn 4-neighbour among the cells the mechanism may use, otherwise
  to a uniformly drawn neighbour on a shortest path to the current target (random
  tie-breaking, so the 3-cell-wide corridors get covered).
* **Mechanisms.** A mechanism is a shortest-path follower on its corridor subgraph:
  ``left`` may use every free cell except the right corridor, ``right`` every free
  cell except the left corridor. Regimes: M (each trajectory draws left/right with
  probability 1/2), A (left), B (right), BLK (the left corridor is walled off in the
  world, the follower uses the whole free space of that world).
* **B == BLK is bit-identical by construction**: the cells the B mechanism may use
  are exactly the free cells of the BLK world, every trajectory draws the same random
  numbers in the same order in every regime, so the two regimes produce the same
  trajectories. This is the paper's "identical to right-only by construction"; it is
  asserted, and it is *not* evidence for anything (``rem:mech-inv-scope`` (ii)).
* **Covered-cell graph.** Nodes are the distinct cells visited by any trajectory;
  edges join 4-adjacent covered cells (unit weight). Two free cells that are
  4-adjacent are never separated by a wall in a grid world, so this is the grid's
  own graph restricted to the data; no map is read.

Everything here is numpy + scipy; the readout uses the project's pieces
(:mod:`topogates.carrier`, :mod:`topogates.shells`, :mod:`topogates.persistence`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from topogates.carrier import radial_coordinate
from topogates.persistence import Bar, kneedle_elbow, sublevel_persistence
from topogates.shells import detrend, shell_assign, shell_edges, shell_profile
from topogates.stages import timed

__all__ = ["GridLayout", "e1_layout", "LAYOUT_VARIANTS", "REGIMES", "E1_SEED", "SWAP_SEED",
           "bfs_distance", "mechanism_mask", "rollout", "generate_regime",
           "covered_cell_graph", "E1Readout", "e1_readout", "executor_swap", "SwapResult"]

E1_SEED = 20260819     #: data seed (app:strategic)
SWAP_SEED = 20260820   #: executor-swap seed (app:strategic)
REGIMES = ("M", "A", "B", "BLK")
LAYOUT_VARIANTS = ("literal", "thick")

#: neighbour order (fixed): east, north, west, south
_MOVES = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)


# ------------------------------------------------------------------ layout
@dataclass(frozen=True)
class GridLayout:
    """The E1 grid. All boxes are inclusive cell ranges ``((x0, x1), (y0, y1))``.

    size          grid side (cells 0 .. size-1 in x and y)
    start_zone    start cells
    goal_room     the room entered only through ``neck``
    goal          the goal cell trajectories end at
    neck          the single-cell entrance of the goal room
    left, right   the two corridors
    halls         the hall boxes joining the corridors (bottom hall holds the start zone)
    variant       layout variant name
    """
    size: int = 20
    start_zone: tuple = ((8, 12), (1, 1))
    goal_room: tuple = ((8, 12), (16, 19))
    goal: tuple = (10, 18)
    neck: tuple = (10, 15)
    left: tuple = ((1, 3), (2, 14))
    right: tuple = ((17, 19), (2, 14))
    halls: tuple = (((1, 19), (1, 1)), ((1, 19), (14, 14)))
    variant: str = "literal"
    free: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        free = np.zeros((self.size, self.size), dtype=bool)   # free[x, y]
        for box in (self.start_zone, self.goal_room, self.left, self.right, *self.halls):
            free[_box_slice(box)] = True
        free[self.neck] = True
        object.__setattr__(self, "free", free)
        self._assert_invariants()

    # -- cell sets
    def box_cells(self, box) -> np.ndarray:
        (x0, x1), (y0, y1) = box
        xs, ys = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1), indexing="ij")
        return np.column_stack([xs.ravel(), ys.ravel()])

    @property
    def start_cells(self) -> np.ndarray:
        return self.box_cells(self.start_zone)

    @property
    def room_cells(self) -> np.ndarray:
        return self.box_cells(self.goal_room)

    def corridor_mask(self, side: str) -> np.ndarray:
        if side not in ("left", "right"):
            raise ValueError(f"side: expected 'left' or 'right', got {side!r}")
        m = np.zeros_like(self.free)
        m[_box_slice(self.left if side == "left" else self.right)] = True
        return m

    def blocked(self, side: str = "left") -> np.ndarray:
        """Free mask of the world with corridor ``side`` walled off (regime BLK)."""
        return self.free & ~self.corridor_mask(side)

    # -- construction invariants (STYLE.md 4)
    def _assert_invariants(self) -> None:
        f = self.free
        for c in (self.goal, self.neck, *map(tuple, self.start_cells)):
            if not f[c]:
                raise ValueError(f"layout: cell {c} must be free")
        if (self.corridor_mask("left") & self.corridor_mask("right")).any():
            raise ValueError("layout: the corridors must be disjoint")
        # the neck is the goal room's only entrance: removing it disconnects start and goal
        no_neck = f.copy()
        no_neck[self.neck] = False
        if np.isfinite(bfs_distance(no_neck, [self.goal])[tuple(self.start_cells.T)]).any():
            raise ValueError("layout: removing the neck must disconnect the start zone from the goal")
        room = np.zeros_like(f)
        room[_box_slice(self.goal_room)] = True
        entrances = {tuple(c + m) for c in np.argwhere(room) for m in _MOVES
                     if _inside(c + m, self.size) and f[tuple(c + m)] and not room[tuple(c + m)]}
        if entrances != {tuple(self.neck)}:
            raise ValueError(f"layout: the goal room's entrances are {sorted(entrances)}, "
                             f"expected only the neck {self.neck}")
        # two disjoint, exactly equal-length routes (31 steps from the start-zone centre)
        centre = (int(np.mean(self.start_zone[0])), self.start_zone[1][0])
        lengths = {}
        for side in ("left", "right"):
            d = bfs_distance(mechanism_mask(self, f, side), [self.goal])
            lengths[side] = d[centre]
        if not (np.isfinite(lengths["left"]) and lengths["left"] == lengths["right"]):
            raise ValueError(f"layout: corridor routes must be equal-length, got {lengths}")
        object.__setattr__(self, "route_length", int(lengths["left"]))

    def ascii(self, marks: dict | None = None) -> str:
        """The layout drawn as text, top row first (``marks``: {cell: char})."""
        marks = marks or {}
        rows = []
        for y in range(self.size - 1, -1, -1):
            rows.append(" ".join(marks.get((x, y), "." if self.free[x, y] else "#")
                                 for x in range(self.size)))
        return "\n".join(rows)


def _box_slice(box):
    (x0, x1), (y0, y1) = box
    return slice(x0, x1 + 1), slice(y0, y1 + 1)


def _inside(c, n) -> bool:
    return 0 <= c[0] < n and 0 <= c[1] < n


def e1_layout(variant: str = "literal") -> GridLayout:
    """The E1 grid: ``"literal"`` (one-row halls) or ``"thick"`` (two-row halls)."""
    if variant == "literal":
        return GridLayout()
    if variant == "thick":
        return GridLayout(halls=(((1, 19), (1, 2)), ((1, 19), (13, 14))), variant="thick")
    raise ValueError(f"variant: expected one of {LAYOUT_VARIANTS}, got {variant!r}")


# ------------------------------------------------------------------ graph search
def bfs_distance(free: np.ndarray, targets) -> np.ndarray:
    """Multi-source BFS distance (4-neighbour, unit steps) to ``targets`` inside ``free``.

    Returns a float array shaped like ``free``: ``+inf`` where no path exists (and on
    walls). ``targets`` outside ``free`` are ignored."""
    free = np.asarray(free, dtype=bool)
    if free.ndim != 2:
        raise ValueError(f"free: expected a 2-D mask, got shape {free.shape}")
    dist = np.full(free.shape, np.inf)
    frontier = [tuple(int(v) for v in t) for t in np.atleast_2d(np.asarray(targets, dtype=np.int64))
                if _inside(t, free.shape[0]) and free[tuple(t)]]
    for t in frontier:
        dist[t] = 0.0
    d = 0
    while frontier:
        d += 1
        nxt = []
        for c in frontier:
            for m in _MOVES:
                q = (c[0] + int(m[0]), c[1] + int(m[1]))
                if 0 <= q[0] < free.shape[0] and 0 <= q[1] < free.shape[1] and free[q] \
                        and dist[q] == np.inf:
                    dist[q] = d
                    nxt.append(q)
        frontier = nxt
    return dist


def mechanism_mask(layout: GridLayout, world: np.ndarray, mechanism: str) -> np.ndarray:
    """Cells a mechanism may use in ``world``: ``left`` / ``right`` exclude the other
    corridor (the "corridor subgraph" of ``app:strategic``), ``any`` is the world."""
    if mechanism == "any":
        return world.copy()
    if mechanism == "left":
        return world & ~layout.corridor_mask("right")
    if mechanism == "right":
        return world & ~layout.corridor_mask("left")
    raise ValueError(f"mechanism: expected 'left', 'right' or 'any', got {mechanism!r}")


def rollout(allowed: np.ndarray, start, targets: Sequence, rng: np.random.Generator, *,
            noise: float = 0.25, max_steps: int = 2000):
    """A noisy shortest-path follower on ``allowed`` visiting ``targets`` in order.

    Each step draws ``u ~ U[0, 1)``; if ``u < noise`` it moves to a uniformly drawn
    4-neighbour in ``allowed`` (random-neighbour noise / slip), else to a uniformly
    drawn neighbour one BFS step closer to the current target. A target is reached
    when the walker stands on it; the next one becomes current.

    Returns ``(cells (T, 2) int, reached: bool)``; ``reached`` is False when a target
    is unreachable in ``allowed`` (then ``cells`` is the start alone) or the step
    budget ran out.
    """
    if not 0.0 <= noise <= 1.0:
        raise ValueError(f"noise: must lie in [0, 1], got {noise!r}")
    n = allowed.shape[0]
    p = tuple(int(v) for v in start)
    if not allowed[p]:
        raise ValueError(f"start: cell {p} is not an allowed cell")
    fields = [bfs_distance(allowed, [t]) for t in targets]
    if not all(np.isfinite(f[p]) for f in fields):
        return np.array([p], dtype=np.int64), False
    path = [p]
    k = 0
    while k < len(fields) and fields[k][p] == 0:
        k += 1
    for _ in range(max_steps):
        if k == len(fields):
            break
        f = fields[k]
        nbrs = [(p[0] + int(m[0]), p[1] + int(m[1])) for m in _MOVES]
        nbrs = [q for q in nbrs if 0 <= q[0] < n and 0 <= q[1] < n and allowed[q]]
        u = rng.random()
        if u < noise:
            options = nbrs
        else:
            options = [q for q in nbrs if f[q] == f[p] - 1]
        p = options[int(rng.integers(len(options)))]
        path.append(p)
        while k < len(fields) and fields[k][p] == 0:
            k += 1
    return np.asarray(path, dtype=np.int64), k == len(fields)


@timed("data")
def generate_regime(layout: GridLayout, regime: str, *, n: int = 200, seed: int = E1_SEED,
                    noise: float = 0.25):
    """``n`` start → goal trajectories of regime M, A, B or BLK (``tab:e1``).

    One Generator per regime, ``default_rng(seed)``; every trajectory draws, in this
    order: a coin (used by M only: left if < 1/2), a start cell (uniform over the start
    zone), then its steps. Returns ``(trajectories [(T_i, 2) int], mechanisms [str],
    world (free mask))``. Raises if a trajectory fails to reach the goal.
    """
    if regime not in REGIMES:
        raise ValueError(f"regime: expected one of {REGIMES}, got {regime!r}")
    world = layout.blocked("left") if regime == "BLK" else layout.free
    rng = np.random.default_rng(seed)
    starts = layout.start_cells
    trajs, mechs = [], []
    masks = {m: mechanism_mask(layout, world, m) for m in ("left", "right", "any")}
    for _ in range(n):
        coin = rng.random()
        start = starts[int(rng.integers(len(starts)))]
        mech = {"M": "left" if coin < 0.5 else "right", "A": "left", "B": "right",
                "BLK": "any"}[regime]
        cells, ok = rollout(masks[mech], start, [layout.goal], rng, noise=noise)
        if not ok:
            raise RuntimeError(f"regime {regime}: a trajectory did not reach the goal")
        trajs.append(cells)
        mechs.append(mech)
    return trajs, mechs, world


# ------------------------------------------------------------------ covered-cell graph
def covered_cell_graph(trajectories, size: int = 20):
    """Covered-cell graph: nodes = distinct visited cells (sorted by (x, y)), unit-weight
    edges between 4-adjacent covered cells. Returns ``(cells (P, 2), graph (P, P) csr)``."""
    if not trajectories:
        raise ValueError("trajectories: need at least one trajectory")
    allc = np.vstack([np.asarray(t, dtype=np.int64).reshape(-1, 2) for t in trajectories])
    if allc.min() < 0 or allc.max() >= size:
        raise ValueError(f"trajectories: cells must lie in [0, {size})")
    cells = np.unique(allc, axis=0)
    index = -np.ones((size, size), dtype=np.int64)
    index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    rows, cols = [], []
    for m in _MOVES[:2]:                        # east and north: each undirected edge once
        q = cells + m
        ok = (q[:, 0] < size) & (q[:, 1] < size)
        j = np.full(len(cells), -1)
        j[ok] = index[q[ok, 0], q[ok, 1]]
        i = np.flatnonzero(j >= 0)
        rows.append(i)
        cols.append(j[i])
    r, c = np.concatenate(rows), np.concatenate(cols)
    P = len(cells)
    g = sp.coo_matrix((np.ones(2 * r.size), (np.r_[r, c], np.r_[c, r])), shape=(P, P)).tocsr()
    return cells, g


# ------------------------------------------------------------------ readout
@dataclass(frozen=True, eq=False)
class E1Readout:
    """The E1 readout of one regime (one row of ``tab:e1``).

    radial          (P,) r of every covered cell
    edges           (65,) shell edges; profile (64,) shell cardinality (NaN: empty)
    detrended       (64,) log m̂_det; curve: the filtered curve (m̂_det or log m̂_det)
    bars            every H0 bar of ``curve`` (essential included, sea-level convention)
    strongest       the bar of largest persistence
    tau             elbow τ of all bar persistences (survivors: pers >= τ)
    ratio           strongest.persistence / τ
    neck_bin        shell index of the neck cell; hit: |strongest bin − neck_bin| <= 1
    neck_cardinality, neck_is_global_min   the neck shell's cardinality; is it the minimum
    survivors       birth bins of the survivors
    """
    radial: np.ndarray
    edges: np.ndarray
    profile: np.ndarray
    detrended: np.ndarray
    curve: np.ndarray
    bars: list
    strongest: Bar
    tau: float
    ratio: float
    neck_bin: int
    hit: bool
    neck_cardinality: int
    neck_is_global_min: bool
    survivors: tuple
    config: dict

    def row(self) -> dict:
        return dict(persistence=float(self.strongest.persistence), tau=float(self.tau),
                    ratio=float(self.ratio), strongest_bin=int(self.strongest.birth_index),
                    strongest_essential=bool(self.strongest.essential),
                    neck_bin=int(self.neck_bin), hit=bool(self.hit),
                    neck_cardinality=int(self.neck_cardinality),
                    neck_is_global_min=bool(self.neck_is_global_min),
                    survivors=[int(b) for b in self.survivors], n_bars=len(self.bars),
                    n_nodes=int(self.radial.size), r_max=float(self.edges[-1]))


def e1_readout(cells: np.ndarray, graph, goal_nodes, neck_cell, *, bins: int = 64,
               sigma_bins: float = 4.0, domain: str = "linear", min_pts: int = 1,
               radial: Callable = radial_coordinate,
               elbow: Callable = kneedle_elbow) -> E1Readout:
    r"""The main-chain filtration on the covered-cell graph (``app:strategic``).

    1. ``r = radial(graph, goal_nodes)`` -- multi-source Dijkstra (``def:radial``);
    2. 64 equal-width shells on ``[0, r_max]``; shell cardinality
       :math:`\hat\mu(\rho) = n_\rho`, ``min_pts = 1`` (empty shells are unmeasured,
       NaN, and dropped from the filtration: ``topogates.persistence``);
    3. log-domain Gaussian detrending (``def:detrend``),
       :math:`\log\hat m_{det} = \log\hat\mu - G_\sigma * \log\hat\mu`;
    4. sublevel persistence of ``curve`` = :math:`\hat m_{det}` (``domain="linear"``,
       the paper's ``def:persist`` literally) or :math:`\log\hat m_{det}` (``"log"``);
    5. elbow τ of the persistences of *all* bars (the essential bar, sea-level
       convention, included; no trivial zones -- ``app:strategic`` names none and the
       project's goal-funnel zone would exclude the neck shell by rule).

    ``radial`` and ``elbow`` are injectable (the harness's negative tests).
    """
    if domain not in ("linear", "log"):
        raise ValueError(f"domain: expected 'linear' or 'log', got {domain!r}")
    cells = np.asarray(cells, dtype=np.int64)
    r, _ = radial(graph, np.asarray(goal_nodes, dtype=np.int64))
    r = np.asarray(r, dtype=float)
    edges = shell_edges(r, bins)
    prof = shell_profile(r, cells.astype(float), edges, measure="cardinality", min_pts=min_pts)
    det, _ = detrend(prof, sigma_bins)
    curve = np.exp(det) if domain == "linear" else det
    bars = sublevel_persistence(curve)
    strongest = max(bars, key=lambda b: (b.persistence, -b.birth_index))
    tau = float(elbow([b.persistence for b in bars]))
    ratio = float(strongest.persistence / tau) if tau > 0 and np.isfinite(tau) else float("nan")
    hits = np.flatnonzero((cells[:, 0] == neck_cell[0]) & (cells[:, 1] == neck_cell[1]))
    if hits.size != 1:
        raise ValueError(f"neck_cell: {tuple(neck_cell)} is not a covered cell")
    neck_bin = int(shell_assign(r[hits], edges)[0])
    neck_card = int(prof[neck_bin])
    survivors = tuple(sorted(int(b.birth_index) for b in bars if b.persistence >= tau))
    return E1Readout(radial=r, edges=edges, profile=prof, detrended=det, curve=curve, bars=bars,
                     strongest=strongest, tau=tau, ratio=ratio, neck_bin=neck_bin,
                     hit=bool(abs(strongest.birth_index - neck_bin) <= 1),
                     neck_cardinality=neck_card,
                     neck_is_global_min=bool(neck_card == np.nanmin(prof)),   # ties allowed
                     survivors=survivors,
                     config=dict(bins=bins, sigma_bins=sigma_bins, domain=domain, min_pts=min_pts))


# ------------------------------------------------------------------ executor swap
@dataclass(frozen=True)
class SwapResult:
    """Successes per executor-swap condition (``fig:mechinv`` (c))."""
    waypoint: tuple
    trials: int
    successes: dict          # condition -> successes
    infeasible: dict         # condition -> trials with no feasible path at all
    max_steps: int


SWAP_CONDITIONS = (("left", "open"), ("left", "blocked"), ("right", "blocked"))


def executor_swap(layout: GridLayout, waypoint, *, trials: int = 50, seed: int = SWAP_SEED,
                  slip: float = 0.05, max_steps: int = 200) -> SwapResult:
    """The executor demonstration of ``app:strategic``: the detected neck is the sole
    strategic waypoint; only the low-level mechanism is swapped.

    Executor = :func:`rollout` on its corridor subgraph of the world (``left`` /
    ``right``, :func:`mechanism_mask`), targets ``[waypoint, goal]``, ``slip`` =
    probability of a random-neighbour step, ``max_steps`` step budget. Conditions:
    left executor pre-block (open world), left executor post-block (left corridor
    walled off), right executor post-block. One Generator (``default_rng(seed)``) per
    condition; each trial draws a start cell uniformly from the start zone.

    That the counts come out 50/50, 0/50, 50/50 follows from the construction when the
    waypoint is the neck: with the corridor walled off the left executor has no path
    at all, and with a feasible path and a 5 % slip a 31-step route cannot fail within
    ``max_steps = 200``. What the experiment does test is the waypoint: a waypoint
    off the surviving route (e.g. inside the left corridor) makes the right executor fail.
    """
    wp = tuple(int(v) for v in waypoint)
    if not _inside(wp, layout.size) or not layout.free[wp]:
        raise ValueError(f"waypoint: {wp} is not a free cell of the layout")
    succ, infeas = {}, {}
    for mech, world_name in SWAP_CONDITIONS:
        world = layout.free if world_name == "open" else layout.blocked("left")
        allowed = mechanism_mask(layout, world, mech)
        rng = np.random.default_rng(seed)
        key = f"{mech}/{world_name}"
        succ[key] = infeas[key] = 0
        for _ in range(trials):
            start = layout.start_cells[int(rng.integers(len(layout.start_cells)))]
            if not allowed[tuple(start)] or not allowed[wp]:
                infeas[key] += 1
                continue
            cells, ok = rollout(allowed, start, [wp, layout.goal], rng, noise=slip,
                                max_steps=max_steps)
            if len(cells) == 1 and not ok:
                infeas[key] += 1
            succ[key] += int(ok)
    return SwapResult(waypoint=wp, trials=trials, successes=succ, infeasible=infeas,
                      max_steps=max_steps)
