"""Shared hypothesis strategies for the property claims (one module, STYLE.md §7)."""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

__all__ = ["trajectory_sets", "points_and_weights", "carrier_specs", "make_walk_trajectories"]

_finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def trajectory_sets(draw, max_traj: int = 5, max_T: int = 15, max_D: int = 5):
    """Lists of (T_i, D) float arrays; some dimensions are frozen (constant) on purpose."""
    D = draw(st.integers(1, max_D))
    frozen = draw(st.lists(st.booleans(), min_size=D, max_size=D))
    n = draw(st.integers(1, max_traj))
    out = []
    for _ in range(n):
        T = draw(st.integers(2, max_T))
        a = draw(hnp.arrays(np.float64, (T, D), elements=st.floats(-10, 10, **_finite)))
        for d, f in enumerate(frozen):
            if f:
                a[:, d] = 1.5
        out.append(a)
    return out


@st.composite
def points_and_weights(draw, n_points: int = 3, allow_frozen: bool = False, max_D: int = 6):
    """(points (n, D), weights (D,)) with weights in (0, 1] (or with zeros if allow_frozen)."""
    D = draw(st.integers(1, max_D))
    lo = 0.0 if allow_frozen else 1e-3
    w = draw(hnp.arrays(np.float64, D, elements=st.floats(lo, 1.0, **_finite)))
    if allow_frozen and draw(st.booleans()):
        w[draw(st.integers(0, D - 1))] = 0.0
    pts = draw(hnp.arrays(np.float64, (n_points, D), elements=st.floats(-100, 100, **_finite)))
    return pts, w


def make_walk_trajectories(seed: int, n_traj: int, T: int, D: int, spread: float = 1.0):
    """Seeded drifting random walks (drift towards +x), the generic small-carrier input."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_traj):
        start = rng.normal(size=D) * spread
        steps = rng.normal(size=(T - 1, D)) * 0.2
        steps[:, 0] += 0.3
        out.append(np.vstack([start, start + np.cumsum(steps, axis=0)]))
    return out


@st.composite
def carrier_specs(draw, max_traj: int = 6, max_T: int = 25):
    """Parameters of a small carrier: (trajectories, k). Trajectories are seeded walks;
    hypothesis draws the seed, sizes and k so that shrinking reduces the problem.
    At most 6 × 25 = 150 nodes, so all-pairs checks stay exhaustive."""
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, max_traj))
    T = draw(st.integers(3, max_T))
    D = draw(st.integers(2, 5))
    k = draw(st.integers(1, 6))
    trajs = make_walk_trajectories(seed, n, T, D, spread=draw(st.sampled_from([0.3, 1.0, 5.0])))
    k = min(k, n * T - 1)
    return dict(seed=seed, n_traj=n, T=T, D=D, k=k), trajs
