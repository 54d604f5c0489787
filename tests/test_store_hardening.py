"""Registry store hardening (issue #13, items 3 and 5): provenance you can trust,
concurrent and interrupted writes, stored values re-derived.

Every test writes under ``tmp_path`` (never into the repository's registries/); the two
tests on the committed registries only read them.
"""
from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import pytest

import verify
from theorems import store
from theorems.claims import ClaimRegistry, Context

from conftest import TOY_VALUES_SCHEMA, toy_registry_dir  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENVELOPE = ROOT / "registries" / "schemas" / store.ENVELOPE_SCHEMA_NAME



def _toy_values(x: float = 0.5) -> dict:
    return {"x": x, "shares": [0.25, 0.75], "label": "toy"}


def _add_schema(regdir: Path, name: str, values_schema: dict = TOY_VALUES_SCHEMA) -> Path:
    p = regdir / "schemas" / f"{name}.schema.json"
    p.write_text(json.dumps(store.schema_template(name, values_schema), indent=1))
    return p


@pytest.fixture
def regdir(tmp_path) -> Path:
    return toy_registry_dir(tmp_path)


@pytest.fixture
def ctx(tmp_path, regdir) -> Context:
    return Context(seed=0, mode="quick", registry_dir=regdir, cache_dir=tmp_path / "cache",
                   quiet=True)


def _write(regdir: Path, name: str = "toy", values: dict | None = None) -> Path:
    prov = store.make_provenance(config={"n": 3}, seeds=[0], data_sha256=None)
    return store.write_registry(name, values or _toy_values(), prov, registry_dir=regdir)


def _check(regdir: Path, writers=None):
    return store.check_all(regdir, claims=[], writers=writers or {})


# --------------------------------------------------------------------------- A1 numerics


def test_provenance_records_the_numerics_in_force(regdir):
    from topogates.numerics import numerics_info
    info = numerics_info()
    prov = store.make_provenance(config={}, seeds=[])
    num = prov["numerics"]
    for key in ("mode", "env", "numpy_blas", "machine", "torch", "cpu_capability",
                "torch_blas", "torch_threads"):
        assert num.get(key) == info.get(key), key
    assert num["env"]["OMP_NUM_THREADS"] == info["env"]["OMP_NUM_THREADS"]
    # write_registry fills it in when the caller's provenance lacks it
    path = store.write_registry("toy", _toy_values(), {"config": {}, "seeds": [], "data_sha256": None},
                                registry_dir=regdir)
    doc = json.loads(path.read_text())
    assert doc["provenance"]["numerics"] == json.loads(json.dumps(num))
    assert not store.validate_document(doc, "toy", registry_dir=regdir)


# --------------------------------------------------------------------------- A2/A3 code hashes


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A throw-away project with two packages; store's code hashing pointed at it."""
    tag = uuid.uuid4().hex[:8]
    a, b = f"zzsha{tag}", f"zzshb{tag}"
    root = tmp_path / "proj"
    files = {
        f"{a}/__init__.py": f"from {a}.core import f\n",
        f"{a}/core.py": "import math\nfrom . import helpers\n\n\ndef f(x):\n"
                        "    return helpers.h(x) + math.pi\n",
        f"{a}/helpers.py": f"def h(x):\n    from {b}.deep import g   # import inside a function\n"
                           f"    return g(x)\n",
        f"{a}/unrelated.py": "VALUE = 1\n",
        f"{a}/infra.py": f"from {a} import unrelated\n",
        f"{a}/writer.py": textwrap.dedent(f"""\
            from {a}.core import f
            from {a} import infra
            from theorems.store import RegistryPayload


            def toy_writer(ctx):
                return RegistryPayload(values={{"x": f(1.0), "shares": [0.5], "label": "toy"}},
                                       config={{"n": 1}}, seeds=[0])
            """),
        f"{b}/__init__.py": "",
        f"{b}/deep.py": "from .leaf import LEAF\n\n\ndef g(x):\n    return x * LEAF\n",
        f"{b}/leaf.py": "LEAF = 2.0\n",
    }
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    monkeypatch.setattr(store, "CODE_ROOT", root)
    monkeypatch.setattr(store, "CODE_PACKAGES", (a, b))
    monkeypatch.setattr(store, "CODE_EXCLUDED", (*store.CODE_EXCLUDED, f"{a}/infra.py"))
    monkeypatch.syspath_prepend(str(root))
    mod = importlib.import_module(f"{a}.writer")
    reg = ClaimRegistry()
    reg.registry_writer("toy")(mod.toy_writer)
    yield {"root": root, "a": a, "b": b, "reg": reg, "writer": mod.toy_writer}
    for m in [m for m in sys.modules if m.startswith((a, b))]:
        del sys.modules[m]


