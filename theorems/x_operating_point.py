"""X.operating_point: the ``app:regime`` table with the project's own values.

``app:regime`` registers, for each asymptotic bound of the paper, its value at the
experimental operating point and the source of its certification (theorem-covered or
measurement-covered). This module rebuilds that table, one row per bound in the paper's
order, from what this project measured:

======================  =========================================  ==========================
row                     operating-point value (ours)               certification (ours)
======================  =========================================  ==========================
T2 filter budget        c_k = k/ln P, P^{1−c_k/16} at our P         deleted / candidates, share
                                                                    connected, one-sided CP95
                                                                    per edge, wall crossings —
                                                                    ``pointmaze_success``
Filter non-vacuity      smallest k with c_k > 16, k used            the same edge audit
T4 spectral window      M, P_eff (``T4.second_moment``)             m̂_eff per λ₊ estimator
                                                                    (``T4.b.recovery``)
T3 separation           #gates with persistence ≥ Δ_shape + 4ε_env  elbow in a positive gap on
                        (``T3.constants`` × ``t3_gates``)          every task; ``T3.b.separation``
T3 Cheeger witness      max LHS, min RHS (``T3.c.cheeger``)         ratio LHS/RHS ≤ 1
T5 success factors      ε_plan, p_anchor (CP95), W̄1 (loose rule)   eq:t5 judged as ``T5.success``
                                                                    does (``eq_t5_cells``,
                                                                    ``eq_t5_decision``): vacuous
                                                                    where π̄ ≤ ℓ − 2ε_T2 ≤ 0
Net progress sign       median per-step net rate of r               median > 0 over every
                                                                    position-carrier episode
======================  =========================================  ==========================

Rows come from the frozen registries (``pointmaze_success``, ``anchoring``,
``t6_interface``, ``t3_gates``) and from the evidence of the claims named above
(``theorems.claims.result_of``: the result the runner already computed in this process,
else a fresh run). The paper's row is printed beside ours as a reference; it is **not**
compared as a number: the paper's operating point is AntMaze/PointMaze at P ≈ 6×10⁴ in
29-D OGBench units, ours is gymnasium-robotics PointMaze at P ≤ 4×10⁴ in cell units.
C_diam (``thm:t3-app`` (b)) is not measured: it needs the cross-section measure and the
intrinsic dimension in the same units as the component diameter, which our MVEE profile
(η̃-weighted state volumes of a shell of finite thickness) does not give; the row says so.

Each row has a ``status`` (``certified`` is kept as the boolean ``status == "certified"``):

* ``certified``: the bound applies at our operating point and our measurement certifies it;
* ``violated``: the bound applies (its premise holds, it is not vacuous) and the
  measurement does not certify it — a T4 row whose claim is REFUTED, a T2 audit that finds
  a wall crossing, a Cheeger ratio > 1, eq:t5 with SR < bound on a task where it is tested;
* ``not applicable (premise)``: the bound's premise is not met at our operating point (the
  T4 row when ``T4.b.recovery`` is INCONCLUSIVE (premise): the spectral window is empty);
* ``vacuous``: the bound holds trivially / says nothing at our sizes (the T5 row when eq:t5
  is vacuous on every position task: π̄ ≤ ℓ − 2ε_T2 < 0, as ``T5.success`` judges it);
* ``inconclusive (<category>)``: a claim the row rests on is INCONCLUSIVE for another
  category (not_significant, cannot_discriminate), passed through.

Verdict (issue #14): FAIL when a row cannot be built (a registry or a claim it rests on is
missing or malformed, or FAILs); REFUTED when some row is ``violated`` in its own regime
(the uncertified rows are the pinned counterexample, re-derived from the registries every
run); else INCONCLUSIVE when some row is premise-not-met, vacuous or inconclusive — category
``premise`` if any row's premise is not met, else ``vacuous`` if any row is vacuous, else the
first passed-through category — with every such row named in the reason; else PASS (every
row certified).

Control (:func:`table_control`, two-sided, on in-memory copies of the inputs): the same
table builder and verdict rule on an input where every premise is met and every
dependency PASSes (:func:`certified_input`: on our data ε_T2 := ℓ/4 on the position tasks
and the INCONCLUSIVE dependencies read as PASS) must PASS, and from there each value of
:data:`MOVES` moved across its bound must REFUTE exactly the rows resting on it.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any, Callable

import numpy as np

from theorems.claims import INCONCLUSIVE_CATEGORIES, Evidence, Verdict, claim, result_of
from theorems.stats import cp_upper
from theorems.t2_filter import K, filter_budget

__all__ = ["PAPER_ROWS", "ROW_NAMES", "operating_point_table", "x_operating_point"]

#: the paper's app:regime table, verbatim (reference only; never compared as numbers)
PAPER_ROWS = {
    "T2 filter budget": ("c_k=1.09; 2.8×10⁴",
                         "Measured: 0/420292 deleted; 100% connected; CP95 7.1×10⁻⁶/edge"),
    "Filter non-vacuity": ("Requires k≥178; used k=12", "Measured by the same edge audit"),
    "T4 spectral window": ("M from checkpoint norms; P_eff∼10²–10³",
                           "Measured m_eff=3; raw spectrum: jacobian_spectrum.json"),
    "T3 separation": ("Sufficient constant: 0/20; C_diam=1.92", "Elbow-in-gap rule: 20/20 detected"),
    "T3 Cheeger witness": ("Left ≤0.072; right ≥0.081",
                           "Structural theorem; empirical ratio ≤0.89; cheeger_witness.json"),
    "T5 success factors": ("ε_plan=0; p_anchor=0; W̄1=10.35", "Measured fill-ins (rem:t5-numeric)"),
    "Net progress sign": ("Median rate 0.103>0 per step", "Frame-wise r traces of 12 rollouts"),
}
ROW_NAMES = tuple(PAPER_ROWS)

#: claims whose evidence the table rests on
DEPENDS = ("T2.operating_point", "T3.b.separation", "T3.c.cheeger", "T3.constants",
           "T4.b.recovery", "T4.second_moment", "T5.success")


class TableError(ValueError):
    """A row cannot be built: a source is missing or malformed (verdict FAIL)."""


def _get(doc: Any, *path: str, where: str) -> Any:
    cur = doc
    for p in path:
        if not isinstance(cur, dict) or p not in cur:
            raise TableError(f"{where}: missing field {'.'.join(path)!r}")
        cur = cur[p]
    return cur


CERTIFIED, VIOLATED, PREMISE, VACUOUS = "certified", "violated", "not applicable (premise)", "vacuous"


def _row(name: str, value: dict, certification: dict, certified, sources: list[str],
         note: str = "") -> dict:
    """``certified``: a bool (certified / violated) or a status string (module docstring)."""
    status = certified if isinstance(certified, str) else (CERTIFIED if certified else VIOLATED)
    paper_value, paper_cert = PAPER_ROWS[name]
    return dict(bound=name, value=value, certification=certification, certified=status == CERTIFIED,
                status=status, sources=sources, paper_value=paper_value, paper_certification=paper_cert,
                note=note)


def _claim_status(result) -> str:
    """A row's status from the verdict of the claim it rests on."""
    if result.verdict is Verdict.PASS:
        return CERTIFIED
    if result.verdict is Verdict.INCONCLUSIVE:
        cat = (result.evidence.inconclusive or {}).get("category")
        return {"premise": PREMISE, "vacuous": VACUOUS}.get(cat, f"inconclusive ({cat})")
    return VIOLATED


