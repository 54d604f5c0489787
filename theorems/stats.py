"""The interval and test helpers every claim uses: one place for statistics.

Everything here is scipy.stats (pinned scipy 1.17.1) behind one signature, except two
helpers scipy does not provide in the form our stored numbers need. Claims call these
instead of writing intervals by hand; tests that scipy already offers as one call
(``binomtest(...).pvalue``, ``ttest_rel``, ``ttest_1samp``, ``fisher_exact``,
``t.interval``) are called from scipy.stats directly.

Intervals for a binomial proportion (k successes in n trials)
-------------------------------------------------------------
- :func:`proportion_ci` — two-sided interval,
  ``scipy.stats.binomtest(k, n).proportion_ci(confidence_level=level, method=method)``;
  ``method="exact"`` is Clopper–Pearson, ``"wilson"`` the Wilson score interval,
  ``"wilsoncc"`` Wilson with continuity correction. Returned as floats, clipped to [0, 1].
- :func:`wilson_ci` — :func:`proportion_ci` with ``method="wilson"``.
- :func:`cp_upper` — the *one-sided* Clopper–Pearson upper bound at ``level``:
  ``scipy.stats.beta.ppf(level, k + 1, n − k)`` (1.0 at k = n; 1 − (1 − level)^{1/n} at k = 0).
  The closed-form beta quantile, not ``binomtest(k, n, alternative="less").proportion_ci``:
  scipy's binomtest finds the same bound by root-finding and differs from the beta quantile
  in the last digits (up to ~2e-9 relative on a grid of (k, n)); registries store this bound
  at rtol 1e-9, so the stored form is kept (``tests/test_stats.py`` checks both agree to 1e-8).
  n = 0 gives the vacuous bound 1.0.
- :func:`cp_lower` — the one-sided Clopper–Pearson lower bound,
  ``scipy.stats.beta.ppf(1 − level, k, n − k + 1)`` (0.0 at k = 0).

Interval for a Poisson mean (one count k)
-----------------------------------------
- :func:`poisson_ci` — the exact (Garwood) two-sided interval
  ``[chi2.ppf((1 − level)/2, 2k)/2, chi2.ppf((1 + level)/2, 2k + 2)/2]`` (lower 0 at k = 0).
  scipy.stats has no Poisson-mean interval; this is the chi-square form of the exact one.

Our own (scipy has nothing that gives the same numbers)
-------------------------------------------------------
- :func:`bootstrap_ci` — percentile bootstrap interval of ``stat`` over a 1-D sample.
  ``engine="numpy"`` (default) is our own resampling loop: index matrix
  ``rng.integers(0, n, size=(n_resamples, n))`` from the caller's seeded numpy Generator,
  ``stat(values[idx], axis=-1)``, then ``np.quantile`` at (1 − level)/2 and (1 + level)/2.
  Why not ``scipy.stats.bootstrap(method="percentile")``: it draws its resamples from the
  Generator differently, so the same seed gives other (equally valid) intervals, and the
  intervals our claims have stored would change; the loop keeps them byte-stable. The two
  agree within Monte-Carlo error (``tests/test_stats.py``). ``engine="scipy"`` calls
  ``scipy.stats.bootstrap(..., method="percentile")`` itself, for the claims whose stored
  intervals were computed that way (``theorems.t3_mechinv``).
- :func:`holm_adjusted` / :func:`holm_reject` — Holm's step-down procedure (adjusted
  p-values; rejections at α). scipy.stats has ``false_discovery_control`` (Benjamini–
  Hochberg / Benjamini–Yekutieli, which control the FDR) but no family-wise step-down
  procedure, so Holm is written here, once.

Levels are decimal numbers: tail probabilities (1 − level, (1 − level)/2) are rounded to 12
decimals so that level = 0.95 gives exactly the quantiles 0.05, 0.025 and 0.975 the earlier
hand-written code used (1 − 0.95 is 0.050000000000000044 in binary floating point).

Every helper raises ValueError naming the offending argument (``k``, ``n``, ``level``,
``method``, ``values``, ``rng``, ``n_resamples``, ``pvalues``, ``alpha``, ``engine``).
"""
from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from typing import Callable

import numpy as np
from scipy import stats as _st

__all__ = ["proportion_ci", "wilson_ci", "cp_upper", "cp_lower", "poisson_ci", "bootstrap_ci",
           "holm_adjusted", "holm_reject", "PROPORTION_METHODS", "BOOTSTRAP_ENGINES"]

