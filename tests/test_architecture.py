"""ARCHITECTURE.md keeps its module list true: every ``.py`` module of ``topogates/``
(with ``topogates/envs/``), ``theorems/`` and ``audits/`` is named there, every module
it names exists, and it states the one-way flow and where a new claim goes."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "ARCHITECTURE.md"
PACKAGES = ("topogates", "theorems", "audits")
#: a backticked module path, e.g. `topogates/envs/grid.py`
NAMED = re.compile(r"`((?:%s)/[\w/]+\.py)`" % "|".join(PACKAGES))


def _modules_on_disk() -> set[str]:
    return {p.relative_to(ROOT).as_posix() for pkg in PACKAGES
            for p in (ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts}


def _named() -> set[str]:
    return set(NAMED.findall(DOC.read_text(encoding="utf-8")))


def test_every_module_is_named_in_architecture_md():
    missing = sorted(_modules_on_disk() - _named())
    assert not missing, f"ARCHITECTURE.md does not name these modules (one line each): {missing}"


def test_every_module_named_in_architecture_md_exists():
    gone = sorted(m for m in _named() if not (ROOT / m).is_file())
    assert not gone, f"ARCHITECTURE.md names modules that do not exist: {gone}"


def test_each_module_has_exactly_one_line():
    text = DOC.read_text(encoding="utf-8")
    lines = [ln for ln in text.splitlines() if ln.startswith("- `") and NAMED.match(ln[2:])]
    heads = [NAMED.match(ln[2:]).group(1) for ln in lines]
    assert len(heads) == len(set(heads)), "a module has more than one line in ARCHITECTURE.md"
    assert set(heads) == _modules_on_disk()


def test_flow_and_new_claim_recipe_are_stated():
    text = DOC.read_text(encoding="utf-8")
    flow = ["envs", "trajectories", "carrier", "embedding", "shells", "persistence", "gates",
            "planner", "registries", "verify / report"]
    assert re.search(r"\s*→\s*".join(map(re.escape, flow)), text), "the one-way flow line"
    for needle in ("@claim(", "Evidence", "enforce_control", "must-FAIL", "@registry_writer",
                   "THEOREM_MODULES"):
        assert needle in text, needle
