"""Registry I/O: frozen JSON results, schemas, manifest, provenance, diffs, data cache.

Layout (``registry_dir`` defaults to ``<repo>/registries``)::

    registries/
      <name>.json                 one experiment: the envelope below
      schemas/_envelope.schema.json   common envelope (JSON Schema 2020-12)
      schemas/<name>.schema.json  full-document schema of registry <name> (hand-written)
      data/...                    optional committed data files (hashed in the manifest)
      MANIFEST.sha256             "<sha256>  <path relative to registries/>", sorted, for
                                  every registry, data file and schema (schemas/*.json)
                                  (``cd registries && sha256sum -c MANIFEST.sha256`` works)
      .MANIFEST.lock              flock'ed around every write (gitignored)
      .pending/<name>.json        write journal, present only while a write is in flight
                                  or after one was killed (gitignored)

Envelope::

    {"name": <stem>, "schema_version": int,
     "provenance": {"git_commit", "git_dirty", "python", "platform",
                    "packages": {dist: version}, "config", "seeds", "data_sha256",
                    "numerics": {...},                  # topogates.numerics.numerics_info()
                    "code_sha256": {"topogates/carrier.py": sha256, ...}},  # writer's code
     "values": {...},
     "tolerances": {"<path in values>": {"atol": a, "rtol": r}, ...}}

``numerics`` and ``code_sha256`` are optional in the envelope schema (registries frozen
before they existed still validate; ``check_all`` warns that they predate code hashing).

Serialisation is canonical (sorted keys, indent=1, ASCII, floats by repr, no NaN,
trailing newline) and carries no timestamp: two regenerations at the same commit
and config give identical bytes. Writes are atomic (temp file in the same directory
+ ``os.replace``) and validate before touching anything. The manifest keeps the
recorded hash of every *other* file as it was (a hand edit of another registry is
never blessed by an unrelated regeneration; the one exception is the completion of an
interrupted write, below).

Provenance of the code (``provenance.code_sha256``, :func:`writer_code_sha256`): sha256 of
the raw bytes (no newline normalisation: a CRLF checkout hashes differently and so reads
as stale, which errs on the safe side) of the writer function's module and of every module
of the project packages (:data:`CODE_PACKAGES`: ``topogates``, ``theorems``) it imports,
transitively. Imports are found statically (``ast``): every ``import`` / ``from ... import``
statement anywhere in a module, including inside functions and ``if TYPE_CHECKING:``
blocks; relative imports are resolved; ``from pkg import name`` counts ``pkg/name.py`` when
that is a submodule, else ``pkg/__init__.py``. A package ``__init__.py`` counts only when it
is imported by name (``import topogates``, ``from topogates import build_carrier``), not as
the side effect of importing one of its submodules (``from topogates.persistence import
kneedle_elbow``): ``topogates/__init__.py`` only re-exports (and pins the numerics, which
``provenance.numerics`` records). Dynamic imports (``importlib.import_module``) are not
seen. Excluded (:data:`CODE_EXCLUDED`; neither hashed nor followed) are the harness modules
that compute no registry value: ``theorems/__init__.py`` (lazy claim loading),
``theorems/claims.py`` (claim registry, Context, verdicts), ``theorems/store.py`` (this
file) and ``theorems/rederive.py`` (the claims' frozen-vs-recomputed comparison helpers:
imported by most theorem modules, called only from claims, never by a writer; counting it
would mark every registry stale on an edit of a diff message), and ``topogates/stages.py``
(the per-stage timers: wall time only, no value). Nothing else is excluded:
``theorems/properties.py`` runs the counterexample searches whose results registries pin
(t3_elbow), ``theorems/oracles.py`` and ``theorems/strategies.py`` compute or generate
inputs, ``topogates/numerics.py`` decides the kernels. Caveat: ``theorems/claims.py`` holds
``Context``'s seed derivation, which writers use; an edit there is not reported as
staleness. ``check_all`` warns (never errs) about a registry whose writer's closure changed
since it was frozen, or that has no ``code_sha256`` (:func:`stale_registries`).

Schemas are hashed in the manifest too: a write refreshes the entries of the two schemas
it validated against, ``check_all`` (and ``read_registry``) err on a schema edited since,
and a manifest without any ``schemas/`` entry (written before schema hashing) is a warning.

Concurrent and interrupted writes. Every write (registry or data file) takes an exclusive
``fcntl.flock`` on ``registries/.MANIFEST.lock`` for its whole read-modify-write of the
manifest, so two regenerations of different registries never lose each other's entry.
Under the lock a write (1) removes stray ``.*.tmp`` files of killed atomic writes, (2)
records a journal ``.pending/<name>.json`` with the sha256 of every file it is about to
write or bless, (3) writes the file(s), (4) rewrites the manifest, (5) removes the journal.
A process killed between (3) and (4) leaves a journal whose hash matches the new file:
``check_all`` / ``read_registry`` explain the state ("interrupted regeneration of X ...")
and the next write of any registry completes it (blesses exactly the journaled bytes, and
only while the file still has them). Readers (``check_all``, ``read_registry``) take the
lock shared, so they never see a write half done.

Tolerance keys are paths inside ``values`` ("descent.median", "shares[2]") or patterns
over such paths: ``[*]`` any list index, ``*`` one key ("per_seed.*.median"), ``**``
anything, a lone ``"*"`` every value. An exact path beats any pattern, the longest
matching pattern wins, and a value with no tolerance must match exactly.
"""
from __future__ import annotations

import ast
import contextlib
import dataclasses
import hashlib
import importlib.metadata
import io
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

try:  # POSIX; elsewhere writes are not locked against each other
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

from theorems.claims import REGISTRY, REPO_ROOT, ClaimDeclarationError, ClaimRegistry

__all__ = [
    "RegistryError", "UnknownWriterError", "RegistryDoc", "RegistryPayload", "RegistryWriter",
    "Diff", "Mismatch", "CheckReport", "CachedData", "RegistryComparison",
    "DEFAULT_REGISTRY_DIR", "MANIFEST_NAME", "ENVELOPE_SCHEMA_NAME", "PROVENANCE_PACKAGES",
    "canonical_dumps", "file_sha256", "bytes_sha256", "arrays_sha256", "config_hash",
    "make_provenance", "write_registry", "read_registry", "write_data_file",
    "read_manifest", "validate_document", "compare", "check_all",
    "registry_writer", "regenerate", "recompute", "check_against_registry", "cached_arrays",
    "schema_template", "recompute_and_compare", "writer_code_sha256", "module_dependencies",
    "stale_registries", "StaleRegistry", "numerics_provenance",
    "LOCK_NAME", "PENDING_DIR", "CODE_ROOT", "CODE_PACKAGES", "CODE_EXCLUDED",
    "to_registry_json", "git_state", "make_writer_decorator",
    "BlobCache", "checkpoint_cache", "copy_schemas", "generation_lock",
]

DEFAULT_REGISTRY_DIR = REPO_ROOT / "registries"
MANIFEST_NAME = "MANIFEST.sha256"
ENVELOPE_SCHEMA_NAME = "_envelope.schema.json"
PROVENANCE_PACKAGES = ("numpy", "scipy", "networkx", "gudhi", "POT", "kneed", "pandas",
                       "torch", "mujoco", "gymnasium-robotics", "jsonschema", "hypothesis",
                       "topogates")
LOCK_NAME = ".MANIFEST.lock"
PENDING_DIR = ".pending"
#: code hashing (see the module docstring): file paths are relative to CODE_ROOT
CODE_ROOT = REPO_ROOT
CODE_PACKAGES: tuple[str, ...] = ("topogates", "theorems")
CODE_EXCLUDED: tuple[str, ...] = ("theorems/__init__.py", "theorems/claims.py", "theorems/store.py",
                                   "theorems/rederive.py", "topogates/stages.py")


def _display(path: Path) -> str:
    path = Path(path)
    for base in (Path.cwd(), REPO_ROOT):
        try:
            return str(path.resolve().relative_to(base.resolve()))
        except ValueError:
            pass
    return str(path)


