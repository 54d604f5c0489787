"""The formats CI tools already read: ``verify.py --junit FILE`` (audits/junit.py) and the
JSON Schema of the ``--json`` results document (audits/results.schema.json).

JUnit: one ``<testcase>`` per claim (classname = theorem group, name = claim ID); FAIL
-> ``<failure>``, a harness error -> ``<error>``, SKIP / TODO / INCONCLUSIVE ->
``<skipped>`` with the reason, REFUTED -> a passed testcase whose ``<system-out>`` says
REFUTED (exit code 0). The XML is parsed with ``xml.etree.ElementTree`` and checked
against the structure of the common JUnit schema (Jenkins' junit-10.xsd: testsuites /
testsuite / testcase, and counts that agree with the testcases).

Every claim is a toy in an isolated ``ClaimRegistry``; every file lives under ``tmp_path``.
"""
from __future__ import annotations

import copy
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest

from audits import junit
from conftest import cli_registry_dir
from test_cli_hardening import _declared, _main, _refused, toy_registry
from theorems import store
from theorems.claims import Context, DeclaredClaim, Evidence, Verdict, run_claim

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((ROOT / "audits" / "results.schema.json").read_text(encoding="utf-8"))

# attributes and children the common JUnit schema (junit-10.xsd) allows
SUITES_ATTRS = {"name", "time", "tests", "failures", "disabled", "errors", "skipped"}
SUITE_ATTRS = {"name", "tests", "failures", "errors", "group", "time", "disabled", "skipped",
               "timestamp", "hostname", "id", "package", "file", "log", "url", "version"}
CASE_ATTRS = {"name", "assertions", "time", "classname", "status", "group", "file", "line"}
CASE_CHILDREN = {"skipped", "error", "failure", "system-out", "system-err", "properties"}


# --------------------------------------------------------------------------- fixtures


@pytest.fixture
def regdir(tmp_path) -> Path:
    return cli_registry_dir(tmp_path)


@pytest.fixture
def base(tmp_path, regdir) -> list[str]:
    return ["--registry-dir", str(regdir), "--cache-dir", str(tmp_path / "cache")]


def every_verdict_registry():
    """test_cli_hardening's toy registry (PASS, INCONCLUSIVE, FAIL) + REFUTED, SKIP, a
    raising check (FAIL with a control character in its message); TODO comes from a
    declared ID without a check (see :func:`every_declared`)."""
    reg = toy_registry()

    @reg.claim("Y.r.refuted", kind="P", paper="thm:y (a)", statement="n < 3 for all n")
    def _refuted(ctx):
        return Evidence(passed=False, measured={"n": 3}, tried="4 values", refuted=True,
                        counterexample={"n": 3}, explanation="n = 3 breaks it")

    @reg.claim("Y.r.skip", kind="P", paper="thm:y (b)", statement="needs a simulator")
    def _skip(ctx):
        return Evidence.skip("mujoco is not installed")

    @reg.claim("Y.r.raises", kind="P", paper="thm:y (c)", statement="raises")
    def _raises(ctx):
        raise RuntimeError("boom \x01 <&>")

    return reg


def every_declared(reg):
    return _declared(reg) + [DeclaredClaim("Y.r.todo", "P", "declared, not implemented")]


def _run(capsys, tmp_path, base, name="junit.xml", *extra, reg=None):
    reg = reg if reg is not None else every_verdict_registry()
    path = tmp_path / name
    code, out, err = _main(capsys, ["--all", "--junit", str(path), *extra, *base], reg=reg,
                           declared=every_declared(reg))
    return code, path, err


def _cases(root: ET.Element) -> dict[str, ET.Element]:
    return {tc.get("name"): tc for tc in root.iter("testcase")}


