r"""The verification report behind ``python verify.py --report DIR``.

Writes, from one list of claim results::

    DIR/report.html      self-contained: CSS inline, every figure a base64 PNG data URI, no
                         external resource; one tiny inline script that, on load, records
                         how many figures decoded (body[data-figures-loaded/-total])
    DIR/report.md        the same content; figures as DIR/figures/<name>.png, relative links
    DIR/figures/*.png    the figures (audits/figures.py)
    DIR/results.json     the machine-readable results (audits.runner.results_json)

Sections: summary counts (a FAIL banner when anything FAILs), the claim table (verdict,
measured -- or the SKIP / INCONCLUSIVE reason --, paper label / reference, tolerance,
agrees/differs, whether the claim's negative control discriminates), details of every FAIL /
REFUTED / INCONCLUSIVE / SKIP claim and of every claim with a negative control
(explanation, INCONCLUSIVE category and reason, the control, pinned counterexample,
traceback), TODO claims, the
figures (each caption names the claims it supports and the command that regenerates it),
the theorem-to-code map (:mod:`audits.theorem_map`), the paper-arithmetic audit
(:mod:`theorems.paper_arithmetic`, disagreements first) and the most recent saved
mutation run (:data:`audits.mutation.SUMMARY_PATH`; "not run" with the command when
absent -- a mutation run takes minutes, so the report never starts one).

The page is built once as a list of blocks (:class:`H`, :class:`P`, :class:`Table`,
:class:`Code`, :class:`Fig`, :class:`Details`, :class:`Banner`) and rendered twice by the
Jinja2 templates ``audits/templates/report.md.j2`` (:func:`to_markdown`) and
``report.html.j2`` (:func:`to_html`, autoescaped; the CSS and the on-load script are
``report.css`` and ``report.js`` beside them). Text in a block is *inline content*: a str
(literal text), a :class:`Span` made by :func:`code`, :func:`strong` or :func:`link`, or a
list of those -- there is no Markdown parsing: every text, a claim's statement included,
is literal, and each template escapes it for its format (HTML entities; Markdown
backslash escapes). Nothing depends on the clock: the same results give the same bytes. A
section that cannot be built (a registry missing, an import failing) becomes a note saying
so; the report is always written.
"""
from __future__ import annotations

import base64
import functools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping, Sequence

from theorems.claims import (INCONCLUSIVE_CATEGORIES, REPO_ROOT, Context, Result, Verdict, needs_control,
                             to_jsonable)

__all__ = ["write_report", "build_blocks", "to_markdown", "to_html", "Span", "code", "strong", "link",
           "H", "P", "Table", "Code", "Fig", "Details", "Banner", "mutation_summary_path", "TEMPLATE_DIR"]

VERDICTS = ("PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP", "TODO")
MUTATION_COMMAND = "python -m audits.mutation -j 2"
#: the Jinja2 templates (shipped as package data: pyproject [tool.setuptools.package-data])
TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"


# =========================================================================== inline content


@dataclass(frozen=True)
class Span:
    """One piece of inline content: ``text`` (literal), ``code`` (a code span), ``strong``
    or ``link`` (an in-page link, ``href`` = ``#anchor``; Markdown shows its text only)."""
    kind: str
    text: str = ""
    parts: tuple = ()
    href: str = ""


def _inline(x: Any) -> tuple[Span, ...]:
    """Inline content as a tuple of spans: a str is literal text, a Span itself, a list or
    tuple the concatenation; anything else is ``str(x)``."""
    if isinstance(x, Span):
        return (x,)
    if isinstance(x, (list, tuple)):
        return tuple(s for item in x for s in _inline(item))
    return (Span("text", x if isinstance(x, str) else str(x)),)


def code(s: Any) -> Span:
    return Span("code", str(s))


def strong(*parts: Any) -> Span:
    return Span("strong", parts=_inline(list(parts)))


def link(href: str, *parts: Any) -> Span:
    return Span("link", parts=_inline(list(parts)), href=href)


def _join(sep: Any, items) -> list:
    """``items`` with ``sep`` between them (the inline counterpart of ``sep.join``)."""
    out: list = []
    for i, x in enumerate(items):
        if i:
            out.append(sep)
        out.append(x)
    return out


def _plain(spans: Sequence[Span]) -> str:
    return "".join(s.text if s.kind in ("text", "code") else _plain(s.parts) for s in spans)


# =========================================================================== blocks


