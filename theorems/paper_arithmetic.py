r"""Arithmetic audit of the paper: every derived number the paper prints, recomputed from
the paper's own printed inputs.

    python -m audits.paper_arithmetic [--md FILE] [--json FILE] [--only GROUP]
    python verify.py --only 'A.arith'          # the same items as claims (kind A)

For each item: where it is printed (LaTeX label / context and the line of the paper
source), its printed inputs, the printed value, the recomputed value, the tolerance the
printed digits allow, and a verdict ``agrees`` / ``differs``.

Tolerance (fixed before comparing)
----------------------------------
``tolerance = printed_tolerance(stated) + Σ_i |f(x + h_i e_i) − f(x − h_i e_i)| / 2``
with ``h_i = printed_tolerance(input_i)``: half a unit in the last printed digit of the
result, plus the first-order effect of rounding each printed input to its digits
(evaluated with the recomputation itself, so it is exact for linear formulas). An input
printed without a decimal point is an exact count (``h = 0``) unless the item declares
``int_rounded`` (a published score "96±1" is rounded to the integer). ``exact`` items
(counts, integers such as the non-vacuity k) have tolerance 0. Relations other than
``=`` (``<=``, ``>=``, ``in`` for a printed range ``lo–hi``) widen the bound by the same
tolerance. A recomputation outside the tolerance is a *finding* (``agrees=False``), never
a FAIL.

Two computations per item
-------------------------
Each operation has a *primary* implementation (numpy / scipy / the project's own code,
e.g. ``theorems.stats.cp_upper``), injectable as a keyword override of
the claim, and an independent *oracle*: exact rational arithmetic on the printed
decimals (:class:`fractions.Fraction`), a closed form (Clopper–Pearson at a zero count
``1 − α^{1/n}``; the Student-t CDF for 4 degrees of freedom), 50-digit
:mod:`decimal` logarithms, or an exhaustive enumeration. A claim PASSes when every
item was recomputed and primary and oracle agree (relative 1e-9); it FAILs when they
disagree (a wrong implementation -- e.g. a two-sided Clopper–Pearson bound) or an
item cannot be computed.

Where the paper's source is available (``../shared/paper/*.txt``) every item's
``anchor`` -- an exact substring of the source holding its inputs -- gives the line
number; ``tests/test_audits.py`` checks every anchor is found.
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import re
import sys
from dataclasses import dataclass, field
from decimal import Decimal, localcontext
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from theorems.claims import SHARED_CLAIMS_MD, Evidence, claim, printed_tolerance, to_jsonable

__all__ = ["Item", "ItemResult", "ITEMS", "GROUPS", "ORACLES", "PRIMARY", "evaluate",
           "audit", "render_markdown", "paper_source", "main", "grimmer_sd", "t4_cdf",
           "clopper_pearson_two_sided", "format_value"]


# =========================================================================== items

@dataclass(frozen=True)
class Item:
    """One printed derived number.

    name:     stable ID inside the audit ("transfer.overall.PH-pt")
    group:    claim group (A.arith.<group>)
    where:    paper label and context
    anchor:   exact substring of the paper source holding the inputs (line lookup)
    op:       name of the operation (PRIMARY / ORACLES)
    args:     printed inputs, in the operation's argument order, as printed
    stated:   printed result ("96.1", "2.8e4", "0.02–0.04" for relation "in"), or None
              when ``stated_op`` evaluates the paper's printed formula (symbolic items)
    formula:  human-readable formula
    relation: "=", "<=", ">=", "in" (recomputed REL stated)
    exact:    tolerance 0 (counts, integers)
    int_rounded: inputs printed as integers are rounded, not exact counts
    extra_tol: added tolerance with its reason in ``note`` (e.g. a stated value that is
              itself a difference of two printed numbers)
    """
    name: str
    group: str
    where: str
    anchor: str
    op: str
    args: tuple
    stated: str | None
    formula: str
    relation: str = "="
    exact: bool = False
    int_rounded: bool = False
    extra_tol: float = 0.0
    stated_op: str | None = None
    stated_args: tuple = ()
    note: str = ""
    sources: tuple = ()            # further exact substrings of the paper holding inputs not in ``anchor``
    not_printed: tuple = ()        # indices of args that are no printed number (sample points, conventions)
    revised_after_data: Mapping[str, str] | None = None   # {"what", "reason"}: criterion changed after a run


@dataclass(frozen=True)
class ItemResult:
    item: Item
    recomputed: Any
    oracle: Any
    stated_value: Any
    tolerance: dict
    agrees: bool | None
    oracle_ok: bool
    line: int | None
    error: str | None = None
    details: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        it = self.item
        return to_jsonable({"name": it.name, "group": it.group, "where": it.where, "line": self.line,
                            "formula": it.formula, "inputs": list(it.args), "stated": it.stated,
                            "stated_value": self.stated_value, "relation": it.relation,
                            "recomputed": self.recomputed, "oracle": self.oracle,
                            "tolerance": self.tolerance,
                            "verdict": None if self.agrees is None else ("agrees" if self.agrees else "differs"),
                            "oracle_ok": self.oracle_ok, "note": it.note, "error": self.error,
                            "revised_after_data": it.revised_after_data,
                            "details": self.details})


# --------------------------------------------------------------------- printed numbers
_NUM = re.compile(r"^[+\-−]?\d+(\.\d+)?([eE][+\-]?\d+)?$")


def _clean(s: str) -> str:
    s = str(s).strip().replace("−", "-")
    return s[1:] if s.startswith("+") else s


def _num(s) -> float:
    return float(_clean(s))


def _frac(s) -> Fraction:
    return Fraction(_clean(s))


def _is_num(s) -> bool:
    return isinstance(s, str) and bool(_NUM.match(s.strip().replace("−", "-")))


def _atol(s: str, int_rounded: bool) -> float:
    c = _clean(s)
    if "." not in c and "e" not in c.lower() and not int_rounded:
        return 0.0
    return printed_tolerance(c)["atol"]


# ----------------------------------------------------------------------- paper rows
def _row_cells(row: str) -> list[tuple[str, str | None]]:
    r"""(value, ±sd) of every numeric cell of a LaTeX table row (``\textbf``,
    ``\mathbf``, ``$``, ``^{\ast}`` stripped)."""
    cells = row.split("&")[1:]
    out = []
    for c in cells:
        c = re.sub(r"\\(textbf|mathbf)\{([^}]*)\}", r"\2", c)
        c = c.replace("$", "").replace("\\\\", "").replace("^{\\ast}", "").replace("^{\\dagger}", "")
        m = re.search(r"(-?\d+(?:\.\d+)?)\s*(?:\\pm\s*(\d+(?:\.\d+)?))?", c)
        if m:
            out.append((m.group(1), m.group(2)))
    return out


# rows copied verbatim from the paper source (the anchor check proves the transcription)
TRANSFER_ROWS = {
    "PH-pt (ours, hierarchy)": r"\quad \textbf{PH-pt (ours, hierarchy)} & \textbf{97.2$\pm$2.0} & \textbf{95.2$\pm$5.5} & \textbf{94.8$\pm$1.6} & \textbf{97.2$\pm$3.0} & \textbf{96.1} \\",
    "direct (BFS map, no gates)": r"\quad direct (BFS map, no gates) & 95.6$\pm$4.3 & 94.4$\pm$2.3 & 58.8$\pm$2.4 & 92.4$\pm$2.7 & 85.3 \\",
    "spectral": r"\quad spectral & 93.6$\pm$2.3 & 83.6$\pm$5.0 & 51.6$\pm$3.9 & 81.6$\pm$2.0 & 77.6 \\",
    "PH-ant (indep. re-discovery, hierarchy)": r"\quad PH-ant (indep.\ re-discovery, hierarchy) & 95.2$\pm$3.9 & 94.8$\pm$2.0 & 92.4$\pm$3.4 & 81.6$\pm$2.7 & 91.0 \\",
    "betweenness": r"\quad betweenness$^{\dagger}$ & 17.2$\pm$2.7 & 79.6$\pm$7.7 & 20.0$\pm$3.8 & 81.2$\pm$2.0 & 49.5 \\",
    "random": r"\quad random$^{\dagger}$ & 8.8$\pm$3.2 & 79.2$\pm$5.7 & 0.0$\pm$0.0 & 68.8$\pm$4.1 & 39.2 \\",
    "kmeans": r"\quad kmeans$^{\dagger}$ & 17.6$\pm$4.3 & 3.6$\pm$1.5 & 0.0$\pm$0.0 & 3.6$\pm$1.5 & 6.2 \\",
    "fps": r"\quad fps$^{\dagger}$ & 0.4$\pm$0.8 & 0.0$\pm$0.0 & 0.0$\pm$0.0 & 0.0$\pm$0.0 & 0.1 \\",
}
RECURSION_ROWS = {
    "flat (main gates)": r"\quad flat (main gates) & 95.6$^{\ast}$ & 93.2$^{\ast}$ & 70.0$\pm$6.3 & 83.2$\pm$6.1 & 85.5$^{\ast}$ \\",
    "recur (hierarchy)": r"\quad recur (hierarchy) & 94.4$\pm$3.0 & 97.2$\pm$1.8 & \textbf{96.0$\pm$4.0} & 81.6$\pm$4.8 & \textbf{92.3} \\",
    "recur + H1 lock": r"\quad recur + H1 lock & 95.2$\pm$3.9 & 94.8$\pm$2.0 & 92.4$\pm$3.4 & 81.6$\pm$2.7 & 91.0 \\",
}
SIGMA_ANT_ROWS = {
    "PH-pt (ours)": r"\quad \textbf{PH-pt (ours)} & $\mathbf{96.0}\pm 1.6$ & $94.7\pm 2.5$ & $\mathbf{98.7}\pm 0.9$ & $93.3\pm 0.9$ & $\mathbf{95.7}\pm 0.8$ \\",
    "spectral": r"\quad spectral & $91.3\pm 5.0$ & $96.0\pm 1.6$ & $96.0\pm 2.8$ & $92.7\pm 3.8$ & $94.0\pm 1.1$ \\",
    "betweenness": r"\quad betweenness & $79.3\pm 6.2$ & $94.7\pm 2.5$ & $84.7\pm 0.9$ & $94.0\pm 3.3$ & $88.2\pm 2.0$ \\",
    "kmeans": r"\quad kmeans & $63.3\pm 2.5$ & $79.3\pm 3.4$ & $42.0\pm 6.5$ & $80.0\pm 1.6$ & $66.2\pm 1.8$ \\",
    "fps": r"\quad fps & $63.3\pm 5.7$ & $62.0\pm 8.6$ & $0.0\pm 0.0$ & $38.7\pm 3.4$ & $41.0\pm 1.5$ \\",
    "aqm-style": r"\quad aqm-style & $66.7\pm 9.0$ & $67.3\pm 9.0$ & $0.0\pm 0.0$ & $38.0\pm 8.2$ & $43.0\pm 2.1$ \\",
    "random": r"\quad random & $87.3\pm 3.4$ & $88.7\pm 9.3$ & $54.7\pm 4.1$ & $86.0\pm 2.8$ & $79.2\pm 2.3$ \\",
    "direct (oracle direction, no gates)": r"\quad direct (oracle direction, no gates) & $89.3\pm 1.9$ & $94.0\pm 0.0$ & $96.7\pm 1.9$ & $96.7\pm 2.5$ & $94.2\pm 0.2$ \\",
}
# (row, seeds): the caption -- 3 seeds for the plain-caliber Humanoid rows, 5 for † rows
SIGMA_HUMANOID_ROWS = {
    "PH-pt (support-flow interface)": (r"\quad PH-pt (support-flow interface) & $91.3\pm 0.9$ & $96.7\pm 0.9$ & $96.7\pm 3.4$ & $97.3\pm 0.9$ & $95.5\pm 0.4$ \\", 3),
    "PH-pt (BFS, same-interface)": (r"\quad PH-pt (BFS, same-interface) & $90.0\pm 5.9$ & $91.3\pm 5.2$ & $80.0\pm 2.8$ & $96.0\pm 1.6$ & $89.3\pm 3.5$ \\", 3),
    "spectral": (r"\quad spectral & $91.3\pm 2.5$ & $80.7\pm 2.5$ & $48.7\pm 10.0$ & $64.0\pm 1.6$ & $71.2\pm 1.3$ \\", 3),
    "betweenness": (r"\quad betweenness$^{\dagger}$ & $17.2\pm 2.7$ & $79.6\pm 7.7$ & $20.0\pm 3.8$ & $81.2\pm 2.0$ & $49.5\pm 1.9$ \\", 5),
    "kmeans": (r"\quad kmeans$^{\dagger}$ & $17.6\pm 4.3$ & $3.6\pm 1.5$ & $0.0\pm 0.0$ & $3.6\pm 1.5$ & $6.2\pm 1.5$ \\", 5),
    "fps": (r"\quad fps$^{\dagger}$ & $0.4\pm 0.8$ & $0.0\pm 0.0$ & $0.0\pm 0.0$ & $0.0\pm 0.0$ & $0.1\pm 0.2$ \\", 5),
    "aqm-style": (r"\quad aqm-style & $0.0\pm 0.0$ & $0.0\pm 0.0$ & $0.0\pm 0.0$ & $0.0\pm 0.0$ & $0.0\pm 0.0$ \\", 3),
    "random": (r"\quad random$^{\dagger}$ & $8.8\pm 3.2$ & $79.2\pm 5.7$ & $0.0\pm 0.0$ & $68.8\pm 4.1$ & $39.2\pm 1.5$ \\", 5),
    "PH-ant (plain, class iv)": (r"\quad PH-ant (plain, class iv) & $\mathbf{96.0}\pm 2.8$ & $93.3\pm 5.2$ & $68.0\pm 8.6$ & $81.3\pm 3.4$ & $84.7\pm 1.3$ \\", 3),
    "direct (BFS map, no gates)": (r"\quad direct (BFS map, no gates) & $94.0\pm 2.8$ & $96.0\pm 0.0$ & $62.0\pm 7.5$ & $91.3\pm 1.9$ & $85.8\pm 2.9$ \\", 3),
    "support-flow, no gates (control)": (r"\quad support-flow, no gates (control) & $89.3\pm 3.4$ & $96.0\pm 1.6$ & $29.3\pm 1.9$ & $94.7\pm 3.4$ & $77.3\pm 1.3$ \\", 3),
}
TASKS = ("t2", "t3", "t4", "t5")


def _mean_items(rows: Mapping[str, str], label: str, key: str, group: str = "tables") -> list[Item]:
    out = []
    for name, row in rows.items():
        cells = _row_cells(row)
        vals, overall = [c[0] for c in cells[:4]], cells[4][0]
        out.append(Item(f"{key}.overall.{name}", group, f"{label}, row {name!r}, column overall",
                        row, "mean", tuple(vals), overall, "mean(t2, t3, t4, t5)"))
    return out


def _grim_items(rows: Mapping[str, tuple[str, int]], label: str, key: str,
                convention: str = "population", columns: Sequence[str] = TASKS,
                revised_after_data: Mapping[str, str] | None = None) -> list[Item]:
    out = []
    for name, (row, n) in rows.items():
        for task, (m, sd) in zip(columns, _row_cells(row)[:len(columns)]):
            if sd is None:
                continue
            out.append(Item(f"{key}.sd.{name}.{task}", "statistics",
                            f"{label}, row {name!r}, {task}: {m} ± {sd} ({n} seeds × 50 episodes)",
                            row, "grimmer_sd", (m, sd, str(n), "50", convention), sd,
                            f"nearest {convention} σ of {n} per-seed rates in {{0, 2, …, 100}} % "
                            f"whose mean rounds to {m}", not_printed=(2, 3, 4),
                            revised_after_data=revised_after_data))
    return out


# ------------------------------------------------------------------------ catalogue
_T = "tables"
ITEMS: list[Item] = []
ITEMS += _mean_items(TRANSFER_ROWS, "tab:transfer", "transfer")
ITEMS += _mean_items(RECURSION_ROWS, "tab:recursion", "recursion")
ITEMS += _mean_items(SIGMA_ANT_ROWS, "tab:transfer-sigma (Ant panel)", "sigma.ant")
ITEMS += _mean_items({k: v[0] for k, v in SIGMA_HUMANOID_ROWS.items()},
                     "tab:transfer-sigma (Humanoid panel)", "sigma.humanoid")
ITEMS += [
    # sec:exp-transfer text against tab:transfer
    Item("transfer.delta.overall_vs_direct", _T, "sec:exp-transfer: \"+10.8\" (96.1 vs 85.3)",
         r"($96.1$ vs.\ $85.3$, $+10.8$", "diff", ("96.1", "85.3"), "10.8", "overall(PH-pt) − overall(direct)"),
    Item("transfer.delta.t4_vs_direct", _T, "abstract, sec:exp-transfer: \"+36.0\" on t4",
         r"$+36.0$ over direct ($94.8$ vs.\ $58.8$", "diff", ("94.8", "58.8"), "36.0", "t4(PH-pt) − t4(direct)"),
    Item("transfer.delta.t4_vs_spectral", _T, "sec:exp-transfer: \"+43.2 over spectral\"",
         r"$+43.2$ over spectral", "diff", ("94.8", "51.6"), "43.2", "t4(PH-pt) − t4(spectral)"),
    Item("transfer.delta.overall_vs_spectral", _T, "sec:exp-transfer: \"overall margin is +18.5\"",
         r"the overall margin is $+18.5$", "diff", ("96.1", "77.6"), "18.5", "overall(PH-pt) − overall(spectral)"),
    Item("transfer.delta.direct_edge_t2", _T, "sec:exp-transfer: \"direct retains an edge on single-route tasks (t2 +2.4\"",
         r"direct retains an edge on single-route tasks (t2 $+2.4$, t3 $+3.2$)", "diff", ("95.6", "97.2"), "2.4",
         "t2(direct) − t2(PH-pt), tab:transfer",
         note="Tab. transfer has PH-pt ahead on t2 (97.2 vs 95.6); no row of any table gives +2.4"),
    Item("transfer.delta.direct_edge_t3", _T, "sec:exp-transfer: \"t3 +3.2\"",
         r"direct retains an edge on single-route tasks (t2 $+2.4$, t3 $+3.2$)", "diff", ("94.4", "95.2"), "3.2",
         "t3(direct) − t3(PH-pt), tab:transfer",
         note="Tab. transfer has PH-pt ahead on t3 (95.2 vs 94.4)"),
    Item("transfer.ph_ant_main_gates", _T, "sec:exp-transfer: PH-ant main-gates caliber \"84.6\"",
         r"At the main-gates caliber the gap to PH-pt ($84.6$ vs.\ $91.1$", "mean", ("96.0", "93.3", "68.0", "81.3"),
         "84.6", "mean of tab:transfer-sigma row PH-ant (plain, class iv)",
         note="the same row prints 84.7 (84.65 rounded up); 84.6 agrees within rounding"),
    Item("transfer.ph_ant_gap_to_ph_pt", _T, "app:transfer: \"(4.6 pp gap\"", r"$4.6$ pp gap",
         "diff", ("89.3", "84.7"), "4.6", "89.3 − 84.7"),
    Item("transfer.same_rows", _T, "tab:recursion \"recur + H1 lock\" vs tab:transfer \"PH-ant\" (same runs)",
         RECURSION_ROWS["recur + H1 lock"], "max_abs_diff",
         ("95.2", "94.8", "92.4", "81.6", "91.0", "95.2", "94.8", "92.4", "81.6", "91.0"), "0",
         "max |row_a − row_b|", exact=True),
    # sec:exp-recursion text
    Item("recursion.delta.t4_ph_ant", _T, "sec:exp-recursion: \"raises t4 success from 70.0 to 96.0 (+26.0\"",
         r"from $70.0$ to $96.0$ ($+26.0$", "diff", ("96.0", "70.0"), "26.0", "96.0 − 70.0"),
    Item("recursion.delta.t5_ph_ant", _T, "sec:exp-recursion: \"PH-ant gain is absent (−1.6\"",
         r"PH-ant gain is absent ($-1.6$", "diff", ("81.6", "83.2"), "-1.6", "t5(recur) − t5(flat)"),
    Item("recursion.ph_ant_flat_overall", _T, "sec:exp-recursion: \"lifts PH-ant's overall from 84.6 to 92.3\"",
         r"lifts PH-ant's overall from $84.6$ to $92.3$", "mean", ("95.6", "93.2", "70.0", "83.2"), "84.6",
         "mean of tab:recursion row flat (printed 85.5)",
         note="the text's 84.6 is the plain-caliber figure of tab:transfer-sigma; tab:recursion's flat row, "
              "to which 92.3 belongs, averages 85.5"),
    Item("recursion.delta.ph_pt_overall", _T, "sec:exp-recursion: \"from 91.1 to 96.1 (+5.0\"",
         r"from $91.1$ to $96.1$ ($+5.0$", "diff", ("96.1", "91.1"), "5.0", "96.1 − 91.1"),
    Item("recursion.delta.ph_pt_t4", _T, "sec:exp-recursion: \"+13.6 (81.2→94.8\"",
         r"$+13.6$ ($81.2\to94.8$", "diff", ("94.8", "81.2"), "13.6", "94.8 − 81.2"),
    # tab:main and app:baselines
    *[Item(f"main.delta.{env}", _T, f"tab:main, row {env}, column Δ", anchor, "diff", (ours, best), delta,
           "Ours − Best matched", int_rounded=True)
      for env, anchor, ours, best, delta in (
          ("pointmaze-medium", r"pointmaze-medium & \textbf{100$\pm$0} & QRL 82$\pm$5", "100", "82", "18"),
          ("pointmaze-large", r"pointmaze-large & \textbf{100$\pm$0} & QRL 86$\pm$9", "100", "86", "14"),
          ("pointmaze-giant", r"pointmaze-giant & \textbf{100$\pm$0} & QRL 68$\pm$7", "100", "68", "32"),
          ("antmaze-medium", r"antmaze-medium & 96.5$\pm$1.3 & HIQL 96$\pm$1", "96.5", "96", "0.5"),
          ("antmaze-large", r"antmaze-large & 94.4$\pm$0.3 & HIQL 91$\pm$2", "94.4", "91", "3.4"),
          ("antmaze-giant", r"antmaze-giant & \textbf{90.9$\pm$0.9} & CFHRL 68$\pm$4", "90.9", "68", "22.9"),
          ("kitchen-partial", r"kitchen-partial & \textbf{80.8$\pm$1.0} & HIQL 65.0$\pm$9.2", "80.8", "65.0", "15.8"),
          ("kitchen-mixed", r"kitchen-mixed & \textbf{80.3$\pm$1.5} & HIQL 67.7$\pm$6.8", "80.3", "67.7", "12.6"))],
    Item("main.giant_vs_hiql", _T, "app:baselines: \"+25.9 over HIQL\"", r"$+25.9$ over HIQL",
         "diff", ("90.9", "65"), "25.9", "90.9 − 65", int_rounded=True),
    Item("main.giant_vs_aqm", _T, "app:baselines: \"exceeds AQM's 88±2 by +2.9\"", r"by $+2.9$",
         "diff", ("90.9", "88"), "2.9", "90.9 − 88", int_rounded=True),
    Item("kitchen.hiql_graft.partial", _T, "app:kitchen: graft 33.5 vs ours 80.8 (\"−47.3\")", r"partial 33.5$\pm$2.5",
         "diff", ("33.5", "80.8"), "-47.3", "33.5 − 80.8"),
    Item("kitchen.hiql_graft.mixed", _T, "app:kitchen: graft 36.0 vs ours 80.3 (\"−44.3\")", r"mixed 36.0$\pm$2.2",
         "diff", ("36.0", "80.3"), "-44.3", "36.0 − 80.3"),
    Item("ph_probe.delta.task2", _T, "tab:ph-probe, task 2, Δ", r"task 2 & 84.0$\pm$8.0 & 96.7$\pm$3.1 & $-12.7$",
         "diff", ("84.0", "96.7"), "-12.7", "PH-gate − lookahead"),
    Item("ph_probe.delta.task5", _T, "tab:ph-probe, task 5, Δ", r"task 5 & 94.0$\pm$2.0 & 97.3$\pm$2.3 & $-3.3$",
         "diff", ("94.0", "97.3"), "-3.3", "PH-gate − lookahead"),
    Item("executor.gate_contract", _T, "app:executor-closure (ii): \"86.0 ... (−3.7 vs. the same class with the lookahead contract)\"",
         r"$86.0\pm2.0$ overall ($-3.7$", "diff", ("86.0", "89.7"), "-3.7", "86.0 − 89.7 (FQL class, lookahead contract)"),
    Item("calibers.delta", _T, "app:calibers: \"89.3→86.9 (−2.4)\"", r"moves $89.3\to86.9$ ($-2.4$)",
         "diff", ("86.9", "89.3"), "-2.4", "86.9 − 89.3"),
    # app:layout
    Item("layout.frozen.mean", _T, "app:layout: frozen 7.3±1.9 (6/10/6)", r"Frozen scores $7.3\pm1.9$ ($6/10/6$)",
         "mean", ("6", "10", "6"), "7.3", "mean of the three seeds"),
    Item("layout.frozen.sd", _T, "app:layout: frozen 7.3±1.9 (6/10/6)", r"Frozen scores $7.3\pm1.9$ ($6/10/6$)",
         "pop_sd", ("6", "10", "6"), "1.9", "population σ of the three seeds"),
    Item("layout.reid.mean", _T, "app:layout: re-identified 92.0±2.8 (90/90/96)", r"re-identified scores $92.0\pm2.8$ ($90/90/96$)",
         "mean", ("90", "90", "96"), "92.0", "mean of the three seeds"),
    Item("layout.reid.sd", _T, "app:layout: re-identified 92.0±2.8 (90/90/96)", r"re-identified scores $92.0\pm2.8$ ($90/90/96$)",
         "pop_sd", ("90", "90", "96"), "2.8", "population σ of the three seeds"),
    Item("layout.net_benefit", _T, "app:layout: \"net benefit of re-identification is +84.7\"", r"re-identification is $+84.7$",
         "mean_diff3", ("90", "90", "96", "6", "10", "6"), "84.7", "mean(90,90,96) − mean(6,10,6)"),
    *[Item(f"layout.per_seed.{i}", _T, f"app:layout: per-seed separation \"+84/+80/+90\" (seed {i})",
           r"($+84/+80/+90$)", "diff", (a, b), d, "re-identified − frozen, per seed", exact=True)
      for i, (a, b, d) in enumerate((("90", "6", "84"), ("90", "10", "80"), ("96", "6", "90")), 1)],
    Item("layout.reid_vs_baseline", _T, "app:layout: \"re-identified −4.7 relative to the unperturbed baseline\"",
         r"re-identified $-4.7$ relative", "diff", ("92.0", "96.7"), "-4.7", "92.0 − 96.7"),
    Item("layout.arm_A.surviving", _T, "app:layout: \"143 detour trajectories deleted, 232→89 surviving\"",
         r"$143$ detour trajectories deleted, $232\to89$ surviving", "diff", ("232", "143"), "89", "232 − 143", exact=True),
    Item("layout.arm_B.surviving", _T, "app:layout: \"41 direct and 73 detour trajectories deleted, 232→118\"",
         r"$41$ direct and $73$ detour trajectories deleted, $232\to118$ surviving", "diff3", ("232", "41", "73"),
         "118", "232 − 41 − 73", exact=True),
    Item("layout.deploy_survivors", _T, "app:layout deployment: \"re-run on the 116 surviving trajectories\"",
         r"re-run on the $116$ surviving trajectories", "diff3", ("232", "41", "73"), "116",
         "232 − 41 − 73 (the B arm's survivors)", exact=True,
         note="the discovery-side B arm leaves 118 of 232; the deployment re-identifies on 116 of 232 -- the "
              "deletion there is defined by a MuJoCo wall geom, which may delete 2 more, but the paper does not say so"),
    Item("layout.arm_N.total", _T, "app:layout: \"(5/5, 9/9, 4/4; 18/18 overall)\"", r"($5/5$, $9/9$, $4/4$; $18/18$ overall)",
         "sum", ("5", "9", "4"), "18", "5 + 9 + 4", exact=True),
    # tab:e2, tab:perturb, K1, cube, counts
    *[Item(f"e2.recovery.{col}", _T, f"tab:e2, recovery rate, {col}", r"Recovery rate & 87.0\% (20/23) & 82.6\% (19/23) & 92.3\% (12/13) & 91.7\% (11/12)",
           "percent", (k, n), pct, "100 k / n")
      for col, k, n, pct in (("t2 A", "20", "23", "87.0"), ("t2 B", "19", "23", "82.6"),
                             ("t5 A", "12", "13", "92.3"), ("t5 B", "11", "12", "91.7"))],
    Item("perturb.goal_switch", _T, "tab:perturb: \"92.0% new-goal (138/150)\"", r"92.0\% new-goal (138/150)",
         "percent", ("138", "150"), "92.0", "100 · 138 / 150"),
    Item("perturb.goal_switch.seeds", _T, "fig:replan: \"new-goal success 94/86/96%\" vs 92.0%", r"new-goal success 94/86/96\%",
         "mean", ("94", "86", "96"), "92.0", "mean of the three seeds"),
    Item("perturb.teleport", _T, "tab:perturb / sec:exp-main: L2 teleport \"88.8 vs 86.4\", \"−2.4 points\"",
         r"L2 teleport (AntMaze) & 88.8 vs 86.4", "diff", ("86.4", "88.8"), "-2.4", "on − off"),
    Item("kitchen.k1.per_seed", _T, "app:kitchen-ph K1: per-seed Δ +4.0/+3.5/−1.0 vs ph 96.5 − event 94.3",
         r"per-seed $\Delta$ $+4.0/+3.5/-1.0$", "mean", ("4.0", "3.5", "-1.0"), "2.2", "mean(per-seed Δ)",
         extra_tol=0.1, note="stated = 96.5 − 94.3; both means printed to 0.1 (extra tolerance 0.1)"),
    Item("cube.gap.single", _T, "app:cube-detail: \"79.6 and 36.3 ... against 5.3/2.0, a 15--18× gap\"",
         r"a 15--18$\times$ gap", "ratio", ("79.6", "5.3"), "15–18", "79.6 / 5.3", relation="in", int_rounded=True),
    Item("cube.gap.double", _T, "app:cube-detail: \"15--18× gap\" (double)", r"a 15--18$\times$ gap",
         "ratio", ("36.3", "2.0"), "15–18", "36.3 / 2.0", relation="in", int_rounded=True),
    Item("h1.route_split", _T, "app:h1: \"407 successful trajectories ... direct (n=87) ... detour (n=320)\"",
         r"splitting 407 successful trajectories", "sum", ("87", "320"), "407", "87 + 320", exact=True),
    Item("h1.switches.ph_pt", _T, "app:h1: \"17 (4/7/6)\"", r"$17$ ($4/7/6$)", "sum", ("4", "7", "6"), "17", "4 + 7 + 6", exact=True),
    Item("h1.switches.ph_ant", _T, "app:h1: \"26 (6/12/8)\"", r"$26$ ($6/12/8$)", "sum", ("6", "12", "8"), "26", "6 + 12 + 8", exact=True),
    Item("kitchen.events", _T, "fig:mechanism (d): \"all 76 completion events (19 full-completion trajectories)\"",
         r"all 76 completion events (19 full-completion trajectories)", "product", ("19", "4"), "76",
         "19 trajectories × 4 subtasks", exact=True),
    Item("e1.trajectories", _T, "tab:e1 \"M (mixed, 99/101)\" vs \"Each regime generates 200\"", r"M (mixed, 99/101)",
         "sum", ("99", "101"), "200", "99 + 101", exact=True),
    Item("kitchen.object_dims", _T, "app:kitchen: \"21 object-joint coordinates (qpos dimensions 9--30\"",
         r"21 object-joint coordinates (qpos dimensions 9--30", "range_count_half_open", ("9", "30"), "21",
         "30 − 9 (half-open range [9, 30), i.e. qpos[9:30])", exact=True,
         note="half-open reading: the same sentence treats 'the 9 arm dimensions' (qpos 0–8) as the fiber, so "
              "the object joints start at index 9 and 21 of them end at index 29 = 30 − 1 (Python slice "
              "qpos[9:30]); the inclusive reading would give 22 and contradict the sentence's own '21'",
         revised_after_data={"what": "range read half-open [9, 30) instead of inclusive 9–30",
                             "reason": "issue #14: the inclusive reading contradicts the same sentence "
                                       "(21 object coordinates after 9 arm dimensions)"}),
    Item("mechanism.pose_frames", _T, "fig:mechanism (c): \"+22 over arbitrary frames (84 vs. 62)\"",
         r"add $+22$ over arbitrary frames (84 vs.\ 62)", "diff", ("84", "62"), "22", "84 − 62", exact=True),
]

_D = "delta_closure"
ITEMS += [
    Item("delta.pred", _D, "rem:delta-closure: δ_pred = p_bounce × P_Voronoi", r"\textbf{Product} $\delta_{\mathrm{pred}}$ & $\mathbf{0.0511}$",
         "product", ("0.0772", "0.662"), "0.0511", "0.0772 × 0.662"),
    Item("delta.ratio", _D, "rem:delta-closure: prediction-to-measurement ratio", r"The prediction-to-measurement ratio is $\mathbf{1.06}$",
         "ratio", ("0.0511", "0.0483"), "1.06", "0.0511 / 0.0483"),
    Item("delta.ratio_unrounded", _D, "rem:delta-closure: ratio from the factors", r"The prediction-to-measurement ratio is $\mathbf{1.06}$",
         "ratio_of_product", ("0.0772", "0.662", "0.0483"), "1.06", "0.0772 × 0.662 / 0.0483"),
    Item("delta.relative_deviation", _D, "rem:delta-closure: \"a relative deviation of about 6%\"", r"a relative deviation",
         "rel_dev_pct", ("0.0511", "0.0483"), "6", "100 (0.0511 / 0.0483 − 1)"),
    *[Item(f"delta.rival.{name}.{digits}", _D, f"{where}: {name} {stated}×", anchor, "ratio", (dhat, "0.0483"),
           stated, f"{dhat} / 0.0483")
      for name, dhat, stated, digits, where, anchor in (
          ("gaussian", "0.175", "3.62", "fig", "fig:delta-threestate (c)", r"symmetric Gaussian $3.62\times$"),
          ("gaussian", "0.175", "3.6", "table", "rem:delta-closure table", r"& $0.175$ & $3.6\times$"),
          ("skewed", "0.066", "1.37", "fig", "fig:delta-threestate (c)", r"skewed mixture $1.37\times$"),
          ("skewed", "0.066", "1.4", "table", "rem:delta-closure table", r"& $0.066$ & $1.4\times$"),
          ("knn_edge", "0.055", "1.14", "table", "rem:delta-closure table", r"& $0.055$ & $1.14\times$"),
          ("three_state", "0.051", "1.06", "table", "rem:delta-closure table", r"& $\mathbf{0.051}$ & $\mathbf{1.06\times}$"))],
    Item("delta.voronoi_vs_conditional", _D, "fig:delta-threestate (b): \"the Voronoi prior (0.662) sits within 7% of the bounce-conditional value (0.615)\"",
         r"sits within $7\%$ of the bounce-conditional value ($0.615$)", "rel_dev_pct", ("0.662", "0.615"), "7",
         "100 (0.662 / 0.615 − 1)", relation="<=",
         note="relative to the prior instead, 100 (0.662 − 0.615) / 0.662 = 7.1"),
    Item("delta.bounce_events", _D, "rem:delta-closure: 1469 bounce events = p_bounce × 19029 steps",
         r"$1469$ bounce events", "product", ("0.0772", "19029"), "1469", "0.0772 × 19029"),
    Item("delta.shares", _D, "prop:threestate / fig:delta-threestate (a): 37.8 + 54.5 + 7.7", r"a $37.8\%$ atom at zero",
         "sum", ("37.8", "54.5", "7.7"), "100", "plateau + forward + bounce (exhaustive)"),
    Item("delta.strict_count", _D, "rem:statlyap table: \"Direct count (strict Δ>0, no tolerance) 0.078\" vs p_bounce 0.0772",
         r"Direct count (strict $\Delta>0$, no tolerance) & $0.078$", "identity", ("0.0772",), "0.078",
         "P(Δ_t > 0) = p_bounce (prop:threestate (iii))",
         note="the per-trajectory median p_bounce is 0.078 (rem:delta-closure); the pooled rate is 0.0772"),
    Item("delta.tolerance_count", _D, "rem:statlyap table: \"Direct count (tolerance 0.05) 0.049\" vs δ_emp 0.0483",
         r"Direct count (tolerance $0.05$) & $\mathbf{0.049}$", "identity", ("0.0483",), "0.049",
         "P(Δ_t > 0.05) = δ_emp (rem:delta-closure)",
         note="the per-trajectory median δ_emp is 0.049; the pooled δ_emp is 0.0483"),
    Item("delta.relapse_steps", _D, "rem:statlyap: \"the 4.9% relapse steps\"", r"the $4.9\%$ relapse steps",
         "diff", ("100", "95.1"), "4.9", "100 − 95.1"),
    Item("delta.delaunay_nodes", _D, "app:impl: \"25k nodes → 74,593 adjacency edges\" (planar Delaunay: E ≤ 3n − 6)",
         r"25k nodes $\to$ 74{,}593 adjacency edges", "planar_min_nodes", ("74593",), "25000",
         "smallest n with 3n − 6 ≥ 74593", relation="<=", exact=True,
         note="consistent: '25k' must mean at least 24,867 nodes"),
    Item("t5.w1_segments", _D, "rem:t5-numeric: mean 10.35 between the segment means 10.40 / 7.65",
         r"segment means: graph segment $10.40$ / terminal segment $7.65$", "mixture_weight", ("10.35", "10.40", "7.65"),
         "0–1", "terminal share f: 10.40 (1 − f) + 7.65 f = 10.35", relation="in"),
]

_C = "clopper_pearson"
ITEMS += [
    Item("cp.edges", _C, "rem:t5-numeric, app:regime: CP95 for 0/420292 deleted edges",
         r"$0/420292$ edges, with connectivity $100\%$", "cp_upper", ("0", "420292", "0.95"), "7.1e-6",
         "one-sided Clopper–Pearson 95% upper bound, x = 0"),
    Item("cp.anchor", _C, "rem:t5-numeric: CP95 for 0/48029 anchoring failures",
         r"among all $48029$ planning steps", "cp_upper", ("0", "48029", "0.95"), "6.2e-5",
         "one-sided Clopper–Pearson 95% upper bound, x = 0"),
    Item("cp.near_wall_share", _C, "rem:t5-numeric: P(near-wall) = 23.9% with 11494 of 48029 steps",
         r"$\mathbb{P}(\text{near-wall})=23.9\%$", "percent", ("11494", "48029"), "23.9", "100 · 11494 / 48029",
         note="the conditional count 0/11494 is printed but its bound is not: one-sided CP95 = 2.6e-4"),
]

_F = "filter_budget"
ITEMS += [
    Item("budget.c_k", _F, "rem:t5-numeric: c_k = k / ln P = 1.091 (P = 6e4, k = 12)", r"$c_k=k/\ln P=1.091$",
         "c_k", ("12", "60000"), "1.091", "12 / ln(6×10^4)"),
    Item("budget.c_k.regime", _F, "app:regime: c_k = 1.09", r"$c_k=1.09$", "c_k", ("12", "60000"), "1.09", "12 / ln(6×10^4)"),
    Item("budget.exponent", _F, "rem:t5-numeric: P^{0.932}", r"$P^{0.932}\approx 2.8\times10^4\gg 1$",
         "budget_exponent", ("12", "60000"), "0.932", "1 − c_k / 16"),
    Item("budget.value", _F, "rem:t5-numeric: P^{1−c_k/16} ≈ 2.8×10^4", r"$P^{0.932}\approx 2.8\times10^4\gg 1$",
         "budget", ("12", "60000"), "2.8e4", "P^(1 − c_k/16)"),
    Item("budget.k_nonvacuous", _F, "rem:t5-numeric, app:regime: \"non-vacuity requires k ≥ 178\"",
         r"non-vacuity requires $k\ge 178$", "k_nonvacuous", ("60000",), "178",
         "smallest integer k with P^(1 − k/(16 ln P)) < 1, i.e. k > 16 ln P = 176.03", exact=True,
         note="178 would be right for 6.36e4 ≤ P < 6.77e4; with P ≤ 4e4 (def:graph) it is 170"),
    Item("budget.P_bound", _F, "def:graph \"P ≤ 4×10^4\" vs rem:t5-numeric \"our experimental graph (6×10^4 nodes)\"",
         r"on our experimental graph ($6\times10^4$ nodes, $k=12$)", "identity", ("60000",), "4e4",
         "P of rem:t5-numeric ≤ the bound of def:graph", relation="<=", exact=True,
         note="internal inconsistency: def:graph subsamples to P ≤ 4×10^4 nodes"),
    Item("budget.edges_vs_P", _F, "rem:t5-numeric: 420292 candidate edges need P ≥ |E| / k", r"$0/420292$ edges, with connectivity",
         "knn_min_nodes", ("420292", "12"), "6e4", "smallest P with P k ≥ 420292 (each node adds ≤ k candidates)",
         relation="<=", exact=True),
    Item("budget.edges_vs_largest_graph", _F, "app:impl \"the largest graph (AntMaze-giant, 25k nodes, k=12)\" vs 420292 edges",
         r"the largest graph (AntMaze-giant, 25k nodes, $k{=}12$)", "knn_min_nodes", ("420292", "12"), "25000",
         "smallest P with P k ≥ 420292", relation="<=", exact=True,
         note="a 25k-node k=12 kNN graph has at most 300,000 candidate edges; the audited 420,292 need ≥ 35,025 nodes"),
]

_3 = "t3_constants"
ITEMS += [
    Item("t3.sep_constant", _3, "rem:t3-constants: Δ_shape + 4ε_env ≈ 1.79", r"$\Delta_{\mathrm{shape}}+4\varepsilon_{\mathrm{env}}\approx 1.79$",
         "a_plus_cb", ("0.346", "4", "0.361"), "1.79", "0.346 + 4 × 0.361"),
    Item("t3.false_bound", _3, "rem:t3-constants (ii): 1.067 = Δ_shape + 2ε_env", r"$0.530\le 1.067$",
         "a_plus_cb", ("0.346", "2", "0.361"), "1.067", "0.346 + 2 × 0.361",
         note="from the printed inputs 0.346 + 0.722 = 1.068; 1.067 is consistent only with unrounded inputs"),
    Item("t3.max_subthreshold", _3, "rem:t3-constants (ii): maximal subthreshold depth 0.530 = max over tasks of (τ − gap), rerun registry",
         r"$0.530\le 1.067$", "max_diff_pairs", ("0.247", "0.066", "0.557", "0.027", "0.697", "0.177", "0.077", "0.019"),
         "0.530", "max(τ_t − gap_t), t = t2..t5 (rerun column of the per-registry table)"),
    Item("t3.union_registry", _3, "rem:t3-constants: \"union registry of 25 gate entries (archive ∪ rerun)\"",
         r"of 25 gate entries (archive $\cup$ rerun)", "union_count",
         ("{6}", "{6}", "{5,19,29,41,63}", "{5,19,29,41,63}", "{5,9,29,40}", "{29,34,39}", "{a2,a13}",
          "{5,25,51}", "{6,17,21,28,36,43}", "{6,17,28,32,36,45}"), "25",
         "Σ_t |archive_t ∪ rerun_t| (t4's 32-bin archive entries counted apart)", exact=True),
    Item("t3.union_partition", _3, "rem:t3-constants: 20 testable + 4 not reproduced + 1 skipped",
         r"20 gates admit the complete", "sum", ("20", "4", "1"), "25", "20 + 4 + 1", exact=True),
    Item("t3.archive_only", _3, "rem:t3-constants: \"4 archive-only entries were not reproduced by the rerun\"",
         r"4 archive-only entries were not reproduced", "archive_only_count",
         ("{5,19,29,41,63}", "{5,19,29,41,63}", "{5,9,29,40}", "{29,34,39}", "{6,17,21,28,36,43}",
          "{6,17,28,32,36,45}"),
         "4", "Σ_t |archive_t ∖ rerun_t| by exact bin (64-bin tasks t2, t3, t5)", exact=True,
         note="exact-bin matching gives t3 {5, 9, 40} and t5 {21, 43}; the paper's matching rule is not stated "
              "(t4's 32-bin archive entries cannot be compared bin by bin)"),
    Item("t3.cheeger_ratio", _3, "app:regime: Cheeger witness \"Left ≤0.072; right ≥0.081\", \"ratio ≤0.89\"",
         r"Left $\le0.072$; right $\ge0.081$", "ratio", ("0.072", "0.081"), "0.89", "0.072 / 0.081", relation="<="),
    *[Item(f"e1.ratio.{reg}", _3, f"tab:e1, regime {reg}: persistence / τ", anchor, "ratio", (p, tau), r,
           f"{p} / {tau}")
      for reg, p, tau, r, anchor in (("M", "3.74", "0.45", "8.3", r"& dual & 3.74 & 0.45 & 8.3$\times$"),
                                     ("A", "4.16", "0.68", "6.1", r"& single & 4.16 & 0.68 & 6.1$\times$"),
                                     ("B", "5.07", "0.60", "8.5", r"B (right only) & single & 5.07 & 0.60 & 8.5$\times$"),
                                     ("BLK", "5.07", "0.60", "8.5", r"BLK (left blocked) & deleted & 5.07 & 0.60 & 8.5$\times$"))],
    Item("kitchen.recursive.min", _3, "fig:kitchen-recursive: \"persistences 0.88--1.63\" vs the four top persistences",
         r"persistences $0.88$--$1.63$", "minimum", ("1.114", "0.883", "1.028", "1.633"), "0.88", "min of the top persistences"),
    Item("kitchen.recursive.max", _3, "fig:kitchen-recursive: \"persistences 0.88--1.63\"",
         r"persistences $0.88$--$1.63$", "maximum", ("1.114", "0.883", "1.028", "1.633"), "1.63", "max of the top persistences"),
    Item("h1.annulus.lifetime", _3, "app:h1: annulus bar [0, 4.596]", r"one long finite bar ($[0,4.596]$, lifetime $4.596$)",
         "diff", ("4.596", "0"), "4.596", "death − birth"),
    Item("h1.task4.secondary", _3, "app:h1: task 4 secondary bar [1.118, 2.062]", r"secondary bar $[1.118,2.062]$ (lifetime $0.944$)",
         "diff", ("2.062", "1.118"), "0.944", "death − birth"),
    *[Item(f"h1.lattice.{v}", _3, f"app:h1: bar endpoint {v} is a grid distance h √(a² + b²), h = 0.5", anchor,
           "lattice_distance", (v, "0.5"), v, "h √n, n the nearest sum of two squares to (v / h)²")
      for v, anchor in (("2.062", r"$[0,2.062]$ (lifetime $2.062$)"), ("2.500", r"$[0,2.500]$ (lifetime $2.500$)"),
                        ("2.236", r"$[0,2.236]$ (lifetime $2.236$)"), ("1.118", r"secondary bar $[1.118,2.062]$"))],
]

_S = "statistics"
ITEMS += [
    *[Item(f"stats.ci_mid.{nm}", _S, f"app:transfer statistical protocol: {nm} {d}, CI [{lo}, {hi}]", anchor,
           "midpoint", (lo, hi), d, "(lo + hi) / 2")
      for nm, d, lo, hi, anchor in (("overall_vs_direct", "10.8", "7.2", "14.4", r"CI $[+7.2,+14.4]$"),
                                    ("overall_vs_spectral", "18.5", "17.0", "20.0", r"CI $[+17.0,+20.0]$"),
                                    ("recursion", "5.0", "1.7", "8.3", r"CI $[+1.7,+8.3]$"))],
    *[Item(f"stats.p_from_ci.{nm}", _S, f"app:transfer: paired t (df = 4) p from Δ = {d}, CI [{lo}, {hi}]", anchor,
           "p_from_ci", (d, lo, hi, "4"), p, "2 sf_t4(Δ / SE), SE = (hi − lo) / (2 t_{0.975, 4})")
      for nm, d, lo, hi, p, anchor in (("overall_vs_direct", "10.8", "7.2", "14.4", "1.1e-3", r"CI $[+7.2,+14.4]$ ($p{=}1.1\times10^{-3}$)"),
                                       ("overall_vs_spectral", "18.5", "17.0", "20.0", "3.9e-6", r"CI $[+17.0,+20.0]$ ($p{=}3.9\times10^{-6}$)"),
                                       ("recursion", "5.0", "1.7", "8.3", "0.014", r"CI $[+1.7,+8.3]$ ($p{=}0.014$)"))],
]
ITEMS += _grim_items({k: (v, 5) for k, v in TRANSFER_ROWS.items()}, "tab:transfer", "transfer")
ITEMS += _grim_items({k: (v, 5) for k, v in RECURSION_ROWS.items()}, "tab:recursion (σ convention not stated)",
                     "recursion", convention="either",
                     revised_after_data={"what": "σ convention: population → either (sample or population)",
                                         "reason": "issue #14: tab:recursion does not state its convention; "
                                                   "recur t2/t3 fit only the sample SD"})
ITEMS += _grim_items({k: (v, 3) for k, v in SIGMA_ANT_ROWS.items()}, "tab:transfer-sigma (Ant)", "sigma.ant")
ITEMS += _grim_items(SIGMA_HUMANOID_ROWS, "tab:transfer-sigma (Humanoid)", "sigma.humanoid")
ITEMS += _grim_items({"task 2": (r"task 2 & 84.0$\pm$8.0 & 96.7$\pm$3.1", 3),
                      "task 5": (r"task 5 & 94.0$\pm$2.0 & 97.3$\pm$2.3", 3)},
                     "tab:ph-probe (σ convention not stated)", "ph_probe", convention="either",
                     columns=("PH-gate", "lookahead"))

_P = "proof_constants"
ITEMS += [
    Item("proof.doukhan_rio", _P, "rem:mixcov: 4‖f‖∞‖g‖∞ with |(X_i)_ab| ≤ 2√m M² gives eq:mixrate's 16 m M⁴",
         r"applied with $|(X_i)_{ab}|\le 2\sqrt{m}M^2$", "doukhan_rio", ("16", "1.5"), None,
         "4 (2 √m M²)² at m = 16, M = 1.5", stated_op="sixteen_m_M4", stated_args=("16", "1.5")),
    Item("proof.jac_variance", _P, "lem:jac-bound / thm:t4-second: E‖X_i‖²_F ≤ (2√m M²)² = 4 m M⁴",
         r"$\E\|X_i\|_F^2\le(2\sqrt{m}M^2)^2=4mM^4$", "square_2sqrtm_M2", ("16", "1.5"), None,
         "(2 √m M²)² at m = 16, M = 1.5", stated_op="four_m_M4", stated_args=("16", "1.5")),
    Item("proof.t4_window", _P, "thm:t4 (b): ε_P(η) < λ/2 ⇔ P_eff > 64 m³ M⁴ / (η λ²)",
         r"$P_{\mathrm{eff}}>64\,m^3M^4/\big(\eta\,(\lambda_{\min}^{+})^2\big)$", "t4_threshold",
         ("16", "1.5", "0.1", "0.25"), None, "P_eff solving √(16 m³ M⁴ / (η P_eff)) = λ/2 at m = 16, M = 1.5, η = 0.1, λ = 0.25",
         stated_op="sixty_four_threshold", stated_args=("16", "1.5", "0.1", "0.25")),
    Item("proof.t4_second_last_step", _P, "thm:t4-second: 4 m M⁴ P + 16 m³ M⁴ P (S̄ − 1) ≤ 16 m³ M⁴ P S̄",
         r"\le\frac{16m^3M^4}{P}\,\bar S,", "t4_second_lhs", ("16", "1.5", "1000", "7"), None,
         "(4 m M⁴ P + 16 m³ M⁴ P (S̄ − 1)) / P² at m = 16, M = 1.5, P = 1000, S̄ = 7", relation="<=",
         stated_op="t4_second_rhs", stated_args=("16", "1.5", "1000", "7")),
    Item("proof.filter_iii_strict", _P, "lem:filter (iii): (w_min/8)/(2δ_P) \"> w_min/(16δ_P)\"",
         r"\;>\;\frac{w_{\min}}{16\delta_P}", "filter_iii_lhs", ("1", "0.02"), None,
         "(w/8) / (2 δ) at w = 1, δ = 0.02", relation=">",
         stated_op="filter_iii_rhs", stated_args=("1", "0.02"),
         note="the two sides are equal for every w, δ: the displayed strict '>' is an equality (harmless: "
              "the next step, > 2.5 for δ_P < w_min/40, is strict)"),
    Item("proof.filter_iii_threshold", _P, "lem:filter (iii): δ_P < w_min/40 ⇒ w_min/(16 δ_P) > 2.5 (at the boundary: = 2.5)",
         r"$\delta_P<w_{\min}/40$", "filter_iii_rhs", ("1", "0.025"), "2.5", "w / (16 δ) at δ = w / 40",
         exact=True),
    Item("proof.chernoff_locality", _P, "lem:filter (i): e^{−μ/8} ≤ e^{−k/2} for μ ≥ 4k",
         r"$\Pr(N<k)\le e^{-\mu/8}\le e^{-k/2}=P^{-c_k/2}$", "chernoff_exponent", ("4", "12"), None,
         "−μ/8 at μ = 4k, k = 12", stated_op="minus_half_k", stated_args=("12",)),
    Item("proof.azuma", _P, "lem:martingale (eq:azuma): exp(−t²/(2HB²)) = α at t = B√(2H log 1/α)",
         r"+B\sqrt{2H\log(1/\alpha)}", "azuma_level", ("0.5", "400", "0.05"), None,
         "exp(−t² / (2 H B²)), t = B √(2 H ln(1/α)), B = 0.5, H = 400, α = 0.05",
         stated_op="identity", stated_args=("0.05",)),
    Item("proof.m_over_peff.d2", _P, "asm:mix measured basis: \"m/P_eff ≈ 0.02–0.04\" vs eq:sbar with d = 2",
         r"$m/P_{\mathrm{eff}}\approx 0.02$--$0.04$", "m_over_peff", ("16", "25000", "0.37", "1.65", "2"), "0.02–0.04",
         "m / (P (r_NN / d*)^d), P = 2.5×10^4 (fig:subsample), d = 2 (M = M_xy): order of magnitude only",
         relation="order", sources=(r"$d^\star\approx 1.65$", r"$r_{NN}\approx 0.37$", r"($m=16$, MLP)"),
         not_printed=(1, 4),
         note="eq:sbar is an order statement (S̄ = O((d*/r_NN)^d), P_eff ∼ P (r_NN/d*)^d), not an equality: "
              "the item only checks that the recomputed value is within one decade of the printed range "
              "(d = 2 gives 0.013, d = 3 gives 0.057)",
         revised_after_data={"what": "equality with the printed range replaced by an order-of-magnitude check "
                                     "(within a factor 10 of 0.02–0.04)",
                             "reason": "issue #14: eq:sbar holds up to an unstated constant (O(·), ∼)"}),
]

GROUPS: dict[str, str] = {
    "tables": "table 'overall' means, deltas printed in the text, counts and percentages",
    "delta_closure": "δ-closure: product, ratios, rival models, bounce count, consistency with rem:statlyap",
    "clopper_pearson": "Clopper–Pearson bounds for the zero counts of rem:t5-numeric",
    "filter_budget": "c_k = k/ln P, the budget P^(1−c_k/16), non-vacuity k, P and edge-count consistency",
    "t3_constants": "T3 constants, gaps and registry counts, E1 ratios, Cheeger ratio, H1 bars",
    "statistics": "CI midpoints, p-values from the CIs (paired t, df = 4), GRIMMER checks of mean ± σ",
    "proof_constants": "constants of the proofs (T2, T4, T5) evaluated at sample points",
}
_GROUP_LABELS = {
    "tables": "tab:transfer, tab:recursion, tab:transfer-sigma, tab:main, tab:ph-probe, tab:e2, tab:perturb, app:layout",
    "delta_closure": "rem:delta-closure, prop:threestate, rem:statlyap, app:impl, rem:t5-numeric",
    "clopper_pearson": "rem:t5-numeric, app:regime",
    "filter_budget": "rem:t5-numeric, app:regime, def:graph, app:impl",
    "t3_constants": "rem:t3-constants, tab:e1, app:regime, fig:kitchen-recursive, app:h1",
    "statistics": "app:transfer (statistical protocol), tab:transfer, tab:recursion, tab:transfer-sigma, tab:ph-probe",
    "proof_constants": "rem:mixcov, lem:jac-bound, thm:t4-second, thm:t4, lem:filter, lem:martingale, asm:mix",
}

# =========================================================================== operations
# primary: floats (numpy / scipy / project code); oracle: exact or independent


def _mean(xs):
    return float(np.mean(np.asarray(xs, dtype=float)))


def _difference(a, b):
    return float(a) - float(b)


def _ratio(a, b):
    return float(a) / float(b)


def clopper_pearson_two_sided(x: int, n: int, level: float = 0.95) -> float:
    """The *two-sided* CP upper limit (the wrong one for a one-sided bound): kept for
    the must-FAIL test."""
    from scipy import stats
    return float(stats.beta.ppf(1 - (1 - level) / 2, x + 1, n - x)) if x < n else 1.0


def _cp_primary(x, n, level):
    from theorems.stats import cp_upper
    return cp_upper(int(x), int(n), float(level))


def _filter_budget_primary(P, k):
    from theorems.t2_filter import filter_budget
    return filter_budget(float(P), int(k))


def t4_cdf(t: float) -> float:
    r"""Student-t CDF with 4 degrees of freedom in closed form (the oracle of the p-values).

    .. math::
        F(t) = \tfrac12 + \tfrac34\,w\,(1 - w^2/3), \qquad w = \frac{t}{2\sqrt{1 + t^2/4}},

    so that :math:`1 - F = (1 - w)^2 (2 + w) / 4` for ``t ≥ 0`` (used without cancellation
    by ``_t4_sf``)."""
    u = t * t / 4.0
    return 0.5 + 0.375 * (t / math.sqrt(1 + u)) * (1 - t * t / (12 * (1 + u)))


def _t4_sf(t: float) -> float:
    u = t * t / 4.0
    w = t / (2.0 * math.sqrt(1 + u))      # ∈ [0, 1) for t ≥ 0
    # 1 − F = 1/2 − (3/4) w (1 − w²/3) = (1 − w)² (2 + w) / 4
    return (1 - w) ** 2 * (2 + w) / 4.0 if t >= 0 else 1 - _t4_sf(-t)


def _t4_ppf(p: float) -> float:
    lo, hi = 0.0, 1e3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t4_cdf(mid) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------ GRIMMER (σ lattice)
@functools.lru_cache(maxsize=None)
def _reachable(n: int, top: int) -> np.ndarray:
    """R[s, q] = some multiset of n values in 0..top has sum s and sum of squares q
    (dynamic programming, unbounded multiplicities)."""
    S, Q = n * top + 1, n * top * top + 1
    R = np.zeros((n + 1, S, Q), dtype=bool)
    R[0, 0, 0] = True
    for v in range(top + 1):
        for c in range(n):               # ascending c: value v may be reused
            src = R[c, : S - v, : Q - v * v]
            R[c + 1, v:, v * v:] |= src
    return R[n]


def _sd_candidates_dp(mean: float, n: int, episodes: int, ddof: int) -> list[float]:
    step = 100.0 / episodes                        # per-seed rates are multiples of step %
    R = _reachable(n, episodes)
    out = []
    for s in range(R.shape[0]):
        if abs(step * s / n - mean) <= 0.05 + 1e-9:
            qs = np.flatnonzero(R[s])
            var = (qs - s * s / n) / (n - ddof)
            out += list(step * np.sqrt(np.maximum(var, 0.0)))
    return out


def _partitions(total: int, parts: int, top: int):
    """Non-increasing tuples of ``parts`` values in 0..top summing to ``total``."""
    if parts == 0:
        if total == 0:
            yield ()
        return
    for v in range(min(top, total), -1, -1):
        if v * parts < total:
            break
        for rest in _partitions(total - v, parts - 1, v):
            yield (v,) + rest


def _sd_candidates_enum(mean: float, n: int, episodes: int, ddof: int) -> list[float]:
    """Same candidates by explicit enumeration of the multisets (integer arithmetic)."""
    step = Fraction(100, episodes)
    m = Fraction(str(mean))
    out = []
    for s in range(n * episodes + 1):
        if abs(step * s / n - m) <= Fraction(1, 20):
            qs = {sum(v * v for v in tup) for tup in _partitions(s, n, episodes)}
            # variance in units² = (n q − s²) / (n (n − ddof)), exact integers
            out += [float(step) * math.sqrt((n * q - s * s) / (n * (n - ddof))) for q in sorted(qs)]
    return out


def grimmer_sd(mean: float, sd: float, n: int, episodes: int = 50, convention: str = "population",
               *, method: str = "dp") -> float:
    """The achievable standard deviation closest to ``sd`` among n per-seed success rates
    (multiples of 100/episodes %) whose mean rounds to ``mean`` (to 0.1). NaN when no
    integer success count has that mean (the GRIM test fails)."""
    ddofs = {"population": (0,), "sample": (1,), "either": (0, 1)}[convention]
    best = float("nan")
    for ddof in ddofs:
        if method == "dp":
            cands = _sd_candidates_dp(mean, n, episodes, ddof)
        else:
            cands = _sd_candidates_enum(mean, n, episodes, ddof)
        for c in cands:
            if math.isnan(best) or abs(c - sd) < abs(best - sd):
                best = float(c)
    return best


# ---------------------------------------------------------------- lattice distances
def _lattice_primary(v, h):
    target = (float(v) / float(h)) ** 2
    best = None
    lim = int(math.isqrt(int(target) + 2)) + 1
    for a in range(lim + 1):
        for b in range(a, lim + 1):
            d = float(h) * math.sqrt(a * a + b * b)
            if best is None or abs(d - float(v)) < abs(best - float(v)):
                best = d
    return best


def _is_sum_two_squares(n: int) -> bool:
    a = 0
    while a * a <= n:
        r = math.isqrt(n - a * a)
        if r * r == n - a * a:
            return True
        a += 1
    return False


def _lattice_oracle(v, h):
    target = (Fraction(v) / Fraction(h)) ** 2
    base = math.floor(target)
    best = None
    for n in range(max(0, base - 50), base + 51):
        if _is_sum_two_squares(n):
            d = float(Fraction(h)) * math.sqrt(n)
            if best is None or abs(d - float(Fraction(v))) < abs(best - float(Fraction(v))):
                best = d
    return best


# ----------------------------------------------------------------- decimal helpers
def _dec(s) -> Decimal:
    return Decimal(_clean(s)) if isinstance(s, str) else Decimal(s)


def _dln(x: Decimal) -> Decimal:
    with localcontext() as c:
        c.prec = 50
        return x.ln()


def _dexp(x: Decimal) -> Decimal:
    with localcontext() as c:
        c.prec = 50
        return x.exp()


def _sets(*specs):
    out = []
    for s in specs:
        out.append({x.strip() for x in s.strip("{}").split(",") if x.strip()})
    return out


def _default_primary(*, mean=_mean, difference=_difference, ratio=_ratio, cp_upper=_cp_primary,
                     filter_budget=_filter_budget_primary, t_ppf=None, t_sf=None,
                     sd_search=grimmer_sd, sqrt=math.sqrt, exp=math.exp, log=math.log) -> dict[str, Callable]:
    """The primary implementations, built from the (overridable) building blocks."""
    if t_ppf is None or t_sf is None:
        from scipy import stats
        t_ppf = t_ppf or (lambda q, df: float(stats.t.ppf(q, df)))
        t_sf = t_sf or (lambda x, df: float(stats.t.sf(x, df)))

    def p_from_ci(d, lo, hi, df):
        se = (hi - lo) / (2 * t_ppf(0.975, df))
        return 2 * t_sf(abs(d) / se, df)

    def union_count(*specs):
        total = 0
        for a, b in zip(specs[::2], specs[1::2]):
            sa, sb = _sets(a, b)
            total += len(sa | sb)
        return total

    def archive_only(*specs):
        return sum(len(a - b) for a, b in zip(*[iter(_sets(*specs))] * 2))

    return {
        "mean": lambda *xs: mean(list(xs)),
        "diff": difference,
        "diff3": lambda a, b, c: difference(difference(a, b), c),
        "sum": lambda *xs: float(np.sum(xs)),
        "product": lambda a, b: float(a) * float(b),
        "ratio": ratio,
        "ratio_of_product": lambda a, b, c: ratio(float(a) * float(b), c),
        "percent": lambda k, n: 100.0 * ratio(k, n),
        "midpoint": lambda lo, hi: mean([lo, hi]),
        "rel_dev_pct": lambda a, b: 100.0 * (ratio(a, b) - 1.0),
        "pop_sd": lambda *xs: float(np.std(np.asarray(xs, float))),
        "mean_diff3": lambda a1, a2, a3, b1, b2, b3: difference(mean([a1, a2, a3]), mean([b1, b2, b3])),
        "max_abs_diff": lambda *xs: float(np.max(np.abs(np.subtract(xs[: len(xs) // 2], xs[len(xs) // 2:])))),
        "identity": lambda x: float(x),
        "range_count": lambda lo, hi: float(hi - lo + 1),
        "range_count_half_open": lambda lo, hi: float(hi - lo),
        "minimum": lambda *xs: float(min(xs)),
        "maximum": lambda *xs: float(max(xs)),
        "a_plus_cb": lambda a, c, b: float(a) + float(c) * float(b),
        "max_diff_pairs": lambda *xs: float(max(difference(a, b) for a, b in zip(xs[::2], xs[1::2]))),
        "union_count": union_count,
        "archive_only_count": archive_only,
        "cp_upper": cp_upper,
        "c_k": lambda k, P: filter_budget(P, k)["c_k"],
        "budget_exponent": lambda k, P: filter_budget(P, k)["exponent"],
        "budget": lambda k, P: filter_budget(P, k)["budget"],
        "k_nonvacuous": lambda P: float(filter_budget(P, 12)["k_nonvacuous"]),
        "knn_min_nodes": lambda E, k: float(math.ceil(ratio(E, k))),
        "planar_min_nodes": lambda E: float(math.ceil(ratio(E + 6, 3))),
        "mixture_weight": lambda m, a, b: ratio(difference(a, m), difference(a, b)),
        "p_from_ci": p_from_ci,
        "grimmer_sd": lambda m, sd, n, ep, conv: sd_search(m, sd, int(n), int(ep), conv),
        "lattice_distance": _lattice_primary,
        "doukhan_rio": lambda m, M: 4 * (2 * sqrt(m) * M ** 2) ** 2,
        "square_2sqrtm_M2": lambda m, M: (2 * sqrt(m) * M ** 2) ** 2,
        "t4_threshold": lambda m, M, eta, lam: 16 * m ** 3 * M ** 4 / (eta * (lam / 2) ** 2),
        "t4_second_lhs": lambda m, M, P, S: (4 * m * M ** 4 * P + 16 * m ** 3 * M ** 4 * P * (S - 1)) / P ** 2,
        "filter_iii_lhs": lambda w, d: (w / 8) / (2 * d),
        "filter_iii_rhs": lambda w, d: w / (16 * d),
        "chernoff_exponent": lambda c, k: -(c * k) / 8,
        "azuma_level": lambda B, H, alpha: exp(-(B * sqrt(2 * H * log(1 / alpha))) ** 2 / (2 * H * B * B)),
        "m_over_peff": lambda m, P, r, ds, d: m / (P * (r / ds) ** d),
    }


def _o_cp(x, n, level):
    x, n = int(_clean(x)), int(_clean(n))
    lv = _dec(level)
    if x == 0:                                        # closed form 1 − (1 − level)^{1/n}
        return float(1 - _dexp(_dln(1 - lv) / n))
    # x > 0: bisection on the exact binomial CDF, P(X ≤ x; p) = 1 − level
    lo, hi = 0.0, 1.0
    for _ in range(200):
        p = 0.5 * (lo + hi)
        cdf = sum(math.comb(n, i) * p ** i * (1 - p) ** (n - i) for i in range(x + 1))
        lo, hi = (p, hi) if cdf > 1 - float(lv) else (lo, p)
    return 0.5 * (lo + hi)


def _o_budget(k, P):
    ck = _dec(k) / _dln(_dec(P))
    e = 1 - ck / 16
    return ck, e, _dexp(_dln(_dec(P)) * e)


def _o_knonvac(P):
    lnP = _dln(_dec(P))
    k = 1
    while _dexp(lnP * (1 - (Decimal(k) / lnP) / 16)) >= 1:   # direct search, no closed form
        k += 1
    return k


def _o_p_from_ci(d, lo, hi, df):
    if int(_clean(df)) != 4:
        raise ValueError("df: the closed-form oracle covers 4 degrees of freedom only")
    se = float(_frac(hi) - _frac(lo)) / (2 * _t4_ppf(0.975))
    return 2 * _t4_sf(abs(float(_frac(d))) / se)


def _fr(*xs):
    return [_frac(x) for x in xs]


ORACLES: dict[str, Callable] = {
    "mean": lambda *xs: sum(_fr(*xs)) / len(xs),
    "diff": lambda a, b: _frac(a) - _frac(b),
    "diff3": lambda a, b, c: _frac(a) - _frac(b) - _frac(c),
    "sum": lambda *xs: sum(_fr(*xs)),
    "product": lambda a, b: _frac(a) * _frac(b),
    "ratio": lambda a, b: _frac(a) / _frac(b),
    "ratio_of_product": lambda a, b, c: _frac(a) * _frac(b) / _frac(c),
    "percent": lambda k, n: 100 * _frac(k) / _frac(n),
    "midpoint": lambda lo, hi: (_frac(lo) + _frac(hi)) / 2,
    "rel_dev_pct": lambda a, b: 100 * (_frac(a) / _frac(b) - 1),
    "pop_sd": lambda *xs: math.sqrt(sum((v - sum(_fr(*xs)) / len(xs)) ** 2 for v in _fr(*xs)) / len(xs)),
    "mean_diff3": lambda a1, a2, a3, b1, b2, b3: (sum(_fr(a1, a2, a3)) - sum(_fr(b1, b2, b3))) / 3,
    "max_abs_diff": lambda *xs: max(abs(a - b) for a, b in zip(_fr(*xs[: len(xs) // 2]), _fr(*xs[len(xs) // 2:]))),
    "identity": lambda x: _frac(x),
    "range_count": lambda lo, hi: len(range(int(_clean(lo)), int(_clean(hi)) + 1)),
    "range_count_half_open": lambda lo, hi: len(range(int(_clean(lo)), int(_clean(hi)))),
    "minimum": lambda *xs: sorted(_fr(*xs))[0],
    "maximum": lambda *xs: sorted(_fr(*xs))[-1],
    "a_plus_cb": lambda a, c, b: _frac(a) + _frac(c) * _frac(b),
    "max_diff_pairs": lambda *xs: sorted(a - b for a, b in zip(_fr(*xs[::2]), _fr(*xs[1::2])))[-1],
    "union_count": lambda *specs: sum(len(sorted(set(a.strip("{}").split(",")) | set(b.strip("{}").split(","))))
                                      for a, b in zip(specs[::2], specs[1::2])),
    "archive_only_count": lambda *specs: sum(sum(1 for x in a.strip("{}").split(",") if x not in b.strip("{}").split(","))
                                             for a, b in zip(specs[::2], specs[1::2])),
    "cp_upper": _o_cp,
    "c_k": lambda k, P: _o_budget(k, P)[0],
    "budget_exponent": lambda k, P: _o_budget(k, P)[1],
    "budget": lambda k, P: _o_budget(k, P)[2],
    "k_nonvacuous": _o_knonvac,
    "knn_min_nodes": lambda E, k: -(-_frac(E) // _frac(k)),
    "planar_min_nodes": lambda E: -(-(_frac(E) + 6) // 3),
    "mixture_weight": lambda m, a, b: (_frac(a) - _frac(m)) / (_frac(a) - _frac(b)),
    "p_from_ci": _o_p_from_ci,
    "grimmer_sd": lambda m, sd, n, ep, conv: grimmer_sd(float(_frac(m)), float(_frac(sd)), int(n), int(ep),
                                                        conv, method="enumerate"),
    "lattice_distance": _lattice_oracle,
    # symbolic items: exact rational evaluation (m = 16 is a perfect square: √m = 4)
    "doukhan_rio": lambda m, M: 4 * (2 * Fraction(math.isqrt(int(m))) * _frac(M) ** 2) ** 2,
    "square_2sqrtm_M2": lambda m, M: (2 * Fraction(math.isqrt(int(m))) * _frac(M) ** 2) ** 2,
    "t4_threshold": lambda m, M, eta, lam: 4 * 16 * _frac(m) ** 3 * _frac(M) ** 4 / (_frac(eta) * _frac(lam) ** 2),
    "t4_second_lhs": lambda m, M, P, S: (4 * _frac(m) * _frac(M) ** 4 * _frac(P)
                                         + 16 * _frac(m) ** 3 * _frac(M) ** 4 * _frac(P) * (_frac(S) - 1)) / _frac(P) ** 2,
    "filter_iii_lhs": lambda w, d: (_frac(w) / 8) / (2 * _frac(d)),
    "filter_iii_rhs": lambda w, d: _frac(w) / (16 * _frac(d)),
    "chernoff_exponent": lambda c, k: -(_frac(c) * _frac(k)) / 8,
    "azuma_level": lambda B, H, alpha: _frac(alpha),      # exp(−log(1/α)) = α exactly
    "m_over_peff": lambda m, P, r, ds, d: _frac(m) / (_frac(P) * (_frac(r) / _frac(ds)) ** int(d)),
    # the paper's printed formulas (stated side of symbolic items)
    "sixteen_m_M4": lambda m, M: 16 * _frac(m) * _frac(M) ** 4,
    "four_m_M4": lambda m, M: 4 * _frac(m) * _frac(M) ** 4,
    "sixty_four_threshold": lambda m, M, eta, lam: 64 * _frac(m) ** 3 * _frac(M) ** 4 / (_frac(eta) * _frac(lam) ** 2),
    "t4_second_rhs": lambda m, M, P, S: 16 * _frac(m) ** 3 * _frac(M) ** 4 / _frac(P) * _frac(S),
    "minus_half_k": lambda k: -_frac(k) / 2,
}

PRIMARY = _default_primary   # call with overrides to get the op table

# =========================================================================== evaluation

_PAPER: dict[str, Any] = {}


def paper_source() -> str | None:
    """The paper's LaTeX source (``../shared/paper/*.txt``), or None if absent."""
    if "text" not in _PAPER:
        files = sorted((SHARED_CLAIMS_MD.parent / "paper").glob("*.txt"))
        _PAPER["text"] = files[0].read_text(encoding="utf-8") if files else None
    return _PAPER["text"]


