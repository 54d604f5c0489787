"""T6: transport oracle tests and a must-FAIL test for every registered T6 claim."""
from __future__ import annotations

import numpy as np
import pytest

import theorems
from theorems.backends import with_backend
from theorems.claims import Context, Verdict
from theorems.claims import run_claim as _run_claim
from theorems.t6_wasserstein import lipschitz_delta, monotone_violations
from topogates.transport import assignment_w1, ground_cost, wasserstein1

CLAIMS = theorems.load_claims()


def run_claim(claim, ctx, **kw):
    """The claim on gymnasium-robotics (the numbers these tests pin are that backend's; T6's
    frame statements have no instance on OGBench's (x, y) observation, see the test
    ``test_frame_claims_on_both_backends`` and tests/test_backends.py)."""
    return _run_claim(claim, ctx if ctx.backend is not None else with_backend(ctx, "gymrobotics"), **kw)


# ---------------------------------------------------------------- transport
@pytest.mark.parametrize("seed", range(8))
def test_w1_matches_assignment(seed):
    rng = np.random.default_rng(seed)
    n, D = rng.integers(1, 30), rng.integers(1, 5)
    x, y = rng.normal(size=(n, D)), rng.normal(size=(n, D)) + rng.normal(size=D)
    assert wasserstein1(x, y) == pytest.approx(assignment_w1(x, y), rel=1e-10, abs=1e-12)


def test_w1_known_values():
    assert wasserstein1([[0.0]], [[3.0]]) == pytest.approx(3.0)
    # weights: ν = 0.25 δ0 + 0.75 δ1, μ = δ0  →  W1 = 0.75
    assert wasserstein1([[0.0], [1.0]], [[0.0]], [1, 3]) == pytest.approx(0.75)
    x = np.random.default_rng(0).normal(size=(7, 3))
    assert wasserstein1(x, x) == pytest.approx(0.0, abs=1e-12)
    assert wasserstein1(x, x + [3.0, 4.0, 0.0]) == pytest.approx(5.0)   # translation


def test_w1_bad_input():
    with pytest.raises(ValueError, match="a must"):
        wasserstein1([[0.0], [1.0]], [[0.0]], a=[1.0])
    with pytest.raises(ValueError, match="same dimension"):
        ground_cost(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="x must"):
        wasserstein1(np.zeros((0, 2)), np.zeros((1, 2)))


def test_lipschitz_delta_family_is_lipschitz():
    rng = np.random.default_rng(1)
    for _ in range(20):
        spec = dict(L=2.0, offset=0.5, combine=str(rng.choice(["min", "max"])),
                    anchor_sets=[rng.normal(size=(2, 3)).tolist() for _ in range(2)])
        d = lipschitz_delta(spec)
        p, q = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
        assert np.all(np.abs(d(p) - d(q)) <= 2.0 * np.linalg.norm(p - q, axis=1) + 1e-12)


# ---------------------------------------------------------------- T6.bound must-FAIL
@pytest.mark.claim("T6.bound", expect="PASS")
def test_bound_passes(ctx):
    assert run_claim(CLAIMS["T6.bound"], ctx).verdict is Verdict.PASS


def squared_delta(spec):
    """L · dist² to the anchors: not Lipschitz (grows quadratically)."""
    base = lipschitz_delta(dict(spec, L=1.0, offset=0.0))
    return lambda W: float(spec["offset"]) + float(spec["L"]) * base(W) ** 2


def mean_distance_w1(x, y, a=None, b=None):
    """‖E_ν − E_μ‖: a lower bound of W1, too small."""
    a = np.full(len(x), 1 / len(x)) if a is None else np.asarray(a) / np.sum(a)
    b = np.full(len(y), 1 / len(y)) if b is None else np.asarray(b) / np.sum(b)
    return float(np.linalg.norm(a @ np.asarray(x) - b @ np.asarray(y)))


def chebyshev_cost_w1(x, y, a=None, b=None):
    """Exact transport, but with the L∞ (Chebyshev) ground cost ≤ Euclidean: too small."""
    import ot
    a = np.full(len(x), 1 / len(x)) if a is None else np.asarray(a) / np.sum(a)
    b = np.full(len(y), 1 / len(y)) if b is None else np.asarray(b) / np.sum(b)
    C = np.abs(np.asarray(x)[:, None, :] - np.asarray(y)[None, :, :]).max(-1)
    return float(ot.emd2(a, b, C))


@pytest.mark.claim("T6.bound", expect="FAIL")
def test_bound_fails_on_non_lipschitz_delta(ctx, must_fail):
    must_fail("T6.bound", ctx, delta_builder=squared_delta)