#: methods of :func:`proportion_ci` (scipy's names)
PROPORTION_METHODS = ("exact", "wilson", "wilsoncc")
#: engines of :func:`bootstrap_ci`
BOOTSTRAP_ENGINES = ("numpy", "scipy")


# ----------------------------------------------------------------------- validation
def _count(name: str, v) -> int:
    """An integer count ≥ 0 (int, numpy integer, or an integral float)."""
    try:
        i = operator.index(v)
    except TypeError:
        if isinstance(v, (float, np.floating)) and math.isfinite(v) and float(v).is_integer():
            i = int(v)
        else:
            raise ValueError(f"{name}: must be an integer count, got {v!r}") from None
    if i < 0:
        raise ValueError(f"{name}: must be ≥ 0, got {i}")
    return int(i)


def _counts(k, n, *, need_trial: bool) -> tuple[int, int]:
    n = _count("n", n)
    k = _count("k", k)
    if need_trial and n < 1:
        raise ValueError(f"n: need at least one trial, got {n}")
    if k > n:
        raise ValueError(f"k: must lie in [0, n={n}], got {k}")
    return k, n


def _level(level, name: str = "level") -> float:
    try:
        lv = float(level)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number in (0, 1), got {level!r}") from None
    if not 0.0 < lv < 1.0:
        raise ValueError(f"{name}: must lie in (0, 1), got {level!r}")
    return lv


def _tail(p: float) -> float:
    """A tail probability computed from a decimal level, rounded to 12 decimals."""
    return round(p, 12)


# ------------------------------------------------------------------ proportions
def proportion_ci(k: int, n: int, level: float = 0.95, method: str = "exact") -> tuple[float, float]:
    """Two-sided ``level`` interval of a binomial proportion from k successes in n trials:
    ``scipy.stats.binomtest(k, n).proportion_ci(confidence_level=level, method=method)``
    (``method`` in :data:`PROPORTION_METHODS`; "exact" = Clopper–Pearson), as floats in [0, 1]."""
    k, n = _counts(k, n, need_trial=True)
    lv = _level(level)
    if method not in PROPORTION_METHODS:
        raise ValueError(f"method: must be one of {PROPORTION_METHODS}, got {method!r}")
    ci = _st.binomtest(k, n).proportion_ci(confidence_level=lv, method=method)
    return max(0.0, float(ci.low)), min(1.0, float(ci.high))


