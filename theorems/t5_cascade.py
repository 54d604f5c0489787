"""T5 — cascade convergence on live MuJoCo PointMaze, the δ-closure and T1's descent
(``thm:t5``, ``lem:advance``, ``lem:martingale``, ``def:anchorfail``, ``rem:t5-numeric``,
``rem:t5bench``, ``sec:delta-closure``, ``prop:threestate``, ``rem:delta-closure``,
``rem:statlyap``, ``fig:planner-audit``).

Pipeline (the data layer, :mod:`theorems.pointmaze_data`: every array cached once,
keyed by the full config; this module holds the claims, their helpers and the writers of
``pointmaze_success``, ``delta_closure`` and ``anchoring``)::

    OracleConfig per (maze, task) ──generate_many──▶ D⁺  (cache "pointmaze_dplus")
    D⁺[:, dims] ──build_carrier (k=12, σ=½, ratio 2.5, ≤4·10⁴ nodes)──▶ carrier
    carrier ──Planner.from_carrier(ℓ = UNITS.lookahead)──▶ planner
    planner × α-paired episode seeds ──rollout_batch (process pool)──▶ rollouts
                                                         (cache "pointmaze_rollouts")

Conditions (α-paired: episode e of seed group g of a task has the same reset noise in
every condition):

* ``position`` — the carrier and the anchor metric on (x, y). OGBench's PointMaze, on
  which the paper reports "100 ± 0", observes positions only (its point env returns
  ``qpos``; velocities are zeroed every step), so this is the paper's setting; every
  paper number is compared on this condition (:data:`PRIMARY`).
* ``state`` — the carrier and the anchor metric on this simulator's full observation
  (x, y, vx, vy), ``def:planner`` read literally. It exposes the known pitfall (an agent at
  rest anchors to a moving node whose ℓ-ahead waypoint is at its own position): reported,
  with its stall counts, never patched.

Experiment sizes: :data:`FULL` (the registries, ``verify.py --regenerate``): 3 mazes × 5
tasks × 3 seed groups × 20 episodes per condition. :data:`LIVE` (``verify.py --all``):
medium, 5 tasks, seed group 0, episodes 0–9 — a subset of FULL, compared with the frozen
registry's per-episode records for the same episodes. ``--quick`` reads the LIVE cache
and SKIPs when it is absent (no MuJoCo). Both are defined in :mod:`theorems.pointmaze_data`
and read here as this module's globals ``FULL`` / ``LIVE`` (the tests patch them here).
"""
from __future__ import annotations

import dataclasses
import math
import sys
from typing import Callable

import numpy as np
from scipy import stats

from theorems.backends import requires
from theorems.claims import Evidence, claim, printed_tolerance, within
from theorems.backends import backend_of, on_backends, registry_name, with_backend
from theorems.pointmaze_data import (CARRIER_KW, COND_ORDER, FULL, FULL_OGBENCH, LIVE, LIVE_OGBENCH,
                                     MAZE_ORDER, Experiment, Run, experiments,
                                     build_carriers, live_run, load_dplus, load_run)
from theorems.store import RegistryPayload, compare, config_hash, read_registry, registry_writer
from theorems.stats import cp_lower, cp_upper, poisson_ci
from topogates.envs.pointmaze import UNITS, MazeGeometry
from topogates.planner import (increments, lookahead_waypoints, magnitude_prior, nonincrease_rate,
                               stall_events, three_state, voronoi_pairs)

__all__ = ["write_pointmaze_success", "success_payload", "t5_success", "t1_descent", "write_delta_closure",
           "delta_threestate", "delta_closure", "delta_rivals", "delta_per_traj", "delta_wallcross",
           "write_anchoring", "p_anchor", "net_progress", "lem_advance", "lem_martingale",
           "PRIMARY", "ALPHA", "TOL", "CLOSURE_BAND", "netprog_upper", "eq_t5_cells",
           "eq_t5_decision", "eq_t5_positive_control", "descent_test", "lazy_random_walk",
           "time_reversed", "prior_magnitudes", "closure_control", "PAPER_SHARES",
           "threestate_content", "sign_symmetrised", "PAPER_BAND", "PREMISE_SHARE", "CURRENT_TOL",
           "BAND_REVISED", "nn_spacing", "count_test", "voronoi_ridge_pairs", "rivals_control",
           "PAPER_RIVALS", "per_traj_ratios", "per_traj_control", "BLINDED_ANCHORS",
           "wallcross_events", "GRID_H", "GRID_RTOL", "ManifoldMetric", "parent_waypoints",
           "advance_inequality", "anchoring_values", "net_progress_test", "stored_values_check",
           "azuma_frequency"]

PRIMARY = "position"
ALPHA = 0.05                 # confidence level of eq:t5 (a choice: the paper's α is generic)
TOL = UNITS.delta_tol        # 0.05 OGBench units → 0.0125 (sec:delta-closure)
CLOSURE_BAND = 1.25          # "1.0×-level agreement": |log ratio| ≤ log 1.25 (see T5.delta.closure)


def _tkey(cond: str, maze: str, task: int) -> str:
    return f"{cond}/{maze}/{task}"


# =========================================================================== per-episode metrics
def episode_metrics(radial: np.ndarray, ep: dict, *, increments=increments) -> dict:
    """Per-rollout readings: success, steps, r(q(s_0)), the three-state counts, the
    non-increase rate, the relapse-tail count #(Δ > tol), net progress per step, stalls,
    docking."""
    d = increments(radial, ep["anchor"])
    T = int(d.size)
    r = np.asarray(radial, float)
    r0 = float(r[ep["anchor"][0]])
    ts = three_state(d)
    ev, _ = stall_events(ep["states"][:, :2])
    return dict(success=int(ep["success"]), steps=T, r0=r0,
                nonincrease=nonincrease_rate(d) if T else 1.0,
                net_rate=float(-d.sum() / T) if T else 0.0,   # = (r(q(s_0)) − r(q(s_T))) / T
                plateau=ts["plateau"], forward=ts["forward"], bounce=ts["bounce"],
                tail=int(np.sum(d > TOL)), stall_events=int(ev),
                docked=int(np.any(ep["waypoint"] == -1)))


def _episode_table(run: Run, cond: str, maze: str, task: int, *, radial=None, anchors=None, **kw) -> dict:
    """Per-episode lists (in exp.episode_keys order) for one task and condition.
    Controls only: ``radial`` replaces the carrier's r, ``anchors(carrier, ep)`` each
    rollout's anchor sequence (everything else of the episode is kept)."""
    c = run.carriers[(maze, task, cond)]
    eps = run.episodes[(maze, task, cond)]
    if anchors is not None:
        eps = [dict(ep, anchor=np.asarray(anchors(c, ep), np.int64)) for ep in eps]
    r = c.radial if radial is None else radial
    rows = [episode_metrics(r, ep, **kw) for ep in eps]
    keys = run.exp.episode_keys()
    out = {"seed": [k[0] for k in keys], "episode": [k[1] for k in keys]}
    for name in rows[0]:
        out[name] = [r[name] for r in rows]
    return out


def _select(table: dict, keys) -> dict:
    """Restrict a per-episode table to the (seed, episode) ``keys`` (in that order)."""
    pos = {(s, e): i for i, (s, e) in enumerate(zip(table["seed"], table["episode"]))}
    missing = [k for k in keys if tuple(k) not in pos]
    if missing:
        raise ValueError(f"episodes {missing[:3]} are not in the frozen registry")
    idx = [pos[tuple(k)] for k in keys]
    return {k: [v[i] for i in idx] for k, v in table.items()}


def _median(x):
    x = np.asarray(x, float)
    return float(np.median(x)) if x.size else None


def task_summary(table: dict, seeds, horizon: int) -> dict:
    """SR (%) and its std over seed groups, descent and progress readings, stalls."""
    succ = np.asarray(table["success"], float)
    sd = np.asarray(table["seed"])
    per_seed = [float(100 * succ[sd == s].mean()) for s in seeds]
    ok = succ == 1
    net = np.asarray(table["net_rate"], float)
    docked = np.asarray(table["docked"]) == 1
    eps_term = float(np.mean(~ok[docked])) if docked.any() else 0.0
    pi_hat = float(np.median(net))
    r0 = float(np.median(table["r0"]))
    h_req = r0 / pi_hat if pi_hat > 0 else math.inf
    return dict(n=int(succ.size), sr=float(100 * succ.mean()), sr_std=float(np.std(per_seed)),
                per_seed=per_seed,
                steps_success=_median(np.asarray(table["steps"])[ok]),
                descent_success=_median(np.asarray(table["nonincrease"])[ok]),
                descent_all=_median(table["nonincrease"]),
                net_rate_success=_median(net[ok]), net_rate_all=pi_hat,
                stall_events=int(np.sum(table["stall_events"])),
                stalled_episodes=int(np.sum(np.asarray(table["stall_events"]) > 0)),
                stalled_success=int(np.sum((np.asarray(table["stall_events"]) > 0) & ok)),
                docked=int(docked.sum()), eps_term=eps_term,
                premise=bool(pi_hat > 0 and h_req <= horizon),
                horizon_needed=float(h_req) if math.isfinite(h_req) else None)


# =========================================================================== carrier audit
def carrier_audit(carrier, geom: MazeGeometry) -> dict:
    """Deleted edges, connectivity and the planning-failure event of ``thm:t5`` (ii):
    graph edges (and shortest-path-tree edges) whose xy chord crosses a wall cell (exact
    geometry, ground truth), with one-sided CP95 bounds (``rem:t5-numeric``)."""
    from scipy.sparse.csgraph import connected_components
    u, v, _ = carrier.edges()
    cross = geom.segment_crosses_wall(carrier.xy[u], carrier.xy[v])
    child = np.flatnonzero(carrier.parent >= 0)
    tcross = geom.segment_crosses_wall(carrier.xy[child], carrier.xy[carrier.parent[child]])
    fs = carrier.filter_stats
    return dict(P=carrier.n_nodes, edges=int(u.size), candidates=fs.candidates, deleted=fs.deleted,
                components=int(connected_components(carrier.graph, directed=False)[0]),
                reaches_goal=bool(np.all(np.isfinite(carrier.radial))),
                wall_crossing_edges=int(cross.sum()), wall_crossing_tree_edges=int(tcross.sum()),
                cp95_crossing=cp_upper(int(cross.sum()), int(u.size)),
                cp95_deleted=cp_upper(fs.deleted, fs.candidates),
                eps_plan=float(tcross.any()),
                weights=[float(w) for w in carrier.weights])


def decomposition(summary: dict, audit: dict, alpha: float = ALPHA) -> dict:
    """``eq:t5``: SR ≥ 1 − ε_plan − 2α − ε_term with measured ε_plan (a wall-crossing edge on
    the shortest-path tree: planning failure, decided once per graph) and ε_term (failure
    rate among episodes that reached terminal docking). The theorem assumes π̄ > 0 and a
    horizon H ≥ (R(s_0) − R_term)/π̄: ``premise`` = median net progress per step > 0 and
    median r(q(s_0)) / that rate ≤ the horizon; where it fails the bound does not apply."""
    bound = 1.0 - audit["eps_plan"] - 2 * alpha - summary["eps_term"]
    sr = summary["sr"] / 100.0
    return dict(eps_plan=audit["eps_plan"], alpha=alpha, eps_term=summary["eps_term"],
                bound=bound, sr=sr, premise=summary["premise"],
                holds=bool(sr >= bound - 1e-12) if summary["premise"] else None)


def _pool(summaries: list[dict], seeds) -> dict:
    """Mean over tasks of SR; std over seed groups of the task-averaged SR."""
    if not summaries:
        return {}
    per_seed = np.mean([s["per_seed"] for s in summaries], axis=0)
    return dict(sr=float(np.mean([s["sr"] for s in summaries])), sr_std=float(np.std(per_seed)),
                per_seed=[float(x) for x in per_seed], tasks=len(summaries),
                stall_events=int(sum(s["stall_events"] for s in summaries)),
                stalled_episodes=int(sum(s["stalled_episodes"] for s in summaries)))


def dplus_summary(d: dict) -> dict:
    """The ``data`` entry of one task's D⁺ (registry pointmaze_success)."""
    return dict(trajectories=int(d["lengths"].size), attempts=int(d["attempts"][0]),
                timeouts=int(d["failures"][0]), env_steps=int(d["env_steps"][0]),
                mean_length=float(d["lengths"].mean()), detour_share=float(d["detour"].mean()))


def success_values(run: Run, **kw) -> dict:
    """The ``pointmaze_success`` registry values from a run (also used on the live run)."""
    exp = run.exp
    geoms = {m: MazeGeometry.of(m) for m in exp.mazes}
    episodes, tasks, carriers, decomp = {}, {}, {}, {}
    for cond in exp.conditions:
        for maze, task in exp.cells():
            k = _tkey(cond, maze, task)
            episodes[k] = _episode_table(run, cond, maze, task, **kw)
            tasks[k] = task_summary(episodes[k], exp.seeds, exp.steps(maze))
            carriers[k] = carrier_audit(run.carriers[(maze, task, cond)], geoms[maze])
            decomp[k] = decomposition(tasks[k], carriers[k])
    mazes = {f"{c}/{m}": _pool([tasks[_tkey(c, m, t)] for t in exp.tasks], exp.seeds)
             for c in exp.conditions for m in exp.mazes}
    overall = {c: _pool([tasks[_tkey(c, m, t)] for m, t in exp.cells()], exp.seeds)
               for c in exp.conditions}
    data = {f"{m}/{t}": dplus_summary(d) for (m, t), d in run.dplus.items()}
    return dict(units=UNITS.as_dict(), alpha=ALPHA, data=data, carriers=carriers,
                episodes=episodes, tasks=tasks, decomposition=decomp, mazes=mazes, overall=overall)


SUCCESS_TOLERANCES = {
    # live (10 episodes) vs frozen per-episode records of the same episodes: one episode
    # may flip across machines (MuJoCo floating point), nothing else moves much
    "tasks.*.sr": {"atol": 10.0}, "tasks.*.per_seed[*]": {"atol": 10.0},
    "tasks.*.sr_std": {"atol": 10.0},
    "tasks.*.steps_success": {"rtol": 0.05}, "tasks.*.descent_success": {"atol": 0.02},
    "tasks.*.descent_all": {"atol": 0.02}, "tasks.*.net_rate_success": {"rtol": 0.05},
    "tasks.*.net_rate_all": {"rtol": 0.05, "atol": 1e-4},
    "tasks.*.stall_events": {"atol": 2}, "tasks.*.stalled_episodes": {"atol": 1},
    "tasks.*.stalled_success": {"atol": 1}, "tasks.*.docked": {"atol": 1},
    "tasks.*.eps_term": {"atol": 0.1}, "tasks.*.horizon_needed": {"rtol": 0.1},
}


def _reg(ctx, base: str) -> str:
    """Registry ``base`` of the backend ``ctx`` runs on (theorems.backends.registry_name)."""
    return registry_name(base, backend_of(ctx))


def _live(ctx) -> Experiment:
    """The live experiment of ``ctx``'s backend: this module's ``LIVE`` / ``LIVE_OGBENCH``
    (tests patch them here)."""
    return experiments(backend_of(ctx), sys.modules[__name__])[1]


def _full(ctx) -> Experiment:
    """The frozen experiment of ``ctx``'s backend: ``FULL`` / ``FULL_OGBENCH`` of this module."""
    return experiments(backend_of(ctx), sys.modules[__name__])[0]


def _payload(values, run: Run, tolerances) -> RegistryPayload:
    return RegistryPayload(values=values,
                           config=dict(experiment=run.exp.key(), carrier=CARRIER_KW,
                                       planner={c: run.exp.planner(c).as_dict() for c in run.exp.conditions},
                                       units=UNITS.as_dict(), alpha=ALPHA),
                           seeds=_seeds(run.exp),
                           data_sha256={**{f"dplus/{k}": v for k, v in run.dplus_sha.items()},
                                        "rollouts": run.rollout_sha},
                           tolerances=_full_tol(tolerances))


def _seeds(exp: Experiment) -> dict:
    """The provenance seeds of a run of ``exp``: its D⁺ seed, evaluation seed groups and the
    carrier seed."""
    return dict(data_seed=exp.data_seed, eval_seed_groups=list(exp.seeds), carrier_seed=CARRIER_KW["seed"])


def _full_tol(tol: dict) -> dict:
    """Registry tolerances carry both atol and rtol (envelope schema)."""
    return {k: {"atol": float(v.get("atol", 0.0)), "rtol": float(v.get("rtol", 0.0))} for k, v in tol.items()}


@registry_writer("pointmaze_success", description="T5.success / T1.empirical.descent: planner rollouts on gymnasium-robotics PointMaze (OGBench layouts)")
def write_pointmaze_success(ctx):
    return success_payload(ctx, _full(ctx))


def success_payload(ctx, exp: Experiment) -> RegistryPayload:
    """The ``pointmaze_success`` payload of a run of ``exp`` on ``ctx``'s backend: the frozen
    registry's (``exp`` = ``FULL`` / ``FULL_OGBENCH``) and the paper protocol's of
    ``verify.py --full`` (``audits.full_protocol``: 5 seed groups × 50 episodes), one code path."""
    run = load_run(ctx, exp, allow_compute=True)
    return _payload(success_values(run), run, SUCCESS_TOLERANCES)


@registry_writer("ogbench_pointmaze_success", description="T5.success / T1.empirical.descent: planner rollouts on OGBench's own PointMaze (the paper's environment)")
@requires("ogbench")
def write_ogbench_pointmaze_success(ctx):
    """``pointmaze_success`` on OGBench's PointMaze (``FULL_OGBENCH``)."""
    return write_pointmaze_success(with_backend(ctx, "ogbench"))


# =========================================================================== live vs frozen
def _frozen_exp(doc) -> Experiment:
    e = dict(doc.provenance["config"]["experiment"])
    e["horizon"] = tuple(sorted(e.get("horizon", {}).items()))
    return Experiment(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in e.items()})


def _check_subset(live: Experiment, frozen: Experiment) -> str | None:
    probs = []
    for f in ("backend", "n_success", "data_seed"):
        if getattr(live, f) != getattr(frozen, f):
            probs.append(f"{f}: live {getattr(live, f)} vs frozen {getattr(frozen, f)}")
    for f in ("mazes", "tasks", "seeds", "conditions"):
        extra = set(getattr(live, f)) - set(getattr(frozen, f))
        if extra:
            probs.append(f"{f} {sorted(extra)} not in the frozen experiment")
    if live.episodes > frozen.episodes:
        probs.append(f"episodes: live {live.episodes} > frozen {frozen.episodes}")
    for m in live.mazes:
        if live.steps(m) != frozen.steps(m):
            probs.append(f"horizon[{m}]: live {live.steps(m)} vs frozen {frozen.steps(m)}")
    return "; ".join(probs) or None


def _live_vs_frozen(frozen_doc, live_tables: dict, summarize: Callable[[dict, str], dict],
                    live_exp: Experiment):
    """Compare summaries of the live per-episode tables with summaries of the frozen
    per-episode records of the same episodes, under the frozen tolerances."""
    keys = live_exp.episode_keys()
    exp_doc, act_doc, exact = {}, {}, {}
    for k, table in live_tables.items():
        frozen_t = _select(frozen_doc.values["episodes"][k], keys)
        exp_doc[k] = summarize(frozen_t, k)
        act_doc[k] = summarize(table, k)
        exact[k] = sum(1 for i in range(len(keys))
                       if all(frozen_t[n][i] == table[n][i] for n in table))
    diff = compare({"tasks": exp_doc}, {"tasks": act_doc}, frozen_doc.tolerances)
    return diff, exact


def _carrier_pool(rows: list[dict]) -> str:
    cand = sum(r["candidates"] for r in rows)
    dele = sum(r["deleted"] for r in rows)
    cross = sum(r["wall_crossing_edges"] for r in rows)
    edges = sum(r["edges"] for r in rows)
    return (f"{len(rows)} graphs: deleted {dele}/{cand} (CP95 {cp_upper(dele, cand):.2g}), "
            f"max components {max(r['components'] for r in rows)}, wall-crossing edges {cross}/{edges} "
            f"(CP95 {cp_upper(cross, edges):.2g})")


# =========================================================================== T5.success
def netprog_upper(ell: float, eps_t2: float) -> float:
    """The measurable part of ``eq:netprog``: π̄ ≤ ℓ − 2ε_T2 (the dropped terms ε_π,
    L_δ W̄₁ and the anchoring term (1 − p)κ̄ + p κ_max are ≥ 0)."""
    return float(ell) - 2.0 * float(eps_t2)


def eq_t5_cells(decomp: dict, advance: dict) -> dict:
    """Per task of ``decomp`` (``pointmaze_success`` decomposition rows) with a measured
    ε_T2 in ``advance`` (``anchoring`` advance rows): eq:t5's terms, the upper bound on π̄
    and whether it makes the theorem vacuous there (π̄ ≤ ℓ − 2ε_T2 ≤ 0: the hypothesis
    π̄ > 0 fails on measured terms alone, eq:t5 guarantees nothing)."""
    out = {}
    for k, d in decomp.items():
        a = advance.get(k)
        if a is None:
            continue
        up = netprog_upper(a["ell"], a["eps_t2"])
        out[k] = dict(ell=a["ell"], eps_t2=a["eps_t2"], pi_upper=up, vacuous=bool(up <= 0),
                      eps_plan=d["eps_plan"], alpha=d["alpha"], eps_term=d["eps_term"], bound=d["bound"],
                      sr=d["sr"], progress_proxy=d["premise"])
    return out


def eq_t5_decision(cells: dict) -> dict:
    """Where eq:t5 says something: ``vacuous`` tasks (π̄ ≤ ℓ − 2ε_T2 ≤ 0), ``checked`` tasks
    (upper bound > 0 and the measured-progress proxy holds: SR ≥ bound is tested there),
    ``violated`` ⊆ checked (SR < bound), ``undetermined`` (upper bound > 0, proxy fails)."""
    vac = sorted(k for k, c in cells.items() if c["vacuous"])
    chk = sorted(k for k, c in cells.items() if not c["vacuous"] and c["progress_proxy"])
    und = sorted(k for k, c in cells.items() if not c["vacuous"] and not c["progress_proxy"])
    viol = [k for k in chk if cells[k]["sr"] < cells[k]["bound"] - 1e-12]
    return dict(vacuous=vac, checked=chk, violated=viol, undetermined=und,
                all_vacuous=bool(cells) and len(vac) == len(cells))


