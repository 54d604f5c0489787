"""Carrier: η, d_η, kNN + dual filter, radial coordinate — each against an independent oracle."""
from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from topogates import build_carrier, d_eta, radial_coordinate, rectitude, transport_weights
from topogates.carrier import XY_PROBES, dual_filter, knn_candidates
from topogates.envs.walled import grid_geodesic, two_rooms


def _walk(rng, n_traj=12, T=30, D=4):
    out = []
    for _ in range(n_traj):
        steps = rng.normal(size=(T, D)) * 0.1 + np.r_[0.2, 0.1, np.zeros(D - 2)]
        out.append(np.cumsum(steps, axis=0))
    return out


# ---------------------------------------------------------------- η and d_η
def test_rectitude_matches_plain_loop():
    rng = np.random.default_rng(0)
    trajs = _walk(rng)
    net = np.zeros(4)
    tv = np.zeros(4)
    for tr in trajs:
        for d in range(4):
            net[d] += abs(tr[-1, d] - tr[0, d])
            tv[d] += sum(abs(tr[t + 1, d] - tr[t, d]) for t in range(len(tr) - 1))
    np.testing.assert_allclose(rectitude(trajs), net / tv, rtol=1e-12)


def test_rectitude_frozen_dimension_is_zero_and_straight_line_is_one():
    line = np.column_stack([np.linspace(0, 1, 10), np.full(10, 3.0)])
    eta = rectitude([line])
    assert eta[0] == pytest.approx(1.0) and eta[1] == 0.0


def test_d_eta_is_weighted_euclidean():
    rng = np.random.default_rng(1)
    x, y, w = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.uniform(0, 1, 3)
    np.testing.assert_allclose(d_eta(x, y, w), np.sqrt((((x - y) * w) ** 2).sum(1)))


def test_transport_weights_sigma():
    assert transport_weights(np.array([0.25]), 0.5)[0] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="sigma"):
        transport_weights(np.array([0.25]), 0.0)


# ---------------------------------------------------------------- radial coordinate
@pytest.fixture(scope="module")
def rooms_carrier():
    dom = two_rooms()
    trajs = dom.trajectories(np.random.default_rng(3), 40)
    return dom, trajs, build_carrier(trajs)


def test_radial_matches_networkx(rooms_carrier):
    _, _, c = rooms_carrier
    u, v, w = c.edges()
    G = nx.Graph()
    G.add_nodes_from(range(c.n_nodes))
    G.add_weighted_edges_from(zip(u.tolist(), v.tolist(), w.tolist()))
    ref = nx.multi_source_dijkstra_path_length(G, set(c.goal_nodes.tolist()))
    ref = np.array([ref[i] for i in range(c.n_nodes)])
    np.testing.assert_allclose(c.radial, ref, rtol=1e-12, atol=1e-12)


def test_parent_pointers_are_a_shortest_path_tree(rooms_carrier):
    _, _, c = rooms_carrier
    goal = np.zeros(c.n_nodes, bool)
    goal[c.goal_nodes] = True
    assert np.all(c.parent[goal] == -1) and np.all(c.radial[goal] == 0)
    u = np.flatnonzero(~goal)
    p = c.parent[u]
    assert np.all(p >= 0)
    w = np.asarray(c.graph[u, p]).ravel()
    assert np.all(w > 0), "parent must be a graph neighbour"
    np.testing.assert_allclose(c.radial[u], c.radial[p] + w, rtol=1e-12)  # certificate
    assert np.all(c.radial[p] < c.radial[u])


def test_terminal_states_are_goal_nodes_and_subsample_keeps_them():
    rng = np.random.default_rng(4)
    trajs = _walk(rng, n_traj=30, T=40)
    c = build_carrier(trajs, max_nodes=300, seed=7)
    assert c.n_nodes == 300
    ends = {(i, len(t) - 1) for i, t in enumerate(trajs)}
    got = {(int(i), int(t)) for i, t in zip(c.traj_id[c.goal_nodes], c.time_index[c.goal_nodes])}
    assert ends == got
    c2 = build_carrier(trajs, max_nodes=300, seed=7)
    assert np.array_equal(c.states, c2.states) and np.array_equal(c.radial, c2.radial)
    c3 = build_carrier(trajs, max_nodes=300, seed=8)
    assert not np.array_equal(c.states, c3.states)


def test_duplicate_states_are_merged_and_weights_positive():
    rng = np.random.default_rng(5)
    trajs = _walk(rng, n_traj=6, T=20)
    trajs.append(trajs[0].copy())          # an exact duplicate trajectory
    c = build_carrier(trajs, k=4)
    assert c.filter_stats.merged_duplicates == 20
    assert np.all(c.graph.data > 0)


