"""Orchestration behind ``verify.py``: select claims, run them (optionally in a process
pool), render the table / JSON / Markdown report, and decide the exit code.

Verdicts, in this order: PASS, FAIL, REFUTED, INCONCLUSIVE (the check ran but can
neither certify nor refute here: a reason category and a reason), SKIP, TODO.

Exit codes: 0 nothing FAILed (REFUTED, INCONCLUSIVE, SKIP, TODO and paper-number
disagreements do not fail); 1 something FAILed; 2 the harness could not run (bad
registry, missing dependency, unknown claim pattern, claim declaration problem,
contradictory flags, an output path that cannot be written or lies in the registries).

Progress goes to the ``audits.runner`` logger (one INFO line per finished claim, DEBUG as
each starts); verify.py configures the handler (stderr) and the level (``-q`` / ``-v``).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import importlib
import json
import logging
import multiprocessing
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence, TextIO

from theorems.claims import (Claim, ClaimRegistry, Context, DeclaredClaim, Result, Verdict,
                             run_claim, select_ids, to_jsonable)

__all__ = ["Row", "plan", "ordered_ids", "run_rows", "progress_line", "render_table",
           "summary_counts", "summary_lines", "exit_code", "results_json", "write_json",
           "write_report", "list_rows", "render_list", "PatternError", "VERDICT_ORDER",
           "verdict_note", "write_text_atomic", "output_problem", "DEPENDENCIES",
           "RUN_DEPENDENCIES", "CHECK_DEPENDENCIES", "missing_dependency_line",
           "dependency_problems", "dependency_hint", "required_modules", "read_timings", "write_timings",
           "dispatch_order", "priorities", "TIMINGS_NAME"]

_log = logging.getLogger(__name__)

VERDICT_ORDER = (Verdict.PASS, Verdict.FAIL, Verdict.REFUTED, Verdict.INCONCLUSIVE, Verdict.SKIP,
                 Verdict.TODO)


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

    Each pattern may hold several, comma-separated (``'T1,T3.lem.*'``). Raises
    PatternError naming every one that matches nothing, also beside one that matches;
    an option with no pattern at all (``--only ''``) matches nothing."""
    decl = {d.id: d for d in declared}
    ids = ordered_ids([d.id for d in declared], registry.ids())
    if patterns:
        missing = []
        for opt in patterns:
            pieces = [p.strip() for p in str(opt).split(",") if p.strip()]
            missing += [p for p in pieces if not select_ids(ids, [p])] if pieces else [str(opt)]
        if missing:
            raise PatternError(f"--only {', '.join(repr(p) for p in missing)}: matches no "
                               f"claim ID (see `python verify.py --list`)")
        chosen = set(select_ids(ids, patterns))
        ids = [i for i in ids if i in chosen]
    return [Row(i, registry.get(i), decl.get(i)) for i in ids]


# --------------------------------------------------------------------------- running


def _worker_logging(levels: dict[str, int]) -> None:
    """Pool initializer: the parent's logger levels, and a plain stderr handler when this
    (spawned) process has none, so that ``-v`` reaches the workers too."""
    root = logging.getLogger()
    if not root.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        root.addHandler(handler)
    for name, level in levels.items():
        logging.getLogger(name or None).setLevel(level)


def _logging_levels() -> dict[str, int]:
    names = ("", "verify", "audits", "theorems", "topogates")
    return {n: logging.getLogger(n or None).level for n in names}


def _worker(source: str, cid: str, ctx: Context, known: Sequence[tuple] = ()) -> tuple:
    """Run one claim in a pool process. ``known``: the finished results of its ``depends``
    (as this function returns them), remembered first so that a claim composing them
    (``theorems.claims.result_of``) reads them instead of recomputing them."""
    from theorems.claims import remember_result
    mod, _, attr = source.partition(":")
    reg = getattr(importlib.import_module(mod), attr)
    for dep, verdict, ev, secs, err, herr, st in known:
        if dep in reg:
            remember_result(Result(reg[dep], verdict, ev, secs, err, herr, stages=st), ctx)
    r = run_claim(reg[cid], ctx)
    return (cid, r.verdict, r.evidence, r.seconds, r.error, r.harness_error, r.stages)


def _fmt_seconds(s: float) -> str:
    return f"{s:.1f}s" if s < 100 else f"{s:.0f}s"