def _line_of(anchor: str) -> int | None:
    text = paper_source()
    if text is None:
        return None
    i = text.find(anchor)
    return None if i < 0 else text.count("\n", 0, i) + 1


_TEX_NUM = re.compile(r"(?<![\d.])-?\d+(?:\.\d+)?(?:\s*\\times\s*10\^\{?(-?\d+)\}?)?(?!\d)")


def printed_values(tex: str) -> set[float]:
    r"""Absolute values of the numbers printed in a LaTeX fragment (``74{,}593``,
    ``6\times10^4``, ``$-1.6$`` understood)."""
    t = tex.replace("{,}", "").replace("−", "-")
    out = set()
    for m in _TEX_NUM.finditer(t):
        base = re.match(r"-?\d+(?:\.\d+)?", m.group(0)).group(0)
        out.add(abs(float(base) * (10 ** int(m.group(1)) if m.group(1) else 1)))
    return out


def unanchored_inputs(item: Item, text: str | None = None) -> list[str]:
    """The printed numeric inputs of ``item`` found neither in its anchor nor in its
    ``sources`` (each of which must itself be an exact substring of the paper); args
    listed in ``not_printed`` are exempt. [] when every input is accounted for."""
    text = paper_source() if text is None else text
    frags = (item.anchor,) + tuple(item.sources)
    if text is not None and any(f not in text for f in frags):
        return [f"source not in the paper: {f!r}" for f in frags if f not in text]
    vals = set().union(*(printed_values(f) for f in frags))
    return [a for i, a in enumerate(item.args)
            if i not in item.not_printed and _is_num(a) and abs(_num(a)) not in vals]


