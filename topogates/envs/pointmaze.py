"""gymnasium-robotics PointMaze on the OGBench maze layouts and evaluation tasks.

The simulator is gymnasium-robotics' ``PointMazeEnv`` (MuJoCo, headless): a force-actuated
ball, observation ``(x, y, vx, vy)``, actions in [−1, 1]² (gear 100, mass 4.19, dt 0.01,
one MuJoCo step per control step, velocities clipped to ±5), success
``‖xy − goal‖ ≤ 0.45``. Layouts and tasks are OGBench's (``ogbench/locomaze/maze.py``):
medium and large are gymnasium-robotics' ``MEDIUM_MAZE`` / ``LARGE_MAZE`` (tested), giant
is passed as ``maze_map``. Tasks are (row, col) cells; a reset adds U(±0.25) noise to both
the start and the goal position (gymnasium-robotics' ``position_noise_range``).

Coordinates (gymnasium-robotics convention, one unit per cell; OGBench uses 4-unit cells
and an un-mirrored y axis — the same maze topology)::

    cell (i, j)  →  x = (j + 0.5) − W/2,   y = H/2 − (i + 0.5)      (W columns, H rows)
    wall cell    →  the closed square [x ± 0.5] × [y ± 0.5]

Units: the paper's constants are in OGBench units; :data:`UNITS` converts every
unit-bearing one in this single place (see :class:`Units`).

The maze map is ground truth for the data generator (the OGBench-style oracle in
:mod:`topogates.envs.oracle`) and for checks; the planner and the discovery code never
see it.

Temporary XML: gymnasium-robotics writes its generated maze XML into
``dirname(TemporaryDirectory())``, i.e. straight into the system temp directory under a
time-stamped name shared by every process on the machine. :func:`make_env` points
``tempfile.tempdir`` at a private directory for the duration of the constructor, checks
that the XML landed there, and deletes the directory once MuJoCo has loaded the model.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from topogates.envs.walled import WalledDomain

__all__ = ["MAZES", "TASKS", "HORIZONS", "Units", "UNITS", "PD_GAINS", "MazeGeometry",
           "PointMaze", "make_env", "pd_action", "task_cells", "run_jobs", "default_workers",
           "episode_seed", "TEMPDIR_LOCK"]

# ----------------------------------------------------------------------------- layouts
_MEDIUM = [[1, 1, 1, 1, 1, 1, 1, 1], [1, 0, 0, 1, 1, 0, 0, 1], [1, 0, 0, 1, 0, 0, 0, 1],
           [1, 1, 0, 0, 0, 1, 1, 1], [1, 0, 0, 1, 0, 0, 0, 1], [1, 0, 1, 0, 0, 1, 0, 1],
           [1, 0, 0, 0, 1, 0, 0, 1], [1, 1, 1, 1, 1, 1, 1, 1]]
_LARGE = [[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1],
          [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1], [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1],
          [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1], [1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 1],
          [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1], [1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
          [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]]
_GIANT = [[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
          [1, 0, 1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1],
          [1, 0, 1, 0, 1, 1, 0, 1, 0, 1, 0, 0, 1, 1, 0, 1],
          [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
          [1, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1],
          [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1],
          [1, 1, 1, 0, 1, 0, 1, 0, 0, 1, 0, 1, 0, 1, 1, 1],
          [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
          [1, 0, 1, 0, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1],
          [1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1],
          [1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1],
          [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]]

#: OGBench maze layouts (1 = wall, 0 = free), row-major, (row, col) = (i, j)
MAZES: dict[str, tuple[tuple[int, ...], ...]] = {
    "medium": tuple(map(tuple, _MEDIUM)),
    "large": tuple(map(tuple, _LARGE)),
    "giant": tuple(map(tuple, _GIANT)),
}

#: OGBench evaluation tasks, (start cell, goal cell) in (row, col), task 1..5
TASKS: dict[str, tuple[tuple[tuple[int, int], tuple[int, int]], ...]] = {
    "medium": (((1, 1), (6, 6)), ((6, 1), (1, 6)), ((5, 3), (4, 2)), ((6, 5), (6, 1)),
               ((2, 6), (1, 1))),
    "large": (((1, 1), (7, 10)), ((5, 4), (7, 1)), ((7, 4), (1, 10)), ((3, 8), (5, 4)),
              ((1, 1), (5, 4))),
    "giant": (((1, 1), (10, 14)), ((1, 14), (10, 1)), ((8, 14), (1, 1)), ((8, 3), (5, 12)),
              ((5, 9), (3, 8))),
}

#: episode horizon (control steps) per maze: OGBench's 1000 for medium/large; giant
#: paths are ≈ 2–3× longer in cells, so 2000 (a choice; OGBench's point-giant uses 1000
#: steps of a faster point mass)
HORIZONS: dict[str, int] = {"medium": 1000, "large": 1000, "giant": 2000}


# ----------------------------------------------------------------------------- units
@dataclass(frozen=True)
class Units:
    """The paper's unit-bearing constants, converted once, here.

    The paper's PointMaze/AntMaze numbers are in OGBench units, where a maze cell is
    ``ogbench_cell`` = 4 length units; gymnasium-robotics cells are ``cell`` = 1 unit. Every
    length-bearing constant is multiplied by ``scale = cell / ogbench_cell = 1/4``:

    ==========================  ==============  ==================  ======================
    constant                    paper (OGBench)  here (×1/4)         where in the paper
    ==========================  ==============  ==================  ======================
    lookahead ℓ                 2.0              0.5                 def:planner, rem:t5-numeric
    δ tolerance                 0.05             0.0125              sec:delta-closure
    near-wall band ω            1.0              0.25                rem:t5-numeric
    gate radius                 1.5              0.375               app:* (gate matching)
    OGBench success radius      1.0              0.25                (reported only)
    stall window displacement   0.3 / 50 steps   0.075 / 50 steps    E4 monitor A
    ==========================  ==============  ==================  ======================

    ℓ and the δ tolerance are d_η graph distances, d_η(x, y) = ‖η̃ ⊙ (x − y)‖. η is
    dimensionless (a ratio of displacements), so the position block of d_η scales exactly
    with the cell size. The velocity block does not convert: the two simulators have
    different time steps and force models, so velocities are in this simulator's units
    (a documented departure; the conversion is exact for positions only).

    Success: the environment's own criterion, ‖xy − goal‖ ≤ 0.45 (gymnasium-robotics),
    terminates the episode and defines SR. OGBench's criterion, radius 1.0 in 4-unit cells
    (0.25 here), is stricter; it is recorded but not used to stop episodes.
    """

    ogbench_cell: float = 4.0
    cell: float = 1.0
    paper_lookahead: float = 2.0
    paper_delta_tol: float = 0.05
    paper_omega: float = 1.0
    paper_gate_radius: float = 1.5
    paper_success_radius: float = 1.0
    paper_stall_displacement: float = 0.3
    stall_window: int = 50                     # control steps (a count, not converted)
    env_success_radius: float = 0.45           # gymnasium-robotics' own criterion

    @property
    def scale(self) -> float:
        return self.cell / self.ogbench_cell

    @property
    def lookahead(self) -> float:
        return self.paper_lookahead * self.scale

    @property
    def delta_tol(self) -> float:
        return self.paper_delta_tol * self.scale

    @property
    def omega(self) -> float:
        return self.paper_omega * self.scale

    @property
    def gate_radius(self) -> float:
        return self.paper_gate_radius * self.scale

    @property
    def ogbench_success_radius(self) -> float:
        return self.paper_success_radius * self.scale

    @property
    def stall_displacement(self) -> float:
        return self.paper_stall_displacement * self.scale

    def as_dict(self) -> dict:
        return dict(scale=self.scale, lookahead=self.lookahead, delta_tol=self.delta_tol,
                    omega=self.omega, gate_radius=self.gate_radius,
                    ogbench_success_radius=self.ogbench_success_radius,
                    stall_window=self.stall_window, stall_displacement=self.stall_displacement,
                    env_success_radius=self.env_success_radius)


UNITS = Units()


# ----------------------------------------------------------------------------- PD law
#: PD gains (kp, kd) of the force command a = kp (target − xy) − kd v, shared by the data
#: oracle and the planner's executor. From the model's constants, not tuned on outcomes:
#: the ball is the double integrator ẍ = (gear / m) a = 23.87 a (gear 100, m = 4.1888);
#: a critically damped loop with natural frequency ω_n = 10 rad/s (time constant 10
#: control steps) has kp = ω_n² / 23.87 = 4.19, kd = 2 ω_n / 23.87 = 0.838.
_ACCEL_PER_ACTION = 100.0 / (4.0 / 3.0 * np.pi * 0.1 ** 3 * 1000.0)
PD_GAINS = (100.0 / _ACCEL_PER_ACTION, 20.0 / _ACCEL_PER_ACTION)


def pd_action(xy: np.ndarray, vel: np.ndarray, target: np.ndarray,
              gains: tuple[float, float] = PD_GAINS) -> np.ndarray:
    """PD force command toward ``target``: u = kp (target − xy) − kd v, saturated to the
    unit disc (u / max(1, ‖u‖)), so far from the target it is a unit direction (OGBench's
    oracle action) and near it a damped approach."""
    kp, kd = gains
    u = kp * (np.asarray(target, float) - np.asarray(xy, float)) - kd * np.asarray(vel, float)
    n = float(np.hypot(u[0], u[1]))
    return u / n if n > 1.0 else u


# ----------------------------------------------------------------------------- geometry
def _as_map(maze) -> np.ndarray:
    if isinstance(maze, str):
        if maze not in MAZES:
            raise ValueError(f"maze: unknown maze {maze!r}; known: {sorted(MAZES)}")
        maze = MAZES[maze]
    m = np.asarray(maze)
    if m.ndim != 2 or m.shape[0] < 3 or m.shape[1] < 3 or not np.isin(m, (0, 1)).all():
        raise ValueError("maze: expected a 2-D 0/1 map (1 = wall) of at least 3x3 cells")
    return m.astype(np.int64)


@dataclass(frozen=True, eq=False)
class MazeGeometry:
    """Exact wall geometry of one layout in environment coordinates (ground truth).

    walls (n_walls, 4): closed squares (x0, y0, x1, y1), one per wall cell.
    """

    maze_map: np.ndarray

    @classmethod
    def of(cls, maze) -> "MazeGeometry":
        return cls(_as_map(maze))

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.maze_map.shape)  # (H rows, W columns)

    def cell_center(self, cells) -> np.ndarray:
        """(…, 2) xy of cell centres for (…, 2) (row, col) arrays."""
        c = np.asarray(cells, float)
        H, W = self.shape
        return np.stack([(c[..., 1] + 0.5) - W / 2, H / 2 - (c[..., 0] + 0.5)], axis=-1)

    def cell_of(self, xy) -> np.ndarray:
        """(…, 2) (row, col) integer cell containing each xy (floor convention)."""
        p = np.asarray(xy, float)
        H, W = self.shape
        i = np.floor(H / 2 - p[..., 1]).astype(np.int64)
        j = np.floor(p[..., 0] + W / 2).astype(np.int64)
        return np.stack([np.clip(i, 0, H - 1), np.clip(j, 0, W - 1)], axis=-1)

    @property
    def walls(self) -> np.ndarray:
        ij = np.argwhere(self.maze_map == 1)
        c = self.cell_center(ij)
        return np.column_stack([c[:, 0] - 0.5, c[:, 1] - 0.5, c[:, 0] + 0.5, c[:, 1] + 0.5])

    def free_cells(self) -> np.ndarray:
        return np.argwhere(self.maze_map == 0)

    def is_free_cell(self, cell) -> bool:
        i, j = int(cell[0]), int(cell[1])
        H, W = self.shape
        return 0 <= i < H and 0 <= j < W and self.maze_map[i, j] == 0

    def domain(self, weights=(1.0, 1.0)) -> tuple[WalledDomain, Callable[[np.ndarray], np.ndarray]]:
        """The layout as a :class:`~topogates.envs.walled.WalledDomain` in the
        η̃-weighted plane (d_η restricted to xy), plus the map env-xy → domain coords:
        (x, y) ↦ (w_x (x + W/2), w_y (y + H/2)). Axis scaling keeps walls axis-aligned."""
        w = np.asarray(weights, float)
        if w.shape != (2,) or not np.all(w > 0):
            raise ValueError(f"weights: need two positive xy weights, got {weights!r}")
        H, W = self.shape
        off = np.array([W / 2, H / 2])
        rects = tuple(tuple(float(v) for v in r) for r in
                      (self.walls + np.r_[off, off]) * np.r_[w, w])
        dom = WalledDomain(width=float(W * w[0]), height=float(H * w[1]), walls=rects,
                           start_box=(0, 0, 0, 0), goal=(0.0, 0.0), goal_radius=0.0)
        return dom, (lambda xy: (np.asarray(xy, float) + off) * w)

    def segment_crosses_wall(self, p, q) -> np.ndarray:
        """(N,) bool: the segment p → q meets a wall cell (closed squares, exact
        Liang–Barsky clipping, :meth:`WalledDomain.crosses_wall`).

        Shortcut (exact): a segment whose endpoints lie in the same free cell or in two
        4-adjacent free cells stays inside a convex union of free cells and cannot meet
        a wall; only the other segments are clipped against the walls."""
        p = np.atleast_2d(np.asarray(p, float))
        q = np.atleast_2d(np.asarray(q, float))
        if p.shape != q.shape or p.shape[1] != 2:
            raise ValueError(f"p, q: need two (N, 2) arrays of equal shape, got {p.shape}, {q.shape}")
        cp, cq = self.cell_of(p), self.cell_of(q)
        free_p = self.maze_map[cp[:, 0], cp[:, 1]] == 0
        free_q = self.maze_map[cq[:, 0], cq[:, 1]] == 0
        near = np.abs(cp - cq).sum(axis=1) <= 1
        out = np.zeros(len(p), dtype=bool)
        todo = np.flatnonzero(~(near & free_p & free_q))
        if todo.size:
            dom, tr = self.domain()
            out[todo] = dom.crosses_wall(tr(p[todo]), tr(q[todo]))
        return out

    def distance_to_wall(self, xy) -> np.ndarray:
        """(N,) Euclidean xy distance to the nearest wall cell (0 inside a wall).

        Exact: the 3×3 block of cells around the point is searched first; every wall
        cell outside it is at distance ≥ 1, so that result is final when < 1, and the
        remaining points are compared with every wall."""
        p = np.atleast_2d(np.asarray(xy, float))
        H, W = self.shape
        c = self.cell_of(p)
        best = np.full(len(p), np.inf)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                i, j = c[:, 0] + di, c[:, 1] + dj
                ok = (i >= 0) & (i < H) & (j >= 0) & (j < W)
                ok[ok] = self.maze_map[i[ok], j[ok]] == 1
                if ok.any():
                    cc = self.cell_center(np.stack([i[ok], j[ok]], axis=1))
                    dx = np.maximum(np.abs(p[ok, 0] - cc[:, 0]) - 0.5, 0.0)
                    dy = np.maximum(np.abs(p[ok, 1] - cc[:, 1]) - 0.5, 0.0)
                    best[ok] = np.minimum(best[ok], np.hypot(dx, dy))
        far = np.flatnonzero(best >= 1.0)
        if far.size:
            w = self.walls
            for lo in range(0, far.size, 4096):
                k = far[lo:lo + 4096]
                dx = np.maximum(np.maximum(w[None, :, 0] - p[k, None, 0], 0.0), p[k, None, 0] - w[None, :, 2])
                dy = np.maximum(np.maximum(w[None, :, 1] - p[k, None, 1], 0.0), p[k, None, 1] - w[None, :, 3])
                best[k] = np.sqrt(dx * dx + dy * dy).min(axis=1)
        return best

    def cell_distances(self, goal_cell, cell_cost: np.ndarray | None = None) -> np.ndarray:
        """Shortest 4-neighbour path cost from every free cell to ``goal_cell``
        (BFS hop count when ``cell_cost`` is None; else Dijkstra with edge cost
        (c_a + c_b)/2). +inf on walls / unreachable cells."""
        import heapq
        H, W = self.shape
        gi, gj = int(goal_cell[0]), int(goal_cell[1])
        if not self.is_free_cell((gi, gj)):
            raise ValueError(f"goal_cell: {goal_cell!r} is not a free cell")
        cost = np.ones((H, W)) if cell_cost is None else np.asarray(cell_cost, float)
        dist = np.full((H, W), np.inf)
        dist[gi, gj] = 0.0
        heap = [(0.0, gi, gj)]
        while heap:
            d, i, j = heapq.heappop(heap)
            if d > dist[i, j]:
                continue
            for di, dj in ((-1, 0), (0, -1), (1, 0), (0, 1)):   # OGBench's neighbour order
                ni, nj = i + di, j + dj
                if 0 <= ni < H and 0 <= nj < W and self.maze_map[ni, nj] == 0:
                    nd = d + 0.5 * (cost[i, j] + cost[ni, nj])
                    if nd < dist[ni, nj]:
                        dist[ni, nj] = nd
                        heapq.heappush(heap, (nd, ni, nj))
        return dist

    def next_cell(self, cell, dist: np.ndarray) -> tuple[int, int]:
        """OGBench's oracle subgoal cell: the 4-neighbour of ``cell`` with the smallest
        distance-to-goal, if smaller than the cell's own (else the cell itself)."""
        H, W = self.shape
        i, j = int(cell[0]), int(cell[1])
        best = (i, j)
        for di, dj in ((-1, 0), (0, -1), (1, 0), (0, 1)):
            ni, nj = i + di, j + dj
            if 0 <= ni < H and 0 <= nj < W and self.maze_map[ni, nj] == 0 \
                    and dist[ni, nj] < dist[best]:
                best = (ni, nj)
        return best


