"""pytest configuration shared by every test module.

Hypothesis profiles (defined once in theorems/properties.py so that verify.py uses the
same ones): ``dev`` (30 examples), ``ci`` (derandomized, no deadline, print_blob,
100 examples), ``thorough`` (2000 examples, no deadline). Select one with
``HYPOTHESIS_PROFILE=ci pytest``; the default is ``dev``. ``run_property`` reads the
active profile's ``max_examples`` when a Context does not set one.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from theorems.properties import load_profile_from_env, register_profiles  # noqa: E402

register_profiles()
HYPOTHESIS_PROFILE = load_profile_from_env("HYPOTHESIS_PROFILE", default="dev")


#: the values schema of the toy registry the harness tests write ('x', 'shares', 'label')
TOY_VALUES_SCHEMA = {
    "type": "object",
    "required": ["x", "shares", "label"],
    "additionalProperties": False,
    "properties": {
        "x": {"type": "number"},
        "shares": {"type": "array", "items": {"type": "number"}, "minItems": 1},
        "label": {"type": "string"},
    },
}


def toy_registry_dir(tmp_path: Path, values_schema: dict = TOY_VALUES_SCHEMA, name: str = "toy") -> Path:
    """``tmp_path/registries`` with the real envelope schema and a schema for registry ``name``
    (shared by test_harness, test_store_hardening and test_cli_hardening)."""
    import json
    import shutil
    from theorems import store
    d = tmp_path / "registries"
    (d / "schemas").mkdir(parents=True)
    envelope = ROOT / "registries" / "schemas" / store.ENVELOPE_SCHEMA_NAME
    shutil.copy(envelope, d / "schemas" / envelope.name)
    (d / "schemas" / f"{name}.schema.json").write_text(
        json.dumps(store.schema_template(name, values_schema), indent=1))
    return d


def pytest_report_header(config):
    return f"hypothesis profile: {HYPOTHESIS_PROFILE}"


@pytest.fixture
def harness_ctx(tmp_path):
    """A quiet quick-mode Context whose registries and cache live under tmp_path."""
    from theorems.claims import Context
    return Context(seed=0, mode="quick", registry_dir=tmp_path / "registries",
                   cache_dir=tmp_path / "cache", quiet=True)


@pytest.fixture(scope="session")
def pointmaze_ctx(tmp_path_factory):
    """A quick Context on the repository's registries (read only) and PointMaze data.

    Data: the repository's cache ``.cache/`` when it holds the D⁺ of the gate experiment
    (``verify.py --all`` made it). Otherwise (a clean checkout, CI) the fixture generates it
    exactly as ``verify.py --all`` would, into a session temporary cache (tests write only
    to tmp paths): the OGBench-style oracle D⁺ of ``theorems.t3_gates.GATE_EXP`` (200
    successful trajectories per task on medium, large and giant, data seed 0) and the
    position carriers — about 45 s from empty on 2 cores (8 s medium, 11 s large, 20 s
    giant, 5 s carriers), bit-identical to the data the frozen registries record (their
    provenance holds the content hashes; the registry comparisons of the tests check it)."""
    import time
    from theorems.claims import Context, SkipClaim
    import theorems.t3_gates as t3g
    c = Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=ROOT / ".cache",
                quiet=True)
    try:
        t3g._data(c)
        return c
    except SkipClaim:
        pass
    cache = tmp_path_factory.mktemp("pointmaze_cache")
    t0 = time.perf_counter()
    gen = Context(seed=0, mode="all", registry_dir=ROOT / "registries", cache_dir=cache, quiet=True)
    t3g._data(gen)                  # D⁺ + carriers into the temporary cache; no registry is touched
    print(f"\npointmaze_ctx: generated the PointMaze D⁺ and carriers in {time.perf_counter() - t0:.0f} s "
          f"({cache})", file=sys.stderr)
    c = Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=cache, quiet=True)
    t3g._data(c)
    return c
