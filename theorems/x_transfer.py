"""``X.transfer.frozen``: the tab:transfer analogue, live and small (issue 16).

A gate set discovered once on the *source* embodiment's data (OGBench's kinematic point,
:data:`theorems.embodiments.SOURCE`) is frozen in the registry ``transfer_gates`` and
deployed, without retraining, on the two other embodiments of
:mod:`theorems.embodiments` (the gymnasium-robotics ball and the differential drive),
against the paper's reference methods, all through one interface.

Methods (:data:`METHODS`), every keypoint set on the source's carrier (the common frame of
:mod:`theorems.embodiments`) with the PH gate set's size k per task:

* ``PH-pt`` — the source's load-bearing gates (``discover_gates`` defaults, not elbow-tied);
* ``direct`` — no keypoints: the BFS map's next cell toward the goal (the paper's
  "direct (BFS map, no gates)");
* ``random`` — k carrier nodes uniformly; ``kmeans`` — k-means centroids of the node
  positions (``scipy.cluster.vq.kmeans2``, k-means++); ``fps`` — farthest-point sampling
  from the node farthest from the goal (largest r);
* ``betweenness`` / ``spectral`` — on a coarsened carrier graph (:func:`theorems.transfer_gates.coarse_graph`:
  :data:`COARSE_NODES` farthest-point representatives, adjacent when a carrier edge joins
  their Voronoi cells): the k nodes of largest (sampled) betweenness
  (``networkx.betweenness_centrality``), and the zero crossings of the first k
  non-trivial eigenvectors of the normalised Laplacian (a spectral cut point per
  eigenvector, ``numpy.linalg.eigh``), each with suppression of points within the gate
  radius of one already chosen;
* ``PH-target`` — the target embodiment's *own* load-bearing gates, re-discovered by the
  same chain on its own D⁺ (the paper's PH-ant row).

Every keypoint is snapped to its nearest source-carrier node (k-means centroids and
multi-component shell medians can lie in a wall; the same rule for every method).

Interface (:class:`ProgressPointer`, the same for every method): the keypoints ordered by
the source carrier's r (descending) and the goal last; a *monotone progress pointer* moves
past keypoint j once the agent is within the gate radius of it or of a later one (the
``"reach"`` reading, the verdict's). The paper does not define the pointer further; the
``"radial"`` reading, reported beside it (:data:`READINGS`), also moves past a keypoint
once the agent's own r (source carrier, anchor rule) is below the keypoint's, which skips
keypoints left behind. The low-level subgoal is the BFS map's next
cell centre toward the pointed keypoint's cell, and the keypoint itself inside that cell
(the goal inside the goal cell) — the "same BFS interface" of tab:transfer. The low-level
action is each target's noiseless oracle action toward the subgoal, the one its D⁺ was
generated with (``pd_action`` for the ball, ``velocity_command`` of the unit oracle
direction for the robot): nothing is trained. Departure: the paper's H1 + H0 route lock
and the recursive hierarchy are not deployed (a second variable); the chain is the flat
gate set.

Protocol (:data:`PROTOCOL`): α-paired seeding (episode (seed, i) has the same start and
goal noise for every method), 5 seeds × :data:`EPISODES` episodes per (maze, task), tasks
t2–t5, medium and large, horizon 1000. The paper's is 5 seeds × 50 episodes; ours is
small so that ``verify.py --all`` stays in minutes (rollouts are cached). The unit of
analysis is the per-seed success rate (the paper's "statistical protocol"): paired t-tests
(``scipy.stats.ttest_rel``, df = 4) of PH-pt against direct on t4 (the confirmatory
endpoint) and overall, per target, Holm-corrected over the four tests.
"""
from __future__ import annotations

import sys

import numpy as np
from scipy.spatial import cKDTree

from theorems.backends import requires
from theorems.claims import Evidence, claim
from theorems.embodiments import LABELS, SOURCE, load_embodied
from theorems.stats import holm_adjusted, proportion_ci
from theorems.store import cached_arrays, read_registry
from theorems.transfer_gates import MAZES, METHODS, RADIUS, TARGETS, TASKS, frozen_values
from topogates.envs.pointmaze import MazeGeometry, episode_seed, run_jobs, task_cells
from topogates.stages import timed

