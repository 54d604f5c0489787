"""Cross-embodiment data layer (issue 16): D⁺ of three embodiments on one free space, their
carriers and gate readouts, for the claims of :mod:`theorems.t3_mechinv`.

Embodiments (:data:`EMBODIMENTS`), all on the OGBench medium / large layouts and tasks:

* ``"ogbench"`` — OGBench's own kinematic point (:mod:`topogates.envs.ogbench_env`), the
  paper's environment and the *source* embodiment (:data:`SOURCE`);
* ``"gymrobotics"`` — gymnasium-robotics' force-driven ball with inertia
  (:mod:`topogates.envs.pointmaze`; its D⁺ is the one every other live claim uses,
  :func:`theorems.pointmaze_data.load_dplus`);
* ``"diffdrive"`` — the non-holonomic differential-drive robot (:mod:`topogates.envs.diffdrive`).

Each D⁺ is 200 successful trajectories per task (:data:`N_SUCCESS`, the size of the
gymnasium-robotics D⁺, so the three compare), data seed 0, from each backend's own
noisy-BFS-oracle generator, truncated at first goal arrival by that backend's own success
rule. The generators are each backend's; nothing is tuned per embodiment.

One frame. Every D⁺ is expressed in the gymnasium-robotics frame of
:class:`~topogates.envs.pointmaze.MazeGeometry` (cell 1, y mirrored;
:meth:`OGBenchGeometry.to_pointmaze_xy` for the OGBench-unit backends) before the carrier is
built, so the zero-tuning discovery chain is *literally* the one of every other T3 claim
(``build_carrier(**CARRIER_KW)`` on positions, ``discover_gates`` with its defaults) and the
gate radius is :data:`UNITS.gate_radius` (1.5 OGBench units). The chain is scale-covariant
(η̃ = η^σ normalises the axes, the shells are equal-width bins of [0, r_max], the
persistence is of log-volumes), so the frame fixes units, not results.

Caching: ``"<backend>_dplus"`` keyed by the backend config's ``as_dict`` (backend, env id or
MJCF hash, sizes, seeds), ``"embodied_frame"`` for the frame-mapped D⁺ and the shared
``"pointmaze_carrier"`` keyed by the mapped D⁺'s content hash. ``--quick`` reads the cache
only (SkipClaim otherwise).
"""
from __future__ import annotations

import numpy as np

from theorems.claims import SkipClaim
from theorems.pointmaze_data import Experiment, build_carriers, generate_missing, load_dplus, ogbench_to_frame, probe
from theorems.store import cached_arrays, config_hash
from topogates.envs.oracle import split_trajectories
from topogates.envs.pointmaze import MazeGeometry, task_cells
from topogates.gates import discover_gates

__all__ = ["EMBODIMENTS", "SOURCE", "MAZES", "TASKS", "N_SUCCESS", "LABELS", "EmbodiedTask",
           "load_embodied", "readouts", "backend_config", "probe"]   # probe: theorems.pointmaze_data's

EMBODIMENTS = ("ogbench", "gymrobotics", "diffdrive")
SOURCE = "ogbench"
LABELS = {"ogbench": "OGBench point (the paper's environment, source)",
          "gymrobotics": "gymnasium-robotics ball (inertia)",
          "diffdrive": "differential drive (non-holonomic)"}
MAZES = ("medium", "large")
TASKS = (1, 2, 3, 4, 5)
N_SUCCESS = 200          # = theorems.pointmaze_data.Experiment.n_success
DATA_SEED = 0
_FRAME = "pointmaze"     # the gymnasium-robotics frame (MazeGeometry)


def backend_config(embodiment: str, maze: str, task: int):
    """The D⁺ config of one (embodiment, maze, task) for the OGBench-unit backends."""
    if embodiment == "ogbench":
        from topogates.envs.ogbench_env import OGBenchOracleConfig
        return OGBenchOracleConfig(maze=maze, task=task, n_success=N_SUCCESS, seed=DATA_SEED)
    if embodiment == "diffdrive":
        from topogates.envs.diffdrive import DiffDriveOracleConfig
        return DiffDriveOracleConfig(maze=maze, task=task, n_success=N_SUCCESS, seed=DATA_SEED)
    raise ValueError(f"embodiment: expected 'ogbench' or 'diffdrive', got {embodiment!r}")


