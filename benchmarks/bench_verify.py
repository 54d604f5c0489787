"""Wall time of the reviewer's commands, each in a subprocess, against issue 17's targets.

Runs (each ``sys.executable`` in a subprocess, cwd = the repository, ``os.environ``
inherited; the harness pins its numerics itself on import):
  warm    python verify.py --all --json F            the repository's .cache/ as it is
  cold    python verify.py --all --json F --cache-dir EMPTY   a fresh temporary cache:
          every data set, carrier and checkpoint is generated
  quick   python verify.py --quick --json F
  tests   HYPOTHESIS_PROFILE=ci python -m pytest -q   (the project's addopts: -n 2; plus
          --junitxml into a temporary file, for the pass / fail counts)

From each verify run's ``--json`` file: a per-claim profile (seconds per claim, sorted,
share of the run's wall time, claims above 15 % flagged) and what of a per-stage profile
per-stage profile: claim seconds by stage (each result's ``stages``, the exclusive wall times
of :mod:`topogates.stages`: data generation, rollouts, carriers, embedding, executors, gates,
shells, and the rest, the claims' own checking), by theorem group (T1 ... T6, X), the wall
time outside the claims (start-up, registry check, rendering; serial runs only), and the
cache-miss lines ("computing NAME ...") of the run's log, counted by data set. Stage
seconds are claim-side wall time: with -j 2 two claims' stages overlap, and a fan-out's
wall time counts once under its stage however many processes ran it.

Targets (issue 17, quiet 2-core machine): warm <= 60 s, cold <= 3 min, --quick <= 20 s,
pytest <= 3 min, no single claim > 15 % of the warm run; CI (.ci/run, <= 8 min) is not
run here. Each is printed as ``met`` / ``NOT met`` with the measured value.

A run that does not complete (crash, no results file, a claim the harness could not run,
pytest exit other than 0/1) stops the benchmark with exit 2, naming the run and showing
the tail of its output. A verify exit 1 (a claim FAILed) or 2 from the registry check,
and pytest exit 1 (failing tests), are verdicts, not timing failures: the timing is kept
and the problem printed beside it. Exit status otherwise: 0 every measured target met,
1 some target NOT met.

Run:  python benchmarks/bench_verify.py                         (all four runs; ~10 min)
      python benchmarks/bench_verify.py --only warm,quick --json bench.json
      python benchmarks/bench_verify.py --only quick --verify-args "--only T1.eta.range"
            (a tiny run, for testing this script: targets are then not meaningful)
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUNS = ("warm", "cold", "quick", "tests")
TARGETS = (  # (key, label, limit in seconds)
    ("warm", "verify.py --all, warm", 60.0),
    ("cold", "verify.py --all, cold, all data generated", 180.0),
    ("quick", "verify.py --quick", 20.0),
    ("tests", "pytest", 180.0),
)
CLAIM_SHARE_LIMIT = 0.15
CI_LINE = "not measured (run ../shared/tools/ci-dry-run)"
STAGE_NOTE = ("per stage: claim seconds by stage (topogates.stages, exclusive wall time in the "
              "claim processes; 'claim' is the claims' own checking). With -j 2 two claims run at "
              "once, so stage seconds add up to the claim time, not to the wall time; a fan-out "
              "(both cores) counts its wall time once.")
OWNED_FLAGS = ("--json", "--cache-dir")


class RunFailed(Exception):
    def __init__(self, run: str, why: str, tail: str):
        super().__init__(f"{run}: {why}")
        self.run, self.why, self.tail = run, why, tail


def _err(msg: str) -> None:
    print(f"bench_verify: {msg}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- machine facts
def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_facts() -> dict:
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"cores": os.cpu_count(), "cores_usable": usable, "cpu_model": cpu_model(),
            "python": platform.python_version(), "python_executable": sys.executable,
            "platform": platform.platform(), "loadavg_at_start": load,
            "numerics_env": os.environ.get("TOPOGATES_NUMERICS", "pinned (default)")}


# ----------------------------------------------------------------------------- one subprocess
def timed_run(name: str, cmd: list[str], *, env: dict, progress_every: float) -> dict:
    """Run ``cmd`` (stdout and stderr merged), timestamp its lines as they arrive and print
    an elapsed-time line on stderr every ``progress_every`` seconds."""
    _err(f"{name}: start: {shlex.join(cmd)}")
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, errors="backslashreplace",
                            bufsize=1)
    lines: list[tuple[float, str]] = []

    def reader():
        for line in proc.stdout:
            lines.append((time.perf_counter() - t0, line.rstrip("\n")))

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    next_report = progress_every
    while proc.poll() is None:
        time.sleep(0.1)
        el = time.perf_counter() - t0
        if el >= next_report:
            last = next((s for _, s in reversed(lines) if s.startswith("[") or " passed" in s
                         or s.startswith("  · ")), "")
            _err(f"{name}: {el:6.0f} s elapsed{'  last: ' + last.strip()[:100] if last else ''}")
            next_report += progress_every
    wall = time.perf_counter() - t0
    th.join(timeout=10)
    _err(f"{name}: done in {wall:.1f} s (exit {proc.returncode})")
    return {"command": shlex.join(cmd), "wall_s": round(wall, 3), "exit_code": proc.returncode,
            "lines": lines}


def tail(lines, n: int = 40) -> str:
    return "\n".join(s for _, s in lines[-n:])


# ----------------------------------------------------------------------------- verify runs
def verify_cmd(run: str, extra: list[str], json_path: Path, cache_dir: Path | None) -> list[str]:
    selects = any(a == "--only" or a.startswith("--only=") for a in extra)
    mode = ["--quick"] if run == "quick" else ([] if selects else ["--all"])  # --all + --only is refused
    if any(a in ("--all", "--quick") for a in extra):
        mode = []
    cmd = [sys.executable, "verify.py", *mode, *extra, "--json", str(json_path)]
    if cache_dir is not None:
        cmd += ["--cache-dir", str(cache_dir)]
    return cmd


def claim_profile(results: list[dict], wall: float) -> list[dict]:
    rows = [{"id": r["id"], "verdict": r["verdict"], "seconds": float(r.get("seconds") or 0.0),
             **({"stages": r["stages"]} if isinstance(r.get("stages"), dict) else {})}
            for r in results if r.get("verdict") != "TODO"]
    rows.sort(key=lambda r: (-r["seconds"], r["id"]))
    for r in rows:
        r["share"] = r["seconds"] / wall if wall > 0 else 0.0
        r["flag"] = r["share"] > CLAIM_SHARE_LIMIT
    return rows


def group_profile(claims: list[dict], wall: float) -> dict:
    g: dict[str, dict] = defaultdict(lambda: {"claims": 0, "seconds": 0.0})
    for c in claims:
        k = c["id"].split(".", 1)[0]
        g[k]["claims"] += 1
        g[k]["seconds"] += c["seconds"]
    out = {}
    for k, v in sorted(g.items(), key=lambda kv: -kv[1]["seconds"]):
        out[k] = {"claims": v["claims"], "seconds": round(v["seconds"], 3),
                  "share": v["seconds"] / wall if wall > 0 else 0.0}
    return out


def stage_profile(results: list[dict], claim_sum: float) -> dict | None:
    """{stage: {"seconds", "share"}} summed over the results' ``stages`` (share of the claim
    time), with ``claim`` = the rest of the profiled claims' seconds; None when no result
    carries a profile (a verify.py before stage timers)."""
    prof = [r for r in results if isinstance(r.get("stages"), dict)]
    if not prof:
        return None
    tot: dict[str, float] = defaultdict(float)
    for r in prof:
        for k, v in r["stages"].items():
            tot[k] += float(v)
    tot["claim"] = max(0.0, sum(float(r.get("seconds") or 0.0) for r in prof) - sum(tot.values()))
    return {k: {"seconds": round(v, 3), "share": v / claim_sum if claim_sum > 0 else 0.0}
            for k, v in sorted(tot.items(), key=lambda kv: -kv[1])}


def cache_misses(lines) -> dict:
    c = Counter()
    for _, s in lines:
        s = s.strip()
        if s.startswith("· computing "):
            c[s[len("· computing "):].split(" ", 1)[0]] += 1
    return dict(sorted(c.items(), key=lambda kv: (-kv[1], kv[0])))


def run_verify(run: str, extra: list[str], *, env: dict, progress_every: float) -> dict:
    with tempfile.TemporaryDirectory(prefix=f"bench_verify_{run}_") as tmp:
        jpath = Path(tmp) / "results.json"
        cache = Path(tmp) / "cache" if run == "cold" else None
        r = timed_run(run, verify_cmd(run, extra, jpath, cache), env=env,
                      progress_every=progress_every)
        lines = r.pop("lines")
        rc = r["exit_code"]
        if rc not in (0, 1, 2):
            raise RunFailed(run, f"verify.py exited {rc}", tail(lines))
        if not jpath.is_file():
            raise RunFailed(run, f"verify.py exited {rc} without writing its --json results",
                            tail(lines))
        doc = json.loads(jpath.read_text())
    results = doc.get("results", [])
    herr = [x["id"] for x in results if x.get("harness_error")]
    if herr:
        raise RunFailed(run, f"the harness could not run {', '.join(herr)}", tail(lines))
    wall = r["wall_s"]
    claims = claim_profile(results, wall)
    claim_sum = sum(c["seconds"] for c in claims)
    problems = []
    if rc == 1:
        problems.append("verify exit 1: FAIL verdicts: " +
                        ", ".join(c["id"] for c in claims if c["verdict"] == "FAIL"))
    if rc == 2:
        errs = doc.get("registry_check", {}).get("errors", [])
        first = f": {errs[0][:160]}{'...' if len(errs[0]) > 160 else ''}" if errs else ""
        problems.append(f"verify exit 2: registry check: {len(errs)} error(s){first}")
    jobs = int(doc.get("jobs", 1) or 1)
    r.update({
        "mode": doc.get("mode"), "profile": doc.get("profile"), "jobs": jobs,
        "numerics_mode": (doc.get("numerics") or {}).get("mode"),
        "verdicts": (doc.get("summary") or {}).get("verdicts"),
        "claims": claims, "claim_seconds_sum": round(claim_sum, 3),
        "outside_claims_s": round(wall - claim_sum, 3) if jobs == 1 else None,
        "stages": stage_profile(results, claim_sum),
        "groups": group_profile(claims, wall), "cache_misses": cache_misses(lines),
        "problems": problems, "verify_args": extra,
    })
    return r


def junit_counts(path: Path) -> dict | None:
    """tests / failures / errors / skipped / time from pytest's JUnit XML (the project's
    addopts carry -q, so ``pytest -q`` prints no summary line of its own)."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return None
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    out = {k: 0 for k in ("tests", "failures", "errors", "skipped")}
    for s in suites:
        for k in out:
            out[k] += int(s.get(k, 0) or 0)
    return out


