"""T6 — the interface Wasserstein bound and the frame-selection rules (``sec:t6``,
``thm:t6`` (eq:t6), ``cor:rollout``, ``lem:rules``, ``def:mu``, ``def:mpath``, ``def:nu``).

Claims here:

* ``T6.bound`` (P): E_ν[δ] ≤ ε_π + L·W1(ν, μ) with ε_π = E_μ[δ], for L-Lipschitz δ built
  by hypothesis and random discrete ν, μ; W1 exact (``topogates.transport``).
* ``T6.rules.ordering`` and ``T6.velocity_block`` (E): the frame-selection rules of
  ``lem:rules`` on live PointMaze planning steps (``topogates.frames``).
* ``T6.rules.success`` (E): success per rule with learned GCBC executors
  (``topogates.executor``), 5 executors (training seeds) × α-paired episodes on medium
  task 1 (reported; it nearly saturates) and on a harder task of the same maze chosen from
  the map by a rule fixed before its rollouts (:data:`HARD_RULE`; judged), frozen in
  ``t6_success``, monotone in W1 (cor:rollout): paired t-tests over executors,
  Holm-corrected, with a reversed-W1 control.

Data: the live planning states are T5's LIVE rollouts of the planner's PD executor on
(medium, task 1, position carrier); the frame pool and the executor's training set are
the D⁺ of every medium task (the maze's dataset: frames of a node then move in every
direction the tasks need, which is what makes ``off`` differ from ``loose``; with one
task's D⁺ alone nearly every frame at a node already moves along the path).

Every check takes its implementation(s) as keyword overrides (tests/test_t6.py injects
wrong ones and asserts FAIL).
"""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import stats

from theorems.backends import SECOND, backend_of, on_backends
from theorems.claims import Evidence, SkipClaim, claim, printed_tolerance, within
from theorems.properties import run_property
from theorems.stats import bootstrap_ci, holm_reject
from theorems.store import RegistryPayload, arrays_sha256, compare, read_registry, registry_writer
from topogates.executor import GCBCConfig, replay_actions, rule_rollout_batch, train_gcbc
from topogates.frames import RULES, FramePool, RuleConfig, mu_path, path_direction
from topogates.transport import coupling_square_by_dim, ground_cost, optimal_coupling, wasserstein1
from topogates.stages import timed

__all__ = ["t6_bound", "write_t6_interface", "rules_ordering", "velocity_block", "write_t6_success",
           "rules_success", "lipschitz_delta", "RULE_CFG", "TABLE_SEED", "interface_table",
           "ordering_control", "velocity_control", "SUCCESS_RULES", "PAPER_SUCCESS",
           "bfs_path_stats", "harder_task", "HARD_TASK", "executor_ci", "interface_means", "holm",
           "monotone_violations", "judge_ordering", "rederive_success", "compare_live_outcomes"]

# float slack of eq:t6: both sides are sums of O(n·m) float64 terms of size ≤ scale
BOUND_RTOL = 1e-9
_finite = dict(allow_nan=False, allow_infinity=False)


# =========================================================================== T6.bound
def lipschitz_delta(spec: dict):
    """δ(w) from a JSON-able spec; every family is L-Lipschitz in ‖·‖₂ (asm:lip).

    spec = {"L": L, "offset": c ≥ 0, "combine": "min" | "max", "anchor_sets": [A_1, ...]}:

        δ(w) = c + combine_k  L · dist(w, A_k),      dist(w, A) = min_{a ∈ A} ‖w − a‖

    dist(·, A) is 1-Lipschitz; min and max of L-Lipschitz functions are L-Lipschitz.
    """
    L, c = float(spec["L"]), float(spec["offset"])
    sets = [np.asarray(A, float) for A in spec["anchor_sets"]]
    comb = np.min if spec["combine"] == "min" else np.max

    def delta(W):
        W = np.atleast_2d(np.asarray(W, float))
        d = np.stack([np.linalg.norm(W[:, None, :] - A[None], axis=-1).min(1) for A in sets])
        return c + L * comb(d, axis=0)
    return delta


@st.composite
def bound_cases(draw, max_atoms: int = 8, max_D: int = 4):
    """(x, a, y, b, δ-spec): ν = Σ a_i δ_{x_i}, μ = Σ b_j δ_{y_j} and an L-Lipschitz δ."""
    D = draw(st.integers(1, max_D))
    n, m = draw(st.integers(1, max_atoms)), draw(st.integers(1, max_atoms))
    coord = st.floats(-10, 10, **_finite)
    x = draw(hnp.arrays(np.float64, (n, D), elements=coord))
    y = draw(hnp.arrays(np.float64, (m, D), elements=coord))
    wts = st.floats(0.01, 1.0, **_finite)
    a = draw(hnp.arrays(np.float64, n, elements=wts))
    b = draw(hnp.arrays(np.float64, m, elements=wts))
    k = draw(st.integers(1, 3))
    sets = [draw(hnp.arrays(np.float64, (draw(st.integers(1, 3)), D), elements=coord)).tolist()
            for _ in range(k)]
    spec = dict(L=draw(st.floats(0.0, 5.0, **_finite)), offset=draw(st.floats(0.0, 3.0, **_finite)),
                combine=draw(st.sampled_from(["min", "max"])), anchor_sets=sets)
    return x, a / a.sum(), y, b / b.sum(), spec


# tight pinned case: ν = ½(δ_{−1} + δ_{+1}), μ = δ_0, δ = |w|: E_ν δ = 1 = 0 + 1·W1 (equality)
_TIGHT = (np.array([[-1.0], [1.0]]), np.array([0.5, 0.5]), np.array([[0.0]]), np.array([1.0]),
          dict(L=1.0, offset=0.0, combine="min", anchor_sets=[[[0.0]]]))


@claim("T6.bound", kind="P", paper="thm:t6 (eq:t6), asm:lip, asm:mu-cons",
       statement="E_ν[δ] ≤ ε_π + L_δ W1(ν, μ) for L-Lipschitz δ and discrete ν, μ with ε_π = E_μ[δ] (exact W1 by optimal transport)",
       code=("topogates.transport.wasserstein1",),
       node="thm:t6")
def t6_bound(ctx, *, w1=wasserstein1, delta_builder=lipschitz_delta):
    """eq:t6 with ε_π := E_μ[δ] (the tightest ε_π asm:mu-cons allows for this μ).

    Float tolerance: lhs ≤ rhs + 1e-9·(1 + |lhs| + |rhs|) (BOUND_RTOL); the pinned
    tight case (equality in exact arithmetic) exercises it.
    """
    def prop(case):
        x, a, y, b, spec = case
        delta = delta_builder(spec)
        lhs = float(np.dot(a, delta(x)))
        eps = float(np.dot(b, delta(y)))
        W = float(w1(x, y, a, b))
        rhs = eps + float(spec["L"]) * W
        ok = lhs <= rhs + BOUND_RTOL * (1 + abs(lhs) + abs(rhs))
        return ok, {"E_nu_delta": lhs, "eps_pi": eps, "W1": W, "L": spec["L"], "rhs": rhs}
    out = run_property(bound_cases(), prop, ctx=ctx, examples=(_TIGHT,), tag="T6.bound")
    return Evidence(passed=out.passed,
                    measured="eq:t6 held on every draw (incl. the tight equality case)" if out.passed else out.message,
                    tried=out.tried, counterexample=out.counterexample,
                    details={"message": out.message, "float_tolerance": f"rtol {BOUND_RTOL} on 1+|lhs|+|rhs|"})


# =========================================================================== the rules on live states

RULE_CFG = RuleConfig()
MAZE, TASK, COND = "medium", 1, "position"      # one medium task, the position carrier (T5's PRIMARY)
POOL_TASKS = (1, 2, 3, 4, 5)                    # frame pool = D⁺ of every medium task (the maze's dataset)
STRIDE = {"all": 10, "quick": 40}               # every k-th planning step of the live episodes
TABLE_SEED = 0                                  # fixed seed of the atom subsampling (recorded)
ORDER_SLACK = 1.25                              # "≲": W1(synth) ≤ 1.25 · W1(retarget) (fixed in advance)
VEL_DIMS, XY_DIMS = (2, 3), (0, 1)
FRAME_DIM = 4                                   # a frame (x, y, vx, vy): topogates.frames


