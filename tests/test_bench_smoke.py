"""The carrier benchmark still runs (no timing is asserted: speed targets live in
benchmarks/, reported as ratios measured in one run)."""
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


def test_bench_carrier_runs_on_a_small_carrier(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import bench_carrier
    r = bench_carrier.bench(2000, repeat=1)
    assert r["P"] == 2000 and r["stats"].candidates > 0
    assert min(r["knn"], r["sorted_knn"], r["build"]) > 0
    assert set(r["stages"]) >= {"knn", "filter", "dijkstra", "total"}
    sys.modules.pop("bench_carrier", None)


def _bench_verify(tmp_path, *args):
    import subprocess
    return subprocess.run([sys.executable, str(BENCH / "bench_verify.py"), *args],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)


def test_bench_verify_runs_tiny_warm_and_quick_runs_and_prints_every_target(tmp_path):
    """Two reduced runs (verify.py [--quick] --only T1.eta.range, seconds each): the target
    lines, the per-claim / per-stage profile and the JSON. No timing is asserted."""
    import json
    import re
    out = tmp_path / "bench.json"
    p = _bench_verify(tmp_path, "--only", "warm,quick", "--verify-args", "--only T1.eta.range",
                      "--json", str(out), "--progress-every", "1")
    assert p.returncode in (0, 1), p.stdout + p.stderr  # 1: a target NOT met (a busy machine)
    text = p.stdout
    assert re.search(r"^  verify\.py --quick .*: (met|NOT met)  \(measured [\d.]+ s\)  "
                     r"\[reduced run: --only T1\.eta\.range", text, re.M), text
    assert re.search(r"^  verify\.py --all, warm .*: (met|NOT met)  \(measured [\d.]+ s\)", text, re.M)
    for label in ("verify.py --all, cold, all data generated", "pytest"):
        assert re.search(rf"^  {re.escape(label)} .*: not measured \(not in --only\)$", text, re.M), text
    assert re.search(r"^  no single claim > 15% of the warm run *: (met|NOT met)  \(largest: "
                     r"T1\.eta\.range [\d.]+ s = [\d.]+%\)", text, re.M), text
    assert re.search(r"^  CI \(\.ci/run\) .*not measured \(run \.\./shared/tools/ci-dry-run\)$",
                     text, re.M), text
    assert re.search(r"^machine: \d+ cores .*; python 3\.\d+\.\d+; numerics \w+", text, re.M), text
    assert re.search(r"^\s+T1\.eta\.range\s+[\d.]+ s\s+[\d.]+%\s+PASS$", text, re.M), text
    assert re.search(r"^  per stage \([\d.]+ s of claim time; share = of the claim time\):$\n"
                     r"^    claim +[\d.]+ s", text, re.M), text
    assert "per stage: claim seconds by stage (topogates.stages" in text
    assert re.search(r"quick: +\d+ s elapsed", p.stderr) and "quick: done in" in p.stderr, p.stderr

    doc = json.loads(out.read_text())
    assert doc["format"] == "topogates-bench-verify/1" and set(doc["runs"]) == {"warm", "quick"}
    w = doc["runs"]["warm"]
    assert w["mode"] == "all" and "--all" not in w["command"]  # --only replaces --all
    assert [c["id"] for c in w["claims"]] == ["T1.eta.range"]
    q = doc["runs"]["quick"]
    assert q["mode"] == "quick" and q["exit_code"] in (0, 1, 2) and q["wall_s"] > 0
    assert [c["id"] for c in q["claims"]] == ["T1.eta.range"]
    c = q["claims"][0]
    assert 0 <= c["seconds"] <= q["wall_s"] and abs(c["share"] - c["seconds"] / q["wall_s"]) < 1e-9
    assert set(q["groups"]) == {"T1"} and q["cache_misses"] == {}
    assert "claim" in q["stages"] and abs(sum(v["seconds"] for v in q["stages"].values())
                                          - q["claim_seconds_sum"]) < 0.01
    assert q["outside_claims_s"] == round(q["wall_s"] - q["claim_seconds_sum"], 3)
    st = {t["run"]: t for t in doc["targets"]}
    assert set(st) == {"warm", "cold", "quick", "tests", "claim_share", "ci"}
    assert st["quick"]["status"] == ("met" if q["wall_s"] <= 20 else "NOT met")
    assert st["quick"]["measured_s"] == q["wall_s"] and st["quick"]["reduced"] == "--only T1.eta.range"
    assert st["cold"]["status"] == "not measured" and st["ci"]["status"].startswith("not measured")
    share = w["claims"][0]["share"]
    assert st["claim_share"]["status"] == ("NOT met" if share > 0.15 else "met")
    assert st["claim_share"]["claim"] == "T1.eta.range"
    m = doc["machine"]
    assert m["cores"] >= 1 and m["cpu_model"] and m["python"].startswith("3.")
    assert doc["numerics_mode"] == q["numerics_mode"]


def test_bench_verify_names_a_failed_run_and_shows_its_output(tmp_path):
    p = _bench_verify(tmp_path, "--only", "quick", "--verify-args", "--only NO.SUCH.CLAIM")
    assert p.returncode == 2
    assert "run 'quick' failed: verify.py exited 2 without writing its --json results" in p.stderr
    assert "matches no claim ID" in p.stderr  # the tail of verify's own output


def test_bench_verify_times_a_tiny_pytest_run(tmp_path):
    import json
    out = tmp_path / "bench.json"
    p = _bench_verify(tmp_path, "--only", "tests", "--json", str(out),
                      "--pytest-args", "tests/test_bench_smoke.py -n 0 -k carrier")
    assert p.returncode in (0, 1), p.stdout + p.stderr
    assert "exit 0: 1 passed, 0 failed, 0 errors, 0 skipped" in p.stdout, p.stdout
    t = json.loads(out.read_text())["runs"]["tests"]
    assert t["counts"] == {"tests": 1, "failures": 0, "errors": 0, "skipped": 0}
    assert " -m pytest -q tests/test_bench_smoke.py -n 0 -k carrier" in t["command"] and t["wall_s"] > 0