__all__ = ["METHODS", "TARGETS", "PROTOCOL", "READINGS", "ProgressPointer",
           "from_common", "to_common", "deploy_episode", "deploy_lockstep", "holm", "transfer_stats", "transfer_rule",
           "PAPER_TRANSFER"]

COVERAGE = ("random", "kmeans", "fps", "betweenness", "spectral")
SEEDS = (0, 1, 2, 3, 4)
EPISODES = 4                            # per seed and (maze, task): the verdict's reading
#: the progress pointer's two readings and their episodes per seed and (maze, task): "reach"
#: (the verdict: keypoint j is passed when reached, or when a later one is) and "radial"
#: (reported beside it: also passed once the agent's source r is below the keypoint's)
READINGS = {"reach": EPISODES, "radial": 1}
HORIZON = 1000
PROTOCOL = dict(seeds=list(SEEDS), episodes=dict(READINGS), tasks=list(TASKS), mazes=list(MAZES), horizon=HORIZON)
ALPHA = 0.05
CEILING = 0.98                          # direct ≥ this on t4: no margin can exist (premise of the comparison)
#: tab:transfer (Humanoid, BFS interface, 5 seeds × 50 episodes)
PAPER_TRANSFER = {"PH-pt overall": 96.1, "direct overall": 85.3, "t4 margin": 36.0,
                  "betweenness overall": 49.5, "random overall": 39.2, "kmeans overall": 6.2, "fps overall": 0.1}
#: where the paper prints them: ``theorems.paper_refs.TABLE`` (anchors tested there)


# =========================================================================== frames
def to_common(maze: str, xy) -> np.ndarray:
    """OGBench units → the common (gymnasium-robotics) frame."""
    from topogates.envs.ogbench_env import OGBenchGeometry
    return OGBenchGeometry.of(maze).to_pointmaze_xy(xy)


def from_common(maze: str, xy) -> np.ndarray:
    """The inverse of :func:`to_common` (tested: a round trip is the identity)."""
    from topogates.envs.ogbench_env import OGBenchGeometry
    g = OGBenchGeometry.of(maze)
    p = np.asarray(xy, float)
    H, W = g.shape
    j = p[..., 0] - 0.5 + W / 2
    i = H / 2 - 0.5 - p[..., 1]
    return np.stack([g.unit * j - g.offset[0], g.unit * i - g.offset[1]], axis=-1)


# =========================================================================== interface
class ProgressPointer:
    """The BFS progress-pointer interface (module docstring), in the common frame."""

    def __init__(self, maze: str, chain_xy: np.ndarray, goal_xy, src: dict, radius: float = RADIUS,
                 reading: str = "reach"):
        if reading not in READINGS:
            raise ValueError(f"reading: expected one of {READINGS}, got {reading!r}")
        self.reading = reading
        self.geom = MazeGeometry.of(maze)
        self.tree = cKDTree(src["coords"])
        self.weights, self.radial = np.asarray(src["weights"], float), np.asarray(src["radial"], float)
        chain_xy = np.asarray(chain_xy, float).reshape(-1, 2)
        r = self.r(chain_xy) if len(chain_xy) else np.zeros(0)
        order = np.argsort(-r, kind="stable")
        self.chain, self.chain_r = chain_xy[order], r[order]
        self.goal = np.asarray(goal_xy, float)
        self.radius, self.j = radius, 0
        self._fields: dict = {}

    def fresh(self, goal_xy) -> "ProgressPointer":
        """A pointer at the start of the same chain with another goal: the KD-tree, the
        ordered chain and the BFS fields (functions of the chain and the maze only) are
        shared, so an episode does not rebuild the tree on the source carrier (tens of ms);
        equal to ``ProgressPointer(maze, chain_xy, goal_xy, src, radius, reading)`` (tested)."""
        new = object.__new__(ProgressPointer)
        new.__dict__.update(self.__dict__)
        new.goal, new.j = np.asarray(goal_xy, float), 0
        return new

    def r(self, xy) -> np.ndarray:
        return self.radial[self.tree.query(np.atleast_2d(xy) * self.weights, k=1)[1]]

    def _field(self, cell):
        if cell not in self._fields:
            self._fields[cell] = self.geom.cell_distances(cell)
        return self._fields[cell]

    def advance(self, p) -> int:
        """Move the pointer for the agent at ``p`` (monotone) and return it."""
        p = np.asarray(p, float)
        if self.j < len(self.chain):                          # monotone: the pointer never moves back
            near = np.flatnonzero(np.hypot(*(self.chain[self.j:] - p).T) <= self.radius)
            if near.size:                                     # reached (or skipped ahead to) a keypoint
                self.j += int(near.max()) + 1
            if self.reading == "radial" and self.j < len(self.chain):
                rp = float(self.r(p)[0])
                while self.j < len(self.chain) and rp < self.chain_r[self.j]:
                    self.j += 1                               # progressed past the keypoint's level
        return self.j

    def subgoal(self, p) -> np.ndarray:
        """The low-level subgoal for the agent at ``p`` (after :meth:`advance`)."""
        p = np.asarray(p, float)
        self.advance(p)
        w = self.chain[self.j] if self.j < len(self.chain) else self.goal
        cw = tuple(int(v) for v in self.geom.cell_of(w))
        cp = tuple(int(v) for v in self.geom.cell_of(p))
        if cp == cw:
            return w
        return self.geom.cell_center(self.geom.next_cell(cp, self._field(cw)))


