r"""Multiscale cubical persistent H1 of the coverage, the winding-number route signature
and the route locks (``app:h1``, ``sec:method-ph-why``, ``sec:exp-recursion``).

Cubical H1 (``app:h1``, "Multiscale cubical construction")::

    xy (P, 2) planar node coordinates
      → rasterize: cells of side h (h = 0.5 maze units, then rescaled so the raster has
        at most 30,000 cells), occupied = cells holding >= 1 node          (Raster)
      → dilate the occupied mask by one cell (3 × 3 square)  "to close sampling gaps"
      → filtration f(z) = Euclidean distance (maze units) from cell z to the occupied
        coverage  (scipy.ndimage.distance_transform_edt × h; 0 on occupied cells)
      → GUDHI CubicalComplex(top_dimensional_cells = f), dimension-1 intervals,
        the essential interval(s) (death = +inf) discarded                  (H1Barcode)

The sublevel sets are the offsets :math:`K_\epsilon = \{z : \mathrm{dist}(z, \mathcal
C) \le \epsilon\}` (``app:h1``): a hole of the coverage is born at 0 and dies at the
largest distance from the coverage inside it (its inradius, up to the raster).

Choices the paper leaves open, made here:

* **Raster.** Cell ``(i, j)`` covers ``[x0 + i h, x0 + (i+1) h) × [y0 + j h, ...)`` with
  ``(x0, y0)`` = the coordinate-wise minimum minus ``pad = 2`` cells; the raster spans
  the nodes' bounding box plus the pad on every side (so the unbounded complement
  component touches the border and is never a hole). Budget rescaling: while
  ``nx · ny > budget``, ``h ← h · sqrt(nx · ny / budget) · 1.0001``.
* **Dilation** by one cell with the 3 × 3 square (8-neighbourhood).
* **Essential interval.** On a full rectangular raster with finite values the last
  sublevel set is the whole (contractible) rectangle, so dimension 1 has no essential
  interval; the discard step is kept as the paper states it and the number of
  discarded intervals is reported (``H1Barcode.n_essential``).
* **Location** of a bar: the centre of its death cell (GUDHI
  ``cofaces_of_persistence_pairs``, Fortran-order cell indices) -- the point of the
  hole farthest from the coverage.

Winding number (``app:h1``, "winding-number route lock")::

    w(path; H) = (1 / 2π) Σ_i wrap(θ_{i+1} − θ_i),   θ_i = atan2(y_i − H_y, x_i − H_x),
    wrap(δ) ∈ (−π, π]   (the branch-cut correction)

an integer for a closed polygon not through ``H``, unchanged under homotopies in the
plane minus ``H``, ±1 per circumnavigation. The *signature* of a route relative to a
reference route is the winding number of the closed loop ``route ⊕ reverse(reference)``
(endpoint gaps closed by straight segments): 0 for the reference, ±1 for a route that
passes ``H`` on the other side.

Route locks (the decision-loop instruments; the paper gives the rules in words only):

* :func:`winding_lock` -- two routes with reference windings ``a_0, a_1`` (turns,
  ``|a_1 − a_0| ≈ 1`` when they pass ``H`` on opposite sides). With
  ``u_t = (w_t − (a_0 + a_1)/2) · sign(a_1 − a_0)`` (the executed path's accumulated
  winding relative to the decision midpoint), the lock holding route 0 switches to 1
  only when ``u_t ≥ +hysteresis/2`` and back only when ``u_t ≤ −hysteresis/2``: the two
  switching thresholds are ``hysteresis`` = half a turn apart ("a hysteresis of half a
  turn"). Routes whose windings coincide (``|a_1 − a_0| < 1/2``) are not discriminated
  and the caller falls back to the geometric rule (``app:h1``).
* :func:`geometric_lock` -- nearest-waypoint rule with a distance hysteresis (1.5 maze
  units): the lock switches to the other route when its nearest waypoint is closer than
  the held route's nearest waypoint by more than ``margin``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

__all__ = ["Raster", "rasterize", "coverage_filtration", "cubical_h1", "H1Barcode", "h1_barcode",
           "winding_increments", "winding_number", "cumulative_winding", "route_signature",
           "winding_lock", "geometric_lock", "count_switches", "H_DEFAULT", "BUDGET"]

H_DEFAULT = 0.5      #: grid spacing before the budget rescaling (maze units, app:h1)
BUDGET = 30_000      #: cell budget of the raster (app:h1)


def _as_xy(xy, name: str = "xy") -> np.ndarray:
    a = np.asarray(xy, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1:
        raise ValueError(f"{name}: expected a (P, 2) array of planar coordinates, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: coordinates must be finite")
    return a


# ------------------------------------------------------------------ raster
@dataclass(frozen=True)
class Raster:
    """Occupancy raster. ``mask[i, j]``: cell ``i`` along x, ``j`` along y is occupied.

    origin (x0, y0): lower-left corner of cell (0, 0); h: cell side after rescaling;
    h_requested: the spacing asked for; rescaled: whether the budget forced a coarser h.
    """
    mask: np.ndarray
    origin: tuple
    h: float
    h_requested: float
    rescaled: bool

    @property
    def shape(self) -> tuple:
        return tuple(self.mask.shape)

    def centres(self, idx) -> np.ndarray:
        """Centres (maze units) of cells given as (k, 2) integer (i, j) indices."""
        idx = np.atleast_2d(np.asarray(idx))
        return np.asarray(self.origin) + (idx + 0.5) * self.h


def rasterize(xy, h: float = H_DEFAULT, budget: int = BUDGET, pad: int = 2) -> Raster:
    """Occupancy raster of planar points (see the module docstring for the convention).

    Raises ValueError for bad ``xy``, ``h <= 0``, ``budget < 16`` or ``pad < 1``."""
    p = _as_xy(xy)
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"h: must be a positive finite number, got {h!r}")
    if int(budget) < 16:
        raise ValueError(f"budget: must be >= 16 cells, got {budget!r}")
    if int(pad) < 1:
        raise ValueError(f"pad: must be >= 1 cell, got {pad!r}")
    lo, hi = p.min(axis=0), p.max(axis=0)
    hh = float(h)

    def dims(step):
        n = np.floor((hi - lo) / step).astype(int) + 1 + 2 * int(pad)
        return int(n[0]), int(n[1])

    nx, ny = dims(hh)
    while nx * ny > budget:
        hh *= math.sqrt(nx * ny / budget) * 1.0001
        nx, ny = dims(hh)
    origin = lo - int(pad) * hh
    ij = np.floor((p - origin) / hh).astype(int)
    ij = np.clip(ij, 0, [nx - 1, ny - 1])
    mask = np.zeros((nx, ny), dtype=bool)
    mask[ij[:, 0], ij[:, 1]] = True
    return Raster(mask=mask, origin=(float(origin[0]), float(origin[1])), h=hh,
                  h_requested=float(h), rescaled=hh != float(h))


def coverage_filtration(raster: Raster, dilation: int = 1) -> tuple[np.ndarray, np.ndarray]:
    r"""``(f, occupied)``: the one-cell-dilated occupancy and the filtration
    :math:`f(z) = h \cdot \mathrm{EDT}(z)`, the Euclidean distance from cell ``z`` to the
    nearest occupied cell in maze units (0 on occupied cells)."""
    if int(dilation) < 0:
        raise ValueError(f"dilation: must be >= 0, got {dilation!r}")
    occ = raster.mask
    if dilation:
        occ = ndimage.binary_dilation(occ, structure=np.ones((3, 3), bool), iterations=int(dilation))
    f = ndimage.distance_transform_edt(~occ) * raster.h
    return f, occ


def cubical_h1(filtration: np.ndarray, *, keep_essential: bool = False):
    """Dimension-1 intervals of the sublevel cubical filtration (GUDHI CubicalComplex on
    the top-dimensional cells). Returns ``(intervals (k, 2), death_cells (k,) Fortran
    flat indices or -1, n_essential)``; essential intervals (death = +inf) are discarded
    unless ``keep_essential``."""
    import gudhi
    f = np.asarray(filtration, dtype=float)
    if f.ndim != 2:
        raise ValueError(f"filtration: expected a 2-D array, got shape {f.shape}")
    cc = gudhi.CubicalComplex(top_dimensional_cells=f)
    cc.compute_persistence(homology_coeff_field=2, min_persistence=0.0)
    regular, essential = cc.cofaces_of_persistence_pairs()
    reg1 = regular[1] if len(regular) > 1 else np.zeros((0, 2), dtype=np.int64)
    ess1 = essential[1] if len(essential) > 1 else np.zeros(0, dtype=np.int64)
    flat = f.ravel(order="F")
    iv = np.column_stack([flat[reg1[:, 0]], flat[reg1[:, 1]]]) if len(reg1) else np.zeros((0, 2))
    death_cells = reg1[:, 1].astype(np.int64) if len(reg1) else np.zeros(0, dtype=np.int64)
    keep = iv[:, 1] > iv[:, 0]
    iv, death_cells = iv[keep], death_cells[keep]
    if keep_essential and len(ess1):
        iv = np.vstack([iv, np.column_stack([flat[ess1], np.full(len(ess1), np.inf)])])
        death_cells = np.r_[death_cells, np.full(len(ess1), -1)]
    return iv, death_cells, int(len(ess1))


@dataclass(frozen=True, eq=False)
class H1Barcode:
    """Finite H1 bars of the coverage, longest first.

    intervals (k, 2) [birth, death] in maze units; lifetimes (k,); locations (k, 2) death-
    cell centres (NaN for a kept essential interval); raster; n_essential: intervals
    discarded for having infinite death.
    """
    intervals: np.ndarray
    lifetimes: np.ndarray
    locations: np.ndarray
    raster: Raster = field(repr=False)
    n_essential: int = 0

    @property
    def top(self) -> float:
        return float(self.lifetimes[0]) if self.lifetimes.size else 0.0

    @property
    def second(self) -> float:
        return float(self.lifetimes[1]) if self.lifetimes.size > 1 else 0.0

    def dominant(self, ratio: float = 2.0, min_cells: float = 2.0) -> bool:
        """One dominant finite bar: the longest lifetime is finite, at least ``ratio``
        times the second, and at least ``min_cells`` raster cells long (the paper does not
        define "dominant"; its task-4 barcode, 2.236 vs 0.944, has ratio 2.37)."""
        t = self.top
        return bool(self.lifetimes.size >= 1 and math.isfinite(t) and t >= min_cells * self.raster.h
                    and t >= ratio * self.second)


def h1_barcode(xy, *, h: float = H_DEFAULT, budget: int = BUDGET, dilation: int = 1,
               keep_essential: bool = False) -> H1Barcode:
    """The ``app:h1`` cubical H1 readout of planar coordinates (module docstring)."""
    R = rasterize(xy, h=h, budget=budget)
    f, _ = coverage_filtration(R, dilation)
    iv, dc, n_ess = cubical_h1(f, keep_essential=keep_essential)
    life = iv[:, 1] - iv[:, 0] if len(iv) else np.zeros(0)
    order = np.argsort(-life, kind="stable")
    iv, life, dc = iv[order], life[order], dc[order]
    loc = np.full((len(dc), 2), np.nan)
    ok = dc >= 0
    if ok.any():
        i, j = np.unravel_index(dc[ok], f.shape, order="F")
        loc[ok] = R.centres(np.column_stack([i, j]))
    return H1Barcode(intervals=iv, lifetimes=life, locations=loc, raster=R, n_essential=n_ess)


# ------------------------------------------------------------------ winding number
def winding_increments(path, hole, *, branch_cut: bool = True) -> np.ndarray:
    """Angle increments (radians) of ``path`` seen from ``hole``; with ``branch_cut``
    each raw difference of atan2 angles is wrapped into (−π, π] (the correction that makes
    the sum count turns). Raises ValueError if a vertex coincides with ``hole``."""
    p = _as_xy(path, "path")
    c = np.asarray(hole, dtype=float).reshape(2)
    d = p - c
    if np.any(np.hypot(d[:, 0], d[:, 1]) == 0):
        raise ValueError("path: a vertex coincides with the hole point (winding undefined)")
    th = np.arctan2(d[:, 1], d[:, 0])
    dth = np.diff(th)
    if branch_cut:
        dth = np.pi - np.mod(np.pi - dth, 2 * np.pi)          # wrap into (−π, π]
    return dth


def winding_number(path, hole, *, closed: bool = False, branch_cut: bool = True) -> float:
    """``(1/2π) Σ wrap(Δθ)`` in turns; ``closed`` adds the segment back to the first vertex
    (then the value is an integer up to rounding for a polygon avoiding ``hole``)."""
    p = _as_xy(path, "path")
    if closed:
        p = np.vstack([p, p[:1]])
    return float(np.sum(winding_increments(p, hole, branch_cut=branch_cut)) / (2 * np.pi))


def cumulative_winding(path, hole, *, branch_cut: bool = True) -> np.ndarray:
    """(T,) accumulated winding (turns) of the executed path up to each vertex (0 at t = 0)."""
    return np.r_[0.0, np.cumsum(winding_increments(path, hole, branch_cut=branch_cut))] / (2 * np.pi)


def route_signature(route, reference, hole, *, branch_cut: bool = True) -> int:
    """Integer signature of ``route`` relative to ``reference``: the winding number of the
    closed loop ``route ⊕ reverse(reference)`` around ``hole``."""
    loop = np.vstack([_as_xy(route, "route"), _as_xy(reference, "reference")[::-1]])
    return int(round(winding_number(loop, hole, closed=True, branch_cut=branch_cut)))


# ------------------------------------------------------------------ route locks
def count_switches(states) -> int:
    """Number of changes of the held route along a lock trace."""
    s = np.asarray(states)
    return int(np.count_nonzero(s[1:] != s[:-1])) if s.size > 1 else 0


def winding_lock(path, hole, route_windings, initial: int, *, hysteresis: float = 0.5,
                 winding=cumulative_winding) -> np.ndarray | None:
    """Route held at each vertex by the winding-number lock (module docstring).

    route_windings: (a_0, a_1), each route's accumulated winding (turns) from start to goal;
    initial: the route committed at deployment. Returns the (T,) trace, or None when the
    two windings differ by less than half a turn (not discriminating: fall back)."""
    a = np.asarray(route_windings, dtype=float)
    if a.shape != (2,):
        raise ValueError(f"route_windings: expected two routes' windings, got shape {a.shape}")
    if initial not in (0, 1):
        raise ValueError(f"initial: expected route 0 or 1, got {initial!r}")
    if not hysteresis > 0:
        raise ValueError(f"hysteresis: must be > 0 turns, got {hysteresis!r}")
    if abs(a[1] - a[0]) < 0.5:
        return None
    u = (np.asarray(winding(path, hole)) - a.mean()) * np.sign(a[1] - a[0])
    out = np.empty(u.size, dtype=np.int64)
    c = int(initial)
    for t, ut in enumerate(u):
        if c == 0 and ut >= hysteresis / 2:
            c = 1
        elif c == 1 and ut <= -hysteresis / 2:
            c = 0
        out[t] = c
    return out


def geometric_lock(path, waypoints, initial: int, *, margin: float = 1.5) -> np.ndarray:
    """Route held at each vertex by the nearest-waypoint lock with distance hysteresis
    ``margin``: switch from the held route ``c`` to ``c'`` when
    ``d(x_t, W_c) − d(x_t, W_c') > margin``, ``d(x, W) = min_k |x − w_k|``."""
    from scipy.spatial import cKDTree
    p = _as_xy(path, "path")
    if not 0 <= initial < len(waypoints):
        raise ValueError(f"initial: expected a route index in [0, {len(waypoints)}), got {initial!r}")
    if margin < 0:
        raise ValueError(f"margin: must be >= 0, got {margin!r}")
    D = np.column_stack([cKDTree(_as_xy(w, "waypoints")).query(p)[0] for w in waypoints])
    out = np.empty(len(p), dtype=np.int64)
    c = int(initial)
    for t in range(len(p)):
        best = int(np.argmin(D[t]))
        if best != c and D[t, c] - D[t, best] > margin:
            c = best
        out[t] = c
    return out
