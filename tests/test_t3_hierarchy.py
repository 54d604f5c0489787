"""T3.hierarchy (topogates.hierarchy, theorems.t3_hierarchy).

Unit tests of ``discover_hierarchy`` on synthetic walled domains (a route-conditioned
sub-neck that only the recursion can see; a domain with none), of its helpers, and the
claim on PointMaze medium (the ``pointmaze_ctx`` fixture generates missing data) shown to
FAIL on deliberately wrong hierarchies: one that ignores the rule (stops early / never
stops), one whose certificates are computed on the wrong carrier, one whose pieces leave
the segment. The claim runs on both PointMaze backends (OGBench's, the paper's environment,
decides): the last tests run it so and corrupt OGBench's registry."""
from __future__ import annotations

import copy
import dataclasses
import functools

import numpy as np
import pytest

import theorems
import theorems.t3_hierarchy as t3h
from theorems.claims import Verdict, run_claim
from topogates import build_carrier, discover_hierarchy
from topogates.envs.walled import WalledDomain, two_rooms
from topogates.hierarchy import (band_separation, bootstrap_stability, certificate, counts, noise_level, segment_pieces,
                                 shell_separation, state_radial)

CLAIMS = theorems.load_claims()
DOOR_A = np.array([8.6, 2.0])      # the door every trajectory passes
DOOR_B = np.array([4.2, 2.0])      # the door only route B passes


# ------------------------------------------------------------------ synthetic domains
def series(seed: int = 0, n: int = 100, door: float = 0.6):
    """Three 4 × 4 rooms in series (doors B then A, width ``door``), goal in the right room.
    Route A starts anywhere in the middle room, route B in the left room. In the main
    readout door B lies beyond the 5% quantile of the start radii (route A starts right
    behind door A), i.e. in the excluded start zone: only the route-B segment carrier
    above door A can see it. A fixed seeded instance (seed 0): on other seeds door B is
    re-found by every bootstrap but can fall below the segment's noise level."""
    walls = ((4.0, 0.0, 4.4, 2 - door / 2), (4.0, 2 + door / 2, 4.4, 4.0),
             (8.4, 0.0, 8.8, 2 - door / 2), (8.4, 2 + door / 2, 8.8, 4.0))
    common = dict(width=12.8, height=4.0, walls=walls, goal=(12.2, 2.0), goal_radius=0.4)
    A = WalledDomain(start_box=(4.6, 0.2, 8.0, 3.8), routes=((tuple(DOOR_A),),), **common)
    B = WalledDomain(start_box=(0.2, 0.2, 2.0, 3.8), routes=((tuple(DOOR_B), tuple(DOOR_A)),), **common)
    rng = np.random.default_rng(seed)
    trajs = [t[:, :2] for t in A.trajectories(rng, n)] + [t[:, :2] for t in B.trajectories(rng, n)]
    return trajs, np.r_[np.zeros(n, np.int64), np.ones(n, np.int64)]


@pytest.fixture(scope="module")
def fork():
    trajs, labels = series()
    car = build_carrier(trajs)
    return car, trajs, labels, discover_hierarchy(car, trajs, route_of=labels, max_depth=3)


def _near(xy, p, tol=0.35):
    return float(np.linalg.norm(np.asarray(xy) - p)) < tol


def test_route_conditioned_sub_neck_is_found_at_depth_2(fork):
    car, trajs, labels, H = fork
    assert any(_near(g.xy, DOOR_A) for g in H.readout.gates)            # level 1: door A
    assert not any(_near(g.xy, DOOR_B, 1.0) for g in H.readout.gates)   # door B is not a main gate
    B = H.routes[1]
    sub = [(s, g) for s in B.walk() for g in s.counted]
    hits = [(s, g) for s, g in sub if _near(g["gate"].xy, DOOR_B)]
    assert hits and all(g["level"] == 2 for _, g in hits)
    for s, g in hits:
        assert g["certificate"]["passed"], g["certificate"]
        assert s.lower == dict(level=1, bin=next(x.bin for x in B.chain if _near(x.xy, DOOR_A)))
    assert B.terminated_by_rule and B.depth == 2
    A = H.routes[0]
    assert A.terminated_by_rule and not any(_near(g["gate"].xy, DOOR_B) for s in A.walk() for g in s.counted)


def test_no_sub_neck_in_two_rooms():
    trajs = [t[:, :2] for t in two_rooms().trajectories(np.random.default_rng(1), 200)]
    car = build_carrier(trajs)
    H = discover_hierarchy(car, trajs)
    (rh,) = H.routes.values()
    assert rh.terminated_by_rule and rh.depth <= 1
    assert not [g for s in rh.walk() for g in s.counted]
    assert all(s.termination in ("rule", "data") for s in rh.walk())