class RegistryError(Exception):
    """A registry (or manifest, schema, cache file) is missing or invalid.

    path:      the offending file
    json_path: JSONPath of the offending field ("$.values.shares[2]"), "$" for a
               document that does not parse, None for whole-file problems
    message:   what is wrong and, where useful, the command that fixes it
    """

    def __init__(self, path: Path | str, json_path: str | None, message: str) -> None:
        self.path = Path(path)
        self.json_path = json_path
        self.message = message
        super().__init__(str(self))

    def __str__(self) -> str:
        where = _display(self.path)
        return f"{where}: {self.json_path}: {self.message}" if self.json_path else \
            f"{where}: {self.message}"

    def __reduce__(self):  # picklable across worker processes
        return (RegistryError, (self.path, self.json_path, self.message))


# --------------------------------------------------------------------------- hashing


def canonical_dumps(doc: Any) -> str:
    """Canonical JSON text: sorted keys, indent=1, ASCII, repr floats, newline."""
    return json.dumps(doc, sort_keys=True, indent=1, ensure_ascii=True, allow_nan=False,
                      separators=(",", ": ")) + "\n"


def bytes_sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: Path | str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def arrays_sha256(arrays: Mapping[str, Any]) -> str:
    """Content hash of named arrays (name, dtype, shape, bytes); independent of the
    container format (``np.savez`` files embed timestamps, their bytes are not stable)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[name]))
        if a.dtype == object:
            raise TypeError(f"array {name!r} has dtype object; cannot hash/cache it")
        h.update(json.dumps([name, a.dtype.str, list(a.shape)]).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def config_hash(config: Any) -> str:
    return bytes_sha256(canonical_dumps(to_registry_json(config, Path("<config>"))).encode())


def to_registry_json(x: Any, file: Path, path: str = "$") -> Any:
    """Strict JSON conversion for registry content (errors carry the JSON path)."""
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if not math.isfinite(f):
            raise RegistryError(file, path, f"non-finite float {f!r} (JSON has no NaN/inf; "
                                            f"store null or a string)")
        return f
    if isinstance(x, np.ndarray):
        return to_registry_json(x.tolist(), file, path)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        x = {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        out = {}
        for k, v in x.items():
            if not isinstance(k, str):
                raise RegistryError(file, path, f"key {k!r} is not a string")
            out[k] = to_registry_json(v, file, f"{path}.{k}")
        return out
    if isinstance(x, (list, tuple)):
        return [to_registry_json(v, file, f"{path}[{i}]") for i, v in enumerate(x)]
    raise RegistryError(file, path, f"value of type {type(x).__name__} is not JSON")


# --------------------------------------------------------------------------- provenance


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), *args], capture_output=True,
                             text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


def git_state() -> tuple[str | None, bool | None]:
    head = _git("rev-parse", "--verify", "-q", "HEAD")
    commit = head.strip() if head and head.strip() else None
    status = _git("status", "--porcelain", "--untracked-files=all", "--", ".",
                  ":(exclude)registries", ":(exclude).cache", ":(exclude).hypothesis")
    dirty = None if status is None else bool(status.strip())
    return commit, dirty


def _package_versions(names: Iterable[str] = PROVENANCE_PACKAGES) -> dict[str, str | None]:
    out = {}
    for n in names:
        try:
            out[n] = importlib.metadata.version(n)
        except importlib.metadata.PackageNotFoundError:
            out[n] = None
    return out


#: fields of numerics_info() left out of provenance: they describe what earlier code of
#: the same process did (a training function switches deterministic algorithms on), not
#: the machine, so they would make a registry's bytes depend on the order of regeneration
_NUMERICS_PROCESS_STATE = ("deterministic",)


def numerics_provenance() -> dict:
    """``topogates.numerics.numerics_info()`` (mode, pinned environment, CPU capability,
    torch and numpy BLAS, thread count, machine) minus process-history fields. Same
    machine and environment -> same dict; another CPU family or BLAS -> another dict."""
    from topogates.numerics import numerics_info
    info = dict(numerics_info())
    for k in _NUMERICS_PROCESS_STATE:
        info.pop(k, None)
    return info


_AUTO_PROVENANCE = ("git_commit", "git_dirty", "python", "platform", "packages", "numerics")


def make_provenance(config: Mapping[str, Any] | None = None, seeds: Any = (),
                    data_sha256: Any = None, *, code_sha256: Mapping[str, str] | None = None,
                    **extra: Any) -> dict:
    """Provenance block: git commit/dirty (registries/ and .cache/ excluded from the
    dirty check, since regeneration writes there), Python, platform, package versions,
    the numerics in force (:func:`numerics_provenance`), plus the experiment's config,
    seeds and data hash, and (from ``regenerate``) the writer's ``code_sha256``
    (:func:`writer_code_sha256`). No timestamp."""
    commit, dirty = git_state()
    out = {
        "git_commit": commit, "git_dirty": dirty,
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "platform": platform.platform(),
        "packages": _package_versions(),
        "numerics": numerics_provenance(),
        "config": dict(config or {}),
        "seeds": list(seeds) if not isinstance(seeds, Mapping) else dict(seeds),
        "data_sha256": data_sha256,
        **extra,
    }
    if code_sha256 is not None:
        out["code_sha256"] = dict(code_sha256)
    return out


# --------------------------------------------------------------------------- code hashes


def _rel_key(path: Path, root: Path) -> str:
    try:
        return path.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return str(path)


def _project_module_file(modname: str, root: Path, packages: Iterable[str]) -> Path | None:
    """File of project module ``modname`` (``a.b`` -> root/a/b.py or root/a/b/__init__.py)."""
    parts = modname.split(".")
    if not modname or parts[0] not in tuple(packages) or not all(parts):
        return None
    base = Path(root).joinpath(*parts)
    for cand in (base.parent / f"{parts[-1]}.py", base / "__init__.py"):
        if cand.is_file():
            return cand
    return None


#: parsed import sets, keyed by (file, its bytes' digest, module name, root, packages): every
#: writer's code hash walks the same modules, and parsing them is most of the cost (issue #17);
#: a file whose bytes change gets a new key
_IMPORTS_MEMO: dict = {}


def _imported_modules(path: Path, modname: str, root: Path, packages: tuple[str, ...]) -> set[str]:
    """Project modules named by the import statements of ``path`` (module ``modname``)."""
    raw = Path(path).read_bytes()
    key = (str(path), hashlib.sha256(raw).digest(), modname, str(root), tuple(packages))
    hit = _IMPORTS_MEMO.get(key)
    if hit is None:
        hit = _IMPORTS_MEMO[key] = frozenset(_parse_imports(raw, path, modname, root, packages))
    return set(hit)


def _parse_imports(raw: bytes, path: Path, modname: str, root: Path, packages: tuple[str, ...]) -> set[str]:
    try:
        tree = ast.parse(raw, filename=str(path))
    except (SyntaxError, ValueError):
        return set()  # still hashed; a module that does not parse has no imports to follow
    is_pkg = Path(path).name == "__init__.py"
    here = modname.split(".") if is_pkg else modname.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 > len(here):
                    continue
                pkg = here[: len(here) - (node.level - 1)]
                base = ".".join(pkg + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for a in node.names:
                sub = f"{base}.{a.name}" if base else a.name
                if a.name != "*" and _project_module_file(sub, root, packages) is not None:
                    out.add(sub)
                elif base:
                    out.add(base)
    return {m for m in out if _project_module_file(m, root, packages) is not None}


def module_dependencies(modname: str, *, path: Path | str | None = None) -> list[Path]:
    """Files of ``modname`` and of the project modules it imports, transitively (see the
    module docstring for the rules and :data:`CODE_EXCLUDED`). ``path`` locates a module
    outside the project packages (a test's writer)."""
    root, packages = Path(CODE_ROOT), tuple(CODE_PACKAGES)
    excluded = set(CODE_EXCLUDED)
    start = Path(path) if path is not None else _project_module_file(modname, root, packages)
    if start is None:
        mod = sys.modules.get(modname)
        f = getattr(mod, "__file__", None)
        start = Path(f) if f and str(f).endswith(".py") else None
    if start is None or not start.is_file():
        return []
    seen: dict[Path, None] = {}
    todo = [(modname, start)]
    while todo:
        name, file = todo.pop()
        if file in seen or _rel_key(file, root) in excluded:
            continue
        seen[file] = None
        for dep in sorted(_imported_modules(file, name, root, packages)):
            f = _project_module_file(dep, root, packages)
            if f is not None and f not in seen:
                todo.append((dep, f))
    return sorted(seen, key=lambda p: _rel_key(p, root))


def writer_code_sha256(func: Callable) -> dict[str, str]:
    """``{"topogates/carrier.py": sha256 of its raw bytes, ...}`` for a registry writer:
    its module plus the project modules it imports, transitively (module docstring)."""
    modname = getattr(func, "__module__", None) or ""
    path = None
    if _project_module_file(modname, Path(CODE_ROOT), CODE_PACKAGES) is None:
        try:
            import inspect
            src = inspect.getsourcefile(func)
            path = Path(src) if src else None
        except TypeError:
            path = None
        if path is None:
            return {}
    root = Path(CODE_ROOT)
    return {_rel_key(f, root): file_sha256(f) for f in module_dependencies(modname, path=path)}


# --------------------------------------------------------------------------- schemas


def _schemas_dir(registry_dir: Path) -> Path:
    return Path(registry_dir) / "schemas"


def _load_json(path: Path) -> Any:
    """Parse JSON; truncated/invalid text or duplicate keys -> RegistryError(path, "$")."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RegistryError(path, None, "file is missing") from None
    except UnicodeDecodeError as exc:
        raise RegistryError(path, "$", f"not UTF-8: {exc}") from None

    def no_dupes(pairs):
        keys = [k for k, _ in pairs]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise ValueError(f"duplicate key(s) {dup}")
        return dict(pairs)

    def no_nan(token):
        raise ValueError(f"non-standard JSON constant {token}")

    try:
        return json.loads(text, object_pairs_hook=no_dupes, parse_constant=no_nan)
    except json.JSONDecodeError as exc:
        raise RegistryError(path, "$", f"invalid JSON at line {exc.lineno} column "
                                       f"{exc.colno}: {exc.msg} (truncated or hand-edited?)") from None
    except ValueError as exc:
        raise RegistryError(path, "$", f"invalid JSON: {exc}") from None


#: checked schema validators by (path, schema bytes' digest), and the error lists of validated
#: documents by (name, path, both schemas' digests, the document's canonical digest): a
#: registry is read by several claims of one run, and validation is a pure function of the
#: schema and the document (issue #17). Only in-process; a changed byte is a new key.
_VALIDATORS: dict = {}
_VALIDATED: dict = {}


def _schema_validator(schema_path: Path):
    try:
        key = (str(schema_path), hashlib.sha256(Path(schema_path).read_bytes()).digest())
    except OSError:
        key = None
    if key is not None and key in _VALIDATORS:
        return _VALIDATORS[key]
    v = _check_schema(schema_path)
    if key is not None:
        _VALIDATORS[key] = v
    return v


def _check_schema(schema_path: Path):
    from jsonschema import Draft202012Validator
    from jsonschema.exceptions import SchemaError
    schema = _load_json(schema_path)
    try:
        Draft202012Validator.check_schema(schema)
    except SchemaError as exc:
        jp = "$" + "".join(f"[{p!r}]" if isinstance(p, int) else f".{p}"
                           for p in exc.absolute_path)
        raise RegistryError(schema_path, jp, f"invalid JSON Schema: {exc.message}") from None
    return Draft202012Validator(schema)


def validate_document(doc: Any, name: str, *, registry_dir: Path | None = None,
                      path: Path | None = None) -> list[RegistryError]:
    """Envelope schema + ``schemas/<name>.schema.json`` + name/stem agreement.

    Returns every violation (sorted by JSON path), each naming the field."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    path = Path(path) if path is not None else registry_dir / f"{name}.json"
    sdir = _schemas_dir(registry_dir)
    key = _validation_key(doc, name, path, sdir)
    if key is not None and key in _VALIDATED:
        return list(_VALIDATED[key])
    passed = _disk_pass(key)
    if passed is not None and passed.is_file():
        _VALIDATED[key] = ()
        return []
    errors = _validate_document(doc, name, path, sdir)
    if key is not None:
        _VALIDATED[key] = tuple(errors)
    if passed is not None and not errors:
        try:
            passed.parent.mkdir(parents=True, exist_ok=True)
            passed.write_bytes(b"")
        except OSError:
            pass  # a read-only cache only costs the next run a validation
    return errors


#: environment variable naming a directory where documents that passed validation are
#: remembered across processes (one empty file per content key: the jsonschema version,
#: both schemas' bytes, the document's canonical JSON, its name and path). verify.py sets it
#: for claim runs (``<cache>/registry_validated``), never for ``--check``, which always
#: validates; failures are never remembered.
VALIDATION_CACHE_VAR = "TOPOGATES_VALIDATION_CACHE"


def _disk_pass(key) -> Path | None:
    root = os.environ.get(VALIDATION_CACHE_VAR)
    if not root or key is None:
        return None
    try:
        jsv = importlib.metadata.version("jsonschema")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        return None
    h = hashlib.sha256(repr((jsv, key[0], key[1], key[2])).encode() + key[3]).hexdigest()
    return Path(root) / h[:2] / h


def _validation_key(doc, name: str, path: Path, sdir: Path):
    try:
        digests = tuple(hashlib.sha256(p.read_bytes()).digest()
                        for p in (sdir / ENVELOPE_SCHEMA_NAME, sdir / f"{name}.schema.json"))
        body = json.dumps(doc, sort_keys=True, ensure_ascii=False, allow_nan=True).encode()
    except (OSError, TypeError, ValueError):
        return None  # a missing schema or an unserialisable document: validate, do not memoise
    return (name, str(path), digests, hashlib.sha256(body).digest())


def _validate_document(doc: Any, name: str, path: Path, sdir: Path) -> list[RegistryError]:
    errors: list[RegistryError] = []
    for spath in (sdir / ENVELOPE_SCHEMA_NAME, sdir / f"{name}.schema.json"):
        if not spath.is_file():
            what = "envelope schema" if spath.name == ENVELOPE_SCHEMA_NAME else \
                f"schema of registry {name!r} (write JSON Schema 2020-12 there first)"
            errors.append(RegistryError(spath, None, f"missing {what}"))
            continue
        try:
            validator = _schema_validator(spath)
        except RegistryError as exc:
            errors.append(exc)
            continue
        for err in sorted(validator.iter_errors(doc), key=lambda e: (e.json_path, e.message)):
            errors.append(RegistryError(path, err.json_path,
                                        f"{err.message} (schema {spath.name})"))
    if isinstance(doc, dict) and doc.get("name") != name:
        errors.append(RegistryError(path, "$.name", f"is {doc.get('name')!r}, file stem is {name!r}"))
    return errors


def schema_template(name: str, values_schema: Mapping[str, Any], *,
                    schema_version: int = 1) -> dict:
    """A full-document schema for registry ``name`` from a schema of its ``values``
    (the envelope itself is validated separately). Write it to
    ``registries/schemas/<name>.schema.json`` once and keep it under review."""
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"topogates:registries/schemas/{name}.schema.json",
        "title": f"registry {name}",
        "type": "object",
        "required": ["values"],
        "properties": {
            "name": {"const": name},
            "schema_version": {"const": schema_version},
            "values": dict(values_schema),
        },
    }


