"""The audits: theorem-to-code map (and its CI gate), paper arithmetic, fault injection."""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

import theorems
from audits import mutation as mu
from theorems import paper_arithmetic as pa
from audits import theorem_map as tm
from theorems.claims import ClaimRegistry, Context, DeclaredClaim, Evidence, Verdict, declared_claims, run_claim

ROOT = Path(__file__).resolve().parents[1]
CLAIMS = theorems.load_claims()
A_CLAIMS = [c.id for c in CLAIMS if c.id.startswith("A.arith.")]


# =========================================================================== theorem map


def test_ci_gate_no_dangling_code_and_every_registered_claim_has_a_negative_test():
    """The CI gate: registered claims only (TODO rows never fail it)."""
    static = tm.audit_static(CLAIMS, declared_claims())
    gate = tm.gate_problems(static)
    assert not gate, "\n".join(p["message"] for p in gate)


def test_index_reads_the_markers_of_the_existing_tests():
    idx = tm.collect_tests()
    assert idx.available, idx.reason
    assert "tests/test_t1.py::test_eta_range_fails_on_signed_rectitude" in idx.negative("T1.eta.range")
    assert "tests/test_claims.py::test_property_claim[T1.eta.range]" in idx.positive("T1.eta.range")  # kind P
    assert "tests/test_t2.py::test_consistency_and_label_fail_on_wall_blind_graph" in idx.negative("T2.label")
    assert "tests/test_t2.py::test_depth_refuted_and_fails_on_misplaced_probes" in \
        idx.positive("T2.filter.soundness.depth")                                      # REFUTED counts
    # a test naming a claim without a marker is neither positive nor negative
    assert not any("test_claim_declaration" in n for n in idx.positive("T2.label") + idx.negative("T2.label"))
    assert not idx.errors


def _toy_registry():
    reg = ClaimRegistry()

    @reg.claim("T9.toy.ok", kind="P", paper="toy", statement="ok", code=("theorems.claims.within",))
    def ok(ctx):
        return Evidence(passed=True, measured=1, tried="1")

    @reg.claim("T9.toy.param", kind="P", paper="toy", statement="param", code=("theorems.claims.within",))
    def param(ctx):
        return Evidence(passed=True, measured=1, tried="1")

    @reg.claim("T9.toy.untested", kind="P", paper="toy", statement="no negative test",
               code=("theorems.claims.within",))
    def untested(ctx):
        return Evidence(passed=True, measured=1, tried="1")

    @reg.claim("T9.toy.dangling", kind="P", paper="toy", statement="bad code path",
               code=("topogates.no_such_module.nothing",))
    def dangling(ctx):
        return Evidence(passed=True, measured=1, tried="1")
    return reg


def test_gate_catches_a_missing_negative_test_and_a_dangling_code_path(tmp_path):
    tests = tmp_path / "tests"
    tests.mkdir()
    (tests / "test_toy.py").write_text(textwrap.dedent('''
        import pytest
        from theorems.claims import Verdict, run_claim

        @pytest.mark.claim("T9.toy.ok", expect="FAIL")
        def test_ok_fails_on_broken():
            pass

        @pytest.mark.claim(param="cid", expect="FAIL")
        @pytest.mark.parametrize("cid", ["T9.toy.param", "T9.toy.dangling"])
        def test_param(cid):
            pass

        @pytest.mark.claim("T9.toy.untested", expect=("PASS", "REFUTED"))
        def test_untested_positive_only():
            pass

        def test_mentions_without_marker():
            assert run_claim("T9.toy.untested").verdict is Verdict.FAIL

        @pytest.mark.claim("T9.toy.nonexistent", expect="FAIL")
        def test_names_a_claim_that_does_not_exist():
            pass

        @pytest.mark.claim("T9.toy.ok", expect="FAILED")
        def test_malformed_marker():
            pass
    '''))
    reg = _toy_registry()
    declared = [DeclaredClaim(c.id, "P") for c in reg]
    static = tm.audit_static(reg, declared, tests_dir=tests, registry_dir=tmp_path / "registries",
                             graph=(), out_of_scope={})
    gate = {(p["kind"], p["subject"]) for p in tm.gate_problems(static)}
    assert gate == {("no_negative_test", "T9.toy.untested"), ("dangling_code", "T9.toy.dangling"),
                    ("dangling_test_ref", "T9.toy.nonexistent"),
                    ("bad_test_marker", "tests/test_toy.py::test_malformed_marker")}
    rows = {r["id"]: r for r in static["claims"]}
    assert rows["T9.toy.ok"]["negative_tests"] == ["tests/test_toy.py::test_ok_fails_on_broken"]
    assert rows["T9.toy.param"]["negative_tests"] == ["tests/test_toy.py::test_param[T9.toy.param]"]
    assert rows["T9.toy.untested"]["positive_tests"] == ["tests/test_toy.py::test_untested_positive_only"]
    assert tm.main(["--check", "--json", str(tmp_path / "m.json")]) in (0, 1)   # the CLI runs