def _parse_arg(s):
    if isinstance(s, str) and _is_num(s):
        return _num(s)
    return s


def _to_float(x) -> float:
    return float(x)


def _close(a: float, b: float, rtol: float = 1e-9) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return abs(a - b) <= rtol * max(1.0, abs(a), abs(b))


def _bounds(stated: str) -> tuple[str, str]:
    lo, hi = re.split(r"\s*[–-]{1,2}\s*(?=\d)", stated.strip(), maxsplit=1)
    return lo, hi


def evaluate(item: Item, ops: Mapping[str, Callable]) -> ItemResult:
    """Recompute one item with ``ops`` (primary) and its oracle; compare with the print."""
    line = _line_of(item.anchor)
    args = [_parse_arg(a) for a in item.args]
    try:
        rec = _to_float(ops[item.op](*args))
        orc = _to_float(ORACLES[item.op](*item.args))
    except Exception as exc:  # noqa: BLE001 - reported as a failed recomputation
        return ItemResult(item, None, None, None, {}, None, False, line, f"{type(exc).__name__}: {exc}")
    oracle_ok = _close(rec, orc)
    # tolerance from the printed digits
    if item.stated_op is not None:
        stated_value = _to_float(ORACLES[item.stated_op](*item.stated_args))
        tol = {"stated": 1e-12 * max(1.0, abs(stated_value)), "inputs": 0.0}
    else:
        stated_value = None if item.relation in ("in", "order") else _num(item.stated)
        t_stated = 0.0 if item.exact else printed_tolerance(_clean(item.stated))["atol"] \
            if item.relation not in ("in", "order") else 0.0
        t_in = 0.0
        if not item.exact and item.op not in ("grimmer_sd", "lattice_distance"):
            for i, a in enumerate(item.args):
                if not _is_num(a):
                    continue
                h = _atol(a, item.int_rounded)
                if h == 0.0:
                    continue
                up, dn = list(args), list(args)
                up[i], dn[i] = args[i] + h, args[i] - h
                try:
                    t_in += abs(_to_float(ops[item.op](*up)) - _to_float(ops[item.op](*dn))) / 2
                except Exception:  # noqa: BLE001 - e.g. a ceil at a boundary; no propagation
                    pass
        tol = {"stated": t_stated, "inputs": t_in}
    tol["extra"] = item.extra_tol
    total = tol["stated"] + tol["inputs"] + item.extra_tol
    tol["total"] = total
    details = {}
    if math.isnan(rec):
        agrees = False
    elif item.relation == "in":
        lo, hi = _bounds(item.stated)
        tl, th = _atol(lo, item.int_rounded), _atol(hi, item.int_rounded)
        stated_value = [_num(lo), _num(hi)]
        agrees = _num(lo) - tl - total <= rec <= _num(hi) + th + total
    elif item.relation == "order":         # same order of magnitude: within a factor 10 of the range
        lo, hi = _bounds(item.stated)
        stated_value = [_num(lo), _num(hi)]
        agrees = _num(lo) / 10 <= rec <= _num(hi) * 10
        details["factor outside the printed range"] = (max(_num(lo) / rec, rec / _num(hi), 1.0)
                                                       if rec > 0 else float("inf"))
    elif item.relation == "=":
        agrees = abs(rec - stated_value) <= total
    elif item.relation == "<=":
        agrees = rec <= stated_value + total
    elif item.relation == ">=":
        agrees = rec >= stated_value - total
    elif item.relation == ">":
        agrees = rec > stated_value + total
    else:
        raise ValueError(f"relation: unknown {item.relation!r} in item {item.name}")
    if item.op == "grimmer_sd":     # which σ convention the printed cell fits
        m, sd, n, ep = float(args[0]), float(args[1]), int(args[2]), int(args[3])
        for conv in ("population", "sample"):
            near = _to_float(ops["grimmer_sd"](m, sd, n, ep, conv))
            details[f"nearest {conv} sd"] = near
            details[f"fits {conv}"] = bool(not math.isnan(near) and abs(near - sd) <= total + 1e-9)
        details["matches"] = [c for c in ("population", "sample") if details[f"fits {c}"]] or "neither"
    return ItemResult(item, rec, orc, stated_value, tol, bool(agrees), oracle_ok, line, details=details)


