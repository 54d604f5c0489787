"""Stored values re-derived (issue #13 item 5): shared helpers of the registry claims.

Every number a PASS or REFUTED verdict rests on is recomputed on each run of
``verify.py --all`` (mode "all") and compared with the frozen registry; a stored value
that differs from its recomputation makes the claim FAIL, naming the JSON path::

    $.values.elbow_counterexample.tau: frozen 4.0, recomputed 5.0

Three ways a claim does it, cheapest first:

* it already recomputes (part of) what the writer produces: compare that with the frozen
  subtree (:func:`compare_values`, no second computation);
* the stored value is derived from other stored values (a pin's τ from its spectrum, a
  pooled share from per-episode counts): re-derive it with the independent code and compare
  (:func:`compare_values` on the re-derived tree);
* the writer is cheap: re-run it and compare the whole registry under its frozen
  tolerances (:func:`full_check`, ``theorems.store.check_against_registry``, memoised per
  process on the registry file's sha256, so several claims reading one registry run it once).

In mode "quick" a claim may read frozen values without recomputing them; it then says so
(:func:`quick_note`). Mismatch paths are always given as ``$.values....`` (``compare``
walks ``values`` from ``$``; :func:`values_path` adds the prefix).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

from theorems.claims import Evidence
from theorems.store import Diff, compare

__all__ = ["values_path", "describe", "compare_values", "compare_at", "provenance_diff", "merge",
           "full_check", "quick_note", "mismatch_evidence", "stamp", "clear_memo", "FLOAT_TOL",
           "with_float_tol", "as_registry_json", "edited_registry_copy"]

VALUES = "$.values"


def values_path(path: str) -> str:
    """A mismatch path of ``compare`` (``$.a.b``, relative to ``values``) as a path in the
    registry document (``$.values.a.b``); paths already under ``$.values`` or
    ``$.provenance`` are kept."""
    for root in (VALUES, "$.provenance"):
        if path == root or path.startswith(root + ".") or path.startswith(root + "["):
            return path
    if path == "$":
        return VALUES
    if path.startswith("$"):
        return VALUES + path[1:]
    return f"{VALUES}.{path}"


def _short(x: Any) -> str:
    s = repr(x)
    return s if len(s) <= 80 else s[:77] + "..."


def describe(diff: Diff, *, limit: int = 6) -> str:
    """One line per mismatch: "$.values.<path>: frozen <x>, recomputed <y> (<reason>)"."""
    if diff.ok:
        return f"all {diff.n_compared} stored values match their recomputation"
    lines = [f"{diff.n_differ}/{diff.n_compared} stored values differ from their recomputation"]
    for m in diff.mismatches[:limit]:
        lines.append(f"{values_path(m.path)}: frozen {_short(m.expected)}, recomputed "
                     f"{_short(m.actual)} ({m.reason})")
    if diff.n_differ > min(limit, len(diff.mismatches)):
        lines.append(f"... {diff.n_differ - min(limit, len(diff.mismatches))} more")
    return "\n".join(lines)


def compare_values(frozen_values: Mapping, fresh: Mapping, tolerances: Mapping | None = None,
                   *, keys: Iterable[str] | None = None) -> Diff:
    """Compare the frozen ``values`` restricted to the top-level ``keys`` (default: the keys
    of ``fresh``) with ``fresh``; paths and tolerance keys stay relative to ``values``. A key
    of ``fresh`` absent from the frozen values is a mismatch ("not in expected")."""
    keys = list(fresh) if keys is None else list(keys)
    exp = {k: frozen_values[k] for k in keys if k in frozen_values}
    act = {k: fresh[k] for k in keys if k in fresh}   # a key on one side only is reported
    return compare(exp, act, tolerances or {})


def compare_at(frozen_values: Mapping, prefix: Iterable[str], fresh_sub: Mapping,
               tolerances: Mapping | None = None) -> Diff:
    """Compare the entries of ``fresh_sub`` (a mapping) with the frozen subtree at ``prefix``
    (e.g. ``("tasks",)``) restricted to the same keys — for a claim that recomputes only some
    entries (``--quick``: one task). A key of ``fresh_sub`` missing from the frozen subtree
    is a mismatch; paths and tolerance keys stay relative to ``values``."""
    prefix = list(prefix)
    cur: Any = frozen_values
    for p in prefix:
        cur = cur.get(p, {}) if isinstance(cur, Mapping) else {}
    exp: Any = {k: cur[k] for k in fresh_sub if isinstance(cur, Mapping) and k in cur}
    act: Any = dict(fresh_sub)
    for p in reversed(prefix):
        exp, act = {p: exp}, {p: act}
    return compare(exp, act, tolerances or {})


def provenance_diff(doc, key: str, fresh: Any) -> Diff:
    """``doc.provenance[key]`` (e.g. ``data_sha256``) against ``fresh``, restricted to the
    keys of ``fresh`` when both are mappings; paths ``$.provenance.<key>...``."""
    import dataclasses
    frozen = (doc.provenance or {}).get(key)
    if isinstance(frozen, Mapping) and isinstance(fresh, Mapping):
        frozen = {k: frozen[k] for k in fresh if k in frozen}
    d = compare(frozen, fresh)
    root = f"$.provenance.{key}"
    return dataclasses.replace(d, mismatches=tuple(dataclasses.replace(m, path=root + m.path[1:])
                                                   for m in d.mismatches))


def merge(*diffs: Diff) -> Diff:
    """One Diff from several (counts added, mismatches concatenated in order)."""
    diffs = [d for d in diffs if d is not None]
    if not diffs:
        return Diff(0, 0, 0.0, 0.0, ())
    return Diff(n_compared=sum(d.n_compared for d in diffs), n_differ=sum(d.n_differ for d in diffs),
                max_abs=max(d.max_abs for d in diffs), max_rel=max(d.max_rel for d in diffs),
                mismatches=tuple(m for d in diffs for m in d.mismatches))


#: float round-off allowed when a stored tree is compared with its live recomputation and
#: the registry froze no tolerance (exact): summation order, BLAS and numpy versions move
#: the last digits (observed ≤ 3e-8 relative on the gate readout), nothing else does
FLOAT_TOL = {"**": {"atol": 1e-9, "rtol": 1e-6}}


def with_float_tol(tolerances: Mapping | None) -> dict:
    """:data:`FLOAT_TOL` under the registry's own tolerances (which take precedence)."""
    return {**FLOAT_TOL, **dict(tolerances or {})}


