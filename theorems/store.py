"""Registry I/O: frozen JSON results, schemas, manifest, provenance, diffs, data cache.

Layout (``registry_dir`` defaults to ``<repo>/registries``)::

    registries/
      <name>.json                 one experiment: the envelope below
      schemas/_envelope.schema.json   common envelope (JSON Schema 2020-12)
      schemas/<name>.schema.json  full-document schema of registry <name> (hand-written)
      data/...                    optional committed data files (hashed in the manifest)
      MANIFEST.sha256             "<sha256>  <path relative to registries/>", sorted
                                  (``cd registries && sha256sum -c MANIFEST.sha256`` works)

Envelope::

    {"name": <stem>, "schema_version": int,
     "provenance": {"git_commit", "git_dirty", "python", "platform",
                    "packages": {dist: version}, "config", "seeds", "data_sha256"},
     "values": {...},
     "tolerances": {"<path in values>": {"atol": a, "rtol": r}, ...}}

Serialisation is canonical (sorted keys, indent=1, ASCII, floats by repr, no NaN,
trailing newline) and carries no timestamp: two regenerations at the same commit
and config give identical bytes. Writes are atomic (temp file in the same directory
+ ``os.replace``) and validate before touching anything. The manifest keeps the
recorded hash of every *other* file as it was (a hand edit of another registry is
never blessed by an unrelated regeneration).

Tolerance keys are paths inside ``values`` ("descent.median", "shares[2]") or patterns
over such paths: ``[*]`` any list index, ``*`` one key ("per_seed.*.median"), ``**``
anything, a lone ``"*"`` every value. An exact path beats any pattern, the longest
matching pattern wins, and a value with no tolerance must match exactly.
"""
from __future__ import annotations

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

from theorems.claims import REGISTRY, REPO_ROOT, ClaimDeclarationError, ClaimRegistry

__all__ = [
    "RegistryError", "UnknownWriterError", "RegistryDoc", "RegistryPayload", "RegistryWriter",
    "Diff", "Mismatch", "CheckReport", "CachedData", "RegistryComparison",
    "DEFAULT_REGISTRY_DIR", "MANIFEST_NAME", "ENVELOPE_SCHEMA_NAME", "PROVENANCE_PACKAGES",
    "canonical_dumps", "file_sha256", "bytes_sha256", "arrays_sha256", "config_hash",
    "make_provenance", "write_registry", "read_registry", "write_data_file",
    "read_manifest", "validate_document", "compare", "check_all",
    "registry_writer", "regenerate", "recompute", "check_against_registry", "cached_arrays",
    "schema_template",
]

DEFAULT_REGISTRY_DIR = REPO_ROOT / "registries"
MANIFEST_NAME = "MANIFEST.sha256"
ENVELOPE_SCHEMA_NAME = "_envelope.schema.json"
PROVENANCE_PACKAGES = ("numpy", "scipy", "networkx", "gudhi", "POT", "kneed", "pandas",
                       "torch", "mujoco", "gymnasium-robotics", "jsonschema", "hypothesis",
                       "topogates")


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
    return bytes_sha256(canonical_dumps(_to_registry_json(config, Path("<config>"))).encode())


def _to_registry_json(x: Any, file: Path, path: str = "$") -> Any:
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
        return _to_registry_json(x.tolist(), file, path)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        x = {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        out = {}
        for k, v in x.items():
            if not isinstance(k, str):
                raise RegistryError(file, path, f"key {k!r} is not a string")
            out[k] = _to_registry_json(v, file, f"{path}.{k}")
        return out
    if isinstance(x, (list, tuple)):
        return [_to_registry_json(v, file, f"{path}[{i}]") for i, v in enumerate(x)]
    raise RegistryError(file, path, f"value of type {type(x).__name__} is not JSON")


# --------------------------------------------------------------------------- provenance


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), *args], capture_output=True,
                             text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


def _git_state() -> tuple[str | None, bool | None]:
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


def make_provenance(config: Mapping[str, Any] | None = None, seeds: Any = (),
                    data_sha256: Any = None, **extra: Any) -> dict:
    """Provenance block: git commit/dirty (registries/ and .cache/ excluded from the
    dirty check, since regeneration writes there), Python, platform, package versions,
    plus the experiment's config, seeds and data hash. No timestamp."""
    commit, dirty = _git_state()
    return {
        "git_commit": commit, "git_dirty": dirty,
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "platform": platform.platform(),
        "packages": _package_versions(),
        "config": dict(config or {}),
        "seeds": list(seeds) if not isinstance(seeds, Mapping) else dict(seeds),
        "data_sha256": data_sha256,
        **extra,
    }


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


