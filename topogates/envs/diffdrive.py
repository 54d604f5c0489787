"""A non-holonomic differential-drive robot in the OGBench mazes: the ``"diffdrive"`` backend.

The third embodiment of issue 16 (after OGBench's kinematic point, :mod:`ogbench_env`, and
gymnasium-robotics' force-driven ball, :mod:`pointmaze`). The robot and the maze are our
own MJCF (:func:`mjcf`, an XML string generated here; nothing is read from OGBench), in
**OGBench units**: maze unit 4, cell (i, j) centre (4 j − 4, 4 i − 4), wall cell = the box
centre ± 2 in x and y, height 2 (OGBench's ``maze_height`` 0.5 × unit), the floor the plane
z = 0. The layout and the cell maths are :class:`~topogates.envs.ogbench_env.OGBenchGeometry`'s
(the same object, so ``scale`` = 1 and :data:`UNITS` is OGBench's); the wall geoms are
tested equal, position and half-size, to OGBench's own ``block_i_j`` geoms.

Robot (body frame: x forward, y left, origin = the axle midpoint = the footprint centre;
one OGBench length unit is one metre to MuJoCo, g = 9.81, masses in kg)::

         y
         ^        chassis   cylinder r = 0.65 (the footprint; OGBench's sphere: 0.7),
    +----|----+             half-height 0.15, 0.25 … 0.55 above the floor, mass 3,
    | [wheel] |             contact with the walls only (a bumper, friction 0.2)
    |    o--- |-(caster)--> x
    | [wheel] |   ballast   box at x = +0.3, mass 2 (puts the centre of mass between
    +---------+             the axle and the caster: the tripod is statically stable)
    wheels: cylinders r = 0.3, half-width 0.05, at y = ±0.5 (track 2B = 1.0), mass 0.3,
            hinge about y, friction 1 with the floor (condim 3: rolling + lateral grip)
    caster: sphere r = 0.12 at x = +0.45, frictionless (condim 1, priority 1 over the floor)

* joints: a free joint on the chassis (6 DoF: it rolls on its wheels and caster, nothing
  holds it to the plane) + one hinge per wheel. Planar slide/slide/hinge joints were not
  needed: with the ballast forward of the axle (centre of mass 0.12 ahead of it) and the
  wheel torque limit below the tipping torque (2 · 2 N·m < m g · 0.12 ≈ 6.8 N·m; measured:
  the robot does wheelies from ≈ 3 N·m per wheel) the chassis stays within a degree of
  level under bang-bang wheel commands and when stalled against a wall (tested).
* actuators: one ``velocity`` servo per wheel, torque = kv (φ̇_cmd − φ̇), kv = 2 N·m·s,
  torque limit ±2 N·m, command range ±12 rad/s (3.6 units/s at the rim). Stall against a
  wall, turning in place, the scrub of the wheels' width while turning and slip on a low
  friction floor are MuJoCo contact physics (tested); nothing is scripted. Turning in
  place is not the ideal pivot: the wheels scrub (yaw rate ≈ 2.5 rad/s for a no-slip 3.0)
  and the spin centre lies between the axle and the centre of mass, so the axle midpoint
  circles it within ≈ 0.15 units.
* integration: timestep 0.005 s, ``implicitfast``, :data:`N_SUBSTEPS` = 20 MuJoCo steps per
  control step, so the control period is 0.1 s — OGBench's point (0.02 s × frame_skip 5).
* observation (5,): (x, y, heading θ, forward speed v, yaw rate θ̇) from ``MjData``:
  xy = the free joint's position, θ = the yaw of its quaternion, v = the world linear
  velocity projected on the heading, θ̇ = the world-z component of the angular velocity.
* reset: start and goal = the task's cell centres + U(±1)² each (OGBench's ``add_noise``
  law), heading θ₀ ~ U(−π, π) (OGBench's point has no heading; a uniform one is the
  rotation-invariant choice), at rest, wheels at angle 0.
* success: ‖xy − goal‖ ≤ 1.0 after the step (OGBench's ``_goal_tol`` and ``'post'`` timing).

Controller (:func:`velocity_command`: a unicycle tracker of a planar velocity command)::

    w  = (0.2 / 0.1) · a                 a planar velocity, units/s (OGBench: qpos += 0.2 a)
    α  = wrap(atan2(w_y, w_x) − θ)       heading error
    v  = ‖w‖ · max(cos α, 0)             forward speed, reduced by the heading error
    ω  = clip(K_ω α, ±Ω)                 K_ω = 4 /s, Ω = 4 rad/s
    φ̇_l, φ̇_r = (v ∓ B ω) / R            wheel speeds, scaled down together (curvature kept)
                                          so that max |φ̇| ≤ 12 rad/s

so the robot turns in place when the command points behind it and drives a curve
otherwise. :func:`waypoint_command` drives toward a planar target (the executor for
planner rollouts: full speed, slowing inside 1.5 of the target).

D⁺ (:func:`generate`): the noisy-oracle protocol of :mod:`ogbench_env` with the action
realised by the controller. Per control step: the oracle subgoal s = the BFS next-cell
centre (:meth:`OGBenchGeometry.subgoal_table`, tested equal to OGBench's
``get_oracle_subgoal``; in the goal cell the goal cell's centre), the oracle action
a = clip(d / (‖d‖ + 1e-6) + ε, −1, 1), d = s − xy, ε ~ N(0, 0.5² I) — *exactly* OGBench's
navigate action and noise, here read as the planar velocity command w = 2 a that OGBench's
point would execute in one step, and handed to the unicycle tracker. For the point, ε is a
displacement error of σ = 0.1 per step per axis; for the robot it is a heading-command error
of about atan(0.5) ≈ 0.46 rad (and a speed error), low-passed by the turn-rate gain
(K_ω · 0.1 s = 0.4 of it per step). Episodes are truncated at the first arrival (radius
1.0); episodes that never arrive within the horizon (OGBench's navigate length 1001 / 2001)
are discarded and counted (``attempts`` / ``failures``: the oracle success fraction is
1 − failures / attempts, :func:`success_fraction`). Departures 1–4 of :mod:`ogbench_env`
apply unchanged (task cells, one goal per episode, seeded Generators, optional route
variety off by default); departure 5 (what is stored) becomes: float64 states (x, y) plus
the full observation ``obs``, no actions. New here: the initial heading is drawn, and the
action is a velocity command tracked by a non-holonomic body instead of a displacement.
Measured (seed 0): every oracle episode arrived — 100/100 on each medium and large task,
40/40 on each giant task; mean lengths 139–221 (medium), 277–424 (large), 372–655 (giant)
control steps; the chassis touched a wall in 0.04% of the oracle's steps (medium).

Array layout of :func:`generate` (that of :func:`ogbench_env.generate`, plus ``obs``;
n trajectories, N = Σ T_i)::

    states (N, 2) x, y · obs (N, 5) x, y, θ, v, θ̇ · lengths (n,) · episode (n,) ·
    goal (n, 2) · start (n, 2) · detour (n,) · attempts (1,) · failures (1,) · env_steps (1,)

Randomness: seeded numpy Generators only (per-episode seeds,
:func:`~topogates.envs.pointmaze.episode_seed` of ("oracle", "diffdrive", seed, maze, task,
index); stream 0 = the reset, stream 1 = the oracle). MuJoCo itself is deterministic; the
one ``MjData`` of an env is reset with ``mj_resetData`` at every episode, so an episode
does not depend on the episodes run before it (tested bit-identical).

Needs only ``mujoco`` (not ``ogbench``): tasks come from the layout table
:data:`topogates.envs.pointmaze.TASKS`, tested equal to OGBench's ``task_infos``.
"""
from __future__ import annotations