@dataclass
class H:
    level: int
    text: Any
    anchor: str | None = None
    kind: ClassVar[str] = "h"

    def __post_init__(self):
        self.text = _inline(self.text)


@dataclass
class P:
    text: Any
    kind: ClassVar[str] = "p"

    def __post_init__(self):
        self.text = _inline(self.text)


@dataclass
class Banner:
    level: str                 # "fail" | "ok" | "note" (the CSS class)
    text: Any
    kind: ClassVar[str] = "banner"

    def __post_init__(self):
        self.text = _inline(self.text)


@dataclass(frozen=True)
class Row:
    cells: tuple
    cls: str = ""
    anchor: str | None = None


@dataclass
class Table:
    head: Sequence[Any]
    rows: list[Sequence[Any]]
    row_class: list[str] | None = None   # CSS class per row (HTML), e.g. "v-FAIL"
    anchors: list[str | None] | None = None
    cls: str = ""                        # CSS class of the table (HTML)
    kind: ClassVar[str] = "table"

    def __post_init__(self):
        self.head = [_inline(h) for h in self.head]
        self.rows = [[_inline(c) for c in row] for row in self.rows]

    @property
    def body(self) -> list[Row]:
        return [Row(tuple(row), (self.row_class[i] if self.row_class else "") or "",
                    self.anchors[i] if self.anchors else None) for i, row in enumerate(self.rows)]


@dataclass
class Code:
    text: str
    lang: str = ""
    kind: ClassVar[str] = "code"

    @property
    def body(self) -> str:
        return self.text.rstrip()


@dataclass
class Fig:
    name: str
    title: str
    png: bytes
    caption: Any
    placeholder: bool = False
    kind: ClassVar[str] = "fig"

    def __post_init__(self):
        self.caption = _inline(self.caption)

    @property
    def base64(self) -> str:
        return base64.b64encode(self.png).decode("ascii")


@dataclass
class Details:
    summary: Any
    blocks: list = field(default_factory=list)
    open: bool = False
    kind: ClassVar[str] = "details"

    def __post_init__(self):
        self.summary = _inline(self.summary)


# =========================================================================== small helpers


def _compact(x: Any, width: int) -> str:
    if x is None:
        return ""
    s = x if isinstance(x, str) else json.dumps(to_jsonable(x), separators=(",", ":"), ensure_ascii=False)
    return s if len(s) <= width else s[: width - 1] + "…"


def _dump(x: Any) -> str:
    return json.dumps(to_jsonable(x), indent=1, sort_keys=True, ensure_ascii=False)


def _anchor(cid: str) -> str:
    return "claim-" + re.sub(r"[^A-Za-z0-9_-]", "-", cid)


def _claim_link(cid: str) -> Span:
    return link(f"#{_anchor(cid)}", code(cid))


def _agree(r: Result) -> str:
    a = r.agrees
    return "" if a is None else ("agrees" if a else "differs")


def mutation_summary_path() -> Path:
    try:
        from audits.mutation import SUMMARY_PATH
        return Path(SUMMARY_PATH)
    except (ImportError, AttributeError):
        return REPO_ROOT / ".cache" / "mutation" / "latest.json"


# =========================================================================== sections