# --------------------------------------------------------------------------- manifest


def _manifest_path(registry_dir: Path) -> Path:
    return Path(registry_dir) / MANIFEST_NAME


def read_manifest(registry_dir: Path | None = None) -> dict[str, str]:
    """{relative path: sha256}; {} when the manifest does not exist."""
    mpath = _manifest_path(registry_dir or DEFAULT_REGISTRY_DIR)
    if not mpath.is_file():
        return {}
    out: dict[str, str] = {}
    for n, line in enumerate(mpath.read_text(encoding="ascii", errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        digest, sep, rel = line.partition("  ")
        if not sep or len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest) \
                or not rel or rel.startswith("/") or ".." in Path(rel).parts:
            raise RegistryError(mpath, f"line {n}", f"malformed entry {line!r} "
                                                    f"(want '<sha256>  <relative path>')")
        if rel in out:
            raise RegistryError(mpath, f"line {n}", f"duplicate entry for {rel}")
        out[rel] = digest
    return out


def _covered_files(registry_dir: Path) -> list[str]:
    """Files the manifest covers: top-level *.json registries, schemas/*.json and data/**.
    Dot files and dot directories (``.*.tmp`` of atomic writes, the lock, ``.pending/``)
    are never covered."""
    registry_dir = Path(registry_dir)
    rels = [p.name for p in registry_dir.glob("*.json") if p.is_file() and not p.name.startswith(".")]
    sdir = _schemas_dir(registry_dir)
    if sdir.is_dir():
        rels += [f"schemas/{p.name}" for p in sdir.glob("*.json")
                 if p.is_file() and not p.name.startswith(".")]
    data = registry_dir / "data"
    if data.is_dir():
        rels += [p.relative_to(registry_dir).as_posix() for p in data.rglob("*")
                 if p.is_file() and not any(part.startswith(".")
                                            for part in p.relative_to(data).parts)]
    return sorted(rels)


def _is_schema_rel(rel: str) -> bool:
    return rel.startswith("schemas/")


@contextlib.contextmanager
def _manifest_lock(registry_dir: Path, *, shared: bool = False):
    """flock on ``registries/.MANIFEST.lock`` (released when the process dies): exclusive
    for a write; ``shared`` for a reader (check_all, read_registry), so that it never sees
    a write half done. A reader never creates the lock file: no lock file, no writer."""
    registry_dir = Path(registry_dir)
    lock = registry_dir / LOCK_NAME
    if shared:
        try:
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            yield
            return
    else:
        registry_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _stray_tmp_files(registry_dir: Path) -> list[Path]:
    """``.*.tmp`` left by atomic writes that were killed (only call under the lock: then no
    write is in flight)."""
    registry_dir = Path(registry_dir)
    dirs = [registry_dir, _schemas_dir(registry_dir), registry_dir / PENDING_DIR]
    data = registry_dir / "data"
    if data.is_dir():
        dirs += [data] + [d for d in data.rglob("*") if d.is_dir()]
    return sorted(p for d in dirs if d.is_dir() for p in d.glob(".*.tmp") if p.is_file())


def _journal_path(registry_dir: Path, label: str) -> Path:
    safe = label if re.match(r"^[a-z0-9][a-z0-9_\-]*$", label) else \
        "data-" + bytes_sha256(label.encode())[:16]
    return Path(registry_dir) / PENDING_DIR / f"{safe}.json"


def _read_journals(registry_dir: Path) -> list[tuple[Path, dict | None]]:
    """[(journal path, {"name", "kind", "target", "files": {rel: sha256}} or None if unreadable)]."""
    pdir = Path(registry_dir) / PENDING_DIR
    out: list[tuple[Path, dict | None]] = []
    for p in sorted(pdir.glob("*.json")) if pdir.is_dir() else []:
        if p.name.startswith("."):
            continue
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
            ok = isinstance(doc, dict) and isinstance(doc.get("files"), dict) and \
                isinstance(doc.get("target"), str) and isinstance(doc.get("name"), str)
        except (OSError, ValueError):
            doc, ok = None, False
        out.append((p, doc if ok else None))
    return out


def _file_matches(registry_dir: Path, rel: str, digest: str) -> bool:
    f = Path(registry_dir) / rel
    return f.is_file() and file_sha256(f) == digest


def _interrupted(registry_dir: Path, manifest: Mapping[str, str] | None) -> dict[str, dict]:
    """{target rel: journal} for writes that wrote their target but not the manifest."""
    out = {}
    for _, j in _read_journals(registry_dir):
        if j is None:
            continue
        digest = j["files"].get(j["target"])
        if digest and _file_matches(registry_dir, j["target"], digest) and \
                (manifest or {}).get(j["target"]) != digest:
            out[j["target"]] = j
    return out


def _interrupted_message(j: Mapping[str, Any]) -> str:
    if j.get("kind") == "registry":
        return (f"interrupted regeneration of {j['name']}: the registry was written but the "
                f"manifest was not updated; run python verify.py --regenerate {j['name']}")
    return (f"interrupted write of {j['target']}: the file was written but the manifest was "
            f"not updated; the next registry write completes it")


def _commit(registry_dir: Path, label: str, kind: str, target: str,
            files: Mapping[str, bytes], bless: Mapping[str, str]) -> None:
    """Under the manifest lock: clean stray temp files, journal, write ``files``
    ({rel: bytes}), update the manifest with their hashes and ``bless`` ({rel: sha256}
    of files not rewritten, e.g. the schemas validated against), complete interrupted
    writes, drop the journals. A corrupt manifest aborts before anything is written."""
    registry_dir = Path(registry_dir)
    hashes = {rel: bytes_sha256(data) for rel, data in files.items()}
    with _manifest_lock(registry_dir):
        read_manifest(registry_dir)  # a corrupt manifest aborts before anything is written
        for p in _stray_tmp_files(registry_dir):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        updates: dict[str, str] = {}
        done = []
        for jpath, j in _read_journals(registry_dir):
            done.append(jpath)
            if j is not None:  # complete an interrupted write: bless exactly its bytes
                updates.update({rel: h for rel, h in j["files"].items()
                                if isinstance(rel, str) and isinstance(h, str)
                                and _file_matches(registry_dir, rel, h)})
        journal = _journal_path(registry_dir, label)
        _atomic_write(journal, canonical_dumps({"name": label, "kind": kind, "target": target,
                                                "files": {**bless, **hashes}}).encode("ascii"))
        for rel, data in files.items():
            _atomic_write(registry_dir / rel, data)
        updates.update(bless)
        updates.update(hashes)
        _update_manifest(registry_dir, updates)
        for p in {*done, journal}:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        with contextlib.suppress(OSError):
            (registry_dir / PENDING_DIR).rmdir()


def _atomic_write(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _update_manifest(registry_dir: Path, updates: Mapping[str, str]) -> None:
    """Rewrite the manifest: fresh hashes for ``updates``, recorded hashes kept for every
    other covered file that still exists, entries of deleted files dropped."""
    old = read_manifest(registry_dir)  # raises on a corrupt manifest: nothing written
    existing = set(_covered_files(registry_dir))
    entries = {rel: h for rel, h in old.items() if rel in existing}
    entries.update(updates)
    text = "".join(f"{entries[rel]}  {rel}\n" for rel in sorted(entries))
    _atomic_write(_manifest_path(registry_dir), text.encode("ascii"))


# --------------------------------------------------------------------------- read/write


@dataclass(frozen=True)
class RegistryDoc:
    """A validated registry file."""

    name: str
    schema_version: int
    provenance: dict
    values: dict
    tolerances: dict
    path: Path
    sha256: str


def write_registry(name: str, values: Mapping[str, Any], provenance: Mapping[str, Any],
                   tolerances: Mapping[str, Mapping[str, float]] | None = None, *,
                   registry_dir: Path | None = None, schema_version: int = 1) -> Path:
    """Validate, write ``<registry_dir>/<name>.json`` atomically, update the manifest.

    ``provenance`` must hold ``config``, ``seeds`` and ``data_sha256``; the git, Python,
    platform, package and numerics fields are filled in when absent (see make_provenance).
    Any error raises RegistryError before the existing file or manifest is touched. The
    manifest entries of the two schemas the document was validated against are refreshed
    too, and the write is locked and journaled (module docstring).
    """
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    path = registry_dir / f"{name}.json"
    prov = dict(provenance)
    missing = [k for k in ("config", "seeds", "data_sha256") if k not in prov]
    if missing:
        raise RegistryError(path, "$.provenance", f"missing {missing} (experiment config, "
                                                  f"seeds and data hash are required)")
    if any(k not in prov for k in _AUTO_PROVENANCE):
        auto = make_provenance()
        for k in _AUTO_PROVENANCE:
            prov.setdefault(k, auto[k])
    doc = to_registry_json({"name": name, "schema_version": schema_version,
                             "provenance": prov, "values": dict(values),
                             "tolerances": dict(tolerances or {})}, path)
    errors = validate_document(doc, name, registry_dir=registry_dir, path=path)
    if errors:
        raise errors[0]
    text = canonical_dumps(doc)
    if json.loads(text) != doc:  # pragma: no cover - canonical form must round-trip
        raise RegistryError(path, "$", "canonical serialisation does not round-trip")
    data = text.encode("ascii")
    sdir = _schemas_dir(registry_dir)
    bless = {f"schemas/{p.name}": file_sha256(p)          # the schemas it was validated against
             for p in (sdir / ENVELOPE_SCHEMA_NAME, sdir / f"{name}.schema.json")}
    _commit(registry_dir, name, "registry", path.name, {path.name: data}, bless)
    return path


def copy_schemas(names: Iterable[str], registry_dir: Path, *,
                 source_dir: Path | None = None) -> list[Path]:
    """Give a registry directory kept apart from the committed one (``registries/full/`` of
    ``verify.py --full``) the envelope schema and the schemas of ``names``, byte for byte
    those of ``source_dir`` (default the committed registries): :func:`write_registry`
    validates against them and its manifest hashes them. Atomic per file; a file that
    already holds those bytes is left as it is. Returns the schema paths."""
    src = _schemas_dir(Path(source_dir or DEFAULT_REGISTRY_DIR))
    dst = _schemas_dir(Path(registry_dir))
    if src.resolve() == dst.resolve():
        raise ValueError(f"copy_schemas: {registry_dir} is the source directory itself")
    out = []
    for fname in (ENVELOPE_SCHEMA_NAME, *(f"{n}.schema.json" for n in names)):
        data = (src / fname).read_bytes()
        target = dst / fname
        if not (target.is_file() and target.read_bytes() == data):
            _atomic_write(target, data)
        out.append(target)
    return out


def write_data_file(relpath: str, data: bytes, *, registry_dir: Path | None = None) -> Path:
    """Write a committed data file ``registries/data/<relpath>`` and hash it in the manifest."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    rel = Path("data") / relpath
    if rel.is_absolute() or ".." in rel.parts:
        raise RegistryError(registry_dir / rel, None, "data path must stay under registries/data/")
    _commit(registry_dir, rel.as_posix(), "data", rel.as_posix(), {rel.as_posix(): data}, {})
    return registry_dir / rel


def _regen_hint(name: str) -> str:
    return f"create it with `python verify.py --regenerate {name}`"


def _verify_file(path: Path, name: str, registry_dir: Path,
                 manifest: Mapping[str, str] | None,
                 interrupted: Mapping[str, Mapping[str, Any]] | None = None,
                 ) -> tuple[dict | None, list[RegistryError]]:
    """Parse -> schema -> manifest hash; all problems of one registry file.
    ``interrupted`` ({rel: journal}, see :func:`_interrupted`) explains a hash the manifest
    does not know as the interrupted write it is."""
    try:
        doc = _load_json(path)
    except RegistryError as exc:
        return None, [exc]
    errors = validate_document(doc, name, registry_dir=registry_dir, path=path)
    if manifest is not None:
        digest = file_sha256(path)
        recorded = manifest.get(path.name)
        mpath = _manifest_path(registry_dir)
        journal = (interrupted or {}).get(path.name)
        if journal is not None and recorded != digest:
            errors.append(RegistryError(path, None, _interrupted_message(journal)))
        elif recorded is None:
            errors.append(RegistryError(path, None, f"not listed in {_display(mpath)} "
                                                    f"(written by hand? {_regen_hint(name)})"))
        elif recorded != digest:
            errors.append(RegistryError(path, None, f"sha256 {digest[:12]}… does not match "
                                                    f"{_display(mpath)} ({recorded[:12]}…): "
                                                    f"edited since it was written; "
                                                    f"regenerate with `python verify.py "
                                                    f"--regenerate {name}`"))
    return doc, errors


def _schema_rels(names: Iterable[str]) -> list[str]:
    """Manifest paths of the schemas registries ``names`` are validated against."""
    names = list(names)
    return ([f"schemas/{ENVELOPE_SCHEMA_NAME}"] if names else []) + \
        [f"schemas/{n}.schema.json" for n in names]


def _schema_manifest_errors(registry_dir: Path, manifest: Mapping[str, str], rels: Iterable[str],
                            *, only_listed: bool = False) -> list[RegistryError]:
    """Schema files ``rels`` against the manifest: a listed schema whose bytes changed is
    an error (loosening a schema would let invalid values through unnoticed); an unlisted
    one is an error unless ``only_listed``."""
    errors = []
    for rel in rels:
        spath = Path(registry_dir) / rel
        if not spath.is_file():
            continue  # reported as a missing schema elsewhere
        stem = rel[len("schemas/"):]
        stem = stem[:-len(".schema.json")] if stem.endswith(".schema.json") else stem
        envelope = stem == ENVELOPE_SCHEMA_NAME
        which = "every registry" if envelope else f"registry {stem}"
        fix = "python verify.py --regenerate" + ("" if envelope else f" {stem}")
        recorded = manifest.get(rel)
        if recorded is None:
            if not only_listed:
                errors.append(RegistryError(spath, None, f"not listed in {MANIFEST_NAME}, but "
                                                         f"{which} was frozen under it; review "
                                                         f"it, then regenerate with {fix}"))
        elif file_sha256(spath) != recorded:
            errors.append(RegistryError(spath, None, f"sha256 does not match {MANIFEST_NAME}: "
                                                     f"schema of {which} edited since it was "
                                                     f"frozen (a loosened schema lets invalid "
                                                     f"values through); review the change, "
                                                     f"then regenerate with {fix}"))
    return errors


def read_registry(name: str, *, registry_dir: Path | None = None) -> RegistryDoc:
    """Read and verify a registry (JSON, envelope + per-registry schema, manifest hash).

    Raises RegistryError naming the file and the JSON path of the first problem."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    path = registry_dir / f"{name}.json"
    if not path.is_file():
        raise RegistryError(path, None, f"registry {name!r} is missing; {_regen_hint(name)}")
    with _manifest_lock(registry_dir, shared=True):
        manifest = read_manifest(registry_dir)
        doc, errors = _verify_file(path, name, registry_dir, manifest,
                                   _interrupted(registry_dir, manifest))
        errors += _schema_manifest_errors(registry_dir, manifest, _schema_rels([name]),
                                          only_listed=True)
        digest = file_sha256(path)
    if errors:
        raise errors[0]
    assert doc is not None
    return RegistryDoc(name=doc["name"], schema_version=doc["schema_version"],
                       provenance=doc["provenance"], values=doc["values"],
                       tolerances=doc["tolerances"], path=path, sha256=digest)


# --------------------------------------------------------------------------- diffs


@dataclass(frozen=True)
class Mismatch:
    path: str            # JSON path inside values, e.g. "$.shares[2]"
    expected: Any
    actual: Any
    abs_err: float | None
    rel_err: float | None
    reason: str


@dataclass(frozen=True)
class Diff:
    """Comparison of two ``values`` trees under per-path tolerances."""

    n_compared: int
    n_differ: int
    max_abs: float
    max_rel: float
    mismatches: tuple[Mismatch, ...]    # the first `limit` ones, in document order

    @property
    def ok(self) -> bool:
        return self.n_differ == 0

    def summary(self) -> str:
        head = (f"{self.n_differ}/{self.n_compared} values differ; max abs err "
                f"{self.max_abs:.3g}, max rel err {self.max_rel:.3g}")
        lines = [head] + [f"  {m.path}: expected {m.expected!r}, got {m.actual!r} ({m.reason})"
                          for m in self.mismatches]
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {"n_compared": self.n_compared, "n_differ": self.n_differ,
                "max_abs": self.max_abs, "max_rel": self.max_rel,
                "mismatches": [dataclasses.asdict(m) for m in self.mismatches]}


def _norm_key(key: str) -> str:
    for prefix in ("$.values.", "values.", "$."):
        if key.startswith(prefix):
            return key[len(prefix):]
    return "" if key in ("$", "values") else key


def _pattern_regex(pattern: str) -> "re.Pattern[str]":
    """Tolerance-key pattern -> regex: ``[*]`` any list index, ``*`` one key (no '.'
    or '['), ``**`` anything; everything else literal."""
    out, i = [], 0
    while i < len(pattern):
        if pattern.startswith("[*]", i):
            out.append(r"\[\d+\]")
            i += 3
        elif pattern.startswith("**", i):
            out.append(r".*")
            i += 2
        elif pattern[i] == "*":
            out.append(r"[^.\[\]]*")
            i += 1
        else:
            out.append(re.escape(pattern[i]))
            i += 1
    return re.compile("".join(out) + r"\Z")


def _tolerance_for(path: str, tolerances: Mapping[str, Mapping[str, float]]) -> tuple[float, float]:
    key = _norm_key(path)
    norm = {_norm_key(k): v for k, v in tolerances.items()}
    tol = norm.get(key)
    if tol is None:
        pats = [p for p in norm if "*" in p and (p == "*" or _pattern_regex(p).match(key))]
        if pats:
            tol = norm[max(pats, key=len)]
    if tol is None:
        return 0.0, 0.0
    return float(tol.get("atol", 0.0)), float(tol.get("rtol", 0.0))


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def compare(expected: Any, actual: Any, tolerances: Mapping[str, Mapping[str, float]] | None = None,
            *, limit: int = 10, root: str = "$") -> Diff:
    """Leafwise comparison of ``expected`` (frozen) with ``actual`` (recomputed).

    Numbers agree when |a−e| ≤ atol + rtol·|e| (tolerance looked up by path);
    everything else (strings, bools, null, structure) must be equal. Mismatch paths
    start with ``root`` ("$.values" names a field of the registry document, e.g.
    ``$.values.elbow_counterexample.tau``); tolerances are looked up by the path
    relative to what was given, whatever ``root`` is."""
    tolerances = tolerances or {}
    stats = {"n": 0, "bad": 0, "abs": 0.0, "rel": 0.0}
    found: list[Mismatch] = []

    def bad(m: Mismatch) -> None:
        stats["bad"] += 1
        if len(found) < limit:
            found.append(dataclasses.replace(m, path=root + m.path[1:]) if root != "$" else m)

    def walk(e: Any, a: Any, path: str) -> None:
        if isinstance(e, Mapping) and isinstance(a, Mapping):
            for k in e:
                if k in a:
                    walk(e[k], a[k], f"{path}.{k}")
                else:
                    stats["n"] += 1
                    bad(Mismatch(f"{path}.{k}", e[k], None, None, None, "missing in actual"))
            for k in a:
                if k not in e:
                    stats["n"] += 1
                    bad(Mismatch(f"{path}.{k}", None, a[k], None, None, "not in expected"))
            return
        if isinstance(e, (list, tuple)) and isinstance(a, (list, tuple)):
            if len(e) != len(a):
                stats["n"] += 1
                bad(Mismatch(path, f"<{len(e)} items>", f"<{len(a)} items>", None, None,
                             "length differs"))
            for i, (x, y) in enumerate(zip(e, a)):
                walk(x, y, f"{path}[{i}]")
            return
        stats["n"] += 1
        if _is_num(e) and _is_num(a):
            fe, fa = float(e), float(a)
            if math.isnan(fe) and math.isnan(fa):
                return
            if fe == fa:
                return
            err = abs(fa - fe)
            rel = err / abs(fe) if fe != 0 else math.inf
            if math.isfinite(err):
                stats["abs"] = max(stats["abs"], err)
            stats["rel"] = max(stats["rel"], rel) if math.isfinite(rel) else stats["rel"]
            atol, rtol = _tolerance_for(path, tolerances)
            if not err <= atol + rtol * abs(fe):
                bad(Mismatch(path, e, a, err, rel, f"exceeds atol={atol:g} rtol={rtol:g}"))
            return
        if type(e) is not type(a) and not (isinstance(e, str) and isinstance(a, str)):
            bad(Mismatch(path, e, a, None, None,
                         f"type {type(e).__name__} vs {type(a).__name__}"))
        elif e != a:
            bad(Mismatch(path, e, a, None, None, "not equal"))

    walk(expected, actual, "$")
    return Diff(n_compared=stats["n"], n_differ=stats["bad"], max_abs=stats["abs"],
                max_rel=stats["rel"], mismatches=tuple(found))


# --------------------------------------------------------------------------- writers


@dataclass(frozen=True)
class RegistryPayload:
    """What a registry writer returns.

    values:       the registry's numbers (JSON-able; numpy is converted, NaN rejected)
    config:       the full experiment config (must not depend on ctx.seed/ctx.mode)
    seeds:        the seeds used (fixed in the writer, recorded in provenance)
    data_sha256:  content hash(es) of the generated data (arrays_sha256 / CachedData.sha256)
    tolerances:   {"path in values": {"atol": a, "rtol": r}} fixed in advance
    schema_version: must equal the schema's pinned version, if it pins one
    """

    values: Mapping[str, Any]
    config: Mapping[str, Any] = field(default_factory=dict)
    seeds: Any = ()
    data_sha256: Any = None
    tolerances: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    schema_version: int = 1


@dataclass(frozen=True)
class RegistryWriter:
    name: str
    func: Callable[..., RegistryPayload]
    description: str = ""


def make_writer_decorator(reg: ClaimRegistry, name: str, *, description: str = ""):
    if not re.match(r"^[a-z0-9][a-z0-9_\-]*$", str(name)):
        raise ClaimDeclarationError(f"registry name {name!r} must be a lower-case file stem")

    def deco(func: Callable) -> Callable:
        old = reg.writers.get(name)
        if old is not None and (old.func.__module__, old.func.__qualname__) != \
                (func.__module__, func.__qualname__):
            raise ClaimDeclarationError(
                f"duplicate registry writer {name!r}: {old.func.__module__}."
                f"{old.func.__qualname__} and {func.__module__}.{func.__qualname__}")
        reg.writers[name] = RegistryWriter(name, func, description or (func.__doc__ or "").strip().split("\n")[0])
        func.registry_name = name  # type: ignore[attr-defined]
        return func

    return deco


def registry_writer(name: str, *, description: str = "") -> Callable[[Callable], Callable]:
    """Register ``func(ctx) -> RegistryPayload`` as the writer of registry ``name``
    (global registry; ``ClaimRegistry.registry_writer`` for an isolated one)."""
    return make_writer_decorator(REGISTRY, name, description=description)


def _writers(registry: ClaimRegistry | None) -> dict[str, RegistryWriter]:
    if registry is None:
        from theorems import load_claims
        registry = load_claims()
    return registry.writers


def recompute(name: str, ctx, *, registry: ClaimRegistry | None = None) -> RegistryPayload:
    """Run the writer of ``name`` without writing anything."""
    writers = _writers(registry)
    if name not in writers:
        raise KeyError(f"no registry writer named {name!r}; known: {sorted(writers)}")
    payload = writers[name].func(ctx)
    if isinstance(payload, Mapping):
        payload = RegistryPayload(**payload)
    if not isinstance(payload, RegistryPayload):
        raise TypeError(f"registry writer {name!r} returned {type(payload).__name__}, "
                        f"not RegistryPayload")
    return payload


class UnknownWriterError(KeyError):
    """``regenerate`` was asked for a registry no writer produces (a usage error, unlike
    a KeyError raised inside a writer, which is a bug)."""


def regenerate(names: Iterable[str] | None, ctx, *,
               registry: ClaimRegistry | None = None) -> list[tuple[str, Path, str]]:
    """Recompute and write registries (all writers when ``names`` is None).

    Returns [(name, path, sha256)]. Stops at the first error (earlier ones stay written)."""
    writers = _writers(registry)
    names = list(writers) if names is None else list(names)
    unknown = [n for n in names if n not in writers]
    if unknown:
        raise UnknownWriterError(f"no registry writer named {unknown}; known: {sorted(writers)}")
    out = []
    for n in names:
        code = writer_code_sha256(writers[n].func)   # the code about to run
        payload = recompute(n, ctx, registry=registry)
        prov = make_provenance(config=payload.config, seeds=payload.seeds,
                               data_sha256=payload.data_sha256, code_sha256=code)
        path = write_registry(n, payload.values, prov, payload.tolerances,
                              registry_dir=ctx.registry_dir,
                              schema_version=payload.schema_version)
        out.append((n, path, file_sha256(path)))
    return out


@dataclass(frozen=True)
class RegistryComparison:
    diff: Diff
    frozen: RegistryDoc
    fresh: RegistryPayload
    config_matches: bool        # recomputed with the frozen config?
    data_matches: bool | None   # same data hash (None when either is absent)


def check_against_registry(name: str, ctx, *,
                           registry: ClaimRegistry | None = None) -> RegistryComparison:
    """Read the frozen registry, recompute with its writer, compare under the frozen
    tolerances. The usual body of an R claim."""
    frozen = read_registry(name, registry_dir=ctx.registry_dir)
    fresh = recompute(name, ctx, registry=registry)
    fresh_values = to_registry_json(dict(fresh.values), frozen.path, "$.values")
    fresh_config = to_registry_json(dict(fresh.config), frozen.path, "$.provenance.config")
    fresh_data = to_registry_json(fresh.data_sha256, frozen.path, "$.provenance.data_sha256")
    diff = compare(frozen.values, fresh_values, frozen.tolerances, root="$.values")
    frozen_data = frozen.provenance.get("data_sha256")
    data_ok = None if frozen_data is None or fresh_data is None else frozen_data == fresh_data
    return RegistryComparison(diff, frozen, fresh,
                              config_matches=frozen.provenance.get("config") == fresh_config,
                              data_matches=data_ok)


def recompute_and_compare(name: str, ctx, *, registry: ClaimRegistry | None = None) -> Diff:
    """Re-derive registry ``name`` with its writer and compare every stored value with
    the recomputation under the frozen tolerances. A value edited in the JSON (even with
    its manifest line refreshed) shows as a mismatch at its document path, e.g.
    ``$.values.elbow_counterexample.tau`` in ``Diff.summary()``. Config and data-hash
    agreement: :func:`check_against_registry`."""
    return check_against_registry(name, ctx, registry=registry).diff


# --------------------------------------------------------------------------- check_all


@dataclass
class CheckReport:
    errors: list[RegistryError] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    registries: list[str] = field(default_factory=list)   # names checked

    @property
    def ok(self) -> bool:
        return not self.errors


@dataclass(frozen=True)
class StaleRegistry:
    """A registry whose writer's code is not (provably) the code that froze it."""

    name: str
    path: Path
    writer: str                     # "module.qualname" of the writer function
    changed: tuple[str, ...] = ()   # recorded files whose bytes changed
    added: tuple[str, ...] = ()     # files the writer depends on now, not recorded
    removed: tuple[str, ...] = ()   # recorded files that no longer exist
    predates: bool = False          # no provenance.code_sha256 (frozen before code hashing)

    @property
    def message(self) -> str:
        where, fix = _display(self.path), f"regenerate with python verify.py --regenerate {self.name}"
        if self.predates:
            return (f"{where}: predates code hashing (no provenance.code_sha256): cannot tell "
                    f"whether writer {self.writer} changed since it was frozen; {fix}")
        parts = []
        if self.changed:
            parts.append(f"depends on {', '.join(self.changed)}, changed since the registry was frozen")
        if self.removed:
            parts.append(f"depended on {', '.join(self.removed)}, which no longer exists")
        if self.added:
            parts.append(f"now depends on {', '.join(self.added)}, not recorded when the "
                         f"registry was frozen")
        return f"{where}: stale: writer {self.writer} {'; '.join(parts)}; {fix}"


def stale_registries(registry_dir: Path | None, writers: Mapping[str, Any]) -> list[StaleRegistry]:
    """Registries (with a writer in ``writers``) whose ``provenance.code_sha256`` differs
    from the writer's code now (:func:`writer_code_sha256`), or that have none. Files that
    do not parse are skipped (``check_all`` reports them as errors)."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    out = []
    for name in sorted(writers):
        func = getattr(writers[name], "func", None)
        path = registry_dir / f"{name}.json"
        if func is None or not path.is_file():
            continue
        try:
            doc = _load_json(path)
        except RegistryError:
            continue
        prov = doc.get("provenance") if isinstance(doc, dict) else None
        if not isinstance(prov, dict):
            continue
        wname = f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', '?')}"
        recorded = prov.get("code_sha256")
        if not isinstance(recorded, dict):
            out.append(StaleRegistry(name, path, wname, predates=True))
            continue
        now = writer_code_sha256(func)
        root = Path(CODE_ROOT)
        removed = tuple(sorted(r for r in recorded if r not in now and not (root / r).is_file()))
        changed = tuple(sorted(r for r in recorded if r not in removed and
                               (now.get(r) or ((root / r).is_file() and file_sha256(root / r)))
                               != recorded[r]))
        added = tuple(sorted(r for r in now if r not in recorded))
        if changed or added or removed:
            out.append(StaleRegistry(name, path, wname, changed, added, removed))
    return out


def check_all(registry_dir: Path | None = None, claims: Iterable[Any] | None = None,
              writers: Mapping[str, Any] | None = None) -> CheckReport:
    """Validate every registry, schema and the manifest without recomputing anything.

    Errors: unparsable/invalid schema, registry failing its schemas, manifest entries
    missing/mismatching/unlisted (schemas included: an edited schema is named), an
    interrupted write (registry written, manifest not), a registry a claim reads that
    does not exist, a writer without a schema. Warnings: registries no claim reads,
    stale registries (writer code changed since frozen, or frozen before code hashing;
    :func:`stale_registries`), a manifest that predates schema hashing, leftover write
    journals. Warnings never change verify's exit code."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    if claims is None or writers is None:
        from theorems import load_claims
        load_claims()
        claims = REGISTRY if claims is None else claims
        writers = REGISTRY.writers if writers is None else writers
    claims = list(claims)
    with _manifest_lock(registry_dir, shared=True):   # never a write half done
        return _check_all(registry_dir, claims, writers)


def _check_all(registry_dir: Path, claims: list, writers: Mapping[str, Any]) -> CheckReport:
    rep = CheckReport()
    sdir = _schemas_dir(registry_dir)
    if not (sdir / ENVELOPE_SCHEMA_NAME).is_file():
        rep.errors.append(RegistryError(sdir / ENVELOPE_SCHEMA_NAME, None, "missing envelope schema"))
    for spath in sorted(sdir.glob("*.json")) if sdir.is_dir() else []:
        try:
            _schema_validator(spath)
        except RegistryError as exc:
            rep.errors.append(exc)
    try:
        manifest: dict[str, str] | None = read_manifest(registry_dir)
    except RegistryError as exc:
        rep.errors.append(exc)
        manifest = None
    covered = _covered_files(registry_dir) if registry_dir.is_dir() else []
    mpath = _manifest_path(registry_dir)
    names = [rel[:-5] for rel in covered if rel.endswith(".json") and "/" not in rel]
    interrupted = _interrupted(registry_dir, manifest) if manifest is not None else {}
    if manifest is not None:
        if [rel for rel in covered if not _is_schema_rel(rel)] and not mpath.is_file():
            rep.errors.append(RegistryError(mpath, None, "missing, but registries exist; "
                                                         "regenerate them"))
        for rel in sorted(set(manifest) - set(covered)):
            rep.errors.append(RegistryError(mpath, None, f"lists {rel}, which does not exist"))
        for rel in covered:
            if (rel.endswith(".json") and "/" not in rel) or _is_schema_rel(rel):
                continue  # registries and schemas are checked below
            if rel in interrupted:
                rep.errors.append(RegistryError(registry_dir / rel, None,
                                                _interrupted_message(interrupted[rel])))
            elif rel not in manifest:
                rep.errors.append(RegistryError(registry_dir / rel, None, f"not listed in {MANIFEST_NAME}"))
            elif file_sha256(registry_dir / rel) != manifest[rel]:
                rep.errors.append(RegistryError(registry_dir / rel, None,
                                                f"sha256 does not match {MANIFEST_NAME}"))
        if mpath.is_file():
            required = _schema_rels(names)
            listed = sorted(rel for rel in manifest if _is_schema_rel(rel) and rel not in required)
            if names and not any(_is_schema_rel(rel) for rel in manifest):
                rep.warnings.append(f"{_display(mpath)}: predates schema hashing (no schemas/ "
                                    f"entries): an edited schema goes unnoticed until the "
                                    f"registries are regenerated with python verify.py --regenerate")
            else:
                rep.errors.extend(_schema_manifest_errors(registry_dir, manifest, required))
            rep.errors.extend(_schema_manifest_errors(registry_dir, manifest, listed,
                                                      only_listed=True))
    for name in names:
        _, errs = _verify_file(registry_dir / f"{name}.json", name, registry_dir, manifest,
                               interrupted)
        rep.errors.extend(errs)
        rep.registries.append(name)
    for jpath, j in _read_journals(registry_dir):
        if j is None:
            rep.warnings.append(f"{_display(jpath)}: unreadable write journal; the next "
                                f"registry write removes it")
        elif j["target"] in interrupted:
            continue  # an error above
        elif manifest is not None and manifest.get(j["target"]) == j["files"].get(j["target"]):
            rep.warnings.append(f"{_display(jpath)}: journal of a completed write of "
                                f"{j['target']}; the next registry write removes it")
        else:
            what = f"regeneration of {j['name']}" if j.get("kind") == "registry" else \
                f"write of {j['target']}"
            rep.warnings.append(f"interrupted {what} stopped before the "
                                f"{'registry' if j.get('kind') == 'registry' else 'file'} was "
                                f"written: it and the manifest are as before "
                                f"({_display(jpath)} is removed by the next registry write)")
    for stale in stale_registries(registry_dir, writers):
        rep.warnings.append(stale.message)
    read_by: dict[str, list[str]] = {}
    from theorems.backends import claim_registries
    for c in claims:
        for reg_name in claim_registries(c):
            read_by.setdefault(reg_name, []).append(c.id)
    for reg_name, ids in read_by.items():
        if reg_name not in names:
            rep.errors.append(RegistryError(registry_dir / f"{reg_name}.json", None,
                                            f"missing, read by {', '.join(ids)}; "
                                            f"{_regen_hint(reg_name)}"))
    for name in names:
        if name not in read_by:
            rep.warnings.append(f"{_display(registry_dir / (name + '.json'))}: no claim reads it")
    for wname in writers:
        if not (sdir / f"{wname}.schema.json").is_file():
            rep.errors.append(RegistryError(sdir / f"{wname}.schema.json", None,
                                            f"missing schema for registry writer {wname!r}"))
        if wname not in names and wname not in read_by:
            rep.warnings.append(f"registry {wname!r} has a writer but no file; "
                                f"{_regen_hint(wname)}")
    return rep


# --------------------------------------------------------------------------- data cache


@dataclass(frozen=True)
class CachedData:
    arrays: dict[str, np.ndarray]
    sha256: str           # arrays_sha256 (content, not file bytes)
    path: Path
    config_hash: str
    hit: bool             # loaded from the cache (True) or computed now (False)


@contextlib.contextmanager
def generation_lock(path: Path, *, log: Callable[[str], None] | None = None, what: str = ""):
    """Hold an exclusive advisory lock on the file ``path`` (created if missing) while
    computing something another process may be about to compute too: two claims of a cold
    run that need the same D⁺, carrier or rollouts in two claim processes. The second waits,
    then finds the result cached, instead of computing it a second time beside the first
    (which, with both fanning out to both cores, made both take twice as long). ``fcntl.flock``:
    the kernel releases the lock when the holder's file is closed or its process dies, so a
    killed run never leaves a stale lock. Where ``fcntl`` does not exist (Windows) this is a
    no-op: duplicated work, never a different result (the computations are deterministic).
    Written here rather than with a lock package: twelve lines of the standard library."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if log:
                log(f"waiting for another process computing {what or path.name}")
            from topogates.stages import stage
            with stage("waiting"):           # the time is the other process's work
                fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _cache_entry(npz: Path, side: Path, key: str, log) -> CachedData | None:
    """The entry if present and its content hash matches its sidecar, else None."""
    if not (npz.is_file() and side.is_file()):
        return None
    try:
        meta = json.loads(side.read_text())
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        digest = arrays_sha256(arrays)
        if meta.get("sha256") == digest and meta.get("config_hash") == key:
            return CachedData(arrays, digest, npz, key, True)
        if log:
            log(f"cache {npz}: content hash mismatch, recomputing")
    except Exception as exc:  # noqa: BLE001 - a broken cache entry is recomputed
        if log:
            log(f"cache {npz}: unreadable ({exc}), recomputing")
    return None


def cached_arrays(name: str, config: Mapping[str, Any], compute: Callable[[], Mapping[str, Any]],
                  *, cache_dir: Path, log: Callable[[str], None] | None = None) -> CachedData:
    """The one data cache: ``<cache_dir>/<name>/<config hash>.npz`` (+ ``.json`` sidecar
    with the config and content hash). ``compute()`` returns named arrays; a cache
    entry whose content hash does not match its sidecar is recomputed, never trusted.
    A miss is computed under the entry's :func:`generation_lock` (``.<hash>.lock`` beside
    it), and the cache is read again once the lock is held: of two processes missing the
    same entry, one computes it and the other reads it."""
    key = config_hash(config)
    d = Path(cache_dir) / name
    npz, side = d / f"{key[:20]}.npz", d / f"{key[:20]}.json"
    hit = _cache_entry(npz, side, key, log)
    if hit is not None:
        return hit
    with generation_lock(d / f".{key[:20]}.lock", log=log, what=f"{name} (config {key[:12]})"):
        hit = _cache_entry(npz, side, key, None)
        if hit is not None:
            return hit
        return _compute_entry(name, config, compute, key, npz, side, log)


def _compute_entry(name, config, compute, key, npz, side, log) -> CachedData:
    if log:
        log(f"computing {name} (config {key[:12]})")
    arrays = {k: np.asarray(v) for k, v in dict(compute()).items()}
    digest = arrays_sha256(arrays)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _atomic_write(npz, buf.getvalue())
    _atomic_write(side, canonical_dumps({"name": name, "config_hash": key, "sha256": digest,
                                         "config": to_registry_json(config, side)}).encode())
    return CachedData(arrays, digest, npz, key, False)


@dataclass(frozen=True)
class BlobCache:
    """Opaque byte blobs under a caller's key, ``<root>/<key><suffix>``: the store's second
    entry point, beside :func:`cached_arrays`, for data the store cannot key by a config
    hash itself (a ψθ checkpoint is keyed by its carrier's content, computed by
    ``topogates.embedding``). Implements ``topogates.embedding.CheckpointCache``:
    ``get`` returns ``None`` when the entry is absent; ``put`` writes atomically (temp
    file + fsync + ``os.replace``, :func:`_atomic_write`). Validation of the bytes is the
    reader's (``train_embedding`` retrains on a key/carrier mismatch)."""

    root: Path
    suffix: str = ""

    def path(self, key: str) -> Path:
        if not key or any(c in key for c in "/\\") or key.startswith("."):
            raise ValueError(f"key: must be a plain file stem, got {key!r}")
        return Path(self.root) / f"{key}{self.suffix}"

    def get(self, key: str) -> bytes | None:
        p = self.path(key)
        return p.read_bytes() if p.is_file() else None

    def put(self, key: str, data: bytes) -> Path:
        p = self.path(key)
        _atomic_write(p, bytes(data))
        return p


def checkpoint_cache(cache_dir: Path | str) -> BlobCache:
    """The ψθ checkpoints of ``topogates.embedding.train_embedding``:
    ``<cache_dir>/embedding/<key>.pt`` (the layout the checkpoints have always had)."""
    return BlobCache(Path(cache_dir) / "embedding", ".pt")