import functools
import hashlib
import math
import time
from dataclasses import asdict, dataclass, fields
from typing import Sequence

import numpy as np

from topogates.envs.ogbench_env import (ACTION_SCALE, DATA_HORIZONS, UNITS, OGBenchGeometry,
                                        oracle_direction)
from topogates.envs.pointmaze import TASKS, episode_seed, run_jobs
from topogates.envs.pointmaze import task_cells as _table_task_cells
from topogates.stages import timed

__all__ = ["BACKEND", "MAZE_NAMES", "ROBOT", "TIMESTEP", "N_SUBSTEPS", "CONTROL_DT", "V_MAX",
           "UNITS", "DATA_HORIZONS", "EVAL_HORIZON", "mjcf", "DiffDriveMaze", "make_env",
           "task_cells", "eval_horizon", "velocity_command", "waypoint_command",
           "DiffDriveOracleConfig", "oracle_episode", "generate", "generate_many",
           "success_fraction"]

#: the backend's name: recorded in every config this module returns (cache keys)
BACKEND = "diffdrive"
MAZE_NAMES = ("medium", "large", "giant")
N_TASKS = 5
#: OGBench's registered episode length of pointmaze-*-v0 (all three mazes)
EVAL_HORIZON = 1000

#: robot constants, OGBench units / kg / s (the drawing of the module docstring)
ROBOT = dict(
    chassis_radius=0.65, chassis_half_height=0.15, chassis_z=0.1, chassis_mass=3.0,
    ballast_x=0.3, ballast_mass=2.0,
    wheel_radius=0.3, wheel_half_width=0.05, half_track=0.5, wheel_mass=0.3,
    caster_radius=0.12, caster_x=0.45, caster_mass=0.05,
    wheel_friction=1.0, bumper_friction=0.2,
    kv=2.0, torque_limit=2.0, wheel_speed_limit=12.0,
)
TIMESTEP = 0.005                 # MuJoCo step, s
N_SUBSTEPS = 20                  # MuJoCo steps per control step
CONTROL_DT = TIMESTEP * N_SUBSTEPS   # 0.1 s: OGBench's point (0.02 s × frame_skip 5)
#: the planar speed of OGBench's point under a unit action: 0.2 units per 0.1 s
V_MAX = ACTION_SCALE / CONTROL_DT
K_TURN = 4.0                     # ω = K_TURN · heading error, 1/s
OMEGA_MAX = 4.0                  # |ω| ≤ OMEGA_MAX, rad/s
SLOW_RADIUS = 1.5                # waypoint_command: proportional approach inside this radius
_WALL_HEIGHT = 0.5               # OGBench's maze_height (× unit = 2 units)
_RESET_STREAM, _ORACLE_STREAM = 0, 1