def test_graph_table_covers_claims_md_and_labels_exist():
    static = tm.audit_static(CLAIMS, declared_claims())
    table = [p for p in static["problems"] if p["kind"] in ("graph_table", "unknown_label", "unknown_scope_id",
                                                            "scope_contradiction")]
    assert not table, table
    assert tm.node_of("T2.filter.soundness.depth") == "lem:filter"
    assert tm.node_of("A.arith.tables") == "group:A"
    graph = {n.label: n for n in tm.paper_graph(CLAIMS)}
    assert graph["thm:t2"].claims == ("T2.consistency",)
    assert graph["thm:t2"].proof_uses == ("lem:deta", "lem:filter")
    assert graph["lem:deta"].uses == ("def:eta",)                 # a statement-use, not a proof-use
    assert graph["lem:false-valley"].claims == () and graph["lem:false-valley"].proof_uses == ("lem:noise-tail",)


def test_graph_status_rests_on_refuted_and_unencoded_nodes():
    static = tm.audit_static(CLAIMS, declared_claims())
    verdicts = {r["id"]: "PASS" for r in static["claims"] if r["status"] == "registered"}
    verdicts["T2.filter.soundness"] = "REFUTED"
    g = {n["label"]: n for n in tm.build_map(static, verdicts)["nodes"]}
    assert g["def:eta"]["status"] == "checked" and g["thm:t1-app"]["checked"]
    assert g["lem:filter"]["status"] == "refuted"
    assert g["thm:t2"]["own"] == "pass" and g["thm:t2"]["status"] == "blocked"
    assert g["thm:t2"]["rests_on_refuted"] and "lem:filter" in g["thm:t2"]["blocked_by"]
    assert g["cor:label"]["rests_on_refuted"]                        # transitively
    assert g["lem:false-valley"]["own"] == "unencoded" and not g["thm:t3-app"]["checked"]
    assert tm.build_map(static, verdicts)["cycles"] == []             # the proofs form a DAG
    assert tm.find_cycles({"a": ["b"], "b": ["c"], "c": ["a"]}) == [["a", "b", "c", "a"]]
    assert tm.find_cycles({"b": ["c"], "c": ["b", "a"], "a": []}) == [["b", "c", "b"]]
    verdicts["T2.filter.soundness"] = "PASS"
    verdicts["T2.filter.soundness.depth"] = "PASS"
    g = {n["label"]: n for n in tm.build_map(static, verdicts)["nodes"]}
    assert g["thm:t2"]["checked"] == (g["lem:filter"]["checked"] and g["lem:deta"]["checked"])


