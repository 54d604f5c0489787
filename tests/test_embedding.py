"""Unit tests of topogates.embedding with independent oracles (STYLE.md §5, §9).

Tiny nets and carriers only (hidden widths ≤ 16, ≤ 300 steps, ~1.5k nodes); torch runs
with its default thread count here, training itself pins ``num_threads = 1``.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from theorems.store import checkpoint_cache  # noqa: E402
from topogates import build_carrier, discover_gates  # noqa: E402
from topogates.embedding import (EmbeddingConfig, build_mlp, carrier_hash,  # noqa: E402
                                 effective_space, embed, jacobian_bound, jacobians,
                                 train_embedding)
from topogates.envs.walled import two_rooms  # noqa: E402
from topogates.spectral import activity_spectrum, m_eff_estimates  # noqa: E402

TINY = EmbeddingConfig(hidden=(16, 16), max_steps=300, eval_every=20, patience=4, lr=1e-2)


@pytest.fixture(scope="module")
def carrier():
    trajs = two_rooms().trajectories(np.random.default_rng(3), 24)
    return build_carrier(trajs, k=12)


@pytest.fixture(scope="module")
def trained(carrier, tmp_path_factory):
    d = tmp_path_factory.mktemp("embcache")
    return train_embedding(carrier, TINY, cache=checkpoint_cache(d)), d


# ------------------------------------------------------------------ Jacobians
def _net(D=3, m=5, seed=0):
    return build_mlp(D, dataclasses.replace(TINY, m=m, seed=seed), in_weights=np.linspace(0.5, 1.5, D),
                     in_center=np.zeros(D), in_scale=1.7)


def test_jacobians_match_autograd_loop_and_finite_differences():
    net = _net()
    X = np.random.default_rng(0).normal(size=(7, 3))
    J = jacobians(net, X)
    f64 = net.double()
    for i, x in enumerate(X):       # oracle 1: torch.autograd.functional.jacobian, one point at a time
        ref = torch.autograd.functional.jacobian(lambda t: f64(t[None])[0], torch.tensor(x)).numpy()
        np.testing.assert_allclose(J[i], ref, rtol=1e-12, atol=1e-12)
        h = 1e-6                    # oracle 2: central differences (piecewise linear: exact off kinks)
        fd = np.stack([(embed(f64, (x + h * e)[None]) - embed(f64, (x - h * e)[None]))[0] / (2 * h)
                       for e in np.eye(3)], axis=1)
        np.testing.assert_allclose(J[i], fd, rtol=1e-5, atol=1e-7)


def test_jacobians_bad_input():
    with pytest.raises(ValueError, match="states"):
        jacobians(_net(), np.zeros(3))


def test_jacobian_bound_is_product_of_op_norms():
    net = _net()
    Ws = net.weight_matrices()
    assert jacobian_bound(net) == pytest.approx(np.prod([np.linalg.svd(W, compute_uv=False)[0] for W in Ws]))
    X = np.random.default_rng(5).normal(size=(50, 3)) * 3
    assert np.linalg.norm(jacobians(net, X), ord=2, axis=(1, 2)).max() <= jacobian_bound(net) * (1 + 1e-12)
    with pytest.raises(ValueError, match="model_or_weights"):
        jacobian_bound([])


# ------------------------------------------------------------------ training
def test_training_fits_and_reports(carrier, trained):
    emb, _ = trained
    rep = emb.report
    assert rep.val["radial"] < 0.05 * np.var(carrier.radial)
    assert rep.history[0][2] > rep.val["total"]                   # validation loss went down
    assert rep.n_train_nodes + rep.n_val_nodes == carrier.n_nodes
    assert rep.best_step <= rep.steps <= TINY.max_steps
    json.dumps(rep.to_json())                                     # JSON-able


def test_training_is_deterministic_and_leaves_global_state(carrier):
    before = torch.random.get_rng_state().clone()
    det, threads = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    cfg = dataclasses.replace(TINY, max_steps=60)
    a = train_embedding(carrier, cfg)
    b = train_embedding(carrier, cfg)
    for (ka, va), (kb, vb) in zip(a.model.state_dict().items(), b.model.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)
    assert torch.equal(torch.random.get_rng_state(), before)
    assert torch.are_deterministic_algorithms_enabled() == det and torch.get_num_threads() == threads
    c = train_embedding(carrier, dataclasses.replace(cfg, seed=1))
    assert not torch.equal(a.model.layers[0].weight, c.model.layers[0].weight)


def test_checkpoint_cache_hit_and_mismatch(carrier, trained):
    emb, d = trained
    hit = train_embedding(carrier, TINY, cache=checkpoint_cache(d))
    assert hit.report.from_cache and hit.report.key == emb.report.key
    np.testing.assert_array_equal(embed(hit.model, carrier.states[:50]), embed(emb.model, carrier.states[:50]))
    # a file under the right name whose content belongs to another carrier is retrained
    path = d / "embedding" / f"{emb.report.key}.pt"
    blob = torch.load(path, weights_only=True)
    meta = json.loads(blob["meta_json"])
    meta["carrier_hash"] = "0" * 64
    blob["meta_json"] = json.dumps(meta)
    torch.save(blob, path)
    logs = []
    again = train_embedding(carrier, TINY, cache=checkpoint_cache(d), log=logs.append)
    assert not again.report.from_cache and any("mismatch" in s for s in logs)


def test_checkpoint_cache_is_a_protocol(carrier, trained):
    """Any object with get(key) -> bytes | None and put(key, bytes) serves as the cache: a
    dict-backed one holding the store's bytes hits; an empty one is filled on a miss."""
    emb, d = trained

    class Mem(dict):
        def put(self, key, data):
            self[key] = data

    key = emb.report.key
    mem = Mem({key: checkpoint_cache(d).get(key)})
    assert train_embedding(carrier, TINY, cache=mem).report.from_cache
    garbled = Mem({key: b"not a checkpoint"})
    logs = []
    cfg = dataclasses.replace(TINY, max_steps=20)
    out = train_embedding(carrier, cfg, cache=garbled, key=key, log=logs.append)
    assert not out.report.from_cache and any("unreadable" in s for s in logs)
    assert garbled[key] != b"not a checkpoint"          # retrained and put back