def test_writer_code_sha256_is_the_closure_of_project_imports(project):
    a, b, root = project["a"], project["b"], project["root"]
    got = store.writer_code_sha256(project["writer"])
    want = [f"{a}/core.py", f"{a}/helpers.py", f"{a}/writer.py", f"{b}/deep.py", f"{b}/leaf.py"]
    assert sorted(got) == want   # not unrelated.py, not the excluded infra.py, no __init__.py
    for rel in want:
        assert got[rel] == store.file_sha256(root / rel)   # raw file bytes


def test_writer_code_sha256_of_a_real_writer():
    import theorems.t3_bottleneck as t3
    got = store.writer_code_sha256(t3.write_t3_elbow)
    for rel in ("theorems/t3_bottleneck.py", "topogates/persistence.py", "theorems/oracles.py",
                "theorems/properties.py"):
        assert got[rel] == store.file_sha256(ROOT / rel), rel
    for rel in ("theorems/claims.py", "theorems/store.py", "theorems/__init__.py",
                "theorems/rederive.py"):
        assert rel not in got


def test_check_names_a_stale_writer_as_a_warning(project, ctx, capsys):
    reg, a, b, root = project["reg"], project["a"], project["b"], project["root"]
    [(name, path, _)] = store.regenerate(None, ctx, registry=reg)
    prov = json.loads(path.read_text())["provenance"]
    assert prov["code_sha256"] == store.writer_code_sha256(project["writer"])
    rep = store.check_all(ctx.registry_dir, claims=[], writers=reg.writers)
    assert rep.ok and not [w for w in rep.warnings if "stale: writer" in w]
    assert store.stale_registries(ctx.registry_dir, reg.writers) == []

    (root / b / "leaf.py").write_text("LEAF = 3.0\n")
    rep = store.check_all(ctx.registry_dir, claims=[], writers=reg.writers)
    assert rep.ok                     # stale is a warning: verify's exit code is unchanged
    want = (f"toy.json: stale: writer {a}.writer.toy_writer depends on {b}/leaf.py, changed "
            f"since the registry was frozen; regenerate with python verify.py --regenerate toy")
    assert any(want in w for w in rep.warnings), rep.warnings
    [stale] = store.stale_registries(ctx.registry_dir, reg.writers)
    assert stale.name == "toy" and stale.changed == (f"{b}/leaf.py",)
    code = verify.main(["--check", "--registry-dir", str(ctx.registry_dir)], registry=reg, declared=[])
    assert code == 0 and want in capsys.readouterr().err

    store.regenerate(["toy"], ctx, registry=reg)       # regenerating clears it
    assert store.stale_registries(ctx.registry_dir, reg.writers) == []


def test_a_registry_without_code_hashes_predates_code_hashing(project, ctx):
    _write(ctx.registry_dir)                             # no writer involved: no code_sha256
    rep = store.check_all(ctx.registry_dir, claims=[], writers=project["reg"].writers)
    assert rep.ok and any("toy.json" in w and "predates code hashing" in w for w in rep.warnings)
    [stale] = store.stale_registries(ctx.registry_dir, project["reg"].writers)
    assert stale.predates


# --------------------------------------------------------------------------- A4 schemas


def test_manifest_covers_schemas_and_check_reports_an_edited_schema(regdir):
    _write(regdir)
    manifest = store.read_manifest(regdir)
    for rel in ("toy.json", "schemas/toy.schema.json", f"schemas/{store.ENVELOPE_SCHEMA_NAME}"):
        assert manifest[rel] == store.file_sha256(regdir / rel), rel
    assert _check(regdir).ok
    spath = regdir / "schemas" / "toy.schema.json"
    schema = json.loads(spath.read_text())
    schema["properties"]["values"]["properties"]["x"] = {}         # loosened: anything goes
    spath.write_text(json.dumps(schema, indent=1))
    rep = _check(regdir)
    assert not rep.ok
    assert any("schemas/toy.schema.json" in str(e) and store.MANIFEST_NAME in str(e)
               for e in rep.errors), [str(e) for e in rep.errors]
    with pytest.raises(store.RegistryError, match="toy.schema.json"):
        store.read_registry("toy", registry_dir=regdir)
    _write(regdir)                                # a write refreshes the schema's entry
    assert _check(regdir).ok
    assert store.read_manifest(regdir)["schemas/toy.schema.json"] == store.file_sha256(spath)


