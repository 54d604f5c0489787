"""The PointMaze environment layer: layouts, exact wall geometry, the private XML
directory, resets, determinism, the unit conversion and the OGBench-style oracle."""
from __future__ import annotations

import glob
import os
import tempfile

import networkx as nx
import numpy as np
import pytest

from topogates.envs.oracle import OracleConfig, generate, split_trajectories
from topogates.envs.pointmaze import (MAZES, PD_GAINS, TASKS, UNITS, MazeGeometry, episode_seed,
                                      make_env, pd_action, run_jobs, task_cells)

GIANT_FROM_ISSUE = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], [1, 0, 1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1],
    [1, 0, 1, 0, 1, 1, 0, 1, 0, 1, 0, 0, 1, 1, 0, 1], [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1], [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1],
    [1, 1, 1, 0, 1, 0, 1, 0, 0, 1, 0, 1, 0, 1, 1, 1], [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1], [1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1],
    [1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1], [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]]


# ---------------------------------------------------------------- layouts and tasks
def test_layouts_match_gymnasium_robotics_and_the_issue():
    from gymnasium_robotics.envs.maze.maps import LARGE_MAZE, MEDIUM_MAZE
    assert [list(r) for r in MAZES["medium"]] == MEDIUM_MAZE
    assert [list(r) for r in MAZES["large"]] == LARGE_MAZE
    assert [list(r) for r in MAZES["giant"]] == GIANT_FROM_ISSUE
    assert np.asarray(MAZES["giant"]).shape == (12, 16)


@pytest.mark.parametrize("maze", sorted(TASKS))
def test_every_task_is_a_pair_of_connected_free_cells(maze):
    g = MazeGeometry.of(maze)
    for k in range(1, 6):
        s, t = task_cells(maze, k)
        assert g.is_free_cell(s) and g.is_free_cell(t) and s != t
        assert np.isfinite(g.cell_distances(t)[s])


def test_task_and_maze_validation():
    with pytest.raises(ValueError, match="maze"):
        task_cells("huge", 1)
    with pytest.raises(ValueError, match="task"):
        task_cells("medium", 6)
    with pytest.raises(ValueError, match="maze"):
        MazeGeometry.of([[1, 2], [0, 1]])


# ---------------------------------------------------------------- geometry (ground truth)
def test_cell_coordinates_follow_gymnasium_robotics():
    from gymnasium_robotics.envs.maze.maze_v4 import Maze
    g = MazeGeometry.of("large")
    ref = Maze([list(r) for r in MAZES["large"]], 1.0, 0.4)
    for cell in [(1, 1), (7, 10), (3, 8), (5, 4)]:
        np.testing.assert_allclose(g.cell_center(cell), ref.cell_rowcol_to_xy(np.array(cell)))
        assert tuple(g.cell_of(g.cell_center(cell))) == cell
        assert tuple(ref.cell_xy_to_rowcol(g.cell_center(cell))) == cell


def _dense(g, p, q, step=1e-3):
    out = []
    for a, b in zip(p, q):
        t = np.linspace(0, 1, int(np.linalg.norm(b - a) / step) + 2)
        c = g.cell_of(a + t[:, None] * (b - a))
        out.append(bool(np.any(g.maze_map[c[:, 0], c[:, 1]] == 1)))
    return np.array(out)


@pytest.mark.parametrize("maze", ["medium", "giant"])
def test_segment_crossing_against_dense_sampling(maze):
    g = MazeGeometry.of(maze)
    rng = np.random.default_rng(3)
    H, W = g.shape
    p = rng.uniform([-W / 2, -H / 2], [W / 2, H / 2], size=(400, 2))
    q = p + rng.normal(0, 0.8, size=p.shape)
    ours = g.segment_crosses_wall(p, q)
    np.testing.assert_array_equal(ours, _dense(g, p, q))
    assert 0.1 < ours.mean() < 0.95


def test_distance_to_wall_against_brute_force():
    g = MazeGeometry.of("large")
    rng = np.random.default_rng(5)
    p = rng.uniform([-6, -4.5], [6, 4.5], size=(2000, 2))
    w = g.walls
    dx = np.maximum(np.maximum(w[None, :, 0] - p[:, None, 0], 0), p[:, None, 0] - w[None, :, 2])
    dy = np.maximum(np.maximum(w[None, :, 1] - p[:, None, 1], 0), p[:, None, 1] - w[None, :, 3])
    np.testing.assert_allclose(g.distance_to_wall(p), np.sqrt(dx ** 2 + dy ** 2).min(1), atol=1e-12)