def run_tests(extra: list[str], *, env: dict, progress_every: float) -> dict:
    env = {**env, "HYPOTHESIS_PROFILE": "ci"}
    with tempfile.TemporaryDirectory(prefix="bench_verify_tests_") as tmp:
        junit = Path(tmp) / "junit.xml"
        r = timed_run("tests", [sys.executable, "-m", "pytest", "-q", *extra,
                                f"--junitxml={junit}"], env=env, progress_every=progress_every)
        counts = junit_counts(junit)
    lines = r.pop("lines")
    rc = r["exit_code"]
    if rc not in (0, 1):
        raise RunFailed("tests", f"pytest exited {rc}", tail(lines))
    if counts is None:
        summary = "no JUnit report: counts unknown"
    else:
        summary = (f"{counts['tests'] - counts['failures'] - counts['errors'] - counts['skipped']} "
                   f"passed, {counts['failures']} failed, {counts['errors']} errors, "
                   f"{counts['skipped']} skipped")
    r.update({"summary": summary, "counts": counts, "pytest_args": extra,
              "problems": [f"pytest exit 1: {summary}"] if rc == 1 else []})
    return r


# ----------------------------------------------------------------------------- report
def fmt_s(s: float) -> str:
    return f"{s:.1f} s" if s < 120 else f"{s:.1f} s ({int(s // 60)} min {s % 60:.0f} s)"