@pytest.mark.claim("T6.bound", expect="FAIL")
def test_bound_fails_on_mean_distance_w1(ctx, must_fail):
    must_fail("T6.bound", ctx, w1=mean_distance_w1)


@pytest.mark.claim("T6.bound", expect="FAIL")
def test_bound_fails_on_chebyshev_cost_w1(tmp_path, must_fail):
    """The L∞ cost differs from the Euclidean one only off the axes, so the violation needs
    a diagonal displacement: a larger budget than the other negative tests (at 60 examples
    whether one is drawn depended on the set of loaded theorem modules)."""
    ctx = Context(seed=0, mode="quick", max_examples=300, registry_dir=tmp_path, cache_dir=tmp_path,
                  quiet=True)
    must_fail("T6.bound", ctx, w1=chebyshev_cost_w1)


# ---------------------------------------------------------------- frame rules on a synthetic corridor
from topogates.frames import RULES, FramePool, RuleConfig, mu_path, path_direction  # noqa: E402


def corridor_world(seed=0, n_traj=40, T=200, dt=0.01, speed=3.0):
    """A straight corridor y ∈ [0, 1]: half the demonstrations run +x, half −x (another
    task's goal), speed ≈ 3 with velocity noise; live steps move +x toward a node 0.5 ahead."""
    rng = np.random.default_rng(seed)
    trajs = []
    for i in range(n_traj):
        sgn = 1.0 if i % 2 == 0 else -1.0
        v = np.c_[sgn * speed + 0.3 * rng.normal(size=T), 0.3 * rng.normal(size=T)]
        x0 = np.array([0.0 if sgn > 0 else 6.0, rng.uniform(0.2, 0.8)])
        xy = x0 + np.cumsum(v * dt, axis=0)
        trajs.append(np.c_[xy, v])
    xs = np.linspace(1.0, 4.5, 25)
    s = np.c_[xs, np.full(25, 0.5), np.full(25, speed), np.zeros(25)]
    return dict(pool_states=np.concatenate(trajs), pool_lengths=np.full(n_traj, T),
                s=s, node_xy=np.c_[xs + 0.5, np.full(25, 0.5)])


@pytest.fixture(scope="module")
def corridor():
    return corridor_world()


def test_rules_on_corridor(corridor):
    cfg = RuleConfig()
    pool = FramePool(corridor["pool_states"], corridor["pool_lengths"])
    s, n = corridor["s"][10], corridor["node_xy"][10]
    u = path_direction(s[:2], n)
    assert np.allclose(u, [1, 0])
    off, loose = RULES["off"](pool, s, n, u, cfg), RULES["loose"](pool, s, n, u, cfg)
    assert len(off) > len(loose) > 0 and np.all(loose[:, 2] > 0)           # −x frames removed
    assert np.all(np.linalg.norm(off[:, :2] - n, axis=1) <= cfg.radius)
    assert np.allclose(RULES["synth"](pool, s, n, u, cfg)[:, :2], n)
    assert np.allclose(RULES["retarget"](pool, s, n, u, cfg), [[*n, *s[2:]]])
    assert np.allclose(RULES["stand"](pool, s, n, u, cfg), [[*n, 0, 0]])
    m = mu_path(pool, s, n, u, cfg)
    assert len(m) >= cfg.min_frames and np.all(m[:, 2] > 0)                 # coherent +x futures
    assert np.all(np.linalg.norm(m[:, :2] - n, axis=1) <= cfg.radius)


def test_rule_config_bad_input():
    with pytest.raises(ValueError, match="radius"):
        RuleConfig(radius=0.0)
    with pytest.raises(ValueError, match="states"):
        FramePool(np.zeros((5, 2)), [5])


@pytest.mark.claim("T6.rules.ordering", "T6.velocity_block", expect="PASS")
def test_ordering_and_velocity_pass_on_corridor(ctx, corridor):
    for cid in ("T6.rules.ordering", "T6.velocity_block"):
        r = run_claim(CLAIMS[cid], ctx, world=corridor)
        assert r.verdict is Verdict.PASS, (cid, r.evidence.measured)


@pytest.mark.claim("T6.rules.ordering", expect="FAIL")
def test_ordering_fails_when_loose_takes_any_frame(ctx, corridor, must_fail):
    broken = dict(RULES, loose=RULES["off"])
    must_fail("T6.rules.ordering", ctx, world=corridor, rules=broken)


def incoherent_mu_path(pool, s, node_xy, u, cfg):
    """μ_path without the path conditioning: every frame near the node (= the off rule)."""
    return RULES["off"](pool, s, node_xy, u, cfg)