def test_segment_pieces_traverse_the_band():
    r = [np.array([5, 4, 3, 2, 1, 0.0]), np.array([5, 3, 5, 3, 2, 0.5]), np.array([2.5, 2.2, 2.1, 1.5])]
    trajs = [np.c_[x, x] for x in r]
    # band [1, 4): traj 0 enters from above, leaves below; traj 1: the first run goes back
    # up (dropped), the second traverses; traj 2 starts inside (kept), ends inside (kept)
    assert segment_pieces(trajs, r, 1.0, 4.0, min_piece=1) == [(0, 2, 5), (1, 3, 5), (2, 0, 4)]
    assert segment_pieces(trajs, r, 1.0, 4.0, min_piece=3) == [(0, 2, 5), (2, 0, 4)]
    with pytest.raises(ValueError, match="lo, hi"):
        segment_pieces(trajs, r, 2.0, 1.0)


def test_helpers_and_bad_input(fork):
    car, trajs, labels, H = fork
    rad = state_radial(car, trajs[:3])
    for t, rr in zip(trajs[:3], rad):
        assert rr.shape == (len(t),) and np.all(np.isfinite(rr))
    nodes = np.flatnonzero(car.traj_id == 0)
    np.testing.assert_allclose(rad[0][car.time_index[nodes]], car.radial[nodes])   # exact on nodes
    ro = H.readout
    n1 = noise_level(car, ro, reps=3, seed=[0, 5])
    assert n1 == noise_level(car, ro, reps=3, seed=[0, 5]) and n1["C"] > 0
    assert len(n1["levels"]) == ro.edges.size - 1
    assert bootstrap_stability(car, ro, ro.gates, reps=2, seed=1) == bootstrap_stability(car, ro, ro.gates, reps=2, seed=1)
    g = ro.gates[0]
    sep = shell_separation(car, g.radius_lo, g.radius_hi)
    assert sep["reach_before"] > 0 and set(sep) >= {"separated", "jump_edges"}
    with pytest.raises(ValueError, match="max_depth"):
        discover_hierarchy(car, trajs, max_depth=0)
    with pytest.raises(ValueError, match="trajectories"):
        discover_hierarchy(car, trajs[:-1])
    with pytest.raises(ValueError, match="route_of"):
        discover_hierarchy(car, trajs, route_of=np.zeros(3, int))
    with pytest.raises(ValueError, match="reps"):
        noise_level(car, ro, reps=0)


def test_rule_needs_elbow_noise_and_bootstrap(fork):
    car, _, _, H = fork
    ro = H.readout
    g = max(ro.gates, key=lambda x: x.persistence)
    quiet = dict(levels=[0.0] * (ro.edges.size - 1), C=0.0)
    loud = dict(levels=[1e9] * (ro.edges.size - 1), C=1e9)
    assert counts(g, ro, quiet, 5, 5)
    assert not counts(g, ro, loud, 5, 5)                 # below the noise level
    assert not counts(g, ro, quiet, 4, 5)                # not re-found by every bootstrap
    assert not counts(dataclasses.replace(g, persistence=ro.tau / 2), ro, quiet, 5, 5)   # below τ
    cert = certificate(car, ro, g, quiet, 5)
    assert cert["checks"]["above_noise"] and cert["passed"] == all(cert["checks"].values())


# ------------------------------------------------------------------ T3.hierarchy on PointMaze
TASK = ("medium/1",)           # the cheapest task with a level-2 counterexample


@pytest.fixture(scope="module")
def ctx(pointmaze_ctx):
    """gymnasium-robotics only: the numbers these tests pin are that backend's (the claim
    runs on both, theorems.backends; see the OGBench tests at the end)."""
    from theorems.backends import with_backend
    return with_backend(pointmaze_ctx, "gymrobotics")


@pytest.fixture(scope="module")
def live(ctx):
    """The default claim on medium/1 (also fills the hierarchy memo the injections copy)."""
    return run_claim(CLAIMS["T3.hierarchy"], ctx, tasks=TASK)


def _default_H(ctx):
    return t3h._run(ctx, TASK, discover_hierarchy, t3h.discover_gates, t3h.MAX_DEPTH)["medium/1"][0]