def targets(runs: dict, reduced: dict) -> list[dict]:
    out = []
    for key, label, limit in TARGETS:
        r = runs.get(key)
        if r is None:
            out.append({"run": key, "label": label, "limit_s": limit, "measured_s": None,
                        "status": "not measured"})
            continue
        out.append({"run": key, "label": label, "limit_s": limit, "measured_s": r["wall_s"],
                    "status": "met" if r["wall_s"] <= limit else "NOT met",
                    "reduced": reduced.get(key)})
    w = runs.get("warm")
    if w is None:
        out.append({"run": "claim_share", "label": "no single claim > 15% of the warm run",
                    "limit_s": None, "measured_s": None, "status": "not measured"})
    else:
        top = w["claims"][0] if w["claims"] else {"id": "-", "share": 0.0, "seconds": 0.0}
        out.append({"run": "claim_share", "label": "no single claim > 15% of the warm run",
                    "limit_share": CLAIM_SHARE_LIMIT, "measured_share": round(top["share"], 4),
                    "claim": top["id"], "claim_seconds": top["seconds"],
                    "status": "NOT met" if top["share"] > CLAIM_SHARE_LIMIT else "met",
                    "reduced": reduced.get("warm")})
    out.append({"run": "ci", "label": "CI (.ci/run)", "limit_s": 480.0, "measured_s": None,
                "status": CI_LINE})
    return out