def test_graph_counts_inconclusive_as_its_own_verdict():
    """INCONCLUSIVE is counted as INCONCLUSIVE (not 'not run'), makes its node incomplete
    (not pass, not refuted) and so blocks the nodes resting on it."""
    static = tm.audit_static(CLAIMS, declared_claims())
    verdicts = {r["id"]: "PASS" for r in static["claims"] if r["status"] == "registered"}
    verdicts["T2.filter.soundness"] = "INCONCLUSIVE"
    gmap = tm.build_map(static, verdicts)
    g = {n["label"]: n for n in gmap["nodes"]}
    assert g["lem:filter"]["counts"]["INCONCLUSIVE"] == 1 and g["lem:filter"]["counts"]["not run"] == 0
    assert g["lem:filter"]["own"] == "incomplete" and not g["lem:filter"]["checked"]
    assert g["thm:t2"]["status"] == "blocked" and not g["thm:t2"]["rests_on_refuted"]
    t = gmap["totals"]
    assert t["INCONCLUSIVE"] == 1 and t["not run"] == 0 and t["PASS"] == t["implemented"] - 1
    assert gmap["claims"]["T2.filter.soundness"]["verdict"] == "INCONCLUSIVE"
    md = tm.render_markdown(static, gmap)
    assert f"REFUTED 0, INCONCLUSIVE 1, SKIP 0, not run 0, TODO {t['TODO']}." in md
    assert "| PASS | FAIL | REFUTED | INCONCLUSIVE | TODO | status |" in md
    assert "| `T2.filter.soundness` | " in md and " | INCONCLUSIVE | lem:filter | " in md


def test_map_outputs(tmp_path):
    static = tm.audit_static(CLAIMS, declared_claims())
    gmap = tm.build_map(static, {})
    md = tm.render_markdown(static, gmap)
    assert "```mermaid" in md and "| `thm:t2` |" in md
    doc = tm.map_json(static, gmap)
    json.dumps(doc, allow_nan=False)
    assert doc["graph"]["totals"]["stated"] >= len(declared_claims())


# =========================================================================== paper arithmetic


@pytest.mark.claim(param="cid", expect="PASS")
@pytest.mark.parametrize("cid", A_CLAIMS)
def test_arithmetic_claim_passes(cid, ctx):
    r = run_claim(CLAIMS[cid], ctx)
    assert r.verdict is Verdict.PASS, (cid, r.error, r.evidence and r.evidence.counterexample)


def _wrong_filter_budget(P, k=12):
    ck = k / math.log10(P)                      # log10 instead of ln
    return dict(c_k=ck, exponent=1 - ck / 16, budget=P ** (1 - ck / 16), k_nonvacuous=int(16 * math.log10(P)) + 1)


BROKEN = [
    ("A.arith.tables", dict(mean=lambda xs: float(np.median(xs)))),
    ("A.arith.delta_closure", dict(ratio=lambda a, b: float(a) / float(b) * 1.001)),
    ("A.arith.clopper_pearson", dict(cp_upper=lambda x, n, level: pa.clopper_pearson_two_sided(int(x), int(n), level))),
    ("A.arith.filter_budget", dict(filter_budget=_wrong_filter_budget)),
    ("A.arith.t3_constants", dict(difference=lambda a, b: float(b) - float(a))),
    ("A.arith.statistics", dict(t_ppf=lambda q, df: __import__("scipy.stats").stats.t.ppf(1 - (1 - q) * 2, df))),
    ("A.arith.statistics", dict(sd_search=lambda m, sd, n, ep, conv: pa.grimmer_sd(m, sd, n, ep, "sample"))),
    ("A.arith.proof_constants", dict(sqrt=lambda x: x ** 0.25)),
]


@pytest.mark.claim(param="cid", expect="FAIL")
@pytest.mark.parametrize("cid,broken", BROKEN)
def test_arithmetic_claim_fails_on_a_wrong_implementation(cid, broken, ctx, must_fail):
    must_fail(cid, ctx, **broken)


def test_known_findings_are_reported():
    res = {r.item.name: r for r in pa.audit()}
    k = res["budget.k_nonvacuous"]
    assert k.recomputed == 177 and k.agrees is False                  # the paper prints 178
    assert 176 < 16 * math.log(6e4) < 177
    assert res["budget.P_bound"].agrees is False                      # 6e4 nodes vs P <= 4e4
    assert res["delta.pred"].agrees and abs(res["delta.pred"].recomputed - 0.0772 * 0.662) < 1e-15
    assert res["delta.ratio"].agrees
    assert res["cp.edges"].agrees and res["cp.edges"].recomputed == pytest.approx(1 - 0.05 ** (1 / 420292))
    assert res["cp.anchor"].recomputed == pytest.approx(1 - 0.05 ** (1 / 48029))
    assert res["t3.sep_constant"].agrees and res["t3.false_bound"].agrees
    assert all(res[f"e1.ratio.{r}"].agrees for r in ("M", "A", "B", "BLK"))
    assert all(r.oracle_ok and r.error is None for r in res.values())


