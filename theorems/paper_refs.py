"""Where the paper prints every number a claim uses: one table, read live from the modules.

Every paper reference is a number (or a verbatim text) the paper prints. The scan
(:func:`scan`) finds them by name, without renaming anything:

* in every ``theorems/*.py`` module, the module-level constants it *defines* named
  ``PAPER_*``, ``*_PAPER`` (``t3_gates.AB_PAPER``) or ``REFERENCE`` (``t3_constants``,
  ``t3_seed``), and the few constants of :data:`NAMED` whose names no pattern catches
  (``t3_gates.AB_RADII``, ``t3_h1.GEO_MARGIN``);
* the ``paper_*`` fields of the instance ``topogates.envs.pointmaze.UNITS`` (the paper's
  unit-bearing settings in OGBench units), named ``pointmaze.UNITS.paper_lookahead``.

A scanned leaf the paper does not print is listed in :data:`NOT_PRINTED` with the reason
(it is then no reference). :data:`TABLE` names each reference — ``module.CONSTANT`` plus
``["key"]`` / ``[i]`` down to the leaf, e.g. ``t5_cascade.PAPER_SHARES["plateau"]`` — and
says where it is printed:
the ``.tex`` file of the paper source, a short verbatim *anchor* that occurs on exactly
one line of that file, and the *printed* form of the number (``"37.8"`` for 0.378 printed
in percent: ``scale="percent"``). The table never copies a value: :func:`references`
imports the module and reads the constant, so a changed constant is checked against the
paper, not against a second copy (``tests/test_paper_refs.py``).

Four kinds of entry:

* :class:`Num` — a printed number (a numeric leaf); the printed string is on the
  anchor's line (or within :data:`WINDOW` lines of it, where the paper breaks a line) and
  equals the value, under its scale, rounded to the printed digits (a printed count ratio
  ``"3/4"``: the value times 4, rounded, is 3).
* :class:`Text` — a verbatim transcription of printed text (``x_operating_point.PAPER_ROWS``,
  tab:e1's verdict column); every number written in it is on the anchor's line.
* :class:`Tol` — a ``PAPER_*_TOL`` constant: the tolerance the printed digits of another
  entry allow (``printed_tolerance``): atol half a unit in the last printed digit, rtol 0.
  It is not printed itself; it is checked against the digits of the entry it names.
* :data:`SUPERSEDED` — names the scan skips (the modules' former ``PAPER_ANCHORS``
  tables, folded into this one; empty now).

The paper source is ``../shared/paper``: either ``.tex`` files, or one bundle ``*.txt``
whose parts start with a ``%% file: <name>.tex`` line (the form it has here).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import math
import re
from decimal import Decimal
from pathlib import Path
from typing import Any, Iterator, NamedTuple

from theorems.claims import SHARED_CLAIMS_MD

__all__ = ["SOURCE_DIR", "WINDOW", "SCALES", "Num", "Text", "Tol", "TABLE", "SUPERSEDED", "NAMED", "NOT_PRINTED",
           "PaperRef", "Line", "split", "qualname", "resolve", "references", "tolerances", "paper_files", "locate",
           "window", "printed_value", "rounds_to", "number_on", "check", "theorem_modules", "is_scanned",
           "paper_leaves", "units_leaves", "scan", "covering"]

# (named SOURCE_DIR, not with "PAPER": this module is a theorems/*.py module the scan reads too)
SOURCE_DIR = SHARED_CLAIMS_MD.parent / "paper"
#: the printed number may sit this many lines from the anchor's line (the paper's source
#: breaks long sentences and table cells over lines)
WINDOW = 2

# files of the paper source (the section files of main.tex)
EXP = "sections/experiments_v2.tex"
APPX = "sections/appendix_experiments.tex"
PROOFS = "sections/appendix_proofs.tex"


@dataclasses.dataclass(frozen=True)
class Num:
    """A printed number: ``printed`` verbatim as in the source; ``scale`` "value" or "percent"."""
    file: str
    anchor: str
    printed: str
    scale: str = "value"


@dataclasses.dataclass(frozen=True)
class Text:
    """A verbatim transcription of printed text; every number in it is on the anchor's line."""
    file: str
    anchor: str


@dataclasses.dataclass(frozen=True)
class Tol:
    """A printed-digits tolerance of the :class:`Num` entry ``of``."""
    of: str


SCALES = {"value": 1, "percent": 100}