def verdict_note(r: Result) -> str | None:
    """What stands in for the measured value: the SKIP reason, or the INCONCLUSIVE
    reason category and reason (``premise: gap 0.1 below ...``); None otherwise."""
    e = r.evidence
    if e is None:
        return None
    if r.verdict is Verdict.SKIP:
        return f"skip: {e.skip_reason}"
    if r.verdict is Verdict.INCONCLUSIVE and e.inconclusive is not None:
        inc = e.inconclusive
        return f"{inc.get('category', '?')}: {inc.get('reason', '')}".rstrip()
    return None


def progress_line(i: int, n: int, r: Result) -> str:
    w = len(str(n))
    tried = ""
    if r.evidence is not None:
        tried = r.evidence.skip_reason if r.verdict is Verdict.SKIP else r.evidence.tried
        if r.verdict is Verdict.INCONCLUSIVE:
            tried = f"{tried}  ({verdict_note(r)})"
    if r.error:
        tried = f"{tried}  [{r.error}]" if tried else f"[{r.error}]"
    return f"[{i:>{w}}/{n}] {r.id} {r.verdict.value} {_fmt_seconds(r.seconds)}  {tried}".rstrip()


TIMINGS_NAME = "claim_seconds.json"


def _timings_path(cache_dir: Path, mode: str) -> Path:
    return Path(cache_dir) / (TIMINGS_NAME if mode == "all" else f"claim_seconds.{mode}.json")


def read_timings(cache_dir: Path | None, mode: str = "all") -> dict[str, float]:
    """{claim ID: seconds} of the last run of ``mode`` on this machine
    (``<cache>/claim_seconds.json``; {} when missing or unreadable: it only orders the pool's
    queue, never a result)."""
    if cache_dir is None:
        return {}
    try:
        raw = json.loads(_timings_path(cache_dir, mode).read_text(encoding="utf-8"))
        return {str(k): float(v) for k, v in raw.items() if isinstance(v, (int, float))}
    except (OSError, ValueError, AttributeError):
        return {}


def write_timings(cache_dir: Path | None, results: Sequence[Result], *, mode: str) -> None:
    """Record this run's claim seconds beside the earlier ones (same mode only: quick-mode
    seconds would misorder a full run). Best effort: a read-only cache is not an error."""
    if cache_dir is None:
        return
    path = _timings_path(cache_dir, mode)
    try:
        old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        if not isinstance(old, dict):
            old = {}
    except (OSError, ValueError):
        old = {}
    old.update({r.id: round(float(r.seconds), 3) for r in results
                if r.claim is not None and r.verdict is not Verdict.TODO and not r.harness_error})
    try:
        write_text_atomic(path, json.dumps(old, indent=1, sort_keys=True) + "\n")
    except OSError as exc:
        _log.debug("claim timings not written (%s): %s", path, exc)


def priorities(todo: Sequence[Row], expected: Mapping[str, float] | None) -> dict[str, float]:
    """Scheduling priority of each claim: its expected seconds plus the longest chain of
    claims waiting on it (``depends`` within the run), so long claims and the heads of long
    chains start first (list scheduling, highest level first). Untimed claims count 0 s."""
    expected = expected or {}
    ids = {r.id for r in todo}
    waiting: dict[str, list[str]] = {r.id: [] for r in todo}
    for r in todo:
        for d in r.claim.depends:
            if d in ids and d != r.id:
                waiting[d].append(r.id)
    level: dict[str, float] = {}

    def lv(i: str, stack: frozenset = frozenset()) -> float:
        if i not in level:
            nxt = [lv(j, stack | {i}) for j in waiting[i] if j not in stack]
            level[i] = float(expected.get(i, 0.0)) + max(nxt, default=0.0)
        return level[i]
    return {r.id: lv(r.id) for r in todo}


def dispatch_order(todo: Sequence[Row], expected: Mapping[str, float] | None) -> list[Row]:
    """``todo`` by :func:`priorities`, highest first (row order among equals): the order in
    which ready claims are handed to free workers."""
    pr = priorities(todo, expected)
    pos = {r.id: i for i, r in enumerate(todo)}
    return sorted(todo, key=lambda r: (-pr[r.id], pos[r.id]))


