"""The two PointMaze backends of the live claims (theorems.backends, issue 15): one claim on
both, the verdict of the paper's environment, disagreement reported; the data layer's
backend field; OGBench runs in the analysis frame end to end."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from theorems import backends as bk
from theorems.claims import ClaimRegistry, Context, Evidence, Verdict, run_claim
import theorems.pointmaze_data as pmd

CTL_OK = {"what": "negative control", "result": "failed", "discriminates": True}


def _registry(outcomes: dict, calls: list):
    """A one-claim registry whose check returns ``outcomes[backend]``."""
    reg = ClaimRegistry()

    @reg.claim("Z.dual", kind="E", paper="x", statement="y")
    @bk.on_backends
    def dual(ctx, **kw):
        calls.append((ctx.backend, kw.get("experiment")))
        return outcomes[ctx.backend]
    return reg


def _ev(passed=True, **kw):
    return Evidence(passed=passed, measured={"n": 1 if passed else 0}, tried="t", control=CTL_OK, **kw)


def test_names_and_registry_names():
    assert bk.PAPERS_ENV == "ogbench" and bk.BACKENDS[0] == bk.PAPERS_ENV
    assert bk.registry_name("anchoring", "gymrobotics") == "anchoring"
    assert bk.registry_name("anchoring", "ogbench") == "ogbench_anchoring"
    with pytest.raises(ValueError, match="backend"):
        bk.registry_name("anchoring", "mujoco")
    with pytest.raises(ValueError, match="backend"):
        Context(backend="gym")


def test_both_backends_run_paper_first_and_the_verdict_is_the_papers():
    calls: list = []
    reg = _registry({"ogbench": _ev(True), "gymrobotics": _ev(True)}, calls)
    r = run_claim(reg["Z.dual"], Context(mode="all"))
    assert [c[0] for c in calls] == ["ogbench", "gymrobotics"]
    assert r.verdict is Verdict.PASS
    m = r.evidence.measured
    assert set(m) == {bk.LABELS["ogbench"], bk.LABELS["gymrobotics"], "backends"}
    assert m["backends"].startswith("agree")
    assert set(r.evidence.details["backends"]) == {"ogbench", "gymrobotics"}


def test_disagreement_is_reported_and_the_paper_environment_decides():
    refuted = _ev(False, refuted=True, counterexample={"x": 1})
    inc = _ev(True, inconclusive={"category": "not_significant", "reason": "p = 0.4"})
    for ogb, gym, verdict in ((_ev(False), _ev(True), Verdict.FAIL), (_ev(True), refuted, Verdict.PASS),
                              (refuted, _ev(True), Verdict.REFUTED), (_ev(True), inc, Verdict.PASS),
                              (inc, refuted, Verdict.INCONCLUSIVE)):
        reg = _registry({"ogbench": ogb, "gymrobotics": gym}, [])
        r = run_claim(reg["Z.dual"], Context(mode="all"))
        assert r.verdict is verdict, (ogb, gym)
        assert r.evidence.measured["backends"].startswith("DISAGREE")
        assert "disagree" in r.evidence.explanation


def test_a_fail_on_the_second_backend_is_never_hidden():
    """A FAIL is a failed check (a registry that does not re-derive, a broken input), not a
    finding about the paper: it fails the claim whatever the paper's environment says."""
    for ogb in (_ev(True), _ev(False, refuted=True, counterexample={"x": 1}),
                _ev(True, inconclusive={"category": "premise", "reason": "r"}), Evidence.skip("no cache")):
        reg = _registry({"ogbench": ogb, "gymrobotics": _ev(False)}, [])
        r = run_claim(reg["Z.dual"], Context(mode="all"))
        assert r.verdict is Verdict.FAIL, ogb
        assert "FAILs on gymrobotics" in r.evidence.explanation