def frame_instance(ctx) -> str | None:
    """Whether the frame-selection statements (lem:rules, rem:t5-numeric's velocity block,
    cor:rollout's ablation) have an instance on ``ctx``'s PointMaze backend
    (:func:`theorems.backends.on_backends`'s ``instance``): None when the backend's
    observation carries a velocity block beside (x, y), else the reason. Read from the
    environment (OGBench: ``observation_space``), never from a result.

    On OGBench's PointMaze the observation is (x, y) (a kinematic point: ``qpos += 0.2·a``,
    the velocity reset every step), so a frame handed to a goal-conditioned executor is a
    position: ``synth``, ``retarget`` and ``stand`` are then all δ at the node, ``loose``'s
    alignment needs a frame velocity the observation does not have, and the velocity
    block of ``T6.velocity_block`` is empty. The paper measures these statements on
    AntMaze (29-D states); gymnasium-robotics' PointMaze (x, y, vx, vy) is the one of our
    two mechanisms on which they are stated."""
    if backend_of(ctx) == SECOND:
        return None
    from topogates.envs.ogbench_env import observation_dim
    d = observation_dim(MAZE)
    if d >= FRAME_DIM:
        return None
    return (f"OGBench PointMaze's observation is {d}-D (x, y), with no velocity or posture block: the rules "
            "synth, retarget and stand coincide (δ at the node), loose's alignment needs a frame velocity, and "
            "the statement is about that block (the paper's frames are 29-D AntMaze states)")


#: T6's frame claims on both backends: OGBench has no instance (``frame_instance``) and no registry
frames_on_backends = on_backends(instance=frame_instance, registry_on=(SECOND,))


def pointmaze_world(ctx, stride: int) -> dict:
    """Live planning steps of T5's LIVE rollouts on (medium, task 1, position) and the
    frame pool D⁺ of all medium tasks. Cached data only in ``--quick`` (SKIP if absent).

    Returns dict(pool_states, pool_lengths, s (K, 4), node_xy (K, 2), meta, data_sha)."""
    from theorems import t5_cascade as t5
    exp = t5.LIVE
    if MAZE not in exp.mazes or TASK not in exp.tasks or COND not in exp.conditions:
        raise SkipClaim(f"T5's LIVE experiment does not contain {MAZE}/{TASK}/{COND}")
    allow = not ctx.quick
    dplus, dsha = t5.load_dplus(ctx, exp, allow_compute=allow)
    run = t5.load_run(ctx, exp, allow_compute=allow, tasks=(TASK,))
    pl = run.planners[(MAZE, TASK, COND)]
    S, N, E = [], [], []
    for ep in run.episodes[(MAZE, TASK, COND)]:
        for t in range(0, len(ep["waypoint"]), stride):
            w = int(ep["waypoint"][t])
            if w >= 0:                         # graph segment (w = −1: terminal docking)
                S.append(ep["states"][t])
                N.append(pl.xy[w])
                E.append((ep["seed"], ep["episode"], t))
    cells = [(MAZE, k) for k in POOL_TASKS]
    return dict(pool_states=np.concatenate([dplus[c]["states"] for c in cells]),
                pool_lengths=np.concatenate([dplus[c]["lengths"] for c in cells]),
                s=np.asarray(S, float).reshape(-1, 4), node_xy=np.asarray(N, float).reshape(-1, 2),
                meta=dict(maze=MAZE, task=TASK, condition=COND, pool_tasks=list(POOL_TASKS), stride=stride,
                          episodes=len(run.episodes[(MAZE, TASK, COND)]), steps=len(S)),
                data_sha=dict(dplus={f"{MAZE}/{k}": dsha[f"{MAZE}/{k}"] for k in POOL_TASKS},
                              rollouts=run.rollout_sha))


def interface_table(world: dict, cfg: RuleConfig = RULE_CFG, seed: int = TABLE_SEED, *, rules=RULES,
                    mu=mu_path, w1=wasserstein1, coupling=optimal_coupling) -> dict:
    """Per step k and rule: W1(ν_rule(·|s_k), μ_path(·|s_k)) and the optimal coupling's
    squared displacement per dimension. Euclidean norm on raw (x, y, vx, vy) (thm:t6:
    ‖·‖ on S; positions in cell units, velocities in simulator units — no rescaling).

    Steps where μ_path has fewer than ``cfg.min_frames`` atoms (asm:cover) or a rule's
    pool is empty are marked invalid and excluded. ``cost_gap``: |Σγ C − W1| per step
    (the coupling must attain W1)."""
    rng = np.random.default_rng(seed)
    pool = FramePool(world["pool_states"], world["pool_lengths"])
    names = list(rules)
    K = len(world["s"])
    W = np.full((K, len(names)), np.nan)
    SQ = np.zeros((K, len(names), 4))
    gap = np.zeros((K, len(names)))
    n_mu = np.zeros(K, np.int64)
    valid = np.zeros(K, bool)

    def sub(a):
        if len(a) > cfg.max_atoms:
            a = a[np.sort(rng.choice(len(a), cfg.max_atoms, replace=False))]
        return a
    for k in range(K):
        s, nxy = world["s"][k], world["node_xy"][k]
        u = path_direction(s[:2], nxy)
        m = mu(pool, s, nxy, u, cfg)
        nus = [rules[r](pool, s, nxy, u, cfg) for r in names]
        n_mu[k] = len(m)
        if len(m) < cfg.min_frames or any(len(v) == 0 for v in nus):
            continue
        valid[k] = True
        m = sub(m)
        for j, v in enumerate(nus):
            v = sub(v)
            W[k, j] = w1(v, m)
            g = coupling(v, m)
            SQ[k, j] = coupling_square_by_dim(v, m, g)
            gap[k, j] = abs(float((g * ground_cost(v, m)).sum()) - W[k, j])
    return dict(rules=np.array(names), w1=W, sq=SQ, cost_gap=gap, n_mu=n_mu, valid=valid)


def _impl_name(f) -> str:
    return f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', repr(f))}"


def _table(ctx, world, stride, **impl) -> dict:
    """interface_table through the data cache when every implementation is the default."""
    defaults = dict(rules=RULES, mu=mu_path, w1=wasserstein1, coupling=optimal_coupling)
    impl = {k: impl.get(k, v) for k, v in defaults.items()}
    if any(impl[k] is not defaults[k] for k in defaults) or "data_sha" not in world:
        return interface_table(world, RULE_CFG, TABLE_SEED, **impl)
    key = dict(data=world["data_sha"], meta=world["meta"], cfg=RULE_CFG.as_dict(), seed=TABLE_SEED,
               impl={k: _impl_name(v) for k, v in impl.items() if k != "rules"}, rules=sorted(RULES))
    cd = ctx.cached("t6_interface_table", key, lambda: interface_table(world, RULE_CFG, TABLE_SEED, **impl))
    return {k: v for k, v in cd.arrays.items()}


def summarize(table: dict) -> dict:
    """Per rule over valid steps: mean / median / q10 / q90 of W1 and the block shares of
    the pooled coupling mean square Σ_k Σ γ ‖Δ‖² (velocity = dims 2–3, xy = dims 0–1)."""
    v = np.asarray(table["valid"], bool)
    out = {}
    for j, r in enumerate([str(x) for x in table["rules"]]):
        w = table["w1"][v, j]
        sq = table["sq"][v, j].sum(0)
        tot = float(sq.sum())
        out[r] = dict(w1_mean=float(w.mean()), w1_median=float(np.median(w)),
                      w1_q10=float(np.quantile(w, 0.1)), w1_q90=float(np.quantile(w, 0.9)),
                      velocity_share=float(sq[list(VEL_DIMS)].sum() / tot) if tot > 0 else 0.0,
                      xy_share=float(sq[list(XY_DIMS)].sum() / tot) if tot > 0 else 0.0)
    return dict(rules=out, steps=int(v.sum()), skipped=int((~v).sum()),
                mu_atoms_median=float(np.median(table["n_mu"][v])) if v.any() else 0.0,
                max_cost_gap=float(np.nanmax(table["cost_gap"][v])) if v.any() else 0.0)


def ordering_relations(means: dict, slack: float = ORDER_SLACK) -> dict:
    """lem:rules: loose < synth ≲ retarget < off; '≲' read as synth ≤ slack · retarget."""
    return {"loose < synth": bool(means["loose"] < means["synth"]),
            f"synth ≲ retarget (≤ {slack}×)": bool(means["synth"] <= slack * means["retarget"]),
            "retarget < off": bool(means["retarget"] < means["off"])}


def _paired_bootstrap(table: dict, a: str, b: str, rng, n_boot: int = 2000) -> list:
    """95% percentile bootstrap CI (over steps) of mean W1(b) − mean W1(a)
    (:func:`theorems.stats.bootstrap_ci`, our seeded resampling loop)."""
    names = [str(x) for x in table["rules"]]
    v = np.asarray(table["valid"], bool)
    d = table["w1"][v, names.index(b)] - table["w1"][v, names.index(a)]
    return list(bootstrap_ci(d, np.mean, rng, n_resamples=n_boot, level=0.95))


