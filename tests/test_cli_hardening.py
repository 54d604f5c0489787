"""verify.py hardening: the INCONCLUSIVE verdict everywhere a verdict is shown, output
paths (registries protected, validated before any claim runs, no partial files, no
parent directories created outside the cwd unless --mkdir), contradictory flags, --only
patterns that match nothing, and missing dependencies (exit 2 naming the package).

Every toy claim lives in an isolated ``ClaimRegistry``; every file is written under
``tmp_path`` (the two probes of the repo's ``registries/`` use names that do not exist
there and are removed again).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import strategies as st

import verify
from audits import runner
from theorems import store
from theorems.claims import ClaimRegistry, Context, DeclaredClaim, Evidence, Verdict
from theorems.properties import run_property

ROOT = Path(__file__).resolve().parents[1]
ENVELOPE = ROOT / "registries" / "schemas" / store.ENVELOPE_SCHEMA_NAME
from conftest import cli_registry_dir  # noqa: E402

SUMMARY_HEAD = "PASS {}  FAIL {}  REFUTED {}  INCONCLUSIVE {}  SKIP {}  TODO {}"


# --------------------------------------------------------------------------- fixtures


@pytest.fixture
def regdir(tmp_path) -> Path:
    return cli_registry_dir(tmp_path)


@pytest.fixture
def base(tmp_path, regdir) -> list[str]:
    return ["--registry-dir", str(regdir), "--cache-dir", str(tmp_path / "cache")]


def toy_registry() -> ClaimRegistry:
    reg = ClaimRegistry()

    @reg.claim("Z.h.pass", kind="E", paper="thm:h (a)", statement="passes")
    def _pass(ctx):
        return Evidence(passed=True, measured=1.0, tried="1 trial",
                        control={"what": "the same check on shuffled labels", "result": "failed", "discriminates": True})

    @reg.claim("Z.h.inconclusive", kind="E", paper="thm:h (b)", statement="premise unmet")
    def _inc(ctx):
        return Evidence(passed=False, measured=0.5, tried="3 seeds",
                        inconclusive={"category": "premise",
                                      "reason": "gap 0.1 below the assumed 0.3"},
                        control={"what": "shuffled labels", "result": 0.0, "discriminates": True})

    @reg.claim("Z.h.fail", kind="E", paper="thm:h (c)", statement="fails")
    def _fail(ctx):
        return Evidence(passed=False, measured=2.0, tried="1 trial")

    return reg


def _declared(reg: ClaimRegistry) -> list[DeclaredClaim]:
    return [DeclaredClaim(c.id, c.kind, c.statement) for c in reg]


def _main(capsys, argv, reg=None, declared=None):
    reg = reg if reg is not None else toy_registry()
    declared = declared if declared is not None else _declared(reg)
    code = verify.main(argv, registry=reg, declared=declared)
    out, err = capsys.readouterr()
    return code, out, err


def _refused(code, err, *needles):
    """Exit 2, a 'verify:' line naming every needle, no traceback, no claim run."""
    assert code == 2, err
    assert "Traceback" not in err, err
    assert "[1/" not in err, f"a claim ran before the refusal:\n{err}"
    lines = [ln for ln in err.splitlines() if ln.startswith("verify: ")]
    assert lines and all(n in lines[0] for n in needles), err


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() if p.is_file() else None
            for p in sorted(d.rglob("*"))}


# --------------------------------------------------------------------------- INCONCLUSIVE


def test_verdict_order_and_exit_code_know_inconclusive():
    order = [v.value for v in runner.VERDICT_ORDER]
    assert order == ["PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP", "TODO"]
    reg = toy_registry()
    ctx = Context(quiet=True)
    from theorems.claims import run_claim
    r = run_claim(reg["Z.h.inconclusive"], ctx)
    assert r.verdict is Verdict.INCONCLUSIVE
    assert runner.exit_code([r]) == 0
    assert runner.summary_counts([r])["verdicts"]["INCONCLUSIVE"] == 1
    assert "premise: gap 0.1" in runner.progress_line(1, 1, r)


def test_inconclusive_in_table_summary_json_and_exit_0(capsys, tmp_path, base):
    jpath = tmp_path / "res.json"
    code, out, err = _main(capsys, ["--only", "Z.h.pass,Z.h.inconclusive", "--json", str(jpath),
                                    *base])
    assert code == 0, err                                   # INCONCLUSIVE does not fail
    assert SUMMARY_HEAD.format(1, 0, 0, 1, 0, 0) in out
    row = next(ln for ln in out.splitlines() if ln.startswith("Z.h.inconclusive"))
    assert "INCONCLUSIVE" in row and "premise: gap 0.1 below" in row
    doc = json.loads(jpath.read_text())
    assert doc["exit_code"] == 0 and doc["summary"]["verdicts"]["INCONCLUSIVE"] == 1
    res = {r["id"]: r for r in doc["results"]}["Z.h.inconclusive"]
    assert res["verdict"] == "INCONCLUSIVE"
    assert res["inconclusive"] == {"category": "premise", "reason": "gap 0.1 below the assumed 0.3"}
    assert res["control"]["discriminates"] is True
    # with a FAIL beside it the run fails because of the FAIL only
    code, out, err = _main(capsys, ["--all", *base])
    assert code == 1 and SUMMARY_HEAD.format(1, 1, 0, 1, 0, 0) in out


def test_report_with_inconclusive_and_mkdir_outside_cwd(capsys, tmp_path, base, monkeypatch):
    """audits/report.py renders INCONCLUSIVE (summary column) without crashing; --mkdir
    creates missing parents outside the cwd."""
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    rdir = tmp_path / "deep" / "er" / "report"
    code, out, err = _main(capsys, ["--only", "Z.h.inconclusive", "--report", str(rdir),
                                    "--mkdir", *base])
    assert code == 0, err
    md = (rdir / "report.md").read_text()
    assert "INCONCLUSIVE" in md and "`Z.h.inconclusive`" in md
    assert json.loads((rdir / "results.json").read_text())["summary"]["verdicts"]["INCONCLUSIVE"] == 1


# --------------------------------------------------------------------------- output paths


def test_json_onto_a_frozen_registry_is_refused(capsys, regdir, base):
    """Old code: overwrote registries/toy.json with results and exited 1."""
    before = _snapshot(regdir)
    code, out, err = _main(capsys, ["--all", "--json", str(regdir / "toy.json"), *base])
    _refused(code, err, "--json", str(regdir / "toy.json"))
    code, out, err = _main(capsys, ["--list", "--json", str(regdir / "new.json"), *base])
    _refused(code, err, "--json")
    assert _snapshot(regdir) == before


@pytest.mark.parametrize("sub", ["", "sub", "schemas"])
def test_report_into_the_registry_dir_is_refused(capsys, regdir, base, sub):
    """Old code: wrote report.html, report.md, figures/ and results.json into registries/."""
    before = _snapshot(regdir)
    target = regdir / sub if sub else regdir
    code, out, err = _main(capsys, ["--all", "--report", str(target), *base])
    _refused(code, err, "--report", "registr")
    assert _snapshot(regdir) == before


def test_the_repo_registries_dir_is_protected_even_with_another_registry_dir(capsys, tmp_path,
                                                                           base, monkeypatch):
    fake_repo_regs = tmp_path / "repo_registries"
    fake_repo_regs.mkdir()
    monkeypatch.setattr(store, "DEFAULT_REGISTRY_DIR", fake_repo_regs)
    code, out, err = _main(capsys, ["--all", "--json", str(fake_repo_regs / "t3_elbow.json"), *base])
    _refused(code, err, "--json")
    # through a relative path and a symlink: paths are compared resolved
    link = tmp_path / "link"
    link.symlink_to(fake_repo_regs, target_is_directory=True)
    code, out, err = _main(capsys, ["--all", "--report", str(link / "rep"), *base])
    _refused(code, err, "--report")
    assert list(fake_repo_regs.iterdir()) == []


def test_the_real_repo_registries_dir_is_protected(capsys, base):
    """The real ``registries/`` (probe names that do not exist there, removed after)."""
    jprobe = ROOT / "registries" / "zz_hardening_probe.json"
    rprobe = ROOT / "registries" / "zz_hardening_probe_dir"
    assert not jprobe.exists() and not rprobe.exists()
    try:
        code, out, err = _main(capsys, ["--all", "--json", str(jprobe), *base])
        _refused(code, err, "--json")
        code, out, err = _main(capsys, ["--all", "--report", str(rprobe), *base])
        _refused(code, err, "--report")
        assert not jprobe.exists() and not rprobe.exists()
    finally:
        jprobe.unlink(missing_ok=True)
        shutil.rmtree(rprobe, ignore_errors=True)


def test_json_to_a_directory_is_refused(capsys, tmp_path, base):
    """Old code: IsADirectoryError traceback after running every claim."""
    code, out, err = _main(capsys, ["--all", "--json", str(tmp_path), *base])
    _refused(code, err, "--json", str(tmp_path), "directory")
    code, out, err = _main(capsys, ["--all", "--json", str(tmp_path / "nodir") + "/", *base])
    _refused(code, err, "--json", "directory")
    assert not (tmp_path / "nodir").exists()


def test_json_to_an_unwritable_path_is_refused(capsys, tmp_path, base):
    """Old code: NotADirectoryError / FileExistsError / OSError tracebacks after the run."""
    afile = tmp_path / "afile.txt"
    afile.write_text("keep")
    code, out, err = _main(capsys, ["--all", "--json", str(afile / "out.json"), *base])
    _refused(code, err, "--json", str(afile / "out.json"), "not a directory")
    assert afile.read_text() == "keep"
    if Path("/proc/self").exists():                        # no new files in /proc, even as root
        code, out, err = _main(capsys, ["--all", "--json", "/proc/zz_hardening.json", *base])
        _refused(code, err, "--json", "/proc/zz_hardening.json", "not writable")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root ignores modes")
def test_json_into_a_read_only_directory_is_refused(capsys, tmp_path, base):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, out, err = _main(capsys, ["--all", "--json", str(ro / "out.json"), *base])
        _refused(code, err, "--json", "not writable")
    finally:
        ro.chmod(0o700)


def test_report_to_an_existing_file_is_refused(capsys, tmp_path, base):
    """Old code: FileExistsError traceback after the run."""
    f = tmp_path / "report.txt"
    f.write_text("keep")
    code, out, err = _main(capsys, ["--all", "--report", str(f), *base])
    _refused(code, err, "--report", str(f), "not a directory")
    assert f.read_text() == "keep"


def test_parents_outside_the_cwd_need_mkdir(capsys, tmp_path, base, monkeypatch):
    """Old code: created /tmp/.../x/y silently (exit 1 here because of Z.h.fail)."""
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    target = tmp_path / "x" / "y" / "z"
    code, out, err = _main(capsys, ["--all", "--report", str(target), *base])
    _refused(code, err, "--report", str(tmp_path / "x" / "y"), "--mkdir")
    code, out, err = _main(capsys, ["--all", "--json", str(target / "r.json"), *base])
    _refused(code, err, "--json", str(target), "--mkdir")
    assert not (tmp_path / "x").exists()
    # the output's own directory may be created when its parent exists
    code, out, err = _main(capsys, ["--only", "Z.h.pass", "--json", str(tmp_path / "new" / "r.json"),
                                    *base])
    assert code == 0 and (tmp_path / "new" / "r.json").is_file()
    # --mkdir creates the parents
    code, out, err = _main(capsys, ["--only", "Z.h.pass", "--mkdir", "--json", str(target / "r.json"),
                                    *base])
    assert code == 0 and (target / "r.json").is_file()
    # inside the cwd creating parents is fine, relative paths included
    code, out, err = _main(capsys, ["--only", "Z.h.pass", "--json", "a/b/c/r.json", *base])
    assert code == 0 and (tmp_path / "cwd" / "a" / "b" / "c" / "r.json").is_file()


def test_a_failed_write_leaves_the_old_file_and_no_partial_one(capsys, tmp_path, base, monkeypatch):
    """Old code wrote in place: a write that fails half-way left a truncated file."""
    jpath = tmp_path / "res.json"
    jpath.write_text('{"old": true}\n')

    def no_space(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", no_space)
    code, out, err = _main(capsys, ["--only", "Z.h.pass", "--json", str(jpath), *base])
    assert code == 2 and "--json" in err and "No space left" in err and "Traceback" not in err
    assert jpath.read_text() == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["res.json"]


def test_json_to_stdout_and_devices_still_work(capsys, base):
    code, out, err = _main(capsys, ["--only", "Z.h.pass", "--json", *base])
    assert code == 0 and json.loads(out)["summary"]["verdicts"]["PASS"] == 1
    code, out, err = _main(capsys, ["--only", "Z.h.pass", "--json", os.devnull, *base])
    assert code == 0 and Path(os.devnull).exists() and not Path(os.devnull).is_file()


# --------------------------------------------------------------------------- flags


@pytest.mark.parametrize("argv, needles", [
    (["--check", "--regenerate", "toy"],
     ("--check validates only; it cannot be combined with --regenerate",)),
    (["--check", "--regenerate"], ("--check", "--regenerate")),
    (["--all", "--quick"], ("--all", "--quick")),
    (["--all", "--only", "Z.h.pass"], ("--all", "--only")),
    (["--list", "--regenerate"], ("--list", "--regenerate")),
    (["--list", "--all"], ("--list", "--all")),
    (["--list", "--quick"], ("--list", "--quick")),
    (["--list", "--check"], ("--list", "--check")),
    (["--regenerate", "--quick"], ("--regenerate", "--quick")),
    (["--list", "--report", "REPORTDIR"], ("--report",)),
    (["--check", "--report", "REPORTDIR"], ("--report",)),
    (["--check", "--json", "OUT.json"], ("--json",)),
    (["--regenerate", "--json", "OUT.json"], ("--json",)),
])
def test_contradictory_flags_are_refused(capsys, tmp_path, base, argv, needles):
    """Old code: each of these was accepted and silently dropped one of the flags."""
    argv = [a.replace("REPORTDIR", str(tmp_path / "rep")).replace("OUT.json", str(tmp_path / "o.json"))
            for a in argv]
    reg = toy_registry()
    calls = []

    @reg.registry_writer("toy")
    def _w(ctx):
        calls.append(ctx.mode)
        return {"values": {"x": 1.0}, "config": {"n": 1}, "seeds": [0]}

    code, out, err = _main(capsys, [*argv, *base], reg)
    _refused(code, err, *needles)
    assert calls == [] and not (tmp_path / "rep").exists() and not (tmp_path / "o.json").exists()


def test_documented_combinations_still_work(capsys, tmp_path, base, regdir):
    reg = toy_registry()

    @reg.registry_writer("toy")
    def _w(ctx):
        return {"values": {"x": 1.0}, "config": {"n": 1}, "seeds": [0]}

    code, out, err = _main(capsys, ["--check", "--only", "Z.h.pass", *base], reg)
    assert code == 0 and "registry check" in out and "PASS 1" in out
    code, out, err = _main(capsys, ["--regenerate", "--all", *base], reg)
    assert code == 1 and "wrote" in out and "FAIL 1" in out
    code, out, err = _main(capsys, ["--regenerate", "toy", "--only", "Z.h.pass", *base], reg)
    assert code == 0 and "wrote" in out
    code, out, err = _main(capsys, ["--list", "--json"], reg)
    assert code == 0 and {i["id"] for i in json.loads(out)} == set(reg.ids())
    code, out, err = _main(capsys, ["--list", "--json", str(tmp_path / "l.json"), "--only", "Z.h.p*"], reg)
    assert code == 0 and [i["id"] for i in json.loads((tmp_path / "l.json").read_text())] == ["Z.h.pass"]
    code, out, err = _main(capsys, ["--quick", "--only", "Z.h.pass", *base], reg)
    assert code == 0
    code, out, err = _main(capsys, ["--help"], reg)
    assert code == 0 and "--mkdir" in out


# --------------------------------------------------------------------------- --only


@pytest.mark.parametrize("only", [["Z.h.pass,NOPE"], ["Z.h.pass", "--only", "NOPE,Z.h.fail"],
                                  ["NOPE, Z.h.pass"]])
def test_every_unknown_pattern_is_refused(capsys, base, only):
    """Old code: 'Z.h.pass,NOPE' ran Z.h.pass and ignored NOPE (exit 0)."""
    code, out, err = _main(capsys, ["--only", *only, *base])
    _refused(code, err, "NOPE", "matches no claim ID")
    assert "'Z.h.pass'" not in err and "'Z.h.fail'" not in err
    code, out, err = _main(capsys, ["--list", "--only", *only])
    _refused(code, err, "NOPE")


def test_plan_checks_each_comma_separated_pattern():
    reg = toy_registry()
    with pytest.raises(runner.PatternError, match="'NOPE'"):
        runner.plan(reg, _declared(reg), ["Z.h.pass,NOPE"])
    with pytest.raises(runner.PatternError, match="''"):
        runner.plan(reg, _declared(reg), [""])
    rows = runner.plan(reg, _declared(reg), ["Z.h.pass, Z.h.fail,"])  # spaces, trailing comma
    assert [r.id for r in rows] == ["Z.h.pass", "Z.h.fail"]


# --------------------------------------------------------------------------- dependencies


def _needs(module: str) -> ClaimRegistry:
    """A property claim importing ``module`` inside the property, as T3.persistence.exact
    imports gudhi: a failed import there is a crashed example (FAIL) unless caught."""
    reg = ClaimRegistry()

    @reg.claim(f"Z.dep.{module}", kind="P", paper="x", statement=f"needs {module}")
    def _a(ctx):
        def prop(x):
            __import__(module)
            return True
        out = run_property(st.integers(0, 3), prop, ctx=ctx, max_examples=5)
        return Evidence(passed=out.passed, measured=None, tried=out.tried,
                        counterexample=out.counterexample)

    return reg


@pytest.mark.parametrize("module, pip", [("gudhi", "gudhi"), ("ot", "POT")])
def test_missing_dependency_is_exit_2_naming_the_package(capsys, base, monkeypatch, module, pip):
    """Old code: FAIL, exit 1 (the ModuleNotFoundError was a crashed hypothesis example)."""
    reg = _needs(module)
    monkeypatch.setitem(sys.modules, module, None)
    code, out, err = _main(capsys, ["--all", *base], reg, [])
    _refused(code, err, pip, f"pip install {pip}")
    assert len([ln for ln in err.splitlines() if "missing dependency" in ln]) == 1


def _requires_ogbench(writer: bool = True) -> ClaimRegistry:
    """A toy claim that declares ogbench (as every dual-backend claim does), one that only
    depends on it, one that needs nothing, and a registry writer that declares it."""
    from theorems.backends import on_backends, requires
    from theorems.store import RegistryPayload
    reg = ClaimRegistry()
    ran = []

    @reg.claim("Z.og.dual", kind="P", paper="x", statement="on both backends")
    @on_backends
    def _dual(ctx):
        ran.append(ctx.backend)
        return Evidence(passed=True, measured=None, tried="1")

    @reg.claim("Z.og.after", kind="P", paper="x", statement="reads Z.og.dual", depends=("Z.og.dual",))
    def _after(ctx):
        return Evidence(passed=True, measured=None, tried="1")

    @reg.claim("Z.og.none", kind="P", paper="x", statement="needs nothing")
    def _none(ctx):
        return Evidence(passed=True, measured=None, tried="1")

    if writer:
        @reg.registry_writer("z_og_writer")
        @requires("ogbench")
        def _w(ctx):
            ran.append("writer")
            return RegistryPayload(values={"x": 1})

    reg.ran = ran
    return reg


def test_missing_ogbench_is_exit_2_before_the_run(capsys, base, monkeypatch):
    """Old code: every claim on the paper's environment FAILed (the import raised inside the
    check, once per backend), exit 1, after the whole run."""
    reg = _requires_ogbench()
    monkeypatch.setitem(sys.modules, "ogbench", None)
    for argv in (["--all"], ["--only", "Z.og.dual"], ["--only", "Z.og.after"]):   # a dependent too
        code, out, err = _main(capsys, [*argv, *base], reg, [])
        _refused(code, err, "ogbench", "pip install ogbench==1.2.2")
    code, out, err = _main(capsys, ["--regenerate", "z_og_writer", *base], reg, [])
    _refused(code, err, "ogbench")
    code, out, err = _main(capsys, ["--regenerate", *base], reg, [])           # all writers
    _refused(code, err, "ogbench")
    assert reg.ran == [] and not any(Path(base[1]).glob("z_og_writer*"))
    reg = _requires_ogbench(writer=False)     # (a writer without a schema would be a registry error)
    code, out, err = _main(capsys, ["--only", "Z.og.none", *base], reg, [])    # needs nothing: runs
    assert code == 0, err


def test_required_modules_of_the_real_claims():
    """Every dual-backend claim and every writer of an OGBench registry declares ogbench;
    a claim that reads a dual one through ``depends`` needs it too; a pure property does not."""
    from theorems import load_claims
    reg = load_claims()
    for c in (reg.get(i) for i in reg.ids()):
        if getattr(c.func, "on_backends", False):
            assert "ogbench" in runner.required_modules([c], reg), c.id
    for name, w in reg.writers.items():
        if name.startswith("ogbench_") or name == "transfer_gates":
            assert "ogbench" in runner.required_modules([], reg, [w]), name
    for cid in ("T3.mechinv.live", "X.transfer.frozen", "X.operating_point"):
        assert "ogbench" in runner.required_modules([reg.get(cid)], reg), cid
    assert "ogbench" not in runner.required_modules([reg.get("T1.b.lipschitz")], reg)
    assert runner.required_modules([], reg)[:len(runner.RUN_DEPENDENCIES)] == runner.RUN_DEPENDENCIES


def test_missing_jsonschema_in_check_is_exit_2(capsys, base, monkeypatch):
    """Old code: an ImportError traceback out of store.check_all."""
    monkeypatch.setitem(sys.modules, "jsonschema", None)
    code, out, err = _main(capsys, ["--check", *base])
    _refused(code, err, "jsonschema", "pip install jsonschema")
    code, out, err = _main(capsys, ["--only", "Z.h.pass", *base])
    _refused(code, err, "jsonschema")
    code, out, err = _main(capsys, ["--list"])           # lists need no dependency
    assert code == 0


def test_a_dependency_missing_inside_a_check_names_the_pip_command(capsys, base, monkeypatch):
    reg = ClaimRegistry()

    @reg.claim("Z.dep.kneed", kind="E", paper="x", statement="needs kneed")
    def _a(ctx):
        import kneed  # noqa: F401
        return Evidence(passed=True, measured=None, tried="1")

    monkeypatch.setitem(sys.modules, "kneed", None)
    code, out, err = _main(capsys, ["--all", *base], reg, [])
    assert code == 2 and "pip install kneed" in err


@pytest.mark.parametrize("module, argv, pip", [
    ("gudhi", ["--quick", "--only", "T3.persistence.exact"], "gudhi"),
    ("jsonschema", ["--check"], "jsonschema"),
    ("numba", ["--quick", "--only", "T1.eta.range"], "numba==0.68.1"),
])
def test_missing_dependency_real_cli(tmp_path, module, argv, pip):
    """The real script and claims, with the import made to fail in a subprocess.
    Old code: T3.persistence.exact FAILed (exit 1); --check died with a traceback."""
    code = (f"import sys; sys.modules[{module!r}] = None; import verify; "
            f"sys.exit(verify.main({[*argv, '--cache-dir', str(tmp_path / 'cache')]!r}))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"pip install {pip}" in proc.stderr and "Traceback" not in proc.stderr


def test_check_needs_no_numba(tmp_path):
    """``--check`` reads registries only: it runs with numba unimportable (the compiled
    kernels import it on their first call, topogates.compiled), and exits 0."""
    code = ("import sys; sys.modules['numba'] = None; import verify; "
            f"sys.exit(verify.main(['--check', '--cache-dir', {str(tmp_path / 'cache')!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_every_refusal_is_one_harness_error_mapped_to_exit_2(monkeypatch, capsys):
    """issue 18: main parses and dispatches; a HarnessError anywhere below it is exit 2 with
    its lines, and main itself stays short (the actions are one function each)."""
    import inspect
    import verify as V

    def refuse(*a, **k):
        raise V.HarnessError("the last line", lines=("a first line",))
    monkeypatch.setattr(V, "_dispatch", refuse)
    assert V.main(["--check"]) == 2
    err = capsys.readouterr().err
    assert err.index("verify: a first line") < err.index("verify: the last line")
    assert len(inspect.getsource(V.main).splitlines()) <= 25
    for name in ("_do_list", "_do_check", "_do_regenerate", "_do_run", "_write_outputs", "_dispatch"):
        assert len(inspect.getsource(getattr(V, name)).splitlines()) <= 45, name


# --------------------------------------------------------------------------- streams, -q / -v, extras


def test_progress_goes_to_stderr_and_q_v_set_its_level(capsys, tmp_path, base):
    """The table and the summary are stdout, the same bytes at every level; progress is
    stderr through logging: a line per claim and the paths written by default, none with
    -q, debug lines as well with -v; -q with -v is refused."""
    argv = ["--only", "Z.h.pass", "--json", str(tmp_path / "r.json"), *base]
    outs = {}
    for flag in ([], ["-q"], ["-v"]):
        code, out, err = _main(capsys, [*flag, *argv])
        assert code == 0, err
        outs[tuple(flag)] = (out, err)
    assert outs[()][0] == outs[("-q",)][0] == outs[("-v",)][0]
    assert "Z.h.pass" in outs[()][0] and SUMMARY_HEAD.format(1, 0, 0, 0, 0, 0) in outs[()][0]
    default, quiet, loud = outs[()][1], outs[("-q",)][1], outs[("-v",)][1]
    assert "[1/1] Z.h.pass PASS" in default and f"results: {tmp_path / 'r.json'}" in default
    assert "debug:" not in default
    assert quiet == ""
    assert "[1/1] Z.h.pass PASS" in loud and "debug: audits.runner: Z.h.pass: start" in loud
    assert "debug: verify: context: mode all" in loud
    code, out, err = _main(capsys, ["-q", "-v", *argv])
    _refused(code, err, "-q", "-v")


def test_json_to_stdout_stays_pure_with_v(capsys, base):
    code, out, err = _main(capsys, ["-v", "--only", "Z.h.pass", "--json", *base])
    assert code == 0 and json.loads(out)["summary"]["verdicts"]["PASS"] == 1
    assert "debug:" in err and "[1/1] Z.h.pass PASS" in err


def test_logging_is_configured_once(capsys, base):
    import logging
    for _ in range(3):
        verify.main(["--list"], registry=toy_registry(), declared=_declared(toy_registry()))
    capsys.readouterr()
    handlers = [h for h in logging.getLogger().handlers if isinstance(h, verify._StderrHandler)]
    assert len(handlers) == 1


def test_scheduler_without_the_cluster_extra_is_exit_2_naming_the_package(capsys, base, monkeypatch):
    """dask / distributed are the optional extra 'cluster' (imported only for --scheduler):
    without them --scheduler local:2 is a refusal naming the package and the install command."""
    monkeypatch.setitem(sys.modules, "distributed", None)
    code, out, err = _main(capsys, ["--check", "--scheduler", "local:2", *base])
    _refused(code, err, "--scheduler local:2", "distributed", "pip install 'topogates[cluster]'")
    code, out, err = _main(capsys, ["--check", "--scheduler", "local", *base])   # local needs no dask
    assert code == 0, err


# ------------------------------------------------------------------ --full --dry-run (issue 17)
def test_full_protocol_size_and_projection_from_given_rates():
    """The protocol's stages come from the harness's own constants; projection divides each
    stage's env steps by its loop's rate; the navigate datasets are exact (episodes × steps)."""
    from audits import full_protocol as fp
    st_ = fp.stages()
    loops = {s.loop for s in st_}
    assert loops == {"gym oracle", "ogbench oracle", "diffdrive oracle", "gym planner", "ogbench planner"}
    nav = [s for s in st_ if s.name.startswith("discovery")]
    assert len(nav) == 3 and all(s.env_steps == 2 * 1000 * 1001 + 500 * 2001 for s in nav)
    rates = {k: 1000.0 for k in loops}
    p = fp.projection(rates, cores=2)
    assert p["env_steps"] == sum(s.env_steps for s in st_)
    assert abs(p["core_hours"] - p["env_steps"] / 1000.0 / 3600.0) < 1e-9
    assert abs(p["wall_hours_cluster"] * fp.CLUSTER_CORES - p["core_hours"]) < 1e-9
    text = fp.render(p)
    assert "total" in text and f"{p['env_steps']:,}" in text and "64-core cluster" in text


@pytest.mark.parametrize("argv,needle", [
    (["--dry-run", "--all"], "belongs to --full"), (["--full", "--dry-run", "--all"], "stands alone"),
    (["--full", "--all"], "--full stands alone; it cannot be combined with --all"),
    (["--mazes", "medium"], "--mazes selects what --full runs"),
    (["--full", "--dry-run", "--tasks", "1"], "--full --dry-run prints the whole protocol"),
    (["--full", "--tasks", "9"], "--tasks: unknown task 9; known: 1, 2, 3, 4, 5"),
    (["--full", "--tasks", "x"], "--tasks: 'x' is not a task number"),
    (["--full", "--mazes", "huge"], "--mazes: unknown maze 'huge'; known: medium, large, giant"),
    (["--full", "--mazes", ","], "--mazes: give at least one value"),
    (["--full", "--registry-dir", "registries"], "the committed registries; --full writes its own directory")])
def test_full_flags_are_checked_before_anything_runs(argv, needle):
    proc = subprocess.run([sys.executable, "verify.py", *argv], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr


def test_full_dry_run_prints_the_protocol_size():
    proc = subprocess.run([sys.executable, "verify.py", "--full", "--dry-run"], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "core-hours of env stepping" in proc.stdout and "pilot:" in proc.stderr
    assert "50,750" in proc.stdout      # episodes of the protocol (module docstring)
