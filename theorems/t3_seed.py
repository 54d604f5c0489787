r"""T3 seed axis: do the load-bearing gates re-localize under fresh retrains of ψθ?

Paper: ``rem:t3-constants``, "Field dependence (seed axis)": under two fresh retrains of
ψθ "the load-bearing gate set is reproducible: all five task-2 gates re-localize under
both retrains (median xy deviation 0.17/0.27) and the task-5 core gates re-localize at
6/8 and 8/8 (0.21/0.385), far inside the gate radius (1.5–2.0)" (OGBench units).

Pipeline (everything reused, nothing copied)::

    D⁺, position carrier  (theorems.pointmaze_data.load_dplus / build_carriers, as t3_gates)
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
* **Verdict** (fixed before the 8-retrain sweep was first run; the earlier 2-retrain form
  gave 1 of 2 and its verdict moved with the CPU's kernels, issue #13). The paper's
  evidence is two retrains; a verdict that a second machine can reproduce needs more. On
  the verdict task (medium task 2) ψθ is retrained under seeds 1–8 (:data:`VERDICT_SEEDS`)
  and X = the number of retrains in which *every* seed-0 load-bearing gate re-localizes
  within the gate radius. Read as "a fresh retrain re-localizes the load-bearing set more
  often than not" (p > 1/2; the paper gives no rate, this reading is ours), with exact
  one-sided binomial tests at α = 0.05 (``scipy.stats.binomtest``): PASS when X is
  significantly above K/2 (X ≥ 7 of 8) *and* the control below does not pass; REFUTED when
  X is significantly below (X ≤ 1 of 8); otherwise INCONCLUSIVE (not significant). The
  Clopper–Pearson interval of p is reported.
* **Control** (the same rule on input where the statement should fail): every retrain's
  gate set is replaced by the same number of gates at shells drawn uniformly from the
  measured, non-trivial shells of the carrier (:data:`N_NULL` draws per retrain; a gate's xy
  is its shell's median, so the null gates sit where real gates could). The control
  discriminates when the rule does not PASS on it. A verdict other than PASS carries the
  positive control instead (:func:`planted_control`: the seed-0 load-bearing gates planted
  back into every real retrain at :data:`PLANT_OFFSET` × the gate radius, seeded directions;
  the same rule must PASS there); both are in the details.
* **Load-bearing** = not elbow-tied under ``topogates.gates.elbow_tied`` (default rule
  "tie", factor 2). The paper's literal reading (pers == τ) and tie factors 1.5 and 3 are
  re-derived from each seed-0 readout's τ and sub-threshold maximum and reported beside the
  verdict (not in ``--quick``: the registry does not store them).
* **Frozen vs live.** When the live numerics (``topogates.numerics.numerics_key``) equal the
  ones the registry was frozen under, the live readout is expected to equal the frozen one
  (xy to :data:`XY_ATOL`) and that is reported; a different readout is information, never a
  FAIL by itself (another libm or build can move bits under the same key). Otherwise, or then, (another CPU
  capability, BLAS or platform) a retrain is a draw from the same seed-to-seed
  distribution, so the comparison is of outcomes: the live and frozen counts X (and the
  pooled number of re-localized gates) must be consistent under Fisher's exact test at
  α = 0.01; the tolerance is derived from the binomial retrain-to-retrain spread, and the
  weight difference is reported, never a FAIL by itself.
* Task 5, where the paper itself reports 6/8 and 8/8, is measured on seeds 0–2 and reported;
  it does not enter the verdict. ``--quick`` reads the frozen registry and trains nothing.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from scipy import stats

from theorems.claims import Evidence, claim, within
from theorems.pointmaze_data import Experiment, build_carriers, load_dplus
from theorems.stats import proportion_ci
from theorems.store import RegistryPayload, checkpoint_cache, read_registry, registry_writer
from topogates.envs.pointmaze import UNITS
from topogates.gates import MARGINAL_READINGS, TIE_FACTOR, discover_gates, elbow_tied
from topogates.numerics import key_from_info, numerics_key
from topogates.shells import shell_assign

__all__ = ["nearest_deviation", "relocalization", "seed_readout", "task_summary",
           "retrain_statistic", "decide", "null_control", "outcome_consistency", "planted_control",
           "marginal_readings",
           "TASKS", "SEEDS", "VERDICT_SEEDS", "VERDICT_TASK"]

MAZE = "medium"
TASKS = (2, 5)
SEEDS = (0, 1, 2)               # task 5 (reported): seed 0 = the base field; 1, 2 = the retrains
VERDICT_TASK = 2
VERDICT_SEEDS = tuple(range(9))  # task 2 (the verdict): base 0 + 8 retrains
TASK_SEEDS = {2: VERDICT_SEEDS, 5: SEEDS}
PAPER_RADII = (1.5, 2.0)        # OGBench units (rem:t3-constants)
RADIUS = UNITS.gate_radius      # 1.5 OGBench units in cell units (0.375)
EXP = Experiment(mazes=(MAZE,), seeds=(0,), episodes=10, conditions=("position",))
XY_ATOL = 1e-4                  # same-numerics tolerance on gate xy / deviations (cells)
P0 = 0.5                        # the rate the verdict tests against (module docstring)
ALPHA = 0.05                    # one-sided exact binomial tests of the verdict
ALPHA_DRIFT = 0.01              # Fisher exact test, frozen vs live outcomes (other numerics)
N_NULL = 200                    # null draws per retrain (control)
NULL_SEED = 20261216            # the control's Generator seed (fixed)
PLANT_OFFSET = 0.5              # positive control: planted gates at this fraction of the gate radius
PLANT_TAG = 3                   # positive control: Generator seed = [ctx.seed, PLANT_TAG]
#: paper medians (OGBench units), task 2 then task 5, per retrain
REFERENCE = {"2": [0.17, 0.27], "5": [0.21, 0.385]}
#: fixed in advance: our field is not the paper's, agreement only in magnitude is asked
REF_TOL = {"atol": 0.25, "rtol": 0.0}

EXPLANATION = ("Over {K} fresh retrains of ψθ (same data and configuration, another seed) only "
               "{X} re-localize every seed-0 load-bearing gate of medium task 2 within the gate "
               "radius 1.5 OGBench units: significantly fewer than half (exact binomial "
               "p = {p:.3g}), so on this field the load-bearing gate set is not reproducible on the "
               "seed axis.")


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


def shell_sites(carrier, readout) -> dict:
    """Where a gate can sit: the xy median of every measured shell outside the trivial
    zones (``Gate.xy`` is exactly this median for the gate's shell). Field-independent:
    the shells are bins of the carrier's radial coordinate."""
    labels = shell_assign(carrier.radial, readout.edges)
    zone = set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"])
    bins = [b for b in np.flatnonzero(np.isfinite(readout.profile)) if int(b) not in zone]
    return {int(b): [float(v) for v in np.median(carrier.xy[labels == b], axis=0)] for b in bins}


def seed_readout(ctx, carrier, seed: int, *, discover=discover_gates) -> dict:
    """ψθ (seed) on ``carrier`` → effective space → gates (JSON-able) + training metadata."""
    from topogates import embedding as E
    t0 = time.perf_counter()
    emb = E.train_embedding(carrier, _config(seed), cache=checkpoint_cache(ctx.cache_dir), log=ctx.log)
    t_train = time.perf_counter() - t0
    Z = E.effective_space(emb.model, carrier)
    ro = discover(carrier, space=Z)
    rep = emb.report
    return dict(seed=int(seed), m_eff=int(Z.shape[1]),
                gates=[dict(bin=int(g.bin), persistence=float(g.persistence),
                            xy=[float(v) for v in g.xy], marginal=bool(g.marginal)) for g in ro.gates],
                train=dict(steps=int(rep.steps), val_total=float(rep.val["total"])),
                _tau=float(ro.tau), _below_max=ro.below_max,   # the marginal readings (not stored)
                _sites=shell_sites(carrier, ro) if seed == 0 else None,
                _seconds=dict(train=t_train, optimisation=float(rep.seconds), total=time.perf_counter() - t0,
                              from_cache=bool(getattr(rep, "from_cache", False))))


_MEMO: dict = {}


def _readouts(ctx, tasks, discover=discover_gates, seeds=None) -> dict:
    """{task: [readout per seed]} (``seeds`` default :data:`TASK_SEEDS`); memoised per
    (cache dir, numerics, task, seed) for the default ``discover`` (training is deterministic
    under fixed numerics and checkpoints are content-keyed)."""
    carriers, _ = _carriers(ctx)
    nk = tuple(sorted(numerics_key().items()))
    from theorems.training import prefetch_embeddings   # the retrains side by side (cold cache)
    prefetch_embeddings(ctx, [(carriers[t], _config(s)) for t in tasks
                              for s in (TASK_SEEDS[t] if seeds is None else seeds)
                              if (str(ctx.cache_dir), nk, t, s) not in _MEMO])
    out = {}
    for t in tasks:
        rows = []
        for s in (TASK_SEEDS[t] if seeds is None else seeds):
            key = (str(ctx.cache_dir), nk, t, s)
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


# =========================================================================== statistics
def retrain_statistic(summ: dict) -> dict:
    """X = #retrains re-localizing every load-bearing gate, K retrains, pooled gate counts."""
    rel = list(summ["retrains"].values())
    K = len(rel)
    X = sum(bool(r["all_within"]) for r in rel)
    gates = sum(r["n_load_bearing"] for r in rel)
    within_ = sum(r["n_within"] for r in rel)
    return dict(X=int(X), K=int(K), gates=int(gates), gates_within=int(within_),
                n_load_bearing=int(rel[0]["n_load_bearing"]) if rel else 0)


def decide(X: int, K: int, *, p0: float = P0, alpha: float = ALPHA) -> dict:
    """The verdict rule of the module docstring: exact one-sided binomial tests of X ~ Bin(K, p)
    against p0; 'above' / 'below' / 'not significant', with the Clopper–Pearson 95% interval."""
    if K < 1:
        return dict(decision="no retrains", p_above=None, p_below=None, ci95=None)
    up = stats.binomtest(X, K, p0, alternative="greater").pvalue
    lo = stats.binomtest(X, K, p0, alternative="less").pvalue
    ci = proportion_ci(X, K, 0.95, "exact")
    decision = "above" if up < alpha else ("below" if lo < alpha else "not significant")
    return dict(decision=decision, p_above=float(up), p_below=float(lo),
                ci95=list(ci), p0=p0, alpha=alpha)


def null_control(summ: dict, sites: dict, *, radius: float = RADIUS, matcher=nearest_deviation,
                 n_null: int = N_NULL, seed: int = NULL_SEED) -> dict:
    """The rule on null retrains: each retrain's gates replaced by as many gates at shells
    drawn uniformly (without replacement) from ``sites``. Returns the null rate of
    'every load-bearing gate re-localizes' and the rule's decision on a null of K retrains
    at that rate (the expected count, rounded)."""
    rng = np.random.default_rng(seed)
    base = summ["seeds"][0]
    ref = [g["xy"] for g in base["gates"] if not g["marginal"]]
    site_xy = np.asarray(list(sites.values()), dtype=float)
    hits, n = 0, 0
    for row in summ["seeds"][1:]:
        k = min(len(row["gates"]), len(site_xy))
        for _ in range(n_null):
            pick = site_xy[rng.choice(len(site_xy), size=k, replace=False)] if k else np.zeros((0, 2))
            dev = np.asarray(matcher(ref, pick), dtype=float)
            hits += bool(ref) and bool(np.all(dev <= radius))
            n += 1
    rate = hits / n if n else float("nan")
    K = len(summ["seeds"]) - 1
    null_X = int(round(rate * K)) if n else 0
    d = decide(null_X, K)
    return dict(what=f"each retrain's gates replaced by as many random shell sites ({n_null} draws per "
                     f"retrain, {len(site_xy)} measured non-trivial shells)",
                result=dict(null_rate=rate, expected_X=null_X, K=K, decision=d["decision"]),
                discriminates=bool(d["decision"] != "above"))


def planted_control(summ: dict, sites: dict | None, rng, *, radius: float = RADIUS, matcher=nearest_deviation,
                    offset: float = PLANT_OFFSET, null: dict | None = None) -> dict:
    """Positive control: the verdict rule on retrains where the statement holds by
    construction. Each real retrain's gate set gets every seed-0 load-bearing gate planted
    back at ``offset`` × ``radius`` in a direction drawn by ``rng``; the rule (exact binomial
    test of X *and* the random-site null of :func:`null_control` not passing) must PASS.
    ``sites`` None (``--quick``: no shell sites in the registry): the null part is ``null``,
    the stored control of the real retrains."""
    base = summ["seeds"][0]
    ref = [g for g in base["gates"] if not g["marginal"]]
    seeds = [base]
    for row in summ["seeds"][1:]:
        ang = rng.uniform(0.0, 2.0 * np.pi, size=len(ref))
        moved = [dict(g, xy=[g["xy"][0] + offset * radius * float(np.cos(a)), g["xy"][1] + offset * radius * float(np.sin(a))],
                      marginal=False) for g, a in zip(ref, ang)]
        seeds.append(dict(row, gates=list(row["gates"]) + moved))
    planted = task_summary(seeds, radius=radius, matcher=matcher)
    stat = retrain_statistic(planted)
    dec = decide(stat["X"], stat["K"])
    nul = null_control(planted, sites, radius=radius, matcher=matcher) if sites is not None else null
    holds = dec["decision"] == "above" and bool(nul and nul["discriminates"])
    return dict(what=f"positive control (the claim is not a PASS): every real retrain's gate set with the seed-0 "
                     f"load-bearing gates planted back at {offset} × the gate radius (seeded directions); the same "
                     f"rule (binomial test of X and the random-site null) must pass there"
                     + ("" if sites is not None else "; --quick: the null part is the stored control of the real "
                                                     "retrains (no shell sites in the registry)"),
                result=dict(X=stat["X"], K=stat["K"], decision=dec["decision"],
                            null_decision=None if not nul else nul["result"]["decision"]),
                discriminates=bool(holds))


def marginal_readings(pairs: dict, *, radius: float = RADIUS, matcher=nearest_deviation) -> dict | None:
    """The seed statistic under every reading of ``topogates.gates.MARGINAL_READINGS``:
    ``pairs`` = {task: (rows, retrain_rows)} as the claim compares them; the seed-0 gates'
    marginal flags are re-derived from the readout's τ and sub-threshold maximum (``_tau``,
    ``_below_max`` of :func:`seed_readout`; not stored, so None in ``--quick``)."""
    out = {}
    for t, (rows, retr) in pairs.items():
        base = rows[0]
        if "_tau" not in base:
            return None
        per = {}
        for name, (rule, tf) in MARGINAL_READINGS.items():
            b = dict(base, gates=[dict(g, marginal=elbow_tied(g["persistence"], base["_tau"], base["_below_max"],
                                                              rule=rule, tie_factor=tf)) for g in base["gates"]])
            st = retrain_statistic(task_summary([b, *rows[1:]], radius=radius, matcher=matcher,
                                                retrain_rows=[b, *retr]))
            per[name] = dict(n_load_bearing=st["n_load_bearing"], X=st["X"], K=st["K"],
                             gates_within=f"{st['gates_within']}/{st['gates']}",
                             decision=decide(st["X"], st["K"])["decision"])
        out[str(t)] = per
    return out


def outcome_consistency(frozen_stat: dict, live_stat: dict, *, alpha: float = ALPHA_DRIFT) -> dict:
    """Frozen vs live under other numerics: Fisher's exact test on X/K and on the pooled
    re-localized gates; consistent when both p ≥ alpha (the binomial seed spread)."""
    def fisher(a, n, b, m):
        if n == 0 or m == 0:
            return 1.0
        return float(stats.fisher_exact([[a, n - a], [b, m - b]]).pvalue)
    p_x = fisher(frozen_stat["X"], frozen_stat["K"], live_stat["X"], live_stat["K"])
    p_g = fisher(frozen_stat["gates_within"], frozen_stat["gates"],
                 live_stat["gates_within"], live_stat["gates"])
    return dict(p_retrains=p_x, p_gates=p_g, alpha=alpha, consistent=bool(p_x >= alpha and p_g >= alpha),
                tolerance=("Fisher exact test at alpha=0.01 of the frozen and live counts: retrains that "
                           "re-localize every gate (X of K) and re-localized gates pooled over retrains; "
                           "derived from the binomial retrain-to-retrain spread"))


def _pin(summ: dict, stat: dict, dec: dict) -> dict:
    """Counterexample of a statistical refutation: the count and, per retrain, its worst gate."""
    worst = {s: dict(max_deviation_ogbench=float(max(r["deviation_ogbench"])) if r["deviation_ogbench"] else None,
                     all_within=bool(r["all_within"])) for s, r in summ["retrains"].items()}
    return dict(maze=MAZE, task=VERDICT_TASK, X=stat["X"], K=stat["K"], p_below=dec["p_below"],
                radius=RADIUS, radius_ogbench=PAPER_RADII[0], per_retrain=worst)


# =========================================================================== registry
@registry_writer("t3_seed_robustness",
                 description="T3 seed axis: gates of ψθ retrains (task 2: seeds 0–8; task 5: 0–2) on medium")
def write_t3_seed(ctx):
    rd = _readouts(ctx, TASKS)
    carriers, sha = _carriers(ctx)
    tasks = {str(t): task_summary(rd[t]) for t in TASKS}
    v = tasks[str(VERDICT_TASK)]
    stat = retrain_statistic(v)
    return RegistryPayload(
        values=dict(maze=MAZE, gate_radius=RADIUS, paper_gate_radii_ogbench=list(PAPER_RADII),
                    tasks=tasks, statistic=stat, decision=decide(stat["X"], stat["K"]),
                    control=null_control(v, rd[VERDICT_TASK][0]["_sites"])),
        config=dict(experiment=EXP.key(), seeds={str(t): list(TASK_SEEDS[t]) for t in TASKS},
                    embedding=_config(0).to_json(), estimator="bulk",
                    matcher="nearest_deviation (all retrain survivors)",
                    discover="topogates.gates.discover_gates(defaults)",
                    rule=dict(p0=P0, alpha=ALPHA, n_null=N_NULL, null_seed=NULL_SEED)),
        seeds={str(t): list(TASK_SEEDS[t]) for t in TASKS}, data_sha256={str(t): sha[t] for t in TASKS},
        tolerances={})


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


def _frozen_numerics(frozen_doc) -> dict | None:
    info = (frozen_doc.provenance or {}).get("numerics")
    return key_from_info(info) if isinstance(info, dict) else None


_NO_RUN = {"what": "no control: the frozen registry could not be read, so nothing was checked (this FAIL is "
                   "about the registry file, not the statement)", "result": None, "discriminates": False}


# =========================================================================== claim
@claim("T3.seed_robustness", kind="E", paper="rem:t3-constants (Field dependence, seed axis)",
       statement="under fresh retrains of ψθ every seed-0 load-bearing gate (medium task 2) re-localizes within the gate radius (1.5 OGBench units); median xy deviation 0.17/0.27 (task 5: 0.21/0.385)",
       code=("topogates.embedding.train_embedding", "topogates.embedding.effective_space",
             "topogates.gates.discover_gates", "theorems.t3_seed.relocalization",
             "theorems.t3_seed.decide", "theorems.t3_seed.null_control"),
       registry="t3_seed_robustness", reference=REFERENCE, tolerance=REF_TOL,
       tolerance_reason="our field is not the paper's: agreement in magnitude only (±0.25 OGBench units)",
       node="rem:t3-constants", proof_uses=("lem:gate-valley", "lem:false-valley"))
def t3_seed_robustness(ctx, *, discover=discover_gates, matcher=nearest_deviation,
                       retrain_task: dict | None = None):
    """``retrain_task`` maps a task to the task whose retrains it is compared against
    (default: itself; a test injects another task's gates)."""
    ctx.require("torch")
    try:
        doc = read_registry("t3_seed_robustness", registry_dir=ctx.registry_dir)
    except Exception as exc:  # noqa: BLE001 - missing / invalid registry
        return Evidence(passed=False, measured=f"registry unreadable: {exc}", tried="nothing", control=_NO_RUN)
    frozen = doc.values
    if "statistic" not in frozen:
        return Evidence(passed=False, measured="registry predates the retrain statistic; regenerate "
                        "it (python verify.py --regenerate t3_seed_robustness)", tried="nothing", control=_NO_RUN)
    live_nk, frozen_nk = numerics_key(), _frozen_numerics(doc)
    same_numerics = frozen_nk is not None and frozen_nk == live_nk
    retrain_task = dict(retrain_task or {})
    problems, comparison, seconds = [], {}, {}
    pairs = None
    if ctx.quick:
        summ = {t: frozen["tasks"][t] for t in frozen["tasks"]}
        sites = None
        live_txt = "--quick: frozen registry only (no retraining)"
    else:
        rd = _readouts(ctx, TASKS, discover)
        extra = sorted({retrain_task[t] for t in TASKS if retrain_task.get(t, t) != t} - set(TASKS))
        if extra:
            rd.update(_readouts(ctx, extra, discover, SEEDS))
        summ, pairs = {}, {}
        for t in TASKS:
            src = rd[retrain_task.get(t, t)]
            rows = rd[t]
            retr = [r for r in src[1:] if r["seed"] in TASK_SEEDS[t]]
            summ[str(t)] = task_summary(rows, matcher=matcher, retrain_rows=[rows[0], *retr])
            pairs[str(t)] = (rows, retr)
            seconds[str(t)] = [r["_seconds"] for r in rows]
        sites = rd[VERDICT_TASK][0]["_sites"]
        live_stat = retrain_statistic(summ[str(VERDICT_TASK)])
        drift = [f"task {t} {p}" for t in summ for p in _drift(frozen["tasks"][t], summ[t])] \
            if same_numerics else []
        if same_numerics and not drift:
            comparison = dict(mode="same numerics as the frozen run: the readout is identical", drift=[])
        else:
            # other numerics, or the same numerics key and still other bits (libm, another
            # build): a retrain is a draw from the retrain distribution; compare outcomes
            cons = outcome_consistency(frozen["statistic"], live_stat)
            comparison = dict(mode=("same numerics key, yet another readout (information): outcomes compared"
                                    if same_numerics else
                                    "other numerics than the frozen run: outcomes (weights differ, reported only)"),
                              frozen_numerics=frozen_nk, live_numerics=live_nk, drift=drift,
                              frozen=frozen["statistic"], live=live_stat, **cons)
            if live_stat["K"] != frozen["statistic"]["K"] or \
                    sorted(summ[str(VERDICT_TASK)]["retrains"]) != sorted(frozen["tasks"][str(VERDICT_TASK)]["retrains"]):
                problems.append(f"the live retrains {sorted(summ[str(VERDICT_TASK)]['retrains'])} are not the "
                                f"frozen ones {sorted(frozen['tasks'][str(VERDICT_TASK)]['retrains'])}")
            elif not cons["consistent"]:
                problems.append(f"live outcomes inconsistent with the frozen ones beyond the seed spread: "
                                f"frozen X={frozen['statistic']['X']}/{frozen['statistic']['K']}, "
                                f"live X={live_stat['X']}/{live_stat['K']} (Fisher p={cons['p_retrains']:.3g}); "
                                f"gates {frozen['statistic']['gates_within']}/{frozen['statistic']['gates']} vs "
                                f"{live_stat['gates_within']}/{live_stat['gates']} (p={cons['p_gates']:.3g})")
        live_txt = comparison["mode"]
    v = summ[str(VERDICT_TASK)]
    stat = retrain_statistic(v)
    dec = decide(stat["X"], stat["K"])
    negative = null_control(v, sites, matcher=matcher) if sites is not None else frozen["control"]
    positive = planted_control(v, sites, np.random.default_rng([ctx.seed, PLANT_TAG]), matcher=matcher,
                               null=frozen["control"])
    readings = marginal_readings(pairs, matcher=matcher) if pairs is not None else None
    # the stored numbers the verdict rests on, re-derived from the stored readouts every run
    f_stat = retrain_statistic(frozen["tasks"][str(VERDICT_TASK)])
    for key, fresh in (("statistic", f_stat), ("decision", decide(f_stat["X"], f_stat["K"]))):
        if frozen[key] != fresh:
            problems.append(f"$.values.{key}: stored {frozen[key]!r}, re-derived from the stored "
                            f"readouts {fresh!r}")
    measured = {t: [summ[t]["retrains"][str(s)]["median_ogbench"] for s in SEEDS[1:]] for t in summ}
    agrees = all(within(measured[t][i], REFERENCE[t][i], REF_TOL["atol"])
                 for t in REFERENCE for i in range(2) if measured[t][i] is not None)
    details = dict(
        per_task={t: dict(m_eff=[r["m_eff"] for r in s["seeds"]],
                          train_steps=[r["train"]["steps"] for r in s["seeds"]],
                          n_gates=[len(r["gates"]) for r in s["seeds"]],
                          retrains={k: dict(deviation_ogbench=x["deviation_ogbench"],
                                            fraction_within=x["fraction_within"],
                                            all_within=x["all_within"],
                                            median_ogbench=x["median_ogbench"])
                                    for k, x in s["retrains"].items()})
                  for t, s in summ.items()},
        statistic=stat, decision=dec, frozen_vs_live=comparison, seconds=seconds,
        gate_radius_cells=RADIUS, numerics=live_nk, negative_control=negative, positive_control=positive,
        marginal_readings=readings if readings is not None else
        "--quick: not re-derived (the registry stores no τ / sub-threshold maximum per seed)",
        marginal_rule=f"topogates.gates.elbow_tied, rule 'tie', tie_factor {TIE_FACTOR}")
    shown = {"X (retrains re-localizing every gate) / K": f"{stat['X']}/{stat['K']}",
             "p CI95": [round(c, 3) for c in dec["ci95"]], "decision vs p0=1/2": dec["decision"],
             "median deviation (OGBench), retrains 1, 2": measured, "frozen vs live": live_txt,
             "marginal readings (task 2 X/K, load-bearing seed-0 gates; task 5 load-bearing)":
                 "n/a in --quick" if readings is None else
                 {n: f"{readings[str(VERDICT_TASK)][n]['X']}/{readings[str(VERDICT_TASK)][n]['K']}, "
                     f"{readings[str(VERDICT_TASK)][n]['n_load_bearing']} gates ({readings[str(VERDICT_TASK)][n]['decision']}); "
                     f"task 5: {readings['5'][n]['n_load_bearing']}" for n in MARGINAL_READINGS}}
    tried = (f"medium task 2: ψθ seeds {list(VERDICT_SEEDS)} (8 retrains); task 5: seeds {list(SEEDS)}; "
             f"default EmbeddingConfig (≤ 2000 steps, early stopping, 1 thread); control: "
             f"{N_NULL} null gate sets per retrain")
    # a would-be PASS carries the should-fail control; anything else the positive one
    control = negative if (dec["decision"] == "above" and not problems) else positive
    common = dict(tried=tried, reference=REFERENCE, tolerance=REF_TOL, agrees=agrees, details=details,
                  control=control)
    if problems:
        return Evidence(passed=False, measured={**shown, "problems": problems}, **common)
    if dec["decision"] == "above":
        if not negative["discriminates"]:
            return Evidence(passed=True, measured=shown, inconclusive=dict(
                category="cannot_discriminate",
                reason="the rule also passes on random gate sets of the same size: the gate radius "
                       "does not separate re-localization from chance here"), **common)
        return Evidence(passed=True, measured=shown, **common)
    if dec["decision"] == "below":
        return Evidence(passed=False, refuted=True, measured=shown, counterexample=_pin(v, stat, dec),
                        explanation=EXPLANATION.format(K=stat["K"], X=stat["X"], p=dec["p_below"]), **common)
    return Evidence(passed=False, measured=shown, inconclusive=dict(
        category="not_significant",
        reason=(f"{stat['X']} of {stat['K']} retrains re-localize every load-bearing gate: neither "
                f"significantly more nor fewer than half (one-sided exact binomial p = "
                f"{dec['p_above']:.3g} / {dec['p_below']:.3g}; CI95 of the rate "
                f"[{dec['ci95'][0]:.2f}, {dec['ci95'][1]:.2f}]); the retrain-to-retrain spread spans the verdict")),
        **common)
