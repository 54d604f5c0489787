"""T3 gate registry on PointMaze (theorems.t3_gates): every claim is shown to FAIL on a
deliberately wrong implementation or input. Reads the cached D⁺ / carriers of the
repository's data cache (``python verify.py --all`` once); skipped when it is absent."""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import theorems
import theorems.t3_gates as t3g
from theorems.claims import Verdict, run_claim
from topogates.envs.pointmaze import UNITS, MazeGeometry
from topogates.gates import discover_gates

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ctx(pointmaze_ctx):
    return pointmaze_ctx


@pytest.fixture(scope="module")
def medium1(ctx):
    D = t3g._data(ctx)[("medium", 1)]
    s, g = D["cells"]
    entry, ro = t3g.task_readout(D["carrier"], D["trajs"], D["geom"], s, g)
    return entry, ro, D


def _v(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


# ------------------------------------------------------------------ map-side helpers
def test_must_pass_cells_corridor():
    # 1×5 corridor inside walls: every interior cell is must-pass
    m = np.ones((3, 7), int)
    m[1, 1:6] = 0
    g = MazeGeometry.of(m)
    assert t3g.must_pass_cells(g, (1, 1), (1, 5)) == [[1, 2], [1, 3], [1, 4]]
    assert t3g.necks([[1, 2], [1, 3], [1, 4]]) == [[[1, 2], [1, 3], [1, 4]]]
    # a loop: no must-pass cell
    m = np.ones((5, 5), int)
    m[1:4, 1:4] = 0
    m[2, 2] = 1
    assert t3g.must_pass_cells(MazeGeometry.of(m), (1, 1), (3, 3)) == []
    with pytest.raises(ValueError):
        t3g.must_pass_cells(MazeGeometry.of(m), (2, 2), (3, 3))


# ------------------------------------------------------------------ T3.d.detection
def test_detection_function_fails_on_displaced_gate(medium1):
    entry, _, D = medium1
    ok = t3g.detection(entry, D["geom"], D["carrier"])
    assert ok["recall"] == 1.0 and ok["precision"] == 1.0
    moved = dict(entry, survivors=[dict(s, xy=[s["xy"][0] + 3 * UNITS.gate_radius + 1.0, s["xy"][1]])
                                   for s in entry["survivors"]])
    bad = t3g.detection(moved, D["geom"], D["carrier"])
    assert bad["recall"] < 1.0 and bad["precision"] < 1.0


def no_gates(carrier, **kw):
    """A readout that certifies nothing (τ above every bar): every neck is missed."""
    ro = discover_gates(carrier, **kw)
    return dataclasses.replace(ro, tau=float("inf"), survivors=[], marginal=[], gates=[], gap=None)


def test_detection_fails_without_gates(ctx):
    r = _v("T3.d.detection", ctx, discover=no_gates)
    assert r.verdict == Verdict.FAIL
    found, total = r.evidence.measured["recall (necks outside trivial zones)"].split("/")
    assert int(found) == 0 < int(total)


# ------------------------------------------------------------------ T3.b.separation
def test_separation_detects_jump_edges(medium1):
    entry, ro, D = medium1
    car = D["carrier"]
    rows = t3g.separation(car, ro, entry, D["geom"])
    assert rows and all(x["separated"] for x in rows if x["reach_before"] > 0)
    # splice in edges from outer nodes straight to the goal set: the shell is jumped
    g = ro.load_bearing[0]
    outer = np.flatnonzero(car.radial >= g.radius_hi)[:50]
    tgt = np.resize(car.goal_nodes, outer.size)
    A = car.graph.tocsr() + sp.csr_matrix((np.full(2 * outer.size, 10.0),
                                           (np.r_[outer, tgt], np.r_[tgt, outer])), shape=car.graph.shape)
    bad = dataclasses.replace(car, graph=A.tocsr())
    rows = t3g.separation(bad, ro, entry, D["geom"])
    assert any(not x["separated"] and x["jump_edges"] > 0 for x in rows)


def no_removal(carrier, readout, entry, geom):
    """Wrong check: "removes" nothing, so the outer set still reaches V_g."""
    return [dict(x, reach_after=x["reach_before"], separated=False)
            for x in t3g.separation(carrier, readout, entry, geom)]


def test_separation_claim_fails(ctx):
    assert _v("T3.b.separation", ctx).verdict == Verdict.PASS
    assert _v("T3.b.separation", ctx, separate=no_removal).verdict == Verdict.FAIL


# ------------------------------------------------------------------ T3.c.cheeger
def test_cheeger_fails_on_wrong_spectrum(ctx):
    wrong = functools.partial(t3g.cheeger_witness, eig=lambda N: (1.0, np.arange(N.shape[0], dtype=float)))
    r = _v("T3.c.cheeger", ctx, witness=wrong)
    assert r.verdict == Verdict.FAIL


# ------------------------------------------------------------------ X.layout.N
def discover_with_map(carrier, *, maze=None, **kw):
    return discover_gates(carrier, **kw)


def noisy_discover(carrier, **kw):
    """Not deterministic: the readout of the same data differs between calls."""
    noisy_discover.calls = getattr(noisy_discover, "calls", 0) + 1
    return discover_gates(carrier, bins=64 + noisy_discover.calls % 2, **kw)


def test_layout_n_fails(ctx):
    assert _v("X.layout.N", ctx, discover=discover_with_map).verdict == Verdict.FAIL
    assert _v("X.layout.N", ctx, discover=noisy_discover).verdict == Verdict.FAIL


# ------------------------------------------------------------------ X.layout.AB
def test_layout_ab_fails_when_gates_ignore_the_data(ctx):
    D = t3g._data(ctx)[("medium", 3)]
    s, g = D["cells"]
    entry, ro = t3g.task_readout(D["carrier"], D["trajs"], D["geom"], s, g)
    ok = t3g.layout_ab(ctx, D, "medium/3", entry, ro)
    assert ok is not None and all(b["disappeared"] for b in ok["blocks"] if b["corridor_gates"])
    frozen = t3g.layout_ab(ctx, D, "medium/3", entry, ro, discover=lambda car: ro)
    assert any(b["corridor_gates"] and not b["disappeared"] for b in frozen["blocks"])


def test_layout_ab_claim_fails_without_gates(ctx):
    r = _v("X.layout.AB", ctx, discover=no_gates)
    assert r.verdict == Verdict.FAIL
    assert r.evidence.measured["other route persist @1.5"].startswith("0/")


# ------------------------------------------------------------------ positive runs
def test_cheeger_and_layout_n_pass(ctx):
    assert _v("T3.c.cheeger", ctx).verdict == Verdict.PASS
    assert _v("X.layout.N", ctx).verdict == Verdict.PASS
