"""1D sublevel persistence (union-find, elder rule), topographic prominence, kneedle elbow.

Paper: ``def:persist``, ``lem:elbow``, ``rem:elbow-robust``, ``app:detector-control``
and the caption of ``fig:t3-filtration``.

Three independent pieces:

* :func:`sublevel_persistence` -- the H0 bars of the sublevel filtration of a
  sampled curve (``def:persist``: union-find + elder rule; a valley is born at its
  minimum ``b`` and dies at the merging saddle ``d``; ``pers = d - b``).
* :func:`prominence` -- topographic prominence of every position under the key-col
  semantics and the sea-level convention of ``app:detector-control``, implemented
  with a different algorithm (two monotone-stack scans) and sharing no code with
  the union-find.  The paper states, and the tests verify, that the two agree
  exactly on every valley and every persistence value.
* :func:`kneedle` / :func:`kneedle_elbow` -- the data-adaptive elbow τ of the
  sorted lifetime spectrum (``lem:elbow``), with the inclusive survival rule
  ``pers >= τ``.

Conventions shared by :func:`sublevel_persistence` and :func:`prominence`
--------------------------------------------------------------------------
* **Total order.** Curve positions are ordered by ``(value, index)``: of two equal
  values the one with the smaller index is *lower* (processed first, "deeper").
  The paper does not specify tie-breaking; this is the standard simulation of
  simplicity and makes every bar's ``birth_index`` / ``death_index`` unique.
* **NaN = unmeasured shell, not a barrier.** NaN entries are dropped before the
  computation, so the measured neighbours on either side of a NaN run become
  adjacent; all reported indices refer to the ORIGINAL array.  (The paper does not
  discuss unmeasured shells; treating them as ``+inf`` barriers would instead
  split the curve and manufacture extra valleys.)
* ``+inf`` / ``-inf`` entries raise ``ValueError``: a measured shell with an
  infinite value has no meaningful depth.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Bar", "sublevel_persistence", "prominence", "kneedle_elbow", "Knee", "kneedle"]

#: Absolute tolerance on the normalized distance-to-chord ``|x_i - y_i|`` below which
#: the sorted lifetime curve is treated as lying ON the chord (no knee, no registered
#: positive gap).  Both coordinates live in [0, 1], so floating-point noise of the
#: normalization is O(1e-16); an evenly spaced spectrum such as (0.1, 0.2, 0.3)
#: produces |x - y| ~ 1e-17 instead of an exact 0.  The paper leaves this open.
KNEE_ATOL = 1e-12


@dataclass(frozen=True)
class Bar:
    """One H0 bar of the sublevel filtration of a 1D curve.

    birth_index : index (into the original array) of the valley's minimum
    death_index : index of the merging saddle (for the essential bar: of the curve maximum)
    birth, death : curve values there; persistence = death - birth
    essential : True for the deepest valley (sea-level convention: dies at the curve max)
    """
    birth_index: int
    death_index: int
    birth: float
    death: float
    persistence: float
    essential: bool = False


# --------------------------------------------------------------------------- input

def _as_curve(values, name: str = "values") -> np.ndarray:
    """Validate a 1-D curve and return it as float64 (NaN allowed, ±inf not)."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D curve, got an array of shape {a.shape}")
    if np.any(np.isinf(a)):
        bad = np.flatnonzero(np.isinf(a)).tolist()
        raise ValueError(f"{name}: contains +inf/-inf at indices {bad[:10]}; only finite "
                         "values or NaN (= unmeasured, dropped) are allowed")
    return a


# ------------------------------------------------------------ sublevel persistence