INTERFACE_TOLERANCES = {"rules.*.*": {"rtol": 1e-6, "atol": 1e-9}, "mu_atoms_median": {"atol": 0.0, "rtol": 0.0},
                        "max_cost_gap": {"atol": 1e-8, "rtol": 0.0}}


@registry_writer("t6_interface", description="T6: W1(ν_rule, μ_path) per frame-selection rule on live PointMaze planning steps")
def write_t6_interface(ctx):
    world = pointmaze_world(ctx, STRIDE["all"])
    table = _table(ctx, world, STRIDE["all"])
    vals = summarize(table)
    vals["world"] = world["meta"]
    return RegistryPayload(values=vals, config=dict(rule_cfg=RULE_CFG.as_dict(), world=world["meta"],
                                                    table_seed=TABLE_SEED),
                           seeds=dict(table_seed=TABLE_SEED), tolerances=INTERFACE_TOLERANCES,
                           data_sha256={**{f"dplus/{k}": v for k, v in world["data_sha"]["dplus"].items()},
                                        "rollouts": world["data_sha"]["rollouts"],
                                        "table": arrays_sha256({k: v for k, v in table.items() if k != "rules"})})


def _live_interface(ctx, world, impl) -> tuple[dict, dict, str, dict]:
    """(table, summary, registry comparison text, world) for the live world (or an injected one)."""
    if world is None:
        stride = STRIDE["quick" if ctx.quick else "all"]
        world = pointmaze_world(ctx, stride)
        table = _table(ctx, world, stride, **impl)
        summ = summarize(table)
        if ctx.quick:
            return table, summ, "not compared (--quick uses a subset of the steps)", world
        frozen = read_registry("t6_interface", registry_dir=ctx.registry_dir)
        live = {k: v for k, v in summ.items()}
        live["world"] = world["meta"]
        diff = compare(frozen.values, live, frozen.tolerances)
        return table, summ, ("matches the frozen registry" if diff.ok else "DIFFERS: " + diff.summary()), world
    table = interface_table(world, RULE_CFG, TABLE_SEED, **impl)
    return table, summarize(table), "not compared (injected world)", world


# --------------------------------------------------------------------------- controls
#: planning steps the controls of T6.rules.ordering and T6.velocity_block run on: a seeded
#: subsample (ctx.rng) of the check's valid steps, so a control costs seconds, not minutes
CONTROL_STEPS = 16
ORDERING_RULES = ("loose", "synth", "retarget", "off")     # the rules lem:rules orders


def control_steps(ctx, tag: str, world: dict, table: dict, n: int = CONTROL_STEPS) -> dict:
    """A sub-world of ``world``: the same frame pool, ``n`` of the table's valid planning
    steps drawn without replacement by ``ctx.rng(tag)`` (sorted, so deterministic)."""
    valid = np.flatnonzero(np.asarray(table["valid"], bool))
    idx = np.sort(ctx.rng(tag).choice(valid, size=min(n, valid.size), replace=False)) if valid.size else valid
    return dict(pool_states=world["pool_states"], pool_lengths=world["pool_lengths"],
                s=np.asarray(world["s"], float)[idx].reshape(-1, 4),
                node_xy=np.asarray(world["node_xy"], float)[idx].reshape(-1, 2), steps=idx)


def rule_against_path(pool, s, node_xy, u, cfg):
    """A wrong 'loose' rule (the control of T6.rules.ordering): frames of P(n, r) aligned
    *against* the path direction (the sign of u flipped), i.e. frames of another task's
    traversal of the node. lem:rules (i) is false for it: W1 to μ_path is about twice the
    speed, not the smallest of the rules."""
    return RULES["loose"](pool, s, node_xy, -np.asarray(u, float), cfg)


def ordering_control(ctx, world: dict, table: dict, *, rules=RULES, mu=mu_path, w1=wasserstein1,
                     wrong_rule=rule_against_path, n: int = CONTROL_STEPS) -> dict:
    """The ordering check (:func:`interface_table` → :func:`summarize` →
    :func:`ordering_relations`, the same thresholds) on :func:`control_steps` with the loose
    rule replaced by ``wrong_rule`` (the other rules, μ_path and W1 as the check uses them).
    ``discriminates``: the check reports the ordering broken there."""
    sub = control_steps(ctx, "T6.rules.ordering/control", world, table, n)
    ctl_rules = {r: (wrong_rule if r == "loose" else rules[r]) for r in ORDERING_RULES}
    t = interface_table(sub, RULE_CFG, TABLE_SEED, rules=ctl_rules, mu=mu, w1=w1)
    summ = summarize(t)
    what = (f"negative control: the same ordering check (same μ_path, W1, slack {ORDER_SLACK}) on {len(sub['s'])} "
            f"of the check's planning steps (seeded subsample) with the loose rule replaced by "
            f"{getattr(wrong_rule, '__name__', repr(wrong_rule))}"
            + (" (frames at the node aligned against the path direction: u → −u)" if wrong_rule is rule_against_path
               else "") + "; W1(loose) < W1(synth) must break there")
    if summ["steps"] == 0:
        return dict(what=what, result={"valid steps": 0}, discriminates=False)
    means = {r: v["w1_mean"] for r, v in summ["rules"].items()}
    rel = ordering_relations(means)
    return dict(what=what, result={"mean W1 per rule": {r: round(m, 4) for r, m in means.items()},
                                   "relations": rel, "valid steps": summ["steps"],
                                   "check says": "ordering holds" if all(rel.values()) else "ordering broken"},
                discriminates=not all(rel.values()))


def velocity_share(sq, velocity_dims) -> float:
    """Share of the pooled coupling mean square Σ γ‖Δ‖² (per dimension, ``sq``) carried by
    ``velocity_dims`` (0 when the total is 0)."""
    sq = np.asarray(sq, float)
    tot = float(sq.sum())
    return float(sq[list(velocity_dims)].sum() / tot) if tot > 0 else 0.0


def velocity_control(ctx, world: dict, table: dict, *, coupling=optimal_coupling, velocity_dims=VEL_DIMS,
                     mu=mu_path, n: int = CONTROL_STEPS) -> dict:
    """The share test (optimal coupling, pooled per-dimension squares, share of
    ``velocity_dims`` > ½) on frames whose velocities match μ_path's exactly: at each of
    :func:`control_steps`, ν = the (subsampled) μ_path atoms translated in xy by a vector of
    length r (the selection radius, the scale of the loose rule's xy offsets; seeded
    direction), velocities untouched. For a translate, W1(ν, μ) = |δ| and every optimal
    coupling moves mass only along δ (equality in the triangle inequality), so the
    velocity block carries exactly none of the mean square: the statement is false there
    by construction. ``discriminates``: the test reports no velocity dominance."""
    sub = control_steps(ctx, "T6.velocity_block/control", world, table, n)
    rng = ctx.rng("T6.velocity_block/control-translation")
    pool = FramePool(sub["pool_states"], sub["pool_lengths"])
    sq = np.zeros(4)
    used = 0
    for s, nxy in zip(sub["s"], sub["node_xy"]):
        m = mu(pool, s, nxy, path_direction(s[:2], nxy), RULE_CFG)
        if len(m) < RULE_CFG.min_frames:
            continue
        if len(m) > RULE_CFG.max_atoms:
            m = m[np.sort(rng.choice(len(m), RULE_CFG.max_atoms, replace=False))]
        ang = rng.uniform(0.0, 2 * np.pi)
        d = np.zeros(4)
        d[list(XY_DIMS)] = RULE_CFG.radius * np.array([np.cos(ang), np.sin(ang)])
        v = m + d
        sq += coupling_square_by_dim(v, m, coupling(v, m))
        used += 1
    share = velocity_share(sq, velocity_dims)
    says_dominant = bool(used and share > 0.5)
    return dict(what=(f"negative control: the same share test (optimal coupling, share of the velocity block > ½) "
                      f"on {used} of the check's planning steps (seeded subsample) with ν = μ_path's own atoms "
                      f"translated in xy by the selection radius r = {RULE_CFG.radius} (velocities matched "
                      "exactly): every optimal coupling moves mass along the translation only, so the velocity "
                      "block carries none of the mean square and 'velocity dominates' is false by construction"),
                result={"velocity share": round(share, 6), "steps": used,
                        "check says": "velocity dominates" if says_dominant else "no velocity dominance"},
                discriminates=bool(used) and not says_dominant)


