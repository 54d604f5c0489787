"""The shortest-path-tree planner of ``def:planner`` and its one-step increments.

At a state s (``def:planner``, ``sec:t5``):

1. **anchor** q(s) = argmin_{u ∈ V} d_η(s, x_u), the nearest carrier node in the full
   d_η metric, d_η(s, x) = ‖η̃ ⊙ (s − x)‖ (the carrier's ``coords``; velocities
   included, as the paper defines it);
2. **waypoint** w(s) = the shallowest ancestor w of q on the parent chain (multi-source
   Dijkstra tree, ``thm:t1-app`` (c)) with r(q) − r(w) ≥ ℓ (lookahead ℓ);
3. **terminal docking**: when the chain reaches a goal node before an ℓ-drop (or the
   ℓ-drop node is itself a goal node), the target is the episode's actual goal (the
   graph's goal nodes are other episodes' noisy arrivals);
4. **executor**: a PD force law toward the target's xy (the paper's "pure planner",
   execution-noise free), :func:`topogates.envs.pointmaze.pd_action`.

Increments (``sec:delta-closure``): Δ_t = r(q(s_{t+1})) − r(q(s_t)); the three-state split
of ``prop:threestate`` is plateau (Δ = 0) / forward (Δ < 0) / bounce (Δ > 0).

Known pitfalls, measured rather than patched: with velocities in the anchor metric, an
agent at rest can anchor to a moving node behind it whose ℓ-ahead waypoint lies at its
own position, and stall; a large ℓ cuts wall corners. :func:`stall_events` counts stalls
(window and displacement from :data:`~topogates.envs.pointmaze.UNITS`); the pure planner
does not react to them.

Rollout arrays (:func:`rollout`, T control steps, T + 1 states)::

    states    (T+1, 4)   s_0 … s_T  (x, y, vx, vy)
    anchor    (T+1,)     q(s_t) node index
    waypoint  (T,)       w(s_t) node index, -1 while docking (target = actual goal)
    target    (T, 2)     the xy the executor steered to at step t
    success   bool       reached the environment's success radius within the horizon
"""
from __future__ import annotations

import hashlib

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from topogates.checks import (check_coords, check_index_array, check_int, check_real,
                              check_real_dtype, is_int)
from topogates.envs.pointmaze import PD_GAINS, UNITS, pd_action
from topogates.stages import timed

__all__ = ["PlannerConfig", "Planner", "lookahead_waypoints", "rollout", "increments",
           "three_state", "stall_events", "nonincrease_rate", "voronoi_pairs",
           "magnitude_prior", "rollout_batch", "THREE_STATES"]

THREE_STATES = ("plateau", "forward", "bounce")


@dataclass(frozen=True)
class PlannerConfig:
    """Planner parameters, fixed from the paper with the unit conversion of ``UNITS``.

    Checked at construction, ValueError naming the field: ``lookahead``,
    ``stall_displacement`` positive finite reals; ``stall_window`` an integer >= 1;
    ``gains`` two finite reals kp > 0, kd >= 0; ``state_dims`` distinct integer indices
    starting (0, 1). A bool or str is refused where a number is, a float where an
    integer is (never truncated)."""

    lookahead: float = UNITS.lookahead       # ℓ = 2.0 OGBench units → 0.5 (d_η graph distance)
    state_dims: tuple = (0, 1, 2, 3)         # observation dims the carrier was built on
    gains: tuple = PD_GAINS                  # executor PD (kp, kd), the oracle's law
    stall_window: int = UNITS.stall_window   # control steps
    stall_displacement: float = UNITS.stall_displacement  # xy displacement over the window

    def __post_init__(self):
        # each field named; bool, str and float-for-int refused (never truncated)
        check_real("lookahead", self.lookahead, positive=True)
        check_int("stall_window", self.stall_window, 1)
        check_real("stall_displacement", self.stall_displacement, positive=True)
        gains = self.gains
        if isinstance(gains, (str, bytes)) or not np.iterable(gains) or len(tuple(gains)) != 2:
            raise ValueError(f"gains: expected the two PD gains (kp, kd), got {gains!r}")
        check_real("gains[0] (kp)", tuple(gains)[0], positive=True)
        check_real("gains[1] (kd)", tuple(gains)[1], nonnegative=True)
        sd = self.state_dims
        if isinstance(sd, (str, bytes)) or not np.iterable(sd) or not all(is_int(d) for d in sd):
            raise ValueError(f"state_dims: expected integer dimension indices (not bool or float), "
                             f"got {sd!r}")
        dims = tuple(int(d) for d in sd)
        if len(dims) < 2 or dims[:2] != (0, 1) or len(set(dims)) != len(dims) or min(dims) < 0:
            raise ValueError(f"state_dims: must start with the xy dims (0, 1) and be distinct, "
                             f"got {self.state_dims!r}")
        object.__setattr__(self, "state_dims", dims)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["gains"] = [float(g) for g in self.gains]
        d["state_dims"] = list(self.state_dims)
        return d


