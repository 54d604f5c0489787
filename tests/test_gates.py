"""The gate readout (Algorithm 1 lines 1–5) on a synthetic walled domain with one door."""
from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from topogates import TrivialZones, build_carrier, discover_gates
from topogates.gates import (DEFAULT_READING, MARGINAL_READINGS, TIE_FACTOR, elbow_tied, marginal_flags,
                             sub_threshold_max)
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
    bmax = max(below) if below else None
    assert g.below_max == bmax and g.config["marginal"] == dict(rule="tie", tie_factor=TIE_FACTOR)
    for gt in g.gates:
        assert np.all((c.radial[gt.nodes] >= gt.radius_lo) & (c.radial[gt.nodes] <= gt.radius_hi))
        # the default "tie" rule: only a survivor at τ can be marginal, and only when it does
        # not clear the largest sub-threshold persistence by TIE_FACTOR (or none is registered)
        tied = gt.persistence == g.tau and (bmax is None or gt.persistence < TIE_FACTOR * bmax)
        assert gt.marginal == tied
        assert gt.marginal == elbow_tied(gt.persistence, g.tau, bmax)
    assert all(not gt.marginal for gt in g.load_bearing)
    assert {id(b) for b in g.marginal} <= {id(b) for b in g.survivors}
    assert len(g.marginal) == sum(gt.marginal for gt in g.gates)
    # the readings: the literal one marks exactly the survivors at τ; none is less strict than it
    exact = g.marginal_under("exact")
    assert exact == [gt.persistence == g.tau for gt in g.gates] and any(exact)
    counts = g.load_bearing_counts()
    assert set(counts) == set(MARGINAL_READINGS) and counts[DEFAULT_READING] == len(g.load_bearing)
    assert counts["exact (paper's literal)"] <= counts["tie x3"] <= counts[DEFAULT_READING] <= counts["tie x1.5"]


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


# ------------------------------------------------------------------ the marginal rule
GIANT4 = dict(persistence=2.006, tau=2.006, below_max=2.006 - 1.358)   # giant task 4: one survivor, gap 1.358


def test_elbow_tied_giant4_like():
    """A single survivor at τ that clears the sub-threshold spectrum (ratio 3.1) is load-bearing
    under the default rule and under factors 1.5 and 3, marginal only under the paper's literal
    reading (pers == τ)."""
    g = GIANT4
    assert elbow_tied(g["persistence"], g["tau"], g["below_max"]) is False
    assert elbow_tied(g["persistence"], g["tau"], g["below_max"], tie_factor=1.5) is False
    assert elbow_tied(g["persistence"], g["tau"], g["below_max"], tie_factor=3.0) is False
    assert elbow_tied(g["persistence"], g["tau"], g["below_max"], tie_factor=3.2) is True
    assert elbow_tied(g["persistence"], g["tau"], g["below_max"], rule="exact") is True


def test_elbow_tied_rules():
    # survivors strictly above τ are never marginal, under either rule
    assert elbow_tied(3.0, 1.0, 0.9) is False and elbow_tied(3.0, 1.0, 0.9, rule="exact") is False
    # at τ and not clearing below_max by the factor: marginal; the boundary is strict (<)
    assert elbow_tied(1.0, 1.0, 0.6) is True              # 1.0 < 2 × 0.6
    assert elbow_tied(1.0, 1.0, 0.5) is False             # 1.0 == 2 × 0.5: clears it
    assert elbow_tied(1.0, 1.0, 0.5, tie_factor=1.5) is False and elbow_tied(1.0, 1.0, 0.7, tie_factor=1.5) is True
    # equality up to rounding: τ computed elsewhere may differ in the last bits
    assert elbow_tied(1.0 + 1e-13, 1.0, 0.9) is True and elbow_tied(1.0 + 1e-13, 1.0, 0.9, rule="exact") is True
    # no sub-threshold candidate: no gap registered -> marginal (sec:method-ph)
    assert elbow_tied(2.0, 2.0, None) is True and elbow_tied(2.0, 2.0, float("nan")) is True
    assert elbow_tied(2.0, 2.0, None, rule="exact") is True
    # no elbow (no candidate): nothing is at τ
    assert elbow_tied(2.0, float("inf"), None) is False
    assert marginal_flags([3.0, 1.0, 1.0], 1.0, 0.6) == [False, True, True]
    assert marginal_flags([3.0, 1.0], 1.0, 0.4) == [False, False]
    assert sub_threshold_max([3.0, 1.0, 0.6, 0.2], 1.0) == 0.6 and sub_threshold_max([3.0, 1.0], 1.0) is None


@pytest.mark.parametrize("kw, name", [(dict(rule="strict"), "rule"), (dict(rule=None), "rule"),
                                      (dict(tie_factor=0.5), "tie_factor"), (dict(tie_factor=float("nan")), "tie_factor"),
                                      (dict(tie_factor="2"), "tie_factor"), (dict(tie_factor=True), "tie_factor")])
def test_elbow_tied_bad_arguments(kw, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        elbow_tied(1.0, 1.0, 0.5, **kw)


@pytest.fixture(scope="module")
def small_carrier():
    return build_carrier(two_rooms().trajectories(np.random.default_rng(13), 60))


def test_discover_gates_marginal_rule(small_carrier):
    c = small_carrier
    tie = discover_gates(c)
    exact = discover_gates(c, marginal_rule="exact")
    loose = discover_gates(c, tie_factor=1.0)              # every survivor at τ above below_max clears it
    assert [g.bin for g in tie.gates] == [g.bin for g in exact.gates] == [g.bin for g in loose.gates]
    assert exact.config["marginal"] == dict(rule="exact", tie_factor=TIE_FACTOR)
    assert [g.marginal for g in exact.gates] == [g.persistence == exact.tau for g in exact.gates]
    assert [g.marginal for g in exact.gates] == tie.marginal_under("exact")
    assert [g.marginal for g in tie.gates] == exact.marginal_under("tie")
    assert [g.marginal for g in loose.gates] == tie.marginal_under("tie", 1.0)
    assert len(exact.marginal) == sum(g.persistence == exact.tau for g in exact.gates) >= 1
    assert len(tie.load_bearing) >= len(exact.load_bearing)
    # a single survivor with a wide gap (as giant task 4): load-bearing under the default only
    one = dataclasses.replace(tie, gates=[dataclasses.replace(tie.gates[0], persistence=tie.tau)],
                              candidates=[b for b in tie.candidates if b.persistence < tie.tau])
    ratio = tie.tau / one.below_max
    assert one.marginal_under("exact") == [True]
    assert one.marginal_under("tie", max(1.0, ratio * 0.99)) == [False]
    assert one.marginal_under("tie", ratio * 1.01) == [True]


def test_discover_gates_bad_marginal_arguments(small_carrier):
    with pytest.raises(ValueError, match="^marginal_rule:"):
        discover_gates(small_carrier, marginal_rule="strict")
    with pytest.raises(ValueError, match="^tie_factor:"):
        discover_gates(small_carrier, tie_factor=0.9)
