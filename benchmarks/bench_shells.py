"""Benchmark of the shell-MVEE profile (``app:impl``): fast path vs plain Khachiyan.

Builds a seeded synthetic carrier of 25,000 nodes whose rectified coordinates live in
4 dimensions: the radial coordinate ``r`` runs along the first axis and the 3-D cross
section is a rotating box of half-width ``w(r)`` with two Gaussian necks.  The 64-shell
MVEE profile (~390 points per shell) is computed with the fast path of
:func:`topogates.ellipsoid.mvee_fit` (whitening + [convex-hull reduction, automatic only
for large shells] + Kumar-Yildirim start + Wolfe-Atwood/Todd-Yildirim away steps with
Sherman-Morrison updates + Newton polish); variants with the hull reduction forced and
with the Newton polish disabled are timed too; three shells are also solved by the plain Khachiyan reference
(``_khachiyan_plain``: uniform start, forward steps only, all points), both at
``tol = 1e-6``.

Run::

    /work/venv/bin/python benchmarks/bench_shells.py [--plain-shells 3] [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from topogates import ellipsoid as E, jschannel as JS, shells as S  # noqa: E402


def synthetic_carrier(n: int = 25_000, seed: int = 0):
    """Radial coordinate (n,) and 4-D rectified coordinates (n, 4)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.0, 10.0, n)
    w = 1.0 + 0.5 * np.sin(0.4 * r) - 0.6 * np.exp(-0.5 * ((r - 3.0) / 0.15) ** 2) \
        - 0.5 * np.exp(-0.5 * ((r - 7.0) / 0.15) ** 2)
    cross = rng.uniform(-1.0, 1.0, (n, 3)) * w[:, None]
    th = 0.3 * r
    c, s = np.cos(th), np.sin(th)
    rot = np.stack([c * cross[:, 0] - s * cross[:, 1], s * cross[:, 0] + c * cross[:, 1],
                    cross[:, 2]], axis=1)
    space = np.column_stack([r + 0.05 * rng.standard_normal(n), rot])
    return r, space


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=25_000)
    ap.add_argument("--bins", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plain-shells", type=int, default=3)
    ap.add_argument("--tol", type=float, default=1e-6)
    args = ap.parse_args(argv)

    radial, space = synthetic_carrier(args.n, args.seed)
    edges = S.shell_edges(radial, args.bins)
    idx = S.shell_assign(radial, edges)
    groups = [space[idx == b] for b in range(args.bins)]
    sizes = np.array([g.shape[0] for g in groups])
    print(f"carrier: {args.n} nodes in {space.shape[1]}-D, {args.bins} shells, "
          f"points/shell mean {sizes.mean():.1f} (min {sizes.min()}, max {sizes.max()})")

    # warm-up (imports, BLAS threads)
    E.mvee_fit(groups[0], args.tol)

    t0 = time.perf_counter()
    prof = S.shell_profile(radial, space, edges, measure="mvee", tol=args.tol)
    t_profile = time.perf_counter() - t0

    fits, times = [], []
    for g in groups:
        t = time.perf_counter()
        fits.append(E.mvee_fit(g, args.tol))
        times.append(time.perf_counter() - t)
    times = np.array(times)
    its = np.array([f.iterations for f in fits])
    newton = np.array([f.newton_steps for f in fits])
    cands = np.array([f.n_candidates for f in fits])
    assert np.allclose(prof, [f.volume for f in fits], rtol=1e-12)
    print(f"fast path: total 64-shell profile {t_profile * 1e3:.1f} ms "
          f"(shell_profile incl. grouping); per shell mean {times.mean() * 1e3:.2f} ms, "
          f"max {times.max() * 1e3:.2f} ms")
    print(f"  candidates/shell mean {cands.mean():.1f}; FW iterations/shell median "
          f"{np.median(its):.0f}, max {its.max()}; Newton steps/shell mean {newton.mean():.1f}; "
          f"all converged: {all(f.converged for f in fits)}")
    for label, kw in [("forced hull reduction", dict(hull=True)),
                      ("without Newton polish", dict(polish=False)),
                      ("without Newton polish, forced hull", dict(polish=False, hull=True))]:
        t = time.perf_counter()
        nf = [E.mvee_fit(g, args.tol, **kw) for g in groups]
        t_v = time.perf_counter() - t
        dv = max(abs(np.expm1(a.log_volume - b.log_volume)) for a, b in zip(nf, fits))
        print(f"  {label}: total {t_v * 1e3:.1f} ms, candidates/shell mean "
              f"{np.mean([f.n_candidates for f in nf]):.1f}, FW iterations/shell median "
              f"{np.median([f.iterations for f in nf]):.0f}, max {max(f.iterations for f in nf)}, "
              f"max rel. volume diff vs default {dv:.1e}")

    for meas in ("entropy", "cardinality"):
        t = time.perf_counter()
        S.shell_profile(radial, space, edges, measure=meas)
        print(f"  {meas} profile: {(time.perf_counter() - t) * 1e3:.1f} ms")
    t = time.perf_counter()
    ld, _ = S.detrend(prof, 4.0)
    t_det = time.perf_counter() - t
    t = time.perf_counter()
    js, _ = JS.js_channel(radial, space, edges, with_bars=False)
    t_js = time.perf_counter() - t
    print(f"  detrend: {t_det * 1e3:.2f} ms (deepest detrended valley at bin {np.nanargmin(ld)}, "
          f"log depth {np.nanmin(ld):.2f}); JS channel (63 adjacent pairs): {t_js * 1e3:.1f} ms")

    pick = np.linspace(0, args.bins - 1, args.plain_shells + 2)[1:-1].round().astype(int)
    rel, tp_list, tf_list, itp = [], [], [], []
    for b in pick:
        t = time.perf_counter()
        _, _, lv, it = E._khachiyan_plain(groups[b], args.tol)
        tp = time.perf_counter() - t
        rel.append(abs(np.expm1(fits[b].log_volume - lv)))
        tp_list.append(tp)
        tf_list.append(times[b])
        itp.append(it)
        print(f"  shell {b:2d}: n={sizes[b]}, plain {tp:7.2f} s / {it} it, fast "
              f"{times[b] * 1e3:.2f} ms / {its[b]} it + {newton[b]} Newton, "
              f"rel. volume diff {rel[-1]:.2e}")
    if not tp_list:
        return 0
    speedup = np.sum(tp_list) / np.sum(tf_list)
    print(f"plain Khachiyan: mean {np.mean(tp_list):.2f} s/shell, {np.mean(itp):.0f} it/shell; "
          f"speed-up (same shells) {speedup:.0f}x; max relative volume difference {max(rel):.2e}")
    print(f"projected plain 64-shell profile: {np.mean(tp_list) * args.bins:.0f} s "
          f"vs fast {t_profile:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