def _summary(results: Sequence[Result], meta: dict) -> list:
    from audits.runner import summary_counts
    s = summary_counts(results)
    v = s["verdicts"]
    out: list = [H(1, "topogates verification report")]
    out.append(P(["Command: ", code(meta.get("command", "")),
                  f" · seed {meta.get('seed')} · mode {meta.get('mode')} · hypothesis profile "
                  f"{meta.get('profile')} · exit code {meta.get('exit_code')}"]))
    fails = [r.id for r in results if r.verdict is Verdict.FAIL]
    if fails:
        out.append(Banner("fail", [strong(f"{len(fails)} claim{'s' if len(fails) != 1 else ''} FAIL"), ": ",
                                   _join(", ", [_claim_link(i) for i in fails])]))
    else:
        out.append(Banner("ok", f"No claim FAILs ({len(results)} claims: {v.get('PASS', 0)} PASS, "
                                f"{v.get('REFUTED', 0)} REFUTED, {v.get('INCONCLUSIVE', 0)} INCONCLUSIVE, "
                                f"{v.get('SKIP', 0)} SKIP, {v.get('TODO', 0)} TODO)."))
    herr = [r.id for r in results if r.harness_error]
    if herr:
        out.append(Banner("fail", [strong("Harness errors"), " (verify exits 2): ",
                                   _join(", ", [code(i) for i in herr])]))
    rc = meta.get("registry_check") or {}
    if rc.get("errors"):
        out.append(Banner("fail", [strong("Registry check errors"), ": ",
                                   _join("; ", [code(e) for e in rc["errors"]])]))
    out += [H(2, "Summary", "summary"),
            Table(list(v), [[str(n) for n in v.values()]],
                  row_class=["summary" + (" has-fail" if v["FAIL"] else "")]),
            P(f"Paper numbers: agrees {s['paper']['agrees']}, differs {s['paper']['differs']}. "
              f"REFUTED means the paper's statement, encoded faithfully, is false (a pinned "
              f"counterexample, re-checked every run); INCONCLUSIVE means the check ran but what it "
              f"found neither certifies nor refutes the statement here (the reason is shown); "
              f"'differs' means our measurement is outside the tolerance declared for the paper's "
              f"printed number -- none of these fails the run. 'control discriminates': the same "
              f"check on input with a known outcome (where the statement should fail, for a "
              f"check that passes here) does (yes) or does not (no) tell the two apart; "
              f"'missing' for an empirical or registry claim without a control (such a claim "
              f"cannot PASS); empty for property and arithmetic claims. 'revised after data' "
              f"marks a criterion changed after a first look at data (the reason is in the "
              f"claim's details).")]
    if rc.get("warnings"):
        out.append(P("Registry check warnings: " + "; ".join(map(str, rc["warnings"]))))
    return out


def _control(r: Result) -> dict | None:
    e = r.evidence
    return dict(e.control) if e is not None and e.control else None


def _control_cell(r: Result) -> Any:
    """yes / **no** (linked to the claim's details), or "" without a control."""
    ctl = _control(r)
    if ctl is None:
        ran = r.evidence is not None and r.verdict not in (Verdict.SKIP, Verdict.TODO) and not r.error
        return strong("missing") if ran and needs_control(r.kind) else ""
    word = "yes" if ctl.get("discriminates") else strong("no")
    return link(f"#detail-{_anchor(r.id)}", word)


def _claims_table(results: Sequence[Result]) -> list:
    from audits.runner import verdict_note
    rows, cls, anchors = [], [], []
    for r in results:
        e = r.evidence
        measured = e.measured if e is not None else None
        note = verdict_note(r)
        if note is not None:
            measured = note
        elif r.error and measured is None:
            measured = r.error
        rows.append([code(r.id), r.kind, strong(r.verdict.value), _compact(measured, 90),
                     e.tried if e is not None else "", r.claim.paper if r.claim is not None else "",
                     _compact(r.reference, 40),
                     _compact(r.tolerance, 30) + (" (revised after data)" if _revised(r) else ""),
                     _agree(r), _control_cell(r),
                     "" if r.verdict is Verdict.TODO else f"{r.seconds:.1f}"])
        cls.append(f"v-{r.verdict.value}")
        anchors.append(_anchor(r.id))
    return [H(2, "Claims", "claims"),
            Table(["ID", "kind", "verdict", "measured", "tried", "paper", "reference", "tolerance",
                   "agrees", "control discriminates", "s"], rows, row_class=cls, anchors=anchors,
                  cls="claims")]


def _backends_table(results: Sequence[Result]) -> list:
    """The claims run on both PointMaze mechanisms (``theorems.backends``), side by side:
    each backend's verdict and measurement; the claim's verdict is the paper's environment's."""
    from theorems.backends import BACKENDS, LABELS, PAPERS_ENV
    rows, anchors = [], []
    for r in results:
        e = r.evidence
        per = e.details.get("backends") if e is not None and isinstance(e.details, dict) else None
        if not isinstance(per, Mapping) or set(per) != set(BACKENDS):
            continue
        cells = []
        for b in BACKENDS:
            cells += [strong(str(per[b].get("verdict"))),
                      _compact(per[b]["measured"] if "measured" in per[b] else per[b].get("reason"), 120)]
        verdicts = {str(per[b].get("verdict")) for b in BACKENDS}
        agree = "n/a (no instance)" if "no instance" in verdicts else "yes" if len(verdicts) == 1 else strong("no")
        rows.append([code(r.id), strong(r.verdict.value)] + cells + [agree])
        anchors.append("backends-" + _anchor(r.id))
    if not rows:
        return []
    head = ["ID", "verdict"]
    for b in BACKENDS:
        head += [f"{LABELS[b]}: verdict", "measured"]
    return [H(2, "Two mechanisms", "backends"),
            P(f"Claims whose meaning depends on the mechanism run on both PointMaze backends, on the "
              f"same layouts, tasks and data sizes; the verdict is {LABELS[PAPERS_ENV]}'s, except where the "
              f"statement has no instance there (decided from the environment, e.g. an observation without the "
              f"velocity block a statement is about): then the other backend's."),
            Table(head + ["agree"], rows, anchors=anchors, cls="claims")]