def _second_backend_result(cid: str, ctx):
    """``result_of`` for the table: a claim on both PointMaze backends (theorems.backends) is
    read as its gymnasium-robotics result, the backend whose registries (pointmaze_success,
    anchoring, t3_gates, t6_interface) this table reads beside it."""
    from theorems.backends import SECOND, project
    return project(result_of(cid, ctx), SECOND)


def _measured(result, cid: str) -> Any:
    if result.evidence is None or result.verdict in (Verdict.SKIP, Verdict.TODO):
        raise TableError(f"{cid}: no evidence ({result.verdict.value}"
                         f"{': ' + result.error if result.error else ''})")
    if result.verdict is Verdict.FAIL:
        raise TableError(f"{cid} FAILs ({result.error or result.evidence.explanation[:120]}); "
                         "the row resting on it cannot be certified")
    return result.evidence.measured


def operating_point_table(ctx, *, evidence_of: Callable | None = None,
                          read: Callable | None = None) -> list[dict]:
    """The ``app:regime`` rows (module docstring) from the project's registries and claims.

    evidence_of(claim_id, ctx) -> Result (default ``theorems.claims.result_of``);
    read(name) -> registry values (default ``ctx.read_registry(name).values``).
    Raises TableError when a source is missing or malformed.
    """
    evidence_of = evidence_of or _second_backend_result
    if read is None:
        def read(name):
            return ctx.read_registry(name).values
    pm = read("pointmaze_success")
    anch = read("anchoring")
    t6 = read("t6_interface")
    gates = read("t3_gates")
    rows = []

    # --- T2 filter budget and non-vacuity: the position carriers the planner runs on
    carriers = {k: v for k, v in _get(pm, "carriers", where="pointmaze_success").items()
                if k.startswith("position/")}
    if not carriers:
        raise TableError("pointmaze_success: no position/* carriers")
    P = max(int(_get(c, "P", where=f"pointmaze_success.carriers.{k}")) for k, c in carriers.items())
    cand = sum(int(c["candidates"]) for c in carriers.values())
    deleted = sum(int(c["deleted"]) for c in carriers.values())
    connected = sum(int(c["components"] == 1 and bool(c["reaches_goal"])) for c in carriers.values())
    crossing = sum(int(c["wall_crossing_edges"]) for c in carriers.values())
    fb = filter_budget(P, K)
    cp = cp_upper(deleted, cand)
    audit_ok = connected == len(carriers) and crossing == 0
    rows.append(_row("T2 filter budget",
                     {"P": P, "k": K, "c_k": round(fb["c_k"], 4), "budget": round(fb["budget"], 1)},
                     {"deleted": f"{deleted}/{cand}", "connected": f"{connected}/{len(carriers)}",
                      "wall_crossing_edges": crossing, "cp95_per_edge": float(f"{cp:.3g}")},
                     audit_ok, ["pointmaze_success.carriers (position/*)"]))
    rows.append(_row("Filter non-vacuity",
                     {"k_required": fb["k_nonvacuous"], "k_used": K,
                      "theorem_covered": K >= fb["k_nonvacuous"]},
                     {"by": "the T2 edge audit above", "audit_certifies": audit_ok},
                     K >= fb["k_nonvacuous"] or audit_ok, ["pointmaze_success.carriers"]))

    # --- T4 spectral window
    rec = evidence_of("T4.b.recovery", ctx)
    sec = evidence_of("T4.second_moment", ctx)
    rec_m, sec_m = _measured(rec, "T4.b.recovery"), _measured(sec, "T4.second_moment")
    t4_status = _claim_status(rec)
    t4_reason = (rec.evidence.inconclusive or {}).get("reason", "")
    rows.append(_row("T4 spectral window", {"T4.second_moment": sec_m},
                     {"T4.b.recovery": rec_m, "verdict": rec.verdict.value},
                     t4_status, ["T4.b.recovery", "T4.second_moment", "jacobian_spectrum.json"],
                     note={CERTIFIED: "",
                           PREMISE: "thm:t4 (b) does not apply at our operating point: " + t4_reason,
                           VIOLATED: f"T4.b.recovery is {rec.verdict.value}: in thm:t4 (b)'s regime m̂_eff "
                                     "≠ d_ψ, so the window is not certified by a measured m_eff"}
                     .get(t4_status, f"T4.b.recovery is {rec.verdict.value}: {t4_reason}")))

    # --- T3 separation
    const = evidence_of("T3.constants", ctx)
    cm = _measured(const, "T3.constants")
    plus4 = cm.get("plus4") if isinstance(cm, dict) else None
    if not isinstance(plus4, (int, float)) or not math.isfinite(plus4):
        raise TableError(f"T3.constants: measured.plus4 missing or not finite ({plus4!r})")
    tasks = _get(gates, "tasks", where="t3_gates")
    n_gates = n_suff = n_gap = 0
    for tk, t in sorted(tasks.items()):
        surv = _get(t, "survivors", where=f"t3_gates.tasks.{tk}")
        pers = [float(s["persistence"]) for s in surv if not s.get("marginal", False)]
        n_gates += len(pers)
        n_suff += sum(p >= plus4 for p in pers)
        n_gap += int(float(_get(t, "gap", where=f"t3_gates.tasks.{tk}")) > 0)
    sep = evidence_of("T3.b.separation", ctx)
    sep_m = _measured(sep, "T3.b.separation")
    rows.append(_row("T3 separation",
                     {"sufficient_constant": f"{n_suff}/{n_gates} load-bearing gates",
                      "delta_shape_plus_4eps": plus4,
                      "C_diam": "not measured (module docstring)"},
                     {"elbow_in_gap": f"{n_gap}/{len(tasks)}", "T3.b.separation": sep_m,
                      "verdict": sep.verdict.value},
                     _claim_status(sep) if n_gap == len(tasks) else VIOLATED,
                     ["t3_gates", "T3.constants", "T3.b.separation"],
                     note="elbow in a positive gap = registered gap > 0 (τ is the smallest survivor; "
                          "elbow-tied marginals are registered, not counted, as in fig:t3-filtration)"))

    # --- T3 Cheeger witness
    ch = evidence_of("T3.c.cheeger", ctx)
    chm = _measured(ch, "T3.c.cheeger")
    ratio = chm.get("ratio") if isinstance(chm, dict) else None
    if not isinstance(ratio, (int, float)):
        raise TableError(f"T3.c.cheeger: measured.ratio missing ({chm!r})")
    rows.append(_row("T3 Cheeger witness", {"LHS": chm.get("LHS"), "RHS": chm.get("RHS"),
                                            "aggregation": chm.get("aggregation")},
                     {"ratio": ratio, "verdict": ch.verdict.value},
                     _claim_status(ch) if ratio <= 1.0 else VIOLATED, ["T3.c.cheeger"]))

    # --- T5 success factors
    dec = {k: v for k, v in _get(pm, "decomposition", where="pointmaze_success").items()
           if k.startswith("position/")}
    if not dec:
        raise TableError("pointmaze_success: no position/* decomposition rows")
    eps_plan = max(float(v["eps_plan"]) for v in dec.values())
    from theorems.t5_cascade import eq_t5_cells, eq_t5_decision
    try:      # eq:t5 judged as T5.success judges it (ε_T2 per position task from anchoring)
        cells = eq_t5_cells(dec, _get(anch, "advance", where="anchoring"))
        t5 = eq_t5_decision(cells)
    except (KeyError, TypeError) as exc:
        raise TableError(f"anchoring.advance / pointmaze_success.decomposition malformed: {exc!r}") from exc
    missing = sorted(set(dec) - set(cells))
    if missing:
        raise TableError(f"anchoring.advance: no measured ε_T2 for {missing}")
    if t5["violated"]:
        t5_status = VIOLATED
    elif t5["vacuous"]:
        t5_status = VACUOUS
    elif t5["undetermined"]:
        t5_status = PREMISE
    else:
        t5_status = CERTIFIED
    ups = [c["pi_upper"] for c in cells.values()]
    eq_t5_text = (f"vacuous on {len(t5['vacuous'])}/{len(cells)} position tasks "
                  f"(π̄ ≤ ℓ − 2ε_T2 ∈ [{min(ups):.3g}, {max(ups):.3g}])")
    pooled = _get(anch, "pooled", where="anchoring")
    fails, steps = int(pooled["failures"]), int(pooled["steps"])
    w1 = float(_get(t6, "rules", "loose", "w1_mean", where="t6_interface"))
    rows.append(_row("T5 success factors",
                     {"eps_plan": eps_plan, "p_anchor": f"{fails}/{steps}",
                      "p_anchor_cp95": float(f"{cp_upper(fails, steps):.3g}"),
                      "W1_mean_loose": round(w1, 4)},
                     {"eq:t5": eq_t5_text
                               + (f"; SR ≥ bound tested on {len(t5['checked'])}, violated on "
                                  f"{len(t5['violated'])}" if t5["checked"] else "")
                               + (f"; π̄'s sign undetermined on {len(t5['undetermined'])}"
                                  if t5["undetermined"] else ""),
                      "ell": sorted({c["ell"] for c in cells.values()}),
                      "eps_t2_range": [round(min(c["eps_t2"] for c in cells.values()), 4),
                                       round(max(c["eps_t2"] for c in cells.values()), 4)],
                      "SR ≥ bound beside (not judged where vacuous)":
                          f"{sum(c['sr'] >= c['bound'] - 1e-12 for c in cells.values())}/{len(cells)}"},
                     t5_status, ["pointmaze_success.decomposition", "anchoring.pooled", "anchoring.advance",
                                 "t6_interface.rules.loose"],
                     note=f"eq:t5 {eq_t5_text}, as T5.success judges it (eq_t5_cells / eq_t5_decision): it assumes π̄ > 0 "
                          "and π̄ ≤ ℓ − 2ε_T2; where that is ≤ 0 the bound guarantees nothing. W̄1 in our "
                          "units (cell-scaled positions), the paper's in 29-D OGBench units"))

    # --- Net progress sign
    rates = []
    for k, e in sorted(_get(pm, "episodes", where="pointmaze_success").items()):
        if k.startswith("position/"):
            rates += [float(x) for x in _get(e, "net_rate", where=f"pointmaze_success.episodes.{k}")]
    if not rates or not all(math.isfinite(x) for x in rates):
        raise TableError("pointmaze_success.episodes: no finite net_rate on position episodes")
    med = float(np.median(rates))
    rows.append(_row("Net progress sign",
                     {"median_rate_per_step": round(med, 5), "episodes": len(rates),
                      "share_positive": round(float(np.mean(np.asarray(rates) > 0)), 4)},
                     {"median_positive": med > 0}, med > 0, ["pointmaze_success.episodes"],
                     note="progress units: our r (cell units) per control step"))
    return rows


