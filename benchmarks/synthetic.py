"""Synthetic carrier data at the paper's scale (``app:impl``: 25k nodes, D = 29, k = 12).

Trajectories of the two-room walled domain (x, y, vx, vy) lifted to D = 29 with 25
"gait" dimensions: smooth periodic functions of a per-trajectory phase that advances
every step (the nuisance motion of ``sec:method-setup``), plus small noise. Seeded.
"""
from __future__ import annotations

import numpy as np

from topogates.envs.walled import two_rooms


def synthetic_trajectories(n_states: int, D: int = 29, seed: int = 0):
    rng = np.random.default_rng(seed)
    dom = two_rooms()
    base = []
    total = 0
    while total < n_states:
        tr = dom.trajectories(rng, 20, step=0.1)
        base += tr
        total += sum(len(t) for t in tr)
    freqs = rng.uniform(0.5, 2.0, size=D - 4)
    phases0 = rng.uniform(0, 2 * np.pi, size=D - 4)
    out, total = [], 0
    for tr in base:
        T = len(tr)
        phase = rng.uniform(0, 2 * np.pi) + 0.7 * np.arange(T)
        gait = np.sin(np.outer(phase, freqs) + phases0) + 0.05 * rng.standard_normal((T, D - 4))
        out.append(np.hstack([tr, gait]))
        total += T
        if total >= n_states:
            break
    return out
