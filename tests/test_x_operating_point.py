"""X.operating_point: the app:regime table is built from our registries and claim
evidence; it PASSes only when every row is certified, REFUTEs when a row is not, and
FAILs when a row cannot be built. The claims it rests on are faked here (their own
tests live beside them), so these tests take seconds and need no PointMaze cache."""
from __future__ import annotations

import copy
import functools

import pytest

import theorems
import theorems.x_operating_point as xo
from theorems.claims import Context, Evidence, Result, Verdict, result_of, run_claim

CLAIMS = theorems.load_claims()
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]

GOOD = {
    "T4.b.recovery": {"pointmaze": {"m̂_eff by estimator (base)": {"isotropic": 3}}},
    "T4.second_moment": {"P_eff": 300},
    "T3.constants": {"plus4": 2.0, "eps_env": 0.3},
    "T3.b.separation": {"separated": "58/58", "jump edges": 0},
    "T3.c.cheeger": {"LHS": 0.001, "RHS": 0.002, "ratio": 0.6},
}


def fake_evidence(verdicts=None, measured=None, categories=None):
    verdicts = verdicts or {}
    categories = categories or {}
    measured = {**GOOD, **(measured or {})}

    def evidence_of(cid, ctx):
        v = verdicts.get(cid, Verdict.PASS)
        inc = ({"category": categories.get(cid, "premise"), "reason": "fake reason"}
               if v is Verdict.INCONCLUSIVE else None)
        ev = Evidence(passed=v is Verdict.PASS, measured=measured.get(cid, {}), tried="fake",
                      refuted=v is Verdict.REFUTED, counterexample={} if v is Verdict.REFUTED else None,
                      inconclusive=inc)
        return Result(CLAIMS[cid], v, ev, 0.0, error="boom" if v is Verdict.FAIL else None)
    return evidence_of


def _run(ctx, **ov):
    return run_claim(CLAIMS["X.operating_point"], ctx, **ov)


REGISTRIES = ("pointmaze_success", "anchoring", "t6_interface", "t3_gates")


def _registries(ctx):
    return {n: copy.deepcopy(ctx.read_registry(n).values) for n in REGISTRIES}


def _non_vacuous(reg, eps_t2=0.1):
    """ε_T2 small enough that π̄ ≤ ℓ − 2ε_T2 > 0: eq:t5 is tested on every position task."""
    for a in reg["anchoring"]["advance"].values():
        a["eps_t2"] = eps_t2
    return reg


@pytest.mark.claim("X.operating_point", expect="PASS")
def test_all_rows_certified_passes(ctx):
    """Only a table whose T5 row is not vacuous (ε_T2 edited) can PASS: every row certified.
    Stored values are not re-derived from the edited copy (table= bypasses the reads)."""
    reg = _non_vacuous(_registries(ctx))
    table = functools.partial(xo.operating_point_table, read=reg.__getitem__)
    r = _run(ctx, table=table, evidence_of=fake_evidence())
    assert r.verdict is Verdict.PASS, r.evidence.explanation
    assert all(x["status"] == "certified" for x in r.evidence.details["rows"])


@pytest.mark.claim("X.operating_point", expect="INCONCLUSIVE")
def test_t5_row_is_vacuous_on_the_frozen_registries(ctx):
    """eq:t5 as T5.success judges it: π̄ ≤ ℓ − 2ε_T2 < 0 on every position task, so the
    T5 row is vacuous (not "holds 15/15") and, no row violated, the claim is INCONCLUSIVE."""
    r = _run(ctx, evidence_of=fake_evidence())
    assert r.verdict is Verdict.INCONCLUSIVE, r.evidence.explanation
    assert r.evidence.inconclusive["category"] == "vacuous"
    rows = {x["bound"]: x for x in r.evidence.details["rows"]}
    t5 = rows["T5 success factors"]
    assert t5["status"] == "vacuous" and t5["certified"] is False
    assert "vacuous on 15/15" in t5["certification"]["eq:t5"]
    assert "decomposition_holds" not in t5["certification"]
    assert [b for b, x in rows.items() if x["status"] != "certified"] == ["T5 success factors"]
    rows = r.evidence.details["rows"]
    assert tuple(x["bound"] for x in rows) == xo.ROW_NAMES
    t2 = rows[0]
    assert t2["value"]["k"] == 12 and t2["certification"]["wall_crossing_edges"] == 0
    assert all(x["paper_value"] for x in rows)        # the paper's row printed beside ours


