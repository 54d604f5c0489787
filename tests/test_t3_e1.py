"""E1 grid (T3.mechinv.*): construction invariants, oracles, and must-FAIL tests."""
from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

import theorems
import theorems.t3_e1 as e1
from theorems.claims import Verdict, run_claim
from topogates.carrier import radial_coordinate
from topogates.envs.grid import (GridLayout, REGIMES, bfs_distance, e1_layout, executor_swap,
                                 generate_regime, rollout)

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _run(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


# ------------------------------------------------------------------ construction
@pytest.mark.parametrize("variant", ["literal", "thick"])
def test_layout_invariants(variant):
    L = e1_layout(variant)
    assert L.route_length == 31                       # app:strategic: 31 steps, both corridors
    no_neck = L.free.copy()
    no_neck[L.neck] = False
    d = bfs_distance(no_neck, [L.goal])
    assert not np.isfinite(d[tuple(L.start_cells.T)]).any()   # the neck is a cut cell
    assert not (L.corridor_mask("left") & L.corridor_mask("right")).any()


def test_layout_rejects_a_second_entrance():
    with pytest.raises(ValueError, match="disconnect"):
        GridLayout(halls=(((1, 19), (1, 1)), ((1, 19), (14, 14)), ((9, 9), (15, 15))))


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="variant"):
        e1_layout("wide")
    L = e1_layout()
    with pytest.raises(ValueError, match="noise"):
        rollout(L.free, (10, 1), [L.goal], np.random.default_rng(0), noise=1.5)
    with pytest.raises(ValueError, match="regime"):
        generate_regime(L, "C")
    with pytest.raises(ValueError, match="waypoint"):
        executor_swap(L, (5, 5))
    with pytest.raises(ValueError, match="r_from"):
        e1.goal_nodes(L, np.array([[10, 18]]), "door")


def test_b_and_blk_identical_by_construction():
    """Not evidence (rem:mech-inv-scope (ii)); a regression guard for the construction."""
    tB = e1.regime_data("literal", "B")[1]
    tBLK = e1.regime_data("literal", "BLK")[1]
    assert all(np.array_equal(a, b) for a, b in zip(tB, tBLK))
    tA = e1.regime_data("literal", "A")[1]
    assert not all(len(a) == len(b) and np.array_equal(a, b) for a, b in zip(tA, tB))


def test_radial_on_covered_cells_matches_bfs_oracle():
    L, trajs, _, _, cells, g = e1.regime_data("literal", "M")
    covered = np.zeros_like(L.free)
    covered[cells[:, 0], cells[:, 1]] = True
    src = e1.goal_nodes(L, cells, "room")
    r, _ = radial_coordinate(g, src)
    oracle = bfs_distance(covered, cells[src])[cells[:, 0], cells[:, 1]]
    np.testing.assert_array_equal(r, oracle)
    coo = g.tocoo()
    G = nx.Graph()
    G.add_edges_from(zip(coo.row.tolist(), coo.col.tolist()))
    assert all(np.abs(cells[a] - cells[b]).sum() == 1 for a, b in G.edges)   # 4-adjacency only
    nxd = nx.multi_source_dijkstra_path_length(G, set(src.tolist()))
    np.testing.assert_array_equal(r, [nxd[i] for i in range(len(cells))])


def test_neck_shell_has_cardinality_one_from_the_room():
    for reg in REGIMES:
        R = e1.readout(e1.PRIMARY, reg)
        assert R.neck_cardinality == 1 and R.neck_is_global_min


def test_kneed_elbow_is_the_lower_edge():
    lif = [0.01, 0.02, 0.03, 0.05, 0.6, 3.0]
    assert e1.kneed_elbow(lif) <= e1.kneedle_elbow(lif)


# ------------------------------------------------------------------ claims and must-FAIL
@pytest.mark.claim("T3.mechinv.e1", expect="PASS")
def test_mechinv_e1_passes_with_paper_ratio_reported(ctx):
    r = _run("T3.mechinv.e1", ctx)
    assert r.verdict is Verdict.PASS, r.evidence.measured
    assert r.evidence.agrees is False          # the paper's ratios do not reproduce (a result)
    ctl = r.evidence.control                   # the no-neck control ran and the check failed there
    assert ctl is not None and ctl["discriminates"] is True and ctl["result"]["passed"] is False
    crit = r.evidence.measured["criterion (strongest at the neck ±1 bin and the sole load-bearing survivor, all 4)"]
    assert crit["tie (counted)"] is True and crit["exact (the paper's literal words)"] is False


@pytest.mark.claim("T3.mechinv.e1", expect="FAIL")
def test_mechinv_e1_fails_when_r_is_measured_from_a_wrong_cell(ctx):
    wrong = lambda graph, goal: radial_coordinate(graph, [0])   # node 0: bottom-left hall cell
    assert _run("T3.mechinv.e1", ctx, radial=wrong).verdict is Verdict.FAIL


@pytest.mark.claim("T3.mechinv.e1", expect="FAIL")
def test_mechinv_e1_fails_when_r_is_measured_from_the_goal_cell(ctx):
    assert _run("T3.mechinv.e1", ctx, goal_from="cell").verdict is Verdict.FAIL


@pytest.mark.claim("T3.mechinv.e1", expect="FAIL")
def test_mechinv_e1_fails_on_broken_elbow(ctx):
    # an elbow above every lifetime: nothing survives
    assert _run("T3.mechinv.e1", ctx, elbow=lambda l: 2 * max(l)).verdict is Verdict.FAIL
    # a plausible-looking wrong rule (median): the neck still survives, the registry catches it
    assert _run("T3.mechinv.e1", ctx, elbow=lambda l: float(np.median(l))).verdict is Verdict.FAIL


