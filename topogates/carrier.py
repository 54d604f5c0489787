"""The data-induced carrier: kNN graph in d_η, dual edge filter, radial coordinate.

Paper: ``def:graph`` (eq. ``eq:edges``), ``lem:filter`` (eq. ``eq:ratio``),
``def:radial`` (eq. ``eq:r``), ``thm:t1-app``, ``app:impl`` ("Graph construction cost").

Array layout of a carrier with P nodes, state dimension D::

    states     (P, D)  node states, unweighted            ─┐ row u is node u
    xy         (P, 2)  states[:, xy_dims], unweighted      │
    traj_id    (P,)    trajectory the node came from       │
    time_index (P,)    its step within that trajectory     │
    radial     (P,)    r(u) = d_G(u, V_g)                  │
    parent     (P,)    next node towards V_g, -1 at V_g   ─┘
    graph      (P, P)  CSR, symmetric, w_uv = d_η(x_u, x_v) > 0
    goal_nodes (|V_g|,) sorted node ids of trajectory terminal states
"""
from __future__ import annotations

import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from topogates.metric import as_trajectories, rectitude, transport_weights

__all__ = ["Carrier", "FilterStats", "build_carrier", "radial_coordinate", "XY_PROBES",
           "knn_candidates", "dual_filter"]

#: probe positions of the xy three-probe wall-crossing filter (lem:filter)
XY_PROBES = (0.25, 0.5, 0.75)
#: threads of the xy probe pass (numpy releases the GIL in its array loops); the result
#: does not depend on it (edges are split into contiguous chunks and concatenated)
FILTER_THREADS = max(1, min(2, os.cpu_count() or 1))
#: cKDTree options of the d_η kNN tree: leaves of 32 and sliding-midpoint splits answer the
#: self-kNN query 15-30% faster than the defaults at 25k-100k nodes, D = 29
#: (benchmarks/bench_carrier.py); the neighbours found do not depend on them
KNN_TREE = dict(leafsize=32, balanced_tree=False)


