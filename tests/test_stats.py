"""theorems/stats.py: every helper against scipy or a hand computation, the moved helpers
bit for bit against the code they replaced, and bad arguments rejected by name."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from theorems import stats as S

GRID = [(k, n) for n in (1, 2, 3, 5, 10, 20, 37, 100, 1000, 60000, 420292)
        for k in sorted({0, 1, 2, n // 3, n // 2, n - 1, n}) if 0 <= k <= n]
LEVELS = (0.8, 0.9, 0.95, 0.99, 0.999)


# ------------------------------------------------------------- the replaced code, verbatim
def _old_clopper_pearson_upper(x, n, level=0.95):          # theorems/t2_filter.py before
    return float(sps.beta.ppf(level, x + 1, n - x)) if x < n else 1.0


def _old_cp95_lower(viol, n):                              # t2_filter.nonvacuous_probe before
    return float(sps.beta.ppf(0.05, viol, n - viol + 1)) if viol > 0 else 0.0


def _old_paired_bootstrap(d, rng, n_boot=2000):            # t6_wasserstein._paired_bootstrap before
    idx = rng.integers(0, len(d), size=(n_boot, len(d)))
    return [float(q) for q in np.quantile(d[idx].mean(1), [0.025, 0.975])]


def _old_holm_adjusted(pvalues):                           # x_transfer.holm before
    items = sorted(pvalues.items(), key=lambda kv: (kv[1], kv[0]))
    m, out, run = len(items), {}, 0.0
    for i, (k, p) in enumerate(items):
        run = max(run, min(1.0, (m - i) * p))
        out[k] = run
    return out


# ------------------------------------------------------------------ proportions
@pytest.mark.parametrize("level", LEVELS)
def test_cp_upper_is_the_previous_implementation_bit_for_bit(level):
    for k, n in GRID:
        assert S.cp_upper(k, n, level) == _old_clopper_pearson_upper(k, n, level), (k, n, level)
    assert S.cp_upper(0, 0, level) == _old_clopper_pearson_upper(0, 0, level) == 1.0


def test_cp_upper_closed_form_at_zero_and_scipy_one_sided_bound():
    for n in (1, 10, 420292):
        assert S.cp_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
    for k, n in GRID:                   # the same bound by scipy's root-finding, to its precision
        ref = sps.binomtest(k, n, alternative="less").proportion_ci(0.95).high
        assert S.cp_upper(k, n) == pytest.approx(ref, rel=1e-8, abs=1e-12)


def test_the_mutation_gate_uses_the_wilson_helper():
    from audits import mutation
    assert mutation.wilson_interval(9, 10) == S.wilson_ci(9, 10)


def test_cp_lower_matches_the_previous_code_and_scipy():
    for k, n in GRID:
        assert S.cp_lower(k, n, 0.95) == _old_cp95_lower(k, n), (k, n)
        # t5_cascade's form: beta.ppf(0.001, viol, reps − viol + 1) if viol else 0.0
        assert S.cp_lower(k, n, 0.999) == (float(sps.beta.ppf(0.001, k, n - k + 1)) if k else 0.0)
        ref = sps.binomtest(k, n, alternative="greater").proportion_ci(0.95).low
        assert S.cp_lower(k, n) == pytest.approx(ref, rel=1e-8, abs=1e-12)


@pytest.mark.parametrize("method", S.PROPORTION_METHODS)
def test_proportion_ci_is_scipy_binomtest(method):
    for k, n in GRID:
        for level in (0.9, 0.95):
            ci = sps.binomtest(k, n).proportion_ci(confidence_level=level, method=method)
            assert S.proportion_ci(k, n, level, method) == (max(0.0, float(ci.low)), min(1.0, float(ci.high)))


def test_wilson_by_hand():
    k, n, z = 9, 10, sps.norm.ppf(0.975)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo, hi = S.wilson_ci(k, n)
    assert lo == pytest.approx(centre - half, rel=1e-12) and hi == pytest.approx(centre + half, rel=1e-12)
    assert S.wilson_ci(0, 5)[0] == 0.0 and S.wilson_ci(5, 5)[1] == 1.0


def test_exact_interval_by_hand():
    # Clopper–Pearson two-sided: beta quantiles at α/2 and 1 − α/2
    for k, n in [(3, 10), (0, 7), (7, 7), (40, 120)]:
        lo = sps.beta.ppf(0.025, k, n - k + 1) if k else 0.0
        hi = sps.beta.ppf(0.975, k + 1, n - k) if k < n else 1.0
        got = S.proportion_ci(k, n)
        assert got[0] == pytest.approx(lo, rel=1e-8, abs=1e-14) and got[1] == pytest.approx(hi, rel=1e-8)


def test_counts_as_numpy_integers_and_integral_floats():
    assert S.cp_upper(np.int64(3), np.int64(50)) == S.cp_upper(3, 50) == S.cp_upper(3.0, 50.0)
    assert S.proportion_ci(np.int32(3), 10) == S.proportion_ci(3, 10)


# -------------------------------------------------------------------- bootstrap
def test_bootstrap_numpy_engine_is_the_previous_t6_loop_bit_for_bit():
    for seed in range(5):
        d = np.random.default_rng(100 + seed).normal(0.1, 1.0, size=37 + seed)
        a = S.bootstrap_ci(d, np.mean, np.random.default_rng(seed), n_resamples=2000, level=0.95)
        assert list(a) == _old_paired_bootstrap(d, np.random.default_rng(seed))
    # the Generator advances exactly as before (t6 draws three intervals from one Generator)
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    S.bootstrap_ci(d, np.mean, r1, 2000)
    _old_paired_bootstrap(d, r2)
    assert r1.integers(1 << 30) == r2.integers(1 << 30)


def test_bootstrap_scipy_engine_is_scipy_bootstrap():
    c = np.random.default_rng(3).poisson(2.0, size=40).astype(float)
    ref = sps.bootstrap((c,), np.mean, n_resamples=2000, confidence_level=0.95, method="percentile",
                        rng=np.random.default_rng(11)).confidence_interval
    assert S.bootstrap_ci(c, np.mean, np.random.default_rng(11), 2000, 0.95, engine="scipy") == (ref.low, ref.high)


@pytest.mark.parametrize("stat", [np.mean, np.median])
def test_our_bootstrap_agrees_with_scipy_percentile_within_monte_carlo_error(stat):
    """Same statistic, same sample, independent resamples: the endpoints agree within a few
    Monte-Carlo standard errors of a bootstrap quantile (≈ 0.019 s at B = 20000 for the 2.5 %
    quantile of a near-normal bootstrap distribution of sd s; we allow 0.15 s, > 5 σ of the
    difference). The same seed does NOT give the same numbers: the reason we keep our loop."""
    x = np.random.default_rng(5).gamma(2.0, 1.0, size=60)
    B = 20000
    ours = S.bootstrap_ci(x, stat, np.random.default_rng(1), n_resamples=B)
    theirs = S.bootstrap_ci(x, stat, np.random.default_rng(1), n_resamples=B, engine="scipy")
    boot = stat(x[np.random.default_rng(2).integers(0, x.size, size=(B, x.size))], axis=-1)
    s = float(np.std(boot))
    assert abs(ours[0] - theirs[0]) < 0.15 * s and abs(ours[1] - theirs[1]) < 0.15 * s
    if stat is np.mean:                   # (the median's bootstrap distribution is discrete: it may tie)
        assert ours != theirs
    lo, hi = ours                         # and the interval is the percentile interval around the estimate
    assert lo < stat(x) < hi


# ------------------------------------------------------------------------- Holm
def test_holm_adjusted_by_hand():
    adj = S.holm_adjusted({"a": 0.01, "b": 0.04, "c": 0.03})
    assert adj == pytest.approx({"a": 0.03, "c": 0.06, "b": 0.06})      # 3·0.01, 2·0.03, max(0.06, 1·0.04)
    assert S.holm_adjusted([0.6, 0.9]) == [1.0, 1.0]
    assert S.holm_adjusted({}) == {}


def test_holm_reject_by_hand():
    assert S.holm_reject([0.001, 0.04, 0.03]) == [True, False, False]   # 0.001 ≤ .05/3; 0.03 > .05/2
    assert S.holm_reject([0.01, 0.02]) == [True, True]
    assert S.holm_reject([]) == []


def test_holm_matches_the_previous_implementations_and_each_other():
    rng = np.random.default_rng(0)
    for m in range(1, 9):
        for _ in range(50):
            p = [float(v) for v in rng.uniform(0, 0.1, size=m) ** rng.uniform(0.5, 2)]
            d = {f"h{i}": v for i, v in enumerate(p)}
            assert S.holm_adjusted(d) == _old_holm_adjusted(d)
            adj = S.holm_adjusted(p)
            assert S.holm_reject(p) == [a <= 0.05 for a in adj]


# ---------------------------------------------------------------- bad arguments
@pytest.mark.parametrize("call, name", [
    (lambda: S.proportion_ci(0, 0), "n"),
    (lambda: S.proportion_ci(5, 3), "k"),
    (lambda: S.proportion_ci(-1, 3), "k"),
    (lambda: S.proportion_ci(1.5, 3), "k"),
    (lambda: S.proportion_ci(1, "3"), "n"),
    (lambda: S.proportion_ci(1, 3, level=1.0), "level"),
    (lambda: S.proportion_ci(1, 3, level="high"), "level"),
    (lambda: S.proportion_ci(1, 3, method="agresti"), "method"),
    (lambda: S.wilson_ci(0, 0), "n"),
    (lambda: S.cp_upper(4, 3), "k"),
    (lambda: S.cp_upper(0, -1), "n"),
    (lambda: S.cp_upper(0, 10, level=0.0), "level"),
    (lambda: S.cp_lower(1, 0), "n"),
    (lambda: S.cp_lower(1, 3, level=2), "level"),
    (lambda: S.bootstrap_ci([], np.mean, np.random.default_rng(0)), "values"),
    (lambda: S.bootstrap_ci([[1.0, 2.0]], np.mean, np.random.default_rng(0)), "values"),
    (lambda: S.bootstrap_ci([1.0, 2.0], np.mean, None), "rng"),
    (lambda: S.bootstrap_ci([1.0, 2.0], np.mean, 0), "rng"),
    (lambda: S.bootstrap_ci([1.0, 2.0], np.mean, np.random.default_rng(0), n_resamples=0), "n_resamples"),
    (lambda: S.bootstrap_ci([1.0, 2.0], np.mean, np.random.default_rng(0), n_resamples=2.5), "n_resamples"),
    (lambda: S.bootstrap_ci([1.0, 2.0], np.mean, np.random.default_rng(0), level=0.0), "level"),
    (lambda: S.bootstrap_ci([1.0, 2.0], np.mean, np.random.default_rng(0), engine="jackknife"), "engine"),
    (lambda: S.bootstrap_ci([1.0], np.mean, np.random.default_rng(0), engine="scipy"), "values"),
    (lambda: S.holm_adjusted({"a": float("nan")}), "pvalues"),
    (lambda: S.holm_adjusted([0.1, 1.5]), "pvalues"),
    (lambda: S.holm_adjusted(0.1), "pvalues"),
    (lambda: S.holm_reject({"a": 0.1}), "pvalues"),
    (lambda: S.holm_reject([0.1, -0.2]), "pvalues"),
    (lambda: S.holm_reject([0.1], alpha=0.0), "alpha"),
])
def test_bad_arguments_raise_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        call()


def test_poisson_ci_is_the_garwood_interval():
    from scipy import stats as st
    from theorems.stats import poisson_ci
    for k in (0, 1, 7, 250):
        lo, hi = poisson_ci(k, 0.95)
        assert lo == (float(st.chi2.ppf(0.025, 2 * k) / 2) if k else 0.0)
        assert hi == float(st.chi2.ppf(0.975, 2 * k + 2) / 2)
        # coverage identities of the exact interval: P(X >= k | lo) = P(X <= k | hi) = 0.025
        if k:
            assert st.poisson.sf(k - 1, lo) == pytest.approx(0.025, rel=1e-9)
        assert st.poisson.cdf(k, hi) == pytest.approx(0.025, rel=1e-9)
    with pytest.raises(ValueError, match="k"):
        poisson_ci(-1)
    with pytest.raises(ValueError, match="level"):
        poisson_ci(3, 1.5)