def deploy_episode(env, target: str, maze: str, task: int, chain_xy, src: dict, seed: int,
                   horizon: int = HORIZON, reading: str = "reach", *, pointer=None) -> dict:
    """One episode of ``target`` driven through :class:`ProgressPointer`; returns success,
    steps and the pointer's final position in the chain. ``pointer``: a pointer on the same
    chain, source and reading to start from (:meth:`ProgressPointer.fresh`); default: built
    here."""
    s_cell, g_cell = task_cells(maze, task)
    obs, goal = env.reset(s_cell, g_cell, seed=seed)
    native = target != "gymrobotics"
    goal_c = to_common(maze, goal) if native else np.asarray(goal, float)
    ptr = (ProgressPointer(maze, chain_xy, goal_c, src, reading=reading) if pointer is None
           else pointer.fresh(goal_c))
    act = _controller(target, maze)
    success, t = False, 0
    for t in range(1, horizon + 1):
        p = to_common(maze, obs[:2]) if native else obs[:2]
        obs, success = env.step(act(obs, ptr.subgoal(p)))
        if success:
            break
    return dict(success=bool(success), steps=int(t), pointer=int(ptr.j), chain=len(ptr.chain))


def _controller(target: str, maze: str):
    """(obs, subgoal in the common frame) -> the target's noiseless oracle action."""
    from topogates.envs.ogbench_env import oracle_direction
    if target == "gymrobotics":
        from topogates.envs.pointmaze import pd_action
        return lambda obs, sub: pd_action(obs[:2], obs[2:4], sub)
    if target == "diffdrive":
        from topogates.envs.diffdrive import V_MAX, velocity_command
        return lambda obs, sub: velocity_command(obs, V_MAX * oracle_direction(obs[:2], from_common(maze, sub)))
    if target == "ogbench":
        return lambda obs, sub: oracle_direction(obs[:2], from_common(maze, sub))
    raise ValueError(f"target: unknown embodiment {target!r}")


def _make_env(target: str, maze: str):
    if target == "gymrobotics":
        from topogates.envs.pointmaze import make_env
    elif target == "diffdrive":
        from topogates.envs.diffdrive import make_env
    else:
        from topogates.envs.ogbench_env import make_env
    return make_env(maze)


def deploy_lockstep(env, maze: str, task: int, pointer: ProgressPointer, seeds, horizon: int = HORIZON) -> list:
    """``[deploy_episode(env, "gymrobotics", maze, task, ·, ·, s, horizon, pointer.reading,
    pointer=pointer) for s in seeds]``, bit for bit (``tests/test_x_transfer.py``), with the
    gymnasium-robotics ball's episodes stepped in lockstep
    (:func:`topogates.envs.lockstep.run_lockstep`): the pointers stay per episode, the PD
    action is row-wise (:func:`topogates.envs.lockstep.pd_actions`) and the env step batched.
    (The differential drive is stepped per episode: its step is MuJoCo-bound.)"""
    from topogates.envs.lockstep import PointMazeBatch, pd_actions, run_lockstep
    from topogates.envs.pointmaze import PD_GAINS
    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    s_cell, g_cell = task_cells(maze, task)
    batch = PointMazeBatch(env)
    obs, goal = batch.reset(s_cell, g_cell, seeds)
    ptrs = [pointer.fresh(goal[k]) for k in range(len(seeds))]

    def control(t, rows, X):
        sub = np.array([ptrs[k].subgoal(X[j, :2]) for j, k in enumerate(rows.tolist())], float).reshape(-1, 2)
        return pd_actions(X[:, :2], X[:, 2:4], sub, PD_GAINS)
    _, length, success = run_lockstep(batch, obs, int(horizon), control)
    return [dict(success=bool(success[k]), steps=int(length[k]) - 1, pointer=int(ptrs[k].j),
                 chain=len(ptrs[k].chain)) for k in range(len(seeds))]


