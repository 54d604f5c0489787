"""The persistent bottleneck readout: Algorithm ``alg:discovery`` lines 1–5.

shells → detrended profile → sublevel persistence → trivial-zone exclusion →
kneedle elbow → survivors → gate regions ordered by r.

Paper: ``sec:method-ph``, ``def:shell``, ``def:detrend``, ``def:persist``,
``lem:elbow``, ``lem:mech-inv`` (b) (load-bearing vs marginal), ``app:impl``
("Shell representative points"), ``fig:t3-filtration`` and ``app:detector-control``
(excluded trivial zones).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from topogates.persistence import Bar, kneedle, sublevel_persistence
from topogates.shells import detrend, shell_assign, shell_edges, shell_profile

__all__ = ["Gate", "GateReadout", "TrivialZones", "discover_gates", "trivial_zone_radii"]


@dataclass(frozen=True)
class TrivialZones:
    """Rule for the excluded trivial zones (``fig:t3-filtration``: "shaded bands mark the
    excluded trivial zones"; ``app:detector-control``: "start/goal exclusion zones").

    The paper names the zones but not their rule; ours, fixed before any run:

    * goal zone (the goal funnel, where all trajectories converge onto the goal set and
      the shell measure collapses for reasons of the finite carrier): the first
      ``goal_bins`` *measured* (non-NaN) shells;
    * start zone (the start region and anything farther out, e.g. the far end of a
      detour loop beyond the starts): shells whose centre radius is at least the
      ``start_quantile`` quantile of the trajectories' start radii (the radial
      coordinate of each trajectory's earliest node), plus the last ``start_bins``
      measured shells.

    A valley is excluded when its minimum (birth bin) lies in a zone; excluded valleys
    are reported in ``GateReadout.excluded`` and never reach the elbow. Persistence is
    computed on the whole curve first (zones do not alter the filtration), and no cap is
    put on the essential (deepest) class: it keeps the sea-level persistence.
    """
    goal_bins: int = 2            # innermost measured shells excluded (goal funnel)
    start_quantile: float = 0.05  # outer zone starts at this quantile of start radii
    start_bins: int = 0           # extra outermost measured shells excluded

    def __post_init__(self):
        if self.goal_bins < 0 or self.start_bins < 0:
            raise ValueError("TrivialZones: goal_bins and start_bins must be >= 0")
        if not (0.0 <= self.start_quantile <= 1.0):
            raise ValueError("TrivialZones.start_quantile: must lie in [0, 1]")


@dataclass(frozen=True)
class Gate:
    """A certified gate region (``def:bottleneck``): one surviving valley's shell.

    bin, persistence : the valley's minimum bin and its persistence
    radius_lo, radius_hi : the shell [ρ, ρ + Δρ)
    xy : coordinate-wise median of the shell's planar coordinates (``app:impl``;
        for a multi-component shell it can leave the free space — detection side only)
    nodes : carrier node ids in the shell
    marginal : elbow-tied (persistence == τ): registered, not load-bearing (``lem:mech-inv`` (b))
    """
    bin: int
    persistence: float
    radius_lo: float
    radius_hi: float
    xy: tuple
    nodes: np.ndarray = field(repr=False)
    marginal: bool = False


@dataclass(frozen=True, eq=False)
class GateReadout:
    """Everything the readout computed, for the harness and the report."""
    edges: np.ndarray          # (bins+1,) shell edges in r
    profile: np.ndarray        # (bins,) shell measure, NaN where < min_pts points
    detrended: np.ndarray      # (bins,) log m̂_det = log μ̂ − trend (def:detrend)
    trend: np.ndarray          # (bins,) G_σ * log μ̂
    curve: np.ndarray          # (bins,) the curve filtered (log or linear domain)
    bars: list                 # every H0 bar of the curve
    candidates: list           # bars outside the trivial zones (the elbow's input)
    excluded: list             # bars inside a trivial zone
    tau: float                 # kneedle elbow (inclusive survival pers >= tau)
    gap: float | None          # min survivor − max sub-threshold persistence
    survivors: list            # candidates with pers >= tau
    marginal: list             # survivors with pers == tau (elbow-tied)
    gates: list                # Gate per survivor, ordered by radius
    zones: dict                # radii / bins of the trivial zones
    config: dict

    @property
    def load_bearing(self) -> list:
        """Gates whose persistence strictly exceeds τ (``lem:mech-inv`` (b))."""
        return [g for g in self.gates if not g.marginal]


def trivial_zone_radii(carrier, edges: np.ndarray, profile: np.ndarray, zones: TrivialZones) -> dict:
    """Bins in the goal and start zones of :class:`TrivialZones` (see its docstring)."""
    measured = np.flatnonzero(np.isfinite(profile))
    centres = 0.5 * (edges[:-1] + edges[1:])
    goal_bins = set(measured[:zones.goal_bins].tolist())
    # start radius of every trajectory = radial of its earliest node in the carrier
    order = np.lexsort((carrier.time_index, carrier.traj_id))
    tid = carrier.traj_id[order]
    first = order[np.r_[True, tid[1:] != tid[:-1]]]
    r_start = carrier.radial[first]
    r_start = r_start[np.isfinite(r_start)]
    rho_start = float(np.quantile(r_start, zones.start_quantile)) if r_start.size else np.inf
    start_bins = set(np.flatnonzero(centres >= rho_start).tolist())
    if zones.start_bins:
        start_bins |= set(measured[-zones.start_bins:].tolist())
    return dict(goal_bins=sorted(goal_bins), start_bins=sorted(start_bins & set(measured.tolist())),
                rho_start=rho_start)


def discover_gates(carrier, *, bins: int = 64, measure: str = "mvee", sigma_bins: float = 4.0,
                   min_pts: int = 8, space=None, zones: TrivialZones | None = None,
                   domain: str = "log") -> GateReadout:
    r"""Algorithm ``alg:discovery`` lines 1–5 on a built carrier.

    1. Shells S(ρ) = {x : r(x) ∈ [ρ, ρ + Δρ)}, ``bins`` equal-width bins on [0, r_max].
    2. Shell measure μ̂(ρ) (``measure`` ∈ {"mvee", "entropy", "cardinality"}) of the
       shell's points in ``space``; NaN for shells with fewer than ``min_pts`` points.
    3. Detrending (``def:detrend``): log m̂_det = log μ̂ − G_σ * log μ̂, σ = ``sigma_bins``.
    4. Sublevel persistence of the detrended curve (``def:persist``); valleys in the
       trivial zones are excluded (:class:`TrivialZones`); the kneedle elbow τ of the
       remaining lifetimes; survivors = {pers >= τ} (inclusive, ``lem:elbow``).
    5. Each survivor → a :class:`Gate` at its shell, ordered by r.

    Parameters
    ----------
    space : None, (P, m) array, or callable(carrier) -> (P, m) array
        Coordinates the shells are measured in. Default: the η̃-weighted states
        ``carrier.coords``; a learned embedding ψθ plugs in here.
    domain : "log" (default) or "linear"
        The paper's ``def:persist`` filters m̂_det, while ``lem:gate-valley``,
        ``lem:false-valley`` and ``eq:sep`` bound persistence by log-ratios
        (log(w1/w0), Δ_shape, ε_env); the default filters log m̂_det so the bars are in
        the units the theorems speak of. "linear" filters m̂_det = exp(log m̂_det).
        Both give the same valleys and pairings (exp is monotone); lifetimes differ.
    """
    if domain not in ("log", "linear"):
        raise ValueError(f"domain: expected 'log' or 'linear', got {domain!r}")
    zones = TrivialZones() if zones is None else zones
    if space is None:
        X = carrier.coords
    elif callable(space):
        X = np.asarray(space(carrier), dtype=np.float64)
    else:
        X = np.asarray(space, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] != carrier.n_nodes:
        raise ValueError(f"space: expected a (P={carrier.n_nodes}, m) array, got shape {X.shape}")
    edges = shell_edges(carrier.radial, bins)
    labels = shell_assign(carrier.radial, edges)
    profile = shell_profile(carrier.radial, X, edges, measure=measure, min_pts=min_pts)
    if not np.any(np.isfinite(profile)):
        raise ValueError(f"min_pts: no shell has {min_pts} or more points")
    detrended, trend = detrend(profile, sigma_bins)
    curve = detrended if domain == "log" else np.exp(detrended)
    bars = sublevel_persistence(curve)
    zinfo = trivial_zone_radii(carrier, edges, profile, zones)
    zone_bins = set(zinfo["goal_bins"]) | set(zinfo["start_bins"])
    excluded = [b for b in bars if b.birth_index in zone_bins]
    candidates = [b for b in bars if b.birth_index not in zone_bins]
    if candidates:
        knee = kneedle([b.persistence for b in candidates])
        tau = float(knee.tau)
    else:
        knee, tau = None, float("inf")
    survivors = [b for b in candidates if b.persistence >= tau]          # inclusive rule
    below = [b.persistence for b in candidates if b.persistence < tau]
    gap = (min(b.persistence for b in survivors) - max(below)) if survivors and below else None
    marginal = [b for b in survivors if b.persistence == tau]
    gates = []
    for b in sorted(survivors, key=lambda b: edges[b.birth_index]):
        nodes = np.flatnonzero(labels == b.birth_index)
        gates.append(Gate(bin=int(b.birth_index), persistence=float(b.persistence),
                          radius_lo=float(edges[b.birth_index]),
                          radius_hi=float(edges[b.birth_index + 1]),
                          xy=tuple(float(v) for v in np.median(carrier.xy[nodes], axis=0)),
                          nodes=nodes, marginal=bool(b.persistence == tau)))
    config = dict(bins=bins, measure=measure, sigma_bins=sigma_bins, min_pts=min_pts,
                  domain=domain, zones=dict(goal_bins=zones.goal_bins,
                                            start_quantile=zones.start_quantile,
                                            start_bins=zones.start_bins),
                  space="coords" if space is None else "custom")
    return GateReadout(edges=edges, profile=profile, detrended=detrended, trend=trend,
                       curve=curve, bars=bars, candidates=candidates, excluded=excluded,
                       tau=tau, gap=gap, survivors=survivors, marginal=marginal, gates=gates,
                       zones=zinfo, config=config)
