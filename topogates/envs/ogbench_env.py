"""OGBench's own PointMaze (package ``ogbench`` 1.2.2) as the ``"ogbench"`` backend.

The environments are OGBench's, driven through ``gymnasium.make`` after ``import ogbench``
(``pointmaze-{medium,large,giant}-v0``, with gymnasium's TimeLimit / OrderEnforcing /
PassiveEnvChecker wrappers); nothing of them is re-implemented here. Mechanism, as read
in ``ogbench/locomaze/point.py``, ``maze.py`` and ``assets/point.xml`` (1.2.2):

* kinematic point: ``step(a)`` sets ``qpos ← qpos + 0.2·a`` and ``qvel ← 0``, then runs
  ``mj_step`` with ``nstep = frame_skip = 5`` (timestep 0.02, RK4: control dt 0.1); the
  5 sub-steps only resolve wall contact (a sphere of radius 0.7). Actions are in
  [−1, 1]² (the action space; the env itself does not clip, :meth:`OGBenchPointMaze.step`
  does, as the actuator ``ctrlrange`` says). Observation ``qpos`` = (x, y) only.
* maze unit 4: cell (i, j) has centre ``ij_to_xy`` = (4 j − 4, 4 i − 4); a wall cell is
  the square centre ± 2 (no y mirror, unlike gymnasium-robotics).
* reset: start and goal = the task's cell centres + U(±1)² each (``add_noise``:
  U(−noise, noise)·unit/4, noise = 1).
* success: ``‖xy − goal‖ ≤ 1.0`` (``_goal_tol`` of the point env) evaluated *after* the
  step (``success_timing='post'``); the episode terminates there
  (``terminate_at_goal=True``). :data:`UNITS` checks both at construction.
* tasks: the env's ``task_infos`` (init_ij, goal_ij) — equal to
  :data:`topogates.envs.pointmaze.TASKS` (tested); :func:`task_cells` reads the env.

Units: OGBench units are the paper's units, so the paper's constants apply directly
(:data:`UNITS`: ℓ = 2.0, δ tolerance 0.05, ω = 1.0, gate radius 1.5, success radius 1.0,
stall 0.3 per 50 steps; ``scale`` = 1). :meth:`OGBenchGeometry.to_pointmaze_xy` maps a
point to the gymnasium-robotics frame of :mod:`topogates.envs.pointmaze`
(x' = x/4 + 3/2 − W/2, y' = H/2 − 3/2 − y/4: the unit 1/4 and the y mirror).

Randomness: seeded numpy Generators only. OGBench's ``reset`` draws its start/goal noise
from the *global* ``np.random`` (and its 5 settling steps from the unseeded action
space). :meth:`OGBenchPointMaze.reset` therefore saves and restores the global state
around OGBench's reset, seeds the action space, and then places the start and the goal
itself through OGBench's own ``set_xy`` / ``set_goal`` at positions drawn with OGBench's
law U(±1)² from a Generator of the episode seed. The settling steps cannot leak into the
episode: the second ``MujocoEnv.reset`` inside OGBench's reset calls ``mj_resetData``.

D⁺ (:func:`generate`), following OGBench's navigate generator
(``data_gen_scripts/generate_locomaze.py`` of github.com/seohongpark/ogbench, with the
``commands.sh`` flags of ``pointmaze-*-navigate-v0``: ``--noise=0.5``,
``--max_episode_steps=1001`` (medium, large) / ``2001`` (giant)). Kept from it: the oracle
— OGBench's ``get_oracle_subgoal`` (BFS over free cells to the goal cell, the
4-neighbour with the smallest BFS value in the order up, left, down, right, its centre as
the subgoal; inside the goal cell the goal cell's centre), computed here per episode as
a table over cells by :meth:`OGBenchGeometry.subgoal_table` and tested equal to OGBench's
own function on every (cell, goal) pair; the action — the unit direction to the subgoal,
``d / (‖d‖ + 1e-6)``, + N(0, 0.5² I), clipped to [−1, 1]; the episode length. Departures:

1. start and goal are the evaluation task's cells (with the reset noise), not a start
   drawn from all free cells and goals drawn from the "vertex" cells;
2. one goal per episode: the episode stops at its first goal arrival (OGBench's own
   success rule, radius 1.0), where navigate samples a new goal and runs on for the
   full 1001 / 2001 steps with ``terminate_at_goal=False``; episodes that never arrive
   are discarded and counted (D⁺ = successful trajectories only, truncated at first
   arrival — the paper's ``app:transfer``);
3. seeded Generators (per-episode seeds, :func:`~topogates.envs.pointmaze.episode_seed`)
   instead of the global ``np.random``; batches of fixed episode indices, so the result
   does not depend on the worker count;
4. optional route variety, off by default (OGBench has none): ``cost_noise`` and
   ``detour_prob`` of :class:`OGBenchOracleConfig` have the meaning they have in
   :mod:`topogates.envs.oracle` (log-normal cell costs, a random via cell); at 0 the
   oracle is OGBench's BFS oracle;
5. only states are stored (x, y), not actions / qpos / qvel, float64 not float32, and
   there is no validation split.

Array layout of :func:`generate` (as :func:`topogates.envs.oracle.generate`, but 2-D
states: n trajectories, N = Σ T_i)::

    states (N, 2) x, y · lengths (n,) · episode (n,) · goal (n, 2) · start (n, 2) ·
    detour (n,) · attempts (1,) · failures (1,) · env_steps (1,)

Executor of the planner rollouts (:func:`rollout`): :func:`kinematic_action`, the
displacement command a = (target − xy)/0.2 saturated to the unit disc — OGBench's oracle
action (a unit direction) far from the target, an exact landing within one step of it.
:func:`topogates.planner.rollout` cannot drive this backend: its PD force law reads the
velocity block ``obs[2:]``, which OGBench's observation does not have.

A missing ``ogbench`` raises :class:`OGBenchNotInstalledError` (a ModuleNotFoundError
with ``name`` set) when an environment is made; nothing falls back to the
gymnasium-robotics backend. The module itself imports without ``ogbench``.
"""
from __future__ import annotations

