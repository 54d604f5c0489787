"""The ogbench backend (topogates.envs.ogbench_env): OGBench's own PointMaze through
gymnasium.make, its tasks, mechanism and success rule, the navigate-style D⁺, the
missing-package error, and data → carrier → gates → planner rollout end to end.

Tests that need the package skip cleanly (pytest.importorskip) when ``ogbench`` is not
installed; the missing-package test and the pure-function tests always run."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from topogates.envs import ogbench_env as oe
from topogates.envs.pointmaze import MAZES, TASKS, UNITS as GR_UNITS, MazeGeometry

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ogbench():
    return pytest.importorskip("ogbench")


@pytest.fixture(scope="module")
def medium(ogbench):
    env = oe.make_env("medium")
    yield env
    env.close()


# ---------------------------------------------------------------- pure functions (no ogbench)
def test_units_are_the_papers_constants_in_ogbench_units():
    U = oe.UNITS
    assert U.scale == 1.0
    assert (U.lookahead, U.delta_tol, U.omega, U.gate_radius) == (2.0, 0.05, 1.0, 1.5)
    assert U.env_success_radius == U.paper_success_radius == U.ogbench_success_radius == 1.0
    assert U.stall_displacement == 0.3 and U.stall_window == 50
    pc = oe.planner_config()
    assert pc.lookahead == 2.0 and pc.state_dims == (0, 1) and pc.stall_displacement == 0.3


def test_kinematic_action_saturates_to_the_unit_disc_and_lands_exactly():
    a = oe.kinematic_action(np.zeros(2), np.array([3.0, 4.0]))
    np.testing.assert_allclose(a, [0.6, 0.8])
    np.testing.assert_allclose(oe.kinematic_action(np.zeros(2), np.array([0.06, -0.08])), [0.3, -0.4])
    d = oe.oracle_direction(np.zeros(2), np.array([0.0, 2.0]))
    np.testing.assert_allclose(d, [0.0, 2.0 / (2.0 + 1e-6)])


def test_config_records_the_backend_and_the_dataset_sizes():
    from theorems.t3_gates import GATE_EXP
    from theorems.pointmaze_data import Experiment
    from topogates.envs.oracle import OracleConfig

    cfg = oe.OGBenchOracleConfig(maze="medium", task=2)
    d = cfg.as_dict()
    assert d["backend"] == "ogbench" and d["env_id"] == "pointmaze-medium-v0"
    assert d["horizon"] == 1001 and oe.OGBenchOracleConfig(maze="giant", task=1).steps == 2001
    assert oe.OGBenchOracleConfig.from_dict(d).as_dict() == d
    # the gymnasium-robotics D⁺ sizes: 200 successes per task, batches of 40, ≤ 2000 episodes
    ref = OracleConfig(maze="medium", task=2)
    assert cfg.n_success == Experiment().n_success == GATE_EXP.n_success == ref.n_success == 200
    assert (cfg.batch, cfg.max_attempts, cfg.action_noise) == (ref.batch, ref.max_attempts, ref.action_noise)
    with pytest.raises(ValueError, match="backend"):
        oe.OGBenchOracleConfig(maze="medium", task=1, backend="gymnasium-robotics")
    with pytest.raises(ValueError, match="maze"):
        oe.OGBenchOracleConfig(maze="teleport", task=1)
    with pytest.raises(ValueError, match="task"):
        oe.OGBenchOracleConfig(maze="medium", task=6)


def test_a_missing_ogbench_raises_a_clear_error_and_never_falls_back():
    code = textwrap.dedent("""
        import sys
        sys.modules["ogbench"] = None           # simulate: package not installed
        from topogates.envs import ogbench_env as oe
        cfg = oe.OGBenchOracleConfig(maze="medium", task=1)   # configs need no ogbench
        for call in (lambda: oe.make_env("medium"), lambda: oe.generate(cfg, workers=1)):
            try:
                call()
            except ModuleNotFoundError as e:
                assert isinstance(e, oe.OGBenchNotInstalledError), type(e)
                assert isinstance(e, ImportError)
                assert e.name == "ogbench", e.name
                assert "'ogbench'" in str(e) and "pip install ogbench==" in str(e), str(e)
            else:
                raise SystemExit("no error")
        assert "gymnasium_robotics" not in sys.modules, "fell back to gymnasium-robotics"
        print("OK")
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip().endswith("OK"), r.stdout + r.stderr