@pytest.mark.claim("T6.rules.ordering", expect="FAIL")
def test_ordering_fails_on_incoherent_mu_path(ctx, corridor, must_fail):
    must_fail("T6.rules.ordering", ctx, world=corridor, mu=incoherent_mu_path)


def product_coupling(x, y, a=None, b=None):
    """The independent coupling a ⊗ b: feasible, not optimal."""
    return np.full((len(x), len(y)), 1.0 / (len(x) * len(y)))


@pytest.mark.claim("T6.velocity_block", expect="FAIL")
def test_velocity_block_fails_on_non_optimal_coupling(ctx, corridor, must_fail):
    must_fail("T6.velocity_block", ctx, world=corridor, coupling=product_coupling)


@pytest.mark.claim("T6.velocity_block", expect="FAIL")
def test_velocity_block_fails_on_swapped_blocks(ctx, corridor, must_fail):
    must_fail("T6.velocity_block", ctx, world=corridor, velocity_dims=(0, 1))


# ---------------------------------------------------------------- T6.rules.success (frozen registries)
import os  # noqa: E402
from pathlib import Path  # noqa: E402

pytestmark = pytest.mark.ctx(registries="tmp", max_examples=60)

# T6_REGISTRIES: run the frozen-registry tests against another registry dir (e.g. a t6_success
# written by the writer into a temporary dir before the committed one is regenerated)
REGISTRIES = Path(os.environ.get("T6_REGISTRIES") or Path(__file__).resolve().parents[1] / "registries")


@pytest.fixture
def frozen_ctx(tmp_path):
    if not (REGISTRIES / "t6_success.json").is_file():
        pytest.skip("registries/t6_success.json not generated")
    return Context(seed=0, mode="quick", registry_dir=REGISTRIES, cache_dir=tmp_path, quiet=True)


@pytest.mark.claim("T6.rules.success", expect="INCONCLUSIVE")
def test_success_on_frozen_is_judged_with_a_control(frozen_ctx):
    r = run_claim(CLAIMS["T6.rules.success"], frozen_ctx)
    assert r.verdict in (Verdict.PASS, Verdict.REFUTED, Verdict.INCONCLUSIVE), r.evidence.measured
    ctl = r.evidence.control
    assert ctl is not None and isinstance(ctl["discriminates"], bool)
    if r.verdict is Verdict.PASS:
        assert ctl["discriminates"]
    # the verdict is the pre-registered rule on the stored harder-condition table
    from theorems.t6_wasserstein import SUCCESS_RULES, interface_means, judge_ordering
    import json
    hv = json.loads((REGISTRIES / "t6_success.json").read_text())["values"]["harder"]
    j = judge_ordering(interface_means(frozen_ctx), {q: hv["rules"][q]["sr_by_executor"] for q in SUCCESS_RULES})
    want = {"pass": Verdict.PASS, "refuted": Verdict.REFUTED}.get(j["outcome"], Verdict.INCONCLUSIVE)
    assert r.verdict is want and ctl == j["control"]
    if r.verdict is Verdict.INCONCLUSIVE:
        assert r.evidence.inconclusive["category"] == j["outcome"] and not ctl["discriminates"]


def test_holm_and_the_paired_test():
    from theorems.t6_wasserstein import holm
    assert holm([0.001, 0.04, 0.03]) == [True, False, False]      # 0.001 ≤ .05/3; 0.03 > .05/2
    assert holm([0.01, 0.02]) == [True, True]
    w1 = {"a": 0.1, "b": 1.0, "c": 2.0}
    v = monotone_violations(w1, {"a": [50, 60, 55, 52, 58], "b": [90, 95, 92, 97, 93], "c": [50, 50, 50, 50, 50]})
    assert [(x["lower W1"], x["higher W1"]) for x in v] == [("a", "b")]


def test_monotone_violation_detected():
    rng = np.random.default_rng(0)
    w1 = {"a": 0.1, "b": 1.0}
    assert monotone_violations(w1, {"a": [50, 55, 52], "b": [90, 95, 92]}, rng)
    assert not monotone_violations(w1, {"a": [100, 100, 100], "b": [90, 95, 92]}, rng)
    assert not monotone_violations(w1, {"a": [100, 100, 100], "b": [100, 100, 100]}, rng)


def reversed_interface(ctx):
    """W1 per rule with the ranks reversed (e.g. a sign error in the cost)."""
    from theorems.t6_wasserstein import interface_means
    m = interface_means(ctx)
    return {r: -v for r, v in m.items()}


