"""Input checks shared by the algorithm's modules (carrier, planner, the shell measures): each raises a
ValueError that names the argument. Written here, not taken from a library, because the
errors must name our arguments and refuse what numpy would silently coerce (bool as int,
complex, strings that parse as numbers, coordinates whose squared distances overflow)."""
from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["MAX_EXTENT", "is_int", "check_int", "check_real", "check_bool", "check_real_dtype",
           "check_extent", "check_coords", "check_index_array", "to_int", "to_positive_float",
           "as_points"]

#: largest bounding-box diagonal accepted for coordinates that enter a distance
#: computation (the states of :func:`build_carrier`, the coordinates of
#: :func:`knn_candidates` and :func:`dual_filter`, the nodes of the planner): half of
#: √(float64 max), ≈ 6.7e153. cKDTree and the filter work with squared distances, and
#: every squared distance between two points of a box of diagonal L (samples or filter
#: probes) is ≤ L²; L ≤ √max / 2 keeps each ≤ max / 4, finite with room for rounding (and
#: the rectitude sums of ``def:eta``, ≤ #states · L, finite too). Beyond it squared
#: distances overflow to inf; once kNN distances do, cKDTree answers "no neighbour"
#: (index P) and the kNN fails with an IndexError (found with coordinates × 1e155).
MAX_EXTENT = float(np.sqrt(np.finfo(np.float64).max)) / 2


def is_int(value) -> bool:
    """A Python or numpy integer, not a bool (bool is an int subclass in Python)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_int(name, value, lo, hi=None):
    if not is_int(value):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < lo or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name}: must be {rng}, got {value}")


def check_real(name, value, *, positive=False, nonnegative=False):
    """A finite real scalar: int, float or numpy real; not a bool, not a string."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a real number, got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:                  # an int beyond the float range
        finite = False
    if not finite:
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if positive and not value > 0:
        raise ValueError(f"{name}: must be a positive number, got {value!r}")
    if nonnegative and not value >= 0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")


def check_bool(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected True or False, got {value!r}")


def check_real_dtype(name, dtype):
    """Refuse every dtype but (unsigned) integers and floats: complex (numpy would drop the
    imaginary part with only a ComplexWarning), bool, strings (numpy parses "1.5"), object."""
    if dtype.kind not in "iuf":
        what = {"c": "a complex", "b": "a boolean", "U": "a string", "S": "a bytes",
                "O": "an object"}.get(dtype.kind, "a non-numeric")
        raise ValueError(f"{name}: expected real numbers, got {what} dtype ({dtype})")


def check_extent(name, x):
    """Refuse coordinates whose bounding-box diagonal exceeds :data:`MAX_EXTENT`
    (``x``: a finite (n, d) array)."""
    if x.size == 0:
        return
    with np.errstate(over="ignore", invalid="ignore"):
        # fast sufficient test (flat reductions are ~7x faster than per-column ones):
        # every column's span is ≤ max(x) − min(x), so the diagonal ≤ √d · that
        if np.sqrt(x.shape[1]) * (float(np.max(x)) - float(np.min(x))) <= MAX_EXTENT:
            return
        span = np.max(x, axis=0).astype(np.float64) - np.min(x, axis=0)
        m = float(np.max(span))
        # scaled 2-norm: squaring a large span would overflow before the comparison
        diag = m * float(np.sqrt(np.sum((span / m) ** 2))) if 0.0 < m < np.inf else m
    if not diag <= MAX_EXTENT:
        raise ValueError(f"{name}: coordinates too large: their bounding-box diagonal is "
                         f"{diag:.3g}, above {MAX_EXTENT:.3g} = √(float64 max)/2, where squared "
                         "distances overflow; rescale the data")


def check_coords(name, x):
    """A finite, real (n, d) array within :data:`MAX_EXTENT`; returned as ``np.asarray(x)``
    (the same object for an ndarray: no cast)."""
    x = np.asarray(x)
    check_real_dtype(name, x.dtype)
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"{name}: expected a non-empty 2-D (n, d) array, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: contains NaN or inf")
    check_extent(name, x)
    return x


def check_index_array(name, x, n, *, lo=0, ndim=1):
    """An integer array with every entry in [lo, n); returned as ``np.asarray(x)``.
    An empty array of any real dtype is accepted (``[]`` is float64 in numpy)."""
    x = np.asarray(x)
    if x.size == 0 and x.dtype.kind in "iuf":
        return x
    if x.dtype.kind not in "iu":
        raise ValueError(f"{name}: expected integer indices, got dtype {x.dtype}")
    if x.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-D array, got shape {x.shape}")
    if x.min() < lo or x.max() >= n:
        raise ValueError(f"{name}: indices must lie in [{lo}, {n}), got {x.min()}..{x.max()}")
    return x


# ------------------------------------------------- the shell measures' argument checks
# (``name must be ...`` messages, converting: the convention of ellipsoid / shells / jschannel)
def to_int(value, name: str, minimum: int) -> int:
    """``value`` as an int ≥ ``minimum`` (any integral type but bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def to_positive_float(value, name: str) -> float:
    """``value`` as a positive finite float."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def as_points(points, name: str = "points") -> np.ndarray:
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