def test_cell_distances_is_bfs_against_networkx():
    g = MazeGeometry.of("giant")
    G = nx.grid_2d_graph(*g.shape)
    G.remove_nodes_from([tuple(c) for c in np.argwhere(g.maze_map == 1)])
    goal = (10, 14)
    ref = nx.single_source_shortest_path_length(G, goal)
    d = g.cell_distances(goal)
    for cell, hops in ref.items():
        assert d[cell] == hops
    assert np.isinf(d[0, 0])
    with pytest.raises(ValueError, match="goal_cell"):
        g.cell_distances((0, 0))


# ---------------------------------------------------------------- units
def test_units_convert_every_paper_constant_by_one_quarter():
    assert UNITS.scale == 0.25
    assert (UNITS.lookahead, UNITS.delta_tol, UNITS.omega, UNITS.gate_radius) == (0.5, 0.0125, 0.25, 0.375)
    assert UNITS.ogbench_success_radius == 0.25 and UNITS.env_success_radius == 0.45
    assert UNITS.stall_displacement == pytest.approx(0.075)


def test_pd_gains_are_the_critically_damped_law_of_the_model():
    import mujoco  # noqa: F401 - the model is needed for the mass
    env = make_env("medium")
    m = env.model
    accel = m.actuator_gear[0, 0] / m.body_mass[1]
    env.close()
    kp, kd = PD_GAINS
    assert kp * accel == pytest.approx(100.0) and kd * accel == pytest.approx(20.0)   # ω_n = 10, ζ = 1
    a = pd_action(np.zeros(2), np.zeros(2), np.array([10.0, 0.0]))
    assert np.linalg.norm(a) == pytest.approx(1.0)     # saturated: a unit direction
    small = pd_action(np.zeros(2), np.zeros(2), np.array([0.01, 0.0]))
    assert small[0] == pytest.approx(kp * 0.01)


# ---------------------------------------------------------------- environment
def test_env_uses_a_private_xml_directory_and_cleans_it_up():
    before = set(glob.glob(os.path.join(tempfile.gettempdir(), "ant_maze*.xml")))
    env = make_env("medium")
    after = set(glob.glob(os.path.join(tempfile.gettempdir(), "ant_maze*.xml")))
    assert after == before                                   # nothing in the shared temp dir
    assert "topogates-pointmaze-" in env.xml_path
    assert not os.path.exists(os.path.dirname(env.xml_path))  # private dir removed
    assert tempfile.tempdir is None or "topogates-pointmaze-" not in str(tempfile.tempdir)
    env.close()


def test_reset_noise_observation_layout_and_success_radius():
    env = make_env("medium")
    g = env.geometry
    s, t = task_cells("medium", 1)
    for seed in range(5):
        obs, goal = env.reset(s, t, seed=seed)
        assert obs.shape == (4,) and np.all(obs[2:] == 0)
        assert np.all(np.abs(obs[:2] - g.cell_center(s)) <= 0.25 + 1e-12)
        assert np.all(np.abs(goal - g.cell_center(t)) <= 0.25 + 1e-12)
    # the success flag is ‖xy − goal‖ ≤ 0.45
    obs, goal = env.reset((5, 3), (4, 4), seed=0)
    hit = False
    for _ in range(400):
        obs, ok = env.step(pd_action(obs[:2], obs[2:], goal))
        d = np.linalg.norm(obs[:2] - goal)
        assert ok == (d <= 0.45)
        if ok:
            hit = True
            break
    assert hit
    with pytest.raises(ValueError, match="start_cell"):
        env.reset((0, 0), t, seed=0)
    env.close()


def test_episode_is_a_function_of_its_seed_only():
    env = make_env("medium")
    s, t = task_cells("medium", 3)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(60, 2))

    def run():
        obs, _ = env.reset(s, t, seed=123)
        return np.array([env.step(a)[0] for a in acts])
    first = run()
    env.reset(s, t, seed=7)
    for a in acts[::-1]:
        env.step(a)                       # unrelated history in between
    np.testing.assert_array_equal(first, run())
    other = make_env("medium")            # a second instance
    obs, _ = other.reset(s, t, seed=123)
    np.testing.assert_array_equal(first, np.array([other.step(a)[0] for a in acts]))
    env.close()
    other.close()


