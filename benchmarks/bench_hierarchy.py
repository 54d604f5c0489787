"""T3.hierarchy's hot function, the shell MVEE, before and after issue #17, in one run.

T3.hierarchy fits ~1.2e5 MVEEs (permutation nulls 19 x 64 shells and 5 bootstraps per
segment, plus the readouts) on 2-D shells of ~40-300 points, ~13 Frank-Wolfe iterations
each: the cost is per-call overhead, not arithmetic. Issue #17 removed overhead without
changing one floating-point operation:

* the LAPACK kernels are called without the ``np.linalg`` / ``scipy.linalg`` Python layers
  (``topogates.ellipsoid._eigh`` / ``_inv`` / ``_solve1`` / ``_slogdet`` / ``_svd_full`` /
  ``_cho_inverse``: the same gufuncs / ``dpotrf`` + ``dpotrs`` with the same error handling);
* the Sherman-Morrison updates run in place (the same operations in the same order);
* ``topogates.shells.shell_profile`` memoises readouts that a verifier asks for again.

Since the second step of #17 the shell measure calls a compiled kernel of the same algorithm
(``topogates.compiled``, numba); it is timed here against the current ``mvee_fit`` and
checked to agree within the certificate both stop on (|Δ log V| <= (k+1) tol / 2; it is
not bit-identical: its small linear algebra is its own, not LAPACK's).

The reference (:func:`reference`) is the same module on the public ``np.linalg`` /
``scipy.linalg`` calls (its own fallback path). The benchmark checks that every fit is
bit-identical (volume, centre, A, shape, iterations) and reports the time ratio.

Run::

    python benchmarks/bench_hierarchy.py [--n 3000] [--seed 0]
"""
from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np
from scipy import linalg as sla

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from topogates import ellipsoid as E, shells as S  # noqa: E402


# ---------------------------------------------------------------------- the reference
def _public_cho_inverse(X: np.ndarray) -> np.ndarray:
    """``topogates.ellipsoid._cho_inverse`` through the public scipy.linalg calls."""
    try:
        return sla.cho_solve(sla.cho_factor(X, lower=True, check_finite=False), np.eye(X.shape[0]),
                             check_finite=False)
    except sla.LinAlgError as exc:
        raise np.linalg.LinAlgError(str(exc)) from None


@contextlib.contextmanager
def reference():
    """``topogates.ellipsoid`` on the public ``np.linalg`` / ``scipy.linalg`` calls (the
    wrappers' per-call overhead back in; the in-place updates stay, so the ratio measured
    is the wrapper overhead alone, a lower bound of the issue-17 gain)."""
    saved = {k: getattr(E, k) for k in ("_UL", "_cho_inverse")}
    E._UL = None  # the helpers fall back to np.linalg.eigh / inv / solve / slogdet / svd
    E._cho_inverse = _public_cho_inverse
    try:
        yield
    finally:
        for k, v in saved.items():
            setattr(E, k, v)