def _stored_values(ctx):
    """(FAIL Evidence or None, {registry: stamp}): the frozen values the rows rest on,
    re-derived — pointmaze_success and anchoring through ``theorems.t5_cascade``'s
    re-derivation (aggregates from the per-episode records; in mode "all" the position
    carriers' audits too), t3_gates against the live readout (``theorems.t3_gates``,
    memoised with the T3 claims). t6_interface's W̄1 is printed in a row but certifies
    nothing; it is not re-derived here."""
    from theorems.claims import SkipClaim
    from theorems.rederive import mismatch_evidence, stamp
    from theorems.t3_gates import registry_diff
    from theorems.t5_cascade import stored_values_check
    out = {}
    for name in ("pointmaze_success", "anchoring"):
        diff, how = stored_values_check(ctx, name)
        if not diff.ok:
            return mismatch_evidence(diff, registry=name, how=how), None
        out[name] = stamp(diff, how=how)
    try:
        diff = registry_diff(ctx)
    except SkipClaim as exc:      # quick mode without the PointMaze cache
        out["t3_gates"] = f"quick mode: read from the frozen registry without recomputation ({exc})"
    else:
        how = "the whole registry rebuilt from the live readout of the cached carriers"
        if not diff.ok:
            return mismatch_evidence(diff, registry="t3_gates", how=how), None
        out["t3_gates"] = stamp(diff, how=how)
    out["t6_interface"] = "rules.loose.w1_mean printed as read (it certifies no row)"
    return None, out


