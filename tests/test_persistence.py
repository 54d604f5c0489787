"""Tests of topogates.persistence (``def:persist``, ``lem:elbow``, ``app:detector-control``).

Every property is checked against an oracle that shares no code with the module:

* ``gudhi.CubicalComplex(top_dimensional_cells=v)`` for the H0 bars.  On a 1-D
  array gudhi makes each entry a top-dimensional interval and gives each shared
  vertex the min of its two intervals, so two consecutive entries are connected
  as soon as both are present: the sublevel filtration of the top cells is
  exactly the vertex-valued path-graph filtration used here.  gudhi also reports
  the zero-persistence pairs (every non-minimum cell is born and dies at once),
  so only its finite pairs with ``death > birth`` are compared;
* a brute-force O(n^2) transcription of the key-col prominence definition, and
  ``scipy.signal.peak_prominences`` on ``-v`` where its conventions coincide;
* ``kneed.KneeLocator`` for the farthest-from-chord point of the kneedle rule.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import warnings
from collections import Counter
from pathlib import Path

import gudhi
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from kneed import KneeLocator
from scipy.signal import find_peaks, peak_prominences


def _load():
    """``import topogates.persistence``; fall back to loading the file in isolation
    (the package ``__init__`` imports sibling modules that may still be stubs)."""
    try:
        return importlib.import_module("topogates.persistence")
    except Exception:  # pragma: no cover - only while siblings are incomplete
        path = Path(__file__).resolve().parents[1] / "topogates" / "persistence.py"
        name = "_topogates_persistence_isolated"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        return mod


P = _load()
Bar, Knee = P.Bar, P.Knee
sublevel_persistence, prominence = P.sublevel_persistence, P.prominence
kneedle, kneedle_elbow = P.kneedle, P.kneedle_elbow

FAST = settings(max_examples=150, deadline=None)
MEDIUM = settings(max_examples=80, deadline=None)


# ------------------------------------------------------------------ strategies

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, width=64)
random_curves = hnp.arrays(np.float64, st.integers(1, 40), elements=finite)
# tiny alphabet: many ties, plateaus and equal-depth minima
alphabet_curves = hnp.arrays(np.float64, st.integers(1, 25),
                             elements=st.integers(0, 3).map(float))
distinct_curves = hnp.arrays(np.float64, st.integers(1, 40), elements=finite, unique=True)


@st.composite
def plateau_curves(draw):
    """Concatenated runs ``value * run_length`` (long flat stretches, flat minima)."""
    runs = draw(st.lists(st.tuples(st.integers(-3, 3), st.integers(1, 5)),
                         min_size=1, max_size=8))
    return np.array([float(v) for v, r in runs for _ in range(r)])


@st.composite
def monotone_curves(draw):
    a = np.sort(draw(hnp.arrays(np.float64, st.integers(1, 20),
                                elements=st.integers(-5, 5).map(float))))
    return a if draw(st.booleans()) else a[::-1].copy()


any_curve = st.one_of(random_curves, alphabet_curves, plateau_curves(), monotone_curves(),
                      distinct_curves)


@st.composite
def curves_with_nans(draw):
    base = draw(st.one_of(random_curves, alphabet_curves, plateau_curves()))
    n_nan = draw(st.integers(0, 6))
    slots = sorted(draw(st.lists(st.integers(0, base.size), min_size=n_nan,
                                 max_size=n_nan)))
    out = base.tolist()
    for k, s in enumerate(slots):
        out.insert(s + k, float("nan"))
    return np.array(out, dtype=np.float64)


# --------------------------------------------------------------------- oracles

def gudhi_h0(v: np.ndarray):
    """(finite positive-persistence pairs as a Counter, list of essential births)."""
    cc = gudhi.CubicalComplex(top_dimensional_cells=np.asarray(v, dtype=np.float64))
    dgm = cc.persistence(min_persistence=-1)
    fin = Counter((b, d) for dim, (b, d) in dgm if dim == 0 and np.isfinite(d) and d > b)
    ess = [b for dim, (b, d) in dgm if dim == 0 and not np.isfinite(d)]
    return fin, ess


def brute_prominence(v) -> np.ndarray:
    """Literal O(n^2) transcription of the key-col rule on a NaN-free curve."""
    v = [float(x) for x in v]
    n = len(v)
    out = np.zeros(n)
    for i in range(n):
        cols = []
        for j in range(i - 1, -1, -1):          # left: ties count as deeper
            if v[j] <= v[i]:
                cols.append(max(v[j:i + 1]))
                break
        for j in range(i + 1, n):               # right: strictly deeper
            if v[j] < v[i]:
                cols.append(max(v[i:j + 1]))
                break
        out[i] = (min(cols) if cols else max(v)) - v[i]
    return out


def finite_pairs(bars):
    return Counter((b.birth, b.death) for b in bars if not b.essential)


# ===================================================== sublevel persistence

class TestSublevelPersistenceVsGudhi:

    @FAST
    @given(any_curve)
    def test_finite_bars_equal_gudhi_h0(self, v):
        bars = sublevel_persistence(v)
        fin, ess = gudhi_h0(v)
        assert finite_pairs(bars) == fin
        assert len(ess) == 1
        [e] = [b for b in bars if b.essential]
        assert e.birth == ess[0] == v.min()

    @FAST
    @given(distinct_curves)
    def test_indices_equal_gudhi_cofaces_on_distinct_values(self, v):
        """With distinct values the (birth cell, death cell) of every positive pair is
        unambiguous; gudhi's top-cell indices are the array indices."""
        cc = gudhi.CubicalComplex(top_dimensional_cells=v)
        cc.compute_persistence(min_persistence=-1)
        reg, ess = cc.cofaces_of_persistence_pairs()
        want = {(int(b), int(d)) for b, d in reg[0] if v[d] > v[b]} if reg else set()
        bars = sublevel_persistence(v)
        assert {(b.birth_index, b.death_index) for b in bars if not b.essential} == want
        assert [b.birth_index for b in bars if b.essential] == [int(ess[0][0])]

    def test_large_random_curve_vs_gudhi(self):
        rng = np.random.default_rng(20260901)
        v = np.cumsum(rng.standard_normal(20_000))
        bars = sublevel_persistence(v)
        fin, ess = gudhi_h0(v)
        assert finite_pairs(bars) == fin and ess == [v.min()]


