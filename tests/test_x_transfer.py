"""theorems.x_transfer: the tab:transfer analogue (issue 16). Fast and cache-free: keypoint
methods on a carrier built from synthetic trajectories, the progress pointer on the
medium maze, the statistics on synthetic episode tables, and the claim on injected
episode tables (must-FAIL with a broken rule; the premise and PASS branches)."""
from __future__ import annotations

import numpy as np
import pytest

import theorems.transfer_gates as TG
import theorems.x_transfer as X
from theorems.claims import Context, Verdict, run_claim
from topogates.envs.pointmaze import MazeGeometry, task_cells

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def carrier(strip_carrier):
    return strip_carrier[0]


def test_frames_round_trip():
    p = np.array([[0.3, -1.2], [5.0, 7.5]])
    for maze in ("medium", "large"):
        assert np.allclose(X.from_common(maze, X.to_common(maze, p)), p)


@pytest.mark.parametrize("method", [m for m in X.METHODS if m not in ("PH-pt", "PH-target", "direct")])
def test_keypoints_are_k_carrier_nodes_and_deterministic(carrier, method):
    k = 3
    a = TG.keypoints(method, carrier, k)
    assert a.shape == (k, 2)
    d = np.min(np.linalg.norm(carrier.xy[None, :, :] - a[:, None, :], axis=-1), axis=1)
    assert np.all(d < 1e-12)                                     # snapped to nodes
    assert np.array_equal(a, TG.keypoints(method, carrier, k))
    if method in ("betweenness", "spectral"):                    # suppression at the gate radius
        assert min(np.linalg.norm(a[i] - a[j]) for i in range(k) for j in range(i)) > X.RADIUS


def test_direct_and_ph_keypoints(carrier):
    assert TG.keypoints("direct", carrier, 4).shape == (0, 2)
    g = [[1.0, 0.7], [2.0, 0.1]]
    assert TG.keypoints("PH-pt", carrier, 2, gates_xy=g).shape == (2, 2)
    with pytest.raises(ValueError, match="method"):
        TG.keypoints("nope", carrier, 2)


def _src(carrier):
    return dict(coords=carrier.coords, weights=carrier.weights, radial=carrier.radial)


def test_progress_pointer_is_monotone_and_reads_its_two_readings(carrier):
    geom = MazeGeometry.of("medium")
    s, g = task_cells("medium", 1)
    goal = geom.cell_center(g)
    chain = carrier.xy[[int(np.argmin(np.abs(carrier.xy[:, 0] - x))) for x in (2.5, 1.5, 0.5)]]
    ptr = X.ProgressPointer("medium", chain, goal, _src(carrier), reading="reach")
    assert np.allclose(ptr.chain[:, 0], [chain[0, 0], chain[1, 0], chain[2, 0]])   # r descending = x descending
    ptr.advance(chain[1])                                        # reaching the 2nd skips the 1st
    assert ptr.j == 2
    ptr.advance(np.array([2.9, 0.25]))                           # never moves back
    assert ptr.j == 2
    rad = X.ProgressPointer("medium", chain, goal, _src(carrier), reading="radial")
    rad.advance(np.array([1.0, 0.25]))                           # below the first two levels, reaches none
    assert rad.j == 2
    reach = X.ProgressPointer("medium", chain, goal, _src(carrier), reading="reach")
    reach.advance(np.array([1.0, 3.0]))
    assert reach.j == 0
    with pytest.raises(ValueError, match="reading"):
        X.ProgressPointer("medium", chain, goal, _src(carrier), reading="fast")


def test_holm_matches_the_step_down_definition():
    adj = X.holm({"a": 0.01, "b": 0.04, "c": 0.03})
    assert adj == pytest.approx({"a": 0.03, "c": 0.06, "b": 0.06})
    assert X.holm({"x": 0.6, "y": 0.9}) == {"x": 1.0, "y": 1.0}


def _table(rates: dict, episodes: int = 8) -> dict:
    """{target: {method: episodes}}: success on task t, seed s iff episode index < rate·episodes."""
    out = {}
    for target in X.TARGETS:
        out[target] = {}
        for m in X.METHODS:
            eps = []
            for task in X.TASKS:
                r = rates.get((m, task), rates.get(m, 1.0))
                for s in X.SEEDS:
                    k = int(round((r + 0.05 * (s % 2) * (1 if r < 0.9 else -1)) * episodes))
                    eps += [dict(task=task, seed=s, episode=e, success=e < k, steps=300) for e in range(episodes)]
            out[target][m] = eps
    return out


def test_stats_and_rule_on_synthetic_tables():
    good = _table({("direct", 4): 0.5, ("random", 4): 0.5})
    st = X.transfer_stats(good)
    assert st["summary"]["gymrobotics"]["PH-pt"]["4"]["mean"] == 100.0
    assert st["tests"]["gymrobotics/t4"]["margin"] > 0 and st["tests"]["gymrobotics/t4"]["p_holm"] < 0.05
    assert X.transfer_rule(st)["passed"]
    flat = X.transfer_stats(_table({}))
    r = X.transfer_rule(flat)
    assert not r["passed"] and set(r["ceiling"]) == set(X.TARGETS)
    rev = X.transfer_rule(X.transfer_stats(_table({("PH-pt", 4): 0.3})))
    assert not rev["passed"] and set(rev["reverse"]) == set(X.TARGETS)