def test_carrier_hash_changes_with_content(carrier):
    h = carrier_hash(carrier)
    other = dataclasses.replace(carrier, radial=carrier.radial * 1.0000001)
    assert carrier_hash(other) != h and carrier_hash(carrier) == h


def test_split_is_by_trajectory(carrier):
    from topogates.embedding import _split
    tr, va, n_val = _split(carrier, TINY)
    assert not set(carrier.traj_id[tr]) & set(carrier.traj_id[va])
    assert n_val == len(set(carrier.traj_id[va])) >= 1


def test_training_rejects_bad_input(carrier):
    with pytest.raises(ValueError, match="radial"):
        train_embedding(dataclasses.replace(carrier, radial=np.r_[np.inf, carrier.radial[1:]]), TINY)
    with pytest.raises(ValueError, match="config"):
        train_embedding(carrier, {"m": 16})
    with pytest.raises(ValueError, match="key"):
        train_embedding(carrier, TINY, cache=checkpoint_cache("/tmp"), key="../x")
    with pytest.raises(ValueError, match="activation"):
        EmbeddingConfig(activation="gelu")
    with pytest.raises(ValueError, match="negative_slope"):
        EmbeddingConfig(activation="leaky_relu", negative_slope=2.0)
    with pytest.raises(ValueError, match="max_steps"):
        EmbeddingConfig(max_steps=0)


def test_single_trajectory_cannot_be_split():
    trajs = two_rooms().trajectories(np.random.default_rng(0), 1)
    c = build_carrier(trajs, k=4)
    with pytest.raises(ValueError, match="2 trajectories"):
        train_embedding(c, TINY)


# ------------------------------------------------------------------ shells in the effective subspace
def test_effective_space_projects_on_top_eigenvectors(carrier, trained):
    emb, _ = trained
    J = jacobians(emb.model, carrier.states)
    sp = activity_spectrum(J)
    Z = effective_space(emb.model, carrier, m_eff=2, J=J)
    np.testing.assert_allclose(Z, embed(emb.model, carrier.states) @ sp.eigenvectors[:, :2], atol=1e-10)
    k = m_eff_estimates(sp.eigenvalues, n_samples=sp.P)["bulk"]["m_eff"]
    assert effective_space(emb.model, carrier, J=J).shape == (carrier.n_nodes, max(k, 1))
    with pytest.raises(ValueError, match="m_eff"):
        effective_space(emb.model, carrier, m_eff=17, J=J)
    with pytest.raises(ValueError, match="estimator"):
        effective_space(emb.model, carrier, estimator="mp")


def test_effective_space_plugs_into_discover_gates(carrier, trained):
    emb, _ = trained
    Z = effective_space(emb.model, carrier, m_eff=2)
    out = discover_gates(carrier, space=Z, bins=24)
    assert out.profile.shape == (24,) and out.config["space"] == "custom"


def test_rectification_loss_default_lambda_is_one():
    """def:embedding: radial + isometry terms in equal weight, λ = 1 (mutant E03)."""
    import torch
    from topogates.embedding import rectification_loss
    g = torch.Generator().manual_seed(0)
    psi = torch.randn(6, 3, generator=g, dtype=torch.float64)
    r = torch.rand(6, generator=g, dtype=torch.float64)
    u, v = torch.tensor([0, 1, 2]), torch.tensor([3, 4, 5])
    w = torch.rand(3, generator=g, dtype=torch.float64)
    total, lr, li = rectification_loss(psi, r, u, v, w)
    assert torch.isclose(total, lr + li) and li > 0 and lr > 0