# items whose printed inputs are not yet all located in the paper source (anchor + sources):
# pinned exactly, so the list can only shrink -- add ``sources`` to an item, then drop it here
UNANCHORED_INPUTS = frozenset({
    'budget.c_k',
    'budget.c_k.regime',
    'budget.edges_vs_P',
    'budget.edges_vs_largest_graph',
    'budget.exponent',
    'budget.k_nonvacuous',
    'budget.value',
    'cp.anchor',
    'cp.edges',
    'cp.near_wall_share',
    'cube.gap.double',
    'cube.gap.single',
    'delta.bounce_events',
    'delta.pred',
    'delta.ratio',
    'delta.ratio_unrounded',
    'delta.relapse_steps',
    'delta.relative_deviation',
    'delta.rival.gaussian.fig',
    'delta.rival.gaussian.table',
    'delta.rival.knn_edge.table',
    'delta.rival.skewed.fig',
    'delta.rival.skewed.table',
    'delta.rival.three_state.table',
    'delta.shares',
    'delta.strict_count',
    'delta.tolerance_count',
    'delta.voronoi_vs_conditional',
    'executor.gate_contract',
    'h1.lattice.1.118',
    'h1.lattice.2.062',
    'h1.lattice.2.236',
    'h1.lattice.2.500',
    'h1.route_split',
    'kitchen.events',
    'kitchen.hiql_graft.mixed',
    'kitchen.hiql_graft.partial',
    'kitchen.recursive.max',
    'kitchen.recursive.min',
    'layout.deploy_survivors',
    'layout.net_benefit',
    'layout.per_seed.1',
    'layout.per_seed.2',
    'layout.per_seed.3',
    'layout.reid_vs_baseline',
    'main.giant_vs_aqm',
    'main.giant_vs_hiql',
    'proof.azuma',
    'proof.chernoff_locality',
    'proof.doukhan_rio',
    'proof.filter_iii_strict',
    'proof.filter_iii_threshold',
    'proof.jac_variance',
    'proof.t4_second_last_step',
    'proof.t4_window',
    'recursion.delta.t5_ph_ant',
    'recursion.ph_ant_flat_overall',
    'stats.p_from_ci.overall_vs_direct',
    'stats.p_from_ci.overall_vs_spectral',
    'stats.p_from_ci.recursion',
    't3.false_bound',
    't3.max_subthreshold',
    't3.sep_constant',
    't3.union_partition',
    't5.w1_segments',
    'transfer.delta.direct_edge_t2',
    'transfer.delta.direct_edge_t3',
    'transfer.delta.overall_vs_spectral',
    'transfer.delta.t4_vs_spectral',
    'transfer.ph_ant_gap_to_ph_pt',
    'transfer.ph_ant_main_gates',
})


def test_every_anchor_is_in_the_paper_and_holds_its_inputs():
    if pa.paper_source() is None:
        pytest.skip("paper source (../shared/paper) not present")
    text = pa.paper_source()
    for it in pa.ITEMS:
        assert it.anchor in text, f"{it.name}: anchor not found: {it.anchor!r}"
        for src in it.sources:
            assert src in text, f"{it.name}: source not found: {src!r}"
    for rows in (pa.TRANSFER_ROWS, pa.RECURSION_ROWS, pa.SIGMA_ANT_ROWS):
        for row in rows.values():
            assert len(pa._row_cells(row)) == 5
    # every printed input number of an item appears in its anchor (or declared sources)
    missing = {it.name: pa.unanchored_inputs(it, text) for it in pa.ITEMS}
    missing = {n: m for n, m in missing.items() if m}
    new = {n: m for n, m in missing.items() if n not in UNANCHORED_INPUTS}
    assert not new, f"inputs not found in the item's anchor or sources: {new}"
    fixed = UNANCHORED_INPUTS - set(missing)
    assert not fixed, f"now anchored, drop from UNANCHORED_INPUTS: {sorted(fixed)}"


