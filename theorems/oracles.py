"""Independent oracles used by claims and tests: plain, slow, obviously-correct versions."""
from __future__ import annotations

import numpy as np

from topogates.carrier import XY_PROBES

__all__ = ["brute_force_filter", "probe_ratios"]


def _rk_samples(space: np.ndarray, k: int) -> np.ndarray:
    """R_k of each sample = k-th nearest *other* sample (sorted full distance matrix)."""
    d = np.sqrt(((space[:, None, :] - space[None, :, :]) ** 2).sum(-1))
    return np.sort(d, axis=1)[:, k]            # column 0 is the point itself


def _rk_probe(space: np.ndarray, z: np.ndarray, k: int, chunk: int = 512) -> np.ndarray:
    out = np.empty(len(z))
    for s in range(0, len(z), chunk):
        d = np.sqrt(((z[s:s + chunk, None, :] - space[None, :, :]) ** 2).sum(-1))
        out[s:s + chunk] = np.partition(d, k - 1, axis=1)[:, k - 1]
    return out


def probe_ratios(coords, xy, a, b, k):
    """R_k(z) / d_end(e) for the midpoint probe (d_η space) and the three xy probes,
    each by brute force. Returns (ratio_mid (E,), ratio_xy (E, 3))."""
    R = _rk_samples(coords, k)
    mid = _rk_probe(coords, 0.5 * (coords[a] + coords[b]), k) / (0.5 * (R[a] + R[b]))
    Rx = _rk_samples(xy, k)
    rxy = np.column_stack([_rk_probe(xy, xy[a] + t * (xy[b] - xy[a]), k) / (0.5 * (Rx[a] + Rx[b]))
                           for t in XY_PROBES])
    return mid, rxy


def brute_force_filter(coords, xy, a, b, k, ratio):
    """The ``lem:filter`` decision by brute force: keep iff every probe ratio ≤ ratio."""
    mid, rxy = probe_ratios(coords, xy, a, b, k)
    return (mid <= ratio) & np.all(rxy <= ratio, axis=1)


def _sorted_devs(lifetimes):
    """(sorted values, x_i − y_i on the normalised curve) or (sorted, τ) for the cases
    the rule fixes without a knee (n = 1: the value; n = 2: the larger; flat: +inf)."""
    s = sorted(float(v) for v in lifetimes)
    n = len(s)
    if n <= 2:
        return s, s[-1]
    lo, hi = s[0], s[-1]
    if hi == lo:
        return s, float("inf")
    return s, [i / (n - 1) - (v - lo) / (hi - lo) for i, v in enumerate(s)]


def kneedle_plain(lifetimes):
    """The elbow rule of ``topogates.persistence.kneedle`` written out with plain Python
    floats and loops (second implementation for confirming pinned counterexamples):
    knee = argmax |x_i − y_i| on the ascending normalised curve (first on ties); τ is the
    point after the knee if the knee is below the chord, the knee itself if above."""
    s, devs = _sorted_devs(lifetimes)
    if not isinstance(devs, list):
        return devs
    best = max(abs(d) for d in devs)
    if best <= 1e-12:
        return float("inf")
    bi = next(i for i, d in enumerate(devs) if abs(d) >= best - 1e-12)
    return s[bi + 1] if devs[bi] > 0 else s[bi]


def kneedle_convex_plain(lifetimes):
    """The one-sided (convex, kneed-like) reading of the elbow rule: the knee is the point
    farthest *below* the chord, τ its successor; no point below the chord → +inf.
    Used so that a pinned counterexample to lem:elbow / rem:elbow-robust refutes the
    paper's rule under either reading, not just under our two-sided choice."""
    s, devs = _sorted_devs(lifetimes)
    if not isinstance(devs, list):
        return devs
    best = max(devs)
    if best <= 1e-12:
        return float("inf")
    bi = next(i for i, d in enumerate(devs) if d >= best - 1e-12)
    return s[bi + 1]
