"""topogates.stages: per-stage wall time, exclusive of nested stages, per outermost claim."""
from __future__ import annotations

import pickle
import time

import numpy as np
import pytest

from topogates import stages
from theorems.claims import ClaimRegistry, Context, Evidence, Verdict, result_of, run_claim

CTL = {"what": "control", "result": "failed", "discriminates": True}


def _spin(seconds: float) -> None:
    t = time.perf_counter()
    while time.perf_counter() - t < seconds:
        pass


@stages.timed("data")
def _data_job(x):
    _spin(0.02)
    return x * 2


def test_nested_stages_are_exclusive_and_add_up_to_the_wall_time():
    stages.reset()
    t0 = time.perf_counter()
    with stages.stage("data"):
        _spin(0.05)
        with stages.stage("carriers"):
            _spin(0.08)
            with stages.stage("data"):        # the same stage nested: counted once
                _spin(0.03)
        _spin(0.02)
    wall = time.perf_counter() - t0
    p = stages.profile()
    assert list(p) == ["data", "carriers"]               # STAGES order
    assert p["carriers"] == pytest.approx(0.08, abs=0.02)
    assert p["data"] == pytest.approx(0.10, abs=0.03)
    assert sum(p.values()) == pytest.approx(wall, abs=1e-3)   # nothing counted twice or lost


def test_reset_zeroes_and_an_open_stage_counts_up_to_now():
    with stages.stage("shells"):
        _spin(0.02)
        stages.reset()
        _spin(0.02)
        p = stages.profile()
        assert p["shells"] == pytest.approx(0.02, abs=0.015)
    stages.reset()
    assert stages.profile() == {}


def test_unknown_stage_names_are_refused():
    with pytest.raises(ValueError, match="stage: one of"):
        with stages.stage("training"):
            pass
    with pytest.raises(ValueError, match="timed: one of"):
        stages.timed("misc")


def test_timed_keeps_the_function_picklable_and_named():
    assert stages.stage_of(_data_job) == "data" and stages.stage_of(len) is None
    assert _data_job.__name__ == "_data_job" and _data_job(3) == 6
    assert pickle.loads(pickle.dumps(_data_job)) is _data_job    # pool workers import it by name


def test_the_library_functions_are_tagged_with_their_stage():
    from theorems import t6_wasserstein, training, x_transfer
    from topogates import carrier, embedding, executor, gates, planner, shells
    from topogates.envs import diffdrive, ogbench_env, oracle
    want = {
        carrier.build_carrier: "carriers", embedding.train_embedding: "embedding",
        shells.shell_profile: "shells", gates.discover_gates: "gates",
        executor.train_gcbc: "executors", executor.rule_rollout_batch: "rollouts",
        executor.rule_rollout_lockstep: "rollouts", planner.rollout_batch: "rollouts",
        planner.rollout_lockstep: "rollouts", ogbench_env.rollout_batch: "rollouts",
        oracle.generate_many: "data", oracle._batch_job: "data", ogbench_env.generate_many: "data",
        ogbench_env._batch_job: "data", diffdrive.generate_many: "data", diffdrive._batch_job: "data",
        executor._replay_job: "data", x_transfer._job: "rollouts",
        training._embedding_job: "embedding", t6_wasserstein._train_executor_job: "executors",
    }
    assert {f.__qualname__: stages.stage_of(f) for f in want} == \
        {f.__qualname__: s for f, s in want.items()}


def test_fan_out_counts_its_wall_time_under_the_job_functions_stage():
    from topogates.fanout import map_jobs
    stages.reset()
    assert map_jobs(_data_job, [1, 2, 3], workers=1) == [2, 4, 6]
    assert stages.profile()["data"] == pytest.approx(0.06, abs=0.03)
    stages.reset()
    assert map_jobs(abs, [-1, 2], workers=1) == [1, 2] and stages.profile() == {}


def _registry():
    reg = ClaimRegistry()

    @reg.claim("Z.stage.inner", kind="E", paper="x", statement="y")
    def inner(ctx):
        from topogates import build_carrier
        rng = np.random.default_rng(0)
        trajs = [np.cumsum(rng.normal(0, 0.1, (60, 2)), axis=0) for _ in range(6)]
        build_carrier(trajs, k=6, allow_disconnected=True)
        return Evidence(passed=True, measured=1, tried="t", control=CTL)

    @reg.claim("Z.stage.outer", kind="E", paper="x", statement="y")
    def outer(ctx):
        r = result_of("Z.stage.inner", ctx, registry=reg)    # composes another claim
        with stages.stage("shells"):
            _spin(0.03)
        return Evidence(passed=r.verdict is Verdict.PASS, measured=2, tried="t", control=CTL)
    return reg


def test_a_claims_result_carries_its_stage_profile_and_a_composed_claim_keeps_one(tmp_path):
    reg = _registry()
    ctx = Context(mode="all", cache_dir=tmp_path, quiet=True)
    r = run_claim(reg["Z.stage.outer"], ctx)
    assert r.verdict is Verdict.PASS
    # the inner claim's carrier is part of the outer claim's profile (no reset in between)
    assert set(r.stages) == {"carriers", "shells"} and r.stages["shells"] >= 0.03
    assert sum(r.stages.values()) <= r.seconds + 1e-3
    j = r.to_json()
    assert j["stages"] == r.stages
    from audits.runner import stage_totals, summary_lines
    tot = stage_totals([r])
    assert set(tot) == {"carriers", "shells", "claim"}
    assert sum(tot.values()) == pytest.approx(r.seconds, abs=1e-2)
    assert any(line.startswith("claim time ") and "carriers" in line for line in summary_lines([r]))


def test_results_json_with_stages_is_valid_and_a_bad_stage_name_is_not():
    import json
    from pathlib import Path
    import jsonschema
    schema = json.loads((Path(__file__).resolve().parent.parent / "audits" / "results.schema.json").read_text())
    prop = schema["$defs"]["result"]["properties"]["stages"]
    jsonschema.validate({"data": 1.5, "shells": 0.0}, prop)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"training": 1.0}, prop)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"data": -1.0}, prop)