def test_a_manifest_that_predates_schema_hashing_is_a_warning(regdir):
    _write(regdir)
    mpath = regdir / store.MANIFEST_NAME
    mpath.write_text("".join(line + "\n" for line in mpath.read_text().splitlines()
                             if "schemas/" not in line))
    rep = _check(regdir)
    assert rep.ok and any("predates schema hashing" in w for w in rep.warnings)


# --------------------------------------------------------------------------- B5 concurrency

_CHILD = r"""
import sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from theorems import store
regdir, me, other, n, sync, rendezvous = (Path(sys.argv[2]), sys.argv[3], sys.argv[4],
                                          int(sys.argv[5]), Path(sys.argv[6]), sys.argv[7] == "1")
real, step = store._atomic_write, [0]

def wait_for(p, timeout):
    end = time.monotonic() + timeout
    while not p.exists() and time.monotonic() < end:
        time.sleep(0.002)

def atomic_write(path, data):
    # both processes reach the manifest write of step i together (unless one of them
    # waits for the manifest lock: then the other goes on after a short timeout)
    if rendezvous and Path(path).name == store.MANIFEST_NAME:
        (sync / f"{me}.{step[0]}").touch()
        wait_for(sync / f"{other}.{step[0]}", 0.25)
    return real(path, data)

store._atomic_write = atomic_write
prov = store.make_provenance(config={"n": 1}, seeds=[0])
(sync / f"ready.{me}").touch()
wait_for(sync / f"ready.{other}", 120)
for i in range(n):
    step[0] = i
    store.write_registry(me, {"x": float(i), "shares": [0.5], "label": me}, prov,
                         registry_dir=regdir)
"""


@pytest.mark.parametrize("rendezvous,n", [(True, 6), (False, 15)], ids=["rendezvous", "free"])
def test_concurrent_writes_of_different_registries_keep_both_manifest_entries(regdir, tmp_path,
                                                                              rendezvous, n):
    for name in ("a", "b"):
        _add_schema(regdir, name)
    sync = tmp_path / f"sync-{rendezvous}"
    sync.mkdir()
    procs = [subprocess.Popen([sys.executable, "-c", _CHILD, str(ROOT), str(regdir), me, other,
                               str(n), str(sync), "1" if rendezvous else "0"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for me, other in (("a", "b"), ("b", "a"))]
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    manifest = store.read_manifest(regdir)
    for name in ("a", "b"):
        assert json.loads((regdir / f"{name}.json").read_text())["values"]["x"] == n - 1
        assert manifest.get(f"{name}.json") == store.file_sha256(regdir / f"{name}.json"), name
    assert _check(regdir).ok


# --------------------------------------------------------------------------- B6 interrupted writes


def _kill_manifest_update(monkeypatch, exc=KeyboardInterrupt):
    def killed(*a, **k):
        raise exc("killed between the registry write and the manifest write")
    monkeypatch.setattr(store, "_update_manifest", killed)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, SystemExit])
def test_interrupted_write_is_explained_by_check_and_repaired_by_the_next_write(
        regdir, monkeypatch, capsys, exc):
    _add_schema(regdir, "other")
    _write(regdir)
    old_entry = store.read_manifest(regdir)["toy.json"]
    with monkeypatch.context() as m:
        _kill_manifest_update(m, exc)
        with pytest.raises(exc):
            _write(regdir, values=_toy_values(0.75))
    path = regdir / "toy.json"
    assert json.loads(path.read_text())["values"]["x"] == 0.75       # new registry ...
    assert store.read_manifest(regdir)["toy.json"] == old_entry      # ... old manifest
    want = ("interrupted regeneration of toy: the registry was written but the manifest was "
            "not updated; run python verify.py --regenerate toy")
    rep = _check(regdir)
    assert not rep.ok and any(want in str(e) for e in rep.errors), [str(e) for e in rep.errors]
    assert not any("does not match" in str(e) for e in rep.errors)   # one clear explanation
    code = verify.main(["--check", "--registry-dir", str(regdir)], registry=ClaimRegistry(),
                       declared=[])
    assert code == 2 and want in capsys.readouterr().err
    with pytest.raises(store.RegistryError, match="interrupted regeneration of toy"):
        store.read_registry("toy", registry_dir=regdir)
    # the next write (of any registry) completes the interrupted one
    _write(regdir, "other")
    assert _check(regdir).ok
    assert store.read_manifest(regdir)["toy.json"] == store.file_sha256(path)
    assert store.read_registry("toy", registry_dir=regdir).values["x"] == 0.75