# ---------------------------------------------------------------- the env (needs ogbench)
@pytest.mark.parametrize("maze", ["medium", "large", "giant"])
def test_tasks_and_layout_come_from_the_env_and_equal_pointmaze_converted_by_the_unit(ogbench, maze):
    env = oe.make_env(maze)
    try:
        u = env.unwrapped
        assert env.env_id == f"pointmaze-{maze}-v0" and env.max_episode_steps == 1000
        assert env.geometry.maze_map.tolist() == [list(r) for r in MAZES[maze]]
        assert env.tasks == TASKS[maze]
        assert tuple(oe.task_cells(maze, k) for k in range(1, 6)) == TASKS[maze]
        gr = MazeGeometry.of(maze)
        scale = GR_UNITS.scale                       # 1 gymnasium-robotics unit = 4 OGBench units
        assert scale == GR_UNITS.cell / u._maze_unit == 0.25
        for info, (s, g) in zip(u.task_infos, TASKS[maze]):
            assert (tuple(info["init_ij"]), tuple(info["goal_ij"])) == (s, g)
            xy = np.array([info["init_xy"], info["goal_xy"]], float)
            np.testing.assert_allclose(xy, env.geometry.cell_center([s, g]))
            # the same cells in the other backend's frame: lengths × 1/4, y mirrored
            np.testing.assert_allclose(env.geometry.to_pointmaze_xy(xy), gr.cell_center([s, g]), atol=1e-12)
            np.testing.assert_allclose(np.linalg.norm(xy[1] - xy[0]) * scale,
                                       np.linalg.norm(gr.cell_center(g) - gr.cell_center(s)))
    finally:
        env.close()


def test_geometry_follows_ogbench_ij_to_xy_and_xy_to_ij(medium):
    u, geom = medium.unwrapped, medium.geometry
    for c in geom.free_cells().tolist():
        np.testing.assert_array_equal(geom.cell_center(c), u.ij_to_xy(c))
    rng = np.random.default_rng(0)
    H, W = geom.shape
    pts = rng.uniform([-2.0, -2.0], [4 * (W - 2) + 2, 4 * (H - 2) + 2], size=(500, 2))
    got = geom.cell_of(pts)
    assert [tuple(r) for r in got.tolist()] == [u.xy_to_ij(p) for p in pts]


@pytest.mark.parametrize("maze", ["medium", "giant"])
def test_subgoal_table_equals_ogbench_get_oracle_subgoal(ogbench, maze):
    env = oe.make_env(maze)
    try:
        u, geom = env.unwrapped, env.geometry
        free = geom.free_cells().tolist()
        goals = free if maze == "medium" else sorted({g for _, g in env.tasks})
        rng = np.random.default_rng(1)
        for g in goals:
            table = geom.subgoal_table(g)
            gxy = geom.cell_center(g) + rng.uniform(-1, 1, 2)        # a noisy goal, as in reset
            for c in free:
                xy = geom.cell_center(c) + rng.uniform(-1.9, 1.9, 2)
                ref, _ = u.get_oracle_subgoal(xy, gxy)
                np.testing.assert_array_equal(table[tuple(c)], ref)
    finally:
        env.close()


def test_action_mechanism_and_success_rule(medium):
    env, u = medium, medium.unwrapped
    s, g = env.tasks[0]
    env.reset(s, g, seed=0)
    goal = np.array([20.0, 20.0])                     # centre of the goal cell (6, 6)
    u.set_goal(goal_xy=goal)
    # qpos += 0.2·a in free space, velocity reset each step; actions clipped to [-1, 1]
    u.set_xy(np.array([16.0, 20.0]))
    obs, _ = env.step(np.array([0.5, -0.25]))
    np.testing.assert_allclose(obs, [16.1, 19.95], atol=1e-12)
    obs, _ = env.step(np.array([7.0, 0.0]))
    np.testing.assert_allclose(obs, [16.3, 19.95], atol=1e-12)
    obs, _ = env.step(np.zeros(2))
    np.testing.assert_allclose(obs, [16.3, 19.95], atol=1e-12)
    # OGBench's success radius 1.0, evaluated after the step ('post')
    assert env.success_radius == oe.UNITS.env_success_radius == 1.0
    for x, a, want in [(20.99, 0.0, True), (21.01, 0.0, False), (21.19, -1.0, True)]:
        u.set_xy(np.array([x, 20.0]))
        obs, success = env.step(np.array([a, 0.0]))
        assert success is want, (x, a, obs)
        assert bool(np.linalg.norm(obs - goal) <= 1.0) is want


def test_reset_is_seeded_follows_ogbench_noise_and_leaves_the_global_rng(medium):
    s, g = medium.tasks[1]
    before = np.random.get_state()
    a = medium.reset(s, g, seed=7)
    b = medium.reset(s, g, seed=7)
    c = medium.reset(s, g, seed=8)
    after = np.random.get_state()
    assert all(np.array_equal(x, y) for x, y in zip(before[1:3], after[1:3]))
    for x, y in zip(a, b):
        assert x.tobytes() == y.tobytes()
    assert not np.array_equal(a[0], c[0])
    geom = medium.geometry
    assert np.all(np.abs(a[0] - geom.cell_center(s)) <= 1.0)
    assert np.all(np.abs(a[1] - geom.cell_center(g)) <= 1.0)
    np.testing.assert_array_equal(medium.unwrapped.cur_goal_xy, c[1])   # the last reset's goal