@timed("rollouts")
def _job(args) -> list:
    """Worker: every (task, seed, episode) of one (target, maze, method, pointer reading).
    One pointer per task, :meth:`ProgressPointer.fresh` per episode; the ball's episodes of
    a task in lockstep (:func:`deploy_lockstep`); :func:`deploy_episode` is the reference."""
    target, maze, method, reading, chains, src = args
    env = _make_env(target, maze)
    try:
        out = []
        for task in TASKS:
            template = ProgressPointer(maze, chains[task], np.zeros(2), src[task], reading=reading)
            keys = [(s, e) for s in SEEDS for e in range(READINGS[reading])]
            seeds = [episode_seed("transfer", maze, task, s, e) for s, e in keys]   # α-paired: no method, no target
            if target == "gymrobotics":
                eps = deploy_lockstep(env, maze, task, template, seeds)
            else:
                eps = [deploy_episode(env, target, maze, task, chains[task], src[task], seed, reading=reading,
                                      pointer=template) for seed in seeds]
            out += [dict(task=task, seed=s, episode=e, **ep) for (s, e), ep in zip(keys, eps)]
        return out
    finally:
        env.close()


# =========================================================================== statistics
def holm(pvalues: dict) -> dict:
    """Holm–Bonferroni adjusted p-values (step-down, monotone):
    :func:`theorems.stats.holm_adjusted` (scipy.stats has no Holm)."""
    return holm_adjusted(pvalues)


def _rates(episodes: list) -> dict:
    """{task: (per-seed success rates)} and "overall" (per seed, the mean over tasks)."""
    out = {}
    for task in TASKS:
        out[task] = [float(np.mean([e["success"] for e in episodes if e["task"] == task and e["seed"] == s]))
                     for s in SEEDS]
    out["overall"] = [float(np.mean([out[t][i] for t in TASKS])) for i in range(len(SEEDS))]
    return out


def transfer_stats(table: dict) -> dict:
    """``table[target][method]`` = episode list → per-task mean ± per-seed σ (population,
    the paper's convention), and the paired tests of PH-pt vs direct (t4, overall), Holm."""
    from scipy import stats
    summary, raw = {}, {}
    for target, by_m in table.items():
        summary[target] = {}
        for m, eps in by_m.items():
            r = _rates(eps)
            raw[(target, m)] = r
            summary[target][m] = {str(k): dict(mean=round(100 * float(np.mean(v)), 2),
                                               sd=round(100 * float(np.std(v)), 2)) for k, v in r.items()}
    tests, p = {}, {}
    for target in table:
        for end in (4, "overall"):
            a, b = np.asarray(raw[(target, "PH-pt")][end]), np.asarray(raw[(target, "direct")][end])
            d = a - b
            if np.all(d == d[0]):
                pv = 1.0 if d[0] == 0 else 0.0           # no variance: the sign is certain, t undefined
            else:
                pv = float(stats.ttest_rel(a, b).pvalue)
            key = f"{target}/{'t4' if end == 4 else 'overall'}"
            tests[key] = dict(margin=round(100 * float(d.mean()), 2), p=pv)
            p[key] = pv
    for k, v in holm(p).items():
        tests[k]["p_holm"] = v
    return dict(summary=summary, tests=tests)


def transfer_rule(st: dict) -> dict:
    """The decision of ``X.transfer.frozen``, PH-pt against direct (``st`` from
    :func:`transfer_stats`; the control passes a table with another method as "PH-pt"): on every target
    the t4 margin is positive and Holm-significant (α = 0.05); ``ceiling`` names the
    targets where direct reaches :data:`CEILING` on t4 (no margin can exist there)."""
    ok, ceiling, reverse = [], [], []
    for target, by_m in st["summary"].items():
        t = st["tests"][f"{target}/t4"]
        ok.append(t["margin"] > 0 and t["p_holm"] < ALPHA)
        if t["margin"] < 0 and t["p_holm"] < ALPHA:
            reverse.append(target)
        if by_m["direct"]["4"]["mean"] >= 100 * CEILING:
            ceiling.append(target)
    return dict(passed=bool(ok) and all(ok), ceiling=ceiling, reverse=reverse)