@pytest.mark.claim("T6.rules.success", expect="INCONCLUSIVE")
def test_success_on_a_reversed_interface_is_never_a_pass(frozen_ctx):
    # a sign error in the cost reverses the W1 ranks: the claim must not certify it; it is
    # REFUTED when the executors separate the rules, INCONCLUSIVE when they cannot
    r = run_claim(CLAIMS["T6.rules.success"], frozen_ctx, interface=reversed_interface)
    ok = run_claim(CLAIMS["T6.rules.success"], frozen_ctx)
    assert r.verdict is not Verdict.PASS or ok.verdict is not Verdict.PASS, r.evidence.measured
    assert r.verdict in (Verdict.REFUTED, Verdict.INCONCLUSIVE, Verdict.PASS)


@pytest.mark.claim("T6.rules.success", expect="FAIL")
def test_success_fails_on_an_edited_stored_rate(frozen_ctx, tmp_path):
    from theorems.rederive import edited_registry_copy
    reg = edited_registry_copy(REGISTRIES, tmp_path / "reg", "t6_success",
                               lambda v: v["rules"]["off"].__setitem__("sr_mean", v["rules"]["off"]["sr_mean"] + 1))
    ctx = Context(seed=0, mode="quick", registry_dir=reg, cache_dir=tmp_path, quiet=True)
    r = run_claim(CLAIMS["T6.rules.success"], ctx)
    assert r.verdict is Verdict.FAIL and "$.values.rules.off.sr_mean" in str(r.evidence.measured)


@pytest.mark.claim("T6.rules.success", expect="FAIL")
def test_success_fails_when_live_episodes_differ(frozen_ctx, tmp_path, must_fail):
    import json
    frozen = json.loads((REGISTRIES / "t6_success.json").read_text())["values"]["rules"]

    def flipped_runner(ctx, seeds, episodes, rules=None, executor_seed=0):
        return {"rules": {r: {"success": [[1 - s for s in v["success"][0][:episodes]]]} for r, v in frozen.items()}}
    ctx_all = Context(seed=0, mode="all", registry_dir=REGISTRIES, cache_dir=tmp_path, quiet=True)
    must_fail("T6.rules.success", ctx_all, runner=flipped_runner)


# ---------------------------------------------------------------- GCBC executor
def _toy_trajs(seed=0, n=6, T=30):
    rng = np.random.default_rng(seed)
    S = [np.cumsum(rng.normal(size=(T + 1, 4)), axis=0) for _ in range(n)]
    A = [np.tanh(rng.normal(size=(T, 2))) for _ in range(n)]
    return S, A


def test_her_pairs_are_future_states_within_hmax():
    from topogates.executor import her_pairs
    S, A = _toy_trajs()
    s, w, a = her_pairs(S, A, 5, np.random.default_rng(0), 300)
    for si, wi, ai in zip(s, w, a):
        hit = [(k, t) for k, tr in enumerate(S) for t in range(len(tr) - 1) if np.array_equal(tr[t], si)]
        assert len(hit) == 1
        k, t = hit[0]
        assert np.array_equal(A[k][t], ai)
        futs = [d for d in range(1, 6) if t + d < len(S[k]) and np.array_equal(S[k][t + d], wi)]
        assert futs, "w is not s_{t+Δ} with Δ ∈ [1, H_max]"


def test_her_sampler_equals_the_reference_bit_for_bit():
    """HERPairs (flattened arrays, used by train_gcbc) draws what her_pairs draws: the same
    rng stream and the same rows, on uneven trajectory lengths; a sampler that indexes the
    states by the actions' offsets is caught."""
    from topogates.executor import HERPairs, her_pairs
    rng = np.random.default_rng(3)
    S = [rng.normal(size=(n + 1, 4)) for n in (3, 17, 1, 40, 9)]
    A = [rng.normal(size=(len(s) - 1, 2)) for s in S]
    pairs = HERPairs(S, A)
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    for n in (1, 64, 513):
        for got, want in zip(pairs.sample(6, r1, n), her_pairs(S, A, 6, r2, n)):
            assert got.dtype == want.dtype and np.array_equal(got, want)
    assert r1.random() == r2.random()
    bad = HERPairs(S, A)
    bad.s_off = bad.a_off            # the classic slip: states indexed by the actions offsets
    got = bad.sample(6, np.random.default_rng(7), 64)
    assert not np.array_equal(got[0], her_pairs(S, A, 6, np.random.default_rng(7), 64)[0])


