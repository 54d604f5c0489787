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
:class:`Code`, :class:`Fig`, :class:`Details`, :class:`Banner`) and rendered twice
(:func:`to_markdown`, :func:`to_html`). Text is literal unless wrapped in :class:`M`
(inline Markdown subset: ```code``` and ``**bold**``). Nothing depends on the clock: the
same results give the same bytes. A section that cannot be built (a registry missing, an
import failing) becomes a note saying so; the report is always written.
"""
from __future__ import annotations

import base64
import html
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from theorems.claims import (INCONCLUSIVE_CATEGORIES, REPO_ROOT, Context, Result, Verdict, needs_control,
                             to_jsonable)

__all__ = ["write_report", "build_blocks", "to_markdown", "to_html", "M", "H", "P", "Table", "Code",
           "Fig", "Details", "Banner", "mutation_summary_path"]

VERDICTS = ("PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP", "TODO")
MUTATION_COMMAND = "python -m audits.mutation -j 2"


# =========================================================================== blocks


class M(str):
    """Text in the inline Markdown subset (`code`, **bold**); plain str is literal."""


@dataclass
class H:
    level: int
    text: str
    anchor: str | None = None


@dataclass
class P:
    text: str                  # str (literal) or M


@dataclass
class Banner:
    kind: str                  # "fail" | "ok" | "note"
    text: str


@dataclass
class Table:
    head: Sequence[str]
    rows: list[Sequence[Any]]
    row_class: list[str] | None = None   # CSS class per row (HTML), e.g. "v-FAIL"
    anchors: list[str | None] | None = None
    cls: str = ""                        # CSS class of the table (HTML)


@dataclass
class Code:
    text: str
    lang: str = ""


@dataclass
class Fig:
    name: str
    title: str
    png: bytes
    caption: str               # M
    placeholder: bool = False


@dataclass
class Details:
    summary: str
    blocks: list = field(default_factory=list)
    open: bool = False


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


def _code(s: Any) -> str:
    """A code span of ``s`` in the inline subset (backticks in s are replaced)."""
    return "`" + str(s).replace("`", "'") + "`"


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
    out.append(P(M(f"Command: {_code(meta.get('command', ''))} · seed {meta.get('seed')} · mode "
                   f"{meta.get('mode')} · hypothesis profile {meta.get('profile')} · exit code "
                   f"{meta.get('exit_code')}")))
    fails = [r.id for r in results if r.verdict is Verdict.FAIL]
    if fails:
        out.append(Banner("fail", M(f"**{len(fails)} claim{'s' if len(fails) != 1 else ''} FAIL**: "
                                    + ", ".join(f"[{_code(i)}](#{_anchor(i)})" for i in fails))))
    else:
        out.append(Banner("ok", M(f"No claim FAILs ({len(results)} claims: {v.get('PASS', 0)} PASS, "
                                  f"{v.get('REFUTED', 0)} REFUTED, {v.get('INCONCLUSIVE', 0)} INCONCLUSIVE, "
                                  f"{v.get('SKIP', 0)} SKIP, {v.get('TODO', 0)} TODO).")))
    herr = [r.id for r in results if r.harness_error]
    if herr:
        out.append(Banner("fail", M("**Harness errors** (verify exits 2): " + ", ".join(_code(i) for i in herr))))
    rc = meta.get("registry_check") or {}
    if rc.get("errors"):
        out.append(Banner("fail", M("**Registry check errors**: " + "; ".join(_code(e) for e in rc["errors"]))))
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
        return M("**missing**") if ran and needs_control(r.kind) else ""
    word = "yes" if ctl.get("discriminates") else "**no**"
    return M(f"[{word}](#detail-{_anchor(r.id)})")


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
        rows.append([M(_code(r.id)), r.kind, M(f"**{r.verdict.value}**"), _compact(measured, 90),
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


_DETAIL_VERDICTS = (Verdict.FAIL, Verdict.REFUTED, Verdict.INCONCLUSIVE, Verdict.SKIP)


def _inconclusive_block(inc: Any) -> P:
    inc = dict(inc) if isinstance(inc, Mapping) else {}
    cat = str(inc.get("category", "?"))
    desc = INCONCLUSIVE_CATEGORIES.get(cat, "unknown category")
    return P(M(f"**Inconclusive** — {_code(cat)} ({_escape_inline(desc)}): "
               + _escape_inline(inc.get("reason", ""))))


def _revised(r: Result) -> list:
    """The evidence's ``revised_after_data`` entries as a list ({what, reason} each)."""
    rev = r.evidence.revised_after_data if r.evidence is not None else None
    if rev is None:
        return []
    return [dict(x) for x in (rev if isinstance(rev, (list, tuple)) else [rev]) if isinstance(x, Mapping)]


