#!/usr/bin/env python
"""verify.py -- check every claim of the paper and print one line per claim.

    python verify.py --all                 every claim (hypothesis profile 'ci')
    python verify.py --quick               every claim at its smallest size (profile 'dev')
    python verify.py --only T1 --only 'T3.lem.*'
    python verify.py --list [--json]       every declared ID: kind, paper label, status
    python verify.py --check               registry schemas + manifest, nothing recomputed
    python verify.py --regenerate [NAME ...]   rewrite registries from generated data
    python verify.py --all --json out.json --report report/ --seed 3 -j 2
    python verify.py --all --junit junit.xml   JUnit XML for CI, one testcase per claim
    python verify.py --regenerate --scheduler local:2   fan out on a dask LocalCluster (or tcp://host:8786)
    python verify.py --quick -v            progress and debug lines on stderr (-q: warnings only)

Verdicts: PASS, FAIL, REFUTED (a pinned counterexample), INCONCLUSIVE (the check ran
but neither certifies nor refutes here; a reason category and a reason), SKIP, TODO.

Exit status: 0 nothing FAILed (REFUTED, INCONCLUSIVE, SKIP, TODO and paper 'differs' do
not fail), 1 something FAILed, 2 the harness could not run -- bad registry, missing
dependency (named, with its pip command), an --only pattern that matches no claim,
contradictory flags (--all with --quick or --only; --check with --regenerate; --list
with a run, --check or --regenerate; --regenerate with --quick; --json / --report /
--junit without anything that writes them), an output path that cannot be written or
lies in the registries -- with a one-line message naming the file, the field or the flag.

Output paths (--json FILE, --report DIR, --junit FILE) are checked before any claim
runs: never inside the registry directory (--registry-dir, and the repo's registries/),
a file for --json / --junit and a directory for --report, writable; outside the working
directory only the directory that holds the output is created unless --mkdir. --json
and --junit are written atomically (a failed write leaves the previous file).
--junit (audits/junit.py): FAIL -> <failure>, SKIP / TODO / INCONCLUSIVE -> <skipped>
with the reason, REFUTED -> a passed testcase whose <system-out> says REFUTED (a finding
about the paper, exit 0).

Streams: the results table, the summary and ``--json -`` go to stdout; progress and
diagnostics go to stderr through :mod:`logging` (module loggers ``verify``, ``audits.*``,
``theorems.*``, ``topogates.*``; :func:`configure_logging` installs the one handler).
Default: INFO (a line per finished claim, the paths written); ``-q``: WARNING (and no
per-stage ``ctx.log`` lines); ``-v``: DEBUG of this project's loggers, ``-vv`` also of
third-party ones. Refusals (exit 2) are printed as ``verify: <message>`` whatever the level.

Thin CLI: :func:`main` parses and dispatches to one short function per action (list,
check, regenerate, run, outputs); every refusal is a :class:`HarnessError`, which main
maps to exit 2. Orchestration is in audits/runner.py, claims in theorems/, registry I/O
in theorems/store.py.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
import traceback
from pathlib import Path

__all__ = ["main", "build_parser", "HarnessError", "configure_logging"]

_log = logging.getLogger("verify")       # not __name__: that is "__main__" under `python verify.py`
#: the loggers whose level -q / -v set (third-party loggers stay at WARNING unless -vv)
LOGGERS = ("verify", "audits", "theorems", "topogates")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="verify.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    act = p.add_argument_group("what to do")
    act.add_argument("--all", action="store_true", help="run every claim (mode 'all')")
    act.add_argument("--quick", action="store_true", help="run every claim in quick mode")
    act.add_argument("--only", action="append", metavar="PATTERN", default=[],
                     help="claim IDs to run: fnmatch or dotted prefix (T1, 'T3.lem.*'); "
                          "repeatable, comma-separated")
    act.add_argument("--list", action="store_true", help="list declared claims and status")
    act.add_argument("--check", action="store_true",
                     help="validate registry schemas and the manifest only")
    act.add_argument("--regenerate", nargs="*", metavar="NAME", default=None,
                     help="recompute and rewrite registries (all when no NAME)")
    act.add_argument("--full", action="store_true",
                     help="the paper's full protocol (audits/full_protocol.py): runs its evaluation stage "
                          "(5 seeds × 50 episodes per task, both backends) into registries/full/, after "
                          "printing its size; with --dry-run only the size and projected cost of every stage")
    act.add_argument("--dry-run", action="store_true", help="with --full: print the size, run nothing")
    act.add_argument("--mazes", metavar="M[,M]", default=None,
                     help="with --full: only these mazes (medium, large, giant)")
    act.add_argument("--tasks", metavar="T[,T]", default=None, help="with --full: only these tasks (1-5)")
    out = p.add_argument_group("output")
    out.add_argument("--json", nargs="?", const="-", metavar="FILE", default=None,
                     help="machine-readable results to FILE (with --list: JSON to stdout)")
    out.add_argument("--report", metavar="DIR", help="report: DIR/report.html (self-contained), "
                                                       "DIR/report.md + figures/, DIR/results.json")
    out.add_argument("--junit", metavar="FILE", default=None,
                     help="JUnit XML to FILE, one testcase per claim (needs a run)")
    out.add_argument("--mkdir", action="store_true",
                     help="create missing parent directories of --json FILE / --report DIR / "
                          "--junit FILE "
                          "outside the working directory (without it only the output's own "
                          "directory is created there; inside the working directory always)")
    run = p.add_argument_group("how")
    run.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    run.add_argument("-j", "--jobs", type=int, default=None,
                     help="parallel claims (processes); default: one per core, at most "
                          f"{AUTO_JOBS_MAX}, when {AUTO_JOBS_MIN_CLAIMS} or more claims run, else 1")
    run.add_argument("--profile", help="hypothesis profile: dev, ci, thorough "
                                       "(default: $HYPOTHESIS_PROFILE, else ci / dev for --quick)")
    run.add_argument("--max-examples", type=int, help="override every property's example count")
    run.add_argument("--registry-dir", type=Path, help="registries directory")
    run.add_argument("--cache-dir", type=Path, help="generated-data cache directory")
    run.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="where data generation and rollouts fan out (topogates.fanout): 'local' "
                          "(default, processes here), 'local:N' (a dask LocalCluster of N workers) or a "
                          "Dask scheduler address (tcp://host:8786); results are identical")
    run.add_argument("-q", "--quiet", action="store_true",
                     help="no progress lines (per claim or per stage): warnings and the results only")
    run.add_argument("-v", "--verbose", action="count", default=0,
                     help="debug lines on stderr as well (-vv: also from third-party libraries)")
    return p


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is when a record is emitted (so that a
    caller, or pytest's capture, that replaces sys.stderr gets the lines)."""

    def __init__(self):
        super().__init__()

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ assigns it; the stream is always sys.stderr
        pass


