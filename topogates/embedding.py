r"""The rectification embedding ψθ: ℝ^D → ℝ^m, its training and its Jacobians (torch, CPU).

Paper: ``def:embedding`` (eq. ``eq:loss-app``), ``lem:latent``, ``cor:compat``,
``def:jac`` (J_ψ = Dψθ(s)), ``lem:jac-bound``, ``app:impl`` ("MVEE on rank-deficient
shells": shells are measured in the m_eff effective subspace, never in the
16-dimensional ambient embedding space).
This module is imported explicitly (``topogates/__init__`` does not import torch). The
spectrum of the Jacobians (Ĝ_ψ, m̂_eff and the λ₊ estimators of ``def:jac`` /
``thm:t4``) is :mod:`topogates.spectral` (numpy only).

Definition (``def:embedding``). ψθ minimises

    L(θ) = E_i[(‖ψ(x_i)‖ − r(x_i))²] + λ E_{(i,j)∈E}[(‖ψ(x_i) − ψ(x_j)‖ − w_ij)²],

r the carrier's radial coordinate, E its filtered edges with d_η weights w_ij, λ = 1.

Pipeline::

    emb   = train_embedding(carrier, EmbeddingConfig(), cache=..., key=None)
    J     = jacobians(emb.model, carrier.states)              # (P, m, D), float64
    spec  = spectral.activity_spectrum(J)                     # Ĝ = (1/P) Σ J_i J_iᵀ, eigenpairs
    est   = spectral.m_eff_estimates(spec.eigenvalues, n_samples=P, ...)   # every λ₊ estimator
    Z     = effective_space(emb.model, carrier)               # (P, m̂_eff) for discover_gates

The map (array layout of one forward pass, P states of dimension D)::

    s        (P, D)   raw states, as in the carrier (``carrier.states``)
    z0       (P, D)   (η̃ ⊙ s − μ) / s₀        fixed, non-trainable input map A
    z_ℓ      (P, h_ℓ) a(W_ℓ z_{ℓ−1} + b_ℓ)    ReLU-family activation a, ℓ = 1..L−1
    ψ(s)     (P, m)   W_L z_{L−1} + b_L        m = 16 (``def:embedding``)

Choices made here (the paper is silent on them):

* **Input map.** ψθ takes raw states s (``def:jac``: J_ψ = Dψθ(s) ∈ ℝ^{m×D}); its first,
  fixed stage multiplies by the carrier's transport weights η̃ (so distances seen by the
  network are d_η, the metric the graph weights w_ij live in), subtracts the mean of the
  training coordinates and divides by one scalar s₀ (their RMS norm). The stage is a
  linear map A = diag(η̃)/s₀; :meth:`RectificationMLP.weight_matrices` lists it first so
  that ``lem:jac-bound``'s product ∏‖W_ℓ‖_op covers the whole map.
* **Architecture.** Hidden widths (64, 64), ReLU (``lem:jac-bound`` needs the ReLU
  family), PyTorch's default (Kaiming-uniform) initialisation from a seeded generator.
* **Optimiser.** Adam on eq. ``eq:loss-app`` with λ = 1 (never tuned), float32; each
  step takes a uniform minibatch of 256 training nodes for the radial term and of 1024
  training edges for the isometry term (unbiased estimates of both expectations; None
  = full batch); learning rate 2·10⁻² with a cosine decay to 5% over ``max_steps`` = 2000.
  These were chosen on validation loss and wall time only.
* **Held-out split.** By *trajectory*: ``val_fraction`` of the trajectories (at least
  one) are held out, because frames of one trajectory are strongly correlated
  (``rem:t4-empirical`` (b)). Training edges have both endpoints in training
  trajectories; validation edges have at least one endpoint held out. Validation loss =
  radial term on held-out nodes + isometry term on validation edges.
* **Early stopping.** Every ``eval_every`` steps; stop after ``patience`` evaluations
  without a relative improvement of ``min_delta``; the best-validation weights are
  restored.
* **Determinism.** Initialisation under ``torch.random.fork_rng`` with
  ``torch.manual_seed(seed)`` (the global torch RNG is left as it was), training under
  ``torch.use_deterministic_algorithms(True)`` and ``torch.set_num_threads(num_threads)``
  (default 1), both restored afterwards. Bitwise equality is promised on one machine
  and thread count; across CPUs float32 BLAS kernels can differ in the last bits.
* **Checkpoints.** With a ``cache`` (:class:`CheckpointCache`: ``get(key)`` / ``put(key,
  bytes)``), the trained weights are stored under ``key`` as the bytes of a ``torch.save``
  of the state_dict and the training report; the default key is a sha256 of the
  carrier's content (:func:`carrier_hash`), the config, the torch version and the
  numerics. An entry whose recorded key or carrier hash does not match, or that cannot
  be read, is retrained, never trusted. Where the bytes live is the cache's business:
  the harness passes ``theorems.store.checkpoint_cache(cache_dir)``
  (``<cache_dir>/embedding/<key>.pt``, atomic writes, the store's one cache
  implementation); this package never writes files itself.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import io
import json
import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Protocol, Sequence

import numpy as np
import torch

from topogates.spectral import ESTIMATORS, activity_spectrum, m_eff_estimates
from topogates.stages import timed

__all__ = [
    # objective (def:embedding, lem:latent, cor:compat)
    "potential", "radial_loss", "isometry_loss", "rectification_loss",
    # the map and its training
    "EmbeddingConfig", "RectificationMLP", "TrainReport", "TrainedEmbedding", "CheckpointCache",
    "build_mlp", "train_embedding", "carrier_hash", "checkpoint_key", "embed",
    # Jacobians (def:jac), their bound (lem:jac-bound), the effective subspace (app:impl)
    "jacobians", "jacobian_bound", "effective_space",
]


# =========================================================================== objective
def potential(z: torch.Tensor) -> torch.Tensor:
    r"""Latent potential Φ = ‖z‖ over the last axis (``lem:latent``: ∇‖z‖ = z/‖z‖, norm 1)."""
    return torch.linalg.vector_norm(z, dim=-1)


def radial_loss(psi_x: torch.Tensor, radial: torch.Tensor) -> torch.Tensor:
    r"""E_i[(‖ψ(x_i)‖ − r(x_i))²], the radial term of eq. ``eq:loss-app``."""
    return torch.mean((potential(psi_x) - radial) ** 2)


def isometry_loss(psi_x: torch.Tensor, edge_u: torch.Tensor, edge_v: torch.Tensor,
                  edge_w: torch.Tensor) -> torch.Tensor:
    r"""E_{(i,j)∈E}[(‖ψ(x_i) − ψ(x_j)‖ − w_ij)²], the isometry term of eq. ``eq:loss-app``."""
    d = torch.linalg.vector_norm(psi_x[edge_u] - psi_x[edge_v], dim=-1)
    return torch.mean((d - edge_w) ** 2)


def rectification_loss(psi_x, radial, edge_u, edge_v, edge_w, lam: float = 1.0):
    r"""ℒ(θ) = radial loss + λ · isometry loss, λ = 1 (``def:embedding``; never tuned).

    Returns (total, radial term, isometry term) as tensors.
    """
    lr = radial_loss(psi_x, radial)
    li = isometry_loss(psi_x, edge_u, edge_v, edge_w)
    return lr + lam * li, lr, li


# =========================================================================== the map
_ACTIVATIONS = ("relu", "leaky_relu")


@dataclass(frozen=True)
class EmbeddingConfig:
    """Configuration of ψθ and its training (see the module docstring for the choices)."""

    m: int = 16                          # output dimension (def:embedding: m = 16)
    hidden: tuple = (64, 64)             # hidden widths h_1..h_{L-1}
    activation: str = "relu"             # ReLU family (lem:jac-bound): relu | leaky_relu
    negative_slope: float = 0.01         # leaky_relu slope (|a'| ≤ 1 needs slope ≤ 1)
    lam: float = 1.0                     # isometry weight λ (def:embedding: 1, never tuned)
    lr: float = 2e-2                     # Adam learning rate (peak)
    lr_final: float = 0.05               # cosine decay to lr·lr_final at max_steps
    max_steps: int = 2000                # optimiser steps at most
    batch_nodes: int | None = 256        # nodes per step for the radial term (None: all)
    batch_edges: int | None = 1024       # edges per step for the isometry term (None: all)
    eval_every: int = 50                 # steps between validation evaluations
    patience: int = 8                    # evaluations without improvement before stopping
    min_delta: float = 1e-2              # relative improvement that resets the patience
    early_stopping: bool = True          # False: run max_steps, still restore the best
    val_fraction: float = 0.1            # share of trajectories held out (at least one)
    seed: int = 0                        # initialisation and split seed
    num_threads: int = 1                 # torch intra-op threads during training

    def __post_init__(self):
        for name in ("m", "max_steps", "eval_every", "patience", "num_threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"EmbeddingConfig.{name}: must be a positive integer, got {v!r}")
        for name in ("batch_nodes", "batch_edges"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
                raise ValueError(f"EmbeddingConfig.{name}: must be None or a positive integer, got {v!r}")
        if not isinstance(self.hidden, tuple) or not all(
                isinstance(h, (int, np.integer)) and h >= 1 for h in self.hidden):
            raise ValueError(f"EmbeddingConfig.hidden: must be a tuple of positive ints, got {self.hidden!r}")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"EmbeddingConfig.activation: one of {_ACTIVATIONS}, got {self.activation!r}")
        if not (0.0 <= self.negative_slope <= 1.0):
            raise ValueError("EmbeddingConfig.negative_slope: must lie in [0, 1] (|a'| ≤ 1)")
        if not (0.0 < self.val_fraction < 1.0):
            raise ValueError(f"EmbeddingConfig.val_fraction: must lie in (0, 1), got {self.val_fraction!r}")
        if not (self.lr > 0 and self.lam >= 0 and self.min_delta >= 0 and 0 < self.lr_final <= 1):
            raise ValueError("EmbeddingConfig: lr must be > 0, lr_final in (0, 1], lam and min_delta >= 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"EmbeddingConfig.seed: must be a non-negative int, got {self.seed!r}")

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = [int(h) for h in self.hidden]
        return d


class RectificationMLP(torch.nn.Module):
    r"""ψθ(s) = W_L a(… a(W_1 A(s) + b_1) …) + b_L, A(s) = (η̃ ⊙ s − μ)/s₀ (fixed).

    Buffers ``in_weights`` (η̃, (D,)), ``in_center`` (μ, (D,)), ``in_scale`` (s₀, scalar)
    hold the fixed input map; ``layers`` are the trainable affine maps.
    """

    def __init__(self, D: int, hidden: Sequence[int], m: int, activation: str = "relu",
                 negative_slope: float = 0.01, in_weights=None, in_center=None,
                 in_scale: float = 1.0):
        super().__init__()
        if activation not in _ACTIVATIONS:
            raise ValueError(f"activation: one of {_ACTIVATIONS}, got {activation!r}")
        widths = [int(D), *[int(h) for h in hidden], int(m)]
        self.layers = torch.nn.ModuleList(torch.nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.activation = activation
        self.negative_slope = float(negative_slope)
        w = torch.ones(D) if in_weights is None else torch.as_tensor(np.asarray(in_weights), dtype=torch.float32)
        c = torch.zeros(D) if in_center is None else torch.as_tensor(np.asarray(in_center), dtype=torch.float32)
        self.register_buffer("in_weights", w.clone())
        self.register_buffer("in_center", c.clone())
        self.register_buffer("in_scale", torch.tensor(float(in_scale)))

    @property
    def D(self) -> int:
        return self.layers[0].in_features

    @property
    def m(self) -> int:
        return self.layers[-1].out_features

    def _act(self, x):
        if self.activation == "relu":
            return torch.relu(x)
        return torch.nn.functional.leaky_relu(x, self.negative_slope)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        z = (s * self.in_weights - self.in_center) / self.in_scale
        for lin in self.layers[:-1]:
            z = self._act(lin(z))
        return self.layers[-1](z)

    def weight_matrices(self) -> list:
        """[A, W_1, …, W_L] as float64 arrays, A = diag(η̃)/s₀ the fixed input map."""
        A = np.diag(self.in_weights.detach().double().numpy() / float(self.in_scale))
        return [A] + [lin.weight.detach().double().numpy() for lin in self.layers]


def build_mlp(D: int, config: EmbeddingConfig = EmbeddingConfig(), *, in_weights=None,
              in_center=None, in_scale: float = 1.0) -> RectificationMLP:
    """A freshly initialised ψθ (seeded; the global torch RNG state is restored)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(config.seed))
        return RectificationMLP(D, config.hidden, config.m, config.activation,
                                config.negative_slope, in_weights, in_center, in_scale)


