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

Cost (``app:impl``; ``benchmarks/bench_carrier.py``). Every shortcut below is exact: the
carrier is the one a brute-force kNN and a query of every probe would give (tested).

* the d_η self-kNN runs on a tree rebuilt in its own leaf order (:func:`leaf_sorted_self_knn`);
* candidates are deduplicated by one sort of packed int64 keys (:func:`_candidates_from_knn`);
* probes are certified without a query by the triangle inequality, then in the plane by a
  per-cell bound on R_k (:class:`_CellBound`); only the rest are queried;
* the planar index (xy tree, xy R_k, cell bounds) is built in a second thread while the
  d_η kNN query runs.

Input. The public functions refuse bad arguments with a ValueError naming the argument,
before any work (O(P·D), once per call; a valid input is never cast or copied): non-real
dtypes (complex, bool, str, object), a float or bool where an integer is expected (never
truncated), a bool or str where a number is, and coordinates beyond :data:`MAX_EXTENT`,
where squared distances overflow (``tests/test_input_validation.py``).
"""
from __future__ import annotations

import os
import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from topogates.checks import MAX_EXTENT, check_bool, check_coords, check_extent, check_index_array, check_int, check_real, check_real_dtype, is_int
from topogates.metric import as_trajectories, rectitude, transport_weights
from topogates.stages import timed

__all__ = ["Carrier", "FilterStats", "build_carrier", "radial_coordinate", "XY_PROBES",
           "knn_candidates", "dual_filter", "MAX_EXTENT"]

#: probe positions of the xy three-probe wall-crossing filter (lem:filter)
XY_PROBES = (0.25, 0.5, 0.75)
#: threads of the xy probe pass (numpy releases the GIL in its array loops); the result
#: does not depend on it (edges are split into contiguous chunks and concatenated)
FILTER_THREADS = max(1, min(2, os.cpu_count() or 1))
#: implementation version of :func:`build_carrier`, part of the data-cache keys of built
#: carriers: bump it when a change alters any Carrier field, the FilterStats diagnostics
#: included (2: leaf-sorted kNN and the cell-bound certificate; the graph is unchanged,
#: the probe counts are not)
CARRIER_IMPL = 2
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
    probes_certified  probes passed without a tree query (triangle or cell bound)
    probes_queried    probes that needed a kNN query
    merged_duplicates input states merged because they coincide in the d_η quotient
    seconds           wall time per stage (prepare, knn, filter, dijkstra, total); the xy
                      planar index is built during the knn stage, in a second thread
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
        # ValueError, not assert: the checks must survive ``python -O``
        P = self.states.shape[0]
        for name in ("xy", "radial", "parent", "traj_id", "time_index", "knn_radius"):
            if getattr(self, name).shape[0] != P:
                raise ValueError(f"Carrier.{name}: length {getattr(self, name).shape[0]} != P={P}")
        if self.goal_nodes.size == 0:
            raise ValueError("Carrier.goal_nodes: the goal set is empty")
        if self.graph.shape != (P, P):
            raise ValueError(f"Carrier.graph: shape {self.graph.shape} != (P, P) = {(P, P)}")
        if (abs(self.graph - self.graph.T) > 0).nnz != 0:
            raise ValueError("Carrier.graph: not symmetric")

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


def leaf_sorted_self_knn(coords: np.ndarray, k: int) -> tuple[cKDTree, np.ndarray, np.ndarray]:
    """The self-kNN query of ``coords`` (k samples, the point itself included) on a tree
    whose leaves are contiguous in memory.

    cKDTree keeps its data in input order and reaches a leaf's points through an index
    array, so each leaf's points lie scattered over the whole array. We build a first tree
    only for its leaf order ``perm``, rebuild on ``coords[perm]`` (every leaf one
    contiguous block; the tree build is ~5% of the query) and query that tree in its data
    order. On the benchmark data (D = 29) the query takes 0.62 s at 100k nodes against
    0.78 s for the leaf-order query of the unsorted tree and 1.18 s for the plain query,
    and its time grows as P^1.18 instead of P^1.32 (``benchmarks/bench_carrier.py``).

    Returns ``(tree, dist, idx)``: ``tree`` is built on ``coords[perm]`` (use it for
    distance queries only: its indices are positions in the sorted order); ``dist, idx``
    are in the rows and labels of ``coords``. The distances are bit-identical to those of
    ``cKDTree(coords).query(coords, k)`` (same points, same arithmetic). Under exact
    distance ties at the k-th place the kNN set is not unique and the tree's traversal
    picks one (deterministically for given data); a tie-free query returns the same
    indices (tested).
    """
    perm = cKDTree(coords, **KNN_TREE).indices
    tree = cKDTree(coords[perm], **KNN_TREE)
    d, i = tree.query(tree.data, k=k, workers=-1)
    dist, idx = np.empty_like(d), np.empty_like(i)
    dist[perm], idx[perm] = d, perm[i]
    return tree, dist, idx


def knn_candidates(coords: np.ndarray, k: int, *, tree: cKDTree | None = None):
    """Candidate kNN edges in the d_η space (``def:graph``).

    ``E = {(i, j) : j ∈ kNN(i)}`` read as an undirected graph: (i, j) is a candidate
    when j is among i's k nearest neighbours OR i among j's. A node is not its own
    neighbour. Returns ``(a, b, length, knn_dist)`` with a < b and ``knn_dist`` the
    (P, k+1) sorted distances to the k+1 nearest samples *including the node itself*
    (column 0 is 0): ``knn_dist[:, k]`` = R_k(x), the distance to the k-th nearest
    other sample. ``tree``: a cKDTree built on ``coords`` (in their order) to reuse;
    without it the query runs on a leaf-sorted tree (:func:`leaf_sorted_self_knn`).

    Raises ValueError naming the argument for: ``coords`` not a finite real (P, d) array,
    or with a bounding-box diagonal above :data:`MAX_EXTENT` (squared distances would
    overflow); ``k`` not an integer in [1, P).
    """
    coords = check_coords("coords", coords)
    check_int("k", k, 1)
    if k >= coords.shape[0]:
        raise ValueError(f"k: must be smaller than the number of points ({coords.shape[0]}), got k={k}")
    if tree is None:
        _, dist, idx = leaf_sorted_self_knn(coords, k + 1)
    else:
        if tree.data.shape != np.shape(coords):
            raise ValueError(f"tree: built on {tree.data.shape} points, coords are {np.shape(coords)}")
        dist, idx = self_knn(tree, k + 1)
    return _candidates_from_knn(dist, idx, k)


#: bits of the packed dedup keys (int64, sign bit unused); a test lowers it to force the fallback
_KEY_BITS = 63


def _candidates_from_knn(dist: np.ndarray, idx: np.ndarray, k: int):
    """The symmetrised, deduplicated candidate edges of :func:`knn_candidates` from a
    self-kNN query ``(dist, idx)`` with k + 1 columns (column 0 = the node itself)."""
    P = dist.shape[0]
    i = np.repeat(np.arange(P, dtype=np.int64), k)
    j = idx[:, 1:].reshape(-1).astype(np.int64)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    # each undirected pair once; its length is read from the query (no recomputation;
    # both directions of a pair carry the bit-identical distance, so either copy will do)
    n = lo.size
    bp, bn = max(int(P - 1).bit_length(), 1), max(int(n - 1).bit_length(), 1)
    if 2 * bp + bn <= _KEY_BITS:
        # one int64 key per candidate packs (lo, hi, position): a plain sort of the keys
        # (SIMD in numpy >= 2) is ~4x faster than the argsort of the pair keys
        key = (lo << (bp + bn)) | (hi << bn) | np.arange(n, dtype=np.int64)
        key.sort()
        pair = key >> bn
        first = np.empty(n, dtype=bool)
        first[:1] = True
        np.not_equal(pair[1:], pair[:-1], out=first[1:])
        pair = pair[first]
        sel = key[first] & ((1 << bn) - 1)
        a, b = pair >> bp, pair & ((1 << bp) - 1)
    else:                                   # > ~10^6 nodes: the keys do not fit in 63 bits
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


class _CellBound:
    r"""Exact upper bounds on R_k(z) over the cells of a uniform grid in the plane.

    For a sample x and any point z, R_k(z) ≤ ‖z − x‖ + R_{k−1}(x): x and its k − 1
    nearest other samples lie within that distance of z (a probe is not a sample, so
    every sample counts). With z in cell c and x in the cell c' offset by (di, dj) cells
    of side g, ‖z − x‖ ≤ g √((|di| + 1)² + (|dj| + 1)²), so

    .. math:: U(c) = \min_{|di|, |dj| \le \text{reach}} \Bigl[ g\sqrt{(|di|+1)^2 + (|dj|+1)^2}
              + \min_{x \in c + (di, dj)} R_{k-1}(x) \Bigr] \;\ge\; R_k(z) \quad \forall z \in c .

    A probe z is certified (R_k(z) ≤ thr) when U(cell(z)) · (1 + 1e-9) + 1e-9 g
    + 1e-12 max|coordinate| ≤ thr. The slack covers rounding: a point within O(ulp) of a
    cell border may be assigned to the neighbouring cell, and the kNN distances carry
    rounding of order 1e-16 relative; so a certificate is never wrong, and a failure
    proves nothing (the probe is then queried). The filter's result is therefore that of
    querying every probe (tested against a brute-force filter and by a property test).

    The cell side ``g_hint`` is :data:`CELL_FRACTION` (0.35) × the median R_k, with reach
    2: at 100k nodes of the benchmark data this certifies 96% of the probes the triangle
    bound leaves open. The side is enlarged if the grid would exceed ``max_cells`` cells.
    Building the table costs O(P + cells), with no query.
    """

    def __init__(self, pts: np.ndarray, rk1: np.ndarray, g_hint: float, reach: int = 2,
                 max_cells: int = 4_000_000):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = hi - lo
        g = max(float(g_hint), float(np.sqrt(span[0] * span[1] / max_cells)),
                float(span.max()) / max_cells, 1e-300)
        n = np.floor(span / g).astype(np.int64) + 1
        self.lo, self.g, self.n = lo, g, n
        ij = np.minimum(np.floor((pts - lo) / g).astype(np.int64), n - 1)
        r = reach
        u0 = np.full((n[0] + 2 * r, n[1] + 2 * r), np.inf)
        np.minimum.at(u0, (ij[:, 0] + r, ij[:, 1] + r), rk1)
        # the min over the 4 cells at offsets (±p, ±q) first, then + w(p, q): the same
        # values as adding w to each cell (rounding is monotone), in 26 passes instead of 50
        rows = [u0[:, r:r + n[1]]] + [np.minimum(u0[:, r - q:r - q + n[1]], u0[:, r + q:r + q + n[1]])
                                      for q in range(1, r + 1)]
        u = np.full((n[0], n[1]), np.inf)
        for pp in range(r + 1):
            for q in range(r + 1):
                m = rows[q]
                blk = (m[r:r + n[0]] if pp == 0
                       else np.minimum(m[r - pp:r - pp + n[0]], m[r + pp:r + pp + n[0]]))
                np.minimum(u, blk + g * np.hypot(pp + 1, q + 1), out=u)
        # slack: cell assignment can be off by O(ulp(|coordinate|)), distances by 1e-16 rel.
        scale = float(np.max(np.abs(np.concatenate([lo, hi]))))
        self.bound = (u * (1.0 + 1e-9) + (1e-9 * g + 1e-12 * scale)).ravel()

    def certify(self, z, thr: np.ndarray) -> np.ndarray:
        """Mask of the probes z ((n, 2) array or (x, y) columns) with R_k(z) ≤ thr proven."""
        (x0, y0), (n0, n1), g = self.lo.tolist(), self.n.tolist(), self.g
        zx, zy = (z[:, 0], z[:, 1]) if isinstance(z, np.ndarray) else z
        i = np.floor((zx - x0) / g).astype(np.int64)
        j = np.floor((zy - y0) / g).astype(np.int64)
        np.clip(i, 0, n0 - 1, out=i)
        np.clip(j, 0, n1 - 1, out=j)
        i *= n1
        i += j
        return self.bound[i] <= thr


#: cell side of the planar certificate (:class:`_CellBound`) in units of the median R_k
CELL_FRACTION = 0.35


def _probe_pass(space, tree, knn_dist, a, b, ell, ts, k, ratio, diff=None, grid=None):
    r"""The ratio test R_k(z) ≤ ratio · (R_k(a) + R_k(b)) / 2 at every z = a + t (b − a), t ∈ ``ts``.

    ``space``: the (P, d) sample coordinates, or a tuple of d contiguous coordinate
    columns (1-D gathers are ~5x faster than row gathers; the planar pass uses them);
    ``ell`` = ‖b − a‖ in ``space``; ``diff`` = space[b] − space[a] (an (E, d) array, or a
    tuple of columns like ``space``) if already computed.
    Most probes are certified without a tree query by the triangle inequality
    R_k(z) ≤ min(d(z, a) + R_{k-1}(a), d(z, b) + R_{k-1}(b)) (a itself is a sample at
    distance d(z, a), and its k − 1 nearest other samples lie within R_{k-1}(a) of it).
    In the plane a :class:`_CellBound` certifies most of the rest; only probes where
    both certificates fail are queried. The result is identical to querying every probe
    (tested against a brute-force filter). Returns (ok (E, len(ts)), certified, queried).
    """
    rk, rk1 = knn_dist[:, k], knn_dist[:, k - 1]
    if not rk.flags.c_contiguous:          # gathers from a contiguous column are ~2x faster
        rk, rk1 = np.ascontiguousarray(rk), np.ascontiguousarray(rk1)
    thr = ratio * 0.5 * (rk[a] + rk[b])
    ra1, rb1 = rk1[a], rk1[b]
    ok = np.empty((a.size, len(ts)), dtype=bool)
    queried = 0
    # one probe position at a time: 1-D contiguous passes are 3-5x faster than the same
    # arithmetic broadcast over an (E, 3) array
    for col, t in enumerate(np.asarray(ts, dtype=np.float64).tolist()):
        okj = np.minimum(t * ell + ra1, (1.0 - t) * ell + rb1) <= thr
        todo = np.flatnonzero(~okj)
        if todo.size:
            at = a[todo]
            if isinstance(space, tuple):   # columns
                z = tuple(c[at] + t * (diff[d][todo] if diff is not None else c[b[todo]] - c[at])
                          for d, c in enumerate(space))
            else:
                step = diff[todo] if diff is not None else space[b[todo]] - space[at]
                z = space[at] + t * step
            th = thr[todo]
            if grid is not None:  # second certificate (planar only): per-cell R_k bounds
                cert = grid.certify(z, th)
                okj[todo[cert]] = True
                keep = ~cert
                todo, th = todo[keep], th[keep]
                z = tuple(c[keep] for c in z) if isinstance(z, tuple) else z[keep]
            if todo.size:
                rz = tree.query(np.column_stack(z) if isinstance(z, tuple) else z, k=k, workers=-1)[0]
                rz = rz if k == 1 else rz[:, k - 1]
                okj[todo] = rz <= th
        ok[:, col] = okj
        queried += int(todo.size)
    return ok, int(ok.size - queried), queried


def _planar_index(xy_coords: np.ndarray, k: int, use_grid: bool = True):
    """What the xy probes need of the plane: its cKDTree, each sample's distances to its
    k + 1 nearest samples (itself included) and the :class:`_CellBound` certificate."""
    t_xy = cKDTree(xy_coords)
    dxy = self_knn(t_xy, k + 1)[0]
    cells = (_CellBound(xy_coords, dxy[:, k - 1], CELL_FRACTION * np.median(dxy[:, k]))
             if use_grid and xy_coords.shape[1] == 2 else None)
    return t_xy, dxy, cells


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
        outs = list(pool.map(lambda sl: _probe_pass(
            space, tree, knn_dist, a[sl], b[sl], ell[sl], ts, k, ratio, grid=grid,
            diff=tuple(c[sl] for c in diff) if isinstance(diff, tuple) else diff[sl]), parts))
    return (np.concatenate([o[0] for o in outs]), sum(o[1] for o in outs),
            sum(o[2] for o in outs))


def dual_filter(coords, xy_coords, a, b, knn_dist, *, k, ratio, tree=None, length=None,
                use_grid=True, planar=None):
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

    ``tree``: a cKDTree of ``coords`` (for distance queries; any point order);
    ``planar``: ``_planar_index(xy_coords, k, use_grid)`` or a Future of it, if the caller
    built it already (:func:`build_carrier` does, concurrently with the kNN query).

    Returns (keep mask over candidates, stats dict).

    Raises ValueError naming the argument for: ``coords`` / ``xy_coords`` not finite real
    (P, ·) arrays with the same P, or with a bounding-box diagonal above
    :data:`MAX_EXTENT`; ``a`` / ``b`` not equal-length integer arrays of node indices;
    ``knn_dist`` not (P, > k); ``k`` not an integer in [1, P); ``ratio`` not a positive
    finite real number (a bool or a string is refused); ``length`` not of a's length.
    """
    coords = check_coords("coords", coords)
    P = coords.shape[0]
    xy_coords = check_coords("xy_coords", xy_coords)
    if xy_coords.shape[0] != P:
        raise ValueError(f"xy_coords: {xy_coords.shape[0]} rows, coords has {P}")
    check_int("k", k, 1)
    if k >= P:
        raise ValueError(f"k: must be smaller than the number of points ({P}), got k={k}")
    check_real("ratio", ratio, positive=True)
    a, b = check_index_array("a", a, P), check_index_array("b", b, P)
    if a.shape != b.shape:
        raise ValueError(f"a, b: shapes {a.shape} and {b.shape} differ")
    if np.ndim(knn_dist) != 2 or np.shape(knn_dist)[0] != P or np.shape(knn_dist)[1] <= k:
        raise ValueError(f"knn_dist: expected shape (P, > k) = ({P}, > {k}), got {np.shape(knn_dist)}")
    if length is not None and np.shape(length) != a.shape:
        raise ValueError(f"length: shape {np.shape(length)} != a's shape {a.shape}")
    tree = cKDTree(coords, **KNN_TREE) if tree is None else tree
    with ThreadPoolExecutor(max_workers=1) as pool:
        if planar is None:
            # the planar index (independent of the midpoint pass) is built in a second
            # thread while this one does the midpoint pass and the xy edge vectors
            planar = pool.submit(_planar_index, xy_coords, k, use_grid)
        if length is None:
            length = np.linalg.norm(coords[b] - coords[a], axis=1)
        mid_ok, cert, quer = _probe_pass(coords, tree, knn_dist, a, b, length, (0.5,), k, ratio)
        mid_ok = mid_ok[:, 0]
        # the planar pass works on coordinate columns (1-D gathers are ~5x faster)
        cols = tuple(np.ascontiguousarray(xy_coords[:, d]) for d in range(xy_coords.shape[1]))
        diff = tuple(c[b] - c[a] for c in cols)
        ell = np.sqrt(sum(dc * dc for dc in diff))
        tree_xy, dxy, grid = planar.result() if isinstance(planar, Future) else planar
    ok_xy, c_t, q_t = _chunked_probe_pass(cols, tree_xy, dxy, a, b, ell, XY_PROBES, k,
                                          ratio, diff=diff, grid=grid)
    xy_ok = ok_xy.all(axis=1)
    cert += c_t
    quer += q_t
    keep = mid_ok & xy_ok
    stats = dict(candidates=int(a.size), deleted_midpoint=int((~mid_ok).sum()),
                 deleted_xy=int((~xy_ok).sum()), deleted=int((~keep).sum()),
                 probes_certified=cert, probes_queried=quer)
    return keep, stats