def test_row_values_come_from_the_registries(ctx):
    rows = xo.operating_point_table(ctx, evidence_of=fake_evidence())
    pm = ctx.read_registry("pointmaze_success").values
    cand = sum(c["candidates"] for k, c in pm["carriers"].items() if k.startswith("position/"))
    assert rows[0]["certification"]["deleted"].endswith(f"/{cand}")
    assert rows[1]["value"]["k_required"] > 12 and rows[1]["value"]["theorem_covered"] is False


@pytest.mark.claim("X.operating_point", expect="REFUTED")
def test_uncertified_row_is_refuted_not_passed(ctx):
    """A wall-crossing edge in one carrier: the T2 rows lose their certification."""
    reg = {n: ctx.read_registry(n).values for n in
           ("pointmaze_success", "anchoring", "t6_interface", "t3_gates")}
    bad = copy.deepcopy(reg)
    first = sorted(k for k in bad["pointmaze_success"]["carriers"] if k.startswith("position/"))[0]
    bad["pointmaze_success"]["carriers"][first]["wall_crossing_edges"] = 3
    table = functools.partial(xo.operating_point_table, read=bad.__getitem__)
    r = _run(ctx, table=table, evidence_of=fake_evidence())
    assert r.verdict is Verdict.REFUTED
    assert {c["bound"] for c in r.evidence.counterexample} == {"T2 filter budget", "Filter non-vacuity"}


@pytest.mark.claim("X.operating_point", expect="REFUTED")
def test_cheeger_ratio_above_one_is_not_certified(ctx):
    r = _run(ctx, evidence_of=fake_evidence(measured={"T3.c.cheeger": {"LHS": 2, "RHS": 1, "ratio": 2.0}}))
    assert r.verdict is Verdict.REFUTED
    assert [c["bound"] for c in r.evidence.counterexample] == ["T3 Cheeger witness"]


@pytest.mark.claim("X.operating_point", expect="INCONCLUSIVE")
def test_t4_premise_not_met_is_not_applicable_not_refuted(ctx):
    """T4.b.recovery INCONCLUSIVE (premise: the spectral window is empty): the T4 row is
    "not applicable (premise)", and the claim is INCONCLUSIVE (premise), not REFUTED."""
    r = _run(ctx, evidence_of=fake_evidence({"T4.b.recovery": Verdict.INCONCLUSIVE}))
    assert r.verdict is Verdict.INCONCLUSIVE, r.evidence.explanation
    assert r.evidence.inconclusive["category"] == "premise"
    rows = {x["bound"]: x for x in r.evidence.details["rows"]}
    assert rows["T4 spectral window"]["status"] == "not applicable (premise)"
    assert "T4 spectral window" in r.evidence.inconclusive["reason"]
    assert "T5 success factors" in r.evidence.inconclusive["reason"]     # vacuous, named too


@pytest.mark.claim("X.operating_point", expect="REFUTED")
def test_violated_row_refutes_even_beside_premise_rows(ctx):
    r = _run(ctx, evidence_of=fake_evidence({"T4.b.recovery": Verdict.INCONCLUSIVE},
                                            measured={"T3.c.cheeger": {"LHS": 2, "RHS": 1, "ratio": 2.0}}))
    assert r.verdict is Verdict.REFUTED
    assert [c["bound"] for c in r.evidence.counterexample] == ["T3 Cheeger witness"]