def test_gcbc_is_deterministic_and_numpy_policy_matches_torch():
    import torch
    from topogates.executor import GCBCConfig, GCBCPolicy, _mlp, train_gcbc
    S, A = _toy_trajs()
    cfg = GCBCConfig(hidden=16, steps=30, batch=32, h_max=5)
    o1, o2 = train_gcbc(S, A, cfg), train_gcbc(S, A, cfg)
    assert all(np.array_equal(o1["state"][k], o2["state"][k]) for k in o1["state"])
    assert o1["heldout_loss"] == o2["heldout_loss"]
    net = _mlp(cfg).double()
    net.load_state_dict({k: torch.from_numpy(v) for k, v in o1["state"].items()})
    x = np.random.default_rng(3).normal(size=8)
    with torch.no_grad():
        ref = net(torch.from_numpy(x)).numpy()
    assert np.allclose(GCBCPolicy(o1["state"])(x[:4], x[4:]), ref, atol=1e-12)


# ---------------------------------------------------------------- T6.rules.success: outcomes across numerics
def _frozen_t6():
    import json
    return json.loads((REGISTRIES / "t6_success.json").read_text())


def _live_from(fv, flip=0, sha="w"):
    rules = {}
    for r, v in fv["rules"].items():
        eps = list(v["success"][0][:10])
        for i in range(flip):
            eps[i] = 1 - eps[i]
        rules[r] = {"success": [eps]}
    return {"rules": rules, "executor": {"sha": sha}}


def test_stored_success_rates_are_rederived_from_episode_outcomes():
    from theorems.t6_wasserstein import rederive_success
    fv = _frozen_t6()["values"]
    assert rederive_success(fv) == []
    fv["rules"]["off"]["sr_mean"] += 1.0                      # a hand edit of the number the verdict uses
    assert any("$.values.rules.off.sr_mean" in m for m in rederive_success(fv))


def test_live_outcomes_exact_under_same_numerics_statistical_under_others(monkeypatch):
    import theorems.t6_wasserstein as t6
    import topogates.numerics as N
    doc = _frozen_t6()
    fv, prov = doc["values"], dict(doc["provenance"])
    prov["numerics"] = N.numerics_info()
    prov["data_sha256"] = {**(prov.get("data_sha256") or {}), "gcbc/0": "w"}
    same_ok = t6.compare_live_outcomes(fv, prov, _live_from(fv))
    assert same_ok["same_numerics"] and not same_ok["problems"]
    # one flipped episode is a regression under the same numerics ...
    assert t6.compare_live_outcomes(fv, prov, _live_from(fv, flip=1))["problems"]
    # ... but other weights under the same numerics key are information, never a FAIL by themselves
    r0 = t6.compare_live_outcomes(fv, prov, _live_from(fv, sha="other"))
    assert r0["weights_identical"] is False and not r0["problems"], r0
    # under other numerics other weights are information, one episode is within the spread
    other = {**prov, "numerics": {**prov["numerics"], "cpu_capability": "OTHER"}}
    r = t6.compare_live_outcomes(fv, other, _live_from(fv, flip=1, sha="other"))
    assert not r["same_numerics"] and r["weights_identical"] is False and not r["problems"], r
    # but not a collapse of the success rate
    assert t6.compare_live_outcomes(fv, other, _live_from(fv, flip=10))["problems"]


@pytest.mark.claim("T6.velocity_block", expect="PASS")
def test_velocity_block_reports_the_units_robustness(ctx, corridor):
    """Issue #14: the velocity majority is re-checked with the velocity block on the xy
    scale; an unsurvived rescaling makes a PASS INCONCLUSIVE."""
    r = run_claim(CLAIMS["T6.velocity_block"], ctx, world=corridor)
    units = r.evidence.details["units_robustness"]
    assert "rescaled" in units["what"]
    share = units["velocity share (rescaled)"]
    assert units["survives (> ½)"] is (share > 0.5)
    if r.verdict is not Verdict.FAIL:
        assert r.verdict is (Verdict.PASS if share > 0.5 else Verdict.INCONCLUSIVE)


# ---------------------------------------------------------------- controls (the harness turns an E PASS
# without a discriminating control into INCONCLUSIVE, so each control is shown to be able to flip)
@pytest.mark.claim("T6.rules.ordering", expect="PASS")
def test_ordering_control_breaks_the_ordering_on_corridor(ctx, corridor):
    r = run_claim(CLAIMS["T6.rules.ordering"], ctx, world=corridor)
    ctl = r.evidence.control
    assert r.verdict is Verdict.PASS and ctl["discriminates"] is True, ctl
    assert ctl["result"]["relations"]["loose < synth"] is False
    assert ctl["result"]["valid steps"] > 0 and "against the path" in ctl["what"]


@pytest.mark.claim("T6.rules.ordering", expect="INCONCLUSIVE")
def test_ordering_control_flips_when_the_control_rule_is_the_loose_rule(ctx, corridor):
    """A 'control' that is the correct loose rule satisfies the ordering: the control
    does not discriminate and the harness makes the PASS INCONCLUSIVE."""
    r = run_claim(CLAIMS["T6.rules.ordering"], ctx, world=corridor, control_rule=RULES["loose"])
    assert r.evidence.control["discriminates"] is False
    assert r.verdict is Verdict.INCONCLUSIVE
    assert r.evidence.inconclusive["category"] == "cannot_discriminate"


