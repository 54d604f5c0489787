"""Orchestration behind ``verify.py``: select claims, run them (optionally in a process
pool), render the table / JSON / Markdown report, and decide the exit code.

Exit codes: 0 nothing FAILed (REFUTED, SKIP, TODO and paper-number disagreements do
not fail); 1 something FAILed; 2 the harness could not run (bad registry, missing
dependency, unknown claim pattern, claim declaration problem).
"""
from __future__ import annotations

import concurrent.futures as cf
import importlib
import json
import multiprocessing
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence, TextIO

from theorems.claims import (Claim, ClaimRegistry, Context, DeclaredClaim, Result, Verdict,
                             run_claim, select_ids, to_jsonable)

__all__ = ["Row", "plan", "ordered_ids", "run_rows", "progress_line", "render_table",
           "summary_counts", "summary_lines", "exit_code", "results_json", "write_json",
           "write_report", "list_rows", "render_list", "PatternError", "VERDICT_ORDER"]

VERDICT_ORDER = (Verdict.PASS, Verdict.FAIL, Verdict.REFUTED, Verdict.SKIP, Verdict.TODO)


class PatternError(ValueError):
    """An --only pattern matches no claim ID."""


@dataclass(frozen=True)
class Row:
    id: str
    claim: Claim | None
    declared: DeclaredClaim | None


def ordered_ids(declared: Sequence[str], registered: Sequence[str]) -> list[str]:
    """Declared IDs in CLAIMS.md order; a registered ID not in CLAIMS.md (e.g. a
    ``.corrected`` variant) goes right after its longest declared dotted prefix, else
    after the last ID of its top-level group, else at the end."""
    out = list(dict.fromkeys(declared))
    for cid in registered:
        if cid in out:
            continue
        parts = cid.split(".")
        pos = None
        for n in range(len(parts) - 1, 0, -1):
            prefix = ".".join(parts[:n])
            hits = [i for i, x in enumerate(out) if x == prefix or x.startswith(prefix + ".")]
            if hits:
                pos = hits[-1] + 1
                break
        if pos is None:
            out.append(cid)
        else:
            out.insert(pos, cid)
    return out


def plan(registry: ClaimRegistry, declared: Sequence[DeclaredClaim],
         patterns: Sequence[str] | None = None) -> list[Row]:
    """Rows (declared ∪ registered) selected by ``patterns`` (all when None).

    Raises PatternError naming every pattern that matches nothing."""
    decl = {d.id: d for d in declared}
    ids = ordered_ids([d.id for d in declared], registry.ids())
    if patterns:
        missing = [p for p in patterns if not select_ids(ids, [p])]
        if missing:
            raise PatternError(f"--only {', '.join(repr(p) for p in missing)}: matches no "
                               f"claim ID (see `python verify.py --list`)")
        chosen = set(select_ids(ids, patterns))
        ids = [i for i in ids if i in chosen]
    return [Row(i, registry.get(i), decl.get(i)) for i in ids]


# --------------------------------------------------------------------------- running


def _worker(source: str, cid: str, ctx: Context) -> tuple:
    mod, _, attr = source.partition(":")
    reg = getattr(importlib.import_module(mod), attr)
    r = run_claim(reg[cid], ctx)
    return (cid, r.verdict, r.evidence, r.seconds, r.error, r.harness_error)


def _fmt_seconds(s: float) -> str:
    return f"{s:.1f}s" if s < 100 else f"{s:.0f}s"


def progress_line(i: int, n: int, r: Result) -> str:
    w = len(str(n))
    tried = ""
    if r.evidence is not None:
        tried = r.evidence.skip_reason if r.verdict is Verdict.SKIP else r.evidence.tried
    if r.error:
        tried = f"{tried}  [{r.error}]" if tried else f"[{r.error}]"
    return f"[{i:>{w}}/{n}] {r.id} {r.verdict.value} {_fmt_seconds(r.seconds)}  {tried}".rstrip()


def run_rows(rows: Sequence[Row], ctx: Context, *, registry: ClaimRegistry, jobs: int = 1,
             progress: TextIO | None = None) -> list[Result]:
    """Run every implemented row; TODO for the others. Results keep the rows' order."""
    progress = progress if progress is not None else sys.stderr
    todo = [r for r in rows if r.claim is not None]
    n = len(todo)
    done: dict[str, Result] = {}

    def report(res: Result) -> None:
        done[res.id] = res
        print(progress_line(len(done), n, res), file=progress, flush=True)

    if jobs > 1 and n > 1 and registry.source is None:
        ctx.log("-j ignored: this claim registry has no importable source; running serially")
        jobs = 1
    if jobs <= 1 or n <= 1:
        for row in todo:
            report(run_claim(row.claim, ctx))
    else:
        mp = multiprocessing.get_context("spawn")  # fork is unsafe with torch/threads
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp) as pool:
            futs = {pool.submit(_worker, registry.source, row.id, ctx): row for row in todo}
            for fut in cf.as_completed(futs):
                row = futs[fut]
                try:
                    cid, verdict, ev, secs, err, herr = fut.result()
                    res = Result(row.claim, verdict, ev, secs, err, herr, row.declared)
                except Exception as exc:  # noqa: BLE001 - a dead worker is a harness error
                    res = Result(row.claim, Verdict.FAIL, None, 0.0,
                                 f"worker failed: {type(exc).__name__}: {exc}", True, row.declared)
                report(res)
    out = []
    for row in rows:
        if row.claim is None:
            out.append(Result(None, Verdict.TODO, None, 0.0, declared=row.declared))
        else:
            r = done[row.id]
            out.append(Result(r.claim, r.verdict, r.evidence, r.seconds, r.error,
                              r.harness_error, row.declared))
    return out