@pytest.mark.claim("X.operating_point", expect="REFUTED")
def test_eq_t5_violated_where_tested_refutes(ctx):
    """Non-vacuous eq:t5 (small ε_T2) with SR < bound on one task: the T5 row is violated."""
    reg = _non_vacuous(_registries(ctx))
    k = sorted(x for x in reg["pointmaze_success"]["decomposition"] if x.startswith("position/"))[0]
    reg["pointmaze_success"]["decomposition"][k]["sr"] = 0.0
    table = functools.partial(xo.operating_point_table, read=reg.__getitem__)
    r = _run(ctx, table=table, evidence_of=fake_evidence())
    assert r.verdict is Verdict.REFUTED
    assert [c["bound"] for c in r.evidence.counterexample] == ["T5 success factors"]


@pytest.mark.claim("X.operating_point", expect="REFUTED")
def test_refuted_dependency_makes_its_row_uncertified(ctx):
    r = _run(ctx, evidence_of=fake_evidence({"T4.b.recovery": Verdict.REFUTED}))
    assert r.verdict is Verdict.REFUTED
    assert [c["bound"] for c in r.evidence.counterexample] == ["T4 spectral window"]


@pytest.mark.claim("X.operating_point", expect="FAIL")
@pytest.mark.parametrize("cid", ["T3.c.cheeger", "T3.constants", "T4.second_moment"])
def test_failing_or_missing_dependency_fails(ctx, cid):
    r = _run(ctx, evidence_of=fake_evidence({cid: Verdict.FAIL}))
    assert r.verdict is Verdict.FAIL and cid in r.evidence.explanation


@pytest.mark.claim("X.operating_point", expect="FAIL")
def test_missing_registry_field_fails(ctx):
    reg = {n: ctx.read_registry(n).values for n in
           ("pointmaze_success", "anchoring", "t6_interface", "t3_gates")}
    bad = copy.deepcopy(reg)
    del bad["anchoring"]["pooled"]
    table = functools.partial(xo.operating_point_table, read=bad.__getitem__)
    r = _run(ctx, table=table, evidence_of=fake_evidence())
    assert r.verdict is Verdict.FAIL and "anchoring" in r.evidence.explanation


@pytest.mark.claim("X.operating_point", expect="FAIL")
def test_a_table_that_drops_a_row_fails(ctx):
    def short(ctx, evidence_of=None):
        return xo.operating_point_table(ctx, evidence_of=evidence_of)[:-1]
    r = _run(ctx, table=short, evidence_of=fake_evidence())
    assert r.verdict is Verdict.FAIL


@pytest.mark.claim("X.operating_point", expect="INCONCLUSIVE")
@pytest.mark.claim("T1.eta.range", expect="PASS")
def test_result_of_reuses_this_process_results(ctx):
    first = run_claim(CLAIMS["T1.eta.range"], ctx)
    assert result_of("T1.eta.range", ctx) is first
    other = Context(seed=1, mode="quick", registry_dir=ctx.registry_dir, cache_dir=ctx.cache_dir, quiet=True)
    assert result_of("T1.eta.range", other) is not first
    # a run with overrides is never memoised
    run_claim(CLAIMS["X.operating_point"], ctx, evidence_of=fake_evidence())
    assert ("X.operating_point", (ctx.seed, ctx.mode, ctx.profile, ctx.max_examples,
                                  str(ctx.registry_dir), str(ctx.cache_dir))) not in \
        __import__("theorems.claims", fromlist=["_RESULT_MEMO"])._RESULT_MEMO


@pytest.mark.claim("X.operating_point", expect="FAIL")
def test_edited_registry_value_the_table_rests_on_fails(tmp_path):
    """Stored values re-derived: anchoring's pooled step count (the p_anchor row) edited,
    manifest refreshed: FAIL naming the JSON path (quick mode: no cache needed)."""
    from theorems.rederive import edited_registry_copy
    reg = edited_registry_copy(ROOT / "registries", tmp_path / "registries", "anchoring",
                               lambda v: v["pooled"].update(steps=v["pooled"]["steps"] + 1))
    ctx = Context(seed=0, mode="quick", registry_dir=reg, cache_dir=tmp_path / "cache", quiet=True)
    r = _run(ctx, evidence_of=fake_evidence())
    assert r.verdict is Verdict.FAIL
    assert "$.values.pooled.steps" in f"{r.evidence.measured!r} {r.evidence.explanation}"