def _with_method_as_ph(table: dict, method: str) -> dict:
    return {t: {"PH-pt": by_m[method], "direct": by_m["direct"]} for t, by_m in table.items()}


# =========================================================================== the claim
def _rollouts(ctx, doc, data) -> dict:
    """Every (target, method) episode list, cached on (the frozen keypoints' content hash —
    not the file's, whose provenance changes with every regeneration —, the protocol, the
    D⁺ hashes the registry records, and the source of this module and of the three
    environment modules, so a change of the interface or an executor re-runs them)."""
    values = doc.values
    src = {}
    for maze in MAZES:
        for task in TASKS:
            c = data[(SOURCE, maze, task)]["carrier"]
            src[(maze, task)] = dict(coords=c.coords, weights=c.weights, radial=c.radial)
    jobs, keys = [], []
    for reading in READINGS:
        for target in TARGETS:
            for maze in MAZES:
                for m in METHODS:
                    name = f"PH-target:{target}" if m == "PH-target" else m
                    chains = {task: np.asarray(values["tasks"][f"{maze}/{task}"][name], float).reshape(-1, 2)
                              for task in TASKS}
                    jobs.append((target, maze, m, reading, chains, {task: src[(maze, task)] for task in TASKS}))
                    keys.append((reading, target, maze, m))
    from theorems.store import config_hash, file_sha256
    import topogates.envs.diffdrive as dd
    import topogates.envs.ogbench_env as og
    import topogates.envs.pointmaze as pm
    code = {m.__name__: file_sha256(m.__file__) for m in (sys.modules[__name__], dd, og, pm)}
    cfg = dict(keypoints=config_hash(values), protocol=PROTOCOL, code=code, targets=list(TARGETS), methods=list(METHODS),
               data={k: v for k, v in doc.provenance.get("data_sha256", {}).items()}, impl=2)

    def compute():
        n_ep = sum(len(TASKS) * len(SEEDS) * READINGS[k[0]] for k in keys)
        ctx.log(f"X.transfer.frozen: {len(jobs)} jobs, {n_ep} episodes ({len(TARGETS)} targets × {len(MAZES)} "
                f"mazes × {len(METHODS)} methods × pointer readings {dict(READINGS)} episodes per seed)")
        res = run_jobs(_job, jobs)
        out = {}
        for (reading, target, maze, m), eps in zip(keys, res):
            for f in ("task", "seed", "episode", "success", "steps", "pointer", "chain"):
                out[f"{reading}|{target}|{maze}|{m}|{f}"] = np.asarray([e[f] for e in eps], np.int64)
        return out
    if ctx.mode == "quick":
        from theorems.embodiments import probe
        hit = probe(ctx, "transfer_rollouts", cfg)
        if hit is None:
            from theorems.claims import SkipClaim
            raise SkipClaim("--quick reads cached rollouts only; run `python verify.py --all` once")
        arrays = hit.arrays
    else:
        arrays = cached_arrays("transfer_rollouts", cfg, compute, cache_dir=ctx.cache_dir, log=ctx.log).arrays
    tables = {r: {t: {m: [] for m in METHODS} for t in TARGETS} for r in READINGS}
    for (reading, target, maze, m) in keys:
        cols = {f: arrays[f"{reading}|{target}|{maze}|{m}|{f}"] for f in ("task", "seed", "episode", "success", "steps")}
        tables[reading][target][m] += [dict(task=int(a), seed=int(b), episode=int(c), success=bool(d), steps=int(e))
                                       for a, b, c, d, e in zip(*cols.values())]
    return tables


def _frozen_check(ctx, doc) -> list:
    """Keys whose live keypoints differ from the frozen ones (regression: the registry
    must be what the code gives)."""
    live, _ = frozen_values(ctx)
    bad = []
    for k, entry in doc.values["tasks"].items():
        for m, pts in entry.items():
            if m == "k":
                if pts != live["tasks"][k]["k"]:
                    bad.append(f"{k}/k")
                continue
            a, b = np.asarray(pts, float).reshape(-1, 2), np.asarray(live["tasks"][k][m], float).reshape(-1, 2)
            if a.shape != b.shape or not np.allclose(a, b, atol=1e-9, rtol=0):
                bad.append(f"{k}/{m}")
    return bad