_DETAIL_VERDICTS = (Verdict.FAIL, Verdict.REFUTED, Verdict.INCONCLUSIVE, Verdict.SKIP)


def _inconclusive_block(inc: Any) -> P:
    inc = dict(inc) if isinstance(inc, Mapping) else {}
    cat = str(inc.get("category", "?"))
    desc = INCONCLUSIVE_CATEGORIES.get(cat, "unknown category")
    return P([strong("Inconclusive"), " — ", code(cat), f" ({desc}): ", str(inc.get("reason", ""))])


def _revised(r: Result) -> list:
    """The evidence's ``revised_after_data`` entries as a list ({what, reason} each)."""
    rev = r.evidence.revised_after_data if r.evidence is not None else None
    if rev is None:
        return []
    return [dict(x) for x in (rev if isinstance(rev, (list, tuple)) else [rev]) if isinstance(x, Mapping)]


def _control_blocks(ctl: dict) -> list:
    disc = bool(ctl.get("discriminates"))
    res = ctl.get("result")
    verdict = "it discriminates" if disc else strong("it does not discriminate")
    head = P([strong("Control"), " (the same check on input with a known outcome): ",
              str(ctl.get("what", "")), " — ", verdict, "."])
    if isinstance(res, str) and "\n" not in res and len(res) <= 200:
        return [head, P(["Control result: ", code(res)])]
    return [head, P("Control result:"), Code(_dump(res), "json")]


def _details(results: Sequence[Result]) -> list:
    det = [r for r in results if r.verdict in _DETAIL_VERDICTS or _control(r) is not None or _revised(r)]
    out: list = []
    if det:
        out.append(H(2, "Details", "details"))
    for r in det:
        e = r.evidence
        out.append(H(3, [code(r.id), f" — {r.verdict.value}"], "detail-" + _anchor(r.id)))
        if r.claim is not None:
            out.append(P([strong(r.claim.paper), ": ", r.claim.statement]))
            out.append(P(["Code: ", _join(", ", [code(c) for c in r.claim.code]) or "—"]))
        if r.error:
            out.append(P(["Error: ", code(r.error)]))
        if e is not None:
            if e.skip_reason:
                out.append(P(f"Skipped: {e.skip_reason}"))
            if r.verdict is Verdict.INCONCLUSIVE and e.inconclusive is not None:
                out.append(_inconclusive_block(e.inconclusive))
                if e.measured is not None:     # the claim table shows the reason instead
                    out.append(P(["Measured: ", code(_compact(e.measured, 300))]))
            if e.explanation:
                out.append(P(e.explanation))
            if _control(r) is not None:
                out += _control_blocks(_control(r))
            for rev in _revised(r):
                out.append(P([strong("Revised after data"), " — ", str(rev.get("what", "")), ". Reason: ",
                              str(rev.get("reason", ""))]))
            if e.counterexample is not None:
                out += [P("Counterexample (pinned, re-checked every run):"), Code(_dump(e.counterexample), "json")]
            tb = e.details.get("traceback") if isinstance(e.details, dict) else None
            if tb:
                out.append(Code(str(tb).rstrip()))
    todo = [r.id for r in results if r.verdict is Verdict.TODO]
    if todo:
        out += [H(2, "Not implemented (TODO)", "todo"), P(_join(", ", [code(i) for i in todo]))]
    return out


def _figures(figs: Sequence) -> list:
    from audits.figures import png_bytes
    out: list = [H(2, "Figures", "figures")]
    if not figs:
        out.append(P("Figures were not rendered."))
    for i, r in enumerate(figs, 1):
        cap = [strong(f"Figure {i}. {r.title}."), " ", r.caption, " Supports: ",
               _join(", ", [_claim_link(c) for c in r.claims]), ". Regenerate: ", code(r.command), "."]
        out.append(Fig(r.name, r.title, png_bytes(r.fig), cap, r.placeholder))
    return out


