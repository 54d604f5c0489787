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

from topogates.persistence import kneedle, sublevel_persistence
from topogates.shells import detrend, shell_assign, shell_edges, shell_profile
from topogates.stages import timed

__all__ = ["Gate", "GateReadout", "TrivialZones", "discover_gates", "trivial_zone_radii",
           "elbow_tied", "MARGINAL_RULES", "TIE_FACTOR", "MARGINAL_READINGS", "DEFAULT_READING",
           "EXACT_READING",
           "sub_threshold_max", "marginal_flags"]

#: a survivor at the elbow must clear the largest sub-threshold persistence by this factor
#: to be load-bearing under the default ``"tie"`` rule of :func:`elbow_tied` (fixed before
#: any run; the claims that count load-bearing gates report the ``"exact"`` reading and
#: factors 1.5 and 3 beside it)
TIE_FACTOR = 2.0
MARGINAL_RULES = ("tie", "exact")
#: the readings every claim that counts load-bearing gates reports beside its verdict:
#: ours (the default), the paper's literal words, and the tie factor halved / raised
#: (name -> (rule, tie_factor)); fixed with TIE_FACTOR, before any run
DEFAULT_READING = "tie x2 (default)"
EXACT_READING = "exact (paper's literal)"
MARGINAL_READINGS = {DEFAULT_READING: ("tie", TIE_FACTOR), EXACT_READING: ("exact", TIE_FACTOR),
                     "tie x1.5": ("tie", 1.5), "tie x3": ("tie", 3.0)}


def _check_marginal_args(rule, tie_factor, *, rule_name: str = "rule") -> None:
    if rule not in MARGINAL_RULES:
        raise ValueError(f"{rule_name}: expected one of {MARGINAL_RULES}, got {rule!r}")
    if isinstance(tie_factor, bool) or not (isinstance(tie_factor, (int, float, np.integer, np.floating))
                                            and tie_factor >= 1.0):
        raise ValueError(f"tie_factor: must be a number >= 1, got {tie_factor!r}")


def elbow_tied(persistence: float, tau: float, below_max: float | None, *, rule: str = "tie",
               tie_factor: float = TIE_FACTOR) -> bool:
    r"""Is a survivor (``persistence >= tau``) an elbow-tied *marginal* instance?

    The one definition every claim that counts load-bearing gates uses (``lem:mech-inv``
    (b): load-bearing = survivors "excluding elbow-tied marginal instances that are
    registered but not counted").

    The paper is ambiguous here. Its proof of ``lem:mech-inv`` (b) speaks of "marginals
    sitting at exactly the elbow value", but kneedle puts τ *on* the smallest survivor by
    construction (caption of ``fig:t3-filtration``), so that literal reading labels
    exactly one survivor of every readout marginal, and a task with one survivor has no
    load-bearing gate however large its gap (giant task 4: persistence 2.006, gap
    1.358). The same proof says τ lands in the *open* gap between false-valley and
    true-gate persistences, so a survivor that clears the sub-threshold spectrum is a true
    gate. Rules:

    * ``"tie"`` (default, ours): marginal iff the survivor sits at the elbow
      (``persistence == tau`` up to rounding) **and** it does not clear the largest
      sub-threshold candidate persistence ``below_max`` by ``tie_factor``
      (``persistence < tie_factor * below_max``). With no sub-threshold candidate
      (``below_max is None``) no gap is registered and the survivor is marginal
      ("a segment whose spectrum shows no registered positive gap receives no gate",
      ``sec:method-ph``). Survivors strictly above τ are never marginal.
    * ``"exact"`` (the paper's literal words): marginal iff ``persistence == tau``.

    Both readings are scale-free (a ratio of persistences), so they mean the same in the
    log and the linear domain of :func:`discover_gates`.
    """
    _check_marginal_args(rule, tie_factor)
    at_elbow = bool(np.isfinite(tau) and np.isclose(persistence, tau, rtol=1e-9, atol=0.0))
    if rule == "exact" or not at_elbow:
        return at_elbow
    if below_max is None or not np.isfinite(below_max):
        return True
    return bool(persistence < tie_factor * float(below_max))


def sub_threshold_max(candidate_persistences, tau: float) -> float | None:
    """The largest candidate persistence below τ (``below_max`` of :func:`elbow_tied`);
    None when no candidate lies below τ."""
    below = [float(p) for p in candidate_persistences if p < tau]
    return max(below) if below else None