def _check_structure(root: ET.Element) -> None:
    """The common JUnit schema's shape, and counts that agree with the testcases."""
    assert root.tag == "testsuites" and set(root.attrib) <= SUITES_ATTRS
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for suite in root:
        assert suite.tag == "testsuite" and set(suite.attrib) <= SUITE_ATTRS
        assert suite.get("name") and "timestamp" not in suite.attrib
        kids = [c.tag for c in suite]       # the xsd's sequence, in this order
        rank = {"properties": 0, "testcase": 1, "system-out": 2, "system-err": 3}
        assert set(kids) <= set(rank) and [rank[k] for k in kids] == sorted(rank[k] for k in kids)
        assert all(kids.count(k) <= 1 for k in ("properties", "system-out", "system-err"))
        cases = suite.findall("testcase")
        counts = {"tests": len(cases),
                  "failures": sum(tc.find("failure") is not None for tc in cases),
                  "errors": sum(tc.find("error") is not None for tc in cases),
                  "skipped": sum(tc.find("skipped") is not None for tc in cases)}
        assert {k: int(suite.get(k)) for k in counts} == counts
        assert float(suite.get("time")) == pytest.approx(
            sum(float(tc.get("time")) for tc in cases), abs=1e-3 * (len(cases) + 1))
        for tc in cases:
            assert set(tc.attrib) <= CASE_ATTRS and tc.get("name") and tc.get("classname")
            assert float(tc.get("time")) >= 0
            tags = [c.tag for c in tc]
            assert set(tags) <= CASE_CHILDREN
            assert sum(t in ("failure", "error", "skipped") for t in tags) <= 1
            for c in tc:
                if c.tag in ("failure", "error"):
                    assert c.get("message") and c.get("type")
                if c.tag == "skipped":
                    assert c.get("message")
        for k in totals:
            totals[k] += counts[k]
    assert {k: int(root.get(k)) for k in totals} == totals


# --------------------------------------------------------------------------- JUnit


def test_one_testcase_per_claim_with_each_verdict_mapped(capsys, tmp_path, base):
    code, path, err = _run(capsys, tmp_path, base, "junit.xml", "--json",
                           str(tmp_path / "res.json"))
    assert code == 1, err                                 # the FAILs fail the run
    root = ET.parse(path).getroot()
    _check_structure(root)
    doc = json.loads((tmp_path / "res.json").read_text())
    ids = [r["id"] for r in doc["results"]]
    assert [tc.get("name") for tc in root.iter("testcase")] == ids  # one each, same order
    assert len(ids) == 7
    cases = _cases(root)
    for cid, tc in cases.items():
        assert tc.get("classname") == cid.split(".")[0]
    assert [s.get("name") for s in root] == ["Z", "Y"]
    assert root.get("tests") == "7" and root.get("failures") == "2" \
        and root.get("skipped") == "3" and root.get("errors") == "0"

    assert list(cases["Z.h.pass"]) == []                                  # PASS
    fail = cases["Z.h.fail"].find("failure")                              # FAIL
    assert fail is not None and "measured 2.0" in fail.get("message")
    raised = cases["Y.r.raises"].find("failure")                          # FAIL (raised)
    assert raised.get("message") == "RuntimeError: boom \\x01 <&>"       # control char escaped
    assert "Traceback" in raised.text and "statement: raises" in raised.text
    inc = cases["Z.h.inconclusive"].find("skipped")                       # INCONCLUSIVE
    assert inc.get("message") == "INCONCLUSIVE (premise): gap 0.1 below the assumed 0.3"
    assert cases["Y.r.skip"].find("skipped").get("message") == "SKIP: mujoco is not installed"
    assert cases["Y.r.todo"].find("skipped").get("message").startswith("TODO")
    ref = cases["Y.r.refuted"]                                            # REFUTED: passed
    assert [c.tag for c in ref] == ["system-out"]
    out = ref.find("system-out").text
    assert out.startswith("REFUTED") and 'counterexample: {"n": 3}' in out \
        and "n = 3 breaks it" in out
    props = {p.get("name"): p.get("value") for p in root.iter("property")}
    assert props == {"seed": "0", "mode": "all", "profile": "ci", "exit_code": "1"}