def wilson_ci(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (:func:`proportion_ci` with ``method="wilson"``)."""
    return proportion_ci(k, n, level, method="wilson")


def cp_upper(k: int, n: int, level: float = 0.95) -> float:
    """One-sided Clopper–Pearson upper bound at ``level``: the p with P(Bin(n, p) ≤ k) = 1 − level,
    ``scipy.stats.beta.ppf(level, k + 1, n − k)``; 1.0 when k = n (and for n = 0: no trials
    bound nothing). At k = 0 it equals 1 − (1 − level)^{1/n}. Numerically identical to the
    former ``theorems.t2_filter.clopper_pearson_upper`` (see the module docstring on why not
    ``binomtest(..., alternative="less")``)."""
    k, n = _counts(k, n, need_trial=False)
    lv = _level(level)
    return float(_st.beta.ppf(lv, k + 1, n - k)) if k < n else 1.0


def cp_lower(k: int, n: int, level: float = 0.95) -> float:
    """One-sided Clopper–Pearson lower bound at ``level``: the p with P(Bin(n, p) ≥ k) = 1 − level,
    ``scipy.stats.beta.ppf(1 − level, k, n − k + 1)``; 0.0 when k = 0."""
    k, n = _counts(k, n, need_trial=True)
    lv = _level(level)
    return float(_st.beta.ppf(_tail(1.0 - lv), k, n - k + 1)) if k > 0 else 0.0


# -------------------------------------------------------------------- bootstrap
def poisson_ci(k: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) two-sided ``level`` interval of a Poisson mean from one count ``k``:
    ``chi2.ppf((1 − level)/2, 2k)/2`` (0.0 at k = 0) to ``chi2.ppf((1 + level)/2, 2k + 2)/2``."""
    k = _count("k", k)
    lv = _level(level)
    a = _tail(1.0 - lv)
    lo = float(_st.chi2.ppf(a / 2, 2 * k) / 2) if k > 0 else 0.0
    hi = float(_st.chi2.ppf(1 - a / 2, 2 * k + 2) / 2)
    return lo, hi


def bootstrap_ci(values, stat: Callable = np.mean, rng: np.random.Generator | None = None,
                 n_resamples: int = 2000, level: float = 0.95, *, engine: str = "numpy") -> tuple[float, float]:
    """Percentile bootstrap ``level`` interval of ``stat`` over the 1-D sample ``values``.

    ``stat`` is a numpy reduction taking ``axis=`` (``np.mean``, ``np.median``); ``rng`` a
    seeded ``numpy.random.Generator`` (required: intervals must be reproducible).
    ``engine="numpy"``: our loop, ``idx = rng.integers(0, n, size=(n_resamples, n))``,
    ``stat(values[idx], axis=-1)``, ``np.quantile`` at the two tails. Kept instead of
    scipy.stats.bootstrap for byte-stability of stored intervals (scipy draws the resamples
    from the Generator differently). ``engine="scipy"``:
    ``scipy.stats.bootstrap((values,), stat, n_resamples=..., confidence_level=level,
    method="percentile", rng=rng)``."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size < 1:
        raise ValueError(f"values: need a non-empty 1-D sample, got shape {v.shape}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: need a seeded numpy.random.Generator, got {type(rng).__name__}")
    try:
        nr = operator.index(n_resamples)
    except TypeError:
        raise ValueError(f"n_resamples: must be a positive integer, got {n_resamples!r}") from None
    if nr < 1:
        raise ValueError(f"n_resamples: must be ≥ 1, got {nr}")
    lv = _level(level)
    if engine == "numpy":
        idx = rng.integers(0, len(v), size=(nr, len(v)))
        lo_q = _tail((1.0 - lv) / 2)
        q = np.quantile(stat(v[idx], axis=-1), [lo_q, 1.0 - lo_q])
        return float(q[0]), float(q[1])
    if engine == "scipy":
        if v.size < 2:
            raise ValueError(f"values: scipy's bootstrap needs at least 2 observations, got {v.size}")
        res = _st.bootstrap((v,), stat, n_resamples=nr, confidence_level=lv, method="percentile", rng=rng)
        return float(res.confidence_interval.low), float(res.confidence_interval.high)
    raise ValueError(f"engine: must be one of {BOOTSTRAP_ENGINES}, got {engine!r}")


# ------------------------------------------------------------------------- Holm
def _pvalue(name: str, p) -> float:
    try:
        x = float(p)
    except (TypeError, ValueError):
        raise ValueError(f"pvalues: {name} is not a number ({p!r})") from None
    if not 0.0 <= x <= 1.0:          # also rejects NaN
        raise ValueError(f"pvalues: {name} must lie in [0, 1], got {p!r}")
    return x


def holm_adjusted(pvalues: Mapping | Sequence) -> dict | list:
    """Holm–Bonferroni adjusted p-values (step-down, made monotone, capped at 1):
    sorted ascending (ties broken by key), p̃_(i) = max_{j ≤ i} min(1, (m − j) p_(j)) for
    0-based rank j. A mapping gives a dict with the same keys; a sequence a list in its order.
    Reject H_i at family-wise level α when p̃_i ≤ α (our own: scipy.stats has no Holm)."""
    if isinstance(pvalues, Mapping):
        items = {k: _pvalue(repr(k), p) for k, p in pvalues.items()}
    elif isinstance(pvalues, Sequence) and not isinstance(pvalues, (str, bytes)):
        items = {i: _pvalue(f"[{i}]", p) for i, p in enumerate(pvalues)}
    else:
        raise ValueError(f"pvalues: need a mapping or a sequence, got {type(pvalues).__name__}")
    order = sorted(items.items(), key=lambda kv: (kv[1], kv[0]))
    m, out, run = len(order), {}, 0.0
    for i, (k, p) in enumerate(order):
        run = max(run, min(1.0, (m - i) * p))
        out[k] = run
    return out if isinstance(pvalues, Mapping) else [out[i] for i in range(m)]


def holm_reject(pvalues: Sequence, alpha: float = 0.05) -> list:
    """Holm's step-down rejections at family-wise level ``alpha``: walk the p-values in
    ascending order (stable for ties) and reject while p_(j) ≤ α / (m − j); stop at the first
    that is not. Returns one bool per p-value, in input order (our own: scipy.stats has no Holm)."""
    if isinstance(pvalues, (str, bytes, Mapping)) or not isinstance(pvalues, Sequence | np.ndarray):
        raise ValueError(f"pvalues: need a sequence, got {type(pvalues).__name__}")
    ps = [_pvalue(f"[{i}]", p) for i, p in enumerate(pvalues)]
    a = _level(alpha, "alpha")
    order = np.argsort(ps, kind="stable")
    reject = [False] * len(ps)
    for rank, i in enumerate(order):
        if ps[i] > a / (len(ps) - rank):
            break
        reject[i] = True
    return reject