def print_verify_profile(name: str, r: dict, top: int) -> None:
    print(f"[{name}] {r['command']}")
    print(f"  wall {fmt_s(r['wall_s'])}, exit {r['exit_code']}, mode {r['mode']}, profile "
          f"{r['profile']}, -j {r['jobs']}, numerics {r['numerics_mode']}; verdicts "
          + ", ".join(f"{k} {v}" for k, v in (r["verdicts"] or {}).items() if v))
    for p in r["problems"]:
        print(f"  note: {p} (timing kept)")
    print(f"  per claim ({len(r['claims'])} claims, {r['claim_seconds_sum']:.1f} s of claim time; "
          f"share = of the run's wall time; * > {CLAIM_SHARE_LIMIT:.0%}):")
    for c in r["claims"][:top]:
        st = c.get("stages") or {}
        big = ", ".join(f"{k} {v:.0f}" for k, v in sorted(st.items(), key=lambda kv: -kv[1]) if v >= 1.0)
        print(f"    {'*' if c['flag'] else ' '} {c['id']:<28} {c['seconds']:8.1f} s  "
              f"{c['share']:6.1%}  {c['verdict']}" + (f"  ({big})" if big else ""))
    rest = r["claims"][top:]
    if rest:
        print(f"      ... {len(rest)} more claims, {sum(c['seconds'] for c in rest):.1f} s together")
    flagged = [c["id"] for c in r["claims"] if c["flag"]]
    print(f"  claims > {CLAIM_SHARE_LIMIT:.0%} of the run: {', '.join(flagged) if flagged else 'none'}")
    st = r.get("stages")
    if st:
        print(f"  per stage ({r['claim_seconds_sum']:.1f} s of claim time; share = of the claim time):")
        for k, v in st.items():
            print(f"    {k:<12} {v['seconds']:8.1f} s  {v['share']:6.1%}")
    else:
        print("  per stage: not measured (no stage profile in the results)")
    print("  per theorem group:")
    for g, v in r["groups"].items():
        print(f"    claims {g:<6} {v['seconds']:8.1f} s  {v['share']:6.1%}  ({v['claims']} claims)")
    if r["outside_claims_s"] is not None:
        print(f"    outside claims (start-up, registry check, rendering): {r['outside_claims_s']:.1f} s")
    else:
        print(f"    outside claims: not derivable (-j {r['jobs']}: claims overlap in time)")
    cm = r["cache_misses"]
    print(f"    data generation steps (cache misses, 'computing ...' log lines): {sum(cm.values())}"
          + (": " + ", ".join(f"{k} x{v}" if v > 1 else k for k, v in cm.items()) if cm else ""))