def audit(groups: Sequence[str] | None = None, **overrides) -> list[ItemResult]:
    """Every item (of ``groups``), recomputed with the primary ops (``overrides`` replace
    building blocks, see :func:`_default_primary`)."""
    ops = _default_primary(**overrides)
    return [evaluate(it, ops) for it in ITEMS if groups is None or it.group in groups]


# =========================================================================== claims

def _evidence(group: str, results: Sequence[ItemResult]) -> Evidence:
    bad = [r for r in results if r.error or not r.oracle_ok]
    differs = [r.item.name for r in results if r.agrees is False]
    agree = sum(r.agrees is True for r in results)
    measured = {"items": len(results), "agree": agree, "differ": len(differs),
                "differing": differs}
    details = {"items": [r.to_json() for r in results]}
    revised = {r.item.name: r.item.revised_after_data for r in results if r.item.revised_after_data}
    if revised:
        details["revised_after_data"] = {
            "what": "; ".join(sorted({v["what"] for v in revised.values()})),
            "reason": "; ".join(sorted({v["reason"] for v in revised.values()})),
            "items": sorted(revised)}
    ref = {r.item.name: r.item.stated for r in results if r.agrees is not None}
    tol = {r.item.name: round(r.tolerance.get("total", 0.0), 12) for r in results if r.agrees is not None}
    if bad:
        return Evidence(passed=False, measured=measured,
                        tried=f"{len(results)} printed numbers recomputed twice (primary and oracle)",
                        counterexample=[{"item": r.item.name, "primary": r.recomputed, "oracle": r.oracle,
                                         "error": r.error} for r in bad],
                        explanation=f"{len(bad)} items: the recomputation disagrees with its independent "
                                    f"oracle or could not run -- the arithmetic under check is wrong",
                        details=details, reference=ref, tolerance=tol, agrees=not differs)
    expl = ("every printed number agrees with its recomputation" if not differs else
            f"{len(differs)} printed numbers differ from their recomputation (findings, not failures): "
            + "; ".join(f"{r.item.name}: printed {r.item.stated}, recomputed {format_value(r.recomputed)}"
                        for r in results if r.agrees is False))
    return Evidence(passed=True, measured=measured,
                    tried=f"{len(results)} printed numbers recomputed twice (primary and oracle)",
                    reference=ref, tolerance=tol, agrees=not differs, explanation=expl, details=details)