# ---------------------------------------------------------------- input validation
# Precise errors at the boundary: every check names the argument. They are O(P·D) at
# most, once per call, and never alter a valid input (no cast, no copy).

def _real_trajectories(trajectories, name="trajectories"):
    """:func:`~topogates.checks.check_real_dtype` on each trajectory before ``as_trajectories`` casts it to
    float64. Returns ``trajectories`` (an iterator is materialised as a list)."""
    if trajectories is None:
        return trajectories
    if isinstance(trajectories, np.ndarray):
        check_real_dtype(name, trajectories.dtype)
        return trajectories
    if not hasattr(trajectories, "__len__"):
        trajectories = list(trajectories)
    for i, tr in enumerate(trajectories):
        if isinstance(tr, np.ndarray):
            dtype = tr.dtype
        else:
            try:
                dtype = np.asarray(tr).dtype
            except (TypeError, ValueError):     # ragged: as_trajectories reports it
                continue
        check_real_dtype(f"{name}[{i}]", dtype)
    return trajectories


@timed("carriers")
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
    verbose : print the sizes and stage times.

    Raises
    ------
    ValueError
        naming the argument, for: trajectories that ``as_trajectories`` refuses, or of a
        complex, boolean, string or object dtype, or whose states have a bounding-box
        diagonal above :data:`MAX_EXTENT` ≈ 6.7e153 (= √(float64 max)/2: beyond it the
        squared distances of the kNN and the filter overflow), or with two distinct
        states at a d_η distance that underflows to 0 (below ≈ 2e-162); ``xy_dims`` not
        two distinct integer indices in [0, D) (bool and float refused, not truncated);
        ``k``, ``max_nodes``, ``seed`` not integers (bool refused) with k ≥ 1, k < P,
        max_nodes ≥ 2, seed ≥ 0; ``sigma``, ``ratio`` not finite real numbers (bool and
        str refused) with σ ∈ (0, 1], ratio > 0; ``allow_disconnected``, ``verbose`` not
        bool.
    """
    t0 = time.perf_counter()
    trajs = as_trajectories(_real_trajectories(trajectories))
    D = trajs[0].shape[1]
    if isinstance(xy_dims, (str, bytes)) or not np.iterable(xy_dims):
        raise ValueError(f"xy_dims: expected two dimension indices, got {xy_dims!r}")
    xy_dims = tuple(xy_dims)
    if not all(is_int(d) for d in xy_dims):
        raise ValueError(f"xy_dims: expected integer dimension indices (not bool or float), "
                         f"got {xy_dims!r}")
    xy_dims = tuple(int(d) for d in xy_dims)
    if len(xy_dims) != 2 or xy_dims[0] == xy_dims[1] or min(xy_dims) < 0 or max(xy_dims) >= D:
        raise ValueError(f"xy_dims: need two distinct indices in [0, {D}), got {xy_dims!r}")
    check_int("k", k, 1)
    check_int("max_nodes", max_nodes, 2)
    check_int("seed", seed, 0)
    check_real("sigma", sigma)             # its range (0, 1] is checked by transport_weights
    check_real("ratio", ratio, positive=True)
    check_bool("allow_disconnected", allow_disconnected)
    check_bool("verbose", verbose)

    states = np.concatenate(trajs, axis=0)
    check_extent("trajectories", states)   # before η: its sums must not overflow either
    eta = rectitude(trajs)
    weights = transport_weights(eta, sigma)
    if not np.any(weights[list(xy_dims)] > 0):
        raise ValueError("xy_dims: both xy dimensions are frozen (η = 0); the xy filter has no geometry")

    lengths = np.array([len(a) for a in trajs])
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
    xy_cols, xy_w = list(xy_dims), weights[list(xy_dims)]
    xy_coords = states[:, xy_cols] * xy_w
    with ThreadPoolExecutor(max_workers=1) as pool:
        # the planar index of the xy probes does not need the d_η kNN: a second thread
        # builds it while this one (and cKDTree's workers) answer the kNN query
        planar = pool.submit(_planar_index, xy_coords, k)
        tree, knn_dist, knn_idx = leaf_sorted_self_knn(coords, k + 1)
        merged = 0
        if knn_dist.shape[1] > 1 and np.any(knn_dist[:, 1] == 0.0):
            # states that coincide in the d_η quotient (possible with frozen dimensions)
            # are merged into one node, a terminal state winning the merge; rare, so it is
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
            tree, knn_dist, knn_idx = leaf_sorted_self_knn(coords, k + 1)
            if np.any(knn_dist[:, 1] == 0.0):
                # the rows are distinct now: a zero distance is a squared distance that
                # underflowed, and would make a zero-weight edge (d_G no longer a metric)
                raise ValueError("trajectories: two distinct states lie at a d_η distance that "
                                 "rounds to 0 (below ≈ 2e-162: the squared distance underflows); "
                                 "rescale the data")
            xy_coords = states[:, xy_cols] * xy_w
            planar = None                   # rebuilt by dual_filter for the merged nodes
        a, b, length, knn_dist = _candidates_from_knn(knn_dist, knn_idx, k)
        P = coords.shape[0]
        t2 = time.perf_counter()
        keep, fstats = dual_filter(coords, xy_coords, a, b, knn_dist, k=k, ratio=ratio,
                                   tree=tree, length=length, planar=planar)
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