def marginal_flags(persistences, tau: float, below_max: float | None, *, rule: str = "tie",
                   tie_factor: float = TIE_FACTOR) -> list:
    """:func:`elbow_tied` for each survivor persistence (registry entries store the
    persistences, τ and the candidate spectrum, so any reading is re-derivable from them)."""
    return [elbow_tied(float(p), tau, below_max, rule=rule, tie_factor=tie_factor) for p in persistences]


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
    marginal : elbow-tied (:func:`elbow_tied`): registered, not load-bearing (``lem:mech-inv`` (b))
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
    marginal: list             # elbow-tied survivors (:func:`elbow_tied`, config["marginal"] rule)
    gates: list                # Gate per survivor, ordered by radius
    zones: dict                # radii / bins of the trivial zones
    config: dict

    @property
    def load_bearing(self) -> list:
        """Survivors that are not elbow-tied (:func:`elbow_tied`; ``lem:mech-inv`` (b))."""
        return [g for g in self.gates if not g.marginal]

    @property
    def below_max(self) -> float | None:
        """The largest sub-threshold candidate persistence (:func:`sub_threshold_max`)."""
        return sub_threshold_max([b.persistence for b in self.candidates], self.tau)

    def marginal_under(self, rule: str = "tie", tie_factor: float = TIE_FACTOR) -> list:
        """Per gate (in ``gates`` order): elbow-tied under another reading
        (:func:`elbow_tied`), without re-running the readout."""
        return marginal_flags([g.persistence for g in self.gates], self.tau, self.below_max,
                              rule=rule, tie_factor=tie_factor)

    def load_bearing_under(self, rule: str = "tie", tie_factor: float = TIE_FACTOR) -> list:
        """:attr:`load_bearing` under another reading of :func:`elbow_tied`."""
        return [g for g, m in zip(self.gates, self.marginal_under(rule, tie_factor)) if not m]

    def load_bearing_counts(self) -> dict:
        """{reading: number of load-bearing gates} for every reading of :data:`MARGINAL_READINGS`."""
        return {name: len(self.load_bearing_under(rule, tf)) for name, (rule, tf) in MARGINAL_READINGS.items()}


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


@timed("gates")
def discover_gates(carrier, *, bins: int = 64, measure: str = "mvee", sigma_bins: float = 4.0,
                   min_pts: int = 8, space=None, zones: TrivialZones | None = None,
                   domain: str = "log", marginal_rule: str = "tie",
                   tie_factor: float = TIE_FACTOR) -> GateReadout:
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
    marginal_rule, tie_factor : which survivors are elbow-tied marginals
        (:func:`elbow_tied`); default: the ``"tie"`` reading.
    """
    _check_marginal_args(marginal_rule, tie_factor, rule_name="marginal_rule")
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
    below_max = sub_threshold_max(below, tau)
    tied = {id(b): elbow_tied(b.persistence, tau, below_max, rule=marginal_rule, tie_factor=tie_factor)
            for b in survivors}
    marginal = [b for b in survivors if tied[id(b)]]
    gates = []
    for b in sorted(survivors, key=lambda b: edges[b.birth_index]):
        nodes = np.flatnonzero(labels == b.birth_index)
        gates.append(Gate(bin=int(b.birth_index), persistence=float(b.persistence),
                          radius_lo=float(edges[b.birth_index]),
                          radius_hi=float(edges[b.birth_index + 1]),
                          xy=tuple(float(v) for v in np.median(carrier.xy[nodes], axis=0)),
                          nodes=nodes, marginal=tied[id(b)]))
    config = dict(bins=bins, measure=measure, sigma_bins=sigma_bins, min_pts=min_pts,
                  domain=domain, marginal=dict(rule=marginal_rule, tie_factor=float(tie_factor)),
                  zones=dict(goal_bins=zones.goal_bins, start_quantile=zones.start_quantile,
                             start_bins=zones.start_bins),
                  space="coords" if space is None else "custom")
    return GateReadout(edges=edges, profile=profile, detrended=detrended, trend=trend,
                       curve=curve, bars=bars, candidates=candidates, excluded=excluded,
                       tau=tau, gap=gap, survivors=survivors, marginal=marginal, gates=gates,
                       zones=zinfo, config=config)