def _control_blocks(ctl: dict) -> list:
    disc = bool(ctl.get("discriminates"))
    res = ctl.get("result")
    verdict = "it discriminates" if disc else "**it does not discriminate**"
    head = P(M(f"**Control** (the same check on input with a known outcome): "
               f"{_escape_inline(ctl.get('what', ''))} — {verdict}."))
    if isinstance(res, str) and "\n" not in res and len(res) <= 200:
        return [head, P(M("Control result: " + _code(res)))]
    return [head, P("Control result:"), Code(_dump(res), "json")]


def _details(results: Sequence[Result]) -> list:
    det = [r for r in results if r.verdict in _DETAIL_VERDICTS or _control(r) is not None or _revised(r)]
    out: list = []
    if det:
        out.append(H(2, "Details", "details"))
    for r in det:
        e = r.evidence
        out.append(H(3, M(f"{_code(r.id)} — {r.verdict.value}"), "detail-" + _anchor(r.id)))
        if r.claim is not None:
            out.append(P(M(f"**{_escape_inline(r.claim.paper)}**: " + _escape_inline(r.claim.statement))))
            out.append(P(M("Code: " + (", ".join(_code(c) for c in r.claim.code) or "—"))))
        if r.error:
            out.append(P(M(f"Error: {_code(r.error)}")))
        if e is not None:
            if e.skip_reason:
                out.append(P(f"Skipped: {e.skip_reason}"))
            if r.verdict is Verdict.INCONCLUSIVE and e.inconclusive is not None:
                out.append(_inconclusive_block(e.inconclusive))
                if e.measured is not None:     # the claim table shows the reason instead
                    out.append(P(M("Measured: " + _code(_compact(e.measured, 300)))))
            if e.explanation:
                out.append(P(e.explanation))
            if _control(r) is not None:
                out += _control_blocks(_control(r))
            for rev in _revised(r):
                out.append(P(M("**Revised after data** — " + _escape_inline(rev.get("what", "")) + ". Reason: "
                               + _escape_inline(rev.get("reason", "")))))
            if e.counterexample is not None:
                out += [P("Counterexample (pinned, re-checked every run):"), Code(_dump(e.counterexample), "json")]
            tb = e.details.get("traceback") if isinstance(e.details, dict) else None
            if tb:
                out.append(Code(str(tb).rstrip()))
    todo = [r.id for r in results if r.verdict is Verdict.TODO]
    if todo:
        out += [H(2, "Not implemented (TODO)", "todo"), P(M(", ".join(_code(i) for i in todo)))]
    return out


def _escape_inline(s: str) -> str:
    return str(s).replace("`", "'").replace("**", "\\*\\*")