def sublevel_persistence(values) -> list[Bar]:
    r"""H0 bars of the sublevel-set filtration of a 1D curve (``def:persist``).

    The curve ``v_0 .. v_{n-1}`` is the vertex function of the path graph
    ``0 - 1 - ... - (n-1)``; the sublevel set at level ``t`` is the union of the
    vertices with ``v_i <= t`` and of the edges between two such vertices.  The
    vertices are processed in increasing ``(value, index)`` order with a union-find:

    * a vertex with no processed neighbour starts a component, born at
      ``(v_i, i)`` (a local minimum = a valley);
    * a vertex with one processed neighbour joins that component;
    * a vertex ``s`` with two processed neighbours merges their two components;
      by the **elder rule** the *younger* one (larger birth value; equal birth
      values: larger birth index) dies at ``d = v_s`` with ``death_index = s``
      and the bar ``(b, d)`` is recorded, ``pers = d - b`` (the valley depth).

    Only bars with ``d > b`` are returned: a zero-persistence pair (a component
    killed at its own birth level, as in a merge across a flat stretch at the
    minimum's height) is not a valley.  Note that a flat minimum is ONE valley,
    born at its first sample: the later samples already have a processed
    neighbour when they are reached.

    The component that never dies is that of the global minimum (ties: the lowest
    index).  It is returned as the **essential bar** with the sea-level
    convention of ``app:detector-control``: ``death = max(curve)``,
    ``death_index = argmax`` (first occurrence), ``essential=True``.  Its
    persistence is therefore the total relief ``max - min`` and may be ``0``
    (a constant curve, or a single sample): the essential bar is always returned
    for a non-empty curve, even with zero persistence -- the paper leaves this
    open; the choice keeps "one essential bar per measured curve" invariant.

    Parameters
    ----------
    values : array-like, 1-D
        The curve (e.g. the detrended shell measure ``m_det`` of ``def:detrend``).
        NaN entries are *unmeasured shells*: they are dropped, the measured
        neighbours on either side become adjacent, and all indices refer to the
        original array (a NaN shell is not a barrier).

    Returns
    -------
    list of Bar
        Sorted by ``birth_index``.  Empty for an empty or all-NaN curve.

    Raises
    ------
    ValueError
        If ``values`` is not 1-D or contains ``+inf``/``-inf``.

    Notes
    -----
    ``O(n log n)``: one stable sort plus a near-linear union-find (path halving,
    union by size).  Ordering by ``(value, index)`` makes the birth order of the
    components coincide with the processing order, so "younger" is simply "born
    later".
    """
    a = _as_curve(values)
    pos = np.flatnonzero(~np.isnan(a))          # original indices of measured shells
    v = a[pos]
    n = v.size
    if n == 0:
        return []

    order = np.argsort(v, kind="stable")        # (value, index) order
    parent = np.full(n, -1, dtype=np.int64)     # -1: not yet processed
    size = np.zeros(n, dtype=np.int64)
    birth_of = np.zeros(n, dtype=np.int64)      # root -> compact index of its minimum
    rank_of = np.empty(n, dtype=np.int64)       # compact index -> position in `order`
    rank_of[order] = np.arange(n)

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]       # path halving
            x = parent[x]
        return x

    bars: list[Bar] = []
    for k in order.tolist():
        parent[k] = k
        size[k] = 1
        birth_of[k] = k
        roots = [find(j) for j in (k - 1, k + 1) if 0 <= j < n and parent[j] != -1]
        for r in roots:
            rk = find(k)
            if r == rk:
                continue
            br, bk = birth_of[r], birth_of[rk]
            # elder rule: the component born later in (value, index) order dies
            if rank_of[br] < rank_of[bk]:
                old, young = r, rk
            else:
                old, young = rk, r
            if birth_of[young] != k:            # k itself is not a valley: plain join
                b = float(v[birth_of[young]])
                d = float(v[k])
                if d > b:
                    bars.append(Bar(birth_index=int(pos[birth_of[young]]),
                                    death_index=int(pos[k]),
                                    birth=b, death=d, persistence=d - b))
            keep_birth = birth_of[old]
            if size[old] < size[young]:
                old, young = young, old
            parent[young] = old
            size[old] += size[young]
            birth_of[old] = keep_birth

    gmin = int(order[0])                        # global minimum, lowest index on ties
    gmax = int(np.argmax(v))                    # first occurrence of the maximum
    b, d = float(v[gmin]), float(v[gmax])
    bars.append(Bar(birth_index=int(pos[gmin]), death_index=int(pos[gmax]),
                    birth=b, death=d, persistence=d - b, essential=True))
    bars.sort(key=lambda bar: bar.birth_index)
    return bars