def _schema_validator(schema_path: Path):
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
    """Files the manifest must cover: top-level *.json registries and data/**."""
    registry_dir = Path(registry_dir)
    rels = [p.name for p in registry_dir.glob("*.json") if p.is_file()]
    data = registry_dir / "data"
    if data.is_dir():
        rels += [p.relative_to(registry_dir).as_posix() for p in data.rglob("*")
                 if p.is_file() and not p.name.startswith(".")]
    return sorted(rels)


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
    platform and package fields are filled in when absent (see make_provenance). Any
    error raises RegistryError before the existing file or manifest is touched.
    """
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    path = registry_dir / f"{name}.json"
    prov = dict(provenance)
    missing = [k for k in ("config", "seeds", "data_sha256") if k not in prov]
    if missing:
        raise RegistryError(path, "$.provenance", f"missing {missing} (experiment config, "
                                                  f"seeds and data hash are required)")
    auto = make_provenance()
    for k in ("git_commit", "git_dirty", "python", "platform", "packages"):
        prov.setdefault(k, auto[k])
    doc = _to_registry_json({"name": name, "schema_version": schema_version,
                             "provenance": prov, "values": dict(values),
                             "tolerances": dict(tolerances or {})}, path)
    errors = validate_document(doc, name, registry_dir=registry_dir, path=path)
    if errors:
        raise errors[0]
    text = canonical_dumps(doc)
    if json.loads(text) != doc:  # pragma: no cover - canonical form must round-trip
        raise RegistryError(path, "$", "canonical serialisation does not round-trip")
    data = text.encode("ascii")
    read_manifest(registry_dir)  # a corrupt manifest aborts before anything is written
    _atomic_write(path, data)
    _update_manifest(registry_dir, {path.name: bytes_sha256(data)})
    return path


def write_data_file(relpath: str, data: bytes, *, registry_dir: Path | None = None) -> Path:
    """Write a committed data file ``registries/data/<relpath>`` and hash it in the manifest."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    rel = Path("data") / relpath
    if rel.is_absolute() or ".." in rel.parts:
        raise RegistryError(registry_dir / rel, None, "data path must stay under registries/data/")
    read_manifest(registry_dir)
    _atomic_write(registry_dir / rel, data)
    _update_manifest(registry_dir, {rel.as_posix(): bytes_sha256(data)})
    return registry_dir / rel


def _regen_hint(name: str) -> str:
    return f"create it with `python verify.py --regenerate {name}`"


def _verify_file(path: Path, name: str, registry_dir: Path,
                 manifest: Mapping[str, str] | None) -> tuple[dict | None, list[RegistryError]]:
    """Parse -> schema -> manifest hash; all problems of one registry file."""
    try:
        doc = _load_json(path)
    except RegistryError as exc:
        return None, [exc]
    errors = validate_document(doc, name, registry_dir=registry_dir, path=path)
    if manifest is not None:
        digest = file_sha256(path)
        recorded = manifest.get(path.name)
        mpath = _manifest_path(registry_dir)
        if recorded is None:
            errors.append(RegistryError(path, None, f"not listed in {_display(mpath)} "
                                                    f"(written by hand? {_regen_hint(name)})"))
        elif recorded != digest:
            errors.append(RegistryError(path, None, f"sha256 {digest[:12]}… does not match "
                                                    f"{_display(mpath)} ({recorded[:12]}…): "
                                                    f"edited since it was written; "
                                                    f"regenerate with `python verify.py "
                                                    f"--regenerate {name}`"))
    return doc, errors