_E1 = {"M": "M (mixed, 99/101) & dual", "A": "A (left only) & single",
       "B": "B (right only) & single", "BLK": "BLK (left blocked) & deleted"}
_E1_PRINTED = {"M": ("3.74", "0.45", "8.3"), "A": ("4.16", "0.68", "6.1"),
               "B": ("5.07", "0.60", "8.5"), "BLK": ("5.07", "0.60", "8.5")}
_ROWS = ("T2 filter budget", "Filter non-vacuity", "T4 spectral window", "T3 separation",
         "T3 Cheeger witness", "T5 success factors", "Net progress sign")

#: every paper number (and printed text) a claim uses, by qualified name
TABLE: dict[str, Num | Text | Tol] = {
    # ---- t2_filter: rem:t5-numeric, "epsilon_plan measured = 0" (appendix_proofs)
    't2_filter.PAPER_T2["P"]': Num(PROOFS, r"($6\times10^4$ nodes", r"6\times10^4"),
    't2_filter.PAPER_T2["k"]': Num(PROOFS, r"nodes, $k=12$)", "12"),
    't2_filter.PAPER_T2["deleted"]': Num(PROOFS, r"$0/420292$ edges, with connectivity", "0"),
    't2_filter.PAPER_T2["edges"]': Num(PROOFS, r"$0/420292$ edges, with connectivity", "420292"),
    't2_filter.PAPER_T2["printed"]["cp95"]': Num(PROOFS, r"bound for a zero count is $7.1\times10^{-6}$",
                                                 r"7.1\times10^{-6}"),
    't2_filter.PAPER_T2["printed"]["c_k"]': Num(PROOFS, r"$c_k=k/\ln P=1.091$", "1.091"),
    't2_filter.PAPER_T2["printed"]["exponent"]': Num(PROOFS, r"$P^{0.932}\approx", "0.932"),
    't2_filter.PAPER_T2["printed"]["budget"]': Num(PROOFS, r"$P^{0.932}\approx", r"2.8\times10^4"),
    't2_filter.PAPER_T2["printed"]["k_nonvacuous"]': Num(PROOFS, r"(non-vacuity requires $k\ge 178$)", "178"),
    # ---- t3_e1: tab:e1 and the executor swap (appendix_experiments, app:strategic)
    **{f't3_e1.PAPER_E1["{reg}"]["{field}"]': Num(APPX, _E1[reg], _E1_PRINTED[reg][i])
       for reg in _E1 for i, field in enumerate(("persistence", "tau", "ratio"))},
    **{f't3_e1.PAPER_E1["{reg}"]["verdict"]': Text(APPX, _E1[reg]) for reg in _E1},
    **{f't3_e1.PAPER_RATIOS["{reg}"]': Num(APPX, _E1[reg], _E1_PRINTED[reg][2]) for reg in _E1},
    't3_e1.PAPER_SWAP["left/open"]': Num(APPX, "left executor pre-block 50/50", "50"),
    't3_e1.PAPER_SWAP["left/blocked"]': Num(APPX, "left executor post-block 0/50", "0"),
    't3_e1.PAPER_SWAP["right/blocked"]': Num(APPX, "right executor post-block 50/50", "50"),
    # ---- t3_mechinv: chain_isolation.json (app:transfer, PH-ant row attribution)
    't3_mechinv.PAPER_CHAIN_ISOLATION["recall_mean"]': Num(APPX, r"\mathtt{recall\_mean}\approx 1.12", "1.12"),
    't3_mechinv.PAPER_CHAIN_ISOLATION["prec_mean"]': Num(APPX, r"\mathtt{prec\_mean}\approx 0.97", "0.97"),
    # ---- t3_seed: the seed axis (appendix_proofs, "Field dependence")
    't3_seed.PAPER_RADII[0]': Num(PROOFS, r"far inside the gate radius ($1.5$--$2.0$)", "1.5"),
    't3_seed.PAPER_RADII[1]': Num(PROOFS, r"far inside the gate radius ($1.5$--$2.0$)", "2.0"),
    # ---- t5_cascade
    't5_cascade.PAPER_SR["sr"]': Num(EXP, r"PointMaze reaches $100\pm0$ on all sizes", "100"),
    't5_cascade.PAPER_SR["sr_std"]': Num(EXP, r"PointMaze reaches $100\pm0$ on all sizes", "0"),
    't5_cascade.PAPER_SR_TOL': Tol('t5_cascade.PAPER_SR["sr"]'),
    't5_cascade.PAPER_DESCENT': Num(PROOFS, r"non-increase rate is $95.1\%$", "95.1", "percent"),
    't5_cascade.PAPER_SHARES["plateau"]': Num(APPX, r"a $37.8\%$ atom at zero", "37.8", "percent"),
    't5_cascade.PAPER_SHARES["forward"]': Num(APPX, r"$54.5\%$ advance", "54.5", "percent"),
    't5_cascade.PAPER_SHARES["bounce"]': Num(APPX, r"$7.7\%$ retreat", "7.7", "percent"),
    't5_cascade.PAPER_CLOSURE["p_bounce"]': Num(PROOFS, r"$p_{\mathrm{bounce}}$ (event rate) &", "0.0772"),
    't5_cascade.PAPER_CLOSURE["prior_voronoi"]': Num(PROOFS, r"(magnitude prior) & $0.662$", "0.662"),
    't5_cascade.PAPER_CLOSURE["delta_pred"]': Num(PROOFS, r"\textbf{Product} $\delta_{\mathrm{pred}}$", "0.0511"),
    't5_cascade.PAPER_CLOSURE["delta_emp"]': Num(PROOFS, r"\textbf{Measured} $\delta_{\mathrm{emp}}$", "0.0483"),
    't5_cascade.PAPER_CLOSURE["ratio"]': Num(PROOFS, r"prediction-to-measurement ratio is $\mathbf{1.06}$", "1.06"),
    **{f't5_cascade.PAPER_CLOSURE_TOL["{k}"]': Tol(f't5_cascade.PAPER_CLOSURE["{k}"]')
       for k in ("p_bounce", "prior_voronoi", "delta_pred", "delta_emp", "ratio")},
    # the band is the kNN-edge prior's ratio, which the paper reads as short of 1.0x-level agreement
    't5_cascade.PAPER_BAND': Num(APPX, r"and $1.14\times$ respectively", "1.14"),
    't5_cascade.PAPER_RIVALS["gaussian"]': Num(APPX, r"symmetric Gaussian $3.62\times$", "3.62"),
    't5_cascade.PAPER_RIVALS["skew_mixture"]': Num(APPX, r"skewed mixture $1.37\times$", "1.37"),
    't5_cascade.PAPER_RIVALS["knn_edge_prior"]': Num(APPX, r"kNN-edge prior $1.14\times$", "1.14"),
    't5_cascade.PAPER_RIVALS["three_state"]': Num(APPX, r"three-state Voronoi factorization $1.06\times$", "1.06"),
    't5_cascade.PAPER_PER_TRAJ["median"]': Num(PROOFS, r"prediction/measurement ratio median $1.09$", "1.09"),
    't5_cascade.PAPER_PER_TRAJ["q25"]': Num(PROOFS, r"(IQR $0.97$--$1.12$)---the agreement", "0.97"),
    't5_cascade.PAPER_PER_TRAJ["q75"]': Num(PROOFS, r"(IQR $0.97$--$1.12$)---the agreement", "1.12"),
    't5_cascade.PAPER_ANCHOR["failures"]': Num(PROOFS, r"measured over all steps $= 0$}", "0"),
    't5_cascade.PAPER_ANCHOR["steps"]': Num(PROOFS, r"among all $48029$ planning steps", "48029"),
    't5_cascade.PAPER_ANCHOR["near_wall_share"]': Num(PROOFS, r"(\text{near-wall})=23.9\%$", "23.9", "percent"),
    't5_cascade.PAPER_ANCHOR["near_wall"]': Num(PROOFS, r"\mid\text{near-wall})=0/11494$", "11494"),
    't5_cascade.PAPER_ANCHOR["cp95"]': Num(PROOFS, r"$p_{\mathrm{anchor}}<6.2\times10^{-5}$", r"6.2\times10^{-5}"),
    't5_cascade.PAPER_NET': Num(PROOFS, r"the median net rate per control step is $0.103$", "0.103"),
    # ---- t6_wasserstein: rem:t5-numeric (block-wise diagnosis), lem:rules
    't6_wasserstein.PAPER_VEL_SHARE': Num(PROOFS, r"the velocity block accounts for $98.1\%$", "98.1", "percent"),
    't6_wasserstein.PAPER_VEL_TOL': Tol('t6_wasserstein.PAPER_VEL_SHARE'),
    't6_wasserstein.PAPER_SUCCESS["loose"]': Num(PROOFS, r"success-rate ordering $90>77\gtrsim67>62$", "90"),
    't6_wasserstein.PAPER_SUCCESS["synth"]': Num(PROOFS, r"success-rate ordering $90>77\gtrsim67>62$", "77"),
    't6_wasserstein.PAPER_SUCCESS["retarget"]': Num(PROOFS, r"success-rate ordering $90>77\gtrsim67>62$", "67"),
    't6_wasserstein.PAPER_SUCCESS["off"]': Num(PROOFS, r"success-rate ordering $90>77\gtrsim67>62$", "62"),
    't6_wasserstein.PAPER_SUCCESS_TOL': Tol('t6_wasserstein.PAPER_SUCCESS["loose"]'),
    # ---- x_operating_point: the app:regime table, one text entry per row
    **{f'x_operating_point.PAPER_ROWS["{row}"]': Text(PROOFS, f"{row} & ") for row in _ROWS},
    # ---- x_transfer: tab:transfer (the anchors of the former x_transfer.PAPER_ANCHORS)
    'x_transfer.PAPER_TRANSFER["PH-pt overall"]': Num(EXP, r"\textbf{PH-pt (ours, hierarchy)}", "96.1"),
    'x_transfer.PAPER_TRANSFER["direct overall"]': Num(EXP, "direct (BFS map, no gates) & 95.6", "85.3"),
    'x_transfer.PAPER_TRANSFER["t4 margin"]': Num(EXP, r"$+36.0$ over direct", "36.0"),
    'x_transfer.PAPER_TRANSFER["betweenness overall"]': Num(EXP, r"betweenness$^{\dagger}$ & 17.2", "49.5"),
    'x_transfer.PAPER_TRANSFER["random overall"]': Num(EXP, r"random$^{\dagger}$ & 8.8", "39.2"),
    'x_transfer.PAPER_TRANSFER["kmeans overall"]': Num(EXP, r"kmeans$^{\dagger}$ & 17.6", "6.2"),
    'x_transfer.PAPER_TRANSFER["fps overall"]': Num(EXP, r"fps$^{\dagger}$ & 0.4", "0.1"),
    # ---- t3_constants.REFERENCE: rem:t3-constants (appendix_proofs), the constants of eq:sep
    't3_constants.REFERENCE["eps_env"]': Num(PROOFS, r"$\varepsilon_{\mathrm{env}}=0.361$", "0.361"),
    't3_constants.REFERENCE["eps_env_q95"]': Num(PROOFS, r"$q_{95}=0.72$ and uniform sup $1.12$", "0.72"),
    't3_constants.REFERENCE["eps_env_sup"]': Num(PROOFS, r"$q_{95}=0.72$ and uniform sup $1.12$", "1.12"),
    't3_constants.REFERENCE["delta_shape"]': Num(PROOFS, r"$\Delta_{\mathrm{shape}}=0.346$", "0.346"),
    't3_constants.REFERENCE["plus4"]': Num(PROOFS, r"+4\varepsilon_{\mathrm{env}}\approx 1.79$", "1.79"),
    't3_constants.REFERENCE["plus2"]': Num(PROOFS, r"subthreshold-candidate depth $0.530\le 1.067$", "1.067"),
    # ---- t3_seed.REFERENCE: "Field dependence (seed axis)", median xy deviations per retrain
    't3_seed.REFERENCE["2"][0]': Num(PROOFS, r"$0.17$/$0.27$)", "0.17"),
    't3_seed.REFERENCE["2"][1]': Num(PROOFS, r"$0.17$/$0.27$)", "0.27"),
    't3_seed.REFERENCE["5"][0]': Num(PROOFS, r"$0.21$/$0.385$)", "0.21"),
    't3_seed.REFERENCE["5"][1]': Num(PROOFS, r"$0.21$/$0.385$)", "0.385"),
    # ---- t3_gates: app:layout, arm A (its keys are str(AB_RADII[i]): a changed radius dangles)
    't3_gates.AB_PAPER["1.5"]': Num(APPX, r"direct skeleton persists ($2/4$ bit-identical", "2/4"),
    't3_gates.AB_PAPER["2.5"]': Num(APPX, r"$3/4$ same-corridor)", "3/4"),
    't3_gates.AB_RADII[0]': Num(APPX, r"bit-identical within the gate radius ($1.5$)", "1.5"),
    't3_gates.AB_RADII[1]': Num(APPX, r"same-corridor persistence within $2.5$", "2.5"),
    # ---- t3_h1: app:strategic, the H1 route lock's geometric branch
    't3_h1.GEO_MARGIN': Num(APPX, r"geometric nearest-waypoint lock (hysteresis $1.5$ units)", "1.5"),
    # ---- topogates.envs.pointmaze.UNITS: the paper's unit-bearing settings (OGBench units)
    'pointmaze.UNITS.paper_lookahead': Num(PROOFS, r"lookahead $\ell$ & progress units", "2.0"),
    'pointmaze.UNITS.paper_delta_tol': Num(PROOFS, r"one-step increment count (tolerance $0.05$)", "0.05"),
    'pointmaze.UNITS.paper_omega': Num(PROOFS, r"near-wall with $\omega=1.0$", "1.0"),
    'pointmaze.UNITS.paper_gate_radius': Num(APPX, r"bit-identical within the gate radius ($1.5$)", "1.5"),
    'pointmaze.UNITS.paper_stall_displacement': Num(APPX, r"50-step displacement $<0.3$", "0.3"),
}

