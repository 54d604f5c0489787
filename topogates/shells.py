r"""Radial shells, shell measures (MVEE volume, Gaussian entropy power, cardinality)
and log-domain detrending.

Paper: ``sec:method-ph`` (``eq:shell-measure``), ``def:shell``, ``def:detrend``,
``rem:t3-empirical`` (iii).

Definitions.  Carrier states are binned into shells of constant radial coordinate,
``S(rho) = {x : r(x) in [rho, rho + drho)}`` (``def:shell`` discretized), and each
shell gets a cross-sectional measure in the rectified space, ``mu(rho) =
Vol_MVEE(psi(S(rho)))`` or ``H(psi(S(rho)))`` (``eq:shell-measure``).  The estimate is
detrended by its log-domain Gaussian envelope (``def:detrend``):
``trend = G_sigma * log mu_hat``, ``m_det = exp(log mu_hat - trend)``.

Pipeline (Algorithm ``alg:discovery`` line 3)::

    edges   = shell_edges(radial, bins=64)             # S(rho) = {x : r(x) in [rho, rho + drho)}
    mu_hat  = shell_profile(radial, psi, edges)        # mu(rho) = Vol_MVEE(psi(S(rho)))  (eq:shell-measure)
    log_det, trend = detrend(mu_hat, sigma_bins=4.0)   # log m_det = log mu_hat - G_sigma * log mu_hat

The MVEE itself is :mod:`topogates.ellipsoid`; the JS channel over the same shells
(``def:jschan``) is :mod:`topogates.jschannel`.

Conventions fixed here that the paper leaves open (each is repeated in the
docstring of the function that implements it):

* **Shells** are equal-width half-open bins over ``[0, max finite r]``; the last bin
  is closed on the right so the farthest node belongs to a shell.
* **Entropy measure**: the paper's ``H`` does not fix the estimator; ``'entropy'`` is
  the Gaussian entropy power ``exp(H)``, ``H = 1/2 log((2 pi e)^d det Sigma_hat)``
  (see :func:`shell_measure` for why).
* **Under-filled shells** (fewer than ``min_pts`` points) are NaN, not zero.
* **Detrending boundary**: local-linear (order-1) normalized Gaussian convolution,
  which equals ``G_sigma * log mu_hat`` wherever the kernel window is full and
  reproduces linear-in-log profiles exactly up to the ends.

Only numpy and scipy are imported; the compiled MVEE (``topogates.compiled``) imports numba
on its first call.
"""
from __future__ import annotations

import contextlib
import hashlib
import math

import numpy as np

from topogates.checks import as_points, to_int, to_positive_float
from topogates import compiled as _jit
from topogates.ellipsoid import ABS_FLOOR, CLIP, mvee_fit
from topogates.stages import timed

__all__ = ["shell_edges", "shell_assign", "shell_measure", "shell_profile", "detrend",
           "gaussian_entropy", "as_radial", "as_space", "as_edges", "reference_mvee", "compiled_mvee"]

MEASURES = ("mvee", "entropy", "cardinality")


# ----------------------------------------------------------------------------------
# validation helpers (shell inputs; point sets: topogates.ellipsoid)
# ----------------------------------------------------------------------------------
def as_radial(radial) -> np.ndarray:
    r = np.asarray(radial, dtype=float)
    if r.ndim != 1:
        raise ValueError(f"radial must be a 1-D array of shape (P,), got shape {r.shape}")
    if np.any(np.isnan(r)):
        raise ValueError("radial must not contain NaN (use +inf for unreachable nodes)")
    return r


def as_space(space, r: np.ndarray) -> np.ndarray:
    """Validate shell coordinates: a (P, m) float array aligned with ``radial``."""
    sp = np.asarray(space, dtype=float)
    if sp.ndim == 1:
        sp = sp[:, None]
    if sp.ndim != 2:
        raise ValueError(f"space must be a 2-D array of shape (P, m), got shape {sp.shape}")
    if sp.shape[0] != r.shape[0]:
        raise ValueError(f"space has {sp.shape[0]} rows but radial has {r.shape[0]} entries")
    return sp