def test_input_check_catches_an_input_missing_from_the_anchor():
    import dataclasses
    if pa.paper_source() is None:
        pytest.skip("paper source (../shared/paper) not present")
    text = pa.paper_source()
    it = next(i for i in pa.ITEMS if i.name == "transfer.delta.overall_vs_direct")
    assert pa.unanchored_inputs(it, text) == []                       # 96.1, 85.3 in the anchor
    wrong = dataclasses.replace(it, args=("96.1", "58.8"))           # 58.8 is not in that sentence
    assert pa.unanchored_inputs(wrong, text) == ["58.8"]
    assert pa.printed_values(r"74{,}593 and $6\times10^4$ and $-1.6$") == {74593.0, 60000.0, 1.6}


@pytest.mark.claim("A.arith.tables", expect="PASS")
def test_issue14_arithmetic_items_rejudged():
    res = {r.item.name: r for r in pa.audit()}
    k = res["kitchen.object_dims"]                                   # half-open qpos[9:30]
    assert k.recomputed == 21 and k.agrees and k.item.revised_after_data
    m = res["proof.m_over_peff.d2"]                                  # O(·): order of magnitude only
    assert m.item.relation == "order" and m.agrees and 0.012 < m.recomputed < 0.013
    assert 1 < m.details["factor outside the printed range"] < 10
    for task in ("t2", "t3"):                                        # fit the sample SD only
        r = res[f"recursion.sd.recur (hierarchy).{task}"]
        assert r.agrees and r.details["matches"] == ["sample"]
        assert r.details["fits population"] is False
    assert res["recursion.sd.recur + H1 lock.t3"].details["matches"] == ["population"]
    ev = run_claim(CLAIMS["A.arith.tables"], Context(seed=0, mode="quick", quiet=True)).evidence
    assert "kitchen.object_dims" in ev.details["revised_after_data"]["items"]


def test_t4_closed_form_and_grimmer_methods_agree():
    from scipy import stats
    for t in (0.3, 2.776, 8.3, 34.0):
        assert pa.t4_cdf(t) == pytest.approx(stats.t.cdf(t, 4), rel=1e-12)
    for m, sd, n in (("94.4", "3.0", 5), ("39.2", "3.0", 5), ("96.0", "1.6", 3), ("0.0", "0.0", 3)):
        for conv in ("population", "sample"):
            a = pa.grimmer_sd(float(m), float(sd), n, 50, conv)
            b = pa.grimmer_sd(float(m), float(sd), n, 50, conv, method="enumerate")
            assert a == pytest.approx(b, abs=1e-9)
    assert math.isnan(pa.grimmer_sd(96.1, 1.0, 5, 50))               # 96.1 is no mean of 5 × 50 episodes


# =========================================================================== mutation


def test_catalogue_shape():
    ids = [m.id for m in mu.CATALOGUE]
    assert len(ids) >= 30 and len(set(ids)) == len(ids)
    assert set(mu.EQUIVALENT) <= set(ids) and set(mu.QUICK) <= set(ids)
    assert not set(mu.QUICK) & set(mu.EQUIVALENT)      # the CI gate spends no time on equivalents
    assert {m.file for m in mu.CATALOGUE} >= {"topogates/metric.py", "topogates/carrier.py",
                                             "topogates/persistence.py", "topogates/shells.py",
                                             "topogates/gates.py", "topogates/embedding.py"}


def test_patterns_must_match_exactly_once_and_never_in_the_working_tree(tmp_path):
    (tmp_path / "pkg").mkdir()
    f = tmp_path / "pkg" / "a.py"
    f.write_text("x = 1\ny = 1\n")
    once = mu.Mutant("T1", "pkg/a.py", "x = 1", "x = 2", "once")
    twice = mu.Mutant("T2", "pkg/a.py", " = 1", " = 2", "twice")
    gone = mu.Mutant("T3", "pkg/a.py", "z = 1", "z = 2", "gone")
    assert mu.check_patterns([once, twice, gone], tmp_path) == {"T1": 1, "T2": 2, "T3": 0}
    with pytest.raises(ValueError, match="exactly once"):
        mu.apply_mutant(tmp_path, twice)
    assert f.read_text() == "x = 1\ny = 1\n"
    mu.apply_mutant(tmp_path, once)
    assert f.read_text() == "x = 2\ny = 1\n"
    with pytest.raises(ValueError, match="working tree"):
        mu.apply_mutant(ROOT, once)


