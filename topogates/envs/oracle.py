"""OGBench-style noisy BFS oracle: the successful demonstrations D⁺ of PointMaze.

OGBench's point-maze data (``data_gen_scripts/generate_locomaze.py``) follow the oracle
subgoal of ``get_oracle_subgoal``: BFS over free cells to the goal cell, the 4-neighbour
with the smallest BFS value as the next cell, its centre as the subgoal, the unit
direction to it as the action, plus Gaussian noise σ = 0.5, clipped to [−1, 1]. Here:

* subgoal: the next cell's centre; inside the final target cell, the episode's actual
  (noisy) goal position;
* action: :func:`~topogates.envs.pointmaze.pd_action` toward the subgoal (a unit
  direction far from it, a damped approach near it — the gymnasium-robotics ball is force
  actuated, OGBench's point is not) + N(0, σ² I), σ = ``action_noise`` = 0.5, clipped;
* route variety (a choice; OGBench's single-goal oracle always takes the BFS route): per
  episode the cell costs are perturbed, c = exp(``cost_noise`` · N(0, 1)), and the route
  is the Dijkstra route on those costs; with probability ``detour_prob`` the episode first
  visits a uniformly drawn free "via" cell. Both make multi-route tasks cover every route
  whose length is close to the shortest.

Every episode is truncated at its first goal arrival (the environment's success radius
0.45, where it terminates); episodes that time out are discarded and counted. Episodes
run in fixed batches of ``batch`` indices, each seeded by (seed, maze, task, index); the
first ``n_success`` successes in index order form D⁺, so the result does not depend on
the worker count.

Array layout of :func:`generate` (n = number of trajectories, N = Σ T_i)::

    states      (N, 4)  x, y, vx, vy, trajectories concatenated (s_0 … s_T each)
    lengths     (n,)    T_i + 1 states per trajectory
    episode     (n,)    episode index of each kept trajectory
    goal        (n, 2)  the episode's actual (noisy) goal
    start       (n, 2)  the episode's actual start
    detour      (n,)    1 if the episode visited a via cell
    attempts    (1,)    episodes run;  failures (1,) episodes discarded (timeout)
    env_steps   (1,)    environment steps taken in total (kept + discarded)
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from topogates.envs.pointmaze import (HORIZONS, PD_GAINS, MazeGeometry, episode_seed, make_env,
                                      pd_action, run_jobs, task_cells)
from topogates.stages import timed

__all__ = ["OracleConfig", "oracle_episode", "oracle_batch", "generate", "generate_many", "split_trajectories"]


@dataclass(frozen=True)
class OracleConfig:
    """Config of one (maze, task) D⁺ dataset; every field enters the cache key."""

    maze: str                      # 'medium' | 'large' | 'giant'
    task: int                      # 1..5 (OGBench evaluation task)
    n_success: int = 200           # |D⁺|: successful trajectories kept
    batch: int = 40                # episodes per job (fixed: results independent of workers)
    max_attempts: int = 2000       # give up (ValueError) after this many episodes
    horizon: int = 0               # control steps per episode; 0 -> HORIZONS[maze]
    action_noise: float = 0.5      # OGBench's Gaussian σ on the (unit-direction) action
    cost_noise: float = 0.3        # per-episode log-normal cell-cost perturbation
    detour_prob: float = 0.25      # probability of a via cell
    gains: tuple = PD_GAINS        # PD (kp, kd), shared with the planner's executor
    seed: int = 0                  # base seed of the dataset

    def __post_init__(self):
        task_cells(self.maze, self.task)  # validates maze and task
        for name in ("n_success", "batch", "max_attempts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: must be a positive integer, got {v!r}")
        if self.horizon < 0:
            raise ValueError(f"horizon: must be >= 0, got {self.horizon!r}")
        if not (self.action_noise >= 0 and self.cost_noise >= 0 and 0 <= self.detour_prob <= 1):
            raise ValueError("action_noise, cost_noise must be >= 0 and detour_prob in [0, 1]")

    @property
    def steps(self) -> int:
        return int(self.horizon or HORIZONS[self.maze])

    def as_dict(self) -> dict:
        d = asdict(self)
        d["gains"] = [float(g) for g in self.gains]
        d["horizon"] = self.steps
        return d


def oracle_episode(env, geom: MazeGeometry, cfg: OracleConfig, index: int) -> dict:
    """Run episode ``index`` of ``cfg``; returns states (T+1, 4), success, goal, start."""
    start_cell, goal_cell = task_cells(cfg.maze, cfg.task)
    seed = episode_seed("oracle", cfg.seed, cfg.maze, cfg.task, int(index))
    rng = np.random.default_rng(seed)
    obs, goal = env.reset(start_cell, goal_cell, seed=seed)
    H, W = geom.shape
    cost = np.exp(cfg.cost_noise * rng.standard_normal((H, W)))
    legs = [tuple(goal_cell)]
    detour = bool(rng.random() < cfg.detour_prob)
    if detour:
        free = [tuple(c) for c in geom.free_cells().tolist()
                if tuple(c) not in (tuple(start_cell), tuple(goal_cell))]
        legs.insert(0, free[int(rng.integers(len(free)))])
    fields = [geom.cell_distances(c, cost) for c in legs]
    leg = 0
    states = [obs]
    success = False
    H2, W2 = H / 2.0, W / 2.0
    for _ in range(cfg.steps):
        # geom.cell_of, inlined for one point (the oracle's hot loop)
        cell = (min(max(math.floor(H2 - obs[1]), 0), H - 1), min(max(math.floor(obs[0] + W2), 0), W - 1))
        if leg < len(legs) - 1 and cell == legs[leg]:
            leg += 1
        if leg == len(legs) - 1 and cell == legs[-1]:
            sub = goal                                           # final cell: the actual goal
        else:
            sub = geom.cell_center(geom.next_cell(cell, fields[leg]))
        a = pd_action(obs[:2], obs[2:], sub, cfg.gains)
        a = np.clip(a + cfg.action_noise * rng.standard_normal(2), -1.0, 1.0)
        obs, success = env.step(a)
        states.append(obs)
        if success:
            break
    return dict(states=np.asarray(states), success=success, goal=goal,
                start=states[0][:2].copy(), detour=detour)


def oracle_batch(env, geom: MazeGeometry, cfg: OracleConfig, indices) -> list[dict]:
    """Episodes ``indices`` of ``cfg`` in lockstep (:mod:`topogates.envs.lockstep`): the same
    dicts as ``[oracle_episode(env, geom, cfg, i) for i in indices]``, bit for bit
    (``tests/test_lockstep.py``), several times faster.

    Per episode, everything before the loop is :func:`oracle_episode`'s, in its order (the
    episode's generator draws the cell costs, the detour and the via cell); its per-step
    noise ``standard_normal(2)`` is drawn up front as one ``standard_normal((T, 2))``, the
    same stream (the generator is not used after the loop). The loop runs the scalar
    code's arithmetic row-wise on the running episodes."""
    from topogates.envs.lockstep import PointMazeBatch, cell_centers, cells_of, next_cell_table, pd_actions, run_lockstep
    indices = [int(i) for i in indices]
    n = len(indices)
    if n == 0:
        return []
    start_cell, goal_cell = task_cells(cfg.maze, cfg.task)
    H, W = geom.shape
    T = cfg.steps
    seeds = [episode_seed("oracle", cfg.seed, cfg.maze, cfg.task, i) for i in indices]
    batch = PointMazeBatch(env)
    obs, goal = batch.reset(start_cell, goal_cell, seeds)
    free = None
    legs = np.zeros((n, 2, 2), np.int64)
    last = np.zeros(n, np.int64)
    detours = np.zeros(n, bool)
    fields = np.empty((n, 2, H, W))
    noise = np.empty((n, T, 2))
    for k, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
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
            fields[k, li] = geom.cell_distances(c, cost)
        last[k] = len(lk) - 1
        noise[k] = rng.standard_normal((T, 2))
    leg = np.zeros(n, np.int64)
    gains = cfg.gains
    # the next cell from every cell under every leg's field, and every cell's centre: the
    # fields are fixed for the episode, so the per-step BFS subgoal is a lookup
    nbi, nbj = next_cell_table(geom, fields)
    gi, gj = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    centers = cell_centers(geom, gi.ravel(), gj.ravel()).reshape(H, W, 2)

    def control(t, rows, X):
        ci, cj = cells_of(geom, X)
        lg = leg[rows]
        at = (ci == legs[rows, lg, 0]) & (cj == legs[rows, lg, 1])
        lg = lg + ((lg < last[rows]) & at)
        leg[rows] = lg
        final = (lg == last[rows]) & (ci == legs[rows, last[rows], 0]) & (cj == legs[rows, last[rows], 1])
        bi, bj = nbi[rows, lg, ci, cj], nbj[rows, lg, ci, cj]
        sub = np.where(final[:, None], goal[rows], centers[bi, bj])
        a = pd_actions(X[:, :2], X[:, 2:], sub, gains)
        return np.minimum(np.maximum(a + cfg.action_noise * noise[rows, t], -1.0), 1.0)   # = np.clip
    states, length, success = run_lockstep(batch, obs, T, control)
    return [dict(states=states[k, :length[k]].copy(), success=bool(success[k]), goal=goal[k].copy(),
                 start=states[k, 0, :2].copy(), detour=bool(detours[k])) for k in range(n)]