def eq_t5_positive_control(ctx, doc, adv: dict, *, share: float = 0.2, docked: bool = True,
                           tag: str = "T5.success") -> dict:
    """Positive control of T5.success: eq:t5 where it holds by construction and is not
    vacuous. On the frozen per-episode records of every position task with a measured ε_T2,
    a seeded ``share`` of the episodes is turned into failures that reached terminal
    docking (``docked``): then SR = 1 − F/n ≥ 1 − ε_term ≥ 1 − ε_plan − 2α − ε_term; ε_T2 is
    set to 0 (a radial coordinate equal to the manifold distance: π̄ ≤ ℓ, the hypothesis
    possible). The same task_summary → decomposition → :func:`eq_t5_cells` →
    :func:`eq_t5_decision` must test the bound and find it holding."""
    fv, exp = doc.values, _frozen_exp(doc)
    rng = ctx.rng(f"{tag}/control")
    decomp = {}
    for k, table in fv["episodes"].items():
        if not k.startswith(PRIMARY + "/") or k not in adv:
            continue
        t = {n: list(v) for n, v in table.items()}
        n = len(t["success"])
        for i in rng.choice(n, size=max(1, int(round(share * n))), replace=False):
            t["success"][int(i)] = 0
            t["docked"][int(i)] = int(bool(docked))
        decomp[k] = decomposition(task_summary(t, exp.seeds, exp.steps(k.split("/")[1])), fv["carriers"][k])
    cells = eq_t5_cells(decomp, {k: dict(adv[k], eps_t2=0.0) for k in decomp})
    dec = eq_t5_decision(cells)
    ok = bool(dec["checked"]) and not dec["violated"]
    return dict(
        what=(f"positive control: the same eq:t5 decision on the frozen position records with a seeded "
              f"{100 * share:g}% of each task's episodes turned into failures that "
              f"{'reached' if docked else 'never reached'} terminal docking and ε_T2 := 0 (π̄ > 0 possible): "
              + ("SR = 1 − F/n ≥ 1 − ε_term, so SR ≥ 1 − ε_plan − 2α − ε_term holds by construction and the bound "
                 "must be tested and hold" if docked else "the bound is violated by construction")),
        result={"tested": len(dec["checked"]), "of": len(cells), "violated": dec["violated"],
                "vacuous": dec["vacuous"], "undetermined": dec["undetermined"],
                "SR vs bound (first)": {k: [round(cells[k]["sr"], 3), round(cells[k]["bound"], 3)]
                                        for k in list(cells)[:3]}},
        discriminates=ok)


# =========================================================================== T5.success
PAPER_SR = {"sr": 100.0, "sr_std": 0.0}
PAPER_SR_TOL = printed_tolerance("100")      # "100 ± 0": half a unit in the last digit


@claim("T5.success", kind="E", paper="thm:t5 (eq:t5), fig:planner-audit (a), rem:t5bench",
       statement="planner success on PointMaze medium/large/giant (paper: pure planner 100±0) and SR ≥ 1−ε_plan−2α−ε_term where π̄ > 0 is possible (vacuous where π̄ ≤ ℓ−2ε_T2 ≤ 0)",
       code=("topogates.planner.Planner", "topogates.planner.lookahead_waypoints",
             "topogates.planner.rollout", "topogates.envs.pointmaze.PointMaze",
             "topogates.envs.oracle.generate_many", "topogates.envs.ogbench_env.rollout",
             "topogates.envs.ogbench_env.generate_many", "theorems.backends.on_backends"),
       registry="pointmaze_success", reference=PAPER_SR, tolerance=PAPER_SR_TOL,
       tolerance_reason="'100 ± 0' printed as integers: half a unit in the last digit; compared per maze on the position condition (OGBench's observation)",
       depends=("T5.lem.advance", "T5.lem.martingale", "T5.p_anchor"),
       node="thm:t5", proof_uses=("lem:advance", "lem:martingale", "lem:anchor-cover", "thm:t2", "lem:filter"))
@on_backends
def t5_success(ctx, *, experiment=None, waypoints=lookahead_waypoints):
    """Measured success (live rollouts vs the frozen registry; the paper's "100 ± 0" compared
    per maze on the position condition) and eq:t5 with its measurable terms.

    Verdict rule (fixed before the run): FAIL on a stored-value mismatch, live vs frozen
    outside the registry tolerances, rollouts that do not reproduce the cache, or SR < bound
    on a task where eq:t5 is tested. eq:t5 is tested on a position task only where its
    hypothesis π̄ > 0 is possible: π̄ ≤ ℓ − 2ε_T2 (:func:`netprog_upper`, ε_T2 from the
    anchoring registry) must be > 0 and the measured-progress proxy (median net r-drop rate
    > 0 within the horizon) must hold; a decomposition row without a measured ε_T2 (state
    condition) keeps the proxy test. Where ℓ − 2ε_T2 ≤ 0 the bound is vacuous. Nothing
    failed and every position task vacuous: INCONCLUSIVE (vacuous), naming the numbers,
    with the measured SR beside; tested tasks all holding: INCONCLUSIVE (cannot_discriminate:
    ε_term comes from the same outcomes, and the control is a positive one).

    Control (:func:`eq_t5_positive_control`, positive): the same eq:t5 decision on the
    frozen position records altered so that the bound holds by construction and is not
    vacuous (failures that reached docking, ε_T2 := 0); it discriminates when the decision
    tests the bound there and finds it holding."""
    stored_fail, stored = _stored_or_fail(ctx, "pointmaze_success")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen = read_registry(_reg(ctx, "pointmaze_success"), registry_dir=ctx.registry_dir)
    fexp = _frozen_exp(frozen)
    live_exp = experiment or _live(ctx)
    bad = _check_subset(live_exp, fexp)
    if bad:
        return Evidence(passed=False, measured=f"live experiment is not a subset of the frozen one: {bad}",
                        tried="nothing compared")
    run = live_run(ctx, live_exp, fresh=True, waypoints=waypoints)
    live = success_values(run)
    from theorems.rederive import as_registry_json, compare_at, merge
    cdiff = merge(*(compare_at(frozen.values, (part,), as_registry_json(live[part], frozen.path), REDERIVE_TOL)
                    for part in ("carriers", "data")))     # the live cells' carriers (both conditions), D⁺
    if not cdiff.ok:
        from theorems.rederive import mismatch_evidence
        return mismatch_evidence(cdiff, registry=_reg(ctx, "pointmaze_success"),
                                 how="carrier audits and D⁺ summaries of the live cells recomputed")
    horizon = {m: live_exp.steps(m) for m in live_exp.mazes}
    diff, exact = _live_vs_frozen(
        frozen, live["episodes"],
        lambda t, k: {n: v for n, v in task_summary(t, live_exp.seeds, horizon[k.split("/")[1]]).items()
                      if n != "n"}, live_exp)
    fv = frozen.values
    # eq:t5's measurable terms: ε_T2 per position task from the anchoring registry (its stored
    # values re-derived), ε_plan, α, ε_term from the decomposition (frozen full set and live set)
    anch_fail, anch_stamp = _stored_or_fail(ctx, "anchoring")
    if anch_fail is not None:
        return anch_fail
    adv = read_registry(_reg(ctx, "anchoring"), registry_dir=ctx.registry_dir).values["advance"]
    cells = eq_t5_cells(fv["decomposition"], adv)
    live_cells = eq_t5_cells(live["decomposition"], adv)
    dec = eq_t5_decision(cells)
    live_dec = eq_t5_decision(live_cells)
    viol = {**{k: cells[k] for k in dec["violated"]}, **{f"live:{k}": live_cells[k] for k in live_dec["violated"]}}
    viol.update({k: d for k, d in {**fv["decomposition"], **{f"live:{k}": v for k, v in live["decomposition"].items()}}.items()
                 if k.split(":")[-1] not in adv and d["holds"] is False})     # no measured ε_T2: proxy test
    na = sorted(k for k, d in fv["decomposition"].items() if d["holds"] is None)
    per_maze = {m: {"sr": fv["mazes"][f"{PRIMARY}/{m}"]["sr"], "sr_std": fv["mazes"][f"{PRIMARY}/{m}"]["sr_std"]}
                for m in fexp.mazes}
    agrees = all(within(v, PAPER_SR, PAPER_SR_TOL) for v in per_maze.values())
    state_maze = {m: round(fv["mazes"][f"state/{m}"]["sr"], 1) for m in fexp.mazes if f"state/{m}" in fv["mazes"]}
    measured = {
        "stored values": stored,
        "frozen full set, position (SR % ± std over seed groups)": {m: f"{v['sr']:.1f} ± {v['sr_std']:.1f}" for m, v in per_maze.items()},
        "frozen full set, state (x,y,vx,vy) SR %": state_maze,
        "live": {k: round(v["sr"], 1) for k, v in live["tasks"].items()},
        "live vs frozen": diff.summary().split("\n")[0],
        "eq:t5 (position tasks with measured ε_T2)": _eq_t5_text(cells, dec),
        "eq:t5 SR vs bound beside (frozen)": {k: f"SR {c['sr']:.2f} vs bound {c['bound']:.2f}" for k, c in cells.items()},
        "measured-progress proxy (median net r-drop rate > 0 within the horizon) fails on":
            f"{len(na)} task(s): {na}" if na else "no task",
        "anchoring registry": anch_stamp,
        "stalls (frozen, episodes with a stall)": {c: fv["overall"][c]["stalled_episodes"] for c in fexp.conditions},
        "carriers (T2 operating point)": {c: _carrier_pool([v for k, v in fv["carriers"].items() if k.startswith(c + "/")])
                                          for c in fexp.conditions},
    }
    passed = bool(diff.ok and not viol and run.rollouts_reproduced is not False)
    inconclusive = None
    if passed and not dec["checked"] and dec["vacuous"]:
        vac = [cells[k] for k in dec["vacuous"]]
        inconclusive = dict(category="vacuous", reason=(
            f"eq:t5 assumes π̄ > 0, and its measurable terms give π̄ ≤ ℓ − 2ε_T2 = "
            f"{min(c['ell'] for c in vac):g} − 2·[{min(c['eps_t2'] for c in vac):.2f}, "
            f"{max(c['eps_t2'] for c in vac):.2f}] ∈ [{min(c['pi_upper'] for c in vac):.2f}, "
            f"{max(c['pi_upper'] for c in vac):.2f}] ≤ 0 on {len(vac)}/{len(cells)} position tasks "
            f"(ε_T2 = sup|r_G − R| from the anchoring registry; ε_π, L_δW̄₁ and the anchoring term only "
            f"lower π̄): SR ≥ 1 − ε_plan − 2α − ε_term guarantees nothing there. Measured beside it: SR "
            + ", ".join(f"{m} {v['sr']:.1f}%" for m, v in per_maze.items()) + " (position)"
            + (f"; π̄'s sign undetermined on {dec['undetermined']}" if dec["undetermined"] else "")))
    elif passed and not dec["checked"]:
        inconclusive = dict(category="premise", reason=(
            "no position task with a measured ε_T2 has both π̄'s upper bound ℓ − 2ε_T2 > 0 and positive "
            f"measured progress (undetermined: {dec['undetermined'] or 'none'})"))
    elif passed:
        inconclusive = dict(category="cannot_discriminate", reason=(
            f"SR ≥ bound on the {len(dec['checked'])} task(s) where π̄ ≤ ℓ − 2ε_T2 is positive "
            f"({dec['checked']}), but there π̄ > 0 is not established (ε_π, L_δ are input bounds) and ε_term "
            "is measured on the same outcomes, so SR ≥ 1 − ε_plan − 2α − ε_term fails only through episodes "
            "that never docked; the control is a positive one (the decision holds where the bound holds by "
            "construction), no input where eq:t5 must fail was run"
            + (f"; vacuous on {dec['vacuous']}" if dec["vacuous"] else "")))
    return Evidence(
        passed=passed, measured=measured, reference=PAPER_SR, tolerance=PAPER_SR_TOL, agrees=agrees,
        inconclusive=inconclusive, control=eq_t5_positive_control(ctx, frozen, adv),
        tried=(f"live {len(live['tasks'])} task×condition cells × {len(live_exp.episode_keys())} α-paired episodes "
               f"vs frozen {len(fv['tasks'])} cells × {len(fexp.episode_keys())} episodes"),
        explanation=("Paper reference compared on the position condition (OGBench's PointMaze observes "
                     "positions only). The state condition (def:planner with this simulator's velocities in "
                     "d_η) stalls: an agent at rest anchors to a moving node whose ℓ-ahead waypoint lies at "
                     "its own position."),
        details={"per_task": {k: {n: v[n] for n in ("sr", "sr_std", "stalled_episodes", "docked", "eps_term", "premise")}
                              for k, v in fv["tasks"].items()},
                 "decomposition": fv["decomposition"], "eq:t5 terms": cells, "eq:t5 decision": dec,
                 "eq:t5 live": {"terms": live_cells, "decision": live_dec},
                 "carriers (T2 operating point on PointMaze)": fv["carriers"],
                 "data": fv["data"], "live_exact_episode_matches": exact,
                 "live_rollouts_reproduce_cache": run.rollouts_reproduced,
                 "diff": diff.to_json(), "units": UNITS.as_dict()})


def _eq_t5_text(cells: dict, dec: dict) -> str:
    if not cells:
        return "no task with a measured ε_T2"
    ups = [c["pi_upper"] for c in cells.values()]
    txt = (f"π̄ ≤ ℓ − 2ε_T2 ∈ [{min(ups):.2f}, {max(ups):.2f}]: vacuous on {len(dec['vacuous'])}/{len(cells)} tasks")
    if dec["checked"]:
        txt += (f"; SR ≥ bound tested on {len(dec['checked'])}: "
                + ("holds" if not dec["violated"] else f"violated on {dec['violated']}"))
    if dec["undetermined"]:
        txt += f"; undetermined on {dec['undetermined']}"
    return txt


# =========================================================================== T1.empirical.descent
PAPER_DESCENT = 0.951


def descent_test(tables: dict, cond: str = PRIMARY) -> dict:
    """The statistical Lyapunov reading of ``rem:statlyap`` (ii) on per-episode tables
    (:func:`episode_metrics` rows): negative drift — every successful rollout has mean
    increment < 0 (net_rate > 0) — and the median stepwise non-increase rate over the
    successful ``cond`` rollouts ≥ 1/2. The one decision rule of T1.empirical.descent,
    used on the live rollouts and on its controls."""
    drift_bad = [(k, t["seed"][i], t["episode"][i]) for k, t in tables.items()
                 for i, ok in enumerate(t["success"]) if ok and not t["net_rate"][i] > 0]   # mean Δ = −net_rate
    rates = [r for k, t in tables.items() if k.startswith(cond + "/")
             for r, ok in zip(t["nonincrease"], t["success"]) if ok]
    med = _median(rates)
    return dict(passed=bool(not drift_bad and med is not None and med >= 0.5), drift_bad=drift_bad,
                median=med, rollouts=len(rates), drift_ok=not drift_bad,
                median_ok=bool(med is not None and med >= 0.5))


def lazy_random_walk(carrier, ep: dict, rng: np.random.Generator) -> np.ndarray:
    """Control trajectory of T1.empirical.descent (a planner with no goal direction): a
    lazy simple random walk on the carrier graph from the rollout's first anchor, as long
    as the rollout, that switches on a step with the rollout's own switch rate (its
    plateau share kept) to a uniformly drawn graph neighbour."""
    a = np.asarray(ep["anchor"], np.int64)
    n = int(a.size)
    g = carrier.graph.tocsr()
    indptr, indices = g.indptr, g.indices
    rate = float(np.mean(a[1:] != a[:-1])) if n > 1 else 0.0
    move = rng.random(max(n - 1, 0)) < rate
    pick = rng.random(max(n - 1, 0))
    out = np.empty(n, np.int64)
    u = int(a[0])
    out[0] = u
    for t in range(n - 1):
        if move[t]:
            lo, hi = int(indptr[u]), int(indptr[u + 1])
            if hi > lo:
                u = int(indices[lo + min(int(pick[t] * (hi - lo)), hi - lo - 1)])
        out[t + 1] = u
    return out


def time_reversed(carrier, ep: dict, rng: np.random.Generator) -> np.ndarray:
    """Control trajectory of T1.empirical.descent: the rollout's anchors played backward
    (from the goal to the start)."""
    return np.asarray(ep["anchor"], np.int64)[::-1].copy()


DESCENT_CONTROLS = (lazy_random_walk, time_reversed)
_CONTROL_NOTES = {
    lazy_random_walk: ("a lazy random walk on the carrier graph from the rollout's first anchor, same length and "
                       "switch rate, no goal direction"),
    time_reversed: "the rollout played from goal to start",
}


def _control_note(fn) -> str:
    """One line on a control input: the known ones by name, others by their docstring."""
    if fn in _CONTROL_NOTES:
        return _CONTROL_NOTES[fn]
    doc = (getattr(fn, "__doc__", None) or "").strip().split("\n")[0]
    return doc or "a caller-supplied input"


def descent_control(ctx, run: Run, controls=DESCENT_CONTROLS, *, increments=increments,
                    tag: str = "T1.empirical.descent") -> dict:
    """The control of T1.empirical.descent: :func:`descent_test` on the live successful
    position rollouts with each rollout's anchors replaced by ``control(carrier, ep,
    rng)`` (default: an undirected lazy random walk and the time-reversed rollout), r and
    the success flags kept. Discriminates when the test fails on every control input."""
    res = {}
    for fn in controls:
        name = getattr(fn, "__name__", str(fn))
        rng = ctx.rng(f"{tag}/control/{name}")
        tabs = {_tkey(PRIMARY, m, t): _episode_table(run, PRIMARY, m, t, increments=increments,
                                                     anchors=lambda c, ep, fn=fn, rng=rng: fn(c, ep, rng))
                for m, t in run.exp.cells() if (m, t, PRIMARY) in run.episodes}
        out = descent_test(tabs)
        res[name] = {"check": "passes" if out["passed"] else "fails",
                     "rollouts without net descent": f"{len(out['drift_bad'])}/{out['rollouts']}",
                     "median non-increase rate": None if out["median"] is None else round(out["median"], 3),
                     "median ≥ 1/2": out["median_ok"]}
    return dict(
        what=("the same descent test (every successful rollout with mean Δ < 0, median non-increase ≥ 1/2) on the "
              "live successful position rollouts with their anchors replaced by: "
              + "; ".join(f"{getattr(fn, '__name__', fn)}: {_control_note(fn)}" for fn in controls)
              + ". r along such a trajectory is no Lyapunov function, so the test should fail on each. Note: on "
              "genuinely successful rollouts the drift part follows from reaching the goal (r(q(s_T)) ≈ 0 < r(q(s_0)))"),
        result=res, discriminates=bool(res) and all(v["check"] == "fails" for v in res.values()))


@claim("T1.empirical.descent", kind="E", paper="rem:statlyap, fig:mechanism (b)",
       statement="along live rollouts, stepwise non-increase rate of r(q(s_t)) (paper: median 95.1%, 21 rollouts, AntMaze-giant)",
       code=("topogates.planner.increments", "topogates.planner.nonincrease_rate"),
       registry="pointmaze_success", reference=PAPER_DESCENT, tolerance=printed_tolerance("0.951"),
       tolerance_reason="printed digits (95.1%); the paper's rollouts are AntMaze-giant, ours PointMaze",
       depends=("T1.c.characteristic",),
       node="rem:statlyap", proof_uses=("thm:t1-app", "lem:advance", "lem:martingale"))
@on_backends
def t1_descent(ctx, *, experiment=None, increments=increments, controls=DESCENT_CONTROLS):
    """Statement checked: the statistical Lyapunov reading of ``rem:statlyap`` (ii) —
    negative drift: on every successful rollout the mean increment is < 0 and the median
    stepwise non-increase rate is ≥ 1/2 (:func:`descent_test`) — plus agreement of the
    live readings with the frozen registry. The paper's 95.1% is a reference.
    Control (:func:`descent_control`): the same test along undirected random walks and
    time-reversed rollouts, where it must fail."""
    stored_fail, stored = _stored_or_fail(ctx, "pointmaze_success")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen = read_registry(_reg(ctx, "pointmaze_success"), registry_dir=ctx.registry_dir)
    live_exp = experiment or _live(ctx)
    bad = _check_subset(live_exp, _frozen_exp(frozen))
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}",
                        tried="nothing compared")
    run = live_run(ctx, live_exp)
    tables = {_tkey(c, m, t): _episode_table(run, c, m, t, increments=increments)
              for c in run.exp.conditions for m, t in run.exp.cells()}

    def summ(t, k):
        return {"descent_success": task_summary(t, live_exp.seeds, 1)["descent_success"],
                "descent_all": task_summary(t, live_exp.seeds, 1)["descent_all"]}
    diff, _ = _live_vs_frozen(frozen, tables, summ, live_exp)
    test = descent_test(tables)
    drift_bad, med = test["drift_bad"], test["median"]
    fz = frozen.values["tasks"]
    frozen_rates = {c: _median([r for k, t in frozen.values["episodes"].items() if k.startswith(c)
                                for r, ok in zip(t["nonincrease"], t["success"]) if ok])
                    for c in _frozen_exp(frozen).conditions}
    frozen_all = {c: _median([r for k, t in frozen.values["episodes"].items() if k.startswith(c)
                              for r in t["nonincrease"]]) for c in _frozen_exp(frozen).conditions}
    passed = bool(diff.ok and test["passed"])
    return Evidence(
        passed=passed,
        measured={"stored values": stored, "live median non-increase (position, successful)": med,
                  "frozen median, successful rollouts": frozen_rates,
                  "frozen median, all rollouts": frozen_all,
                  "successful rollouts without net descent": len(drift_bad),
                  "live vs frozen": diff.summary().split("\n")[0]},
        reference=PAPER_DESCENT, tolerance=printed_tolerance("0.951"),
        agrees=(within(frozen_rates[PRIMARY], PAPER_DESCENT, printed_tolerance("0.951"))
                if frozen_rates.get(PRIMARY) is not None else None),
        tried=f"{test['rollouts']} live successful rollouts; frozen: {sum(v['n'] for v in fz.values())} rollouts",
        counterexample=drift_bad[:5] or None,
        control=descent_control(ctx, run, controls, increments=increments),
        details={"diff": diff.to_json(), "per_task_frozen": {k: v["descent_success"] for k, v in fz.items()}})


# =========================================================================== δ-closure
def _ep_deltas(run: Run, maze, task, cond, increments=increments):
    c = run.carriers[(maze, task, cond)]
    return [np.asarray(increments(c.radial, ep["anchor"]), float) for ep in run.episodes[(maze, task, cond)]]