def test_interrupted_write_of_the_same_registry_is_repaired_by_rewriting_it(regdir, monkeypatch):
    _write(regdir)
    with monkeypatch.context() as m:
        _kill_manifest_update(m)
        with pytest.raises(KeyboardInterrupt):
            _write(regdir, values=_toy_values(0.75))
    assert not _check(regdir).ok
    _write(regdir, values=_toy_values(0.875))
    rep = _check(regdir)
    assert rep.ok and not [w for w in rep.warnings if "interrupted regeneration" in w]
    assert store.read_registry("toy", registry_dir=regdir).values["x"] == 0.875


_KILLED_CHILD = r"""
import os, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from theorems import store
def killed(*a, **k):
    os._exit(137)            # like SIGKILL: no finally blocks, no cleanup
store._update_manifest = killed
prov = store.make_provenance(config={"n": 3}, seeds=[0])
store.write_registry("toy", {"x": 0.75, "shares": [0.5], "label": "toy"}, prov,
                     registry_dir=Path(sys.argv[2]))
"""


def test_a_killed_process_leaves_a_state_check_explains(regdir):
    _write(regdir)
    p = subprocess.run([sys.executable, "-c", _KILLED_CHILD, str(ROOT), str(regdir)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 137, p.stderr
    rep = _check(regdir)
    assert any("interrupted regeneration of toy" in str(e) for e in rep.errors)
    _write(regdir, values=_toy_values(0.875))    # the lock was released by the kernel
    assert _check(regdir).ok


def test_a_kill_before_the_registry_write_changes_nothing(regdir, monkeypatch):
    _write(regdir)
    before = (regdir / "toy.json").read_bytes()
    real = store._atomic_write

    def killed(path, data):
        if Path(path) == regdir / "toy.json":      # not the journal .pending/toy.json
            raise KeyboardInterrupt
        return real(path, data)

    with monkeypatch.context() as m:
        m.setattr(store, "_atomic_write", killed)
        with pytest.raises(KeyboardInterrupt):
            _write(regdir, values=_toy_values(0.75))
    assert (regdir / "toy.json").read_bytes() == before
    rep = _check(regdir)
    assert rep.ok and any("interrupted regeneration of toy" in w and "before the registry "
                          "was written" in w for w in rep.warnings), rep.warnings
    _write(regdir)
    assert not [w for w in _check(regdir).warnings if "interrupted regeneration" in w]


# --------------------------------------------------------------------------- B7 stray temp files


def test_stray_tmp_files_are_ignored_cleaned_up_and_gitignored(regdir):
    _write(regdir)
    (regdir / "data").mkdir()
    strays = [regdir / ".toy.json.k3j2h1.tmp", regdir / f".{store.MANIFEST_NAME}.a8d7f6.tmp",
              regdir / "schemas" / ".toy.schema.json.zz9.tmp", regdir / "data" / ".e.npy.q1.tmp"]
    for s in strays:
        s.write_bytes(b"half a file")
    assert not [r for r in store._covered_files(regdir) if r.endswith(".tmp")]
    assert _check(regdir).ok
    _write(regdir)
    assert [s for s in strays if s.exists()] == []


def test_registry_write_machinery_is_gitignored():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("git is unavailable")
    paths = ["registries/.t3_elbow.json.k3j2h1.tmp", "registries/schemas/.x.schema.json.a1.tmp",
             "registries/.MANIFEST.lock", "registries/.pending/t3_elbow.json"]
    for p in paths:
        r = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", "--no-index", p])
        assert r.returncode == 0, f"{p} is not gitignored"
    r = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", "--no-index",
                        "registries/t3_elbow.json"])
    assert r.returncode == 1           # the registries themselves are not


# --------------------------------------------------------------------------- C stored values


PIN_SCHEMA = {"type": "object", "required": ["elbow_counterexample"],
              "properties": {"elbow_counterexample": {"type": "object"}}}