class TestSublevelPersistenceConventions:

    @FAST
    @given(any_curve)
    def test_structure(self, v):
        bars = sublevel_persistence(v)
        assert [b.birth_index for b in bars] == sorted(b.birth_index for b in bars)
        assert len({b.birth_index for b in bars}) == len(bars)
        [e] = [b for b in bars if b.essential]
        assert e.birth_index == int(np.argmin(v))          # first global minimum
        assert e.death_index == int(np.argmax(v))          # sea level: first maximum
        assert e.death == v.max() and e.persistence == v.max() - v.min()
        for b in bars:
            assert b.birth == v[b.birth_index] and b.death == v[b.death_index]
            assert b.persistence == b.death - b.birth
            if not b.essential:
                assert b.persistence > 0                   # zero pairs are not valleys
                # a born valley is a local minimum in the (value, index) order
                i = b.birth_index
                assert i == 0 or v[i - 1] > v[i]
                assert i == v.size - 1 or v[i + 1] >= v[i]

    def test_worked_example_with_equal_depth_minima(self):
        """v = [2, 0, 0, 3, 0, 1]: the flat minimum {1, 2} is one valley born at index 1;
        the equal-depth minimum at 4 is younger (larger birth index) and dies at the
        saddle 3 (value 3); the essential bar is born at 1 and dies at sea level 3."""
        bars = sublevel_persistence([2, 0, 0, 3, 0, 1])
        assert bars == [Bar(1, 3, 0.0, 3.0, 3.0, essential=True),
                        Bar(4, 3, 0.0, 3.0, 3.0, essential=False)]

    def test_elder_rule_younger_by_birth_value(self):
        bars = sublevel_persistence([5, 1, 4, 0, 2, 3, 6])
        assert bars == [Bar(1, 2, 1.0, 4.0, 3.0), Bar(3, 6, 0.0, 6.0, 6.0, essential=True)]

    @pytest.mark.parametrize("v", [[7.5], [2.0, 2.0, 2.0, 2.0]])
    def test_single_value_and_constant_curve(self, v):
        assert sublevel_persistence(v) == [Bar(0, 0, v[0], v[0], 0.0, essential=True)]

    @pytest.mark.parametrize("v", [[1.0, 2.0], [2.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0],
                                   [0.0, 1.0, 2.0], [1.0, 1.0, 0.0]])
    def test_short_curves(self, v):
        bars = sublevel_persistence(v)
        a = np.array(v)
        fin, _ = gudhi_h0(a)
        assert finite_pairs(bars) == fin
        if v == [0.0, 1.0, 0.0]:
            assert bars == [Bar(0, 1, 0.0, 1.0, 1.0, essential=True),
                            Bar(2, 1, 0.0, 1.0, 1.0)]

    @pytest.mark.parametrize("v", [[], [np.nan], [np.nan, np.nan, np.nan]])
    def test_empty_and_all_nan(self, v):
        assert sublevel_persistence(np.array(v, dtype=float)) == []