def test_ordering_control_is_deterministic(ctx, corridor):
    from theorems.t6_wasserstein import interface_table, ordering_control, RULE_CFG, TABLE_SEED
    t = interface_table(corridor, RULE_CFG, TABLE_SEED)
    a, b = ordering_control(ctx, corridor, t, n=8), ordering_control(ctx, corridor, t, n=8)
    assert a == b and a["result"]["valid steps"] == 8


@pytest.mark.claim("T6.velocity_block", expect="PASS")
def test_velocity_control_reports_no_dominance_on_matched_velocities(ctx, corridor):
    r = run_claim(CLAIMS["T6.velocity_block"], ctx, world=corridor)
    ctl = r.evidence.control
    assert r.verdict is Verdict.PASS and ctl["discriminates"] is True, ctl
    assert ctl["result"]["velocity share"] == pytest.approx(0.0, abs=1e-9)   # a translate: exact


@pytest.mark.claim("T6.velocity_block", expect="INCONCLUSIVE")
def test_velocity_control_flips_with_a_non_optimal_coupling(ctx, corridor):
    """The control run with the product coupling (feasible, not optimal) sees velocity
    mismatch that an optimal plan avoids: it no longer discriminates, and a PASS with such
    a control is INCONCLUSIVE."""
    from theorems.t6_wasserstein import interface_table, velocity_control, RULE_CFG, TABLE_SEED
    t = interface_table(corridor, RULE_CFG, TABLE_SEED)
    bad = velocity_control(ctx, corridor, t, coupling=product_coupling, n=8)
    assert bad["result"]["velocity share"] > 0.5 and bad["discriminates"] is False

    def weak_control(ctx, w, table, *, coupling, velocity_dims):
        return velocity_control(ctx, w, table, coupling=product_coupling, velocity_dims=velocity_dims, n=8)
    r = run_claim(CLAIMS["T6.velocity_block"], ctx, world=corridor, control_frames=weak_control)
    assert r.evidence.control["discriminates"] is False and r.verdict is Verdict.INCONCLUSIVE


# ---------------------------------------------------------------- T6.rules.success: the harder condition
# (issue #14 item 6). The rule that picks it is pure map computation; the verdict rule is
# judged on synthetic outcome tables (no rollouts).
W1_RANKED = {"loose": 0.27, "synth": 0.31, "retarget": 1.80, "off": 3.50}   # t6_interface's ranks


def test_bfs_path_stats_against_networkx_and_by_hand():
    import networkx as nx
    from theorems.t6_wasserstein import bfs_path_stats
    from topogates.envs.pointmaze import MAZES, TASKS
    m = np.asarray(MAZES["medium"])
    G = nx.grid_2d_graph(*m.shape)
    G.remove_nodes_from([tuple(c) for c in np.argwhere(m == 1)])
    for s, g in TASKS["medium"]:
        st = bfs_path_stats(m, s, g)
        assert st["length"] == nx.shortest_path_length(G, s, g)
        assert st["n_shortest"] == sum(1 for _ in nx.all_shortest_paths(G, s, g))
        turns = [sum(1 for a, b, c in zip(p, p[1:], p[2:])
                     if (b[0] - a[0], b[1] - a[1]) != (c[0] - b[0], c[1] - b[1]))
                 for p in nx.all_shortest_paths(G, s, g)]
        assert st["turns"] == min(turns)
    # an L-shaped corridor: length 4, one path, one turn; a blocked goal: no path
    L = np.ones((5, 5), int)
    L[1, 1:4] = 0
    L[1:4, 3] = 0
    assert bfs_path_stats(L, (1, 1), (3, 3)) == dict(length=4, n_shortest=1, turns=1)
    L[2, 3] = 1
    assert bfs_path_stats(L, (1, 1), (3, 3))["length"] is None


def test_harder_task_rule_picks_task_4_from_the_map():
    from theorems.t6_wasserstein import HARD_TASK, harder_task
    sel = harder_task()
    lengths = {k: v["length"] for k, v in sel["per_task"].items()}
    assert lengths == {"1": 10, "2": 10, "3": 6, "4": 10, "5": 8}          # BFS steps on medium
    assert {k: sel["per_task"][k]["turns"] for k in ("1", "2", "4")} == {"1": 5, "2": 5, "4": 6}
    assert sel["task"] == HARD_TASK == 4 and sel["excluded"] == [1]         # ties → most turns
    assert harder_task(exclude=(1, 4))["task"] == 2                         # then the lowest index
    assert harder_task(exclude=(1, 2, 4))["task"] == 5