def test_episode_seed_is_stable_and_key_dependent():
    assert episode_seed("eval", 0, "medium", 1, 0) == episode_seed("eval", 0, "medium", 1, 0)
    assert episode_seed("eval", 0, "medium", 1, 0) != episode_seed("eval", 0, "medium", 1, 1)
    assert episode_seed("eval", 0, "medium", 1, 0) != episode_seed("oracle", 0, "medium", 1, 0)


def _square(x):
    return x * x


def test_run_jobs_order_and_validation():
    assert run_jobs(_square, [3, 1, 2], workers=1) == [9, 1, 4]
    with pytest.raises(ValueError, match="workers"):
        run_jobs(_square, [1], workers=0)


# ---------------------------------------------------------------- oracle data
def test_oracle_config_validation():
    with pytest.raises(ValueError, match="task"):
        OracleConfig(maze="medium", task=9)
    with pytest.raises(ValueError, match="n_success"):
        OracleConfig(maze="medium", task=1, n_success=0)
    with pytest.raises(ValueError, match="detour_prob"):
        OracleConfig(maze="medium", task=1, detour_prob=2.0)


def test_oracle_truncates_at_first_arrival_and_is_worker_count_independent():
    cfg = OracleConfig(maze="medium", task=3, n_success=4, batch=3)
    one = generate(cfg, workers=1)
    two = generate(cfg, workers=2)            # spawn pool: same arrays
    for k in one:
        np.testing.assert_array_equal(one[k], two[k])
    trajs = split_trajectories(one["states"], one["lengths"])
    assert len(trajs) == 4 and one["attempts"][0] == 6      # two batches of 3
    for tr, goal in zip(trajs, one["goal"]):
        d = np.linalg.norm(tr[:, :2] - goal, axis=1)
        assert d[-1] <= 0.45 and np.all(d[:-1] > 0.45)        # D⁺: truncated at first arrival
    g = MazeGeometry.of("medium")
    assert np.all(g.distance_to_wall(one["states"][:, :2]) >= 0.1 - 2e-3)   # the ball's radius
    with pytest.raises(ValueError, match="lengths"):
        split_trajectories(one["states"], one["lengths"][:-1])


def test_oracle_covers_both_routes_of_a_multi_route_task():
    """Medium task 2 (6,1)→(1,6): two equally short routes to (3,4), via (3,2) or via (6,3)."""
    cfg = OracleConfig(maze="medium", task=2, n_success=16, batch=8)
    d = generate(cfg, workers=1)
    g = MazeGeometry.of("medium")
    visited = [set(map(tuple, g.cell_of(t[:, :2]).tolist())) for t in split_trajectories(d["states"], d["lengths"])]
    via_left = sum(1 for v in visited if (3, 2) in v)      # the western corridor
    via_south = sum(1 for v in visited if (6, 3) in v)     # the southern corridor
    assert via_left > 0 and via_south > 0


@pytest.mark.parametrize("maze,task,seed", [("medium", 1, 3), ("large", 3, 0), ("giant", 2, 7)])
def test_lean_step_is_the_environments_step_bit_for_bit(maze, task, seed):
    """``PointMaze.step`` (issue 17: the MuJoCo calls of ``PointMazeEnv.step`` without its
    unread layers) against the environment's own ``env.step`` on two instances reset alike:
    every observation byte and success flag equal over random, saturating (|a| up to 3, so
    the action clip and the velocity clip both bind) and zero actions, to the goal and beyond."""
    a_env, b_env = make_env(maze), make_env(maze)
    try:
        s, g = task_cells(maze, task)
        oa, ga = a_env.reset(s, g, seed)
        ob, gb = b_env.reset(s, g, seed)
        assert oa.tobytes() == ob.tobytes() and ga.tobytes() == gb.tobytes()
        rng = np.random.default_rng(seed)
        acts = rng.uniform(-3.0, 3.0, (1500, 2))
        acts[::50] = 0.0
        for a in acts:
            x, sx = a_env.step(a)
            y, sy = b_env.step_reference(a)
            assert x.tobytes() == y.tobytes() and sx == sy
        assert a_env.data.qpos.tobytes() == b_env.data.qpos.tobytes()
        with pytest.raises(ValueError, match="action"):
            a_env.step(np.zeros(3))
    finally:
        a_env.close()
        b_env.close()