def _check_maze(maze) -> str:
    if not isinstance(maze, str) or maze not in MAZE_NAMES:
        raise ValueError(f"maze: unknown maze {maze!r}; the {BACKEND} backend knows {sorted(MAZE_NAMES)}")
    return maze


def _check_task(task) -> int:
    if isinstance(task, bool) or not isinstance(task, (int, np.integer)) or not 1 <= task <= N_TASKS:
        raise ValueError(f"task: must be an integer in [1, {N_TASKS}], got {task!r}")
    return int(task)


# ----------------------------------------------------------------------------- model
def _f(v: float) -> str:
    return repr(float(v))        # shortest round-trip repr: the XML holds the exact double


def mjcf(maze: str) -> str:
    """The MJCF of the robot in ``maze`` (walls named ``block_i_j`` as in OGBench).

    Contact filter (contype / conaffinity bits): 1 = floor ↔ wheels and caster, 2 = walls
    ↔ chassis. The ballast does not collide; parent/child pairs (chassis ↔ wheels) are
    excluded by MuJoCo's default ``filterparent``.
    """
    geom = OGBenchGeometry.of(_check_maze(maze))
    p = ROBOT
    h = 0.5 * geom.unit
    hz = 0.5 * _WALL_HEIGHT * geom.unit
    walls = []
    for i, j in np.argwhere(geom.maze_map == 1).tolist():
        x, y = geom.cell_center((i, j))
        walls.append(f'    <geom name="block_{i}_{j}" class="wall" pos="{_f(x)} {_f(y)} {_f(hz)}" '
                     f'size="{_f(h)} {_f(h)} {_f(hz)}"/>')
    R, B = p["wheel_radius"], p["half_track"]
    wheel_fr = f'{_f(p["wheel_friction"])} 0.005 0.0001'
    wheels = []
    for side, y in (("l", B), ("r", -B)):
        wheels.append(f"""      <body name="wheel_{side}" pos="0 {_f(y)} 0">
        <joint name="wheel_{side}" type="hinge" axis="0 1 0"/>
        <geom name="wheel_{side}" type="cylinder" size="{_f(R)} {_f(p['wheel_half_width'])}" zaxis="0 1 0"
              mass="{_f(p['wheel_mass'])}" contype="1" conaffinity="1" condim="3" friction="{wheel_fr}"/>
      </body>""")
    acts = [f'    <velocity name="wheel_{s}" joint="wheel_{s}" kv="{_f(p["kv"])}" '
            f'forcerange="{_f(-p["torque_limit"])} {_f(p["torque_limit"])}" '
            f'ctrlrange="{_f(-p["wheel_speed_limit"])} {_f(p["wheel_speed_limit"])}"/>' for s in "lr"]
    return f"""<mujoco model="diffdrive-{maze}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(TIMESTEP)}" integrator="implicitfast"/>
  <default>
    <default class="wall">
      <geom type="box" contype="2" conaffinity="2" condim="3" friction="{_f(p['bumper_friction'])} 0.005 0.0001"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="100 100 0.2" contype="1" conaffinity="1" condim="3"
          friction="1 0.005 0.0001"/>
{chr(10).join(walls)}
    <body name="chassis" pos="0 0 {_f(R)}">
      <freejoint name="root"/>
      <geom name="chassis" type="cylinder" size="{_f(p['chassis_radius'])} {_f(p['chassis_half_height'])}"
            pos="0 0 {_f(p['chassis_z'])}" mass="{_f(p['chassis_mass'])}" contype="2" conaffinity="2"
            condim="3" friction="{_f(p['bumper_friction'])} 0.005 0.0001"/>
      <geom name="ballast" type="box" size="0.1 0.3 0.04" pos="{_f(p['ballast_x'])} 0 0"
            mass="{_f(p['ballast_mass'])}" contype="0" conaffinity="0"/>
      <geom name="caster" type="sphere" size="{_f(p['caster_radius'])}"
            pos="{_f(p['caster_x'])} 0 {_f(p['caster_radius'] - R)}" mass="{_f(p['caster_mass'])}"
            contype="1" conaffinity="1" condim="1" priority="1"/>
{chr(10).join(wheels)}
    </body>
  </worldbody>
  <actuator>
{chr(10).join(acts)}
  </actuator>
</mujoco>
"""


