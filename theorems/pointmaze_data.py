"""The PointMaze data layer: D⁺, carriers and rollouts of the live MuJoCo PointMaze
experiments, each cached once in the data cache (``theorems.store.cached_arrays``), keyed
by the full config. T5 (:mod:`theorems.t5_cascade`), the T3 gate claims
(:mod:`theorems.t3_gates`, :mod:`theorems.t3_seed`, :mod:`theorems.t3_hierarchy`), the
cross-embodiment layer (:mod:`theorems.embodiments`), T6 and the report's figures read
their PointMaze data from here; this module holds no claim.

Pipeline::

    OracleConfig per (maze, task) ──generate_many──▶ D⁺  (cache "pointmaze_dplus")
    D⁺[:, dims] ──build_carrier (k=12, σ=½, ratio 2.5, ≤4·10⁴ nodes)──▶ carrier
                                                         (cache "pointmaze_carrier")
    carrier ──Planner.from_carrier(ℓ = UNITS.lookahead)──▶ planner
    planner × α-paired episode seeds ──rollout_batch (process pool)──▶ rollouts
                                                         (cache "pointmaze_rollouts")

Conditions (:data:`CONDITIONS`: the observation dims of the carrier and the anchor
metric): ``position`` (x, y), OGBench's setting and the paper's; ``state`` (x, y, vx, vy).
Episodes are α-paired: episode e of seed group g of a task has the same reset noise in
every condition.

Experiment sizes: :data:`FULL` (the registries, ``verify.py --regenerate``): 3 mazes × 5
tasks × 3 seed groups × 20 episodes per condition. :data:`LIVE` (``verify.py --all``):
medium, 5 tasks, seed group 0, episodes 0–9, a subset of FULL. ``--quick`` reads the
cache only (:func:`live_run` keeps the first :data:`QUICK_TASKS` tasks); a miss is a
SKIP (no MuJoCo).

Backends (:mod:`theorems.backends`; :attr:`Experiment.backend`, recorded in every cache
key and provenance): ``"gymrobotics"`` (gymnasium-robotics' force-driven ball, the default
of :class:`Experiment`) and ``"ogbench"`` (OGBench's own kinematic point, the paper's
environment). On ``"ogbench"`` D⁺ is OGBench-style navigate data in OGBench units
(:func:`topogates.envs.ogbench_env.generate_many`, cache ``"ogbench_dplus"``, shared with
:mod:`theorems.embodiments`), the rollouts run OGBench's env with its own success rule and
the :func:`~topogates.envs.ogbench_env.kinematic_action` executor (cache
``"ogbench_rollouts"``), and only the position condition exists (OGBench observes (x, y)).
Its default evaluation horizon is OGBench's own (the env's ``max_episode_steps``).

One frame for the analysis. Both backends' D⁺, carriers, planners and rollouts are expressed
in the gymnasium-robotics frame of :class:`~topogates.envs.pointmaze.MazeGeometry` (cell 1,
y mirrored; :func:`ogbench_to_frame`, the cross-embodiment layer's map), so every claim reads
a Run the same way and the unit-bearing constants are ``UNITS`` of that frame. On OGBench
this is the paper's constants in OGBench units, scaled by exactly 1/4 (ℓ = 2.0 → 0.5,
tolerance 0.05 → 0.0125, ω = 1.0 → 0.25): the planner is built in the frame and drives
OGBench's env through the inverse map (:func:`topogates.envs.ogbench_env.rollout` with
``frame=True``); the env, its action scale, reset noise and success radius (1.0) are
OGBench's own and untouched. The chain is scale-covariant (η̃ normalises the axes), so the
frame fixes units, not results; a length a claim reports is converted back (× 4) where it
compares with a printed number.

Cache keys: the gymnasium-robotics keys predate the backend field and are unchanged (an
Experiment on ``"gymrobotics"`` keys as before); the cache *names* carry the backend
(``pointmaze_*`` vs ``ogbench_*``), so no entry of one backend can be read as the other's.

Public: :class:`Experiment`, :data:`FULL`, :data:`LIVE`, :data:`CONDITIONS`,
:data:`CARRIER_KW`, :func:`probe` (a cache read that never computes), :func:`load_dplus`,
:func:`build_carriers` with :func:`carrier_arrays` / :func:`carrier_from_arrays` (a
carrier to and from cacheable arrays), :class:`Run`, :func:`load_run`, :func:`live_run`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theorems.claims import SkipClaim
from theorems.store import arrays_sha256, config_hash
from topogates.carrier import CARRIER_IMPL, build_carrier
from topogates.envs.oracle import OracleConfig, generate_many, split_trajectories
from topogates.envs.pointmaze import HORIZONS, MAZES, UNITS, episode_seed, run_jobs, task_cells
from topogates.planner import Planner, PlannerConfig, lookahead_waypoints, rollout_batch

from theorems.backends import BACKENDS, PAPERS_ENV, SECOND

__all__ = ["CONDITIONS", "CARRIER_KW", "MAZE_ORDER", "COND_ORDER", "Experiment", "FULL", "LIVE",
           "FULL_OGBENCH", "LIVE_OGBENCH", "experiments", "BACKEND_CONDITIONS", "ogbench_to_frame",
           "probe", "Run", "load_dplus", "carrier_arrays", "carrier_from_arrays", "build_carriers",
           "load_run", "QUICK_TASKS", "live_run", "generate_missing"]

CONDITIONS = {"position": (0, 1), "state": (0, 1, 2, 3)}   # observation dims per condition
#: the conditions a backend can run (OGBench's observation is (x, y) only)
BACKEND_CONDITIONS = {SECOND: ("position", "state"), PAPERS_ENV: ("position",)}
CARRIER_KW = dict(k=12, sigma=0.5, ratio=2.5, max_nodes=40000, seed=0)  # def:graph
MAZE_ORDER = tuple(MAZES)        # maze / condition indices of the packed rollouts
COND_ORDER = tuple(CONDITIONS)


# =========================================================================== experiment
@dataclass(frozen=True)
class Experiment:
    """Which rollouts to run; every field but ``workers`` enters the cache keys."""

    mazes: tuple = ("medium", "large", "giant")
    tasks: tuple = (1, 2, 3, 4, 5)
    seeds: tuple = (0, 1, 2)            # evaluation seed groups
    episodes: int = 20                  # episodes per seed group (≥ 50 per task in FULL)
    conditions: tuple = ("position", "state")
    n_success: int = 200                # |D⁺| per task
    data_seed: int = 0                  # D⁺ generation seed
    horizon: tuple = ()                 # ((maze, steps), ...) overrides of the eval horizons
    workers: int | None = field(default=None, compare=False)   # process-pool size only
    backend: str = SECOND               # theorems.backends.BACKENDS

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {self.backend!r}")
        for m in self.mazes:
            if m not in MAZES:
                raise ValueError(f"mazes: unknown maze {m!r}")
        for t in self.tasks:
            task_cells(self.mazes[0], t)
        for c in self.conditions:
            if c not in CONDITIONS:
                raise ValueError(f"conditions: unknown condition {c!r}; known {sorted(CONDITIONS)}")
            if c not in BACKEND_CONDITIONS[self.backend]:
                raise ValueError(f"conditions: {c!r} does not exist on the {self.backend} backend "
                                 f"(it has {list(BACKEND_CONDITIONS[self.backend])})")
        if self.episodes < 1 or not self.seeds:
            raise ValueError("episodes must be >= 1 and seeds non-empty")

    def steps(self, maze: str) -> int:
        """Evaluation horizon: the override, else the backend's own episode length."""
        if maze in dict(self.horizon):
            return int(dict(self.horizon)[maze])
        if self.backend == PAPERS_ENV:
            from topogates.envs.ogbench_env import eval_horizon
            return int(eval_horizon(maze))
        return int(HORIZONS[maze])

    def oracle(self, maze: str, task: int):
        """The D⁺ config of one cell: gymnasium-robotics' OracleConfig (horizon = the eval
        horizon, as before) or OGBench's OGBenchOracleConfig (OGBench's navigate length)."""
        if self.backend == PAPERS_ENV:
            from topogates.envs.ogbench_env import OGBenchOracleConfig
            return OGBenchOracleConfig(maze=maze, task=task, n_success=self.n_success, seed=self.data_seed)
        return OracleConfig(maze=maze, task=task, n_success=self.n_success, seed=self.data_seed,
                            horizon=self.steps(maze))

    def planner(self, cond: str) -> PlannerConfig:
        return PlannerConfig(state_dims=CONDITIONS[cond])

    def cells(self):
        return [(m, t) for m in self.mazes for t in self.tasks]

    def key(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("workers")
        if self.backend == SECOND:
            d.pop("backend")         # the keys of gymnasium-robotics predate the field (module docstring)
        d["horizon"] = {m: self.steps(m) for m in self.mazes}
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

    def episode_keys(self):
        """(seed group, episode) in the order every per-episode list is stored."""
        return [(s, e) for s in self.seeds for e in range(self.episodes)]


FULL = Experiment()
LIVE = Experiment(mazes=("medium",), seeds=(0,), episodes=10)
#: the same sizes on OGBench's PointMaze (position only: OGBench observes (x, y))
FULL_OGBENCH = dataclasses.replace(FULL, backend=PAPERS_ENV, conditions=("position",))
LIVE_OGBENCH = dataclasses.replace(LIVE, backend=PAPERS_ENV, conditions=("position",))


def experiments(backend: str, module=None) -> tuple[Experiment, Experiment]:
    """(FULL, LIVE) of ``backend``: the globals ``FULL`` / ``LIVE`` or ``FULL_OGBENCH`` /
    ``LIVE_OGBENCH`` of ``module`` (a theorem module that imported them, so a test that
    patches them there is obeyed), else of this module."""
    import sys
    mod = module if module is not None else sys.modules[__name__]
    suffix = "" if backend == SECOND else "_" + backend.upper()
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    return getattr(mod, "FULL" + suffix), getattr(mod, "LIVE" + suffix)


# =========================================================================== data layer
class _Miss(Exception):
    """Raised by the compute of :func:`probe`: the entry is not cached."""


def probe(ctx, name, config):
    """CachedData of ``name`` / ``config`` if cached, else None (never computes, logs
    nothing). The one cache probe of the PointMaze data, the cross-embodiment D⁺
    (:mod:`theorems.embodiments`) and the transfer rollouts."""
    from theorems.store import cached_arrays

    def miss():
        raise _Miss
    try:
        return cached_arrays(name, config, miss, cache_dir=ctx.cache_dir, log=None)
    except _Miss:
        return None


def _refuse(name, config, ctx):
    raise SkipClaim(f"--quick reads cached data only and {name} (config {config_hash(config)[:12]}) "
                    f"is not in {ctx.cache_dir}; run `python verify.py --all` once (no MuJoCo in --quick)")


@dataclass
class Run:
    """Everything one experiment produced (see the module docstring)."""

    exp: Experiment
    dplus: dict            # (maze, task) -> D⁺ arrays (topogates.envs.oracle layout)
    dplus_sha: dict        # "maze/task" -> content hash
    carriers: dict         # (maze, task, cond) -> Carrier
    planners: dict         # (maze, task, cond) -> Planner
    episodes: dict         # (maze, task, cond) -> list of episode dicts (in episode_keys order)
    rollout_sha: str
    rollouts_reproduced: bool | None = None   # fresh rollouts == cached ones (None: no cache)

    @property
    def backend(self) -> str:
        return self.exp.backend


def _cached_dplus(ctx, exp: Experiment, name: str, generate, what: str, *, allow_compute: bool) -> dict:
    """{(maze, task): CachedArrays} of every cell of ``exp`` under cache ``name`` (keyed by
    the cell's oracle config), in ``exp.cells()`` order whatever was cached; the missing
    ones are generated in one batch by ``generate(configs, workers=, log=)`` when
    ``allow_compute``, else SkipClaim."""
    from theorems.store import cached_arrays
    hits, missing = {}, []
    for maze, task in exp.cells():
        cfg = exp.oracle(maze, task)
        hit = probe(ctx, name, cfg.as_dict())
        if hit is None:
            if not allow_compute:
                _refuse(name, cfg.as_dict(), ctx)
            missing.append(cfg)
        else:
            hits[(maze, task)] = hit
    if missing:
        hits.update(generate_missing(ctx, name, missing, generate, what, workers=exp.workers))
    return {c: hits[c] for c in exp.cells()}


def generate_missing(ctx, name: str, missing: list, generate, what: str, *, workers=None) -> dict:
    """{(maze, task): CachedData} of the oracle configs ``missing`` (not cached when the caller
    probed), generated in one batched ``generate(configs, workers=, log=)`` call and cached
    under ``name``. The batch runs under the cache's generation lock
    (:func:`theorems.store.generation_lock`) and the configs are probed again once it is
    held: two claim processes of a cold run that need the same D⁺ generate it once, the
    second reads it (bit for bit what it would have generated)."""
    from theorems.store import cached_arrays, generation_lock
    out = {}
    with generation_lock(Path(ctx.cache_dir) / name / ".generate.lock", log=ctx.log, what=what):
        todo = []
        for cfg in missing:
            hit = probe(ctx, name, cfg.as_dict())
            if hit is None:
                todo.append(cfg)
            else:
                out[(cfg.maze, cfg.task)] = hit
        if todo:
            ctx.log(f"generating {what} for {len(todo)} task(s)")
            for cfg, arrays in zip(todo, generate(todo, workers=workers, log=ctx.log)):
                out[(cfg.maze, cfg.task)] = cached_arrays(name, cfg.as_dict(), lambda a=arrays: a,
                                                          cache_dir=ctx.cache_dir)
    return out


def load_dplus(ctx, exp: Experiment, *, allow_compute: bool) -> tuple[dict, dict]:
    """({(maze, task): D⁺ arrays}, {"maze/task": content hash}) of every cell of ``exp``, in
    ``exp.cells()`` order; the missing D⁺ are generated in one batch when ``allow_compute``,
    else SkipClaim."""
    if exp.backend == PAPERS_ENV:
        return _load_ogbench_dplus(ctx, exp, allow_compute=allow_compute)
    got = _cached_dplus(ctx, exp, "pointmaze_dplus", generate_many, "D⁺ with the OGBench-style oracle",
                        allow_compute=allow_compute)
    return ({c: cd.arrays for c, cd in got.items()},
            {f"{m}/{t}": cd.sha256 for (m, t), cd in got.items()})


def ogbench_to_frame(maze: str, d: dict) -> dict:
    """A native OGBench-unit D⁺ in the gymnasium-robotics frame (positions only; the
    cross-embodiment layer's map, cache ``"embodied_frame"``)."""
    from topogates.envs.ogbench_env import OGBenchGeometry
    g = OGBenchGeometry.of(maze)
    return dict(states=g.to_pointmaze_xy(d["states"][:, :2]), lengths=np.asarray(d["lengths"], np.int64),
                goal=g.to_pointmaze_xy(d["goal"]), start=g.to_pointmaze_xy(d["start"]),
                attempts=np.asarray(d["attempts"]), failures=np.asarray(d["failures"]),
                env_steps=np.asarray(d["env_steps"]))


def _load_ogbench_dplus(ctx, exp: Experiment, *, allow_compute: bool) -> tuple[dict, dict]:
    """OGBench D⁺ ("ogbench_dplus", OGBench units) → the frame ("embodied_frame"); the
    content hash is the framed D⁺'s (the carriers' key, shared with theorems.embodiments).
    The native per-trajectory ``episode`` / ``detour`` arrays ride along (not hashed: the
    framed arrays are what the carriers are built on)."""
    from theorems.store import cached_arrays
    from topogates.envs.ogbench_env import generate_many as ogb_generate_many
    native = _cached_dplus(ctx, exp, "ogbench_dplus", ogb_generate_many, "OGBench D⁺ (OGBench's navigate oracle)",
                           allow_compute=allow_compute)
    out, sha = {}, {}
    for (maze, task), cd in native.items():
        key = dict(source="ogbench_dplus", data=cd.sha256, frame="pointmaze")
        fr = cached_arrays("embodied_frame", key, lambda m=maze, a=cd.arrays: ogbench_to_frame(m, a),
                           cache_dir=ctx.cache_dir)
        out[(maze, task)] = dict(fr.arrays, episode=np.asarray(cd.arrays["episode"]),
                                 detour=np.asarray(cd.arrays["detour"]))
        sha[f"{maze}/{task}"] = fr.sha256
    return out, sha


_FS_FIELDS = ("candidates", "deleted_midpoint", "deleted_xy", "deleted", "probes_certified",
              "probes_queried", "merged_duplicates")


def carrier_arrays(c) -> dict:
    """A Carrier as named arrays (the cache layout of "pointmaze_carrier")."""
    g = c.graph.tocsr()
    return dict(states=c.states, eta=c.eta, weights=c.weights, g_data=g.data, g_indices=g.indices,
                g_indptr=g.indptr, goal_nodes=c.goal_nodes, radial=c.radial, parent=c.parent,
                traj_id=c.traj_id, time_index=c.time_index, knn_radius=c.knn_radius,
                filter_stats=np.array([getattr(c.filter_stats, f) for f in _FS_FIELDS], dtype=np.int64))


def carrier_from_arrays(a: dict, xy_dims=(0, 1)):
    """The Carrier of :func:`carrier_arrays` (``xy`` = the ``xy_dims`` columns of the states)."""
    import scipy.sparse as sp
    from topogates.carrier import Carrier, FilterStats
    P = a["states"].shape[0]
    g = sp.csr_matrix((a["g_data"], a["g_indices"], a["g_indptr"]), shape=(P, P))
    fs = FilterStats(**{f: int(v) for f, v in zip(_FS_FIELDS, a["filter_stats"])})
    return Carrier(states=a["states"], xy=a["states"][:, list(xy_dims)].copy(), eta=a["eta"],
                   weights=a["weights"], graph=g, goal_nodes=a["goal_nodes"], radial=a["radial"],
                   parent=a["parent"], traj_id=a["traj_id"], time_index=a["time_index"],
                   knn_radius=a["knn_radius"], filter_stats=fs, config=dict(CARRIER_KW))


def build_carriers(dplus: dict, exp: Experiment, ctx=None, dplus_sha: dict | None = None,
                   builder=build_carrier) -> dict:
    """``build_carrier`` on each D⁺ projected to each condition's dims (``def:graph``:
    k = 12, σ = 1/2, ratio 2.5, ≤ 4·10⁴ nodes). With ``ctx`` the carriers go through the
    data cache ("pointmaze_carrier", keyed by the D⁺ content hash, dims, parameters and
    ``topogates.carrier.CARRIER_IMPL``); the build is deterministic, so cached and rebuilt
    carriers are identical."""
    out = {}
    for (maze, task), d in dplus.items():
        for cond in exp.conditions:
            dims = list(CONDITIONS[cond])

            def make(d=d, dims=dims):
                trajs = split_trajectories(d["states"], d["lengths"])
                return carrier_arrays(builder([t[:, dims] for t in trajs], **CARRIER_KW))
            if ctx is None:
                out[(maze, task, cond)] = carrier_from_arrays(make())
                continue
            from theorems.store import cached_arrays
            key = dict(data=dplus_sha[f"{maze}/{task}"], dims=dims, carrier=CARRIER_KW,
                       builder=f"{builder.__module__}.{builder.__qualname__}", impl=CARRIER_IMPL)
            cd = cached_arrays("pointmaze_carrier", key, make, cache_dir=ctx.cache_dir)
            out[(maze, task, cond)] = carrier_from_arrays(cd.arrays)
    return out


def _pack(exp, episodes) -> dict:
    rows, states, anchors, wps = [], [], [], []
    for (maze, task, cond), eps in episodes.items():
        for (s, e), ep in zip(exp.episode_keys(), eps):
            n = len(ep["states"])
            rows.append((MAZE_ORDER.index(maze), task, COND_ORDER.index(cond), s, e,
                         int(ep["success"]), n, ep["goal"][0], ep["goal"][1]))
            states.append(ep["states"])
            anchors.append(ep["anchor"])
            wps.append(np.r_[ep["waypoint"], -2])
    R = np.array(rows, dtype=float).reshape(-1, 9)
    return dict(ep_int=R[:, :7].astype(np.int64), ep_goal=R[:, 7:9],
                states=np.concatenate(states), anchor=np.concatenate(anchors).astype(np.int64),
                waypoint=np.concatenate(wps).astype(np.int64))


def _unpack(exp, arrays) -> dict:
    out: dict = {}
    off = 0
    for row, goal in zip(arrays["ep_int"], arrays["ep_goal"]):
        mi, task, ci, s, e, succ, n = (int(v) for v in row)
        key = (MAZE_ORDER[mi], task, COND_ORDER[ci])
        out.setdefault(key, []).append(dict(
            states=arrays["states"][off:off + n], anchor=arrays["anchor"][off:off + n],
            waypoint=arrays["waypoint"][off:off + n - 1], success=bool(succ), goal=goal,
            seed=s, episode=e))
        off += n
    return out


def _rollout_jobs(exp, planners):
    """(worker, jobs, owner): gymnasium-robotics' :func:`topogates.planner.rollout_batch` or
    OGBench's :func:`topogates.envs.ogbench_env.rollout_batch` with the frame flag. The episode
    seeds are the same on both backends (α-paired by index; each env draws its own reset noise)."""
    ogb = exp.backend == PAPERS_ENV
    if ogb:
        from topogates.envs.ogbench_env import rollout_batch as worker
    else:
        worker = rollout_batch
    jobs, owner = [], []
    if ogb:
        from topogates.envs.ogbench_env import task_cells as cells_of    # the env's task_infos
    else:
        cells_of = task_cells
    for maze, task in exp.cells():
        start, goal = cells_of(maze, task)
        for cond in exp.conditions:
            pl = planners[(maze, task, cond)]
            for s in exp.seeds:
                seeds = [episode_seed("eval", s, maze, task, e) for e in range(exp.episodes)]
                job = (pl.arrays(), pl.config.as_dict(), maze, start, goal, seeds, exp.steps(maze))
                jobs.append(job + (True,) if ogb else job)
                owner.append((maze, task, cond))
    return worker, jobs, owner


def rollout_cache_name(exp: Experiment) -> str:
    """The rollouts' cache name: the backend's (module docstring)."""
    return "ogbench_rollouts" if exp.backend == PAPERS_ENV else "pointmaze_rollouts"


def load_run(ctx, exp: Experiment, *, allow_compute: bool, fresh: bool = False,
             waypoints=lookahead_waypoints, tasks: tuple | None = None) -> Run:
    """D⁺ → carriers → planners → rollouts. ``fresh``: run the rollouts now even when
    cached, and record whether they reproduce the cached ones bit for bit. ``tasks``:
    keep only these tasks of the (cached) experiment downstream (``--quick``)."""
    dplus_all, dsha = load_dplus(ctx, exp, allow_compute=allow_compute)
    dplus = dplus_all if tasks is None else {k: v for k, v in dplus_all.items() if k[1] in tasks}

    def planners_for(cars):
        return {k: Planner.from_carrier(c, exp.planner(k[2]), waypoints=waypoints)
                for k, c in cars.items()}

    carriers = build_carriers(dplus, exp, ctx, dsha)
    planners = planners_for(carriers)
    rcfg = dict(experiment=exp.key(), data=dsha, carrier=CARRIER_KW,
                planner={c: exp.planner(c).as_dict() for c in exp.conditions},
                waypoints=f"{waypoints.__module__}.{waypoints.__qualname__}",
                units=UNITS.as_dict())
    if exp.backend == PAPERS_ENV:
        from topogates.envs import ogbench_env
        rcfg.update(backend=exp.backend, ogbench=ogbench_env.OGBENCH_VERSION,
                    env_units=ogbench_env.UNITS.as_dict(), executor="ogbench_env.kinematic_action",
                    frame="pointmaze")
    rname = rollout_cache_name(exp)

    def compute():
        # the rollouts are cached for the whole experiment, so a miss runs every task,
        # also those ``tasks`` leaves out downstream (their planners are built only now)
        rest = {k: v for k, v in dplus_all.items() if k not in dplus}
        more = planners_for(build_carriers(rest, exp, ctx, dsha)) if rest else {}
        worker, jobs, owner = _rollout_jobs(exp, {**planners, **more})
        import time
        t0 = time.perf_counter()
        res = run_jobs(worker, jobs, workers=exp.workers)
        eps: dict = {}
        for key, batch in zip(owner, res):
            eps.setdefault(key, []).extend(batch)
        n = sum(len(ep["states"]) - 1 for b in res for ep in b)
        dt = time.perf_counter() - t0
        ctx.log(f"rollouts: {sum(len(b) for b in res)} episodes, {n} env steps in {dt:.1f}s "
                f"= {n / max(dt, 1e-9):,.0f} steps/s (planner + MuJoCo, {len(jobs)} jobs)")
        return _pack(exp, eps)

    reproduced = None
    if fresh:
        if not allow_compute:
            raise ValueError("fresh rollouts need allow_compute=True")
        arrays = compute()
        cached = probe(ctx, rname, rcfg)
        if cached is None:
            from theorems.store import cached_arrays
            cd = cached_arrays(rname, rcfg, lambda: arrays, cache_dir=ctx.cache_dir)
        else:
            reproduced = cached.sha256 == arrays_sha256(arrays)
            cd = cached
            if not reproduced:
                ctx.log("fresh rollouts differ from the cached ones (non-determinism?)")
        arrays_used = arrays
        sha = arrays_sha256(arrays)
    else:
        cd = ctx.cached(rname, rcfg, compute if allow_compute else (lambda: _refuse(rname, rcfg, ctx)))
        arrays_used, sha = cd.arrays, cd.sha256
    episodes = _unpack(exp, arrays_used)
    if tasks is not None:
        exp = dataclasses.replace(exp, tasks=tuple(t for t in exp.tasks if t in tasks))
        episodes = {k: v for k, v in episodes.items() if k[1] in tasks}
    return Run(exp=exp, dplus=dplus, dplus_sha=dsha, carriers=carriers, planners=planners,
               episodes=episodes, rollout_sha=sha, rollouts_reproduced=reproduced)


QUICK_TASKS = 2     # --quick: the first two tasks of the cached live set (no MuJoCo)


def live_run(ctx, exp: Experiment, *, fresh=False, **kw) -> Run:
    """The run of a live claim: in ``--quick`` the cached rollouts of the first
    :data:`QUICK_TASKS` tasks of ``exp`` (SkipClaim when absent), else :func:`load_run` with
    computation allowed (``fresh``: rerun the rollouts and compare with the cache).
    ``exp`` is the caller's (its own ``LIVE``, which tests may patch), never defaulted here."""
    if ctx.quick:
        return load_run(ctx, exp, allow_compute=False, tasks=exp.tasks[:QUICK_TASKS], **kw)
    return load_run(ctx, exp, allow_compute=True, fresh=fresh, **kw)
