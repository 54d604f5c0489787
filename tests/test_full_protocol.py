"""``verify.py --full``: the paper protocol's evaluation stage, run small, into its own registries."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from audits import full_protocol as fp
from theorems import store
from theorems.claims import Context

ROOT = Path(__file__).resolve().parent.parent
RATES = {"gym planner": 5000.0, "ogbench planner": 4000.0}


def test_the_paper_experiments_are_the_frozen_ones_at_the_papers_evaluation_size():
    from theorems import t5_cascade as t5
    exps = fp.paper_experiments()
    assert list(exps) == ["ogbench_pointmaze_success", "pointmaze_success"]     # the paper's env first
    for name, exp in exps.items():
        full = t5.FULL_OGBENCH if exp.backend == "ogbench" else t5.FULL
        assert exp.seeds == (0, 1, 2, 3, 4) and exp.episodes == 50
        # the same D⁺, carriers, planners and conditions as the frozen registry (shared cache entries)
        assert (exp.n_success, exp.data_seed, exp.conditions, exp.mazes, exp.tasks, exp.horizon) == \
            (full.n_success, full.data_seed, full.conditions, full.mazes, full.tasks, full.horizon)
    sub = fp.paper_experiments(["giant", "medium"], [3, 1])
    assert all(e.mazes == ("medium", "giant") and e.tasks == (1, 3) for e in sub.values())   # canonical order
    with pytest.raises(ValueError, match="--mazes: unknown maze 'huge'"):
        fp.paper_experiments(["huge"])
    with pytest.raises(ValueError, match="--tasks: unknown task 6"):
        fp.paper_experiments(None, [6])


def test_the_run_size_agrees_with_the_dry_runs_evaluation_stages():
    size = fp.run_size(fp.paper_experiments(), RATES)
    stages = {s.name.split(" (")[0]: s for s in fp.stages() if s.name.startswith("evaluation")}
    og, gym = size["rows"]
    assert og["episodes"] == stages["evaluation, OGBench position"].episodes == 3 * 5 * 5 * 50
    assert gym["episodes"] == stages["evaluation, gymnasium-robotics position + state"].episodes
    assert og["env_steps"] == stages["evaluation, OGBench position"].env_steps
    assert gym["env_steps"] == stages["evaluation, gymnasium-robotics position + state"].env_steps
    assert size["core_hours"] == pytest.approx(og["env_steps"] / 4000 / 3600 + gym["env_steps"] / 5000 / 3600)
    text = fp.render_run(size, 2)
    assert "3,750 episodes" in text and "not run (projected only" in text


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setattr(fp, "SEEDS", 1)
    monkeypatch.setattr(fp, "EPISODES", 2)


def _manifest(d: Path) -> dict:
    return store.read_manifest(d)


def test_a_small_full_run_writes_valid_registries_apart_from_the_committed_ones(tiny, pointmaze_ctx, tmp_path):
    """One seed group × 2 episodes of medium task 1 on both backends: the registries validate
    against their schemas (copied beside them), record the experiment that ran, are listed in
    their own manifest, and the committed registries are untouched; a second run writes the
    same bytes."""
    committed = (ROOT / "registries" / store.MANIFEST_NAME).read_bytes()
    full = tmp_path / "full"
    ctx = Context(mode="regenerate", registry_dir=full, cache_dir=pointmaze_ctx.cache_dir, quiet=True)
    printed = []
    written = fp.run(ctx, mazes=["medium"], tasks=[1], out=printed.append, rates=RATES)
    assert [n for n, _, _ in written] == ["ogbench_pointmaze_success", "pointmaze_success"]
    assert "2 episodes" in printed[0] and "medium × tasks 1 × 1 seeds" in printed[0]
    assert printed[0].splitlines()[0].endswith(f"into {full}")
    man = _manifest(full)
    for name, path, digest in written:
        doc = store.read_registry(name, registry_dir=full)          # validates schema + manifest
        exp = doc.provenance["config"]["experiment"]
        assert exp["seeds"] == [0] and exp["episodes"] == 2 and exp["mazes"] == ["medium"] and exp["tasks"] == [1]
        assert doc.provenance["seeds"]["eval_seed_groups"] == [0]
        assert doc.provenance["code_sha256"] == store.writer_code_sha256(
            __import__("theorems.t5_cascade", fromlist=["x"]).write_pointmaze_success)
        conds = ["position"] if name.startswith("ogbench") else ["position", "state"]
        assert sorted(doc.values["tasks"]) == sorted(f"{c}/medium/1" for c in conds)
        assert man[path.name] == digest and f"schemas/{name}.schema.json" in man
    assert (ROOT / "registries" / store.MANIFEST_NAME).read_bytes() == committed
    again = fp.run(ctx, mazes=["medium"], tasks=[1], out=lambda s: None, rates=RATES)
    assert [d for _, _, d in again] == [d for _, _, d in written]


def test_a_full_run_whose_values_break_the_schema_writes_nothing(tiny, pointmaze_ctx, tmp_path, monkeypatch):
    from theorems import t5_cascade as t5
    real = t5.success_values
    monkeypatch.setattr(t5, "success_values", lambda run, **kw: {**real(run, **kw), "alpha": 0.9})
    full = tmp_path / "full"
    ctx = Context(mode="regenerate", registry_dir=full, cache_dir=pointmaze_ctx.cache_dir, quiet=True)
    with pytest.raises(store.RegistryError, match="alpha"):
        fp.run(ctx, mazes=["medium"], tasks=[1], out=lambda s: None, rates=RATES)
    assert not list(full.glob("*.json"))


def test_full_refuses_the_committed_registries(tmp_path):
    ctx = Context(mode="regenerate", registry_dir=ROOT / "registries", cache_dir=tmp_path, quiet=True)
    with pytest.raises(ValueError, match="the committed registries"):
        fp.run(ctx, mazes=["medium"], tasks=[1], out=lambda s: None, rates=RATES)


def test_copy_schemas_copies_bytes_and_refuses_its_source(tmp_path):
    paths = store.copy_schemas(["pointmaze_success"], tmp_path / "full")
    assert [p.name for p in paths] == [store.ENVELOPE_SCHEMA_NAME, "pointmaze_success.schema.json"]
    for p in paths:
        assert p.read_bytes() == (ROOT / "registries" / "schemas" / p.name).read_bytes()
    with pytest.raises(ValueError, match="source directory itself"):
        store.copy_schemas(["pointmaze_success"], ROOT / "registries")
    json.loads(paths[1].read_text())