def _generator(embodiment: str):
    if embodiment == "ogbench":
        from topogates.envs import ogbench_env
        return ogbench_env.generate_many
    from topogates.envs import diffdrive
    return diffdrive.generate_many


def _native_dplus(ctx, embodiment: str, cells, allow_compute: bool) -> dict:
    """{(maze, task): CachedData} of one OGBench-unit backend, generating what is missing
    in one batched call (the pool spans tasks)."""
    name = f"{embodiment}_dplus"
    out, missing = {}, []
    for maze, task in cells:
        cfg = backend_config(embodiment, maze, task)
        hit = probe(ctx, name, cfg.as_dict())
        if hit is not None:
            out[(maze, task)] = hit
        elif not allow_compute:
            raise SkipClaim(f"--quick reads cached data only and {name} (config "
                            f"{config_hash(cfg.as_dict())[:12]}) is not in {ctx.cache_dir}; "
                            f"run `python verify.py --all` once")
        else:
            missing.append(cfg)
    if missing:
        out.update(generate_missing(ctx, name, missing, _generator(embodiment),
                                    f"{embodiment} D⁺ ({N_SUCCESS} successes each)"))
    return out


class EmbodiedTask(dict):
    """One (embodiment, maze, task): ``carrier``, ``trajs`` (positions, frame above),
    ``sha`` (D⁺ content hash), ``success_fraction``, ``env_steps``, ``geom``, ``cells``."""


_MEMO: dict = {}


def load_embodied(ctx, *, mazes=MAZES, tasks=TASKS, embodiments=EMBODIMENTS) -> dict:
    """{(embodiment, maze, task): EmbodiedTask}, memoised per (cache dir, mode)."""
    key = (str(ctx.cache_dir), ctx.mode, tuple(mazes), tuple(tasks), tuple(embodiments))
    if key in _MEMO:
        return _MEMO[key]
    allow = ctx.mode != "quick"
    cells = [(m, t) for m in mazes for t in tasks]
    exp = Experiment(mazes=tuple(mazes), tasks=tuple(tasks), seeds=(0,), episodes=1,
                     conditions=("position",), n_success=N_SUCCESS, data_seed=DATA_SEED)
    out = {}
    for emb in embodiments:
        if emb == "gymrobotics":
            dplus, sha = load_dplus(ctx, exp, allow_compute=allow)
            dplus = {k: dict(v, states=np.asarray(v["states"])[:, :2]) for k, v in dplus.items()}
        else:
            native = _native_dplus(ctx, emb, cells, allow)
            dplus, sha = {}, {}
            for (maze, task), cd in native.items():
                cfg = dict(source=f"{emb}_dplus", data=cd.sha256, frame=_FRAME)
                fr = cached_arrays("embodied_frame", cfg, lambda m=maze, a=cd.arrays: ogbench_to_frame(m, a),
                                   cache_dir=ctx.cache_dir)
                dplus[(maze, task)], sha[f"{maze}/{task}"] = fr.arrays, fr.sha256
        carriers = build_carriers(dplus, exp, ctx, sha)
        for (maze, task), d in dplus.items():
            att, fail = int(np.asarray(d["attempts"]).ravel()[0]), int(np.asarray(d["failures"]).ravel()[0])
            out[(emb, maze, task)] = EmbodiedTask(
                carrier=carriers[(maze, task, "position")],
                trajs=[t[:, :2] for t in split_trajectories(d["states"], d["lengths"])],
                sha=sha[f"{maze}/{task}"], success_fraction=1.0 - fail / att,
                env_steps=int(np.asarray(d["env_steps"]).ravel()[0]),
                geom=MazeGeometry.of(maze), cells=task_cells(maze, task))
    _MEMO[key] = out
    return out


_RO_MEMO: dict = {}


def readouts(ctx, data: dict, *, discover=discover_gates) -> dict:
    """{(embodiment, maze, task): GateReadout} of the zero-tuning chain (defaults);
    memoised for the default ``discover`` (content-addressed carriers)."""
    out = {}
    for k, D in data.items():
        mk = (D["sha"], k)
        if discover is discover_gates and mk in _RO_MEMO:
            out[k] = _RO_MEMO[mk]
            continue
        out[k] = discover(D["carrier"])
        if discover is discover_gates:
            _RO_MEMO[mk] = out[k]
    return out