def bounce_audit(carrier, geom: MazeGeometry, ep: dict, delta: np.ndarray) -> dict:
    """Conditional decomposition of the bounce events of one rollout (``rem:delta-closure``):
    graph-adjacent switch (q_t, q_{t+1}) an edge of G; near-wall (s_{t+1} within ω of a
    wall); wall-crossing anchor failure E_{t+1} (``def:anchorfail``: near-wall and the
    segment s_{t+1} → x_{q(s_{t+1})} crosses a wall cell)."""
    b = np.flatnonzero(delta > 0)
    q0, q1 = ep["anchor"][b], ep["anchor"][b + 1]
    s1 = ep["states"][b + 1, :2]
    adj = np.asarray(carrier.graph[q0, q1]).ravel() > 0 if b.size else np.zeros(0, bool)
    near = geom.distance_to_wall(s1) < UNITS.omega if b.size else np.zeros(0, bool)
    cross = geom.segment_crosses_wall(s1, carrier.xy[q1]) if b.size else np.zeros(0, bool)
    return dict(bounce=int(b.size), adjacent=int(adj.sum()), near_wall=int(near.sum()),
                near_wall_tail=int(np.sum(near & (delta[b] > TOL))),
                adjacent_tail=int(np.sum(adj & (delta[b] > TOL))),
                wallcross=int(np.sum(near & cross)), crossing_any=int(cross.sum()))


def _rival_predictions(D: np.ndarray, p_bounce: float, prior_knn: float) -> dict:
    """The comparison models of ``rem:delta-closure`` at the same threshold:
    symmetric Gaussian fitted to Δ (negative drift + symmetric fluctuation), the plateau
    atom + a skew-normal fitted to the non-zero increments, and the full-kNN-edge prior."""
    out = {}
    if D.size >= 2 and D.std() > 0:
        out["gaussian"] = float(stats.norm.sf(TOL, loc=D.mean(), scale=D.std(ddof=1)))
    else:
        out["gaussian"] = None
    nz = D[D != 0]
    if nz.size >= 3 and nz.std() > 0:
        a, loc, scale = stats.skewnorm.fit(nz)
        out["skew_mixture"] = float(nz.size / D.size * stats.skewnorm.sf(TOL, a, loc, scale))
    else:
        out["skew_mixture"] = None
    out["knn_edge_prior"] = float(p_bounce * prior_knn)
    return out


def closure_values(run: Run, *, cond: str = PRIMARY, increments=increments,
                   pairs_fn=voronoi_pairs) -> dict:
    """The ``delta_closure`` registry values: per task (successful rollouts), pooled per
    maze and over everything (step-weighted), per-episode counts for live comparison."""
    exp = run.exp
    geoms = {m: MazeGeometry.of(m) for m in exp.mazes}
    cells, episodes = {}, {}
    for maze, task in exp.cells():
        k = _tkey(cond, maze, task)
        c = run.carriers[(maze, task, cond)]
        deltas = _ep_deltas(run, maze, task, cond, increments)
        eps = run.episodes[(maze, task, cond)]
        pairs = pairs_fn(c.xy)
        pkey = np.sort(pairs[:, 0] * c.n_nodes + pairs[:, 1])

        def switches(ep):
            a0, a1 = ep["anchor"][:-1], ep["anchor"][1:]
            sw = a0 != a1
            lo, hi = np.minimum(a0[sw], a1[sw]), np.maximum(a0[sw], a1[sw])
            key = lo * c.n_nodes + hi
            pos = np.clip(np.searchsorted(pkey, key), 0, max(pkey.size - 1, 0))
            return dict(switches=int(sw.sum()), switch_delaunay=int(np.sum(pkey[pos] == key)) if pkey.size else 0)
        rows = [dict(**three_state(d), tail=int(np.sum(d > TOL)), **switches(ep),
                     **{f"b_{kk}": vv for kk, vv in bounce_audit(c, geoms[maze], ep, d).items()})
                for ep, d in zip(eps, deltas)]
        table = {"seed": [ep["seed"] for ep in eps], "episode": [ep["episode"] for ep in eps],
                 "success": [int(ep["success"]) for ep in eps]}
        for name in rows[0]:
            if name != "b_bounce":
                table[name] = [r[name] for r in rows]
        episodes[k] = table
        u, v, _ = c.edges()
        prior_v = magnitude_prior(c.radial, pairs, TOL)
        prior_k = magnitude_prior(c.radial, np.column_stack([u, v]), TOL)
        ok = [i for i, ep in enumerate(eps) if ep["success"]]
        D = np.concatenate([deltas[i] for i in ok]) if ok else np.zeros(0)
        cells[k] = dict(prior_voronoi=prior_v, prior_knn=prior_k, voronoi_pairs=int(len(pairs)),
                        graph_edges=int(u.size), skewness=float(stats.skew(D)) if D.size > 2 else None,
                        **closure_summary(table, prior_v, prior_k),
                        rivals=_rival_predictions(D, float(np.mean(D > 0)) if D.size else 0.0, prior_k))
    pooled = {m: pool_closure([cells[_tkey(cond, m, t)] for t in exp.tasks]) for m in exp.mazes}
    pooled["all"] = pool_closure(list(cells.values()))
    return dict(tol=TOL, condition=cond, cells=cells, pooled=pooled, episodes=episodes)


def closure_summary(table: dict, prior_v: float, prior_k: float) -> dict:
    """Count-based δ-closure readings of the successful episodes of one task."""
    ok = np.asarray(table["success"]) == 1
    g = {n: np.asarray(table[n])[ok] for n in ("n", "plateau", "forward", "bounce", "tail", "switches", "switch_delaunay",
                                               "b_adjacent", "b_near_wall", "b_near_wall_tail",
                                               "b_adjacent_tail", "b_wallcross", "b_crossing_any")}
    n = int(g["n"].sum())
    if n == 0:
        return dict(steps=0, rollouts=0, p_bounce=None, delta_emp=None, delta_pred=None, ratio=None,
                    switch_delaunay_share=None, shares=None, per_traj=None, bounces={})
    p_b = float(g["bounce"].sum() / n)
    d_emp = float(g["tail"].sum() / n)
    d_pred = p_b * prior_v
    per = [float(b / m * prior_v / (t / m)) for b, t, m in zip(g["bounce"], g["tail"], g["n"]) if t > 0 and m > 0]
    nb = int(g["bounce"].sum())
    nsw = int(g["switches"].sum())
    return dict(steps=n, rollouts=int(ok.sum()), p_bounce=p_b, delta_emp=d_emp, delta_pred=d_pred,
                ratio=(d_pred / d_emp) if d_emp > 0 else None,
                switch_delaunay_share=float(g["switch_delaunay"].sum() / nsw) if nsw else None,
                shares={s: float(g[s].sum() / n) for s in ("plateau", "forward", "bounce")},
                per_traj=dict(n=len(per), undefined=int(ok.sum()) - len(per),
                              median=_median(per), q25=float(np.percentile(per, 25)) if per else None,
                              q75=float(np.percentile(per, 75)) if per else None),
                bounces=dict(n=nb, adjacent_share=float(g["b_adjacent"].sum() / nb) if nb else None,
                             near_wall_share=float(g["b_near_wall"].sum() / nb) if nb else None,
                             tail_given_bounce=float(g["tail"].sum() / nb) if nb else None,
                             wallcross=int(g["b_wallcross"].sum()), crossing_any=int(g["b_crossing_any"].sum())))


def pool_closure(cells: list[dict]) -> dict:
    """Step-weighted pooling: δ_emp = Σ tail / Σ n, δ_pred = Σ n_t p_bounce,t prior_t / Σ n,
    each rival likewise (the mixture prediction for the pooled steps)."""
    cells = [c for c in cells if c.get("steps")]
    n = sum(c["steps"] for c in cells)
    if n == 0:
        return dict(steps=0)
    w = lambda key: sum(c["steps"] * c[key] for c in cells) / n
    d_emp, d_pred = w("delta_emp"), w("delta_pred")
    rivals = {}
    for name in ("gaussian", "skew_mixture", "knn_edge_prior"):
        vals = [(c["steps"], c["rivals"][name]) for c in cells if c["rivals"][name] is not None]
        rivals[name] = sum(a * b for a, b in vals) / sum(a for a, _ in vals) if vals else None
    ratios = {name: (v / d_emp if (v is not None and d_emp > 0) else None) for name, v in rivals.items()}
    per = [c["per_traj"]["median"] for c in cells if c["per_traj"] and c["per_traj"]["median"] is not None]
    return dict(steps=n, rollouts=sum(c["rollouts"] for c in cells), p_bounce=w("p_bounce"),
                prior_voronoi=w("prior_voronoi"), prior_knn=w("prior_knn"),
                delta_emp=d_emp, delta_pred=d_pred, ratio=d_pred / d_emp if d_emp > 0 else None,
                shares={s: sum(c["steps"] * c["shares"][s] for c in cells) / n
                        for s in ("plateau", "forward", "bounce")},
                rivals=rivals, rival_ratios=ratios,
                bounces=dict(n=sum(c["bounces"]["n"] for c in cells),
                             wallcross=sum(c["bounces"]["wallcross"] for c in cells),
                             crossing_any=sum(c["bounces"]["crossing_any"] for c in cells)),
                switch_delaunay_share=(sum(c["switch_delaunay_share"] * c["steps"] for c in cells if c["switch_delaunay_share"] is not None)
                                       / max(1, sum(c["steps"] for c in cells if c["switch_delaunay_share"] is not None))),
                per_task_traj_median=_median(per))


CLOSURE_TOLERANCES = {
    "tasks.*.p_bounce": {"atol": 0.01}, "tasks.*.delta_emp": {"atol": 0.01},
    "tasks.*.delta_pred": {"atol": 0.01}, "tasks.*.ratio": {"rtol": 0.15},
    "tasks.*.shares.*": {"atol": 0.02}, "tasks.*.per_traj.median": {"rtol": 0.15},
    "tasks.*.per_traj.q25": {"rtol": 0.2}, "tasks.*.per_traj.q75": {"rtol": 0.2},
    "tasks.*.per_traj.n": {"atol": 1}, "tasks.*.per_traj.undefined": {"atol": 1},
    "tasks.*.steps": {"rtol": 0.05}, "tasks.*.rollouts": {"atol": 1},
    "tasks.*.bounces.n": {"rtol": 0.15, "atol": 3}, "tasks.*.bounces.*_share": {"atol": 0.1},
    "tasks.*.bounces.tail_given_bounce": {"atol": 0.1}, "tasks.*.bounces.wallcross": {"atol": 1},
    "tasks.*.bounces.crossing_any": {"atol": 2}, "tasks.*.switch_delaunay_share": {"atol": 0.05},
}


@registry_writer("delta_closure", description="δ-closure on PointMaze rollouts: three-state split, Voronoi prior, rivals")
def write_delta_closure(ctx):
    run = load_run(ctx, _full(ctx), allow_compute=True)
    return _payload(closure_values(run), run, CLOSURE_TOLERANCES)


@registry_writer("ogbench_delta_closure", description="δ-closure on OGBench PointMaze rollouts (the paper's environment): three-state split, Voronoi prior, rivals")
@requires("ogbench")
def write_ogbench_delta_closure(ctx):
    """``delta_closure`` on OGBench's PointMaze (``FULL_OGBENCH``)."""
    return write_delta_closure(with_backend(ctx, "ogbench"))


def _closure_live(ctx, experiment, **kw):
    """(frozen doc, live values, live-vs-frozen diff) for the δ claims."""
    frozen = read_registry(_reg(ctx, "delta_closure"), registry_dir=ctx.registry_dir)
    live_exp = experiment or _live(ctx)
    bad = _check_subset(live_exp, _frozen_exp(frozen))
    if bad:
        return frozen, None, bad
    run = live_run(ctx, live_exp)
    live = closure_values(run, **kw)
    keys = live_exp.episode_keys()
    exp_doc = {k: closure_summary(_select(frozen.values["episodes"][k], keys),
                                  frozen.values["cells"][k]["prior_voronoi"], frozen.values["cells"][k]["prior_knn"])
               for k in live["episodes"]}
    act_doc = {k: closure_summary(live["episodes"][k], live["cells"][k]["prior_voronoi"], live["cells"][k]["prior_knn"])
               for k in live["episodes"]}
    prior_diff = compare({k: {"prior_voronoi": frozen.values["cells"][k]["prior_voronoi"],
                              "prior_knn": frozen.values["cells"][k]["prior_knn"]} for k in live["cells"]},
                         {k: {"prior_voronoi": v["prior_voronoi"], "prior_knn": v["prior_knn"]}
                          for k, v in live["cells"].items()},
                         {"*.prior_*": {"atol": 0.01, "rtol": 0.0}})
    diff = compare({"tasks": exp_doc}, {"tasks": act_doc}, frozen.tolerances)
    return frozen, dict(values=live, diff=diff, prior_diff=prior_diff, run=run), None


def _verdict_fields(frozen_ok: bool, reproducible: bool, recheck_ok: bool, pin: dict, explanation: str) -> dict:
    """PASS / REFUTED / FAIL for an empirical statement decided on the frozen full set.

    The live rollouts must reproduce the frozen per-episode records of their episodes
    (else FAIL: a regression of ours, not a finding). A false statement is REFUTED only
    when its pinned numbers re-check: recomputed from the frozen per-episode records and
    the live-rebuilt carriers' priors, they contradict the statement again."""
    if not reproducible:
        return dict(passed=False, explanation="live rollouts do not reproduce the frozen records (regression or "
                                              "non-determinism): " + explanation)
    if frozen_ok:
        return dict(passed=True)
    if recheck_ok:
        return dict(passed=False, refuted=True, counterexample=pin, explanation=explanation)
    return dict(passed=False, explanation="the pinned counterexample does not re-check: " + explanation)


def _recheck_pooled(frozen, episodes: dict | None = None) -> dict:
    """The pooled δ-closure readings recomputed from the frozen per-episode counts (or
    ``episodes`` in their place: the positive controls) and the stored graph priors and
    rival predictions (the arithmetic behind every pinned δ counterexample)."""
    fv = frozen.values
    eps = fv["episodes"] if episodes is None else episodes
    cells = {}
    for k, cell in fv["cells"].items():
        c = closure_summary(eps[k], cell["prior_voronoi"], cell["prior_knn"])
        c["prior_voronoi"], c["prior_knn"], c["rivals"] = cell["prior_voronoi"], cell["prior_knn"], cell["rivals"]
        cells[k] = c
    return pool_closure(list(cells.values()))


# --------------------------------------------------------------------------- positive controls of the δ claims
#: replicate draws of the δ claims' positive controls (the live sweep is ~1 s a draw; the
#: count-level ones are cheap); a positive control discriminates when the check passes on
#: at least 1 − α of its draws (fixed before the run)
CLOSURE_CONTROL_REPS = 5
COUNT_CONTROL_REPS = 100


def _memo_pairs(pairs_fn):
    """``pairs_fn`` memoised per point array (one Delaunay triangulation per carrier and
    claim run, shared by the check and its control)."""
    memo: dict = {}

    def f(xy):
        k = id(xy)
        if k not in memo:
            memo[k] = (xy, pairs_fn(xy))       # the array is kept alive: its id stays unique
        return memo[k][1]
    f.__name__ = getattr(pairs_fn, "__name__", "pairs_fn")
    f.__qualname__ = getattr(pairs_fn, "__qualname__", f.__name__)
    f.__module__ = getattr(pairs_fn, "__module__", __name__)
    return f


def prior_magnitudes(run: Run, rng: np.random.Generator, *, pairs_fn=voronoi_pairs, increments=increments,
                     cond: str = PRIMARY):
    """Positive-control input of T5.delta.closure (``eq:delta-factor`` true by
    construction): an ``increments`` that keeps every step's event (plateau / forward /
    bounce and which steps switch between Delaunay neighbours: the rollout dynamics) and
    replaces each bounce's magnitude by an independent draw from its carrier's
    Voronoi-pair |Δr| distribution (pairs with |Δr| > 0) — event and magnitude
    independent, magnitude distributed as the prior."""
    pools = {}
    for (maze, task, c_), c in run.carriers.items():
        if c_ != cond:
            continue
        pairs = pairs_fn(c.xy)
        d = np.abs(np.asarray(c.radial)[pairs[:, 0]] - np.asarray(c.radial)[pairs[:, 1]])
        pools[id(c.radial)] = d[np.isfinite(d) & (d > 0)]

    def inc(radial, anchors):
        d = np.array(increments(radial, anchors), dtype=float)
        b = np.flatnonzero(d > 0)
        pool = pools.get(id(radial))
        if pool is None:
            raise ValueError("prior_magnitudes: radial is not one of the run's carriers")
        if b.size and pool.size:
            d[b] = pool[rng.integers(pool.size, size=b.size)]
        return d
    return inc


def _premise_tests(sweep: dict) -> dict:
    """Per spacing-tied tolerance, the Delaunay-adjacent count test of a sweep, and the
    refutation rule of T5.delta.closure (b): outside the band at every one of them."""
    prem = {lab: sweep["pooled"][lab]["delaunay"] for lab in sweep["premise_labels"] if lab in sweep["pooled"]}
    return dict(tests=prem, fires=len(prem) == len(sweep["premise_labels"]) and all(ct["outside_band"] for ct in prem.values()),
                any_outside=any(ct["outside_band"] for ct in prem.values()))


def closure_control(ctx, run: Run, *, increments=increments, pairs_fn=voronoi_pairs, reps: int = CLOSURE_CONTROL_REPS,
                    magnitudes=prior_magnitudes, tag: str = "T5.delta.closure") -> dict:
    """Positive control of T5.delta.closure: the same spacing-tied sweep and count tests
    (:func:`closure_sweep`, :func:`count_test`, band 1.14×) on the live rollouts with the
    bounce magnitudes drawn by ``magnitudes`` (default :func:`prior_magnitudes`: the
    statement true by construction, same events and counts). The check passes on a draw
    when no spacing-tied Delaunay-adjacent test is outside the band; discriminates when
    it passes on ≥ 1 − α of ``reps`` seeded draws (so a refutation is no artefact of the
    test at these counts)."""
    draws, ok = [], 0
    for i in range(int(reps)):
        rng = ctx.rng(f"{tag}/control/{i}")
        sw = closure_sweep(run, increments=magnitudes(run, rng, pairs_fn=pairs_fn, increments=increments),
                           pairs_fn=pairs_fn)
        pt = _premise_tests(sw)
        ok += int(not pt["any_outside"])
        draws.append({lab: [_round(ct["ratio"], 3), _round(ct["ratio_ci"], 3), ct["outside_band"]]
                      for lab, ct in pt["tests"].items()})
    frac = ok / reps if reps else 0.0
    return dict(
        what=(f"positive control: the same spacing-tied sweep (Delaunay-adjacent bounces, count test against the "
              f"{PAPER_BAND}× band) on the live rollouts with each bounce's magnitude replaced by an independent draw "
              f"from its carrier's Voronoi-pair |Δr| distribution ({getattr(magnitudes, '__name__', magnitudes)}): "
              f"events and counts as measured, eq:delta-factor true by construction, so the test should find no "
              f"miss; {reps} seeded draws, passes on a draw when no tolerance is outside the band"),
        result={"draws passing": f"{ok}/{reps}", "per draw (δ_pred/δ_emp, 95% CI, outside band)": draws},
        discriminates=bool(reps and frac >= 1 - ALPHA))


def binomial_tails(rng: np.random.Generator, bounce, cell: dict) -> np.ndarray:
    """Tail counts of the ``eq:delta-factor`` model: tail_i ~ Binomial(bounce_i, P_Voronoi)
    — each bounce independently beyond the tolerance with the probability of its task's
    Voronoi magnitude prior (``cell["prior_voronoi"]``)."""
    return rng.binomial(np.asarray(bounce, np.int64), float(cell["prior_voronoi"]))


def synthetic_tail_episodes(fv: dict, rng: np.random.Generator, tails=binomial_tails) -> dict:
    """The frozen per-episode δ tables with each episode's tail count redrawn by
    ``tails(rng, bounces, cell of its task)`` (everything else as measured)."""
    out = {}
    for k, t in fv["episodes"].items():
        tt = dict(t)
        tt["tail"] = [int(x) for x in np.asarray(tails(rng, t["bounce"], fv["cells"][k])).ravel()]
        out[k] = tt
    return out


def _tails_note(tails) -> str:
    name = getattr(tails, "__name__", str(tails))
    return (f"{name} (tail_i ~ Binomial(bounces_i, P_Voronoi))" if tails is binomial_tails
            else f"{name} (caller-supplied, not the three-state model)")


def _count_control(ctx, frozen, decide, reps: int, tails, tag: str):
    """(passing draws, first summaries): ``decide(synthetic episodes) -> (passes, summary)`` on
    ``reps`` seeded redraws of the frozen tail counts (:func:`synthetic_tail_episodes`)."""
    rng = ctx.rng(f"{tag}/control")
    ok, ex = 0, []
    for i in range(int(reps)):
        passes, summary = decide(synthetic_tail_episodes(frozen.values, rng, tails))
        ok += int(passes)
        if i < 3:
            ex.append(summary)
    return ok, ex


PAPER_SHARES = {"plateau": 0.378, "forward": 0.545, "bounce": 0.077}


def threestate_content(plateau: int, forward: int, bounce: int, n: int, alpha: float = ALPHA) -> dict:
    """``prop:threestate``'s quantitative content on step counts (the sign split itself is
    exhaustive by definition and cannot fail):

    * (i) the plateau is an **atom**: a positive share of the (moving) steps has Δ = 0
      exactly — the one-sided Clopper–Pearson 1−α lower bound of the plateau share is > 0
      (a continuously distributed Δ puts no mass at 0);
    * (ii)/(iii) the split is **asymmetric**: among anchor switches the forward state
      dominates, P(Δ < 0 | Δ ≠ 0) > 1/2 by an exact one-sided binomial test at level α (a
      symmetric two-sided model gives 1/2; "the skew ... rule[s] out any symmetric
      two-sided model structurally")."""
    plateau, forward, bounce, n = int(plateau), int(forward), int(bounce), int(n)
    lo = cp_lower(plateau, n, 1 - alpha) if 0 < plateau <= n else 0.0
    sw = forward + bounce
    p = float(stats.binomtest(forward, sw, 0.5, alternative="greater").pvalue) if sw else 1.0
    atom, asym = bool(lo > 0), bool(p < alpha)
    return dict(steps=n, plateau=plateau, forward=forward, bounce=bounce,
                plateau_share=plateau / n if n else None, atom_cp_lower=lo,
                forward_share_of_switches=forward / sw if sw else None, sign_test_p=p,
                atom=atom, asymmetric=asym, passed=bool(atom and asym))