# ------------------------------------------------------------------ the control (two-sided)
@pytest.mark.claim("X.operating_point", expect="INCONCLUSIVE")
def test_control_is_present_and_discriminates(ctx):
    """Positive: premises met, dependencies PASS (ε_T2 := ℓ/4 on the frozen registries)
    gives PASS; negative: each value moved across its bound REFUTEs exactly its rows."""
    r = _run(ctx, evidence_of=fake_evidence({"T4.b.recovery": Verdict.INCONCLUSIVE}))
    assert r.verdict is Verdict.INCONCLUSIVE
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is True, ctl
    assert ctl["result"]["positive"] == "PASS"
    assert any("eps_t2" in e for e in ctl["result"]["edits"])
    assert any("T4.b.recovery" in e for e in ctl["result"]["edits"])
    moved = ctl["result"]["moved across the bound"]
    assert len(moved) == len(xo.MOVES) and all(v.startswith("REFUTED") for v in moved.values())


@pytest.mark.claim("X.operating_point", expect="INCONCLUSIVE")
def test_control_flips_on_a_table_that_never_certifies_t5(ctx):
    """A table builder that marks the T5 row vacuous whatever ε_T2 is: the positive control
    cannot PASS, so the control does not discriminate (the check's INCONCLUSIVE would be
    built in)."""
    def stuck(ctx, evidence_of=None, read=None):
        rows = xo.operating_point_table(ctx, evidence_of=evidence_of, read=read)
        for row in rows:
            if row["bound"] == "T5 success factors":
                row.update(status=xo.VACUOUS, certified=False)
        return rows
    r = _run(ctx, table=stuck, evidence_of=fake_evidence())
    ctl = r.evidence.control
    assert r.verdict is Verdict.INCONCLUSIVE and ctl["discriminates"] is False
    assert ctl["result"]["positive"].startswith("INCONCLUSIVE")


@pytest.mark.claim("X.operating_point", expect="INCONCLUSIVE")
def test_control_flips_on_a_table_blind_to_wall_crossings(ctx):
    """A table builder that ignores the wall-crossing audit: moving that value across its
    bound no longer REFUTEs, so the control does not discriminate."""
    def blind(ctx, evidence_of=None, read=None):
        rows = xo.operating_point_table(ctx, evidence_of=evidence_of, read=read)
        for row in rows[:2]:
            row.update(status=xo.CERTIFIED, certified=True)
        return rows
    reg = _non_vacuous(_registries(ctx))
    r = _run(ctx, table=functools.partial(blind, read=reg.__getitem__), evidence_of=fake_evidence())
    ctl = r.evidence.control
    assert ctl["discriminates"] is False
    assert not ctl["result"]["moved across the bound"][xo.MOVES[0][0]].startswith("REFUTED")
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


def test_judge_matches_the_module_rule():
    row = lambda b, s: {"bound": b, "status": s}
    assert xo.judge([row("a", xo.CERTIFIED)])[0] == "PASS"
    assert xo.judge([row("a", xo.CERTIFIED), row("b", xo.VACUOUS)])[0] == "INCONCLUSIVE"
    assert xo.judge([row("a", xo.VIOLATED), row("b", xo.VACUOUS)])[0] == "REFUTED"


@pytest.mark.claim("X.operating_point", expect="FAIL")
def test_a_failing_table_still_carries_a_control_that_does_not_pass_it(ctx):
    """FAIL paths carry the control too; a table that drops a row cannot PASS its positive
    control, so the control does not discriminate."""
    def short(ctx, evidence_of=None, read=None):
        return xo.operating_point_table(ctx, evidence_of=evidence_of, read=read)[:-1]
    r = _run(ctx, table=short, evidence_of=fake_evidence())
    assert r.verdict is Verdict.FAIL
    assert r.evidence.control is not None and r.evidence.control["discriminates"] is False
