"""The gate readout (Algorithm 1 lines 1–5) on a synthetic walled domain with one door."""
from __future__ import annotations

import inspect

import numpy as np
import pytest

from topogates import TrivialZones, build_carrier, discover_gates
from topogates.envs.walled import two_rooms

DOOR = np.array([4.2, 2.0])        # centre of the door of two_rooms()


@pytest.fixture(scope="module", params=[3, 4, 5])
def rooms(request):
    dom = two_rooms()
    trajs = dom.trajectories(np.random.default_rng(request.param), 200)
    c = build_carrier(trajs)
    return dom, c, discover_gates(c)


def test_carrier_respects_walls_and_is_connected(rooms):
    dom, c, _ = rooms
    u, v, _ = c.edges()
    assert not dom.crosses_wall(c.xy[u], c.xy[v]).any()
    assert np.all(np.isfinite(c.radial))


def test_the_door_is_a_gate(rooms):
    _, _, g = rooms
    d = [np.linalg.norm(np.asarray(gt.xy) - DOOR) for gt in g.gates]
    assert d and min(d) < 0.3, [gt.xy for gt in g.gates]


def test_readout_invariants(rooms):
    _, c, g = rooms
    assert len(g.edges) == 65 and g.profile.shape == (64,) and g.detrended.shape == (64,)
    cand = {b.birth_index for b in g.candidates}
    excl = {b.birth_index for b in g.excluded}
    assert not cand & excl and cand | excl == {b.birth_index for b in g.bars}
    surv = [b.persistence for b in g.survivors]
    assert surv and min(surv) == g.tau                       # inclusive rule: τ = smallest survivor
    below = [b.persistence for b in g.candidates if b.persistence < g.tau]
    if below:
        assert g.gap == pytest.approx(g.tau - max(below)) and g.gap > 0
    radii = [gt.radius_lo for gt in g.gates]
    assert radii == sorted(radii)
    for gt in g.gates:
        assert np.all((c.radial[gt.nodes] >= gt.radius_lo) & (c.radial[gt.nodes] <= gt.radius_hi))
        assert gt.marginal == (gt.persistence == g.tau)
    assert all(not gt.marginal for gt in g.load_bearing)


def test_trivial_zones_exclude_the_ends(rooms):
    _, _, g = rooms
    assert g.zones["goal_bins"] == [int(i) for i in np.flatnonzero(np.isfinite(g.profile))[:2]]
    assert all(b.birth_index in set(g.zones["goal_bins"]) | set(g.zones["start_bins"]) for b in g.excluded)
    none = discover_gates(rooms[1], zones=TrivialZones(goal_bins=0, start_quantile=1.0))
    assert len(none.excluded) <= len(g.excluded)


def test_linear_domain_gives_same_valleys():
    dom = two_rooms()
    c = build_carrier(dom.trajectories(np.random.default_rng(9), 80))
    g_log = discover_gates(c, domain="log")
    g_lin = discover_gates(c, domain="linear")
    assert [b.birth_index for b in g_log.bars] == [b.birth_index for b in g_lin.bars]


def test_measures_and_custom_space():
    dom = two_rooms()
    c = build_carrier(dom.trajectories(np.random.default_rng(10), 80))
    for m in ("mvee", "entropy", "cardinality"):
        g = discover_gates(c, measure=m)
        assert np.isfinite(g.tau) or not g.candidates
    g = discover_gates(c, space=c.xy)                    # planar shells
    assert g.config["space"] == "custom"
    g2 = discover_gates(c, space=lambda car: car.xy)
    assert np.array_equal(g.profile, g2.profile, equal_nan=True)


def test_bad_arguments():
    dom = two_rooms()
    c = build_carrier(dom.trajectories(np.random.default_rng(11), 40))
    with pytest.raises(ValueError, match="space"):
        discover_gates(c, space=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="domain"):
        discover_gates(c, domain="exp")
    with pytest.raises(ValueError, match="min_pts"):
        discover_gates(c, min_pts=10**6)
    with pytest.raises(ValueError, match="measure"):
        discover_gates(c, measure="volume")


def test_discovery_takes_no_map():
    """The discovery API never sees the maze map (DESIGN.md; X.layout.N later)."""
    for fn in (discover_gates, build_carrier):
        names = set(inspect.signature(fn).parameters)
        assert not names & {"maze_map", "walls", "map", "domain_map", "layout"}


def test_domain_selects_the_filtered_curve():
    """domain='log' filters log m̂_det itself, 'linear' filters exp(log m̂_det) (mutant G04)."""
    dom = two_rooms()
    c = build_carrier(dom.trajectories(np.random.default_rng(12), 60))
    g_log = discover_gates(c, domain="log")
    g_lin = discover_gates(c, domain="linear")
    np.testing.assert_array_equal(g_log.curve, g_log.detrended)
    np.testing.assert_allclose(g_lin.curve, np.exp(g_lin.detrended))
    assert g_log.config["domain"] == "log" and g_lin.config["domain"] == "linear"