def test_refuted_is_a_passed_testcase_and_exit_0(capsys, tmp_path, base):
    reg = every_verdict_registry()
    path = tmp_path / "j.xml"
    code, out, err = _main(capsys, ["--only", "Z.h.pass,Y.r.refuted,Y.r.skip,Z.h.inconclusive",
                                    "--junit", str(path), *base], reg=reg)
    assert code == 0, err
    root = ET.parse(path).getroot()
    _check_structure(root)
    assert root.get("failures") == "0" and root.get("errors") == "0"
    assert root.get("tests") == "4" and root.get("skipped") == "2"
    assert "REFUTED" in _cases(root)["Y.r.refuted"].find("system-out").text


def test_harness_error_is_a_junit_error():
    from theorems.claims import ClaimRegistry
    reg = ClaimRegistry()

    @reg.claim("W.h.registry", kind="P", paper="thm:w", statement="reads a registry")
    def _bad(ctx):
        raise store.RegistryError("registries/w.json", "$.values.x", "field missing")

    r = run_claim(reg["W.h.registry"], Context(quiet=True))
    assert r.verdict is Verdict.FAIL and r.harness_error
    root = ET.fromstring(junit.junit_xml([r]))
    _check_structure(root)
    err = root.find("testsuite/testcase/error")
    assert err is not None and err.get("type") == "harness" and "w.json" in err.get("message")
    assert root.get("errors") == "1" and root.get("failures") == "0"


def test_registry_check_errors_are_shown_in_system_err():
    r = run_claim(toy_registry()["Z.h.pass"], Context(quiet=True))
    meta = {"exit_code": 2, "registry_check": {"errors": ["registries/t.json: $.x: bad"],
                                               "warnings": []}}
    root = ET.fromstring(junit.junit_xml([r], meta))
    _check_structure(root)
    err = root.find("testsuite/system-err")
    assert err is not None and "registries/t.json: $.x: bad" in err.text and "exits 2" in err.text
    assert root.find("testsuite/testcase/error") is None     # one testcase per claim, still
    assert ET.fromstring(junit.junit_xml([r], {"exit_code": 0})).find(".//system-err") is None


def test_bytes_are_deterministic(capsys, tmp_path, base):
    reg = every_verdict_registry()
    ctx = Context(quiet=True)
    results = [run_claim(c, ctx) for c in reg]
    meta = {"seed": 0, "mode": "all", "profile": "ci", "exit_code": 1}
    a, b = junit.junit_xml(results, meta), junit.junit_xml(results, meta)
    assert a == b and a.startswith('<?xml version="1.0" encoding="UTF-8"?>\n')
    # two CLI runs, to different files: the same bytes once the measured seconds are set aside
    _, p1, _ = _run(capsys, tmp_path, base, "one.xml", reg=reg)
    _, p2, _ = _run(capsys, tmp_path, base, "two.xml", reg=reg)
    strip = lambda p: re.sub(rb'time="[0-9.]+"', b'time="T"', p.read_bytes())  # noqa: E731
    assert strip(p1) == strip(p2)
    assert str(tmp_path).encode() not in p1.read_bytes()   # no paths, so no place-dependence
    assert re.search(rb"timestamp|hostname", p1.read_bytes()) is None


@pytest.mark.parametrize("case", ["registry", "directory", "deep", "slash"])
def test_bad_junit_path_exits_2_naming_the_flag(capsys, tmp_path, base, regdir, case):
    target = {"registry": regdir / "out.xml", "directory": tmp_path,
              "deep": tmp_path / "no" / "such" / "dir" / "j.xml",
              "slash": f"{tmp_path / 'x'}/"}[case]
    before = sorted(p.name for p in regdir.iterdir())
    code, out, err = _main(capsys, ["--all", "--junit", str(target), *base])
    _refused(code, err, "--junit", str(target).rstrip("/") if case != "slash" else "x/")
    assert sorted(p.name for p in regdir.iterdir()) == before
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize("argv", [["--list"], ["--check"], ["--regenerate"]])
def test_junit_needs_a_run(capsys, tmp_path, base, argv):
    code, out, err = _main(capsys, [*argv, "--junit", str(tmp_path / "j.xml"), *base])
    _refused(code, err, "--junit")
    assert not (tmp_path / "j.xml").exists()