def test_allow_disconnected_radial_is_inf():
    import scipy.sparse as sp
    g = sp.csr_matrix(np.array([[0, 1.0, 0], [1.0, 0, 0], [0, 0, 0]]))
    r, p = radial_coordinate(g, [0], allow_disconnected=True)
    assert r[0] == 0 and r[1] == 1 and np.isinf(r[2]) and p[2] == -1
    with pytest.raises(ValueError, match="allow_disconnected"):
        radial_coordinate(g, [0])


# ---------------------------------------------------------------- dual filter
def _brute_filter(coords, xy, a, b, k, ratio):
    """Plain oracle: R_k by sorting all distances, every probe evaluated, no certificates."""
    def rk_samples(space):
        d = np.linalg.norm(space[:, None] - space[None], axis=2)
        return np.sort(d, axis=1)[:, k]            # column 0 is the point itself

    def rk_probe(space, z):
        d = np.linalg.norm(z[:, None] - space[None], axis=2)
        return np.sort(d, axis=1)[:, k - 1]

    keep = np.ones(a.size, bool)
    R = rk_samples(coords)
    z = 0.5 * (coords[a] + coords[b])
    keep &= rk_probe(coords, z) <= ratio * 0.5 * (R[a] + R[b])
    Rx = rk_samples(xy)
    for t in XY_PROBES:
        z = xy[a] + t * (xy[b] - xy[a])
        keep &= rk_probe(xy, z) <= ratio * 0.5 * (Rx[a] + Rx[b])
    return keep


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 8), ratio=st.floats(0.6, 3.0))
def test_filter_equals_brute_force(seed, k, ratio):
    rng = np.random.default_rng(seed)
    coords = rng.normal(size=(60, 4)) * rng.uniform(0.2, 2.0, 4)
    xy = coords[:, :2]
    a, b, length, kd = knn_candidates(coords, k)
    keep, stats = dual_filter(coords, xy, a, b, kd, k=k, ratio=ratio, length=length)
    np.testing.assert_array_equal(keep, _brute_filter(coords, xy, a, b, k, ratio))
    keep2, _ = dual_filter(coords, xy, a, b, kd, k=k, ratio=ratio, length=length, use_grid=False)
    np.testing.assert_array_equal(keep, keep2)
    assert stats["probes_certified"] + stats["probes_queried"] == 4 * a.size


def test_knn_candidates_are_symmetrised_knn():
    rng = np.random.default_rng(8)
    X = rng.normal(size=(40, 3))
    a, b, length, _ = knn_candidates(X, 3)
    d = np.linalg.norm(X[:, None] - X[None], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = np.argsort(d, axis=1)[:, :3]
    ref = {(min(i, j), max(i, j)) for i in range(40) for j in nn[i]}
    assert set(zip(a.tolist(), b.tolist())) == ref
    np.testing.assert_allclose(length, d[a, b])


def test_midpoint_probe_never_deletes_at_ratio_ge_1p5():
    """The d_η midpoint probe provably passes every kNN candidate when ratio >= 1.5
    (documented in dual_filter): R_k(z) <= l/2 + min(R_a, R_b) and l <= max(R_a, R_b)."""
    rng = np.random.default_rng(9)
    X = rng.standard_cauchy(size=(300, 3))
    a, b, length, kd = knn_candidates(X, 5)
    _, st_ = dual_filter(X, X[:, :2], a, b, kd, k=5, ratio=1.5, length=length)
    assert st_["deleted_midpoint"] == 0


def test_walled_domain_no_edge_crosses_a_wall_and_connected(rooms_carrier):
    dom, _, c = rooms_carrier
    u, v, _ = c.edges()
    assert not dom.crosses_wall(c.xy[u], c.xy[v]).any()
    assert np.all(np.isfinite(c.radial))


def test_radial_tracks_free_space_geodesic(rooms_carrier):
    """T2-style sanity: graph radial ∝ free-space geodesic to the goal (xy weight ≈ η̃_x)."""
    dom, _, c = rooms_carrier
    _, _, _, lookup = grid_geodesic(dom, c.xy[c.goal_nodes], h=0.05)
    dm = lookup(c.xy)
    far = dm > 1.0
    corr = np.corrcoef(c.radial[far], dm[far])[0, 1]
    assert corr > 0.95


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad, match", [
    ([], "empty"),
    ([np.zeros((1, 3))], "at least 2 states"),
    ([np.array([[0, 0, np.nan], [1, 1, 1.0]])], "NaN"),
    ([np.zeros((3, 3)), np.zeros((3, 4))], "mismatched dimensions"),
    ([np.zeros(3)], "2-D"),
])
def test_bad_trajectories(bad, match):
    with pytest.raises(ValueError, match=match):
        build_carrier(bad)