# ---------------------------------------------------------------------- prominence

def prominence(values) -> np.ndarray:
    r"""Topographic prominence of every position (``app:detector-control``).

    Key-col semantics, implemented independently of :func:`sublevel_persistence`.
    For a position ``i`` of the (NaN-compacted) curve ``v``:

    * left deeper point ``L = max{j < i : v_j <= v_i}`` (an equal value on the left
      counts as deeper -- the same ``(value, index)`` tie-break as the elder rule);
    * right deeper point ``R = min{j > i : v_j < v_i}``;
    * the col of a side is the maximum of ``v`` over the *closed* path from ``i`` to
      that side's deeper point, ``col_L = max v[L..i]``, ``col_R = max v[i..R]``
      (an adjacent deeper point gives ``col = v_i``, i.e. prominence 0);
    * a side with no deeper point is **excluded** from the minimum (key-col rule);

    .. math::
        \mathrm{prom}(i) = \min_{\text{non-excluded sides}} \mathrm{col} - v_i,
        \qquad
        \mathrm{prom}(i) = \max v - v_i \ \text{if both sides are excluded}

    (the latter happens exactly at the global minimum with the lowest index:
    the sea-level convention).  Non-valley positions therefore get ``0``
    automatically.  The positions with ``prom > 0`` and their values coincide
    bit-for-bit with ``{(bar.birth_index, bar.persistence)}`` of the
    positive-persistence bars of :func:`sublevel_persistence` (both are
    differences of the same two curve samples), and the essential bar's
    persistence equals the prominence at its birth index.

    Parameters
    ----------
    values : array-like, 1-D
        The curve.  NaN entries are dropped for the computation exactly as in
        :func:`sublevel_persistence` (unmeasured, not barriers) and get NaN.

    Returns
    -------
    ndarray of float64, same length as ``values``

    Raises
    ------
    ValueError
        If ``values`` is not 1-D or contains ``+inf``/``-inf``.

    Notes
    -----
    ``O(n)``: one left-to-right and one right-to-left monotone-stack scan.  Each
    stack entry carries the maximum of the curve over the stretch of positions it
    "owns" (from just after the entry below it up to itself); popping the entries
    that are not deeper than ``v_i`` accumulates exactly the path maximum from the
    first deeper point to ``i``.
    """
    a = _as_curve(values)
    out = np.full(a.shape, np.nan)
    pos = np.flatnonzero(~np.isnan(a))
    v = a[pos].tolist()
    n = len(v)
    if n == 0:
        return out

    def cols(seq, deeper):
        """col on the scanned-from side for every position, None if excluded."""
        res: list[float | None] = [None] * len(seq)
        stack: list[tuple[float, float]] = []   # (value, max over the owned stretch)
        for i, x in enumerate(seq):
            run = x
            while stack and not deeper(stack[-1][0], x):
                run = max(run, stack.pop()[1])
            res[i] = run if stack else None
            stack.append((x, run))
        return res

    left = cols(v, lambda w, x: w <= x)                   # left: ties count as deeper
    right = cols(v[::-1], lambda w, x: w < x)[::-1]       # right: strictly deeper only
    top = max(v)
    prom = np.empty(n)
    for i, x in enumerate(v):
        sides = [c for c in (left[i], right[i]) if c is not None]
        prom[i] = (min(sides) if sides else top) - x
    out[pos] = prom
    return out


# -------------------------------------------------------------------------- kneedle