import functools
import glob
import math
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, fields
from typing import Sequence

import numpy as np

from topogates.envs.pointmaze import (MAZES, TEMPDIR_LOCK, MazeGeometry, Units, episode_seed,
                                      run_jobs)
from topogates.stages import timed

__all__ = ["BACKEND", "OGBENCH_VERSION", "ENV_IDS", "DATA_HORIZONS", "ACTION_SCALE", "UNITS",
           "OGBenchNotInstalledError", "require_ogbench", "OGBenchGeometry", "OGBenchPointMaze",
           "make_env", "task_cells", "eval_horizon", "kinematic_action", "oracle_direction",
           "OGBenchOracleConfig", "oracle_episode", "oracle_batch", "generate", "generate_many",
           "planner_config", "rollout", "rollout_batch"]

#: the backend's name: recorded in every config this module returns (cache keys)
BACKEND = "ogbench"
#: the ogbench release this backend was written and tested against
OGBENCH_VERSION = "1.2.2"
#: gymnasium ids registered by ``import ogbench`` (the goal-conditioned, non-singletask envs)
ENV_IDS = {m: f"pointmaze-{m}-v0" for m in ("medium", "large", "giant")}
#: episode length of OGBench's navigate data (``commands.sh``: --max_episode_steps)
DATA_HORIZONS = {"medium": 1001, "large": 1001, "giant": 2001}
#: the point env's action-to-displacement factor (``PointEnv.step``: qpos += 0.2 · a)
ACTION_SCALE = 0.2
N_TASKS = 5
_RESET_STREAM, _ORACLE_STREAM = 0, 1     # Generator streams of one episode seed

#: the paper's constants in OGBench units (scale 1): lookahead 2.0, delta_tol 0.05,
#: omega 1.0, gate_radius 1.5, stall 0.3 / 50 steps; the env's success radius is
#: OGBench's own 1.0 (checked against the env at construction)
UNITS = Units(cell=4.0, env_success_radius=1.0)


# ----------------------------------------------------------------------------- import
class OGBenchNotInstalledError(ModuleNotFoundError):
    """The ``ogbench`` backend was asked for but ``ogbench`` (or a package it imports at
    import time, e.g. ``tqdm``) cannot be imported. ``name`` is the missing module.
    (``dm_control``, a declared dependency of ogbench, is not imported by ``import
    ogbench`` nor by the PointMaze envs; only by OGBench's manipulation envs.)"""


def require_ogbench():
    """``import ogbench`` (which registers its gymnasium ids) or raise
    :class:`OGBenchNotInstalledError` naming the package. Never falls back."""
    try:
        import ogbench  # noqa: F401  (registers pointmaze-*-v0 with gymnasium)
    except ImportError as e:
        missing = getattr(e, "name", None) or "ogbench"
        raise OGBenchNotInstalledError(
            f"the '{BACKEND}' environment backend needs the package 'ogbench' "
            f"(pip install ogbench=={OGBENCH_VERSION}); "
            f"importing it failed: {e}", name=missing) from e
    return ogbench


def _check_maze(maze) -> str:
    if not isinstance(maze, str) or maze not in ENV_IDS:
        raise ValueError(f"maze: unknown maze {maze!r}; the ogbench backend knows {sorted(ENV_IDS)}")
    return maze


