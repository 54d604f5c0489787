r"""The recursive topological gate hierarchy: Algorithm ``alg:discovery`` line 6.

Paper: ``sec:method-recursion`` ("for each adjacent gate pair, the successful trajectories
are restricted to the corresponding route segment, and the shell readout is re-applied on
the route-conditioned subcarrier; persistent sub-necks subdivide long segments, and the
recursion terminates when no segment contains a persistent sub-neck above the elbow"),
``thm:t3`` (b) (the certificate each recursive gate carries, relative to its segment
carrier), ``lem:noise-tail`` (the noise level a persistent sub-neck must exceed).

Structure::

    carrier + D⁺ ──discover──▶ level-1 gates (the main readout)
      per route class c: chain [goal, g1, …, gm, start]  (the survivors, ordered by r)
        per adjacent pair (lower, upper): Segment(level 1)
          pieces  = maximal runs of c's trajectories with r ∈ [ρ_hi(lower), ρ_lo(upper))
                    that enter from above (or start there) and leave below (or end there)
          carrier = build(pieces)   (goal set = the pieces' last states: the lower gate region)
          readout = discover(carrier); noise = the segment's permutation null
          sub-gates (level 2) = survivors above the noise level, bootstrap-stable  ← the rule
          ├─ none: terminated by the rule
          └─ some: sub-segments between them (level 2), recursively, up to ``max_depth``

Choices (the paper gives none of them; fixed before any PointMaze run):

* **Termination rule.** On a finite carrier the kneedle elbow always selects at least one
  survivor when there are ≥ 2 candidate bars, so "a persistent sub-neck above the elbow"
  needs more than the elbow, or the recursion would only stop when segments run out of
  data. A sub-neck counts when

  (i) it survives the elbow (persistence ≥ τ, the readout's inclusive rule, ``lem:elbow``;
      the elbow-tied survivor is kept: with one survivor it *is* τ);
  (ii) its persistence exceeds the noise-tail level of its shell, in the form of
      ``lem:noise-tail``, pers_noise ≤ C √(log n_ρ / n_ρ), with C fitted on the segment's
      own permutation null (:func:`noise_level`: 19 copies with the radial values shuffled
      among the nodes; every shell keeps its size n_ρ and loses all geometry) — no C
      borrowed from other data;
  (iii) it is re-found by every one of 5 bootstraps on 70% of the segment's trajectories
      (:func:`bootstrap_stability`): the paper's own stability criterion for recursive
      sub-necks (``app:kitchen-recursive``, "valley positions stable under 5×70%
      bootstrap").

  (ii) alone does not stop the recursion on PointMaze or on walled rooms: shape-switch
  depressions of the shell measure (``lem:false-valley``'s Δ_shape) are far above the
  sampling noise; (iii) removes the ones that move under resampling. The rule was fixed
  on synthetic walled domains before the PointMaze verdict was read.
* **Depth.** The main gates are level 1; gates found in a level-L segment are level L + 1.
  A route's depth is its deepest gate level. ``max_depth`` is a hard guard: a segment at
  level ``max_depth`` is still read, and if it holds a counted sub-neck the recursion is
  recorded as stopped by the guard (``termination="guard"``) — a finding, not termination.
* **Main chain** (level 1, Algorithm 1 line 5): the survivors of the main readout whose
  shell holds ≥ ``min_class`` nodes of the class, ordered by r (as
  ``theorems.t3_gates.gate_chains``). The main gates are not subjected to (ii)–(iii):
  they are Algorithm 1 lines 1–5 as registered.
* **Radial value of a trajectory state**: the radial value of its nearest carrier node in
  the d_η coordinates (the state itself when it is a node; the carrier subsamples to
  ``max_nodes``). Pieces shorter than ``min_piece`` states are dropped.
* **Too little data**: a segment with fewer than ``min_class`` pieces, or fewer than
  ``bins · min_pts`` states (the readout could not measure most shells), or whose carrier
  cannot be built (a node that cannot reach the goal set), is not read
  (``termination="data"``): no sub-neck can be certified there.
* **Certificate** of a sub-gate, relative to its segment carrier (``sec:method-recursion``):
  persistence, τ, gap, survivors, the noise level, and clause (b) on the segment carrier
  (:func:`shell_separation`: removing the shell's nodes disconnects {r ≥ ρ_hi} from the
  segment's goal set; the segment carrier is route-conditioned by construction, so the
  route class is the whole carrier). It passes when (i) and (ii) hold, the gap is
  positive and the shell separates ((iii) holds for every counted sub-gate).

The discovery code never sees a maze map: route classes come in as labels (``route_of``).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from topogates import compiled as _rj
from topogates.carrier import build_carrier
from topogates.gates import discover_gates
from topogates.persistence import kneedle, sublevel_persistence
from topogates import shells as _shells
from topogates.shells import detrend, shell_profile

__all__ = ["Segment", "RouteHierarchy", "Hierarchy", "discover_hierarchy", "state_radial",
           "segment_pieces", "noise_level", "shell_separation", "band_separation", "certificate", "counts",
           "NULL_REPS", "MAX_DEPTH", "BOOT_REPS", "BOOT_FRAC", "bootstrap_stability", "gate_segments"]

NULL_REPS = 19      # permutation nulls per segment: exceeding all 19 maxima = level 1/20
MAX_DEPTH = 4       # hard guard on the gate level (the paper observed ≤ 2)
BOOT_REPS = 5       # bootstrap replicates (app:kitchen-recursive: "5×70% bootstrap")
BOOT_FRAC = 0.7


# =========================================================================== helpers
_MEMO: dict = {}
_MEMO_MAX = 4096


def _memo_key(name, carrier, X, readout, *extra):
    """Content key of a pure function of (radial, coordinates, trajectory ids, shells,
    zones, readout config, extra arguments, and which MVEE the shell measure uses: the
    compiled one or ``shells.reference_mvee()``'s): the nulls and bootstraps are
    deterministic, so a recomputation with equal inputs (e.g. by a verifier) may reuse the
    result, and no result of one MVEE path is served to the other."""
    zone = tuple(sorted(set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"])))
    cfg = tuple((k, readout.config[k]) for k in ("measure", "sigma_bins", "min_pts", "domain"))
    return (name, hash(np.ascontiguousarray(carrier.radial).tobytes()), hash(np.ascontiguousarray(X).tobytes()),
            hash(np.ascontiguousarray(carrier.traj_id).tobytes()), readout.edges.tobytes(), zone, cfg,
            repr(extra), _shells.compiled_mvee())


def _remember(key, value):
    if len(_MEMO) >= _MEMO_MAX:
        _MEMO.clear()
    _MEMO[key] = value
    return value


def state_radial(carrier, trajectories) -> list:
    """Per trajectory, the radial value of each state: r of its nearest carrier node in
    the d_η coordinates (``carrier.coords``); exact for states that are nodes."""
    tree = cKDTree(carrier.coords)
    out = []
    for t in trajectories:
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 2 or t.shape[1] != carrier.states.shape[1]:
            raise ValueError(f"trajectories: expected (T, {carrier.states.shape[1]}) arrays in the "
                             f"carrier's state space, got shape {t.shape}")
        _, j = tree.query(t * carrier.weights)
        out.append(carrier.radial[j])
    return out


def segment_pieces(trajectories, radials, lo: float, hi: float, *, min_piece: int = 3) -> list:
    """Pieces of the trajectories inside the band lo ≤ r < hi that traverse it.

    A piece is a maximal run of consecutive states with r in the band; it is kept when it
    enters from above (the state before it has r ≥ hi, or it starts the trajectory) and
    leaves below (the state after it has r < lo, or it ends the trajectory), and has ≥
    ``min_piece`` states. Returns a list of (trajectory index, start, stop) triples
    (``trajectories[i][start:stop]``)."""
    if not lo < hi:
        raise ValueError(f"lo, hi: need lo < hi, got {lo!r}, {hi!r}")
    if min_piece < 1:
        raise ValueError("min_piece: must be >= 1")
    out = []
    for i, r in enumerate(radials):
        r = np.asarray(r)
        inb = (r >= lo) & (r < hi)
        if not inb.any():
            continue
        d = np.diff(np.r_[0, inb.astype(np.int8), 0])
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        for a, b in zip(starts, stops):
            from_above = a == 0 or r[a - 1] >= hi
            to_below = b == r.size or r[b] < lo
            if from_above and to_below and b - a >= min_piece:
                out.append((i, int(a), int(b)))
    return out


def _space(carrier, discover_kw):
    space = discover_kw.get("space")
    if space is None:
        return carrier.coords
    return np.asarray(space(carrier) if callable(space) else space, dtype=np.float64)


def noise_level(carrier, readout, *, reps: int = NULL_REPS, seed=0, discover_kw=None) -> dict:
    r"""The segment's own null, in the form of ``lem:noise-tail``:
    pers_noise(ρ) ≤ C √(log n_ρ / n_ρ), with C fitted on the segment itself.

    ``reps`` copies of the carrier get their radial values permuted among the nodes (the
    same shells with the same sizes n_ρ, no geometry); on each, the readout's shell
    measure, detrending and filtration; every non-essential bar outside the readout's
    trivial zones gives pers / √(log n_b / n_b), n_b = the size of its birth shell.
    C = the maximum of that ratio over all bars of all copies; ``levels[b]`` = C √(log n_b
    / n_b) per shell (NaN where n_b < 2). ``seed``: anything ``np.random.default_rng``
    accepts (a SeedSequence entropy list)."""
    if reps < 1:
        raise ValueError("reps: must be >= 1")
    kw = dict(discover_kw or {})
    cfg = readout.config
    X = _space(carrier, kw)
    key = _memo_key("noise", carrier, X, readout, int(reps), np.asarray(seed).tolist())
    if key in _MEMO:
        return dict(_MEMO[key])
    zone = set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"])
    edges = readout.edges
    nb = edges.size - 1
    n_b = np.bincount(np.clip(np.searchsorted(edges, carrier.radial, side="right") - 1, 0, nb - 1),
                      minlength=nb).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(n_b >= 2, np.sqrt(np.log(np.maximum(n_b, 2)) / np.maximum(n_b, 2)), np.nan)
    rng = np.random.default_rng(seed)
    ratios = []
    for _ in range(reps):
        rr = rng.permutation(carrier.radial)
        prof = shell_profile(rr, X, edges, measure=cfg["measure"], min_pts=cfg["min_pts"], memo=False)
        det, _ = detrend(prof, cfg["sigma_bins"])
        curve = det if cfg["domain"] == "log" else np.exp(det)
        q = [b.persistence / scale[b.birth_index] for b in sublevel_persistence(curve)
             if not b.essential and b.birth_index not in zone and np.isfinite(scale[b.birth_index])]
        ratios.append(float(max(q, default=0.0)))
    C = float(max(ratios))
    return dict(_remember(key, dict(C=C, levels=(C * scale).tolist(), shell_sizes=n_b.astype(int).tolist(),
                                    ratios=ratios, reps=int(reps))))


def bootstrap_stability(carrier, readout, gates, *, reps: int = BOOT_REPS, frac: float = BOOT_FRAC,
                        seed=0, discover_kw=None, tol_bins: int = 1) -> list:
    """How many of ``reps`` trajectory bootstraps re-find each gate (``app:kitchen-recursive``:
    sub-necks "stable under 5×70% bootstrap").

    A replicate keeps a random ``frac`` of the carrier's trajectories (pieces) without
    replacement and recomputes, on their nodes and the readout's own shells (radial values
    kept, carrier not rebuilt), the shell measure, detrending, filtration, trivial-zone
    exclusion and kneedle elbow; a gate is re-found when a replicate survivor (pers ≥ τ)
    is born within ``tol_bins`` shells of the gate's bin. Returns one count per gate."""
    if reps < 1 or not 0.0 < frac <= 1.0:
        raise ValueError("reps, frac: need reps >= 1 and 0 < frac <= 1")
    kw = dict(discover_kw or {})
    cfg = readout.config
    X = _space(carrier, kw)
    key = _memo_key("boot", carrier, X, readout, int(reps), float(frac), int(tol_bins),
                    np.asarray(seed).tolist(), [int(g.bin) for g in gates])
    if key in _MEMO:
        return list(_MEMO[key])
    zone = set(readout.zones["goal_bins"]) | set(readout.zones["start_bins"])
    tids = np.unique(carrier.traj_id)
    m = max(1, int(round(frac * tids.size)))
    rng = np.random.default_rng(seed)
    hits = np.zeros(len(gates), dtype=np.int64)
    for _ in range(reps):
        keep = np.isin(carrier.traj_id, rng.choice(tids, size=m, replace=False))
        prof = shell_profile(carrier.radial[keep], X[keep], readout.edges, measure=cfg["measure"],
                             min_pts=cfg["min_pts"], memo=False)
        if not np.any(np.isfinite(prof)):
            continue
        det, _ = detrend(prof, cfg["sigma_bins"])
        curve = det if cfg["domain"] == "log" else np.exp(det)
        cand = [b for b in sublevel_persistence(curve) if b.birth_index not in zone]
        if not cand:
            continue
        tau = float(kneedle([b.persistence for b in cand]).tau)
        born = np.array([b.birth_index for b in cand if b.persistence >= tau])
        for i, g in enumerate(gates):
            hits[i] += bool(born.size and np.min(np.abs(born - g.bin)) <= tol_bins)
    return list(_remember(key, hits.tolist()))