def judge(rows: list[dict]) -> tuple[str, list, list]:
    """The verdict rule of the module docstring on built rows: ("REFUTED" | "INCONCLUSIVE" |
    "PASS", violated rows, open rows)."""
    bad = [r for r in rows if r["status"] == VIOLATED]
    open_rows = [r for r in rows if r["status"] not in (CERTIFIED, VIOLATED)]
    return ("REFUTED" if bad else "INCONCLUSIVE" if open_rows else "PASS"), bad, open_rows


REGISTRIES = ("pointmaze_success", "anchoring", "t6_interface", "t3_gates")


def _as_pass(result):
    """A dependency's Result as if its claim had PASSed, its measured values kept."""
    if result.verdict is Verdict.PASS:
        return result
    ev = dataclasses.replace(result.evidence, passed=True, refuted=False, counterexample=None,
                             inconclusive=None)
    return dataclasses.replace(result, verdict=Verdict.PASS, evidence=ev, error=None)


def certified_input(regs: dict, results: dict) -> list[str]:
    """Edit ``regs`` (registry values) and ``results`` (dependency Results) in place so that
    every row's premise is met and every measurement certifies its bound — the input on
    which the app:regime table holds by construction. Returns the edits made (on our data:
    ε_T2 of the position tasks, which makes eq:t5 non-vacuous, and the INCONCLUSIVE
    dependencies)."""
    from theorems.t5_cascade import netprog_upper
    edits = []
    pm = regs["pointmaze_success"]
    for k, c in pm["carriers"].items():
        if k.startswith("position/") and (c["wall_crossing_edges"] or c["components"] != 1 or not c["reaches_goal"]):
            c.update(wall_crossing_edges=0, components=1, reaches_goal=True)
            edits.append(f"pointmaze_success.carriers.{k}: audit repaired")
    n_eps = 0
    for k, a in regs["anchoring"]["advance"].items():
        if netprog_upper(a["ell"], a["eps_t2"]) <= 0:
            a["eps_t2"] = a["ell"] / 4          # ℓ − 2ε_T2 = ℓ/2 > 0: eq:t5 says something
            n_eps += 1
    if n_eps:
        edits.append(f"anchoring.advance.*.eps_t2 := ℓ/4 on {n_eps} tasks (π̄ ≤ ℓ − 2ε_T2 = ℓ/2 > 0)")
    for k, d in pm["decomposition"].items():
        if k.startswith("position/") and (not d["premise"] or d["sr"] < d["bound"]):
            d.update(premise=True, sr=max(d["sr"], d["bound"]))
            edits.append(f"pointmaze_success.decomposition.{k}: progress proxy / SR ≥ bound")
    for k, t in regs["t3_gates"]["tasks"].items():
        if not float(t["gap"]) > 0:
            t["gap"] = 0.1
            edits.append(f"t3_gates.tasks.{k}.gap := 0.1")
    for k, e in pm["episodes"].items():
        if k.startswith("position/") and any(x <= 0 for x in e["net_rate"]):
            e["net_rate"] = [abs(x) or 1e-3 for x in e["net_rate"]]
            edits.append(f"pointmaze_success.episodes.{k}.net_rate := |net_rate|")
    for cid, r in list(results.items()):
        if r.verdict is not Verdict.PASS:
            results[cid] = _as_pass(r)
            edits.append(f"{cid}: {r.verdict.value} → PASS (measured values kept)")
    ch = results.get("T3.c.cheeger")
    m = ch.evidence.measured if ch is not None else None
    if isinstance(m, dict) and isinstance(m.get("ratio"), (int, float)) and m["ratio"] > 1:
        results["T3.c.cheeger"] = dataclasses.replace(
            ch, evidence=dataclasses.replace(ch.evidence, measured={**m, "ratio": 1.0 / m["ratio"]}))
        edits.append("T3.c.cheeger: ratio := 1/ratio")
    return edits


