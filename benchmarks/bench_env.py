"""PointMaze throughput against the raw MuJoCo step rate of the same model, in one run.

Rates (single core, headless):
  raw      mujoco.mj_step(model, data) on the gymnasium-robotics PointMaze model
  env      topogates.envs.pointmaze.PointMaze.step (gymnasium-robotics step + obs dict)
  oracle   the OGBench-style oracle's control loop (BFS subgoal + PD + noise + env step)
  planner  the pure planner's control loop (d_η anchor query + waypoint + PD + env step)
  pool     oracle data generation with both cores (spawn pool), including start-up

Reported as ratios to the raw rate measured in the same run (machine-independent);
the overheads are Python (gymnasium's per-step state copy / clip / obs dict) and the
planner's kd-tree query. Target: env ≥ 5% of raw (the simulator, not the wrapper,
should stay visible), planner ≥ 25% of env (measured on the 2-core target machine: env ≈ 11% of raw, planner ≈ 65% of env).

Run:  python benchmarks/bench_env.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from topogates.carrier import build_carrier  # noqa: E402
from topogates.envs.oracle import OracleConfig, generate, oracle_episode, split_trajectories  # noqa: E402
from topogates.envs.pointmaze import make_env, task_cells  # noqa: E402
from topogates.planner import Planner, PlannerConfig, rollout  # noqa: E402


def rate(fn, n):
    t = time.perf_counter()
    fn(n)
    return n / (time.perf_counter() - t)


def main(n: int = 20000):
    import mujoco
    env = make_env("medium")
    s, g = task_cells("medium", 1)
    env.reset(s, g, seed=0)
    m, d = env.model, env.data

    def raw(k):
        for _ in range(k):
            mujoco.mj_step(m, d)

    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(n, 2))

    def envstep(k):
        env.reset(s, g, seed=0)
        for i in range(k):
            env.step(acts[i % n])

    raw(1000)
    r_raw = rate(raw, n)
    r_env = rate(envstep, n)

    cfg = OracleConfig(maze="medium", task=1, n_success=1)
    t = time.perf_counter()
    steps = sum(len(oracle_episode(env, env.geometry, cfg, i)["states"]) - 1 for i in range(20))
    r_oracle = steps / (time.perf_counter() - t)

    data = generate(OracleConfig(maze="medium", task=1, n_success=60, batch=30), workers=1)
    c = build_carrier([tr[:, :2] for tr in split_trajectories(data["states"], data["lengths"])])
    pl = Planner.from_carrier(c, PlannerConfig(state_dims=(0, 1)))
    t = time.perf_counter()
    steps = sum(len(rollout(env, pl, s, g, seed, 1000)["states"]) - 1 for seed in range(10))
    r_plan = steps / (time.perf_counter() - t)

    t = time.perf_counter()
    big = generate(OracleConfig(maze="medium", task=1, n_success=160, batch=40), workers=2)
    r_pool = int(big["env_steps"][0]) / (time.perf_counter() - t)
    env.close()

    print(f"raw mujoco.mj_step (same model):       {r_raw:12,.0f} steps/s")
    print(f"PointMaze.step:                        {r_env:12,.0f} steps/s  ({r_env / r_raw:6.1%} of raw; target >= 5%)")
    print(f"oracle control loop (1 core):          {r_oracle:12,.0f} steps/s  ({r_oracle / r_raw:6.1%} of raw)")
    print(f"pure planner control loop (1 core):    {r_plan:12,.0f} steps/s  ({r_plan / r_env:6.1%} of env; target >= 25%)")
    print(f"oracle data, 2-core spawn pool:        {r_pool:12,.0f} steps/s  ({r_pool / r_oracle:5.2f}x the 1-core loop, incl. start-up)")
    ok = r_env / r_raw >= 0.05 and r_plan / r_env >= 0.25
    print("targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
