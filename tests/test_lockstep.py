"""topogates.envs.lockstep: N PointMaze episodes stepped in lockstep give the environment's
trajectories bit for bit — against ``gymnasium.make``'s own environment, and against the
per-episode reference of each caller (the OGBench-style oracle, the pure planner)."""
from __future__ import annotations

import numpy as np
import pytest

from topogates.carrier import build_carrier
from topogates.envs.lockstep import PointMazeBatch, cells_of, next_cells, pd_actions
from topogates.envs.oracle import OracleConfig, generate, oracle_batch, oracle_episode, split_trajectories
from topogates.envs.pointmaze import (MAZES, episode_seed, make_env, pd_action, task_cells,
                                      _point_maze_module)
from topogates.planner import Planner, PlannerConfig, rollout, rollout_lockstep

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _same_episode(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        va, vb = np.asarray(a[k]), np.asarray(b[k])
        assert va.dtype == vb.dtype and va.shape == vb.shape, k
        assert np.array_equal(va, vb), k


def _step_all(batch, obs, acts):
    """Every row of ``batch`` stepped through ``acts`` (rows, T, 2): the (rows, T + 1, ·)
    observations, the (rows, T) success flags, and the contacts summed over all steps."""
    rows = np.arange(acts.shape[0])
    got, got_s, contacts = [obs], [], 0
    for t in range(acts.shape[1]):
        X, done = batch.step(rows, acts[:, t])
        contacts += sum(d.ncon for d in batch.data)
        got.append(X)
        got_s.append(done)
    return np.stack(got, 1), np.stack(got_s, 1), contacts


def _gym_env(maze: str, tmp_path, monkeypatch):
    import tempfile
    import gymnasium as gym
    _point_maze_module()          # registers the PointMaze environments
    # gymnasium-robotics writes its maze XML into the temp directory under a time-stamped
    # name shared by every process: a private directory for this test (cf. make_env)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return gym.make("PointMaze_UMaze-v3", maze_map=[list(r) for r in MAZES[maze]],
                    continuing_task=False, reward_type="sparse").unwrapped


@pytest.mark.parametrize("maze", ["medium", "giant"])
def test_batch_equals_gymnasium_make_bit_for_bit_on_wall_hitting_episodes(maze, tmp_path, monkeypatch):
    """Saturating actions with a drift run the ball into walls (contacts) and past the
    velocity clip; every row of every step equals ``gymnasium.make``'s env.step."""
    genv = _gym_env(maze, tmp_path, monkeypatch)
    ours = make_env(maze)
    s, g = task_cells(maze, 1)
    seeds = [3, 11, 12345]
    rng = np.random.default_rng(0)
    acts = np.clip(rng.standard_normal((len(seeds), 600, 2)) * 2 + [0.4, -0.3], -1.5, 1.5)
    batch = PointMazeBatch(ours)
    obs, goal = batch.reset(s, g, seeds)
    ref = []
    for k, seed in enumerate(seeds):
        o, _ = genv.reset(seed=seed, options={"reset_cell": np.asarray(s), "goal_cell": np.asarray(g)})
        traj, succ = [o["observation"].copy()], []
        for a in acts[k]:
            o, _, _, _, info = genv.step(a)
            traj.append(o["observation"].copy())
            succ.append(bool(info["success"]))
        ref.append((np.asarray(traj), np.asarray(succ), o["desired_goal"].copy()))
    got, got_s, contacts = _step_all(batch, obs, acts)
    for k in range(len(seeds)):
        assert np.array_equal(got[k], ref[k][0]), f"seed {seeds[k]}: trajectories differ"
        assert np.array_equal(got_s[k], ref[k][1])
        assert np.array_equal(goal[k], ref[k][2])
    assert contacts > 0, "the test should hit walls"
    # a speed above 5 after a step is clipped at the next one: the velocity clip is exercised
    assert np.abs(got[:, :-1, 2:]).max() > 5.0, "the test should exercise the velocity clip"
    genv.close()
    ours.close()


def test_a_later_reset_of_the_template_does_not_touch_the_episodes():
    env = make_env("medium")
    s, g = task_cells("medium", 2)
    b = PointMazeBatch(env)
    obs, _ = b.reset(s, g, [1, 2])
    env.reset(s, g, seed=99)
    env.step(np.array([1.0, 1.0]))
    one = PointMazeBatch(env)
    o1, _ = one.reset(s, g, [2])
    a = np.array([[0.3, -0.2]])
    assert np.array_equal(b.step(np.array([1]), a)[0], one.step(np.array([0]), a)[0])
    with pytest.raises(ValueError, match="actions"):
        b.step(np.array([0, 1]), a)