@claim("X.transfer.frozen", kind="E", paper="tab:transfer, app:transfer, sec:exp-transfer",
       statement="a gate set frozen from the source embodiment (OGBench point) and deployed without retraining on the gymnasium-robotics ball and the differential drive, through one BFS progress-pointer interface, beats direct (BFS map, no gates) on the multi-route task t4 (paired t over 5 seeds, Holm); beside it random, k-means, fps, betweenness, spectral keypoints and gates re-discovered on the target (paper: PH-pt 96.1 vs direct 85.3 overall, t4 +36.0, p = 1.4×10⁻⁵)",
       code=("theorems.transfer_gates.keypoints", "theorems.x_transfer.ProgressPointer",
             "theorems.x_transfer.deploy_episode", "theorems.x_transfer.transfer_stats",
             "theorems.x_transfer.transfer_rule"),
       registry="transfer_gates", reference=PAPER_TRANSFER,
       tolerance="PH-pt overall: the paper's 96.1 inside our 95 % Clopper–Pearson interval on every target",
       tolerance_reason="another embodiment and executor than the paper's Humanoid; a sampling interval, fixed before the run",
       depends=("T3.mechinv.live",),
       node="app:transfer", proof_uses=("lem:mech-inv",))
@requires("ogbench")
def transfer_frozen(ctx, *, rollouts=None, rule=transfer_rule):
    """Rule (written before the run): PASS when, on every target, PH-pt beats direct on t4
    with a positive margin and a Holm-adjusted paired-t p < 0.05 (:func:`transfer_rule`),
    and the same rule applied to the random keypoints in PH-pt's place fails (the negative
    control). INCONCLUSIVE ``premise`` when direct reaches :data:`CEILING` on t4 on some
    target: with the targets' own data-generating oracle as the executor, the map's BFS
    route succeeds by construction and no margin can exist (the paper's direct scores 58.8
    on t4 with a learned Humanoid executor); otherwise INCONCLUSIVE ``not_significant``
    (including a significant reversal, reported). Stored values: the live keypoints
    must equal the frozen registry (a drift is FAIL)."""
    doc = read_registry("transfer_gates", registry_dir=ctx.registry_dir)
    if rollouts is None:
        drift = _frozen_check(ctx, doc) if ctx.mode != "quick" else None    # quick: read as frozen
        tables = _rollouts(ctx, doc, load_embodied(ctx, mazes=MAZES, tasks=TASKS))
    else:                       # injected episode tables (tests): no live data
        drift, tables = [], rollouts
    table = tables["reach"]
    st = transfer_stats(table)
    other = {r: transfer_stats(t) for r, t in tables.items() if r != "reach"}
    res = rule(st)
    ctl = rule(transfer_stats(_with_method_as_ph(table, "random")))
    negative = {"what": "the same rule with the random keypoints in PH-pt's place",
                "result": {"passes": ctl["passed"]}, "discriminates": not ctl["passed"]}
    ci, agrees = {}, True
    for target in TARGETS:
        eps = table[target]["PH-pt"]
        n, k = len(eps), sum(e["success"] for e in eps)
        c = proportion_ci(k, n, 0.95, "exact") if n else None
        ci[target] = None if c is None else [round(100 * c[0], 2), round(100 * c[1], 2)]
        agrees = agrees and c is not None and c[0] * 100 <= PAPER_TRANSFER["PH-pt overall"] <= c[1] * 100
    summ = st["summary"]
    measured = {f"{t}: success % overall (PH-pt / direct / PH-target)":
                f"{summ[t]['PH-pt']['overall']['mean']} / {summ[t]['direct']['overall']['mean']} / "
                f"{summ[t]['PH-target']['overall']['mean']}" for t in TARGETS}
    measured.update({f"{t}: t4 (PH-pt / direct)": f"{summ[t]['PH-pt']['4']['mean']} ± {summ[t]['PH-pt']['4']['sd']} / "
                     f"{summ[t]['direct']['4']['mean']} ± {summ[t]['direct']['4']['sd']}" for t in TARGETS})
    measured["coverage methods overall (random / kmeans / fps / betweenness / spectral)"] = {
        t: " / ".join(str(summ[t][m]["overall"]["mean"]) for m in COVERAGE) for t in TARGETS}
    measured["paired tests PH-pt − direct (margin pp, Holm p)"] = {
        k: f"{v['margin']:+.1f} (p = {v['p_holm']:.2g})" for k, v in st["tests"].items()}
    measured["PH-pt overall 95 % interval"] = ci
    measured["mean steps per episode (reach reading)"] = {
        t: {m: round(float(np.mean([e["steps"] for e in table[t][m]])), 1) for m in METHODS} for t in TARGETS}
    lowest = min(summ[t][m]["overall"]["mean"] for t in TARGETS for m in METHODS)
    for r, o in other.items():
        measured[f"other pointer reading ({r}): overall % per method"] = {
            t: {m: o["summary"][t][m]["overall"]["mean"] for m in METHODS} for t in TARGETS}
    from theorems.rederive import quick_note
    measured["frozen keypoints re-derived"] = (quick_note("the keypoints") if drift is None else
                                               "match" if not drift else f"drift: {drift[:6]}")
    details = {"summary": summ, "tests": st["tests"], "protocol": PROTOCOL, "embodiments": LABELS,
               "other_readings": other,
               "negative_control": negative, "k_per_task": {k: v["k"] for k, v in doc.values["tasks"].items()}}
    tried = (f"{len(TARGETS)} targets × {len(METHODS)} methods × {len(MAZES)} mazes × {len(TASKS)} tasks × "
             f"{len(SEEDS)} seeds × {EPISODES} episodes = "
             f"{len(TARGETS) * len(METHODS) * len(MAZES) * len(TASKS) * len(SEEDS) * EPISODES} episodes "
             f"(pointer reading 'reach'; 'radial' beside it, {READINGS['radial']} episodes per seed)")
    common = dict(measured=measured, tried=tried, details=details, reference=PAPER_TRANSFER, agrees=bool(agrees))
    if drift:
        return Evidence(passed=False, control=negative, explanation=f"frozen keypoints differ from the code's: {drift}",
                        **common)
    if res["passed"]:
        return Evidence(passed=True, control=negative, **common,
                        explanation="the frozen source gate set beats direct on t4 on every target")
    if rule is not transfer_rule:
        # an injected rule (the must-FAIL tests): its outcome is the verdict
        return Evidence(passed=False, control=negative, **common)
    positive = {"what": "the same rule on a table where PH-pt's t4 episodes all succeed and direct's t4 episodes "
                        "all fail (the statement holds by construction)",
                "result": {}, "discriminates": False}
    forced = {t: {"PH-pt": [dict(e, success=True) if e["task"] == 4 else e for e in by_m["PH-pt"]],
                  "direct": [dict(e, success=False) if e["task"] == 4 else e for e in by_m["direct"]]}
              for t, by_m in table.items()}
    pres = transfer_rule(transfer_stats(forced))
    positive["result"] = {"passes": pres["passed"]}
    positive["discriminates"] = bool(pres["passed"])
    rev = (f" Direct beats PH-pt significantly on t4 on {', '.join(res['reverse'])} (the reverse of the paper)."
           if res["reverse"] else "")
    if res["ceiling"]:
        reason = (f"direct succeeds on ≥ {CEILING:.0%} of t4 episodes on {', '.join(res['ceiling'])}: the executor is "
                  f"the target's own noiseless data-generating oracle, for which the map's BFS route succeeds by "
                  f"construction, so no margin over direct can exist (the paper's direct scores 58.8 on t4 with a "
                  f"learned Humanoid executor); the comparison's premise does not hold here. Every method, the "
                  f"coverage keypoints included, succeeds on ≥ {lowest:.1f}% overall: each task's D⁺ follows one BFS "
                  f"route (route variety off), so every carrier node, and every keypoint snapped to one, lies on "
                  f"it." + rev)
        return Evidence(passed=False, control=positive, inconclusive={"category": "premise", "reason": reason},
                        explanation="see the success table: what transfers is reported per method", **common)
    reason = "PH-pt does not beat direct on t4 with Holm-significance on every target." + rev
    return Evidence(passed=False, control=positive, inconclusive={"category": "not_significant", "reason": reason},
                    **common)