def _moving(ep: dict) -> np.ndarray:
    """Steps t whose xy changed from s_t to s_{t+1} (the agent moved)."""
    xy = np.asarray(ep["states"])[:, :2]
    return np.any(xy[1:] != xy[:-1], axis=1)


def continuous_potential(carrier, planner, eps: list, deltas: list, rng, k: int = 4) -> list:
    """Control of T5.delta.threestate (no discrete anchoring): Δ read through a
    continuous potential — r interpolated at the state by inverse-distance weighting over
    its ``k`` nearest carrier nodes in d_η — instead of r at the anchor. Without the
    anchor's discreteness there is no atom at zero: prop:threestate (i) must fail."""
    from scipy.spatial import cKDTree
    tree = cKDTree(planner.coords)
    kk = min(int(k), planner.coords.shape[0])
    out = []
    for ep in eps:
        obs = np.asarray(ep["states"])[:, list(planner.config.state_dims)] * planner.weights
        dist, idx = tree.query(obs, k=kk)
        dist, idx = dist.reshape(len(obs), -1), idx.reshape(len(obs), -1)
        w = 1.0 / np.maximum(dist, 1e-12)
        out.append(np.diff((w * np.asarray(carrier.radial)[idx]).sum(axis=1) / w.sum(axis=1)))
    return out


def sign_symmetrised(carrier, planner, eps: list, deltas: list, rng) -> list:
    """Control of T5.delta.threestate (shuffled increments): each increment with an
    independent fair random sign — the plateau atom kept, the forward/bounce asymmetry
    removed (a symmetric two-sided model): prop:threestate (ii)/(iii) must fail."""
    return [np.asarray(d, float) * np.where(rng.random(np.size(d)) < 0.5, -1.0, 1.0) for d in deltas]


THREESTATE_CONTROLS = (continuous_potential, sign_symmetrised)
_CONTROL_NOTES.update({
    continuous_potential: ("r interpolated at the state (inverse-distance weights over the 4 nearest nodes in d_η), "
                           "no discrete anchoring, so no atom"),
    sign_symmetrised: "each Δ with a fair random sign, a symmetric two-sided model",
})


def _live_threestate_counts(run: Run, deltas_of) -> dict:
    """Plateau / forward / bounce counts over the moving steps of the live position rollouts,
    the increments of each task's rollouts given by ``deltas_of(carrier, planner, eps)``."""
    tot = dict(plateau=0, forward=0, bounce=0, n=0)
    for (maze, task, cond), eps in run.episodes.items():
        if cond != PRIMARY:
            continue
        c, pl = run.carriers[(maze, task, cond)], run.planners[(maze, task, cond)]
        for ep, d in zip(eps, deltas_of(c, pl, eps)):
            ts = three_state(np.asarray(d, float)[_moving(ep)])
            for n in tot:
                tot[n] += ts[n]
    return tot


def threestate_control(ctx, run: Run, controls=THREESTATE_CONTROLS, *, increments=increments,
                       tag: str = "T5.delta.threestate") -> dict:
    """The control of T5.delta.threestate: :func:`threestate_content` on the moving steps of
    the live rollouts with the increments replaced by each ``control(carrier, planner, eps,
    deltas, rng)``. Discriminates when the content test fails on every control input."""
    res = {}
    for fn in controls:
        name = getattr(fn, "__name__", str(fn))
        rng = ctx.rng(f"{tag}/control/{name}")
        counts = _live_threestate_counts(run, lambda c, pl, eps, fn=fn, rng=rng: fn(
            c, pl, eps, [np.asarray(increments(c.radial, ep["anchor"]), float) for ep in eps], rng))
        out = threestate_content(**counts)
        res[name] = {"check": "passes" if out["passed"] else "fails",
                     "plateau share (CP95 lower)": [_round(out["plateau_share"], 4), _round(out["atom_cp_lower"], 4)],
                     "forward share of switches (sign-test p)": [_round(out["forward_share_of_switches"], 4),
                                                                 float(f"{out['sign_test_p']:.3g}")],
                     "atom": out["atom"], "asymmetric": out["asymmetric"]}
    return dict(
        what=("the same content test (plateau atom: CP95 lower bound of the Δ = 0 share of moving steps > 0; "
              "asymmetry: forward share of switches > 1/2, one-sided exact binomial at α) on the live position "
              "rollouts with Δ replaced by: "
              + "; ".join(f"{getattr(fn, '__name__', fn)}: {_control_note(fn)}" for fn in controls)
              + ". prop:threestate is false on each, so the test should fail on each"),
        result=res, discriminates=bool(res) and all(v["check"] == "fails" for v in res.values()))


@claim("T5.delta.threestate", kind="E", paper="prop:threestate (i)-(iii)",
       statement="increments Δ_t = r(q(s_{t+1}))−r(q(s_t)) split into plateau (=0) / forward (<0) / bounce (>0); exhaustive; paper shares 37.8/54.5/7.7 %",
       code=("topogates.planner.increments", "topogates.planner.three_state", "topogates.planner.Planner.anchor"),
       registry="delta_closure", reference=PAPER_SHARES,
       tolerance={"atol": printed_tolerance("37.8")["atol"] / 100, "rtol": 0.0},
       tolerance_reason="printed digits of the shares (%); the paper's rollouts are AntMaze-giant",
       node="prop:threestate", proof_uses=("thm:t1-app",))
@on_backends
def delta_threestate(ctx, *, experiment=None, increments=increments, anchor_check=None,
                     controls=THREESTATE_CONTROLS):
    """Statement: the split is exhaustive and the plateau is an atom — Δ_t = 0 exactly
    when the anchor does not switch (or switches between nodes of equal r, e.g. two goal
    nodes). Certificates: the stored anchors are re-derived by brute-force d_η nearest
    node on a sample of steps, and Δ is recomputed from them.

    Quantitative content (:func:`threestate_content`, fixed before the run): the plateau
    is an atom of positive mass (on the moving steps of the live rollouts and on every
    step of the frozen successful rollouts) and the forward state dominates the switches
    (exact sign test at α); both are part of the PASS. Control
    (:func:`threestate_control`): the same content test with Δ read through a continuous
    potential (no atom) and with symmetrised signs (no asymmetry), where it must fail."""
    stored_fail, stored = _stored_or_fail(ctx, "delta_closure")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen, live, bad = _closure_live(ctx, experiment, increments=increments)
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    run = live["run"]
    rng = ctx.rng("T5.delta.threestate")
    problems, checked, atom_mismatch, nonexh = [], 0, 0, 0
    for (maze, task, cond), eps in run.episodes.items():
        if cond != PRIMARY:
            continue
        c = run.carriers[(maze, task, cond)]
        pl = run.planners[(maze, task, cond)]
        for ep in eps:
            d = np.asarray(increments(c.radial, ep["anchor"]), float)
            ts = three_state(d)
            if ts["plateau"] + ts["forward"] + ts["bounce"] != ts["n"] or ts["n"] != len(ep["anchor"]) - 1:
                nonexh += 1
            same = ep["anchor"][1:] == ep["anchor"][:-1]
            eq_r = c.radial[ep["anchor"][1:]] == c.radial[ep["anchor"][:-1]]
            atom_mismatch += int(np.sum((d == 0) != (same | eq_r)))
            pick = rng.choice(len(ep["anchor"]), size=min(20, len(ep["anchor"])), replace=False)
            obs = ep["states"][pick][:, list(pl.config.state_dims)] * pl.weights
            dist = np.linalg.norm(c.coords[None, :, :] - obs[:, None, :], axis=2)   # brute force
            best = dist.min(axis=1)
            got = dist[np.arange(len(pick)), ep["anchor"][pick]]
            checked += len(pick)
            bad_anchor = np.flatnonzero(got > best * (1 + 1e-12) + 1e-15)
            if bad_anchor.size:
                problems.append(dict(cell=_tkey(cond, maze, task), episode=ep["episode"],
                                     step=int(pick[bad_anchor[0]]), stored_distance=float(got[bad_anchor[0]]),
                                     nearest_distance=float(best[bad_anchor[0]])))
    pooled = frozen.values["pooled"]["all"]
    shares = pooled["shares"]
    tol = {"atol": printed_tolerance("37.8")["atol"] / 100, "rtol": 0.0}
    fe = frozen.values["episodes"]
    fcounts = {n: int(sum(np.asarray(t[n])[np.asarray(t["success"]) == 1].sum() for t in fe.values()))
               for n in ("plateau", "forward", "bounce", "n")}
    content_frozen = threestate_content(**fcounts)
    content_live = threestate_content(**_live_threestate_counts(
        run, lambda c, pl, eps: [increments(c.radial, ep["anchor"]) for ep in eps]))
    content_ok = content_frozen["passed"] and content_live["passed"]
    passed = bool(nonexh == 0 and atom_mismatch == 0 and not problems and content_ok
                  and live["diff"].ok and live["prior_diff"].ok)
    ctext = lambda x: (f"plateau {x['plateau']}/{x['steps']} (CP95 lower {x['atom_cp_lower']:.3g}), forward share of "
                       f"switches {_round(x['forward_share_of_switches'], 4)} (sign-test p {x['sign_test_p']:.3g})")
    counter = problems[:3] or None
    if counter is None and not content_ok:
        counter = {"frozen": content_frozen, "live (moving steps)": content_live}
    return Evidence(
        passed=passed,
        measured={"stored values": stored, "frozen shares (successful, pooled)": {k: round(v, 4) for k, v in shares.items()},
                  "non-exhaustive rollouts": nonexh, "plateau-atom mismatches": atom_mismatch,
                  "anchors re-derived by brute force": f"{checked - len(problems)}/{checked}",
                  "content, frozen (all steps)": ctext(content_frozen),
                  "content, live (moving steps)": ctext(content_live),
                  "atom / asymmetry (frozen, live)": [[content_frozen["atom"], content_frozen["asymmetric"]],
                                                      [content_live["atom"], content_live["asymmetric"]]],
                  "skewness (per task, frozen)": {k: (round(v["skewness"], 2) if v["skewness"] is not None else None)
                                                  for k, v in frozen.values["cells"].items()},
                  "live vs frozen": live["diff"].summary().split("\n")[0]},
        reference=PAPER_SHARES, tolerance=tol, agrees=within(shares, PAPER_SHARES, tol),
        tried=f"live {sum(len(v['seed']) for v in live['values']['episodes'].values())} rollouts; frozen {pooled['steps']} steps of {pooled['rollouts']} successful rollouts",
        counterexample=counter,
        control=threestate_control(ctx, run, controls, increments=increments),
        details={"per_task_frozen": {k: v["shares"] for k, v in frozen.values["cells"].items()},
                 "content": {"frozen": content_frozen, "live": content_live},
                 "diff": live["diff"].to_json()})


PAPER_CLOSURE = {"p_bounce": 0.0772, "prior_voronoi": 0.662, "delta_pred": 0.0511, "delta_emp": 0.0483, "ratio": 1.06}
PAPER_CLOSURE_TOL = {k: printed_tolerance(s) for k, s in
                     dict(p_bounce="0.0772", prior_voronoi="0.662", delta_pred="0.0511", delta_emp="0.0483", ratio="1.06").items()}


# --------------------------------------------------------------------------- issue #14
# The δ-closure at the paper's premise: a switch tolerance tied to the measured node
# spacing, the Delaunay-adjacent (premise-enforced) variant, count-level tests.
#: band re-derived from the paper's printed numbers (rem:delta-closure): the three-state
#: 1.06× is "1.0×-level agreement" and the kNN-edge prior's 1.14× is not ("only the
#: three-state decomposition achieves 1.0×-level agreement"), so a ratio 1.14× or more
#: off is a disagreement in the paper's own reading. The verdicts use this band;
#: :data:`CLOSURE_BAND` (1.25) arrived with the data (issue #14) and is reported only.
PAPER_BAND = 1.14
#: the premise "q(s_t), q(s_{t+1}) Voronoi-adjacent" holds at an operating point when at
#: least this share of anchor switches joins Delaunay neighbours (ours; the paper's own
#: reading of the premise is its 96.5% graph-adjacent bounce share)
PREMISE_SHARE = 0.9
#: switch tolerances tied to the median nearest-node spacing of each carrier
#: (eq:delta-factor: "tolerance 0.05 ≈ the inter-node spacing of the graph")
SPACING_MULTIPLES = (1, 2, 5)
CURRENT_TOL = f"{TOL:g} (current)"
BAND_REVISED = {"what": "agreement band |log(δ_pred/δ_emp)| ≤ log 1.25 for the δ-closure and its per-trajectory median",
                "reason": "the 1.25× band arrived in the same commit as the δ-closure data (issue #14): it is reported, "
                          "not judged; the verdict uses the band 1.14× re-derived from the paper's printed numbers "
                          "(the kNN-edge prior's 1.14× is what the paper calls short of 1.0×-level agreement)"}


def _in_band(ratio, band: float = PAPER_BAND) -> bool:
    return ratio is not None and 0 < ratio < math.inf and abs(math.log(ratio)) < math.log(band)


def nn_spacing(xy: np.ndarray) -> float:
    """Median distance from a carrier node to its nearest other node (planar coords)."""
    from scipy.spatial import cKDTree
    pts = np.asarray(xy, float)
    d, _ = cKDTree(pts).query(pts, k=2)
    return float(np.median(d[:, 1]))


def count_test(observed: int, predicted: float, *, band: float = PAPER_BAND, alpha: float = ALPHA) -> dict:
    """Count-level δ-closure test: under eq:delta-factor, given the bounce counts, the
    number K of tail steps is a sum of binomials with mean λ = Σ bounces · prior; it is
    tested as K ~ Poisson(λ) (variance ≥ the binomial one: conservative for the paper).
    Two-sided exact p-value; the exact (Garwood) 1−α interval of K gives one for the
    ratio λ/K = δ_pred/δ_emp. ``outside_band``: that whole interval lies outside
    [1/band, band] — the prediction misses by more than the band, significantly."""
    K, lam = int(observed), float(predicted)
    lo, hi = poisson_ci(K, 1 - alpha)
    if lam > 0:
        p = float(min(1.0, 2 * min(stats.poisson.cdf(K, lam), stats.poisson.sf(K - 1, lam))))
    else:
        p = 1.0 if K == 0 else 0.0
    ratio = lam / K if K > 0 else (math.inf if lam > 0 else None)
    r_lo = lam / hi
    r_hi = lam / lo if lo > 0 else math.inf
    return dict(observed=K, predicted=round(lam, 4), ratio=ratio, ratio_ci=[r_lo, r_hi], p_value=p,
                significant=bool(p < alpha), band=band,
                outside_band=bool(ratio is not None and (r_hi < 1 / band or r_lo > band)))


def voronoi_ridge_pairs(points_xy: np.ndarray) -> np.ndarray:
    """Independent oracle for :func:`topogates.planner.voronoi_pairs`: the node pairs that
    share a Voronoi ridge (``scipy.spatial.Voronoi.ridge_points``), (E, 2) with a < b."""
    from scipy.spatial import Voronoi
    rp = np.asarray(Voronoi(np.asarray(points_xy, float)).ridge_points, np.int64)
    return np.unique(np.sort(rp, axis=1), axis=0)


def closure_sweep(run: Run, *, cond: str = PRIMARY, increments=increments, pairs_fn=voronoi_pairs,
                  multiples=SPACING_MULTIPLES, rivals: bool = False) -> dict:
    """The δ-closure of the successful rollouts of ``run`` at switch tolerances tied to
    each carrier's median nearest-node spacing (``multiples`` ×) and at the current
    :data:`TOL`, literal (all bounces) and Delaunay-adjacent (only bounces whose switch
    joins a pair of ``pairs_fn``: the proof's premise), pooled as counts over the tasks:
    predicted tail steps Σ bounces · P_Voronoi(|Δdist| > tol) against observed ones."""
    labels = [f"{m}x spacing" for m in multiples] + [CURRENT_TOL]
    acc = {lab: dict(steps=0, bounces=0, bounces_delaunay=0, tail=0, tail_delaunay=0, pred=0.0,
                     pred_delaunay=0.0, pred_knn=0.0, gaussian=0.0, skew_mixture=0.0, tols=[]) for lab in labels}
    cells, sw_all, sw_del = {}, 0, 0
    for maze, task in run.exp.cells():
        c = run.carriers[(maze, task, cond)]
        eps = [ep for ep in run.episodes[(maze, task, cond)] if ep["success"]]
        if not eps:
            continue
        sp = nn_spacing(c.xy)
        pairs = pairs_fn(c.xy)
        pkey = np.sort(pairs[:, 0] * c.n_nodes + pairs[:, 1])
        u, v, _ = c.edges()
        knn = np.column_stack([u, v])
        D, B, BD = [], [], []
        for ep in eps:
            d = np.asarray(increments(c.radial, ep["anchor"]), float)
            a0, a1 = ep["anchor"][:-1], ep["anchor"][1:]
            key = np.minimum(a0, a1) * c.n_nodes + np.maximum(a0, a1)
            pos = np.clip(np.searchsorted(pkey, key), 0, max(pkey.size - 1, 0))
            isd = (pkey[pos] == key) if pkey.size else np.zeros(key.size, bool)
            sw = a0 != a1
            sw_all += int(sw.sum())
            sw_del += int(np.sum(sw & isd))
            D.append(d), B.append(d > 0), BD.append((d > 0) & isd)
        D, B, BD = np.concatenate(D), np.concatenate(B), np.concatenate(BD)
        fit = None
        if rivals:
            nz = D[D != 0]
            fit = dict(g=(D.mean(), D.std(ddof=1)) if D.size >= 2 and D.std() > 0 else None,
                       s=stats.skewnorm.fit(nz) if nz.size >= 3 and nz.std() > 0 else None, w=nz.size / max(D.size, 1))
        k = _tkey(cond, maze, task)
        cells[k] = dict(spacing=sp, tols={})
        for lab, tol in zip(labels, [m * sp for m in multiples] + [TOL]):
            pv, pk = magnitude_prior(c.radial, pairs, tol), magnitude_prior(c.radial, knn, tol)
            a = acc[lab]
            a["tols"].append(tol)
            a["steps"] += int(D.size)
            a["bounces"] += int(B.sum())
            a["bounces_delaunay"] += int(BD.sum())
            a["tail"] += int(np.sum(D > tol))
            a["tail_delaunay"] += int(np.sum(BD & (D > tol)))
            a["pred"] += float(B.sum()) * pv
            a["pred_delaunay"] += float(BD.sum()) * pv
            a["pred_knn"] += float(B.sum()) * pk
            if fit is not None:
                a["gaussian"] += D.size * (float(stats.norm.sf(tol, *fit["g"])) if fit["g"] else math.nan)
                a["skew_mixture"] += D.size * (fit["w"] * float(stats.skewnorm.sf(tol, *fit["s"])) if fit["s"] else math.nan)
            cells[k]["tols"][lab] = dict(tol=tol, prior_voronoi=pv, tail=int(np.sum(D > tol)),
                                         tail_delaunay=int(np.sum(BD & (D > tol))))
    pooled = {}
    for lab, a in acc.items():
        if not a["steps"]:
            continue
        row = dict(tol_range=[min(a["tols"]), max(a["tols"])], steps=a["steps"], bounces=a["bounces"],
                   bounces_delaunay=a["bounces_delaunay"],
                   bounce_delaunay_share=a["bounces_delaunay"] / a["bounces"] if a["bounces"] else None,
                   literal=count_test(a["tail"], a["pred"]), delaunay=count_test(a["tail_delaunay"], a["pred_delaunay"]))
        if rivals:
            obs = a["tail"]
            row["rival_ratios"] = {"three_state": a["pred"] / obs if obs else None,
                                   "knn_edge_prior": a["pred_knn"] / obs if obs else None,
                                   "gaussian": a["gaussian"] / obs if obs else None,
                                   "skew_mixture": a["skew_mixture"] / obs if obs else None}
        pooled[lab] = row
    return dict(cells=cells, pooled=pooled, switch_delaunay_share=sw_del / sw_all if sw_all else None,
                labels=[lab for lab in labels if lab in pooled], premise_labels=[f"{m}x spacing" for m in multiples])


def _frozen_counts(frozen) -> dict:
    """Literal pooled count test on the frozen full set: Σ tail vs Σ bounces · prior (per task)."""
    fv = frozen.values
    K, lam = 0, 0.0
    for k, t in fv["episodes"].items():
        if k not in fv["cells"]:
            continue
        ok = np.asarray(t["success"]) == 1
        K += int(np.asarray(t["tail"])[ok].sum())
        lam += float(np.asarray(t["bounce"])[ok].sum()) * fv["cells"][k]["prior_voronoi"]
    return count_test(K, lam)