#: constants that carry a paper number under a name none of the scan's patterns catches
#: (``PAPER_*``, ``*_PAPER``, ``REFERENCE``); scanned by name, not renamed (other modules use them)
NAMED = ("t3_gates.AB_RADII", "t3_h1.GEO_MARGIN")

#: scanned leaves the paper does not print, with the reason: no reference, not anchored
NOT_PRINTED = {
    "pointmaze.UNITS.paper_success_radius": "OGBench's own success radius (1.0 in 4-unit cells); the paper "
                                            "does not print it (app:* say only 'the goal tolerance')",
}

#: names the scan skips: former per-module anchor tables (``PAPER_ANCHORS``), now folded
#: into :data:`TABLE`; none is left, and a module that grows one again must list it here
SUPERSEDED: dict[str, str] = {}


class PaperRef(NamedTuple):
    """One paper number (or text), its value read live from its module."""
    qualname: str
    value: Any
    printed: str | None          # None for a Text entry
    file: str
    anchor: str
    scale: str = "value"


class Line(NamedTuple):
    file: str
    lineno: int                  # 1-based, within ``file``
    text: str


# =========================================================================== names
_QUAL = re.compile(r"^(\w+)\.(\w+(?:\.\w+)?)((?:\[[^\[\]]+\])*)$")
#: modules outside ``theorems/`` whose references the table names, by short name
_MODULES = {"pointmaze": "topogates.envs.pointmaze"}


