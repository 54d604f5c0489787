"""PointMaze throughput against the raw MuJoCo step rate of the same model, in one run.

Rates (single core, headless):
  raw      mujoco.mj_step(model, data) on the gymnasium-robotics PointMaze model
  env      topogates.envs.pointmaze.PointMaze.step (gymnasium-robotics step + obs dict)
  oracle   the OGBench-style oracle's control loop (BFS subgoal + PD + noise + env step),
           one episode at a time (topogates.envs.oracle.oracle_episode, the reference)
  lockstep the same oracle, 40 episodes in lockstep (oracle_batch: what data generation
           runs, topogates.envs.lockstep); issue 17's target: >= 50% of raw
  planner  the pure planner's control loop (d_η anchor query + waypoint + PD + env step),
           one episode at a time, and in lockstep (rollout_lockstep, 10 episodes)
  pool     oracle data generation with both cores (spawn pool), including start-up

Reported as ratios to the raw rate measured in the same run (machine-independent);
the overheads are Python (gymnasium's per-step state copy / clip / obs dict) and the
planner's kd-tree query. Target: env ≥ 5% of raw (the simulator, not the wrapper,
should stay visible), planner ≥ 25% of env (measured on the 2-core target machine: env ≈ 11% of raw, planner ≈ 65% of env).

A second section (:func:`main_ogbench`) measures OGBench's own PointMaze (the ``ogbench``
backend, topogates.envs.ogbench_env) against raw mj_step of its model in the same run;
it is skipped when ogbench is not installed.

A third section (:func:`main_diffdrive`) measures the differential-drive robot
(topogates.envs.diffdrive, our own MJCF in the OGBench mazes) against raw mj_step of its
model in the same run.

Run:  python benchmarks/bench_env.py            (all sections)
      python -c 'import bench_env; bench_env.main_ogbench()'   (from benchmarks/, ogbench only)
      python -c 'import bench_env; bench_env.main_diffdrive()' (from benchmarks/, diffdrive only)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from topogates.carrier import build_carrier  # noqa: E402
from topogates.envs.oracle import (OracleConfig, generate, oracle_batch, oracle_episode,  # noqa: E402
                                   split_trajectories)
from topogates.envs.pointmaze import make_env, task_cells  # noqa: E402
from topogates.planner import Planner, PlannerConfig, rollout, rollout_lockstep  # noqa: E402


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
    t = time.perf_counter()
    steps = sum(len(e["states"]) - 1 for e in oracle_batch(env, env.geometry, cfg, range(40)))
    r_lock = steps / (time.perf_counter() - t)

    data = generate(OracleConfig(maze="medium", task=1, n_success=60, batch=30), workers=1)
    c = build_carrier([tr[:, :2] for tr in split_trajectories(data["states"], data["lengths"])])
    pl = Planner.from_carrier(c, PlannerConfig(state_dims=(0, 1)))
    t = time.perf_counter()
    steps = sum(len(rollout(env, pl, s, g, seed, 1000)["states"]) - 1 for seed in range(10))
    r_plan = steps / (time.perf_counter() - t)
    t = time.perf_counter()
    steps = sum(len(e["states"]) - 1 for e in rollout_lockstep(env, pl, s, g, range(10), 1000))
    r_plan_lock = steps / (time.perf_counter() - t)

    t = time.perf_counter()
    big = generate(OracleConfig(maze="medium", task=1, n_success=160, batch=40), workers=2)
    r_pool = int(big["env_steps"][0]) / (time.perf_counter() - t)
    env.close()

    print(f"raw mujoco.mj_step (same model):       {r_raw:12,.0f} steps/s")
    print(f"PointMaze.step:                        {r_env:12,.0f} steps/s  ({r_env / r_raw:6.1%} of raw; target >= 5%)")
    print(f"oracle control loop (1 core):          {r_oracle:12,.0f} steps/s  ({r_oracle / r_raw:6.1%} of raw)")
    print(f"oracle, 40 episodes in lockstep:       {r_lock:12,.0f} steps/s  ({r_lock / r_raw:6.1%} of raw, "
          f"{r_lock / r_oracle:4.1f}x one at a time; issue 17 target >= 50% of raw: "
          f"{'met' if r_lock / r_raw >= 0.5 else 'NOT met'})")
    print(f"pure planner control loop (1 core):    {r_plan:12,.0f} steps/s  ({r_plan / r_env:6.1%} of env; target >= 25%)")
    print(f"pure planner, 10 episodes in lockstep: {r_plan_lock:12,.0f} steps/s  ({r_plan_lock / r_raw:6.1%} of raw, "
          f"{r_plan_lock / r_plan:4.1f}x one at a time)")
    print(f"oracle data, 2-core spawn pool:        {r_pool:12,.0f} steps/s  ({r_pool / r_lock:5.2f}x the 1-core lockstep loop, incl. start-up)")
    ok = r_env / r_raw >= 0.05 and r_plan / r_env >= 0.25
    print("targets met (issue 17's 50% of raw is reported above, not gated)" if ok else "TARGET MISSED")
    return 0 if ok else 1


# ----------------------------------------------------------------------------- ogbench backend
def main_ogbench(n: int = 20000):
    """OGBench's own PointMaze (topogates.envs.ogbench_env, ``gymnasium.make`` after
    ``import ogbench``) against raw ``mujoco.mj_step`` of the same model, in one run.

    One control step of the OGBench point env is ``qpos += 0.2 a; qvel = 0`` and
    ``mj_step(nstep=5)`` (frame_skip 5), so the raw rate is also given per 5 MuJoCo steps
    (``raw/5``, the simulator's share of a control step). Rates:
      raw      mujoco.mj_step(model, data) on the OGBench pointmaze-medium model
      env      OGBenchPointMaze.step (the gymnasium wrappers + OGBench's step + success)
      oracle   the navigate-style oracle's control loop (subgoal table + noise + env step)
      planner  the pure planner's control loop (anchor query + waypoint + kinematic action)
    Target (issue 15): env >= 50% of raw/5 (the raw rate of the same model per control
    step: the 5 sub-steps, not the Python around them, should dominate), planner >= 25% of
    env. Skipped (exit 0) when ogbench is not installed.
    """
    try:
        from topogates.envs import ogbench_env as oe
        oe.require_ogbench()
    except ModuleNotFoundError as e:
        print(f"ogbench backend: skipped ({e})")
        return 0
    import mujoco
    env = oe.make_env("medium", max_episode_steps=n + 1)
    s, g = oe.task_cells("medium", 1)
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

    env.reset(s, g, seed=0)
    raw(1000)
    env.reset(s, g, seed=0)
    r_raw = rate(raw, n)
    r_env = rate(envstep, n)
    frame_skip = int(env.unwrapped.frame_skip)

    cfg = oe.OGBenchOracleConfig(maze="medium", task=1, n_success=1)
    t = time.perf_counter()
    steps = sum(len(oe.oracle_episode(env, cfg, i)["states"]) - 1 for i in range(20))
    r_oracle = steps / (time.perf_counter() - t)
    t = time.perf_counter()
    steps = sum(len(e["states"]) - 1 for e in oe.oracle_batch(env, cfg, range(40)))
    r_lock = steps / (time.perf_counter() - t)

    data = oe.generate(oe.OGBenchOracleConfig(maze="medium", task=1, n_success=60, batch=30), workers=1)
    c = build_carrier(split_trajectories(data["states"], data["lengths"]))
    pl = Planner.from_carrier(c, oe.planner_config())
    t = time.perf_counter()
    steps = sum(len(oe.rollout(env, pl, s, g, seed, 1000)["states"]) - 1 for seed in range(10))
    r_plan = steps / (time.perf_counter() - t)
    env.close()

    per_ctrl = r_raw / frame_skip
    print(f"[ogbench {oe.OGBENCH_VERSION}, pointmaze-medium-v0, frame_skip {frame_skip}]")
    print(f"raw mujoco.mj_step (same model):       {r_raw:12,.0f} steps/s  (raw/{frame_skip} = {per_ctrl:,.0f} control steps/s)")
    print(f"OGBenchPointMaze.step:                 {r_env:12,.0f} steps/s  ({r_env / r_raw:6.1%} of raw, "
          f"{r_env / per_ctrl:6.1%} of raw/{frame_skip}; target >= 50%: "
          f"{'met' if r_env / per_ctrl >= 0.5 else 'NOT met'})")
    print(f"oracle control loop (1 core):          {r_oracle:12,.0f} steps/s  ({r_oracle / r_env:6.1%} of env)")
    print(f"oracle, 40 episodes in lockstep:       {r_lock:12,.0f} steps/s  ({r_lock / per_ctrl:6.1%} of raw/{frame_skip}; "
          f"issue 17 target >= 50%: {'met' if r_lock / per_ctrl >= 0.5 else 'NOT met'})")
    print(f"pure planner control loop (1 core):    {r_plan:12,.0f} steps/s  ({r_plan / r_env:6.1%} of env; target >= 25%)")
    ok = r_env / per_ctrl >= 0.5 and r_plan / r_env >= 0.25
    print("ogbench targets met" if ok else "OGBENCH TARGET MISSED")
    return 0 if ok else 1


# ----------------------------------------------------------------------------- diffdrive backend
def main_diffdrive(n: int = 2000):
    """The differential-drive robot (topogates.envs.diffdrive) against raw
    ``mujoco.mj_step`` of the same model, in one run.

    One control step is ``mj_step(nstep=N_SUBSTEPS)`` (20 MuJoCo steps of 0.005 s = 0.1 s)
    plus the observation read, so the raw rate is also given per control step
    (``raw/20``). ``n`` counts control steps. Rates:
      raw      mujoco.mj_step(model, data) on the diffdrive-medium model, robot driving
               (one Python call per MuJoCo step; and mj_step(nstep=20), one call per control step)
      env      DiffDriveMaze.step (ctrl clip + mj_step(nstep=20) + obs from MjData)
      oracle   the noisy-oracle control loop (subgoal table + noise + unicycle + env step)
      pool     oracle data generation with both cores (spawn pool), including start-up
    Target: env >= 50% of raw/20 and of mj_step(nstep=20) (the 20 sub-steps, not the Python
    around them, dominate). The env and raw loops drive random wheel commands (wall contacts
    included); the oracle loop drives the maze's corridors, mostly contact-free.
    """
    import mujoco
    from topogates.envs import diffdrive as dd
    env = dd.make_env("medium")
    m, d = env.model, env.data
    env.goal = np.array([1e3, 1e3])              # never "arrives"
    rng = np.random.default_rng(0)
    wheels = rng.uniform(-8.0, 8.0, size=(n, 2))

    def raw(k):                                  # k MuJoCo steps, the wheels held per control step
        for i in range(k // dd.N_SUBSTEPS):
            d.ctrl[:] = wheels[i % n]
            for _ in range(dd.N_SUBSTEPS):
                mujoco.mj_step(m, d)

    def envstep(k):
        env.set_pose((0.0, 0.0), 0.0)
        for i in range(k):
            env.step(wheels[i % n])

    def raw_batched(k):                          # k control steps of mj_step(nstep=20)
        for i in range(k):
            d.ctrl[:] = wheels[i % n]
            mujoco.mj_step(m, d, nstep=dd.N_SUBSTEPS)

    env.set_pose((0.0, 0.0), 0.0)
    raw(1000)
    env.set_pose((0.0, 0.0), 0.0)
    r_raw = rate(raw, n * dd.N_SUBSTEPS)
    env.set_pose((0.0, 0.0), 0.0)
    r_batched = rate(raw_batched, n)
    r_env = rate(envstep, n)

    cfg = dd.DiffDriveOracleConfig(maze="medium", task=1, n_success=1)
    t = time.perf_counter()
    steps = sum(len(dd.oracle_episode(env, cfg, i)["states"]) - 1 for i in range(10))
    r_oracle = steps / (time.perf_counter() - t)

    t = time.perf_counter()
    big = dd.generate(dd.DiffDriveOracleConfig(maze="medium", task=1, n_success=80, batch=20), workers=2)
    r_pool = int(big["env_steps"][0]) / (time.perf_counter() - t)

    per_ctrl = r_raw / dd.N_SUBSTEPS
    print(f"[diffdrive, medium, timestep {dd.TIMESTEP}, {dd.N_SUBSTEPS} sub-steps per control step]")
    print(f"raw mujoco.mj_step (same model):       {r_raw:12,.0f} steps/s  (raw/{dd.N_SUBSTEPS} = {per_ctrl:,.0f} control steps/s)")
    print(f"raw mj_step(nstep={dd.N_SUBSTEPS}) (same model):   {r_batched:12,.0f} control steps/s  ({r_batched / per_ctrl:5.2f}x raw/{dd.N_SUBSTEPS}: no Python per sub-step)")
    print(f"DiffDriveMaze.step:                    {r_env:12,.0f} steps/s  ({r_env / per_ctrl:6.1%} of raw/{dd.N_SUBSTEPS}; "
          f"{r_env / r_batched:6.1%} of nstep={dd.N_SUBSTEPS}; target >= 50% of both)")
    print(f"oracle control loop (1 core):          {r_oracle:12,.0f} steps/s  ({r_oracle / r_env:6.1%} of env)")
    print(f"oracle data, 2-core spawn pool:        {r_pool:12,.0f} steps/s  ({r_pool / r_oracle:5.2f}x the 1-core loop, incl. start-up)")
    print(f"oracle success fraction (medium t1):   {dd.success_fraction(big):12.3f}  "
          f"({int(big['attempts'][0] - big['failures'][0])}/{int(big['attempts'][0])} episodes)")
    ok = r_env / per_ctrl >= 0.5 and r_env / r_batched >= 0.5
    print("diffdrive targets met" if ok else "DIFFDRIVE TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    rc = main()
    rc = main_ogbench() or rc
    rc = main_diffdrive() or rc
    raise SystemExit(rc)