def _register(group: str, code: tuple[str, ...], func):
    return claim(f"A.arith.{group}", kind="A", paper=_GROUP_LABELS[group],
                 statement=f"paper arithmetic: {GROUPS[group]}", code=code,
                 tolerance_reason="half a unit in the last printed digit of the result plus the "
                                  "propagated rounding of the printed inputs (theorems/paper_arithmetic.py)")(func)


_CODE = ("theorems.paper_arithmetic.evaluate",)


def _tables(ctx, *, mean=_mean, difference=_difference, ratio=_ratio):
    return _evidence("tables", audit(["tables"], mean=mean, difference=difference, ratio=ratio))


def _delta_closure(ctx, *, difference=_difference, ratio=_ratio):
    return _evidence("delta_closure", audit(["delta_closure"], difference=difference, ratio=ratio))


def _clopper_pearson(ctx, *, cp_upper=_cp_primary, ratio=_ratio):
    return _evidence("clopper_pearson", audit(["clopper_pearson"], cp_upper=cp_upper, ratio=ratio))


def _filter_budget(ctx, *, filter_budget=_filter_budget_primary, ratio=_ratio):
    return _evidence("filter_budget", audit(["filter_budget"], filter_budget=filter_budget, ratio=ratio))


def _t3_constants(ctx, *, difference=_difference, ratio=_ratio):
    return _evidence("t3_constants", audit(["t3_constants"], difference=difference, ratio=ratio))


