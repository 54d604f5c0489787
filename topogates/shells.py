r"""Radial shells, shell measures (MVEE volume, Gaussian entropy power, cardinality),
log-domain detrending and the JS phase-transition channel.

Paper: ``sec:method-ph`` (``eq:shell-measure``), ``def:shell``, ``def:detrend``,
``def:jschan``, ``rem:t3-empirical`` (iii), ``app:impl`` ("MVEE on rank-deficient
shells").

Pipeline (Algorithm ``alg:discovery`` line 3)::

    edges   = shell_edges(radial, bins=64)             # S(rho) = {x : r(x) in [rho, rho + drho)}
    mu_hat  = shell_profile(radial, psi, edges)        # mu(rho) = Vol_MVEE(psi(S(rho)))  (eq:shell-measure)
    log_det, trend = detrend(mu_hat, sigma_bins=4.0)   # log m_det = log mu_hat - G_sigma * log mu_hat
    js, bars = js_channel(radial, psi, edges)          # J(rho) = D_JS(p_rho || p_{rho+drho})  (def:jschan)

Conventions fixed here that the paper leaves open (each is repeated in the
docstring of the function that implements it):

* **Shells** are equal-width half-open bins over ``[0, max finite r]``; the last bin
  is closed on the right so the farthest node belongs to a shell.
* **MVEE stopping rule**: with lifted points ``q_i = (x_i, 1)``, weights ``u`` on the
  simplex, ``X(u) = sum_i u_i q_i q_i^T`` and ``omega_i = q_i^T X(u)^{-1} q_i``, the
  iteration stops as soon as ``max_i omega_i <= (1 + tol)(k + 1)`` (``k`` the working
  dimension), checked on an ``X(u)^{-1}`` recomputed from scratch.  The returned
  ellipsoid is then rescaled to pass through the farthest input point, so it contains
  every point (Mahalanobis value <= 1 up to rounding) and its volume exceeds the exact
  MVEE volume by a relative amount of at most ``(k + 1) tol / 2``.
* **Jitter / clipping** (``app:impl``): the moment matrix is formed as
  ``X(u) + 1e-12 I`` in whitened coordinates; covariance eigenvalues
  ``<= 1e-12 * lambda_max`` define null directions of the shell (numerical rank
  ``k``), and the iteration runs on the ``k`` whitened principal coordinates (with
  ``d + 1`` in place of ``k + 1`` the stopping rule would fire prematurely on a
  rank-deficient shell); eigenvalues of the final ``d x d`` shape matrix ``A^{-1}``
  are clipped from below at ``1e-12 * lambda_max``.  A rank-deficient shell therefore
  gets thin semi-axes equal to ``1e-6`` times its largest semi-axis: a finite, tiny,
  positive volume.
* **Speed**: optional convex-hull reduction, Kumar-Yildirim start,
  Wolfe-Atwood/Todd-Yildirim away steps with O(n k) Sherman-Morrison updates, and a
  periodic active-set Newton polish accepted only when it increases the dual
  objective; the certificate is always the stopping rule above.
* **Fallback** (``app:impl``): ``n <= d`` points -> regularized covariance ellipsoid.
* **Detrending boundary**: local-linear (order-1) normalized Gaussian convolution,
  which equals ``G_sigma * log mu_hat`` wherever the kernel window is full and
  reproduces linear-in-log profiles exactly up to the ends.
* **JS estimator**: resubstitution estimate between Scott-bandwidth Gaussian KDEs,
  natural log, clipped to ``[0, log 2]``.

Only numpy and scipy are imported at module level; :func:`js_channel` imports
``topogates.persistence.sublevel_persistence`` lazily.
"""
from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg as sla
from scipy.special import gammaln

__all__ = ["shell_edges", "shell_assign", "shell_measure", "shell_profile", "detrend",
           "mvee", "mvee_volume", "mvee_log_volume", "mvee_fit", "MVEEFit", "gaussian_entropy",
           "kde_js_divergence", "js_channel"]

#: Relative ridge added to the whitened moment matrix X(u) (``app:impl``: "1e-12 jitter").
JITTER = 1e-12
#: Relative eigenvalue floor (``app:impl``: "eigenvalue clipping"): eigenvalues of a
#: covariance / shape matrix below ``CLIP * lambda_max`` are treated as null / clipped.
CLIP = 1e-12
#: Absolute eigenvalue floor (squared units of the input) used only when a point set
#: has no spread at all (a single point, or all points identical).
ABS_FLOOR = 1e-12