# --------------------------------------------------------------------------- rendering


def _compact(x: Any, width: int) -> str:
    if x is None:
        return ""
    s = x if isinstance(x, str) else json.dumps(to_jsonable(x), separators=(",", ":"),
                                                ensure_ascii=False)
    return s if len(s) <= width else s[: width - 3] + "..."


def _agree_word(r: Result) -> str:
    a = r.agrees
    return "" if a is None else ("agrees" if a else "differs")


def render_table(results: Sequence[Result]) -> str:
    head = ("ID", "kind", "verdict", "measured", "paper", "tolerance", "paper?", "s")
    rows = []
    for r in results:
        secs = "" if r.verdict is Verdict.TODO else f"{r.seconds:.1f}"
        measured = r.evidence.measured if r.evidence is not None else None
        if r.verdict is Verdict.SKIP and r.evidence is not None:
            measured = f"skip: {r.evidence.skip_reason}"
        elif r.error and measured is None:
            measured = r.error
        rows.append((r.id, r.kind, r.verdict.value, _compact(measured, 40),
                     _compact(r.reference, 18), _compact(r.tolerance, 16), _agree_word(r), secs))
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h)
              for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths[:-1]) + f"  {{:>{widths[-1]}}}"
    lines = [fmt.format(*head), "  ".join("-" * w for w in widths)]
    lines += [fmt.format(*row).rstrip() for row in rows]
    return "\n".join(lines)


def summary_counts(results: Sequence[Result]) -> dict:
    counts = {v.value: 0 for v in VERDICT_ORDER}
    for r in results:
        counts[r.verdict.value] += 1
    paper = {"agrees": sum(r.agrees is True for r in results),
             "differs": sum(r.agrees is False for r in results)}
    return {"verdicts": counts, "paper": paper,
            "harness_errors": sum(r.harness_error for r in results)}


def summary_lines(results: Sequence[Result]) -> list[str]:
    s = summary_counts(results)
    return ["  ".join(f"{k} {v}" for k, v in s["verdicts"].items()),
            f"paper numbers: agrees {s['paper']['agrees']}, differs {s['paper']['differs']}"]


def exit_code(results: Sequence[Result], harness_problems: int = 0) -> int:
    if harness_problems or any(r.harness_error for r in results):
        return 2
    return 1 if any(r.verdict is Verdict.FAIL for r in results) else 0


def results_json(results: Sequence[Result], meta: dict) -> dict:
    return to_jsonable({"format": "topogates-verify-results/1", **meta,
                        "summary": summary_counts(results),
                        "results": [r.to_json() for r in results]})


def _dump(doc: Any) -> str:
    return json.dumps(doc, indent=1, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n"


def write_json(path: Path, results: Sequence[Result], meta: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_dump(results_json(results, meta)), encoding="utf-8")
    return path


def write_report(directory: Path, results: Sequence[Result], meta: dict, *, ctx: Context | None = None,
                 registry: ClaimRegistry | None = None,
                 declared: Sequence[DeclaredClaim] | None = None) -> Path:
    """``<dir>/report.html`` (self-contained), ``<dir>/report.md`` + ``<dir>/figures/*.png``
    and ``<dir>/results.json``; see :mod:`audits.report`. Returns the HTML path."""
    from audits.report import write_report as _write
    return _write(Path(directory), results, meta, ctx=ctx, registry=registry, declared=declared)["html"]


# --------------------------------------------------------------------------- --list


def list_rows(rows: Sequence[Row]) -> list[dict]:
    out = []
    for row in rows:
        c, d = row.claim, row.declared
        status = "TODO" if c is None else ("implemented" if d is not None else "implemented (extra)")
        labels = re.findall(r"`([a-z]+:[^`]+)`", d.section) if d is not None else []
        out.append({"id": row.id, "kind": c.kind if c else (d.kind if d else ""),
                    "declared_kind": d.kind if d else None,
                    "paper": c.paper if c else (f"§ {labels[0]}" if labels else ""), "status": status,
                    "statement": c.statement if c else (d.statement if d else ""),
                    "code": list(c.code) if c else [], "registry": c.registry if c else None,
                    "depends": list(c.depends) if c else []})
    return out


def render_list(rows: Sequence[Row]) -> str:
    items = list_rows(rows)
    head = ("ID", "kind", "status", "paper", "statement")
    table = [(i["id"], i["kind"], i["status"], i["paper"], _compact(i["statement"], 70))
             for i in items]
    widths = [max([len(h)] + [len(t[k]) for t in table]) for k, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*head).rstrip(), "  ".join("-" * w for w in widths)]
    lines += [fmt.format(*t).rstrip() for t in table]
    n_impl = sum(i["status"] != "TODO" for i in items)
    lines.append(f"{len(items)} claims: {n_impl} implemented, {len(items) - n_impl} TODO")
    return "\n".join(lines)