def _theorem_map(results: Sequence[Result], registry, declared, registry_dir: Path) -> list:
    from audits import theorem_map as tm
    out: list = [H(2, "Theorem-to-code map", "theorem-map")]
    static = tm.audit_static(registry, declared, registry_dir=registry_dir)
    verdicts = {r.id: r.verdict.value for r in results}
    gmap = tm.build_map(static, verdicts, registry=registry)
    t = gmap["totals"]
    out.append(P(f"{t['stated']} claims stated, {t['implemented']} implemented: PASS {t['PASS']}, FAIL "
                 f"{t['FAIL']}, REFUTED {t['REFUTED']}, INCONCLUSIVE {t['INCONCLUSIVE']}, SKIP {t['SKIP']}, "
                 f"not run {t['not run']}, TODO {t['TODO']}. Dependency graph (from the proofs, Appendix B): {t['nodes']} nodes, "
                 f"{t['nodes checked']} checked (the node and everything it uses pass), "
                 f"{t['nodes unencoded']} stated in the paper with no claim ID. Verdicts of this run; "
                 f"claims not in this run count as 'not run'."))
    gates = tm.gate_problems(static)
    out.append(Banner("fail" if gates else "ok",
                      ["CI gate (dangling code references, registered claims without a negative test): ",
                       strong("FAIL" if gates else "ok"), f" ({len(gates)} problems)."]))
    if gmap.get("cycles"):
        out.append(P("Dependency cycles: " + "; ".join(" → ".join(c) for c in gmap["cycles"])))
    rows, cls = [], []
    for n in gmap["nodes"]:
        c = n["counts"]
        st = n["status"] + (" (rests on refuted)" if n["rests_on_refuted"] else "")
        rows.append([code(n["label"]), n["title"], ", ".join(n["uses"]) or "—", c["stated"], c["implemented"],
                     c["PASS"], c["FAIL"], c["REFUTED"], c["INCONCLUSIVE"], c["SKIP"] + c["not run"], c["TODO"],
                     strong(st), ", ".join(n["blocked_by"]) or "—"])
        cls.append("n-" + n["status"].replace(" ", "-"))
    out.append(Table(["node", "result", "uses", "stated", "impl.", "PASS", "FAIL", "REFUTED", "INCONCLUSIVE",
                      "SKIP/not run", "TODO", "status", "blocked by"], rows, row_class=cls))
    crow = []
    for r in static["claims"]:
        paths = _join(", ", [[code(c["path"]), "" if c["state"] == "ok" else f" ({c['state']})"]
                             for c in r.get("code", [])])
        reg = r["status"] == "registered"
        crow.append([[code(r["id"]), "" if r["declared"] else " (extra)"], r["kind"], r["status"],
                     gmap["claims"].get(r["id"], {}).get("verdict", ""), r["node"], paths or "—",
                     len(r.get("positive_tests", [])) if reg else "", len(r.get("negative_tests", [])) if reg else "",
                     r.get("registry") or ""])
    out.append(Details("Claims: code, tests and registries", [Table(
        ["ID", "kind", "status", "verdict", "node", "code", "positive tests", "negative tests", "registry"], crow)]))
    out.append(Details("Registries", [Table(["registry", "file", "writer", "read by"], [
        [code(r["name"]), "yes" if r["file"] else "no", "yes" if r["writer"] else "no",
         ", ".join(r["read_by"]) or "—"] for r in static["registries"]])]))
    out.append(Details("Out of scope", [Table(["result", "reason"], [
        [code(k), v] for k, v in static["out_of_scope"].items()])]))
    probs = static["problems"]
    out.append(Details(f"Problems ({len(probs)})", [Table(["gate", "kind", "message"], [
        ["gate" if p["gate"] else "", p["kind"], p["message"]] for p in probs]) if probs else P("None.")],
        open=bool(gates)))
    return out


def _fmt(x) -> str:
    from theorems.paper_arithmetic import format_value
    return format_value(x)