def _first_position(d: dict) -> str:
    return sorted(k for k in d if k.startswith("position/"))[0]


def _cow(regs: dict, *path: str) -> tuple[dict, dict]:
    """(a copy of ``regs`` whose dicts along ``path`` are shallow copies, the innermost one):
    a move edits that one without touching the input it was handed."""
    new = dict(regs)
    cur = new
    for k in path:
        cur[k] = dict(cur[k])
        cur = cur[k]
    return new, cur


def _move_wall_crossing(regs, results):
    k = _first_position(regs["pointmaze_success"]["carriers"])
    regs, c = _cow(regs, "pointmaze_success", "carriers", k)
    c["wall_crossing_edges"] = 1
    return regs, results


def _move_gap(regs, results):
    regs, t = _cow(regs, "t3_gates", "tasks", sorted(regs["t3_gates"]["tasks"])[0])
    t["gap"] = 0.0
    return regs, results


def _move_cheeger(regs, results):
    ch = results["T3.c.cheeger"]
    m = ch.evidence.measured
    return regs, {**results, "T3.c.cheeger": dataclasses.replace(ch, evidence=dataclasses.replace(
        ch.evidence, measured={**m, "ratio": 1.0 / m["ratio"] if m["ratio"] > 0 else 2.0}))}


def _move_sr(regs, results):
    regs, row = _cow(regs, "pointmaze_success", "decomposition",
                     _first_position(regs["pointmaze_success"]["decomposition"]))
    row["sr"] = row["bound"] - 0.01
    return regs, results


