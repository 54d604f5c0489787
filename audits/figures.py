r"""Figures of the verification report (``verify.py --report DIR``), one function per figure.

    python -m audits.figures [NAME ...] [--out DIR]      # PNGs of the named (default all) figures
    python -m audits.figures --list

Every figure function takes a :class:`~theorems.claims.Context` (its ``registry_dir``,
``cache_dir`` and ``seed`` say where the data are) and returns a :class:`Rendered`: the
matplotlib Figure plus its title, caption, the claim IDs it supports, the command that
regenerates it and the data it was drawn from. :func:`render` wraps a figure function so
that a missing registry or cache entry (or any other error) gives a *placeholder* panel
saying what is missing and how to make it -- the report never crashes on a figure.

Data (nothing is recomputed that a registry freezes):

====================  ==========================================================================
figure                data
====================  ==========================================================================
shell_profile         cached D⁺ + carrier of PointMaze medium task 1 (``.cache/pointmaze_dplus``,
                      ``pointmaze_carrier``, via :func:`theorems.pointmaze_data.load_dplus` /
                      ``build_carriers``) → :func:`topogates.gates.discover_gates` (0.1 s);
                      survivors cross-checked with ``registries/t3_gates.json``
persistence_spectrum  ``registries/t3_gates.json`` (all 15 tasks)
maze_gates            ``registries/t3_gates.json`` (gates, must-pass cells, route classes) +
                      cached D⁺ trajectories (omitted, with a note, when the cache is absent)
h1_barcode            the synthetic walled-domain coverage of ``T3.h1.maze``
                      (:func:`theorems.t3_h1.maze_data`, quick size, seed 0) → ``h1_barcode``
jacobian_spectrum     ``registries/jacobian_spectrum.json`` (base rows)
delta_closure         ``registries/delta_closure.json``
t6_w1_success         ``registries/t6_interface.json`` + ``registries/t6_success.json``
====================  ==========================================================================

Determinism: the Agg backend, a fixed rc context (:data:`RC`), fixed figure sizes and
DPI, and ``savefig(metadata={"Software": None})`` -- Agg writes no timestamp, so the PNG
bytes depend only on the data (and the matplotlib / FreeType versions).
"""
from __future__ import annotations

import argparse
import io
import sys
import textwrap
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.lines  # noqa: E402,F401
import matplotlib.patches  # noqa: E402,F401
import matplotlib.ticker  # noqa: E402,F401
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

__all__ = ["Rendered", "FigureDef", "FIGURES", "RC", "render", "render_all", "png_bytes",
           "placeholder", "shell_profile", "persistence_spectrum", "maze_gates", "h1_barcode",
           "jacobian_spectrum", "delta_closure", "t6_w1_success", "main"]