@timed("data")
def _batch_job(args) -> list[dict]:
    """Worker: episodes [lo, hi) of one config (module level: picklable under spawn), in
    lockstep (:func:`oracle_batch`; :func:`oracle_episode` is the per-episode reference)."""
    cfg_dict, lo, hi = args
    cfg = OracleConfig(**{**cfg_dict, "gains": tuple(cfg_dict["gains"]), "horizon": cfg_dict["horizon"]})
    env = make_env(cfg.maze)
    try:
        return oracle_batch(env, env.geometry, cfg, range(lo, hi))
    finally:
        env.close()


@timed("data")
def generate(cfg: OracleConfig, *, workers: int | None = None, log=None) -> dict[str, np.ndarray]:
    """D⁺ of one (maze, task): ``cfg.n_success`` successful trajectories (layout above)."""
    return generate_many([cfg], workers=workers, log=log)[0]


@timed("data")
def generate_many(cfgs, *, workers: int | None = None, log=None) -> list[dict[str, np.ndarray]]:
    """D⁺ of several configs, all batches of a round in one process pool (both cores).

    Per config: rounds of ``max(2, ceil(missing / batch))`` batches of ``cfg.batch``
    episode indices until ``cfg.n_success`` successes; D⁺ = the first successes in index
    order. ValueError if ``cfg.max_attempts`` episodes do not suffice. ``log`` (optional
    callable) receives one throughput line per config.
    """
    cfgs = list(cfgs)
    t0 = time.perf_counter()
    state = [dict(kept=[], idx=[], attempts=0, failures=0, steps=0, nxt=0, seconds=0.0) for _ in cfgs]
    while True:
        jobs, owner = [], []
        for k, (cfg, st) in enumerate(zip(cfgs, state)):
            need = cfg.n_success - len(st["kept"])
            if need <= 0:
                continue
            if st["nxt"] >= cfg.max_attempts:
                raise ValueError(f"max_attempts: {cfg.max_attempts} episodes gave only "
                                 f"{len(st['kept'])} of {cfg.n_success} successes "
                                 f"({cfg.maze} task {cfg.task})")
            for _ in range(max(2, -(-need // cfg.batch))):
                hi = min(st["nxt"] + cfg.batch, cfg.max_attempts)
                if hi > st["nxt"]:
                    jobs.append((cfg.as_dict(), st["nxt"], hi))
                    owner.append(k)
                st["nxt"] = hi
        if not jobs:
            break
        t1 = time.perf_counter()
        results = run_jobs(_batch_job, jobs, workers=workers, log=log)
        dt = time.perf_counter() - t1
        total = sum(len(e["states"]) - 1 for eps in results for e in eps) or 1
        for k, (_, lo, _), eps in zip(owner, jobs, results):
            cfg, st = cfgs[k], state[k]
            n_steps = sum(len(e["states"]) - 1 for e in eps)
            st["seconds"] += dt * n_steps / total          # wall time shared by steps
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
            rate = "" if len(cfgs) > 1 else f", {st['steps'] / max(st['seconds'], 1e-9):,.0f} steps/s"
            log(f"oracle {cfg.maze} task {cfg.task}: {len(kept)} trajectories from {st['attempts']} "
                f"episodes ({st['failures']} timeouts), {st['steps']} env steps{rate}")
        out.append(dict(
            states=np.concatenate([e["states"] for e in kept]).astype(np.float64),
            lengths=np.array([len(e["states"]) for e in kept], dtype=np.int64),
            episode=np.asarray(st["idx"], dtype=np.int64),
            goal=np.array([e["goal"] for e in kept], dtype=np.float64).reshape(-1, 2),
            start=np.array([e["start"] for e in kept], dtype=np.float64).reshape(-1, 2),
            detour=np.array([e["detour"] for e in kept], dtype=np.int64),
            attempts=np.array([st["attempts"]]), failures=np.array([st["failures"]]),
            env_steps=np.array([st["steps"]])))
    if log is not None and len(cfgs) > 1:
        steps = sum(st["steps"] for st in state)
        dt = time.perf_counter() - t0
        log(f"oracle total: {steps} env steps in {dt:.1f}s = {steps / max(dt, 1e-9):,.0f} steps/s")
    return out


def split_trajectories(states: np.ndarray, lengths: np.ndarray) -> list[np.ndarray]:
    """Inverse of the concatenation: a list of (T_i + 1, 4) arrays."""
    lengths = np.asarray(lengths, dtype=np.int64)
    if lengths.sum() != len(states) or np.any(lengths < 2):
        raise ValueError(f"lengths: sum {int(lengths.sum())} != {len(states)} states, or a "
                         "trajectory shorter than 2 states")
    return np.split(np.asarray(states), np.cumsum(lengths)[:-1])