def _arithmetic() -> list:
    from theorems.paper_arithmetic import GROUPS, audit
    res = audit()
    n_ag = sum(r.agrees is True for r in res)
    n_diff = sum(r.agrees is False for r in res)
    n_err = sum(r.error is not None for r in res)
    n_orc = sum(not r.oracle_ok for r in res)
    out: list = [H(2, "Paper arithmetic", "arithmetic"),
                 P(f"{len(res)} derived numbers printed by the paper, recomputed from its own printed inputs "
                   f"(primary implementation and independent oracle): {n_ag} agree, {n_diff} differ, {n_err} "
                   f"could not be recomputed, {n_orc} primary/oracle disagreements. Tolerance: half a unit in "
                   f"the last printed digit plus the propagated rounding of the printed inputs "
                   f"(theorems/paper_arithmetic.py). Command: python -m audits.paper_arithmetic")]
    if n_err or n_orc:
        out.append(Banner("fail", f"{n_err + n_orc} arithmetic items could not be recomputed consistently."))

    def row(r):
        stated = r.item.stated if r.item.stated is not None else _fmt(r.stated_value)
        v = "error: " + r.error if r.error else ("agrees" if r.agrees else "differs")
        return [code(r.item.name), r.item.where, r.line or "—", r.item.formula,
                f"{r.item.relation} {stated}", _fmt(r.recomputed), _fmt(r.tolerance.get("total")), strong(v)]
    head = ["item", "where", "line", "formula", "stated", "recomputed", "tolerance", "verdict"]
    diff = [r for r in res if r.agrees is False or r.error]
    if diff:
        out += [H(3, "Numbers that do not agree"),
                Table(head, [row(r) for r in diff], row_class=["differs"] * len(diff))]
    for g, desc in GROUPS.items():
        rs = [r for r in res if r.item.group == g]
        if rs:
            out.append(Details(f"A.arith.{g} — {desc} ({len(rs)} items, "
                               f"{sum(r.agrees is False for r in rs)} differ)",
                               [Table(head, [row(r) for r in rs],
                                      row_class=["differs" if r.agrees is False else "" for r in rs])]))
    return out