@dataclass(frozen=True)
class Knee:
    """Result of :func:`kneedle` on a lifetime spectrum (``lem:elbow``).

    tau : float
        The elbow; survivors are ``{pers >= tau}`` (inclusive).  ``+inf`` when the
        spectrum shows no registered positive gap (no survivor, no gate).
    knee_index : int or None
        Index into ``sorted`` of the kneedle point ``i*`` (the point farthest from
        the chord).  For ``side='degenerate'`` it is the first index of ``tau``
        in ``sorted`` (0 for n = 1; for n = 2: 1, or 0 if both are equal);
        ``None`` for ``side='none'``.
    gap : float or None
        ``tau - (largest lifetime strictly below tau)``; ``None`` if there is no
        lifetime below ``tau`` or ``tau`` is infinite.
    sorted : tuple of float
        The lifetimes in ascending order.
    side : str
        ``'below'`` (knee below the chord, convex spectrum: the jump follows the
        knee, ``tau = sorted[i*+1]``), ``'above'`` (concave: the jump precedes the
        knee, ``tau = sorted[i*]``), ``'degenerate'`` (n <= 2) or ``'none'``
        (n >= 3 on the chord: ``tau = inf``).
    """
    tau: float
    knee_index: int | None
    gap: float | None
    sorted: tuple
    side: str

    @property
    def tau_index(self) -> int | None:
        """Index into ``sorted`` of ``tau`` = the smallest survivor (None if no survivor)."""
        if self.side == "none":
            return None
        if self.side == "below":
            return self.knee_index + 1
        return self.knee_index

    def survivors(self, lifetimes) -> np.ndarray:
        """Boolean mask of the inclusive survival rule ``lifetimes >= tau``."""
        return np.asarray(lifetimes, dtype=np.float64) >= self.tau


def _as_lifetimes(lifetimes) -> np.ndarray:
    a = np.asarray(lifetimes, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"lifetimes: expected a 1-D array, got shape {a.shape}")
    if a.size == 0:
        raise ValueError("lifetimes: empty spectrum (no candidate valley); the elbow is "
                         "undefined")
    if not np.all(np.isfinite(a)):
        raise ValueError("lifetimes: contains NaN or inf; persistences of the finite "
                         "(sea-level) bars are finite by construction")
    if np.any(a < 0):
        raise ValueError(f"lifetimes: negative persistence {a.min()!r}; a lifetime "
                         "d - b is >= 0")
    return a