def _check_task(task) -> int:
    if isinstance(task, bool) or not isinstance(task, (int, np.integer)) or not 1 <= task <= N_TASKS:
        raise ValueError(f"task: must be an integer in [1, {N_TASKS}], got {task!r}")
    return int(task)


# ----------------------------------------------------------------------------- geometry
@dataclass(frozen=True, eq=False)
class OGBenchGeometry:
    """The layout in OGBench coordinates (ground truth for the oracle and the checks).

    cell (i, j) → centre (unit·j − offset_x, unit·i − offset_y); the cell containing xy
    is OGBench's ``xy_to_ij`` (⌊(y + offset_y + unit/2)/unit⌋, same for x); a wall cell
    is the closed square centre ± unit/2. Map-only operations (BFS / Dijkstra fields,
    the next cell) are :class:`~topogates.envs.pointmaze.MazeGeometry`'s.
    """

    maze_map: np.ndarray
    unit: float = 4.0
    offset: tuple = (4.0, 4.0)

    @classmethod
    def of(cls, maze: str) -> "OGBenchGeometry":
        """From the layout table (equal to the env's ``maze_map``, tested)."""
        return cls(np.asarray(MAZES[_check_maze(maze)], dtype=np.int64))

    @functools.cached_property
    def grid(self) -> MazeGeometry:
        return MazeGeometry.of(self.maze_map)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.maze_map.shape)

    def cell_center(self, cells) -> np.ndarray:
        c = np.asarray(cells, float)
        return np.stack([self.unit * c[..., 1] - self.offset[0],
                         self.unit * c[..., 0] - self.offset[1]], axis=-1)

    def cell_of(self, xy) -> np.ndarray:
        p = np.asarray(xy, float)
        H, W = self.shape
        i = np.floor((p[..., 1] + self.offset[1] + 0.5 * self.unit) / self.unit).astype(np.int64)
        j = np.floor((p[..., 0] + self.offset[0] + 0.5 * self.unit) / self.unit).astype(np.int64)
        return np.stack([np.clip(i, 0, H - 1), np.clip(j, 0, W - 1)], axis=-1)

    @property
    def walls(self) -> np.ndarray:
        """(n_walls, 4) squares (x0, y0, x1, y1), one per wall cell."""
        c = self.cell_center(np.argwhere(self.maze_map == 1))
        h = 0.5 * self.unit
        return np.column_stack([c[:, 0] - h, c[:, 1] - h, c[:, 0] + h, c[:, 1] + h])

    def free_cells(self) -> np.ndarray:
        return np.argwhere(self.maze_map == 0)

    def is_free_cell(self, cell) -> bool:
        return self.grid.is_free_cell(cell)

    def subgoal_table(self, goal_cell, cell_cost: np.ndarray | None = None) -> np.ndarray:
        """(H, W, 2) oracle subgoal xy for the agent in each free cell (NaN on walls):
        the centre of the 4-neighbour with the smallest distance to ``goal_cell`` if
        smaller than the cell's own, else the cell's own centre — OGBench's
        ``get_oracle_subgoal`` for ``cell_cost=None`` (BFS, tested equal), the Dijkstra
        route on perturbed costs otherwise."""
        dist = self.grid.cell_distances(goal_cell, cell_cost)
        H, W = self.shape
        out = np.full((H, W, 2), np.nan)
        for i, j in self.free_cells().tolist():
            out[i, j] = self.cell_center(self.grid.next_cell((i, j), dist))
        return out

    def to_pointmaze_xy(self, xy) -> np.ndarray:
        """OGBench xy → the gymnasium-robotics frame of :class:`MazeGeometry` (unit 1,
        y mirrored): the same cell maps to the same cell, lengths scale by 1/unit."""
        p = np.asarray(xy, float)
        H, W = self.shape
        j = (p[..., 0] + self.offset[0]) / self.unit
        i = (p[..., 1] + self.offset[1]) / self.unit
        return np.stack([j + 0.5 - W / 2, H / 2 - (i + 0.5)], axis=-1)

    def from_pointmaze_xy(self, xy) -> np.ndarray:
        """The inverse of :meth:`to_pointmaze_xy`: the gymnasium-robotics frame → OGBench xy."""
        p = np.asarray(xy, float)
        H, W = self.shape
        j = p[..., 0] - 0.5 + W / 2
        i = H / 2 - 0.5 - p[..., 1]
        return np.stack([self.unit * j - self.offset[0], self.unit * i - self.offset[1]], axis=-1)