#: upper-triangle edge lists of carrier graphs, keyed by the graph object's id and
#: checked by a weak reference (a sparse matrix is unhashable); the per-shell checks of
#: T3.b and T3.hierarchy call :func:`shell_separation` hundreds of times on one carrier
_EDGE_LISTS: dict = {}


def _edge_lists(graph) -> dict:
    hit = _EDGE_LISTS.get(id(graph))
    if hit is not None and hit[0]() is graph:
        return hit[1]
    coo = sp.triu(graph.tocsr(), 1).tocoo()
    up = sp.csr_matrix((np.ones(coo.nnz, np.int8), (coo.row, coo.col)), shape=graph.shape)
    up.sort_indices()
    entry = dict(u=coo.row, v=coo.col, w=coo.data, indptr=up.indptr.copy(), indices=up.indices.copy(),
                 rows=np.repeat(np.arange(graph.shape[0]), np.diff(up.indptr)), memo=None)
    for k in ("u", "v", "w", "indptr", "indices", "rows"):
        entry[k].setflags(write=False)
    for k in [k for k, (ref, _) in _EDGE_LISTS.items() if ref() is None]:
        del _EDGE_LISTS[k]
    _EDGE_LISTS[id(graph)] = (weakref.ref(graph), entry)
    return entry


