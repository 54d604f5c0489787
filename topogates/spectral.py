r"""The Jacobian activity spectrum of ψθ and the effective dimension m̂_eff (numpy only).

Paper: ``def:jac`` (eq. ``eq:gpsi``), ``thm:t4``, ``open:t4``.

Definitions (``def:jac``). With J_ψ(x) = Dψθ(x) ∈ ℝ^{m×D} (the Jacobians of
:func:`topogates.embedding.jacobians`, a (P, m, D) array), the activity spectrum matrix
is G_ψ = E_x[J_ψ(x) J_ψ(x)ᵀ] ∈ ℝ^{m×m} with eigenvalues λ_1 ≥ … ≥ λ_m ≥ 0, its sample
version Ĝ_ψ = (1/P) Σ_i J_i J_iᵀ, and the effective-dimension estimate
m̂_eff = #{i : λ̂_i > λ₊}, λ₊ a threshold estimate of the noise-bulk upper edge (the
paper uses the Marchenko–Pastur edge σ²(1 + √γ)², ``open:t4`` (iii)). ``thm:t4`` (a):
d_ψ = dim span ⋃_i Im J_ψ(x_i) (:func:`span_dimension`); (b): sampling-noise floor ε̂
(:func:`noise_floor`).

Pipeline::

    spec = activity_spectrum(J)                               # Ĝ and its eigenpairs, descending
    est  = m_eff_estimates(spec.eigenvalues, n_samples=P, J=J, groups=traj_id)

Choices made here (the paper is silent on them):

* **λ₊ estimators.** See :func:`m_eff_estimates`: the paper names the Marchenko–Pastur
  edge but not its noise variance or aspect ratio, and m̂_eff depends on both; every
  estimator is reported (:data:`ESTIMATORS`), none is privileged by this module. The
  documented default of :func:`topogates.embedding.effective_space` is ``"bulk"``,
  chosen before any measurement as the standard MP-based rank estimator.
* **Numerical zero.** Eigenvalues ≤ :data:`ZERO_RTOL` · λ̂_1 are zero (float64 Gram of
  float64 Jacobians); rank readings on the singular-value scale use √ZERO_RTOL.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ActivitySpectrum", "activity_spectrum", "gram_matrix", "span_dimension",
    "numerical_rank", "pointwise_ranks", "input_shares", "sorted_eigenvalues",
    "mp_edge", "lambda_plus_isotropic", "lambda_plus_bulk", "lambda_plus_gap",
    "noise_floor", "m_eff_estimates", "ESTIMATORS", "ZERO_RTOL",
]

#: λ₊ estimators reported by :func:`m_eff_estimates` (in this order)
ESTIMATORS = ("isotropic", "bulk", "gap", "noise_floor")

#: eigenvalues ≤ ZERO_RTOL · λ₁ are numerically zero (float64 Gram of float64 Jacobians)
ZERO_RTOL = 1e-10


# =========================================================================== the spectrum (def:jac)
def gram_matrix(J: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    r"""Ĝ = Σ_i w_i J_i J_iᵀ / Σ_i w_i (uniform weights: the sample mean of ``eq:gpsi``)."""
    J = np.asarray(J, dtype=np.float64)
    if J.ndim != 3:
        raise ValueError(f"J: expected a (P, m, D) array, got shape {J.shape}")
    if weights is None:
        return np.einsum("pad,pbd->ab", J, J, optimize=True) / J.shape[0]
    w = np.asarray(weights, dtype=np.float64)
    return np.einsum("p,pad,pbd->ab", w, J, J, optimize=True) / w.sum()


@dataclass(frozen=True, eq=False)
class ActivitySpectrum:
    r"""Ĝ_ψ = (1/P) Σ_i J_i J_iᵀ (``def:jac``) and its eigen-decomposition.

    G            (m, m)  the sample activity matrix
    eigenvalues  (m,)    λ̂_1 ≥ … ≥ λ̂_m (eigvalsh; values ≤ ZERO_RTOL·λ̂_1 reported as
                         computed, treated as zero by the estimators)
    eigenvectors (m, m)  column i belongs to λ̂_i
    P, m, D              sample size, output and input dimension
    """
    G: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    P: int
    m: int
    D: int


def activity_spectrum(J: np.ndarray) -> ActivitySpectrum:
    """Ĝ and its eigenpairs, eigenvalues in descending order (``eq:gpsi``)."""
    G = gram_matrix(J)
    G = 0.5 * (G + G.T)
    lam, vec = np.linalg.eigh(G)
    order = np.argsort(lam)[::-1]
    return ActivitySpectrum(G=G, eigenvalues=lam[order], eigenvectors=vec[:, order],
                            P=int(J.shape[0]), m=int(J.shape[1]), D=int(J.shape[2]))


def numerical_rank(eigenvalues: np.ndarray, rtol: float = ZERO_RTOL) -> int:
    """#{λ_i > rtol · λ_max} (0 for an all-zero spectrum): rank of a PSD matrix."""
    lam = np.asarray(eigenvalues, dtype=np.float64)
    top = float(lam.max(initial=0.0))
    return 0 if top <= 0 else int(np.sum(lam > rtol * top))