def run_rows(rows: Sequence[Row], ctx: Context, *, registry: ClaimRegistry, jobs: int = 1,
             progress: TextIO | None = None, expected: Mapping[str, float] | None = None) -> list[Result]:
    """Run every implemented row; TODO for the others. Results keep the rows' order.

    A :func:`progress_line` per finished claim goes to ``progress`` when given, else to the
    ``audits.runner`` logger at INFO. In a pool, ``expected`` ({ID: seconds}, e.g.
    :func:`read_timings`) orders the queue (:func:`priorities`), a claim starts once the
    claims it ``depends`` on have finished and its worker is handed their results; serial
    runs keep the rows' order (a claim reads the results computed before it in the process)."""
    todo = [r for r in rows if r.claim is not None]
    n = len(todo)
    done: dict[str, Result] = {}

    def report(res: Result) -> None:
        done[res.id] = res
        line = progress_line(len(done), n, res)
        if progress is not None:
            print(line, file=progress, flush=True)
        else:
            _log.info(line)

    if jobs > 1 and n > 1 and registry.source is None:
        _log.warning("-j ignored: this claim registry has no importable source; running serially")
        jobs = 1
    _log.debug("running %d claims (%d TODO) in %s, mode %s, seed %d", n, len(rows) - n,
               "this process" if jobs <= 1 or n <= 1 else f"a pool of {jobs} spawned processes",
               ctx.mode, ctx.seed)
    if jobs <= 1 or n <= 1:
        for row in todo:
            _log.debug("%s: start", row.id)
            report(run_claim(row.claim, ctx))
    else:
        mp = multiprocessing.get_context("spawn")  # fork is unsafe with torch/threads
        ids = {r.id for r in todo}
        deps = {r.id: [d for d in r.claim.depends if d in ids and d != r.id] for r in todo}
        queue = dispatch_order(todo, expected)
        finished: dict[str, tuple] = {}     # worker tuples, handed to the claims depending on them
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp, initializer=_worker_logging,
                                    initargs=(_logging_levels(),)) as pool:
            running: dict = {}
            while queue or running:
                # a claim starts once its depends have finished, so that it reads their results
                # (theorems.claims.result_of) instead of recomputing them; a dependency cycle
                # never deadlocks (with nothing running, the first queued claim starts anyway)
                while queue and len(running) < jobs:
                    row = next((r for r in queue if all(d in finished for d in deps[r.id])),
                               None if running else queue[0])
                    if row is None:
                        break
                    queue.remove(row)
                    known = [finished[d] for d in deps[row.id] if finished.get(d) is not None]
                    running[pool.submit(_worker, registry.source, row.id, ctx, known)] = row
                done_now, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for fut in done_now:
                    row = running.pop(fut)
                    try:
                        tup = fut.result()
                        cid, verdict, ev, secs, err, herr, st = tup
                        res = Result(row.claim, verdict, ev, secs, err, herr, row.declared, st)
                        finished[row.id] = tup
                    except Exception as exc:  # noqa: BLE001 - a dead worker is a harness error
                        res = Result(row.claim, Verdict.FAIL, None, 0.0,
                                     f"worker failed: {type(exc).__name__}: {exc}", True, row.declared)
                        finished[row.id] = None   # its dependents start, and recompute it
                    report(res)
    out = []
    for row in rows:
        if row.claim is None:
            out.append(Result(None, Verdict.TODO, None, 0.0, declared=row.declared))
        else:
            r = done[row.id]
            out.append(Result(r.claim, r.verdict, r.evidence, r.seconds, r.error,
                              r.harness_error, row.declared, r.stages))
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
        note = verdict_note(r)
        if note is not None:
            measured = note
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
            "harness_errors": sum(r.harness_error for r in results),
            "controls": control_counts(results)}


def control_word(r: Result) -> str | None:
    """For an empirical or registry claim that ran: "discriminates", "blind" (a control
    that does not tell the cases apart) or "missing"; None for other kinds and for claims
    that did not run (SKIP, TODO, a raising check)."""
    from theorems.claims import needs_control
    if not needs_control(r.kind) or r.evidence is None or r.error \
            or r.verdict in (Verdict.SKIP, Verdict.TODO):
        return None
    ctl = r.evidence.control
    if ctl is None:
        return "missing"
    return "discriminates" if ctl.get("discriminates") else "blind"


def control_counts(results: Sequence[Result]) -> dict:
    words = [(r.id, control_word(r)) for r in results]
    words = [(i, w) for i, w in words if w is not None]
    return {"checked": len(words), "discriminates": sum(w == "discriminates" for _, w in words),
            "blind": sum(w == "blind" for _, w in words),
            "missing": [i for i, w in words if w == "missing"]}