def _scaled_table(ctx, world: dict, scale: np.ndarray, coupling) -> dict:
    """The loose rule's table under the velocity-rescaled metric (the units robustness of
    T6.velocity_block), through the data cache for the default coupling on live data."""
    def make():
        return interface_table(world, RULE_CFG, TABLE_SEED, rules={"loose": RULES["loose"]},
                               w1=lambda a, b: wasserstein1(a * scale, b * scale),
                               coupling=lambda a, b: coupling(a * scale, b * scale))
    if coupling is not optimal_coupling or "data_sha" not in world:
        return make()
    key = dict(data=world["data_sha"], meta=world["meta"], cfg=RULE_CFG.as_dict(), seed=TABLE_SEED,
               scale=[float(x).hex() for x in scale], impl=_impl_name(coupling), rules=["loose"])
    return dict(ctx.cached("t6_velocity_scaled_table", key, make).arrays)


@claim("T6.rules.ordering", kind="E", paper="lem:rules (i)-(iv), def:mpath, def:nu",
       statement="W1(loose) < W1(synth) ≲ W1(retarget) < W1(off) on live data",
       code=("topogates.frames.RULES", "topogates.frames.mu_path", "topogates.transport.wasserstein1"),
       registry="t6_interface", depends=("T6.bound",),
       node="lem:rules")
@frames_on_backends
def rules_ordering(ctx, *, world=None, rules=RULES, mu=mu_path, w1=wasserstein1, control_rule=rule_against_path):
    """Mean W1(ν_rule, μ_path) over the live planning steps in the order of lem:rules
    (:func:`ordering_relations`), the table matching the frozen ``t6_interface`` in mode
    "all". Control (:func:`ordering_control`): the same check with ``control_rule`` (default:
    the loose frames aligned against the path) in the loose rule's place, on a seeded
    subsample of the steps; it must report the ordering broken."""
    impl = dict(rules=rules, mu=mu, w1=w1)
    table, summ, frozen_txt, w = _live_interface(ctx, world, impl)
    if summ["steps"] == 0:
        return Evidence(passed=False, measured="no valid planning step (μ_path never had ≥ min_frames atoms)",
                        tried=f"{summ['skipped']} steps")
    means = {r: v["w1_mean"] for r, v in summ["rules"].items()}
    rel = ordering_relations(means)
    rng = np.random.default_rng(TABLE_SEED)
    cis = {f"{b} − {a}": _paired_bootstrap(table, a, b, rng)
           for a, b in (("loose", "synth"), ("synth", "retarget"), ("retarget", "off"))
           if a in means and b in means}
    ok = all(rel.values()) and not frozen_txt.startswith("DIFFERS")
    control = ordering_control(ctx, w, table, rules=rules, mu=mu, w1=w1, wrong_rule=control_rule)
    return Evidence(
        passed=bool(ok), control=control,
        measured={"mean W1 per rule": {r: round(m, 4) for r, m in means.items()}, "relations": rel,
                  "frozen registry": frozen_txt},
        tried=f"{summ['steps']} live planning steps ({summ['skipped']} skipped: asm:cover), {len(means)} rules",
        explanation=("Ordering of lem:rules reproduced." if all(rel.values()) else
                     "The ordering of lem:rules does NOT reproduce on these states: see relations.")
        + " Frames are (x, y, vx, vy) with the raw Euclidean norm; the frame pool is the D⁺ of every medium task.",
        details={"summary": summ, "bootstrap_95ci_over_steps": cis, "rule_config": RULE_CFG.as_dict(),
                 "slack": ORDER_SLACK})


PAPER_VEL_SHARE = 0.981
PAPER_VEL_TOL = {"atol": printed_tolerance("98.1")["atol"] / 100, "rtol": 0.0}


@claim("T6.velocity_block", kind="E", paper="rem:t5-numeric (block-wise diagnosis), lem:rules (ii)",
       statement="share of the mean-square interface distance carried by the velocity block (paper 98.1%)",
       code=("topogates.transport.optimal_coupling", "topogates.transport.coupling_square_by_dim"),
       registry="t6_interface", reference=PAPER_VEL_SHARE, tolerance=PAPER_VEL_TOL,
       tolerance_reason="98.1% printed to one decimal: half a unit in the last digit; the paper's states are 29-D AntMaze, ours 4-D PointMaze",
       depends=("T6.rules.ordering",),
       node="lem:rules")
@frames_on_backends
def velocity_block(ctx, *, world=None, coupling=optimal_coupling, velocity_dims=VEL_DIMS,
                   control_frames=None):
    """Share of Σ γ*‖Δ‖² carried by the velocity block under the loose rule's optimal W1
    coupling γ* (the paper's W̄1 is 'the loose case of lem:rules (i)'), pooled over steps.

    Passes when (a) the coupling attains W1 on every step (|Σγ C − W1| ≤ 1e-7·(1+W1))
    and (b) the velocity block carries the majority (> ½) of the mean square — the
    'qvel dominance' the paper's remark rests on. The paper's 98.1% is compared, not
    required (29-D AntMaze vs 4-D PointMaze).

    Control (:func:`velocity_control`): the same share test on frames whose velocities
    match μ_path's exactly (μ_path's atoms translated in xy by the selection radius), where
    the velocity block carries none of the mean square; it must report no dominance.
    ``control_frames`` overrides the control (tests: a control that cannot discriminate).

    Units robustness (issue #14, fixed before running, kept beside the control): in raw
    units the xy offsets of the loose rule's frames are bounded by the selection radius
    while speeds are ~3.4, so a raw majority could follow from the units. The same share,
    same frames, with the velocity block rescaled to the xy scale (c = RMS xy spread / RMS
    velocity spread of the frame pool, optimal couplings recomputed under the rescaled
    metric) must stay > ½; otherwise INCONCLUSIVE (cannot_discriminate)."""
    table, summ, frozen_txt, w = _live_interface(ctx, world, dict(coupling=coupling))
    if summ["steps"] == 0:
        return Evidence(passed=False, measured="no valid planning step", tried=f"{summ['skipped']} steps")
    names = [str(x) for x in table["rules"]]
    v = np.asarray(table["valid"], bool)
    shares = {r: velocity_share(table["sq"][v, j].sum(0), velocity_dims) for j, r in enumerate(names)}
    gap_ok = bool(np.all(table["cost_gap"][v] <= 1e-7 * (1 + np.abs(table["w1"][v]))))
    share = shares["loose"]
    ok = gap_ok and share > 0.5 and not frozen_txt.startswith("DIFFERS")
    control = (control_frames or velocity_control)(ctx, w, table, coupling=coupling, velocity_dims=velocity_dims)
    ctl_share = control["result"].get("velocity share") if isinstance(control.get("result"), dict) else None
    # units robustness (docstring)
    ps = np.asarray(w["pool_states"], float)
    vd, xd = list(velocity_dims), [d for d in range(ps.shape[1]) if d not in velocity_dims]
    rms = lambda a: float(np.sqrt(((a - a.mean(0)) ** 2).sum(1).mean()))
    c = rms(ps[:, xd]) / rms(ps[:, vd]) if rms(ps[:, vd]) > 0 else 1.0
    scale = np.ones(ps.shape[1])
    scale[vd] = c
    sc_table = _scaled_table(ctx, w, scale, coupling)
    sv = np.asarray(sc_table["valid"], bool)
    scaled_share = velocity_share(sc_table["sq"][sv, 0].sum(0) * scale ** 2, velocity_dims)
    survives = bool(scaled_share > 0.5)
    units = {"what": f"the same share (loose rule, same frames) with the velocity block rescaled to the xy scale "
                     f"(×{c:.4g}: pool RMS spreads equalised), couplings recomputed",
             "velocity share (rescaled)": round(scaled_share, 4), "scale": c, "steps": int(sv.sum()),
             "survives (> ½)": survives}
    inconclusive = None
    if ok and not survives:
        inconclusive = {"category": "cannot_discriminate",
                        "reason": f"velocity share {share:.3f} in raw units but {scaled_share:.3f} once the "
                                  f"velocity block is put on the xy scale: the raw majority follows from the "
                                  f"units (xy offsets bounded by the selection radius, speeds ~3.4), not from "
                                  f"a velocity mismatch"}
    return Evidence(
        passed=bool(ok), control=control, inconclusive=inconclusive,
        measured={"velocity share (loose)": round(share, 4), "xy share (loose)": round(1 - share, 4),
                  "velocity share, velocities on the xy scale (units robustness)": round(scaled_share, 4),
                  "velocity share, velocities matched and xy translated (control)": ctl_share,
                  "coupling attains W1": gap_ok, "frozen registry": frozen_txt},
        reference=PAPER_VEL_SHARE, tolerance=PAPER_VEL_TOL, agrees=bool(within(share, PAPER_VEL_SHARE, PAPER_VEL_TOL)),
        tried=f"{summ['steps']} live planning steps, loose-rule optimal couplings",
        explanation=("Velocities (simulator units, mean speed ≈ 3.4 per cell unit of position) dominate the "
                     "4-D interface distance as in the paper; in 4-D the xy share is 1 − velocity share "
                     "(the paper's 29-D states have further blocks)."),
        details={"velocity_share_per_rule": shares, "max_cost_gap": float(np.nanmax(table["cost_gap"][v])),
                 "units_robustness": units})


