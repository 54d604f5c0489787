"""The diffdrive backend (topogates.envs.diffdrive): a differential-drive robot of our own
MJCF in the OGBench mazes. The map onto OGBench units (against OGBench's own model), the
physics (wall stop, turning in place, straight driving, slip), the controller law,
determinism, the noisy-oracle D⁺ and D⁺ → carrier → gates end to end.

Only the OGBench comparison needs ``ogbench`` (skipped cleanly without it)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from topogates.envs import diffdrive as dd
from topogates.envs.ogbench_env import OGBenchGeometry
from topogates.envs.oracle import split_trajectories
from topogates.envs.pointmaze import TASKS

R, B = dd.ROBOT["wheel_radius"], dd.ROBOT["half_track"]


@pytest.fixture(scope="module")
def medium():
    return dd.make_env("medium")


@pytest.fixture(scope="module")
def dplus():
    """A small D⁺: medium task 1, 16 successes (shared by the D⁺ and end-to-end tests)."""
    return dd.generate(dd.DiffDriveOracleConfig(maze="medium", task=1, n_success=16, batch=8), workers=1)


def _tilt_deg(env) -> float:
    q = env.data.qpos[3:7]
    return math.degrees(math.acos(min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))))


def _chassis_wall_contacts(env) -> set:
    m, d = env.model, env.data
    ch = m.geom("chassis").id
    out = set()
    for c in d.contact[:d.ncon]:
        if ch in (c.geom1, c.geom2):
            out.add(m.geom(c.geom2 if c.geom1 == ch else c.geom1).name)
    return out


def _wall_boxes(model) -> dict:
    """{name: (pos, half-size)} of the ``block_i_j`` geoms of a MuJoCo model."""
    out = {}
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.startswith("block_"):
            out[name] = (model.geom_pos[g].copy(), model.geom_size[g].copy())
    return out


# ---------------------------------------------------------------- config and units
def test_config_records_the_backend_and_the_model():
    cfg = dd.DiffDriveOracleConfig(maze="medium", task=2)
    d = cfg.as_dict()
    assert d["backend"] == "diffdrive" and d["model"] == "diffdrive-medium" and d["horizon"] == 1001
    other = dd.DiffDriveOracleConfig(maze="large", task=2).as_dict()
    assert len(d["mjcf_sha256"]) == 16 and d["mjcf_sha256"] != other["mjcf_sha256"]
    assert dd.DiffDriveOracleConfig(maze="giant", task=1).steps == 2001
    assert dd.DiffDriveOracleConfig.from_dict(d).as_dict() == d
    assert (cfg.n_success, cfg.batch, cfg.max_attempts, cfg.action_noise) == (200, 40, 2000, 0.5)
    assert dd.UNITS.scale == 1.0 and dd.UNITS.env_success_radius == 1.0
    assert dd.CONTROL_DT == pytest.approx(0.1) and dd.V_MAX == pytest.approx(2.0)
    with pytest.raises(ValueError, match="backend"):
        dd.DiffDriveOracleConfig(maze="medium", task=1, backend="ogbench")
    with pytest.raises(ValueError, match="maze"):
        dd.DiffDriveOracleConfig(maze="teleport", task=1)
    with pytest.raises(ValueError, match="task"):
        dd.DiffDriveOracleConfig(maze="medium", task=6)
    with pytest.raises(ValueError, match="is not a free cell"):
        dd.make_env("medium").reset((0, 0), (6, 6), seed=0)


# ---------------------------------------------------------------- the map onto OGBench units
@pytest.mark.parametrize("maze", ["medium", "large", "giant"])
def test_walls_and_cells_equal_ogbench_own_model(maze):
    pytest.importorskip("ogbench")
    from topogates.envs import ogbench_env as oe
    ours = dd.make_env(maze)
    ref = oe.make_env(maze)
    try:
        u = ref.unwrapped
        assert ours.geometry.maze_map.tolist() == ref.geometry.maze_map.tolist()
        assert (ours.geometry.unit, ours.geometry.offset) == (ref.geometry.unit, ref.geometry.offset)
        for c in ours.geometry.free_cells().tolist():
            np.testing.assert_array_equal(ours.geometry.cell_center(c), u.ij_to_xy(c))
        a, b = _wall_boxes(ours.model), _wall_boxes(ref.model)
        assert set(a) == set(b) and len(a) == int(np.sum(ours.geometry.maze_map == 1))
        for name in a:
            np.testing.assert_allclose(a[name][0], b[name][0], rtol=0, atol=1e-6, err_msg=name)
            np.testing.assert_allclose(a[name][1], b[name][1], rtol=0, atol=1e-6, err_msg=name)
        assert ours.tasks == ref.tasks == TASKS[maze]
        assert tuple(dd.task_cells(maze, k) for k in range(1, 6)) == tuple(oe.task_cells(maze, k) for k in range(1, 6))
        assert dd.eval_horizon(maze) == oe.eval_horizon(maze)
        # control: the same comparison on the y-mirrored layout (the gymnasium-robotics
        # convention) must fail — the check discriminates the frame
        flipped = OGBenchGeometry(ours.geometry.maze_map[::-1].copy())
        mirrored = {f"block_{i}_{j}": flipped.cell_center((i, j))
                    for i, j in np.argwhere(flipped.maze_map == 1).tolist()}
        assert any(n not in b or not np.allclose(mirrored[n], b[n][0][:2]) for n in mirrored)
    finally:
        ref.close()


def test_every_free_cell_centre_is_contact_free_and_a_wall_face_is_not(medium):
    env, geom = medium, medium.geometry
    rng = np.random.default_rng(0)
    for c in geom.free_cells().tolist():
        env.set_pose(geom.cell_center(c), float(rng.uniform(-math.pi, math.pi)))
        assert _chassis_wall_contacts(env) == set(), c
    # control: the footprint reaches 0.65 — centred 0.6 from the face of wall (1, 3) it touches
    env.set_pose((6.0 - 0.6, 0.0), 0.0)
    assert _chassis_wall_contacts(env) == {"block_1_3"}


# ---------------------------------------------------------------- physics
def test_driving_into_a_wall_stops_at_the_wall(medium):
    env = medium
    env.goal = np.array([1e3, 1e3])
    env.set_pose((0.0, 0.0), 0.0)                 # cell (1, 1), facing +x; (1, 3) is a wall
    xs, tilt = [], 0.0
    for _ in range(60):                           # 6 s at full wheel speed
        obs, _ = env.step((12.0, 12.0))
        xs.append(obs[0])
        tilt = max(tilt, _tilt_deg(env))
    face = 6.0 - dd.ROBOT["chassis_radius"]       # wall face x = 8 − 2, minus the footprint
    assert xs[20] > 3.0                           # it did drive (≥ 3 units in 2.1 s)
    assert abs(xs[-1] - face) < 0.02 and max(xs) < face + 0.02
    assert abs(xs[-1] - xs[-20]) < 1e-3           # stopped, not creeping through
    assert "block_1_3" in _chassis_wall_contacts(env)
    assert abs(obs[1]) < 1e-6 and abs(obs[2]) < 1e-3 and tilt < 5.0
    assert np.all(np.abs(env.data.qvel[6:8]) < 0.5)   # torque-limited wheels stall


def test_a_corner_collision_deflects_the_robot(medium):
    env = medium
    env.goal = np.array([1e3, 1e3])
    corner = np.array([6.0, 6.0])                 # convex corner of wall (2, 3), free (2, 2)/(3, 2)/(3, 3)
    env.set_pose((4.0, 4.3), math.pi / 4)         # aimed just left of the corner, equal wheels
    dmin, hit = np.inf, set()
    for _ in range(40):
        obs, _ = env.step((8.0, 8.0))
        dmin = min(dmin, float(np.linalg.norm(obs[:2] - corner)))
        hit |= _chassis_wall_contacts(env)
    assert hit == {"block_2_3"}
    assert dmin > dd.ROBOT["chassis_radius"] - 0.02          # the footprint never passes the corner
    assert abs(obs[0] - (6.0 - dd.ROBOT["chassis_radius"])) < 0.02 and obs[1] < 6.0   # pinned on the face
    assert math.pi / 4 - obs[2] > 0.1             # the contact turned it (equal wheel commands)


def test_turning_in_place_changes_heading_without_displacement(medium):
    env = medium
    env.goal = np.array([1e3, 1e3])
    for sign in (1.0, -1.0):
        env.set_pose((0.0, 0.0), 0.0)
        heading, prev = 0.0, 0.0
        for _ in range(20):                                       # 2 s
            obs, _ = env.step((-5.0 * sign, 5.0 * sign))
            heading += (obs[2] - prev + math.pi) % (2 * math.pi) - math.pi
            prev = obs[2]
        assert sign * heading > 3.0                               # > 3 rad turned, in the commanded sense
        # ~ zero displacement: the axle midpoint circles the spin centre, which lies between
        # the axle and the centre of mass (0.12 ahead), within 0.2 units — against ≈ 2.5
        # units that the same wheel speed covers driving straight in 2 s
        assert math.hypot(obs[0], obs[1]) < 0.2
        assert abs(obs[3]) < 0.3 and sign * obs[4] > 1.5
        # real contact physics, not the kinematic model: the wheels' width scrubs, so the
        # yaw rate stays below the no-slip rate R (φ̇_r − φ̇_l) / 2B = 3 rad/s
        assert sign * obs[4] < 0.97 * R * 10.0 / (2 * B)


def test_equal_wheel_commands_drive_straight(medium):
    env = medium
    env.goal = np.array([1e3, 1e3])
    h0 = 0.25
    env.set_pose((0.0, 0.0), h0)
    for _ in range(20):                                           # 2 s at 5 rad/s
        obs, _ = env.step((5.0, 5.0))
    along = obs[0] * math.cos(h0) + obs[1] * math.sin(h0)
    across = -obs[0] * math.sin(h0) + obs[1] * math.cos(h0)
    assert 2.2 < along < 2.6 and abs(across) < 1e-6 and abs(obs[2] - h0) < 1e-6
    assert obs[3] == pytest.approx(R * 5.0, rel=0.02) and abs(obs[4]) < 1e-6
    # control: unequal commands curve
    env.set_pose((0.0, 0.0), h0)
    for _ in range(10):
        obs, _ = env.step((3.0, 5.0))
    assert obs[2] - h0 > 0.1


def test_wheels_slip_on_a_low_friction_floor():
    env = dd.make_env("medium")
    env.goal = np.array([1e3, 1e3])
    m = env.model
    for name in ("floor", "wheel_l", "wheel_r"):                  # contact friction = max of the pair
        m.geom_friction[m.geom(name).id, 0] = 0.02
    env.set_pose((0.0, 0.0), 0.0)
    for _ in range(5):
        obs, _ = env.step((10.0, 10.0))
    rim = R * float(np.mean(env.data.qvel[6:8]))
    assert rim - obs[3] > 1.0 and obs[0] < 0.3                    # wheels spin, the chassis barely moves


def test_robot_stays_level_under_bang_bang_wheel_commands(medium):
    env = medium
    env.goal = np.array([1e3, 1e3])
    env.set_pose((0.0, 0.0), 0.0)
    rng = np.random.default_rng(3)
    tilt = 0.0
    for _ in range(300):
        obs, _ = env.step(rng.choice([-12.0, 12.0], size=2))
        tilt = max(tilt, _tilt_deg(env))
        cell = env.geometry.cell_of(obs[:2])
        assert env.geometry.maze_map[cell[0], cell[1]] == 0
    assert tilt < 5.0


# ---------------------------------------------------------------- controller
def test_velocity_command_law():
    obs = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    left, right = dd.velocity_command(obs, (2.0, 0.0))            # aligned: straight, v = ‖w‖
    assert left == right == pytest.approx(2.0 / R)
    left, right = dd.velocity_command(obs, (-2.0, 0.1))           # behind, to the left: turn in place
    assert left == pytest.approx(-right) and right > 0
    left, right = dd.velocity_command(obs, (0.0, -2.0))           # 90° right: v = 0, clockwise
    assert left == pytest.approx(-right) and left > 0
    w = (2.0 * math.cos(0.3), 2.0 * math.sin(0.3))                # small error: forward + left turn
    left, right = dd.velocity_command(obs, w)
    v, om = 0.5 * R * (left + right), R * (right - left) / (2 * B)
    assert v == pytest.approx(2.0 * math.cos(0.3)) and om == pytest.approx(dd.K_TURN * 0.3)
    # saturation scales both wheels: the curvature ω / v is kept
    fast = dd.velocity_command(obs, (10 * w[0], 10 * w[1]))
    lim = dd.ROBOT["wheel_speed_limit"]
    assert max(abs(fast[0]), abs(fast[1])) == pytest.approx(lim)
    v, om = 20.0 * math.cos(0.3), dd.K_TURN * 0.3
    assert fast[0] / fast[1] == pytest.approx((v - B * om) / (v + B * om))
    # heading wrap: a target at +179° from a robot at −179° is a small right turn
    left, right = dd.velocity_command(np.array([0, 0, math.radians(-179), 0, 0]),
                                      (math.cos(math.radians(179)), math.sin(math.radians(179))))
    assert left > right > 0


def test_waypoint_command_reaches_a_target_behind_the_robot(medium):
    env = medium
    env.goal = np.array([1e3, 1e3])
    obs = env.set_pose((0.0, 0.0), math.pi)        # facing away from the target
    target = np.array([3.0, 0.5])
    dist = []
    for _ in range(80):
        obs, _ = env.step(dd.waypoint_command(obs, target))
        dist.append(float(np.linalg.norm(obs[:2] - target)))
    first = int(np.argmax(np.array(dist) < 0.2))
    assert dist[first] < 0.2 and first < 40 and max(dist[first:]) < 0.25   # arrives, then hovers


# ---------------------------------------------------------------- determinism
def test_same_seed_is_bit_identical_and_seeds_differ(medium):
    cfg = dd.DiffDriveOracleConfig(maze="medium", task=3, horizon=60)
    before = np.random.get_state()
    a = dd.oracle_episode(medium, cfg, 0)
    dd.oracle_episode(medium, cfg, 5)                 # an episode in between leaves no state
    b = dd.oracle_episode(medium, cfg, 0)
    c = dd.oracle_episode(dd.make_env("medium"), cfg, 0)
    after = np.random.get_state()
    assert all(np.array_equal(x, y) for x, y in zip(before[1:3], after[1:3]))   # no global RNG
    for k in ("states", "obs", "goal", "start"):
        assert a[k].tobytes() == b[k].tobytes() == c[k].tobytes(), k
    d = dd.oracle_episode(medium, cfg, 1)
    e = dd.oracle_episode(medium, dd.DiffDriveOracleConfig(maze="medium", task=3, horizon=60, seed=1), 0)
    assert not np.array_equal(a["start"], d["start"]) and not np.array_equal(a["obs"][5:], d["obs"][5:])
    assert not np.array_equal(a["obs"], e["obs"])


# ---------------------------------------------------------------- D⁺
def test_dplus_ends_at_the_goal_stays_in_free_cells_and_reports_success(dplus, record_property):
    d = dplus
    assert set(d) == {"states", "obs", "lengths", "episode", "goal", "start", "detour", "attempts",
                      "failures", "env_steps"}
    assert d["states"].shape[1] == 2 and d["obs"].shape[1] == 5 and len(d["lengths"]) == 16
    np.testing.assert_array_equal(d["states"], d["obs"][:, :2])
    geom = OGBenchGeometry.of("medium")
    gc = geom.cell_center(TASKS["medium"][0][1])
    for tr, goal in zip(split_trajectories(d["states"], d["lengths"]), d["goal"]):
        dist = np.linalg.norm(tr - goal, axis=1)
        assert dist[-1] <= 1.0 and np.all(dist[:-1] > 1.0)      # truncated at first arrival
        assert np.all(np.abs(goal - gc) <= 1.0)
    cells = geom.cell_of(d["states"])
    assert np.all(geom.maze_map[cells[:, 0], cells[:, 1]] == 0)  # never inside a wall cell
    frac = dd.success_fraction(d)
    record_property("diffdrive_medium_t1_success_fraction", frac)
    print(f"diffdrive medium task 1: oracle success fraction {frac:.3f} "
          f"({int(d['attempts'][0]) - int(d['failures'][0])}/{int(d['attempts'][0])})")
    assert 0.0 < frac <= 1.0 and d["attempts"][0] >= 16


def test_episodes_that_never_arrive_are_counted_not_kept():
    # a horizon below the typical arrival time (≈ 220 steps on medium task 1): timeouts occur
    cfg = dd.DiffDriveOracleConfig(maze="medium", task=1, n_success=2, batch=4, horizon=220)
    d = dd.generate(cfg, workers=1)
    assert d["failures"][0] > 0 and d["attempts"][0] - d["failures"][0] >= 2 == len(d["lengths"])
    assert dd.success_fraction(d) < 1.0 and np.all(d["lengths"] <= 221)
    for tr, goal in zip(split_trajectories(d["states"], d["lengths"]), d["goal"]):
        assert np.linalg.norm(tr[-1] - goal) <= 1.0
    with pytest.raises(ValueError, match="max_attempts: 3 episodes gave only 0 of 1"):
        dd.generate(dd.DiffDriveOracleConfig(maze="medium", task=1, n_success=1, batch=3,
                                             max_attempts=3, horizon=20), workers=1)


def test_dplus_is_worker_independent():
    cfg = dd.DiffDriveOracleConfig(maze="medium", task=3, n_success=2, batch=1)
    one, two = dd.generate(cfg, workers=1), dd.generate(cfg, workers=2)
    for k in one:
        assert one[k].tobytes() == two[k].tobytes(), k


def test_end_to_end_dplus_carrier_gates(dplus):
    import topogates
    trajs = split_trajectories(dplus["states"], dplus["lengths"])
    carrier = topogates.build_carrier(trajs)
    readout = topogates.discover_gates(carrier)
    for g in readout.gates:
        assert np.isfinite(g.radius_lo) and np.isfinite(g.radius_hi) and g.radius_hi > g.radius_lo
    assert np.all(np.isfinite(readout.edges))