def _statistics(ctx, *, t_ppf=None, t_sf=None, sd_search=grimmer_sd, mean=_mean):
    return _evidence("statistics", audit(["statistics"], t_ppf=t_ppf, t_sf=t_sf, sd_search=sd_search,
                                         mean=mean))


def _proof_constants(ctx, *, sqrt=math.sqrt, exp=math.exp, log=math.log):
    return _evidence("proof_constants", audit(["proof_constants"], sqrt=sqrt, exp=exp, log=log))


tables = _register("tables", _CODE, _tables)
delta_closure = _register("delta_closure", _CODE, _delta_closure)
clopper_pearson = _register("clopper_pearson", _CODE + ("theorems.stats.cp_upper",),
                            _clopper_pearson)
filter_budget_claim = _register("filter_budget", _CODE + ("theorems.t2_filter.filter_budget",), _filter_budget)
t3_constants = _register("t3_constants", _CODE, _t3_constants)
statistics = _register("statistics", _CODE + ("theorems.paper_arithmetic.grimmer_sd",), _statistics)
proof_constants = _register("proof_constants", _CODE, _proof_constants)


# =========================================================================== report

def format_value(x) -> str:
    """A number as the audit prints it (``.6g`` in [1e-3, 1e5), else ``.4g``; a range joined by –)."""
    if x is None:
        return "—"
    if isinstance(x, (list, tuple)):
        return "–".join(format_value(v) for v in x)
    if isinstance(x, float):
        if x == 0 or (1e-3 <= abs(x) < 1e5):
            return f"{x:.6g}"
        return f"{x:.4g}"
    return str(x)


