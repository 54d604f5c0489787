"""E1 grid (T3.mechinv.*): construction invariants, oracles, and must-FAIL tests."""
from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

import theorems
import theorems.t3_e1 as e1
from theorems.claims import Context, Verdict, run_claim
from topogates.carrier import radial_coordinate
from topogates.envs.grid import (GridLayout, REGIMES, bfs_distance, e1_layout, executor_swap,
                                 generate_regime, rollout)

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture
def ctx(tmp_path):
    return Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=tmp_path,
                   quiet=True)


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
def test_mechinv_e1_passes_with_paper_ratio_reported(ctx):
    r = _run("T3.mechinv.e1", ctx)
    assert r.verdict is Verdict.PASS, r.evidence.measured
    assert r.evidence.agrees is False          # the paper's ratios do not reproduce (a result)


def test_mechinv_e1_fails_when_r_is_measured_from_a_wrong_cell(ctx):
    wrong = lambda graph, goal: radial_coordinate(graph, [0])   # node 0: bottom-left hall cell
    assert _run("T3.mechinv.e1", ctx, radial=wrong).verdict is Verdict.FAIL


def test_mechinv_e1_fails_when_r_is_measured_from_the_goal_cell(ctx):
    assert _run("T3.mechinv.e1", ctx, goal_from="cell").verdict is Verdict.FAIL


def test_mechinv_e1_fails_on_broken_elbow(ctx):
    # an elbow above every lifetime: nothing survives
    assert _run("T3.mechinv.e1", ctx, elbow=lambda l: 2 * max(l)).verdict is Verdict.FAIL
    # a plausible-looking wrong rule (median): the neck still survives, the registry catches it
    assert _run("T3.mechinv.e1", ctx, elbow=lambda l: float(np.median(l))).verdict is Verdict.FAIL


def test_mechinv_swap_passes_and_fails_on_a_wrong_waypoint(ctx):
    assert _run("T3.mechinv.swap", ctx).verdict is Verdict.PASS
    # a waypoint inside the left corridor: the right executor cannot reach it after the block
    assert _run("T3.mechinv.swap", ctx, waypoint=(2, 8)).verdict is Verdict.FAIL


def test_mechinv_swap_fails_with_an_executor_that_ignores_the_block(ctx):
    def leaky(layout, waypoint, **kw):
        res = executor_swap(layout, waypoint, **kw)
        return type(res)(res.waypoint, res.trials, dict(res.successes, **{"left/blocked": res.trials}),
                         res.infeasible, res.max_steps)
    assert _run("T3.mechinv.swap", ctx, executor=leaky).verdict is Verdict.FAIL