def split(qualname: str) -> tuple[str, str, tuple]:
    """``'t5_cascade.PAPER_SHARES["plateau"]'`` → ``('t5_cascade', 'PAPER_SHARES', ('plateau',))``;
    ``'pointmaze.UNITS.paper_omega'`` → ``('pointmaze', 'UNITS.paper_omega', ())``."""
    m = _QUAL.match(qualname)
    if not m:
        raise ValueError(f"not a qualified reference name: {qualname!r}")
    keys = tuple(ast.literal_eval(k) for k in re.findall(r"\[([^\[\]]+)\]", m.group(3)))
    return m.group(1), m.group(2), keys


def qualname(module: str, name: str, keys: tuple = ()) -> str:
    return f"{module}.{name}" + "".join(f'["{k}"]' if isinstance(k, str) else f"[{k}]" for k in keys)


def resolve(qual: str) -> Any:
    """The live value behind a qualified name (import the module, read the constant)."""
    mod, name, keys = split(qual)
    value = importlib.import_module(_MODULES.get(mod, f"theorems.{mod}"))
    for attr in name.split("."):
        value = getattr(value, attr)
    for k in keys:
        value = value[k]
    return value


def references() -> Iterator[PaperRef]:
    """Every :class:`Num` and :class:`Text` entry, its value read live from its module."""
    for qual, e in TABLE.items():
        if isinstance(e, (Num, Text)):
            yield PaperRef(qual, resolve(qual), getattr(e, "printed", None), e.file, e.anchor,
                           getattr(e, "scale", "value"))


