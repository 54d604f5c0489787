"""A learned goal-conditioned executor π(a | s, w) for PointMaze (``def:mu``, ``sec:t6``).

GCBC: an MLP regresses the demonstrator's action on (s, w) with HER relabelling
w = s_{t+Δ}, Δ ~ U{1, …, H_max} (``def:mu``), MSE loss, on D⁺ (torch, CPU).

Actions: D⁺ stores states only (``topogates.envs.oracle``). The oracle is deterministic
given (cfg, episode index), so the actions are recovered exactly by *replaying* the kept
episodes through a recording environment proxy; :func:`replay_actions` checks that the
replayed states equal the stored ones (bit for bit) and raises otherwise.

Determinism: initialisation under ``torch.random.fork_rng`` + ``torch.manual_seed``,
mini-batches and Δ from a numpy Generator, ``torch.use_deterministic_algorithms(True)``,
one thread. Held-out loss: the last ``holdout`` fraction of trajectories (by index).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from topogates.envs.oracle import OracleConfig, oracle_episode, split_trajectories
from topogates.envs.pointmaze import make_env, run_jobs
from topogates.stages import timed

__all__ = ["GCBCConfig", "replay_actions", "HERPairs", "her_pairs", "train_gcbc", "GCBCPolicy",
           "rule_rollout", "rule_rollout_lockstep", "rule_rollout_batch"]


class _Recorder:
    """Environment proxy recording every action passed to ``step``."""

    def __init__(self, env):
        self._env, self.actions = env, []

    def reset(self, *a, **k):
        self.actions = []
        return self._env.reset(*a, **k)

    def step(self, action):
        self.actions.append(np.asarray(action, float).copy())
        return self._env.step(action)


@timed("data")
def _replay_job(args) -> list[np.ndarray]:
    cfg_dict, indices = args
    cfg = OracleConfig(**{**cfg_dict, "gains": tuple(cfg_dict["gains"])})
    env = make_env(cfg.maze)
    try:
        rec = _Recorder(env)
        out = []
        for i in indices:
            ep = oracle_episode(rec, env.geometry, cfg, int(i))
            out.append((ep["states"], np.asarray(rec.actions).reshape(-1, 2)))
        return out
    finally:
        env.close()


def replay_actions(cfg: OracleConfig, dplus: dict, *, workers: int | None = None) -> np.ndarray:
    """Actions (N − n, 2) of D⁺ (one per transition, trajectories concatenated), by
    replaying the kept episode indices; raises ValueError if a replay deviates."""
    idx = np.asarray(dplus["episode"], np.int64)
    chunks = np.array_split(idx, max(1, min(len(idx), 2 * (workers or 2))))
    res = run_jobs(_replay_job, [(cfg.as_dict(), c.tolist()) for c in chunks if len(c)], workers=workers)
    trajs = split_trajectories(dplus["states"], dplus["lengths"])
    acts = []
    for (states, a), t in zip((r for b in res for r in b), trajs):
        if states.shape != t.shape or not np.array_equal(states, t):
            raise ValueError("dplus: replaying the oracle did not reproduce the stored states")
        acts.append(a)
    return np.concatenate(acts)


@dataclass(frozen=True)
class GCBCConfig:
    hidden: int = 256
    layers: int = 2
    h_max: int = 50            # H_max of def:mu (the same as topogates.frames.RuleConfig)
    steps: int = 4000          # optimiser steps
    batch: int = 512
    lr: float = 1e-3
    holdout: float = 0.1       # last fraction of trajectories held out
    seed: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


class HERPairs:
    """HER sampling from fixed trajectories: the arrays flattened once, so a batch is three
    fancy-indexing gathers instead of 3n Python-level row lookups and ``np.stack`` (written here
    because it is the hot loop of :func:`train_gcbc`: about 2 ms of a 15 ms step). The same
    random draws in the same order as :func:`her_pairs`, and the same rows: equal bit for bit
    (``tests/test_t6.py``)."""

    def __init__(self, states_list, actions_list):
        self.lens = np.array([len(a) for a in actions_list])
        self.p = self.lens / self.lens.sum()
        self.s_off = np.concatenate([[0], np.cumsum([len(s) for s in states_list])[:-1]]).astype(np.int64)
        self.a_off = np.concatenate([[0], np.cumsum(self.lens)[:-1]]).astype(np.int64)
        self.S = np.concatenate([np.asarray(s) for s in states_list])
        self.A = np.concatenate([np.asarray(a) for a in actions_list])

    def sample(self, h_max: int, rng: np.random.Generator, n: int):
        """n HER samples (s_t, w = s_{t+Δ}, a_t), Δ ~ U{1..H_max} clipped at the trajectory end."""
        lens = self.lens
        tr = rng.choice(len(lens), size=n, p=self.p)
        t = (rng.random(n) * lens[tr]).astype(np.int64)
        d = rng.integers(1, h_max + 1, size=n)
        tw = np.minimum(t + d, lens[tr])           # states have len(actions) + 1 entries
        return self.S[self.s_off[tr] + t], self.S[self.s_off[tr] + tw], self.A[self.a_off[tr] + t]


def her_pairs(states_list, actions_list, h_max: int, rng: np.random.Generator, n: int):
    """n HER samples (s_t, w = s_{t+Δ}, a_t), Δ ~ U{1..H_max} clipped at the trajectory end
    (the reference; :class:`HERPairs` draws the same samples from flattened arrays)."""
    lens = np.array([len(a) for a in actions_list])
    tr = rng.choice(len(lens), size=n, p=lens / lens.sum())
    t = (rng.random(n) * lens[tr]).astype(np.int64)
    d = rng.integers(1, h_max + 1, size=n)
    tw = np.minimum(t + d, lens[tr])           # states have len(actions) + 1 entries
    S = np.stack([states_list[i][j] for i, j in zip(tr, t)])
    W = np.stack([states_list[i][j] for i, j in zip(tr, tw)])
    A = np.stack([actions_list[i][j] for i, j in zip(tr, t)])
    return S, W, A


def _mlp(cfg: GCBCConfig):
    import torch.nn as nn
    mods, d = [], 8
    for _ in range(cfg.layers):
        mods += [nn.Linear(d, cfg.hidden), nn.ReLU()]
        d = cfg.hidden
    mods += [nn.Linear(d, 2), nn.Tanh()]
    return nn.Sequential(*mods)


@timed("executors")
def train_gcbc(states_list, actions_list, cfg: GCBCConfig = GCBCConfig(), log=None) -> dict:
    """Train π; returns dict(state (name → array), train_loss, heldout_loss)."""
    import torch
    n_tr = len(states_list)
    n_hold = max(1, int(round(cfg.holdout * n_tr)))
    tr_s, tr_a = states_list[:n_tr - n_hold], actions_list[:n_tr - n_hold]
    ho_s, ho_a = states_list[n_tr - n_hold:], actions_list[n_tr - n_hold:]
    rng = np.random.default_rng(cfg.seed)
    prev = torch.are_deterministic_algorithms_enabled()
    nthreads = torch.get_num_threads()
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(1)
    try:
        with torch.random.fork_rng():
            torch.manual_seed(cfg.seed)
            net = _mlp(cfg).double()
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        Sh, Wh, Ah = HERPairs(ho_s, ho_a).sample(cfg.h_max, np.random.default_rng(cfg.seed + 1), 20000)
        xh, ah = torch.from_numpy(np.c_[Sh, Wh]), torch.from_numpy(Ah)
        losses = []
        pairs = HERPairs(tr_s, tr_a)
        for step in range(cfg.steps):
            S, W, A = pairs.sample(cfg.h_max, rng, cfg.batch)
            x, a = torch.from_numpy(np.c_[S, W]), torch.from_numpy(A)
            loss = ((net(x) - a) ** 2).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
            if log and (step + 1) % 1000 == 0:
                log(f"gcbc step {step + 1}/{cfg.steps}: train loss {np.mean(losses[-200:]):.4f}")
        with torch.no_grad():
            held = float(((net(xh) - ah) ** 2).sum(-1).mean())
    finally:
        torch.use_deterministic_algorithms(prev)
        torch.set_num_threads(nthreads)
    state = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
    return dict(state=state, train_loss=float(np.mean(losses[-200:])), heldout_loss=held)


class GCBCPolicy:
    """π(s, w) from a state dict (numpy forward pass; no torch needed at rollout time)."""

    def __init__(self, state: dict):
        keys = sorted({k.split(".")[0] for k in state}, key=int)
        self.layers = [(np.asarray(state[f"{k}.weight"]), np.asarray(state[f"{k}.bias"])) for k in keys]

    def __call__(self, s, w) -> np.ndarray:
        h = np.r_[np.asarray(s, float), np.asarray(w, float)]
        for i, (W, b) in enumerate(self.layers):
            h = W @ h + b
            h = np.maximum(h, 0) if i < len(self.layers) - 1 else np.tanh(h)
        return h


@timed("rollouts")
def rule_rollout(env, planner, policy, pool, rule, cfg, start_cell, goal_cell, seed: int,
                 horizon: int) -> dict:
    """One episode: planner waypoint node → subgoal frame w ~ ν_rule(·|s) → a = π(s, w).

    The subgoal frame is drawn (seeded by the episode seed) when the waypoint node
    changes and held until the next change. Terminal docking (waypoint −1): the rule is
    applied at the goal position. If the rule's pool is empty the 'stand' frame (p_n, 0)
    is used and counted (``fallbacks``)."""
    from topogates.frames import RULES, path_direction
    rng = np.random.default_rng(seed)
    obs, goal = env.reset(start_cell, goal_cell, seed=seed)
    states, success, fallbacks, last, w_frame = [obs], False, 0, None, None
    for _ in range(int(horizon)):
        _, q, w = planner.target(obs, goal)
        node_xy = np.asarray(goal, float) if w < 0 else planner.xy[w]
        if w != last or w_frame is None:
            atoms = RULES[rule](pool, obs, node_xy, path_direction(obs[:2], node_xy), cfg)
            if len(atoms) == 0:
                atoms = RULES["stand"](pool, obs, node_xy, None, cfg)
                fallbacks += 1
            w_frame = atoms[int(rng.integers(len(atoms)))]
            last = w
        obs, success = env.step(np.clip(policy(obs, w_frame), -1.0, 1.0))
        states.append(obs)
        if success:
            break
    return dict(success=bool(success), steps=len(states) - 1, fallbacks=fallbacks)


@timed("rollouts")
def rule_rollout_lockstep(env, planner, policy, pool, rule, cfg, start_cell, goal_cell, seeds,
                          horizon: int) -> list[dict]:
    """``[rule_rollout(env, planner, policy, pool, rule, cfg, start_cell, goal_cell, s, horizon)
    for s in seeds]``, bit for bit (``tests/test_lockstep.py``), with the episodes stepped in
    lockstep (:func:`topogates.envs.lockstep.run_lockstep`): one anchor query for all running
    episodes per control step (what :func:`topogates.planner.rollout_lockstep` does), and the
    environment's step batched. What stays per episode is what must: the rule's frame draw
    (its own generator, at a waypoint change) and the policy's forward pass (``W @ h`` on one
    vector: a batched ``W @ H`` is a BLAS gemm, which need not round as the gemv does)."""
    from topogates.envs.lockstep import PointMazeBatch, run_lockstep
    from topogates.frames import RULES, path_direction
    seeds = [int(s) for s in seeds]
    n = len(seeds)
    if n == 0:
        return []
    rngs = [np.random.default_rng(s) for s in seeds]
    batch = PointMazeBatch(env)
    obs, goal = batch.reset(start_cell, goal_cell, seeds)
    table = planner.waypoint_table
    last = [None] * n
    frames = [None] * n
    fallbacks = [0] * n

    def control(t, rows, X):
        ws = table[planner.anchor(X)].tolist()        # Planner.target's q, row by row
        acts = np.empty((rows.size, 2))
        for j, k in enumerate(rows.tolist()):
            o, w = X[j], int(ws[j])
            if w != last[k] or frames[k] is None:
                node_xy = np.asarray(goal[k], float) if w < 0 else planner.xy[w]
                atoms = RULES[rule](pool, o, node_xy, path_direction(o[:2], node_xy), cfg)
                if len(atoms) == 0:
                    atoms = RULES["stand"](pool, o, node_xy, None, cfg)
                    fallbacks[k] += 1
                frames[k] = atoms[int(rngs[k].integers(len(atoms)))]
                last[k] = w
            acts[j] = np.clip(policy(o, frames[k]), -1.0, 1.0)
        return acts
    _, length, success = run_lockstep(batch, obs, int(horizon), control)
    return [dict(success=bool(success[k]), steps=int(length[k]) - 1, fallbacks=fallbacks[k]) for k in range(n)]


@timed("rollouts")
def rule_rollout_batch(job) -> list[dict]:
    """Worker (module level, picklable): episodes of one (rule, seed group)."""
    from topogates.frames import FramePool, RuleConfig
    from topogates.planner import Planner, PlannerConfig
    (pol_state, pl_arrays, pl_cfg, pool_states, pool_lengths, rule, rule_cfg, maze, start, goal,
     seeds, horizon) = job
    pc = PlannerConfig(**{**pl_cfg, "gains": tuple(pl_cfg["gains"]), "state_dims": tuple(pl_cfg["state_dims"])})
    planner = Planner.from_arrays(pl_arrays, pc)
    pool = FramePool(pool_states, pool_lengths)
    policy = GCBCPolicy(pol_state)
    env = make_env(maze)
    try:
        # in lockstep; rule_rollout is the per-episode reference (equal bit for bit, tested)
        return rule_rollout_lockstep(env, planner, policy, pool, rule, RuleConfig(**rule_cfg), start, goal,
                                     seeds, horizon)
    finally:
        env.close()