def test_wilson_interval():
    lo, hi = mu.wilson_interval(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-4) and hi == pytest.approx(0.9821, abs=1e-4)
    assert mu.wilson_interval(0, 5)[0] == 0.0 and mu.wilson_interval(5, 5)[1] == 1.0
    with pytest.raises(ValueError, match="n"):
        mu.wilson_interval(0, 0)


def test_dependents_follow_the_import_graph():
    deps = mu.dependents("topogates.metric")
    assert {"topogates.metric", "topogates.carrier", "topogates"} <= deps
    assert "topogates.persistence" not in deps


def test_mutation_machinery_kills_survives_and_reports_stale():
    """Three faults on a copy of the repository, killer: T1.eta.range only."""
    kill = mu.Mutant("K", "topogates/metric.py", "def transport_weights(eta: np.ndarray, sigma: float = 0.5)",
                     "def transport_weights(eta: np.ndarray, sigma: float = 1.0)", "σ = 1",
                     claims=("T1.eta.range",), derive=False)
    survive = mu.Mutant("S", "topogates/metric.py", "ETA_EPS = 1e-12", "ETA_EPS = 1e-13", "ε guard",
                        claims=("T1.eta.range",), derive=False)
    stale = mu.Mutant("X", "topogates/metric.py", "this text is not in metric.py", "", "stale")
    before = (ROOT / "topogates" / "metric.py").read_text()
    rep = mu.run_mutants([kill, survive, stale], jobs=2, equivalent={}, log=lambda s: None)
    assert (ROOT / "topogates" / "metric.py").read_text() == before          # working tree untouched
    status = {r.id: r.status for r in rep.results}
    assert status == {"K": "killed", "S": "survived", "X": "stale"}, [vars(r) for r in rep.results]
    assert "T1.eta.range" in rep.results[0].killed_by
    rate, (lo, hi), n = rep.kill_rate()
    assert n == 2 and rate == 0.5 and lo < 0.5 < hi
    assert "Kill rate" in mu.render_markdown(rep)
    json.dumps(rep.to_json(), allow_nan=True)


def test_every_catalogue_fault_applies_to_the_current_tree():
    """A refactor that makes a fault's pattern vanish must update the catalogue: a stale
    fault is silently never injected."""
    counts = mu.check_patterns()
    assert {m: c for m, c in counts.items() if c != 1} == {}


def test_every_registered_claim_also_has_a_positive_test():
    """The issue asks for a positive and a negative test per claim; the negative half is
    the CI gate above, this is the positive half (no theorem-map problem of any kind)."""
    static = tm.audit_static(CLAIMS, declared_claims())
    assert not static["problems"], "\n".join(p["message"] for p in static["problems"])


@pytest.mark.parametrize("status,expected", [("survived", "equivalent"), ("timeout", "equivalent"),
                                             ("killed", "killed")])
def test_allow_listed_fault_timeout_is_not_a_kill(status, expected):
    r = mu.MutantResult("X", "f.py", "d", status)
    out = mu.apply_allow_list(r, {"X": "reason"})
    assert out.status == expected
    assert ("remove it from EQUIVALENT" in out.note) == (status == "killed")
    other = mu.apply_allow_list(mu.MutantResult("Y", "f.py", "d", "timeout"), {"X": "reason"})
    assert other.status == "timeout"                     # not allow-listed: a timeout counts


def test_quick_gate_killers_are_the_derived_claims_and_the_named_tests_only():
    """--quick (the CI gate) does not re-run every test file importing the module: the
    derived claims stay, the tests are the fault's named ones (fewer killers: conservative)."""
    reg = theorems.load_claims()
    p04 = next(m for m in mu.CATALOGUE if m.id == "P04")
    claims_all, tests_all = mu.killers_for(p04, reg)
    claims_q, tests_q = mu.killers_for(p04, reg, derive_tests=False)
    assert claims_q == claims_all and claims_q
    assert tests_q == ["tests/test_persistence.py"] and len(tests_all) > len(tests_q)
    assert all(any(m.id == q for m in mu.CATALOGUE) for q in mu.QUICK)