# =========================================================================== T6.rules.success

GCBC_CFG = GCBCConfig()
SUCCESS_RULES = ("loose", "synth", "retarget", "off")        # the rules of the paper's ablation
#: the unit of replication: GCBC executors trained under these seeds (same data, same config).
#: One executor's success is a property of that executor, not of the rule: under the pinned
#: kernels executor 0 scores 60% with 'loose', executor 1 100% (issue #13), so a verdict
#: on one executor moves with the CPU. Fixed before the 5-executor table was first run.
EXECUTOR_SEEDS = (0, 1, 2, 3, 4)
SUCCESS_SEEDS = (0,)                                        # evaluation seed group: the α-paired resets
SUCCESS_EPISODES = 50                                       # episodes per (executor, rule)
LIVE_EPISODES = 10                                          # --all: executor 0, episodes 0–9
HOLM_ALPHA = 0.05                                           # family-wise level of the monotone test
PAPER_SUCCESS = {"loose": 90.0, "synth": 77.0, "retarget": 67.0, "off": 62.0}
PAPER_SUCCESS_TOL = printed_tolerance("90")
N_BOOT = 5000
#: the harder condition (issue #14 item 6, fixed in code before any of its rollouts): task 1
#: nearly saturates (93.6 / 92.8 / 100 / 97.2 %), so the ordering is judged on a second task
#: of the same maze (the executors were trained on the maze's D⁺, so none is retrained),
#: chosen from the maze map alone by :func:`harder_task`.
HARD_RULE = ("the medium task other than task 1 whose start→goal BFS path over free cells "
             "(4-connected) is longest; ties: the most turns on its fewest-turn shortest path; "
             "then the lowest task index (computed from the maze map, independent of any outcome)")
HARD_EPISODES = 50                                          # episodes per (executor, rule) on the harder task
SATURATION_SR = 98.0                                        # every rule ≥ 98 % there → cannot discriminate


def _executor_inputs(ctx, world_dplus: dict, dplus_sha: dict, *, allow_compute: bool, seed: int):
    """(states, actions, training config, cache key) of the GCBC executor of training seed
    ``seed``: D⁺ of every medium task with its actions by exact replay."""
    from dataclasses import replace as _replace
    cfg_train = _replace(GCBC_CFG, seed=int(seed))
    from theorems import t5_cascade as t5
    from topogates.envs.oracle import split_trajectories
    S, A = [], []
    for k in POOL_TASKS:
        cfg = t5.LIVE.oracle(MAZE, k)
        d = world_dplus[(MAZE, k)]
        key = dict(data=dplus_sha[f"{MAZE}/{k}"], oracle=cfg.as_dict())
        comp = (lambda cfg=cfg, d=d: dict(actions=replay_actions(cfg, d))) if allow_compute else \
            (lambda: (_ for _ in ()).throw(SkipClaim("--quick: replayed D⁺ actions not cached")))
        acts = ctx.cached("t6_dplus_actions", key, comp).arrays["actions"]
        S += split_trajectories(d["states"], d["lengths"])
        A += np.split(acts, np.cumsum(d["lengths"] - 1)[:-1])
    from importlib.metadata import version
    from topogates.numerics import numerics_key
    key = dict(data={f"{MAZE}/{k}": dplus_sha[f"{MAZE}/{k}"] for k in POOL_TASKS}, gcbc=cfg_train.as_dict(),
               torch=version("torch"), numerics=numerics_key())
    return S, A, cfg_train, key


def _executor_arrays(out: dict) -> dict:
    return {**{f"w:{k}": v for k, v in out["state"].items()},
            "train_loss": np.array([out["train_loss"]]), "heldout_loss": np.array([out["heldout_loss"]])}


def gcbc_executor(ctx, world_dplus: dict, dplus_sha: dict, *, allow_compute: bool, seed: int = 0) -> dict:
    """The GCBC executor (training seed ``seed``) trained on D⁺ of every medium task (actions
    by exact replay), cached by the D⁺ content hashes, the training config and the numerics."""
    S, A, cfg_train, key = _executor_inputs(ctx, world_dplus, dplus_sha, allow_compute=allow_compute, seed=seed)

    def train():
        return _executor_arrays(train_gcbc(S, A, cfg_train, log=ctx.log))
    if not allow_compute:
        train = lambda: (_ for _ in ()).throw(SkipClaim("--quick: GCBC executor not cached"))  # noqa: E731
    cd = ctx.cached("t6_gcbc", key, train)
    return dict(state={k[2:]: v for k, v in cd.arrays.items() if k.startswith("w:")},
                train_loss=float(cd.arrays["train_loss"][0]), heldout_loss=float(cd.arrays["heldout_loss"][0]),
                sha=cd.sha256)


@timed("executors")
def _train_executor_job(job) -> dict:
    """Worker (module level, picklable): one ``train_gcbc`` from (states, actions, config)."""
    S, A, cfg = job
    return train_gcbc(S, A, GCBCConfig(**cfg))


def prefetch_executors(ctx, seeds) -> int:
    """Train the GCBC executors of ``seeds`` that are not cached yet side by side, one per
    task on the fan-out executor (:func:`topogates.envs.pointmaze.run_jobs`: local processes,
    or a Dask cluster), and cache them under :func:`gcbc_executor`'s keys, so that the
    serial loops over executors find them cached. Returns how many were trained.

    Exact: ``train_gcbc`` is a function of its arguments (seeded numpy and torch generators,
    one thread, deterministic algorithms) under the numerics pinned by the environment,
    which worker processes inherit (``topogates.numerics``), so an executor trained in a
    worker has the bytes it has when trained here (``tests/test_t6.py``). The executors were
    trained one after another, each ~3 min under the pinned kernels: the longest serial
    chain of a cold run (issue 17)."""
    if ctx.quick:
        return 0
    from theorems import t5_cascade as t5
    from theorems.pointmaze_data import probe
    from topogates.envs.pointmaze import run_jobs
    dplus, dsha = t5.load_dplus(ctx, t5.LIVE, allow_compute=True)
    todo = []
    for s in seeds:
        S, A, cfg, key = _executor_inputs(ctx, dplus, dsha, allow_compute=True, seed=s)
        if probe(ctx, "t6_gcbc", key) is None:
            todo.append((S, A, cfg, key))
    if len(todo) < 2:
        return 0
    ctx.log(f"training {len(todo)} GCBC executors side by side (seeds {[c.seed for _, _, c, _ in todo]})")
    res = run_jobs(_train_executor_job, [(S, A, cfg.as_dict()) for S, A, cfg, _ in todo])
    for (_, _, _, key), out in zip(todo, res):
        ctx.cached("t6_gcbc", key, lambda out=out: _executor_arrays(out))
    return len(todo)


def bfs_path_stats(maze_map, start, goal) -> dict:
    """Shortest start→goal path over free cells (4-connected) of a 0/1 map (1 = wall):
    its length in cell steps, the number of shortest paths, and the fewest turns (direction
    changes) over the shortest paths. Pure map computation (no rollout, no outcome)."""
    from collections import deque
    m = np.asarray(maze_map)
    H, W = m.shape
    moves = ((1, 0), (-1, 0), (0, 1), (0, -1))

    def dist(src):
        d, q = {tuple(src): 0}, deque([tuple(src)])
        while q:
            c = q.popleft()
            for di, dj in moves:
                n = (c[0] + di, c[1] + dj)
                if 0 <= n[0] < H and 0 <= n[1] < W and m[n] == 0 and n not in d:
                    d[n] = d[c] + 1
                    q.append(n)
        return d
    s, g = tuple(int(x) for x in start), tuple(int(x) for x in goal)
    ds, dg = dist(s), dist(g)
    if g not in ds:
        return dict(length=None, n_shortest=0, turns=None)
    L = ds[g]
    on = sorted((c for c in ds if c in dg and ds[c] + dg[c] == L), key=lambda c: ds[c])
    count, turns = {s: 1}, {(s, mv): 0 for mv in moves}     # turns[(cell, last move)]
    for c in on[1:]:
        count[c] = 0
        for mv in moves:
            p = (c[0] - mv[0], c[1] - mv[1])
            if p in count and ds[p] == ds[c] - 1:
                count[c] += count[p]
                best = min(turns[(p, m0)] + (0 if (m0 == mv or p == s) else 1)
                           for m0 in moves if (p, m0) in turns)
                turns[(c, mv)] = min(turns.get((c, mv), best), best)
    return dict(length=int(L), n_shortest=int(count[g]),
                turns=int(min(v for (c, _), v in turns.items() if c == g)) if L else 0)