def lookahead_waypoints(radial: np.ndarray, parent: np.ndarray, goal_nodes: np.ndarray,
                        ell: float) -> np.ndarray:
    r"""w(u) for every node: the shallowest ancestor with r(u) − r(w) ≥ ℓ, or −1 (dock).

    Walks all parent chains at once (vectorised): ``cur`` starts at the parent of u and
    moves up while r(u) − r(cur) < ℓ and cur is not a goal node. Since r strictly
    decreases along parents (T1 (c)), the first ``cur`` meeting the drop is the shallowest.
    Returns −1 where the chain reaches a goal node first, where the ℓ-drop node is a goal
    node (terminal docking), at goal nodes, and at nodes with r = +inf.

    Raises ValueError naming the argument for: ``radial`` not a real 1-D array (NaN
    refused, +inf allowed), ``parent`` not integer node ids in [−1, P) of radial's shape,
    ``goal_nodes`` not integer node ids in [0, P), ``ell`` not a positive finite real.
    """
    check_real_dtype("radial", np.asarray(radial).dtype)
    r = np.asarray(radial, float)
    if r.ndim != 1 or np.isnan(r).any():
        raise ValueError(f"radial: expected a 1-D array without NaN, got shape {r.shape}")
    P = r.size
    if np.shape(parent) != (P,):
        raise ValueError(f"parent: shape {np.shape(parent)} != radial shape {(P,)}")
    par = np.asarray(check_index_array("parent", parent, P, lo=-1), np.int64)
    check_real("ell", ell, positive=True)
    goal = np.zeros(P, bool)
    goal[np.asarray(check_index_array("goal_nodes", goal_nodes, P), np.int64)] = True
    out = np.full(P, -1, np.int64)
    cur = par.copy()
    active = (~goal) & np.isfinite(r) & (cur >= 0)
    for _ in range(P + 1):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        c = cur[idx]
        at_goal = goal[c]
        drop_ok = (r[idx] - r[c]) >= ell
        done_dock = at_goal                       # reached V_g: dock (even if drop ≥ ℓ there)
        done_wp = drop_ok & ~at_goal
        out[idx[done_wp]] = c[done_wp]
        finished = done_dock | done_wp
        active[idx[finished]] = False
        move = idx[~finished]
        cur[move] = par[cur[move]]
        bad = cur[move] < 0                       # a broken tree: treat as dock
        active[move[bad]] = False
    return out