def _round(x, nd=4):
    if isinstance(x, dict):
        return {k: _round(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_round(v, nd) for v in x]
    if isinstance(x, float) and math.isfinite(x):
        return round(x, nd)
    return x


def _sweep_table(sweep: dict) -> dict:
    """The sweep as a compact table: per tolerance, δ_pred/δ_emp (literal and Delaunay-
    adjacent) with its interval, observed vs predicted tail steps and the p-value."""
    out = {}
    for lab in sweep["labels"]:
        r = sweep["pooled"][lab]
        out[lab] = {"tol": _round(r["tol_range"], 5), "bounces (Delaunay-adjacent)": [r["bounces"], r["bounces_delaunay"]]}
        for v in ("literal", "delaunay"):
            ct = r[v]
            out[lab][v] = {"δ_pred/δ_emp": _round(ct["ratio"], 3), "95% CI": _round(ct["ratio_ci"], 3),
                           "tail observed / predicted": [ct["observed"], _round(ct["predicted"], 1)],
                           "p": float(f"{ct['p_value']:.3g}"), "outside band": ct["outside_band"]}
        if "rival_ratios" in r:
            out[lab]["rival ratios"] = _round(r["rival_ratios"], 3)
    return out


def _band(ratio, band: float = CLOSURE_BAND) -> bool:
    return ratio is not None and 0 < ratio < math.inf and abs(math.log(ratio)) <= math.log(band)


def _inconclusive(category: str, reason: str, pin: dict) -> dict:
    return dict(passed=False, inconclusive={"category": category, "reason": reason}, counterexample=pin)


def _gate_on_positive_control(v: dict, control: dict, pin: dict, why: str) -> dict:
    """Verdict fields after a positive control: a REFUTED whose positive control does not
    pass becomes INCONCLUSIVE (cannot_discriminate: the miss may be the test's); an
    INCONCLUSIVE keeps its category and says so in its reason."""
    if control["discriminates"]:
        return v
    note = f"{why} ({control['result'].get('draws passing', '?')} draws passing)"
    if v.get("refuted"):
        return _inconclusive("cannot_discriminate", f"{v.get('explanation', '')}; but {note}", pin)
    if v.get("inconclusive"):
        inc = dict(v["inconclusive"])
        inc["reason"] = f"{inc['reason']}; moreover {note}"
        return {**v, "inconclusive": inc}
    return v


@claim("T5.delta.closure", kind="E", paper="prop:threestate (eq:delta-factor), rem:delta-closure",
       statement="δ_pred = p_bounce × P_Voronoi(|Δdist|>0.05) (Delaunay dual of planar node coords) vs δ_emp = P(Δ_t>0.05); paper 0.0772×0.662=0.0511 vs 0.0483, ratio 1.06",
       code=("topogates.planner.voronoi_pairs", "topogates.planner.magnitude_prior", "topogates.planner.increments"),
       registry="delta_closure", reference=PAPER_CLOSURE, tolerance=PAPER_CLOSURE_TOL,
       tolerance_reason="half a unit in the last printed digit; tol 0.05 → 0.0125 (×1/4, OGBench cells)",
       depends=("T5.delta.threestate",),
       node="prop:threestate", proof_uses=("thm:t1-app",))
@on_backends
def delta_closure(ctx, *, experiment=None, increments=increments, pairs_fn=voronoi_pairs,
                  control_magnitudes=prior_magnitudes):
    """Statement: δ_pred agrees with δ_emp at the "1.0×-level" — read, from the paper's own
    numbers, as |log(δ_pred/δ_emp)| < log 1.14 (:data:`PAPER_BAND`; 1.25 is reported, see
    :data:`BAND_REVISED`) — and the live rollouts reproduce the frozen per-episode counts.

    The proof's premise is that anchor switches join Voronoi (Delaunay) neighbours, at a
    tolerance ≈ the node spacing. Judged: (a) literally on the frozen full set (count
    test: Σ tail steps against Σ bounces × prior, :func:`count_test`); where the premise
    fails there (< :data:`PREMISE_SHARE` of switches Delaunay-adjacent) that is no
    refutation; (b) under the premise, on the live rollouts: only bounces whose switch is
    Delaunay-adjacent, at tolerances 1×, 2×, 5× each carrier's median nearest-node spacing
    (:func:`closure_sweep`). REFUTED only when (a)'s premise holds and (a) fails
    significantly, or when (b) fails significantly at every spacing-tied tolerance and
    re-checks with independently computed Voronoi ridges; otherwise INCONCLUSIVE.

    Positive control (:func:`closure_control`): the same sweep on the live rollouts with
    the bounce magnitudes drawn from the Voronoi prior (the statement true by
    construction, same events and counts); a REFUTED whose positive control does not pass
    is INCONCLUSIVE (cannot_discriminate): the miss could be the test's."""
    stored_fail, stored = _stored_or_fail(ctx, "delta_closure")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    pairs_fn = _memo_pairs(pairs_fn)
    frozen, live, bad = _closure_live(ctx, experiment, increments=increments, pairs_fn=pairs_fn)
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    pooled = frozen.values["pooled"]
    allp = pooled["all"]
    live_ratio = {k: v["ratio"] for k, v in live["values"]["cells"].items()}
    paper_product = 0.0772 * 0.662
    arithmetic_ok = within(paper_product, 0.0511, printed_tolerance("0.0511")) and \
        within(0.0511 / 0.0483, 1.06, printed_tolerance("1.06"))
    ours = {k: allp[k] for k in ("p_bounce", "prior_voronoi", "delta_pred", "delta_emp", "ratio")}
    lv = live["values"]["pooled"]["all"]
    share = allp.get("switch_delaunay_share")
    premise_met = share is not None and share >= PREMISE_SHARE
    literal = _frozen_counts(frozen)
    sweep = closure_sweep(live["run"], increments=increments, pairs_fn=pairs_fn)
    prem = [sweep["pooled"][lab]["delaunay"] for lab in sweep["premise_labels"] if lab in sweep["pooled"]]
    restricted_fails = len(prem) == len(sweep["premise_labels"]) and all(ct["outside_band"] for ct in prem)
    table = _sweep_table(sweep)
    pin = dict(frozen_pooled=ours, frozen_count_test=_round(literal), frozen_switch_delaunay_share=share,
               live_switch_delaunay_share=sweep["switch_delaunay_share"], premise_share=PREMISE_SHARE,
               live_sweep=table, live_pooled={k: lv.get(k) for k in ("p_bounce", "prior_voronoi", "delta_pred", "delta_emp", "ratio")},
               band=PAPER_BAND, band_reported=CLOSURE_BAND, tol=TOL)
    spacing = {k: round(c["spacing"], 5) for k, c in sweep["cells"].items()}
    lit_txt = (f"frozen full set, tolerance {TOL:g}: δ_pred/δ_emp = {allp['ratio']:.3f} (95% CI "
               f"{literal['ratio_ci'][0]:.3f}–{literal['ratio_ci'][1]:.3f}; {literal['observed']} tail steps observed, "
               f"{literal['predicted']:.1f} predicted, p = {literal['p_value']:.2g})") if allp.get("ratio") else "no tail steps"
    del_txt = "; ".join(f"{lab}: {table[lab]['delaunay']['δ_pred/δ_emp']} (CI {table[lab]['delaunay']['95% CI']}, "
                        f"{table[lab]['delaunay']['tail observed / predicted'][0]} vs "
                        f"{table[lab]['delaunay']['tail observed / predicted'][1]})" for lab in sweep["labels"])
    reproducible = bool(live["diff"].ok and live["prior_diff"].ok and arithmetic_ok)
    if not reproducible:
        v = _verdict_fields(False, False, False, pin, lit_txt)
    elif _in_band(allp.get("ratio")):
        v = dict(passed=True)
    elif premise_met:
        re = _recheck_pooled(frozen)
        recheck = re.get("ratio") is not None and within(re["ratio"], allp["ratio"], {"rtol": 1e-9})
        v = (_verdict_fields(False, True, bool(recheck), pin, f"the premise holds ({100 * share:.0f}% of switches "
                             f"Delaunay-adjacent) and the closure fails significantly: {lit_txt}")
             if literal["outside_band"] else
             _inconclusive("not_significant", f"outside the {PAPER_BAND}× band but not significantly: {lit_txt}", pin))
    elif restricted_fails:
        re = closure_sweep(live["run"], increments=increments, pairs_fn=voronoi_ridge_pairs)
        same = all(re["pooled"][lab]["delaunay"]["observed"] == sweep["pooled"][lab]["delaunay"]["observed"]
                   and re["pooled"][lab]["delaunay"]["outside_band"] for lab in sweep["premise_labels"])
        pin["recheck_voronoi_ridges"] = {lab: _round(re["pooled"][lab]["delaunay"]) for lab in sweep["premise_labels"]}
        v = _verdict_fields(False, True, bool(same), pin,
                            f"under the proof's premise — only bounces whose anchor switch joins Delaunay neighbours, "
                            f"tolerance tied to the node spacing (median nearest-node spacing {spacing}) — the prediction "
                            f"misses δ_emp by more than the paper's own {PAPER_BAND}× band, significantly, at every "
                            f"spacing-tied tolerance ({del_txt}; live rollouts). The bounce magnitudes are not distributed "
                            f"like the Delaunay-pair |Δr|: event and magnitude are not approximately independent. "
                            f"Literal reading, where the premise fails ({100 * (share or 0):.0f}% of switches "
                            f"Delaunay-adjacent): {lit_txt}")
    else:
        v = _inconclusive("premise", f"the proof's premise — anchor switches join Voronoi (Delaunay) neighbours — is not "
                          f"met at our operating point: {100 * (share or 0):.0f}% of switches on the frozen set "
                          f"({100 * (sweep['switch_delaunay_share'] or 0):.0f}% live) are Delaunay-adjacent, below "
                          f"{100 * PREMISE_SHARE:.0f}% (the point moves several node spacings per control step), and "
                          f"the tolerance {TOL:g} is several median nearest-node spacings ({spacing}). Literal: "
                          f"{lit_txt}. Premise-enforced (Delaunay-adjacent bounces, live) per tolerance: {del_txt}: "
                          f"not outside the {PAPER_BAND}× band significantly at every spacing-tied tolerance", pin)
    control = closure_control(ctx, live["run"], increments=increments, pairs_fn=pairs_fn,
                              magnitudes=control_magnitudes)
    v = _gate_on_positive_control(v, control, pin, "the same sweep also misses on rollouts where eq:delta-factor "
                                  "holds by construction, so a miss may be the test's, not the statement's")
    return Evidence(
        **v,
        control=control,
        measured={"stored values": stored, "frozen pooled (all tasks)": {k: (round(v_, 4) if v_ is not None else None) for k, v_ in ours.items()},
                  "frozen count test (tail steps observed vs predicted)": _round(literal, 4),
                  "per maze ratio": {m: (round(x["ratio"], 3) if x.get("ratio") else None) for m, x in pooled.items() if m != "all"},
                  "anchor switches between Delaunay neighbours (frozen / live)": [share, sweep["switch_delaunay_share"]],
                  "median nearest-node spacing (live carriers)": spacing,
                  "tolerance sweep (live, δ_pred/δ_emp)": table,
                  "live ratio": {k: (round(x, 3) if x else None) for k, x in live_ratio.items()},
                  "live pooled ratio (in 1.14× / 1.25× band?)": [lv.get("ratio"), _in_band(lv.get("ratio")), _band(lv.get("ratio"))],
                  "paper arithmetic 0.0772×0.662": round(paper_product, 5),
                  "live vs frozen": live["diff"].summary().split("\n")[0]},
        reference=PAPER_CLOSURE, tolerance=PAPER_CLOSURE_TOL, agrees=within(ours, PAPER_CLOSURE, PAPER_CLOSURE_TOL),
        tried=(f"frozen {allp['steps']} steps, {allp['rollouts']} successful rollouts; live {len(live_ratio)} tasks "
               f"re-checked at {len(sweep['labels'])} tolerances, literal and Delaunay-adjacent"),
        details={"band": PAPER_BAND, "band_reported": CLOSURE_BAND, "premise_share": PREMISE_SHARE,
                 "revised_after_data": BAND_REVISED, "sweep": _round(sweep, 6),
                 "cells": {k: {n: x[n] for n in ("p_bounce", "prior_voronoi", "delta_pred", "delta_emp", "ratio", "switch_delaunay_share")}
                           for k, x in frozen.values["cells"].items()},
                 "diff": live["diff"].to_json(), "prior_diff": live["prior_diff"].to_json()})


def rivals_verdict(ratio, rival_ratios: dict) -> tuple[bool, list]:
    """(three-state model closest to δ_emp, rivals at least as close): |log ratio| of the
    three-state prediction strictly below that of every rival (T5.delta.rivals)."""
    losers = [n for n, r in rival_ratios.items()
              if r is not None and ratio is not None and r > 0 and abs(math.log(r)) <= abs(math.log(ratio))]
    return ratio is not None and ratio > 0 and not losers, losers


def rivals_control(ctx, frozen, *, tails=binomial_tails, reps: int = COUNT_CONTROL_REPS,
                   tag: str = "T5.delta.rivals") -> dict:
    """Positive control of T5.delta.rivals: :func:`rivals_verdict` on the frozen pooled
    readings (:func:`_recheck_pooled`: same priors and rival predictions) with the tail
    counts redrawn by ``tails`` (default: from the three-state model itself)."""
    def decide(eps):
        p = _recheck_pooled(frozen, eps)
        ok, losers = rivals_verdict(p.get("ratio"), p.get("rival_ratios", {}))
        return ok, {"three_state": _round(p.get("ratio"), 3), **_round(p.get("rival_ratios", {}), 3), "not beaten": losers}
    ok, ex = _count_control(ctx, frozen, decide, reps, tails, tag)
    return dict(
        what=(f"positive control: the same comparison (|log δ_pred/δ_emp| of the three-state model below every "
              f"rival's) on the frozen pooled set with each successful episode's tail count redrawn by "
              f"{_tails_note(tails)}: the three-state model generates the data by construction, rival predictions "
              f"and priors as stored; {reps} seeded draws"),
        result={"draws passing": f"{ok}/{reps}", "first draws (ratios to δ_emp)": ex},
        discriminates=bool(reps and ok / reps >= 1 - ALPHA))


PAPER_RIVALS = {"gaussian": 3.62, "skew_mixture": 1.37, "knn_edge_prior": 1.14, "three_state": 1.06}


@claim("T5.delta.rivals", kind="E", paper="rem:delta-closure (structural falsification), rem:statlyap",
       statement="the three-state model beats the symmetric-Gaussian, skewed-mixture and full-kNN-edge-prior models (paper 3.62× / 1.37× / 1.14× vs 1.06×)",
       code=("topogates.planner.voronoi_pairs", "topogates.planner.magnitude_prior"),
       registry="delta_closure", reference=PAPER_RIVALS,
       tolerance={k: printed_tolerance(s) for k, s in dict(gaussian="3.62", skew_mixture="1.37", knn_edge_prior="1.14", three_state="1.06").items()},
       tolerance_reason="half a unit in the last printed digit", depends=("T5.delta.closure",),
       node="rem:delta-closure", proof_uses=("prop:threestate",))
@on_backends
def delta_rivals(ctx, *, experiment=None, increments=increments, pairs_fn=voronoi_pairs,
                 control_tails=binomial_tails):
    """Statement: |log ratio| of the three-state (Voronoi) prediction is smaller than that
    of every rival, on the frozen pooled set (and reported on the live set, pooled, at the
    spacing-tied tolerances of :func:`closure_sweep`). The three-state model rests on the
    premise that switches join Delaunay neighbours: where that fails (T5.delta.closure) a
    lost comparison is INCONCLUSIVE (premise), not a refutation.

    Positive control (:func:`rivals_control`): the same comparison on the frozen pooled
    set with every episode's tail count redrawn from the three-state model
    (tail_i ~ Binomial(bounces_i, prior)); it discriminates when the three-state model
    wins on ≥ 1 − α of the draws. A REFUTED whose positive control does not pass is
    INCONCLUSIVE (cannot_discriminate)."""
    stored_fail, stored = _stored_or_fail(ctx, "delta_closure")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    pairs_fn = _memo_pairs(pairs_fn)
    frozen, live, bad = _closure_live(ctx, experiment, increments=increments, pairs_fn=pairs_fn)
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")

    def verdict(p):
        return rivals_verdict(p["ratio"], p["rival_ratios"])
    fz = frozen.values["pooled"]["all"]
    lv = live["values"]["pooled"]["all"]
    ok_f, lose_f = verdict(fz)
    ok_l, lose_l = verdict(lv) if lv.get("steps") else (False, ["no live steps"])
    ours = {**{k: v for k, v in fz["rival_ratios"].items()}, "three_state": fz["ratio"]}
    tol = {k: printed_tolerance(s) for k, s in dict(gaussian="3.62", skew_mixture="1.37", knn_edge_prior="1.14", three_state="1.06").items()}
    sweep = closure_sweep(live["run"], increments=increments, pairs_fn=pairs_fn, rivals=True)
    table = {lab: _round(sweep["pooled"][lab]["rival_ratios"], 3) for lab in sweep["labels"]}
    share = fz.get("switch_delaunay_share")
    premise_met = share is not None and share >= PREMISE_SHARE
    pin = dict(frozen_ratios=ours, live_ratios={**lv.get("rival_ratios", {}), "three_state": lv.get("ratio")},
               not_beaten_frozen=lose_f, not_beaten_live=lose_l, live_sweep=table,
               frozen_switch_delaunay_share=share, premise_share=PREMISE_SHARE)
    expl = (f"the three-state (Voronoi) prediction is not the closest model: {', '.join(lose_f)} "
            f"{'is' if len(lose_f) == 1 else 'are'} at least as close to δ_emp (frozen), {', '.join(lose_l)} (live)")
    if not live["diff"].ok:
        v = _verdict_fields(False, False, False, pin, expl)
    elif ok_f:
        v = dict(passed=True)
    elif premise_met:
        re = _recheck_pooled(frozen)
        v = _verdict_fields(False, True, re.get("ratio") is not None and fz["ratio"] is not None and not verdict(re)[0]
                            and within(re["ratio"], fz["ratio"], {"rtol": 1e-9}), pin, expl)
    else:
        v = _inconclusive("premise", f"{expl}; but the three-state model's premise (anchor switches join Delaunay "
                          f"neighbours) is not met at our operating point — {100 * (share or 0):.0f}% of switches, "
                          f"below {100 * PREMISE_SHARE:.0f}% — so the comparison does not test the paper's model. "
                          f"Live, at tolerances tied to the node spacing (ratios to δ_emp): {table}", pin)
    control = rivals_control(ctx, frozen, tails=control_tails)
    v = _gate_on_positive_control(v, control, pin, "the same comparison does not reliably pick the three-state model "
                                  "when that model generates the tail counts")
    return Evidence(
        **v,
        control=control,
        measured={"stored values": stored, "frozen predicted δ (δ_emp = " + f"{fz['delta_emp']:.4g})": {**{k: (round(x, 5) if x is not None else None) for k, x in fz["rivals"].items()},
                                                                           "three_state": round(fz["delta_pred"], 5)},
                  "frozen ratios to δ_emp": {k: (round(x, 3) if x is not None else None) for k, x in ours.items()},
                  "live ratios": {**{k: (round(x, 3) if x is not None else None) for k, x in lv.get("rival_ratios", {}).items()},
                                  "three_state": round(lv["ratio"], 3) if lv.get("ratio") else None},
                  "live ratios by tolerance (spacing-tied)": table,
                  "models not beaten (frozen / live)": [lose_f, lose_l],
                  "anchor switches between Delaunay neighbours (frozen / live)": [share, sweep["switch_delaunay_share"]]},
        reference=PAPER_RIVALS, tolerance=tol,
        agrees=all(ours[k] is not None and within(ours[k], PAPER_RIVALS[k], tol[k]) for k in PAPER_RIVALS),
        tried=f"4 models on {fz['steps']} frozen steps and {lv.get('steps', 0)} live steps ({len(table)} tolerances)",
        details={"per_maze": {m: x.get("rival_ratios") for m, x in frozen.values["pooled"].items()},
                 "premise_share": PREMISE_SHARE})


PAPER_PER_TRAJ = {"median": 1.09, "q25": 0.97, "q75": 1.12}


def per_traj_ratios(doc_eps: dict, cells: dict, keys) -> dict:
    """Per-trajectory δ_pred,i/δ_emp,i = bounces_i · prior / tail_i of the successful
    rollouts: ``finite`` (tail_i > 0), ``with_inf`` (also bounces_i > 0 = tail_i: +∞, the
    prediction positive and the measurement zero), ``undefined`` (no bounce, no tail: 0/0)."""
    fin, inf_n, undef = [], 0, 0
    for k in keys:
        t, pv = doc_eps[k], cells[k]["prior_voronoi"]
        for ok, b, tl in zip(t["success"], t["bounce"], t["tail"]):
            if not ok:
                continue
            if tl > 0:
                fin.append(b * pv / tl)
            elif b > 0:
                inf_n += 1
            else:
                undef += 1
    return dict(finite=fin, with_inf=fin + [math.inf] * inf_n, bounce_no_tail=inf_n, undefined=undef)


def _traj_summary(x: list) -> dict:
    """Median and quartiles without interpolation across +∞ (inverted-CDF quantiles)."""
    if not x:
        return dict(n=0, median=None, q25=None, q75=None)
    a = np.asarray(x, float)
    q = lambda p: float(np.percentile(a, p, method="inverted_cdf"))
    return dict(n=int(a.size), median=q(50), q25=q(25), q75=q(75))


def per_traj_decision(episodes: dict, cells: dict, mazes) -> dict:
    """Per maze of ``mazes``: the per-trajectory ratios of the successful episodes
    (:func:`per_traj_ratios`), their median and quartiles over trajectories with tail
    steps and with the bounce-but-no-tail ones as +∞; ``bad_fin`` / ``bad_inf`` the mazes
    whose median is outside the 1.14× band (the decision rule of T5.delta.per_traj)."""
    per_maze, per_maze_inf, counts = {}, {}, {}
    for m in mazes:
        r = per_traj_ratios(episodes, cells, [k for k in cells if k.split("/")[1] == m])
        per_maze[m] = dict(n=len(r["finite"]), median=_median(r["finite"]),
                           q25=float(np.percentile(r["finite"], 25)) if r["finite"] else None,
                           q75=float(np.percentile(r["finite"], 75)) if r["finite"] else None)
        per_maze_inf[m] = _traj_summary(r["with_inf"])
        counts[m] = dict(tail=len(r["finite"]), bounce_no_tail=r["bounce_no_tail"], undefined=r["undefined"])
    return dict(per_maze=per_maze, per_maze_inf=per_maze_inf, counts=counts,
                bad_fin=[m for m, x in per_maze.items() if not _in_band(x["median"])],
                bad_inf=[m for m, x in per_maze_inf.items() if not _in_band(x["median"])])


def per_traj_control(ctx, frozen, *, tails=binomial_tails, reps: int = COUNT_CONTROL_REPS,
                     tag: str = "T5.delta.per_traj") -> dict:
    """Positive control of T5.delta.per_traj: :func:`per_traj_decision` on the frozen
    episodes with the tail counts redrawn by ``tails`` (default: from the three-state
    model); the check passes on a draw when no maze's median (finite, with +∞) leaves the
    band."""
    mazes = _frozen_exp(frozen).mazes
    fmt = lambda x: None if x is None else ("+inf" if x == math.inf else round(x, 3))

    def decide(eps):
        d = per_traj_decision(eps, frozen.values["cells"], mazes)
        return (not d["bad_fin"] and not d["bad_inf"],
                {m: [fmt(d["per_maze"][m]["median"]), fmt(d["per_maze_inf"][m]["median"])] for m in mazes})
    ok, ex = _count_control(ctx, frozen, decide, reps, tails, tag)
    bounces = [b for t in frozen.values["episodes"].values() for b, s in zip(t["bounce"], t["success"]) if s]
    return dict(
        what=(f"positive control: the same per-maze median of b_i·prior/tail_i (finite, and with bounce-but-no-tail "
              f"trajectories as +∞) against the {PAPER_BAND}× band on the frozen episodes with each tail count redrawn "
              f"by {_tails_note(tails)}: the closure holds trajectory by trajectory by construction; {reps} seeded "
              "draws"),
        result={"draws passing": f"{ok}/{reps}", "median bounces per successful trajectory": _median(bounces),
                "first draws (median finite / with +inf, per maze)": ex},
        discriminates=bool(reps and ok / reps >= 1 - ALPHA))


@claim("T5.delta.per_traj", kind="E", paper="rem:delta-closure (per-trajectory statistics)",
       statement="per-trajectory prediction/measurement ratio (paper median 1.09, IQR 0.97–1.12, n=21)",
       code=("topogates.planner.increments", "topogates.planner.magnitude_prior"),
       registry="delta_closure", reference=PAPER_PER_TRAJ,
       tolerance={k: printed_tolerance(s) for k, s in dict(median="1.09", q25="0.97", q75="1.12").items()},
       tolerance_reason="half a unit in the last printed digit", depends=("T5.delta.closure",),
       node="rem:delta-closure", proof_uses=("prop:threestate",))
@on_backends
def delta_per_traj(ctx, *, experiment=None, increments=increments, pairs_fn=voronoi_pairs,
                   control_tails=binomial_tails):
    """Statement: the agreement is not an accident of individual trajectories — the median
    per-trajectory ratio p_bounce,i · prior / δ_emp,i lies in the paper's 1.14× band
    (:data:`PAPER_BAND`) on every maze of the frozen set. Trajectories with bounces but no
    tail step have ratio +∞; both medians are reported — over trajectories with δ_emp,i > 0
    (the paper's n = 21 all had tail steps) and with the +∞ ones — and the statement is
    judged only when both agree. Where the closure's premise fails (T5.delta.closure) a
    failure is INCONCLUSIVE (premise).

    Positive control (:func:`per_traj_control`): the same per-maze medians with every
    episode's tail count redrawn from the three-state model (tail_i ~ Binomial(bounces_i,
    prior)); it discriminates when both medians are in the band on every maze on ≥ 1 − α
    of the draws (at a few bounces per trajectory b·p/K is noisy, biased and often +∞). A
    REFUTED whose positive control does not pass is INCONCLUSIVE (cannot_discriminate)."""
    stored_fail, stored = _stored_or_fail(ctx, "delta_closure")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    pairs_fn = _memo_pairs(pairs_fn)
    frozen, live, bad = _closure_live(ctx, experiment, increments=increments, pairs_fn=pairs_fn)
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    fv = frozen.values
    dec = per_traj_decision(fv["episodes"], fv["cells"], _frozen_exp(frozen).mazes)
    per_maze, per_maze_inf, counts = dec["per_maze"], dec["per_maze_inf"], dec["counts"]
    allr = per_traj_ratios(fv["episodes"], fv["cells"], list(fv["cells"]))
    fin = allr["finite"]
    ours = dict(median=_median(fin), q25=float(np.percentile(fin, 25)) if fin else None,
                q75=float(np.percentile(fin, 75)) if fin else None)
    ours_inf = _traj_summary(allr["with_inf"])
    tol = {k: printed_tolerance(s) for k, s in dict(median="1.09", q25="0.97", q75="1.12").items()}
    lvals = live["values"]
    live_r = per_traj_ratios(lvals["episodes"], lvals["cells"], list(lvals["cells"]))
    live_med, live_med_inf = _median(live_r["finite"]), _traj_summary(live_r["with_inf"])["median"]
    share = fv["pooled"]["all"].get("switch_delaunay_share")
    premise_met = share is not None and share >= PREMISE_SHARE
    pin = dict(frozen_per_maze=per_maze, frozen_per_maze_with_inf=per_maze_inf, frozen_all=ours, frozen_all_with_inf=ours_inf,
               trajectory_counts=counts, live_median=live_med, live_median_with_inf=live_med_inf,
               live_n=len(live_r["finite"]), band=PAPER_BAND, band_reported=CLOSURE_BAND,
               frozen_switch_delaunay_share=share, premise_share=PREMISE_SHARE)
    bad_fin, bad_inf = dec["bad_fin"], dec["bad_inf"]
    fmt = lambda x: "—" if x is None else ("+∞" if x == math.inf else f"{x:.2f}")
    by_maze = ", ".join(f"{m}: {fmt(per_maze[m]['median'])} / {fmt(per_maze_inf[m]['median'])}" for m in per_maze)
    txt = (f"pooled median per-trajectory δ_pred/δ_emp {fmt(ours['median'])} over the {len(fin)} trajectories with tail "
           f"steps, {fmt(ours_inf['median'])} counting the {allr['bounce_no_tail']} with bounces but no tail step as +∞ "
           f"({allr['undefined']} with neither are undefined); per maze (finite / with +∞) {{{by_maze}}}; "
           f"mazes outside the {PAPER_BAND}× band: {bad_fin} / {bad_inf}; live {fmt(live_med)} / {fmt(live_med_inf)}")
    if not live["diff"].ok:
        v = _verdict_fields(False, False, False, pin, txt)
    elif not bad_fin and not bad_inf:
        v = dict(passed=True)
    elif not premise_met:
        v = _inconclusive("premise", f"the closure's premise (anchor switches join Delaunay neighbours) is not met at our "
                          f"operating point ({100 * (share or 0):.0f}% of switches, below {100 * PREMISE_SHARE:.0f}%); "
                          f"{txt}" + ("; the two treatments of zero-tail trajectories disagree, so the per-trajectory "
                                      "median cannot discriminate here either" if set(bad_fin) != set(bad_inf) else ""), pin)
    elif set(bad_fin) != set(bad_inf) or not (bad_fin and bad_inf):
        v = _inconclusive("cannot_discriminate", f"the verdict depends on how trajectories with bounces but no tail step "
                          f"are counted: {txt}", pin)
    else:
        # per_maze was recomputed from the frozen per-episode records above: that is the re-check
        v = _verdict_fields(False, True, True, pin, f"{txt}: the closure fails trajectory by trajectory, not only in the pool")
    control = per_traj_control(ctx, frozen, tails=control_tails)
    v = _gate_on_positive_control(v, control, pin, "the same per-maze medians leave the band also when the "
                                  "three-state model generates the tail counts: at "
                                  f"{control['result']['median bounces per successful trajectory']} bounces per "
                                  "trajectory (median) b·p/K is noisy, biased and often +∞, so the statistic cannot "
                                  "discriminate at these counts")
    return Evidence(
        **v,
        control=control,
        measured={"stored values": stored, "frozen, trajectories with tail steps": {k: round(x, 3) for k, x in ours.items() if x is not None},
                  "frozen, bounce-but-no-tail trajectories as +∞": {k: (round(x, 3) if isinstance(x, float) and math.isfinite(x) else x)
                                                                    for k, x in ours_inf.items()},
                  "trajectories (tail / bounce, no tail / neither)": [len(fin), allr["bounce_no_tail"], allr["undefined"]],
                  "per maze": {m: {k: (round(x, 3) if isinstance(x, float) else x) for k, x in d.items()} for m, d in per_maze.items()},
                  "per maze, with +∞": {m: {k: (round(x, 3) if isinstance(x, float) and math.isfinite(x) else x) for k, x in d.items()}
                                        for m, d in per_maze_inf.items()},
                  "live median (finite / with +∞; in 1.14× band?)": [live_med, live_med_inf, _in_band(live_med), _in_band(live_med_inf)],
                  "live n": len(live_r["finite"])},
        reference=PAPER_PER_TRAJ, tolerance=tol,
        agrees=all(ours[k] is not None for k in ours) and within(ours, PAPER_PER_TRAJ, tol),
        tried=(f"{len(fin)} frozen trajectories with δ_emp,i > 0 and {allr['bounce_no_tail']} with bounces but none; "
               f"{len(live_r['finite'])} live"),
        details={"band": PAPER_BAND, "band_reported": CLOSURE_BAND, "premise_share": PREMISE_SHARE,
                 "revised_after_data": BAND_REVISED})


def blinded_anchor_rule(axis: int):
    """Control anchoring rule of T5.delta.wallcross / T5.p_anchor: q(s) = the nearest carrier
    node in d_η with the rectitude weight of xy axis ``axis`` set to 0 — a d_η blind to
    that axis, so nodes of another corridor at the same x (or y) can be nearest, across a
    wall (``def:anchorfail``'s failure mode). ``rule(carrier, planner, eps)`` returns one
    anchor sequence per episode."""
    from scipy.spatial import cKDTree

    def rule(carrier, planner, eps):
        w = np.array(planner.weights, float)
        w[int(axis)] = 0.0
        dims = list(planner.config.state_dims)
        tree = cKDTree(np.asarray(carrier.states)[:, :len(dims)] * w)
        return [tree.query(np.asarray(ep["states"])[:, dims] * w)[1].astype(np.int64) for ep in eps]
    rule.__name__ = rule.__qualname__ = f"anchor_blind_to_{'xy'[int(axis)]}"
    return rule


BLINDED_ANCHORS = (blinded_anchor_rule(0), blinded_anchor_rule(1))


def _reanchored_run(run: Run, rule, cond: str = PRIMARY) -> Run:
    """``run`` restricted to condition ``cond`` with every rollout's anchors replaced by
    ``rule(carrier, planner, eps)`` (states, waypoints and success as recorded)."""
    eps = {}
    for key, E in run.episodes.items():
        if key[2] != cond:
            continue
        anchors = rule(run.carriers[key], run.planners[key], E)
        eps[key] = [dict(ep, anchor=np.asarray(a, np.int64)) for ep, a in zip(E, anchors)]
    return dataclasses.replace(run, episodes=eps, exp=dataclasses.replace(run.exp, conditions=(cond,)))


def wallcross_events(run: Run, cond: str = PRIMARY) -> dict:
    """Wall-crossing anchor failures among the bounces of the successful ``cond`` rollouts
    (:func:`bounce_audit`, the registry's count) and the first few such steps."""
    n_b, n_w, events = 0, 0, []
    for (maze, task, c_), eps in run.episodes.items():
        if c_ != cond:
            continue
        geom = MazeGeometry.of(maze)
        c = run.carriers[(maze, task, c_)]
        for ep in eps:
            if not ep["success"]:
                continue
            d = np.asarray(increments(c.radial, ep["anchor"]), float)
            au = bounce_audit(c, geom, ep, d)
            n_b += au["bounce"]
            n_w += au["wallcross"]
            if au["wallcross"] and len(events) < 5:
                b = np.flatnonzero(d > 0)
                s1, q1 = ep["states"][b + 1, :2], c.xy[ep["anchor"][b + 1]]
                hit = (geom.distance_to_wall(s1) < UNITS.omega) & geom.segment_crosses_wall(s1, q1)
                events += [dict(cell=_tkey(c_, maze, task), seed=int(ep["seed"]), episode=int(ep["episode"]),
                                step=int(t) + 1, state=s1[i].tolist(), anchor_xy=q1[i].tolist())
                           for i, t in zip(np.flatnonzero(hit), b[hit])][:5 - len(events)]
    return dict(bounces=n_b, wallcross=n_w, events=events)


def anchor_rule_control(run: Run, count, rules=BLINDED_ANCHORS, *, statement: str) -> dict:
    """Control of the anchoring-failure counts: ``count(re-anchored run) -> (failures,
    out of, note)`` on the live position rollouts re-anchored by each rule (default: d_η
    blind to x, then to y); discriminates when the count is > 0 on the control input (the
    check's count criterion reports failure there)."""
    res, total = {}, 0
    for rule in rules:
        f, n, note = count(_reanchored_run(run, rule))
        total += int(f)
        res[getattr(rule, "__name__", str(rule))] = f"{f}/{n}" + (f" ({note})" if note else "")
    return dict(
        what=(f"the same count ({statement}) on the live position rollouts re-anchored by: {', '.join(res)} — the "
              "nearest carrier node in a d_η whose rectitude weight of one xy axis is 0, so a node of another "
              "corridor at the same x (or y) can be nearest across a wall: the statement should fail there"),
        result={**res, "total": total}, discriminates=bool(total > 0))


@claim("T5.delta.wallcross", kind="E", paper="rem:delta-closure (conditional decomposition), def:anchorfail",
       statement="wall-crossing anchor failures among bounces (paper 0)",
       code=("topogates.envs.pointmaze.MazeGeometry.segment_crosses_wall", "topogates.envs.pointmaze.MazeGeometry.distance_to_wall"),
       registry="delta_closure", reference=0, tolerance={"atol": 0, "rtol": 0},
       tolerance_reason="a count", depends=("T5.delta.threestate",),
       node="rem:delta-closure", proof_uses=("prop:threestate",))
@on_backends
def delta_wallcross(ctx, *, experiment=None, crosses=None, control_rules=BLINDED_ANCHORS):
    """Statement: no bounce step's new anchor is a wall-crossing anchor failure
    (``def:anchorfail``, ω = 0.25; paper: 0 of 1469) — the count is 0 on the frozen full
    set and on the live rollouts (part of the PASS; a certified nonzero count is
    REFUTED, pinned by its steps). Certificate: on every live bounce the exact
    Liang–Barsky crossing test agrees with an independent dense-sampling oracle (points
    every 1e-3 along the segment tested for wall-cell membership). Control
    (:func:`anchor_rule_control`): the same count with the live states re-anchored in a
    d_η blind to one xy axis, where anchors across walls occur."""
    stored_fail, stored = _stored_or_fail(ctx, "delta_closure")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen, live, bad = _closure_live(ctx, experiment)
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    run = live["run"]
    disagree, n_seg = [], 0
    for (maze, task, cond), eps in run.episodes.items():
        if cond != PRIMARY:
            continue
        geom = MazeGeometry.of(maze)
        fn = crosses or geom.segment_crosses_wall
        c = run.carriers[(maze, task, cond)]
        for ep, d in zip(eps, _ep_deltas(run, maze, task, cond)):
            b = np.flatnonzero(d > 0)
            if not b.size:
                continue
            p, q = ep["states"][b + 1, :2], c.xy[ep["anchor"][b + 1]]
            ours = np.asarray(fn(p, q), bool)
            oracle = _dense_crossing_oracle(geom, p, q)
            n_seg += len(b)
            for i in np.flatnonzero(ours != oracle):
                disagree.append(dict(cell=_tkey(cond, maze, task), episode=ep["episode"], step=int(b[i]) + 1,
                                     ours=bool(ours[i]), oracle=bool(oracle[i])))
    for maze in {k[0] for k in run.episodes}:
        geom = MazeGeometry.of(maze)
        disagree += [dict(maze=maze, battery=b) for b in crossing_battery(geom, crosses or geom.segment_crosses_wall)[:3]]
    fz = frozen.values["pooled"]["all"]["bounces"]
    per_maze = {m: v["bounces"] for m, v in frozen.values["pooled"].items() if m != "all" and v.get("bounces")}
    lw = wallcross_events(run)
    count_ok = bool(fz["wallcross"] == 0 and lw["wallcross"] == 0)
    certified = bool(not disagree and live["diff"].ok)
    control = anchor_rule_control(run, lambda r: (lambda w: (w["wallcross"], w["bounces"], "of the bounces"))(wallcross_events(r)),
                                  control_rules, statement="wall-crossing anchor failures among the bounces of "
                                                           "successful rollouts")
    fields = {}
    if certified and not count_ok:
        fields = dict(refuted=True, explanation=(
            f"{fz['wallcross']} frozen and {lw['wallcross']} live bounces are wall-crossing anchor failures "
            "(crossing test certified by the dense oracle on every live bounce): bounces are not free of anchoring "
            "failures here"),
            counterexample={"frozen per maze": {m: v.get("wallcross") for m, v in per_maze.items()},
                            "live events": lw["events"], "live count": lw["wallcross"]})
    return Evidence(
        passed=bool(certified and count_ok),
        measured={"stored values": stored, "frozen wall-crossing anchor failures among bounces": f"{fz['wallcross']}/{fz['n']}",
                  "live wall-crossing anchor failures among bounces": f"{lw['wallcross']}/{lw['bounces']}",
                  "bounce anchors across a wall (any distance)": fz["crossing_any"],
                  "per maze": per_maze, "live crossing test vs dense oracle": f"{n_seg - len(disagree)}/{n_seg} agree"},
        reference=0, tolerance={"atol": 0, "rtol": 0}, agrees=fz["wallcross"] == 0,
        tried=f"{fz['n']} frozen bounce events; {n_seg} live bounce segments re-checked",
        control=control,
        **({"counterexample": disagree[:3] or None} if not fields else {}), **fields)


def crossing_battery(geom: MazeGeometry, fn) -> list[dict]:
    """Known answers for a crossing test: chords between the centres of 4-adjacent free
    cells miss every wall; chords from a free cell's centre through a wall cell's centre to
    the cell beyond meet it. Returns the cases ``fn`` gets wrong."""
    H, W = geom.shape
    p, q, want = [], [], []
    for i, j in geom.free_cells().tolist():
        for di, dj in ((0, 1), (1, 0)):
            if geom.is_free_cell((i + di, j + dj)):
                p.append((i, j)); q.append((i + di, j + dj)); want.append(False)
            elif 0 <= i + 2 * di < H and 0 <= j + 2 * dj < W:
                p.append((i, j)); q.append((i + 2 * di, j + 2 * dj)); want.append(True)
    P, Q = geom.cell_center(np.array(p)), geom.cell_center(np.array(q))
    got = np.asarray(fn(P, Q), bool)
    return [dict(p=P[k].tolist(), q=Q[k].tolist(), expected=want[k]) for k in np.flatnonzero(got != np.array(want))]


def _dense_crossing_oracle(geom: MazeGeometry, p: np.ndarray, q: np.ndarray, step: float = 1e-3) -> np.ndarray:
    """Independent oracle: sample each segment every ``step`` and test the samples for
    membership in a (closed) wall cell by the cell index. Exact up to grazes < step."""
    out = np.zeros(len(p), dtype=bool)
    for i in range(len(p)):
        L = float(np.linalg.norm(q[i] - p[i]))
        t = np.linspace(0.0, 1.0, max(2, int(L / step) + 2))
        pts = p[i] + t[:, None] * (q[i] - p[i])
        c = geom.cell_of(pts)
        out[i] = bool(np.any(geom.maze_map[c[:, 0], c[:, 1]] == 1))
    return out


# =========================================================================== anchoring, progress, lem:advance
GRID_H = 0.05                # grid spacing of the ground-truth geodesic field (η̃-weighted units)
GRID_RTOL = 0.0277           # 16-neighbour grid metric: path lengths ≤ (1/cos 13.3°) × true


class ManifoldMetric:
    """Ground truth of ``def:planner``'s manifold side on one maze and carrier: the
    η̃_xy-weighted free plane (d_η restricted to xy, ``thm:t2``: M = M_xy), its geodesic
    d_M and R(s) = d_M(s, G) with G = the xy positions of the carrier's goal nodes.

    R comes from a 16-neighbour grid field (:func:`topogates.envs.walled.grid_geodesic`,
    spacing ``GRID_H``; R ≤ R_grid ≤ (1 + GRID_RTOL) R + 2h). Pair distances d_M(a, b) are
    exact: the weighted chord when it misses every wall, else the shortest path through
    the free wall corners (visibility graph; walls are axis-aligned squares)."""

    def __init__(self, geom: MazeGeometry, weights_xy, goal_xy, h: float = GRID_H):
        from scipy.sparse.csgraph import dijkstra
        from topogates.envs.walled import grid_geodesic
        self.geom = geom
        self.dom, self.tr = geom.domain(weights_xy)
        self.h = h
        _, _, _, self._lookup = grid_geodesic(self.dom, self.tr(np.atleast_2d(goal_xy)), h=h)
        eps = 1e-7
        cs = []
        for x0, y0, x1, y1 in self.dom.walls:
            cs += [(x0 - eps, y0 - eps), (x0 - eps, y1 + eps), (x1 + eps, y0 - eps), (x1 + eps, y1 + eps)]
        cs = np.unique(np.round(np.asarray(cs), 12), axis=0)
        inside = (cs[:, 0] > 0) & (cs[:, 0] < self.dom.width) & (cs[:, 1] > 0) & (cs[:, 1] < self.dom.height)
        cs = cs[inside]
        self.corners = cs[self.dom.free(cs)]
        n = len(self.corners)
        ii, jj = np.triu_indices(n, 1)
        vis = ~self.dom.crosses_wall(self.corners[ii], self.corners[jj])
        w = np.linalg.norm(self.corners[ii] - self.corners[jj], axis=1)
        import scipy.sparse as sp
        g = sp.coo_matrix((np.r_[w[vis], w[vis]], (np.r_[ii[vis], jj[vis]], np.r_[jj[vis], ii[vis]])), shape=(n, n))
        self.D = dijkstra(g.tocsr(), directed=False)

    def R(self, xy) -> np.ndarray:
        return self._lookup(self.tr(np.atleast_2d(xy)))

    def _visible(self, a, b):
        """Chords a → b (domain coordinates) that miss every wall."""
        return ~self.dom.crosses_wall(a, b)

    def dist(self, a_xy, b_xy) -> np.ndarray:
        """Exact d_M between env-xy point pairs (N, 2), (N, 2)."""
        a, b = self.tr(np.atleast_2d(a_xy)), self.tr(np.atleast_2d(b_xy))
        out = np.linalg.norm(a - b, axis=1)
        blocked = np.flatnonzero(self.geom.segment_crosses_wall(np.atleast_2d(a_xy), np.atleast_2d(b_xy)))
        C = self.corners
        for lo in range(0, blocked.size, 256):
            k = blocked[lo:lo + 256]
            m = len(C)
            A = np.linalg.norm(a[k, None, :] - C[None], axis=2)
            B = np.linalg.norm(b[k, None, :] - C[None], axis=2)
            va = self._visible(np.repeat(a[k], m, axis=0), np.tile(C, (len(k), 1))).reshape(len(k), m)
            vb = self._visible(np.repeat(b[k], m, axis=0), np.tile(C, (len(k), 1))).reshape(len(k), m)
            A = np.where(va, A, np.inf)
            B = np.where(vb, B, np.inf)
            via = np.min(self.D[None, :, :] + B[:, None, :], axis=2)       # (k, m): corner i → b
            out[k] = np.min(A + via, axis=1)
        return out


def advance_terms(carrier, geom: MazeGeometry, ep: dict, ell: float, metric: ManifoldMetric,
                  eps_t2: float) -> dict:
    """Each term of ``eq:advance`` per non-docking step t of one rollout:
    R(s_t), R(s_{t+1}), δ_t = d_M(s_{t+1}, w_t), κ_t = d_M(s_t, q(s_t)), the waypoint
    drop r(q) − r(w) (≥ ℓ by construction), π_t = ℓ − δ_t − κ_t − 2ε_T2, and the slack of
    R(s_{t+1}) ≤ R(s_t) − π_t allowed by the grid field's error (GRID_RTOL, 2h per R)."""
    w = ep["waypoint"]
    t = np.flatnonzero(w >= 0)
    q = ep["anchor"][t]
    xy = ep["states"][:, :2]
    R0, R1 = metric.R(xy[t]), metric.R(xy[t + 1])
    delta = metric.dist(xy[t + 1], carrier.xy[w[t]])
    kappa = metric.dist(xy[t], carrier.xy[q])
    drop = carrier.radial[q] - carrier.radial[w[t]]
    pi = ell - delta - kappa - 2 * eps_t2
    slack = GRID_RTOL * (R0 + R1) + 4 * metric.h * math.sqrt(2)
    lhs, rhs = R1, R0 - pi
    return dict(steps=int(t.size), drop_short=int(np.sum(drop < ell * (1 - 1e-12))),
                violations=int(np.sum(lhs > rhs + slack)), pi=pi, delta=delta, kappa=kappa,
                margin=(rhs - lhs))


def bridging_errors(carrier, metric: ManifoldMetric) -> np.ndarray:
    """The local graph–manifold bridging error e(u) = r_G(u) − R(x_u) at every carrier node
    (``def:planner``: ε_T2 = sup_u |e(u)|; the proof of ``lem:advance`` uses |e| only at the
    anchor u_t and the waypoint w_t)."""
    return np.asarray(carrier.radial, float) - metric.R(carrier.xy)


def parent_waypoints(carrier, anchors: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Control waypoint rule of ``T5.lem.advance``: the anchor's parent on the shortest-path
    tree (an r-drop of one edge, below ℓ), which breaks the T1 (c) step of the proof."""
    p = carrier.parent[anchors]
    return np.where(p >= 0, p, anchors)


def advance_local_terms(carrier, ep: dict, metric: ManifoldMetric, err: np.ndarray,
                        waypoint_rule: Callable | None = None) -> dict:
    """Per non-docking step t of one rollout, the quantities the proof of ``lem:advance``
    bridges through: R(s_t), R(s_{t+1}), δ_t = d_M(s_{t+1}, x_{w_t}), κ_t = d_M(s_t, x_{u_t}),
    the local bridging errors |e(u_t)|, |e(w_t)| (``err`` from :func:`bridging_errors`), the
    waypoint drop r(u_t) − r(w_t), and the grid field's slack (GRID_RTOL, 2h per R value).
    ``waypoint_rule(carrier, anchors, waypoints)`` substitutes the waypoints (the control);
    the recorded states stay."""
    w = ep["waypoint"]
    t = np.flatnonzero(w >= 0)
    q = ep["anchor"][t]
    wt = w[t] if waypoint_rule is None else np.asarray(waypoint_rule(carrier, q, w[t]))
    xy = ep["states"][:, :2]
    R0, R1 = metric.R(xy[t]), metric.R(xy[t + 1])
    return dict(R0=R0, R1=R1, delta=metric.dist(xy[t + 1], carrier.xy[wt]),
                kappa=metric.dist(xy[t], carrier.xy[q]), eps_u=np.abs(err[q]), eps_w=np.abs(err[wt]),
                drop=carrier.radial[q] - carrier.radial[wt],
                slack=GRID_RTOL * (R0 + R1) + 4 * metric.h * math.sqrt(2))


def advance_inequality(terms: dict, ell: float, eps_global: float | None = None) -> dict:
    """``eq:advance`` on arrays of steps: π_t = ℓ − δ_t − κ_t − |e(u_t)| − |e(w_t)| (the
    proof's local bridging errors) or, with ``eps_global``, the lemma's printed
    π_t = ℓ − δ_t − κ_t − 2ε_T2; a violation is R(s_{t+1}) > R(s_t) − π_t + slack.
    ``drop_short`` counts steps whose waypoint r-drop is below ℓ (the T1 (c) step)."""
    R0 = np.asarray(terms["R0"], float)
    bridge = (np.asarray(terms["eps_u"]) + np.asarray(terms["eps_w"]) if eps_global is None
              else np.full(R0.shape, 2.0 * float(eps_global)))
    pi = ell - np.asarray(terms["delta"]) - np.asarray(terms["kappa"]) - bridge
    margin = R0 - pi - np.asarray(terms["R1"], float)
    viol = margin < -np.asarray(terms["slack"], float)
    return dict(steps=int(R0.size), violations=int(viol.sum()),
                drop_short=int(np.sum(np.asarray(terms["drop"]) < ell * (1 - 1e-12))),
                min_margin=float(margin.min()) if margin.size else None,
                median_margin=_median(margin), median_pi=_median(pi), median_bridge=_median(bridge),
                share_pi_positive=float(np.mean(pi > 0)) if pi.size else None,
                worst=_worst_step(terms, pi, margin))


def _worst_step(terms: dict, pi: np.ndarray, margin: np.ndarray) -> dict | None:
    """The step closest to (or furthest into) violation: its terms, π_t and margin."""
    if not margin.size:
        return None
    i = int(np.argmin(margin + np.asarray(terms["slack"], float)))
    return {**{n: float(np.asarray(v)[i]) for n, v in terms.items()}, "pi": float(pi[i]),
            "margin": float(margin[i]), "index": i}


def _cat_terms(rows: list[dict]) -> dict:
    return {n: np.concatenate([r[n] for r in rows]) for n in rows[0]} if rows else {}


def local_advance(run: Run, *, cond: str = PRIMARY, control: Callable = parent_waypoints) -> dict:
    """Per task of ``run`` (condition ``cond``): ``eq:advance`` with the local bridging errors
    on the recorded steps, and the control — the same check with each step's waypoint
    replaced by ``control`` — with local and with global (sup) bridging errors."""
    out = {}
    for maze, task in run.exp.cells():
        c = run.carriers[(maze, task, cond)]
        metric = ManifoldMetric(MazeGeometry.of(maze), c.weights[:2], c.xy[c.goal_nodes])
        err = bridging_errors(c, metric)
        ell = run.planners[(maze, task, cond)].config.lookahead
        eps = run.episodes[(maze, task, cond)]
        real = _cat_terms([advance_local_terms(c, ep, metric, err) for ep in eps])
        ctl = _cat_terms([advance_local_terms(c, ep, metric, err, control) for ep in eps])
        if not real:
            continue
        sup = float(np.max(np.abs(err)))
        out[_tkey(cond, maze, task)] = dict(
            ell=ell, eps_t2=sup, median_eps_u=_median(real["eps_u"]), median_eps_w=_median(real["eps_w"]),
            local=advance_inequality(real, ell), global_=advance_inequality(real, ell, sup),
            control_local=advance_inequality(ctl, ell), control_global=advance_inequality(ctl, ell, sup))
    return out


def anchoring_values(run: Run, *, cond: str = PRIMARY, with_advance: bool = True) -> dict:
    """The ``anchoring`` registry values: per planning step the anchoring-failure event
    of ``def:anchorfail`` (near-wall band ω and the segment s_t → x_{q(s_t)} across a wall
    cell), per task and pooled with CP95 bounds; forward-step r-drops; ``eq:advance``
    terms per step (position condition)."""
    exp = run.exp
    cells, episodes, advance = {}, {}, {}
    for maze, task in exp.cells():
        geom = MazeGeometry.of(maze)
        k = _tkey(cond, maze, task)
        c = run.carriers[(maze, task, cond)]
        eps = run.episodes[(maze, task, cond)]
        table = {n: [] for n in ("seed", "episode", "success", "steps", "near_wall", "crossing", "failures",
                                 "fwd_drop_median")}
        for ep in eps:
            T = len(ep["waypoint"])
            xy = ep["states"][:T, :2]
            near = geom.distance_to_wall(xy) < UNITS.omega
            cross = geom.segment_crosses_wall(xy, c.xy[ep["anchor"][:T]])
            d = increments(c.radial, ep["anchor"])
            fwd = -d[d < 0]
            for n, v in (("seed", ep["seed"]), ("episode", ep["episode"]), ("success", int(ep["success"])),
                         ("steps", T), ("near_wall", int(near.sum())), ("crossing", int(cross.sum())),
                         ("failures", int(np.sum(near & cross))),
                         ("fwd_drop_median", float(np.median(fwd)) if fwd.size else 0.0)):
                table[n].append(v)
        episodes[k] = table
        cells[k] = anchor_summary(table)
        if with_advance:
            gxy = c.xy[c.goal_nodes]
            metric = ManifoldMetric(geom, c.weights[:2], gxy)
            eps_t2 = float(np.max(np.abs(c.radial - metric.R(c.xy))))
            rows = [advance_terms(c, geom, ep, run.planners[(maze, task, cond)].config.lookahead, metric, eps_t2)
                    for ep in eps]
            cat = lambda n: np.concatenate([r[n] for r in rows]) if rows else np.zeros(0)
            pi, margin = cat("pi"), cat("margin")
            advance[k] = dict(steps=int(sum(r["steps"] for r in rows)), eps_t2=eps_t2,
                              drop_short=int(sum(r["drop_short"] for r in rows)),
                              violations=int(sum(r["violations"] for r in rows)),
                              ell=run.planners[(maze, task, cond)].config.lookahead,
                              median_delta=_median(cat("delta")), median_kappa=_median(cat("kappa")),
                              median_pi=_median(pi), share_pi_positive=float(np.mean(pi > 0)) if pi.size else None,
                              min_margin=float(margin.min()) if margin.size else None)
    pooled = anchor_summary({n: sum((t[n] for t in episodes.values()), []) for n in next(iter(episodes.values()))})
    per_maze = {m: anchor_summary({n: sum((episodes[_tkey(cond, m, t)][n] for t in exp.tasks), [])
                                   for n in next(iter(episodes.values()))}) for m in exp.mazes}
    return dict(omega=UNITS.omega, condition=cond, cells=cells, mazes=per_maze, pooled=pooled,
                episodes=episodes, advance=advance)


def anchor_summary(table: dict, cp=cp_upper) -> dict:
    n = int(np.sum(table["steps"]))
    f = int(np.sum(table["failures"]))
    near = int(np.sum(table["near_wall"]))
    return dict(steps=n, near_wall=near, near_wall_share=near / n if n else None,
                crossing=int(np.sum(table["crossing"])), failures=f,
                failures_given_near=f"{f}/{near}", cp95=cp(f, n) if n else None)


ANCHOR_TOLERANCES = {"tasks.*.steps": {"rtol": 0.05}, "tasks.*.near_wall": {"rtol": 0.1, "atol": 5},
                     "tasks.*.near_wall_share": {"atol": 0.02}, "tasks.*.crossing": {"atol": 2},
                     "tasks.*.failures": {"atol": 2}, "tasks.*.cp95": {"rtol": 0.2},
                     "tasks.*.failures_given_near": {"atol": 0}}


@registry_writer("anchoring", description="anchoring failures (def:anchorfail), forward drops and eq:advance terms on PointMaze")
def write_anchoring(ctx):
    run = load_run(ctx, _full(ctx), allow_compute=True)
    return _payload(anchoring_values(run), run, ANCHOR_TOLERANCES)


@registry_writer("ogbench_anchoring", description="anchoring failures, forward drops and eq:advance terms on OGBench PointMaze (the paper's environment)")
@requires("ogbench")
def write_ogbench_anchoring(ctx):
    """``anchoring`` on OGBench's PointMaze (``FULL_OGBENCH``)."""
    return write_anchoring(with_backend(ctx, "ogbench"))


PAPER_ANCHOR = dict(failures=0, steps=48029, near_wall_share=0.239, near_wall=11494, cp95=6.2e-5)


@claim("T5.p_anchor", kind="E/A", paper="def:anchorfail, rem:t5-numeric",
       statement="anchoring-failure count over all planning steps and its Clopper–Pearson 95% bound (paper 0/48029 → 6.2e-5)",
       code=("topogates.envs.pointmaze.MazeGeometry.segment_crosses_wall",
             "topogates.envs.pointmaze.MazeGeometry.distance_to_wall", "theorems.stats.cp_upper"),
       registry="anchoring", reference={"failures": 0, "cp95": 6.2e-5},
       tolerance={"failures": {"atol": 0, "rtol": 0}, "cp95": printed_tolerance("6.2e-5")},
       tolerance_reason="a count; the bound to half a unit in its last printed digit",
       node="rem:t5-numeric")
@on_backends
def p_anchor(ctx, *, experiment=None, cp=cp_upper, crosses=None, wall_distance=None,
             control_rules=BLINDED_ANCHORS):
    """E: count E_t = {s_t within ω = 0.25 of a wall and q(s_t) across a wall} over every
    planning step, CP95 upper bound. Certificates: the crossing test agrees with the
    dense-sampling oracle on every live near-wall step, the wall distance with a brute-force
    distance over all wall cells, and the CP bound with the closed form 1 − 0.05^{1/n} at a
    zero count. A: the paper's own numbers — CP95(0, 48029) and 11494/48029.

    Statement judged (fixed before the run): no anchoring failure — the count is 0 on the
    frozen full set and on the live rollouts (the paper's 0/48029); a certified nonzero
    count is REFUTED, pinned by its episodes. Control (:func:`anchor_rule_control`): the
    same count with the live states re-anchored in a d_η blind to one xy axis, where
    anchors across walls occur."""
    stored_fail, stored = _stored_or_fail(ctx, "anchoring")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen = read_registry(_reg(ctx, "anchoring"), registry_dir=ctx.registry_dir)
    live_exp = experiment or _live(ctx)
    bad = _check_subset(live_exp, _frozen_exp(frozen))
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    run = live_run(ctx, live_exp)
    problems, n_checked = [], 0
    for (maze, task, cond), eps in run.episodes.items():
        if cond != PRIMARY:
            continue
        geom = MazeGeometry.of(maze)
        c = run.carriers[(maze, task, cond)]
        xfn = crosses or geom.segment_crosses_wall
        dfn = wall_distance or geom.distance_to_wall
        w = geom.walls
        for ep in eps:
            T = len(ep["waypoint"])
            xy = ep["states"][:T, :2]
            d_ours = np.asarray(dfn(xy), float)
            dx = np.maximum(np.maximum(w[None, :, 0] - xy[:, None, 0], 0), xy[:, None, 0] - w[None, :, 2])
            dy = np.maximum(np.maximum(w[None, :, 1] - xy[:, None, 1], 0), xy[:, None, 1] - w[None, :, 3])
            d_brute = np.sqrt(dx * dx + dy * dy).min(axis=1)
            near = d_brute < UNITS.omega
            ours = np.asarray(xfn(xy[near], c.xy[ep["anchor"][:T]][near]), bool)
            oracle = _dense_crossing_oracle(geom, xy[near], c.xy[ep["anchor"][:T]][near])
            n_checked += int(near.sum())
            if np.any(np.abs(d_ours - d_brute) > 1e-9) or np.any(ours != oracle):
                problems.append(dict(cell=_tkey(cond, maze, task), episode=ep["episode"],
                                     distance_mismatch=int(np.sum(np.abs(d_ours - d_brute) > 1e-9)),
                                     crossing_mismatch=int(np.sum(ours != oracle))))
    for maze in {k[0] for k in run.episodes}:
        geom = MazeGeometry.of(maze)
        wrong = crossing_battery(geom, crosses or geom.segment_crosses_wall)
        if wrong:
            problems.append(dict(maze=maze, battery_failures=len(wrong), first=wrong[0]))
    live = anchoring_values(run, with_advance=False)
    keys = live_exp.episode_keys()
    exp_doc = {k: anchor_summary(_select(frozen.values["episodes"][k], keys), cp) for k in live["episodes"]}
    act_doc = {k: anchor_summary(v, cp) for k, v in live["episodes"].items()}
    diff = compare({"tasks": exp_doc}, {"tasks": act_doc}, frozen.tolerances)
    pooled = frozen.values["pooled"]
    cp_ok = all(abs(cp(0, n) - (1 - 0.05 ** (1 / n))) <= 1e-9 * (1 - 0.05 ** (1 / n)) for n in (10, 48029, 10 ** 6))
    paper_cp = cp(0, PAPER_ANCHOR["steps"])
    arith = dict(cp95_recomputed=paper_cp, near_share_recomputed=PAPER_ANCHOR["near_wall"] / PAPER_ANCHOR["steps"])
    arith_ok = within(paper_cp, 6.2e-5, printed_tolerance("6.2e-5")) and \
        within(arith["near_share_recomputed"], 0.239, printed_tolerance("0.239"))
    ours = {"failures": pooled["failures"], "cp95": pooled["cp95"]}
    tol = {"failures": {"atol": 0, "rtol": 0}, "cp95": printed_tolerance("6.2e-5")}
    live_pool = live["pooled"]
    live_fail = int(live_pool["failures"])
    count_ok = bool(pooled["failures"] == 0 and live_fail == 0)
    certified = bool(not problems and diff.ok and cp_ok)
    control = anchor_rule_control(
        run, lambda r: (lambda v: (v["failures"], v["steps"], f"near-wall {v['near_wall']}"))(
            anchoring_values(r, with_advance=False)["pooled"]),
        control_rules, statement="anchoring failures E_t over every planning step")
    fields = {"counterexample": problems[:3] or None}
    if certified and not count_ok:
        fields = dict(refuted=True, counterexample={
            "frozen per maze": {m: f"{v['failures']}/{v['steps']}" for m, v in frozen.values["mazes"].items()},
            "live episodes with failures": [dict(cell=k, seed=t["seed"][i], episode=t["episode"][i], failures=f)
                                            for k, t in live["episodes"].items()
                                            for i, f in enumerate(t["failures"]) if f][:5]})
    return Evidence(
        passed=bool(certified and count_ok),
        control=control,
        measured={"stored values": stored, "frozen (position)": f"{pooled['failures']}/{pooled['steps']} steps, CP95 {pooled['cp95']:.3g}",
                  "near-wall share (ω=0.25)": round(pooled["near_wall_share"], 4),
                  "failures | near-wall": pooled["failures_given_near"],
                  "per maze": {m: f"{v['failures']}/{v['steps']}" for m, v in frozen.values["mazes"].items()},
                  "paper arithmetic": {"CP95(0, 48029)": f"{paper_cp:.4g}", "11494/48029": round(arith["near_share_recomputed"], 4),
                                       "agrees with printed": arith_ok},
                  "live failures": f"{live_fail}/{live_pool['steps']}",
                  "live certificates": f"{n_checked} near-wall steps: crossing = dense oracle, distance = brute force"
                                       + ("" if not problems else f"; {len(problems)} mismatching rollouts"),
                  "live vs frozen": diff.summary().split("\n")[0]},
        reference={"failures": 0, "cp95": 6.2e-5}, tolerance=tol,
        agrees=bool(ours["failures"] == 0 and within(pooled["cp95"], 6.2e-5, tol["cp95"])),
        tried=f"{pooled['steps']} frozen planning steps; {n_checked} live near-wall steps re-checked",
        **fields,
        explanation=("Paper arithmetic reproduces (CP95 for 0/48029 = 6.24e-5); our bound differs because the step count differs."
                     + ("" if count_ok else f" Anchoring failures observed: {pooled['failures']} frozen, {live_fail} live.")),
        details={"cells": frozen.values["cells"], "diff": diff.to_json()})


PAPER_NET = 0.103


def net_progress_test(tables: dict, cond: str = PRIMARY) -> dict:
    """The decision rule of T5.net_progress on per-episode tables: the median over the
    successful ``cond`` rollouts of the net rate (r(q(s_0)) − r(q(s_T))) / T is > 0, pooled
    and on every maze."""
    rows = {k: t for k, t in tables.items() if k.startswith(cond + "/")}
    pick = lambda ks: _median([r for k in ks for r, ok in zip(rows[k]["net_rate"], rows[k]["success"]) if ok])
    mazes = sorted({k.split("/")[1] for k in rows}, key=lambda m: MAZE_ORDER.index(m) if m in MAZE_ORDER else 99)
    per_maze = {m: pick([k for k in rows if k.split("/")[1] == m]) for m in mazes}
    allm = pick(list(rows))
    return dict(all=allm, per_maze=per_maze,
                passed=bool(allm is not None and allm > 0 and all(v is not None and v > 0 for v in per_maze.values())))


def start_radial(carrier, eps: list) -> np.ndarray:
    """Control potential of T5.net_progress (a reversed radial coordinate): the radial
    coordinate of the wrong goal set — graph distance to the rollouts' initial anchors, by
    the same multi-source Dijkstra as r (``def:radial``). Rollouts that move from the
    start to the goal climb it."""
    from topogates.carrier import radial_coordinate
    starts = np.unique([int(ep["anchor"][0]) for ep in eps])
    r, _ = radial_coordinate(carrier.graph, starts, allow_disconnected=True)
    return r


def net_progress_control(run: Run, potential=start_radial, *, increments=increments) -> dict:
    """The control of T5.net_progress: :func:`net_progress_test` on the live successful
    position rollouts read in ``potential(carrier, eps)`` instead of r (default: the
    distance to the rollouts' start anchors); discriminates when the test fails there."""
    tabs = {}
    for m, t in run.exp.cells():
        key = (m, t, PRIMARY)
        if key not in run.episodes:
            continue
        pot = potential(run.carriers[key], run.episodes[key])
        tabs[_tkey(PRIMARY, m, t)] = _episode_table(run, PRIMARY, m, t, radial=pot, increments=increments)
    out = net_progress_test(tabs)
    r6 = lambda x: None if x is None else round(x, 6)
    return dict(
        what=(f"the same test (median net r-progress per step of the successful rollouts > 0, pooled and per maze) on "
              f"the live successful position rollouts read in {getattr(potential, '__name__', potential)}: the graph "
              "distance to the rollouts' own start anchors (the radial coordinate of the wrong goal set, same "
              "Dijkstra), which rollouts from start to goal climb, so net progress must be negative. Note: on "
              "successful rollouts the sign in r itself follows from reaching the goal (r(q(s_T)) ≈ 0 < r(q(s_0))); "
              "the control shows the check reads the sign of progress toward its goal, not more"),
        result={"check": "passes" if out["passed"] else "fails", "median net rate": r6(out["all"]),
                "per maze": {m: r6(v) for m, v in out["per_maze"].items()}},
        discriminates=not out["passed"])


@claim("T5.net_progress", kind="E", paper="rem:t5-numeric (units and operating-point verification)",
       statement="median net radial progress per control step > 0 on successful rollouts (paper 0.103)",
       code=("topogates.planner.increments",), registry="pointmaze_success",
       reference=PAPER_NET, tolerance=printed_tolerance("0.103"),
       tolerance_reason="printed digits; ours converted to OGBench progress units (÷ scale = ×4); the paper's 12 rollouts are AntMaze",
       node="rem:t5-numeric")
@on_backends
def net_progress(ctx, *, experiment=None, increments=increments, control_potential=start_radial):
    """Statement: the median over successful rollouts of (r(q(s_0)) − r(q(s_T))) / T is > 0
    (frozen full set, every maze, and live; :func:`net_progress_test`); live readings
    reproduce the frozen ones. Control (:func:`net_progress_control`): the same test in
    the distance to the start, where it must fail."""
    stored_fail, stored = _stored_or_fail(ctx, "pointmaze_success")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen = read_registry(_reg(ctx, "pointmaze_success"), registry_dir=ctx.registry_dir)
    live_exp = experiment or _live(ctx)
    bad = _check_subset(live_exp, _frozen_exp(frozen))
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    run = live_run(ctx, live_exp)
    tables = {_tkey(c, m, t): _episode_table(run, c, m, t, increments=increments)
              for c in run.exp.conditions for m, t in run.exp.cells()}
    summ = lambda t, k: {"net_rate_success": task_summary(t, live_exp.seeds, 1)["net_rate_success"]}
    diff, _ = _live_vs_frozen(frozen, tables, summ, live_exp)
    fe = frozen.values["episodes"]
    ftest = net_progress_test(fe)
    per_maze = {m: ftest["per_maze"].get(m) for m in _frozen_exp(frozen).mazes}
    allm = ftest["all"]
    ltest = net_progress_test(tables)
    live_m = ltest["all"]
    ours_ogb = allm / UNITS.scale if allm is not None else None
    passed = bool(diff.ok and ftest["passed"] and all(v is not None and v > 0 for v in per_maze.values())
                  and ltest["passed"])
    return Evidence(
        passed=passed,
        measured={"stored values": stored, "frozen median (position, successful), our units": allm,
                  "in OGBench progress units (×4)": ours_ogb, "per maze": per_maze, "live median": live_m,
                  "state condition (all rollouts)": net_progress_test(fe, "state")["all"] if any(k.startswith("state/") for k in fe) else None,
                  "live vs frozen": diff.summary().split("\n")[0]},
        reference=PAPER_NET, tolerance=printed_tolerance("0.103"),
        agrees=within(ours_ogb, PAPER_NET, printed_tolerance("0.103")) if ours_ogb is not None else None,
        tried=f"{sum(sum(t['success']) for k, t in fe.items() if k.startswith(PRIMARY))} frozen successful rollouts",
        control=net_progress_control(run, control_potential, increments=increments))


@claim("T5.lem.advance", kind="E", paper="lem:advance (eq:advance), def:planner",
       statement="one-step progress R(s_{t+1}) ≤ R(s_t) − (ℓ − δ_t − κ(s_t) − |r_G−R|(u_t) − |r_G−R|(w_t)) on live rollouts (the proof's local bridging errors; ≤ 2ε_T2)",
       code=("topogates.planner.lookahead_waypoints", "topogates.envs.walled.grid_geodesic"),
       registry="anchoring", depends=("T1.c.characteristic", "T2.label"),
       node="lem:advance", proof_uses=("thm:t1-app", "cor:label"))
@on_backends
def lem_advance(ctx, *, experiment=None, waypoints=lookahead_waypoints, control=parent_waypoints):
    """Each term of eq:advance on every non-docking step of the live rollouts (position
    condition): R and d_M are ground truth (:class:`ManifoldMetric`, exact pair geodesics,
    grid field for R with its error bound as slack). The bridging steps of the proof are
    taken where the proof takes them: |r_G − R| at the anchor u_t and at the waypoint w_t
    (:func:`advance_inequality`); the printed 2ε_T2 = 2 sup_u |r_G − R| only weakens this
    (|e(u_t)| + |e(w_t)| ≤ 2ε_T2), and with ε_T2 = 0.72–4.44 against ℓ = 0.5 it cannot fail.

    Verdict rule (fixed before the run):
    FAIL if, on a live step, the waypoint's r-drop is below ℓ (the T1 (c) step) or the
    local inequality is violated beyond the grid slack; or the frozen registry's
    global-ε counts (a necessary condition: local holds ⇒ global holds) show a violation
    or short drop; or the live ε_T2 differs from the frozen one; or no step was checked.
    Control: the same local check on the same recorded steps with each waypoint replaced
    by ``control`` (default: the anchor's tree parent, an r-drop of one edge < ℓ: the
    lemma's premise broken); it discriminates when it finds ≥ 1 violation. PASS when
    nothing fails and the control discriminates, else INCONCLUSIVE (cannot_discriminate).
    The frozen registry stores global-ε aggregates only, so the local check runs on the
    live steps."""
    stored_fail, stored = _stored_or_fail(ctx, "anchoring")   # stored values re-derived
    if stored_fail is not None:
        return stored_fail
    frozen = read_registry(_reg(ctx, "anchoring"), registry_dir=ctx.registry_dir)
    live_exp = experiment or _live(ctx)
    bad = _check_subset(live_exp, _frozen_exp(frozen))
    if bad:
        return Evidence(passed=False, measured=f"live experiment not a subset of the frozen one: {bad}", tried="nothing")
    run = live_run(ctx, live_exp, waypoints=waypoints)
    live = anchoring_values(run)
    fa = frozen.values["advance"]
    la = live["advance"]
    loc = local_advance(run, control=control)
    bad_local = {k: dict(violations=v["local"]["violations"], drop_short=v["local"]["drop_short"],
                         worst=v["local"]["worst"])
                 for k, v in loc.items() if v["local"]["violations"] or v["local"]["drop_short"]}
    bad_live = {k: (v["violations"], v["drop_short"]) for k, v in la.items() if v["violations"] or v["drop_short"]}
    bad_frozen = {k: (v["violations"], v["drop_short"]) for k, v in fa.items() if v["violations"] or v["drop_short"]}
    eps_diff = {k: (fa[k]["eps_t2"], v["eps_t2"]) for k, v in la.items()
                if k in fa and not within(v["eps_t2"], fa[k]["eps_t2"], {"atol": 1e-9, "rtol": 1e-6})}
    n_live = sum(v["local"]["steps"] for v in loc.values())
    n_frozen = sum(v["steps"] for v in fa.values())
    ctl_loc = sum(v["control_local"]["violations"] for v in loc.values())
    ctl_glob = sum(v["control_global"]["violations"] for v in loc.values())
    control_ev = dict(
        what=(f"the same local check on the same {n_live} live steps with each waypoint replaced by "
              f"{getattr(control, '__name__', control)} (r-drop below ℓ: the T1 (c) step of the proof broken)"),
        result={"violations (local errors)": ctl_loc, "violations (global 2ε_T2, as printed)": ctl_glob,
                "per task (local)": {k: v["control_local"]["violations"] for k, v in loc.items()},
                "steps": n_live},
        discriminates=bool(ctl_loc > 0))
    failed = bool(bad_local or bad_live or bad_frozen or eps_diff or n_live == 0)
    r3 = lambda x: None if x is None else round(x, 3)
    measured = {
        "stored values": stored,
        "live steps, local check": n_live,
        "violations / short drops, local (live)": {k: (v["violations"], v["drop_short"]) for k, v in bad_local.items()} or 0,
        "min margin R(s_t) − π_t − R(s_{t+1}), local (live)": {k: r3(v["local"]["min_margin"]) for k, v in loc.items()},
        "median |e(u_t)|, |e(w_t)| vs ε_T2 (live)": {k: (r3(v["median_eps_u"]), r3(v["median_eps_w"]), r3(v["eps_t2"]))
                                                    for k, v in loc.items()},
        "min margin with global 2ε_T2 (live)": {k: r3(v["global_"]["min_margin"]) for k, v in loc.items()},
        "frozen global-ε check (necessary condition)": {"steps": n_frozen, "violations / short drops": bad_frozen or 0},
        "ε_T2 (frozen)": {k: round(v["eps_t2"], 3) for k, v in fa.items()},
        "control": f"{ctl_loc} local violations (global 2ε_T2: {ctl_glob})",
    }
    if eps_diff:
        measured["ε_T2 live vs frozen"] = eps_diff
    common = dict(
        measured=measured,
        tried=f"{n_live} live non-docking steps (local check) and {n_frozen} frozen steps (global-ε counts)",
        control=control_ev,
        details={"local": loc, "frozen": fa, "live_global": la})
    if failed:
        return Evidence(passed=False, counterexample=(bad_local or bad_live or bad_frozen or eps_diff
                                                      or "no live step checked"), **common)
    expl = ("eq:advance holds on every live step with the proof's local bridging errors |r_G − R| at u_t and "
            "w_t; ℓ is re-planned every control step, so δ_t ≈ ℓ and π_t < 0 on most steps: the lemma holds "
            "but certifies no progress per control step (the progress budget of thm:t5 is carried by the "
            "path-level sums). With the printed global 2ε_T2 the same check could not fail "
            f"(control: {ctl_glob} violations).")
    if not control_ev["discriminates"]:
        return Evidence(passed=True, explanation=expl, inconclusive=dict(
            category="cannot_discriminate",
            reason=(f"the control ({control_ev['what']}) found no violation, so the check could not have "
                    "failed here")), **common)
    return Evidence(passed=True, explanation=expl, **common)


# =========================================================================== stored values re-derived
#: re-derivations recompute from the same stored integers / the same cached carriers:
#: float summation order only (the registries' own tolerances are for live-vs-frozen
#: episode subsets, e.g. SR ± 10, far too loose for arithmetic on identical records)
REDERIVE_TOL = {"**": {"atol": 1e-12, "rtol": 1e-9}}


def _carrier_audit_fields(stored: dict) -> dict:
    """The carrier-audit fields derived from its stored counts (CP95 bounds, ε_plan)."""
    return dict(stored, cp95_crossing=cp_upper(int(stored["wall_crossing_edges"]), int(stored["edges"])),
                cp95_deleted=cp_upper(int(stored["deleted"]), int(stored["candidates"])),
                eps_plan=float(int(stored["wall_crossing_tree_edges"]) > 0))


def _position_carriers(ctx, doc):
    """(D⁺ by (maze, task), carriers by (maze, task), data hashes) of the frozen experiment's
    position condition, through the data cache shared with ``theorems.t3_gates`` (same D⁺
    and carrier keys; mode "all" builds what is missing). None in quick mode."""
    if ctx.quick:
        return None
    pexp = dataclasses.replace(_frozen_exp(doc), conditions=(PRIMARY,))
    key = (str(ctx.cache_dir), config_hash(pexp.key()))
    if key not in _CARRIER_MEMO:          # the three T5 registries share one experiment
        dplus, sha = load_dplus(ctx, pexp, allow_compute=True)
        cars = build_carriers(dplus, pexp, ctx, sha)
        _CARRIER_MEMO.clear()
        _CARRIER_MEMO[key] = (dplus, {(m, t): c for (m, t, _), c in cars.items()}, sha)
    return _CARRIER_MEMO[key]


_CARRIER_MEMO: dict = {}


def rederive_success(doc, data=None) -> tuple[dict, dict | None]:
    """``pointmaze_success`` re-derived: every per-task summary, the eq:t5 decomposition,
    the maze and overall pools from the stored per-episode records; the carrier audits'
    CP95 bounds and ε_plan from their stored counts; with ``data`` (mode "all": the
    position D⁺ and carriers) also the position carriers' audits and the D⁺ summaries
    themselves. Returns (fresh values, fresh D⁺ hashes or None)."""
    fv, exp = doc.values, _frozen_exp(doc)
    carriers = {k: _carrier_audit_fields(v) for k, v in fv["carriers"].items()}
    out_data = dict(fv["data"])
    if data is not None:
        dplus, cars, _ = data
        for (maze, task), c in cars.items():
            carriers[_tkey(PRIMARY, maze, task)] = carrier_audit(c, MazeGeometry.of(maze))
        out_data.update({f"{m}/{t}": dplus_summary(d) for (m, t), d in dplus.items()})
    tasks, decomp = {}, {}
    for k, table in fv["episodes"].items():
        tasks[k] = task_summary(table, exp.seeds, exp.steps(k.split("/")[1]))
        decomp[k] = decomposition(tasks[k], carriers[k])
    conds = sorted({k.split("/")[0] for k in tasks}, key=COND_ORDER.index)
    mazes = {f"{c}/{m}": _pool([tasks[_tkey(c, m, t)] for t in exp.tasks], exp.seeds)
             for c in conds for m in exp.mazes}
    overall = {c: _pool([tasks[_tkey(c, m, t)] for m, t in exp.cells()], exp.seeds) for c in conds}
    fresh = dict(units=UNITS.as_dict(), alpha=ALPHA, data=out_data, carriers=carriers,
                 tasks=tasks, decomposition=decomp, mazes=mazes, overall=overall)
    return fresh, (None if data is None else {f"dplus/{k}": v for k, v in data[2].items()})


def rederive_closure(doc, data=None) -> tuple[dict, dict | None]:
    """``delta_closure`` re-derived: each task's closure readings from its stored
    per-episode counts and priors, the maze and overall pools from those; with ``data``
    also the priors (Voronoi and kNN-edge magnitude priors, pair and edge counts)
    recomputed on the position carriers. The rival predictions and the skewness need the
    rollouts' increments and are taken as stored."""
    fv, exp = doc.values, _frozen_exp(doc)
    cars = {} if data is None else data[1]
    cells = {}
    for k, cell in fv["cells"].items():
        _, maze, task = k.split("/")
        c = cars.get((maze, int(task)))
        pri = dict(prior_voronoi=cell["prior_voronoi"], prior_knn=cell["prior_knn"],
                   voronoi_pairs=cell["voronoi_pairs"], graph_edges=cell["graph_edges"])
        if c is not None:
            pairs = voronoi_pairs(c.xy)
            u, v, _ = c.edges()
            pri = dict(prior_voronoi=magnitude_prior(c.radial, pairs, TOL),
                       prior_knn=magnitude_prior(c.radial, np.column_stack([u, v]), TOL),
                       voronoi_pairs=int(len(pairs)), graph_edges=int(u.size))
        cells[k] = dict(**pri, skewness=cell["skewness"],
                        **closure_summary(fv["episodes"][k], pri["prior_voronoi"], pri["prior_knn"]),
                        rivals=cell["rivals"])
    cond = fv["condition"]
    pooled = {m: pool_closure([cells[_tkey(cond, m, t)] for t in exp.tasks]) for m in exp.mazes}
    pooled["all"] = pool_closure(list(cells.values()))
    return (dict(tol=TOL, condition=cond, cells=cells, pooled=pooled),
            None if data is None else {f"dplus/{k}": v for k, v in data[2].items()})


def rederive_anchoring(doc, data=None) -> tuple[dict, dict | None]:
    """``anchoring`` re-derived: per-task, per-maze and pooled failure counts, near-wall
    shares and CP95 bounds from the stored per-episode records; with ``data`` also each
    task's ε_T2 = sup |r_G − R| on its position carrier (the ground-truth field of
    :class:`ManifoldMetric`). The other eq:advance terms need the rollouts (as stored)."""
    fv, exp = doc.values, _frozen_exp(doc)
    cond, eps = fv["condition"], fv["episodes"]
    names = next(iter(eps.values())).keys()
    cells = {k: anchor_summary(t) for k, t in eps.items()}
    pooled = anchor_summary({n: sum((t[n] for t in eps.values()), []) for n in names})
    mazes = {m: anchor_summary({n: sum((eps[_tkey(cond, m, t)][n] for t in exp.tasks), []) for n in names})
             for m in exp.mazes}
    advance = {k: dict(a) for k, a in fv["advance"].items()}
    if data is not None:
        for (maze, task), c in data[1].items():
            k = _tkey(cond, maze, task)
            if k in advance:
                metric = ManifoldMetric(MazeGeometry.of(maze), c.weights[:2], c.xy[c.goal_nodes])
                advance[k]["eps_t2"] = float(np.max(np.abs(c.radial - metric.R(c.xy))))
    return (dict(omega=UNITS.omega, condition=cond, cells=cells, mazes=mazes, pooled=pooled, advance=advance),
            None if data is None else {f"dplus/{k}": v for k, v in data[2].items()})


_REDERIVE = {"pointmaze_success": rederive_success, "delta_closure": rederive_closure,
             "anchoring": rederive_anchoring}
_STORED_MEMO: dict = {}


def stored_values_check(ctx, name: str):
    """(Diff, how) of registry ``name`` (pointmaze_success, delta_closure, anchoring): its
    derived values recomputed from its stored per-episode records (every mode) and, in mode
    "all", its carrier-derived values from the position carriers of every task (cached D⁺,
    shared with T3) with the D⁺ content hashes against the frozen provenance. Memoised per
    registry file. The per-episode records themselves are checked by the claims' live
    rollouts (the LIVE episodes); the others would need the full rollouts."""
    from theorems.rederive import as_registry_json, compare_values, merge, provenance_diff
    doc = read_registry(_reg(ctx, name), registry_dir=ctx.registry_dir)
    key = (_reg(ctx, name), str(ctx.registry_dir), str(ctx.cache_dir), ctx.quick, doc.sha256)
    if key not in _STORED_MEMO:
        data = _position_carriers(ctx, doc)
        fresh, hashes = _REDERIVE[name](doc, data)
        diff = compare_values(doc.values, as_registry_json(fresh, doc.path), REDERIVE_TOL)
        if hashes is not None:
            diff = merge(diff, provenance_diff(doc, "data_sha256", hashes))
        how = ("aggregates re-derived from the stored per-episode records" +
               ("; carrier-derived values recomputed on the position carriers of every task"
                if data is not None else
                "; quick mode: carrier-derived values read from the frozen registry"))
        _STORED_MEMO[key] = (diff, how)
    return _STORED_MEMO[key]


def _stored_or_fail(ctx, name):
    """(None, stamp text) when registry ``name``'s stored values re-derive, else
    (FAIL Evidence, None)."""
    from theorems.rederive import mismatch_evidence, stamp
    diff, how = stored_values_check(ctx, name)
    if not diff.ok:
        return mismatch_evidence(diff, registry=_reg(ctx, name), how=how), None
    return None, stamp(diff, how=how) + "; per-episode records outside the live episodes are read as stored"


# =========================================================================== lem:martingale
def azuma_frequency(rng: np.random.Generator, H: int, B: float, alpha: float, family: str,
                    reps: int = 4000, declared_B: float | None = None) -> dict:
    """Simulate ``reps`` paths of H steps of δ_t with predictable conditional mean δ̄_t
    (adapted to the past) and check Σδ_t ≤ Σδ̄_t + B√(2H log 1/α) (``eq:azuma``).

    Families (|Y_t| = |δ_t − δ̄_t| ≤ B in all but ``gaussian_unbounded``):
    ``bernoulli_adaptive`` δ_t ∈ {0, B} with P(δ_t = B) = δ̄_t/B depending on the past;
    ``uniform_adaptive`` δ_t = δ̄_t + U(−a, a), a = min(δ̄_t, B − δ̄_t);
    ``rademacher`` Y_t = ±B; ``gaussian_unbounded`` Y_t ~ N(0, (3B)²) (violates the
    boundedness assumption ``asm:bounded``: the negative control)."""
    B_decl = B if declared_B is None else declared_B
    S = np.zeros(reps)
    Sbar = np.zeros(reps)
    for _ in range(H):
        mean = B * (0.2 + 0.6 / (1.0 + np.exp(-S / (B * np.sqrt(H)))))   # δ̄_t ∈ [0.2B, 0.8B], adapted
        if family == "bernoulli_adaptive":
            d = B * (rng.random(reps) < mean / B)
        elif family == "uniform_adaptive":
            a = np.minimum(mean, B - mean)
            d = mean + rng.uniform(-1.0, 1.0, reps) * a
        elif family == "rademacher":
            d = mean + B * np.where(rng.random(reps) < 0.5, -1.0, 1.0)
        elif family == "gaussian_unbounded":
            d = mean + 3.0 * B * rng.standard_normal(reps)
        else:
            raise ValueError(f"family: unknown {family!r}")
        S += d - mean
        Sbar += mean
    bound = B_decl * math.sqrt(2 * H * math.log(1 / alpha))
    viol = int(np.sum(S > bound))
    return dict(violations=viol, reps=reps, rate=viol / reps,
                cp_lower=cp_lower(viol, reps, 0.999))


@claim("T5.lem.martingale", kind="P", paper="lem:martingale (eq:azuma), asm:bounded",
       statement="Azuma–Hoeffding: Σδ_t ≤ Σδ̄ + B√(2H log 1/α) holds with frequency ≥ 1−α on bounded martingale differences",
       code=("theorems.t5_cascade.azuma_frequency",),
       node="lem:martingale", proof_uses=("thm:t6", "lem:anchor-cover"))
def lem_martingale(ctx, *, families=("bernoulli_adaptive", "uniform_adaptive", "rademacher")):
    """Property (hypothesis draws H, B, α, the family and a seed): the violation frequency
    over 4000 simulated paths is ≤ α, judged by a one-sided 99.9% Clopper–Pearson lower
    bound (a frequency is a random variable: the property fails only when the data rule
    out a violation rate ≤ α at that confidence)."""
    from hypothesis import strategies as st
    from theorems.properties import run_property
    strat = st.tuples(st.integers(1, 300), st.floats(0.1, 10.0), st.sampled_from([0.01, 0.05, 0.1, 0.2]),
                      st.sampled_from(list(families)), st.integers(0, 2 ** 31 - 1))
    seen = {"max_rate_over_alpha": 0.0, "paths": 0}

    def prop(arg):
        H, B, alpha, fam, seed = arg
        out = azuma_frequency(np.random.default_rng(seed), H, B, alpha, fam)
        seen["paths"] += out["reps"]
        seen["max_rate_over_alpha"] = max(seen["max_rate_over_alpha"], out["rate"] / alpha)
        return out["cp_lower"] <= alpha, {**out, "alpha": alpha}
    n = 8 if ctx.quick else 25
    out = run_property(strat, prop, ctx=ctx, max_examples=n, tag="T5.lem.martingale")
    return Evidence(passed=out.passed,
                    measured={"max violation rate / α": round(seen["max_rate_over_alpha"], 3),
                              "paths simulated": seen["paths"]} if out.passed else out.message,
                    tried=out.tried if not out.passed else f"{out.n_examples} (H, B, α, family) draws × 4000 paths",
                    counterexample=out.counterexample)