def _move_net_rate(regs, results):
    regs, eps = _cow(regs, "pointmaze_success", "episodes")
    for k, e in eps.items():
        if k.startswith("position/"):
            eps[k] = {**e, "net_rate": [-x for x in e["net_rate"]]}
    return regs, results


def _move_t4(regs, results):
    r = results["T4.b.recovery"]
    return regs, {**results, "T4.b.recovery": dataclasses.replace(
        r, verdict=Verdict.REFUTED, evidence=dataclasses.replace(r.evidence, passed=False, refuted=True,
                                                                 counterexample={"control": "moved"}))}


#: (what is moved across its bound, the function moving it, the rows that must be violated)
MOVES = (
    ("one position carrier's wall-crossing edge count 0 → 1", _move_wall_crossing,
     {"T2 filter budget", "Filter non-vacuity"}),
    ("T4.b.recovery's verdict → REFUTED", _move_t4, {"T4 spectral window"}),
    ("one task's registered gap → 0", _move_gap, {"T3 separation"}),
    ("the Cheeger ratio LHS/RHS → its reciprocal (> 1)", _move_cheeger, {"T3 Cheeger witness"}),
    ("one tested task's SR → bound − 0.01", _move_sr, {"T5 success factors"}),
    ("every position episode's net rate → its negative", _move_net_rate, {"Net progress sign"}),
)