def embed(model: torch.nn.Module, states: np.ndarray, *, chunk: int = 65536) -> np.ndarray:
    """ψθ(states) as a float64 (P, m) array (forward in the model's dtype)."""
    X = np.asarray(states)
    if X.ndim != 2:
        raise ValueError(f"states: expected a (P, D) array, got shape {X.shape}")
    dtype = next(model.parameters()).dtype
    out = []
    with torch.no_grad():
        for i in range(0, X.shape[0], chunk):
            out.append(model(torch.as_tensor(X[i:i + chunk], dtype=dtype)).double().numpy())
    return np.concatenate(out, axis=0) if out else np.zeros((0, model.m))


# =========================================================================== training
@dataclass(frozen=True)
class TrainReport:
    """What one training run did (all JSON-able)."""

    key: str                      # cache key (carrier hash + config + torch version)
    carrier_hash: str
    config: dict
    seconds: float                # wall time of the optimisation (0 when loaded)
    steps: int                    # optimiser steps taken
    best_step: int                # step of the restored (best-validation) weights
    stopped_early: bool
    train: dict                   # {"total", "radial", "isometry"} at best_step
    val: dict                     # {"total", "radial", "isometry"} at best_step
    history: list                 # [[step, train total, val total], ...]
    n_train_nodes: int
    n_val_nodes: int
    n_train_edges: int
    n_val_edges: int
    n_val_trajectories: int
    torch_version: str
    num_threads: int
    from_cache: bool = False

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True, eq=False)
class TrainedEmbedding:
    model: RectificationMLP
    report: TrainReport


