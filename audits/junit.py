"""JUnit XML for CI (``verify.py ... --junit FILE``): one ``<testcase>`` per claim.

Layout (the common JUnit schema, as read by Jenkins, GitLab and GitHub test reporters)::

    <testsuites name="topogates-verify" tests= failures= errors= skipped= time=>
      <testsuite name="T3" tests= failures= errors= skipped= time=>   one per theorem group
        <properties> seed, mode, profile, exit_code </properties>     (first suite only)
        <testcase classname="T3" name="T3.lem.shell" time="0.123"> ... </testcase>
        <system-err> registry-check errors, if any </system-err>      (first suite only)

Verdict -> testcase:

- PASS -> a passed testcase (no child).
- FAIL -> ``<failure message=... type="FAIL">``: the error (a raising check, malformed
  evidence) or the explanation; the body repeats statement, measured, tried, paper
  number and the traceback when there is one.
- FAIL that is a *harness* error (bad registry, missing dependency: exit code 2) ->
  ``<error message=... type="harness">``: JUnit's "could not run", not "ran and failed".
- SKIP, TODO, INCONCLUSIVE -> ``<skipped message=...>`` with the reason; INCONCLUSIVE
  reads ``INCONCLUSIVE (<category>): <reason>``.
- REFUTED -> a **passed** testcase with ``<system-out>`` saying REFUTED and the
  counterexample. REFUTED is a finding about the paper (its statement, encoded
  faithfully, is false), not a defect of this code: the run's exit code is 0, so the CI
  report must not show it red either. The finding stays visible in the testcase output.

Bytes are deterministic: no timestamps, hostnames or paths; elements and attributes in a
fixed order; times printed with 3 decimals. Same results -> same bytes. (Two *runs* of
verify.py differ only in the ``time`` attributes, as ``seconds`` does in results.json.)
Characters XML 1.0 cannot carry (control characters) are replaced by ``\\xNN``.
"""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Sequence

from theorems.claims import Result, Verdict, to_jsonable

__all__ = ["junit_xml", "write_junit", "testcase_outcome", "claim_group"]

#: characters not allowed in XML 1.0 documents (C0 controls but tab/LF/CR, surrogates, FFFE/F)
_BAD_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_MESSAGE_LIMIT = 1000


def _clean(text: Any) -> str:
    s = text if isinstance(text, str) else json.dumps(to_jsonable(text), sort_keys=True,
                                                     ensure_ascii=False)
    return _BAD_XML.sub(lambda m: f"\\x{ord(m.group()):02x}", s)


def _message(text: str) -> str:
    s = _clean(text)
    return s if len(s) <= _MESSAGE_LIMIT else s[:_MESSAGE_LIMIT - 1] + "…"


def _seconds(s: float) -> str:
    return f"{max(float(s), 0.0):.3f}"


def claim_group(claim_id: str) -> str:
    """The theorem group of a claim ID: its first dotted part ("T3.lem.shell" -> "T3")."""
    return claim_id.split(".", 1)[0]


def testcase_outcome(r: Result) -> tuple[str | None, str, str]:
    """(child tag or None, message, body) for one result: tag is "failure", "error",
    "skipped", "system-out" (REFUTED) or None (PASS)."""
    e = r.evidence
    if r.verdict is Verdict.PASS:
        return None, "", ""
    if r.verdict is Verdict.TODO:
        return "skipped", "TODO: declared in CLAIMS.md, no check implemented", ""
    if r.verdict is Verdict.SKIP:
        return "skipped", f"SKIP: {e.skip_reason if e else 'skipped'}", ""
    if r.verdict is Verdict.INCONCLUSIVE:
        inc = dict(e.inconclusive or {}) if e else {}
        return ("skipped", f"INCONCLUSIVE ({inc.get('category', '?')}): {inc.get('reason', '')}"
                .rstrip(), "")
    if r.verdict is Verdict.REFUTED:
        lines = ["REFUTED: the paper's statement, encoded faithfully, is false here "
                 "(a finding about the paper, not a harness failure)"]
        if e is not None:
            if e.explanation:
                lines.append(f"explanation: {e.explanation}")
            lines.append(f"counterexample: {_clean(e.counterexample)}")
            lines.append(f"measured: {_clean(e.measured)}")
            lines.append(f"tried: {e.tried}")
        return "system-out", "", "\n".join(lines)
    # FAIL
    message = r.error or (e.explanation if e is not None else "") or \
        (f"measured {_clean(e.measured)}" if e is not None else "failed")
    body = []
    if r.claim is not None:
        body.append(f"statement: {r.claim.statement}")
    if e is not None:
        body += [f"measured: {_clean(e.measured)}", f"tried: {e.tried}"]
        if r.reference is not None:
            body.append(f"paper: {_clean(r.reference)}  tolerance: {_clean(r.tolerance)}")
        if e.explanation:
            body.append(f"explanation: {e.explanation}")
        tb = e.details.get("traceback") if isinstance(e.details, dict) else None
        if tb:
            body.append(str(tb).rstrip())
    return ("error" if r.harness_error else "failure"), message, "\n".join(body)


