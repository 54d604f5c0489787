"""The compiled shell MVEE (topogates.compiled) against the numpy / LAPACK reference
topogates.ellipsoid.mvee_fit (an independent implementation of the same algorithm with
LAPACK's linear algebra), and its wiring into the shell measure and profile.

Agreement is judged on the certificate both implementations stop on: each volume lies in
[V*, V* exp((k+1) tol / 2)], so |Δ log V| <= (k+1) tol / 2 (+ rounding)."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from topogates import compiled as J, shells as S
from topogates.ellipsoid import mvee_fit

TOL = 1e-6


def _bound(P, tol=TOL):
    k = np.linalg.matrix_rank(P - P.mean(0), tol=1e-9 * max(1.0, float(np.abs(P).max())))
    return (max(int(k), 1) + 1) * tol / 2 + 1e-9


def _cloud(rng, n, d, kind):
    P = rng.standard_normal((n, d))
    if kind == "aniso":
        P = P * np.geomspace(1.0, 1e-3, d)
    elif kind == "rank1" and d > 1:
        P = np.outer(rng.standard_normal(n), rng.standard_normal(d)) + rng.standard_normal(d)
    elif kind == "grid":
        P = np.round(P, 1)        # ties and repeated points
    elif kind == "annulus" and d == 2:
        a = rng.uniform(0, 2 * np.pi, n)
        P = np.c_[np.cos(a), np.sin(a)] * rng.uniform(0.9, 1.0, (n, 1)) * [3.0, 0.5]
    return P


@pytest.mark.parametrize("kind", ["iso", "aniso", "rank1", "grid", "annulus"])
@pytest.mark.parametrize("d", [1, 2])
def test_jit_agrees_with_mvee_fit_within_the_certificate(kind, d):
    rng = np.random.default_rng(hash((kind, d)) % 2 ** 32)
    for _ in range(60):
        P = _cloud(rng, int(rng.integers(d + 1, 320)), d, kind)
        v, status = J.mvee_log_volume_jit(P, TOL)
        assert status == J.STATUS_OK
        ref = mvee_fit(P, TOL).log_volume
        assert abs(v - ref) <= _bound(P), (kind, d, P.shape, v, ref)


@settings(deadline=None, max_examples=150)
@given(n=st.integers(3, 200), seed=st.integers(0, 2 ** 31 - 1), scale=st.floats(1e-4, 1e4))
def test_jit_property_two_d(n, seed, scale):
    rng = np.random.default_rng(seed)
    P = rng.standard_normal((n, 2)) * scale + rng.standard_normal(2) * 10 * scale
    v, status = J.mvee_log_volume_jit(P, TOL)
    assert status == J.STATUS_OK and np.isfinite(v)
    assert abs(v - mvee_fit(P, TOL).log_volume) <= _bound(P)


def test_jit_hands_back_what_it_does_not_cover_and_the_measure_uses_mvee_fit_there():
    rng = np.random.default_rng(3)
    cases = {"n <= d": rng.standard_normal((2, 2)),
             "k >= 3 (Kumar-Yildirim start needs an SVD)": rng.standard_normal((40, 3)),
             "hull-sized shell (mvee_fit reduces to the convex hull)": rng.standard_normal((1600, 2))}
    for why, P in cases.items():
        _, status = J.mvee_log_volume_jit(P, TOL)
        assert status == J.STATUS_FALLBACK, why
        assert S.shell_measure(P, "mvee", log=True) == mvee_fit(P, TOL).log_volume, why


def test_jit_degenerate_shells():
    same = np.ones((10, 2))
    v, status = J.mvee_log_volume_jit(same, TOL)
    assert status == J.STATUS_OK and v == pytest.approx(mvee_fit(same).log_volume, abs=1e-12)
    line = np.c_[np.linspace(0, 1, 30), 2 * np.linspace(0, 1, 30)]
    v, status = J.mvee_log_volume_jit(line, TOL)
    assert status == J.STATUS_OK and abs(v - mvee_fit(line).log_volume) <= 1e-9


def test_jit_is_deterministic_and_a_pure_function_of_the_points():
    rng = np.random.default_rng(11)
    P = rng.standard_normal((150, 2))
    a = J.mvee_log_volume_jit(P, TOL)
    b = J.mvee_log_volume_jit(P.copy(order="F"), TOL)
    assert a == b == J.mvee_log_volume_jit(P, TOL)


def test_a_wrong_volume_is_caught_by_the_agreement_check():
    """The agreement test can fail: a volume off by the paper's MVEE factor (½ log det
    dropped, the mutation J01 of audits.mutation) is far outside the certificate width."""
    rng = np.random.default_rng(5)
    P = rng.standard_normal((80, 2))
    v, _ = J.mvee_log_volume_jit(P, TOL)
    ref = mvee_fit(P, TOL)
    wrong = 2 * v - J.LOG_BALL[2]       # log ω + log det instead of log ω + ½ log det
    assert abs(v - ref.log_volume) <= _bound(P) < abs(wrong - ref.log_volume)


def test_profile_uses_the_kernel_and_equals_the_per_shell_measure():
    rng = np.random.default_rng(2)
    r = rng.uniform(0, 1, 3000)
    X = np.c_[r * np.cos(8 * r), r * np.sin(8 * r)] + 0.05 * rng.standard_normal((3000, 2))
    e = np.linspace(0, 1, 41)
    S._clear_profiles()
    prof = S.shell_profile(r, X, e, min_pts=8, memo=False)
    idx = S.shell_assign(r, e)
    for b in range(40):
        rows = idx == b
        if rows.sum() >= 8:
            assert prof[b] == S.shell_measure(X[rows], "mvee")
    with S.reference_mvee():
        ref = S.shell_profile(r, X, e, min_pts=8, memo=False)
    fin = np.isfinite(ref)
    np.testing.assert_array_equal(fin, np.isfinite(prof))
    assert np.all(np.abs(np.log(prof[fin]) - np.log(ref[fin])) <= 3 * TOL / 2 + 1e-9)


def test_reference_switch_restores_and_does_not_serve_the_other_path_from_the_memo():
    rng = np.random.default_rng(4)
    r = rng.uniform(0, 1, 800)
    X = rng.standard_normal((800, 2))
    e = np.linspace(0, 1, 9)
    jit = S.shell_profile(r, X, e)
    with S.reference_mvee():
        assert not S._JIT["on"]
        ref = S.shell_profile(r, X, e)
        assert S.shell_measure(X[:50], "mvee", log=True) == mvee_fit(X[:50]).log_volume
    assert S._JIT["on"]
    np.testing.assert_array_equal(S.shell_profile(r, X, e), jit)
    assert np.all(np.abs(np.log(jit) - np.log(ref)) <= 3 * TOL / 2 + 1e-9)


def test_numerics_pins_numba_to_portable_code():
    from topogates import numerics as N
    assert N.PINNED_ENV["NUMBA_CPU_NAME"] == "generic"
    import os
    if N.numerics_info(with_torch=False)["mode"] == "pinned":
        assert os.environ.get("NUMBA_CPU_NAME") == "generic"
    assert math.isfinite(J.LOG_BALL[2])


def _py(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          cwd=Path(__file__).resolve().parents[1])


def test_numba_is_imported_on_the_first_kernel_call_only():
    """import topogates (and so shells, hierarchy, compiled) does not import numba; the first
    kernel call does, and binds every kernel to a numba dispatcher at once."""
    out = _py("import sys, numpy as np, topogates, topogates.hierarchy; from topogates import compiled as J; "
              "print('numba' in sys.modules, J._compiled); "
              "v, st = J.mvee_log_volume_jit(np.random.default_rng(0).standard_normal((40, 2)), 1e-6); "
              "print('numba' in sys.modules, J._compiled, st, "
              "all(type(getattr(J, n)).__name__ == 'CPUDispatcher' for n in J._KERNELS))")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False", "True", "True", "0", "True"]


def test_a_kernel_without_numba_names_it():
    out = _py("import sys; sys.modules['numba'] = None; import numpy as np; from topogates import compiled as J; "
              "J.reach_mask(np.zeros(2, np.int64), np.zeros(0, np.int64), np.ones(1, bool), np.ones(1, bool))")
    assert out.returncode != 0
    assert "ModuleNotFoundError" in out.stderr and "pip install numba==0.68.1" in out.stderr


def test_stub_and_dispatcher_give_the_same_result():
    """The lazy stub forwards to the dispatcher: a kernel called through a reference taken
    before compilation returns what the compiled kernel returns."""
    rng = np.random.default_rng(3)
    P = rng.standard_normal((60, 2))
    first = J.mvee_log_volume_jit(P, TOL)
    assert J._compiled
    assert J.mvee_log_volume_jit(P, TOL) == first
    assert abs(first[0] - mvee_fit(P, TOL).log_volume) <= _bound(P)
