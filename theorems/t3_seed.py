r"""T3 seed axis: do the load-bearing gates re-localize under fresh retrains of ψθ?

Paper: ``rem:t3-constants``, "Field dependence (seed axis)": under two fresh retrains of
ψθ "the load-bearing gate set is reproducible: all five task-2 gates re-localize under
both retrains (median xy deviation 0.17/0.27) and the task-5 core gates re-localize at
6/8 and 8/8 (0.21/0.385), far inside the gate radius (1.5–2.0)" (OGBench units).

Pipeline (everything reused, nothing copied)::

    D⁺, position carrier  (theorems.t5_cascade.load_dplus / build_carriers, as t3_gates)
      └─ ψθ = train_embedding(carrier, EmbeddingConfig(seed=s))     s ∈ SEEDS, cached
           └─ Z_s = effective_space(ψθ, carrier)                     (P, m̂_eff), "bulk"
                └─ discover_gates(carrier, space=Z_s)               gates per seed
                     └─ match each seed-0 load-bearing gate to the nearest retrain gate

Measured, per task and retrain s ∈ {1, 2}: for every seed-0 load-bearing gate g
(``GateReadout.load_bearing``, i.e. non-marginal survivors), the deviation

.. math:: δ_s(g) = \min_{g' \in \mathrm{gates}_s} ‖xy(g) − xy(g')‖_2

(``Gate.xy``: median of the shell's planar coordinates, ``app:impl``), the fraction of g
with δ_s(g) ≤ gate radius, and the median of δ_s. Deviations are reported in OGBench
units (cell units / ``UNITS.scale``: 1 cell = 4 OGBench units).

Choices (the paper is silent on them; fixed before the first measurement):

* **Field.** ψθ of ``topogates.embedding`` with its default :class:`EmbeddingConfig`
  (2000 steps at most, early stopping, 1 torch thread), trained on the medium position
  carrier of ``theorems.t3_gates``; only ``seed`` changes between retrains (initialisation,
  held-out split and minibatch order). Each training takes ≈ 3–9 s here; checkpoints are
  cached under ``ctx.cache_dir`` (keyed by the carrier hash and the config).
* **Shell space.** ``effective_space`` with its documented default λ₊ estimator
  ("bulk"); the paper's m_eff comes from its own field.
* **Matching.** Nearest retrain gate among *all* retrain survivors (load-bearing or
  marginal): a gate that moves across the elbow still re-localizes. Matching is not
  one-to-one.
* **What moves.** ``discover_gates`` bins the carrier's own radial coordinate r; the
  field ψθ changes the shell *measure* (hence which valleys survive), and ``Gate.xy`` is
  the median of the carrier nodes of a radial shell. A gate whose bin survives in the
  retrain therefore re-localizes at deviation exactly 0; nonzero deviations mean a
  different bin was selected. This is a property of the readout, recorded, not tuned.
* **Gate radius.** The verdict uses the paper's lower value 1.5 (``UNITS.gate_radius`` =
  0.375 cells); the fraction within 2.0 is reported as well.
* **Verdict.** The paper's statement is checked on task 2 ("all five task-2 gates
  re-localize under both retrains"); task 5, where the paper itself reports 6/8 and 8/8,
  is measured and reported but does not enter the verdict. ``--quick`` recomputes task 2
  only and reads task 5 from the frozen registry.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from theorems.claims import Evidence, SkipClaim, claim, within
from theorems.store import RegistryPayload, read_registry, registry_writer
from theorems.t5_cascade import Experiment, build_carriers, load_dplus
from topogates.envs.pointmaze import UNITS
from topogates.gates import discover_gates

__all__ = ["nearest_deviation", "relocalization", "seed_readout", "task_summary",
           "TASKS", "SEEDS", "VERDICT_TASK"]

MAZE = "medium"
TASKS = (2, 5)
SEEDS = (0, 1, 2)               # seed 0 = the base field; 1, 2 = the fresh retrains
VERDICT_TASK = 2
PAPER_RADII = (1.5, 2.0)        # OGBench units (rem:t3-constants)
RADIUS = UNITS.gate_radius      # 1.5 OGBench units in cell units (0.375)
EXP = Experiment(mazes=(MAZE,), seeds=(0,), episodes=10, conditions=("position",))
XY_ATOL = 1e-4                  # frozen-vs-live tolerance on gate xy / deviations (cells)
#: paper medians (OGBench units), task 2 then task 5, per retrain
REFERENCE = {"2": [0.17, 0.27], "5": [0.21, 0.385]}
#: fixed in advance: our field is not the paper's, agreement only in magnitude is asked
REF_TOL = {"atol": 0.25, "rtol": 0.0}

EXPLANATION = ("Under a fresh retrain of ψθ (same data, same configuration, another seed) a "
               "seed-0 load-bearing gate of medium task 2 has no gate of the retrained field "
               "within the gate radius 1.5–2.0 OGBench units, so the load-bearing gate set is "
               "not reproducible on the seed axis for this field.")


# =========================================================================== matching
def nearest_deviation(ref_xy, other_xy) -> np.ndarray:
    r"""δ(g) = min_{g'} ‖xy(g) − xy(g')‖₂ for each row g of ``ref_xy`` (k, 2) against the
    rows of ``other_xy`` (n, 2); +inf for every g when ``other_xy`` is empty."""
    a = np.asarray(ref_xy, dtype=float).reshape(-1, 2) if np.size(ref_xy) else np.zeros((0, 2))
    b = np.asarray(other_xy, dtype=float).reshape(-1, 2) if np.size(other_xy) else np.zeros((0, 2))
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("ref_xy/other_xy: coordinates must be finite")
    if b.shape[0] == 0:
        return np.full(a.shape[0], np.inf)
    return np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2), axis=1)


def relocalization(base: dict, retrain: dict, *, radius: float = RADIUS,
                   matcher=nearest_deviation) -> dict:
    """Per-gate deviations of ``base``'s load-bearing gates against every gate of
    ``retrain`` (both :func:`seed_readout` dicts), in cells and OGBench units."""
    if not radius > 0:
        raise ValueError(f"radius: must be > 0, got {radius!r}")
    ref = [g["xy"] for g in base["gates"] if not g["marginal"]]
    dev = np.asarray(matcher(ref, [g["xy"] for g in retrain["gates"]]), dtype=float)
    og = dev / UNITS.scale
    return dict(deviation=[float(v) for v in dev], deviation_ogbench=[float(v) for v in og],
                n_load_bearing=len(ref), n_within=int(np.sum(dev <= radius)),
                fraction_within=None if not ref else float(np.mean(dev <= radius)),
                fraction_within_2=None if not ref else float(np.mean(og <= PAPER_RADII[1])),
                median_ogbench=None if not ref else float(np.median(og)),
                all_within=bool(ref) and bool(np.all(dev <= radius)))


# =========================================================================== data
def _carriers(ctx):
    allow = ctx.mode != "quick"
    dplus, sha = load_dplus(ctx, EXP, allow_compute=allow)
    dplus = {k: v for k, v in dplus.items() if k[1] in TASKS}
    carriers = build_carriers(dplus, EXP, ctx, sha)
    return {t: carriers[(MAZE, t, "position")] for t in TASKS}, {t: sha[f"{MAZE}/{t}"] for t in TASKS}


def _config(seed: int):
    from topogates.embedding import EmbeddingConfig
    return replace(EmbeddingConfig(), seed=int(seed))


def seed_readout(ctx, carrier, seed: int, *, discover=discover_gates) -> dict:
    """ψθ (seed) on ``carrier`` → effective space → gates (JSON-able) + training metadata."""
    from topogates import embedding as E
    t0 = time.perf_counter()
    emb = E.train_embedding(carrier, _config(seed), cache_dir=ctx.cache_dir, log=ctx.log)
    t_train = time.perf_counter() - t0
    Z = E.effective_space(emb.model, carrier)
    ro = discover(carrier, space=Z)
    rep = emb.report
    return dict(seed=int(seed), m_eff=int(Z.shape[1]),
                gates=[dict(bin=int(g.bin), persistence=float(g.persistence),
                            xy=[float(v) for v in g.xy], marginal=bool(g.marginal)) for g in ro.gates],
                train=dict(steps=int(rep.steps), val_total=float(rep.val["total"])),
                _seconds=dict(train=t_train, optimisation=float(rep.seconds), total=time.perf_counter() - t0,
                              from_cache=bool(getattr(rep, "from_cache", False))))


_MEMO: dict = {}


def _readouts(ctx, tasks, discover=discover_gates, seeds=SEEDS) -> dict:
    """{task: [readout per seed of ``seeds``]}; memoised per (cache dir, task, seed) for
    the default ``discover`` (training is deterministic and checkpoints content-keyed)."""
    carriers, _ = _carriers(ctx)
    out = {}
    for t in tasks:
        rows = []
        for s in seeds:
            key = (str(ctx.cache_dir), t, s)
            if discover is discover_gates and key in _MEMO:
                rows.append(_MEMO[key])
                continue
            ctx.log(f"T3.seed: medium task {t}, ψθ seed {s}")
            r = seed_readout(ctx, carriers[t], s, discover=discover)
            if discover is discover_gates:
                _MEMO[key] = r
            rows.append(r)
        out[t] = rows
    return out


def task_summary(rows: list, *, radius: float = RADIUS, matcher=nearest_deviation,
                 retrain_rows: list | None = None) -> dict:
    """Seed-0 gates of ``rows`` against each retrain (of ``retrain_rows``, default ``rows``)."""
    other = rows if retrain_rows is None else retrain_rows
    base = rows[0]
    return dict(seeds=[{k: v for k, v in r.items() if not k.startswith("_")} for r in rows],
                retrains={str(o["seed"]): relocalization(base, o, radius=radius, matcher=matcher)
                          for o in other[1:]})


def _pin(summ: dict) -> dict | None:
    """First (retrain, seed-0 load-bearing gate) with δ > radius on the verdict task."""
    base = [g for g in summ["seeds"][0]["gates"] if not g["marginal"]]
    for s, rel in summ["retrains"].items():
        for g, d in zip(base, rel["deviation"]):
            if d > RADIUS:
                return dict(maze=MAZE, task=VERDICT_TASK, retrain_seed=int(s), gate_xy=g["xy"],
                            gate_bin=g["bin"], deviation=float(d),
                            deviation_ogbench=float(d / UNITS.scale), radius=RADIUS)
    return None


# =========================================================================== registry
@registry_writer("t3_seed_robustness",
                 description="T3 seed axis: gates of ψθ retrains (seeds 0,1,2) on medium tasks 2, 5")
def write_t3_seed(ctx):
    rd = _readouts(ctx, TASKS)
    _, sha = _carriers(ctx)
    tasks = {str(t): task_summary(rd[t]) for t in TASKS}
    return RegistryPayload(
        values=dict(maze=MAZE, gate_radius=RADIUS, paper_gate_radii_ogbench=list(PAPER_RADII),
                    tasks=tasks, counterexample=_pin(tasks[str(VERDICT_TASK)])),
        config=dict(experiment=EXP.key(), seeds=list(SEEDS), embedding=_config(0).to_json(),
                    estimator="bulk", matcher="nearest_deviation (all retrain survivors)",
                    discover="topogates.gates.discover_gates(defaults)"),
        seeds=list(SEEDS), data_sha256={str(t): sha[t] for t in TASKS}, tolerances={})


def _drift(frozen: dict, live: dict) -> list:
    """Paths where the live summary differs from the frozen one (xy/deviations to XY_ATOL)."""
    bad = []
    for fs, ls in zip(frozen["seeds"], live["seeds"]):
        if len(fs["gates"]) != len(ls["gates"]) or any(
                a["marginal"] != b["marginal"] or not np.allclose(a["xy"], b["xy"], atol=XY_ATOL)
                for a, b in zip(fs["gates"], ls["gates"])):
            bad.append(f"seed {fs['seed']}: gates")
    if len(frozen["seeds"]) != len(live["seeds"]):
        bad.append("seeds")
    for s, fr in frozen["retrains"].items():
        lr = live["retrains"].get(s)
        if lr is None or len(lr["deviation"]) != len(fr["deviation"]) or not np.allclose(
                lr["deviation"], fr["deviation"], atol=XY_ATOL):
            bad.append(f"retrain {s}: deviations")
    return bad


def _confirm(pin: dict, summ: dict) -> tuple[bool, str]:
    """The pinned gate is a live seed-0 load-bearing gate and its live δ exceeds the radius."""
    base = [g for g in summ["seeds"][0]["gates"] if not g["marginal"]]
    idx = [i for i, g in enumerate(base) if np.allclose(g["xy"], pin["gate_xy"], atol=XY_ATOL)]
    if not idx:
        return False, "the pinned gate is not a live seed-0 load-bearing gate"
    rel = summ["retrains"].get(str(pin["retrain_seed"]))
    if rel is None:
        return False, "the pinned retrain was not run"
    d = rel["deviation"][idx[0]]
    if not d > pin["radius"]:
        return False, f"live deviation {d:.4f} ≤ radius {pin['radius']}"
    return True, f"live deviation {d:.4f} cells = {d / UNITS.scale:.3f} OGBench > radius"


# =========================================================================== claim
@claim("T3.seed_robustness", kind="E", paper="rem:t3-constants (Field dependence, seed axis)",
       statement="under two fresh retrains of ψθ every seed-0 load-bearing gate (medium task 2) re-localizes within the gate radius (1.5 OGBench units); median xy deviation 0.17/0.27 (task 5: 0.21/0.385)",
       code=("topogates.embedding.train_embedding", "topogates.embedding.effective_space",
             "topogates.gates.discover_gates", "theorems.t3_seed.relocalization"),
       registry="t3_seed_robustness", reference=REFERENCE, tolerance=REF_TOL)
def t3_seed_robustness(ctx, *, discover=discover_gates, matcher=nearest_deviation,
                       retrain_task: dict | None = None):
    """``retrain_task`` maps a task to the task whose retrains it is compared against
    (default: itself; a test injects another task's gates)."""
    ctx.require("torch")
    try:
        frozen = read_registry("t3_seed_robustness", registry_dir=ctx.registry_dir).values
    except Exception as exc:  # noqa: BLE001 - missing / invalid registry
        return Evidence(passed=False, measured=f"registry unreadable: {exc}", tried="nothing")
    live_tasks = (VERDICT_TASK,) if ctx.quick else TASKS
    retrain_task = dict(retrain_task or {})
    rd = _readouts(ctx, live_tasks, discover)
    extra = sorted({retrain_task[t] for t in live_tasks if retrain_task.get(t, t) != t} - set(live_tasks))
    if extra:  # another task's retrains only (seeds 1, 2) are needed
        rd.update({t: [None, *rows] for t, rows in _readouts(ctx, extra, discover, SEEDS[1:]).items()})
    summ, drift, seconds = {}, [], {}
    for t in TASKS:
        if t in live_tasks:
            summ[str(t)] = task_summary(rd[t], matcher=matcher, retrain_rows=rd[retrain_task.get(t, t)])
            drift += [f"task {t} {p}" for p in _drift(frozen["tasks"][str(t)], summ[str(t)])]
            seconds[str(t)] = [r["_seconds"] for r in rd[t]]
        else:
            summ[str(t)] = frozen["tasks"][str(t)]
    measured = {t: [summ[t]["retrains"][str(s)]["median_ogbench"] for s in SEEDS[1:]] for t in summ}
    agrees = all(within(measured[t][i], REFERENCE[t][i], REF_TOL["atol"])
                 for t in REFERENCE for i in range(2) if measured[t][i] is not None)
    details = dict(
        per_task={t: dict(m_eff=[r["m_eff"] for r in s["seeds"]],
                          train_steps=[r["train"]["steps"] for r in s["seeds"]],
                          n_gates=[len(r["gates"]) for r in s["seeds"]],
                          **{f"retrain_{k}": dict(deviation_ogbench=v["deviation_ogbench"],
                                                  fraction_within=v["fraction_within"],
                                                  fraction_within_2=v["fraction_within_2"],
                                                  median_ogbench=v["median_ogbench"])
                             for k, v in s["retrains"].items()})
                  for t, s in summ.items()},
        live_tasks=list(live_tasks), seconds=seconds, gate_radius_cells=RADIUS)
    tried = (f"medium tasks {list(TASKS)} (live: {list(live_tasks)}), ψθ seeds {list(SEEDS)}, "
             f"default EmbeddingConfig (≤ 2000 steps, early stopping, 1 thread)")
    if drift:
        return Evidence(passed=False, measured=f"live readout differs from the frozen registry: {drift}",
                        tried=tried, reference=REFERENCE, tolerance=REF_TOL, agrees=agrees,
                        details=details)
    v = summ[str(VERDICT_TASK)]
    holds = all(r["all_within"] for r in v["retrains"].values())
    if holds:
        return Evidence(passed=True, measured=measured, tried=tried, reference=REFERENCE,
                        tolerance=REF_TOL, agrees=agrees, details=details)
    pin = frozen.get("counterexample")
    if pin is None:
        return Evidence(passed=False, measured="statement fails live but no counterexample is pinned",
                        tried=tried, details=details)
    ok, why = _confirm(pin, v)
    if not ok:
        return Evidence(passed=False, measured=f"pinned counterexample no longer refutes: {why}",
                        tried=tried, counterexample=pin, details=details)
    return Evidence(passed=False, refuted=True, counterexample=pin, explanation=EXPLANATION,
                    measured=measured, tried=tried + f"; pinned counterexample re-checked: {why}",
                    reference=REFERENCE, tolerance=REF_TOL, agrees=agrees, details=details)
