"""Training cost of one ψθ on a 25k-node carrier (issue: ≤ 60 s on 2 cores).

Carrier: ``synthetic_trajectories(n_states, D=29, seed)`` (two-room walled domain lifted
to D = 29 with gait dimensions, ``app:impl``'s scale: 25k nodes, k = 12). ψθ: the default
:class:`topogates.embedding.EmbeddingConfig` (ReLU MLP 29 → 64 → 64 → 16, minibatch
Adam, 2000 steps at most, early stopping on a trajectory-level held-out split). Training
pins ``torch.set_num_threads(config.num_threads)``; the benchmark runs it with 1 and 2
threads. Also timed: the Jacobian activity spectrum (vmap(jacrev), 25k × 16 × 29) and the
λ₊ estimators, which are not part of the target.

Run:  python benchmarks/bench_embedding.py
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from synthetic import synthetic_trajectories  # noqa: E402

from topogates import build_carrier  # noqa: E402
from topogates.embedding import (EmbeddingConfig, activity_spectrum, jacobians,  # noqa: E402
                                 m_eff_estimates, train_embedding)

TARGET_S = 60.0


def main():
    t = time.perf_counter()
    trajs = synthetic_trajectories(25200, D=29, seed=1)
    c = build_carrier(trajs, k=12, max_nodes=25000)
    print(f"carrier: P={c.n_nodes} D={c.states.shape[1]} edges={c.n_edges} "
          f"({time.perf_counter() - t:.1f} s to generate and build); cores={os.cpu_count()}")
    for threads in (1, 2):
        cfg = dataclasses.replace(EmbeddingConfig(), num_threads=threads)
        emb = train_embedding(c, cfg)
        r = emb.report
        ok = "OK" if r.seconds <= TARGET_S else "TOO SLOW"
        print(f"  train ψθ, {threads} thread(s): {r.seconds:.1f} s  ({r.steps} steps, best {r.best_step}, "
              f"early stop {r.stopped_early})  target <= {TARGET_S:.0f} s: {ok}")
        print(f"    train losses {({k: round(v, 5) for k, v in r.train.items()})}, "
              f"held-out {({k: round(v, 5) for k, v in r.val.items()})}")
    t = time.perf_counter()
    J = jacobians(emb.model, c.states)
    sp = activity_spectrum(J)
    t_j = time.perf_counter() - t
    t = time.perf_counter()
    est = m_eff_estimates(sp.eigenvalues, n_samples=sp.P, J=J, groups=c.traj_id)
    t_e = time.perf_counter() - t
    print(f"  Jacobians + Ĝ: {t_j:.1f} s; λ₊ estimators (incl. 200 bootstrap replicates): {t_e:.1f} s")
    print("  eigenvalues: " + np.array2string(sp.eigenvalues, precision=3))
    print("  m̂_eff: " + ", ".join(f"{k} {v['m_eff']}" for k, v in est.items() if isinstance(v, dict)))


if __name__ == "__main__":
    main()