@pytest.mark.claim("T3.mechinv.swap", expect="FAIL")
@pytest.mark.claim("T3.mechinv.swap", expect="INCONCLUSIVE")
def test_mechinv_swap_holds_but_cannot_discriminate_and_fails_on_a_wrong_waypoint(ctx):
    r = _run("T3.mechinv.swap", ctx)
    assert r.evidence.passed                     # the counts are the paper's, registry matches
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is False   # non-gate waypoints: same pattern
    assert r.verdict is Verdict.INCONCLUSIVE
    assert r.evidence.inconclusive["category"] == "cannot_discriminate"
    # a waypoint inside the left corridor: the right executor cannot reach it after the block
    assert _run("T3.mechinv.swap", ctx, waypoint=(2, 8)).verdict is Verdict.FAIL


@pytest.mark.claim("T3.mechinv.swap", expect="FAIL")
def test_mechinv_swap_fails_with_an_executor_that_ignores_the_block(ctx):
    def leaky(layout, waypoint, **kw):
        res = executor_swap(layout, waypoint, **kw)
        return type(res)(res.waypoint, res.trials, dict(res.successes, **{"left/blocked": res.trials}),
                         res.infeasible, res.max_steps)
    assert _run("T3.mechinv.swap", ctx, executor=leaky).verdict is Verdict.FAIL


# ------------------------------------------------------------------ load-bearing survivors and controls
def test_load_bearing_uses_the_one_marginal_definition():
    """Primary data: the neck is the sole survivor, at τ; 'tie' (factor 2) counts it as
    load-bearing (it clears the largest sub-threshold persistence by > 3x), the literal 'exact'
    reading calls it marginal, and a tie factor above the measured separation makes it marginal."""
    R = e1.readout(e1.PRIMARY, "M")
    tie = e1.load_bearing(R)
    assert tie["load_bearing_bins"] == [R.neck_bin] and tie["sole_neck"]
    assert tie["neck_over_tau"] == pytest.approx(1.0)
    assert tie["neck_over_next"] > 3.0
    ex = e1.load_bearing(R, rule="exact")
    assert ex["load_bearing_bins"] == [] and not ex["sole_neck"]
    strict = e1.load_bearing(R, tie_factor=1.01 * tie["neck_over_next"])
    assert strict["load_bearing_bins"] == [] and strict["marginal_bins"] == [R.neck_bin]
    assert not e1.e1_statement({reg: e1.readout(e1.PRIMARY, reg) for reg in REGIMES}, rule="exact")["ok"]


def test_open_room_control_world_has_no_neck():
    L = e1.open_room_layout()
    no_neck = L.free.copy()
    no_neck[L.neck] = False
    assert np.isfinite(bfs_distance(no_neck, [L.goal])[tuple(L.start_cells.T)]).all()
    assert L.route_length == 31
    (x0, x1), _ = L.goal_room
    assert L.free[x0:x1 + 1, L.neck[1]].all()
    # everything but the opened row is the E1 grid
    diff = L.free ^ e1_layout().free
    assert set(map(tuple, np.argwhere(diff))) == {(x, L.neck[1]) for x in range(x0, x1 + 1)} - {L.neck}


def test_e1_no_neck_control_fails_there_and_flips_with_a_criterion_that_cannot_fail():
    ctl = e1.e1_no_neck_control()
    assert ctl["discriminates"] is True and ctl["result"]["passed"] is False
    assert {"what", "result", "discriminates"} <= set(ctl)
    always = lambda readouts, **kw: dict(rows={reg: dict(strongest_bin=0, neck_bin=0, hit=True,
                                                         load_bearing_bins=[0], neck_persistence=1.0,
                                                         ok=True) for reg in readouts}, ok=True)
    assert e1.e1_no_neck_control(statement=always)["discriminates"] is False


@pytest.mark.claim("T3.mechinv.e1", expect="INCONCLUSIVE")
def test_mechinv_e1_control_reads_inconclusive_with_a_criterion_that_cannot_fail(ctx):
    def always(readouts, *, rule="tie", tie_factor=2.0):
        st = e1.e1_statement(readouts, rule=rule, tie_factor=tie_factor)
        return dict(st, ok=True)
    r = _run("T3.mechinv.e1", ctx, statement=always)
    assert r.evidence.control["discriminates"] is False
    assert r.verdict is Verdict.INCONCLUSIVE
    assert r.evidence.inconclusive["category"] == "cannot_discriminate"


def test_swap_control_flips_for_an_executor_that_honours_gates():
    L = e1_layout()
    assert not any(e1.is_cut_cell(L, wp) for wp in e1.SWAP_CONTROL_WAYPOINTS.values())
    assert e1.is_cut_cell(L, L.neck)
    ctl = e1.swap_control(L)
    assert ctl["discriminates"] is False         # the real swap: non-gates give 50/50, 0/50, 50/50

    def gate_aware(layout, waypoint, **kw):     # a (hypothetical) swap that fails off the gates
        res = executor_swap(layout, waypoint, **kw)
        if e1.is_cut_cell(layout, waypoint):
            return res
        return type(res)(res.waypoint, res.trials, {k: 0 for k in res.successes}, res.infeasible,
                         res.max_steps)
    assert e1.swap_control(L, executor=gate_aware)["discriminates"] is True
