r"""The two compiled kernels of the pipeline (numba; issue #17): the shell measure's MVEE
log-volume, and the reachability counts of clause (b)'s separation test.

**MVEE.** The algorithm of :func:`topogates.ellipsoid.mvee_fit`, step for step.

Why we write our own here. ``mvee_fit`` runs ~10^5 times per claim on 2-D shells of
40-300 points with ~13 Frank-Wolfe iterations each; its cost is the per-call overhead of
~40 numpy / LAPACK calls per iteration, not arithmetic (``benchmarks/bench_hierarchy.py``).
No library offers an MVEE without that overhead, so the same algorithm is compiled here:
whitening (covariance eigendecomposition, CLIP rank rule), the ``k = 1`` extreme pair,
the simplex shortcut, the Kumar-Yildirim start, the Wolfe-Atwood / Todd-Yildirim
iteration with Sherman-Morrison updates, refreshes every 256 iterations, the periodic
active-set Newton polish (accepted only when ``log det X(u)`` increases), the stopping
rule ``max omega <= (1 + tol)(k + 1)`` on a from-scratch ``X(u)^{-1}``, and the
finalisation (eigenvalue clipping, rescale to the farthest point, the exact log-det when
nothing was clipped). Only ``log_volume`` is returned: it is all the shell measure reads.

What differs from ``mvee_fit``, and why it does not matter:

* the small dense linear algebra is our own (cyclic Jacobi eigendecomposition, Cholesky
  inverse, Gaussian elimination with partial pivoting) instead of LAPACK, so results
  differ from ``mvee_fit`` by rounding, and on a shell where two candidates nearly tie
  the iteration may take another path. Both stop on the same certificate, so both
  volumes lie in ``[V*, V* exp((k+1) tol / 2)]`` (the ``mvee_fit`` docstring's bound) and
  agree to within that relative width (``tests/test_compiled.py`` on random, anisotropic,
  rank-deficient, tied and annular shells; ``benchmarks/bench_hierarchy.py`` measures the
  worst case, ~1e-9 of the width on null-like shells; on the PointMaze carriers' shells we
  saw up to ~5 % of it, 8e-8 in log V);
* numba is compiled without ``fastmath`` (no reassociation, no FMA contraction) and with
  ``NUMBA_CPU_NAME=generic`` (``topogates.numerics``), and no BLAS is called: the
  iteration's arithmetic (+, -, *, /, sqrt, all correctly rounded) is the same on every
  x86-64 CPU, where BLAS picks its kernels per CPU. Only the ``log`` calls go to the C
  library (glibc may pick an FMA variant): the final log-volume's (at most an ulp of it)
  and the Newton polish's ``log det`` acceptance test (``_slogdet``), where an ulp can
  decide a near tie and so the path, never the certificate the result satisfies;
* anything unusual is handed back to ``mvee_fit`` (``STATUS_FALLBACK``): ``n <= d``
  points, a shell for which ``mvee_fit`` would use the convex-hull reduction, a
  non-positive-definite moment matrix, a singular Newton system, a ``k >= 3``
  Kumar-Yildirim start (it needs an SVD), or no convergence within ``max_iter``
  (``mvee_fit`` then warns). Such a shell gets ``mvee_fit``'s value exactly.

**Separation.** Why we write our own here. ``topogates.hierarchy.shell_separation`` asks, for thousands of
shells of one carrier graph, how many outer nodes still reach the goal set once the shell
is removed. Through scipy that is a new CSR matrix and a ``connected_components`` call per
shell, plus half a dozen boolean passes over all edges; the work is O(V + E) but the
passes and allocations dominate. A graph search (depth-first) from the goal set that never
leaves the kept nodes answers the same question (the outer nodes in a component holding a
goal node are exactly those the search reaches), in one pass; the edge counts are one more
pass. Everything here is integer counting and float comparisons: the results are exactly
the scipy computation's (``tests/test_t3_hierarchy.py``: the sliced-subgraph oracle).

Both are pure functions of their arrays; numba is compiled without ``fastmath`` and with an
on-disk cache (``__pycache__``), so the first call of a fresh checkout compiles (~30 s
once), later processes load the machine code.

**numba is imported on the first kernel call, not with the module** (:func:`_kernel`).
``topogates`` imports ``shells`` and so this module; a lazy import keeps ``import
topogates``, ``verify.py --check`` and everything that never measures a shell or a
separation free of numba (and of its ~0.5 s import). The first call of any kernel imports
numba and replaces every kernel of the module by its ``njit(cache=True)`` dispatcher at
once, so kernels that call each other are compiled against dispatchers, exactly as under
module-level decorators. Without numba that call raises ``ModuleNotFoundError`` naming it
(``verify.py`` checks it first: ``audits.runner.RUN_DEPENDENCIES``); there is no silent
fallback to ``mvee_fit``, whose values differ within the certificate.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from topogates.ellipsoid import ABS_FLOOR, CLIP, HULL_MIN_POINTS, JITTER, log_unit_ball_volume

__all__ = ["mvee_log_volume_jit", "profile_mvee_jit", "STATUS_OK", "STATUS_FALLBACK", "LOG_BALL",
           "reach_mask", "edge_counts", "symmetric_adjacency"]

STATUS_OK = 0
STATUS_FALLBACK = 1
_REFRESH = 256
_MAX_ITER = 200_000
_HULL_MIN = np.array([HULL_MIN_POINTS.get(k, -1) for k in range(8)], dtype=np.int64)
LOG_BALL = np.array([log_unit_ball_volume(d) if d > 0 else 0.0 for d in range(64)])

#: the kernels' Python functions in definition order; ``_compiled`` is set once they are
#: replaced by numba dispatchers (:func:`_compile_all`)
_KERNELS: dict = {}
_compiled = False


def _kernel(func):
    """Register ``func`` as a kernel: the module global is a stub until the first call of
    any kernel, which compiles them all (:func:`_compile_all`) and calls the dispatcher."""
    _KERNELS[func.__name__] = func

    @functools.wraps(func)
    def stub(*args):
        _compile_all()
        return globals()[func.__name__](*args)
    stub.lazy_kernel = True
    return stub


def _compile_all() -> None:
    """Import numba and bind every kernel name to ``njit(cache=True)`` of its function
    (dispatchers compile per signature on their first call; callees resolve to the
    dispatchers through the module globals)."""
    global _compiled
    if _compiled:
        return
    try:
        from numba import njit
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            f"topogates.compiled: the compiled kernels need numba ({exc}); install it with "
            "`pip install numba==0.68.1` (or `pip install -e .`)", name="numba") from exc
    g = globals()
    for name, func in _KERNELS.items():
        g[name] = njit(cache=True)(func)
    _compiled = True


# ------------------------------------------------------------------ small dense linear algebra
@_kernel
def _mm(A, B):
    """A @ B as plain loops (a fixed summation order; no BLAS, whose kernels differ per CPU)."""
    n, k = A.shape
    m = B.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for l in range(k):
            a = A[i, l]
            for j in range(m):
                out[i, j] += a * B[l, j]
    return out


@_kernel
def _mv(A, x):
    n, k = A.shape
    out = np.zeros(n)
    for i in range(n):
        t = 0.0
        for l in range(k):
            t += A[i, l] * x[l]
        out[i] = t
    return out


@_kernel
def _jacobi_eigh(A):
    """Eigen-decomposition of a small symmetric matrix, ascending (cyclic Jacobi)."""
    n = A.shape[0]
    a = A.copy()
    V = np.eye(n)
    for _sweep in range(100):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off == 0.0:
            break
        scale = 0.0
        for i in range(n):
            scale += a[i, i] * a[i, i]
        if off <= 1e-36 * scale:
            break
        for p in range(n):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                if theta >= 0.0:
                    t = 1.0 / (theta + math.sqrt(1.0 + theta * theta))
                else:
                    t = -1.0 / (-theta + math.sqrt(1.0 + theta * theta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    w = np.empty(n)
    for i in range(n):
        w[i] = a[i, i]
    order = np.argsort(w, kind="mergesort")
    return w[order], V[:, order]


@_kernel
def _chol_inverse(X):
    """(X^{-1}, ok) for a symmetric positive definite X (Cholesky); ok False otherwise."""
    n = X.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = X[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            t = X[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    Li = np.zeros((n, n))
    for i in range(n):
        Li[i, i] = 1.0 / L[i, i]
        for j in range(i):
            t = 0.0
            for k in range(j, i):
                t -= L[i, k] * Li[k, j]
            Li[i, j] = t / L[i, i]
    M = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            t = 0.0
            for k in range(i, n):
                t += Li[k, i] * Li[k, j]
            M[i, j] = t
            M[j, i] = t
    return M, True


@_kernel
def _lu(A):
    """In-place-free LU with partial pivoting: (LU, perm, sign, ok); ok False on a zero pivot."""
    n = A.shape[0]
    a = A.copy()
    perm = np.arange(n)
    sign = 1.0
    for k in range(n):
        p = k
        best = abs(a[k, k])
        for i in range(k + 1, n):
            v = abs(a[i, k])
            if v > best:
                best, p = v, i
        if best == 0.0:
            return a, perm, 0.0, False
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            perm[k], perm[p] = perm[p], perm[k]
            sign = -sign
        piv = a[k, k]
        for i in range(k + 1, n):
            f = a[i, k] / piv
            a[i, k] = f
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]
    return a, perm, sign, True


@_kernel
def _lu_solve(a, perm, b):
    n = a.shape[0]
    x = np.empty(n)
    for i in range(n):
        x[i] = b[perm[i]]
    for i in range(n):
        t = x[i]
        for j in range(i):
            t -= a[i, j] * x[j]
        x[i] = t
    for i in range(n - 1, -1, -1):
        t = x[i]
        for j in range(i + 1, n):
            t -= a[i, j] * x[j]
        x[i] = t / a[i, i]
    return x


@_kernel
def _inv(A):
    """(A^{-1}, ok) by LU with partial pivoting; ok False on an exactly zero pivot (LAPACK's rule)."""
    n = A.shape[0]
    a, perm, _s, ok = _lu(A)
    out = np.empty((n, n))
    if not ok:
        return out, False
    e = np.zeros(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        out[:, j] = _lu_solve(a, perm, e)
    return out, True


@_kernel
def _slogdet(A):
    a, _perm, sign, ok = _lu(A)
    if not ok:
        return 0.0, -np.inf
    ld = 0.0
    for i in range(A.shape[0]):
        v = a[i, i]
        if v < 0.0:
            sign = -sign
        ld += math.log(abs(v))
    return sign, ld


# ------------------------------------------------------------------ the iteration
@_kernel
def _moment(Q, u):
    m, n1 = Q.shape
    X = np.zeros((n1, n1))
    for i in range(m):
        ui = u[i]
        if ui == 0.0:
            continue
        for r in range(n1):
            qr = Q[i, r] * ui
            for c in range(n1):
                X[r, c] += qr * Q[i, c]
    return X


@_kernel
def _inverse_and_omega(Q, u):
    m, n1 = Q.shape
    X = _moment(Q, u)
    for i in range(n1):
        X[i, i] += JITTER
    M, ok = _chol_inverse(X)
    w = np.empty(m)
    if not ok:
        return M, w, False
    for i in range(m):
        t = 0.0
        for r in range(n1):
            s = 0.0
            for c in range(n1):
                s += M[r, c] * Q[i, c]
            t += Q[i, r] * s
        w[i] = t
    return M, w, True


@_kernel
def _log_det_X(Q, u):
    sign, ld = _slogdet(_moment(Q, u))
    return ld if sign > 0 else -np.inf


@_kernel
def _newton_polish(Q, u, tol, max_steps=12):
    """Port of ``topogates.ellipsoid._newton_polish``; status FALLBACK where it would call lstsq."""
    n1 = Q.shape[1]
    u = u.copy()
    f0 = _log_det_X(Q, u)
    f = f0
    steps = 0
    for _ in range(max_steps):
        S = np.flatnonzero(u > 0)
        s = S.size
        QS = Q[S]
        X = _moment(QS, u[S])
        M, ok = _inv(X)
        if not ok:
            break
        K = _mm(_mm(QS, M), QS.T)
        g = np.empty(s)
        dev = 0.0
        for i in range(s):
            g[i] = K[i, i]
            dev = max(dev, abs(g[i] - n1))
        if dev <= 0.1 * tol * n1:
            break
        kkt = np.zeros((s + 1, s + 1))
        for i in range(s):
            for j in range(s):
                kkt[i, j] = -(K[i, j] * K[i, j])
            kkt[i, s] = -1.0
            kkt[s, i] = 1.0
        rhs = np.zeros(s + 1)
        for i in range(s):
            rhs[i] = -g[i]
        a, perm, _sg, ok = _lu(kkt)
        if not ok:
            return u, steps, False, STATUS_FALLBACK
        sol = _lu_solve(a, perm, rhs)
        D = sol[:s].copy()
        D -= np.sum(D) / s
        t, block, jb = 1.0, -1, 0
        best = np.inf
        for i in range(s):
            if D[i] < 0:
                r = -u[S[i]] / D[i]
                if r < best:
                    best, jb = r, i
        if best < 1.0:
            t, block = best, S[jb]
        accepted = False
        for _bt in range(30):
            trial = u.copy()
            for i in range(s):
                trial[S[i]] += t * D[i]
            if block >= 0:
                trial[block] = 0.0
            for i in range(trial.size):
                if trial[i] < 0:
                    trial[i] = 0.0
            trial /= np.sum(trial)
            ft = _log_det_X(Q, trial)
            if ft >= f:
                u, f, accepted = trial, ft, True
                break
            t *= 0.5
            block = -1
        if not accepted:
            break
        steps += 1
    return u, steps, f > f0, STATUS_OK


@_kernel
def _wa_ty(Z, u, tol, max_iter):
    """Port of ``topogates.ellipsoid._wa_ty`` (polish on, refresh 256): (u, converged, status)."""
    m, k = Z.shape
    n1 = k + 1
    Q = np.empty((m, n1))
    Q[:, :k] = Z
    Q[:, k] = 1.0
    M, w, ok = _inverse_and_omega(Q, u)
    if not ok:
        return u, False, STATUS_FALLBACK
    supp = u > 0
    thresh = (1.0 + tol) * n1
    it = 0
    since_fresh = 0
    next_polish = 16
    polish_tries = 0
    while True:
        jp = int(np.argmax(w))
        wp = w[jp]
        if wp <= thresh:
            if since_fresh == 0:
                return u, True, STATUS_OK
            M, w, ok = _inverse_and_omega(Q, u)
            if not ok:
                return u, False, STATUS_FALLBACK
            since_fresh = 0
            continue
        if it >= max_iter:
            return u, False, STATUS_FALLBACK
        if it >= next_polish and polish_tries < 24:
            polish_tries += 1
            next_polish = it + 16
            u_new, _st, improved, status = _newton_polish(Q, u, tol)
            if status != STATUS_OK:
                return u, False, STATUS_FALLBACK
            if improved:
                u = u_new
                supp = u > 0
                M, w, ok = _inverse_and_omega(Q, u)
                if not ok:
                    return u, False, STATUS_FALLBACK
                since_fresh = 0
                continue
        jm = -1
        wm = np.inf
        for i in range(m):
            if supp[i] and w[i] < wm:
                wm, jm = w[i], i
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
        if den <= 1e-12:
            M, w, ok = _inverse_and_omega(Q, u)
            if not ok:
                return u, False, STATUS_FALLBACK
            since_fresh = 0
            it += 1
            continue
        Mq = np.empty(n1)
        for r in range(n1):
            s = 0.0
            for c in range(n1):
                s += M[r, c] * Q[j, c]
            Mq[r] = s
        f = b / den
        sc = 1.0 / (1.0 - a)
        for r in range(n1):
            for c in range(n1):
                M[r, c] = (M[r, c] - Mq[r] * Mq[c] * f) * sc
        for i in range(m):
            g = 0.0
            for c in range(n1):
                g += Q[i, c] * Mq[c]
            w[i] = (w[i] - g * f * g) * sc
        u *= 1.0 - a
        u[j] += a
        if drop:
            u[j] = 0.0
            supp[j] = False
        elif a > 0:
            supp[j] = True
        it += 1
        since_fresh += 1
        if since_fresh >= _REFRESH:
            M, w, ok = _inverse_and_omega(Q, u)
            if not ok:
                return u, False, STATUS_FALLBACK
            since_fresh = 0


@_kernel
def _ky_init(Z):
    """Kumar-Yildirim start for k <= 2 (k = 2: the unit vector orthogonal to the first
    extreme difference, whose sign does not change the chosen pair); (u, ok)."""
    m, k = Z.shape
    u = np.zeros(m)
    if k > 2:
        return u, False
    hi, lo = int(np.argmax(Z[:, 0])), int(np.argmin(Z[:, 0]))
    chosen = [hi, lo]
    if k == 2:
        dx, dy = Z[hi, 0] - Z[lo, 0], Z[hi, 1] - Z[lo, 1]
        proj = -dy * Z[:, 0] + dx * Z[:, 1]
        chosen.append(int(np.argmax(proj)))
        chosen.append(int(np.argmin(proj)))
    idx = np.unique(np.array(chosen))
    for i in idx:
        u[i] = 1.0 / idx.size
    return u, True


@_kernel
def _point_logvol(d):
    return LOG_BALL[d] + 0.5 * d * math.log(ABS_FLOOR)


@_kernel
def _logvol(p, tol, max_iter):
    """(log volume, status) of the MVEE of the rows of ``p`` (``mvee_fit``'s algorithm)."""
    n, d = p.shape
    if n <= d or d >= LOG_BALL.size:
        return np.nan, STATUS_FALLBACK
    mean = np.zeros(d)
    for i in range(n):
        for c in range(d):
            mean[c] += p[i, c]
    mean /= n
    z0 = p - mean
    cov = _mm(z0.T, z0) / n
    lam, V = _jacobi_eigh(cov)
    lmax = lam[-1]
    if lmax <= 0:
        return _point_logvol(d), STATUS_OK
    keep = lam > CLIP * lmax
    k = int(np.sum(keep))
    kidx = np.flatnonzero(keep)
    Vk = np.ascontiguousarray(V[:, kidx])
    sk = np.sqrt(lam[kidx])
    Z = _mm(z0, Vk) / sk
    if k == 1:
        a0, a1 = int(np.argmin(Z[:, 0])), int(np.argmax(Z[:, 0]))
        cand = np.unique(np.array([a0, a1]))
        Zc = np.ascontiguousarray(Z[cand])
    else:
        if k < _HULL_MIN.size and _HULL_MIN[k] > 0 and n >= _HULL_MIN[k]:
            return np.nan, STATUS_FALLBACK
        Zc = Z
    mc = Zc.shape[0]
    if mc == k + 1:
        u = np.full(k + 1, 1.0 / (k + 1))
    else:
        u0, ok = _ky_init(Zc)
        if not ok:
            return np.nan, STATUS_FALLBACK
        u, conv, status = _wa_ty(Zc, u0, tol, max_iter)
        if status != STATUS_OK or not conv:
            return np.nan, STATUS_FALLBACK
    cz = _mv(Zc.T, u)
    dz = Zc - cz
    Sz = np.zeros((k, k))
    for i in range(mc):
        for r in range(k):
            t = dz[i, r] * u[i]
            for c in range(k):
                Sz[r, c] += t * dz[i, c]
    Sz *= k
    G = np.empty((k, k))
    for r in range(k):
        for c in range(k):
            G[r, c] = sk[r] * Sz[r, c] * sk[c]
    G = 0.5 * (G + G.T)
    e, W = _jacobi_eigh(G)
    evecs = np.empty((d, d))
    evecs[:, :k] = _mm(Vk, W)
    evals = np.zeros(d)
    evals[:k] = e
    if k < d:
        nidx = np.flatnonzero(~keep)
        for jj in range(nidx.size):
            evecs[:, k + jj] = V[:, nidx[jj]]
    center = mean + _mv(Vk, sk * cz)
    floor = CLIP * max(e.max(), 0.0)
    if floor <= 0:
        return _point_logvol(d), STATUS_OK
    has_exact = False
    log_det_exact = 0.0
    if k == d:
        sign, ldz = _slogdet(Sz)
        if sign > 0:
            has_exact = True
            log_det_exact = ldz
            for i in range(d):
                log_det_exact += math.log(lam[i])
    s = np.empty(d)
    clipped = False
    for i in range(d):
        s[i] = max(evals[i], floor)
        if evals[i] < floor:
            clipped = True
    proj = _mm(p - center, evecs)
    gamma = -np.inf
    for i in range(n):
        t = 0.0
        for c in range(d):
            t += proj[i, c] * proj[i, c] / s[c]
        gamma = max(gamma, t)
    if not np.isfinite(gamma) or gamma <= 0:
        gamma = 1.0
    if clipped or not has_exact:
        ls = 0.0
        for i in range(d):
            ls += math.log(s[i] * gamma)
    else:
        ls = log_det_exact + d * math.log(gamma)
    return LOG_BALL[d] + 0.5 * ls, STATUS_OK


@_kernel
def _profile(sp, order, starts, counts, min_pts, tol, max_iter, out, status):
    for b in range(counts.size):
        c = counts[b]
        if c < min_pts:
            continue
        rows = order[starts[b]:starts[b] + c]
        out[b], status[b] = _logvol(np.ascontiguousarray(sp[rows]), tol, max_iter)


# ------------------------------------------------------------------ entry points
def mvee_log_volume_jit(p: np.ndarray, tol: float) -> tuple[float, int]:
    """(log volume, status) for one checked (n, d) float64 point array."""
    v, st = _logvol(np.ascontiguousarray(p, dtype=np.float64), float(tol), _MAX_ITER)
    return float(v), int(st)


def profile_mvee_jit(sp: np.ndarray, order: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                     min_pts: int, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Log volumes of every shell with >= ``min_pts`` rows (``rows = order[starts[b]:starts[b] +
    counts[b]]``), NaN elsewhere, and a status per shell (``STATUS_FALLBACK``: recompute with
    ``mvee_fit``)."""
    nb = counts.size
    out = np.full(nb, np.nan)
    status = np.zeros(nb, dtype=np.int64)
    _profile(np.ascontiguousarray(sp, dtype=np.float64), np.ascontiguousarray(order, dtype=np.int64),
             np.ascontiguousarray(starts, dtype=np.int64), np.ascontiguousarray(counts, dtype=np.int64),
             int(min_pts), float(tol), _MAX_ITER, out, status)
    return out, status


# ------------------------------------------------------------------ separation (topogates.hierarchy)
def symmetric_adjacency(n: int, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR (indptr, indices) of the undirected graph with edges (u[i], v[i]), both directions."""
    src = np.concatenate([u, v]).astype(np.int64)
    dst = np.concatenate([v, u]).astype(np.int64)
    order = np.lexsort((dst, src))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
    return indptr, dst[order]


@_kernel
def reach_mask(indptr, indices, keep, goal):
    """The nodes reached from the goal nodes by paths inside ``keep`` (a bool mask); the
    separation test counts ``(reach_mask(...) & outer).sum()``, so one search of the class
    subgraph serves every shell of a route class."""
    n = keep.size
    seen = np.zeros(n, np.bool_)
    stack = np.empty(n, np.int64)
    top = 0
    for g in range(n):
        if goal[g] and keep[g]:
            seen[g] = True
            stack[top] = g
            top += 1
    while top > 0:
        top -= 1
        x = stack[top]
        for e in range(indptr[x], indptr[x + 1]):
            y = indices[e]
            if keep[y] and not seen[y]:
                seen[y] = True
                stack[top] = y
                top += 1
    return seen


@_kernel
def edge_counts(u, v, w, r, in_cls, lo, hi, width):
    """(class edges, edges jumping [lo, hi), class edges longer than ``width``)."""
    both = 0
    jump = 0
    longer = 0
    for e in range(u.size):
        a = u[e]
        b = v[e]
        if in_cls[a] and in_cls[b]:
            both += 1
            ra = r[a]
            rb = r[b]
            if (ra >= hi and rb < lo) or (rb >= hi and ra < lo):
                jump += 1
            if w[e] > width:
                longer += 1
    return both, jump, longer
