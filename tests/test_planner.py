"""The planner of def:planner: waypoint rule vs a plain loop, anchors vs brute force,
increments and the three-state split, stalls, the Voronoi pairs vs scipy's Voronoi, and
short live rollouts in MuJoCo (position and full-state carriers)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topogates.carrier import build_carrier, radial_coordinate
from topogates.envs.oracle import OracleConfig, generate, split_trajectories
from topogates.envs.pointmaze import episode_seed, make_env, task_cells
from topogates.planner import (Planner, PlannerConfig, increments, lookahead_waypoints,
                               magnitude_prior, nonincrease_rate, rollout, stall_events,
                               three_state, voronoi_pairs)


def _loop_waypoints(r, parent, goal_nodes, ell):
    """Plain-loop oracle of the waypoint rule."""
    goal = set(int(g) for g in goal_nodes)
    out = np.full(len(r), -1)
    for u in range(len(r)):
        if u in goal or not np.isfinite(r[u]):
            continue
        w = parent[u]
        while w >= 0 and w not in goal and r[u] - r[w] < ell:
            w = parent[w]
        out[u] = -1 if (w < 0 or w in goal) else w
    return out


@st.composite
def trees(draw):
    """Random shortest-path trees: a random weighted graph, multi-source Dijkstra."""
    import scipy.sparse as sp
    n = draw(st.integers(3, 60))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    m = n * 3
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    keep = a != b
    w = rng.uniform(0.05, 1.0, m)[keep]
    g = sp.coo_matrix((np.r_[w, w], (np.r_[a[keep], b[keep]], np.r_[b[keep], a[keep]])), shape=(n, n)).tocsr()
    goals = rng.choice(n, size=draw(st.integers(1, 3)), replace=False)
    r, parent = radial_coordinate(g, goals, allow_disconnected=True)
    return r, parent, np.sort(goals), draw(st.floats(0.01, 3.0))


@settings(max_examples=60, deadline=None)
@given(trees())
def test_lookahead_waypoints_match_a_plain_loop(tree):
    r, parent, goals, ell = tree
    got = lookahead_waypoints(r, parent, goals, ell)
    np.testing.assert_array_equal(got, _loop_waypoints(r, parent, goals, ell))
    ok = got >= 0
    assert np.all(r[np.flatnonzero(ok)] - r[got[ok]] >= ell)            # drop ≥ ℓ
    # shallowest: the waypoint's child on the chain has a drop < ℓ
    for u in np.flatnonzero(ok):
        c = parent[u]
        while c != got[u]:
            assert r[u] - r[c] < ell
            c = parent[c]


def test_lookahead_validation():
    with pytest.raises(ValueError, match="ell"):
        lookahead_waypoints(np.zeros(3), np.full(3, -1), [0], 0.0)
    with pytest.raises(ValueError, match="parent"):
        lookahead_waypoints(np.zeros(3), np.full(2, -1), [0], 1.0)
    with pytest.raises(ValueError, match="lookahead"):
        PlannerConfig(lookahead=-1.0)
    with pytest.raises(ValueError, match="state_dims"):
        PlannerConfig(state_dims=(2, 3))


def test_increments_three_state_and_nonincrease():
    r = np.array([3.0, 2.0, 2.0, 2.5, 0.0])
    a = np.array([0, 0, 1, 2, 3, 1, 4])
    d = increments(r, a)
    np.testing.assert_array_equal(d, [0.0, -1.0, 0.0, 0.5, -0.5, -2.0])
    assert three_state(d) == dict(plateau=2, forward=3, bounce=1, n=6)
    assert nonincrease_rate(d) == pytest.approx(5 / 6)


def test_stall_events_against_a_loop():
    rng = np.random.default_rng(2)
    xy = np.cumsum(rng.normal(0, 0.02, size=(400, 2)) * (rng.random((400, 1)) < 0.3), axis=0)
    ev, steps = stall_events(xy, window=20, displacement=0.03)
    st_ = [np.linalg.norm(xy[t] - xy[t - 20]) < 0.03 for t in range(20, 400)]
    runs = sum(1 for i, s in enumerate(st_) if s and (i == 0 or not st_[i - 1]))
    assert (ev, steps) == (runs, sum(st_))
    assert stall_events(xy[:10], window=20) == (0, 0)


def test_voronoi_pairs_are_scipys_voronoi_ridges():
    from scipy.spatial import Voronoi
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 1, size=(300, 2))
    ours = {tuple(p) for p in voronoi_pairs(pts).tolist()}
    ridges = {tuple(sorted(p)) for p in Voronoi(pts).ridge_points.tolist()}
    assert ours == ridges
    r = pts[:, 0]
    pairs = voronoi_pairs(pts)
    assert magnitude_prior(r, pairs, 0.05) == pytest.approx(np.mean(np.abs(r[pairs[:, 0]] - r[pairs[:, 1]]) > 0.05))


# ---------------------------------------------------------------- live (MuJoCo)
@pytest.fixture(scope="module")
def tiny_dplus():
    d = generate(OracleConfig(maze="medium", task=3, n_success=24, batch=12), workers=1)
    return split_trajectories(d["states"], d["lengths"])


def test_anchor_is_the_brute_force_nearest_node(tiny_dplus):
    c = build_carrier(tiny_dplus)
    pl = Planner.from_carrier(c, PlannerConfig(state_dims=(0, 1, 2, 3)))
    rng = np.random.default_rng(0)
    obs = np.concatenate(tiny_dplus)[rng.choice(sum(map(len, tiny_dplus)), 50)] + rng.normal(0, 0.05, (50, 4))
    q = pl.anchor(obs)
    dist = np.linalg.norm(c.coords[None] - (obs * c.weights)[:, None], axis=2)
    np.testing.assert_allclose(dist[np.arange(50), q], dist.min(axis=1))


def test_position_planner_reaches_the_goal_and_state_planner_stalls(tiny_dplus):
    """The two conditions of T5.success on one α-paired episode: on (x, y) the pure planner
    docks and succeeds; with velocities in d_η the agent at rest stalls (the documented
    pitfall), which stall_events detects."""
    env = make_env("medium")
    s, g = task_cells("medium", 3)
    seed = episode_seed("eval", 0, "medium", 3, 0)
    out = {}
    for name, dims in (("position", (0, 1)), ("state", (0, 1, 2, 3))):
        c = build_carrier([t[:, list(dims)] for t in tiny_dplus])
        pl = Planner.from_carrier(c, PlannerConfig(state_dims=dims))
        ro = rollout(env, pl, s, g, seed, horizon=400)
        assert ro["states"].shape == (len(ro["anchor"]), 4) and len(ro["waypoint"]) == len(ro["anchor"]) - 1
        np.testing.assert_array_equal(ro["anchor"], pl.anchor(ro["states"]))
        out[name] = (ro, stall_events(ro["states"][:, :2]))
    ro, (ev, _) = out["position"]
    assert ro["success"] and np.any(ro["waypoint"] == -1) and ev == 0       # docked, no stall
    ro, (ev, _) = out["state"]
    assert not ro["success"] and ev >= 1
    env.close()