@functools.lru_cache(maxsize=None)
def _mjcf_sha(maze: str) -> str:
    return hashlib.sha256(mjcf(maze).encode("utf-8")).hexdigest()[:16]


# ----------------------------------------------------------------------------- env
class DiffDriveMaze:
    """The robot in one OGBench maze, headless (one ``MjModel``, one ``MjData``).

    ``reset(start_cell, goal_cell, seed)`` → (obs (5,), goal (2,)); ``step(wheels)`` →
    (obs (5,), success: bool): ``wheels`` = (φ̇_l, φ̇_r) in rad/s, clipped to the
    actuators' ctrlrange, held for one control step (:data:`N_SUBSTEPS` MuJoCo steps).
    The shape of :class:`~topogates.envs.ogbench_env.OGBenchPointMaze`, in OGBench units.
    """

    backend = BACKEND

    def __init__(self, maze: str):
        import mujoco
        self._mujoco = mujoco
        self.maze_name = _check_maze(maze)
        self.geometry = OGBenchGeometry.of(maze)
        self.xml = mjcf(maze)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.tasks = TASKS[maze]
        m = self.model
        body = m.body("chassis")
        jnt = m.joint("root")
        self._qadr, self._vadr = int(jnt.qposadr[0]), int(jnt.dofadr[0])
        self._lo = m.actuator_ctrlrange[:, 0].copy()
        self._hi = m.actuator_ctrlrange[:, 1].copy()
        self.goal = np.zeros(2)
        # invariants the docstring relies on (a drift is an error, not a silent change)
        n_walls = int(np.sum(self.geometry.maze_map == 1))
        wall_ids = [g for g in range(m.ngeom) if m.geom(g).name.startswith("block_")]
        com_x = float(m.body_ipos[body.id][0])
        problems = []
        if len(wall_ids) != n_walls:
            problems.append(f"{len(wall_ids)} wall geoms for {n_walls} wall cells")
        if abs(m.opt.timestep * N_SUBSTEPS - CONTROL_DT) > 1e-12:
            problems.append(f"control period {m.opt.timestep * N_SUBSTEPS} != {CONTROL_DT}")
        if not 0.0 < com_x < ROBOT["caster_x"]:
            problems.append(f"chassis centre of mass x = {com_x} not between the axle and the caster")
        if m.nu != 2 or m.nq != 9:
            problems.append(f"expected 2 actuators and nq = 9, got {m.nu}, {m.nq}")
        if problems:
            raise RuntimeError(f"diffdrive model of {maze}: " + "; ".join(problems))

    @property
    def success_radius(self) -> float:
        return UNITS.env_success_radius

    def obs(self) -> np.ndarray:
        """(x, y, θ, v, θ̇) from ``MjData`` (quaternion and free-joint velocity)."""
        q, v = self.data.qpos, self.data.qvel
        a, k = self._qadr, self._vadr
        x, y = q[a], q[a + 1]
        qw, qx, qy, qz = q[a + 3], q[a + 4], q[a + 5], q[a + 6]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        fwd = math.cos(yaw) * v[k] + math.sin(yaw) * v[k + 1]      # world linear velocity
        # angular velocity is body-frame for a free joint: world z = row 3 of R(q) · ω
        wz = (2.0 * (qx * qz - qw * qy) * v[k + 3] + 2.0 * (qy * qz + qw * qx) * v[k + 4]
              + (1.0 - 2.0 * (qx * qx + qy * qy)) * v[k + 5])
        return np.array([x, y, yaw, fwd, wz])

    def set_pose(self, xy, heading: float) -> np.ndarray:
        """Reset the simulator and place the robot at rest at ``xy`` with ``heading``."""
        mj, m, d = self._mujoco, self.model, self.data
        mj.mj_resetData(m, d)
        a = self._qadr
        d.qpos[a:a + 3] = (float(xy[0]), float(xy[1]), ROBOT["wheel_radius"])
        d.qpos[a + 3:a + 7] = (math.cos(0.5 * heading), 0.0, 0.0, math.sin(0.5 * heading))
        mj.mj_forward(m, d)
        return self.obs()

    def reset(self, start_cell, goal_cell, seed: int) -> tuple[np.ndarray, np.ndarray]:
        for name, c in (("start_cell", start_cell), ("goal_cell", goal_cell)):
            if not self.geometry.is_free_cell(c):
                raise ValueError(f"{name}: {tuple(c)!r} is not a free cell of this maze")
        rng = np.random.default_rng([int(seed), _RESET_STREAM])
        h = 1.0 * self.geometry.unit / 4.0                   # OGBench's add_noise, noise = 1
        start_xy = self.geometry.cell_center(start_cell) + rng.uniform(-h, h, size=2)
        goal_xy = self.geometry.cell_center(goal_cell) + rng.uniform(-h, h, size=2)
        heading = float(rng.uniform(-math.pi, math.pi))
        self.goal = goal_xy
        return self.set_pose(start_xy, heading), goal_xy.copy()

    def reset_task(self, task: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Reset to OGBench task ``task`` (1-based)."""
        s, g = self.tasks[_check_task(task) - 1]
        return self.reset(s, g, seed)

    def step(self, wheels) -> tuple[np.ndarray, bool]:
        d = self.data
        d.ctrl[0] = min(max(float(wheels[0]), self._lo[0]), self._hi[0])
        d.ctrl[1] = min(max(float(wheels[1]), self._lo[1]), self._hi[1])
        self._mujoco.mj_step(self.model, d, nstep=N_SUBSTEPS)
        obs = self.obs()
        return obs, math.hypot(obs[0] - self.goal[0], obs[1] - self.goal[1]) <= UNITS.env_success_radius

    def close(self) -> None:
        pass


def make_env(maze: str) -> DiffDriveMaze:
    """The robot in an OGBench maze by name ('medium' | 'large' | 'giant')."""
    return DiffDriveMaze(maze)


def task_cells(maze: str, task: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """(start cell, goal cell) of OGBench task ``task`` (1-based), from the layout table
    (equal to OGBench's ``task_infos`` and to :func:`ogbench_env.task_cells`, tested)."""
    return _table_task_cells(_check_maze(maze), _check_task(task))


def eval_horizon(maze: str) -> int:
    """OGBench's registered episode length of ``pointmaze-{maze}-v0`` (1000, tested)."""
    _check_maze(maze)
    return EVAL_HORIZON


# ----------------------------------------------------------------------------- controller
def velocity_command(obs, w) -> tuple[float, float]:
    """Wheel speeds (φ̇_l, φ̇_r) tracking the planar velocity ``w`` (units/s): the
    unicycle law of the module docstring (turn toward w, forward speed ‖w‖ max(cos α, 0))."""
    R, B, lim = ROBOT["wheel_radius"], ROBOT["half_track"], ROBOT["wheel_speed_limit"]
    wx, wy = float(w[0]), float(w[1])
    alpha = math.atan2(wy, wx) - obs[2]
    alpha = (alpha + math.pi) % (2.0 * math.pi) - math.pi          # wrap to [−π, π)
    v = math.hypot(wx, wy) * max(math.cos(alpha), 0.0)
    om = min(max(K_TURN * alpha, -OMEGA_MAX), OMEGA_MAX)
    left, right = (v - B * om) / R, (v + B * om) / R
    big = max(abs(left), abs(right))
    if big > lim:                                                  # keep the curvature
        left, right = left * lim / big, right * lim / big
    return left, right


def waypoint_command(obs, target) -> tuple[float, float]:
    """Wheel speeds toward a planar ``target`` (the executor for planner waypoints):
    w = V_MAX · min(1, ‖d‖ / SLOW_RADIUS) · d / ‖d‖, d = target − xy, tracked by
    :func:`velocity_command` — full speed beyond SLOW_RADIUS = 1.5, a proportional approach
    inside it. (The point's one-step landing, :func:`ogbench_env.kinematic_action`, would
    overshoot: the robot has inertia and a torque limit.) A unicycle cannot be stabilised
    at a point by smooth static feedback (Brockett), so at a fixed target it hovers
    within ≈ 0.2 of it (tested); the success radius is 1.0."""
    dx, dy = float(target[0]) - obs[0], float(target[1]) - obs[1]
    n = math.hypot(dx, dy)
    k = V_MAX * min(1.0, n / SLOW_RADIUS) / (n + 1e-9)
    return velocity_command(obs, (k * dx, k * dy))


# ----------------------------------------------------------------------------- D⁺
@dataclass(frozen=True)
class DiffDriveOracleConfig:
    """Config of one (maze, task) D⁺ on the diffdrive backend; every field (and the
    derived ``model``, ``mjcf_sha256``) enters the cache key through :meth:`as_dict`.
    The fields of :class:`~topogates.envs.ogbench_env.OGBenchOracleConfig`."""

    maze: str
    task: int
    n_success: int = 200           # |D⁺| per task
    batch: int = 40                # episodes per job (fixed: results independent of workers)
    max_attempts: int = 2000       # give up (ValueError) after this many episodes
    horizon: int = 0               # 0 -> DATA_HORIZONS[maze] (OGBench's navigate length)
    action_noise: float = 0.5      # OGBench navigate --noise: σ on the oracle action
    cost_noise: float = 0.0        # route variety as in ogbench_env (off: BFS oracle)
    detour_prob: float = 0.0       # route variety as in ogbench_env (off)
    seed: int = 0                  # base seed of the dataset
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
        d["model"] = f"{BACKEND}-{self.maze}"
        d["mjcf_sha256"] = _mjcf_sha(self.maze)      # the robot and maze as simulated
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "DiffDriveOracleConfig":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def oracle_episode(env: DiffDriveMaze, cfg: DiffDriveOracleConfig, index: int) -> dict:
    """Episode ``index`` of ``cfg``: states (T+1, 2), obs (T+1, 5), success, goal,
    start, detour (the keys of :func:`ogbench_env.oracle_episode`, plus ``obs``)."""
    start_cell, goal_cell = env.tasks[cfg.task - 1]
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
    out = [obs]
    success = False
    u, (ox, oy) = geom.unit, geom.offset
    sigma = cfg.action_noise
    for _ in range(cfg.steps):
        # geom.cell_of, inlined for one point (the oracle's hot loop)
        cell = (min(max(math.floor((obs[1] + oy + 0.5 * u) / u), 0), H - 1),
                min(max(math.floor((obs[0] + ox + 0.5 * u) / u), 0), W - 1))
        if leg < len(legs) - 1 and cell == legs[leg]:
            leg += 1
        a = oracle_direction(obs[:2], tables[leg][cell])            # OGBench's oracle action
        a = np.clip(a + sigma * rng.standard_normal(2), -1.0, 1.0)   # + N(0, σ² I), clipped
        obs, success = env.step(velocity_command(obs, V_MAX * a))    # w = (0.2 / 0.1) a
        out.append(obs)
        if success:
            break
    out = np.asarray(out)
    return dict(states=out[:, :2].copy(), obs=out, success=bool(success), goal=goal,
                start=out[0, :2].copy(), detour=detour)


@timed("data")
def _batch_job(args) -> list[dict]:
    """Worker: episodes [lo, hi) of one config (module level: picklable under spawn)."""
    cfg_dict, lo, hi = args
    cfg = DiffDriveOracleConfig.from_dict(cfg_dict)
    env = make_env(cfg.maze)
    return [oracle_episode(env, cfg, i) for i in range(lo, hi)]


@timed("data")
def generate(cfg: DiffDriveOracleConfig, *, workers: int | None = None, log=None) -> dict[str, np.ndarray]:
    """D⁺ of one (maze, task): ``cfg.n_success`` successful trajectories (layout above)."""
    return generate_many([cfg], workers=workers, log=log)[0]


@timed("data")
def generate_many(cfgs: Sequence[DiffDriveOracleConfig], *, workers: int | None = None,
                  log=None) -> list[dict[str, np.ndarray]]:
    """D⁺ of several configs, batched as :func:`ogbench_env.generate_many` (rounds of
    fixed-index batches in one process pool, D⁺ = the first successes in index order,
    ValueError after ``max_attempts`` episodes): the result does not depend on ``workers``."""
    cfgs = list(cfgs)
    for c in cfgs:
        if not isinstance(c, DiffDriveOracleConfig):
            raise ValueError(f"cfgs: expected DiffDriveOracleConfig, got {type(c).__name__}")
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
        d = dict(
            states=np.concatenate([e["states"] for e in kept]).astype(np.float64),
            obs=np.concatenate([e["obs"] for e in kept]).astype(np.float64),
            lengths=np.array([len(e["states"]) for e in kept], dtype=np.int64),
            episode=np.asarray(st["idx"], dtype=np.int64),
            goal=np.array([e["goal"] for e in kept], dtype=np.float64).reshape(-1, 2),
            start=np.array([e["start"] for e in kept], dtype=np.float64).reshape(-1, 2),
            detour=np.array([e["detour"] for e in kept], dtype=np.int64),
            attempts=np.array([st["attempts"]]), failures=np.array([st["failures"]]),
            env_steps=np.array([st["steps"]]))
        # layout invariants (module docstring)
        n, N = len(d["lengths"]), int(d["lengths"].sum())
        assert n == cfg.n_success and d["states"].shape == (N, 2) and d["obs"].shape == (N, 5)
        assert np.array_equal(d["states"], d["obs"][:, :2]) and np.all(d["lengths"] >= 2)
        if log is not None:
            log(f"{BACKEND} oracle {cfg.maze} task {cfg.task}: {n} trajectories from "
                f"{st['attempts']} episodes ({st['failures']} timeouts, success fraction "
                f"{success_fraction(d):.3f}), {st['steps']} env steps")
        out.append(d)
    if log is not None:
        steps = sum(st["steps"] for st in state)
        dt = time.perf_counter() - t0
        log(f"{BACKEND} oracle total: {steps} env steps in {dt:.1f}s = {steps / max(dt, 1e-9):,.0f} steps/s")
    return out


def success_fraction(data: dict) -> float:
    """The oracle's success fraction of a :func:`generate` result: 1 − failures / attempts
    (over every episode run, including those of the last batch beyond ``n_success``)."""
    return 1.0 - float(data["failures"][0]) / float(data["attempts"][0])