def summary_lines(results: Sequence[Result]) -> list[str]:
    s = summary_counts(results)
    out = ["  ".join(f"{k} {v}" for k, v in s["verdicts"].items()),
           f"paper numbers: agrees {s['paper']['agrees']}, differs {s['paper']['differs']}"]
    c = s["controls"]
    if c["checked"]:
        miss = f"; missing: {', '.join(c['missing'])}" if c["missing"] else ""
        out.append(f"controls (empirical/registry claims): {c['discriminates']} of {c['checked']} "
                   f"discriminate, {c['blind']} do not, {len(c['missing'])} missing{miss}")
    st = stage_totals(results)
    if st:
        total = sum(st.values())
        out.append(f"claim time {total:.0f} s by stage: " + ", ".join(
            f"{k} {v:.0f} s" for k, v in st.items()))
    return out


def stage_totals(results: Sequence[Result]) -> dict:
    """Claim seconds summed over ``results`` by stage (``Result.stages``,
    :mod:`topogates.stages`), plus ``claim``: the rest of the claims' seconds (their own
    checking). {} when no result carries a profile. Stages of claims that ran in parallel
    overlap in wall time: the sum is CPU-side claim time, not the run's wall time."""
    from topogates.stages import STAGES
    prof = [r for r in results if r.stages is not None]
    if not prof:
        return {}
    out = {k: 0.0 for k in STAGES}
    for r in prof:
        for k, v in r.stages.items():
            out[k] += float(v)
    out = {k: v for k, v in out.items() if v > 0}
    out["claim"] = max(0.0, sum(float(r.seconds) for r in prof) - sum(out.values()))
    return out


def exit_code(results: Sequence[Result], harness_problems: int = 0) -> int:
    """2 on a harness problem, else 1 if anything FAILed, else 0 (INCONCLUSIVE, REFUTED,
    SKIP and TODO do not fail the run)."""
    if harness_problems or any(r.harness_error for r in results):
        return 2
    return 1 if any(r.verdict is Verdict.FAIL for r in results) else 0


def results_json(results: Sequence[Result], meta: dict) -> dict:
    return to_jsonable({"format": "topogates-verify-results/1", **meta,
                        "summary": summary_counts(results),
                        "results": [r.to_json() for r in results]})