def _counts(cases: Sequence[tuple[Result, str | None]]) -> dict[str, str]:
    return {"tests": str(len(cases)),
            "failures": str(sum(tag == "failure" for _, tag in cases)),
            "errors": str(sum(tag == "error" for _, tag in cases)),
            "skipped": str(sum(tag == "skipped" for _, tag in cases)),
            "time": _seconds(sum(r.seconds for r, _ in cases))}


def junit_xml(results: Sequence[Result], meta: dict | None = None) -> str:
    """The JUnit XML document (a str, with its XML declaration) for ``results``.

    ``meta`` (verify's run metadata): ``seed``, ``mode``, ``profile`` and ``exit_code``
    become ``<properties>`` of the first testsuite, and registry-check errors (exit code
    2 without any claim failing) its ``<system-err>``; nothing else of it is written (the
    command line holds paths, which would make the bytes depend on where it ran)."""
    meta = meta or {}
    groups: dict[str, list[Result]] = {}
    for r in results:
        groups.setdefault(claim_group(r.id), []).append(r)
    root = ET.Element("testsuites", {"name": "topogates-verify"})
    every: list[tuple[Result, str | None]] = []
    for i, (group, members) in enumerate(groups.items()):
        suite = ET.SubElement(root, "testsuite", {"name": group})
        if i == 0:
            props = [(k, meta[k]) for k in ("seed", "mode", "profile", "exit_code") if k in meta]
            if props:
                pe = ET.SubElement(suite, "properties")
                for k, v in props:
                    ET.SubElement(pe, "property", {"name": k, "value": _clean(str(v))})
        cases = []
        for r in members:
            tag, message, body = testcase_outcome(r)
            tc = ET.SubElement(suite, "testcase", {"classname": group, "name": _clean(r.id),
                                                   "time": _seconds(r.seconds)})
            if tag == "system-out":
                ET.SubElement(tc, "system-out").text = _clean(body)
            elif tag is not None:
                attrs = {"message": _message(message)}
                if tag != "skipped":
                    attrs["type"] = "harness" if tag == "error" else "FAIL"
                child = ET.SubElement(tc, tag, attrs)
                if body:
                    child.text = _clean(body)
            cases.append((r, tag))
        reg_errors = list((meta.get("registry_check") or {}).get("errors") or []) if i == 0 else []
        if reg_errors:  # not a claim's failure, but the reason for exit code 2: keep it visible
            ET.SubElement(suite, "system-err").text = _clean(
                f"registry check: {len(reg_errors)} error(s); the run exits 2\n"
                + "\n".join(f"- {e}" for e in reg_errors))
        for k, v in _counts(cases).items():
            suite.set(k, v)
        every += cases
    for k, v in _counts(every).items():
        root.set(k, v)
    ET.indent(root, space=" ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_junit(path: Path, results: Sequence[Result], meta: dict | None = None) -> Path:
    """Write :func:`junit_xml` to ``path`` atomically (validate the path first with
    ``runner.output_problem``)."""
    from audits.runner import write_text_atomic
    return write_text_atomic(Path(path), junit_xml(results, meta))