def _table(**sr):
    return {r: [float(x) for x in v] for r, v in sr.items()}


PAPER_LIKE = _table(loose=[92, 88, 90, 86, 94], synth=[78, 74, 80, 76, 72],
                    retarget=[66, 70, 64, 68, 62], off=[60, 64, 58, 62, 66])
SATURATED = _table(loose=[100, 100, 98, 100, 100], synth=[100, 98, 100, 100, 100],
                   retarget=[100, 100, 100, 98, 100], off=[98, 100, 100, 100, 100])
FLAT = _table(loose=[60, 70, 80, 90, 75], synth=[70, 80, 90, 75, 60],
              retarget=[80, 90, 75, 60, 70], off=[90, 75, 60, 70, 80])


def test_verdict_rule_on_synthetic_tables():
    from theorems.t6_wasserstein import judge_ordering
    cases = {"saturated": (SATURATED, "cannot_discriminate"), "paper": (PAPER_LIKE, "pass"),
             "reverse": ({r: PAPER_LIKE[o] for r, o in zip(PAPER_LIKE, reversed(list(PAPER_LIKE)))}, "refuted"),
             "flat": (FLAT, "not_significant")}
    for name, (tab, want) in cases.items():
        j = judge_ordering(W1_RANKED, tab)
        assert j["outcome"] == want, (name, j)
        ctl = j["control"]
        assert set(ctl) == {"what", "result", "discriminates"} and isinstance(ctl["discriminates"], bool)
        assert ctl["discriminates"] is (name == "paper")
    # saturation is decided before the tests: a table ≥ 98 % everywhere with a significant
    # reverse difference is still cannot_discriminate, one rule at 97.9 % is not saturated
    sat_rev = _table(loose=[98, 98, 98, 98, 98], synth=[99, 99, 99.5, 99, 99], retarget=[100] * 5, off=[100] * 5)
    assert judge_ordering(W1_RANKED, sat_rev)["reverse"]
    assert judge_ordering(W1_RANKED, sat_rev)["outcome"] == "cannot_discriminate"
    just_below = {**SATURATED, "off": [97.9] * 5}
    assert judge_ordering(W1_RANKED, just_below)["saturated"] is False


def _with_harder(tab_pct, episodes=50):
    """An edit putting a synthetic harder-condition table (SR % per executor) into t6_success,
    as per-episode outcomes with the derived numbers consistent (rederive_success passes)."""
    from theorems.t6_wasserstein import HARD_TASK, executor_ci, harder_task

    def edit(v):
        sel = harder_task()
        rules = {}
        for r, srs in tab_pct.items():
            succ = [[1] * int(round(x * episodes / 100)) + [0] * (episodes - int(round(x * episodes / 100)))
                    for x in srs]
            sr = [100.0 * float(np.mean(x)) for x in succ]
            rules[r] = dict(sr_by_executor=sr, sr_mean=float(np.mean(sr)), ci95=executor_ci(sr), success=succ,
                            mean_steps=500.0, fallbacks=0)
        v["harder"] = dict(task=HARD_TASK, episodes=episodes, rules=rules,
                           selection=dict(rule=sel["rule"], excluded=sel["excluded"], per_task=sel["per_task"]))
    return edit


@pytest.mark.claim("T6.rules.success", expect=("INCONCLUSIVE", "PASS", "REFUTED"))
@pytest.mark.parametrize("name,table,verdict,category", [
    ("saturated", SATURATED, Verdict.INCONCLUSIVE, "cannot_discriminate"),
    ("paper", PAPER_LIKE, Verdict.PASS, None),
    ("reverse", {r: PAPER_LIKE[o] for r, o in zip(PAPER_LIKE, reversed(list(PAPER_LIKE)))}, Verdict.REFUTED, None),
    ("flat", FLAT, Verdict.INCONCLUSIVE, "not_significant"),
])
def test_success_claim_judges_the_harder_condition(frozen_ctx, tmp_path, name, table, verdict, category):
    from theorems.rederive import edited_registry_copy
    reg = edited_registry_copy(REGISTRIES, tmp_path / "reg", "t6_success", _with_harder(table))
    ctx = Context(seed=0, mode="quick", registry_dir=reg, cache_dir=tmp_path, quiet=True)
    r = run_claim(CLAIMS["T6.rules.success"], ctx)
    assert r.verdict is verdict, (name, r.verdict, r.evidence.measured)
    ctl = r.evidence.control
    assert ctl is not None and ctl["discriminates"] is (name == "paper")
    if category:
        assert r.evidence.inconclusive["category"] == category
    assert any(k.startswith("task 1") for k in r.evidence.measured)            # task 1 still reported
    # a sign error in the cost (reversed W1 ranks) does not certify the paper-like table
    if name == "paper":
        assert run_claim(CLAIMS["T6.rules.success"], ctx, interface=reversed_interface).verdict is Verdict.REFUTED


