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


def pytest_report_header(config):
    return f"hypothesis profile: {HYPOTHESIS_PROFILE}"


@pytest.fixture
def harness_ctx(tmp_path):
    """A quiet quick-mode Context whose registries and cache live under tmp_path."""
    from theorems.claims import Context
    return Context(seed=0, mode="quick", registry_dir=tmp_path / "registries",
                   cache_dir=tmp_path / "cache", quiet=True)


@pytest.fixture(scope="module")
def pointmaze_ctx():
    """A quick Context on the repository's registries and PointMaze data cache; skips the
    module when the cached PointMaze data (made by `verify.py --all`) is absent."""
    from theorems.claims import Context, SkipClaim
    import theorems.t3_gates as t3g
    c = Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=ROOT / ".cache",
                quiet=True)
    try:
        t3g._data(c)
    except SkipClaim as e:
        pytest.skip(str(e))
    return c