class _Formatter(logging.Formatter):
    """INFO lines as they are (the per-claim progress lines); others name level and logger."""

    def format(self, record: logging.LogRecord) -> str:
        msg = super().format(record)
        if record.levelno == logging.INFO:
            return msg
        return f"{record.levelname.lower()}: {record.name}: {msg}"


def configure_logging(verbosity: int = 0) -> None:
    """The root handler (stderr) and the levels: ``verbosity`` -1 (-q) WARNING, 0 INFO, 1 (-v)
    DEBUG for :data:`LOGGERS`, 2 (-vv) DEBUG for every logger. Idempotent: calling it again
    (``main`` in one process several times) changes levels, never adds a second handler."""
    root = logging.getLogger()
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        handler = _StderrHandler()
        handler.setFormatter(_Formatter("%(message)s"))
        root.addHandler(handler)
    level = logging.WARNING if verbosity < 0 else (logging.INFO if verbosity == 0 else logging.DEBUG)
    root.setLevel(logging.DEBUG if verbosity >= 2 else logging.WARNING)
    for name in LOGGERS:
        logging.getLogger(name).setLevel(level)


def _err(msg: str) -> None:
    print(f"verify: {msg}", file=sys.stderr, flush=True)


def _import_failure(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    frames = [f for f in tb if "importlib" not in f.filename] or tb
    where = f"{frames[-1].filename}:{frames[-1].lineno}" if frames else "?"
    return f"{where}: {type(exc).__name__}: {exc}"


def _run_requested(args: argparse.Namespace) -> bool:
    return args.all or args.quick or bool(args.only and not args.list)


def _flag_problem(args: argparse.Namespace) -> str | None:
    """The first contradictory combination of flags (one line), or None."""
    regen = args.regenerate is not None
    if args.quiet and args.verbose:
        return "-q and -v ask for less and more output; give one"
    if args.dry_run and not args.full:
        return "--dry-run belongs to --full (python verify.py --full --dry-run)"
    subset = [f for f, v in (("--mazes", args.mazes), ("--tasks", args.tasks)) if v is not None]
    if subset and not args.full:
        return f"{subset[0]} selects what --full runs (python verify.py --full {subset[0]} ...)"
    if args.full:
        other = [f for f, given in (("--all", args.all), ("--quick", args.quick), ("--only", bool(args.only)),
                                    ("--list", args.list), ("--check", args.check), ("--regenerate", regen),
                                    ("--json", args.json is not None), ("--report", args.report is not None),
                                    ("--junit", args.junit is not None)) if given]
        if other:
            return f"--full stands alone; it cannot be combined with {other[0]}"
        if args.dry_run and subset:
            return (f"--full --dry-run prints the whole protocol; {subset[0]} selects what --full runs "
                    f"(leave out --dry-run)")
    if args.all and args.quick:
        return "--all and --quick are two run modes; give one"
    if args.all and args.only:
        return ("--all runs every claim, --only selects some: give --only alone (it runs in "
                "mode 'all') or --only with --quick")
    if args.check and regen:
        return "--check validates only; it cannot be combined with --regenerate"
    if args.list:
        for flag, given in (("--all", args.all), ("--quick", args.quick), ("--check", args.check),
                            ("--regenerate", regen), ("--report", args.report is not None),
                            ("--junit", args.junit is not None)):
            if given:
                return f"--list only lists the claims; it cannot be combined with {flag}"
    if regen and args.quick:
        return ("--regenerate writes the frozen registries at full size; it cannot be combined "
                "with --quick (regenerate first, then run --quick)")
    if not _run_requested(args) and not args.list:
        if args.report is not None:
            return "--report needs a run (--all, --quick or --only)"
        if args.junit is not None:
            return "--junit needs a run (--all, --quick or --only)"
        if args.json is not None and (args.check or regen):
            return "--json needs a run (--all, --quick or --only) or --list"
    return None


def _validate_outputs(args: argparse.Namespace, registry_dir: Path) -> str | None:
    """Why --json FILE / --report DIR cannot be written (one line), or None. Writes nothing.

    Refuses paths in ``registry_dir`` or the repo's registries/ (see runner.output_problem)."""
    from audits import runner
    from theorems import store
    protected = (Path(registry_dir), Path(store.DEFAULT_REGISTRY_DIR))
    outputs = []
    if args.json is not None and args.json != "-":
        outputs.append(("--json", args.json, False))
    if args.report is not None:
        outputs.append(("--report", args.report, True))
    if args.junit is not None:
        outputs.append(("--junit", args.junit, False))
    for flag, path, is_dir in outputs:
        problem = runner.output_problem(flag, path, is_dir=is_dir, protected=protected,
                                        mkdir=args.mkdir)
        if problem:
            return problem
    resolved = [Path(os.path.abspath(p)).resolve() for p in (args.junit, args.json)
                if p not in (None, "-")]
    if len(resolved) == 2 and resolved[0] == resolved[1]:
        return f"--junit {args.junit}: is the same file as --json (give two file names)"
    return None


class HarnessError(Exception):
    """The harness cannot run as asked: one line naming the file, field or flag; exit 2.

    Every refusal of the CLI is raised as this (the store's RegistryError and
    UnknownWriterError, the runner's PatternError, a numerics or dependency problem are
    translated where they occur), and :func:`main` is the one place that maps it to exit 2.
    ``lines`` holds further messages printed before it (e.g. one per missing dependency)."""

    def __init__(self, message: str, *, lines: tuple[str, ...] = ()):
        super().__init__(message)
        self.lines = tuple(lines)


def main(argv: list[str] | None = None, *, registry=None, declared=None) -> int:
    """Entry point: parse, dispatch to one action, print. ``registry`` (a ClaimRegistry)
    and ``declared`` (DeclaredClaim list) are injectable for tests; by default
    theorems.CLAIMS and CLAIMS.md / the inventory."""
    argv = list(sys.argv[1:] if argv is None else argv)
    _tolerant_streams()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help -> 0, usage error -> 2
        return int(exc.code or 0)
    configure_logging(-1 if args.quiet and not args.verbose else args.verbose)  # -q -v: refused below
    try:
        return _dispatch(parser, args, argv, registry, declared)
    except HarnessError as exc:
        for line in exc.lines:
            _err(line)
        if str(exc):
            _err(str(exc))
        return 2


def _tolerant_streams() -> None:
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (ValueError, OSError):
                pass


def _dispatch(parser, args, argv, registry, declared) -> int:
    problem = _flag_problem(args)
    if problem:
        raise HarnessError(problem)
    _pin_numerics()
    if args.full:
        return _do_full_dry_run() if args.dry_run else _do_full_run(args)
    runner, store = _harness_modules()
    _use_scheduler(args.scheduler)
    real_claims = registry is None  # README agreement is checked only for the real claims
    registry = _load_registry(runner) if registry is None else registry
    declared = _declared() if declared is None else declared
    problems = registry.problems([d.id for d in declared])
    if problems:
        raise HarnessError("", lines=tuple(problems))
    run_requested = _run_requested(args)
    if not (args.list or args.check or args.regenerate is not None or run_requested):
        parser.print_usage(sys.stderr)
        raise HarnessError("nothing to do: give --all, --quick, --only, --list, --check or --regenerate")
    if args.list:
        return _do_list(args, runner, store, registry, declared)
    ctx, profile = _context(args, run_requested)
    _refuse_outputs(args, ctx.registry_dir)     # everything that can refuse the run is checked first
    rows = _plan(runner, registry, declared, args) if run_requested else None
    needed = _needed_modules(runner, registry, rows, args) if (run_requested or args.regenerate is not None) \
        else runner.CHECK_DEPENDENCIES
    missing = runner.dependency_problems(needed)
    if missing:
        raise HarnessError("", lines=tuple(missing))
    if args.check:
        code = _do_check(store, ctx, registry)
        if code or not run_requested:
            return code
    if args.regenerate is not None:
        code = _do_regenerate(args, store, ctx, registry)
        if code or not run_requested:
            return code
    return _do_run(args, argv, runner, store, ctx, profile, registry, declared, rows, real_claims)


def _pin_numerics() -> None:
    try:  # pin the kernel environment before anything can import torch (topogates.numerics)
        from topogates.numerics import configure
        configure()
    except ValueError as exc:  # NumericsError: e.g. an unknown TOPOGATES_NUMERICS value
        raise HarnessError(str(exc)) from exc
    except ModuleNotFoundError as exc:  # importing topogates needs numpy, scipy, numba ...
        from audits.runner import missing_dependency_line
        raise HarnessError(missing_dependency_line(exc.name or "?", str(exc))) from exc


def _use_scheduler(spec) -> None:
    if spec is None:
        return
    from topogates import fanout
    try:
        fanout.use(fanout.executor_from_spec(spec))
    except ImportError as exc:  # the optional extra 'cluster' (dask, distributed) is not installed
        raise HarnessError(f"--scheduler {spec}: {exc}") from exc
    except (ValueError, OSError) as exc:
        raise HarnessError(str(exc)) from exc
    _log.debug("scheduler: %s", spec)


def _harness_modules():
    try:
        from audits import runner
        from theorems import store
        import theorems.claims  # noqa: F401 - the claim machinery must import
    except ImportError as exc:
        raise HarnessError(f"missing dependency: {_import_failure(exc)} (install the project's "
                           f"dependencies: pip install -e .)") from exc
    return runner, store


def _load_registry(runner):
    try:
        import theorems
        return theorems.load_claims()
    except Exception as exc:  # noqa: BLE001 - a theorem module that fails to import
        dep = isinstance(exc, ModuleNotFoundError) and \
            (exc.name or "").split(".")[0] in runner.DEPENDENCIES
        raise HarnessError(runner.missing_dependency_line(exc.name, _import_failure(exc)) if dep else
                           f"cannot import the theorem modules: {_import_failure(exc)}") from exc


def _declared():
    from theorems.claims import declared_claims
    try:
        return declared_claims()
    except (OSError, ValueError) as exc:
        raise HarnessError(f"cannot read the claim inventory: {exc}") from exc


def _needed_modules(runner, registry, rows, args) -> tuple[str, ...]:
    """The run dependencies and the packages the selected claims (and what they depend on)
    or the registry writers to run declare (``theorems.backends.requires``). An unknown
    writer name is left to --regenerate's own error."""
    writers = registry.writers
    chosen = () if args.regenerate is None else \
        (list(writers.values()) if not args.regenerate else [writers[n] for n in args.regenerate if n in writers])
    return runner.required_modules([r.claim for r in rows or ()], registry, chosen)


def _plan(runner, registry, declared, args):
    try:
        return runner.plan(registry, declared, args.only or None)
    except runner.PatternError as exc:
        raise HarnessError(str(exc)) from exc


def _refuse_outputs(args, registry_dir) -> None:
    problem = _validate_outputs(args, registry_dir)
    if problem:
        raise HarnessError(problem)


def _do_list(args, runner, store, registry, declared) -> int:
    rows = _plan(runner, registry, declared, args)
    if args.json is None:
        print(runner.render_list(rows))
        return 0
    text = json.dumps(runner.list_rows(rows), indent=1, ensure_ascii=False) + "\n"
    if args.json == "-":
        sys.stdout.write(text)
        return 0
    _refuse_outputs(args, args.registry_dir or store.DEFAULT_REGISTRY_DIR)
    try:
        runner.write_text_atomic(Path(args.json), text)
    except OSError as exc:
        raise HarnessError(f"--json {args.json}: cannot write: {exc}") from exc
    return 0


def _context(args, run_requested: bool):
    from theorems.claims import Context
    mode = "regenerate" if args.regenerate is not None and not run_requested else \
        ("quick" if args.quick else "all")
    profile = args.profile or os.environ.get("HYPOTHESIS_PROFILE") or ("dev" if args.quick else "ci")
    try:
        from theorems.properties import PROFILES  # noqa: F401 - registers dev / ci / thorough
        from hypothesis import settings
        settings.get_profile(profile)
    except ImportError as exc:
        if args.profile:
            raise HarnessError(f"--profile needs hypothesis: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - hypothesis InvalidArgument
        raise HarnessError(f"--profile {profile!r}: unknown hypothesis profile (known: dev, ci, "
                           f"thorough)") from exc
    if (args.jobs is not None and args.jobs < 1) or args.seed < 0 or (args.max_examples is not None and args.max_examples < 1):
        raise HarnessError("-j, --seed and --max-examples must be positive (--seed may be 0)")
    kw = {k: v for k, v in (("registry_dir", args.registry_dir), ("cache_dir", args.cache_dir)) if v}
    ctx = Context(seed=args.seed, mode=mode, profile=profile, max_examples=args.max_examples,
                  quiet=args.quiet, **kw)
    _log.debug("context: mode %s, seed %d, hypothesis profile %s, max examples %s, registries %s, cache %s",
               ctx.mode, ctx.seed, profile, ctx.max_examples, ctx.registry_dir, ctx.cache_dir)
    return ctx, profile


def _do_check(store, ctx, registry) -> int:
    rep = store.check_all(ctx.registry_dir, claims=registry, writers=registry.writers)
    for e in rep.errors:
        print(f"ERROR {e}", file=sys.stderr)
    for w in rep.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"registry check: {len(rep.registries)} registries, {len(rep.errors)} errors, "
          f"{len(rep.warnings)} warnings")
    return 2 if rep.errors else 0


def _do_regenerate(args, store, ctx, registry) -> int:
    try:
        written = store.regenerate(args.regenerate or None, ctx, registry=registry)
    except (store.UnknownWriterError, store.RegistryError) as exc:
        raise HarnessError(f"--regenerate: {exc.args[0] if isinstance(exc, KeyError) else exc}") from exc
    except Exception as exc:  # noqa: BLE001 - a writer crashed: a bug
        traceback.print_exc()
        _err(f"--regenerate: writer failed: {type(exc).__name__}: {exc}")
        return 1
    for name, path, digest in written:
        print(f"wrote {path} sha256 {digest}")
    if not written:
        print("no registry writers registered; nothing regenerated")
    return 0


def _do_full_dry_run() -> int:
    """``--full --dry-run``: the protocol's stages and sizes, a pilot of each loop on this
    machine (progress on stderr), the projected core-hours (audits.full_protocol)."""
    from audits import full_protocol as fp
    _log.warning("--full --dry-run: a pilot of each loop the protocol runs (about a minute) ...")
    p = fp.projection(fp.pilot(log=_log.warning), cores=os.cpu_count() or 1)
    print(fp.render(p))
    return 0


def _do_full_run(args) -> int:
    """``--full``: the evaluation stage of the paper's protocol into ``registries/full/``
    (``--registry-dir`` elsewhere, never the committed registries), on the fan-out executor
    (``--scheduler``); its size first (audits.full_protocol.run)."""
    from audits import full_protocol as fp
    runner, store = _harness_modules()
    from theorems.claims import Context
    rdir = Path(args.registry_dir) if args.registry_dir else Path(store.DEFAULT_REGISTRY_DIR) / fp.FULL_DIR

    def items(flag, text):
        if text is None:
            return None
        vals = [v.strip() for v in text.split(",") if v.strip()]
        if not vals:
            raise HarnessError(f"{flag}: give at least one value")
        return vals
    mazes = items("--mazes", args.mazes)
    tasks = items("--tasks", args.tasks)
    if tasks is not None:
        bad = [t for t in tasks if not t.isdigit()]
        if bad:
            raise HarnessError(f"--tasks: {bad[0]!r} is not a task number (1-5)")
        tasks = [int(t) for t in tasks]
    try:
        fp.paper_experiments(mazes, tasks)
    except ValueError as exc:
        raise HarnessError(str(exc)) from exc
    missing = runner.dependency_problems(runner.RUN_DEPENDENCIES + fp.RUN_MODULES)
    if missing:
        raise HarnessError("", lines=tuple(missing))
    _use_scheduler(args.scheduler)
    kw = {"cache_dir": args.cache_dir} if args.cache_dir else {}
    ctx = Context(seed=0, mode="regenerate", registry_dir=rdir, quiet=args.quiet, **kw)
    try:
        written = fp.run(ctx, mazes=mazes, tasks=tasks, cores=os.cpu_count() or 1)
    except (store.RegistryError, ValueError) as exc:
        raise HarnessError(f"--full: {exc}") from exc
    for name, path, digest in written:
        print(f"wrote {path} sha256 {digest}")
    return 0


#: the default -j: a pool pays for its workers' start-up (each imports the harness, ~5 s)
#: only over many claims, and every worker holds its own data (memory grows with -j)
AUTO_JOBS_MAX = 4
AUTO_JOBS_MIN_CLAIMS = 8


def auto_jobs(n_claims: int) -> int:
    """-j when not given: the machine's cores (at most AUTO_JOBS_MAX) for a run of at least
    AUTO_JOBS_MIN_CLAIMS claims, else 1. Results do not depend on it (each claim runs with
    its own seeds in its own call; results are reported in row order)."""
    if n_claims < AUTO_JOBS_MIN_CLAIMS:
        return 1
    return max(1, min(os.cpu_count() or 1, AUTO_JOBS_MAX))


def _do_run(args, argv, runner, store, ctx, profile, registry, declared, rows, real_claims) -> int:
    # registries that passed validation with these exact bytes are remembered in the data
    # cache (theorems.store.VALIDATION_CACHE_VAR; --check always validates afresh)
    os.environ.setdefault(store.VALIDATION_CACHE_VAR, str(Path(ctx.cache_dir) / "registry_validated"))
    check = store.check_all(ctx.registry_dir, claims=registry, writers=registry.writers)
    for e in check.errors:
        _err(f"registry: {e}")
    if args.jobs is None:   # a registry without an importable source runs serially anyway
        args.jobs = auto_jobs(sum(r.claim is not None for r in rows)) if registry.source is not None else 1
    results = runner.run_rows(rows, ctx, registry=registry, jobs=args.jobs,
                              expected=runner.read_timings(ctx.cache_dir, ctx.mode))
    runner.write_timings(ctx.cache_dir, results, mode=ctx.mode)
    out = sys.stderr if args.json == "-" else sys.stdout  # keep stdout pure JSON
    print(runner.render_table(results), file=out)
    print(file=out)
    for line in runner.summary_lines(results):
        print(line, file=out)
    code = runner.exit_code(results, len(check.errors))
    for r in results:
        if r.harness_error:
            _err(f"{r.id}: harness could not run it: {runner.dependency_hint(r.error) or r.error}")
    from topogates.numerics import numerics_info
    _log.debug("numerics: %s", numerics_info())
    meta = {"command": "python verify.py " + shlex.join(argv), "seed": ctx.seed,
            "mode": ctx.mode, "profile": profile, "jobs": args.jobs, "exit_code": code,
            "numerics": numerics_info(),
            "registry_check": {"errors": [str(e) for e in check.errors], "warnings": check.warnings}}
    if ctx.mode == "all" and not args.only and real_claims:  # is README.md's findings block true?
        from audits.readme import agreement_lines
        for line in agreement_lines(runner.results_json(results, meta)):
            print(line, file=out)
    _write_outputs(args, runner, ctx, registry, declared, results, meta)
    return code


def _write_outputs(args, runner, ctx, registry, declared, results, meta) -> None:
    """--json, --junit, --report (their paths were checked before the run)."""
    if args.json == "-":
        sys.stdout.write(json.dumps(runner.results_json(results, meta), indent=1, sort_keys=True,
                                    ensure_ascii=False) + "\n")
    elif args.json is not None:
        try:
            _log.info("results: %s", runner.write_json(Path(args.json), results, meta))
        except OSError as exc:
            raise HarnessError(f"--json {args.json}: cannot write: {exc}") from exc
    if args.junit is not None:
        from audits.junit import write_junit
        try:
            _log.info("junit: %s", write_junit(Path(args.junit), results, meta))
        except OSError as exc:
            raise HarnessError(f"--junit {args.junit}: cannot write: {exc}") from exc
    if args.report:
        try:
            page = runner.write_report(Path(args.report), results, meta, ctx=ctx, registry=registry,
                                       declared=declared)
        except OSError as exc:
            raise HarnessError(f"--report {args.report}: cannot write: {exc}") from exc
        _log.info("report: %s (+ report.md, figures/, results.json)", page)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # `python verify.py --list | head`
        sys.stderr.close()
        sys.exit(0)