# ----------------------------------------------------------------------------- env
def _close_fds_to(path: str) -> None:
    """OGBench's ``tempfile.mkstemp`` leaves its descriptor open: close descriptors of
    this process that point at ``path`` (Linux /proc; a no-op elsewhere)."""
    for fd_path in glob.glob("/proc/self/fd/*"):
        try:
            if os.path.realpath(os.readlink(fd_path)) == path:
                os.close(int(os.path.basename(fd_path)))
        except (OSError, ValueError):
            pass


class OGBenchPointMaze:
    """One OGBench PointMaze (``gymnasium.make(ENV_IDS[maze])``), headless.

    ``reset(start_cell, goal_cell, seed)`` → (obs (2,), goal (2,)); ``step(a)`` →
    (obs (2,), success: bool), success = OGBench's ``info['success']``. Same shape as
    :class:`topogates.envs.pointmaze.PointMaze`, in OGBench units.

    ``max_episode_steps``: the TimeLimit of ``gymnasium.make`` (default: the registered
    1000). OGBench writes the maze XML with ``tempfile.mkstemp`` into the system temp
    directory and keeps it; here it goes to a private directory, deleted (and the
    descriptor closed) once MuJoCo has loaded the model.
    """

    backend = BACKEND

    def __init__(self, maze: str, *, max_episode_steps: int | None = None,
                 tmp_root: str | None = None):
        self.maze_name = _check_maze(maze)
        self.env_id = ENV_IDS[maze]
        ogbench = require_ogbench()
        import gymnasium

        kw = {} if max_episode_steps is None else dict(max_episode_steps=int(max_episode_steps))
        private = tempfile.mkdtemp(prefix="topogates-ogbench-", dir=tmp_root)
        try:
            with TEMPDIR_LOCK:   # tempfile.tempdir is process-global
                saved = tempfile.tempdir
                tempfile.tempdir = private
                try:
                    env = gymnasium.make(self.env_id, render_mode=None, **kw)
                finally:
                    tempfile.tempdir = saved
            xml = os.path.realpath(env.unwrapped.fullpath)
            if os.path.dirname(xml) != os.path.realpath(private):
                env.close()
                raise RuntimeError(f"ogbench wrote its maze XML to {xml}, not to {private}")
            _close_fds_to(xml)
        finally:
            shutil.rmtree(private, ignore_errors=True)
        self.env = env
        self.ogbench_version = getattr(ogbench, "__version__", None) or _dist_version()
        u = env.unwrapped
        self.geometry = OGBenchGeometry(np.asarray(u.maze_map, dtype=np.int64),
                                        float(u._maze_unit), (float(u._offset_x), float(u._offset_y)))
        self.tasks = tuple((tuple(int(v) for v in t["init_ij"]), tuple(int(v) for v in t["goal_ij"]))
                           for t in u.task_infos)
        self.max_episode_steps = int(env.spec.max_episode_steps)
        self._noise = float(u._noise) * float(u._maze_unit) / 4.0    # add_noise half-width
        # the mechanism this backend's docstring (and UNITS) rely on; a drift is an error
        found = dict(unit=float(u._maze_unit), success_radius=float(u._goal_tol),
                     frame_skip=int(u.frame_skip), success_timing=u._success_timing,
                     terminate_at_goal=bool(u._terminate_at_goal), add_noise_to_goal=bool(u._add_noise_to_goal))
        want = dict(unit=UNITS.cell, success_radius=UNITS.env_success_radius, frame_skip=5,
                    success_timing="post", terminate_at_goal=True, add_noise_to_goal=True)
        if found != want:
            env.close()
            raise RuntimeError(f"ogbench {self.ogbench_version} {self.env_id}: expected {want}, found {found}")
        self.goal = np.zeros(2)

    @property
    def unwrapped(self):
        return self.env.unwrapped

    @property
    def model(self):
        return self.env.unwrapped.model

    @property
    def data(self):
        return self.env.unwrapped.data

    @property
    def success_radius(self) -> float:
        return float(self.env.unwrapped._goal_tol)

    def reset(self, start_cell, goal_cell, seed: int) -> tuple[np.ndarray, np.ndarray]:
        for name, c in (("start_cell", start_cell), ("goal_cell", goal_cell)):
            if not self.geometry.is_free_cell(c):
                raise ValueError(f"{name}: {tuple(c)!r} is not a free cell of this maze")
        seed = int(seed)
        s = tuple(int(v) for v in start_cell)
        g = tuple(int(v) for v in goal_cell)
        rng = np.random.default_rng([seed, _RESET_STREAM])
        h = self._noise
        start_xy = self.geometry.cell_center(s) + rng.uniform(-h, h, size=2)   # OGBench's law
        goal_xy = self.geometry.cell_center(g) + rng.uniform(-h, h, size=2)
        u = self.env.unwrapped
        self.env.action_space.seed(seed)             # OGBench's settling steps (wiped anyway)
        state = np.random.get_state()                # OGBench's add_noise uses np.random
        try:
            self.env.reset(seed=seed, options=dict(task_info=dict(init_ij=s, goal_ij=g)))
        finally:
            np.random.set_state(state)
        u.set_goal(goal_xy=goal_xy)
        u.set_xy(start_xy)
        self.goal = np.asarray(u.cur_goal_xy, float).copy()
        return np.asarray(u.get_ob(), float).copy(), self.goal.copy()

    def reset_task(self, task: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Reset to OGBench task ``task`` (1-based) of the env's ``task_infos``."""
        s, g = self.tasks[_check_task(task) - 1]
        return self.reset(s, g, seed)

    def step(self, action) -> tuple[np.ndarray, bool]:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)   # the actuator ctrlrange
        obs, _, _, _, info = self.env.step(a)
        return np.asarray(obs, float).copy(), bool(info["success"])

    def close(self) -> None:
        self.env.close()


