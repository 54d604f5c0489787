"""Exact Wasserstein-1 distances between empirical measures (``thm:t6``, ``eq:t6``).

    W1(ν, μ) = min_{γ ∈ Γ(a, b)} Σ_ij γ_ij ‖x_i − y_j‖₂                    (eq:t6)

over couplings γ ≥ 0 with row sums ``a`` (weights of ν on points x_i) and column sums
``b`` (weights of μ on points y_j). Solved exactly as a linear programme by POT's
network simplex (``ot.emd2``). The ground cost is the Euclidean norm on the state
space (``thm:t6``: "W1 is the Wasserstein-1 distance on (S, ‖·‖)"); a ``weights``
vector per dimension rescales coordinates before the norm (a choice offered to the
callers that weight blocks; the default is the plain Euclidean norm).

Independent oracle (tests): for two uniform measures with the same number of atoms,
an optimal coupling is a permutation (Birkhoff), so W1 = min-cost assignment / n,
computed by :func:`scipy.optimize.linear_sum_assignment`.
"""
from __future__ import annotations

import numpy as np

__all__ = ["wasserstein1", "ground_cost", "assignment_w1", "optimal_coupling", "block_square_shares",
           "coupling_square_by_dim"]


def _points(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty (n, D) array of points, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite coordinates")
    return a


def _weights(w, n: int, name: str) -> np.ndarray:
    if w is None:
        return np.full(n, 1.0 / n)
    a = np.asarray(w, dtype=float).ravel()
    if a.shape != (n,):
        raise ValueError(f"{name} must have one weight per point ({n}), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0) or a.sum() <= 0:
        raise ValueError(f"{name} must be finite, non-negative and not all zero")
    return a / a.sum()


def ground_cost(x, y, dim_weights=None) -> np.ndarray:
    """Pairwise Euclidean cost ``C_ij = ‖D(x_i − y_j)‖₂`` with ``D = diag(dim_weights)``
    (identity by default)."""
    x, y = _points(x, "x"), _points(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must have the same dimension, got {x.shape[1]} and {y.shape[1]}")
    if dim_weights is not None:
        w = np.asarray(dim_weights, dtype=float).ravel()
        if w.shape != (x.shape[1],) or np.any(w < 0) or not np.all(np.isfinite(w)):
            raise ValueError(f"dim_weights must be {x.shape[1]} finite non-negative numbers")
        x, y = x * w, y * w
    diff = x[:, None, :] - y[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def wasserstein1(x, y, a=None, b=None, *, dim_weights=None) -> float:
    """Exact W1 between ν = Σ a_i δ_{x_i} and μ = Σ b_j δ_{y_j} (``eq:t6``).

    Parameters
    ----------
    x, y : (n, D), (m, D) arrays of atoms (1-D arrays are read as D = 1).
    a, b : weights (normalised here); uniform when None.
    dim_weights : optional per-dimension scale of the Euclidean ground cost.

    Returns
    -------
    float, the optimal transport cost (network simplex, ``ot.emd2``, exact up to
    floating point).
    """
    import ot

    x, y = _points(x, "x"), _points(y, "y")
    a, b = _weights(a, len(x), "a"), _weights(b, len(y), "b")
    C = ground_cost(x, y, dim_weights)
    val = ot.emd2(a, b, C, numItermax=max(100000, 50 * C.size))
    return float(max(val, 0.0))


def assignment_w1(x, y) -> float:
    """W1 of two uniform measures with the same number of atoms by optimal assignment
    (:func:`scipy.optimize.linear_sum_assignment`): the independent oracle of the tests."""
    from scipy.optimize import linear_sum_assignment

    x, y = _points(x, "x"), _points(y, "y")
    if len(x) != len(y):
        raise ValueError(f"x and y must have the same number of atoms, got {len(x)} and {len(y)}")
    C = ground_cost(x, y)
    r, c = linear_sum_assignment(C)
    return float(C[r, c].mean())


def optimal_coupling(x, y, a=None, b=None, *, dim_weights=None) -> np.ndarray:
    """An optimal coupling γ (n, m) of the W1 problem of :func:`wasserstein1`
    (``ot.emd``); Σ_ij γ_ij C_ij = W1."""
    import ot

    x, y = _points(x, "x"), _points(y, "y")
    a, b = _weights(a, len(x), "a"), _weights(b, len(y), "b")
    C = ground_cost(x, y, dim_weights)
    return np.asarray(ot.emd(a, b, C, numItermax=max(100000, 50 * C.size)))


def coupling_square_by_dim(x, y, gamma) -> np.ndarray:
    """Σ_ij γ_ij (x_i − y_j)_k² for every dimension k (the coupling's mean square per dim)."""
    x, y = _points(x, "x"), _points(y, "y")
    g = np.asarray(gamma, float)
    if g.shape != (len(x), len(y)):
        raise ValueError(f"gamma must have shape {(len(x), len(y))}, got {g.shape}")
    return np.einsum("ij,ijk->k", g, (x[:, None, :] - y[None, :, :]) ** 2)


def block_square_shares(x, y, gamma, blocks) -> dict:
    """Share of the coupling's mean square Σ γ_ij ‖x_i − y_j‖² carried by each block of
    dimensions: {name: Σ γ_ij ‖(x_i − y_j)[dims]‖² / Σ γ_ij ‖x_i − y_j‖²}."""
    x, y = _points(x, "x"), _points(y, "y")
    g = np.asarray(gamma, float)
    if g.shape != (len(x), len(y)):
        raise ValueError(f"gamma must have shape {(len(x), len(y))}, got {g.shape}")
    per_dim = coupling_square_by_dim(x, y, g)
    total = per_dim.sum()
    return {name: (float(per_dim[list(d)].sum() / total) if total > 0 else float("nan"))
            for name, d in blocks.items()}
