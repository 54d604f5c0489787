"""Stored values re-derived (issue #13 item 5): a registry value a verdict rests on,
edited by hand with its manifest line refreshed (so the sha256 check passes), makes the
claim FAIL, naming the JSON path. Each test edits a copy of registries/ in tmp_path
(``theorems.rederive.edited_registry_copy``); the repository's registries are only read.

T3.hierarchy's test lives in tests/test_t3_hierarchy.py (it reuses that file's memoised
hierarchy), X.operating_point's in tests/test_x_operating_point.py (its faked evidence)."""
from __future__ import annotations

import dataclasses

import pytest

import theorems
from theorems import rederive
from theorems.claims import Context, Verdict, run_claim
from theorems.store import Diff, Mismatch, compare

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
REG = ROOT / "registries"


def _ctx(tmp_path, name, edit, *, mode="quick", cache_dir=None, **kw):
    reg = rederive.edited_registry_copy(REG, tmp_path / "registries", name, edit)
    return Context(seed=0, mode=mode, registry_dir=reg, cache_dir=cache_dir or tmp_path / "cache",
                   quiet=True, **kw)


def _text(r) -> str:
    ev = r.evidence
    return f"{ev.measured!r}\n{ev.explanation}"


def _assert_fails_naming(r, path, frozen=None):
    assert r.verdict is Verdict.FAIL, (r.verdict, r.evidence.measured)
    text = _text(r)
    assert path in text, text
    if frozen is not None:
        assert f"{path}: frozen {frozen!r}" in text, text


# --------------------------------------------------------------------------- helpers


def test_paths_are_rendered_under_values():
    assert rederive.values_path("$.a.b[2]") == "$.values.a.b[2]"
    assert rederive.values_path("$.values.a") == "$.values.a"          # store's own root kept
    assert rederive.values_path("$.provenance.data_sha256.x") == "$.provenance.data_sha256.x"
    d = compare({"a": {"tau": 4.0}}, {"a": {"tau": 5.0}})
    assert "$.values.a.tau: frozen 4.0, recomputed 5.0" in rederive.describe(d)
    assert "all 1 stored values match" in rederive.describe(compare({"a": 1}, {"a": 1}))


def test_compare_at_restricts_to_the_recomputed_entries():
    frozen = {"tasks": {"a": {"x": 1}, "b": {"x": 2}}, "other": 3}
    assert rederive.compare_at(frozen, ("tasks",), {"a": {"x": 1}}).ok
    d = rederive.compare_at(frozen, ("tasks",), {"a": {"x": 9}, "c": {"x": 1}})
    assert {m.path for m in d.mismatches} == {"$.tasks.a.x", "$.tasks.c"}


def test_merge_adds_counts():
    m = Mismatch("$.a", 1, 2, 1.0, 1.0, "x")
    d = rederive.merge(Diff(3, 1, 1.0, 1.0, (m,)), Diff(2, 0, 0.0, 0.0, ()))
    assert (d.n_compared, d.n_differ, d.mismatches) == (5, 1, (m,))


def test_edited_copy_passes_the_manifest_check(tmp_path):
    from theorems.store import read_registry
    reg = rederive.edited_registry_copy(REG, tmp_path / "r", "t3_elbow",
                                        lambda v: v["elbow_counterexample"].update(tau=5.0))
    assert read_registry("t3_elbow", registry_dir=reg).values["elbow_counterexample"]["tau"] == 5.0


# --------------------------------------------------------------------------- t3_elbow (the example)


@pytest.mark.claim("T3.lem.elbow", expect="FAIL")
@pytest.mark.claim("T3.rem.elbow_conservative", expect="REFUTED")
def test_elbow_tau_edit_fails_naming_the_path(tmp_path):
    ctx = _ctx(tmp_path, "t3_elbow", lambda v: v["elbow_counterexample"].update(tau=5.0), max_examples=30)
    _assert_fails_naming(run_claim(CLAIMS["T3.lem.elbow"], ctx), "$.values.elbow_counterexample.tau",
                         frozen=5.0)
    # the other pin's claim does not rest on it (quick mode re-derives only its own pin)
    assert run_claim(CLAIMS["T3.rem.elbow_conservative"], ctx).verdict is Verdict.REFUTED


@pytest.mark.claim("T3.lem.elbow", expect="FAIL")
def test_elbow_all_mode_reruns_the_writer(tmp_path):
    """In mode 'all' the seeded search is re-run: an edit the pin's own τ cannot reveal
    (the other pin's spectrum) is found by the whole-registry comparison."""
    ctx = _ctx(tmp_path, "t3_elbow", lambda v: v["conservative_counterexample"]["false"].__setitem__(0, 0.1),
               mode="all", max_examples=30)
    _assert_fails_naming(run_claim(CLAIMS["T3.lem.elbow"], ctx),
                         "$.values.conservative_counterexample.false[0]")


@pytest.mark.claim("T3.lem.elbow", expect="REFUTED")
def test_elbow_unedited_copy_keeps_its_verdict_and_says_what_was_rederived(tmp_path):
    ctx = _ctx(tmp_path, "t3_elbow", lambda v: None, max_examples=30)
    r = run_claim(CLAIMS["T3.lem.elbow"], ctx)
    assert r.verdict is Verdict.REFUTED
    assert "quick mode" in r.evidence.measured["stored values"]