MEASURES = ("mvee", "entropy", "cardinality")


# ----------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------
def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_positive_float(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _as_points(points, name: str = "points") -> np.ndarray:
    """Return ``points`` as a finite float (n, d) array, n >= 1, d >= 1."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of shape (n, d), got shape {p.shape}")
    if p.shape[0] < 1:
        raise ValueError(f"{name} must contain at least one point, got shape {p.shape}")
    if p.shape[1] < 1:
        raise ValueError(f"{name} must have at least one coordinate, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must contain only finite values")
    return p


def _as_radial(radial) -> np.ndarray:
    r = np.asarray(radial, dtype=float)
    if r.ndim != 1:
        raise ValueError(f"radial must be a 1-D array of shape (P,), got shape {r.shape}")
    if np.any(np.isnan(r)):
        raise ValueError("radial must not contain NaN (use +inf for unreachable nodes)")
    return r


def _as_space(space, r: np.ndarray) -> np.ndarray:
    """Validate shell coordinates: a (P, m) float array aligned with ``radial``."""
    sp = np.asarray(space, dtype=float)
    if sp.ndim == 1:
        sp = sp[:, None]
    if sp.ndim != 2:
        raise ValueError(f"space must be a 2-D array of shape (P, m), got shape {sp.shape}")
    if sp.shape[0] != r.shape[0]:
        raise ValueError(f"space has {sp.shape[0]} rows but radial has {r.shape[0]} entries")
    return sp


def _as_edges(edges) -> np.ndarray:
    e = np.asarray(edges, dtype=float)
    if e.ndim != 1 or e.size < 2:
        raise ValueError(f"edges must be a 1-D array with at least 2 entries, got shape {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError("edges must be finite")
    if not np.all(np.diff(e) > 0):
        raise ValueError("edges must be strictly increasing")
    return e


def _log_unit_ball_volume(d: int) -> float:
    r"""``log omega_d`` with ``omega_d = pi^{d/2} / Gamma(d/2 + 1)``."""
    return 0.5 * d * math.log(math.pi) - float(gammaln(0.5 * d + 1.0))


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
    bins = _check_int(bins, "bins", 1)
    r = _as_radial(radial)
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
    e = _as_edges(edges)
    nb = e.size - 1
    idx = np.searchsorted(e, r, side="right") - 1
    idx[r == e[-1]] = nb - 1
    bad = ~np.isfinite(r) | (r < e[0]) | (r > e[-1])
    idx[bad] = -1
    return idx.astype(np.intp)


# ----------------------------------------------------------------------------------
# MVEE (eq:shell-measure, app:impl)
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class MVEEFit:
    """Result of :func:`mvee_fit`.

    Attributes
    ----------
    center : ndarray (d,)
    A : ndarray (d, d)
        Ellipsoid ``{x : (x - center)^T A (x - center) <= 1}``.
    shape : ndarray (d, d)
        ``A^{-1}`` (after eigenvalue clipping); semi-axes are ``sqrt(eig(shape))``.
    log_volume : float
        ``log omega_d - 0.5 log det A``.
    rank : int
        Numerical affine rank ``k`` of the point set (working dimension).
    method : str
        ``'khachiyan'`` (Frank-Wolfe on ``k``-dim coordinates), ``'covariance'`` (the
        ``n <= d`` fallback) or ``'point'`` (no spread at all).
    iterations : int
        Frank-Wolfe (forward / away / drop) iterations.
    newton_steps : int
        Accepted Newton polishing steps (0 for the plain reference).
    n_points, n_candidates : int
        Input size and size after the convex-hull reduction.
    converged : bool
        Whether the stopping rule was met before ``max_iter``.
    max_omega_ratio : float
        ``max_i omega_i / (k + 1)`` at termination (<= 1 + tol when converged).
    """

    center: np.ndarray
    A: np.ndarray
    shape: np.ndarray
    log_volume: float
    rank: int
    method: str
    iterations: int = 0
    newton_steps: int = 0
    n_points: int = 0
    n_candidates: int = 0
    converged: bool = True
    max_omega_ratio: float = float("nan")

    @property
    def volume(self) -> float:
        return float(np.exp(self.log_volume))


def _finalize(points: np.ndarray, center: np.ndarray, evals: np.ndarray, evecs: np.ndarray,
              floor: float, log_det_exact: float | None = None) -> tuple:
    r"""Clip shape eigenvalues, rescale to contain every point, return (A, shape, logvol).

    ``shape = evecs diag(max(evals, floor)) evecs^T``; then ``shape <- gamma * shape``
    with ``gamma = max_i (x_i - c)^T shape^{-1} (x_i - c)`` so the farthest point lies
    on the boundary.  ``log_det_exact`` (log det of the unclipped shape computed in a
    well-conditioned frame) is used instead of the eigenvalues when nothing was clipped.
    """
    d = points.shape[1]
    s = np.maximum(evals, floor)
    clipped = bool(np.any(evals < floor))
    proj = (points - center) @ evecs
    gamma = float(np.max(np.sum(proj * proj / s, axis=1)))
    if not np.isfinite(gamma) or gamma <= 0:
        gamma = 1.0
    s = s * gamma
    logdet_shape = (float(np.sum(np.log(s))) if (clipped or log_det_exact is None)
                    else log_det_exact + d * math.log(gamma))
    shape = (evecs * s) @ evecs.T
    A = (evecs / s) @ evecs.T
    logvol = _log_unit_ball_volume(d) + 0.5 * logdet_shape
    return A, 0.5 * (shape + shape.T), logvol


def _fit_covariance_ellipsoid(p: np.ndarray) -> MVEEFit:
    r"""Fallback for ``n <= d`` points (``app:impl``): regularized covariance ellipsoid.

    ``c = mean``, ``Sigma = cov(ddof=0) + 1e-12 (tr Sigma / d) I`` (jitter), eigenvalues
    clipped at ``1e-12 lambda_max``, then scaled by ``gamma`` so the farthest point is on
    the boundary.  For two points this is exactly the segment's MVEE (embedded with
    clipped thin axes); for the vertices of a regular simplex it is the circumscribed
    ellipsoid of the simplex in its affine span.
    """
    n, d = p.shape
    c = p.mean(axis=0)
    z = p - c
    cov = z.T @ z / n
    tr = float(np.trace(cov))
    if tr <= 0:
        return _fit_point(p)
    cov = cov + JITTER * (tr / d) * np.eye(d)
    evals, evecs = np.linalg.eigh(cov)
    floor = CLIP * float(evals[-1])
    A, shape, logvol = _finalize(p, c, evals, evecs, floor)
    return MVEEFit(c, A, shape, logvol, rank=int(np.sum(evals > floor)), method="covariance",
                   n_points=n, n_candidates=n)


def _fit_point(p: np.ndarray) -> MVEEFit:
    """No spread: a ball of radius ``sqrt(ABS_FLOOR)`` around the (common) point."""
    n, d = p.shape
    c = p.mean(axis=0)
    shape = ABS_FLOOR * np.eye(d)
    A = np.eye(d) / ABS_FLOOR
    logvol = _log_unit_ball_volume(d) + 0.5 * d * math.log(ABS_FLOOR)
    return MVEEFit(c, A, shape, logvol, rank=0, method="point", n_points=n, n_candidates=n)


def _ky_init(Z: np.ndarray) -> np.ndarray:
    r"""Kumar-Yildirim initial core set: ``2k`` directional extremes.

    Direction 1 is the first whitened coordinate; direction ``i`` is a unit vector
    orthogonal to the differences ``z_max - z_min`` found so far.  Weights are uniform
    on the (deduplicated) core set.  The core set affinely spans the data, so
    ``X(u)`` is nonsingular (Kumar & Yildirim 2005, JOTA 126).
    """
    m, k = Z.shape
    chosen: list[int] = []
    diffs = np.zeros((0, k))
    for i in range(k):
        if i == 0:
            b = np.zeros(k)
            b[0] = 1.0
        else:
            _, _, vt = np.linalg.svd(diffs, full_matrices=True)
            b = vt[i]
        proj = Z @ b
        hi, lo = int(np.argmax(proj)), int(np.argmin(proj))
        chosen += [hi, lo]
        diffs = np.vstack([diffs, Z[hi] - Z[lo]])
    idx = np.unique(chosen)
    u = np.zeros(m)
    u[idx] = 1.0 / idx.size
    return u


def _inverse_and_omega(Q: np.ndarray, u: np.ndarray):
    """``M = (X(u) + JITTER I)^{-1}`` and ``omega_i = q_i^T M q_i`` from scratch."""
    n1 = Q.shape[1]
    X = (Q.T * u) @ Q
    X[np.diag_indices(n1)] += JITTER
    try:
        cf = sla.cho_factor(X, lower=True, check_finite=False)
        M = sla.cho_solve(cf, np.eye(n1), check_finite=False)
    except np.linalg.LinAlgError:
        M = np.linalg.pinv(X, hermitian=True)
    M = 0.5 * (M + M.T)
    omega = np.einsum("ij,jk,ik->i", Q, M, Q)
    return M, omega


def _log_det_X(Q: np.ndarray, u: np.ndarray) -> float:
    X = (Q.T * u) @ Q
    sign, ld = np.linalg.slogdet(X)
    return ld if sign > 0 else -np.inf


def _newton_polish(Q: np.ndarray, u: np.ndarray, tol: float, max_steps: int = 12):
    r"""Active-set Newton ascent of ``f(u) = log det X(u)`` on the current support.

    Maximizes the quadratic model ``g^T D + D^T H D / 2`` with ``g_i = omega_i``,
    ``H_ij = -(q_i^T X^{-1} q_j)^2`` subject to ``sum D = 0`` on ``supp(u)``; a ratio
    test keeps ``u >= 0`` (a blocking weight is dropped) and a backtracking test keeps
    ``f`` increasing.  Returns the improved weights (or the input if nothing improved)
    and the number of accepted steps.  Used only as an accelerator: the caller keeps
    the Frank-Wolfe stopping certificate.
    """
    n1 = Q.shape[1]
    u = u.copy()
    f0 = _log_det_X(Q, u)
    f = f0
    steps = 0
    for _ in range(max_steps):
        S = np.flatnonzero(u > 0)
        s = S.size
        QS = Q[S]
        X = (QS.T * u[S]) @ QS
        try:
            M = np.linalg.inv(X)
        except np.linalg.LinAlgError:
            break
        K = QS @ M @ QS.T
        g = np.diag(K).copy()
        if np.max(np.abs(g - n1)) <= 0.1 * tol * n1:
            break
        H = -(K * K)
        kkt = np.zeros((s + 1, s + 1))
        kkt[:s, :s] = H
        kkt[:s, s] = -1.0
        kkt[s, :s] = 1.0
        rhs = np.concatenate([-g, [0.0]])
        try:
            sol = np.linalg.solve(kkt, rhs)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
        D = sol[:s]
        D -= D.mean()  # exact feasibility of sum(u) = 1
        neg = D < 0
        t, block = 1.0, -1
        if np.any(neg):
            ratios = -u[S][neg] / D[neg]
            jb = int(np.argmin(ratios))
            if ratios[jb] < 1.0:
                t, block = float(ratios[jb]), int(S[np.flatnonzero(neg)[jb]])
        accepted = False
        for _bt in range(30):
            trial = u.copy()
            trial[S] += t * D
            if block >= 0:  # full ratio-test step: drop the blocking weight exactly
                trial[block] = 0.0
            trial[trial < 0] = 0.0
            trial /= trial.sum()
            ft = _log_det_X(Q, trial)
            if ft >= f:
                u, f, accepted = trial, ft, True
                break
            t *= 0.5
            block = -1
        if not accepted:
            break
        steps += 1
    return u, steps, f > f0


def _wa_ty(Z: np.ndarray, tol: float, max_iter: int, polish: bool, refresh: int = 256):
    r"""Wolfe-Atwood / Todd-Yildirim Frank-Wolfe iteration with away and drop steps.

    Works on the lifted points ``q_i = (z_i, 1)`` in ``R^{k+1}``.  Per iteration:

    * ``eps_plus  = max_i omega_i / (k+1) - 1`` (forward candidate ``i+``),
    * ``eps_minus = 1 - min_{u_j > 0} omega_j / (k+1)`` (away candidate ``j-``),
    * if ``eps_plus >= eps_minus``: forward step toward ``e_{i+}`` with the exact line
      search ``alpha = (omega - (k+1)) / ((k+1)(omega - 1))``; otherwise an away step
      (same formula, ``alpha < 0``) clipped at ``-u_j / (1 - u_j)`` (a drop step).

    ``X^{-1}`` and all ``omega`` are updated in O(m k) by Sherman-Morrison:
    ``X' = (1-a) X + a q_j q_j^T``,
    ``X'^{-1} = [M - b/(1 + b w_j) (M q_j)(M q_j)^T] / (1-a)``, ``b = a/(1-a)``.
    Everything is recomputed from scratch every ``refresh`` iterations and before the
    stopping rule ``max omega <= (1 + tol)(k + 1)`` is accepted.  With ``polish``, an
    active-set Newton step (:func:`_newton_polish`) is tried periodically and kept only
    if it increases ``log det X(u)``.
    """
    m, k = Z.shape
    n1 = k + 1
    Q = np.empty((m, n1))
    Q[:, :k] = Z
    Q[:, k] = 1.0
    u = _ky_init(Z)
    M, w = _inverse_and_omega(Q, u)
    supp = u > 0
    thresh = (1.0 + tol) * n1
    it = 0
    since_fresh = 0
    newton = 0
    next_polish = 16
    polish_tries = 0
    converged = False
    while True:
        jp = int(w.argmax())
        wp = float(w[jp])
        if wp <= thresh:
            if since_fresh == 0:
                converged = True
                break
            M, w = _inverse_and_omega(Q, u)
            since_fresh = 0
            continue
        if it >= max_iter:
            break
        if polish and it >= next_polish and polish_tries < 24:
            polish_tries += 1
            next_polish = it + 16
            u_new, st, improved = _newton_polish(Q, u, tol)
            if improved:
                u = u_new
                supp = u > 0
                newton += st
                M, w = _inverse_and_omega(Q, u)
                since_fresh = 0
                continue
        wm_arr = np.where(supp, w, np.inf)
        jm = int(wm_arr.argmin())
        wm = float(wm_arr[jm])
        if wp / n1 - 1.0 >= 1.0 - wm / n1:
            j, wj = jp, wp
            a = (wj - n1) / (n1 * (wj - 1.0))
            drop = False
        else:
            j, wj = jm, wm
            a = (wj - n1) / (n1 * (wj - 1.0))
            a_min = -u[j] / (1.0 - u[j])
            drop = a <= a_min
            if drop:
                a = a_min
        b = a / (1.0 - a)
        den = 1.0 + b * wj
        if den <= 1e-12:  # removing q_j would make X singular: recompute and retry
            M, w = _inverse_and_omega(Q, u)
            since_fresh = 0
            it += 1
            continue
        Mq = M @ Q[j]
        g = Q @ Mq
        f = b / den
        sc = 1.0 / (1.0 - a)
        M = (M - f * (Mq[:, None] * Mq[None, :])) * sc
        w = (w - f * g * g) * sc
        u *= 1.0 - a
        u[j] += a
        if drop:
            u[j] = 0.0
            supp[j] = False
        elif a > 0:
            supp[j] = True
        it += 1
        since_fresh += 1
        if since_fresh >= refresh:
            M, w = _inverse_and_omega(Q, u)
            since_fresh = 0
    return u, it, newton, converged, float(np.max(w)) / n1


#: Smallest shell size for which the automatic convex-hull reduction pays for itself
#: (measured crossover of Qhull time vs. Frank-Wolfe time saved; Qhull's cost grows
#: steeply with dimension, so for k = 5, 6 it is only used when forced).
_HULL_MIN_POINTS = {2: 1500, 3: 2500, 4: 10000}


def _use_hull(k: int, n: int, hull) -> bool:
    if isinstance(hull, str):
        if hull != "auto":
            raise ValueError(f"hull must be 'auto', True or False, got {hull!r}")
        return k in _HULL_MIN_POINTS and n >= _HULL_MIN_POINTS[k]
    return bool(hull) and 2 <= k <= 6


def mvee_fit(points, tol: float = 1e-6, *, hull="auto", polish: bool = True,
             max_iter: int = 200_000) -> MVEEFit:
    r"""Minimum-volume enclosing ellipsoid with diagnostics (``eq:shell-measure``, ``app:impl``).

    Solves :math:`\min_{A \succ 0, c} -\log\det A` s.t.
    :math:`(x_i - c)^\top A (x_i - c) \le 1` through its dual
    :math:`\max_{u \in \Delta} \log\det X(u)`, :math:`X(u) = \sum_i u_i q_i q_i^\top`,
    :math:`q_i = (x_i, 1)` (Khachiyan's Frank-Wolfe iteration), then
    :math:`c = \sum u_i x_i`, :math:`A^{-1} = k \sum u_i (x_i - c)(x_i - c)^\top`.

    Steps (all choices are the implementation's, ``app:impl`` fixes only the tolerance,
    the 1e-12 jitter / eigenvalue clipping and the small-shell fallback):

    1. ``n <= d`` points: regularized covariance ellipsoid (``method='covariance'``);
       no spread at all: ball of radius 1e-6 (``method='point'``).
    2. Whitening: centre at the mean, eigendecompose the covariance
       (``ddof=0``); directions with eigenvalue ``<= 1e-12 lambda_max`` are null
       (numerical rank ``k``); the iteration runs on the ``k`` whitened principal
       coordinates.  The MVEE is affine-equivariant, so this changes nothing in exact
       arithmetic, and it is required for correctness on rank-deficient shells: the
       optimum of the dual has ``max omega = k + 1``, so a stopping rule with ``d + 1``
       would be met prematurely (and the step sizes would have the wrong sign) if the
       iteration ran in the ambient dimension.
    3. Candidate reduction: the MVEE of a set equals the MVEE of its convex-hull
       vertices (scipy ``ConvexHull`` on the whitened coordinates).  ``hull='auto'``
       uses it when it pays off: ``n >= 1500 / 2500 / 10000`` for ``k = 2 / 3 / 4``
       (measured crossovers; with the Newton polish a 400-point 4-D shell is faster
       without it), never for ``k >= 5`` (Qhull's cost explodes); ``hull=True``
       forces it for ``2 <= k <= 6``.  A ``QhullError`` skips the reduction.
       ``k = 1`` keeps just the two extreme points.
    4. Kumar-Yildirim initialization + Wolfe-Atwood/Todd-Yildirim away steps with
       Sherman-Morrison updates (:func:`_wa_ty`), optionally accelerated by an
       active-set Newton polish on the support, accepted only when it increases
       ``log det X(u)``.  **Stopping rule**: ``max_i omega_i <= (1 + tol)(k + 1)``
       evaluated with ``X(u)^{-1}`` recomputed from scratch (``X(u) + 1e-12 I`` in
       whitened units), i.e. the same rule as the plain reference.
    5. Map back to the input frame; null directions get zero extent; the shape matrix
       ``A^{-1}`` has its eigenvalues clipped at ``1e-12 lambda_max(A^{-1})`` (thin
       semi-axes ``1e-6`` times the longest one), then it is scaled so the farthest of
       **all** input points lies exactly on the boundary (so the ellipsoid contains
       every point).  Volume guarantee: ``V >= V*`` because the ellipsoid encloses the
       points; the unscaled ellipsoid has ``V_u <= V*`` (weak duality,
       ``det X(u) <= det X(u*)``) and the stopping rule bounds the rescale factor by
       ``gamma = (max omega - 1)/k <= 1 + tol (k+1)/k``, so
       ``V* <= V = V_u gamma^{k/2} <= V* exp((k+1) tol / 2)``: ``V`` exceeds the exact
       MVEE volume by a relative ``(k+1) tol / 2`` at most (2.5e-6 for ``k = 4``,
       ``tol = 1e-6``).

    Parameters
    ----------
    points : array_like, shape (n, d)
    tol : float, default 1e-6
        Relative tolerance of the stopping rule (``app:impl``).
    hull : {'auto', True, False}
        Convex-hull reduction policy (``True`` forces it whenever ``2 <= k <= 6``).
    polish : bool, default True
        Enable the Newton acceleration.
    max_iter : int
        Frank-Wolfe iteration cap; if it is hit, ``converged`` is False and a
        ``RuntimeWarning`` is issued (the returned ellipsoid still contains every
        point, but its volume bound is not certified).

    Returns
    -------
    MVEEFit
    """
    p = _as_points(points)
    tol = _check_positive_float(tol, "tol")
    max_iter = _check_int(max_iter, "max_iter", 1)
    n, d = p.shape
    if n <= d:
        return _fit_covariance_ellipsoid(p)
    mean = p.mean(axis=0)
    z0 = p - mean
    cov = z0.T @ z0 / n
    lam, V = np.linalg.eigh(cov)
    lmax = float(lam[-1])
    if lmax <= 0:
        return _fit_point(p)
    keep = lam > CLIP * lmax
    k = int(keep.sum())
    Vk = V[:, keep]
    sk = np.sqrt(lam[keep])
    Z = (z0 @ Vk) / sk  # whitened principal coordinates, (n, k)

    cand = np.arange(n)
    if k == 1:
        cand = np.unique([int(np.argmin(Z[:, 0])), int(np.argmax(Z[:, 0]))])
    elif _use_hull(k, n, hull):
        try:
            from scipy.spatial import ConvexHull, QhullError
        except ImportError:  # pragma: no cover - very old scipy
            from scipy.spatial import ConvexHull
            from scipy.spatial.qhull import QhullError
        try:
            cand = np.sort(ConvexHull(Z).vertices)
        except (QhullError, ValueError):
            cand = np.arange(n)
    Zc = Z[cand]
    if Zc.shape[0] == k + 1:  # simplex: the optimum is uniform (Khachiyan's bound is attained)
        u = np.full(k + 1, 1.0 / (k + 1))
        its, newton, conv, ratio = 0, 0, True, 1.0
    else:
        u, its, newton, conv, ratio = _wa_ty(Zc, tol, max_iter, polish)

    cz = Zc.T @ u
    dz = Zc - cz
    Sz = k * ((dz.T * u) @ dz)  # shape matrix in whitened coordinates (k x k)
    # shape in the input frame: B Sz B^T with B = Vk diag(sk); eigenvalues via G = D Sz D
    G = (sk[:, None] * Sz) * sk[None, :]
    e, W = np.linalg.eigh(0.5 * (G + G.T))
    evecs = np.empty((d, d))
    evecs[:, :k] = Vk @ W
    evals = np.zeros(d)
    evals[:k] = e
    if k < d:
        evecs[:, k:] = V[:, ~keep]
    center = mean + Vk @ (sk * cz)
    floor = CLIP * float(max(e.max(), 0.0))
    if floor <= 0:
        return _fit_point(p)
    log_det_exact = None
    if k == d:
        sign, ldz = np.linalg.slogdet(Sz)
        if sign > 0:
            log_det_exact = float(ldz) + float(np.sum(np.log(lam[keep])))
    A, shape, logvol = _finalize(p, center, evals, evecs, floor, log_det_exact)
    if not conv:
        warnings.warn(f"mvee_fit: stopping rule not met after {its} iterations "
                      f"(max omega/(k+1) = {ratio:.3g}, tol = {tol:g})", RuntimeWarning,
                      stacklevel=2)
    return MVEEFit(center, A, shape, logvol, rank=k, method="khachiyan", iterations=its,
                   newton_steps=newton, n_points=n, n_candidates=int(Zc.shape[0]),
                   converged=conv, max_omega_ratio=ratio)


def mvee(points, tol: float = 1e-6, **kwargs):
    r"""Minimum-volume enclosing ellipsoid ``{x : (x - c)^T A (x - c) <= 1}``.

    See :func:`mvee_fit` for the algorithm, the stopping rule
    (``max_i q_i^T X(u)^{-1} q_i <= (1 + tol)(k + 1)``), the 1e-12 jitter / eigenvalue
    clipping and the ``n <= d`` fallback (``app:impl``).

    Returns
    -------
    center : ndarray, shape (d,)
    A : ndarray, shape (d, d)

    Notes
    -----
    For a rank-deficient shell ``A`` has condition number ~1e12 (clipped thin axes),
    so a quadratic form evaluated with the dense ``A`` is accurate only to ~1e-4
    relative; use ``mvee_fit(points).shape`` (= ``A^{-1}``) in its eigenbasis instead.
    """
    fit = mvee_fit(points, tol, **kwargs)
    return fit.center, fit.A


def mvee_log_volume(points, tol: float = 1e-6, **kwargs) -> float:
    r"""``log Vol_MVEE = log omega_d - 0.5 log det A``, ``omega_d = pi^{d/2} / Gamma(d/2+1)``.

    Computed in the log domain (no overflow / underflow for thin or high-dimensional
    shells).  See :func:`mvee_fit`.
    """
    return mvee_fit(points, tol, **kwargs).log_volume


def mvee_volume(points, tol: float = 1e-6, **kwargs) -> float:
    r"""MVEE volume :math:`\omega_d / \sqrt{\det A}` (``eq:shell-measure``).

    ``= exp(mvee_log_volume(points, tol))``; finite and positive for every non-empty
    finite point set (rank-deficient sets get clipped thin axes, see :func:`mvee_fit`).
    """
    return float(np.exp(mvee_log_volume(points, tol, **kwargs)))


def _khachiyan_plain(points, tol: float = 1e-6, max_iter: int = 10_000_000):
    r"""Plain Khachiyan (1996) reference: no hull, no whitening, no away steps.

    Uniform start ``u = 1/n``; forward Frank-Wolfe steps toward ``argmax omega`` with
    the exact line search ``alpha = (omega_j - (d+1)) / ((d+1)(omega_j - 1))``;
    ``X(u)^{-1}`` maintained by Sherman-Morrison and recomputed from ``u`` (Cholesky)
    every 1000 iterations and before the stopping rule
    ``max omega <= (1 + tol)(d + 1)`` is accepted.  The ellipsoid
    ``c = sum u x``, ``A = (d sum u (x - c)(x - c)^T)^{-1}`` is finally scaled so the
    farthest point lies on its boundary (the same convention as :func:`mvee_fit`).
    Requires affinely full-rank points (``n >= d + 1``).  Iteration counts grow like
    ``1/tol`` (about 1e6 at ``tol = 1e-6``), hence it is a test / benchmark oracle only.

    Returns
    -------
    center : (d,), A : (d, d), log_volume : float, iterations : int
    """
    p = _as_points(points)
    n, d = p.shape
    if n < d + 1:
        raise ValueError("points must contain at least d + 1 points for the plain reference")
    n1 = d + 1
    Q = np.hstack([p, np.ones((n, 1))])
    u = np.full(n, 1.0 / n)

    def fresh():
        X = (Q.T * u) @ Q
        L = np.linalg.cholesky(X)
        Li = np.linalg.inv(L)
        Mf = Li.T @ Li
        return Mf, np.sum((Q @ Li.T) ** 2, axis=1)

    M, w = fresh()
    it = since = 0
    thresh = (1.0 + tol) * n1
    while it < max_iter:
        j = int(np.argmax(w))
        wj = float(w[j])
        if wj <= thresh:
            if since == 0:
                break
            M, w = fresh()
            since = 0
            continue
        a = (wj - n1) / (n1 * (wj - 1.0))
        b = a / (1.0 - a)
        Mq = M @ Q[j]
        g = Q @ Mq
        f = b / (1.0 + b * wj)
        M = (M - f * np.outer(Mq, Mq)) / (1.0 - a)
        w = (w - f * g * g) / (1.0 - a)
        u *= 1.0 - a
        u[j] += a
        it += 1
        since += 1
        if since >= 1000:
            M, w = fresh()
            since = 0
    c = p.T @ u
    z = p - c
    Sigma = (z.T * u) @ z
    A = np.linalg.inv(d * Sigma)
    gamma = float(np.max(np.einsum("ij,jk,ik->i", z, A, z)))
    A = A / gamma
    sign, ld = np.linalg.slogdet(A)
    logvol = _log_unit_ball_volume(d) - 0.5 * ld
    return c, 0.5 * (A + A.T), float(logvol), it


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
    p = _as_points(points)
    d = p.shape[1]
    return 0.5 * (d * math.log(2 * math.pi * math.e) + _clipped_cov_logdet(p, ddof=1))


def shell_measure(points, measure: str = "mvee", *, tol: float = 1e-6, log: bool = False) -> float:
    r"""Cross-sectional measure of one shell (``eq:shell-measure``, ``def:detrend``).

    * ``'mvee'``: :math:`\mathrm{Vol}_{\mathrm{MVEE}}` (:func:`mvee_volume`).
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
    p = _as_points(points)
    if measure == "cardinality":
        return math.log(p.shape[0]) if log else float(p.shape[0])
    if measure == "mvee":
        val = mvee_fit(p, tol).log_volume
    else:
        val = gaussian_entropy(p)
    return float(val) if log else float(np.exp(val))


def shell_profile(radial, space, edges, *, measure: str = "mvee", min_pts: int = 8,
                  tol: float = 1e-6, log: bool = False) -> np.ndarray:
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

    Returns
    -------
    ndarray, shape (bins,)
    """
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {MEASURES}, got {measure!r}")
    min_pts = _check_int(min_pts, "min_pts", 1)
    r = _as_radial(radial)
    sp = _as_space(space, r)
    if sp.shape[1] < 1:
        raise ValueError("space must have at least one column")
    e = _as_edges(edges)
    nb = e.size - 1
    idx = shell_assign(r, e)
    inside = idx >= 0
    if not np.all(np.isfinite(sp[inside])):
        raise ValueError("space must be finite on every node that falls in a shell")
    out = np.full(nb, np.nan)
    order = np.argsort(idx, kind="stable")
    counts = np.bincount(idx[inside], minlength=nb)
    starts = np.searchsorted(idx[order], np.arange(nb), side="left")
    for b in range(nb):
        c = counts[b]
        if c < min_pts:
            continue
        rows = order[starts[b]:starts[b] + c]
        out[b] = shell_measure(sp[rows], measure, tol=tol, log=log)
    return out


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
    sigma = _check_positive_float(sigma_bins, "sigma_bins")
    truncate = _check_positive_float(truncate, "truncate")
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
    return _check_positive_float(bandwidth, "bandwidth")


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
    A = _as_points(a, "a")
    B = _as_points(b, "b")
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
    min_pts = _check_int(min_pts, "min_pts", 1)
    bandwidth = _check_bandwidth(bandwidth)
    r = _as_radial(radial)
    sp = _as_space(space, r)
    e = _as_edges(edges)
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