def harder_task(maze: str = MAZE, exclude=(TASK,)) -> dict:
    """The harder condition by :data:`HARD_RULE`: among the maze's tasks not in ``exclude``,
    the longest BFS path; ties by the most turns, then the lowest index. Returns the task
    and every candidate's path statistics (recorded in the registry)."""
    from topogates.envs.pointmaze import MAZES, TASKS
    per = {k: bfs_path_stats(MAZES[maze], *TASKS[maze][k - 1]) for k in range(1, len(TASKS[maze]) + 1)}
    cand = [k for k in per if k not in exclude and per[k]["length"] is not None]
    task = min(cand, key=lambda k: (-per[k]["length"], -per[k]["turns"], k))
    return dict(task=int(task), rule=HARD_RULE, maze=maze, excluded=[int(k) for k in exclude],
                per_task={str(k): v for k, v in per.items()})


HARD_TASK = harder_task()["task"]          # fixed from the map at import (before any rollout)


def run_rule_episodes(ctx, seeds, episodes: int, rules=SUCCESS_RULES, executor_seed: int = 0,
                      task: int = TASK) -> dict:
    """α-paired rollouts (episode e of seed group g has the same reset in every rule) of
    the GCBC executor under each rule on (medium, ``task``; task 1 unless the harder
    condition). Returns per-rule outcome arrays."""
    from theorems import t5_cascade as t5
    from topogates.envs.pointmaze import episode_seed, task_cells
    world = pointmaze_world(ctx, STRIDE["all"])
    dplus, dsha = t5.load_dplus(ctx, t5.LIVE, allow_compute=not ctx.quick)
    ex = gcbc_executor(ctx, dplus, dsha, allow_compute=not ctx.quick, seed=executor_seed)
    run = t5.load_run(ctx, t5.LIVE, allow_compute=not ctx.quick, tasks=(task,))
    pl = run.planners[(MAZE, task, COND)]
    start, goal = task_cells(MAZE, task)
    horizon = t5.LIVE.steps(MAZE)
    jobs, owner = [], []
    for r in rules:
        for g in seeds:
            sd = [episode_seed("t6_rules", g, MAZE, task, e) for e in range(episodes)]
            jobs.append((ex["state"], pl.arrays(), pl.config.as_dict(), world["pool_states"],
                         world["pool_lengths"], r, RULE_CFG.as_dict(), MAZE, start, goal, sd, horizon))
            owner.append((r, g))
    from topogates.envs.pointmaze import run_jobs
    ctx.log(f"GCBC rule rollouts (executor {executor_seed}, task {task}): {len(jobs)} jobs × {episodes} episodes")
    res = run_jobs(rule_rollout_batch, jobs)
    out = {r: dict(success=[], steps=[], fallbacks=0) for r in rules}
    for (r, g), eps in zip(owner, res):
        out[r]["success"].append([int(e["success"]) for e in eps])
        out[r]["steps"].append([int(e["steps"]) for e in eps])
        out[r]["fallbacks"] += sum(e["fallbacks"] for e in eps)
    return dict(rules=out, executor={k: ex[k] for k in ("train_loss", "heldout_loss", "sha")},
                data_sha=world["data_sha"])


def executor_ci(sr_by_executor) -> list:
    """95% t-interval of the mean success (%) over executors (scipy.stats), clipped to
    [0, 100]; a zero-spread sample gives the point."""
    x = np.asarray(sr_by_executor, float)
    if x.size < 2 or np.all(x == x[0]):
        return [float(x.mean()), float(x.mean())]
    lo, hi = stats.t.interval(0.95, x.size - 1, loc=x.mean(), scale=stats.sem(x))
    return [float(max(lo, 0.0)), float(min(hi, 100.0))]


def _condition_rules(per_ex: dict) -> dict:
    """Per rule: per-executor SR (%), mean, 95% t-CI, outcomes, mean steps, fallbacks."""
    rules = {}
    for r in SUCCESS_RULES:
        succ = [per_ex[s]["rules"][r]["success"][0] for s in EXECUTOR_SEEDS]
        sr = [100.0 * float(np.mean(x)) for x in succ]
        rules[r] = dict(sr_by_executor=sr, sr_mean=float(np.mean(sr)), ci95=executor_ci(sr), success=succ,
                        mean_steps=float(np.mean([per_ex[s]["rules"][r]["steps"] for s in EXECUTOR_SEEDS])),
                        fallbacks=int(sum(per_ex[s]["rules"][r]["fallbacks"] for s in EXECUTOR_SEEDS)))
    return rules


@registry_writer("t6_success", description="T6.rules.success: success per frame-selection rule of 5 GCBC executors (training seeds) on PointMaze medium task 1 and on the harder task (HARD_RULE)")
def write_t6_success(ctx):
    import time
    t0 = time.perf_counter()
    prefetch_executors(ctx, EXECUTOR_SEEDS)
    per_ex = {s: run_rule_episodes(ctx, SUCCESS_SEEDS, SUCCESS_EPISODES, executor_seed=s) for s in EXECUTOR_SEEDS}
    t1 = time.perf_counter()
    sel = harder_task()
    per_hard = {s: run_rule_episodes(ctx, SUCCESS_SEEDS, HARD_EPISODES, executor_seed=s, task=sel["task"])
                for s in EXECUTOR_SEEDS}
    t2 = time.perf_counter()
    ctx.log(f"t6_success: task {TASK} rollouts {t1 - t0:.1f}s, harder task {sel['task']} rollouts {t2 - t1:.1f}s")
    rules = _condition_rules(per_ex)
    execs = {str(s): dict(train_loss=per_ex[s]["executor"]["train_loss"], heldout_loss=per_ex[s]["executor"]["heldout_loss"])
             for s in EXECUTOR_SEEDS}
    harder = dict(task=sel["task"], selection=dict(rule=sel["rule"], excluded=sel["excluded"], per_task=sel["per_task"]),
                  episodes=HARD_EPISODES, rules=_condition_rules(per_hard))
    vals = dict(rules=rules, executors=execs, executor_seeds=list(EXECUTOR_SEEDS), maze=MAZE, task=TASK,
                seed_group=SUCCESS_SEEDS[0], episodes=SUCCESS_EPISODES, harder=harder)
    return RegistryPayload(values=vals, config=dict(gcbc=GCBC_CFG.as_dict(), rule_cfg=RULE_CFG.as_dict(),
                                                    rules=list(SUCCESS_RULES), maze=MAZE, task=TASK,
                                                    executor_seeds=list(EXECUTOR_SEEDS), episodes=SUCCESS_EPISODES,
                                                    harder=dict(rule=HARD_RULE, task=sel["task"],
                                                                episodes=HARD_EPISODES,
                                                                saturation_sr=SATURATION_SR),
                                                    test=dict(kind="paired t (one-sided) over executors, Holm",
                                                              alpha=HOLM_ALPHA)),
                           seeds=dict(eval_seed_group=SUCCESS_SEEDS[0], gcbc_seeds=list(EXECUTOR_SEEDS)),
                           data_sha256={**{f"gcbc/{s}": per_ex[s]["executor"]["sha"] for s in EXECUTOR_SEEDS},
                                        "rollouts": per_ex[EXECUTOR_SEEDS[0]]["data_sha"]["rollouts"]},
                           tolerances={"rules.*.sr_by_executor[*]": {"atol": 0.0, "rtol": 0.0},
                                       "rules.*.*": {"atol": 1e-9, "rtol": 1e-9},
                                       "harder.rules.*.sr_by_executor[*]": {"atol": 0.0, "rtol": 0.0},
                                       "harder.rules.*.*": {"atol": 1e-9, "rtol": 1e-9},
                                       "executors.*.*": {"atol": 1e-9, "rtol": 1e-6}})


def interface_means(ctx) -> dict:
    """Mean W1(ν_rule, μ_path) per rule from the frozen t6_interface registry."""
    doc = read_registry("t6_interface", registry_dir=ctx.registry_dir)
    return {r: v["w1_mean"] for r, v in doc.values["rules"].items()}


def holm(pvalues: list, alpha: float = HOLM_ALPHA) -> list:
    """Holm's step-down rejections at ``alpha`` (:func:`theorems.stats.holm_reject`: scipy.stats
    has Benjamini–Hochberg but no family-wise step-down procedure)."""
    return holm_reject(pvalues, alpha)


