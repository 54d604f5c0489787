"""Training cost of one ψθ on a 25k-node carrier (issue: ≤ 60 s on 2 cores).

Carriers (``app:impl``'s scale: 25k nodes, k = 12): ``synthetic_trajectories(n_states,
D=29, seed)`` (two-room walled domain lifted to D = 29 with gait dimensions), and the
PointMaze-medium task 1 D⁺ that T4 uses (200 MuJoCo trajectories, (x, y, vx, vy), D = 4,
≈ 52k states subsampled to 25k; generated here, ~5 s, not part of the target). ψθ: the default
:class:`topogates.embedding.EmbeddingConfig` (ReLU MLP 29 → 64 → 64 → 16, minibatch
Adam, 2000 steps at most, early stopping on a trajectory-level held-out split). Training
pins ``torch.set_num_threads(config.num_threads)``; the benchmark runs it with 1 and 2
threads. Also timed: the Jacobian activity spectrum (vmap(jacrev), 25k × 16 × 29) and the
λ₊ estimators, which are not part of the target.

The machine's load average is printed before and after: the target is for an idle
2-core machine, and a loaded one inflates the times.

Run:  python benchmarks/bench_embedding.py [--no-pointmaze]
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
from topogates.embedding import EmbeddingConfig, jacobians, train_embedding  # noqa: E402
from topogates.spectral import activity_spectrum, m_eff_estimates  # noqa: E402

TARGET_S = 60.0


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def pointmaze_trajectories():
    """D⁺ of PointMaze-medium task 1 (T4's CARRIER_SOURCE), 200 successful trajectories."""
    from topogates.envs.oracle import OracleConfig, generate
    arr = generate(OracleConfig(maze="medium", task=1, n_success=200, seed=0))
    return np.split(arr["states"], np.cumsum(arr["lengths"])[:-1])


def bench(name, trajs):
    t = time.perf_counter()
    c = build_carrier(trajs, k=12, max_nodes=25000)
    print(f"[{name}] carrier: P={c.n_nodes} D={c.states.shape[1]} edges={c.n_edges} "
          f"({time.perf_counter() - t:.1f} s to build); cores={os.cpu_count()}; {_load()}")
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


def main():
    print(_load())
    bench("two_rooms_gait29", synthetic_trajectories(25200, D=29, seed=1))
    if "--no-pointmaze" not in sys.argv:
        t = time.perf_counter()
        trajs = pointmaze_trajectories()
        print(f"PointMaze D⁺: {sum(len(x) for x in trajs)} states in {len(trajs)} trajectories "
              f"({time.perf_counter() - t:.1f} s of MuJoCo)")
        bench("pointmaze", trajs)
    print(_load())


if __name__ == "__main__":
    main()