DPI = 100
#: rc settings every figure is drawn under (fixed fonts and sizes: same bytes every run)
RC = {"font.family": "DejaVu Sans", "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9,
      "legend.fontsize": 8, "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.dpi": DPI,
      "savefig.dpi": DPI, "axes.spines.top": False, "axes.spines.right": False,
      "svg.hashsalt": "topogates", "path.simplify": True, "figure.facecolor": "white",
      "axes.prop_cycle": matplotlib.cycler(color=["#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                                   "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f"])}
C_SURV, C_MARG, C_EXCL, C_ZONE, C_PAPER = "#d62728", "#ff7f0e", "#7f7f7f", "#e8e8e8", "#000000"


class MissingData(Exception):
    """Data a figure needs is absent: ``str(exc)`` says what, ``how`` how to make it."""

    def __init__(self, what: str, how: str):
        super().__init__(what)
        self.how = how


@dataclass
class Rendered:
    """One rendered figure and what the report says about it."""

    name: str
    title: str
    fig: Figure
    caption: str
    claims: tuple[str, ...]
    command: str
    sources: tuple[str, ...] = ()
    placeholder: bool = False
    missing: str | None = None     # what was missing (placeholder) or partially missing
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class FigureDef:
    name: str
    title: str
    claims: tuple[str, ...]
    func: Callable[[Any], tuple[Figure, str, tuple[str, ...], list[str]]]
    data_hint: str        # how to make the data when it is missing

    @property
    def command(self) -> str:
        return f"python -m audits.figures {self.name} --out DIR"


def _cmd(name: str) -> str:
    return f"python -m audits.figures {name} --out DIR"


# --------------------------------------------------------------------------- helpers


def _registry(ctx, name: str):
    from theorems.store import RegistryError, read_registry
    try:
        return read_registry(name, registry_dir=ctx.registry_dir)
    except RegistryError as exc:
        raise MissingData(f"registry {name!r}: {exc}",
                          f"python verify.py --regenerate {name}") from None


def _fig(w: float, h: float, layout: str | None = "constrained") -> Figure:
    return Figure(figsize=(w, h), dpi=DPI, layout=layout)


def _pointmaze_task(ctx, maze: str, task: int):
    """D⁺ trajectories and the position carrier of one task, from the data cache only."""
    from theorems.claims import SkipClaim
    from theorems.pointmaze_data import Experiment, build_carriers, load_dplus
    from theorems.t3_gates import GATE_EXP
    exp = Experiment(mazes=(maze,), tasks=(task,), seeds=GATE_EXP.seeds, episodes=GATE_EXP.episodes,
                     conditions=("position",), n_success=GATE_EXP.n_success,
                     data_seed=GATE_EXP.data_seed, horizon=GATE_EXP.horizon)
    try:
        dplus, sha = load_dplus(ctx, exp, allow_compute=False)
    except SkipClaim as exc:
        raise MissingData(f"cached PointMaze D⁺ of {maze}/{task} ({exc})",
                          "python verify.py --regenerate t3_gates") from None
    carriers = build_carriers(dplus, exp, ctx, sha)
    return dplus[(maze, task)], carriers[(maze, task, "position")]


def _trajectories(d: dict) -> list:
    from topogates.envs.oracle import split_trajectories
    return split_trajectories(d["states"], d["lengths"])


# --------------------------------------------------------------------------- figures


def shell_profile(ctx, *, maze: str = "medium", task: int = 1):
    """Shell profile log μ̂(ρ), its trend, and the detrended curve log m̂_det (``def:detrend``)
    with the surviving valleys (load-bearing / marginal), the excluded trivial-zone valleys
    and the trivial zones, for one PointMaze task."""
    from topogates.gates import discover_gates
    d, carrier = _pointmaze_task(ctx, maze, task)
    ro = discover_gates(carrier)
    centres = 0.5 * (ro.edges[:-1] + ro.edges[1:])
    fig = _fig(9.0, 5.6)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(1, 1.4))
    ok = np.isfinite(ro.profile)
    ax1.plot(centres[ok], np.log(ro.profile[ok]), "o-", ms=3, lw=1, label="log μ̂ (MVEE shell measure)")
    ax1.plot(centres[ok], ro.trend[ok], "--", lw=1.2, color="#555555", label="trend G_σ * log μ̂ (σ = 4 bins)")
    ax1.set_ylabel("log μ̂")
    ax1.legend(loc="best")
    ax1.set_title(f"PointMaze {maze} task {task}: shell profile (r = radial coordinate, {len(centres)} shells)")
    for ax in (ax1, ax2):
        for key, lab in (("goal_bins", "goal funnel"), ("start_bins", "start zone")):
            bins = ro.zones[key]
            if bins:
                ax.axvspan(ro.edges[min(bins)], ro.edges[max(bins) + 1], color=C_ZONE, zorder=0,
                           label=f"excluded trivial zone ({lab})" if ax is ax2 else None)
    ax2.plot(centres[ok], ro.curve[ok], "-", lw=1.2, color="#1f77b4", label="log m̂_det (detrended)")
    for b in ro.excluded:
        ax2.plot(centres[b.birth_index], b.birth, "x", color=C_EXCL, ms=8, mew=2)
    ax2.plot([], [], "x", color=C_EXCL, ms=8, mew=2, label="valley in a trivial zone (excluded)")
    for g in ro.gates:
        b = next(s for s in ro.survivors if s.birth_index == g.bin)
        col = C_MARG if g.marginal else C_SURV
        x = centres[g.bin]
        ax2.plot(x, b.birth, "v", color=col, ms=9, zorder=5)
        ax2.vlines(x, b.birth, b.birth + b.persistence, color=col, lw=2, alpha=0.6)
        ax2.annotate(f"{b.persistence:.2f}", (x, b.birth + b.persistence), textcoords="offset points",
                     xytext=(3, 2), fontsize=7, color=col)
    ax2.plot([], [], "v", color=C_SURV, ms=9, label="survivor, load-bearing (not elbow-tied); bar = persistence")
    ax2.plot([], [], "v", color=C_MARG, ms=9, label="survivor, marginal (elbow-tied: at τ, < 2× the largest rejected)")
    ax2.set_xlabel("r (shell centre)")
    ax2.set_ylabel("log m̂_det")
    gap = "—" if ro.gap is None else f"{ro.gap:.3f}"
    ax2.set_title(f"detrended curve: τ (kneedle elbow) = {ro.tau:.3f}, gap = {gap}, "
                  f"{len(ro.gates)} survivors, {len(ro.excluded)} excluded")
    ax2.legend(loc="lower left", ncol=2)
    notes = []
    try:
        frozen = _registry(ctx, "t3_gates").values["tasks"][f"{maze}/{task}"]
        same = [s["bin"] for s in frozen["survivors"]] == [g.bin for g in ro.gates]
        notes.append("survivor bins agree with the frozen registry t3_gates" if same else
                     "survivor bins DIFFER from the frozen registry t3_gates "
                     f"({[s['bin'] for s in frozen['survivors']]} vs {[g.bin for g in ro.gates]})")
    except (MissingData, KeyError) as exc:
        notes.append(f"not cross-checked with registry t3_gates ({exc})")
    cap = (f"Shell profile of PointMaze {maze} task {task} (position carrier, {carrier.n_nodes} nodes, "
           f"{len(_trajectories(d))} D⁺ trajectories): top, log μ̂ per shell and its Gaussian trend; "
           f"bottom, the detrended curve filtered by sublevel persistence. Triangles mark survivors "
           f"(persistence ≥ τ, inclusive rule), vertical bars their persistence, crosses the valleys "
           f"excluded in the trivial zones (grey bands). Recomputed with discover_gates (defaults) "
           f"from the cached carrier; " + "; ".join(notes) + ".")
    return fig, cap, ("pointmaze_dplus cache", "pointmaze_carrier cache", "registries/t3_gates.json"), notes


def persistence_spectrum(ctx):
    """Sorted persistence spectrum of every task of the gate registry, with τ and the gap."""
    doc = _registry(ctx, "t3_gates")
    tasks = doc.values["tasks"]
    mazes = [m for m in ("medium", "large", "giant") if any(k.startswith(m + "/") for k in tasks)]
    ncol = max(int(k.split("/")[1]) for k in tasks)
    fig = _fig(12.0, 2.3 * len(mazes) + 0.4, layout=None)     # constrained layout: 3 s for 15 axes
    axes = np.atleast_2d(fig.subplots(len(mazes), ncol, squeeze=False))
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.08, top=0.95, wspace=0.28, hspace=0.42)
    for i, m in enumerate(mazes):
        for j in range(ncol):
            ax = axes[i, j]
            e = tasks.get(f"{m}/{j + 1}")
            if e is None:
                ax.set_axis_off()
                continue
            p = np.asarray(e["persistences"], float)
            tau = e["tau"]
            rank = np.arange(1, p.size + 1)
            surv = p >= tau
            ax.semilogy(rank, p, "-", color="#999999", lw=0.8)
            ax.semilogy(rank[~surv], p[~surv], "o", ms=4, color="#1f77b4", label="below τ")
            ax.semilogy(rank[surv], p[surv], "o", ms=5, color=C_SURV, label="survivor (≥ τ)")
            ax.axhline(tau, ls="--", lw=1, color="#333333", label="τ (elbow)")
            if e["gap"] is not None and (~surv).any():
                ax.axhspan(p[~surv].max(), p[surv].min(), color=C_SURV, alpha=0.12, label="gap")
            gap = "—" if e["gap"] is None else f"{e['gap']:.2f}"
            ax.set_title(f"{m}/{j + 1}: τ={tau:.2f}, gap={gap}, {int(surv.sum())} surv.", fontsize=8)
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
            if i == len(mazes) - 1:
                ax.set_xlabel("rank")
            if j == 0:
                ax.set_ylabel("persistence")
    axes[0, 0].legend(loc="lower left", fontsize=7)
    cap = ("Sorted persistence spectrum (candidates outside the trivial zones, descending) of every "
           "PointMaze task of the frozen gate registry: survivors (persistence ≥ τ) in red, the kneedle "
           "elbow τ dashed, the gap between the smallest survivor and the largest sub-threshold "
           "persistence shaded.")
    return fig, cap, ("registries/t3_gates.json",), []


def maze_gates(ctx, *, tasks: Sequence[str] = ("medium/1", "large/1", "giant/1"), n_traj: int = 40):
    """Maze layouts with D⁺ trajectories (coloured by route class) and the discovered gates."""
    from topogates.envs.pointmaze import MazeGeometry
    doc = _registry(ctx, "t3_gates")
    radius = float(doc.values["gate_radius"])
    fig = _fig(15.0, 5.2)
    axes = fig.subplots(1, len(tasks))
    notes = []
    route_cols = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
    for ax, key in zip(np.atleast_1d(axes), tasks):
        e = doc.values["tasks"].get(key)
        maze, task = key.split("/")
        geom = MazeGeometry.of(maze)
        if e is None:
            ax.text(0.5, 0.5, f"{key}: not in registry t3_gates", ha="center", transform=ax.transAxes)
            continue
        for x0, y0, x1, y1 in geom.walls:
            ax.add_patch(matplotlib.patches.Rectangle((x0, y0), x1 - x0, y1 - y0, color="#444444", lw=0))
        for c in e["must_pass"]:
            (cx, cy), = geom.cell_center([c])
            ax.add_patch(matplotlib.patches.Rectangle((cx - .5, cy - .5), 1, 1, fill=False, hatch="///",
                                                      ec="#bcbd22", lw=0.5))
        try:
            d, _ = _pointmaze_task(ctx, maze, int(task))
            trajs = _trajectories(d)
            labels = e["traj_route"]
            for t, lab in list(zip(trajs, labels))[:n_traj]:
                ax.plot(t[:, 0], t[:, 1], lw=0.5, alpha=0.5, color=route_cols[lab % len(route_cols)])
        except MissingData as exc:
            notes.append(f"{key}: trajectories omitted ({exc}; make them with `{exc.how}`)")
            ax.text(0.5, 0.01, "trajectories: cache absent", ha="center", transform=ax.transAxes, fontsize=7)
        s, g = geom.cell_center([e["start_cell"], e["goal_cell"]])
        ax.plot(*s, "o", ms=9, color="#2ca02c", mec="k", zorder=6)
        ax.plot(*g, "*", ms=14, color="#ffd700", mec="k", zorder=6)
        for gt in e["survivors"]:
            col = C_MARG if gt["marginal"] else C_SURV
            ax.add_patch(matplotlib.patches.Circle(gt["xy"], radius, fill=False, ec=col, lw=1.5, zorder=7))
            ax.plot(*gt["xy"], "D", ms=6, color=col, mec="k", zorder=8)
        H, W = geom.shape
        ax.set_xlim(-W / 2, W / 2)
        ax.set_ylim(-H / 2, H / 2)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{key}: {len(e['survivors'])} gates, {len(e['must_pass'])} must-pass cells", fontsize=9)
    h = [matplotlib.lines.Line2D([], [], marker="o", ls="", color="#2ca02c", mec="k", label="start"),
         matplotlib.lines.Line2D([], [], marker="*", ls="", ms=12, color="#ffd700", mec="k", label="goal"),
         matplotlib.lines.Line2D([], [], marker="D", ls="", color=C_SURV, mec="k", label=f"gate (load-bearing), circle = gate radius {radius}"),
         matplotlib.lines.Line2D([], [], marker="D", ls="", color=C_MARG, mec="k", label="gate (marginal)"),
         matplotlib.patches.Patch(fill=False, hatch="///", ec="#bcbd22", label="must-pass cell (ground truth)")]
    fig.legend(handles=h, loc="outside lower center", ncol=5)
    cap = (f"PointMaze layouts (walls dark) with the first {n_traj} of the 200 D⁺ trajectories of each task, "
           f"coloured by route class, and the gates of the frozen registry t3_gates at their shell medians "
           f"(circle: gate radius {radius} = 1.5 OGBench units). Hatched: must-pass cells, the ground truth "
           f"of clause (d), computed from the map on the check side only."
           + (" " + " ".join(notes) if notes else ""))
    return fig, cap, ("registries/t3_gates.json", "pointmaze_dplus cache"), notes


def h1_barcode(ctx):
    """H1 barcode of the synthetic route-forking coverage (full and three 70 % subsamples)."""
    from theorems.claims import Context
    from theorems import t3_h1
    from topogates.homology import h1_barcode as barcode
    qctx = Context(seed=0, mode="quick", quiet=True, registry_dir=ctx.registry_dir, cache_dir=ctx.cache_dir)
    trajs = t3_h1.maze_data(qctx)
    runs = [("full", np.arange(len(trajs)))] + [
        (f"70% seed {s}", np.random.default_rng(s).choice(len(trajs), int(round(t3_h1.SUBSAMPLE * len(trajs))),
                                                          replace=False)) for s in t3_h1.SUB_SEEDS]
    fig = _fig(11.0, 4.4)
    ax0, ax1 = fig.subplots(1, 2, width_ratios=(1.1, 1))
    pts = np.vstack(trajs)
    ax0.plot(pts[:, 0], pts[:, 1], ".", ms=1, alpha=0.3, color="#1f77b4")
    x0, y0, x1, y1 = t3_h1.OBSTACLE
    ax0.add_patch(matplotlib.patches.Rectangle((x0, y0), x1 - x0, y1 - y0, color="#444444", alpha=0.8,
                                               label="obstacle"))
    y = 0
    ticks, labels = [], []
    for k, (label, keep) in enumerate(runs):
        B = barcode(np.vstack([trajs[i] for i in keep]))
        n = min(len(B.lifetimes), 6)
        for i in range(n):
            b, dth = B.intervals[i]
            col = C_SURV if i == 0 else "#7f7f7f"
            ax1.plot([b, dth], [y, y], lw=5 if i == 0 else 3, color=col, solid_capstyle="butt")
            ax1.annotate(f"[{b:.2f}, {dth:.2f}]", (dth, y), textcoords="offset points", xytext=(4, -3), fontsize=7)
            ticks.append(y)
            labels.append(f"{label}" if i == 0 else "")
            y += 1
        if n == 0:
            ticks.append(y)
            labels.append(f"{label} (no finite bar)")
            y += 1
        if k == 0 and len(B.locations):
            ax0.plot(*B.locations[0], "*", ms=16, color=C_SURV, mec="k", label="death cell of the top H1 bar")
            dom = B.dominant(t3_h1.DOMINANCE)
            ax1.set_title(f"finite H1 bars, longest first (full data: top {B.top:.2f}, second {B.second:.2f},\n"
                          f"dominant by the {t3_h1.DOMINANCE:g}× rule: {'yes' if dom else 'no'})", fontsize=9)
        y += 0.8
    ax1.set_yticks(ticks, labels)
    ax1.invert_yaxis()
    ax1.set_xlim(left=0)
    ax1.margins(x=0.25)
    ax1.set_xlabel("filtration value (coverage distance, maze units)")
    ax0.set_aspect("equal")
    ax0.set_title(f"coverage of the walled domain ({len(trajs)} trajectories)", fontsize=9)
    ax0.legend(loc="upper right", fontsize=7)
    cap = (f"Cubical persistent H1 of the coverage of the synthetic route-forking domain of T3.h1.maze "
           f"({len(trajs)} trajectories: the quick-mode size, seed 0; the claim uses 160 in --all). "
           f"Left: the coverage, the obstacle, and the death cell of the longest bar. Right: the finite H1 "
           f"bars of the full coverage and of the three 70 % trajectory subsamples the claim checks "
           f"(longest in red).")
    return fig, cap, ("theorems.t3_h1.maze_data (synthetic, seed 0)",), []


def jacobian_spectrum(ctx):
    """Eigenvalues of the Jacobian activity matrix Ĝ with the MP edges and the other estimators."""
    doc = _registry(ctx, "jacobian_spectrum")
    carriers = doc.values["carriers"]
    names = sorted(carriers)
    fig = _fig(11.0, 4.2)
    axes = np.atleast_1d(fig.subplots(1, len(names), sharey=True))
    styles = {"isotropic": ("#d62728", "-", "MP edge, isotropic σ² = tr Ĝ/m"),
              "bulk": ("#ff7f0e", "-", "MP edge, bulk σ² (iterated)"),
              "noise_floor": ("#2ca02c", "--", "noise floor (bootstrap 95%)"),
              "gap": ("#9467bd", ":", "largest log-gap")}
    for ax, name in zip(axes, names):
        base = next(r for r in carriers[name]["rows"] if r["axis"] == "base")
        ev = np.asarray(base["eigenvalues"], float)
        idx = np.arange(1, ev.size + 1)
        ax.semilogy(idx, np.maximum(ev, 1e-12), "o-", color="#1f77b4", ms=4, lw=1, label="eigenvalues of Ĝ")
        for est, (col, ls, lab) in styles.items():
            e = base["estimators"].get(est)
            if e is None:
                continue
            ax.axhline(e["lambda_plus"], color=col, ls=ls, lw=1.3,
                       label=f"{lab}: λ+ = {e['lambda_plus']:.3g}, m̂_eff = {e['m_eff']}")
        ax.set_xlabel("index")
        ax.set_title(f"{name}: D = {base['D']}, P = {base['P']}, d_ψ = {base['d_psi']}", fontsize=9)
        ax.legend(loc="lower left", fontsize=7)
    axes[0].set_ylabel("eigenvalue")
    cap = ("Spectrum of the Jacobian activity matrix Ĝ of the trained ψθ (base row of each carrier of the "
           "frozen registry jacobian_spectrum) with the Marchenko–Pastur edge λ+ under the two σ² "
           "estimators and the two alternative thresholds; m̂_eff = number of eigenvalues above each "
           "threshold. That the estimators disagree is the finding of T4.b.recovery.")
    return fig, cap, ("registries/jacobian_spectrum.json",), []


def delta_closure(ctx):
    """Three-state split of the anchoring increments (per-rollout histograms) and the
    four-model δ closure."""
    from theorems.t5_cascade import CLOSURE_BAND, PAPER_RIVALS, PAPER_SHARES
    doc = _registry(ctx, "delta_closure")
    v = doc.values
    fig = _fig(13.0, 3.8)
    axes = fig.subplots(1, 4, width_ratios=(1, 1, 1, 1.3))
    pooled = v["pooled"]["all"]
    fr = {s: [] for s in ("forward", "plateau", "bounce")}
    for ep in v["episodes"].values():
        for i, ok in enumerate(ep["success"]):
            if ok and ep["n"][i] > 0:
                for s in fr:
                    fr[s].append(ep[s][i] / ep["n"][i])
    for ax, s, col in zip(axes[:3], ("forward", "plateau", "bounce"), ("#2ca02c", "#1f77b4", "#d62728")):
        x = np.asarray(fr[s])
        ax.hist(x, bins=30, color=col, alpha=0.7)
        ax.axvline(pooled["shares"][s], color="k", lw=1.5, label=f"ours, pooled {pooled['shares'][s]:.3f}")
        ax.axvline(PAPER_SHARES[s], color="k", ls="--", lw=1.5, label=f"paper {PAPER_SHARES[s]:.3f}")
        sign = {"forward": "Δ < 0", "plateau": "Δ = 0", "bounce": "Δ > 0"}[s]
        ax.set_title(f"{s} ({sign})", fontsize=9)
        ax.set_xlabel("share of steps per rollout")
        ax.legend(loc="upper center", fontsize=7)
    axes[0].set_ylabel("rollouts")
    ax = axes[3]
    models = [("gaussian", "symmetric Gaussian"), ("skew_mixture", "skewed mixture"),
              ("knn_edge_prior", "kNN-edge prior"), ("three_state", "three-state Voronoi")]
    ours = dict(pooled["rival_ratios"], three_state=pooled["ratio"])
    y = np.arange(len(models))
    vals = [ours.get(k) for k, _ in models]
    paper = [PAPER_RIVALS[k] for k, _ in models]
    ax.axvspan(1 / CLOSURE_BAND, CLOSURE_BAND, color="#2ca02c", alpha=0.15, label=f"closure band ×{CLOSURE_BAND}^±1")
    ax.axvline(1.0, color="k", lw=0.8)
    for yi, x, px in zip(y, vals, paper):
        if x:
            ax.plot([1.0, x], [yi - 0.12, yi - 0.12], color="#1f77b4", lw=2)
            ax.plot(x, yi - 0.12, "o", color="#1f77b4", ms=7)
            ax.annotate(f"{x:.3g}", (x, yi - 0.12), textcoords="offset points", xytext=(0, -11),
                        ha="center", fontsize=7, color="#1f77b4")
        ax.plot([1.0, px], [yi + 0.12, yi + 0.12], color="#888888", lw=2)
        ax.plot(px, yi + 0.12, "s", mfc="white", mec="#555555", ms=7)
    ax.plot([], [], "o-", color="#1f77b4", label="ours (pooled)")
    ax.plot([], [], "s-", color="#888888", mfc="white", mec="#555555", label="paper (printed)")
    xs = [x for x in vals + paper if x]
    ax.set_xscale("log")
    ax.set_xlim(min(xs + [0.5]) / 2, max(xs + [2.0]) * 2)
    ax.set_ylim(-0.6, len(models) - 0.4)
    ax.set_yticks(y, [lab for _, lab in models])
    ax.set_xlabel("δ_pred / δ_emp")
    ax.set_title(f"four-model closure (δ_emp = {pooled['delta_emp']:.4f})", fontsize=9)
    ax.legend(loc="lower left", fontsize=7)
    cap = (f"δ-closure on our PointMaze rollouts (frozen registry delta_closure, condition "
           f"{v.get('condition')}, {pooled['rollouts']} successful rollouts, {pooled['steps']} steps). "
           f"Left three: per-rollout shares of the three states of the anchoring increment "
           f"Δ_t = r(q(s_t+1)) − r(q(s_t)), with the pooled share (solid) and the paper's AntMaze share "
           f"(dashed). Right: predicted over measured δ for the four models of rem:delta-closure, ours "
           f"and the paper's printed ratios; the shaded band is the closure band.")
    return fig, cap, ("registries/delta_closure.json",), []


def t6_w1_success(ctx):
    """Interface W1 of each frame-selection rule against its rollout success rate."""
    from theorems.t6_wasserstein import PAPER_SUCCESS
    inter = _registry(ctx, "t6_interface").values
    succ = _registry(ctx, "t6_success").values
    rules = sorted(set(inter["rules"]) & set(succ["rules"]))
    fig = _fig(7.5, 4.6)
    ax = fig.subplots()
    for i, r in enumerate(rules):
        w, s = inter["rules"][r], succ["rules"][r]
        lo, hi = s["ci95"]
        col = RC["axes.prop_cycle"].by_key()["color"][i % 8]
        ax.errorbar(w["w1_median"], s["sr_mean"], xerr=[[w["w1_median"] - w["w1_q10"]], [w["w1_q90"] - w["w1_median"]]],
                    yerr=[[s["sr_mean"] - lo], [hi - s["sr_mean"]]], fmt="o", ms=7, color=col, capsize=3,
                    label=f"{r}: ours")
        if r in PAPER_SUCCESS:
            ax.plot(w["w1_median"], PAPER_SUCCESS[r], "s", ms=7, mfc="none", mec=col, mew=1.5)
        ax.annotate(r, (w["w1_median"], s["sr_mean"]), textcoords="offset points",
                    xytext=(6, 5 if i % 2 == 0 else -12), fontsize=8)
    ax.plot([], [], "s", mfc="none", mec="k", label="paper's success (same W1)")
    ax.set_xlabel("interface W1 (median over steps; whiskers q10–q90)")
    ax.set_ylabel("success rate, % (mean over seeds; whiskers range of seeds)")
    ax.set_title(f"T6: W1 vs success, PointMaze {succ.get('maze')} task {succ.get('task')}", fontsize=9)
    ax.legend(loc="lower left", fontsize=7)
    extra = sorted(set(inter["rules"]) - set(succ["rules"]))
    cap = (f"Interface Wasserstein-1 distance of each frame-selection rule (registry t6_interface) against "
           f"the success rate of rollouts with that rule (registry t6_success: {len(succ.get('seeds', []))} "
           f"seeds × {succ.get('episodes')} episodes); hollow squares, the paper's success rates "
           f"(90 > 77 ≳ 67 > 62) drawn at our W1." + (f" Rules with W1 only: {', '.join(extra)}." if extra else ""))
    return fig, cap, ("registries/t6_interface.json", "registries/t6_success.json"), []


FIGURES: tuple[FigureDef, ...] = (
    FigureDef("shell_profile", "Shell profile, survivors, elbow and trivial zones",
              ("T3.d.detection", "T3.b.separation", "T3.lem.elbow"), shell_profile,
              "python verify.py --regenerate t3_gates  (fills .cache/pointmaze_dplus and pointmaze_carrier)"),
    FigureDef("persistence_spectrum", "Sorted persistence spectrum with the gap and τ",
              ("T3.lem.elbow", "T3.rem.elbow_conservative", "T3.d.detection"), persistence_spectrum,
              "python verify.py --regenerate t3_gates"),
    FigureDef("maze_gates", "Mazes with trajectories and gates",
              ("T3.d.detection", "T3.b.separation", "X.layout.N"), maze_gates,
              "python verify.py --regenerate t3_gates"),
    FigureDef("h1_barcode", "H1 barcode of the route-forking coverage",
              ("T3.h1.maze", "T3.h1.annulus"), h1_barcode, "(synthetic; nothing to make)"),
    FigureDef("jacobian_spectrum", "Jacobian spectrum with the Marchenko–Pastur edges",
              ("T4.b.recovery", "T4.a.rank"), jacobian_spectrum,
              "python verify.py --regenerate jacobian_spectrum"),
    FigureDef("delta_closure", "δ three-state histogram and the four-model closure",
              ("T5.delta.threestate", "T5.delta.closure", "T5.delta.rivals"), delta_closure,
              "python verify.py --regenerate delta_closure"),
    FigureDef("t6_w1_success", "T6: interface W1 against success",
              ("T6.rules.ordering", "T6.rules.success"), t6_w1_success,
              "python verify.py --regenerate t6_interface t6_success"),
)


# --------------------------------------------------------------------------- rendering


def placeholder(title: str, what: str, how: str) -> Figure:
    """A panel that says what is missing and how to make it."""
    fig = _fig(9.0, 2.6)
    ax = fig.subplots()
    ax.set_axis_off()
    ax.add_patch(matplotlib.patches.Rectangle((0, 0), 1, 1, transform=ax.transAxes, fill=True,
                                              fc="#fff4e5", ec="#ff7f0e", lw=2))
    body = "\n".join(textwrap.wrap(f"Missing: {what}", 110)[:4] + textwrap.wrap(f"To make it: {how}", 110)[:2])
    ax.text(0.5, 0.72, f"Figure not available: {title}", ha="center", va="center", fontsize=12,
            weight="bold", transform=ax.transAxes)
    ax.text(0.5, 0.35, body, ha="center", va="center", fontsize=9, transform=ax.transAxes)
    return fig


def render(fd: FigureDef, ctx) -> Rendered:
    """Run one figure function under :data:`RC`; any failure → a placeholder (never raises)."""
    with matplotlib.rc_context(RC):
        try:
            fig, cap, sources, notes = fd.func(ctx)
            return Rendered(fd.name, fd.title, fig, cap, fd.claims, fd.command, tuple(sources),
                            notes=list(notes), missing="; ".join(n for n in notes if "omitted" in n) or None)
        except MissingData as exc:
            what, how = str(exc), exc.how
        except Exception as exc:  # noqa: BLE001 - a figure bug must not take the report down
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            what = f"the figure raised {type(exc).__name__}: {exc} ({Path(tb.filename).name}:{tb.lineno})"
            how = fd.data_hint
        fig = placeholder(fd.title, what, how)
        cap = f"Placeholder: {what}. To make the data: {how}."
        return Rendered(fd.name, fd.title, fig, cap, fd.claims, fd.command, (), placeholder=True,
                        missing=what)


def png_bytes(fig: Figure) -> bytes:
    """PNG bytes without a Software/timestamp chunk (deterministic)."""
    buf = io.BytesIO()
    with matplotlib.rc_context(RC):
        fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def render_all(ctx, names: Sequence[str] | None = None) -> list[Rendered]:
    known = {f.name for f in FIGURES}
    unknown = sorted(set(names or ()) - known)
    if unknown:
        raise ValueError(f"names: unknown figures {unknown}; known: {sorted(known)}")
    return [render(f, ctx) for f in FIGURES if not names or f.name in names]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m audits.figures", description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", help="figures to render (default: all)")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output directory (default figures/)")
    p.add_argument("--list", action="store_true", help="list the figures and the claims they support")
    p.add_argument("--registry-dir", type=Path, help="registries directory")
    p.add_argument("--cache-dir", type=Path, help="generated-data cache directory")
    args = p.parse_args(argv)
    if args.list:
        for f in FIGURES:
            print(f"{f.name:<22} {', '.join(f.claims)}  — {f.title}")
        return 0
    from theorems.claims import Context
    kw = {k: v for k, v in (("registry_dir", args.registry_dir), ("cache_dir", args.cache_dir)) if v}
    ctx = Context(seed=0, mode="quick", quiet=True, **kw)
    try:
        out = render_all(ctx, args.names or None)
    except ValueError as exc:
        print(f"figures: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for r in out:
        path = args.out / f"{r.name}.png"
        path.write_bytes(png_bytes(r.fig))
        print(f"{path}{'  (placeholder: ' + r.missing + ')' if r.placeholder else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