def span_dimension(J: np.ndarray, rtol: float = math.sqrt(ZERO_RTOL)) -> int:
    r"""d_ψ = dim span ⋃_i Im J_ψ(x_i) (``thm:t4`` (a)), computed directly: the columns of
    every J(x_i) are stacked into one m × (P·D) matrix A = [J_1 | … | J_P] and its rank is
    read off a column-pivoted QR (LAPACK geqp3): #{|R_kk| > rtol·|R_00|}.

    ``rtol`` is on the singular-value scale: Ĝ = A Aᵀ / P, so σ_k(A)²/σ_1(A)² =
    λ_k(Ĝ)/λ_1(Ĝ) and rtol = √ZERO_RTOL matches :func:`numerical_rank`'s default. This
    is an independent computation (QR of the stacked Jacobians, not an eigen-solve of Ĝ).
    """
    from scipy.linalg import qr
    J = np.asarray(J, dtype=np.float64)
    if J.ndim != 3:
        raise ValueError(f"J: expected a (P, m, D) array, got shape {J.shape}")
    A = np.transpose(J, (1, 0, 2)).reshape(J.shape[1], -1)   # (m, P·D): every column of every J_i
    if not np.any(A):
        return 0
    _, R, _ = qr(A, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    return int(np.sum(d > rtol * d[0]))


def pointwise_ranks(J: np.ndarray, rtol: float = math.sqrt(ZERO_RTOL)) -> np.ndarray:
    """rank J_ψ(x_i) for each i (singular values > rtol · the largest one at that x)."""
    s = np.linalg.svd(np.asarray(J, dtype=np.float64), compute_uv=False)
    top = s[:, :1]
    return np.sum(s > rtol * np.where(top > 0, top, np.inf), axis=1)


def input_shares(J: np.ndarray, spectrum: ActivitySpectrum, k: int | None = None) -> np.ndarray:
    r"""Which input dimensions each eigenvector of Ĝ draws on: a (k, D) array

    .. math:: \text{share}_{i,d} = \frac{E[(J(x)^\top u_i)_d^2]}{λ_i},\qquad
              \sum_d \text{share}_{i,d} = \frac{u_i^\top Ĝ u_i}{λ_i} = 1,

    u_i the i-th eigenvector (rows of zero eigenvalues are 0)."""
    k = spectrum.m if k is None else int(k)
    U = spectrum.eigenvectors[:, :k]                               # (m, k)
    proj = np.einsum("pad,ak->pkd", np.asarray(J, dtype=np.float64), U, optimize=True)
    e = np.mean(proj ** 2, axis=0)                                 # (k, D)
    lam = spectrum.eigenvalues[:k]
    tot = e.sum(axis=1)
    return np.where(lam[:, None] > 0, e / np.where(tot > 0, tot, 1.0)[:, None], 0.0)


def sorted_eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of the symmetric part of A, descending (LAPACK syevd via eigvalsh)."""
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A: expected a square matrix, got shape {A.shape}")
    return np.linalg.eigvalsh(0.5 * (A + A.T))[::-1]


# =========================================================================== λ₊ estimators
def mp_edge(sigma2: float, gamma: float) -> float:
    r"""Marchenko–Pastur upper edge σ²(1 + √γ)² (``open:t4`` (iii))."""
    if sigma2 < 0 or gamma < 0:
        raise ValueError(f"mp_edge: sigma2 and gamma must be >= 0, got {sigma2}, {gamma}")
    return float(sigma2 * (1.0 + math.sqrt(gamma)) ** 2)


def _clean(eigenvalues) -> np.ndarray:
    lam = np.sort(np.asarray(eigenvalues, dtype=np.float64))[::-1]
    if lam.ndim != 1 or lam.size == 0 or not np.all(np.isfinite(lam)):
        raise ValueError("eigenvalues: expected a non-empty finite 1-D array")
    top = max(float(lam[0]), 0.0)
    return np.where(lam > ZERO_RTOL * top, lam, 0.0)


def _check_n(n_samples) -> float:
    if not (isinstance(n_samples, (int, float, np.integer, np.floating)) and n_samples > 0):
        raise ValueError(f"n_samples: must be a positive number, got {n_samples!r}")
    return float(n_samples)


def lambda_plus_isotropic(eigenvalues, n_samples) -> dict:
    r"""Isotropic null: σ² = tr Ĝ / m, γ = m / N, λ₊ = σ²(1 + √γ)²; m̂ = #{λ̂_i > λ₊}."""
    lam = _clean(eigenvalues)
    m, N = lam.size, _check_n(n_samples)
    s2, g = float(lam.sum() / m), m / N
    lp = mp_edge(s2, g)
    return dict(lambda_plus=lp, m_eff=int(np.sum(lam > lp)), sigma2=s2, gamma=g,
                rule="σ² = tr Ĝ / m, γ = m/N")


def lambda_plus_bulk(eigenvalues, n_samples, max_iter: int = 100) -> dict:
    r"""Bulk re-estimation: start at k = 0; σ²_k = mean(λ̂_{k+1..m}), γ_k = (m − k)/N,
    λ₊ = σ²_k(1 + √γ_k)², k ← #{λ̂ > λ₊} (capped at m − 1) until k repeats. A bulk of
    exact zeros gives σ² = 0, so every non-zero eigenvalue counts (m̂ = numerical rank)."""
    lam = _clean(eigenvalues)
    m, N = lam.size, _check_n(n_samples)
    k, seen = 0, []
    for _ in range(max_iter):
        s2 = float(lam[k:].mean())
        g = (m - k) / N
        lp = mp_edge(s2, g)
        k_new = min(int(np.sum(lam > lp)), m - 1)
        seen.append(k)
        if k_new == k or k_new in seen:
            k = k_new
            break
        k = k_new
    s2 = float(lam[k:].mean())
    g = (m - k) / N
    lp = mp_edge(s2, g)
    return dict(lambda_plus=lp, m_eff=int(np.sum(lam > lp)), sigma2=s2, gamma=g, iterations=len(seen),
                rule="σ² = mean of the eigenvalues below the edge, γ = (m − m̂)/N, iterated")


def lambda_plus_gap(eigenvalues) -> dict:
    r"""Largest gap: m̂ = argmax_{1 ≤ i < r} log(λ̂_i / λ̂_{i+1}) over the r non-zero
    eigenvalues (the rank gap to exact zeros is not counted: that is d_ψ, reported
    separately); λ₊ = √(λ̂_m̂ λ̂_{m̂+1}) (geometric midpoint). r ≤ 1 gives m̂ = r."""
    lam = _clean(eigenvalues)
    pos = lam[lam > 0]
    r = pos.size
    if r <= 1:
        return dict(lambda_plus=0.0, m_eff=int(r), ratio=None, rule="largest log-gap among non-zero eigenvalues")
    ratios = pos[:-1] / pos[1:]
    i = int(np.argmax(ratios))
    return dict(lambda_plus=float(math.sqrt(pos[i] * pos[i + 1])), m_eff=i + 1,
                ratio=float(ratios[i]), rule="largest log-gap among non-zero eigenvalues")


def noise_floor(J: np.ndarray, groups: np.ndarray, *, n_boot: int = 200, quantile: float = 0.95,
                seed: int = 0) -> dict:
    r"""Sampling-noise floor ε̂ of ``thm:t4`` (b) from resampling spread.

    Block bootstrap over ``groups`` (trajectories: the dependence unit of ``asm:mix``):
    each replicate draws the groups with replacement (multinomial counts c_t) and forms
    Ĝ* = Σ_t c_t S_t / Σ_t c_t n_t from the per-group sums S_t = Σ_{i∈t} J_iJ_iᵀ; ε̂ =
    the ``quantile`` of ‖Ĝ* − Ĝ‖_op. By Weyl (``thm:t4`` (b)) noise eigenvalues sit below
    ε̂ and signal eigenvalues above λ_min⁺ − ε̂; λ₊ = ε̂.
    """
    J = np.asarray(J, dtype=np.float64)
    groups = np.asarray(groups)
    if groups.shape != (J.shape[0],):
        raise ValueError(f"groups: expected shape ({J.shape[0]},), got {groups.shape}")
    if not (0 < quantile < 1) or n_boot < 2:
        raise ValueError("noise_floor: quantile must lie in (0, 1) and n_boot >= 2")
    _, gid = np.unique(groups, return_inverse=True)
    T = int(gid.max()) + 1
    if T < 2:
        raise ValueError("groups: need at least 2 groups to resample")
    XX = np.einsum("pad,pbd->pab", J, J, optimize=True)            # (P, m, m)
    S = np.zeros((T,) + XX.shape[1:])
    np.add.at(S, gid, XX)
    n = np.bincount(gid, minlength=T).astype(np.float64)
    G = S.sum(0) / n.sum()
    rng = np.random.default_rng(seed)
    c = rng.multinomial(T, np.full(T, 1.0 / T), size=n_boot).astype(np.float64)   # (B, T)
    Gb = np.einsum("bt,tij->bij", c, S) / (c @ n)[:, None, None]
    eps = np.linalg.norm(Gb - G[None], ord=2, axis=(1, 2))
    return dict(lambda_plus=float(np.quantile(eps, quantile)), eps_median=float(np.median(eps)),
                n_boot=int(n_boot), n_groups=T, quantile=float(quantile),
                rule=f"{quantile:.0%} quantile of ‖Ĝ*−Ĝ‖_op, trajectory-block bootstrap")


def m_eff_estimates(eigenvalues, *, n_samples, J: np.ndarray | None = None,
                    groups: np.ndarray | None = None, n_boot: int = 200, seed: int = 0) -> dict:
    r"""m̂_eff = #{λ̂_i > λ₊} (``def:jac``) under every λ₊ estimator of :data:`ESTIMATORS`.

    * ``isotropic`` — MP edge with the isotropic null σ² = tr Ĝ/m and aspect ratio
      γ = m/N (N = ``n_samples``; pass P for the nominal ratio, P_eff for the
      dependence-corrected one of ``asm:mix``);
    * ``bulk`` — MP edge with σ² re-estimated from the bulk below the edge (iterated);
    * ``gap`` — the largest ratio gap of the non-zero spectrum;
    * ``noise_floor`` — the sampling-noise floor ε̂ (needs ``J`` and ``groups``).

    Also returned: ``numerical_rank`` (#{λ̂ > ZERO_RTOL·λ̂_1}, the eigenvalue reading of
    d_ψ). The estimators can disagree by a lot; none is chosen here.
    """
    out = {"isotropic": lambda_plus_isotropic(eigenvalues, n_samples),
           "bulk": lambda_plus_bulk(eigenvalues, n_samples),
           "gap": lambda_plus_gap(eigenvalues)}
    if J is not None and groups is not None:
        nf = noise_floor(J, groups, n_boot=n_boot, seed=seed)
        lam = _clean(eigenvalues)
        nf["m_eff"] = int(np.sum(lam > nf["lambda_plus"]))
        out["noise_floor"] = nf
    out["numerical_rank"] = numerical_rank(eigenvalues)
    return out