def tolerances() -> Iterator[tuple[str, Any, PaperRef]]:
    """Every :class:`Tol` entry: (qualname, live tolerance dict, the reference it belongs to)."""
    refs = {r.qualname: r for r in references()}
    for qual, e in TABLE.items():
        if isinstance(e, Tol):
            yield qual, resolve(qual), refs[e.of]


# =========================================================================== the paper source
_FILES: dict[Path, dict[str, list[str]]] = {}
_MARK = re.compile(r"^%% file: (\S+)\s*$")


def paper_files(paper_dir: Path | str = SOURCE_DIR) -> dict[str, list[str]]:
    """``{tex file: its lines}`` of the paper source; empty if the directory is absent."""
    paper_dir = Path(paper_dir)
    if paper_dir not in _FILES:
        out: dict[str, list[str]] = {}
        if paper_dir.is_dir():
            for p in sorted(paper_dir.rglob("*.tex")):
                out[p.relative_to(paper_dir).as_posix()] = p.read_text(encoding="utf-8").splitlines()
            for p in sorted(paper_dir.glob("*.txt")):          # a bundle of %% file: parts
                cur = None
                for ln in p.read_text(encoding="utf-8").splitlines():
                    m = _MARK.match(ln)
                    if m:
                        cur = out.setdefault(m.group(1), [])
                    elif cur is not None:
                        cur.append(ln)
        _FILES[paper_dir] = out
    return _FILES[paper_dir]