def _mutation(path: Path) -> list:
    out: list = [H(2, "Fault injection (mutation)", "mutation")]
    if not path.is_file():
        out.append(Banner("note", ["Not run — command: ", code(MUTATION_COMMAND), " (takes minutes; it saves "
                                   "its summary to ", code(_rel(path)), ", which this report embeds)."]))
        return out
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        c = doc["counts"]
        lo, hi = doc["wilson95"]
        rate = doc["kill_rate"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        out.append(Banner("fail", ["The saved mutation summary ", code(_rel(path)), " is unreadable "
                                   f"({type(exc).__name__}: {exc}); rerun ", code(MUTATION_COMMAND), "."]))
        return out
    run = doc.get("run", {})
    commit = run.get("git_commit")
    out.append(P([f"Most recent saved run: {run.get('date_utc', 'date unknown')}, commit ",
                  code((commit or "unknown")[:12]), " (dirty tree)" if run.get("git_dirty") else "",
                  ", command ", code(run.get("command", "?")), f", selection {run.get('selection', '?')}; from ",
                  code(_rel(path)), "."]))
    try:
        rate_s = f"{float(rate):.3f}"
    except (TypeError, ValueError):
        rate_s = str(rate)
    n = doc.get("n_scored")
    gate = run.get("gate")
    below = gate is not None and (not n or float(rate) < float(gate))
    out.append(Banner("fail" if below else "ok", [
        f"{len(doc.get('results', []))} faults: killed {c.get('killed')}, timeout {c.get('timeout')}, survived "
        f"{c.get('survived')}, equivalent {c.get('equivalent')}, stale {c.get('stale')}. Kill rate ",
        strong(rate_s), f" (n = {n}; Wilson 95 % [{lo:.3f}, {hi:.3f}])",
        [f"; gate {gate}: ", strong("FAIL" if below else "ok")] if gate is not None else "", "."]))
    rows, cls = [], []
    for r in doc.get("results", []):
        rows.append([r.get("id"), r.get("file"), r.get("description"), strong(str(r.get("status"))),
                     r.get("killed_by") or "—", f"{float(r.get('seconds', 0)):.1f}", r.get("note") or "—"])
        cls.append("m-" + str(r.get("status")))
    out.append(Details("Faults", [Table(["fault", "file", "fault injected", "status", "detected by", "s", "note"],
                                        rows, row_class=cls)],
                       open=any(r.get("status") in ("survived", "stale") for r in doc.get("results", []))))
    return out


def _rel(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def _guard(title: str, anchor: str, fn, *args) -> list:
    """Run a section builder; on failure, a note saying the section could not be built."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - a broken section must not take the report down
        return [H(2, title, anchor),
                Banner("fail", ["This section could not be built: ", code(f"{type(exc).__name__}: {exc}")])]


def build_blocks(results: Sequence[Result], meta: dict, *, figures: Sequence = (), registry=None,
                 declared=None, registry_dir: Path | None = None, mutation_path: Path | None = None) -> list:
    """The report as blocks (see the module docstring)."""
    registry_dir = Path(registry_dir) if registry_dir is not None else REPO_ROOT / "registries"
    blocks: list = []
    blocks += _summary(results, meta)
    blocks += _claims_table(results)
    blocks += _backends_table(results)
    blocks += _details(results)
    blocks += _guard("Figures", "figures", _figures, figures)
    if registry is None or declared is None:
        import theorems
        from theorems.claims import declared_claims
        registry = registry if registry is not None else theorems.load_claims()
        declared = declared if declared is not None else declared_claims()
    blocks += _guard("Theorem-to-code map", "theorem-map", _theorem_map, results, registry, declared, registry_dir)
    blocks += _guard("Paper arithmetic", "arithmetic", _arithmetic)
    blocks += _guard("Fault injection (mutation)", "mutation", _mutation,
                     Path(mutation_path) if mutation_path is not None else mutation_summary_path())
    return blocks


# =========================================================================== rendering (Jinja2)


def _md_escape(s: Any) -> str:
    """Literal text in Markdown: backslash-escape what would start markup, one line."""
    t = str(s).replace("\\", "\\\\").replace("\n", " ").replace("*", "\\*").replace("`", "\\`")
    return t.replace("<", "&lt;").replace("[", "\\[")


def _md_code(s: Any) -> str:
    """The content of a Markdown code span (a backtick would end it; one line)."""
    return str(s).replace("`", "'").replace("\n", " ")


@functools.lru_cache(maxsize=1)
def _environment():
    import jinja2
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)),
        autoescape=jinja2.select_autoescape(enabled_extensions=("html.j2",), default_for_string=True,
                                            default=False),
        trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined, auto_reload=False)
    env.filters["md"] = _md_escape
    env.filters["md_code"] = _md_code
    return env


def to_markdown(blocks: Sequence, figure_dir: str = "figures") -> str:
    text = _environment().get_template("report.md.j2").render(blocks=list(blocks), figure_dir=figure_dir)
    return text.rstrip() + "\n"


def to_html(blocks: Sequence) -> str:
    title = next((_plain(b.text) for b in blocks if isinstance(b, H) and b.level == 1), "report")
    nav = [b for b in blocks if isinstance(b, H) and b.level == 2 and b.anchor]
    return _environment().get_template("report.html.j2").render(blocks=list(blocks), title=title, nav=nav)


# =========================================================================== entry point


def write_report(directory: Path, results: Sequence[Result], meta: dict, *, ctx: Context | None = None,
                 registry=None, declared=None, figures: bool = True, mutation_path: Path | None = None) -> dict:
    """Write report.html, report.md, figures/*.png and results.json into ``directory``.

    ``ctx``: where the registries and the data cache are (default: the repository's);
    ``registry`` / ``declared``: the claim registry and CLAIMS.md rows for the theorem map
    (default: ``theorems.load_claims()`` / ``declared_claims()``); ``figures=False`` skips the
    figures (tests of the page logic). Returns {"html", "md", "json", "figures": [paths]}.
    """
    from audits.figures import render_all
    from audits.runner import write_json
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ctx = ctx if ctx is not None else Context(mode="quick", quiet=True)
    fctx = Context(seed=0, mode="quick", quiet=True, registry_dir=ctx.registry_dir, cache_dir=ctx.cache_dir)
    figs = render_all(fctx) if figures else []
    blocks = build_blocks(results, meta, figures=figs, registry=registry, declared=declared,
                          registry_dir=ctx.registry_dir, mutation_path=mutation_path)
    fdir = d / "figures"
    paths = []
    if figs:
        fdir.mkdir(exist_ok=True)
        for b in blocks:
            if isinstance(b, Fig):
                p = fdir / f"{b.name}.png"
                p.write_bytes(b.png)
                paths.append(p)
    md, page = d / "report.md", d / "report.html"
    md.write_text(to_markdown(blocks), encoding="utf-8")
    page.write_text(to_html(blocks), encoding="utf-8")
    js = write_json(d / "results.json", results, meta)
    return {"html": page, "md": md, "json": js, "figures": paths}