def test_recompute_and_compare_names_the_json_path_of_an_edited_value(ctx):
    _add_schema(ctx.registry_dir, "pins", PIN_SCHEMA)
    reg = ClaimRegistry()

    @reg.registry_writer("pins")
    def pins_writer(ctx):
        return store.RegistryPayload(values={"elbow_counterexample": {"tau": 0.25,
                                                                      "false": [0.1, 0.2]}},
                                     config={"n": 1}, seeds=[0])

    store.regenerate(None, ctx, registry=reg)
    assert store.recompute_and_compare("pins", ctx, registry=reg).ok
    # the attack: edit a stored value and refresh its manifest line by hand
    path = ctx.registry_dir / "pins.json"
    doc = json.loads(path.read_text())
    doc["values"]["elbow_counterexample"]["tau"] = 0.5
    path.write_text(store.canonical_dumps(doc))
    mpath = ctx.registry_dir / store.MANIFEST_NAME
    mpath.write_text("".join(f"{store.file_sha256(path) if rel == 'pins.json' else h}  {rel}\n"
                             for rel, h in sorted(store.read_manifest(ctx.registry_dir).items())))
    assert store.check_all(ctx.registry_dir, claims=[], writers={}).ok   # bytes are "blessed"
    diff = store.recompute_and_compare("pins", ctx, registry=reg)
    assert not diff.ok and diff.n_differ == 1
    assert [m.path for m in diff.mismatches] == ["$.values.elbow_counterexample.tau"]
    assert "$.values.elbow_counterexample.tau" in diff.summary()
    cmp = store.check_against_registry("pins", ctx, registry=reg)
    assert "$.values.elbow_counterexample.tau" in cmp.diff.summary()
    # compare() itself keeps its paths relative to what it was given
    assert store.compare({"a": 1}, {"a": 2}).mismatches[0].path == "$.a"
    assert store.compare({"a": 1}, {"a": 2}, root="$.values").mismatches[0].path == "$.values.a"


# --------------------------------------------------------------------------- the committed registries


def test_committed_registries_are_not_stale():
    from theorems import load_claims
    writers = load_claims().writers
    stale = store.stale_registries(store.DEFAULT_REGISTRY_DIR, writers)
    assert not stale, "\n".join(s.message for s in stale)


def test_committed_registries_come_from_a_clean_commit_in_history():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("git is unavailable")
    bad = []
    for path in sorted(store.DEFAULT_REGISTRY_DIR.glob("*.json")):
        prov = json.loads(path.read_text())["provenance"]
        commit = prov.get("git_commit")
        if prov.get("git_dirty") is not False:
            bad.append(f"{path.name}: git_dirty is {prov.get('git_dirty')!r}")
        if not commit:
            bad.append(f"{path.name}: no git_commit")
            continue
        r = subprocess.run(["git", "-C", str(ROOT), "merge-base", "--is-ancestor", commit, "HEAD"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            bad.append(f"{path.name}: git_commit {commit[:10]} is not an ancestor of HEAD")
    assert not bad, "\n".join(bad)


# --------------------------------------------------------------------------- validation memo (issue 17)
def test_validation_is_remembered_by_content_and_a_changed_byte_is_validated_again(regdir, tmp_path,
                                                                                   monkeypatch):
    """A registry that passed validation is remembered in process and, with
    TOPOGATES_VALIDATION_CACHE set (verify.py's claim runs), on disk; the key is the content
    (both schemas, the document, the jsonschema version), so an edited document or schema is
    validated again and its errors are reported; failures are never remembered."""
    path = _write(regdir)
    monkeypatch.setenv(store.VALIDATION_CACHE_VAR, str(tmp_path / "validated"))
    store._VALIDATED.clear()
    assert store.read_registry("toy", registry_dir=regdir).values["x"] == 0.5
    assert len(list((tmp_path / "validated").rglob("*"))) == 2          # one shard dir, one pass file
    calls = []
    real = store._validate_document
    monkeypatch.setattr(store, "_validate_document", lambda *a: calls.append(a) or real(*a))
    store._VALIDATED.clear()                                            # a new process: disk only
    store.read_registry("toy", registry_dir=regdir)
    assert calls == []
    doc = json.loads(path.read_text())
    doc["values"]["x"] = "not a number"
    errs = store.validate_document(doc, "toy", registry_dir=regdir, path=path)
    assert errs and len(calls) == 1 and "$.values.x" in str(errs[0])
    assert store.validate_document(doc, "toy", registry_dir=regdir, path=path) and len(calls) == 1  # in-process
    store._VALIDATED.clear()
    assert store.validate_document(doc, "toy", registry_dir=regdir, path=path) and len(calls) == 2  # not on disk
    schema = regdir / "schemas" / "toy.schema.json"
    schema.write_text(schema.read_text().replace('"x"', '"x_renamed"', 1))
    store._VALIDATED.clear()
    store.validate_document(json.loads(path.read_text()), "toy", registry_dir=regdir, path=path)
    assert len(calls) == 3                                              # an edited schema: validated again