def _upper_edges(graph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, w) of ``sp.triu(graph, 1)`` (canonical CSR order), computed once per graph."""
    e = _edge_lists(graph)
    return e["u"], e["v"], e["w"]


def _components(graph, keep: np.ndarray, *, memo: bool = False) -> np.ndarray:
    """Connected-component labels of the subgraph of ``graph`` induced on ``keep``, on all
    P nodes (a node outside ``keep`` is an isolated singleton): on ``keep`` the same
    components as slicing the adjacency to ``keep`` (tested), without the slicing.
    ``memo``: reuse the labels of the last ``keep`` asked for with ``memo`` on this graph
    (the class subgraph is the same for every shell of a route class)."""
    e = _edge_lists(graph)
    if memo and e["memo"] is not None and np.array_equal(e["memo"][0], keep):
        return e["memo"][1]
    live = keep[e["rows"]] & keep[e["indices"]]
    n = graph.shape[0]
    indptr = np.zeros(n + 1, dtype=e["indptr"].dtype)
    np.cumsum(np.bincount(e["rows"][live], minlength=n), out=indptr[1:])
    # new arrays only: the cached edge lists are never handed to scipy (it may sort or
    # compact a matrix's index arrays in place)
    sub = sp.csr_matrix((np.ones(int(live.sum()), np.int8), e["indices"][live], indptr), shape=graph.shape)
    _, lab = connected_components(sub, directed=False)
    if memo:
        e["memo"] = (keep.copy(), lab)
    return lab


def shell_separation(carrier, radius_lo: float, radius_hi: float, in_cls=None, *,
                     eps: float = 0.0) -> dict:
    """Clause (b) of ``thm:t3-app`` on a carrier graph for one shell [ρ_lo, ρ_hi).

    Class subgraph: the nodes with ``in_cls`` (default: all) ∪ V_g. Outer = {r ≥ ρ_hi +
    ε Δρ}; the shell's crossing component = the subgraph's nodes with r ∈ [ρ_lo, ρ_hi)
    (goal nodes excluded). Measured: outer nodes connected to V_g before / after removing
    the shell nodes; ``separated`` = some reached before and none after; the edges
    jumping over the shell (one end r ≥ ρ_hi, the other r < ρ_lo: longer than Δρ since
    |r(u) − r(v)| ≤ d(u, v)) and the edges longer than the shell width.
    (``theorems.t3_gates.separation`` calls this per route class and gate.)"""
    P = carrier.n_nodes
    goal = np.zeros(P, bool)
    goal[carrier.goal_nodes] = True
    in_cls = np.ones(P, bool) if in_cls is None else (np.asarray(in_cls, bool) | goal)
    if in_cls.shape != (P,):
        raise ValueError(f"in_cls: expected a ({P},) mask, got shape {in_cls.shape}")
    if not radius_lo < radius_hi:
        raise ValueError("radius_lo, radius_hi: need radius_lo < radius_hi")
    u, v, w = _upper_edges(carrier.graph)
    r = carrier.radial
    width = radius_hi - radius_lo
    outer = in_cls & (r >= radius_hi + eps * width)
    shell = in_cls & (r >= radius_lo) & (r < radius_hi) & ~goal

    # outer nodes in a component holding a goal node = those a search from the goal set
    # reaches inside the kept nodes (topogates.compiled; the same counts as the
    # connected-components formulation, _components, tested against a sliced-subgraph oracle)
    e = _edge_lists(carrier.graph)
    if e.get("sym") is None:
        e["sym"] = _rj.symmetric_adjacency(P, u, v)
    indptr, indices = e["sym"]
    # "before" searches inside the class subgraph, which is the same for every shell of a
    # route class: one search per class (the last class asked for is remembered on the
    # graph's edge lists with its goal set, like _components' memo), then a count per shell (exact:
    # compiled.reach_mask)
    hit = e.get("reach")
    if hit is not None and np.array_equal(hit[0], in_cls) and np.array_equal(hit[1], goal):
        reached = hit[2]
    else:
        reached = _rj.reach_mask(indptr, indices, in_cls, goal)
        e["reach"] = (in_cls.copy(), goal.copy(), reached)
    before = int(np.count_nonzero(reached & outer))
    keep = in_cls & ~shell
    after = int(np.count_nonzero(_rj.reach_mask(indptr, indices, keep, goal) & outer))
    both, jump, longer = _rj.edge_counts(u, v, np.asarray(w, np.float64), np.asarray(r, np.float64), in_cls,
                                         float(radius_lo), float(radius_hi), float(width))
    return dict(width=float(width), outer=int(outer.sum()), reach_before=before, reach_after=after,
                separated=bool(after == 0 and before > 0), jump_edges=int(jump),
                edges_longer_than_width=int(longer), class_edges=int(both))


def band_separation(carrier, radius_lo: float, radius_hi: float, in_cls=None) -> dict:
    r"""Clause (b) of ``thm:t3-app`` on a radial *band* wide enough that no graph edge jumps it
    (the continuous-path reading; issue #14).

    A carrier edge is a straight step of a path, so the proof's intermediate-value argument
    applies to it, but a shell [ρ_lo, ρ_hi) thinner than an edge's radial span can be stepped
    over by that edge without a node in it. The band is [ρ_lo, ρ_lo + W) with
    W = max(Δρ, L), L = the longest radial span |r(u) − r(v)| of the class-subgraph edges
    crossing the level ρ_lo (min r < ρ_lo ≤ max r): every edge leaving {r ≥ ρ_lo} downwards
    then has its upper end in the band. Separation is measured as in
    :func:`shell_separation` with the band as the removed set and outer = {r ≥ ρ_lo + W}.
    (With this W removing the band disconnects outer from V_g whenever outer reached it:
    the graph form of the intermediate-value theorem, at any level ρ_lo, gate or not; a
    caller that wants gate-specific evidence needs a control at non-gate levels.)

    Also returned: ``spread`` = √trace of the covariance of ``carrier.xy`` over the class
    nodes of the shell [ρ_lo, ρ_hi) itself (goal nodes excluded; NaN below 2 nodes), the
    cross-section whose narrowness T3 (b) asserts, and ``n_shell``."""
    P = carrier.n_nodes
    goal = np.zeros(P, bool)
    goal[carrier.goal_nodes] = True
    cls = np.ones(P, bool) if in_cls is None else (np.asarray(in_cls, bool) | goal)
    if cls.shape != (P,):
        raise ValueError(f"in_cls: expected a ({P},) mask, got shape {cls.shape}")
    if not radius_lo < radius_hi:
        raise ValueError("radius_lo, radius_hi: need radius_lo < radius_hi")
    r = carrier.radial
    u, v, w = _upper_edges(carrier.graph)
    lo_end, hi_end = np.minimum(r[u], r[v]), np.maximum(r[u], r[v])
    cross = cls[u] & cls[v] & (lo_end < radius_lo) & (hi_end >= radius_lo)
    span = float(np.max(hi_end[cross] - lo_end[cross])) if cross.any() else 0.0
    length = float(np.max(w[cross])) if cross.any() else 0.0
    width = float(radius_hi - radius_lo)
    W = max(width, span)
    # an edge crossing ρ_lo from r(v) < ρ_lo has r(u) < ρ_lo + L (a few ulps of slack for round-off)
    band_hi = float(np.nextafter(np.nextafter(radius_lo + W, np.inf), np.inf))
    sep = shell_separation(carrier, radius_lo, band_hi, in_cls)
    sh = cls & ~goal & (r >= radius_lo) & (r < radius_hi)
    pts = carrier.xy[sh]
    spread = float(np.sqrt(np.trace(np.cov(pts.T)))) if pts.shape[0] >= 2 else float("nan")
    return dict(sep, shell_width=width, band_lo=float(radius_lo), band_hi=band_hi, band_width=band_hi - radius_lo,
                longest_crossing_span=span, longest_crossing_edge=length, crossing_edges=int(cross.sum()),
                spread=spread, n_shell=int(sh.sum()))


def counts(gate, readout, noise: dict, stable: int, reps: int = BOOT_REPS) -> bool:
    """The termination rule: a sub-neck counts when it survives the elbow
    (persistence ≥ τ), exceeds the noise level of its shell (:func:`noise_level`) and is
    re-found by every bootstrap replicate (``stable == reps``, :func:`bootstrap_stability`)."""
    lev = noise["levels"][gate.bin]
    return bool(gate.persistence >= readout.tau and np.isfinite(lev) and gate.persistence > lev
                and stable >= reps)


def certificate(carrier, readout, gate, noise: dict, stable: int, *, separate=shell_separation) -> dict:
    """A sub-gate's certificate relative to its segment carrier (see the module docstring)."""
    sep = separate(carrier, gate.radius_lo, gate.radius_hi)
    gap = readout.gap
    lev = float(noise["levels"][gate.bin])
    ok = dict(above_elbow=bool(gate.persistence >= readout.tau), above_noise=bool(gate.persistence > lev),
              gap_positive=bool(gap is not None and gap > 0), separated=bool(sep["separated"]))
    return dict(persistence=float(gate.persistence), tau=float(readout.tau),
                gap=None if gap is None else float(gap),
                survivors=sorted((float(b.persistence) for b in readout.survivors), reverse=True),
                noise=lev, noise_C=float(noise["C"]), bootstrap=int(stable), bin=int(gate.bin), radius_lo=float(gate.radius_lo),
                radius_hi=float(gate.radius_hi), xy=[float(v) for v in gate.xy],
                separation=sep, checks=ok, passed=all(ok.values()))


# =========================================================================== results
@dataclass(eq=False)
class Segment:
    """One route segment between two adjacent gates of level ≤ ``level``.

    path : tuple of ints locating it ((route,) + indices of segments down the tree)
    band : (lo, hi) radial band of the *parent* carrier; lower/upper : "goal", "start" or
        the bounding gate's (level, bin) in the parent readout
    pieces : (trajectory index into the parent's trajectories, start, stop) triples
    trajectories : the piece arrays (the segment carrier's D⁺)
    carrier, readout, noise : the segment carrier, its readout, its null (None when not read)
    gates : per load-bearing gate of the readout, dict(gate, level, counted, certificate)
    children : sub-segments (between consecutive counted gates)
    termination : "rule" | "data" | "guard" | "split" (split: has children); reason: text
    """
    level: int
    path: tuple
    band: tuple
    lower: object
    upper: object
    pieces: list
    trajectories: list = field(repr=False, default_factory=list)
    carrier: object = field(repr=False, default=None)
    readout: object = field(repr=False, default=None)
    noise: dict | None = None
    stability: list = field(default_factory=list)
    gates: list = field(default_factory=list)
    children: list = field(default_factory=list)
    termination: str = "data"
    reason: str = ""

    def walk(self):
        """This segment and all its descendants, depth first."""
        yield self
        for c in self.children:
            yield from c.walk()

    @property
    def counted(self) -> list:
        return [g for g in self.gates if g["counted"]]


@dataclass(eq=False)
class RouteHierarchy:
    route: int
    n_traj: int
    chain: list                 # level-1 gates (Gate objects of the main readout), by r
    segments: list              # level-1 segments, goal side first

    def walk(self):
        for s in self.segments:
            yield from s.walk()

    @property
    def depth(self) -> int:
        """Deepest gate level on this route (0: no gate at all)."""
        d = 1 if self.chain else 0
        for s in self.walk():
            if s.counted:
                d = max(d, s.level + 1)
        return d

    @property
    def terminated_by_rule(self) -> bool:
        """Every leaf segment stopped by the rule or for lack of data (never by the guard)."""
        return all(s.termination in ("rule", "data", "split") for s in self.walk())


@dataclass(eq=False)
class Hierarchy:
    readout: object             # the main readout (level 1)
    routes: dict                # route id → RouteHierarchy (major classes only)
    skipped_routes: dict        # route id → number of trajectories (classes < min_class)
    config: dict

    def walk(self):
        for rh in self.routes.values():
            yield from rh.walk()


# =========================================================================== discovery
def discover_hierarchy(carrier, trajectories, *, route_of=None, max_depth: int = MAX_DEPTH,
                       discover=discover_gates, discover_kw=None, build=build_carrier,
                       build_kw=None, min_class: int = 10, min_piece: int = 3,
                       null_reps: int = NULL_REPS, boot_reps: int = BOOT_REPS, seed: int = 0,
                       readout=None, rule=None) -> Hierarchy:
    r"""Algorithm ``alg:discovery`` line 6: recursively subdivide route segments at
    persistent sub-necks (``sec:method-recursion``); see the module docstring for the
    rule and the choices.

    Parameters
    ----------
    carrier : the main carrier, built from ``trajectories`` (same order, same state space)
    trajectories : sequence of (T_i, D) arrays, D⁺ in the carrier's state space
    route_of : None (one class), an (n_traj,) int array of route labels, or a callable
        ``trajectories -> labels``; classes with < ``min_class`` trajectories are skipped
    max_depth : hard guard on the gate level (level-1 = the main gates)
    discover, discover_kw : the readout (the same one at every level) and its keywords
    build, build_kw : the carrier builder (the same one at every level) and its keywords
    min_piece : shortest piece kept; null_reps : permutation nulls per segment
    seed : base seed: a segment's null draws from SeedSequence([seed, 0, *path]), its
        bootstrap from SeedSequence([seed, 1, *path]) (path = the segment's position)
    readout : the main readout if already computed (else ``discover(carrier)``)
    rule : the termination rule ``(gate, readout, noise, stable, boot_reps) -> bool``
        (default :func:`counts`; an override exists for tests of the verifier)
    """
    rule = counts if rule is None else rule
    trajectories = [np.asarray(t, dtype=np.float64) for t in trajectories]
    n = len(trajectories)
    if n == 0:
        raise ValueError("trajectories: empty")
    if int(carrier.traj_id.max()) + 1 != n:
        raise ValueError(f"trajectories: the carrier was built from {int(carrier.traj_id.max()) + 1} "
                         f"trajectories, got {n}")
    if not isinstance(max_depth, (int, np.integer)) or max_depth < 1:
        raise ValueError(f"max_depth: must be an int >= 1, got {max_depth!r}")
    if min_class < 1:
        raise ValueError("min_class: must be >= 1")
    if route_of is None:
        labels = np.zeros(n, dtype=np.int64)
    else:
        labels = np.asarray(route_of(trajectories) if callable(route_of) else route_of)
        if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer):
            raise ValueError(f"route_of: expected ({n},) integer labels, got {labels.dtype} {labels.shape}")
    discover_kw = dict(discover_kw or {})
    build_kw = dict(build_kw or {})
    ro = discover(carrier, **discover_kw) if readout is None else readout
    radials = state_radial(carrier, trajectories)
    node_cls = labels[carrier.traj_id]
    bins = int(ro.config.get("bins", 64))
    min_pts = int(ro.config.get("min_pts", 8))

    def read_segment(seg, parent_trajs, parent_radials, level, path):
        lo, hi = seg.band
        seg.pieces = segment_pieces(parent_trajs, parent_radials, lo, hi, min_piece=min_piece)
        seg.trajectories = [parent_trajs[i][a:b] for i, a, b in seg.pieces]
        n_states = sum(len(t) for t in seg.trajectories)
        if len(seg.pieces) < min_class or n_states < bins * min_pts:
            seg.termination, seg.reason = "data", f"{len(seg.pieces)} pieces, {n_states} states"
            return
        try:
            car = build(seg.trajectories, **build_kw)
            sro = discover(car, **discover_kw)
        except ValueError as e:
            seg.termination, seg.reason = "data", f"not readable: {e}"
            return
        seg.carrier, seg.readout = car, sro
        seg.noise = noise_level(car, sro, reps=null_reps, seed=[int(seed), 0, *map(int, path)],
                                discover_kw=discover_kw)
        lb = sro.gates
        seg.stability = bootstrap_stability(car, sro, lb, reps=boot_reps, seed=[int(seed), 1, *map(int, path)],
                                            discover_kw=discover_kw)
        for g, st in zip(lb, seg.stability):
            c = bool(rule(g, sro, seg.noise, st, boot_reps))
            seg.gates.append(dict(gate=g, level=level + 1, counted=c, bootstrap=int(st),
                                  certificate=certificate(car, sro, g, seg.noise, st) if c else None))
        sub = [x["gate"] for x in seg.gates if x["counted"]]
        if not sub:
            seg.termination, seg.reason = "rule", "no sub-neck above the elbow and the noise level"
            return
        if level >= max_depth:
            seg.termination, seg.reason = "guard", f"{len(sub)} counted sub-neck(s) at the max_depth={max_depth} guard"
            return
        seg.termination = "split"
        seg.children = gate_segments(sub, level + 1, path)
        sub_radials = state_radial(car, seg.trajectories)
        for k, ch in enumerate(seg.children):
            read_segment(ch, seg.trajectories, sub_radials, level + 1, path + (k,))

    routes, skipped = {}, {}
    for c in sorted(set(labels.tolist())):
        members = np.flatnonzero(labels == c)
        if members.size < min_class:
            skipped[int(c)] = int(members.size)
            continue
        chain = [g for g in ro.gates if np.sum(node_cls[g.nodes] == c) >= min_class]
        chain.sort(key=lambda g: g.radius_lo)
        segs = gate_segments(chain, 1, (int(c),))
        trajs_c = [trajectories[i] for i in members]
        rad_c = [radials[i] for i in members]
        for k, s in enumerate(segs):
            read_segment(s, trajs_c, rad_c, 1, (int(c), k))
            # piece indices refer to the class's trajectory list; map them to D⁺ indices
            s.pieces = [(int(members[i]), a, b) for i, a, b in s.pieces]
        routes[int(c)] = RouteHierarchy(route=int(c), n_traj=int(members.size), chain=chain, segments=segs)
    config = dict(max_depth=int(max_depth), min_class=int(min_class), min_piece=int(min_piece),
                  null_reps=int(null_reps), boot_reps=int(boot_reps), seed=int(seed), discover_kw={k: v for k, v in discover_kw.items()
                                                                        if k != "space"},
                  build_kw=build_kw, rule="persistence > tau, > C sqrt(log n/n) (permutation null), re-found by every bootstrap replicate")
    return Hierarchy(readout=ro, routes=routes, skipped_routes=skipped, config=config)


def gate_segments(gates, level, path) -> list:
    """Segments between consecutive gates (ordered by r), goal side first."""
    bounds = [("goal", 0.0, None)] + [(g, g.radius_lo, g.radius_hi) for g in gates] + [("start", None, np.inf)]
    out = []
    for k in range(len(bounds) - 1):
        low, high = bounds[k], bounds[k + 1]
        lo = 0.0 if low[0] == "goal" else low[2]
        hi = np.inf if high[0] == "start" else high[1]
        tag = lambda b: b[0] if isinstance(b[0], str) else dict(level=level, bin=int(b[0].bin))  # noqa: E731
        out.append(Segment(level=level, path=tuple(path) + (k,), band=(float(lo), float(hi)),
                           lower=tag(low), upper=tag(high), pieces=[]))
    return out