@dataclass(frozen=True, eq=False)
class Planner:
    """``def:planner`` on a carrier: anchor tree in d_η, waypoint table, docking.

    Construction checks the arrays (ValueError naming the field, never an ``assert``, so
    the checks hold under ``python -O``): ``coords`` a finite real (P, D) array within
    :data:`topogates.checks.MAX_EXTENT`, ``weights`` (D,) finite >= 0, ``xy`` (P, 2)
    finite, ``radial`` (P,) without NaN, ``waypoint_table`` (P,) integer node ids or −1,
    D = len(config.state_dims)."""

    coords: np.ndarray        # (P, D) η̃ ⊙ x_u
    weights: np.ndarray       # (D,) η̃
    xy: np.ndarray            # (P, 2) node positions
    radial: np.ndarray        # (P,) r(u)
    waypoint_table: np.ndarray  # (P,) w(u) or −1
    config: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self):
        # ValueError, not assert: the checks must survive ``python -O``
        if not isinstance(self.config, PlannerConfig):
            raise ValueError(f"Planner.config: expected a PlannerConfig, got {type(self.config).__name__}")
        coords = check_coords("Planner.coords", self.coords)
        P, D = coords.shape
        for n in ("weights", "xy", "radial", "waypoint_table"):
            v = getattr(self, n)
            if not isinstance(v, np.ndarray):
                raise ValueError(f"Planner.{n}: expected a numpy array, got {type(v).__name__}")
            check_real_dtype(f"Planner.{n}", v.dtype)
        for n, shape in (("xy", (P, 2)), ("radial", (P,)), ("waypoint_table", (P,))):
            if getattr(self, n).shape != shape:
                raise ValueError(f"Planner.{n}: shape {getattr(self, n).shape} != {shape} (P={P})")
        if D != len(self.config.state_dims) or self.weights.shape != (D,):
            raise ValueError(f"Planner: coords ({D} columns) / weights (shape {self.weights.shape}) / "
                             f"config.state_dims ({len(self.config.state_dims)}) disagree on the "
                             "state dimension")
        if not (np.all(np.isfinite(self.weights)) and np.all(self.weights >= 0)):
            raise ValueError("Planner.weights: expected finite weights >= 0")
        if not np.all(np.isfinite(self.xy)):
            raise ValueError("Planner.xy: contains NaN or inf")
        if np.isnan(self.radial).any():
            raise ValueError("Planner.radial: contains NaN")
        check_index_array("Planner.waypoint_table", self.waypoint_table, P, lo=-1)
        object.__setattr__(self, "_tree", cKDTree(self.coords))
        object.__setattr__(self, "_dims", np.asarray(self.config.state_dims, np.int64))

    @classmethod
    def from_carrier(cls, carrier, config: PlannerConfig | None = None, *,
                     waypoints=lookahead_waypoints) -> "Planner":
        config = config or PlannerConfig()
        wt = waypoints(carrier.radial, carrier.parent, carrier.goal_nodes, config.lookahead)
        return cls(coords=carrier.coords, weights=carrier.weights, xy=carrier.xy,
                   radial=carrier.radial, waypoint_table=np.asarray(wt, np.int64), config=config)

    @classmethod
    def from_arrays(cls, arrays: dict, config: PlannerConfig | None = None) -> "Planner":
        return cls(coords=arrays["coords"], weights=arrays["weights"], xy=arrays["xy"],
                   radial=arrays["radial"], waypoint_table=arrays["waypoint_table"],
                   config=config or PlannerConfig())

    def arrays(self) -> dict:
        return dict(coords=self.coords, weights=self.weights, xy=self.xy, radial=self.radial,
                    waypoint_table=self.waypoint_table)

    def anchor(self, observations) -> np.ndarray:
        """q(s) for (N, ≥D) observations: nearest node in d_η over ``config.state_dims``
        (ties: cKDTree's order). ValueError naming ``observations`` for a non-real dtype,
        too few columns, NaN/inf, or a state too far from every node (the distance
        overflows)."""
        obs = np.asarray(observations)
        check_real_dtype("observations", obs.dtype)
        s = np.atleast_2d(obs.astype(float, copy=False))
        if s.ndim != 2 or s.shape[1] <= self._dims.max():
            raise ValueError(f"observations: expected (N, > {int(self._dims.max())}) states, "
                             f"got shape {obs.shape}")
        s = s[:, self._dims]
        if not np.all(np.isfinite(s)):
            raise ValueError("observations: contains NaN or inf")
        q = self._tree.query(s * self.weights, k=1)[1].astype(np.int64)
        if np.any(q >= self.coords.shape[0]):     # cKDTree: "no neighbour" (inf distance)
            raise ValueError("observations: a state is too far from every carrier node "
                             "(its d_η distance overflows)")
        return q

    def target(self, observation, goal_xy) -> tuple[np.ndarray, int, int]:
        """(target xy, q, w) at an observation; w = −1 means terminal docking (target = goal).
        ValueError naming ``observation`` as in :meth:`anchor` (NaN/inf: cKDTree's error)."""
        obs = np.asarray(observation)
        check_real_dtype("observation", obs.dtype)
        s = obs.astype(float, copy=False)[self._dims]
        q = int(self._tree.query(s * self.weights, k=1)[1])
        if q >= self.coords.shape[0]:                 # cKDTree: "no neighbour" (inf distance)
            raise ValueError("observation: too far from every carrier node (its d_η distance "
                             "overflows)")
        w = int(self.waypoint_table[q])
        return (np.asarray(goal_xy, float) if w < 0 else self.xy[w]), q, w


