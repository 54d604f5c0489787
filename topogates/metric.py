"""Rectitude η, softened transport weights η̃ = η^σ and the metric d_η.

Paper: ``def:eta`` (eq. ``eq:eta-app``), ``def:deta`` (eq. ``eq:deta-app``),
``lem:deta``.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["rectitude", "transport_weights", "d_eta", "as_trajectories"]

#: ε guard of eq. (eq:eta-app): a dimension whose total variation is below this
#: is a zero-variation ("frozen") dimension and gets η_d = 0.
ETA_EPS = 1e-12


def as_trajectories(trajectories, *, name: str = "trajectories") -> list[np.ndarray]:
    """Validate a sequence of ``(T_i, D)`` float arrays and return them as float64.

    Raises ``ValueError`` naming ``name`` for: an empty sequence, a trajectory that is
    not 2-D, has fewer than 2 states, contains NaN/inf, or whose D differs from the
    first trajectory's.
    """
    if trajectories is None or (hasattr(trajectories, "__len__") and len(trajectories) == 0):
        raise ValueError(f"{name}: empty input (need at least one trajectory)")
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        raise ValueError(f"{name}: expected a sequence of (T_i, D) arrays, got one 2-D array; "
                         "wrap it in a list")
    out: list[np.ndarray] = []
    dim = None
    for i, tr in enumerate(trajectories):
        a = np.asarray(tr, dtype=np.float64)
        if a.ndim != 2:
            raise ValueError(f"{name}[{i}]: expected a 2-D (T, D) array, got shape {a.shape}")
        if a.shape[0] < 2:
            raise ValueError(f"{name}[{i}]: a trajectory needs at least 2 states, got {a.shape[0]}")
        if a.shape[1] < 1:
            raise ValueError(f"{name}[{i}]: zero state dimensions")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}[{i}]: contains NaN or inf")
        if dim is None:
            dim = a.shape[1]
        elif a.shape[1] != dim:
            raise ValueError(f"{name}[{i}]: mismatched dimensions, D={a.shape[1]} but "
                             f"{name}[0] has D={dim}")
        out.append(a)
    return out


def rectitude(trajectories: Sequence[np.ndarray]) -> np.ndarray:
    r"""Per-dimension rectitude η_d (``def:eta``, eq. ``eq:eta-app``).

    .. math::
        \eta_d = \frac{\sum_i |s^{(d)}_{i,L_i-1} - s^{(d)}_{i,0}|}
                      {\sum_i \sum_{t=0}^{L_i-2} |s^{(d)}_{i,t+1} - s^{(d)}_{i,t}|}

    the ratio of net displacement to total variation, summed over trajectories
    (the paper indexes a trajectory's stored states ``0 .. L_i - 1``; a ``(T, D)``
    array here holds exactly those ``T = L_i`` states).

    Parameters
    ----------
    trajectories : sequence of (T_i, D) arrays
        Successful trajectories, truncated at first goal arrival.

    Returns
    -------
    eta : (D,) ndarray in [0, 1]
        ε-guarded: a dimension with total variation below ``ETA_EPS`` (it never
        moves) gets η_d = 0 — a frozen dimension (``lem:deta``, last paragraph).
        By the triangle inequality η_d ≤ 1; the result is clipped to [0, 1] only to
        remove floating-point excess of order 1e-16.
    """
    trajs = as_trajectories(trajectories)
    net = np.zeros(trajs[0].shape[1])
    tv = np.zeros_like(net)
    for a in trajs:
        net += np.abs(a[-1] - a[0])                       # net displacement
        tv += np.abs(np.diff(a, axis=0)).sum(axis=0)      # total variation
    eta = np.where(tv > ETA_EPS, net / np.maximum(tv, ETA_EPS), 0.0)
    return np.clip(eta, 0.0, 1.0)


def transport_weights(eta: np.ndarray, sigma: float = 0.5) -> np.ndarray:
    r"""Softened transport weights η̃_d = η_d^σ (``def:eta``; the paper takes σ = 1/2).

    ``sigma`` must lie in (0, 1]. A frozen dimension (η_d = 0) keeps weight 0.
    """
    eta = np.asarray(eta, dtype=np.float64)
    if not (0.0 < float(sigma) <= 1.0):
        raise ValueError(f"sigma: must lie in (0, 1], got {sigma!r}")
    if eta.ndim != 1 or not np.all(np.isfinite(eta)) or np.any(eta < 0) or np.any(eta > 1):
        raise ValueError("eta: expected a 1-D array with entries in [0, 1]")
    return eta ** float(sigma)


def d_eta(x: np.ndarray, y: np.ndarray, weights: np.ndarray) -> np.ndarray:
    r"""Transport-weighted distance d_η(x, y) = ‖A (x − y)‖, A = diag(η̃) (eq. ``eq:deta-app``).

    Broadcasts over leading axes: ``x`` and ``y`` of shape (..., D).
    A metric when every η̃_d > 0, a semi-metric with frozen dimensions (``lem:deta``).
    """
    w = np.asarray(weights, dtype=np.float64)
    diff = (np.asarray(x, dtype=np.float64) - np.asarray(y, dtype=np.float64)) * w
    # scaled 2-norm: squaring tiny components (η̃ ~ 1e-200) would underflow to 0 and
    # make d_η(x, y) = 0 for x ≠ y (found by T1.deta.metric); scaling by max |diff| keeps
    # positive definiteness in floating point.
    m = np.max(np.abs(diff), axis=-1, initial=0.0)
    safe = np.where(m > 0, m, 1.0)
    q = diff / safe[..., None]
    return m * np.sqrt(np.einsum("...d,...d->...", q, q))
