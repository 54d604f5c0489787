"""theorems.t3_mechinv: lem:mech-inv live across embodiments (issue 16).

Fast and cache-free: a real carrier built on synthetic trajectories in a strip (r grows with
x), stub readouts carrying real :class:`topogates.gates.Gate` objects, and the claims run
with injected ``data`` / ``discover``. Each claim is shown to report FAIL on a deliberately
wrong input, and its control to flip."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import theorems.t3_mechinv as M
from theorems.claims import Context, Verdict, run_claim
from theorems.embodiments import EMBODIMENTS
from topogates.gates import Gate

R = M.RADIUS


@pytest.fixture(scope="module")
def strip(strip_carrier):
    """conftest's strip carrier (r grows with x) and its trajectories."""
    return strip_carrier


def _gate_at(car, x0: float) -> Gate:
    """A gate whose shell is the r-range of the carrier nodes with x in [x0, x0 + 0.1)."""
    sel = (car.xy[:, 0] >= x0) & (car.xy[:, 0] < x0 + 0.1)
    lo, hi = float(car.radial[sel].min()), float(car.radial[sel].max()) + 1e-9
    nodes = np.flatnonzero((car.radial >= lo) & (car.radial < hi))
    return Gate(bin=0, persistence=1.0, radius_lo=lo, radius_hi=hi,
                xy=tuple(float(v) for v in np.median(car.xy[nodes], axis=0)), nodes=nodes)


def _readout(gates):
    return SimpleNamespace(load_bearing=list(gates), gates=list(gates), candidates=[], tau=1.0,
                           zones={"goal_bins": [], "rho_start": np.inf}, edges=np.array([0.0, 1.0]))


def _data(strip, tasks=((("medium", 1)),)):
    car, trajs = strip
    return {(e, m, t): dict(carrier=car, trajs=trajs, sha=f"{e}{m}{t}", success_fraction=1.0, env_steps=0)
            for e in EMBODIMENTS for m, t in tasks}


def _ctx(tmp_path):
    return Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "cache", quiet=True)


# ----------------------------------------------------------------------------- match_stats
def test_match_stats_reads_chain_isolation_as_the_paper_defines_it():
    P = np.array([[0.0, 0.0], [5.0, 0.0]])
    Q = np.array([[0.1, 0.0], [-0.1, 0.0], [9.0, 9.0]])          # two match P[0], one matches nothing
    s = M.match_stats(P, Q, radius=0.5)
    assert s["prec"] == pytest.approx(2 / 3)                    # fraction of Q matched
    assert s["recall_mean"] == pytest.approx(1.0)               # (2 + 0) / 2 NN matches per P
    assert s["coverage"] == pytest.approx(0.5) and not s["coincide"]
    assert M.match_stats(P, P + 0.2, radius=0.5)["coincide"]
    e = M.match_stats(np.zeros((0, 2)), np.zeros((0, 2)))
    assert e["coincide"] and e["empty"]
    assert not M.match_stats(P, np.zeros((0, 2)))["coincide"]


def test_live_rule_needs_every_pair_and_a_non_empty_statement():
    ok = {"a": dict(coincide=True, empty=False), "b": dict(coincide=True, empty=True)}
    assert M.live_rule(ok)["passed"]
    assert not M.live_rule({"a": dict(coincide=True, empty=True)})["passed"]
    bad = M.live_rule({**ok, "c": dict(coincide=False, empty=False)})
    assert not bad["passed"] and bad["disagreements"] == ["c"]


# ----------------------------------------------------------------------------- T3.mechinv.live
@pytest.mark.claim("T3.mechinv.live", expect="PASS")
def test_live_passes_on_equal_sets_and_its_random_control_discriminates(strip, tmp_path):
    car, _ = strip
    g = [_gate_at(car, 1.0), _gate_at(car, 2.0)]
    r = run_claim("T3.mechinv.live", _ctx(tmp_path), data=_data(strip), discover=lambda c: _readout(g))
    assert r.verdict is Verdict.PASS
    ev = r.evidence
    assert ev.control["discriminates"] and ev.control["result"]["passing"] <= M.DISCRIMINATES_AT