def test_junit_and_json_cannot_share_a_file(capsys, tmp_path, base):
    same = tmp_path / "out"
    code, out, err = _main(capsys, ["--all", "--junit", str(same), "--json", str(same), *base])
    _refused(code, err, "--junit", "--json")
    assert not same.exists()


# --------------------------------------------------------------------------- results schema


def _validator():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    return jsonschema.Draft202012Validator(SCHEMA)


@pytest.fixture
def results_doc(capsys, tmp_path, base) -> dict:
    """A real run's --json document with every verdict (and a TODO row)."""
    jpath = tmp_path / "res.json"
    reg = every_verdict_registry()
    code, out, err = _main(capsys, ["--all", "--json", str(jpath), *base], reg=reg,
                           declared=every_declared(reg))
    assert code == 1, err
    doc = json.loads(jpath.read_text())
    assert {r["verdict"] for r in doc["results"]} == {v.value for v in Verdict}
    return doc


def test_a_real_results_document_validates(results_doc):
    errors = [e.message for e in _validator().iter_errors(results_doc)]
    assert errors == []


def test_report_results_json_and_stdout_json_validate(capsys, tmp_path, base):
    rdir = tmp_path / "report"
    code, out, err = _main(capsys, ["--only", "Z.h.pass,Z.h.inconclusive", "--report",
                                    str(rdir), "--json", *base])
    assert code == 0, err
    v = _validator()
    v.validate(json.loads(out))                                 # --json with no FILE: stdout
    v.validate(json.loads((rdir / "results.json").read_text()))


def _row(doc, cid):
    return next(r for r in doc["results"] if r["id"] == cid)


BROKEN = {
    "no summary": lambda d: d.pop("summary"),
    "unknown format": lambda d: d.update(format="topogates-verify-results/2"),
    "exit code 3": lambda d: d.update(exit_code=3),
    "negative seed": lambda d: d.update(seed=-1),
    "extra top-level key": lambda d: d.update(surprise=1),
    "verdict count missing": lambda d: d["summary"]["verdicts"].pop("REFUTED"),
    "count is a string": lambda d: d["summary"]["paper"].update(agrees="0"),
    "unknown verdict": lambda d: _row(d, "Z.h.pass").update(verdict="MAYBE"),
    "row without id": lambda d: _row(d, "Z.h.pass").pop("id"),
    "malformed id": lambda d: _row(d, "Z.h.pass").update(id="no dots"),
    "extra row key": lambda d: _row(d, "Z.h.pass").update(note="x"),
    "negative seconds": lambda d: _row(d, "Z.h.fail").update(seconds=-0.5),
    "details not an object": lambda d: _row(d, "Z.h.fail").update(details=[]),
    "SKIP without reason": lambda d: _row(d, "Y.r.skip").update(skip_reason=None),
    "INCONCLUSIVE without reason": lambda d: _row(d, "Z.h.inconclusive").update(
        inconclusive=None),
    "unknown inconclusive category": lambda d: _row(d, "Z.h.inconclusive")["inconclusive"]
    .update(category="unsure"),
    "REFUTED without counterexample": lambda d: _row(d, "Y.r.refuted").update(
        counterexample=None),
    "REFUTED not refuted": lambda d: _row(d, "Y.r.refuted").update(refuted=False),
    "PASS with an error": lambda d: _row(d, "Z.h.pass").update(error="boom"),
    "control without discriminates": lambda d: _row(d, "Z.h.pass")["control"].pop(
        "discriminates"),
    "implemented claim with a bad kind": lambda d: _row(d, "Z.h.pass").update(kind="Q"),
    "TODO with seconds": lambda d: _row(d, "Y.r.todo").update(seconds=1.0),
    "harness error that is not FAIL": lambda d: _row(d, "Z.h.pass").update(harness_error=True),
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_results_documents_fail(results_doc, name):
    doc = copy.deepcopy(results_doc)
    BROKEN[name](doc)
    assert not _validator().is_valid(doc), name