def _inject(ctx, mutate):
    """A 'hierarchy' returning a mutated deep copy of the default one (no recomputation)."""
    H0 = _default_H(ctx)

    def hierarchy(carrier, trajectories, **kw):
        H = copy.copy(H0)
        H.routes = copy.deepcopy(H0.routes, memo={id(s.carrier): s.carrier for s in H0.walk()
                                                   if s.carrier is not None}
                                 | {id(s.readout): s.readout for s in H0.walk() if s.readout is not None})
        mutate(H, carrier)
        return H
    return hierarchy


@pytest.mark.claim("T3.hierarchy", expect="PASS")
def test_live_claim_on_the_band_reading(live):
    """Issue #14: the shell-width reading fails on medium/1 (edges jump the thin segment
    shells) and is reported; the band reading separates at every sub-gate *and* at every
    non-gate level (the graph intermediate-value theorem: the control does not
    discriminate), so the verdict rests on the narrowness reading: PASS, never REFUTED."""
    assert live.id == "T3.hierarchy" and live.verdict is Verdict.PASS, live.evidence
    m = live.evidence.measured
    assert m["verification problems"] == 0 and not m["registry drift"]
    assert m["sub-gates separated (shell-width reading, registered certificate)"] == "0/2"
    assert m["sub-gates separated (band reading)"] == "2/2"
    rows = live.evidence.details["band_rows"]
    assert rows and all(r["separated"] and not r["shell_separated"] for r in rows)
    assert all(r["band_width"] >= max(r["shell_width"], r["longest_crossing_span"]) for r in rows)
    assert live.evidence.details["band_control"]["discriminates"] is False
    assert live.evidence.control["discriminates"] and "narrowness" in live.evidence.control["what"]
    assert live.evidence.agrees is True and m["max depth"] == 2


def test_live_controls_and_marginal_readings(live):
    """The PASS carries a should-fail control (narrowness on non-gate shells, 27/105 pass); the
    positive control (band test at the non-gate levels, separating by construction) is in the
    details and passes. The marginal rule does not enter the recursion; it is reported: on
    medium/1 the default makes all 3 main links load-bearing (2 under the literal reading)."""
    e = live.evidence
    assert e.control["discriminates"] is True
    pos = e.details["positive_control"]
    assert pos["what"].startswith("positive control") and pos["discriminates"] is True
    r = e.details["marginal_readings"]
    assert r["tie x2 (default)"]["main-chain links load-bearing"] == "3/3"
    assert r["exact (paper's literal)"]["main-chain links load-bearing"] == "2/3"
    assert all(x["counted sub-gates elbow-tied"].endswith("/2") for x in r.values())


def test_band_positive_control_flips():
    row = lambda sep, reach=5: dict(reach_before=reach, separated=sep)  # noqa: E731
    assert t3h.band_positive_control([row(True), row(True), row(False, 0)])["discriminates"] is True
    assert t3h.band_positive_control([row(True), row(False)])["discriminates"] is False
    assert t3h.band_positive_control([row(False, 0)])["discriminates"] is False       # nothing tested


def test_band_is_never_jumped_and_shell_can_be(fork):
    """band_separation: no edge spans the band (so removing it separates whenever the
    outer part reached V_g), while a shell thinner than the edges may be jumped."""
    car, trajs, labels, H = fork
    r = car.radial
    lo = float(np.quantile(r, 0.5))
    thin = shell_separation(car, lo, lo + 1e-4)
    band = band_separation(car, lo, lo + 1e-4)
    assert thin["jump_edges"] > 0 and not thin["separated"]
    assert band["jump_edges"] == 0 and band["separated"] and band["reach_before"] > 0
    assert band["band_width"] >= band["longest_crossing_span"] > 1e-4
    wide = band_separation(car, lo, lo + 10 * band["longest_crossing_span"])
    assert wide["band_width"] == pytest.approx(wide["shell_width"])


def test_recheck_uses_the_band(ctx, live):
    """A separation that fails at a level-2 sub-gate (injected: the thin shell's reading)
    would be pinned, but REFUTED needs the re-check on a rebuilt segment carrier, which uses
    the real band_separation and does not confirm it."""
    H = _default_H(ctx)

    def thin(carrier, lo, hi, in_cls=None):
        row = band_separation(carrier, lo, hi, in_cls)
        return dict(row, **shell_separation(carrier, lo, hi, in_cls))
    rows = t3h.band_rows(H, separate=thin)
    assert rows["gates"] and not any(x["separated"] for x in rows["gates"])
    pin = dict(task="medium/1", route=0, **rows["gates"][0])
    run = t3h._run(ctx, TASK, discover_hierarchy, t3h.discover_gates, t3h.MAX_DEPTH)["medium/1"]
    rc = t3h._recheck(run, pin)
    assert rc["recheck_counts"] and not rc["rechecked"] and rc["recheck_separation"]["separated"]


