r"""gymnasium-robotics PointMaze episodes stepped in lockstep (issue #17, item 3).

Why we write our own here. One control step of the OGBench-style oracle or of the planner
costs ~100 µs of Python per episode (cell lookup, BFS subgoal, PD action, noise, the
environment's step) against ~5.5 µs of ``mujoco.mj_step`` for this model: the data were
made at ~10k steps/s, ~6% of the raw rate. gymnasium's vector environments step copies of
the whole environment object and keep its per-step layers; ``mujoco.rollout`` needs the
controls in advance (ours are closed-loop). Here N episodes of one maze share one model
and keep one ``MjData`` each; per control step the controller runs once, in numpy, on
the (N, ·) arrays of the running episodes, and only the MuJoCo calls stay per episode:
``mj_setState`` (the step's inputs, computed for all rows at once), ``mj_step`` and
``mj_getState`` (the observation, straight into its output row). The batch keeps the
episodes' qpos / qvel as (N, ·) arrays, equal to what their ``MjData`` hold between steps.

**The same trajectories, bit for bit** (``tests/test_lockstep.py``, against
``gymnasium.make``'s environment and against the per-episode reference of each caller):

* an episode's ``MjData`` is a ``mj_copyData`` of the environment's own data right
  after ``PointMazeEnv.reset`` (the reset's noise, goal and ``mj_forward`` are the
  environment's; a later reset of the template does not touch the copy);
* a step is ``PointEnv.step``'s arithmetic: the action clipped to [−1, 1], qvel clipped
  to [−5, 5] and written back, ``ctrl = action``, ``mj_step(nstep=frame_skip)``. The
  environment's extra ``mj_forward`` (inside ``set_state``) and ``mj_rnePostConstraint``
  only fill derived quantities that ``mj_step`` recomputes from qpos / qvel / ctrl and
  the solver warm start, which ``mj_forward`` does not write: the trajectories are equal
  with or without them (tested on wall-hitting episodes), so they are left out;
* the controller's arithmetic is elementwise and in the same order as the scalar code
  (IEEE +, −, ×, /, floor, hypot, comparisons), so each row equals the scalar result;
* success is ``‖xy − goal‖ ≤ 0.45``; the environment computes the norm as
  ``sqrt(dx · dx)`` (a BLAS dot); here ``sqrt(dx0² + dx1²)``, and where the two could
  round to different sides of 0.45 (within 1e-9 of it) the environment's expression
  decides.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from topogates.envs.pointmaze import MazeGeometry, PointMaze


class _LazyMujoco:
    """``mujoco``, imported on first use."""

    def __getattr__(self, name):
        import mujoco
        return getattr(mujoco, name)


_mujoco = _LazyMujoco()

__all__ = ["PointMazeBatch", "OGBenchBatch", "run_lockstep", "unit_rows", "pd_actions", "cells_of", "next_cells", "next_cell_table",
           "cell_centers"]

#: PointMazeEnv's success radius and PointEnv's velocity clip
SUCCESS_RADIUS = 0.45
VEL_CLIP = 5.0
#: success decisions closer than this to the radius use the environment's own expression
_TIE = 1e-9


class _Batch:
    """What both backends' batches share: one ``MjData`` per episode, each a
    ``mj_copyData`` of the environment's own data right after its own reset, and the success
    decision ``‖xy − goal‖ ≤ radius`` with ties (within :data:`_TIE`) decided by the
    environment's own norm. A subclass sets ``model``, ``frame_skip``, ``radius``, ``obs_dim``
    and ``_env_norm`` and writes ``step``."""
    obs_dim: int = 0
    radius: float = 0.0

    def __init__(self, env, model, frame_skip: int):
        self.env = env
        self.model = model
        self.frame_skip = int(frame_skip)
        self.data: list = []
        self.goal = np.zeros((0, 2))

    def reset(self, start_cell, goal_cell, seeds: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        obs, goals, data = [], [], []
        for s in seeds:
            o, g = self.env.reset(start_cell, goal_cell, seed=int(s))
            d = _mujoco.MjData(m)
            _mujoco.mj_copyData(d, m, self.env.data)
            data.append(d)
            obs.append(o)
            goals.append(g)
        self.data = data
        self.goal = np.asarray(goals, float).reshape(-1, 2)
        # the episodes' qpos / qvel as their MjData hold them between steps (step keeps them)
        self.qpos = np.array([d.qpos for d in data], dtype=np.float64).reshape(len(data), m.nq)
        self.qvel = np.array([d.qvel for d in data], dtype=np.float64).reshape(len(data), m.nv)
        return np.asarray(obs, float).reshape(-1, self.obs_dim), self.goal.copy()

    def _actions(self, rows, actions) -> tuple[np.ndarray, np.ndarray]:
        """(rows as int64, the actions clipped to [−1, 1] = ``np.clip``), shape-checked."""
        rows = np.asarray(rows, np.int64)
        a = np.minimum(np.maximum(np.asarray(actions, dtype=np.float64), -1.0), 1.0)
        if a.shape != (rows.size, self.model.nu):
            raise ValueError(f"actions: expected shape {(rows.size, self.model.nu)}, got {a.shape}")
        return rows, a

    @staticmethod
    def _env_norm(dx: np.ndarray) -> float:
        raise NotImplementedError

    def _success(self, xy: np.ndarray, rows: np.ndarray) -> np.ndarray:
        dx = xy - self.goal[rows]
        dist = np.sqrt(dx[:, 0] * dx[:, 0] + dx[:, 1] * dx[:, 1])
        success = dist <= self.radius
        for j in np.flatnonzero(np.abs(dist - self.radius) < _TIE).tolist():
            success[j] = self._env_norm(dx[j]) <= self.radius
        return success


class PointMazeBatch(_Batch):
    """N episodes of one :class:`~topogates.envs.pointmaze.PointMaze` in lockstep.

    ``reset(start_cell, goal_cell, seeds)`` → (obs (N, 4), goal (N, 2)), each row what
    ``env.reset(start_cell, goal_cell, seed)`` returns; ``step(rows, actions)`` advances the
    episodes ``rows`` (indices into 0..N−1) by one control step each and returns their
    (obs (n, 4), success (n,)), each row what ``env.step`` returns."""
    obs_dim = 4
    radius = SUCCESS_RADIUS

    def __init__(self, env: PointMaze):
        super().__init__(env, env.model, env.frame_skip)

    @staticmethod
    def _env_norm(dx: np.ndarray) -> float:
        return math.sqrt(dx.dot(dx))            # PointMazeEnv's np.linalg.norm: sqrt(x.dot(x))

    def step(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``PointEnv.step`` per row: qvel clipped and written back, ``ctrl = action``,
        ``mj_step(nstep=frame_skip)``. The clip runs on the (n, nv) array of the episodes'
        qvel (:attr:`qvel`, what their MjData hold), elementwise as on each MjData; per
        episode only three C calls remain: ``mj_setState`` (qvel and ctrl, one copy),
        ``mj_step``, ``mj_getState`` (qpos and qvel, into the output row)."""
        rows, a = self._actions(rows, actions)
        m, nstep = self.model, self.frame_skip
        nq, nv = m.nq, m.nv
        inp = np.empty((rows.size, nv + m.nu))            # mjtState order: QVEL, then CTRL
        np.minimum(np.maximum(self.qvel[rows], -VEL_CLIP), VEL_CLIP, out=inp[:, :nv])
        inp[:, nv:] = a
        out = np.empty((rows.size, nq + nv))              # QPOS, then QVEL: the observation
        _step_rows(m, self.data, rows, inp, out, nstep, _SPEC["qvel_ctrl"], _SPEC["qpos_qvel"])
        self.qpos[rows] = out[:, :nq]
        self.qvel[rows] = out[:, nq:]
        return out, self._success(out[:, :2], rows)


