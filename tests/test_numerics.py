"""topogates.numerics: the pinned kernel environment, and the two-configuration test of
issue #13: the torch-dependent claims give the same verdicts under ATen's portable kernels
(``ATEN_CPU_CAPABILITY=default``, MKL_CBWR=COMPATIBLE: the pinned default, as recorded in
the committed verdict snapshot) and under the host's best kernels (``TOPOGATES_NUMERICS=host``,
run here)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import topogates.numerics as N

ROOT = Path(__file__).resolve().parents[1]

#: every claim whose evidence depends on a torch-trained object (ψθ or the GCBC executor)
TORCH_CLAIMS = ("T3.seed_robustness", "T4", "T6.rules.success")


def _run(code: str, **env) -> str:
    e = {k: v for k, v in os.environ.items() if k not in {*N.PINNED_ENV, *N.THREAD_ENV, N.MODE_VAR}}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=e, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_importing_topogates_pins_the_kernels_before_torch():
    info = json.loads(_run("import json, topogates, torch; from topogates.numerics import numerics_info; "
                           "print(json.dumps(numerics_info()))"))
    assert info["mode"] == "pinned" and not info["late"]
    assert info["env"]["ATEN_CPU_CAPABILITY"] == "default" and info["env"]["MKL_CBWR"] == "COMPATIBLE"
    assert info["cpu_capability"] == "DEFAULT"        # torch honoured the pin
    assert info["torch_threads"] == 1


def test_host_mode_keeps_the_host_kernels_and_pins_threads():
    info = json.loads(_run("import json, topogates; from topogates.numerics import numerics_info; "
                           "print(json.dumps(numerics_info()))", TOPOGATES_NUMERICS="host"))
    assert info["mode"] == "host" and info["env"]["ATEN_CPU_CAPABILITY"] is None
    assert info["env"]["OMP_NUM_THREADS"] == "1"


def test_a_user_setting_wins_and_is_recorded():
    info = json.loads(_run("import json, topogates; from topogates.numerics import numerics_info; "
                           "print(json.dumps(numerics_info()))", MKL_CBWR="AVX2"))
    assert info["env"]["MKL_CBWR"] == "AVX2" and info["user_set"] == ["MKL_CBWR"]


def test_the_pinned_mkl_branch_is_the_one_mkl_runs():
    """MKL is asked for COMPATIBLE and runs COMPATIBLE (read back from MKL; None only where it
    cannot be read), so the numerics key's MKL_CBWR is the plain variable."""
    info = json.loads(_run("import json, topogates, torch; from topogates.numerics import numerics_info, "
                           "numerics_key; print(json.dumps([numerics_info(), numerics_key()]))"))
    assert info[0]["mkl_branch"] in ("COMPATIBLE", None)
    assert info[1]["MKL_CBWR"] == "COMPATIBLE"


def test_an_mkl_branch_mkl_does_not_honour_enters_the_key():
    """MKL runs a named branch (AVX2, ...) on Intel CPUs only and AUTO elsewhere: the key then
    says so, so AVX2-on-AMD weights never pass for AVX2-on-Intel ones (same variable)."""
    assert N.key_from_info({"env": {"MKL_CBWR": "AVX2"}, "mkl_branch": "AUTO"})["MKL_CBWR"] == "AVX2 (runs AUTO)"
    assert N.key_from_info({"env": {"MKL_CBWR": "AVX2"}, "mkl_branch": "AVX2"})["MKL_CBWR"] == "AVX2"
    assert N.key_from_info({"env": {"MKL_CBWR": "BRANCH=AVX2,STRICT"}, "mkl_branch": "AVX2"})["MKL_CBWR"] == \
        "BRANCH=AVX2,STRICT"
    assert N.key_from_info({"env": {"MKL_CBWR": "AVX2"}})["MKL_CBWR"] == "AVX2"          # older provenance
    assert N.key_from_info({"env": {"MKL_CBWR": None}, "mkl_branch": "AUTO"})["MKL_CBWR"] is None
    info, key = json.loads(_run("import json, topogates, torch; from topogates.numerics import numerics_info, "
                                "numerics_key; print(json.dumps([numerics_info(), numerics_key()]))",
                                MKL_CBWR="AVX2"))
    ran = info["mkl_branch"]
    assert key["MKL_CBWR"] == ("AVX2" if ran in (None, "AVX2") else f"AVX2 (runs {ran})")