def read_registry(name: str, *, registry_dir: Path | None = None) -> RegistryDoc:
    """Read and verify a registry (JSON, envelope + per-registry schema, manifest hash).

    Raises RegistryError naming the file and the JSON path of the first problem."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    path = registry_dir / f"{name}.json"
    if not path.is_file():
        raise RegistryError(path, None, f"registry {name!r} is missing; {_regen_hint(name)}")
    manifest = read_manifest(registry_dir)
    doc, errors = _verify_file(path, name, registry_dir, manifest)
    if errors:
        raise errors[0]
    assert doc is not None
    return RegistryDoc(name=doc["name"], schema_version=doc["schema_version"],
                       provenance=doc["provenance"], values=doc["values"],
                       tolerances=doc["tolerances"], path=path, sha256=file_sha256(path))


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
            *, limit: int = 10) -> Diff:
    """Leafwise comparison of ``expected`` (frozen) with ``actual`` (recomputed).

    Numbers agree when |a−e| ≤ atol + rtol·|e| (tolerance looked up by path);
    everything else (strings, bools, null, structure) must be equal."""
    tolerances = tolerances or {}
    stats = {"n": 0, "bad": 0, "abs": 0.0, "rel": 0.0}
    found: list[Mismatch] = []

    def bad(m: Mismatch) -> None:
        stats["bad"] += 1
        if len(found) < limit:
            found.append(m)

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


def _make_writer_decorator(reg: ClaimRegistry, name: str, *, description: str = ""):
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
    return _make_writer_decorator(REGISTRY, name, description=description)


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
        payload = recompute(n, ctx, registry=registry)
        prov = make_provenance(config=payload.config, seeds=payload.seeds,
                               data_sha256=payload.data_sha256)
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
    fresh_values = _to_registry_json(dict(fresh.values), frozen.path, "$.values")
    fresh_config = _to_registry_json(dict(fresh.config), frozen.path, "$.provenance.config")
    fresh_data = _to_registry_json(fresh.data_sha256, frozen.path, "$.provenance.data_sha256")
    diff = compare(frozen.values, fresh_values, frozen.tolerances)
    frozen_data = frozen.provenance.get("data_sha256")
    data_ok = None if frozen_data is None or fresh_data is None else frozen_data == fresh_data
    return RegistryComparison(diff, frozen, fresh,
                              config_matches=frozen.provenance.get("config") == fresh_config,
                              data_matches=data_ok)


# --------------------------------------------------------------------------- check_all


@dataclass
class CheckReport:
    errors: list[RegistryError] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    registries: list[str] = field(default_factory=list)   # names checked

    @property
    def ok(self) -> bool:
        return not self.errors


def check_all(registry_dir: Path | None = None, claims: Iterable[Any] | None = None,
              writers: Mapping[str, Any] | None = None) -> CheckReport:
    """Validate every registry, schema and the manifest without recomputing anything.

    Errors: unparsable/invalid schema, registry failing its schemas, manifest entries
    missing/mismatching/unlisted, a registry a claim reads that does not exist, a
    writer without a schema. Warnings: registries no claim reads."""
    registry_dir = Path(registry_dir or DEFAULT_REGISTRY_DIR)
    if claims is None or writers is None:
        from theorems import load_claims
        load_claims()
        claims = REGISTRY if claims is None else claims
        writers = REGISTRY.writers if writers is None else writers
    claims = list(claims)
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
    if manifest is not None:
        if covered and not mpath.is_file():
            rep.errors.append(RegistryError(mpath, None, "missing, but registries exist; "
                                                         "regenerate them"))
        for rel in sorted(set(manifest) - set(covered)):
            rep.errors.append(RegistryError(mpath, None, f"lists {rel}, which does not exist"))
        for rel in covered:
            if rel.endswith(".json") and "/" not in rel:
                continue  # registries are checked below
            if rel not in manifest:
                rep.errors.append(RegistryError(registry_dir / rel, None, f"not listed in {MANIFEST_NAME}"))
            elif file_sha256(registry_dir / rel) != manifest[rel]:
                rep.errors.append(RegistryError(registry_dir / rel, None,
                                                f"sha256 does not match {MANIFEST_NAME}"))
    names = [rel[:-5] for rel in covered if rel.endswith(".json") and "/" not in rel]
    for name in names:
        _, errs = _verify_file(registry_dir / f"{name}.json", name, registry_dir, manifest)
        rep.errors.extend(errs)
        rep.registries.append(name)
    read_by: dict[str, list[str]] = {}
    for c in claims:
        if getattr(c, "registry", None):
            read_by.setdefault(c.registry, []).append(c.id)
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


def cached_arrays(name: str, config: Mapping[str, Any], compute: Callable[[], Mapping[str, Any]],
                  *, cache_dir: Path, log: Callable[[str], None] | None = None) -> CachedData:
    """The one data cache: ``<cache_dir>/<name>/<config hash>.npz`` (+ ``.json`` sidecar
    with the config and content hash). ``compute()`` returns named arrays; a cache
    entry whose content hash does not match its sidecar is recomputed, never trusted."""
    key = config_hash(config)
    d = Path(cache_dir) / name
    npz, side = d / f"{key[:20]}.npz", d / f"{key[:20]}.json"
    if npz.is_file() and side.is_file():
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
    if log:
        log(f"computing {name} (config {key[:12]})")
    arrays = {k: np.asarray(v) for k, v in dict(compute()).items()}
    digest = arrays_sha256(arrays)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _atomic_write(npz, buf.getvalue())
    _atomic_write(side, canonical_dumps({"name": name, "config_hash": key, "sha256": digest,
                                         "config": _to_registry_json(config, side)}).encode())
    return CachedData(arrays, digest, npz, key, False)