@pytest.mark.claim("T3.hierarchy", expect="FAIL")
def test_stopping_early_fails(ctx, live):
    def stop(H, carrier):
        for rh in H.routes.values():
            for s in rh.segments:
                if s.termination == "split":
                    s.children, s.termination = [], "rule"
    r = run_claim(CLAIMS["T3.hierarchy"], ctx, tasks=TASK, hierarchy=_inject(ctx, stop))
    assert r.verdict is Verdict.FAIL and r.evidence.measured["verification problems"] > 0
    assert r.evidence.control == t3h.NO_CHEAP_POSITIVE     # said so, never a silent missing control


@pytest.mark.claim("T3.hierarchy", expect="FAIL")
def test_never_terminating_recursion_fails(ctx, live):
    always = functools.partial(discover_hierarchy, rule=lambda *a: True)     # ignores the rule
    r = run_claim(CLAIMS["T3.hierarchy"], ctx, tasks=TASK, hierarchy=always, max_depth=1)
    assert r.verdict is Verdict.FAIL
    assert r.evidence.measured["verification problems"] > 0


@pytest.mark.claim("T3.hierarchy", expect="FAIL")
def test_certificate_on_the_wrong_carrier_fails(ctx, live):
    def wrong(H, carrier):
        for s in H.walk():
            for g in s.gates:
                if g["certificate"] is not None:   # separation measured on the main carrier
                    sep = shell_separation(carrier, g["gate"].radius_lo, g["gate"].radius_hi)
                    g["certificate"] = dict(g["certificate"], separation=sep,
                                            passed=True, checks=dict(g["certificate"]["checks"], separated=True))
    r = run_claim(CLAIMS["T3.hierarchy"], ctx, tasks=TASK, hierarchy=_inject(ctx, wrong))
    assert r.verdict is Verdict.FAIL
    assert any("certificate" in p for p in r.evidence.details["problems"])


@pytest.mark.claim("T3.hierarchy", expect="FAIL")
def test_pieces_outside_the_segment_fail(ctx, live):
    def shift(H, carrier):
        s = next(s for s in H.walk() if s.pieces)
        i, a, b = s.pieces[0]
        s.pieces[0] = (i, max(a - 5, 0), b)
    r = run_claim(CLAIMS["T3.hierarchy"], ctx, tasks=TASK, hierarchy=_inject(ctx, shift))
    assert r.verdict is Verdict.FAIL


def test_bad_arguments(ctx):
    with pytest.raises(ValueError, match="tasks"):
        t3h.t3_hierarchy(ctx, tasks=("giant/9",))
    with pytest.raises(ValueError, match="max_depth"):
        t3h.t3_hierarchy(ctx, max_depth=0)


@pytest.mark.claim("T3.hierarchy", expect="FAIL")
def test_edited_registry_value_fails(ctx, live, tmp_path):
    """Stored values re-derived: a frozen segment's noise level edited (manifest line
    refreshed) differs from the live hierarchy: FAIL naming the JSON path."""
    from theorems.rederive import edited_registry_copy
    reg = edited_registry_copy(ctx.registry_dir, tmp_path / "registries", "t3_hierarchy",
                               lambda v: v["tasks"]["medium/1"]["routes"]["0"]["segments"][0].update(noise_C=9.0))
    r = run_claim(CLAIMS["T3.hierarchy"], dataclasses.replace(ctx, registry_dir=reg), tasks=TASK)
    assert r.verdict is Verdict.FAIL
    assert "$.values.tasks.medium/1.routes.0.segments[0].noise_C: frozen 9.0" in \
        f"{r.evidence.measured!r} {r.evidence.explanation}"