def as_edges(edges) -> np.ndarray:
    e = np.asarray(edges, dtype=float)
    if e.ndim != 1 or e.size < 2:
        raise ValueError(f"edges must be a 1-D array with at least 2 entries, got shape {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError("edges must be finite")
    if not np.all(np.diff(e) > 0):
        raise ValueError("edges must be strictly increasing")
    return e


# ----------------------------------------------------------------------------------
# shells (def:shell, sec:method-ph)
# ----------------------------------------------------------------------------------
def shell_edges(radial, bins: int = 64) -> np.ndarray:
    r"""Equal-width shell edges over ``[0, r_max]``.

    The shells of ``sec:method-ph`` are
    :math:`\mathcal S(\rho) = \{x : r(x) \in [\rho, \rho + \Delta\rho)\}` with a
    constant :math:`\Delta\rho = r_{\max} / \text{bins}` (``def:shell`` discretized).

    Parameters
    ----------
    radial : array_like, shape (P,)
        Radial coordinate ``r(u) = d_G(u, V_G)`` of every node.  ``+inf`` marks nodes
        unreachable from the goal; they are ignored.  Values must be >= 0.
    bins : int, default 64
        Number of shells (64 is the paper's registered resolution, ``rem:t3-constants``).

    Returns
    -------
    edges : ndarray, shape (bins + 1,)
        ``linspace(0, r_max, bins + 1)`` with ``r_max`` the largest finite radial value.

    Raises
    ------
    ValueError
        If ``bins`` is not an integer >= 1, ``radial`` is not 1-D / contains NaN or
        negative values, has no finite value, or its finite maximum is 0.
    """
    bins = to_int(bins, "bins", 1)
    r = as_radial(radial)
    finite = r[np.isfinite(r)]
    if finite.size == 0:
        raise ValueError("radial has no finite values; cannot form shells")
    if np.any(finite < 0):
        raise ValueError("radial must be non-negative (it is a graph distance to the goal)")
    r_max = float(finite.max())
    if r_max <= 0:
        raise ValueError("radial has no positive finite value; shells would have zero width")
    return np.linspace(0.0, r_max, bins + 1)


def shell_assign(radial, edges) -> np.ndarray:
    r"""Shell index of each node.

    Bin ``b`` is the half-open interval ``[edges[b], edges[b+1])``; the last bin is
    closed, ``[edges[-2], edges[-1]]``, so ``r_max`` is included.

    Parameters
    ----------
    radial : array_like, shape (P,)
    edges : array_like, shape (bins + 1,), strictly increasing

    Returns
    -------
    idx : ndarray of int, shape (P,)
        Bin index in ``0 .. bins-1``; ``-1`` for non-finite radial values and for values
        outside ``[edges[0], edges[-1]]``.
    """
    r = np.asarray(radial, dtype=float)
    if r.ndim != 1:
        raise ValueError(f"radial must be a 1-D array of shape (P,), got shape {r.shape}")
    e = as_edges(edges)
    nb = e.size - 1
    idx = np.searchsorted(e, r, side="right") - 1
    idx[r == e[-1]] = nb - 1
    bad = ~np.isfinite(r) | (r < e[0]) | (r > e[-1])
    idx[bad] = -1
    return idx.astype(np.intp)


# ----------------------------------------------------------------------------------
# shell measures (eq:shell-measure)
# ----------------------------------------------------------------------------------
def _clipped_cov_logdet(p: np.ndarray, ddof: int = 1) -> float:
    """log det of the sample covariance with eigenvalues clipped at 1e-12 lambda_max."""
    n, d = p.shape
    if n - ddof <= 0:
        return d * math.log(ABS_FLOOR)
    z = p - p.mean(axis=0)
    cov = z.T @ z / (n - ddof)
    lam = np.linalg.eigvalsh(0.5 * (cov + cov.T))
    lmax = float(lam[-1])
    if lmax <= 0:
        return d * math.log(ABS_FLOOR)
    floor = CLIP * lmax
    if lam[0] > 1e3 * floor:  # well conditioned: slogdet is more accurate than eigvalsh
        sign, ld = np.linalg.slogdet(cov)
        if sign > 0:
            return float(ld)
    return float(np.sum(np.log(np.maximum(lam, floor))))


def gaussian_entropy(points) -> float:
    r"""Gaussian differential entropy :math:`H = \tfrac12 \log((2\pi e)^d \det\Sigma)` (nats).

    ``Sigma`` = sample covariance (``ddof=1``) with eigenvalues clipped at
    ``1e-12 lambda_max`` (``ABS_FLOOR`` if there is no spread).
    """
    p = as_points(points)
    d = p.shape[1]
    return 0.5 * (d * math.log(2 * math.pi * math.e) + _clipped_cov_logdet(p, ddof=1))


def shell_measure(points, measure: str = "mvee", *, tol: float = 1e-6, log: bool = False) -> float:
    r"""Cross-sectional measure of one shell (``eq:shell-measure``, ``def:detrend``).

    * ``'mvee'``: :math:`\mathrm{Vol}_{\mathrm{MVEE}}` (:func:`topogates.ellipsoid.mvee_volume`).
    * ``'entropy'``: the **entropy-power volume** :math:`e^{H}` with the Gaussian
      differential entropy :math:`H = \tfrac12\log((2\pi e)^d\det\hat\Sigma)`,
      :math:`\hat\Sigma` the sample covariance (``ddof=1``, same 1e-12 eigenvalue
      clipping).  The paper's ``H`` (``eq:shell-measure``, "Shannon entropy" in
      ``def:detrend``) does not fix the estimator; we take the Gaussian closed form
      because (i) it is closed-form and deterministic, (ii) it is a consistent
      estimator of the Gaussian entropy and, like the MVEE volume, scales as
      ``|det M|`` under affine maps, so it is a volume-like quantity,
      (iii) ``exp(H) > 0``, so the log-domain detrending of ``def:detrend`` applies
      directly (``log e^H = H``), and (iv) k-NN (Kozachenko-Leonenko) estimators are
      markedly noisier at the ~100-point shells of the paper.
    * ``'cardinality'``: the number of points ``n_rho`` (a density-only control).

    Parameters
    ----------
    points : array_like, shape (n, m)
    measure : {'mvee', 'entropy', 'cardinality'}
    tol : float
        MVEE tolerance.
    log : bool
        Return the natural log of the measure instead (avoids under/overflow).

    Raises
    ------
    ValueError
        Unknown ``measure``; invalid ``points``.
    """
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {MEASURES}, got {measure!r}")
    p = as_points(points)
    if measure == "cardinality":
        return math.log(p.shape[0]) if log else float(p.shape[0])
    if measure == "mvee":
        val = _mvee_log_volume(p, tol)
    else:
        val = gaussian_entropy(p)
    return float(val) if log else float(np.exp(val))


_SHELL_MEASURE = shell_measure


@timed("shells")
def shell_profile(radial, space, edges, *, measure: str = "mvee", min_pts: int = 8,
                  tol: float = 1e-6, log: bool = False, memo: bool = True) -> np.ndarray:
    r"""Shell-measure profile :math:`\hat\mu(\rho_b)`, ``b = 0..bins-1`` (``eq:shell-measure``).

    Shell ``b`` is the set of nodes with ``shell_assign(radial, edges) == b``; its
    measure is taken on the corresponding rows of ``space`` (the rectified coordinates
    :math:`\psi_\theta(x)`, restricted to the effective subspace, ``app:impl``).

    Parameters
    ----------
    radial : array_like, shape (P,)
    space : array_like, shape (P, m) (a 1-D array is read as ``m = 1``)
    edges : array_like, shape (bins + 1,), strictly increasing
    measure : {'mvee', 'entropy', 'cardinality'}
    min_pts : int, default 8
        Shells with fewer points are NaN (for every measure, including cardinality).
    tol : float
        MVEE tolerance.
    log : bool
        Return ``log mu_hat`` instead of ``mu_hat``.
    memo : bool, default True
        Return a stored copy when the same inputs were profiled before (the result is a
        pure function of them); ``False`` for one-off inputs (permutation nulls, bootstrap
        replicates), which would only evict the readouts a verifier asks for again.

    Returns
    -------
    ndarray, shape (bins,)
    """
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {MEASURES}, got {measure!r}")
    min_pts = to_int(min_pts, "min_pts", 1)
    r = as_radial(radial)
    sp = as_space(space, r)
    if sp.shape[1] < 1:
        raise ValueError("space must have at least one column")
    e = as_edges(edges)
    nb = e.size - 1
    idx = shell_assign(r, e)
    inside = idx >= 0
    if not np.all(np.isfinite(sp[inside])):
        raise ValueError("space must be finite on every node that falls in a shell")
    key = _profile_key(r, sp, e, measure, min_pts, tol, log) if memo else None
    hit = _PROFILES.get(key) if memo else None
    if hit is not None and hit[0].shape == r.shape and np.array_equal(hit[0], r) and np.array_equal(hit[1], sp):
        return hit[2].copy()
    out = np.full(nb, np.nan)
    order = np.argsort(idx, kind="stable")
    counts = np.bincount(idx[inside], minlength=nb)
    starts = np.searchsorted(idx[order], np.arange(nb), side="left")
    jit = measure == "mvee" and _JIT["on"] and shell_measure is _SHELL_MEASURE
    if jit:  # every shell in one compiled call (topogates.compiled); min_pts is applied below
        logv, status = _jit.profile_mvee_jit(sp, order, starts, counts, 1, tol)
    for b in range(nb):
        c = counts[b]
        if c < min_pts:
            continue
        if jit and status[b] == _jit.STATUS_OK:
            out[b] = float(logv[b]) if log else float(np.exp(logv[b]))
            continue
        rows = order[starts[b]:starts[b] + c]
        out[b] = shell_measure(sp[rows], measure, tol=tol, log=log)
    if memo:
        entry = (r.copy(), sp.copy(), out.copy())
        global _PROFILES_BYTES
        _PROFILES_BYTES += sum(a.nbytes for a in entry)
        _PROFILES[key] = entry
        while _PROFILES and (len(_PROFILES) > _PROFILES_MAX or _PROFILES_BYTES > _PROFILES_MAX_BYTES):
            _PROFILES_BYTES -= sum(a.nbytes for a in _PROFILES.pop(next(iter(_PROFILES))))
    return out


#: profiles already computed (issue #17): a profile is a pure function of its inputs and a
#: verifier recomputes the same readouts (T3.hierarchy re-derives every segment readout), so
#: an equal call returns a copy of the stored result. Keyed by a digest of the inputs (and
#: the measure functions in use, so a patched ``mvee_fit`` is not served stale results); a
#: hit is confirmed by comparing the stored radial and space arrays in full. Oldest first
#: out beyond 1024 entries or 64 MB of stored arrays.
_PROFILES: dict = {}
_PROFILES_MAX = 1024
_PROFILES_MAX_BYTES = 64 * 2 ** 20
_PROFILES_BYTES = 0


def _clear_profiles() -> None:
    global _PROFILES_BYTES
    _PROFILES.clear()
    _PROFILES_BYTES = 0


def _profile_key(r, sp, e, measure, min_pts, tol, log) -> tuple:
    h = hashlib.blake2b(digest_size=16)
    for a in (r, sp, e):
        h.update(repr((a.shape, a.dtype.str)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return (h.digest(), measure, int(min_pts), float(tol), bool(log), id(shell_measure), id(mvee_fit),
            bool(_JIT["on"]))


#: the compiled MVEE (topogates.compiled) is the shell measure's default; ``reference_mvee()``
#: switches to ``topogates.ellipsoid.mvee_fit`` (numpy / LAPACK) for equivalence tests
_JIT = {"on": True}


def compiled_mvee() -> bool:
    """Whether the shell measure uses the compiled MVEE now (False inside :func:`reference_mvee`)."""
    return bool(_JIT["on"])


def _mvee_log_volume(p: np.ndarray, tol: float) -> float:
    """log Vol_MVEE of a checked point array: the compiled kernel, or ``mvee_fit`` where the
    kernel hands the shell back (``topogates.compiled``, ``STATUS_FALLBACK``) or under
    :func:`reference_mvee`."""
    if _JIT["on"]:
        v, status = _jit.mvee_log_volume_jit(p, tol)
        if status == _jit.STATUS_OK:
            return v
    return mvee_fit(p, tol).log_volume


@contextlib.contextmanager
def reference_mvee():
    """Within the block, the shell measure uses ``topogates.ellipsoid.mvee_fit`` (the numpy /
    LAPACK implementation) instead of the compiled kernel; memoised profiles are dropped on
    entry and exit, so no result of one path is served to the other."""
    saved = _JIT["on"]
    _JIT["on"] = False
    _clear_profiles()
    try:
        yield
    finally:
        _JIT["on"] = saved
        _clear_profiles()


# ----------------------------------------------------------------------------------
# detrending (def:detrend)
# ----------------------------------------------------------------------------------
def detrend(profile, sigma_bins: float = 4.0, *, boundary: str = "linear",
            truncate: float = 4.0, log_input: bool = False):
    r"""Log-domain Gaussian-envelope detrending (``def:detrend``).

    .. math::
        \mathrm{trend} = G_\sigma * \log\hat\mu, \qquad
        \log\hat m_{\mathrm{det}} = \log\hat\mu - \mathrm{trend},

    with :math:`\sigma` in radial-bin units (``rem:t3-empirical`` (iii): ~4 bins).
    The kernel is :math:`w(o) = \exp(-o^2/2\sigma^2)`, ``|o| <= R``,
    ``R = int(truncate * sigma + 0.5)`` (scipy's truncation convention).

    NaN bins (empty / under-filled shells) are handled by **normalized convolution**:
    the kernel is applied to ``mask * log mu`` and to ``mask`` and the two are divided,
    so missing bins neither contribute nor are filled in; NaN stays NaN in both outputs.

    Boundary handling (``boundary``):

    * ``'linear'`` (default): order-1 normalized convolution, i.e. at each bin a
      Gaussian-weighted local *linear* fit over the valid bins of the window, evaluated
      at the bin.  Where the window is complete it is exactly
      :math:`G_\sigma * \log\hat\mu` (the odd moment vanishes); near the ends and at
      NaN gaps it removes the one-sided bias, so a linear-in-log (exponential) envelope
      detrends to 0 *everywhere*.  Falls back to the order-0 estimate where the local
      fit is degenerate (fewer than two distinct valid offsets).
    * ``'nearest'``: order-0 normalized convolution with
      ``scipy.ndimage.gaussian_filter1d(mode='nearest')``.  A monotone envelope then
      leaves an artificial dip of about ``0.4 sigma |slope|`` at its low end (a
      manufactured valley), which is why it is not the default.

    Parameters
    ----------
    profile : array_like, shape (n,)
        :math:`\hat\mu` (> 0, NaN allowed), or :math:`\log\hat\mu` with ``log_input``.
    sigma_bins : float, default 4.0
    boundary : {'linear', 'nearest'}
    truncate : float, default 4.0
    log_input : bool
        ``profile`` is already ``log mu_hat``.

    Returns
    -------
    detrended_log : ndarray (n,)
        :math:`\log\hat m_{\mathrm{det}}`; the linear curve is ``exp(detrended_log)``.
    trend : ndarray (n,)
        The log-domain envelope.

    Raises
    ------
    ValueError
        ``profile`` not 1-D, containing non-positive or infinite values (log undefined),
        or invalid ``sigma_bins`` / ``boundary``.
    """
    prof = np.asarray(profile, dtype=float)
    if prof.ndim != 1:
        raise ValueError(f"profile must be a 1-D array, got shape {prof.shape}")
    sigma = to_positive_float(sigma_bins, "sigma_bins")
    truncate = to_positive_float(truncate, "truncate")
    if boundary not in ("linear", "nearest"):
        raise ValueError(f"boundary must be 'linear' or 'nearest', got {boundary!r}")
    mask = ~np.isnan(prof)
    if log_input:
        if np.any(np.isinf(prof)):
            raise ValueError("profile (log input) must not contain infinite values")
        f = prof
    else:
        vals = prof[mask]
        if np.any(vals <= 0) or np.any(np.isinf(vals)):
            raise ValueError("profile must be positive and finite where not NaN "
                             "(its log is detrended)")
        with np.errstate(invalid="ignore"):
            f = np.log(prof)
    n = prof.size
    detr = np.full(n, np.nan)
    trend = np.full(n, np.nan)
    if not mask.any():
        return detr, trend
    fm = np.where(mask, f, 0.0)
    mk = mask.astype(float)
    if boundary == "nearest":
        from scipy.ndimage import gaussian_filter1d
        num = gaussian_filter1d(fm, sigma, mode="nearest", truncate=truncate)
        den = gaussian_filter1d(mk, sigma, mode="nearest", truncate=truncate)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = num / den
    else:
        R = int(truncate * sigma + 0.5)
        off = np.arange(n)[None, :] - np.arange(n)[:, None]  # o = j - i
        W = np.where(np.abs(off) <= R, np.exp(-0.5 * (off / sigma) ** 2), 0.0) * mk[None, :]
        S0 = W.sum(1)
        S1 = (W * off).sum(1)
        S2 = (W * off * off).sum(1)
        T0 = W @ fm
        T1 = (W * off) @ fm
        det = S0 * S2 - S1 * S1
        with np.errstate(invalid="ignore", divide="ignore"):
            t0 = T0 / S0
            t1 = (S2 * T0 - S1 * T1) / det
        ok = det > 1e-9 * np.maximum(S0 * S2, 1e-300)
        t = np.where(ok, t1, t0)
    trend[mask] = t[mask]
    detr[mask] = f[mask] - trend[mask]
    return detr, trend