def test_maze_xml_goes_to_a_private_directory_that_is_removed(ogbench):
    env = oe.make_env("medium")
    try:
        path = env.unwrapped.fullpath
        assert os.path.basename(os.path.dirname(path)).startswith("topogates-ogbench-")
        assert not os.path.exists(os.path.dirname(path))
        if os.path.isdir("/proc/self/fd"):
            links = []
            for fd in os.listdir("/proc/self/fd"):
                try:
                    links.append(os.readlink(f"/proc/self/fd/{fd}"))
                except OSError:
                    pass
            assert not any(path in link for link in links)
    finally:
        env.close()


# ---------------------------------------------------------------- D⁺ (needs ogbench)
def _first_arrival_ok(d, radius):
    from topogates.envs.oracle import split_trajectories
    for tr, goal in zip(split_trajectories(d["states"], d["lengths"]), d["goal"]):
        dist = np.linalg.norm(tr - goal, axis=1)
        assert dist[-1] <= radius and np.all(dist[:-1] > radius)


def test_dplus_is_deterministic_truncated_at_first_arrival_and_worker_independent(ogbench):
    cfg = oe.OGBenchOracleConfig(maze="medium", task=3, n_success=6, batch=3)
    before = np.random.get_state()
    d1 = oe.generate(cfg, workers=1)
    d2 = oe.generate(cfg, workers=1)
    after = np.random.get_state()
    assert all(np.array_equal(x, y) for x, y in zip(before[1:3], after[1:3]))
    assert set(d1) == {"states", "lengths", "episode", "goal", "start", "detour", "attempts",
                       "failures", "env_steps"}
    for k in d1:
        assert d1[k].tobytes() == d2[k].tobytes(), k
    d3 = oe.generate(cfg, workers=2)
    for k in d1:
        assert d1[k].tobytes() == d3[k].tobytes(), k
    assert d1["states"].shape[1] == 2 and len(d1["lengths"]) == 6
    _first_arrival_ok(d1, oe.UNITS.env_success_radius)
    geom = oe.OGBenchGeometry.of("medium")
    cells = geom.cell_of(d1["states"])
    assert np.all(geom.maze_map[cells[:, 0], cells[:, 1]] == 0)       # never inside a wall
    other = oe.generate(oe.OGBenchOracleConfig(maze="medium", task=3, n_success=6, batch=3, seed=1),
                        workers=1)
    assert other["states"].tobytes() != d1["states"].tobytes()


# ---------------------------------------------------------------- end to end (needs ogbench)
def test_end_to_end_data_carrier_gates_planner_reaches_the_goal(ogbench):
    import topogates
    from topogates.envs.oracle import split_trajectories
    from topogates.planner import Planner

    maze, task = "medium", 1
    data = oe.generate(oe.OGBenchOracleConfig(maze=maze, task=task, n_success=30, batch=15), workers=1)
    assert len(data["lengths"]) == 30
    _first_arrival_ok(data, 1.0)
    trajs = split_trajectories(data["states"], data["lengths"])
    carrier = topogates.build_carrier(trajs)
    readout = topogates.discover_gates(carrier)
    assert readout.gates, "no gate discovered"
    geom = oe.OGBenchGeometry.of(maze)
    H, W = geom.shape
    for gate in readout.gates:                 # gate positions lie inside the maze's extent
        assert -2.0 <= gate.xy[0] <= 4 * W - 6 and -2.0 <= gate.xy[1] <= 4 * H - 6

    planner = Planner.from_carrier(carrier, oe.planner_config())
    env = oe.make_env(maze)
    try:
        start, goal = oe.task_cells(maze, task)
        for seed in range(3):
            ep = oe.rollout(env, planner, start, goal, seed, oe.eval_horizon(maze))
            assert ep["success"], f"seed {seed}: no arrival in {len(ep['states']) - 1} steps"
            dist = np.linalg.norm(ep["states"] - ep["goal"], axis=1)
            assert dist[-1] <= env.success_radius and np.all(dist[:-1] > env.success_radius)
            assert ep["states"].shape[1] == 2 and len(ep["anchor"]) == len(ep["states"])
        # the worker form gives the same episodes (module-level, picklable)
        job = (planner.arrays(), planner.config.as_dict(), maze, start, goal, [0], 1000)
        again = oe.rollout_batch(job)[0]
        first = oe.rollout(env, planner, start, goal, 0, 1000)
        assert again["states"].tobytes() == first["states"].tobytes()
    finally:
        env.close()
