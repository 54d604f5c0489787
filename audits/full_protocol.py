"""The paper's full protocol in this harness's terms, and what it would cost
(issue 17, item 5): ``python verify.py --full --dry-run``.

What ``verify.py --all`` runs is small on purpose (live checks on cached data of 200
successes per task, 3 × 20 evaluation episodes per cell, 5 × 4 transfer episodes). The
paper's protocol, mapped onto the same code paths:

* **discovery data**: OGBench's navigate datasets, one per maze and embodiment: 1000
  episodes of 1001 steps (medium, large), 500 of 2001 (giant), OGBench's data-generation
  commands (``topogates.envs.ogbench_env.DATA_HORIZONS``); for the paper's source
  embodiment (OGBench point) and our two targets (gymnasium-robotics ball, differential
  drive);
* **evaluation** (T5, the planner): 5 seeds × 50 episodes (``tab:transfer``'s protocol) on
  3 mazes × 5 tasks, per condition: OGBench position, gymnasium-robotics position and state;
* **transfer** (``X.transfer.frozen``): 2 targets × 8 methods × the transfer mazes × tasks
  t2–t5 × 5 seeds × 50 episodes (``theorems.transfer_gates``);
* not projected: ψθ trainings (T4 sweeps, T3 seed robustness) and the GCBC executors of T6,
  whose cost is training, not env steps; they are listed, not priced.

Env steps per episode are upper bounds (every episode at its horizon) except the navigate
datasets, whose episodes run their full length by construction. The rates come from a
**pilot run on this machine** (:func:`pilot`): a few episodes of each loop the protocol
runs (the three oracles, the two planners), timed in this process; core-hours = steps /
rate. A cluster of N cores divides the core-hours by N at best (every episode is an
independent job of ``topogates.fanout``; the merge is by job order).

``verify.py --full`` (without ``--dry-run``) **runs** the protocol's evaluation stage
(:func:`run`): the ``pointmaze_success`` registries of both backends (OGBench's PointMaze,
the paper's environment, and gymnasium-robotics') at 5 seed groups × 50 episodes on every
task, through the frozen registries' own writer body (``theorems.t5_cascade.success_payload``)
with the paper's experiment (:func:`paper_experiments`), on the fan-out executor
(``--scheduler`` runs it on a Dask cluster), into their own directory ``registries/full/``
(:data:`FULL_DIR`, with its own schema copies and manifest), so ``verify.py --all`` stays
small and never reads them. It prints its size and projected core-hours (from the pilot)
before it starts. ``--mazes`` / ``--tasks`` run a subset (the registry's experiment config
records what ran). The D⁺ and carriers are the frozen runs' (200 successes per task, data
seed 0: the same cache entries); only the evaluation rollouts are the paper's size.

Not run by ``--full`` yet, projected only: the navigate-size discovery data (OGBench's
navigate datasets are random-goal data, not the task-conditioned D⁺ the harness discovers
on) and the transfer stage (its rollouts are a live claim's cache, not a registry).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Stage", "stages", "pilot", "projection", "render", "CLUSTER_CORES", "FULL_DIR",
           "RUN_REGISTRIES", "paper_experiments", "run_size", "render_run", "run"]

CLUSTER_CORES = 64
MAZES = ("medium", "large", "giant")
SEEDS, EPISODES = 5, 50           # tab:transfer: 5 seeds × 50 episodes
NAVIGATE = {"medium": (1000, 1001), "large": (1000, 1001), "giant": (500, 2001)}   # episodes, steps
#: what ``--full`` imports beyond the harness's run dependencies (both PointMaze backends)
RUN_MODULES = ("mujoco", "gymnasium_robotics", "ogbench")
#: where ``verify.py --full`` writes (beside, never inside, the committed registries)
FULL_DIR = "full"
#: what ``--full`` runs: (registry, backend, pilot loop), the paper's environment first
RUN_REGISTRIES = (("ogbench_pointmaze_success", "ogbench", "ogbench planner"),
                  ("pointmaze_success", "gymrobotics", "gym planner"))


@dataclass(frozen=True)
class Stage:
    name: str
    loop: str            # key of the pilot rate
    episodes: int
    env_steps: int       # upper bound (navigate datasets: exact)
    source: str


def stages() -> list[Stage]:
    """The protocol's env-step stages (module docstring), from the harness's own constants."""
    from theorems import transfer_gates as tg
    from topogates.envs import diffdrive as dd, ogbench_env as oe
    from topogates.envs.pointmaze import HORIZONS
    out = []
    for emb, loop in (("OGBench point", "ogbench oracle"), ("gymnasium-robotics ball", "gym oracle"),
                      ("differential drive", "diffdrive oracle")):
        eps = sum(NAVIGATE[m][0] for m in MAZES)
        steps = sum(n * t for n, t in NAVIGATE.values())
        out.append(Stage(f"discovery data, {emb} (navigate size, 3 mazes)", loop, eps, steps,
                         "OGBench data generation: 1000 × 1001 (medium, large), 500 × 2001 (giant)"))
    cells = len(MAZES) * 5 * SEEDS * EPISODES
    out.append(Stage("evaluation, OGBench position (3 mazes × 5 tasks)", "ogbench planner", cells,
                     sum(5 * SEEDS * EPISODES * oe.eval_horizon(m) for m in MAZES), "5 seeds × 50 episodes"))
    out.append(Stage("evaluation, gymnasium-robotics position + state", "gym planner", 2 * cells,
                     2 * sum(5 * SEEDS * EPISODES * HORIZONS[m] for m in MAZES), "5 seeds × 50 episodes"))
    horizon = {"gymrobotics": lambda m: HORIZONS[m], "diffdrive": dd.eval_horizon}
    for target in tg.TARGETS:
        n = len(tg.METHODS) * len(tg.MAZES) * len(tg.TASKS) * SEEDS * EPISODES
        steps = sum(len(tg.METHODS) * len(tg.TASKS) * SEEDS * EPISODES * horizon[target](m) for m in tg.MAZES)
        loop = "gym oracle" if target == "gymrobotics" else "diffdrive oracle"
        out.append(Stage(f"transfer onto {target} ({len(tg.METHODS)} methods, {len(tg.MAZES)} mazes, t2–t5)",
                         loop, n, steps, "5 seeds × 50 episodes (the executor: the target's own oracle)"))
    return out


def pilot(log=print) -> dict[str, float]:
    """Env steps per CPU second of each loop, measured here (single process): the three
    oracles (a few successful episodes each, medium task 1; the env's construction inside
    the clock) and the two planners (a carrier from the pilot's D⁺ built outside the
    clock, 5 rollouts). About half a minute."""
    from topogates.carrier import build_carrier
    from topogates.envs import diffdrive as dd, ogbench_env as oe
    from topogates.envs.oracle import OracleConfig, generate, split_trajectories
    from topogates.envs.pointmaze import make_env, task_cells
    from topogates.planner import Planner, PlannerConfig, rollout
    rates = {}

    def timed(name, fn, setup=None):
        """CPU seconds of this process (a core's cost, not the wall clock of a shared machine),
        the loop only: ``setup`` (a carrier and planner) runs outside the clock."""
        arg = setup() if setup is not None else None
        t = time.process_time()
        steps = fn() if arg is None else fn(arg)
        rates[name] = steps / max(time.process_time() - t, 1e-9)
        log(f"pilot: {name}: {steps} env steps, {rates[name]:,.0f} steps/s (CPU)")
        return rates[name]

    seed = 987654   # pilot data only: never cached, never compared
    gym_d = {}

    def gym_oracle():
        gym_d["d"] = generate(OracleConfig(maze="medium", task=1, n_success=30, batch=30, seed=seed), workers=1)
        return int(gym_d["d"]["env_steps"][0])
    timed("gym oracle", gym_oracle)
    ogb_d = {}

    def ogb_oracle():
        ogb_d["d"] = oe.generate(oe.OGBenchOracleConfig(maze="medium", task=1, n_success=30, batch=30, seed=seed),
                                 workers=1)
        return int(ogb_d["d"]["env_steps"][0])
    timed("ogbench oracle", ogb_oracle)
    timed("diffdrive oracle", lambda: int(dd.generate(dd.DiffDriveOracleConfig(
        maze="medium", task=1, n_success=3, batch=3, seed=seed), workers=1)["env_steps"][0]))

    def carrier_planner(d, cfg):
        c = build_carrier([tr[:, :2] for tr in split_trajectories(d["states"], d["lengths"])])
        return Planner.from_carrier(c, cfg)

    def gym_planner(pl):
        env = make_env("medium")
        try:
            s, g = task_cells("medium", 1)
            return sum(len(rollout(env, pl, s, g, k, 1000)["states"]) - 1 for k in range(5))
        finally:
            env.close()
    timed("gym planner", gym_planner, lambda: carrier_planner(gym_d["d"], PlannerConfig(state_dims=(0, 1))))

    def ogb_planner(pl):
        env = oe.make_env("medium")
        try:
            s, g = oe.task_cells("medium", 1)
            return sum(len(oe.rollout(env, pl, s, g, k, oe.eval_horizon("medium"))["states"]) - 1
                       for k in range(5))
        finally:
            env.close()
    timed("ogbench planner", ogb_planner, lambda: carrier_planner(ogb_d["d"], oe.planner_config()))
    return rates


def projection(rates: dict[str, float], cores: int = 2) -> dict:
    """Per stage and in total: episodes, env steps, core-hours at the pilot rates; wall hours
    on ``cores`` cores of this machine and on a CLUSTER_CORES-core cluster (ideal fan-out)."""
    rows = []
    for s in stages():
        ch = s.env_steps / rates[s.loop] / 3600.0
        rows.append(dict(stage=s.name, loop=s.loop, episodes=s.episodes, env_steps=s.env_steps,
                         rate=rates[s.loop], core_hours=ch, source=s.source))
    total = sum(r["core_hours"] for r in rows)
    return dict(rows=rows, episodes=sum(r["episodes"] for r in rows), env_steps=sum(r["env_steps"] for r in rows),
                core_hours=total, wall_hours_here=total / max(cores, 1), cores_here=cores,
                wall_hours_cluster=total / CLUSTER_CORES, cluster_cores=CLUSTER_CORES,
                not_projected=["ψθ trainings of the T4 sweeps and T3 seed robustness",
                               "the GCBC executors of T6 (training, then their rollouts)"])


def render(p: dict) -> str:
    w = max(len(r["stage"]) for r in p["rows"])
    lines = ["The paper's full protocol on this harness (python verify.py --full --dry-run; nothing is run):",
             f"  {'stage':<{w}}  {'episodes':>9}  {'env steps':>13}  {'steps/s (pilot)':>15}  {'core-h':>7}"]
    for r in p["rows"]:
        lines.append(f"  {r['stage']:<{w}}  {r['episodes']:>9,}  {r['env_steps']:>13,}  {r['rate']:>15,.0f}  "
                     f"{r['core_hours']:>7.2f}")
    lines += [f"  {'total':<{w}}  {p['episodes']:>9,}  {p['env_steps']:>13,}  {'':>15}  {p['core_hours']:>7.2f}",
              f"projected: {p['core_hours']:.1f} core-hours of env stepping; {p['wall_hours_here']:.1f} h on the "
              f"{p['cores_here']} cores of this machine, {p['wall_hours_cluster'] * 60:.0f} min on a "
              f"{p['cluster_cores']}-core cluster (ideal fan-out: every episode is an independent job)",
              "env steps are upper bounds (every evaluation / transfer episode at its horizon); the navigate "
              "datasets are exact",
              "not projected: " + "; ".join(p["not_projected"]),
              "python verify.py --full runs the evaluation stage (registries/full/); the other stages "
              "are projected only"]
    return "\n".join(lines)


# --------------------------------------------------------------------------- running (--full)
def paper_experiments(mazes=None, tasks=None) -> dict:
    """{registry: Experiment} of :data:`RUN_REGISTRIES`: each backend's frozen experiment
    (``theorems.t5_cascade``'s ``FULL`` / ``FULL_OGBENCH``: its D⁺, carriers, planners and
    conditions) with the paper's evaluation size, :data:`SEEDS` seed groups ×
    :data:`EPISODES` episodes, on ``mazes`` / ``tasks`` (default all). ValueError names a
    maze or task that does not exist."""
    import dataclasses
    from theorems import t5_cascade as t5
    out = {}
    for name, backend, _ in RUN_REGISTRIES:
        full = t5.experiments(backend, t5)[0]
        ms = tuple(full.mazes) if mazes is None else tuple(mazes)
        ts = tuple(full.tasks) if tasks is None else tuple(int(t) for t in tasks)
        bad = [m for m in ms if m not in full.mazes]
        if bad or not ms:
            raise ValueError(f"--mazes: unknown maze {bad[0]!r}; known: {', '.join(full.mazes)}" if bad
                             else "--mazes: give at least one maze")
        bad = [t for t in ts if t not in full.tasks]
        if bad or not ts:
            raise ValueError(f"--tasks: unknown task {bad[0]!r}; known: {', '.join(map(str, full.tasks))}" if bad
                             else "--tasks: give at least one task")
        out[name] = dataclasses.replace(full, mazes=tuple(m for m in full.mazes if m in ms),
                                        tasks=tuple(t for t in full.tasks if t in ts),
                                        seeds=tuple(range(SEEDS)), episodes=EPISODES)
    return out


def run_size(exps: dict, rates: dict) -> dict:
    """Episodes, env steps (upper bound: every episode at its horizon) and core-hours at the
    pilot's rates of what :func:`run` runs for ``exps``."""
    loops = {name: loop for name, _, loop in RUN_REGISTRIES}
    rows = []
    for name, exp in exps.items():
        per_cell = len(exp.seeds) * exp.episodes
        eps = len(exp.conditions) * len(exp.mazes) * len(exp.tasks) * per_cell
        steps = sum(len(exp.conditions) * len(exp.tasks) * per_cell * exp.steps(m) for m in exp.mazes)
        rows.append(dict(registry=name, backend=exp.backend, mazes=list(exp.mazes), tasks=list(exp.tasks),
                         conditions=list(exp.conditions), seeds=len(exp.seeds), episodes_per_seed=exp.episodes,
                         episodes=eps, env_steps=steps, rate=rates[loops[name]],
                         core_hours=steps / rates[loops[name]] / 3600.0))
    total = sum(r["core_hours"] for r in rows)
    return dict(rows=rows, episodes=sum(r["episodes"] for r in rows),
                env_steps=sum(r["env_steps"] for r in rows), core_hours=total)


def render_run(size: dict, cores: int, registry_dir="registries/full") -> str:
    lines = [f"python verify.py --full: the evaluation stage of the paper's protocol, into {registry_dir}"]
    for r in size["rows"]:
        lines.append(f"  {r['registry']} ({r['backend']}): {', '.join(r['conditions'])} × "
                     f"{'/'.join(r['mazes'])} × tasks {','.join(map(str, r['tasks']))} × {r['seeds']} seeds × "
                     f"{r['episodes_per_seed']} episodes = {r['episodes']:,} episodes, at most "
                     f"{r['env_steps']:,} env steps, {r['core_hours']:.2f} core-h at {r['rate']:,.0f} steps/s")
    lines.append(f"  total {size['episodes']:,} episodes, at most {size['env_steps']:,} env steps: "
                 f"{size['core_hours']:.2f} core-hours of env stepping, about "
                 f"{size['core_hours'] / max(cores, 1) * 60:.0f} min on {cores} cores "
                 f"(plus D⁺ and carriers where not cached)")
    lines.append("  not run (projected only, python verify.py --full --dry-run): navigate-size discovery "
                 "data, transfer")
    return "\n".join(lines)


def run(ctx, *, mazes=None, tasks=None, out=print, progress=None, rates: dict | None = None,
        cores: int = 2) -> list:
    """Run the evaluation stage of the paper's protocol (module docstring) and write its
    registries into ``ctx.registry_dir`` (``registries/full/``): [(name, path, sha256)].
    Prints (``out``) its size first (``rates``: the pilot's, measured here when not given;
    ``progress``, default ``ctx.log``, gets the pilot's and the stages' lines). The
    writer body and the provenance are the frozen registries' (``theorems.store``: config,
    seeds, data hashes, the writer's code hashes); the schemas are copied beside them."""
    from theorems import store, t5_cascade as t5
    from theorems.backends import with_backend
    exps = paper_experiments(mazes, tasks)
    if Path(ctx.registry_dir).resolve() == Path(store.DEFAULT_REGISTRY_DIR).resolve():
        raise ValueError(f"--registry-dir {ctx.registry_dir}: the committed registries; --full writes "
                         f"its own directory (default {store.DEFAULT_REGISTRY_DIR / FULL_DIR})")
    progress = ctx.log if progress is None else progress
    if rates is None:
        rates = pilot(log=progress)
    out(render_run(run_size(exps, rates), cores, ctx.registry_dir))
    store.copy_schemas(list(exps), ctx.registry_dir)
    out = []
    code = store.writer_code_sha256(t5.write_pointmaze_success)
    for name, exp in exps.items():
        progress(f"--full: {name}: {exp.backend}, {len(exp.mazes) * len(exp.tasks)} tasks × {len(exp.seeds)} seeds × "
            f"{exp.episodes} episodes")
        payload = t5.success_payload(with_backend(ctx, exp.backend), exp)
        prov = store.make_provenance(config=payload.config, seeds=payload.seeds,
                                     data_sha256=payload.data_sha256, code_sha256=code)
        path = store.write_registry(name, payload.values, prov, payload.tolerances,
                                    registry_dir=ctx.registry_dir, schema_version=payload.schema_version)
        out.append((name, path, store.file_sha256(path)))
    return out