def test_inconclusive_and_skip_follow_the_paper_environment_with_its_name():
    inc = _ev(True, inconclusive={"category": "premise", "reason": "no switches"})
    reg = _registry({"ogbench": inc, "gymrobotics": _ev(True)}, [])
    r = run_claim(reg["Z.dual"], Context(mode="all"))
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["reason"].startswith("ogbench:")
    reg = _registry({"ogbench": Evidence.skip("no cache"), "gymrobotics": _ev(True)}, [])
    r = run_claim(reg["Z.dual"], Context(mode="all"))
    assert r.verdict is Verdict.SKIP and "ogbench" in r.evidence.skip_reason


def test_a_control_that_does_not_discriminate_is_enforced_per_backend():
    weak = dataclasses.replace(_ev(True), control={**CTL_OK, "discriminates": False})
    reg = _registry({"ogbench": _ev(True), "gymrobotics": weak}, [])
    r = run_claim(reg["Z.dual"], Context(mode="all"))
    assert r.verdict is Verdict.PASS
    assert "gymrobotics INCONCLUSIVE (cannot_discriminate)" in r.evidence.measured["backends"]


def test_one_backend_when_asked_by_ctx_or_by_the_experiment():
    calls: list = []
    reg = _registry({"ogbench": _ev(False), "gymrobotics": _ev(True)}, calls)
    r = run_claim(reg["Z.dual"], Context(mode="all", backend="gymrobotics"))
    assert r.verdict is Verdict.PASS and calls == [("gymrobotics", None)]
    calls.clear()
    r = run_claim(reg["Z.dual"], Context(mode="all"), experiment=pmd.LIVE_OGBENCH)
    assert r.verdict is Verdict.FAIL and calls == [("ogbench", pmd.LIVE_OGBENCH)]


def _raising_on_ogbench(exc: Exception, second: Evidence):
    """A one-claim registry whose check raises ``exc`` on OGBench and returns ``second``."""
    reg = ClaimRegistry()

    @reg.claim("Z.raise", kind="E", paper="x", statement="y")
    @bk.on_backends
    def check(ctx):
        if ctx.backend == "ogbench":
            raise exc
        return second
    return reg["Z.raise"]


def test_a_crash_on_either_backend_is_an_error_not_a_fallback():
    c = _raising_on_ogbench(ModuleNotFoundError("the 'ogbench' environment backend needs the package 'ogbench'"),
                            _ev(True))
    r = run_claim(c, Context(mode="all"))
    assert r.verdict is Verdict.FAIL and "ogbench" in (r.error or "")


# ---------------------------------------------------------------- the data layer's backend field
def test_experiment_backend_field_conditions_and_keys():
    assert "backend" not in pmd.LIVE.key()               # gymnasium-robotics keys unchanged
    assert pmd.LIVE_OGBENCH.key()["backend"] == "ogbench"
    assert pmd.LIVE_OGBENCH.conditions == ("position",)
    with pytest.raises(ValueError, match="backend"):
        pmd.Experiment(backend="mujoco")
    with pytest.raises(ValueError, match="'state' does not exist on the ogbench backend"):
        pmd.Experiment(backend="ogbench")                 # default conditions include 'state'
    assert pmd.experiments("ogbench") == (pmd.FULL_OGBENCH, pmd.LIVE_OGBENCH)
    assert pmd.experiments("gymrobotics") == (pmd.FULL, pmd.LIVE)
    # the same sizes on both backends, so the two compare
    for f in ("mazes", "tasks", "seeds", "episodes", "n_success", "data_seed"):
        assert getattr(pmd.FULL_OGBENCH, f) == getattr(pmd.FULL, f)
        assert getattr(pmd.LIVE_OGBENCH, f) == getattr(pmd.LIVE, f)