def test_torch_imported_first_is_reported_late():
    info = json.loads(_run("import json, torch, topogates; from topogates.numerics import numerics_info; "
                           "print(json.dumps(numerics_info()))"))
    assert info["late"]


def test_unknown_mode_is_an_error_naming_the_variable():
    out = subprocess.run([sys.executable, "-c", "import topogates"], cwd=ROOT, capture_output=True,
                         text=True, env={**os.environ, "TOPOGATES_NUMERICS": "fast"}, timeout=60)
    assert out.returncode != 0 and "TOPOGATES_NUMERICS='fast'" in out.stderr


def test_numerics_key_is_what_decides_weights():
    k = N.numerics_key()
    assert set(k) == {"cpu_capability", "torch_blas", "MKL_CBWR", "machine"}
    assert N.key_from_info(N.numerics_info()) == k
    assert N.key_from_info({}) == {"cpu_capability": None, "torch_blas": None, "MKL_CBWR": None,
                                   "machine": None}


def _start(tmp: Path, cache: Path, mode: str):
    out = tmp / f"{mode}.json"
    env = {k: v for k, v in os.environ.items() if k not in {*N.PINNED_ENV, *N.THREAD_ENV}}
    env[N.MODE_VAR] = mode
    # -j 2: the claims train in two processes (T3.seed_robustness beside T4 and T6), so the run
    # uses both cores once the other pytest worker is done (it was the suite's single-core tail)
    cmd = [sys.executable, "verify.py", "-q", "-j", "2", "--cache-dir", str(cache), "--json", str(out)]
    for c in TORCH_CLAIMS:
        cmd += ["--only", c]
    log = open(tmp / f"{mode}.log", "w")
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT), out, log


def _verdicts(proc, out: Path, log) -> dict:
    rc = proc.wait(timeout=2400)
    log.close()
    assert rc in (0, 1), Path(log.name).read_text()[-3000:]
    doc = json.loads(out.read_text())
    return {"numerics": doc.get("numerics"),
            "verdicts": {r["id"]: r["verdict"] for r in doc["results"]},
            "inconclusive": {r["id"]: (r.get("inconclusive") or {}).get("category") for r in doc["results"]},
            "errors": {r["id"]: r["measured"] for r in doc["results"] if r["verdict"] == "FAIL"}}


def _snapshot(prefixes) -> dict:
    """The committed verdict snapshot (audits/verdicts.json: ``verify.py --all`` under the
    pinned kernels) restricted to the claims under ``prefixes``."""
    doc = json.loads((ROOT / "audits" / "verdicts.json").read_text(encoding="utf-8"))
    rows = [c for c in doc["claims"] if any(c["id"] == p or c["id"].startswith(p + ".") for p in prefixes)]
    return {"verdicts": {c["id"]: c["verdict"] for c in rows},
            "inconclusive": {c["id"]: c.get("inconclusive") for c in rows}}


@pytest.mark.slow
def test_torch_claims_give_the_same_verdicts_under_two_kernel_configurations(pointmaze_ctx, tmp_path):
    """The two configurations differ in every pinned variable (CPU capability DEFAULT vs the
    host's best, MKL_CBWR COMPATIBLE vs unset), so their trained weights differ; the verdicts,
    which compare what the claims are about, must not.

    The pinned configuration's verdicts are the committed snapshot (audits/verdicts.json,
    written by ``verify.py --all`` under the pinned kernels, on the machine that last
    updated it); this test trains every torch claim once, under the *host's* kernels on
    this machine, and compares. So it is a two-configuration test and, on a machine other
    than the snapshot's, a two-machine one too; it costs one training run instead of two
    (the pinned run of the same claims was a duplicate of the snapshot's)."""
    proc, out, log = _start(tmp_path, pointmaze_ctx.cache_dir, "host")
    host = _verdicts(proc, out, log)
    pinned = _snapshot(TORCH_CLAIMS)
    assert host["numerics"]["env"]["ATEN_CPU_CAPABILITY"] is None
    assert host["numerics"]["mode"] == "host"
    assert not host["errors"], host["errors"]
    assert set(host["verdicts"]) == set(pinned["verdicts"]), "the snapshot and this run cover different claims"
    assert host["verdicts"] == pinned["verdicts"]
    assert {k: v for k, v in host["inconclusive"].items()} == pinned["inconclusive"]