@dataclass(frozen=True)
class FilterStats:
    """Counts of the dual edge filter (``lem:filter``) on one carrier.

    candidates        undirected candidate kNN edges before filtering
    deleted_midpoint  candidates whose d_η-space midpoint probe failed
    deleted_xy        candidates with at least one failing xy probe
    deleted           candidates removed (either filter)
    probes_certified  probes passed without a tree query (triangle-inequality bound)
    probes_queried    probes that needed a kNN query
    merged_duplicates input states merged because they coincide in the d_η quotient
    seconds           wall time per stage (knn, filter, dijkstra, total)
    """
    candidates: int
    deleted_midpoint: int
    deleted_xy: int
    deleted: int
    probes_certified: int
    probes_queried: int
    merged_duplicates: int = 0
    seconds: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Carrier:
    """The carrier of ``def:graph``/``def:radial``; see the module docstring for layout."""
    states: np.ndarray
    xy: np.ndarray
    eta: np.ndarray
    weights: np.ndarray
    graph: sp.csr_matrix
    goal_nodes: np.ndarray
    radial: np.ndarray
    parent: np.ndarray
    traj_id: np.ndarray
    time_index: np.ndarray
    knn_radius: np.ndarray
    filter_stats: FilterStats
    config: dict

    def __post_init__(self):
        P = self.states.shape[0]
        for name in ("xy", "radial", "parent", "traj_id", "time_index", "knn_radius"):
            assert getattr(self, name).shape[0] == P, f"Carrier.{name}: length != P={P}"
        assert self.goal_nodes.size > 0, "Carrier: goal set is empty"
        assert self.graph.shape == (P, P), "Carrier.graph: shape != (P, P)"
        assert (abs(self.graph - self.graph.T) > 0).nnz == 0, "Carrier.graph: not symmetric"

    @property
    def n_nodes(self) -> int:
        return int(self.states.shape[0])

    @property
    def coords(self) -> np.ndarray:
        """Node coordinates in the d_η space, A x = η̃ ⊙ x (the default shell space)."""
        return self.states * self.weights

    @property
    def n_edges(self) -> int:
        return int(self.graph.nnz // 2)

    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Undirected edge list (u < v) with weights."""
        g = sp.triu(self.graph, k=1).tocoo()
        return g.row.astype(np.int64), g.col.astype(np.int64), g.data


def radial_coordinate(graph, goal_nodes, *, allow_disconnected: bool = False):
    r"""Radial coordinate r(u) = d_G(u, V_g) and the shortest-path tree (``def:radial``).

    .. math:: r(u) = \min_{g \in V_g} d_G(u, g)

    computed as one multi-source Dijkstra (a virtual super-source joined to every
    goal node by a zero-weight edge), ``scipy.sparse.csgraph.dijkstra(min_only=True)``.

    Returns
    -------
    radial : (P,) float, +inf where a node cannot reach V_g (only with allow_disconnected)
    parent : (P,) int, the predecessor of u on a shortest path to V_g; -1 at goal
        nodes and unreachable nodes. Following parents strictly decreases r (T1(c)).
    """
    graph = sp.csr_matrix(graph)
    goal = np.unique(np.asarray(goal_nodes, dtype=np.int64))
    P = graph.shape[0]
    if goal.size == 0:
        raise ValueError("goal_nodes: the goal set is empty")
    if goal.min() < 0 or goal.max() >= P:
        raise ValueError(f"goal_nodes: indices must lie in [0, {P}), got {goal.min()}..{goal.max()}")
    dist, pred, _ = dijkstra(graph, directed=True, indices=goal, min_only=True,
                             return_predecessors=True)
    parent = np.where(pred < 0, -1, pred).astype(np.int64)
    parent[goal] = -1
    unreachable = ~np.isfinite(dist)
    if unreachable.any() and not allow_disconnected:
        raise ValueError(f"graph: {int(unreachable.sum())} of {P} nodes cannot reach the goal set "
                         "(the carrier is disconnected); pass allow_disconnected=True to get "
                         "radial = +inf there (T1(a): d_G is an extended metric)")
    return dist, parent


def self_knn(tree: cKDTree, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``tree.query(data, k, workers=-1)`` of every sample of ``tree``, answered in the
    tree's leaf order and returned in the data's order.

    Each answer is that of the plain query of the same point (a query depends only on the
    point), so the result is identical; asking in leaf order keeps consecutive queries on
    the same nodes of the tree, which saves 10–25% of the query time at 25k–100k points
    (``benchmarks/bench_carrier.py``).
    """
    perm = tree.indices
    d, i = tree.query(tree.data[perm], k=k, workers=-1)
    dist, idx = np.empty_like(d), np.empty_like(i)
    dist[perm], idx[perm] = d, i
    return dist, idx


def knn_candidates(coords: np.ndarray, k: int, *, tree: cKDTree | None = None):
    """Candidate kNN edges in the d_η space (``def:graph``).

    ``E = {(i, j) : j ∈ kNN(i)}`` read as an undirected graph: (i, j) is a candidate
    when j is among i's k nearest neighbours OR i among j's. A node is not its own
    neighbour. Returns ``(a, b, length, knn_dist)`` with a < b and ``knn_dist`` the
    (P, k+1) sorted distances to the k+1 nearest samples *including the node itself*
    (column 0 is 0): ``knn_dist[:, k]`` = R_k(x), the distance to the k-th nearest
    other sample.
    """
    tree = cKDTree(coords, **KNN_TREE) if tree is None else tree
    if tree.data.shape != np.shape(coords):
        raise ValueError(f"tree: built on {tree.data.shape} points, coords are {np.shape(coords)}")
    dist, idx = self_knn(tree, k + 1)
    return _candidates_from_knn(dist, idx, k)


def _candidates_from_knn(dist: np.ndarray, idx: np.ndarray, k: int):
    """The symmetrised, deduplicated candidate edges of :func:`knn_candidates` from a
    self-kNN query ``(dist, idx)`` with k + 1 columns (column 0 = the node itself)."""
    P = dist.shape[0]
    i = np.repeat(np.arange(P, dtype=np.int64), k)
    j = idx[:, 1:].reshape(-1).astype(np.int64)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    # each undirected pair once; its length is read from the query (no recomputation;
    # both directions of a pair carry the same distance). An unstable sort is enough.
    keys = lo * P + hi
    order = np.argsort(keys, kind="quicksort")
    ks = keys[order]
    first = np.empty(ks.size, dtype=bool)
    first[:1] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    sel = order[first]
    a, b = lo[sel], hi[sel]
    length = dist[:, 1:].reshape(-1)[sel]
    return a, b, length, dist


class _GridCounter:
    """Exact 'at least k samples within distance thr of z' certificates in the plane.

    A summed-area table over a uniform grid counts the samples in the grid cells that
    lie wholly inside the square of half-side thr/√2 centred at z; that square is
    inscribed in the disc of radius thr, so a count ≥ k proves R_k(z) ≤ thr without a
    tree query. A count < k proves nothing (the probe is then queried), so the filter's
    result is unchanged. The cell size is an eighth of the median threshold, with the
    grid capped at ``max_cells`` cells.
    """

    def __init__(self, pts: np.ndarray, h_hint: float, max_cells: int = 4_000_000):
        self.lo = pts.min(axis=0)
        span = np.maximum(pts.max(axis=0) - self.lo, 1e-12)
        h = max(float(h_hint), float(np.sqrt(span[0] * span[1] / max_cells)), 1e-12)
        self.h = h
        self.shape = tuple(int(n) for n in np.floor(span / h).astype(np.int64) + 1)
        ij = np.minimum(np.floor((pts - self.lo) / h).astype(np.int64), np.array(self.shape) - 1)
        counts = np.bincount(ij[:, 0] * self.shape[1] + ij[:, 1],
                             minlength=self.shape[0] * self.shape[1]).reshape(self.shape)
        sat = np.zeros((self.shape[0] + 1, self.shape[1] + 1), dtype=np.int64)
        sat[1:, 1:] = counts.cumsum(0).cumsum(1)
        self.sat = sat

    def certify(self, z: np.ndarray, thr: np.ndarray, k: int) -> np.ndarray:
        s = (thr / np.sqrt(2.0)) * (1.0 - 1e-12)
        # cells [i0, i1) lie wholly inside [z - s, z + s]
        i0 = np.ceil((z - s[:, None] - self.lo) / self.h).astype(np.int64)
        i1 = np.floor((z + s[:, None] - self.lo) / self.h).astype(np.int64)
        i0 = np.clip(i0, 0, None)
        i1 = np.minimum(i1, np.array(self.shape))
        empty = np.any(i1 <= i0, axis=1)
        i1 = np.maximum(i1, i0)
        a0, b0 = np.minimum(i0[:, 0], self.shape[0]), np.minimum(i0[:, 1], self.shape[1])
        a1, b1 = i1[:, 0], i1[:, 1]
        sat = self.sat
        cnt = sat[a1, b1] - sat[a0, b1] - sat[a1, b0] + sat[a0, b0]
        return (~empty) & (cnt >= k)


def _probe_pass(space, tree, knn_dist, a, b, ell, ts, k, ratio, diff=None, grid=None):
    r"""The ratio test R_k(z) ≤ ratio · (R_k(a) + R_k(b)) / 2 at every z = a + t (b − a), t ∈ ``ts``.

    ``ell`` = ‖b − a‖ in ``space``; ``diff`` = space[b] − space[a] if already computed.
    Most probes are certified without a tree query by the triangle inequality
    R_k(z) ≤ min(d(z, a) + R_{k-1}(a), d(z, b) + R_{k-1}(b)) (a itself is a sample at
    distance d(z, a), and its k − 1 nearest other samples lie within R_{k-1}(a) of it).
    In the plane a :class:`_GridCounter` certifies most of the rest; only probes where
    both certificates fail are queried. The result is identical to querying every probe
    (tested against a brute-force filter). Returns (ok (E, len(ts)), certified, queried).
    """
    t = np.asarray(ts, dtype=np.float64)[None, :]
    rk, rk1 = knn_dist[:, k], knn_dist[:, k - 1]
    if not rk.flags.c_contiguous:          # gathers from a contiguous column are ~2x faster
        rk, rk1 = np.ascontiguousarray(rk), np.ascontiguousarray(rk1)
    thr = ratio * 0.5 * (rk[a] + rk[b])
    e_ = ell[:, None]
    bound = np.minimum(t * e_ + rk1[a][:, None], (1.0 - t) * e_ + rk1[b][:, None])
    ok = bound <= thr[:, None]
    ei, ti = np.nonzero(~ok)
    n_todo = ei.size
    if n_todo:
        at = a[ei]
        step = diff[ei] if diff is not None else space[b[ei]] - space[at]
        z = space[at] + t[0, ti][:, None] * step
        th = thr[ei]
        if grid is not None:  # second certificate (planar only): summed-area counts
            cert = grid.certify(z, th, k)
            ok[ei[cert], ti[cert]] = True
            keep = ~cert
            ei, ti, z, th = ei[keep], ti[keep], z[keep], th[keep]
        if ei.size:
            rz = tree.query(z, k=k, workers=-1)[0]
            rz = rz if k == 1 else rz[:, k - 1]
            ok[ei, ti] = rz <= th
    return ok, int(ok.size - ei.size), int(ei.size)


def _xy_self_knn(xy_coords: np.ndarray, k: int):
    t_xy = cKDTree(xy_coords)
    return t_xy, self_knn(t_xy, k + 1)[0]


def _chunked_probe_pass(space, tree, knn_dist, a, b, ell, ts, k, ratio, diff, grid,
                        threads=None, min_chunk=50_000):
    """:func:`_probe_pass` over contiguous chunks of the edges in ``threads`` threads;
    identical output (each edge's probes are independent)."""
    threads = FILTER_THREADS if threads is None else threads
    n = a.size
    if threads <= 1 or n < 2 * min_chunk:
        return _probe_pass(space, tree, knn_dist, a, b, ell, ts, k, ratio, diff=diff, grid=grid)
    cuts = np.linspace(0, n, threads + 1).astype(np.int64)
    parts = [slice(int(lo), int(hi)) for lo, hi in zip(cuts[:-1], cuts[1:])]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        outs = list(pool.map(lambda sl: _probe_pass(space, tree, knn_dist, a[sl], b[sl], ell[sl], ts,
                                                    k, ratio, diff=diff[sl], grid=grid), parts))
    return (np.concatenate([o[0] for o in outs]), sum(o[1] for o in outs),
            sum(o[2] for o in outs))


def dual_filter(coords, xy_coords, a, b, knn_dist, *, k, ratio, tree=None, length=None,
                use_grid=True):
    """The dual edge filter of ``lem:filter``: midpoint probe in d_η space, three xy probes.

    Probe z passes iff R_k(z) ≤ ratio · d_end(e), d_end(e) = (R_k(a) + R_k(b)) / 2, where
    R_k(q) is the distance from q to its k-th nearest sample, each test taken in its own
    space: the midpoint probe with R_k in the d_η space (``coords``), the probes at
    t = 0.25, 0.5, 0.75 with R_k in the xy quotient space (``xy_coords`` = the η̃-weighted
    xy coordinates, i.e. d_η restricted to the xy dimensions). An edge survives iff every
    probe passes.

    Departure/choice: for an endpoint (a sample) R_k excludes the sample itself (R_k(a) is
    its k-th nearest *other* sample, the same neighbourhood as the kNN graph); for a probe
    (not a sample) every sample counts. With this convention the d_η midpoint probe of a
    kNN candidate provably passes whenever ratio ≥ 1.5 (R_k(z) ≤ ℓ/2 + min(R_a, R_b) and
    ℓ ≤ max(R_a, R_b)), so at the paper's ratio 2.5 the wall-crossing work is done by the
    xy probes; the midpoint probe is still evaluated and counted.

    Returns (keep mask over candidates, stats dict).
    """
    tree = cKDTree(coords, **KNN_TREE) if tree is None else tree
    # the xy tree and its self-kNN (independent of the midpoint pass) run in a second
    # thread while this one does the midpoint pass and the xy edge vectors
    with ThreadPoolExecutor(max_workers=1) as pool:
        fut = pool.submit(_xy_self_knn, xy_coords, k)
        if length is None:
            length = np.linalg.norm(coords[b] - coords[a], axis=1)
        mid_ok, cert, quer = _probe_pass(coords, tree, knn_dist, a, b, length, (0.5,), k, ratio)
        mid_ok = mid_ok[:, 0]
        diff = xy_coords[b] - xy_coords[a]
        ell = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        tree_xy, dxy = fut.result()
    grid = _GridCounter(xy_coords, np.median(dxy[:, k]) * ratio / 8.0) if use_grid else None
    ok_xy, c_t, q_t = _chunked_probe_pass(xy_coords, tree_xy, dxy, a, b, ell, XY_PROBES, k,
                                          ratio, diff=diff, grid=grid)
    xy_ok = ok_xy.all(axis=1)
    cert += c_t
    quer += q_t
    keep = mid_ok & xy_ok
    stats = dict(candidates=int(a.size), deleted_midpoint=int((~mid_ok).sum()),
                 deleted_xy=int((~xy_ok).sum()), deleted=int((~keep).sum()),
                 probes_certified=cert, probes_queried=quer)
    return keep, stats


def _check_int(name, value, lo, hi=None):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < lo or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name}: must be {rng}, got {value}")