# ---------------------------------------------------------------------- workload
def null_shells(n_sets: int, seed: int = 0) -> list:
    """2-D point sets like T3.hierarchy's permutation-null shells: random subsets (sizes
    40-300) of the nodes of a curved corridor with a neck."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, 1.0, 6000)
    width = 0.3 - 0.2 * np.exp(-0.5 * ((t - 0.5) / 0.05) ** 2)
    xy = np.column_stack([np.cos(3 * t) * (1 + rng.uniform(-1, 1, t.size) * width),
                          np.sin(3 * t) * (1 + rng.uniform(-1, 1, t.size) * width)])
    sizes = rng.integers(40, 300, n_sets)
    return [xy[rng.choice(xy.shape[0], size=s, replace=False)] for s in sizes]


def same_fit(a, b) -> bool:
    return (a.log_volume == b.log_volume and np.array_equal(a.center, b.center) and np.array_equal(a.A, b.A)
            and np.array_equal(a.shape, b.shape) and a.iterations == b.iterations
            and a.newton_steps == b.newton_steps and a.max_omega_ratio == b.max_omega_ratio)


def bench(n_sets: int = 3000, seed: int = 0, chunk: int = 100) -> dict:
    """Fits every set with the reference and the current code, interleaved in chunks (a
    shared machine's load hits both alike); CPU seconds per fit and the mismatches."""
    sets = null_shells(n_sets, seed)
    E.mvee_fit(sets[0])
    t_ref = t_new = 0.0
    bad = 0
    for i in range(0, len(sets), chunk):
        part = sets[i:i + chunk]
        with reference():
            t = time.process_time()
            ref = [E.mvee_fit(p) for p in part]
            t_ref += time.process_time() - t
        t = time.process_time()
        new = [E.mvee_fit(p) for p in part]
        t_new += time.process_time() - t
        bad += sum(not same_fit(a, b) for a, b in zip(ref, new))
    # the compiled kernel (topogates.compiled), the shell measure's default since issue #17's
    # second step: against the current mvee_fit, within the certificate both stop on
    from topogates import compiled as J
    J.mvee_log_volume_jit(sets[0], 1e-6)              # compile / load the cache outside the clock
    t_jit = 0.0
    worst = 0.0
    fallbacks = 0
    for i in range(0, len(sets), chunk):
        part = sets[i:i + chunk]
        t = time.process_time()
        got = [J.mvee_log_volume_jit(p, 1e-6) for p in part]
        t_jit += time.process_time() - t
        for p, (v, st) in zip(part, got):
            if st != J.STATUS_OK:
                fallbacks += 1
                continue
            worst = max(worst, abs(v - E.mvee_fit(p).log_volume) / (3 * 1e-6 / 2))
    # the readout memo: the same profile asked for twice (a verifier re-deriving a readout)
    rng = np.random.default_rng(seed + 1)
    xy = np.concatenate(sets[:64])
    r = rng.uniform(0.0, 1.0, xy.shape[0])
    edges = S.shell_edges(r, 64)
    t = time.process_time()
    p1 = S.shell_profile(r, xy, edges, memo=False)
    t_miss = time.process_time() - t
    S.shell_profile(r, xy, edges)
    t = time.process_time()
    p2 = S.shell_profile(r, xy, edges)
    t_hit = time.process_time() - t
    return dict(n=len(sets), ref_ms=1e3 * t_ref / len(sets), new_ms=1e3 * t_new / len(sets),
                ratio=t_ref / t_new if t_new > 0 else float("inf"), mismatches=bad,
                jit_ms=1e3 * t_jit / len(sets), jit_ratio=t_new / t_jit if t_jit > 0 else float("inf"),
                jit_worst=worst, jit_fallbacks=fallbacks,
                profile_s=t_miss, memo_hit_s=t_hit, memo_identical=bool(np.array_equal(p1, p2, equal_nan=True)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000, help="point sets (default 3000)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    r = bench(a.n, a.seed)
    print(f"MVEE on {r['n']} null-like 2-D shells: previous {r['ref_ms']:.3f} ms/fit, now {r['new_ms']:.3f} "
          f"ms/fit (CPU): {r['ratio']:.2f}x; bit-identical fits: {r['n'] - r['mismatches']}/{r['n']}")
    print(f"compiled kernel (topogates.compiled): {r['jit_ms']:.4f} ms/fit (CPU): {r['jit_ratio']:.1f}x the "
          f"current mvee_fit; worst |Δ log V| = {r['jit_worst']:.3g} of the certificate width (k+1) tol / 2; "
          f"handed back to mvee_fit: {r['jit_fallbacks']}")
    print(f"64-shell profile: {r['profile_s'] * 1e3:.1f} ms computed, {r['memo_hit_s'] * 1e3:.2f} ms from the "
          f"readout memo (identical: {r['memo_identical']})")
    return 0 if r["mismatches"] == 0 and r["memo_identical"] and r["jit_worst"] <= 1.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