def as_registry_json(values: Any, path) -> Any:
    """``values`` converted as a writer's are before they are stored (numpy → JSON types)."""
    from theorems.store import to_registry_json
    return to_registry_json(values, path, "$.values")


_FULL: dict = {}


def clear_memo() -> None:
    _FULL.clear()


def full_check(name: str, ctx):
    """``store.check_against_registry(name, ctx)`` memoised per process on (registry file
    bytes, registry dir, cache dir): the writer runs once however many claims read the
    registry, and again when the file changes. Returns the RegistryComparison."""
    from theorems.store import check_against_registry, file_sha256
    path = ctx.registry_dir / f"{name}.json"
    try:
        digest = file_sha256(path)
    except FileNotFoundError:
        digest = None
    key = (name, str(ctx.registry_dir), str(ctx.cache_dir), digest)
    if key not in _FULL:
        ctx.log(f"re-running the writer of registry {name} (stored values re-derived)")
        _FULL[key] = check_against_registry(name, ctx)
    return _FULL[key]


def quick_note(what: str) -> str:
    return f"quick mode: {what} read from the frozen registry without recomputation"


def stamp(diff: Diff | None, *, how: str, quick_what: str | None = None) -> str:
    """The evidence line on the stored values: what was re-derived and that it matched,
    or (``diff`` None) which frozen values quick mode read as they are."""
    if diff is None:
        return quick_note(quick_what or "the stored values")
    return f"{how}: {describe(diff)}" if diff.ok else describe(diff)


def mismatch_evidence(diff: Diff, *, registry: str, how: str, tried: str | None = None,
                      details: Mapping | None = None, counterexample: Any = None) -> Evidence:
    """FAIL: the frozen registry does not hold what its recomputation gives."""
    text = describe(diff)
    return Evidence(passed=False,
                    measured={"stored values re-derived": text},
                    tried=tried or f"{diff.n_compared} stored values of registry {registry} re-derived ({how})",
                    counterexample=counterexample,
                    explanation=(f"registry {registry}: a stored value the verdict rests on differs from "
                                 f"its recomputation ({how}); regenerate it (`python verify.py "
                                 f"--regenerate {registry}`) if the code changed on purpose, else the "
                                 f"file was edited.\n{text}"),
                    details={**dict(details or {}), "registry_diff": diff.to_json()})


def edited_registry_copy(src_dir, dst_dir, name: str, edit) -> Path:
    """The issue's attack, for tests: copy the registries ``src_dir`` to ``dst_dir``, apply
    ``edit(values)`` to registry ``name`` in place, write it back canonically and refresh
    its line of MANIFEST.sha256 (so the sha256 check passes). Returns ``dst_dir``."""
    import json
    import shutil
    from pathlib import Path
    from theorems.store import MANIFEST_NAME, bytes_sha256, canonical_dumps
    src_dir, dst_dir = Path(src_dir), Path(dst_dir)
    shutil.copytree(src_dir, dst_dir)
    path = dst_dir / f"{name}.json"
    doc = json.loads(path.read_text(encoding="utf-8"))
    edit(doc["values"])
    data = canonical_dumps(doc).encode("ascii")
    path.write_bytes(data)
    mpath = dst_dir / MANIFEST_NAME
    lines = mpath.read_text(encoding="ascii").splitlines()
    mpath.write_text("".join((f"{bytes_sha256(data)}  {path.name}" if ln.endswith(f"  {path.name}") else ln)
                             + "\n" for ln in lines), encoding="ascii")
    return dst_dir
