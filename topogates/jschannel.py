r"""The JS phase-transition channel: Jensen-Shannon divergence between the Gaussian
KDEs of adjacent shells, and its significant peaks.

Paper: ``def:jschan``.

Definition.  The JS-divergence curve of the KDE distributions of adjacent shells is
``J(rho) = D_JS(p_rho || p_{rho + drho})``; the phase-transition points are the
significant peaks of ``J``: the same sublevel-set filtration applied to ``-J``
(superlevel sets; persistence equals peak prominence), with elbow threshold ``tau_J``.
The shells are those of :mod:`topogates.shells` (``shell_assign``).

Pipeline::

    edges     = shell_edges(radial, bins=64)           # topogates.shells
    js, bars  = js_channel(radial, psi, edges)         # J(rho) = D_JS(p_rho || p_{rho+drho})

Conventions fixed here that the paper leaves open:

* **KDE**: Gaussian, bandwidth matrix ``H = h^2 Sigma`` per shell with Scott's factor
  ``h = n^{-1/(m+4)}`` and the sample covariance (``ddof=1``, eigenvalues clipped at
  ``1e-12 lambda_max``) -- scipy's ``gaussian_kde`` default -- or an isotropic
  absolute bandwidth.
* **JS estimator**: resubstitution estimate (densities evaluated at the samples
  themselves, own kernel included; ``leave_one_out=True`` drops it), natural log,
  clipped to ``[0, log 2]``.
* ``J`` is NaN where either shell has fewer than ``min_pts`` points; entry ``b`` sits
  at the shared edge ``edges[b+1]``.

Only numpy is imported at module level; :func:`js_channel` imports
``topogates.persistence.sublevel_persistence`` lazily.
"""
from __future__ import annotations

import math

import numpy as np

from topogates.checks import as_points, to_int, to_positive_float
from topogates.ellipsoid import ABS_FLOOR, CLIP
from topogates.shells import as_edges, as_radial, as_space, shell_assign

__all__ = ["kde_js_divergence", "js_channel"]


# ----------------------------------------------------------------------------------
# JS phase-transition channel (def:jschan)
# ----------------------------------------------------------------------------------
_KDE_BLOCK = 1 << 21  # max pairwise-matrix entries per block


def _kde_factor(n: int, m: int, bandwidth) -> float:
    if bandwidth is None or bandwidth == "scott":
        return n ** (-1.0 / (m + 4))
    if bandwidth == "silverman":
        return (n * (m + 2) / 4.0) ** (-1.0 / (m + 4))
    raise AssertionError  # pragma: no cover


def _kde_chol(x: np.ndarray, bandwidth) -> np.ndarray:
    """Lower Cholesky factor of the KDE bandwidth matrix H."""
    n, m = x.shape
    if isinstance(bandwidth, str) or bandwidth is None:
        h = _kde_factor(n, m, bandwidth)
        z = x - x.mean(axis=0)
        cov = z.T @ z / max(n - 1, 1)
        lam, V = np.linalg.eigh(0.5 * (cov + cov.T))
        lmax = float(lam[-1])
        lam = np.maximum(lam, CLIP * lmax) if lmax > 0 else np.full(m, ABS_FLOOR)
        H = (V * (lam * h * h)) @ V.T
    else:
        H = float(bandwidth) ** 2 * np.eye(m)
    return np.linalg.cholesky(0.5 * (H + H.T))