def test_bad_arguments():
    rng = np.random.default_rng(10)
    trajs = _walk(rng, n_traj=2, T=4)
    with pytest.raises(ValueError, match="k: must be smaller"):
        build_carrier(trajs, k=8)
    with pytest.raises(ValueError, match="xy_dims"):
        build_carrier(trajs, xy_dims=(0, 7))
    with pytest.raises(ValueError, match="xy_dims"):
        build_carrier(trajs, xy_dims=(1, 1))
    with pytest.raises(ValueError, match="k: expected an integer"):
        build_carrier(trajs, k=2.5)
    with pytest.raises(ValueError, match="ratio"):
        build_carrier(trajs, k=2, ratio=-1)
    with pytest.raises(ValueError, match="max_nodes"):
        build_carrier(trajs, k=2, max_nodes=1)


def test_a_terminal_state_wins_the_quotient_merge():
    """A trajectory ending exactly where another passes: the merged node is a goal node
    (killed mutant C12 of audits/mutation.py survived without this test)."""
    rng = np.random.default_rng(12)
    a = _walk(rng, n_traj=4, T=15)
    b = a[0][:8].copy()                      # ends at a[0][7], a non-terminal state of a[0]
    c = build_carrier(a + [b], k=4)
    assert c.filter_stats.merged_duplicates >= 1
    hit = np.flatnonzero(np.all(np.isclose(c.states, a[0][7]), axis=1))
    assert hit.size == 1 and hit[0] in set(c.goal_nodes.tolist())
    assert c.radial[hit[0]] == 0


def test_knn_radius_is_the_kth_nearest_other_node():
    """Carrier.knn_radius = R_k of each node in d_η (brute force; mutant C16)."""
    rng = np.random.default_rng(13)
    c = build_carrier(_walk(rng, n_traj=5, T=12), k=5)
    X = c.coords
    d = np.sort(np.linalg.norm(X[:, None] - X[None], axis=2), axis=1)[:, 5]
    np.testing.assert_allclose(c.knn_radius, d, rtol=1e-12)


def test_self_knn_equals_the_plain_query_with_duplicates_and_ties():
    from scipy.spatial import cKDTree
    from topogates.carrier import self_knn
    rng = np.random.default_rng(3)
    X = np.round(rng.normal(size=(2000, 3)), 1)          # many exact ties and duplicates
    t = cKDTree(X)
    d, i = t.query(X, k=7)
    d2, i2 = self_knn(t, 7)
    assert np.array_equal(d, d2) and np.array_equal(i, i2)
    with pytest.raises(ValueError, match="tree"):
        knn_candidates(X[:10], 3, tree=t)


def test_threaded_probe_pass_equals_the_serial_one(rooms_carrier):
    """The chunked (threaded) xy probe pass gives the same keep mask and counts."""
    from scipy.spatial import cKDTree
    from topogates.carrier import CELL_FRACTION, _CellBound, _chunked_probe_pass, _probe_pass
    _, _, c = rooms_carrier
    xy = c.xy * c.weights[:2]
    a, b, _, _ = knn_candidates(c.coords, 12)
    tree = cKDTree(xy)
    dxy = tree.query(xy, k=13)[0]
    diff = xy[b] - xy[a]
    ell = np.linalg.norm(diff, axis=1)
    grid = _CellBound(xy, dxy[:, 11], CELL_FRACTION * np.median(dxy[:, 12]))
    ser = _probe_pass(xy, tree, dxy, a, b, ell, XY_PROBES, 12, 2.5, diff=diff, grid=grid)
    par = _chunked_probe_pass(xy, tree, dxy, a, b, ell, XY_PROBES, 12, 2.5, diff, grid,
                              threads=3, min_chunk=1)
    assert np.array_equal(ser[0], par[0]) and ser[1:] == par[1:]


# ---------------------------------------------------------------- fast-path equivalences
def test_leaf_sorted_self_knn_equals_the_plain_query():
    """Distances bit-identical to cKDTree(coords).query on tie-free and tie-heavy data;
    indices identical without ties, and a valid kNN set (brute force) with them."""
    from scipy.spatial import cKDTree
    from topogates.carrier import leaf_sorted_self_knn
    rng = np.random.default_rng(21)
    X = rng.normal(size=(3000, 6)) * rng.uniform(0.1, 2.0, 6)
    tree, d, i = leaf_sorted_self_knn(X, 9)
    d0, i0 = cKDTree(X).query(X, k=9)
    assert np.array_equal(d, d0) and np.array_equal(i, i0)
    assert tree.data.shape == X.shape
    Xt = np.round(rng.normal(size=(1500, 3)), 1)          # many exact ties and duplicates
    _, d, i = leaf_sorted_self_knn(Xt, 7)
    d0, _ = cKDTree(Xt).query(Xt, k=7)
    assert np.array_equal(d, d0)
    bf = np.sqrt(((Xt[:, None, :] - Xt[i]) ** 2).sum(-1))   # the returned neighbours' distances
    np.testing.assert_allclose(bf, d, rtol=0, atol=1e-12)
    assert all(len(set(row)) == 7 for row in i.tolist())