def _figures(figs: Sequence) -> list:
    from audits.figures import png_bytes
    out: list = [H(2, "Figures", "figures")]
    if not figs:
        out.append(P("Figures were not rendered."))
    for i, r in enumerate(figs, 1):
        cap = M(f"**Figure {i}. {r.title}.** " + _escape_inline(r.caption) + " Supports: "
                + ", ".join(f"[{_code(c)}](#{_anchor(c)})" for c in r.claims)
                + f". Regenerate: {_code(r.command)}.")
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
                      M(f"CI gate (dangling code references, registered claims without a negative test): "
                        f"**{'FAIL' if gates else 'ok'}** ({len(gates)} problems).")))
    if gmap.get("cycles"):
        out.append(P("Dependency cycles: " + "; ".join(" → ".join(c) for c in gmap["cycles"])))
    rows, cls = [], []
    for n in gmap["nodes"]:
        c = n["counts"]
        st = n["status"] + (" (rests on refuted)" if n["rests_on_refuted"] else "")
        rows.append([M(_code(n["label"])), n["title"], ", ".join(n["uses"]) or "—", c["stated"], c["implemented"],
                     c["PASS"], c["FAIL"], c["REFUTED"], c["INCONCLUSIVE"], c["SKIP"] + c["not run"], c["TODO"],
                     M(f"**{st}**"),
                     ", ".join(n["blocked_by"]) or "—"])
        cls.append("n-" + n["status"].replace(" ", "-"))
    out.append(Table(["node", "result", "uses", "stated", "impl.", "PASS", "FAIL", "REFUTED", "INCONCLUSIVE",
                      "SKIP/not run", "TODO", "status", "blocked by"], rows, row_class=cls))
    crow = []
    for r in static["claims"]:
        code = ", ".join(_code(c["path"]) + ("" if c["state"] == "ok" else f" ({c['state']})")
                         for c in r.get("code", []))
        reg = r["status"] == "registered"
        crow.append([M(_code(r["id"]) + ("" if r["declared"] else " (extra)")), r["kind"], r["status"],
                     gmap["claims"].get(r["id"], {}).get("verdict", ""), r["node"], M(code or "—"),
                     len(r.get("positive_tests", [])) if reg else "", len(r.get("negative_tests", [])) if reg else "",
                     r.get("registry") or ""])
    out.append(Details("Claims: code, tests and registries", [Table(
        ["ID", "kind", "status", "verdict", "node", "code", "positive tests", "negative tests", "registry"], crow)]))
    out.append(Details("Registries", [Table(["registry", "file", "writer", "read by"], [
        [M(_code(r["name"])), "yes" if r["file"] else "no", "yes" if r["writer"] else "no",
         ", ".join(r["read_by"]) or "—"] for r in static["registries"]])]))
    out.append(Details("Out of scope", [Table(["result", "reason"], [
        [M(_code(k)), v] for k, v in static["out_of_scope"].items()])]))
    probs = static["problems"]
    out.append(Details(f"Problems ({len(probs)})", [Table(["gate", "kind", "message"], [
        ["gate" if p["gate"] else "", p["kind"], p["message"]] for p in probs]) if probs else P("None.")],
        open=bool(gates)))
    return out