def monotone_violations(w1: dict, sr_by_executor: dict, rng=None, *, alpha: float = HOLM_ALPHA) -> list:
    """cor:rollout: SR non-increasing in W1. For every pair a, b with W1(a) < W1(b), a paired
    one-sided t-test over executors (α-paired episodes, the same executors under both
    rules) of H1: SR(b) > SR(a); Holm over the pairs at ``alpha``. A violation is a
    rejected pair. Equal samples give p = 1; a constant nonzero difference p = 0 or 1 by
    its sign. ``rng`` is unused (kept for the override signature)."""
    rules = sorted(sr_by_executor, key=lambda r: w1[r])
    pairs, ps = [], []
    for i, a in enumerate(rules):
        for b in rules[i + 1:]:
            if not w1[a] < w1[b]:
                continue
            d = np.asarray(sr_by_executor[b], float) - np.asarray(sr_by_executor[a], float)
            if d.size < 2 or np.all(d == d[0]):
                p = 1.0 if d.size == 0 or d[0] <= 0 else 0.0
            else:
                p = float(stats.ttest_1samp(d, 0.0, alternative="greater").pvalue)
            pairs.append((a, b, d))
            ps.append(p)
    rej = holm(ps, alpha) if ps else []
    return [{"lower W1": a, "higher W1": b, "SR(higher) − SR(lower) per executor": [float(x) for x in d],
             "p (one-sided paired t)": p, "Holm": "rejected"}
            for (a, b, d), p, r in zip(pairs, ps, rej) if r]


def judge_ordering(w1: dict, sr_by_executor: dict, *, monotone=monotone_violations,
                   saturation: float = SATURATION_SR) -> dict:
    """The pre-registered verdict rule of T6.rules.success on one condition's table
    (per rule, SR % per executor). Fixed before the harder condition was run:

    1. every rule's mean SR ≥ ``saturation`` (98 %) → ``cannot_discriminate``;
    2. otherwise the paired one-sided t-tests over executors, Holm at HOLM_ALPHA:
       ``reverse`` = :func:`monotone_violations` under the true W1 ranks (SR significantly
       *higher* at the higher W1: the reverse of the paper's ordering); ``paper`` = the same
       test with the W1 ranks reversed (the control: SR significantly *lower* at the higher
       W1, the paper's ordering). A rejected ``reverse`` pair → ``refuted`` (the statement's
       own regime: an unsaturated table); else a rejected ``paper`` pair → ``pass``; else
       ``not_significant``.

    The control is ``{what, result, discriminates}`` with ``discriminates`` = the reversed-W1
    test rejects a pair (the check could have failed), on every outcome."""
    sr = {r: [float(x) for x in v] for r, v in sr_by_executor.items()}
    means = {r: float(np.mean(v)) for r, v in sr.items()}
    saturated = all(m >= saturation for m in means.values())
    reverse = monotone(w1, sr)
    ranks = sorted(w1, key=lambda r: w1[r])
    reversed_w1 = {r: w1[ranks[len(ranks) - 1 - i]] for i, r in enumerate(ranks)}
    paper = monotone({r: reversed_w1[r] for r in sr}, sr)
    control = dict(what="the same paired Holm test with the W1 ranks of the rules reversed (the ordering the "
                        "statement forbids): it rejects a pair when SR falls significantly as W1 grows",
                   result={"rejected pairs": len(paper),
                           "pairs": [f"SR({v['higher W1']}) > SR({v['lower W1']})" for v in paper]},
                   discriminates=bool(paper))
    if saturated:
        outcome = "cannot_discriminate"
    elif reverse:
        outcome = "refuted"
    elif paper:
        outcome = "pass"
    else:
        outcome = "not_significant"
    return dict(outcome=outcome, saturated=saturated, means=means, reverse=reverse, paper=paper,
                control=control, saturation=saturation)


@claim("T6.rules.success", kind="E", paper="cor:rollout, lem:rules (ordering vs the ablation 90 > 77 ≳ 67 > 62)",
       statement="success rate decreases as interface W1 grows (paper 90 > 77 ≳ 67 > 62) with a learned goal-conditioned executor",
       code=("topogates.executor.train_gcbc", "topogates.executor.rule_rollout", "topogates.frames.RULES"),
       registry="t6_success", reference=PAPER_SUCCESS, tolerance=PAPER_SUCCESS_TOL,
       tolerance_reason="printed as integers: half a unit in the last digit",
       depends=("T6.rules.ordering", "T6.bound"),
       node="cor:rollout", proof_uses=("thm:t6", "lem:rules"))
@frames_on_backends
def rules_success(ctx, *, interface=interface_means, monotone=monotone_violations, runner=run_rule_episodes):
    """Frozen table: 5 GCBC executors (training seeds :data:`EXECUTOR_SEEDS`) × 4 rules ×
    α-paired episodes (the same resets under every rule and executor) on two conditions of
    PointMaze medium, both stored and reported:

    * task 1, 50 episodes (the original condition; it nearly saturates: 93.6 / 92.8 / 100 /
      97.2 % at a6d3df8, so it cannot test the ordering — reported, not judged);
    * the **harder condition**, stated up front (issue #14 item 6) and fixed in code before
      any of its rollouts: :data:`HARD_RULE` — the medium task other than task 1 with the
      longest start→goal BFS path over free cells, ties by the most turns on the
      fewest-turn shortest path, then the lowest index (:func:`harder_task`, pure map
      computation; the candidates' statistics are stored). On medium this is task 4 (length
      10, tied with tasks 1 and 2; 6 turns against 5), :data:`HARD_EPISODES` episodes. The
      executors are trained on the maze's D⁺ (every medium task), so none is retrained.

    W1 per rule is the frozen t6_interface mean (task 1's live planning steps; the rules'
    W1 ranks are what the test uses).

    Pre-registered verdict rule (written before the harder condition was run;
    :func:`judge_ordering`): the ordering is judged on the harder condition.

    * every rule's mean SR ≥ 98 % there (saturated) → INCONCLUSIVE (cannot_discriminate);
    * otherwise the paired one-sided t-tests over executors, Holm-corrected
      (:func:`monotone_violations`): the reverse ordering significant (SR higher at a higher
      W1) → REFUTED, the pair and its per-executor SRs pinned (re-derived from the stored
      outcomes every run); else the paper's ordering significant (the reversed-W1 control
      rejects a pair) → PASS; else INCONCLUSIVE (not_significant);
    * the control (the reversed-W1 test on the harder table) is in the evidence on every
      return path with ``discriminates`` set; task 1's tests are reported beside it;
    * the paper's strict ordering 90 > 77 ≳ 67 > 62 is reported, and its numbers compared
      (on the harder condition).

    ``--all``: executor 0, episodes 0–9 of every rule on task 1 rerun live: identical to the
    frozen ones under the same numerics, consistent by Fisher's test under others
    (:func:`compare_live_outcomes`)."""
    frozen = read_registry("t6_success", registry_dir=ctx.registry_dir)
    fv = frozen.values
    if "sr_by_executor" not in next(iter(fv["rules"].values())) or "harder" not in fv:
        return Evidence(passed=False, measured="registry predates the executor-seed table or the harder "
                        "condition; regenerate it (python verify.py --regenerate t6_success)", tried="nothing")
    problems = rederive_success(fv)          # the stored numbers the verdict rests on
    hv = fv["harder"]
    sel = harder_task()
    if int(hv["task"]) != sel["task"]:
        problems.append(f"$.values.harder.task: stored {hv['task']}, the rule fixed in code picks {sel['task']} "
                        f"({HARD_RULE})")
    w1 = interface(ctx)
    sr1 = {r: fv["rules"][r]["sr_by_executor"] for r in SUCCESS_RULES}
    srh = {r: hv["rules"][r]["sr_by_executor"] for r in SUCCESS_RULES}
    j1 = judge_ordering(w1, sr1, monotone=monotone)       # reported only
    jh = judge_ordering(w1, srh, monotone=monotone)       # the verdict
    control = jh["control"]
    live_txt, live_cmp = "not rerun (--quick)", None
    if not ctx.quick:
        live = runner(ctx, (0,), LIVE_EPISODES)
        live_cmp = compare_live_outcomes(fv, frozen.provenance, live)
        problems += live_cmp["problems"]
        live_txt = live_cmp["summary"]
    means = jh["means"]
    paper_order = {"loose > synth": means["loose"] > means["synth"],
                   "synth ≳ retarget": means["synth"] >= means["retarget"],
                   "retarget > off": means["retarget"] > means["off"]}
    n_ex = len(fv["executor_seeds"])
    tried = (f"{n_ex} GCBC executors (training seeds) × {len(SUCCESS_RULES)} rules × α-paired episodes on medium "
             f"task {fv['task']} ({fv['episodes']} episodes, reported) and the harder task {hv['task']} "
             f"({hv['episodes']} episodes, judged) (frozen)"
             + ("" if ctx.quick else f"; live: executor 0 × {LIVE_EPISODES} episodes × {len(SUCCESS_RULES)} "
                                     f"rules on task {fv['task']}"))
    if problems:
        return Evidence(passed=False, measured={"problems": problems, "live": live_txt}, tried=tried,
                        control=control, details={"live_comparison": live_cmp})

    def table(cv, j):
        return {"SR % (mean over executors [95% t-CI])": {r: f"{cv['rules'][r]['sr_mean']:.1f} "
                                                          f"[{cv['rules'][r]['ci95'][0]:.1f}, "
                                                          f"{cv['rules'][r]['ci95'][1]:.1f}]" for r in SUCCESS_RULES},
                "SR % per executor": {r: [round(x, 1) for x in cv["rules"][r]["sr_by_executor"]]
                                      for r in SUCCESS_RULES},
                "saturated (every rule ≥ 98 %)": j["saturated"],
                "reverse ordering (SR rises with W1, Holm)": j["reverse"] or "no significant pair",
                "paper's ordering (reversed-W1 test, Holm)": j["paper"] or "no significant pair",
                "outcome of the verdict rule": j["outcome"]}
    measured = {f"harder condition: task {hv['task']} (judged)": table(hv, jh),
                f"task {fv['task']} (reported)": table(fv, j1),
                "harder-task rule": HARD_RULE,
                "W1 per rule": {r: round(w1[r], 4) for r in SUCCESS_RULES},
                "paper's strict ordering (harder condition)": paper_order, "live": live_txt}
    common = dict(measured=measured, tried=tried, reference=PAPER_SUCCESS, tolerance=PAPER_SUCCESS_TOL,
                  agrees=bool(within(means, PAPER_SUCCESS, PAPER_SUCCESS_TOL)), control=control,
                  details={"harder": {"task": hv["task"], "selection": hv["selection"], "episodes": hv["episodes"],
                                      "per_rule": {r: {k: v for k, v in hv["rules"][r].items() if k != "success"}
                                                   for r in hv["rules"]},
                                      "judgement": {k: v for k, v in jh.items() if k != "control"}},
                           "task1": {"per_rule": {r: {k: v for k, v in fv["rules"][r].items() if k != "success"}
                                                  for r in fv["rules"]},
                                     "judgement": {k: v for k, v in j1.items() if k != "control"},
                                     "control": j1["control"]},
                           "violations": jh["reverse"], "control_violations": jh["paper"],
                           "executors": fv["executors"], "live_comparison": live_cmp})
    where = f"on the harder condition (medium task {hv['task']}, {HARD_RULE.split(';')[0]})"
    if jh["outcome"] == "cannot_discriminate":
        return Evidence(passed=True, inconclusive=dict(
            category="cannot_discriminate",
            reason=(f"every rule scores ≥ {SATURATION_SR:g} % {where} (means "
                    + ", ".join(f"{r} {means[r]:.1f}" for r in SUCCESS_RULES)
                    + "): success saturates, so the ordering cannot be tested")), **common)
    if jh["outcome"] == "refuted":
        v = jh["reverse"][0]
        return Evidence(passed=False, refuted=True, counterexample=v,
                        explanation=(f"{where}, over {n_ex} independently trained executors, success is "
                                     f"significantly higher under '{v['higher W1']}' than under '{v['lower W1']}' "
                                     "although its interface W1 is larger (paired one-sided t-test over executors, "
                                     "Holm-corrected), in an unsaturated table: SR does not decrease as W1 grows "
                                     "for this executor class."), **common)
    if jh["outcome"] == "not_significant":
        return Evidence(passed=True, inconclusive=dict(
            category="not_significant",
            reason=(f"{where} success does not saturate, but no pair is significant in either direction "
                    "(paired one-sided t-tests over executors, Holm): neither the paper's ordering nor its "
                    "reverse is shown")), **common)
    return Evidence(passed=True, explanation=(f"{where}: the paper's ordering is significant for "
                                              f"{len(jh['paper'])} pair(s) (paired t over executors, Holm) and no "
                                              "pair shows SR rising significantly with W1."), **common)


