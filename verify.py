#!/usr/bin/env python
"""verify.py -- check every claim of the paper and print one line per claim.

    python verify.py --all                 every claim (hypothesis profile 'ci')
    python verify.py --quick               every claim at its smallest size (profile 'dev')
    python verify.py --only T1 --only 'T3.lem.*'
    python verify.py --list [--json]       every declared ID: kind, paper label, status
    python verify.py --check               registry schemas + manifest, nothing recomputed
    python verify.py --regenerate [NAME ...]   rewrite registries from generated data
    python verify.py --all --json out.json --report report/ --seed 3 -j 2

Exit status: 0 nothing FAILed (REFUTED, SKIP, TODO and paper 'differs' do not fail),
1 something FAILed, 2 the harness could not run (bad registry, missing dependency,
unknown claim pattern) -- with a message naming the file and the field.

Thin CLI: argument handling and printing only; orchestration is in audits/runner.py,
claims in theorems/, registry I/O in theorems/store.py.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import traceback
from pathlib import Path

__all__ = ["main", "build_parser"]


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
    out = p.add_argument_group("output")
    out.add_argument("--json", nargs="?", const="-", metavar="FILE", default=None,
                     help="machine-readable results to FILE (with --list: JSON to stdout)")
    out.add_argument("--report", metavar="DIR", help="report: DIR/report.html (self-contained), "
                                                       "DIR/report.md + figures/, DIR/results.json")
    run = p.add_argument_group("how")
    run.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    run.add_argument("-j", "--jobs", type=int, default=1, help="parallel claims (processes)")
    run.add_argument("--profile", help="hypothesis profile: dev, ci, thorough "
                                       "(default: $HYPOTHESIS_PROFILE, else ci / dev for --quick)")
    run.add_argument("--max-examples", type=int, help="override every property's example count")
    run.add_argument("--registry-dir", type=Path, help="registries directory")
    run.add_argument("--cache-dir", type=Path, help="generated-data cache directory")
    run.add_argument("-q", "--quiet", action="store_true", help="no per-stage progress lines")
    return p


def _err(msg: str) -> None:
    print(f"verify: {msg}", file=sys.stderr, flush=True)


def _import_failure(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    frames = [f for f in tb if "importlib" not in f.filename] or tb
    where = f"{frames[-1].filename}:{frames[-1].lineno}" if frames else "?"
    return f"{where}: {type(exc).__name__}: {exc}"


def main(argv: list[str] | None = None, *, registry=None, declared=None) -> int:
    """Entry point. ``registry`` (a ClaimRegistry) and ``declared`` (DeclaredClaim list)
    are injectable for tests; by default theorems.CLAIMS and CLAIMS.md / the inventory."""
    argv = list(sys.argv[1:] if argv is None else argv)
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (ValueError, OSError):
                pass
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help -> 0, usage error -> 2
        return int(exc.code or 0)

    try:
        from audits import runner
        from theorems.claims import Context, declared_claims
        from theorems import store
    except ImportError as exc:
        _err(f"missing dependency: {_import_failure(exc)}")
        return 2
    if registry is None:
        try:
            import theorems
            registry = theorems.load_claims()
        except Exception as exc:  # noqa: BLE001 - a theorem module that fails to import
            _err(f"cannot import the theorem modules: {_import_failure(exc)}")
            return 2
    if declared is None:
        try:
            declared = declared_claims()
        except (OSError, ValueError) as exc:
            _err(f"cannot read the claim inventory: {exc}")
            return 2
    problems = registry.problems([d.id for d in declared])
    if problems:
        for p in problems:
            _err(p)
        return 2

    run_requested = args.all or args.quick or bool(args.only and not args.list)
    if not (args.list or args.check or args.regenerate is not None or run_requested):
        parser.print_usage(sys.stderr)
        _err("nothing to do: give --all, --quick, --only, --list, --check or --regenerate")
        return 2

    if args.list:
        try:
            rows = runner.plan(registry, declared, args.only or None)
        except runner.PatternError as exc:
            _err(str(exc))
            return 2
        if args.json is not None:
            text = json.dumps(runner.list_rows(rows), indent=1, ensure_ascii=False) + "\n"
            if args.json == "-":
                sys.stdout.write(text)
            else:
                Path(args.json).write_text(text, encoding="utf-8")
        else:
            print(runner.render_list(rows))
        return 0

    mode = "regenerate" if args.regenerate is not None and not run_requested else \
        ("quick" if args.quick else "all")
    profile = args.profile or os.environ.get("HYPOTHESIS_PROFILE") or \
        ("dev" if args.quick else "ci")
    try:
        from theorems.properties import PROFILES  # registers dev / ci / thorough
        from hypothesis import settings
        settings.get_profile(profile)
    except ImportError as exc:
        PROFILES = None  # noqa: N806 - properties will SKIP/err per claim
        if args.profile:
            _err(f"--profile needs hypothesis: {exc}")
            return 2
    except Exception:  # noqa: BLE001 - hypothesis InvalidArgument
        _err(f"--profile {profile!r}: unknown hypothesis profile (known: dev, ci, thorough)")
        return 2
    if args.jobs < 1 or args.seed < 0 or (args.max_examples is not None and args.max_examples < 1):
        _err("-j, --seed and --max-examples must be positive (--seed may be 0)")
        return 2
    ctx_kw = {}
    if args.registry_dir:
        ctx_kw["registry_dir"] = args.registry_dir
    if args.cache_dir:
        ctx_kw["cache_dir"] = args.cache_dir
    ctx = Context(seed=args.seed, mode=mode, profile=profile, max_examples=args.max_examples,
                  quiet=args.quiet, **ctx_kw)

    if args.check:
        rep = store.check_all(ctx.registry_dir, claims=registry, writers=registry.writers)
        for e in rep.errors:
            print(f"ERROR {e}", file=sys.stderr)
        for w in rep.warnings:
            print(f"warning: {w}", file=sys.stderr)
        print(f"registry check: {len(rep.registries)} registries, {len(rep.errors)} errors, "
              f"{len(rep.warnings)} warnings")
        if rep.errors or not run_requested:
            return 2 if rep.errors else 0

    if args.regenerate is not None:
        try:
            written = store.regenerate(args.regenerate or None, ctx, registry=registry)
        except (store.UnknownWriterError, store.RegistryError) as exc:
            _err(f"--regenerate: {exc.args[0] if isinstance(exc, KeyError) else exc}")
            return 2
        except Exception as exc:  # noqa: BLE001 - a writer crashed: a bug
            traceback.print_exc()
            _err(f"--regenerate: writer failed: {type(exc).__name__}: {exc}")
            return 1
        for name, path, digest in written:
            print(f"wrote {path} sha256 {digest}")
        if not written:
            print("no registry writers registered; nothing regenerated")
        if not run_requested:
            return 0

    try:
        rows = runner.plan(registry, declared, args.only or None)
    except runner.PatternError as exc:
        _err(str(exc))
        return 2
    check = store.check_all(ctx.registry_dir, claims=registry, writers=registry.writers)
    for e in check.errors:
        _err(f"registry: {e}")
    results = runner.run_rows(rows, ctx, registry=registry, jobs=args.jobs)
    table_out = sys.stderr if args.json == "-" else sys.stdout  # keep stdout pure JSON
    print(runner.render_table(results), file=table_out)
    print(file=table_out)
    for line in runner.summary_lines(results):
        print(line, file=table_out)
    code = runner.exit_code(results, len(check.errors))
    for r in results:
        if r.harness_error:
            _err(f"{r.id}: harness could not run it: {r.error}")
    meta = {"command": "python verify.py " + shlex.join(argv), "seed": ctx.seed,
            "mode": ctx.mode, "profile": profile, "jobs": args.jobs, "exit_code": code,
            "registry_check": {"errors": [str(e) for e in check.errors],
                               "warnings": check.warnings}}
    if args.json is not None:
        if args.json == "-":
            sys.stdout.write(json.dumps(runner.results_json(results, meta), indent=1,
                                        sort_keys=True, ensure_ascii=False) + "\n")
        else:
            print(f"results: {runner.write_json(Path(args.json), results, meta)}", file=sys.stderr)
    if args.report:
        page = runner.write_report(Path(args.report), results, meta, ctx=ctx, registry=registry,
                                   declared=declared)
        print(f"report: {page} (+ report.md, figures/, results.json)", file=sys.stderr)
    return code


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # `python verify.py --list | head`
        sys.stderr.close()
        sys.exit(0)