def _md(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _note(r: ItemResult) -> str:
    if r.item.op == "grimmer_sd" and r.details:
        fits = [c for c in ("population", "sample") if r.details.get(f"fits {c}")]
        return ("fits the " + " and the ".join(fits) + " SD" if fits else "fits neither SD convention") + \
            f" (nearest population {r.details['nearest population sd']:.3f}, sample {r.details['nearest sample sd']:.3f})"
    return r.item.note


def render_markdown(results: Sequence[ItemResult]) -> str:
    out = ["# Paper arithmetic audit", "",
           f"{len(results)} printed derived numbers recomputed from the paper's own inputs: "
           f"{sum(r.agrees is True for r in results)} agree, {sum(r.agrees is False for r in results)} differ, "
           f"{sum(r.error is not None for r in results)} could not be recomputed; "
           f"{sum(not r.oracle_ok for r in results)} primary/oracle disagreements.", ""]
    diff = [r for r in results if r.agrees is False]
    if diff:
        out += ["## Numbers that do not agree", "",
                "| item | where | line | printed | recomputed | tolerance | note |", "|---|---|---|---|---|---|---|"]
        for r in diff:
            out.append("| " + " | ".join(_md(x) for x in (
                f"`{r.item.name}`", r.item.where, r.line or "—",
                f"{r.item.relation} {r.item.stated if r.item.stated is not None else format_value(r.stated_value)}",
                format_value(r.recomputed), format_value(r.tolerance.get("total")), _note(r))) + " |")
        out.append("")
    for g, desc in GROUPS.items():
        rs = [r for r in results if r.item.group == g]
        if not rs:
            continue
        out += [f"## A.arith.{g} — {desc}", "",
                "| item | where | line | inputs | formula | printed | recomputed | tolerance | verdict |",
                "|---|---|---|---|---|---|---|---|---|"]
        for r in rs:
            v = "error: " + r.error if r.error else ("agrees" if r.agrees else "**differs**")
            out.append("| " + " | ".join(_md(x) for x in (
                f"`{r.item.name}`", r.item.where, r.line or "—", ", ".join(r.item.args), r.item.formula,
                f"{r.item.relation} {r.item.stated if r.item.stated is not None else format_value(r.stated_value)}",
                format_value(r.recomputed), format_value(r.tolerance.get("total")), v)) + " |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m audits.paper_arithmetic",
                                description="recompute every derived number the paper prints")
    p.add_argument("--md", type=Path, help="write the Markdown report here (default: stdout)")
    p.add_argument("--json", type=Path, help="write the items as JSON here")
    p.add_argument("--only", action="append", choices=sorted(GROUPS), help="restrict to groups")
    args = p.parse_args(argv)
    results = audit(args.only)
    md = render_markdown(results)
    if args.md:
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(md, encoding="utf-8")
    elif not args.json:
        sys.stdout.write(md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"format": "topogates-paper-arithmetic/1",
                                         "items": [r.to_json() for r in results]}, indent=1,
                                        ensure_ascii=False) + "\n", encoding="utf-8")
    bad = [r for r in results if r.error or not r.oracle_ok]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