def rederive_success(fv: dict) -> list:
    """sr_by_executor, sr_mean and ci95 of every rule of both conditions re-derived from the
    stored per-episode outcomes (the numbers the verdict rests on); one message per
    mismatch, naming its path."""
    out = []
    conds = [("$.values.rules", fv["rules"])]
    if "harder" in fv:
        conds.append(("$.values.harder.rules", fv["harder"]["rules"]))
    for base, rules in conds:
        for r in SUCCESS_RULES:
            v = rules[r]
            sr_ = [100.0 * float(np.mean(x)) for x in v["success"]]
            fresh = dict(sr_by_executor=sr_, sr_mean=float(np.mean(sr_)), ci95=executor_ci(sr_))
            for k, val in fresh.items():
                if not np.allclose(np.asarray(v[k], float), np.asarray(val, float), rtol=1e-9, atol=1e-9):
                    out.append(f"{base}.{r}.{k}: stored {v[k]!r}, re-derived from the stored "
                               f"episode outcomes {val!r}")
    return out


def compare_live_outcomes(fv: dict, provenance: dict, live: dict, *, alpha: float = 0.01) -> dict:
    """Live episodes (executor 0, the first LIVE_EPISODES) against the frozen ones.

    Same numerics as the frozen run (``topogates.numerics.numerics_key``) and the same
    executor weights: every episode outcome must be identical (a difference is a regression in
    the rollout). Otherwise the weights differ (reported, never a FAIL by itself) and the live
    executor is one more draw from the executor population; per rule, its success count
    must be consistent with at least one frozen executor's outcomes for that rule under
    Fisher's exact test at ``alpha`` (the measured executor-to-executor spread, plus the
    episode spread); not with bits."""
    from topogates.numerics import key_from_info, numerics_key
    info = (provenance or {}).get("numerics")
    frozen_nk = key_from_info(info) if isinstance(info, dict) else None
    same = frozen_nk is not None and frozen_nk == numerics_key()
    shas = provenance.get("data_sha256") or {}
    frozen_gcbc = shas.get("gcbc/0", shas.get("gcbc"))      # executor 0 (older registries: "gcbc")
    same_w = None if frozen_gcbc is None else live.get("executor", {}).get("sha") == frozen_gcbc
    per, problems = {}, []
    for r in SUCCESS_RULES:
        lv = list(live["rules"][r]["success"][0])
        fz = list(fv["rules"][r]["success"][0][:LIVE_EPISODES])
        # the live executor is one more draw from the executor population: it must resemble at
        # least one frozen executor (Fisher on its 10 episodes against that executor's 50).
        # A pooled test would treat episodes of different executors as exchangeable and flag
        # a live executor exactly like frozen executor 0 (68% vs the pool's 94%).
        ps = [float(stats.fisher_exact([[sum(lv), len(lv) - sum(lv)], [sum(g), len(g) - sum(g)]]).pvalue)
              for g in fv["rules"][r]["success"]]
        p = max(ps)
        best = int(np.argmax(ps))
        pool = fv["rules"][r]["success"][best]
        per[r] = dict(live=sum(lv), frozen_same_episodes=sum(fz), n=len(lv),
                      closest_executor=int(fv["executor_seeds"][best]) if "executor_seeds" in fv else best,
                      frozen_pool=f"{sum(pool)}/{len(pool)}", fisher_p=p, identical=lv == fz)
        exact = same and same_w is not False      # same kernels and the same executor weights
        if exact and lv != fz:
            problems.append(f"rule {r}: same numerics and the same executor weights as the frozen run, "
                            f"yet live episodes differ ({lv} vs {fz}): a regression in the rollout")
        elif not exact and p < alpha:
            problems.append(f"rule {r}: live {sum(lv)}/{len(lv)} successes inconsistent with every frozen "
                            f"executor (closest {sum(pool)}/{len(pool)}, Fisher p = {p:.3g} < {alpha})")
    identical = all(v["identical"] for v in per.values())
    summary = (("same numerics: " if same else "other numerics: ")
               + ("live episodes reproduce the frozen outcomes" if identical
                  else "live success counts " + ("differ" if problems else "consistent with the frozen ones (Fisher)"))
               + {True: "; executor weights identical", False: "; executor weights differ (information)",
                  None: ""}[same_w])
    return dict(same_numerics=same, weights_identical=same_w, per_rule=per, problems=problems,
                summary=summary, tolerance=f"other numerics: per rule, Fisher exact test at alpha={alpha} against "
                                           f"the closest frozen executor (the measured executor spread); same "
                                           f"numerics: identity")