def _dump(doc: Any) -> str:
    return json.dumps(doc, indent=1, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n"


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same directory and
    ``os.replace``: a failed write leaves the previous file (or none), never a partial one.
    A path that exists and is not a regular file (``/dev/stdout``, a FIFO) is written in
    place. Creates missing parent directories (validate with :func:`output_problem`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and not path.is_file():
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        return path
    if path.exists():
        mode = path.stat().st_mode & 0o7777
    else:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_json(path: Path, results: Sequence[Result], meta: dict) -> Path:
    return write_text_atomic(Path(path), _dump(results_json(results, meta)))


# --------------------------------------------------------------------------- output paths


def _within(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def output_problem(flag: str, path: Path | str, *, is_dir: bool, protected: Iterable[Path] = (),
                   mkdir: bool = False, cwd: Path | None = None) -> str | None:
    """Why ``path`` cannot take an output of verify (None when it can). Writes nothing.

    ``is_dir``: the output is a directory (``--report DIR``), else a file (``--json FILE``).
    Refused: a path inside (or equal to) a ``protected`` directory (the registries; paths
    are compared resolved, so symlinks and ``..`` do not get around it); a file output
    that names a directory, or a directory output that is an existing non-directory;
    an ancestor that is not a directory; a place that is not writable (probed with a
    temporary file, which also works as root). Outside ``cwd`` (default: the working
    directory) only the directory that holds the output may be created (``--report DIR``
    itself, the directory of ``--json FILE``); deeper missing parents need ``mkdir``.
    """
    raw = str(path)
    target = Path(os.path.abspath(os.fspath(path))).resolve()
    for reg in protected:
        reg = Path(reg).resolve()
        if _within(target, reg):
            return (f"{flag} {raw}: is inside the registry directory {reg}; registries are "
                    f"written only by --regenerate (write the output elsewhere)")
    if is_dir:
        if target.exists() and not target.is_dir():
            return f"{flag} {raw}: exists and is not a directory ({flag} takes a directory)"
        home = target
    else:
        if raw.endswith(("/", os.sep)) or target.is_dir():
            return f"{flag} {raw}: is a directory ({flag} takes a file name)"
        if target.exists() and not os.access(target, os.W_OK):
            return f"{flag} {raw}: is not writable"
        home = target.parent
    anc = home
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        return f"{flag} {raw}: {anc} is not a directory"
    here = Path(os.getcwd() if cwd is None else cwd).resolve()
    if anc not in (home, home.parent) and not mkdir and not _within(home, here):
        return (f"{flag} {raw}: parent directory {home.parent} does not exist (create it, or "
                f"pass --mkdir; missing parents are created unasked only inside the working "
                f"directory)")
    if not (target.exists() and not target.is_file()):  # a device (/dev/null) is written in place
        try:
            with tempfile.NamedTemporaryFile(dir=anc, prefix=".verify-probe-"):
                pass
        except OSError as exc:
            return f"{flag} {raw}: {anc} is not writable ({exc.strerror or exc})"
    return None


# --------------------------------------------------------------------------- dependencies

#: import name -> pip requirement of the project's declared dependencies (pyproject.toml)
DEPENDENCIES = {"numpy": "numpy", "scipy": "scipy", "networkx": "networkx", "gudhi": "gudhi",
                "jsonschema": "jsonschema", "hypothesis": "hypothesis", "pandas": "pandas",
                "kneed": "kneed", "ot": "POT", "torch": "torch==2.13.0", "mujoco": "mujoco",
                "gymnasium_robotics": "gymnasium-robotics", "matplotlib": "matplotlib",
                "ogbench": "ogbench==1.2.2", "dm_control": "dm_control==1.0.53", "numba": "numba==0.68.1"}
#: imported lazily (inside checks, hypothesis properties, the registry check), so that a
#: missing one would surface as a FAIL (a crashed hypothesis example) or a traceback:
#: verify imports them before it runs (RUN_) or checks (CHECK_) anything
RUN_DEPENDENCIES = ("gudhi", "ot", "jsonschema", "numba")
CHECK_DEPENDENCIES = ("jsonschema",)


def missing_dependency_line(module: str, reason: str) -> str:
    """One line naming the package (and its import name when different) and the pip command."""
    top = module.split(".")[0]
    req = DEPENDENCIES.get(top, top)
    dist = re.split(r"[=<>!~\[ ]", req, maxsplit=1)[0]
    name = dist if dist.lower() == top.lower() else f"{dist} (import name '{top}')"
    return (f"missing dependency: {name} cannot be imported ({reason}); install it with "
            f"`pip install {req}` (or `pip install -e .` for every dependency)")


def required_modules(claims: Iterable[Claim | None] = (), registry: ClaimRegistry | None = None,
                     writers: Iterable[Any] = (), base: Sequence[str] = RUN_DEPENDENCIES) -> tuple[str, ...]:
    """``base`` and every package that the given claims, the claims they depend on
    (``depends``, transitively, looked up in ``registry``) or the given registry writers
    declare with :func:`theorems.backends.requires` (``func.requires``), in first-seen
    order. verify imports them all before it runs anything, so a missing ``ogbench`` is
    exit 2 naming the package, not a FAIL of every claim on the paper's environment."""
    out = dict.fromkeys(base)
    seen: set[str] = set()
    todo = [c for c in claims if c is not None]
    while todo:
        c = todo.pop(0)
        if c.id in seen:
            continue
        seen.add(c.id)
        out.update(dict.fromkeys(getattr(c.func, "requires", ())))
        if registry is not None:
            todo += [d for d in (registry.get(i) for i in c.depends) if d is not None]
    for w in writers:
        out.update(dict.fromkeys(getattr(getattr(w, "func", w), "requires", ())))
    return tuple(out)


def dependency_problems(modules: Iterable[str] = RUN_DEPENDENCIES) -> list[str]:
    """A :func:`missing_dependency_line` for every module of ``modules`` that does not import."""
    out = []
    for m in modules:
        try:
            importlib.import_module(m)
        except Exception as exc:  # noqa: BLE001 - ImportError, or a broken extension module
            out.append(missing_dependency_line(m, f"{type(exc).__name__}: {exc}"))
    return out


_NO_MODULE = re.compile(r"No module named '([^']+)'|import of (\S+) halted")


def dependency_hint(error: str | None) -> str | None:
    """The :func:`missing_dependency_line` for an error text such as ``ModuleNotFoundError:
    No module named 'kneed'`` when the module is a declared dependency; else None."""
    m = _NO_MODULE.search(error or "")
    if m is None:
        return None
    top = (m.group(1) or m.group(2)).split(".")[0]
    return missing_dependency_line(top, error) if top in DEPENDENCIES else None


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