def table_control(ctx, *, table: Callable = None, evidence_of: Callable | None = None,
                  read: Callable | None = None) -> dict:
    """Two-sided control of X.operating_point: the same table builder and verdict rule
    (:func:`judge`) on in-memory copies of its inputs (``read(name)``: registry values,
    default ``ctx.read_registry``). Positive: :func:`certified_input` (every premise met,
    every dependency PASS, measured values kept) must give PASS. Negative: from there, each
    of :data:`MOVES` moves one value across its bound and must give REFUTED with exactly the
    rows resting on it. ``discriminates``: all of these hold."""
    import json
    evidence_of = evidence_of or _second_backend_result
    table = table or operating_point_table
    read = read or (lambda name: ctx.read_registry(name).values)
    try:
        accepts_read = "read" in inspect.signature(table).parameters
    except (TypeError, ValueError):
        accepts_read = False
    build = table if accepts_read else operating_point_table
    base_regs = {n: json.loads(json.dumps(read(n))) for n in REGISTRIES}     # JSON values: an exact copy
    base_res = {cid: evidence_of(cid, ctx) for cid in DEPENDS}
    edits = certified_input(base_regs, base_res)

    def run(move=None):
        regs, res = (base_regs, base_res) if move is None else move(base_regs, base_res)
        try:
            rows = build(ctx, evidence_of=lambda cid, _ctx: res[cid], read=regs.__getitem__)
        except TableError as exc:
            return "FAIL", [], f"table not built: {exc}"
        if tuple(r["bound"] for r in rows) != ROW_NAMES:
            return "FAIL", [], "not the paper's rows"
        v, bad, open_rows = judge(rows)
        return v, sorted(r["bound"] for r in bad), sorted(f"{r['bound']} ({r['status']})" for r in open_rows)
    pos_v, _, pos_open = run()
    moved = {}
    ok = pos_v == "PASS"
    for what, move, rows in MOVES:
        v, bad, _ = run(move)
        moved[what] = f"{v}: {bad}" if v == "REFUTED" else v
        ok &= v == "REFUTED" and set(bad) == rows
    return dict(what=("two-sided control on in-memory copies of the table's inputs: positive — every premise met "
                      "and every dependency PASS (edits listed), where the table holds by construction, must PASS; "
                      "negative — from there one value moved across its bound at a time must REFUTE exactly the "
                      "rows resting on it"),
                result={"positive": pos_v if not pos_open else f"{pos_v}: open {pos_open}", "edits": edits,
                        "moved across the bound": moved},
                discriminates=bool(ok))