# ================================================================ NaN handling

class TestNaNDropping:

    @FAST
    @given(curves_with_nans())
    def test_nan_dropped_indices_original(self, v):
        keep = np.flatnonzero(~np.isnan(v))
        compact = v[keep]
        got = sublevel_persistence(v)
        want = [Bar(int(keep[b.birth_index]), int(keep[b.death_index]), b.birth, b.death,
                    b.persistence, b.essential) for b in sublevel_persistence(compact)]
        assert got == want
        pr = prominence(v)
        assert np.all(np.isnan(pr[np.isnan(v)]))
        np.testing.assert_array_equal(pr[keep], prominence(compact))

    def test_nan_is_not_a_barrier(self):
        """[1, NaN, 0]: the two measured shells are adjacent, so index 0 is a slope, not
        a valley (a +inf barrier at the NaN would have created a second valley)."""
        assert sublevel_persistence([1.0, np.nan, 0.0]) == [
            Bar(2, 0, 0.0, 1.0, 1.0, essential=True)]
        np.testing.assert_array_equal(prominence([1.0, np.nan, 0.0]), [0.0, np.nan, 1.0])
        barrier = np.array([1.0, np.inf, 0.0])      # what a barrier reading would mean
        fin, _ = gudhi_h0(np.where(np.isinf(barrier), 1e9, barrier))
        assert fin == Counter({(1.0, 1e9): 1})      # ...a spurious valley at index 0

    def test_all_nan_and_empty_prominence(self):
        assert prominence(np.array([])).shape == (0,)
        assert np.all(np.isnan(prominence([np.nan, np.nan])))


# ================================================================= prominence

class TestProminence:

    @FAST
    @given(any_curve)
    def test_prominence_equals_persistence(self, v):
        """``app:detector-control``: prominence and the filtration agree on every valley
        and every value, the deepest-valley convention included (bit-for-bit)."""
        bars = sublevel_persistence(v)
        pr = prominence(v)
        assert pr.shape == v.shape and pr.dtype == np.float64
        assert {(b.birth_index, b.persistence) for b in bars if b.persistence > 0} == \
            {(int(i), pr[i]) for i in np.flatnonzero(pr > 0)}
        [e] = [b for b in bars if b.essential]
        assert pr[e.birth_index] == e.persistence
        assert np.all(pr >= 0)

    @FAST
    @given(any_curve)
    def test_matches_bruteforce_definition(self, v):
        np.testing.assert_array_equal(prominence(v), brute_prominence(v))

    @FAST
    @given(distinct_curves)
    def test_scipy_peak_prominences_where_conventions_coincide(self, v):
        """Second oracle: ``scipy.signal.peak_prominences(-v, find_peaks(-v))``.

        Convention differences (hence the restriction to distinct values):
        (1) scipy extends a side to the array boundary when it holds no deeper point
        and takes the max there; key-col EXCLUDES such a side, and the global minimum
        takes the sea level ``max(v)``; (2) scipy stops only at strictly deeper points
        on both sides, whereas an equal value on the left counts as deeper here;
        (3) scipy reports a flat minimum at its middle sample, here at its first.
        With distinct values (2) and (3) vanish; (1) makes ours >= scipy's, with
        equality exactly where both sides hold a strictly deeper point."""
        peaks, _ = find_peaks(-v)
        if peaks.size == 0:
            return
        sp = peak_prominences(-v, peaks)[0]
        pr = prominence(v)
        for i, s in zip(peaks, sp):
            deeper_left = np.any(v[:i] < v[i])
            deeper_right = np.any(v[i + 1:] < v[i])
            if deeper_left and deeper_right:
                assert pr[i] == s
            else:
                assert pr[i] >= s
        # every strict interior minimum is a scipy peak and vice versa
        interior = {i for i in range(1, v.size - 1) if v[i - 1] > v[i] < v[i + 1]}
        assert set(peaks.tolist()) == interior

    def test_scipy_convention_differences_pinned(self):
        v = np.array([2.0, 0.0, 0.0, 3.0, 0.0, 1.0])
        peaks, _ = find_peaks(-v)
        assert peaks.tolist() == [1, 4]                  # flat minimum {1,2} -> middle 1
        assert peak_prominences(-v, peaks)[0].tolist() == [2.0, 1.0]
        # key-col: index 4 has no deeper point on its right -> that side is excluded and
        # the left col (max v[2..4] = 3, the equal-depth 0 at index 2 counts as deeper)
        # gives 3; scipy instead uses the right boundary (col 1).  Index 1 is the first
        # global minimum -> sea level 3; scipy gives 2 (its left boundary col).
        np.testing.assert_array_equal(prominence(v), [0, 3, 0, 0, 3, 0])

    def test_non_valleys_are_zero(self):
        np.testing.assert_array_equal(prominence([0.0, 1.0, 2.0, 3.0]), [3, 0, 0, 0])
        np.testing.assert_array_equal(prominence([4.0]), [0.0])
        np.testing.assert_array_equal(prominence([1.0, 1.0, 1.0]), [0, 0, 0])


