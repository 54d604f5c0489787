"""The paper's claims as tests: every registered property claim (kind containing 'P')
must be PASS, REFUTED (with its pinned counterexample) or INCONCLUSIVE (with its reason); plus consistency of
the registry with CLAIMS.md, the code paths and the registries it names.

The hypothesis budget follows the active profile (HYPOTHESIS_PROFILE, default 'dev').
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import theorems
from theorems.claims import (INVENTORY, SHARED_CLAIMS_MD, Context, Verdict, declared_claims,
                             parse_claims_md, read_inventory, resolve_code_path, run_claim)

ROOT = Path(__file__).resolve().parents[1]
CLAIMS = theorems.load_claims()
P_CLAIMS = [c.id for c in CLAIMS if "P" in c.kinds]
ALL_CLAIMS = [c.id for c in CLAIMS]


def test_registry_loaded():
    """Always collected, so pytest never exits 5 when no claim is registered yet."""
    assert CLAIMS is theorems.CLAIMS
    loaded = theorems.loaded_modules()
    assert all(m in theorems.THEOREM_MODULES for m in loaded)
    assert len(set(ALL_CLAIMS)) == len(ALL_CLAIMS)
    assert not CLAIMS.problems(d.id for d in declared_claims()), CLAIMS.problems()


@pytest.fixture(scope="module")
def claims_ctx(tmp_path_factory):
    return Context(seed=0, mode="quick", registry_dir=ROOT / "registries",
                   cache_dir=tmp_path_factory.mktemp("claims-cache"), quiet=True)


@pytest.mark.claim(param="claim_id", expect=("PASS", "REFUTED", "INCONCLUSIVE"))
@pytest.mark.parametrize("claim_id", P_CLAIMS)
def test_property_claim(claim_id, claims_ctx):
    r = run_claim(CLAIMS[claim_id], claims_ctx)
    e = r.evidence
    if r.verdict is Verdict.SKIP:
        pytest.skip(f"{claim_id}: {e.skip_reason}")
    assert r.verdict in (Verdict.PASS, Verdict.REFUTED, Verdict.INCONCLUSIVE), (
        f"{claim_id} {r.verdict.value}: {r.error or ''} {e.explanation if e else ''}\n"
        f"measured={e.measured if e else None!r}\ncounterexample="
        f"{json.dumps(e.counterexample) if e and e.counterexample is not None else None}\n"
        f"{(e.details or {}).get('traceback', '') if e else ''}")
    if r.verdict is Verdict.REFUTED:
        assert e.counterexample is not None, f"{claim_id}: REFUTED without a counterexample"
    elif r.verdict is Verdict.INCONCLUSIVE:
        assert e.inconclusive["category"] and e.inconclusive["reason"], claim_id
    else:
        assert e.tried, f"{claim_id}: PASS must say how much was tried"


def test_inventory_agrees_with_claims_md():
    vendored = read_inventory(INVENTORY)
    assert len(vendored) == len(set(vendored))
    if not SHARED_CLAIMS_MD.is_file():
        pytest.skip(f"{SHARED_CLAIMS_MD} not present; using the vendored inventory")
    shared = [r.id for r in parse_claims_md(SHARED_CLAIMS_MD.read_text(encoding="utf-8"))]
    assert vendored == shared, (
        f"theorems/claims_inventory.txt is out of date with {SHARED_CLAIMS_MD}: "
        f"missing {sorted(set(shared) - set(vendored))}, extra {sorted(set(vendored) - set(shared))}")


@pytest.mark.parametrize("claim_id", ALL_CLAIMS or ["<none registered>"])
def test_claim_declaration(claim_id):
    """Kind agrees with CLAIMS.md; code paths resolve; a named registry has a schema."""
    if claim_id not in CLAIMS:
        assert not ALL_CLAIMS
        return
    c = CLAIMS[claim_id]
    declared = {d.id: d for d in declared_claims()}
    if claim_id in declared and declared[claim_id].kind:
        assert c.kind == declared[claim_id].kind, (
            f"{claim_id}: kind {c.kind!r} but CLAIMS.md says {declared[claim_id].kind!r}")
    for path in c.code:
        obj, err = resolve_code_path(path)
        if err and "importing" in err and not err.split()[1].startswith(("topogates", "theorems")):
            pytest.skip(f"{path}: optional dependency missing ({err})")
        assert err is None, f"{claim_id}: code path {err}"
    if c.registry:
        schema = ROOT / "registries" / "schemas" / f"{c.registry}.schema.json"
        assert schema.is_file(), f"{claim_id}: no schema {schema}"


def test_theorems_import_without_torch_or_mujoco():
    code = ("import sys, theorems; theorems.load_claims(); "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'mujoco')); "
            "print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, f"importing theorems pulled in {proc.stdout}{proc.stderr}"