def test_frame_map_round_trips():
    from topogates.envs.ogbench_env import OGBenchGeometry
    rng = np.random.default_rng(0)
    for maze in ("medium", "large", "giant"):
        g = OGBenchGeometry.of(maze)
        p = rng.uniform(-4, 40, size=(50, 2))
        np.testing.assert_allclose(g.from_pointmaze_xy(g.to_pointmaze_xy(p)), p, rtol=0, atol=1e-12)
        c = g.cell_center(g.free_cells())                 # a cell centre maps to the same cell's centre
        np.testing.assert_allclose(g.to_pointmaze_xy(c), g.grid.cell_center(g.free_cells()), atol=1e-12)


def test_ogbench_run_end_to_end_in_the_frame(tmp_path):
    """Data → carrier → planner → OGBench rollouts through the data layer: OGBench's own
    success rule (radius 1.0 OGBench units = 0.25 in the frame) decides, and the stored
    episodes are in the gymnasium-robotics frame."""
    pytest.importorskip("ogbench")
    exp = pmd.Experiment(mazes=("medium",), tasks=(3,), seeds=(0,), episodes=3, n_success=20,
                         conditions=("position",), backend="ogbench", workers=1)
    ctx = Context(mode="all", cache_dir=tmp_path, quiet=True)
    run = pmd.load_run(ctx, exp, allow_compute=True)
    assert run.backend == "ogbench" and exp.steps("medium") == 1000      # OGBench's own horizon
    eps = run.episodes[("medium", 3, "position")]
    assert len(eps) == 3 and all(e["success"] for e in eps)
    from topogates.envs.pointmaze import MazeGeometry
    geom = MazeGeometry.of("medium")
    for e in eps:
        d = np.linalg.norm(e["states"] - e["goal"], axis=1)
        assert d[-1] <= 0.25 + 1e-9 and np.all(d[:-1] > 0.25 - 1e-9)
        cells = geom.cell_of(e["states"])                                  # in free cells, in the frame
        assert all(geom.is_free_cell(tuple(c)) for c in cells.tolist())
    again = pmd.load_run(ctx, exp, allow_compute=True, fresh=True)
    assert again.rollouts_reproduced is True                              # deterministic


def test_the_report_shows_both_backends_side_by_side():
    from audits.report import _backends_table
    reg = _registry({"ogbench": _ev(False, refuted=True, counterexample={"x": 1}), "gymrobotics": _ev(True)}, [])
    r = run_claim(reg["Z.dual"], Context(mode="all"))
    blocks = _backends_table([r])
    table = blocks[-1]
    assert len(table.rows) == 1 and len(table.head) == 7
    text = repr(table.rows[0])
    assert "REFUTED" in text and "PASS" in text and "no" in text
    single = run_claim(reg["Z.dual"], Context(mode="all", backend="gymrobotics"))
    assert _backends_table([single]) == []        # one backend only: not in the table


def test_a_skip_raised_on_one_backend_is_that_backends():
    from theorems.claims import SkipClaim
    r = run_claim(_raising_on_ogbench(SkipClaim("no OGBench cache"), _ev(False)), Context(mode="quick"))
    assert r.verdict is Verdict.FAIL                                  # the second's FAIL is not hidden
    assert r.evidence.details["backends"]["ogbench"]["skip_reason"] == "no OGBench cache"


def test_project_gives_one_backends_result_and_leaves_others_alone():
    inc = _ev(True, inconclusive={"category": "premise", "reason": "r"})
    reg = _registry({"ogbench": inc, "gymrobotics": _ev(True)}, [])
    r = run_claim(reg["Z.dual"], Context(mode="all"))
    assert r.verdict is Verdict.INCONCLUSIVE
    g = bk.project(r, "gymrobotics")
    assert g.verdict is Verdict.PASS and g.evidence.measured == {"n": 1} and g.evidence.inconclusive is None
    o = bk.project(r, "ogbench")
    assert o.verdict is Verdict.INCONCLUSIVE and o.evidence.inconclusive["category"] == "premise"
    single = run_claim(reg["Z.dual"], Context(mode="all", backend="gymrobotics"))
    assert bk.project(single, "ogbench") is single           # not a dual result: unchanged