def _ctx(tmp_path):
    return Context(seed=0, mode="all", registry_dir=ROOT / "registries", cache_dir=tmp_path / "cache", quiet=True)


def _tables(rates):
    t = _table(rates)
    return {"reach": t, "radial": t}


@pytest.mark.claim("X.transfer.frozen", expect="PASS")
def test_claim_passes_when_ph_beats_direct_and_the_random_control_does_not(tmp_path):
    r = run_claim("X.transfer.frozen", _ctx(tmp_path), rollouts=_tables({("direct", 4): 0.5, ("random", 4): 0.5}))
    assert r.verdict is Verdict.PASS, r.evidence.explanation
    assert r.evidence.control["discriminates"]


@pytest.mark.claim("X.transfer.frozen", expect="INCONCLUSIVE")
def test_claim_with_random_as_good_as_ph_cannot_discriminate(tmp_path):
    r = run_claim("X.transfer.frozen", _ctx(tmp_path), rollouts=_tables({("direct", 4): 0.5}))
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


@pytest.mark.claim("X.transfer.frozen", expect="INCONCLUSIVE")
def test_claim_at_the_ceiling_is_premise_with_a_positive_control(tmp_path):
    r = run_claim("X.transfer.frozen", _ctx(tmp_path), rollouts=_tables({}))
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "premise"
    assert r.evidence.control["discriminates"]                 # the forced table passes the rule


@pytest.mark.claim("X.transfer.frozen", expect="FAIL")
def test_claim_reports_fail_with_a_broken_rule(tmp_path):
    broken = lambda st, **kw: dict(passed=False, ceiling=[], reverse=[])   # noqa: E731
    r = run_claim("X.transfer.frozen", _ctx(tmp_path), rollouts=_tables({("direct", 4): 0.5}), rule=broken)
    assert r.verdict is Verdict.FAIL


# ------------------------------------------------------------------ the rollouts, in lockstep
@pytest.fixture(scope="module")
def maze_source():
    """A small source carrier in the medium maze (24 oracle successes of task 3, position) and
    a chain of three of its nodes along the route."""
    from topogates.carrier import build_carrier
    from topogates.envs.oracle import OracleConfig, generate, split_trajectories
    d = generate(OracleConfig(maze="medium", task=3, n_success=24, batch=12), workers=1)
    c = build_carrier([t[:, :2] for t in split_trajectories(d["states"], d["lengths"])])
    order = np.argsort(-c.radial)
    chain = c.xy[order[[len(order) // 5, len(order) // 2, 4 * len(order) // 5]]]
    return _src(c), chain


@pytest.mark.parametrize("reading", list(X.READINGS))
def test_ball_rollouts_in_lockstep_equal_the_per_episode_rollouts(maze_source, reading):
    """deploy_lockstep (what _job runs for the gymnasium-robotics ball) equals deploy_episode
    episode by episode, on both pointer readings, with successes and timeouts in one batch;
    a fresh pointer equals a newly built one."""
    from topogates.envs.pointmaze import episode_seed, make_env
    src, chain = maze_source
    env = make_env("medium")
    seeds = [episode_seed("transfer", "medium", 3, s, 0) for s in range(6)]
    tmpl = X.ProgressPointer("medium", chain, np.zeros(2), src, reading=reading)
    for horizon in (400, 60):
        ref = [X.deploy_episode(env, "gymrobotics", "medium", 3, chain, src, sd, horizon, reading) for sd in seeds]
        assert X.deploy_lockstep(env, "medium", 3, tmpl, seeds, horizon) == ref
        assert [X.deploy_episode(env, "gymrobotics", "medium", 3, chain, src, sd, horizon, reading, pointer=tmpl)
                for sd in seeds] == ref
    assert {e["success"] for e in ref} | {e["success"] for e in
            [X.deploy_episode(env, "gymrobotics", "medium", 3, chain, src, sd, 400, reading) for sd in seeds]} \
        == {True, False}
    assert X.deploy_lockstep(env, "medium", 3, tmpl, [], 10) == []


def test_a_fresh_pointer_equals_a_new_one_on_the_differential_drive(maze_source):
    """The robot's episodes run per episode from a shared pointer (fresh per episode): the same
    outcome as a pointer built for the episode; a shared pointer on another chain (the
    first keypoint only) gives another outcome, so the comparison can fail."""
    from topogates.envs.diffdrive import make_env
    from topogates.envs.pointmaze import episode_seed
    src, chain = maze_source
    env = make_env("medium")
    tmpl = X.ProgressPointer("medium", chain, np.zeros(2), src, reading="reach")
    other = X.ProgressPointer("medium", chain[:1], np.zeros(2), src, reading="reach")
    for s in range(2):
        sd = episode_seed("transfer", "medium", 3, s, 0)
        ref = X.deploy_episode(env, "diffdrive", "medium", 3, chain, src, sd, 300)
        assert X.deploy_episode(env, "diffdrive", "medium", 3, chain, src, sd, 300, pointer=tmpl) == ref
        assert X.deploy_episode(env, "diffdrive", "medium", 3, chain, src, sd, 300, pointer=other) != ref
    p = tmpl.fresh(np.ones(2))
    assert p.j == 0 and p.tree is tmpl.tree and np.array_equal(p.goal, np.ones(2)) and tmpl.goal[0] == 0.0