@pytest.mark.parametrize("maze, task", [("medium", 2), ("large", 4), ("giant", 3)])
def test_oracle_batch_equals_the_per_episode_oracle(maze, task):
    """Detours on (detour_prob 0.5), timeouts included (a short horizon on giant)."""
    cfg = OracleConfig(maze, task, detour_prob=0.5, horizon=300 if maze == "giant" else 0)
    env = make_env(maze)
    idx = list(range(5, 25))
    ref = [oracle_episode(env, env.geometry, cfg, i) for i in idx]
    new = oracle_batch(env, env.geometry, cfg, idx)
    assert len(new) == len(ref)
    for a, b in zip(ref, new):
        _same_episode(a, b)
    assert any(e["detour"] for e in ref)
    if maze == "giant":
        assert not all(e["success"] for e in ref)
    assert oracle_batch(env, env.geometry, cfg, []) == []


def test_a_wrong_lockstep_controller_is_caught(monkeypatch):
    """A deliberately wrong vectorised controller (the PD command always normalised, the
    damped branch lost) gives other trajectories: the equality above can fail."""
    import topogates.envs.lockstep as L
    cfg = OracleConfig("medium", 1)
    env = make_env("medium")
    ref = [oracle_episode(env, env.geometry, cfg, i) for i in range(3)]

    def always_unit(xy, vel, target, gains):
        u = gains[0] * (target - xy) - gains[1] * vel
        return u / np.hypot(u[:, 0], u[:, 1])[:, None]
    monkeypatch.setattr(L, "pd_actions", always_unit)
    bad = oracle_batch(env, env.geometry, cfg, range(3))
    assert not all(np.array_equal(a["states"], b["states"]) for a, b in zip(ref, bad))


@pytest.fixture(scope="module")
def tiny_dplus():
    return generate(OracleConfig(maze="medium", task=3, n_success=24, batch=12), workers=1)


@pytest.fixture(scope="module")
def tiny_planners(tiny_dplus):
    d = tiny_dplus
    trajs = split_trajectories(d["states"], d["lengths"])
    out = {}
    for name, dims in (("position", (0, 1)), ("state", (0, 1, 2, 3))):
        c = build_carrier([t[:, list(dims)] for t in trajs])
        out[name] = Planner.from_carrier(c, PlannerConfig(state_dims=dims))
    return out


@pytest.mark.parametrize("name", ["position", "state"])
def test_planner_lockstep_equals_per_episode_rollouts(tiny_planners, name):
    """Both conditions of T5.success (the state planner stalls: timeouts and successes
    mixed in one batch)."""
    pl = tiny_planners[name]
    env = make_env("medium")
    s, g = task_cells("medium", 3)
    seeds = [episode_seed("eval", 0, "medium", 3, i) for i in range(8)]
    ref = [rollout(env, pl, s, g, sd, 300) for sd in seeds]
    new = rollout_lockstep(env, pl, s, g, seeds, 300)
    for a, b in zip(ref, new):
        _same_episode(a, b)
    assert rollout_lockstep(env, pl, s, g, [], 10) == []
    z = rollout_lockstep(env, pl, s, g, seeds[:1], 0)[0]
    _same_episode(z, rollout(env, pl, s, g, seeds[0], 0))
    with pytest.raises(ValueError, match="horizon"):
        rollout_lockstep(env, pl, s, g, seeds, -1)


def _random_policy_state(seed: int, hidden: int = 32) -> dict:
    """A GCBC state dict (the layout of executor._mlp: 8 → hidden → hidden → 2) with random
    weights: the rollouts need a policy, not a trained one."""
    rng = np.random.default_rng(seed)
    dims = [(hidden, 8), (hidden, hidden), (2, hidden)]
    st = {}
    for i, (o, k) in zip((0, 2, 4), dims):
        st[f"{i}.weight"] = rng.normal(scale=1.0 / np.sqrt(k), size=(o, k))
        st[f"{i}.bias"] = rng.normal(scale=0.1, size=o)
    return st