def _no_instance_registry(absent: set, outcomes: dict, calls: list):
    """A one-claim registry whose statement has no instance on the backends in ``absent``."""
    reg = ClaimRegistry()

    @reg.claim("Z.frames", kind="E", paper="x", statement="y", registry="z_frames")
    @bk.on_backends(instance=lambda ctx: "no velocity block" if ctx.backend in absent else None,
                    registry_on=tuple(b for b in bk.BACKENDS if b not in absent))
    def frames(ctx, **kw):
        calls.append(ctx.backend)
        return outcomes[ctx.backend]
    return reg


def test_no_instance_on_the_papers_environment_lets_the_other_decide():
    """A statement without an instance on OGBench (decided from the env, e.g. T6's frame
    rules on an (x, y) observation) is not run there; the second backend decides and the
    evidence says why. The other way round the paper's environment decides as usual."""
    calls: list = []
    bad = _ev(False, refuted=True, counterexample={"x": 1})
    reg = _no_instance_registry({"ogbench"}, {"gymrobotics": bad}, calls)
    r = run_claim(reg["Z.frames"], Context(mode="all"))
    assert calls == ["gymrobotics"] and r.verdict is Verdict.REFUTED
    line = r.evidence.measured["backends"]
    assert "ogbench no instance" in line and "the verdict is that of gymrobotics" in line
    assert r.evidence.measured[bk.LABELS["ogbench"]] == "no instance: no velocity block"
    assert r.evidence.details["backends"]["ogbench"] == {"verdict": "no instance", "reason": "no velocity block"}
    assert "No instance on ogbench: no velocity block." in r.evidence.explanation
    assert bk.claim_registries(reg["Z.frames"]) == ["z_frames"]          # no OGBench registry
    calls.clear()
    reg = _no_instance_registry({"gymrobotics"}, {"ogbench": _ev(False)}, calls)
    r = run_claim(reg["Z.frames"], Context(mode="all"))
    assert calls == ["ogbench"] and r.verdict is Verdict.FAIL
    assert bk.claim_registries(reg["Z.frames"]) == ["ogbench_z_frames"]


def test_no_instance_anywhere_or_on_the_one_backend_asked_is_an_empty_premise():
    reg = _no_instance_registry(set(bk.BACKENDS), {}, [])
    r = run_claim(reg["Z.frames"], Context(mode="all"))
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "premise"
    reg = _no_instance_registry({"ogbench"}, {"gymrobotics": _ev(True)}, [])
    r = run_claim(reg["Z.frames"], Context(mode="all", backend="ogbench"))
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["reason"] == "ogbench: no velocity block"


def test_t6_frame_claims_have_no_instance_on_ogbench():
    """T6's frame statements: OGBench PointMaze's observation is (x, y) (read from the env),
    so they have no instance there and no OGBench registry; gymnasium-robotics has one."""
    import theorems
    import theorems.t6_wasserstein as t6
    reg = theorems.load_claims()
    assert t6.frame_instance(Context(backend="gymrobotics")) is None
    why = t6.frame_instance(Context(backend="ogbench"))
    assert why is not None and why.startswith("OGBench PointMaze's observation is 2-D")
    for cid in ("T6.rules.ordering", "T6.velocity_block", "T6.rules.success"):
        c = reg[cid]
        assert c.func.on_backends and c.func.instance is t6.frame_instance, cid
        assert bk.claim_registries(c) == [c.registry], cid


def test_the_report_shows_a_backend_without_an_instance():
    from audits.report import _backends_table
    reg = _no_instance_registry({"ogbench"}, {"gymrobotics": _ev(True)}, [])
    r = run_claim(reg["Z.frames"], Context(mode="all"))
    text = repr(_backends_table([r])[-1].rows[0])
    assert "no instance" in text and "no velocity block" in text and "n/a (no instance)" in text