# --------------------------------------------------------------------------- t2_filter, t2_operating_point


@pytest.mark.claim("T2.filter.soundness", expect="FAIL")
def test_t2_soundness_pin_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "t2_filter", lambda v: v["counterexample"].update(chord_length=0.79), max_examples=20)
    _assert_fails_naming(run_claim(CLAIMS["T2.filter.soundness"], ctx), "$.values.counterexample.chord_length")


@pytest.mark.claim("T2.filter.soundness.depth", expect="FAIL")
def test_t2_depth_pin_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "t2_filter", lambda v: v["depth_counterexample"].update(R_k=0.3), max_examples=20)
    _assert_fails_naming(run_claim(CLAIMS["T2.filter.soundness.depth"], ctx),
                         "$.values.depth_counterexample.R_k", frozen=0.3)


@pytest.mark.claim("T2.operating_point", expect="FAIL")
def test_t2_operating_point_edit_fails(tmp_path, pointmaze_ctx):
    def edit(v):
        v["two_rooms_200traj"]["deleted"] += 1
    ctx = _ctx(tmp_path, "t2_operating_point", edit, cache_dir=pointmaze_ctx.cache_dir)   # PointMaze carriers
    _assert_fails_naming(run_claim(CLAIMS["T2.operating_point"], ctx), "$.values.two_rooms_200traj.deleted")


# --------------------------------------------------------------------------- e1_grid


@pytest.mark.claim("T3.mechinv.swap", expect="FAIL")
def test_e1_swap_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "e1_grid", lambda v: v["swap"].update(max_steps=201))
    _assert_fails_naming(run_claim(CLAIMS["T3.mechinv.swap"], ctx), "$.values.swap.max_steps", frozen=201)


@pytest.mark.claim("T3.mechinv.e1", expect="FAIL")
def test_e1_construction_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "e1_grid", lambda v: v["construction"]["literal"]["M_split"].update(left=0))
    _assert_fails_naming(run_claim(CLAIMS["T3.mechinv.e1"], ctx),
                         "$.values.construction.literal.M_split.left", frozen=0)


# --------------------------------------------------------------------------- T5 registries (quick: no cache needed)


@pytest.mark.claim("T1.empirical.descent", "T5.net_progress", "T5.success", expect="FAIL")
def test_success_pool_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "pointmaze_success", lambda v: v["mazes"]["position/large"].update(sr=99.0))
    for cid in ("T5.success", "T1.empirical.descent", "T5.net_progress"):
        _assert_fails_naming(run_claim(CLAIMS[cid], ctx), "$.values.mazes.position/large.sr", frozen=99.0)


@pytest.mark.claim("T5.delta.closure", expect="FAIL")
def test_closure_pooled_ratio_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "delta_closure", lambda v: v["pooled"]["all"].update(ratio=1.06))
    _assert_fails_naming(run_claim(CLAIMS["T5.delta.closure"], ctx), "$.values.pooled.all.ratio", frozen=1.06)


@pytest.mark.claim("T5.p_anchor", expect="FAIL")
def test_anchoring_cell_bound_edit_fails(tmp_path):
    ctx = _ctx(tmp_path, "anchoring", lambda v: v["cells"]["position/large/3"].update(cp95=1e-5))
    _assert_fails_naming(run_claim(CLAIMS["T5.p_anchor"], ctx), "$.values.cells.position/large/3.cp95")


# --------------------------------------------------------------------------- PointMaze data (pointmaze_ctx)


@pytest.mark.claim("T3.d.detection", expect="FAIL")
def test_gate_registry_edit_fails(pointmaze_ctx, tmp_path):
    reg = rederive.edited_registry_copy(REG, tmp_path / "registries", "t3_gates",
                                        lambda v: v["tasks"]["large/2"].update(tau=v["tasks"]["large/2"]["tau"] * 1.01))
    ctx = dataclasses.replace(pointmaze_ctx, registry_dir=reg)
    _assert_fails_naming(run_claim(CLAIMS["T3.d.detection"], ctx), "$.values.tasks.large/2.tau")


def test_success_carrier_audit_recomputed_in_all_mode(pointmaze_ctx, tmp_path):
    """Mode 'all': the position carriers' audits are recomputed for every task (the cached
    carriers T3 uses), so an edited count is found where no per-episode record sees it."""
    import theorems.t5_cascade as t5
    reg = rederive.edited_registry_copy(REG, tmp_path / "registries", "pointmaze_success",
                                        lambda v: v["carriers"]["position/giant/4"].update(wall_crossing_edges=1))
    ctx = dataclasses.replace(pointmaze_ctx, registry_dir=reg, mode="all")
    diff, how = t5.stored_values_check(ctx, "pointmaze_success")
    assert [m.path for m in diff.mismatches] == ["$.carriers.position/giant/4.wall_crossing_edges"], \
        rederive.describe(diff)
    assert "position carriers of every task" in how
    # quick mode reads the count as stored, but its CP95 bound, re-derived from it, differs
    quick, how_q = t5.stored_values_check(dataclasses.replace(ctx, mode="quick"), "pointmaze_success")
    assert "quick mode" in how_q
    assert [m.path for m in quick.mismatches] == ["$.carriers.position/giant/4.cp95_crossing"]