@timed("rollouts")
def rollout(env, planner: Planner, start_cell, goal_cell, seed: int, horizon: int) -> dict:
    """One episode of the pure planner (layout in the module docstring). ``seed`` and
    ``horizon``: integers >= 0 (ValueError naming them; a float is refused, not truncated)."""
    check_int("seed", seed, 0)
    check_int("horizon", horizon, 0)
    obs, goal = env.reset(start_cell, goal_cell, seed=seed)
    states, anchors, wps, targets = [obs], [], [], []
    success = False
    gains = planner.config.gains
    for _ in range(int(horizon)):
        tgt, q, w = planner.target(obs, goal)
        anchors.append(q)
        wps.append(w)
        targets.append(tgt)
        obs, success = env.step(pd_action(obs[:2], obs[2:], tgt, gains))
        states.append(obs)
        if success:
            break
    states = np.asarray(states)
    anchors.append(int(planner.anchor(states[-1:])[0]))
    return dict(states=states, anchor=np.asarray(anchors, np.int64),
                waypoint=np.asarray(wps, np.int64), target=np.asarray(targets).reshape(-1, 2),
                success=bool(success), goal=np.asarray(goal, float))


@timed("rollouts")
def rollout_lockstep(env, planner: Planner, start_cell, goal_cell, seeds, horizon: int) -> list[dict]:
    """``[rollout(env, planner, start_cell, goal_cell, s, horizon) for s in seeds]``, bit for
    bit (``tests/test_lockstep.py``), with the episodes stepped in lockstep
    (:mod:`topogates.envs.lockstep`): one anchor query (cKDTree, per point as in
    :meth:`Planner.target`) and one PD evaluation per control step for all running
    episodes. Same argument checks as :func:`rollout`."""
    from topogates.envs.lockstep import PointMazeBatch, pd_actions, run_lockstep
    seeds = [int(s) for s in seeds]
    for s in seeds:
        check_int("seed", s, 0)
    check_int("horizon", horizon, 0)
    n, T = len(seeds), int(horizon)
    if n == 0:
        return []
    batch = PointMazeBatch(env)
    obs, goal = batch.reset(start_cell, goal_cell, seeds)
    P = planner.coords.shape[0]
    dims, wts, table = planner._dims, planner.weights, planner.waypoint_table
    anchors = np.empty((n, T + 1), np.int64)
    wps = np.empty((n, T), np.int64)
    targets = np.empty((n, T, 2))
    gains = planner.config.gains

    def control(t, rows, X):
        if not np.all(np.isfinite(X[:, dims])):
            raise ValueError("observation: contains NaN or inf")
        q = planner._tree.query(X[:, dims] * wts, k=1)[1].astype(np.int64)
        if np.any(q >= P):
            raise ValueError("observation: too far from every carrier node (its d_η distance "
                             "overflows)")
        w = table[q]
        tgt = np.where((w < 0)[:, None], goal[rows], planner.xy[np.maximum(w, 0)])
        anchors[rows, t] = q
        wps[rows, t] = w
        targets[rows, t] = tgt
        return pd_actions(X[:, :2], X[:, 2:], tgt, gains)
    states, length, success = run_lockstep(batch, obs, T, control)
    last = planner.anchor(states[np.arange(n), length - 1])
    out = []
    for k in range(n):
        L = int(length[k])
        anc = np.empty(L, np.int64)
        anc[:L - 1] = anchors[k, :L - 1]
        anc[L - 1] = last[k]
        out.append(dict(states=states[k, :L].copy(), anchor=anc, waypoint=wps[k, :L - 1].copy(),
                        target=targets[k, :L - 1].copy(), success=bool(success[k]), goal=goal[k].copy()))
    return out