class OGBenchBatch(_Batch):
    """N episodes of one :class:`~topogates.envs.ogbench_env.OGBenchPointMaze` in lockstep,
    the interface of :class:`PointMazeBatch` with (n, 2) observations.

    A step is the wrapper's ``np.clip(a, -1, 1)`` and OGBench's ``PointEnv.step``
    (``ogbench/locomaze/point.py``): ``qpos ← qpos + 0.2 a``, ``qvel ← 0``,
    ``mj_step(nstep=frame_skip)``, observation = qpos; success (``success_timing`` 'post')
    ``‖xy − goal‖ ≤ goal_tol`` after the step, ties decided by the environment's
    ``np.linalg.norm``. gymnasium's wrappers (time limit, order and passive checks) and
    OGBench's info dict are left out: they compute nothing the trajectory reads."""
    obs_dim = 2

    def __init__(self, env):
        super().__init__(env, env.model, env.unwrapped.frame_skip)
        self.radius = env.success_radius

    @staticmethod
    def _env_norm(dx: np.ndarray) -> float:
        return float(np.linalg.norm(dx))

    def step(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``PointEnv.step`` per row: ``qpos ← qpos + 0.2 a`` (on the (n, nq) array of the
        episodes' qpos, :attr:`qpos`, elementwise as on each MjData), ``qvel ← 0``,
        ``mj_step``; per episode ``mj_setState`` (qpos and qvel), ``mj_step``,
        ``mj_getState`` (qpos, the observation)."""
        rows, a = self._actions(rows, actions)
        a = 0.2 * a
        m, nstep = self.model, self.frame_skip
        nq, nv = m.nq, m.nv
        inp = np.zeros((rows.size, nq + nv))               # mjtState order: QPOS, then QVEL = 0
        np.add(self.qpos[rows], a, out=inp[:, :nq])
        out = np.empty((rows.size, nq))
        _step_rows(m, self.data, rows, inp, out, nstep, _SPEC["qpos_qvel"], _SPEC["qpos"])
        self.qpos[rows] = out
        return out, self._success(out, rows)


#: the mjtState specs of the state copies (built on first use: mujoco is imported lazily)
class _Specs(dict):
    def __missing__(self, key):
        st = _mujoco.mjtState
        spec = {"qpos": st.mjSTATE_QPOS, "qpos_qvel": st.mjSTATE_QPOS | st.mjSTATE_QVEL,
                "qvel_ctrl": st.mjSTATE_QVEL | st.mjSTATE_CTRL}[key]
        self[key] = int(spec)
        return self[key]


_SPEC = _Specs()


def _step_rows(m, data: list, rows: np.ndarray, inp: np.ndarray, out: np.ndarray, nstep: int,
               spec_in: int, spec_out: int) -> None:
    """For each row j: ``mj_setState(data[rows[j]], inp[j], spec_in)``, ``mj_step(nstep)``,
    ``mj_getState(.., out[j], spec_out)``. A state copy is the bytes of the fields it names
    (``mj_setState`` / ``mj_getState`` copy, they compute nothing), so this is the
    assignment to ``d.qvel`` / ``d.ctrl`` / ``d.qpos`` it replaces, at a third of its Python
    cost."""
    set_state, get_state, step = _mujoco.mj_setState, _mujoco.mj_getState, _mujoco.mj_step
    for j, k in enumerate(rows.tolist()):
        d = data[k]
        set_state(m, d, inp[j], spec_in)
        step(m, d, nstep)
        get_state(m, d, out[j], spec_out)


def run_lockstep(batch: _Batch, obs: np.ndarray, horizon: int, control) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop every lockstep caller runs (the oracles of both backends, the planner):
    ``control(t, rows, X)`` → the actions (n, nu) of the running episodes ``rows`` (indices
    into 0..N−1, ascending) at observations ``X``; a controller keeps per-episode state in
    length-N arrays indexed by ``rows``. An episode stops at its first success. Returns
    (states (N, T+1, obs_dim) filled up to each length, length (N,), success (N,)): the
    per-episode loop's ``states[:length]`` and success, row for row."""
    n, T = obs.shape[0], int(horizon)
    states = np.empty((n, T + 1, obs.shape[1]))
    states[:, 0] = obs
    length = np.full(n, T + 1, np.int64)
    success = np.zeros(n, bool)
    rows = np.arange(n)
    X = obs
    for t in range(T):
        X, done = batch.step(rows, control(t, rows, X))
        states[rows, t + 1] = X
        if done.any():
            length[rows[done]] = t + 2
            success[rows[done]] = True
            keep = ~done
            rows, X = rows[keep], X[keep]
            if rows.size == 0:
                break
    return states, length, success


def unit_rows(d: np.ndarray, eps: float = 0.0) -> np.ndarray:
    """Row-wise ``d / (math.hypot(d0, d1) + eps)``: ``math.hypot`` per row (Python's own
    algorithm, which need not round as libm's ``hypot`` does)."""
    n = np.array([math.hypot(x, y) for x, y in d.tolist()]).reshape(-1)
    return d / (n + eps)[:, None]


# ----------------------------------------------------------------------------- controller
def pd_actions(xy: np.ndarray, vel: np.ndarray, target: np.ndarray, gains) -> np.ndarray:
    """Row-wise :func:`topogates.envs.pointmaze.pd_action`: u = kp (target − xy) − kd v,
    divided by ‖u‖ (``np.hypot``) where ‖u‖ > 1."""
    kp, kd = gains
    u = kp * (target - xy) - kd * vel
    n = np.hypot(u[:, 0], u[:, 1])
    big = n > 1.0
    u[big] = u[big] / n[big, None]
    return u


def cells_of(geom: MazeGeometry, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise ``geom.cell_of`` (floor convention, clipped to the map): (rows, cols)."""
    H, W = geom.shape
    i = np.floor(H / 2.0 - xy[:, 1]).astype(np.int64)
    j = np.floor(xy[:, 0] + W / 2.0).astype(np.int64)
    return np.minimum(np.maximum(i, 0), H - 1), np.minimum(np.maximum(j, 0), W - 1)


def next_cells(geom: MazeGeometry, ci: np.ndarray, cj: np.ndarray, dist: np.ndarray):
    """Row-wise ``geom.next_cell``: ``dist`` (n, H, W), one distance field per row; the
    4-neighbours in OGBench's order, a neighbour replacing the best so far only when
    strictly closer (the scalar loop's ties). The row's entry of :func:`next_cell_table`."""
    bi, bj = next_cell_table(geom, dist)
    r = np.arange(np.asarray(ci).size)
    return bi[r, ci, cj], bj[r, ci, cj]


def next_cell_table(geom: MazeGeometry, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``geom.next_cell`` of every cell at once: ``dist`` (..., H, W), distance fields →
    (bi, bj), each (..., H, W), the next cell from each cell under each field: the
    4-neighbours in OGBench's order, a neighbour replacing the best so far only when
    strictly closer (the scalar loop's ties), compared elementwise for all cells. A
    controller whose fields are fixed for the episode looks its next cell up (one gather per
    step) instead of comparing four neighbours per step (tested against ``geom.next_cell``
    at every cell)."""
    H, W = geom.shape
    dist = np.asarray(dist, dtype=np.float64)
    if dist.shape[-2:] != (H, W):
        raise ValueError(f"dist: expected (..., {H}, {W}), got {dist.shape}")
    free = geom.maze_map == 0
    ci, cj = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    bi = np.broadcast_to(ci, dist.shape).copy()
    bj = np.broadcast_to(cj, dist.shape).copy()
    bd = dist.copy()
    for di, dj in ((-1, 0), (0, -1), (1, 0), (0, 1)):
        ni, nj = ci + di, cj + dj
        ok = (ni >= 0) & (ni < H) & (nj >= 0) & (nj < W)
        nic, njc = np.minimum(np.maximum(ni, 0), H - 1), np.minimum(np.maximum(nj, 0), W - 1)
        dn = dist[..., nic, njc]
        better = ok & free[nic, njc] & (dn < bd)
        bi = np.where(better, ni, bi)
        bj = np.where(better, nj, bj)
        bd = np.where(better, dn, bd)
    return bi, bj


def cell_centers(geom: MazeGeometry, ci: np.ndarray, cj: np.ndarray) -> np.ndarray:
    """Row-wise ``geom.cell_center``: (n, 2) xy."""
    H, W = geom.shape
    i, j = ci.astype(float), cj.astype(float)
    return np.stack([(j + 0.5) - W / 2, H / 2 - (i + 0.5)], axis=-1)