@pytest.mark.parametrize("rule", ["off", "loose", "tight", "synth", "retarget", "stand"])
def test_rule_rollouts_in_lockstep_equal_the_per_episode_rollouts(tiny_planners, tiny_dplus, rule):
    """T6's GCBC rule rollouts (executor.rule_rollout_lockstep, used by rule_rollout_batch)
    against executor.rule_rollout, episode by episode: success, steps and fallbacks, for every
    rule, under two policies: a GCBCPolicy with random weights (the class T6 runs; it
    reaches no goal) and a PD controller toward the drawn frame's position (it does, in
    108–129 steps: with a horizon of 118, successes at different steps and timeouts mix in
    one batch)."""
    from topogates.executor import GCBCPolicy, rule_rollout, rule_rollout_lockstep
    from topogates.frames import FramePool, RuleConfig
    pl = tiny_planners["position"]
    pool = FramePool(tiny_dplus["states"], tiny_dplus["lengths"])
    gains = pl.config.gains
    env = make_env("medium")
    s, g = task_cells("medium", 3)
    seeds = [episode_seed("t6_rules", 0, "medium", 3, e) for e in range(6)]
    cfg = RuleConfig()
    for policy, horizon in ((GCBCPolicy(_random_policy_state(1)), 250),
                            (lambda o, w: pd_action(o[:2], o[2:], w[:2], gains), 118)):
        ref = [rule_rollout(env, pl, policy, pool, rule, cfg, s, g, sd, horizon) for sd in seeds]
        new = rule_rollout_lockstep(env, pl, policy, pool, rule, cfg, s, g, seeds, horizon)
        assert new == ref
    assert {e["success"] for e in ref} == {True, False}, "successes and timeouts in one batch"
    assert rule_rollout_lockstep(env, pl, policy, pool, rule, cfg, s, g, [], 10) == []
    assert rule_rollout_lockstep(env, pl, policy, pool, rule, cfg, s, g, seeds[:2], 0) == \
        [rule_rollout(env, pl, policy, pool, rule, cfg, s, g, sd, 0) for sd in seeds[:2]]


def test_rule_rollouts_in_lockstep_differ_with_another_policy(tiny_planners, tiny_dplus):
    """The comparison above can fail: a policy with other weights changes the episodes."""
    from topogates.executor import GCBCPolicy, rule_rollout_lockstep
    from topogates.frames import FramePool, RuleConfig
    pl = tiny_planners["position"]
    pool = FramePool(tiny_dplus["states"], tiny_dplus["lengths"])
    env = make_env("medium")
    s, g = task_cells("medium", 3)
    seeds = [episode_seed("t6_rules", 0, "medium", 3, e) for e in range(6)]
    a = rule_rollout_lockstep(env, pl, GCBCPolicy(_random_policy_state(1)), pool, "tight", RuleConfig(), s, g, seeds, 250)
    b = rule_rollout_lockstep(env, pl, GCBCPolicy(_random_policy_state(2)), pool, "tight", RuleConfig(), s, g, seeds, 250)
    assert a != b


def test_vectorised_controller_rows_equal_the_scalar_code():
    rng = np.random.default_rng(7)
    xy, v, tgt = rng.normal(0, 3, (500, 2)), rng.normal(0, 2, (500, 2)), rng.normal(0, 3, (500, 2))
    tgt[:50] = xy[:50] + 1e-3 * rng.standard_normal((50, 2))        # ‖u‖ < 1: the damped branch
    u = pd_actions(xy, v, tgt, (10.0, 1.0))
    for k in range(500):
        assert np.array_equal(u[k], pd_action(xy[k], v[k], tgt[k], (10.0, 1.0)))
    env = make_env("large")
    geom = env.geometry
    p = rng.uniform(-7, 7, (400, 2))
    ci, cj = cells_of(geom, p)
    assert np.array_equal(np.stack([ci, cj], 1), geom.cell_of(p))
    free = geom.free_cells()
    dist = geom.cell_distances(tuple(free[3]))
    bi, bj = next_cells(geom, free[:, 0], free[:, 1], np.broadcast_to(dist, (len(free),) + dist.shape))
    assert [tuple(c) for c in np.stack([bi, bj], 1).tolist()] == \
        [geom.next_cell(c, dist) for c in free.tolist()]