def _dist_version() -> str | None:
    try:
        from importlib.metadata import version
        return version("ogbench")
    except Exception:
        return None


def make_env(maze: str, *, max_episode_steps: int | None = None) -> OGBenchPointMaze:
    """An OGBench PointMaze by name ('medium' | 'large' | 'giant')."""
    return OGBenchPointMaze(maze, max_episode_steps=max_episode_steps)


@functools.lru_cache(maxsize=None)
def _env_facts(maze: str) -> tuple:
    """(tasks, episode length, observation size) of one maze: one env per maze and process."""
    env = make_env(maze)
    try:
        return env.tasks, env.max_episode_steps, int(np.prod(env.env.observation_space.shape))
    finally:
        env.close()


def observation_dim(maze: str) -> int:
    """The size of the registered env's observation (``observation_space.shape``; 2 for
    OGBench's PointMaze: x, y), read with the tasks (:func:`_env_facts`)."""
    return _env_facts(_check_maze(maze))[2]


def task_cells(maze: str, task: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """(start cell, goal cell) of task ``task`` (1-based), read from the env's
    ``task_infos`` (one env per maze and process, cached)."""
    tasks = _env_facts(_check_maze(maze))[0]
    task = _check_task(task)
    if task > len(tasks):
        raise ValueError(f"task: {maze} has {len(tasks)} tasks, got {task}")
    return tasks[task - 1]


def eval_horizon(maze: str) -> int:
    """The registered episode length (``max_episode_steps`` of ``ENV_IDS[maze]``)."""
    return _env_facts(_check_maze(maze))[1]


# ----------------------------------------------------------------------------- actions
def oracle_direction(xy, subgoal) -> np.ndarray:
    """OGBench's oracle action: the unit direction d / (‖d‖ + 1e-6), d = subgoal − xy."""
    d = np.asarray(subgoal, float) - np.asarray(xy, float)
    return d / (math.hypot(d[0], d[1]) + 1e-6)


def kinematic_action(xy, target, scale: float = ACTION_SCALE) -> np.ndarray:
    """Displacement command toward ``target``: u = (target − xy)/scale saturated to the
    unit disc — a unit direction (OGBench's oracle action) far from the target, and the
    exact remaining displacement within one step (``qpos += 0.2 a``) of it."""
    u = (np.asarray(target, float) - np.asarray(xy, float)) / scale
    n = math.hypot(u[0], u[1])
    return u / n if n > 1.0 else u


# ----------------------------------------------------------------------------- D⁺
@dataclass(frozen=True)
class OGBenchOracleConfig:
    """Config of one (maze, task) D⁺ on the ogbench backend; every field (and the
    derived ``env_id``) enters the cache key through :meth:`as_dict`. Same fields as
    :class:`topogates.envs.oracle.OracleConfig` (no PD gains: the point is kinematic),
    plus ``backend``."""

    maze: str
    task: int
    n_success: int = 200           # |D⁺| per task (theorems.t5_cascade.Experiment.n_success)
    batch: int = 40
    max_attempts: int = 2000
    horizon: int = 0               # 0 -> DATA_HORIZONS[maze] (OGBench's navigate length)
    action_noise: float = 0.5      # OGBench navigate --noise
    cost_noise: float = 0.0        # departure 4 (off: OGBench's BFS oracle)
    detour_prob: float = 0.0       # departure 4 (off)
    seed: int = 0
    backend: str = BACKEND

    def __post_init__(self):
        _check_maze(self.maze)
        _check_task(self.task)
        if self.backend != BACKEND:
            raise ValueError(f"backend: this config is for {BACKEND!r}, got {self.backend!r}")
        for name in ("n_success", "batch", "max_attempts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: must be a positive integer, got {v!r}")
        for name in ("horizon", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}: must be an integer >= 0, got {v!r}")
        if not (self.action_noise >= 0 and self.cost_noise >= 0 and 0 <= self.detour_prob <= 1):
            raise ValueError("action_noise, cost_noise must be >= 0 and detour_prob in [0, 1]")

    @property
    def steps(self) -> int:
        return int(self.horizon or DATA_HORIZONS[self.maze])

    def as_dict(self) -> dict:
        d = asdict(self)
        d["horizon"] = self.steps
        d["env_id"] = ENV_IDS[self.maze]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "OGBenchOracleConfig":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def oracle_episode(env: OGBenchPointMaze, cfg: OGBenchOracleConfig, index: int) -> dict:
    """Episode ``index`` of ``cfg``: states (T+1, 2), success, goal, start, detour."""
    start_cell, goal_cell = env.tasks[cfg.task - 1]           # the env's task_infos
    geom = env.geometry
    seed = episode_seed("oracle", BACKEND, cfg.seed, cfg.maze, cfg.task, int(index))
    rng = np.random.default_rng([seed, _ORACLE_STREAM])
    obs, goal = env.reset(start_cell, goal_cell, seed=seed)
    H, W = geom.shape
    cost = np.exp(cfg.cost_noise * rng.standard_normal((H, W)))  # drawn always: stable streams
    legs = [tuple(goal_cell)]
    detour = bool(rng.random() < cfg.detour_prob)
    if detour:
        free = [tuple(c) for c in geom.free_cells().tolist()
                if tuple(c) not in (tuple(start_cell), tuple(goal_cell))]
        legs.insert(0, free[int(rng.integers(len(free)))])
    tables = [geom.subgoal_table(c, None if cfg.cost_noise == 0 else cost) for c in legs]
    leg = 0
    states = [obs]
    success = False
    u, (ox, oy) = geom.unit, geom.offset
    for _ in range(cfg.steps):
        # geom.cell_of, inlined for one point (the oracle's hot loop)
        cell = (min(max(math.floor((obs[1] + oy + 0.5 * u) / u), 0), H - 1),
                min(max(math.floor((obs[0] + ox + 0.5 * u) / u), 0), W - 1))
        if leg < len(legs) - 1 and cell == legs[leg]:
            leg += 1
        a = oracle_direction(obs, tables[leg][cell])
        a = np.clip(a + cfg.action_noise * rng.standard_normal(2), -1.0, 1.0)
        obs, success = env.step(a)
        states.append(obs)
        if success:
            break
    return dict(states=np.asarray(states), success=success, goal=goal,
                start=states[0][:2].copy(), detour=detour)


def oracle_batch(env: OGBenchPointMaze, cfg: OGBenchOracleConfig, indices) -> list[dict]:
    """Episodes ``indices`` of ``cfg`` in lockstep (:class:`topogates.envs.lockstep.OGBenchBatch`):
    the dicts of ``[oracle_episode(env, cfg, i) for i in indices]``, bit for bit
    (``tests/test_lockstep.py``). Per episode the pre-loop draws are
    :func:`oracle_episode`'s, in its order, and its per-step ``standard_normal(2)`` is one
    ``standard_normal((T, 2))`` drawn up front (the same stream)."""
    from topogates.envs.lockstep import OGBenchBatch, run_lockstep, unit_rows
    indices = [int(i) for i in indices]
    n = len(indices)
    if n == 0:
        return []
    start_cell, goal_cell = env.tasks[cfg.task - 1]
    geom = env.geometry
    H, W = geom.shape
    T = cfg.steps
    seeds = [episode_seed("oracle", BACKEND, cfg.seed, cfg.maze, cfg.task, i) for i in indices]
    batch = OGBenchBatch(env)
    obs, goal = batch.reset(start_cell, goal_cell, seeds)
    free = None
    legs = np.zeros((n, 2, 2), np.int64)
    last = np.zeros(n, np.int64)
    detours = np.zeros(n, bool)
    tables = np.empty((n, 2, H, W, 2))
    noise = np.empty((n, T, 2))
    for k, seed in enumerate(seeds):
        rng = np.random.default_rng([seed, _ORACLE_STREAM])
        cost = np.exp(cfg.cost_noise * rng.standard_normal((H, W)))
        lk = [tuple(goal_cell)]
        detours[k] = bool(rng.random() < cfg.detour_prob)
        if detours[k]:
            if free is None:
                free = [tuple(c) for c in geom.free_cells().tolist()
                        if tuple(c) not in (tuple(start_cell), tuple(goal_cell))]
            lk.insert(0, free[int(rng.integers(len(free)))])
        for li, c in enumerate(lk):
            legs[k, li] = c
            tables[k, li] = geom.subgoal_table(c, None if cfg.cost_noise == 0 else cost)
        last[k] = len(lk) - 1
        noise[k] = rng.standard_normal((T, 2))
    leg = np.zeros(n, np.int64)
    u, (ox, oy) = geom.unit, geom.offset

    def control(t, rows, X):
        ci = np.minimum(np.maximum(np.floor((X[:, 1] + oy + 0.5 * u) / u).astype(np.int64), 0), H - 1)
        cj = np.minimum(np.maximum(np.floor((X[:, 0] + ox + 0.5 * u) / u).astype(np.int64), 0), W - 1)
        lg = leg[rows]
        at = (ci == legs[rows, lg, 0]) & (cj == legs[rows, lg, 1])
        lg = lg + ((lg < last[rows]) & at)
        leg[rows] = lg
        a = unit_rows(tables[rows, lg, ci, cj] - X, 1e-6)          # oracle_direction, row-wise
        return np.minimum(np.maximum(a + cfg.action_noise * noise[rows, t], -1.0), 1.0)   # = np.clip
    states, length, success = run_lockstep(batch, obs, T, control)
    return [dict(states=states[k, :length[k]].copy(), success=bool(success[k]), goal=goal[k].copy(),
                 start=states[k, 0, :2].copy(), detour=bool(detours[k])) for k in range(n)]


@timed("data")
def _batch_job(args) -> list[dict]:
    """Worker: episodes [lo, hi) of one config (module level: picklable under spawn), in
    lockstep (:func:`oracle_batch`; :func:`oracle_episode` is the per-episode reference)."""
    cfg_dict, lo, hi = args
    cfg = OGBenchOracleConfig.from_dict(cfg_dict)
    env = make_env(cfg.maze, max_episode_steps=cfg.steps)
    try:
        return oracle_batch(env, cfg, range(lo, hi))
    finally:
        env.close()


@timed("data")
def generate(cfg: OGBenchOracleConfig, *, workers: int | None = None, log=None) -> dict[str, np.ndarray]:
    """D⁺ of one (maze, task): ``cfg.n_success`` successful trajectories (layout above)."""
    return generate_many([cfg], workers=workers, log=log)[0]


@timed("data")
def generate_many(cfgs: Sequence[OGBenchOracleConfig], *, workers: int | None = None,
                  log=None) -> list[dict[str, np.ndarray]]:
    """D⁺ of several configs; the batching of :func:`topogates.envs.oracle.generate_many`
    (rounds of fixed-index batches in one process pool, D⁺ = the first successes in index
    order, ValueError after ``max_attempts`` episodes)."""
    cfgs = list(cfgs)
    for c in cfgs:
        if not isinstance(c, OGBenchOracleConfig):
            raise ValueError(f"cfgs: expected OGBenchOracleConfig, got {type(c).__name__}")
    require_ogbench()                 # fail here, clearly, not inside a worker
    t0 = time.perf_counter()
    state = [dict(kept=[], idx=[], attempts=0, failures=0, steps=0, nxt=0) for _ in cfgs]
    while True:
        jobs, owner = [], []
        for k, (cfg, st) in enumerate(zip(cfgs, state)):
            need = cfg.n_success - len(st["kept"])
            if need <= 0:
                continue
            if st["nxt"] >= cfg.max_attempts:
                raise ValueError(f"max_attempts: {cfg.max_attempts} episodes gave only "
                                 f"{len(st['kept'])} of {cfg.n_success} successes "
                                 f"({BACKEND} {cfg.maze} task {cfg.task})")
            for _ in range(max(2, -(-need // cfg.batch))):
                hi = min(st["nxt"] + cfg.batch, cfg.max_attempts)
                if hi > st["nxt"]:
                    jobs.append((cfg.as_dict(), st["nxt"], hi))
                    owner.append(k)
                st["nxt"] = hi
        if not jobs:
            break
        results = run_jobs(_batch_job, jobs, workers=workers, log=log)
        for k, (_, lo, _), eps in zip(owner, jobs, results):
            cfg, st = cfgs[k], state[k]
            for i, ep in enumerate(eps):
                st["attempts"] += 1
                st["steps"] += len(ep["states"]) - 1
                if not ep["success"]:
                    st["failures"] += 1
                elif len(st["kept"]) < cfg.n_success:
                    st["kept"].append(ep)
                    st["idx"].append(lo + i)
    out = []
    for cfg, st in zip(cfgs, state):
        kept = st["kept"]
        if log is not None:
            log(f"{BACKEND} oracle {cfg.maze} task {cfg.task}: {len(kept)} trajectories from "
                f"{st['attempts']} episodes ({st['failures']} timeouts), {st['steps']} env steps")
        out.append(dict(
            states=np.concatenate([e["states"] for e in kept]).astype(np.float64),
            lengths=np.array([len(e["states"]) for e in kept], dtype=np.int64),
            episode=np.asarray(st["idx"], dtype=np.int64),
            goal=np.array([e["goal"] for e in kept], dtype=np.float64).reshape(-1, 2),
            start=np.array([e["start"] for e in kept], dtype=np.float64).reshape(-1, 2),
            detour=np.array([e["detour"] for e in kept], dtype=np.int64),
            attempts=np.array([st["attempts"]]), failures=np.array([st["failures"]]),
            env_steps=np.array([st["steps"]])))
    if log is not None:
        steps = sum(st["steps"] for st in state)
        dt = time.perf_counter() - t0
        log(f"{BACKEND} oracle total: {steps} env steps in {dt:.1f}s = {steps / max(dt, 1e-9):,.0f} steps/s")
    return out


# ----------------------------------------------------------------------------- planner
def planner_config(**overrides):
    """:class:`~topogates.planner.PlannerConfig` for this backend: the position carrier
    (state_dims (0, 1), the whole observation), ℓ = 2.0 and the stall displacement 0.3
    in OGBench units. ``gains`` stay at their default and are unused (the executor is
    :func:`kinematic_action`)."""
    from topogates.planner import PlannerConfig
    kw = dict(lookahead=UNITS.lookahead, state_dims=(0, 1), stall_window=UNITS.stall_window,
              stall_displacement=UNITS.stall_displacement)
    kw.update(overrides)
    return PlannerConfig(**kw)


@timed("rollouts")
def rollout(env: OGBenchPointMaze, planner, start_cell, goal_cell, seed: int, horizon: int,
            *, frame: bool = False) -> dict:
    """One pure-planner episode (``def:planner``: anchor, ℓ-waypoint, docking) with the
    :func:`kinematic_action` executor; the layout of :func:`topogates.planner.rollout`
    with 2-D states. ``success``: OGBench's rule (radius 1.0, after the step).

    ``frame``: the planner was built in the gymnasium-robotics frame
    (:meth:`OGBenchGeometry.to_pointmaze_xy`, the frame of the analysis in
    :mod:`theorems.pointmaze_data`): it sees observations and the goal mapped into that
    frame, its target is mapped back to OGBench xy for the executor, and the stored
    states / targets / goal are in the frame. The env, its action, its success rule and
    the executor stay OGBench's, in OGBench units."""
    for name, v in (("seed", seed), ("horizon", horizon)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name}: must be an integer >= 0, got {v!r}")
    g = env.geometry
    to_frame = g.to_pointmaze_xy if frame else np.asarray
    from_frame = g.from_pointmaze_xy if frame else np.asarray
    obs, goal = env.reset(start_cell, goal_cell, seed=int(seed))
    goal_p = to_frame(goal)
    states, anchors, wps, targets = [to_frame(obs)], [], [], []
    success = False
    for _ in range(int(horizon)):
        tgt, q, w = planner.target(states[-1], goal_p)
        anchors.append(q)
        wps.append(w)
        targets.append(tgt)
        obs, success = env.step(kinematic_action(obs, from_frame(tgt)))
        states.append(to_frame(obs))
        if success:
            break
    states = np.asarray(states)
    anchors.append(int(planner.anchor(states[-1:])[0]))
    return dict(states=states, anchor=np.asarray(anchors, np.int64),
                waypoint=np.asarray(wps, np.int64), target=np.asarray(targets).reshape(-1, 2),
                success=bool(success), goal=np.asarray(goal_p, float))


@timed("rollouts")
def rollout_batch(job) -> list[dict]:
    """Worker for :func:`~topogates.envs.pointmaze.run_jobs`, the job layout of
    :func:`topogates.planner.rollout_batch`: (planner arrays, PlannerConfig fields, maze,
    start cell, goal cell, [episode seeds], horizon), optionally followed by ``frame``
    (:func:`rollout`; default False)."""
    from topogates.planner import Planner, PlannerConfig
    arrays, cfg, maze, start, goal, seeds, horizon, *rest = job
    frame = bool(rest[0]) if rest else False
    cfg = dict(cfg)
    cfg["gains"], cfg["state_dims"] = tuple(cfg["gains"]), tuple(cfg["state_dims"])
    planner = Planner.from_arrays(arrays, PlannerConfig(**cfg))
    env = make_env(maze, max_episode_steps=max(int(horizon), 1))
    try:
        return [rollout(env, planner, start, goal, s, horizon, frame=frame) for s in seeds]
    finally:
        env.close()