# =========================================================== input validation

class TestValidation:

    @pytest.mark.parametrize("fn", [sublevel_persistence, prominence])
    @pytest.mark.parametrize("bad", [[0.0, np.inf, 1.0], [-np.inf], [1.0, np.nan, -np.inf]])
    def test_infinite_values_rejected(self, fn, bad):
        with pytest.raises(ValueError, match=r"values: contains \+inf/-inf"):
            fn(np.array(bad))

    @pytest.mark.parametrize("fn", [sublevel_persistence, prominence])
    @pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.float64(1.0)])
    def test_non_1d_rejected(self, fn, bad):
        with pytest.raises(ValueError, match="values: expected a 1-D curve"):
            fn(bad)

    @pytest.mark.parametrize("bad, msg", [
        ([0.1, np.nan, 0.3], "lifetimes: contains NaN or inf"),
        ([0.1, np.inf], "lifetimes: contains NaN or inf"),
        ([0.1, -0.2, 0.3], "lifetimes: negative persistence"),
        ([], "lifetimes: empty spectrum"),
        (np.ones((2, 2)), "lifetimes: expected a 1-D array"),
    ])
    def test_bad_lifetimes_rejected(self, bad, msg):
        for fn in (kneedle, kneedle_elbow):
            with pytest.raises(ValueError, match=msg):
                fn(bad)


# =================================================================== kneedle

def _bimodal(small_ints, large_ints, base, gap, eps=1e-3):
    """m small lifetimes within ``base + [0, 0.1]`` and k large ones a ``gap`` higher."""
    small = [base + eps * s for s in small_ints]
    large = [base + 0.1 + gap + eps * s for s in large_ints]
    return small, large


ints = st.integers(0, 100)