def test_candidate_dedup_fallback_equals_the_packed_keys(monkeypatch):
    """Above ~10^6 nodes the packed (lo, hi, position) keys do not fit in 63 bits and the
    dedup falls back to an argsort: both give the same edges and lengths."""
    import topogates.carrier as C
    rng = np.random.default_rng(22)
    X = rng.normal(size=(2000, 4))
    packed = C.knn_candidates(X, 6)
    monkeypatch.setattr(C, "_KEY_BITS", 10)
    fallback = C.knn_candidates(X, 6)
    for u, v in zip(packed, fallback):
        assert np.array_equal(u, v)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 8), offset=st.sampled_from([0.0, 1e3, -1e6]),
       layout=st.sampled_from(["normal", "clusters", "line", "duplicates"]))
def test_cell_bound_never_certifies_a_false_probe(seed, k, offset, layout):
    """_CellBound: certify(z, thr) ⇒ R_k(z) ≤ thr by brute force (probes on and between
    samples, thresholds straddling the true R_k), on clustered, collinear, duplicated and
    far-from-origin points; and it is not vacuous (certifies most generous thresholds)."""
    from topogates.carrier import CELL_FRACTION, _CellBound
    rng = np.random.default_rng(seed)
    n = 400
    if layout == "normal":
        pts = rng.normal(size=(n, 2))
    elif layout == "clusters":
        pts = rng.normal(size=(n, 2)) * 0.05 + rng.integers(0, 3, size=(n, 1)) * 2.0
    elif layout == "line":
        pts = np.column_stack([rng.uniform(0, 5, n), np.zeros(n)])
    else:
        pts = np.round(rng.normal(size=(n, 2)), 1)
    pts = pts + offset
    D = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    rk_self = np.sort(D, axis=1)                           # column j: j-th nearest, self at 0
    cb = _CellBound(pts, rk_self[:, k - 1], CELL_FRACTION * np.median(rk_self[:, k]))
    a, b = rng.integers(0, n, 2000), rng.integers(0, n, 2000)
    t = rng.uniform(0, 1, 2000)[:, None]
    z = pts[a] + t * (pts[b] - pts[a])
    rz = np.sort(np.sqrt(((z[:, None] - pts[None]) ** 2).sum(-1)), axis=1)[:, k - 1]
    thr = rz * rng.uniform(0.5, 1.5, rz.size)
    cert = cb.certify(z, thr)
    assert not np.any(cert & (rz > thr)), "a probe with R_k(z) > thr was certified"
    cert_cols = cb.certify((np.ascontiguousarray(z[:, 0]), np.ascontiguousarray(z[:, 1])), thr)
    assert np.array_equal(cert, cert_cols)
    rx = rk_self[:, k - 1]                                 # probes at the samples themselves
    generous = cb.certify(pts, 3.0 * rx + 3.0 * np.median(rk_self[:, k]) + 1e-3)
    assert generous.mean() > 0.9


def test_walls_in_one_pass_equal_the_per_wall_loop():
    """``WalledDomain.crosses_wall`` / ``crossing_length`` clip every wall at once (issue 17):
    bit for bit the per-wall Liang-Barsky loop, axis-parallel chords included."""
    from topogates.envs.walled import _clip_interval, segment_crosses, vertical_walls
    rng = np.random.default_rng(0)
    for dom in (two_rooms(), vertical_walls(4.0, 2.0, [(1.0, 0.1, 0.3, 0.4), (2.5, 0.2, 1.2, 0.3)])):
        p = rng.uniform(-0.5, [dom.width + 0.5, dom.height + 0.5], (5000, 2))
        q = rng.uniform(-0.5, [dom.width + 0.5, dom.height + 0.5], (5000, 2))
        q[:200, 0] = p[:200, 0]
        q[200:400, 1] = p[200:400, 1]
        hit, best, L = np.zeros(len(p), bool), np.zeros(len(p)), np.linalg.norm(q - p, axis=1)
        for rect in dom.walls:
            hit |= segment_crosses(p, q, rect)
            t0, t1 = _clip_interval(p, q, rect)
            best = np.maximum(best, np.clip(t1 - t0, 0.0, None) * L)
        assert 0 < hit.mean() < 1
        np.testing.assert_array_equal(dom.crosses_wall(p, q), hit)
        np.testing.assert_array_equal(dom.crossing_length(p, q), best)
        assert dom.crosses_wall(p[0], q[0]).shape == (1,)