def increments(radial: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Δ_t = r(q(s_{t+1})) − r(q(s_t)) for one rollout's anchor sequence (T+1,) → (T,)."""
    r = np.asarray(radial, float)[np.asarray(anchors, np.int64)]
    return np.diff(r)


def three_state(delta: np.ndarray) -> dict:
    """Counts of the ``prop:threestate`` split: plateau Δ = 0, forward Δ < 0, bounce Δ > 0."""
    d = np.asarray(delta, float)
    return dict(plateau=int(np.sum(d == 0)), forward=int(np.sum(d < 0)), bounce=int(np.sum(d > 0)),
                n=int(d.size))


def nonincrease_rate(delta: np.ndarray) -> float:
    """Share of steps with Δ_t ≤ 0 (``rem:statlyap``: stepwise non-increase of r(q(s_t)))."""
    d = np.asarray(delta, float)
    return float(np.mean(d <= 0)) if d.size else float("nan")


def stall_events(xy: np.ndarray, window: int = UNITS.stall_window,
                 displacement: float = UNITS.stall_displacement) -> tuple[int, int]:
    """(stall events, stalled steps): step t ≥ window is stalled when
    ‖xy_t − xy_{t−window}‖ < displacement; an event is a maximal run of stalled steps."""
    p = np.asarray(xy, float)
    if len(p) <= window:
        return 0, 0
    moved = np.linalg.norm(p[window:] - p[:-window], axis=1)
    st = moved < displacement
    events = int(st[0]) + int(np.sum(st[1:] & ~st[:-1]))
    return events, int(st.sum())


def voronoi_pairs(points_xy: np.ndarray) -> np.ndarray:
    """Voronoi-adjacent node pairs = edges of the Delaunay triangulation of the planar node
    coordinates (``prop:threestate``), (E, 2) with a < b, unique. Duplicate points are
    merged by Qhull (QJ is not used), so coincident nodes yield no pair."""
    from scipy.spatial import Delaunay
    pts = np.ascontiguousarray(points_xy, dtype=float)
    key = (pts.shape, hashlib.sha256(pts.tobytes()).digest())
    hit = _VORONOI_MEMO.get(key)
    if hit is not None:
        return hit.copy()
    tri = Delaunay(pts)
    s = tri.simplices.astype(np.int64)
    a = np.concatenate([s[:, 0], s[:, 1], s[:, 0]])
    b = np.concatenate([s[:, 1], s[:, 2], s[:, 2]])
    n = np.int64(len(pts))
    pair = np.unique(np.minimum(a, b) * n + np.maximum(a, b))   # one int64 key per pair (fast unique)
    out = np.column_stack([pair // n, pair % n])
    if len(_VORONOI_MEMO) >= 64:
        _VORONOI_MEMO.pop(next(iter(_VORONOI_MEMO)))
    _VORONOI_MEMO[key] = out
    return out.copy()


#: Delaunay edge lists by the points' bytes (issue #17): the T5 δ-closure claims and their
#: re-derivations triangulate the same carrier coordinates several times in one run; a pure
#: function of the points, so an equal call gets a copy of the stored pairs (oldest out at 64)
_VORONOI_MEMO: dict = {}


def magnitude_prior(radial: np.ndarray, pairs: np.ndarray, tol: float) -> float:
    """P(|Δdist| > tol) over node pairs, |Δdist| = |r(a) − r(b)| (``eq:delta-factor``)."""
    r = np.asarray(radial, float)
    d = np.abs(r[pairs[:, 0]] - r[pairs[:, 1]])
    d = d[np.isfinite(d)]
    return float(np.mean(d > tol)) if d.size else float("nan")


@timed("rollouts")
def rollout_batch(job) -> list[dict]:
    """Worker for :func:`topogates.envs.pointmaze.run_jobs`: a list of episodes of one
    (maze, task, planner). ``job`` = (planner arrays, PlannerConfig fields, maze, start cell,
    goal cell, [episode seeds], horizon). Module level, so it pickles under spawn."""
    from topogates.envs.pointmaze import make_env
    arrays, cfg, maze, start, goal, seeds, horizon = job
    cfg = dict(cfg)
    cfg["gains"], cfg["state_dims"] = tuple(cfg["gains"]), tuple(cfg["state_dims"])
    planner = Planner.from_arrays(arrays, PlannerConfig(**cfg))
    env = make_env(maze)
    try:
        return rollout_lockstep(env, planner, start, goal, seeds, horizon)
    finally:
        env.close()