def _fmt(x) -> str:
    from theorems.paper_arithmetic import _fmt as f
    return f(x)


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
        return [M(_code(r.item.name)), r.item.where, r.line or "—", r.item.formula,
                f"{r.item.relation} {stated}", _fmt(r.recomputed), _fmt(r.tolerance.get("total")), M(f"**{v}**")]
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
        out.append(Banner("note", M(f"Not run — command: {_code(MUTATION_COMMAND)} (takes minutes; it saves "
                                    f"its summary to {_code(_rel(path))}, which this report embeds).")))
        return out
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        c = doc["counts"]
        lo, hi = doc["wilson95"]
        rate = doc["kill_rate"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        out.append(Banner("fail", M(f"The saved mutation summary {_code(_rel(path))} is unreadable "
                                    f"({type(exc).__name__}: {exc}); rerun {_code(MUTATION_COMMAND)}.")))
        return out
    run = doc.get("run", {})
    commit = run.get("git_commit")
    when = M(f"Most recent saved run: {run.get('date_utc', 'date unknown')}, commit "
             f"{_code((commit or 'unknown')[:12])}{' (dirty tree)' if run.get('git_dirty') else ''}, "
             f"command {_code(run.get('command', '?'))}, selection {run.get('selection', '?')}; "
             f"from {_code(_rel(path))}.")
    out.append(P(when))
    try:
        rate_s = f"{float(rate):.3f}"
    except (TypeError, ValueError):
        rate_s = str(rate)
    n = doc.get("n_scored")
    gate = run.get("gate")
    below = gate is not None and (not n or float(rate) < float(gate))
    out.append(Banner("fail" if below else "ok", M(
        f"{len(doc.get('results', []))} faults: killed {c.get('killed')}, timeout {c.get('timeout')}, survived "
        f"{c.get('survived')}, equivalent {c.get('equivalent')}, stale {c.get('stale')}. Kill rate "
        f"**{rate_s}** (n = {n}; Wilson 95 % [{lo:.3f}, {hi:.3f}])"
        + (f"; gate {gate}: **{'FAIL' if below else 'ok'}**" if gate is not None else "") + ".")))
    rows, cls = [], []
    for r in doc.get("results", []):
        rows.append([r.get("id"), r.get("file"), r.get("description"), M(f"**{r.get('status')}**"),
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
                Banner("fail", M(f"This section could not be built: {_code(f'{type(exc).__name__}: {exc}')}"))]


def build_blocks(results: Sequence[Result], meta: dict, *, figures: Sequence = (), registry=None,
                 declared=None, registry_dir: Path | None = None, mutation_path: Path | None = None) -> list:
    """The report as blocks (see the module docstring)."""
    registry_dir = Path(registry_dir) if registry_dir is not None else REPO_ROOT / "registries"
    blocks: list = []
    blocks += _summary(results, meta)
    blocks += _claims_table(results)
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


# =========================================================================== Markdown


_MD_LINK = re.compile(r"\[([^\]]*)\]\(#[^)\s]*\)")


def _md_text(s: Any) -> str:
    if isinstance(s, M):      # in-page links (#claim-…) only exist in the HTML
        return _MD_LINK.sub(r"\1", str(s)).replace("\n", " ")
    t = str(s).replace("\\", "\\\\").replace("\n", " ").replace("*", "\\*").replace("`", "\\`")
    return t.replace("<", "&lt;").replace("[", "\\[")


def _md_cell(s: Any) -> str:
    return _md_text(s).replace("|", "\\|")


def to_markdown(blocks: Sequence, figure_dir: str = "figures") -> str:
    out: list[str] = []

    def emit(b):
        nonlocal out
        if isinstance(b, H):
            out.append("#" * b.level + " " + _md_text(b.text))
            out.append("")
        elif isinstance(b, P):
            out += [_md_text(b.text), ""]
        elif isinstance(b, Banner):
            out += ["> " + _md_text(b.text), ""]
        elif isinstance(b, Table):
            out.append("| " + " | ".join(_md_cell(h) for h in b.head) + " |")
            out.append("|" + "---|" * len(b.head))
            for row in b.rows:
                out.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
            out.append("")
        elif isinstance(b, Code):
            out += [f"```{b.lang}", b.text.rstrip(), "```", ""]
        elif isinstance(b, Fig):
            out += [f"![{_md_text(b.title)}]({figure_dir}/{b.name}.png)", "", _md_text(b.caption), ""]
        elif isinstance(b, Details):
            out += [f"**{_md_text(b.summary)}**", ""]
            for x in b.blocks:
                emit(x)
        else:  # pragma: no cover - programming error
            raise TypeError(f"unknown block {type(b).__name__}")

    for b in blocks:
        emit(b)
    return "\n".join(out).rstrip() + "\n"


# =========================================================================== HTML

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;margin:0 auto;
max-width:1280px;padding:1rem 1.5rem 4rem;color:#1b1b1b;line-height:1.4;font-size:14px}
h1{font-size:1.6rem;margin:.5rem 0}h2{font-size:1.3rem;margin-top:2rem;border-bottom:2px solid #ddd;
padding-bottom:.2rem}h3{font-size:1.05rem;margin-top:1.2rem}
nav{font-size:.9rem;margin:.3rem 0 1rem}nav a{margin-right:.8rem}
table{border-collapse:collapse;margin:.5rem 0 1rem;font-size:12.5px;width:100%}
th,td{border:1px solid #d6d6d6;padding:3px 6px;text-align:left;vertical-align:top}
th{background:#f3f3f3;position:sticky;top:0}
td{overflow-wrap:anywhere}td code,td strong{overflow-wrap:normal}
table.claims td:nth-child(-n+3),table.claims td:nth-child(n+9){white-space:nowrap;overflow-wrap:normal}
table.claims td:nth-child(4){min-width:16em}table.claims td:nth-child(5){min-width:10em}
code{font-family:"DejaVu Sans Mono",Menlo,Consolas,monospace;font-size:.92em;background:#f5f5f5;
padding:0 2px;border-radius:2px}
pre{background:#f7f7f7;border:1px solid #e2e2e2;padding:.6rem;overflow-x:auto;font-size:12px}
.banner{padding:.6rem .9rem;border-radius:4px;margin:.6rem 0;border:1px solid}
.banner.fail{background:#fde2e1;border-color:#d62728;color:#7a0b0b;font-size:1.05rem}
.banner.ok{background:#e6f4e6;border-color:#2ca02c}.banner.note{background:#fff4e5;border-color:#ff7f0e}
tr.v-PASS td:nth-child(3){color:#1c7c1c}
tr.v-FAIL td{background:#fde2e1}tr.v-FAIL td:nth-child(3){color:#b00000;font-size:1.1em}
tr.v-REFUTED td:nth-child(3){color:#8e3ab8}tr.v-SKIP td:nth-child(3){color:#8a6d00}
tr.v-INCONCLUSIVE td:nth-child(3){color:#c05a00}
tr.v-TODO td{color:#888}
tr.summary td{font-size:1.2em;text-align:center}tr.summary.has-fail td:nth-child(2){background:#fde2e1;
color:#b00000;font-weight:bold}
tr.differs td{background:#fff1d6}tr.n-failing td{background:#fde2e1}tr.n-checked td:nth-child(12){color:#1c7c1c}
tr.m-survived td,tr.m-stale td{background:#fff1d6}
figure{margin:1rem 0 2rem;border:1px solid #e2e2e2;padding:.5rem;border-radius:4px}
figure img{max-width:100%;height:auto;display:block;margin:0 auto}
figure.placeholder{border-color:#ff7f0e}
figcaption{font-size:.9rem;margin-top:.4rem}
details{margin:.4rem 0}summary{cursor:pointer;font-weight:600}
"""

_SCRIPT = """window.addEventListener('load',function(){var im=document.images,ok=0;
for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){ok++;}}
document.body.dataset.figuresLoaded=String(ok);document.body.dataset.figuresTotal=String(im.length);});"""

_INLINE = re.compile(r"`([^`]*)`|\*\*(.+?)\*\*|\[([^\]]*)\]\((#[^)\s]*)\)")


def _html_inline(s: str) -> str:
    out, pos = [], 0
    for m in _INLINE.finditer(s):
        out.append(html.escape(s[pos:m.start()].replace("\\*", "*")))
        if m.group(1) is not None:
            out.append(f"<code>{html.escape(m.group(1))}</code>")
        elif m.group(2) is not None:
            out.append(f"<strong>{_html_inline(m.group(2))}</strong>")
        else:
            out.append(f'<a href="{html.escape(m.group(4))}">{_html_inline(m.group(3))}</a>')
        pos = m.end()
    out.append(html.escape(s[pos:].replace("\\*", "*")))
    return "".join(out)


def _html_text(s: Any) -> str:
    return _html_inline(str(s)) if isinstance(s, M) else html.escape(str(s))


def to_html(blocks: Sequence) -> str:
    title = next((b.text for b in blocks if isinstance(b, H) and b.level == 1), "report")
    nav = [b for b in blocks if isinstance(b, H) and b.level == 2 and b.anchor]
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{html.escape(str(title))}</title>", f"<style>{_CSS}</style>",
           f"<script>{_SCRIPT}</script>", "</head>", "<body>"]

    def emit(b):
        if isinstance(b, H):
            aid = f' id="{html.escape(b.anchor)}"' if b.anchor else ""
            out.append(f"<h{b.level}{aid}>{_html_text(b.text)}</h{b.level}>")
            if b.level == 1 and nav:
                out.append("<nav>" + "".join(f'<a href="#{html.escape(n.anchor)}">{_html_text(n.text)}</a>'
                                             for n in nav) + "</nav>")
        elif isinstance(b, P):
            out.append(f"<p>{_html_text(b.text)}</p>")
        elif isinstance(b, Banner):
            out.append(f'<div class="banner {b.kind}">{_html_text(b.text)}</div>')
        elif isinstance(b, Table):
            tcls = f' class="{html.escape(b.cls)}"' if b.cls else ""
            out.append(f"<table{tcls}><thead><tr>" + "".join(f"<th>{_html_text(h)}</th>" for h in b.head)
                       + "</tr></thead><tbody>")
            for i, row in enumerate(b.rows):
                cls = b.row_class[i] if b.row_class and b.row_class[i] else ""
                aid = b.anchors[i] if b.anchors else None
                attrs = (f' class="{html.escape(cls)}"' if cls else "") + (f' id="{html.escape(aid)}"' if aid else "")
                out.append(f"<tr{attrs}>" + "".join(f"<td>{_html_text(c)}</td>" for c in row) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, Code):
            out.append(f"<pre><code>{html.escape(b.text.rstrip())}</code></pre>")
        elif isinstance(b, Fig):
            data = base64.b64encode(b.png).decode("ascii")
            cls = ' class="placeholder"' if b.placeholder else ""
            out.append(f'<figure id="fig-{html.escape(b.name)}"{cls}><img alt="{html.escape(b.title)}" '
                       f'src="data:image/png;base64,{data}"><figcaption>{_html_text(b.caption)}</figcaption></figure>')
        elif isinstance(b, Details):
            out.append(f"<details{' open' if b.open else ''}><summary>{_html_text(b.summary)}</summary>")
            for x in b.blocks:
                emit(x)
            out.append("</details>")
        else:  # pragma: no cover
            raise TypeError(f"unknown block {type(b).__name__}")

    for b in blocks:
        emit(b)
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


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