def _arrays_digest(arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 over (name, dtype, shape, bytes), names sorted; same scheme as the data
    layer's content hash, re-implemented here (the package never imports the harness)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[name]))
        h.update(json.dumps([name, a.dtype.str, list(a.shape)]).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def carrier_hash(carrier) -> str:
    """Content hash of everything training reads from a carrier (states, η̃, graph,
    radial, goal nodes, trajectory ids and times)."""
    g = carrier.graph.tocsr()
    return _arrays_digest({"states": carrier.states, "weights": carrier.weights,
                           "indptr": g.indptr.astype(np.int64), "indices": g.indices.astype(np.int64),
                           "data": g.data, "radial": carrier.radial,
                           "goal_nodes": carrier.goal_nodes, "traj_id": carrier.traj_id,
                           "time_index": carrier.time_index})


def checkpoint_key(carrier, config: EmbeddingConfig) -> str:
    """The key :func:`train_embedding` stores ``carrier``'s ψθ under by default (carrier
    content, config, torch version, numerics)."""
    return _default_key(carrier_hash(carrier), config)


def _default_key(chash: str, config: EmbeddingConfig) -> str:
    from topogates.numerics import numerics_key
    # the kernel configuration is part of the key: a checkpoint trained under one CPU
    # capability / BLAS mode is never served to another (topogates.numerics)
    blob = json.dumps({"carrier": chash, "config": config.to_json(), "torch": torch.__version__,
                       "numerics": numerics_key()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


@contextlib.contextmanager
def _torch_settings(num_threads: int):
    """Deterministic algorithms and a fixed thread count, restored on exit."""
    old_det = torch.are_deterministic_algorithms_enabled()
    old_threads = torch.get_num_threads()
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(int(num_threads))
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(old_det)
        torch.set_num_threads(old_threads)


def _split(carrier, config: EmbeddingConfig):
    """Trajectory-level held-out split (see the module docstring)."""
    tids = np.unique(carrier.traj_id)
    if tids.size < 2:
        raise ValueError("carrier: a held-out split needs at least 2 trajectories, "
                         f"got {tids.size}")
    n_val = max(1, int(round(config.val_fraction * tids.size)))
    n_val = min(n_val, tids.size - 1)
    rng = np.random.default_rng(int(config.seed))
    val_t = rng.choice(tids, size=n_val, replace=False)
    val = np.isin(carrier.traj_id, val_t)
    return ~val, val, int(n_val)


class CheckpointCache(Protocol):
    """Where trained weights are kept: opaque bytes under a plain key (a file stem).

    ``get`` returns ``None`` on a miss; ``put`` stores the bytes (atomically, so a
    reader never sees half an entry). The one implementation is
    ``theorems.store.checkpoint_cache`` (this package never imports the harness); a test
    can pass a dict-backed stand-in."""

    def get(self, key: str) -> bytes | None: ...

    def put(self, key: str, data: bytes) -> object: ...


def _encode_checkpoint(model: RectificationMLP, meta: dict) -> bytes:
    buf = io.BytesIO()
    torch.save({"state_dict": model.state_dict(), "meta_json": json.dumps(meta, sort_keys=True)}, buf)
    return buf.getvalue()


def _load_checkpoint(cache: CheckpointCache, key: str, chash: str, D: int, config: EmbeddingConfig,
                     log: Callable | None):
    try:
        data = cache.get(key)
        if data is None:
            return None
        blob = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        meta = json.loads(blob["meta_json"])
        if meta.get("key") != key or meta.get("carrier_hash") != chash:
            if log:
                log(f"embedding checkpoint {key}: key/carrier mismatch, retraining")
            return None
        model = build_mlp(D, config)
        model.load_state_dict(blob["state_dict"])
        meta = {**meta, "from_cache": True}
        return TrainedEmbedding(model.eval(), TrainReport(**meta))
    except Exception as exc:  # noqa: BLE001 - a broken cache entry is retrained
        if log:
            log(f"embedding checkpoint {key}: unreadable ({type(exc).__name__}: {exc}), retraining")
        return None


@timed("embedding")
def train_embedding(carrier, config: EmbeddingConfig = EmbeddingConfig(), *,
                    cache: CheckpointCache | None = None, key: str | None = None,
                    log: Callable[[str], None] | None = None) -> TrainedEmbedding:
    r"""Train ψθ on a carrier with eq. ``eq:loss-app`` (``def:embedding``):

    .. math:: \mathcal L(θ) = E_i[(‖ψ(x_i)‖ − r(x_i))²]
              + λ\,E_{(i,j)∈E}[(‖ψ(x_i) − ψ(x_j)‖ − w_{ij})²],  λ = 1,

    r the carrier's radial coordinate, E its (filtered) edges with d_η weights w_ij.

    Parameters
    ----------
    carrier : :class:`topogates.carrier.Carrier`, connected (finite radial everywhere).
    config : :class:`EmbeddingConfig`.
    cache, key : with a ``cache`` (:class:`CheckpointCache`), load the entry ``key`` if it
        holds this key and carrier hash, else train and ``put`` it. ``key`` defaults to a
        hash of :func:`carrier_hash`, the config, the torch version and the numerics.
    log : optional progress callback (one line per stage).

    Returns a :class:`TrainedEmbedding` (model in eval mode, float32, plus its report).
    """
    if not isinstance(config, EmbeddingConfig):
        raise ValueError(f"config: expected an EmbeddingConfig, got {type(config).__name__}")
    radial = np.asarray(carrier.radial, dtype=np.float64)
    if not np.all(np.isfinite(radial)):
        raise ValueError("carrier: radial has non-finite values (disconnected carrier); "
                         "ψθ needs r(x_i) for every node")
    states = np.asarray(carrier.states, dtype=np.float64)
    P, D = states.shape
    chash = carrier_hash(carrier)
    key = _default_key(chash, config) if key is None else str(key)
    if not key or any(c in key for c in "/\\") or key.startswith("."):
        raise ValueError(f"key: must be a plain file stem, got {key!r}")
    if cache is not None:
        hit = _load_checkpoint(cache, key, chash, D, config, log)
        if hit is not None:
            return hit

    train_mask, val_mask, n_val_traj = _split(carrier, config)
    u, v, w = carrier.edges()
    tr_e = train_mask[u] & train_mask[v]
    va_e = val_mask[u] | val_mask[v]
    if not tr_e.any():
        raise ValueError("carrier: no edge joins two training nodes")
    coords = states * carrier.weights
    center = coords[train_mask].mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((coords[train_mask] - center) ** 2, axis=1))))
    scale = scale if scale > 0 else 1.0

    with _torch_settings(config.num_threads):
        model = build_mlp(D, config, in_weights=carrier.weights, in_center=center, in_scale=scale)
        X_all = torch.as_tensor(states, dtype=torch.float32)
        r_all = torch.as_tensor(radial, dtype=torch.float32)
        tr_idx = np.flatnonzero(train_mask)
        local = -np.ones(P, dtype=np.int64)
        local[tr_idx] = np.arange(tr_idx.size)
        X_tr, r_tr = X_all[tr_idx], r_all[tr_idx]
        eu = torch.as_tensor(local[u[tr_e]])
        ev = torch.as_tensor(local[v[tr_e]])
        ew = torch.as_tensor(w[tr_e], dtype=torch.float32)
        vu, vv = torch.as_tensor(u[va_e]), torch.as_tensor(v[va_e])
        vw = torch.as_tensor(w[va_e], dtype=torch.float32)
        val_idx = torch.as_tensor(np.flatnonzero(val_mask))
        opt = torch.optim.Adam(model.parameters(), lr=config.lr)

        def lr_at(step):  # cosine from lr to lr·lr_final over max_steps
            c = 0.5 * (1.0 + math.cos(math.pi * min(step, config.max_steps) / config.max_steps))
            return config.lr * (config.lr_final + (1.0 - config.lr_final) * c)
        n_tr, n_te = int(tr_idx.size), int(eu.numel())
        bn = n_tr if config.batch_nodes is None else min(int(config.batch_nodes), n_tr)
        be = n_te if config.batch_edges is None else min(int(config.batch_edges), n_te)
        batch_rng = np.random.default_rng([int(config.seed), 1])
        tr_idx_t = torch.as_tensor(tr_idx)

        def evaluate():
            with torch.no_grad():
                out = model(X_all)
                t_tot, t_r, t_i = rectification_loss(out[tr_idx_t], r_tr, eu, ev, ew, config.lam)
                v_r = radial_loss(out[val_idx], r_all[val_idx])
                v_i = isometry_loss(out, vu, vv, vw) if vu.numel() else torch.tensor(0.0)
                return ({"total": float(t_tot), "radial": float(t_r), "isometry": float(t_i)},
                        {"total": float(v_r + config.lam * v_i), "radial": float(v_r),
                         "isometry": float(v_i)})

        t0 = time.perf_counter()
        best = (math.inf, 0, None, None, None)
        history, bad, stopped, step = [], 0, False, 0
        for step in range(1, config.max_steps + 1):
            for grp in opt.param_groups:
                grp["lr"] = lr_at(step - 1)
            opt.zero_grad(set_to_none=True)
            if bn == n_tr and be == n_te:          # full batch: every training node and edge
                total, _, _ = rectification_loss(model(X_tr), r_tr, eu, ev, ew, config.lam)
            else:                                  # uniform node and edge minibatches (unbiased)
                ni = torch.as_tensor(batch_rng.choice(n_tr, size=bn, replace=False))
                ei = torch.as_tensor(batch_rng.choice(n_te, size=be, replace=False))
                rows = torch.cat([ni, eu[ei], ev[ei]])
                out = model(X_tr[rows])
                lr_ = radial_loss(out[:bn], r_tr[ni])
                li_ = isometry_loss(out, torch.arange(bn, bn + be), torch.arange(bn + be, bn + 2 * be), ew[ei])
                total = lr_ + config.lam * li_
            total.backward()
            opt.step()
            if step % config.eval_every == 0 or step == config.max_steps:
                tr_l, va_l = evaluate()
                history.append([step, tr_l["total"], va_l["total"]])
                if va_l["total"] < best[0] * (1.0 - config.min_delta):
                    best = (va_l["total"], step, copy.deepcopy(model.state_dict()), tr_l, va_l)
                    bad = 0
                else:
                    bad += 1
                    if config.early_stopping and bad >= config.patience:
                        stopped = True
                        break
        seconds = time.perf_counter() - t0
        if best[2] is None:  # pragma: no cover - max_steps >= 1 always evaluates
            raise RuntimeError("training produced no evaluation")
        model.load_state_dict(best[2])
        model.eval()
    report = TrainReport(key=key, carrier_hash=chash, config=config.to_json(), seconds=seconds,
                         steps=step, best_step=best[1], stopped_early=stopped, train=best[3],
                         val=best[4], history=history, n_train_nodes=int(train_mask.sum()),
                         n_val_nodes=int(val_mask.sum()), n_train_edges=int(tr_e.sum()),
                         n_val_edges=int(va_e.sum()), n_val_trajectories=n_val_traj,
                         torch_version=torch.__version__, num_threads=int(config.num_threads))
    if log:
        log(f"trained ψθ on P={P} D={D}: {step} steps ({seconds:.1f}s), best val "
            f"{best[0]:.4g} at step {best[1]}")
    if cache is not None:
        cache.put(key, _encode_checkpoint(model, report.to_json()))
    return TrainedEmbedding(model, report)


# =========================================================================== Jacobians
def jacobians(model: torch.nn.Module, states: np.ndarray, *, chunk: int = 2048,
              dtype: torch.dtype = torch.float64) -> np.ndarray:
    r"""J_ψ(x_i) = Dψθ(x_i) ∈ ℝ^{m×D} for every row of ``states``: a (P, m, D) array.

    Exact Jacobians by reverse-mode autodiff, vectorised with ``torch.func``
    (``vmap(jacrev(ψ))``), evaluated on a float64 copy of the model (``lem:jac-bound``:
    "backpropagation gives the exact Jacobian at data points, a.e."). At a ReLU kink
    torch uses the subgradient 0.
    """
    from torch.func import functional_call, jacrev, vmap
    X = np.asarray(states)
    if X.ndim != 2:
        raise ValueError(f"states: expected a (P, D) array, got shape {X.shape}")
    f = copy.deepcopy(model).to(dtype).eval()
    params = {k: p.detach() for k, p in f.named_parameters()}
    buffers = {k: b.detach() for k, b in f.named_buffers()}

    def single(x):
        return functional_call(f, (params, buffers), (x.unsqueeze(0),)).squeeze(0)

    jac = vmap(jacrev(single))
    out = []
    with torch.no_grad():
        for i in range(0, X.shape[0], chunk):
            out.append(jac(torch.as_tensor(X[i:i + chunk], dtype=dtype)).numpy())
    if not out:
        raise ValueError("states: empty")
    return np.concatenate(out, axis=0)


def jacobian_bound(model_or_weights) -> float:
    r"""M = ∏_ℓ ‖W_ℓ‖_op (``lem:jac-bound``, eq. ``eq:jac-bound``) over a list of weight
    matrices, or over [A, W_1, …, W_L] of a :class:`RectificationMLP` (A the fixed input
    map). Biases do not enter (they do not enter J)."""
    Ws = model_or_weights.weight_matrices() if hasattr(model_or_weights, "weight_matrices") \
        else list(model_or_weights)
    if not Ws:
        raise ValueError("model_or_weights: no weight matrices")
    return float(np.prod([np.linalg.norm(np.asarray(W, dtype=np.float64), 2) for W in Ws]))


# =========================================================================== the effective subspace (where shells are measured)
def effective_space(model: RectificationMLP, carrier, *, estimator: str = "bulk",
                    m_eff: int | None = None, J: np.ndarray | None = None) -> np.ndarray:
    r"""Shell coordinates in the effective subspace (``app:impl``): ψθ(x_i) projected on
    the top m̂_eff eigenvectors of Ĝ_ψ, a (P, m̂_eff) array for
    ``discover_gates(carrier, space=effective_space(model, carrier))``.

    m̂_eff is ``m_eff`` when given, else the ``estimator``'s count on the carrier's own
    nodes (N = P; ``"noise_floor"`` resamples the carrier's trajectories). The default
    ``"bulk"`` was fixed before any measurement; see :func:`m_eff_estimates` for how
    much the choice matters. At least one dimension is kept.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator: one of {ESTIMATORS}, got {estimator!r}")
    J = jacobians(model, carrier.states) if J is None else np.asarray(J)
    if J.shape[0] != carrier.n_nodes:
        raise ValueError(f"J: expected {carrier.n_nodes} Jacobians, got {J.shape[0]}")
    spec = activity_spectrum(J)
    if m_eff is None:
        est = m_eff_estimates(spec.eigenvalues, n_samples=spec.P, J=J if estimator == "noise_floor" else None,
                              groups=carrier.traj_id if estimator == "noise_floor" else None)
        k = int(est[estimator]["m_eff"])
    else:
        if isinstance(m_eff, bool) or not isinstance(m_eff, (int, np.integer)) or not 1 <= m_eff <= spec.m:
            raise ValueError(f"m_eff: must be an integer in [1, {spec.m}], got {m_eff!r}")
        k = int(m_eff)
    k = max(k, 1)
    Z = embed(model, carrier.states)
    return Z @ spec.eigenvectors[:, :k]