@pytest.mark.parametrize("maze", ["medium", "giant"])
def test_next_cell_table_equals_the_scalar_next_cell_at_every_cell(maze):
    """The oracle's lookup table against the scalar ``MazeGeometry.next_cell`` it replaces
    (and :func:`next_cells`, its per-row form): every cell (walls too, where the fields are
    inf), fields with random costs, a goal's own field (ties of equal neighbours) and a field
    with a nan entry, leading dims (n, legs)."""
    from topogates.envs.lockstep import next_cell_table
    geom = make_env(maze).geometry
    H, W = geom.shape
    rng = np.random.default_rng(3)
    free = geom.free_cells()
    fields = np.stack([np.stack([geom.cell_distances(tuple(free[rng.integers(len(free))]),
                                                     np.exp(0.3 * rng.standard_normal((H, W)))),
                                 geom.cell_distances(tuple(free[k]))]) for k in range(3)])
    fields[2, 1, rng.integers(H), rng.integers(W)] = np.nan
    bi, bj = next_cell_table(geom, fields)
    assert bi.shape == bj.shape == fields.shape
    ci, cj = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    ci, cj = ci.ravel(), cj.ravel()
    for k in range(fields.shape[0]):
        for leg in range(2):
            want = [geom.next_cell((i, j), fields[k, leg]) for i, j in zip(ci.tolist(), cj.tolist())]
            assert [tuple(c) for c in np.stack([bi[k, leg].ravel(), bj[k, leg].ravel()], 1).tolist()] == \
                [tuple(int(x) for x in c) for c in want]
            ri, rj = next_cells(geom, ci, cj, np.broadcast_to(fields[k, leg], (ci.size, H, W)))
            assert np.array_equal(bi[k, leg].ravel(), ri) and np.array_equal(bj[k, leg].ravel(), rj)
    with pytest.raises(ValueError, match="dist: expected"):
        next_cell_table(geom, fields[..., :-1])


# ----------------------------------------------------------------------------- OGBench's PointMaze
@pytest.mark.parametrize("maze", ["medium", "giant"])
def test_ogbench_batch_equals_the_registered_env_bit_for_bit(maze):
    """Against OGBench's environment as ``gymnasium.make`` builds it (the wrapper's step is
    ``env.step`` of the registered env): saturating actions into walls, success flags."""
    og = pytest.importorskip("topogates.envs.ogbench_env")
    env = og.make_env(maze, max_episode_steps=2000)
    s, g = env.tasks[0]
    seeds = [1, 7, 4242]
    rng = np.random.default_rng(1)
    acts = np.clip(rng.standard_normal((len(seeds), 400, 2)) * 2 + [0.5, 0.2], -1.5, 1.5)
    ref = []
    for k, seed in enumerate(seeds):
        o, goal = env.reset(s, g, seed=seed)
        traj, succ = [o], []
        for a in acts[k]:
            o, ok = env.step(a)
            traj.append(o)
            succ.append(ok)
        ref.append((np.asarray(traj), np.asarray(succ), goal))
    from topogates.envs.lockstep import OGBenchBatch
    b = OGBenchBatch(env)
    obs, goal = b.reset(s, g, seeds)
    got, got_s, contacts = _step_all(b, obs, acts)
    for k in range(len(seeds)):
        assert np.array_equal(got[k], ref[k][0]) and np.array_equal(got_s[k], ref[k][1])
        assert np.array_equal(goal[k], ref[k][2])
    assert contacts > 0
    env.close()


@pytest.mark.parametrize("maze, task, kw", [("medium", 2, {}), ("large", 1, dict(cost_noise=0.3, detour_prob=0.5)),
                                            ("giant", 3, dict(horizon=400))])
def test_ogbench_oracle_batch_equals_the_per_episode_oracle(maze, task, kw):
    og = pytest.importorskip("topogates.envs.ogbench_env")
    cfg = og.OGBenchOracleConfig(maze, task, **kw)
    env = og.make_env(maze, max_episode_steps=cfg.steps)
    ref = [og.oracle_episode(env, cfg, i) for i in range(3, 15)]
    new = og.oracle_batch(env, cfg, range(3, 15))
    for a, b in zip(ref, new):
        _same_episode(a, b)
    if kw.get("detour_prob"):
        assert any(e["detour"] for e in ref)
    if kw.get("horizon"):
        assert not all(e["success"] for e in ref)
    env.close()