@claim("X.operating_point", kind="R", paper="app:regime",
       statement="the app:regime table, one row per bound, with the project's own values: each bound's operating-point value and its certification by our measurements",
       code=("theorems.x_operating_point.operating_point_table",),
       depends=DEPENDS,
       reference={k: " | ".join(v) for k, v in PAPER_ROWS.items()},
       tolerance="not compared as numbers (different operating point: module docstring)",
       node="app:regime", proof_uses=("lem:filter",))
def x_operating_point(ctx, *, table: Callable = operating_point_table, evidence_of=None):
    reads: dict = {}

    def read(name):      # one read of each registry for the table and its control
        if name not in reads:
            reads[name] = ctx.read_registry(name).values
        return reads[name]

    def control_():
        try:
            return table_control(ctx, table=table, evidence_of=evidence_of, read=read)
        except (TableError, KeyError, TypeError, ValueError) as exc:
            return dict(what="two-sided control on in-memory copies of the table's inputs (table_control)",
                        result=f"not run: {type(exc).__name__}: {exc}", discriminates=False)
    try:
        rows = table(ctx, evidence_of=evidence_of, **({"read": read} if table is operating_point_table else {}))
    except TableError as exc:
        return Evidence(passed=False, measured=None, tried="building the app:regime table", control=control_(),
                        explanation=f"a row cannot be built: {exc}")
    names = [r["bound"] for r in rows]
    if tuple(names) != ROW_NAMES:
        return Evidence(passed=False, measured={"rows": names}, tried=f"{len(rows)} rows", control=control_(),
                        explanation=f"the table must have the paper's rows {list(ROW_NAMES)} in order")
    control = control_()
    fail, stored = _stored_values(ctx)
    if fail is not None:
        return dataclasses.replace(fail, control=control)
    _, bad, open_rows = judge(rows)
    measured = {r["bound"]: r["status"] for r in rows}
    measured["stored values"] = stored
    tried = f"{len(rows)} rows from pointmaze_success, anchoring, t6_interface, t3_gates and {len(DEPENDS)} claims"
    details = {"rows": rows}
    if bad:
        return Evidence(passed=False, refuted=True, measured=measured, tried=tried, control=control,
                        counterexample=[{k: r[k] for k in ("bound", "value", "certification", "note")}
                                        for r in bad],
                        explanation="at our operating point, in their own regime, these bounds are not "
                                    "certified by our measurements: " + "; ".join(
                                        f"{r['bound']}: {r['certification']}"
                                        for r in bad)
                                    + ("" if not open_rows else "; not judged: " + ", ".join(
                                        f"{r['bound']} ({r['status']})" for r in open_rows)),
                        details=details)
    if open_rows:
        sts = [r["status"] for r in open_rows]
        cat = ("premise" if PREMISE in sts else "vacuous" if VACUOUS in sts
               else sts[0][len("inconclusive ("):-1])
        cat = cat if cat in INCONCLUSIVE_CATEGORIES else "cannot_discriminate"
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=control,
                        inconclusive=dict(category=cat, reason=(
                            "no row is violated in its own regime, but "
                            + "; ".join(f"{r['bound']} is {r['status']}"
                                        + (f" ({r['note']})" if r["note"] else "") for r in open_rows)
                            + f"; certified: {[r['bound'] for r in rows if r['status'] == CERTIFIED]}")),
                        explanation="a row whose premise is not met, or whose bound is vacuous, at our "
                                    "operating point is not a refutation of the paper's table")
    return Evidence(passed=True, measured=measured, tried=tried, control=control,
                    explanation="every app:regime bound is certified by a measurement at our operating point",
                    details=details)