def task_cells(maze: str, task: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """(start cell, goal cell) of OGBench task ``task`` (1-based) of ``maze``."""
    if maze not in TASKS:
        raise ValueError(f"maze: unknown maze {maze!r}; known: {sorted(TASKS)}")
    if isinstance(task, bool) or not isinstance(task, (int, np.integer)) or not 1 <= task <= len(TASKS[maze]):
        raise ValueError(f"task: must be an integer in [1, {len(TASKS[maze])}], got {task!r}")
    return TASKS[maze][int(task) - 1]


# ----------------------------------------------------------------------------- seeds
def episode_seed(*key: Any) -> int:
    """A 32-bit seed from a tuple key (strings and ints), via SeedSequence of a stable
    hash: the same key gives the same episode in any process and any worker count."""
    import hashlib
    digest = hashlib.sha256(repr(tuple(key)).encode("utf-8")).digest()
    ent = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
    return int(np.random.SeedSequence(ent).generate_state(1, np.uint32)[0])


# ----------------------------------------------------------------------------- env
#: guards the process-global ``tempfile.tempdir`` while an environment writes its model
#: file (shared with topogates.envs.ogbench_env)
TEMPDIR_LOCK = threading.Lock()



class _LazyMujoco:
    """``mujoco``, imported on first use (this module is imported without MuJoCo too)."""

    def __getattr__(self, name):
        import mujoco
        return getattr(mujoco, name)


_mujoco = _LazyMujoco()


def _point_maze_module():
    """gymnasium-robotics' point_maze module. Its package ``__init__`` prints a notice about
    the Adroit hand environments' rewards to stderr on first import (farama_notifications);
    it concerns no environment used here and would be repeated by every worker process
    over the progress lines, so that import is made with stderr captured."""
    import contextlib
    import io
    import sys
    if "gymnasium_robotics" not in sys.modules:
        with contextlib.redirect_stderr(io.StringIO()):
            import gymnasium_robotics  # noqa: F401
    import gymnasium_robotics.envs.maze.point_maze as pm
    return pm

class PointMaze:
    """One gymnasium-robotics PointMaze instance on an OGBench layout (headless).

    ``reset(start_cell, goal_cell, seed)`` → (obs (4,), goal (2,)); ``step(a)`` →
    (obs (4,), success: bool). The episode is ``continuing_task=False``: the environment
    reports termination at its success radius 0.45.
    """

    def __init__(self, maze: str | Sequence[Sequence[int]], *, tmp_root: str | None = None):
        pm = _point_maze_module()  # MuJoCo only when needed

        self.maze_name = maze if isinstance(maze, str) else None
        self.geometry = MazeGeometry.of(maze)
        private = tempfile.mkdtemp(prefix="topogates-pointmaze-", dir=tmp_root)
        try:
            with TEMPDIR_LOCK:   # tempfile.tempdir is process-global
                saved = tempfile.tempdir
                tempfile.tempdir = private
                try:
                    env = pm.PointMazeEnv(maze_map=[list(r) for r in self.geometry.maze_map.tolist()],
                                          continuing_task=False, reward_type="sparse",
                                          render_mode=None)
                finally:
                    tempfile.tempdir = saved
            xml = os.path.realpath(env.tmp_xml_file_path)
            if os.path.dirname(xml) != os.path.realpath(private):
                env.close()
                raise RuntimeError(f"gymnasium-robotics wrote its maze XML to {xml}, not to the "
                                   f"private directory {private}")
            self.xml_path = xml
        finally:
            shutil.rmtree(private, ignore_errors=True)   # the model is in memory now
        self.env = env
        self._pe = env.point_env
        self.goal = np.zeros(2)

    @property
    def model(self):
        return self.env.point_env.model

    @property
    def data(self):
        return self.env.point_env.data

    @property
    def frame_skip(self) -> int:
        """MuJoCo steps per control step (``PointEnv.frame_skip``)."""
        return int(self._pe.frame_skip)

    def reset(self, start_cell, goal_cell, seed: int) -> tuple[np.ndarray, np.ndarray]:
        for name, c in (("start_cell", start_cell), ("goal_cell", goal_cell)):
            if not self.geometry.is_free_cell(c):
                raise ValueError(f"{name}: {tuple(c)!r} is not a free cell of this maze")
        obs, _ = self.env.reset(seed=int(seed), options={
            "reset_cell": np.asarray(start_cell, dtype=np.int64),
            "goal_cell": np.asarray(goal_cell, dtype=np.int64)})
        self.goal = np.asarray(obs["desired_goal"], float).copy()
        return np.asarray(obs["observation"], float).copy(), self.goal.copy()

    def step(self, action) -> tuple[np.ndarray, bool]:
        """One ``PointMazeEnv.step``, without the layers that compute nothing we read (issue
        #17): the same MuJoCo calls on the same model and data in the same order, so the
        trajectory is the environment's bit for bit (``tests/test_pointmaze.py`` checks it
        against ``env.step`` on random and saturating actions):

        * ``PointEnv.step``: the action clipped to [-1, 1]; ``_clip_velocity``: qvel clipped
          to [-5, 5] and ``set_state`` (qpos, qvel written back, then ``mj_forward``);
        * ``do_simulation``: the action-shape check, ``ctrl[:] = action``,
          ``mj_step(model, data, nstep=frame_skip)``, ``mj_rnePostConstraint``;
        * observation ``[qpos, qvel]``; success = ‖xy − goal‖ ≤ 0.45, as
          ``PointMazeEnv.step`` sets ``info["success"]``.

        Left out: the obs dict copies, the sparse reward and the terminated / truncated
        flags (not read), and ``update_goal`` (a no-op: ``continuing_task=False``).
        ``step_reference`` is the environment's own step, for tests and benchmarks."""
        pe = self._pe
        m, d = pe.model, pe.data
        # np.clip(x, lo, hi) is minimum(maximum(x, lo), hi), value for value (NaN included)
        a = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)
        qvel = np.minimum(np.maximum(d.qvel, -5.0), 5.0)
        d.qpos[:] = np.copy(d.qpos)
        d.qvel[:] = np.copy(qvel)
        if m.na == 0:
            d.act[:] = None
        _mujoco.mj_forward(m, d)
        if a.shape != (m.nu,):
            raise ValueError(f"action: expected shape {(m.nu,)}, got {a.shape}")
        d.ctrl[:] = a
        _mujoco.mj_step(m, d, nstep=pe.frame_skip)
        _mujoco.mj_rnePostConstraint(m, d)
        obs = np.concatenate([d.qpos, d.qvel]).ravel()
        dx = obs[:2] - self.env.goal
        return obs, bool(math.sqrt(dx.dot(dx)) <= 0.45)   # = np.linalg.norm(dx): sqrt(x.dot(x))

    def step_reference(self, action) -> tuple[np.ndarray, bool]:
        """``PointMazeEnv.step`` itself (what :meth:`step` reproduces)."""
        obs, _, terminated, _, info = self.env.step(np.asarray(action, dtype=np.float64))
        return np.asarray(obs["observation"], float).copy(), bool(info["success"])

    def close(self) -> None:
        self.env.close()


def make_env(maze: str | Sequence[Sequence[int]]) -> PointMaze:
    """A headless PointMaze on an OGBench layout (name or 0/1 map)."""
    return PointMaze(maze)


# ----------------------------------------------------------------------------- pool
def default_workers() -> int:
    """Both cores of the target machine (at most ``os.cpu_count()``)."""
    from topogates.fanout import default_workers as dw
    return dw()


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int | None = None,
             log: Callable[[str], None] | None = None) -> list:
    """``[fn(job) for job in jobs]`` on the current executor of :mod:`topogates.fanout`
    (local processes by default, a Dask cluster under ``verify.py --scheduler``).

    Results come back in job order and every job carries its own seeds, so the output is
    independent of the worker count and of the executor (tested). ``fn`` must be
    importable (module level). ``log``: progress lines (tasks done / remaining, ETA)."""
    from topogates.fanout import map_jobs
    return map_jobs(fn, jobs, workers=workers, log=log)