class _GaussKDE:
    r"""Gaussian KDE :math:`p(x) = \frac1n \sum_j N(x; x_j, H)`, ``H = L L^T``.

    Stores the sample in the centred, whitened frame ``L^{-1}(x - mean)`` (centring
    avoids cancellation in the expanded squared distances) so that each evaluation is
    a single matrix product plus a row-wise log-sum-exp (blocked to bound memory).
    """

    def __init__(self, data: np.ndarray, L: np.ndarray):
        n, m = data.shape
        self.n, self.m = n, m
        self.data = data
        self.Linv = np.linalg.inv(L)  # L is m x m (m = shell dimension): tiny
        self.mu = data.mean(axis=0)
        self.dw = (data - self.mu) @ self.Linv.T
        self.half_dn = 0.5 * np.sum(self.dw * self.dw, axis=1)
        #: log of one kernel at zero offset, log N(0; 0, H)
        self.log_k0 = -0.5 * m * math.log(2 * math.pi) - float(np.sum(np.log(np.diag(L))))

    def logpdf(self, at: np.ndarray) -> np.ndarray:
        aw = (at - self.mu) @ self.Linv.T
        half_an = 0.5 * np.sum(aw * aw, axis=1)
        out = np.empty(at.shape[0])
        step = max(1, _KDE_BLOCK // max(self.n, 1))
        for s in range(0, at.shape[0], step):
            # t_ij = -|a_i - d_j|^2 / 2 + |a_i|^2 / 2 = a_i.d_j - |d_j|^2 / 2
            t = aw[s:s + step] @ self.dw.T
            t -= self.half_dn
            mx = t.max(axis=1)
            t -= mx[:, None]
            np.exp(t, out=t)
            out[s:s + step] = np.log(t.sum(axis=1)) + mx - half_an[s:s + step]
        return out + self.log_k0 - math.log(self.n)

    def logpdf_self(self, leave_one_out: bool = False) -> np.ndarray:
        """Log density at the sample's own points (resubstitution or leave-one-out)."""
        out = self.logpdf(self.data)
        return _drop_self(out, self.n, self.log_k0) if leave_one_out else out


def _kde_logpdf(data: np.ndarray, L: np.ndarray, at: np.ndarray) -> np.ndarray:
    r""":math:`\log \frac1n \sum_j N(x; x_j, H)` at the rows of ``at``, ``H = L L^T``."""
    return _GaussKDE(data, L).logpdf(at)


def _drop_self(logp: np.ndarray, n: int, log_k0: float) -> np.ndarray:
    """Leave-one-out: ``log((n p(x_i) - K_H(0)) / (n - 1))`` from the resubstituted ``log p``."""
    s = logp + math.log(n)  # log sum_j K(x_i - x_j), self term included
    with np.errstate(divide="ignore"):
        rest = s + np.log(-np.expm1(np.minimum(log_k0 - s, 0.0)))
    # an isolated point (only its own kernel) keeps a floor of exp(-745) instead of 0
    rest = np.maximum(rest, -745.0 + log_k0)
    return rest - math.log(n - 1)


def _js_from_logs(la_a, lb_a, la_b, lb_b) -> float:
    """Resubstitution JS from log p_A, log p_B at the points of A and of B; clipped."""
    lm_a = np.logaddexp(la_a, lb_a) - math.log(2.0)
    lm_b = np.logaddexp(la_b, lb_b) - math.log(2.0)
    js = 0.5 * np.mean(la_a - lm_a) + 0.5 * np.mean(lb_b - lm_b)
    return float(min(max(js, 0.0), math.log(2.0)))


def _check_bandwidth(bandwidth):
    if bandwidth is None or bandwidth in ("scott", "silverman"):
        return bandwidth
    if isinstance(bandwidth, str):
        raise ValueError(f"bandwidth must be None, 'scott', 'silverman' or a positive float, "
                         f"got {bandwidth!r}")
    return to_positive_float(bandwidth, "bandwidth")


def kde_js_divergence(a, b, *, bandwidth=None, leave_one_out: bool = False) -> float:
    r"""Resubstitution Jensen-Shannon divergence between the Gaussian KDEs of two samples.

    .. math::
        \hat D_{JS} = \tfrac12 \overline{\log\frac{p_A}{m}}\Big|_{x \in A}
                    + \tfrac12 \overline{\log\frac{p_B}{m}}\Big|_{x \in B},
        \qquad m = \tfrac12 (p_A + p_B),

    natural log, clipped to ``[0, log 2]`` (the resubstitution estimate can dip
    slightly below 0 by sampling noise).  The KDE of each sample uses its own
    bandwidth matrix ``H = h^2 Sigma`` with Scott's factor ``h = n^{-1/(m+4)}`` and the
    sample covariance ``Sigma`` (``ddof=1``, eigenvalues clipped at 1e-12 lambda_max) --
    scipy's ``gaussian_kde`` default -- or ``H = bandwidth^2 I`` for a float
    ``bandwidth``.  Densities are evaluated at the sample points themselves, including
    each point's own kernel (resubstitution, the default).  The self-kernel biases the
    estimate upward for finite samples (about 0.09 nats for two independent 300-point
    samples of the same 3-D Gaussian); ``leave_one_out=True`` removes each point's own
    kernel from its own sample's density (``p_A^{(-i)}(x_i)``), which reduces that bias.
    Two identical samples give exactly 0 with either estimator.
    """
    bandwidth = _check_bandwidth(bandwidth)
    A = as_points(a, "a")
    B = as_points(b, "b")
    if A.shape[1] != B.shape[1]:
        raise ValueError(f"a and b must have the same dimension, got {A.shape[1]} and {B.shape[1]}")
    if leave_one_out and (A.shape[0] < 2 or B.shape[0] < 2):
        raise ValueError("leave_one_out needs at least 2 points in each sample")
    ka = _GaussKDE(A, _kde_chol(A, bandwidth))
    kb = _GaussKDE(B, _kde_chol(B, bandwidth))
    return _js_from_logs(ka.logpdf_self(leave_one_out), kb.logpdf(A),
                         ka.logpdf(B), kb.logpdf_self(leave_one_out))


def js_channel(radial, space, edges, *, min_pts: int = 8, bandwidth=None,
               leave_one_out: bool = False, with_bars: bool = True):
    r"""JS phase-transition channel (``def:jschan``).

    :math:`J(\rho_b) = D_{JS}(p_{\rho_b} \| p_{\rho_{b+1}})` between the KDE
    distributions of the points (rows of ``space``) of adjacent shells ``b`` and
    ``b+1``, estimated by :func:`kde_js_divergence` (resubstitution, Scott bandwidth
    per shell, nats, clipped to ``[0, log 2]``).  Entry ``b`` sits at the shared edge
    ``edges[b+1]``.  Phase-transition points are the significant peaks of ``J``: the
    superlevel persistence of ``J``, computed as the sublevel persistence of ``-J``
    (``topogates.persistence.sublevel_persistence``, imported lazily), whose bar
    persistence equals the peak prominence.

    Parameters
    ----------
    radial : array_like, shape (P,)
    space : array_like, shape (P, m)
    edges : array_like, shape (bins + 1,)
    min_pts : int, default 8
        ``J`` is NaN where either shell has fewer points.
    bandwidth : None, 'scott', 'silverman' or float
        KDE bandwidth rule (``None`` = Scott) or an isotropic absolute bandwidth.
    leave_one_out : bool, default False
        Use the leave-one-out variant of the estimator (less finite-sample bias).
    with_bars : bool
        If False, skip the persistence step and return ``bars = None``.

    Returns
    -------
    js : ndarray, shape (bins - 1,)
    bars : list of Bar or None
        Bars of ``sublevel_persistence(-js)`` (NaN entries dropped there):
        ``birth = -J(peak)``, ``persistence`` = prominence; ``birth_index`` indexes
        ``js``.  Empty if ``js`` is all NaN.
    """
    min_pts = to_int(min_pts, "min_pts", 1)
    bandwidth = _check_bandwidth(bandwidth)
    r = as_radial(radial)
    sp = as_space(space, r)
    e = as_edges(edges)
    nb = e.size - 1
    idx = shell_assign(r, e)
    if not np.all(np.isfinite(sp[idx >= 0])):
        raise ValueError("space must be finite on every node that falls in a shell")
    groups = [sp[idx == b] for b in range(nb)]
    ok = [g.shape[0] >= max(min_pts, 2 if leave_one_out else 1) for g in groups]
    kdes = [(_GaussKDE(g, _kde_chol(g, bandwidth)) if ok[b] else None)
            for b, g in enumerate(groups)]
    selfs = [(k.logpdf_self(leave_one_out) if k is not None else None) for k in kdes]
    js = np.full(max(nb - 1, 0), np.nan)
    for b in range(nb - 1):
        if ok[b] and ok[b + 1]:
            ka, kb = kdes[b], kdes[b + 1]
            js[b] = _js_from_logs(selfs[b], kb.logpdf(groups[b]),
                                  ka.logpdf(groups[b + 1]), selfs[b + 1])
    if not with_bars:
        return js, None
    if np.all(np.isnan(js)):
        return js, []
    from topogates.persistence import sublevel_persistence
    return js, sublevel_persistence(-js)