def _sliced_separation(carrier, lo, hi, in_cls, eps):
    """Oracle for ``shell_separation``'s reach counts: the class subgraph taken by slicing
    the adjacency (the implementation before the cached edge lists)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    P = carrier.n_nodes
    goal = np.zeros(P, bool)
    goal[carrier.goal_nodes] = True
    in_cls = np.asarray(in_cls, bool) | goal
    A, r, width = carrier.graph.tocsr(), carrier.radial, hi - lo
    outer = in_cls & (r >= hi + eps * width)
    shell = in_cls & (r >= lo) & (r < hi) & ~goal

    def reach(keep):
        idx = np.flatnonzero(keep)
        _, lab = connected_components(A[idx][:, idx], directed=False)
        gl = np.zeros(lab.max() + 1, bool)
        gl[lab[goal[idx]]] = True
        return int(np.sum(outer[idx] & gl[lab]))
    coo = sp.triu(A, 1).tocoo()
    both = in_cls[coo.row] & in_cls[coo.col]
    return dict(reach_before=reach(in_cls), reach_after=reach(in_cls & ~shell), class_edges=int(both.sum()),
                edges_longer_than_width=int(np.sum(both & (coo.data > width))), outer=int(outer.sum()))


def test_shell_separation_equals_the_sliced_oracle(fork):
    """The cached edge lists and the memoised class components give exactly the counts
    of the sliced-subgraph computation, shell after shell (same class mask reused, as the
    T3.b null loop does, then a new one), and the cache survives scipy's in-place habits."""
    car = fork[0]
    rng = np.random.default_rng(11)
    r = car.radial[np.isfinite(car.radial)]
    for p_cls in (1.0, 0.6, 0.6):
        cls = rng.random(car.n_nodes) < p_cls
        for _ in range(5):
            lo = float(rng.uniform(0.0, 0.9 * r.max()))
            hi = lo + float(rng.uniform(0.05, 0.3 * r.max()))
            eps = float(rng.choice([0.0, 0.5]))
            got = shell_separation(car, lo, hi, cls, eps=eps)
            want = _sliced_separation(car, lo, hi, cls, eps)
            assert {k: got[k] for k in want} == want, (lo, hi, p_cls, eps)
            assert got["separated"] == (want["reach_after"] == 0 and want["reach_before"] > 0)
    # the class search is remembered per graph: a carrier sharing the graph object with other
    # goal nodes must not read the last class's reached set (same class mask, new goals)
    lo, hi = 0.2 * float(r.max()), 0.35 * float(r.max())
    assert shell_separation(car, lo, hi, cls)["reach_before"] == _sliced_separation(car, lo, hi, cls, 0.0)["reach_before"]
    far = np.flatnonzero(np.isfinite(car.radial) & (car.radial > 0.8 * r.max()))[:5]
    other = dataclasses.replace(car, goal_nodes=far)
    assert other.graph is car.graph
    got, want = shell_separation(other, lo, hi, cls), _sliced_separation(other, lo, hi, cls, 0.0)
    assert {k: got[k] for k in want} == want


# ------------------------------------------------------------------ both backends (issue 15)
@pytest.fixture(scope="module")
def both(pointmaze_ctx, live):
    """The default claim on medium/1 on both backends (the gymnasium-robotics hierarchy is
    memoised by ``live``)."""
    return run_claim(CLAIMS["T3.hierarchy"], pointmaze_ctx, tasks=TASK)


def test_both_backends_on_medium_1(both, live):
    """OGBench's hierarchy on medium/1 re-derives and matches its frozen registry
    (``ogbench_t3_hierarchy``); the gymnasium-robotics side is the ``live`` result; the
    evidence names both and the verdict is OGBench's."""
    per = both.evidence.details["backends"]
    assert set(per) == {"ogbench", "gymrobotics"}
    og = per["ogbench"]
    assert og["measured"]["verification problems"] == 0 and not og["measured"]["registry drift"], og
    assert og["verdict"].split()[0] != "FAIL", og
    assert both.verdict.value == og["verdict"].split()[0]
    assert per["gymrobotics"]["verdict"].split()[0] == live.verdict.value
    assert "ogbench_t3_hierarchy" not in both.evidence.measured["backends"]   # the line names verdicts only


@pytest.mark.claim("T3.hierarchy", expect="FAIL")
def test_edited_ogbench_registry_fails_the_claim(pointmaze_ctx, both, tmp_path):
    """A value of OGBench's frozen hierarchy edited (manifest refreshed): the paper's
    environment's side FAILs naming the JSON path of ``ogbench_t3_hierarchy``, and so the claim."""
    from theorems.rederive import edited_registry_copy
    reg = edited_registry_copy(pointmaze_ctx.registry_dir, tmp_path / "registries", "ogbench_t3_hierarchy",
                               lambda v: v["tasks"]["medium/1"]["routes"]["0"]["segments"][0].update(noise_C=9.0))
    r = run_claim(CLAIMS["T3.hierarchy"], dataclasses.replace(pointmaze_ctx, registry_dir=reg), tasks=TASK)
    assert r.verdict is Verdict.FAIL
    og = r.evidence.details["backends"]["ogbench"]
    assert og["verdict"] == "FAIL" and "noise_C: frozen 9.0" in f"{og['measured']!r} {og['explanation']}"
    assert r.evidence.details["backends"]["gymrobotics"]["verdict"].split()[0] == both.evidence.details[
        "backends"]["gymrobotics"]["verdict"].split()[0]