def build_carrier(trajectories: Sequence[np.ndarray], *, xy_dims=(0, 1), k: int = 12,
                  sigma: float = 0.5, ratio: float = 2.5, max_nodes: int = 40000,
                  seed: int = 0, allow_disconnected: bool = False,
                  verbose: bool = False) -> Carrier:
    r"""Build the carrier of Algorithm ``alg:discovery`` lines 1–2.

    1. η from all trajectories (``def:eta``), η̃ = η^σ, d_η(x, y) = ‖diag(η̃)(x − y)‖.
    2. V = uniform subsample of all states to at most ``max_nodes`` (``def:graph``:
       P ≤ 4×10⁴), always keeping every trajectory's terminal state; then states that
       coincide in the d_η quotient (equal η̃ ⊙ x, possible with frozen dimensions) are
       merged into one node — nodes are points of the quotient, so every edge weight is
       > 0 and d_G is a metric (``lem:deta``, ``thm:t1-app`` (a)); a terminal state wins
       the merge.
    3. Candidate edges: kNN in d_η (k neighbours, a node is not its own), symmetrised.
    4. Dual filter (``lem:filter``, see :func:`dual_filter`), ratio 2.5.
    5. V_g = the terminal-state nodes; r and the parent tree by multi-source Dijkstra.

    Parameters
    ----------
    trajectories : sequence of (T_i, D) float arrays, each a successful trajectory
        truncated at first goal arrival (the paper's D⁺).
    xy_dims : the two state dimensions holding the planar position.
    k, sigma, ratio : the paper's k = 12, σ = 1/2, c_ratio = 2.5.
    max_nodes : subsample size bound; seed : seed of the subsample's Generator.
    allow_disconnected : if False (default) a node that cannot reach V_g raises
        ValueError; if True its radial is +inf (T1(a): an extended metric).
    """
    t0 = time.perf_counter()
    trajs = as_trajectories(trajectories)
    D = trajs[0].shape[1]
    try:
        xy_dims = tuple(int(d) for d in xy_dims)
    except (TypeError, ValueError):
        raise ValueError(f"xy_dims: expected two dimension indices, got {xy_dims!r}") from None
    if len(xy_dims) != 2 or xy_dims[0] == xy_dims[1] or min(xy_dims) < 0 or max(xy_dims) >= D:
        raise ValueError(f"xy_dims: need two distinct indices in [0, {D}), got {xy_dims!r}")
    _check_int("k", k, 1)
    _check_int("max_nodes", max_nodes, 2)
    if not (np.isfinite(ratio) and ratio > 0):
        raise ValueError(f"ratio: must be a positive number, got {ratio!r}")

    eta = rectitude(trajs)
    weights = transport_weights(eta, sigma)
    if not np.any(weights[list(xy_dims)] > 0):
        raise ValueError("xy_dims: both xy dimensions are frozen (η = 0); the xy filter has no geometry")

    lengths = np.array([len(a) for a in trajs])
    states = np.concatenate(trajs, axis=0)
    traj_id = np.repeat(np.arange(len(trajs), dtype=np.int64), lengths)
    time_index = np.concatenate([np.arange(n, dtype=np.int64) for n in lengths])
    terminal = np.zeros(states.shape[0], dtype=bool)
    terminal[np.cumsum(lengths) - 1] = True

    # -- uniform subsample, terminals always kept (def:graph)
    n_total = states.shape[0]
    if n_total > max_nodes:
        term_idx = np.flatnonzero(terminal)
        if term_idx.size > max_nodes:
            raise ValueError(f"max_nodes: {max_nodes} is fewer than the {term_idx.size} "
                             "terminal states, which are always kept")
        rest = np.flatnonzero(~terminal)
        rng = np.random.default_rng(seed)
        pick = rng.choice(rest, size=max_nodes - term_idx.size, replace=False)
        sel = np.sort(np.concatenate([term_idx, pick]))
    else:
        sel = np.arange(n_total)

    states, traj_id, time_index, terminal = states[sel], traj_id[sel], time_index[sel], terminal[sel]
    coords = states * weights
    if k >= coords.shape[0]:
        raise ValueError(f"k: must be smaller than the number of nodes ({coords.shape[0]}), got k={k}")
    t1 = time.perf_counter()
    tree = cKDTree(coords, **KNN_TREE)
    a, b, length, knn_dist = knn_candidates(coords, k, tree=tree)
    merged = 0
    if knn_dist.shape[1] > 1 and np.any(knn_dist[:, 1] == 0.0):
        # states that coincide in the d_η quotient (possible with frozen dimensions) are
        # merged into one node, a terminal state winning the merge; rare, so it is
        # detected from the kNN query instead of paying a row-wise unique every time.
        order = np.lexsort((np.arange(coords.shape[0]), ~terminal))
        _, first = np.unique(coords[order], axis=0, return_index=True)
        rows = np.sort(order[first])
        merged = coords.shape[0] - rows.size
        states, traj_id, time_index, terminal = states[rows], traj_id[rows], time_index[rows], terminal[rows]
        coords = coords[rows]
        if k >= coords.shape[0]:
            raise ValueError(f"k: must be smaller than the number of distinct nodes "
                             f"({coords.shape[0]}), got k={k}")
        tree = cKDTree(coords, **KNN_TREE)
        a, b, length, knn_dist = knn_candidates(coords, k, tree=tree)
    P = coords.shape[0]
    t2 = time.perf_counter()
    xy_coords = states[:, list(xy_dims)] * weights[list(xy_dims)]
    keep, fstats = dual_filter(coords, xy_coords, a, b, knn_dist, k=k, ratio=ratio, tree=tree,
                               length=length)
    t3 = time.perf_counter()
    a, b, w = a[keep], b[keep], length[keep]
    graph = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([a, b]), np.concatenate([b, a]))),
                          shape=(P, P)).tocsr()
    goal_nodes = np.flatnonzero(terminal)
    radial, parent = radial_coordinate(graph, goal_nodes, allow_disconnected=allow_disconnected)
    t4 = time.perf_counter()
    seconds = dict(prepare=t1 - t0, knn=t2 - t1, filter=t3 - t2, dijkstra=t4 - t3, total=t4 - t0)
    stats = FilterStats(**fstats, merged_duplicates=int(merged), seconds=seconds)
    if verbose:
        print(f"carrier: P={P} edges={a.size} deleted={stats.deleted}/{stats.candidates} "
              f"knn {seconds['knn']:.2f}s filter {seconds['filter']:.2f}s "
              f"dijkstra {seconds['dijkstra']:.2f}s")
    config = dict(xy_dims=list(xy_dims), k=int(k), sigma=float(sigma), ratio=float(ratio),
                  max_nodes=int(max_nodes), seed=int(seed), n_trajectories=len(trajs),
                  n_states=int(n_total))
    return Carrier(states=states, xy=states[:, list(xy_dims)].copy(), eta=eta, weights=weights,
                   graph=graph, goal_nodes=goal_nodes, radial=radial, parent=parent,
                   traj_id=traj_id, time_index=time_index, knn_radius=knn_dist[:, k].copy(),
                   filter_stats=stats, config=config)