def kneedle(lifetimes) -> Knee:
    r"""Kneedle elbow τ of a persistence spectrum (``def:persist``, ``lem:elbow``).

    Rule (our own implementation of the paper's rule; no smoothing, no
    sensitivity parameter):

    1. sort ascending, :math:`\ell_{(0)} \le \dots \le \ell_{(n-1)}`;
    2. normalize, :math:`x_i = i/(n-1)`,
       :math:`y_i = (\ell_{(i)} - \ell_{(0)})/(\ell_{(n-1)} - \ell_{(0)})`;
    3. the knee is the point farthest from the diagonal chord,
       :math:`i^* = \arg\max_i |x_i - y_i|` (ties, within ``KNEE_ATOL`` so that an
       exact tie is not decided by rounding: smallest ``i``);
    4. τ sits at the **upper edge of the gap** and coincides with the smallest
       survivor under the inclusive rule ``pers >= τ`` (``lem:elbow``, caption of
       ``fig:t3-filtration``): if the knee lies below the chord
       (:math:`x_{i^*} - y_{i^*} > 0`, convex spectrum: few long-lived valleys)
       the steep jump follows it and :math:`\tau = \ell_{(i^*+1)}`; if it lies
       above (concave spectrum) the jump precedes it and
       :math:`\tau = \ell_{(i^*)}`.  In both cases the value strictly increases
       across the jump, so the survivors are exactly the sorted tail from the
       τ position on, and ``gap = τ - max{ℓ < τ}`` is the realized half-open
       separation ``(max subthreshold, min survivor]``.

    Degenerate cases (the paper leaves all but the first open):

    * ``n == 1``: τ = ℓ_(0); the sole candidate survives by degeneracy and no gap
      is defined (the paper's task-1 registry entry, ``rem:t3-constants``);
    * ``n == 2``: the normalized curve *is* the chord; τ = ℓ_(1), i.e. only the
      larger survives (both if they are equal);
    * ``n >= 3`` with :math:`\max|x_i - y_i| \le` ``KNEE_ATOL`` (evenly spaced, or
      all equal): no registered positive gap, τ = +inf and nothing survives --
      "a segment whose spectrum shows no registered positive gap receives no
      gate" (main text, ``sec:method-ph``).  ``KNEE_ATOL`` only absorbs the
      rounding of the normalization.

    Parameters
    ----------
    lifetimes : array-like, 1-D, non-empty, finite, >= 0
        The candidate persistences (which bars enter the spectrum -- e.g.
        whether the essential bar or trivial-zone valleys are excluded -- is
        the caller's choice).

    Returns
    -------
    Knee

    Raises
    ------
    ValueError
        If ``lifetimes`` is empty, not 1-D, or contains NaN/inf/negative values.

    Notes
    -----
    Relation to ``kneed.KneeLocator(x, y, curve='convex', direction='increasing',
    online=False, S=1.0)`` (kneed 0.9) on the sorted spectrum: on a clearly
    bimodal convex spectrum (>= 3 short-lived, <= 2 long-lived values) kneed
    reports the same farthest point ``i*`` -- the largest *sub-threshold*
    lifetime, the lower edge of the gap -- so ``τ`` here is kneed's knee's
    successor, the smallest survivor, as the paper's "upper edge of the gap"
    requires.  kneed otherwise differs by design: it scans from the long-lived
    end and returns the first local maximum of the difference curve that is
    followed by a drop of ``S * mean(Δx)`` (not necessarily the farthest point);
    offline it counts the curve's end point as a local maximum
    (``argrelextrema(mode='clip')``), so with >= 3 tight long-lived values it
    returns the largest lifetime; with only 2 short-lived and <= 2 long-lived
    values (e.g. any n = 3 spectrum) it returns no knee; its convex mode ignores
    the above-chord side.  The pinned cases are in ``tests/test_persistence.py``.
    """
    a = _as_lifetimes(lifetimes)
    s = np.sort(a, kind="stable")
    n = s.size
    srt = tuple(float(x) for x in s)

    def gap_below(tau: float) -> float | None:
        lower = s[s < tau]
        return float(tau - lower[-1]) if lower.size else None

    if n == 1:
        return Knee(tau=srt[0], knee_index=0, gap=None, sorted=srt, side="degenerate")
    if n == 2:
        return Knee(tau=srt[1], knee_index=1 if s[0] < s[1] else 0, gap=gap_below(s[1]),
                    sorted=srt, side="degenerate")
    span = s[-1] - s[0]
    if span == 0.0:
        return Knee(tau=float("inf"), knee_index=None, gap=None, sorted=srt, side="none")
    x = np.arange(n) / (n - 1)
    y = (s - s[0]) / span
    dev = x - y
    # smallest i among the points within KNEE_ATOL of the farthest: a tie in exact
    # arithmetic (common with rounded persistences) must not be decided by rounding
    ad = np.abs(dev)
    i_star = int(np.flatnonzero(ad >= ad.max() - KNEE_ATOL)[0])
    if abs(dev[i_star]) <= KNEE_ATOL:
        return Knee(tau=float("inf"), knee_index=None, gap=None, sorted=srt, side="none")
    if dev[i_star] > 0:
        side, t = "below", i_star + 1
    else:
        side, t = "above", i_star
    tau = srt[t]
    return Knee(tau=tau, knee_index=i_star, gap=gap_below(s[t]), sorted=srt, side=side)


def kneedle_elbow(lifetimes) -> float:
    r"""The elbow τ of :func:`kneedle` (``lem:elbow``); survivors are ``pers >= τ``.

    See :func:`kneedle` for the rule and the degenerate cases (``n == 1``:
    τ = the sole lifetime; ``n == 2``: τ = the larger; on the chord: ``+inf``).
    """
    return kneedle(lifetimes).tau