def report(doc: dict, top: int) -> None:
    m = doc["machine"]
    print("bench_verify: reviewer commands against issue 17's targets")
    print(f"machine: {m['cores']} cores ({m['cores_usable']} usable), {m['cpu_model']}; python "
          f"{m['python']}; numerics {doc['numerics_mode']}; load average at start "
          f"{m['loadavg_at_start']}")
    runs = doc["runs"]
    for name in RUNS:
        r = runs.get(name)
        if r is None:
            continue
        print()
        if name == "tests":
            print(f"[tests] HYPOTHESIS_PROFILE=ci {r['command']}")
            print(f"  wall {fmt_s(r['wall_s'])}, exit {r['exit_code']}: {r['summary']}")
            for p in r["problems"]:
                print(f"  note: {p} (timing kept)")
        else:
            print_verify_profile(name, r, top)
    if any(n in runs for n in ("warm", "cold", "quick")):
        print()
        print(STAGE_NOTE)
    print()
    print("targets (issue 17, quiet 2-core machine):")
    for t in doc["targets"]:
        red = f"  [reduced run: {t['reduced']}; not the target's run]" if t.get("reduced") else ""
        if t["run"] == "ci":
            print(f"  {t['label']:<44} <= 8 min: {t['status']}")
        elif t["run"] == "claim_share":
            if t["status"] == "not measured":
                print(f"  {t['label']:<44}: not measured (warm not run)")
            else:
                print(f"  {t['label']:<44}: {t['status']}  (largest: {t['claim']} "
                      f"{t['claim_seconds']:.1f} s = {t['measured_share']:.1%}){red}")
        elif t["status"] == "not measured":
            print(f"  {t['label']:<44} <= {fmt_s(t['limit_s'])}: not measured (not in --only)")
        else:
            print(f"  {t['label']:<44} <= {fmt_s(t['limit_s'])}: {t['status']}  "
                  f"(measured {fmt_s(t['measured_s'])}){red}")


# ----------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bench_verify.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--only", default=",".join(RUNS),
                   help=f"comma-separated runs out of {','.join(RUNS)} (default: all)")
    p.add_argument("--json", metavar="OUT", type=Path, help="write the measurements to OUT")
    p.add_argument("--verify-args", default="", metavar="ARGS",
                   help="extra arguments for every verify.py run, one shell-quoted string "
                        "(e.g. \"--only T1.eta.range\"; with --only the warm/cold runs drop "
                        "--all). Makes the runs reduced: targets are then not meaningful")
    p.add_argument("--pytest-args", default="", metavar="ARGS",
                   help="extra arguments for the pytest run, one shell-quoted string")
    p.add_argument("--top", type=int, default=15, help="claims listed per run (default 15; "
                                                       "the JSON has all)")
    p.add_argument("--progress-every", type=float, default=15.0, metavar="S",
                   help="seconds between progress lines on stderr (default 15)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    runs_wanted = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in runs_wanted if s not in RUNS]
    if bad or not runs_wanted:
        _err(f"--only: unknown run(s) {', '.join(bad) or '(none given)'}; choose from "
             f"{', '.join(RUNS)}")
        return 2
    vargs, pargs = shlex.split(args.verify_args), shlex.split(args.pytest_args)
    owned = [a for a in vargs if a.split("=", 1)[0] in OWNED_FLAGS]
    if owned:
        _err(f"--verify-args: {', '.join(owned)} is set by the benchmark itself")
        return 2
    env = dict(os.environ)
    doc = {"format": "topogates-bench-verify/1", "machine": machine_facts(),
           "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "verify_args": vargs, "pytest_args": pargs, "runs": {}}
    try:
        for name in RUNS:
            if name not in runs_wanted:
                continue
            if name == "tests":
                doc["runs"][name] = run_tests(pargs, env=env, progress_every=args.progress_every)
            else:
                doc["runs"][name] = run_verify(name, vargs, env=env,
                                               progress_every=args.progress_every)
    except RunFailed as exc:
        _err(f"run {exc.run!r} failed: {exc.why}")
        print(f"--- last lines of the {exc.run} run's output ---", file=sys.stderr)
        print(exc.tail, file=sys.stderr)
        print("---", file=sys.stderr, flush=True)
        return 2
    runs = doc["runs"]
    modes = {r["numerics_mode"] for r in runs.values() if r.get("numerics_mode")}
    doc["numerics_mode"] = (", ".join(sorted(modes)) if modes else
                            f"{doc['machine']['numerics_env']} (from the environment)")
    reduced = {}
    for k in RUNS:
        if k in runs and (vargs if k != "tests" else pargs):
            reduced[k] = shlex.join(vargs if k != "tests" else pargs)
    doc["targets"] = targets(runs, reduced)
    doc["stage_note"] = STAGE_NOTE
    report(doc, args.top)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
        _err(f"measurements: {args.json}")
    return 1 if any(t["status"] == "NOT met" for t in doc["targets"]) else 0


if __name__ == "__main__":
    raise SystemExit(main())