class TestKneedleRule:

    def test_rule_by_hand(self):
        # convex: knee below the chord at the largest sub-threshold value, tau = successor
        k = kneedle([0.05, 0.9, 0.01, 0.03, 1.0, 0.02])
        assert k.sorted == (0.01, 0.02, 0.03, 0.05, 0.9, 1.0)
        assert (k.side, k.knee_index, k.tau_index, k.tau) == ("below", 3, 4, 0.9)
        assert k.gap == pytest.approx(0.85)
        # concave: knee above the chord at the smallest survivor itself
        k = kneedle([0.01, 0.02, 0.9, 0.95, 1.0, 1.05, 1.1])
        assert (k.side, k.knee_index, k.tau_index, k.tau) == ("above", 2, 2, 0.9)
        assert k.gap == pytest.approx(0.88)
        assert kneedle_elbow([0.01, 0.02, 0.9, 0.95, 1.0, 1.05, 1.1]) == 0.9

    def test_degenerate_cases(self):
        assert kneedle([0.588]) == Knee(0.588, 0, None, (0.588,), "degenerate")  # task 1
        assert kneedle([0.4, 0.2]) == Knee(0.4, 1, pytest.approx(0.2), (0.2, 0.4),
                                           "degenerate")
        assert kneedle([0.3, 0.3]) == Knee(0.3, 0, None, (0.3, 0.3), "degenerate")
        for flat in ([0.1, 0.2, 0.3], [1.0, 2.0, 3.0, 4.0], [0.5, 0.5, 0.5]):
            k = kneedle(flat)
            assert (k.tau, k.side, k.knee_index, k.gap, k.tau_index) == \
                (np.inf, "none", None, None, None)
            assert not k.survivors(flat).any()
        assert kneedle_elbow([0.0, 0.0, 1.0]) == 1.0

    def test_ties_in_distance_take_smallest_index(self):
        # x = i/4 and y = (0, 0, .5, 1, 1) are exact: x - y = (0, .25, 0, -.25, 0), a tie
        # between i = 1 (below -> tau = 2) and i = 3 (above -> tau = 4); i = 1 wins
        k = kneedle([4.0, 0.0, 2.0, 0.0, 4.0])
        assert (k.knee_index, k.side, k.tau, k.tau_index) == (1, "below", 2.0, 2)

    @MEDIUM
    @given(st.lists(st.floats(0, 1e3, allow_nan=False, width=64), min_size=1, max_size=30))
    def test_structural_properties(self, lifetimes):
        """tau is a lifetime (or +inf); the survivors {pers >= tau} are exactly the sorted
        tail from the tau position; the realized gap (max sub, min survivor] is > 0."""
        k = kneedle(lifetimes)
        s = np.array(k.sorted)
        assert np.all(np.diff(s) >= 0) and sorted(lifetimes) == list(k.sorted)
        if k.side == "none":
            assert k.tau == np.inf and len(lifetimes) >= 3
            return
        t = k.tau_index
        assert k.tau == s[t]
        assert int(k.survivors(lifetimes).sum()) == s.size - t
        if t > 0:
            assert s[t - 1] < s[t] and k.gap == s[t] - s[t - 1] > 0
        else:
            assert k.gap is None
        assert kneedle(list(reversed(lifetimes))) == k       # order-free

    @MEDIUM
    @given(st.lists(st.floats(0, 1e3, allow_nan=False, width=64), min_size=1, max_size=30),
           st.integers(-20, 20))
    def test_exact_power_of_two_scale_invariance(self, lifetimes, e):
        k, k2 = kneedle(lifetimes), kneedle([x * 2.0 ** e for x in lifetimes])
        assert (k2.side, k2.knee_index) == (k.side, k.knee_index)
        assert k2.tau == k.tau * 2.0 ** e

    @MEDIUM
    @given(st.lists(ints, min_size=1, max_size=15), st.lists(ints, min_size=1, max_size=15),
           st.floats(0, 5), st.floats(20, 1e3))
    def test_bimodal_survivors_are_exactly_the_large_cluster(self, si, li, base, gap):
        """``lem:elbow``: with the gap (>= 20) far wider than the within-cluster spread
        (<= 0.1) -- normalized within-cluster steps <= 0.1/20 < 1/(n-1) for n <= 30 --
        the elbow falls into the gap and, by the inclusive rule, tau = min(large)."""
        small, large = _bimodal(si, li, base, gap)
        lt = small + large
        assume(len(lt) >= 2)
        k = kneedle(lt)
        assert k.tau == min(large)
        np.testing.assert_array_equal(k.survivors(lt), [False] * len(small) + [True] * len(large))
        if len(small) >= 2 or len(large) >= 2:
            assert k.gap == min(large) - max(small)