def locate(ref: PaperRef, paper_dir: Path | str = SOURCE_DIR) -> Line:
    """The one line of ``ref.file`` holding ``ref.anchor``; LookupError if none or several."""
    lines = paper_files(paper_dir).get(ref.file)
    if lines is None:
        raise LookupError(f"{ref.qualname}: no file {ref.file!r} in the paper source")
    hits = [i for i, ln in enumerate(lines) if ref.anchor in ln]
    if len(hits) != 1:
        raise LookupError(f"{ref.qualname}: anchor {ref.anchor!r} on {len(hits)} lines of {ref.file}"
                          + (f" ({[i + 1 for i in hits]})" if hits else ""))
    return Line(ref.file, hits[0] + 1, lines[hits[0]])


def window(line: Line, paper_dir: Path | str = SOURCE_DIR, width: int = WINDOW) -> list[str]:
    """The anchor's line and ``width`` lines either side."""
    lines = paper_files(paper_dir)[line.file]
    i = line.lineno - 1
    return lines[max(0, i - width): i + width + 1]


# =========================================================================== printed numbers
_SCI = re.compile(r"^([+-]?[\d.]+)\\times\s*10\^\{?([+-]?\d+)\}?$")
_FRAC = re.compile(r"^(\d+)/(\d+)$")


def printed_value(printed: str) -> tuple[Decimal, Decimal]:
    """A printed number and half a unit in its last printed digit, both exact.

    ``"37.8"`` → (37.8, 0.05); ``r"7.1\\times10^{-6}"`` → (7.1e-6, 5e-8); ``"48{,}029"`` → (48029, 0.5);
    a count ratio ``"3/4"`` → (0.75, 0.125): half a count of the denominator.
    """
    s = printed.replace("$", "").replace("{,}", "").replace(" ", "").replace("−", "-")
    f = _FRAC.match(s)
    if f:
        den = Decimal(f.group(2))
        return Decimal(f.group(1)) / den, Decimal("0.5") / den
    m = _SCI.match(s)
    mant, exp = (m.group(1), int(m.group(2))) if m else (s, 0)
    d = Decimal(mant)
    decimals = -d.as_tuple().exponent
    return d.scaleb(exp), Decimal(5).scaleb(exp - decimals - 1)


def rounds_to(value: float, printed: str, scale: str = "value") -> bool:
    """``value`` under ``scale``, rounded to the digits of ``printed``, is ``printed``
    (a value exactly half-way between two printed forms counts for both)."""
    p, half = printed_value(printed)
    return abs(Decimal(repr(float(value))) * SCALES[scale] - p) <= half


def number_on(printed: str, text: str) -> bool:
    """``printed`` occurs in ``text`` as a whole number (not inside a longer one)."""
    pat = (r"(?<![\d.])" if printed[0].isdigit() else "") + re.escape(printed) \
        + (r"(?![\d])" if printed[-1].isdigit() else "")
    return re.search(pat, text) is not None


_ASCII_NUM = re.compile(r"\d+(?:\.\d+)?")


