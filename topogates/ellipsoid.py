r"""The minimum-volume enclosing ellipsoid (MVEE) of a point set, in the log domain.

Paper: ``eq:shell-measure`` (the shell measure ``mu(rho) = Vol_MVEE(psi(S(rho)))``),
``app:impl`` ("MVEE on rank-deficient shells": Khachiyan's Frank-Wolfe iteration,
tolerance 1e-6, explicit 1e-12 jitter and eigenvalue clipping, and a regularized
covariance ellipsoid for shells with fewer points than dimensions).

Definition.  For points ``x_1..x_n`` in ``R^d`` the MVEE is
``{x : (x - c)^T A (x - c) <= 1}`` minimizing ``-log det A`` subject to every point
inside; its volume is ``omega_d / sqrt(det A)``, ``omega_d = pi^{d/2} / Gamma(d/2 + 1)``.
It is solved through the dual ``max_{u in simplex} log det X(u)``,
``X(u) = sum_i u_i q_i q_i^T``, ``q_i = (x_i, 1)``.  :mod:`topogates.shells` uses it as
one of the shell measures (``shell_measure(points, "mvee")``).

Conventions fixed here that the paper leaves open (each is repeated in the docstring
of the function that implements it):

* **Stopping rule**: with lifted points ``q_i = (x_i, 1)``, weights ``u`` on the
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
* **Fallback** (``app:impl``): ``n <= d`` points -> regularized covariance ellipsoid;
  no spread at all -> a ball of radius ``sqrt(ABS_FLOOR)``.

:func:`_khachiyan_plain` is the plain Khachiyan (1996) reference (a test and benchmark
oracle, not used by the pipeline).  The floors ``CLIP`` / ``ABS_FLOOR`` are shared with
:mod:`topogates.shells` and :mod:`topogates.jschannel`, which import them from here; the
input checks (``as_points``, ``to_int``, ``to_positive_float``) live in
:mod:`topogates.checks`.

The module is named ``ellipsoid``, not ``mvee``: ``topogates.mvee`` is the function the
package re-exports, and a submodule of the same name would be shadowed by it.

Only numpy and scipy are imported.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack as _lapack
from scipy.special import gammaln

from topogates.checks import as_points, to_int, to_positive_float

__all__ = ["mvee", "mvee_volume", "mvee_log_volume", "mvee_fit", "MVEEFit"]

#: Relative ridge added to the whitened moment matrix X(u) (``app:impl``: "1e-12 jitter").
JITTER = 1e-12
#: Relative eigenvalue floor (``app:impl``: "eigenvalue clipping"): eigenvalues of a
#: covariance / shape matrix below ``CLIP * lambda_max`` are treated as null / clipped.
CLIP = 1e-12
#: Absolute eigenvalue floor (squared units of the input) used only when a point set
#: has no spread at all (a single point, or all points identical).
ABS_FLOOR = 1e-12


# ----------------------------------------------------------------------------------
# dense linear algebra without the wrappers' per-call overhead (issue #17)
# ----------------------------------------------------------------------------------
# The MVEE runs ~10^5 times per claim on 3 x 3 moment matrices, where the Python layers
# of ``np.linalg`` / ``scipy.linalg`` cost more than LAPACK itself.  The helpers below call
# the *same* LAPACK kernels (numpy's ``_umath_linalg`` gufuncs, scipy's f2py ``dpotrf`` /
# ``dpotrs``) with the same arguments and the same error handling as the public
# functions, so every result is bit-identical (tests/test_ellipsoid.py checks it against
# the public functions; ``benchmarks/bench_hierarchy.py`` against the previous code).
try:  # numpy >= 2: private module of np.linalg; otherwise fall back to the public API
    from numpy.linalg import _umath_linalg as _UL
    from numpy.linalg._linalg import (_raise_linalgerror_eigenvalues_nonconvergence as _ERR_EIG,
                                      _raise_linalgerror_singular as _ERR_SING,
                                      _raise_linalgerror_svd_nonconvergence as _ERR_SVD)
except ImportError:  # pragma: no cover - other numpy layouts
    _UL = None
_POTRF, _POTRS = _lapack.dpotrf, _lapack.dpotrs


def _is_f64_2d(a) -> bool:
    return type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2


def _eigh(a):
    """``np.linalg.eigh(a)`` (UPLO='L') for a real float64 matrix: (w, v)."""
    if _UL is None or not _is_f64_2d(a):
        return np.linalg.eigh(a)
    with np.errstate(call=_ERR_EIG, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _UL.eigh_lo(a, signature="d->dd")


def _inv(a):
    """``np.linalg.inv(a)`` for a real float64 matrix (LinAlgError when singular)."""
    if _UL is None or not _is_f64_2d(a):
        return np.linalg.inv(a)
    with np.errstate(call=_ERR_SING, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _UL.inv(a, signature="d->d")


def _solve1(a, b):
    """``np.linalg.solve(a, b)`` for a real float64 matrix and a 1-D float64 ``b``."""
    if _UL is None or not _is_f64_2d(a) or type(b) is not np.ndarray or b.dtype != np.float64 or b.ndim != 1:
        return np.linalg.solve(a, b)
    with np.errstate(call=_ERR_SING, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _UL.solve1(a, b, signature="dd->d")


def _slogdet(a):
    """``np.linalg.slogdet(a)`` for a real float64 matrix: (sign, logdet) as numpy scalars."""
    if _UL is None or not _is_f64_2d(a):
        return tuple(np.linalg.slogdet(a))
    return _UL.slogdet(a, signature="d->dd")


def _svd_full(a):
    """``np.linalg.svd(a, full_matrices=True)`` for a real float64 matrix: (u, s, vh)."""
    if _UL is None or not _is_f64_2d(a):
        return tuple(np.linalg.svd(a, full_matrices=True))
    with np.errstate(call=_ERR_SVD, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _UL.svd_f(a, signature="d->ddd")


def _cho_inverse(X: np.ndarray) -> np.ndarray:
    """``cho_solve(cho_factor(X, lower=True), I)`` (scipy, check_finite=False): the same
    ``dpotrf`` / ``dpotrs`` calls; ``np.linalg.LinAlgError`` when X is not positive definite."""
    c, info = _POTRF(X, lower=1, overwrite_a=0, clean=0)
    if info > 0:
        raise np.linalg.LinAlgError(f"{info}-th leading minor of the array is not positive definite")
    if info < 0:
        raise ValueError(f'LAPACK reported an illegal value in {-info}-th argument on entry to "POTRF".')
    x, info = _POTRS(c, np.eye(X.shape[0]), lower=1, overwrite_b=0)
    if info != 0:
        raise ValueError(f"illegal value in {-info}th argument of internal potrs")
    return x


def log_unit_ball_volume(d: int) -> float:
    r"""``log omega_d`` with ``omega_d = pi^{d/2} / Gamma(d/2 + 1)``."""
    return 0.5 * d * math.log(math.pi) - float(gammaln(0.5 * d + 1.0))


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
    logvol = log_unit_ball_volume(d) + 0.5 * logdet_shape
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
    evals, evecs = _eigh(cov)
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
    logvol = log_unit_ball_volume(d) + 0.5 * d * math.log(ABS_FLOOR)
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
        if i == 0:  # b = e_1: Z @ b is exactly Z[:, 0] (Z is finite)
            proj = Z[:, 0]
        else:
            _, _, vt = _svd_full(diffs)
            proj = Z @ vt[i]
        hi, lo = int(proj.argmax()), int(proj.argmin())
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
    X.flat[::n1 + 1] += JITTER
    try:
        M = _cho_inverse(X)
    except np.linalg.LinAlgError:
        M = np.linalg.pinv(X, hermitian=True)
    M = 0.5 * (M + M.T)
    omega = np.einsum("ij,jk,ik->i", Q, M, Q)
    return M, omega


def _log_det_X(Q: np.ndarray, u: np.ndarray) -> float:
    X = (Q.T * u) @ Q
    sign, ld = _slogdet(X)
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
        S = (u > 0).nonzero()[0]
        s = S.size
        QS = Q[S]
        X = (QS.T * u[S]) @ QS
        try:
            M = _inv(X)
        except np.linalg.LinAlgError:
            break
        K = QS @ M @ QS.T
        g = K.diagonal().copy()
        if np.abs(g - n1).max() <= 0.1 * tol * n1:
            break
        H = -(K * K)
        kkt = np.zeros((s + 1, s + 1))
        kkt[:s, :s] = H
        kkt[:s, s] = -1.0
        kkt[s, :s] = 1.0
        rhs = np.concatenate([-g, [0.0]])
        try:
            sol = _solve1(kkt, rhs)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
        D = sol[:s]
        D -= np.add.reduce(D) / s  # = D.mean(): exact feasibility of sum(u) = 1
        neg = D < 0
        t, block = 1.0, -1
        if neg.any():
            ratios = -u[S][neg] / D[neg]
            jb = int(ratios.argmin())
            if ratios[jb] < 1.0:
                t, block = float(ratios[jb]), int(S[neg.nonzero()[0][jb]])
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
        # M <- (M - f (Mq Mq^T)) sc and w <- (w - (f g) g) sc, the same operations in place
        t = np.multiply.outer(Mq, Mq)
        t *= f
        M = np.subtract(M, t, out=t)
        M *= sc
        h = g * f
        h *= g
        w = np.subtract(w, h, out=h)
        w *= sc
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
HULL_MIN_POINTS = {2: 1500, 3: 2500, 4: 10000}


def _use_hull(k: int, n: int, hull) -> bool:
    if isinstance(hull, str):
        if hull != "auto":
            raise ValueError(f"hull must be 'auto', True or False, got {hull!r}")
        return k in HULL_MIN_POINTS and n >= HULL_MIN_POINTS[k]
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
    p = as_points(points)
    tol = to_positive_float(tol, "tol")
    max_iter = to_int(max_iter, "max_iter", 1)
    n, d = p.shape
    if n <= d:
        return _fit_covariance_ellipsoid(p)
    mean = p.mean(axis=0)
    z0 = p - mean
    cov = z0.T @ z0 / n
    lam, V = _eigh(cov)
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
    e, W = _eigh(0.5 * (G + G.T))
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
        sign, ldz = _slogdet(Sz)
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
    p = as_points(points)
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
    logvol = log_unit_ball_volume(d) - 0.5 * ld
    return c, 0.5 * (A + A.T), float(logvol), it