class TestKneedleVsKneed:
    """Oracle: ``kneed.KneeLocator(x, sorted, curve='convex', direction='increasing',
    online=False, S=1.0)``.

    Finding.  On a convex spectrum (few long-lived valleys) kneed's knee is the
    point farthest from the chord -- the LAST point before the jump, i.e. the largest
    sub-threshold lifetime, the lower edge of the gap -- and it equals our
    ``knee_index``; our tau is its successor, the smallest survivor
    (``tau_index = kneed knee + 1``).  The paper's text supports the successor: the
    elbow "sits at the upper edge of the gap" and "under the inclusive
    pers >= tau rule it coincides with the smallest survivor by construction"
    (``fig:t3-filtration`` caption; ``lem:elbow``: realized separation
    ``(max subthreshold, min survivor]``).  Reading kneed's knee value itself as tau
    would, under the inclusive rule, admit the largest spurious valley.
    """

    @staticmethod
    def kneed_knee(sorted_lifetimes, online=False):
        n = len(sorted_lifetimes)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            kl = KneeLocator(np.arange(n), sorted_lifetimes, curve="convex",
                             direction="increasing", online=online, S=1.0)
        return None if kl.knee is None else int(kl.knee)

    @MEDIUM
    @given(st.lists(ints, min_size=3, max_size=20, unique=True),
           st.lists(ints, min_size=1, max_size=2, unique=True),
           st.floats(0, 5), st.floats(20, 1e3))
    def test_convex_bimodal_ours_is_kneed_plus_one(self, si, li, base, gap):
        """m >= 3 short-lived, k <= 2 long-lived, distinct within each cluster."""
        small, large = _bimodal(si, li, base, gap)
        k = kneedle(small + large)
        s = list(k.sorted)
        kn = self.kneed_knee(s)
        assert kn == len(small) - 1 == k.knee_index     # largest sub-threshold lifetime
        assert k.side == "below" and k.tau_index == kn + 1
        assert k.tau == s[kn + 1] == min(large)          # ours: its successor

    def test_pinned_kneed_offline_returns_last_point_for_three_tight_gates(self):
        """Disagreement beyond the +1 shift (kneed offline artefact, not a kneedle
        property): with >= 3 tightly clustered long-lived values, kneed's
        ``argrelextrema(..., mode='clip')`` counts the curve's END point as a local
        maximum of the difference curve, and the difference curve drops by more than
        ``S * mean(dx)`` inside the tight long-lived cluster before any local minimum,
        so offline kneed returns the largest lifetime as the knee.  ``online=True``
        corrects it to the farthest point (our ``knee_index``)."""
        s = [0.01, 0.02, 0.03, 0.04, 0.05, 1.0, 1.01, 1.02]
        k = kneedle(s)
        assert (k.knee_index, k.side, k.tau) == (4, "below", 1.0)
        assert self.kneed_knee(s) == 7
        assert self.kneed_knee(s, online=True) == 4 == k.tau_index - 1

    def test_pinned_kneed_skips_global_farthest_point(self):
        """Disagreement in knee location: two gaps.  The farthest point from the chord
        is i = 5 (|x - y| = 0.4012 vs 0.3983 at i = 3), but kneed scans from the
        long-lived end and accepts a local maximum only if the difference curve then
        falls below ``max - S * mean(dx)`` (= max - 1/7) before the next local minimum;
        after i = 5 it falls only to 0.278 (i = 4, a local minimum), so kneed passes to
        i = 3 (both offline and online).  ``lem:elbow`` defines the elbow as "the point
        farthest from the diagonal", which is our i* = 5 -> tau = 0.9 (2 survivors);
        kneed's knee + 1 would give tau = 0.3 (4 survivors)."""
        s = [0.01, 0.02, 0.03, 0.04, 0.3, 0.32, 0.9, 1.0]
        x = np.arange(8) / 7
        y = (np.array(s) - 0.01) / 0.99
        assert int(np.argmax(np.abs(x - y))) == 5
        k = kneedle(s)
        assert (k.knee_index, k.side, k.tau, k.tau_index) == (5, "below", 0.9, 6)
        assert self.kneed_knee(s) == 3 and self.kneed_knee(s, online=True) == 3

    def test_pinned_concave_spectrum(self):
        """Many long-lived, few short-lived valleys (concave): convex-mode kneed only
        looks below the chord and, offline, returns the END point (same clip artefact);
        ours takes the knee above the chord, tau = the smallest survivor."""
        s = [0.01, 0.02, 0.9, 0.95, 1.0, 1.05, 1.1]
        k = kneedle(s)
        assert (k.side, k.knee_index, k.tau) == ("above", 2, 0.9)
        assert self.kneed_knee(s) == 6

    def test_pinned_small_and_flat_spectra(self):
        """n = 3 with one long-lived valley: kneed (S = 1) cannot register the drop
        (it needs a fall of 1/(n-1) = 0.5 below the maximum 0.5 within the curve) and
        finds no knee; ours gives the long-lived one.  Evenly spaced / all-equal: kneed
        finds no knee (all-equal normalizes by 0 -> NaN), ours returns tau = +inf --
        both register no gap."""
        assert self.kneed_knee([0.01, 0.02, 1.0]) is None
        assert kneedle([0.01, 0.02, 1.0]).tau == 1.0
        assert self.kneed_knee([1.0, 2.0, 3.0, 4.0]) is None
        assert kneedle([1.0, 2.0, 3.0, 4.0]).tau == np.inf
        assert self.kneed_knee([0.5, 0.5, 0.5]) is None
        assert kneedle([0.5, 0.5, 0.5]).tau == np.inf
