"""Carrier build cost against the bare kNN query, measured in one run.

``app:impl`` reports ≈2 s on one core for 25k nodes, D = 29, k = 12 (kNN 0.8 s, dual
filter 1.2 s, Dijkstra < 0.1 s), i.e. 2.5× the kNN query. Target here: full build
≤ 1.5× the bare kNN query (cKDTree, k + 1 neighbours, workers=-1, same points), and a
build-time scaling exponent ≤ 1.15 over P = 6,250 … 100,000.

Run:  python benchmarks/bench_carrier.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from synthetic import synthetic_trajectories  # noqa: E402

from topogates import build_carrier, shell_edges, shell_profile  # noqa: E402
from topogates.carrier import leaf_sorted_self_knn  # noqa: E402


def best_of(fn, repeat=3):
    ts = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def bench(P, k=12, repeat=3):
    trajs = synthetic_trajectories(P + 200, seed=1)
    n = sum(len(t) for t in trajs)
    c = build_carrier(trajs, k=k, max_nodes=P)
    coords = c.coords

    def bare():
        tree = cKDTree(coords)
        return tree.query(coords, k=k + 1, workers=-1)

    t_knn, _ = best_of(bare, repeat)
    t_sorted, _ = best_of(lambda: leaf_sorted_self_knn(coords, k + 1), repeat)
    t_build, c = best_of(lambda: build_carrier(trajs, k=k, max_nodes=P), repeat)
    return dict(P=c.n_nodes, n_states=n, knn=t_knn, sorted_knn=t_sorted, build=t_build,
                ratio=t_build / t_knn, stages=c.filter_stats.seconds, stats=c.filter_stats)


def main():
    r = bench(25000)
    s = r["stages"]
    print(f"P={r['P']} D=29 k=12 (from {r['n_states']} states)")
    print(f"  bare kNN query (cKDTree build+query, workers=-1): {r['knn']:.3f} s")
    print(f"  build_carrier total:                             {r['build']:.3f} s")
    print(f"  ratio build / bare kNN:                          {r['ratio']:.2f}  "
          f"(target <= 1.5: {'met' if r['ratio'] <= 1.5 else 'NOT met'})")
    print("  stages: " + ", ".join(f"{k} {v:.3f}s" for k, v in s.items()))
    st = r["stats"]
    print(f"  filter: {st.candidates} candidates, {st.deleted} deleted, "
          f"{st.probes_certified} probes certified, {st.probes_queried} queried")
    # 64-shell MVEE profile of the same 25k-node carrier (app:impl: shells are measured in
    # the low-dimensional effective space, never in the ambient one; both are timed)
    c = build_carrier(synthetic_trajectories(25200, seed=1), max_nodes=25000)
    edges = shell_edges(c.radial, 64)
    for name, X in (("4-D (η̃-weighted x, y, vx, vy)", c.coords[:, :4]), ("29-D (all η̃-weighted dims)", c.coords)):
        t = time.perf_counter()
        shell_profile(c.radial, X, edges, measure="mvee", min_pts=8)
        print(f"  MVEE profile, 64 shells, {name}: {time.perf_counter() - t:.3f} s")
    Ps = [6250, 12500, 25000, 50000, 100000]
    times, knns, sorted_knns = [], [], []
    for P in Ps:
        rr = bench(P, repeat=3)
        times.append(rr["build"])
        knns.append(rr["knn"])
        sorted_knns.append(rr["sorted_knn"])
        print(f"  P={rr['P']:>6}: build {rr['build']:.3f} s, bare kNN {rr['knn']:.3f} s, ratio "
              f"{rr['ratio']:.2f}; the build's own kNN query (leaf-sorted tree) {rr['sorted_knn']:.3f} s")
    logP = np.log(Ps)

    def exponent(ts):
        return np.polyfit(logP, np.log(ts), 1)[0]

    slope = exponent(times)
    verdict = "met" if slope <= 1.15 else "NOT met"
    print(f"  build-time scaling exponent over P=6,250..100,000: {slope:.3f}  (target <= 1.15: {verdict})")
    print(f"  for reference, same run: bare kNN query exponent {exponent(knns):.3f}; the build's own "
          f"kNN query {exponent(sorted_knns):.3f}; (build − its kNN query) "
          f"{exponent(np.maximum(np.subtract(times, sorted_knns), 1e-9)):.3f}")


if __name__ == "__main__":
    main()