@pytest.mark.claim("T6.rules.success", expect="FAIL")
def test_success_fails_on_an_edited_harder_rate_or_task(frozen_ctx, tmp_path):
    from theorems.rederive import edited_registry_copy

    def bump(v):
        _with_harder(PAPER_LIKE)(v)
        v["harder"]["rules"]["off"]["sr_mean"] += 1
    reg = edited_registry_copy(REGISTRIES, tmp_path / "a", "t6_success", bump)
    r = run_claim(CLAIMS["T6.rules.success"], Context(seed=0, mode="quick", registry_dir=reg, cache_dir=tmp_path,
                                                      quiet=True))
    assert r.verdict is Verdict.FAIL and "$.values.harder.rules.off.sr_mean" in str(r.evidence.measured)
    assert r.evidence.control is not None

    def other_task(v):
        _with_harder(PAPER_LIKE)(v)
        v["harder"]["task"] = 2
    reg = edited_registry_copy(REGISTRIES, tmp_path / "b", "t6_success", other_task)
    r = run_claim(CLAIMS["T6.rules.success"], Context(seed=0, mode="quick", registry_dir=reg, cache_dir=tmp_path,
                                                      quiet=True))
    assert r.verdict is Verdict.FAIL and "$.values.harder.task" in str(r.evidence.measured)


@pytest.mark.claim("T6.rules.ordering", "T6.velocity_block", expect="PASS")
def test_frame_claims_on_both_backends(corridor):
    """Run as verify runs them (no backend asked): OGBench is reported as "no instance"
    (its observation is (x, y)) and gymnasium-robotics' verdict and measurements are the
    claim's, unchanged."""
    ctx = Context(seed=0, mode="quick", quiet=True)
    for cid in ("T6.rules.ordering", "T6.velocity_block"):
        both = _run_claim(CLAIMS[cid], ctx, world=corridor)
        gym = run_claim(CLAIMS[cid], ctx, world=corridor)
        assert both.verdict is gym.verdict is Verdict.PASS, cid
        per = both.evidence.details["backends"]
        assert per["ogbench"]["verdict"] == "no instance" and "2-D (x, y)" in per["ogbench"]["reason"]
        assert per["gymrobotics"]["measured"] == gym.evidence.measured
        assert "the verdict is that of gymrobotics" in both.evidence.measured["backends"]


def test_prefetched_executors_have_the_bytes_of_serially_trained_ones(tmp_path, monkeypatch):
    """prefetch_executors trains the missing executors in worker processes (the fan-out
    executor) and caches them under gcbc_executor's keys; each equals, weight for weight
    and bit for bit, the executor trained in this process (tiny data and network)."""
    import theorems.t5_cascade as t5m
    import theorems.t6_wasserstein as t6m
    from theorems.claims import Context
    from topogates.executor import GCBCConfig, train_gcbc
    rng = np.random.default_rng(0)
    S = [rng.standard_normal((30, 4)) for _ in range(12)]
    A = [np.tanh(rng.standard_normal((29, 2))) for _ in S]
    tiny = dict(hidden=16, steps=40, batch=32)

    def inputs(ctx, dplus, dsha, *, allow_compute, seed):
        return S, A, GCBCConfig(**tiny, seed=seed), dict(tiny=True, seed=int(seed))
    monkeypatch.setattr(t6m, "_executor_inputs", inputs)
    monkeypatch.setattr(t5m, "load_dplus", lambda ctx, exp, allow_compute: ({}, {}))
    ctx = Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "cache", quiet=True)
    assert t6m.prefetch_executors(ctx, (0, 1, 2)) == 3
    assert t6m.prefetch_executors(ctx, (0, 1, 2)) == 0            # all cached now
    for s in (0, 1, 2):
        got = t6m.gcbc_executor(ctx, {}, {}, allow_compute=False, seed=s)     # cache only
        ref = train_gcbc(S, A, GCBCConfig(**tiny, seed=s))
        assert set(got["state"]) == set(ref["state"])
        for k, v in ref["state"].items():
            assert np.array_equal(got["state"][k], v), (s, k)
        assert got["train_loss"] == ref["train_loss"]
    other = train_gcbc(S, A, GCBCConfig(**tiny, seed=5))
    assert not all(np.array_equal(other["state"][k], v) for k, v in ref["state"].items())
