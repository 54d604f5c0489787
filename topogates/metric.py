"""Rectitude η, softened transport weights η̃ = η^σ and the metric d_η.

Paper: ``def:eta`` (eq. ``eq:eta-app``), ``def:deta`` (eq. ``eq:deta-app``),
``lem:deta``.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from topogates.checks import check_real, check_real_dtype

__all__ = ["rectitude", "transport_weights", "d_eta", "as_trajectories"]

#: ε guard of eq. (eq:eta-app): a dimension whose total variation is below this
#: is a zero-variation ("frozen") dimension and gets η_d = 0.
ETA_EPS = 1e-12


def _real_array(name, x) -> np.ndarray:
    """``x`` as a float64 array, refusing non-real dtypes before any cast (no copy for a
    float64 array, and the same values as ``np.asarray(x, dtype=np.float64)``)."""
    if isinstance(x, (str, bytes)):
        raise ValueError(f"{name}: expected real numbers, got a string {x!r}")
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as e:       # ragged nested lists
        raise ValueError(f"{name}: not a rectangular array of real numbers ({e})") from None
    check_real_dtype(name, a.dtype)
    return a.astype(np.float64, copy=False)


def as_trajectories(trajectories, *, name: str = "trajectories") -> list[np.ndarray]:
    """Validate a sequence of ``(T_i, D)`` float arrays and return them as float64.

    Raises ``ValueError`` naming ``name`` for: an empty sequence or one that is not a
    sequence (a string, a number), a trajectory that is not 2-D (or a ragged nested list),
    has fewer than 2 states, is of a complex, boolean, string or object dtype (refused
    before any cast: numpy would drop an imaginary part with only a ComplexWarning, and
    parse strings), contains NaN/inf, or whose D differs from the first trajectory's.
    """
    if not isinstance(name, str):
        raise ValueError(f"name: expected a string, got {name!r}")
    if trajectories is None:
        raise ValueError(f"{name}: empty input (need at least one trajectory)")
    if isinstance(trajectories, (str, bytes)) or not np.iterable(trajectories):
        raise ValueError(f"{name}: expected a sequence of (T_i, D) arrays, got {trajectories!r:.80}")
    if hasattr(trajectories, "__len__") and len(trajectories) == 0:
        raise ValueError(f"{name}: empty input (need at least one trajectory)")
    if isinstance(trajectories, np.ndarray):
        if trajectories.ndim == 2:
            raise ValueError(f"{name}: expected a sequence of (T_i, D) arrays, got one 2-D array; "
                             "wrap it in a list")
        if not (trajectories.dtype.kind == "O" and trajectories.ndim == 1):
            # (a 1-D object array may hold ragged trajectories: each is checked below)
            check_real_dtype(name, trajectories.dtype)
    out: list[np.ndarray] = []
    dim = None
    for i, tr in enumerate(trajectories):
        a = _real_array(f"{name}[{i}]", tr)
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

    Raises
    ------
    ValueError
        for trajectories that :func:`as_trajectories` refuses, or so large that a sum
        overflows to inf (η would be NaN, or 0 for a moving dimension).
    """
    trajs = as_trajectories(trajectories)
    net = np.zeros(trajs[0].shape[1])
    tv = np.zeros_like(net)
    with np.errstate(over="ignore", invalid="ignore"):
        for a in trajs:
            net += np.abs(a[-1] - a[0])                       # net displacement
            tv += np.abs(np.diff(a, axis=0)).sum(axis=0)      # total variation
    if not (np.all(np.isfinite(net)) and np.all(np.isfinite(tv))):
        raise ValueError("trajectories: coordinates too large: the total variation overflows "
                         "to inf; rescale the data")
    eta = np.where(tv > ETA_EPS, net / np.maximum(tv, ETA_EPS), 0.0)
    return np.clip(eta, 0.0, 1.0)


def transport_weights(eta: np.ndarray, sigma: float = 0.5) -> np.ndarray:
    r"""Softened transport weights η̃_d = η_d^σ (``def:eta``; the paper takes σ = 1/2).

    ``sigma`` must be a real number (bool and str refused) in (0, 1]; ``eta`` a 1-D
    real array (complex, bool, str, object dtypes refused) with entries in [0, 1]. A frozen
    dimension (η_d = 0) keeps weight 0.
    """
    check_real("sigma", sigma)
    if not (0.0 < float(sigma) <= 1.0):
        raise ValueError(f"sigma: must lie in (0, 1], got {sigma!r}")
    eta = _real_array("eta", eta)
    if eta.ndim != 1 or not np.all(np.isfinite(eta)) or np.any(eta < 0) or np.any(eta > 1):
        raise ValueError("eta: expected a 1-D array with entries in [0, 1]")
    return eta ** float(sigma)


def d_eta(x: np.ndarray, y: np.ndarray, weights: np.ndarray) -> np.ndarray:
    r"""Transport-weighted distance d_η(x, y) = ‖A (x − y)‖, A = diag(η̃) (eq. ``eq:deta-app``).

    Broadcasts over leading axes: ``x`` and ``y`` of shape (..., D), ``weights`` of shape
    (D,). A metric when every η̃_d > 0, a semi-metric with frozen dimensions (``lem:deta``).

    Raises ``ValueError`` naming the argument for a complex, boolean, string or object
    dtype, NaN or inf entries, ``weights`` not 1-D or with a negative entry, ``x``/``y``
    whose last axis is not of length D, or leading axes that do not broadcast.
    """
    w = _real_array("weights", weights)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights: expected a 1-D array of finite entries >= 0, got shape {w.shape}")
    xa, ya = _real_array("x", x), _real_array("y", y)
    for name, a in (("x", xa), ("y", ya)):
        if a.ndim == 0 or a.shape[-1] != w.shape[0]:
            raise ValueError(f"{name}: expected shape (..., {w.shape[0]}) to match weights, "
                             f"got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains NaN or inf")
    try:
        np.broadcast_shapes(xa.shape, ya.shape)
    except ValueError:
        raise ValueError(f"x, y: shapes {xa.shape} and {ya.shape} do not broadcast") from None
    diff = (xa - ya) * w
    # scaled 2-norm: squaring tiny components (η̃ ~ 1e-200) would underflow to 0 and
    # make d_η(x, y) = 0 for x ≠ y (found by T1.deta.metric); scaling by max |diff| keeps
    # positive definiteness in floating point.
    m = np.max(np.abs(diff), axis=-1, initial=0.0)
    safe = np.where(m > 0, m, 1.0)
    q = diff / safe[..., None]
    return m * np.sqrt(np.einsum("...d,...d->...", q, q))