def check(ref: PaperRef, paper_dir: Path | str = SOURCE_DIR) -> list[str]:
    """What is wrong with one reference against the paper source ([] when it holds)."""
    try:
        line = locate(ref, paper_dir)
    except LookupError as e:
        return [str(e)]
    if line.text.lstrip().startswith("%"):
        return [f"{ref.qualname}: the anchor's line {line.lineno} of {ref.file} is a comment"]
    near = "\n".join(window(line, paper_dir))
    where = f"{ref.file}:{line.lineno} (±{WINDOW})"
    if ref.printed is None:                      # text: each number written in it is printed there
        texts = ref.value if isinstance(ref.value, tuple) else (ref.value,)
        nums = [n for t in texts for n in _ASCII_NUM.findall(t)]
        return [f"{ref.qualname}: {n!r} of the text not at {where}" for n in nums if not number_on(n, near)]
    bad = []
    if not number_on(ref.printed, near):
        bad.append(f"{ref.qualname}: printed {ref.printed!r} not at {where}")
    v = ref.value
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return bad + [f"{ref.qualname}: value {v!r} is not a finite number"]
    if not rounds_to(v, ref.printed, ref.scale):
        bad.append(f"{ref.qualname}: value {v!r} ({ref.scale}) does not round to the printed {ref.printed!r}")
    return bad


# =========================================================================== the scan
def theorem_modules() -> list[str]:
    """Every module of ``theorems/`` (by file: also those not in ``THEOREM_MODULES``)."""
    return [p.stem for p in sorted(Path(__file__).parent.glob("*.py")) if p.stem != "__init__"]


_SCANNED = re.compile(r"^(?:PAPER_\w+|[A-Z][A-Z0-9_]*_PAPER|REFERENCE)$")


def is_scanned(module: str, name: str) -> bool:
    """A module-level name of a theorems module the scan reads: ``PAPER_*``, ``*_PAPER``
    (not the private ``_PAPER``), ``REFERENCE``, or one of :data:`NAMED`."""
    return bool(_SCANNED.match(name)) or f"{module}.{name}" in NAMED


def _walk(out: dict[str, Any], module: str, name: str, keys: tuple, v: Any) -> None:
    if isinstance(v, dict):
        for k, x in v.items():
            _walk(out, module, name, keys + (k,), x)
    elif isinstance(v, (tuple, list)):
        for i, x in enumerate(v):
            _walk(out, module, name, keys + (i,), x)
    else:
        out[qualname(module, name, keys)] = v


def _names(target: ast.expr) -> Iterator[str]:
    if isinstance(target, ast.Name):
        yield target.id
    elif isinstance(target, (ast.Tuple, ast.List)):                # GEO_MARGIN, HYSTERESIS = 1.5, 0.5
        for t in target.elts:
            yield from _names(t)


def paper_leaves(module: str) -> dict[str, Any]:
    """Every leaf (number or string) of every scanned constant (:func:`is_scanned`)
    *defined* in the theorems module ``module`` (not imported into it), by qualified name,
    its value read live; dicts and tuples/lists are descended."""
    mod = importlib.import_module(f"theorems.{module}")
    tree = ast.parse(Path(mod.__file__).read_text(encoding="utf-8"))
    defined = set()
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AnnAssign) else []
        defined |= {n for t in targets for n in _names(t)}
    out: dict[str, Any] = {}
    for name, value in vars(mod).items():
        if is_scanned(module, name) and name in defined and f"{module}.{name}" not in SUPERSEDED:
            _walk(out, module, name, (), value)
    return out


def units_leaves() -> dict[str, Any]:
    """The ``paper_*`` fields of the instance ``topogates.envs.pointmaze.UNITS``, read live."""
    units = importlib.import_module(_MODULES["pointmaze"]).UNITS
    return {f"pointmaze.UNITS.{f.name}": getattr(units, f.name)
            for f in dataclasses.fields(units) if f.name.startswith("paper_")}


def scan() -> dict[str, Any]:
    """Every scanned leaf: the theorems modules' constants and the ``UNITS`` paper fields."""
    out: dict[str, Any] = {}
    for m in theorem_modules():
        out.update(paper_leaves(m))
    out.update(units_leaves())
    return out


def covering(leaf: str) -> list[str]:
    """The table entries covering ``leaf``: the leaf's own entry or an enclosing one's."""
    return [q for q in TABLE if leaf == q or leaf.startswith(q + "[")]
