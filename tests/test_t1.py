"""Every T1 check is shown to FAIL on a deliberately wrong implementation (STYLE.md §8)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

import theorems
from topogates.carrier import radial_coordinate

pytestmark = pytest.mark.ctx(registries="tmp", max_examples=60)

CLAIMS = theorems.load_claims()


# ---------------------------------------------------------------- broken implementations
def signed_rectitude(trajs):
    """Net displacement without the absolute value: can be negative."""
    num = sum(t[-1] - t[0] for t in trajs)
    den = sum(np.abs(np.diff(t, axis=0)).sum(0) for t in trajs)
    return np.where(den > 0, num / np.where(den > 0, den, 1), 0.0)


def weights_sigma_one(eta, sigma=1.0):
    return np.asarray(eta, float) ** sigma


def squared_d_eta(x, y, w):
    d = (np.asarray(x) - np.asarray(y)) * w
    return (d * d).sum(-1)          # no square root: the triangle inequality breaks


def unweighted_d_eta(x, y, w):
    return np.linalg.norm(np.asarray(x) - np.asarray(y), axis=-1)


def directed_knn_graph(trajs, k):
    """kNN relation kept directed (no symmetrisation): d_G is not symmetric."""
    X = np.concatenate(trajs)
    d, idx = cKDTree(X).query(X, k=k + 1)
    rows = np.repeat(np.arange(len(X)), k)
    g = sp.csr_matrix((d[:, 1:].ravel() + 1e-12, (rows, idx[:, 1:].ravel())), shape=(len(X),) * 2)
    goals = np.cumsum([len(t) for t in trajs]) - 1
    return g, goals


def hop_count_radial(graph, goal_nodes, allow_disconnected=False):
    """Unweighted BFS depth × the largest edge weight: violates the edge Lipschitz form."""
    hops = dijkstra(graph.astype(bool).astype(float), indices=goal_nodes, min_only=True)
    _, parent = radial_coordinate(graph, goal_nodes, allow_disconnected=True)
    return hops * graph.data.max(), parent


def shuffled_parent_radial(graph, goal_nodes, allow_disconnected=False):
    """Correct r, but every parent pointer replaced by the first graph neighbour."""
    r, parent = radial_coordinate(graph, goal_nodes, allow_disconnected=True)
    g = sp.csr_matrix(graph)
    bad = parent.copy()
    for u in range(g.shape[0]):
        if parent[u] >= 0:
            bad[u] = g.indices[g.indptr[u]]
    return r, bad


def single_source_radial(graph, goal_nodes, allow_disconnected=False):
    """Distance to the first goal node only (other goal nodes get r > 0)."""
    return radial_coordinate(graph, np.asarray(goal_nodes)[:1], allow_disconnected=True)


def squared_potential(z):
    return (z * z).sum(-1)


def squared_isometry_loss(psi_x, radial, u, v, w, lam=1.0):
    import torch
    lr = torch.mean((torch.linalg.vector_norm(psi_x, dim=-1) - radial) ** 2)
    li = torch.mean((((psi_x[u] - psi_x[v]) ** 2).sum(-1) - w) ** 2)
    return lr + li, lr, li


# ---------------------------------------------------------------- the negative tests
@pytest.mark.claim("T1.eta.range", expect="FAIL")
def test_eta_range_fails_on_signed_rectitude(ctx, must_fail):
    must_fail("T1.eta.range", ctx, rectitude=signed_rectitude)


@pytest.mark.claim("T1.eta.range", expect="FAIL")
def test_eta_range_fails_on_sigma_one(ctx, must_fail):
    must_fail("T1.eta.range", ctx, transport_weights=weights_sigma_one)


@pytest.mark.claim("T1.deta.metric", expect="FAIL")
def test_deta_metric_fails_without_sqrt(ctx, must_fail):
    must_fail("T1.deta.metric", ctx, d_eta=squared_d_eta)


@pytest.mark.claim("T1.deta.bilipschitz", expect="FAIL")
def test_deta_bilipschitz_fails_without_weights(ctx, must_fail):
    must_fail("T1.deta.bilipschitz", ctx, d_eta=unweighted_d_eta)


@pytest.mark.claim("T1.a.metric", expect="FAIL")
def test_t1a_fails_on_directed_graph(ctx, must_fail):
    must_fail("T1.a.metric", ctx, build_graph=directed_knn_graph)


@pytest.mark.claim("T1.b.lipschitz", expect="FAIL")
def test_t1b_fails_on_hop_count_radial(ctx, must_fail):
    must_fail("T1.b.lipschitz", ctx, radial=hop_count_radial)


@pytest.mark.claim("T1.c.characteristic", expect="FAIL")
def test_t1c_fails_on_shuffled_parents(ctx, must_fail):
    must_fail("T1.c.characteristic", ctx, radial=shuffled_parent_radial)


@pytest.mark.claim("T1.cor.unique_min", expect="FAIL")
def test_unique_min_fails_on_single_source(ctx, must_fail):
    must_fail("T1.cor.unique_min", ctx, radial=single_source_radial)


@pytest.mark.claim("T1.lem.latent_eikonal", expect="FAIL")
def test_latent_eikonal_fails_on_squared_norm(ctx, must_fail):
    pytest.importorskip("torch")
    must_fail("T1.lem.latent_eikonal", ctx, potential=squared_potential)


@pytest.mark.claim("T1.cor.compat", expect="FAIL")
def test_compat_fails_on_squared_isometry(ctx, must_fail):
    pytest.importorskip("torch")
    must_fail("T1.cor.compat", ctx, loss=squared_isometry_loss)


def test_d_eta_no_underflow_counterexample():
    """The counterexample T1.deta.metric found (subnormal weights): d_η must stay > 0."""
    from topogates.metric import d_eta
    assert d_eta(np.array([0.0]), np.array([1.0]), np.array([7.48e-291])) > 0


@pytest.mark.claim("T1.cor.compat", expect="FAIL")
def test_compat_fails_when_the_radial_term_ignores_the_labels(ctx, must_fail):
    """The converse of cor:compat (issue #14): labels off the spheres must make the radial
    term positive; a radial term that never looks at the labels (it measures ‖z‖ against
    ‖z‖) must FAIL."""
    import torch
    from topogates.embedding import rectification_loss

    def blind(Z, r, u, v, w):
        tot, lr, li = rectification_loss(Z, torch.linalg.norm(Z, dim=1), u, v, w)
        return tot, lr, li
    must_fail("T1.cor.compat", ctx, loss=blind)