@pytest.mark.claim("T3.mechinv.live", expect="FAIL")
def test_live_fails_when_one_embodiment_reads_other_gates(strip, tmp_path):
    """A deliberately wrong readout: the third embodiment's gates moved 1.2 cells along the strip."""
    car, _ = strip
    good, moved = [_gate_at(car, 1.0)], [_gate_at(car, 2.2)]
    data = _data(strip)
    discover = lambda c, _n=iter(range(10 ** 6)): _readout(moved if next(_n) % 3 == 2 else good)  # noqa: E731
    ev = M.mechinv_live(_ctx(tmp_path), data=data, discover=discover)
    assert not ev.passed and ev.inconclusive is None
    assert ev.details["disagreements"] == ["gymrobotics~diffdrive/medium/1", "ogbench~diffdrive/medium/1"]
    assert ev.control["discriminates"]                        # the positive control passes
    discover2 = lambda c, _n=iter(range(10 ** 6)): _readout(moved if next(_n) % 3 == 2 else good)  # noqa: E731
    assert run_claim("T3.mechinv.live", _ctx(tmp_path), data=data, discover=discover2).verdict is Verdict.FAIL


@pytest.mark.claim("T3.mechinv.live", expect="FAIL")
def test_live_claim_reports_fail_with_a_broken_matching_rule(strip, tmp_path):
    car, _ = strip
    g = [_gate_at(car, 1.0)]
    broken = lambda per: {**M.live_rule(per), "passed": False, "n_coincide": 0}   # noqa: E731
    r = run_claim("T3.mechinv.live", _ctx(tmp_path), data=_data(strip), discover=lambda c: _readout(g),
                  rule=broken)
    assert r.verdict is Verdict.FAIL


# ----------------------------------------------------------------------------- necessity
def test_shell_crossings_finds_the_crossing_and_the_failures(strip):
    car, trajs = strip
    g = _gate_at(car, 1.5)
    ok = M.shell_crossings(car, [g], trajs)
    assert ok["n"] == len(trajs) and ok["violations"] == 0
    half = M.shell_crossings(car, [g], [t[t[:, 0] > 2.0] for t in trajs])   # stop before the shell
    assert half["violations"] == len(trajs) and half["by_kind"]["above"] == len(trajs)
    # only two samples, on either side of the shell: the interpolation finds the crossing
    two = [np.array([[2.5, 0.25], [0.5, 0.25]])]
    assert M.shell_crossings(car, [g], two)["violations"] == 0
    assert M.shell_crossings(car, [g], two, step=10.0)["by_kind"]["jump"] == 1   # no dense points: a jump


def test_spatial_passage_and_truncate(strip):
    _, trajs = strip
    assert M.spatial_passage(np.array([[1.5, 0.25]]), trajs)["rate"] == 1.0
    assert M.spatial_passage(np.array([[1.5, 3.0]]), trajs)["rate"] == 0.0
    cut = M.truncate(trajs)
    assert all(len(c) == len(t) // 2 for c, t in zip(cut, trajs))


@pytest.mark.claim("T3.mechinv.necessity", expect="PASS")
def test_necessity_passes_on_crossing_paths_and_its_control_discriminates(strip, tmp_path):
    car, _ = strip
    g = [_gate_at(car, 1.0)]
    r = run_claim("T3.mechinv.necessity", _ctx(tmp_path), data=_data(strip), discover=lambda c: _readout(g))
    assert r.verdict is Verdict.PASS and r.evidence.control["discriminates"]


@pytest.mark.claim("T3.mechinv.necessity", expect="FAIL")
def test_necessity_reports_fail_with_a_wrong_crossing_test(strip, tmp_path):
    """A deliberately wrong implementation: r read at the samples of every 40th point only."""
    car, _ = strip
    g = [_gate_at(car, 1.0)]

    def sparse(carrier, gates, trajs, **kw):
        return M.shell_crossings(carrier, gates, [t[::40] for t in trajs], step=1e9)
    ev = M.mechinv_necessity(_ctx(tmp_path), data=_data(strip), discover=lambda c: _readout(g), crossings=sparse)
    assert not ev.passed
    r = run_claim("T3.mechinv.necessity", _ctx(tmp_path), data=_data(strip), discover=lambda c: _readout(g),
                  crossings=sparse)
    assert r.verdict is Verdict.FAIL


def test_shell_crossings_with_known_radii_equals_the_query_and_checks_the_shape(strip):
    car, trajs = strip
    g = [_gate_at(car, 1.0), _gate_at(car, 2.0)]
    cut = [t[t[:, 0] > 1.5] for t in trajs]
    r = M._anchor_r(car, np.concatenate(cut), __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(car.coords))
    assert M.shell_crossings(car, g, cut, r=r) == M.shell_crossings(car, g, cut)
    with pytest.raises(ValueError, match="r: expected"):
        M.shell_crossings(car, g, cut, r=r[:-1])
    assert M.node_spacing(car) == M.node_spacing(car) > 0
