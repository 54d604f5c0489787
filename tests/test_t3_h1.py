"""H1 (T3.h1.*): homology and winding units with independent oracles, must-FAIL tests."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

import theorems
from theorems.claims import Verdict, run_claim
from topogates.homology import (H1Barcode, coverage_filtration, cubical_h1, cumulative_winding,
                                geometric_lock, h1_barcode, rasterize, route_signature,
                                winding_lock, winding_number)

pytestmark = pytest.mark.ctx(max_examples=20)

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _run(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


def circle(r=1.0, c=(0.0, 0.0), turns=1, m=64):
    a = np.linspace(0, 2 * np.pi * turns, m * abs(turns) + 1)[:-1]
    return np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)])


# ------------------------------------------------------------------ units and oracles
def test_winding_of_circles_and_branch_cut():
    assert winding_number(circle(), (0, 0), closed=True) == pytest.approx(1.0, abs=1e-12)
    assert winding_number(circle(turns=-2), (0, 0), closed=True) == pytest.approx(-2.0, abs=1e-12)
    assert winding_number(circle(c=(5, 0)), (0, 0), closed=True) == pytest.approx(0.0, abs=1e-12)
    # without the branch-cut correction the sum telescopes: a full turn reads as 0
    assert winding_number(circle(), (0, 0), closed=True, branch_cut=False) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(cumulative_winding(circle(), (0, 0))[-1] * 64 / 63, 1.0, atol=1e-12)


def test_route_signature_opposite_sides():
    above = np.array([[-3, 0], [-2, 1.5], [0, 2], [2, 1.5], [3, 0]], float)
    below = above * [1, -1]
    assert route_signature(above, above, (0, 0)) == 0
    assert abs(route_signature(below, above, (0, 0))) == 1


def test_winding_rejects_path_through_hole():
    with pytest.raises(ValueError, match="coincides"):
        winding_number([[0, 0], [1, 1]], (0, 0))


def test_rasterize_budget_and_errors():
    pts = np.random.default_rng(0).uniform(0, 200, (500, 2))
    R = rasterize(pts)
    assert R.rescaled and R.h > 0.5 and R.mask.size <= 30_000
    assert not rasterize(pts[:10] / 100).rescaled
    with pytest.raises(ValueError, match="h:"):
        rasterize(pts, h=0)
    with pytest.raises(ValueError, match="xy"):
        rasterize(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="dilation"):
        coverage_filtration(R, -1)


@pytest.mark.parametrize("holes", [[(10, 10, 4)], [(8, 8, 3), (25, 12, 5)], []])
def test_cubical_h1_matches_complement_components(holes):
    """Oracle (planar duality): #finite H1 bars born at 0 = #bounded 4-connected empty
    components; each dies at the largest distance inside its (convex) component."""
    occ = np.ones((40, 24), bool)
    for cx, cy, r in holes:
        i, j = np.mgrid[0:40, 0:24]
        occ &= (i - cx) ** 2 + (j - cy) ** 2 > r * r
    occ[[0, -1], :] = False
    occ[:, [0, -1]] = False                     # the unbounded component touches the border
    f = ndimage.distance_transform_edt(~occ)
    iv, _, n_ess = cubical_h1(f)
    lab, n = ndimage.label(~occ)
    border = set(np.unique(np.r_[lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    bounded = [k for k in range(1, n + 1) if k not in border]
    assert n_ess == 0
    assert len(iv) == len(bounded) and np.all(iv[:, 0] == 0)
    np.testing.assert_allclose(sorted(iv[:, 1]), sorted(f[lab == k].max() for k in bounded))


def test_barcode_dominance_rule():
    R = rasterize(np.zeros((1, 2)))
    mk = lambda life: H1Barcode(np.column_stack([np.zeros(len(life)), life]), np.asarray(life, float),
                                np.zeros((len(life), 2)), R)
    assert mk([2.0, 0.9]).dominant() and not mk([2.0, 1.1]).dominant() and not mk([0.5]).dominant()


def test_locks_on_a_dithering_path():
    hole = (0.0, 0.0)
    up = np.column_stack([np.linspace(-3, 3, 30), 2 - (np.linspace(-3, 3, 30) / 3) ** 2 * 2])
    lo = up * [1, -1]
    a = [winding_number(up, hole), winding_number(lo, hole)]
    t = np.linspace(0, 6 * np.pi, 200)
    dither = np.column_stack([np.full(200, -3.0), 1.5 * np.sin(t)])
    path = np.vstack([dither, up])
    assert np.all(winding_lock(path, hole, a, 0) == 0)
    assert (np.diff(geometric_lock(path, [up, lo], 0, margin=0.5)) != 0).sum() > 0
    with pytest.raises(ValueError, match="initial"):
        winding_lock(path, hole, a, 2)
    assert winding_lock(path, hole, [0.1, 0.2], 0) is None      # not discriminating


# ------------------------------------------------------------------ claims and must-FAIL
def keeps_essential(xy, **kw):
    """Wrong readout: every interval GUDHI reports, essential ones included (no dimension filter)."""
    import gudhi
    R = rasterize(xy)
    f, _ = coverage_filtration(R)
    cc = gudhi.CubicalComplex(top_dimensional_cells=f)
    iv = np.array([b for _, b in cc.persistence()], float)
    life = iv[:, 1] - iv[:, 0]
    order = np.argsort(-life)
    return H1Barcode(iv[order], life[order], np.zeros((len(iv), 2)), R)


@pytest.mark.claim("T3.h1.annulus", expect="FAIL")
@pytest.mark.claim("T3.h1.annulus", expect="PASS")
def test_annulus_passes_and_fails_when_the_essential_interval_is_kept(ctx):
    assert _run("T3.h1.annulus", ctx).verdict is Verdict.PASS
    assert _run("T3.h1.annulus", ctx, barcode=keeps_essential).verdict is Verdict.FAIL


@pytest.mark.claim("T3.h1.maze", expect="FAIL")
@pytest.mark.claim("T3.h1.maze", expect="PASS")
def test_maze_passes_and_fails_on_wrong_readouts(ctx):
    assert _run("T3.h1.maze", ctx).verdict is Verdict.PASS
    assert _run("T3.h1.maze", ctx, barcode=keeps_essential).verdict is Verdict.FAIL
    # a raster too coarse for the corridors (h = 3 maze units): the hole closes
    assert _run("T3.h1.maze", ctx, barcode=lambda xy: h1_barcode(xy, h=3.0)).verdict is Verdict.FAIL


@pytest.mark.claim("T3.h1.winding", expect="FAIL")
@pytest.mark.claim("T3.h1.winding", expect="PASS")
def test_winding_passes_and_fails_without_branch_cut(ctx):
    assert _run("T3.h1.winding", ctx).verdict is Verdict.PASS
    nb = lambda path, hole, closed=False: winding_number(path, hole, closed=closed, branch_cut=False)
    nbc = lambda path, hole: cumulative_winding(path, hole, branch_cut=False)
    assert _run("T3.h1.winding", ctx, winding_fn=nb).verdict is Verdict.FAIL
    assert _run("T3.h1.winding", ctx, cumulative=nbc).verdict is Verdict.FAIL


@pytest.mark.claim("T3.h1.winding", expect="FAIL")
def test_winding_fails_for_a_lock_without_hysteresis(ctx):
    no_hyst = lambda *a, **kw: winding_lock(*a, **{**kw, "hysteresis": 1e-6})
    assert _run("T3.h1.winding", ctx, lock=no_hyst).verdict is Verdict.FAIL


# ------------------------------------------------------------------ controls
@pytest.mark.claim("T3.h1.annulus", expect="PASS")
def test_annulus_control_present_and_discriminates(ctx):
    r = _run("T3.h1.annulus", ctx)
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is True
    assert ctl["result"]["passed (cases)"] == "0/6"
    assert {c["kind"] for c in ctl["result"]["cases"]} == {"disc", "cut annulus"}


def test_annulus_control_flips_for_a_check_that_cannot_fail(ctx):
    from theorems.t3_h1 import annulus_control, cut_annulus_points
    always = lambda case, barcode: (True, dict(top=1.0, second=0.0, n_bars=1, expected=[0, 1]))
    assert annulus_control(ctx, check=always)["discriminates"] is False
    # the same per-case check: holds on an annulus, fails on the same draw with a wedge cut out
    # (its only bar is born late, when the thickening bridges the cut: not a hole of the coverage)
    from theorems.t3_h1 import _annulus_ok
    case = dict(r_in=5.0, width=2.0, noise=0.05, density=5.0, centre=(0.0, 0.0), scale=1.0, seed=7)
    assert _annulus_ok(case, h1_barcode)[0]
    ok, info = _annulus_ok(dict(case, gap=np.pi / 2), h1_barcode)
    assert not ok and info["birth"] != 0.0
    pts = cut_annulus_points(np.random.default_rng(7), 5.0, 2.0, 0.05, 5.0, np.pi / 2)
    assert not (np.mod(np.arctan2(pts[:, 1], pts[:, 0]), 2 * np.pi) < np.pi / 2).any()


@pytest.mark.claim("T3.h1.maze", expect="PASS")
def test_maze_control_present_and_discriminates(ctx):
    r = _run("T3.h1.maze", ctx)
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is True
    assert set(ctl["result"]) == {"above only", "below only"}
    assert all(not v["passed"] and v["n_trajectories"] > 0 for v in ctl["result"].values())


def test_maze_control_flips_for_a_check_that_cannot_fail(ctx):
    from theorems.t3_h1 import maze_control, maze_data
    trajs = maze_data(ctx)
    always = lambda sub, barcode: (True, {"full": {"dominant": True, "n_bars": 1}}, 3)
    assert maze_control(trajs, check=always)["discriminates"] is False
    assert maze_control(trajs)["discriminates"] is True


@pytest.mark.claim("T3.h1.winding", expect="PASS")
def test_winding_control_present_and_discriminates(ctx):
    r = _run("T3.h1.winding", ctx)
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is True and ctl["result"]["passed"] is False
    assert ctl["result"]["winding switches on dithering paths"] > 0


def test_winding_control_flips_for_a_check_that_cannot_fail():
    from theorems.t3_h1 import winding_control
    always = lambda *a, **kw: {"ok": True, "winding switches": 0, "control": []}
    assert winding_control([], [], (0.0, 0.0), [0.0, 1.0], [], [0, 1], check=always)["discriminates"] is False
