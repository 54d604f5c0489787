"""Hostile library input to the carrier and the planner (issue #13 item 5, "Library input").

Each case was found by hostile input and failed on the code before the fix: a float or
bool index silently truncated, coordinates × 1e155 crashing inside the kNN (IndexError), a
complex dtype only warning, a string ``ratio`` or a negative ``seed`` giving an error that
does not name the parameter (or none), and ``assert`` input checks that ``python -O``
strips. Every error must be a ValueError naming the argument, before any work is done.
"""
from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from topogates.carrier import MAX_EXTENT, build_carrier, dual_filter, knn_candidates
from topogates.planner import Planner, PlannerConfig, lookahead_waypoints, rollout

ROOT = Path(__file__).resolve().parents[1]


def _walk(rng, n_traj=12, T=30, D=4):
    out = []
    for _ in range(n_traj):
        steps = rng.normal(size=(T, D)) * 0.1 + np.r_[0.2, 0.1, np.zeros(D - 2)]
        out.append(np.cumsum(steps, axis=0))
    return out


@pytest.fixture(scope="module")
def trajs():
    return _walk(np.random.default_rng(0))


@pytest.fixture(scope="module")
def small_planner(trajs):
    return Planner.from_carrier(build_carrier(trajs), PlannerConfig(state_dims=(0, 1, 2, 3)))


def _candidates(seed=1, P=50, D=3, k=4):
    X = np.random.default_rng(seed).normal(size=(P, D))
    a, b, length, kd = knn_candidates(X, k)
    return X, a, b, length, kd


# ---------------------------------------------------------------- 1. index arguments
@pytest.mark.parametrize("xy_dims", [(0.2, 1.9), (True, False), (0, np.bool_(True)),
                                     (np.float64(0.0), 1), "01"])
def test_xy_dims_must_be_real_integers(trajs, xy_dims):
    """Before: (0.2, 1.9) → (0, 1), (True, False) → (1, 0), "01" → (0, 1), silently."""
    with pytest.raises(ValueError, match="xy_dims"):
        build_carrier(trajs, xy_dims=xy_dims)


@pytest.mark.parametrize("state_dims", [(0, 1, 2.7), (0, True), (0.0, 1.0), "0123"])
def test_planner_state_dims_must_be_real_integers(state_dims):
    """Before: (0, 1, 2.7) → (0, 1, 2) and (0, True) → (0, 1), silently."""
    with pytest.raises(ValueError, match="state_dims"):
        PlannerConfig(state_dims=state_dims)


# ---------------------------------------------------------------- 2. coordinates too large
def test_coordinates_times_1e155_are_refused_by_name(trajs):
    """Before: IndexError inside the kNN (squared distances overflow to inf, cKDTree
    answers "no neighbour" = index P)."""
    with pytest.raises(ValueError, match="trajectories: coordinates too large"):
        build_carrier([t * 1e155 for t in trajs])
    X, a, b, length, kd = _candidates()
    with pytest.raises(ValueError, match="coords: coordinates too large"):
        knn_candidates(X * 1e155, 4)
    # before: no error at all, the overflowing probes silently deleted edges
    with pytest.raises(ValueError, match="coords: coordinates too large"):
        dual_filter(X * 1e155, X[:, :2], a, b, kd, k=4, ratio=2.5)
    with pytest.raises(ValueError, match="xy_coords: coordinates too large"):
        dual_filter(X, X[:, :2] * 1e155, a, b, kd, k=4, ratio=2.5)


def test_extent_bound_is_the_documented_one_and_exact_below_it(trajs):
    """The bound is MAX_EXTENT = √(float64 max)/2 on the state bounding-box diagonal.
    Below it the carrier of 2^m · data is exactly 2^m · (carrier of the data) (scaling by
    a power of two is exact in floating point, so nothing overflowed); the next power of
    two past the bound is refused (before: built without a check)."""
    assert MAX_EXTENT == pytest.approx(np.sqrt(np.finfo(np.float64).max) / 2, rel=1e-15)
    S = np.concatenate(trajs)
    span = S.max(axis=0) - S.min(axis=0)
    diag = float(np.sqrt(np.sum(span ** 2)))
    m = int(np.floor(np.log2(MAX_EXTENT / diag)))           # largest 2^m inside the bound
    assert diag * 2.0 ** m <= MAX_EXTENT < diag * 2.0 ** (m + 1)
    ref = build_carrier(trajs)
    big = build_carrier([t * 2.0 ** m for t in trajs])
    np.testing.assert_array_equal(big.graph.indptr, ref.graph.indptr)
    np.testing.assert_array_equal(big.graph.indices, ref.graph.indices)
    np.testing.assert_array_equal(big.graph.data, ref.graph.data * 2.0 ** m)
    np.testing.assert_array_equal(big.radial, ref.radial * 2.0 ** m)
    with pytest.raises(ValueError, match="trajectories: coordinates too large"):
        build_carrier([t * 2.0 ** (m + 1) for t in trajs])


def test_distinct_states_at_an_underflowing_distance_are_refused(trajs):
    """Two distinct states 1e-170 apart near the origin: the squared distance underflows
    to 0. Before: built, with zero-weight edges (d_G no longer a metric, def:graph)."""
    t1 = trajs[0] - trajs[0][3]
    t2 = t1.copy()
    t2[3, 0] = 1e-170
    with pytest.raises(ValueError, match="trajectories: .*rounds to 0"):
        build_carrier([t1, t2] + list(trajs[1:]))


def test_observation_too_far_from_every_node_is_refused(small_planner):
    """Before: IndexError (cKDTree's "no neighbour" index P used as a node id)."""
    far = np.array([1e200, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="observation: too far"):
        small_planner.target(far, np.zeros(2))
    with pytest.raises(ValueError, match="observations: a state is too far"):
        small_planner.anchor(far[None])


# ---------------------------------------------------------------- 3. non-real dtypes
@pytest.mark.parametrize("dtype, what", [(complex, "complex"), (bool, "boolean"), (str, "string"),
                                         (object, "object")])
def test_non_real_trajectories_are_refused_before_any_cast(trajs, dtype, what):
    """Before: complex → ComplexWarning and the imaginary part dropped; strings parsed;
    bool and object cast; all without naming the argument."""
    bad = [t.astype(dtype) for t in trajs]
    with warnings.catch_warnings():
        warnings.simplefilter("error")              # no ComplexWarning on the way either
        with pytest.raises(ValueError, match=rf"trajectories\[0\]: expected real numbers, got an? {what}"):
            build_carrier(bad)
        with pytest.raises(ValueError, match=r"trajectories: expected real numbers, got a complex"):
            build_carrier(np.stack(trajs).astype(complex))       # one (N, T, D) array
        with pytest.raises(ValueError, match=r"trajectories\[0\]: expected real numbers, got a complex"):
            build_carrier([(t + 0j).tolist() for t in trajs])    # nested lists


def test_complex_coordinates_and_observations_are_refused(small_planner):
    X, a, b, length, kd = _candidates()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="coords: expected real numbers, got a complex"):
            knn_candidates(X.astype(complex), 4)
        with pytest.raises(ValueError, match="coords: expected real numbers, got a complex"):
            dual_filter(X.astype(complex), X[:, :2], a, b, kd, k=4, ratio=2.5)
        with pytest.raises(ValueError, match="observations: expected real numbers"):
            small_planner.anchor(np.zeros((2, 4), complex))
        with pytest.raises(ValueError, match="observation: expected real numbers"):
            small_planner.target(np.zeros(4, complex), np.zeros(2))
        with pytest.raises(ValueError, match="radial: expected real numbers"):
            lookahead_waypoints(np.zeros(3, complex), np.full(3, -1), [0], 1.0)


# ---------------------------------------------------------------- 4. ratio, seed and friends
@pytest.mark.parametrize("kw, name", [
    (dict(ratio="2.5"), "ratio"),        # before: TypeError from np.isfinite, unnamed
    (dict(ratio=True), "ratio"),         # before: ratio 1.0, then "graph: disconnected"
    (dict(seed=-1), "seed"),             # before: accepted (no subsample needed)
    (dict(seed=-1, max_nodes=100), "seed"),   # before: numpy's "expected non-negative integer"
    (dict(seed=2.5), "seed"),            # before: recorded as seed 2
    (dict(seed=True), "seed"),
    (dict(sigma="0.5"), "sigma"),        # before: float("0.5") accepted
    (dict(sigma=True), "sigma"),         # before: σ = 1
    (dict(allow_disconnected="no"), "allow_disconnected"),   # before: truthy → True
])
def test_build_carrier_scalar_parameters_are_named(trajs, kw, name):
    with pytest.raises(ValueError, match=f"^{name}: "):
        build_carrier(trajs, **kw)


@pytest.mark.parametrize("kw, name", [
    (dict(ratio="2.5"), "ratio"),        # before: TypeError "can't multiply sequence"
    (dict(ratio=True), "ratio"),         # before: accepted as 1.0
    (dict(ratio=float("nan")), "ratio"),  # before: every probe fails, all edges deleted
    (dict(k=True), "k"),                 # before: numpy broadcast error
    (dict(k=2.0), "k"),
])
def test_dual_filter_scalar_parameters_are_named(kw, name):
    X, a, b, length, kd = _candidates()
    args = dict(k=4, ratio=2.5) | kw
    with pytest.raises(ValueError, match=f"^{name}: "):
        dual_filter(X, X[:, :2], a, b, kd, **args)


def test_dual_filter_array_arguments_are_named():
    X, a, b, length, kd = _candidates()
    with pytest.raises(ValueError, match="^a: expected integer"):      # before: IndexError
        dual_filter(X, X[:, :2], a.astype(float), b, kd, k=4, ratio=2.5)
    with pytest.raises(ValueError, match=r"^b: indices must lie in \[0, 50\)"):
        dual_filter(X, X[:, :2], a, b + 50, kd, k=4, ratio=2.5)
    with pytest.raises(ValueError, match="^knn_dist: "):
        dual_filter(X, X[:, :2], a, b, kd[:, :3], k=4, ratio=2.5)
    with pytest.raises(ValueError, match="^xy_coords: "):
        dual_filter(X, X[:-1, :2], a, b, kd, k=4, ratio=2.5)


def test_knn_candidates_k_is_named():
    X = np.random.default_rng(2).normal(size=(10, 3))
    with pytest.raises(ValueError, match="^k: expected an integer"):   # before: broadcast error
        knn_candidates(X, 2.5)
    with pytest.raises(ValueError, match="^k: must be smaller"):       # before: inf distances
        knn_candidates(X, 10)


@pytest.mark.parametrize("kw, name", [
    (dict(lookahead="0.5"), "lookahead"),          # before: TypeError, unnamed
    (dict(lookahead=True), "lookahead"),           # before: ℓ = 1
    (dict(stall_window=2.5), "stall_window"),      # before: accepted
    (dict(stall_window=True), "stall_window"),
    (dict(stall_displacement="0.1"), "stall_displacement"),   # before: TypeError, unnamed
    (dict(gains=("100", 20.0)), r"gains\[0\]"),    # before: accepted
    (dict(gains=(100.0,)), "gains"),
])
def test_planner_config_fields_are_named(kw, name):
    with pytest.raises(ValueError, match=f"^{name}"):
        PlannerConfig(**kw)


def test_lookahead_waypoints_arguments_are_named():
    r, par = np.array([0.0, 1.0, 2.0]), np.array([-1, 0, 1])
    with pytest.raises(ValueError, match="^ell: expected a real number"):   # before: TypeError
        lookahead_waypoints(r, par, [0], "1.0")
    with pytest.raises(ValueError, match="^ell: expected a real number"):   # before: ℓ = 1
        lookahead_waypoints(r, par, [0], True)
    with pytest.raises(ValueError, match="^parent: expected integer"):      # before: 1.7 → 1
        lookahead_waypoints(r, np.array([-1, 0, 1.7]), [0], 1.0)
    with pytest.raises(ValueError, match=r"^parent: indices must lie in \[-1, 3\)"):
        lookahead_waypoints(r, np.array([-1, -2, 1]), [0], 1.0)             # before: wrapped
    with pytest.raises(ValueError, match=r"^goal_nodes: indices must lie in \[0, 3\)"):
        lookahead_waypoints(r, par, [3], 1.0)                               # before: IndexError


class _NoEnv:
    """An environment that must not be reached: the arguments are checked first."""

    def reset(self, *a, **kw):
        raise AssertionError("rollout reached env.reset with invalid arguments")


@pytest.mark.parametrize("seed, horizon, name", [(-1, 10, "seed"), (2.5, 10, "seed"),
                                                 (0, 2.5, "horizon"), (0, True, "horizon")])
def test_rollout_seed_and_horizon_are_named(small_planner, seed, horizon, name):
    with pytest.raises(ValueError, match=f"^{name}: "):
        rollout(_NoEnv(), small_planner, (1, 1), (1, 2), seed, horizon)


def test_numpy_scalars_and_arrays_are_still_accepted(trajs):
    """Guard against over-strictness: numpy integers and floats are real integers and
    numbers, and give the same carrier as the Python ones."""
    ref = build_carrier(trajs, k=6, ratio=2.0, seed=3, max_nodes=200)
    c = build_carrier(trajs, xy_dims=np.array([0, 1]), k=np.int64(6), ratio=np.float32(2.0),
                      seed=np.int64(3), max_nodes=np.int32(200), sigma=np.float64(0.5))
    assert c.config == ref.config
    np.testing.assert_array_equal(c.radial, ref.radial)
    assert PlannerConfig(state_dims=np.array([0, 1]), stall_window=np.int64(5)).state_dims == (0, 1)


# ---------------------------------------------------------------- 5. no assert at the boundary
def test_carrier_and_planner_shape_checks_are_value_errors(trajs, small_planner):
    """Before: AssertionError (and nothing at all under python -O, next test)."""
    c = build_carrier(trajs)
    with pytest.raises(ValueError, match=r"^Carrier\.xy: length"):
        dataclasses.replace(c, xy=c.xy[:-1])
    with pytest.raises(ValueError, match=r"^Carrier\.goal_nodes: the goal set is empty"):
        dataclasses.replace(c, goal_nodes=c.goal_nodes[:0])
    arrays = small_planner.arrays()
    with pytest.raises(ValueError, match=r"^Planner\.xy: shape"):
        Planner.from_arrays(dict(arrays, xy=arrays["xy"][:-1]), small_planner.config)
    with pytest.raises(ValueError, match=r"^Planner: coords .* disagree"):
        Planner.from_arrays(arrays, PlannerConfig(state_dims=(0, 1)))
    with pytest.raises(ValueError, match=r"^Planner\.waypoint_table: indices must lie"):
        Planner.from_arrays(dict(arrays, waypoint_table=arrays["waypoint_table"] + 10 ** 6),
                            small_planner.config)


_UNDER_O = textwrap.dedent("""
    import dataclasses, sys
    import numpy as np
    assert sys.flags.optimize >= 1, "not running under -O"
    try:
        assert False
    except AssertionError:
        raise SystemExit("assert statements were not stripped")
    from topogates.carrier import build_carrier
    from topogates.planner import Planner, PlannerConfig
    rng = np.random.default_rng(0)
    trajs = [np.cumsum(rng.normal(size=(20, 2)) * 0.1 + [0.2, 0.1], axis=0) for _ in range(6)]
    c = build_carrier(trajs, k=4)
    P = c.n_nodes
    cases = {
        "carrier": lambda: dataclasses.replace(c, xy=c.xy[:-1]),
        "planner": lambda: Planner(coords=c.coords, weights=c.weights, xy=c.xy[:-1],
                                   radial=c.radial, waypoint_table=np.full(P, -1),
                                   config=PlannerConfig(state_dims=(0, 1))),
    }
    for name, make in cases.items():
        try:
            make()
            print(name, "NO ERROR")
        except Exception as e:
            print(name, type(e).__name__, str(e).splitlines()[0])
""")


def test_input_checks_survive_python_O():
    """Under ``python -O`` the assert-based checks vanished: a Planner with P nodes and
    P − 1 positions was built silently. The ValueErrors must still be raised."""
    out = subprocess.run([sys.executable, "-O", "-c", _UNDER_O], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(" ", 1) for line in out.stdout.strip().splitlines())
    assert lines["carrier"].startswith("ValueError Carrier.xy: length"), out.stdout
    assert lines["planner"].startswith("ValueError Planner.xy: shape"), out.stdout


# ---------------------------------------------------------------- 6. topogates.metric, called directly
# build_carrier checks its input before calling these; called directly (they are public and
# exported by topogates), they cast complex input with only a ComplexWarning, parse strings,
# take bools for numbers and return NaN for non-finite input. Each case failed before.
from topogates.metric import as_trajectories, d_eta, rectitude, transport_weights  # noqa: E402

_NON_REAL = [(complex, "complex"), (bool, "boolean"), (str, "string"), (object, "object")]


@pytest.mark.parametrize("dtype, what", _NON_REAL)
@pytest.mark.parametrize("func", [as_trajectories, rectitude])
def test_metric_trajectories_of_a_non_real_dtype_are_refused(trajs, func, dtype, what):
    """Before: complex → ComplexWarning, imaginary part dropped; bool, str, object cast."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"^trajectories\[0\]: expected real numbers, got an? {what}"):
            func([t.astype(dtype) for t in trajs])
        if dtype is not object:             # (an object array's .tolist() is Python floats)
            with pytest.raises(ValueError, match=rf"^trajectories\[0\]: expected real numbers, got an? {what}"):
                func([t.astype(dtype).tolist() for t in trajs])           # nested lists
        with pytest.raises(ValueError, match=rf"^trajectories: expected real numbers, got an? {what}"):
            func(np.stack(trajs).astype(dtype))                           # one (N, T, D) array


@pytest.mark.parametrize("dtype, what", _NON_REAL)
def test_transport_weights_eta_of_a_non_real_dtype_is_refused(dtype, what):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"^eta: expected real numbers, got an? {what}"):
            transport_weights(np.array([0.25, 1.0]).astype(dtype))


@pytest.mark.parametrize("dtype, what", _NON_REAL)
@pytest.mark.parametrize("arg", ["x", "y", "weights"])
def test_d_eta_arguments_of_a_non_real_dtype_are_refused(arg, dtype, what):
    args = dict(x=np.array([0.0, 1.0]), y=np.array([1.0, 1.0]), weights=np.array([0.5, 1.0]))
    args[arg] = args[arg].astype(dtype)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"^{arg}: expected real numbers, got an? {what}"):
            d_eta(**args)


@pytest.mark.parametrize("sigma", ["0.5", b"0.5", True, np.bool_(True), None, [0.5], 0.5 + 0j])
def test_transport_weights_sigma_must_be_a_real_number(sigma):
    """Before: "0.5" and b"0.5" parsed, True taken as σ = 1; None, [0.5], 0.5+0j a TypeError."""
    with pytest.raises(ValueError, match="^sigma: expected a real number"):
        transport_weights(np.array([0.25, 1.0]), sigma)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("arg", ["x", "y", "weights"])
def test_d_eta_non_finite_entries_are_refused(arg, bad):
    """Before: d_η = NaN (or inf), no error."""
    args = dict(x=np.array([0.0, 1.0]), y=np.array([1.0, 1.0]), weights=np.array([0.5, 1.0]))
    args[arg] = args[arg].copy()
    args[arg][0] = bad
    with pytest.raises(ValueError, match=rf"^{arg}: "):
        d_eta(**args)


def test_d_eta_shapes_and_negative_weights_are_named():
    x, w = np.zeros((4, 2)), np.array([0.5, 1.0])
    with pytest.raises(ValueError, match=r"^weights: expected a 1-D array"):     # before: d = 0.5
        d_eta(np.zeros(2), np.ones(2), np.array([-1.0, 0.0]))
    with pytest.raises(ValueError, match=r"^weights: expected a 1-D array"):     # before: broadcast
        d_eta(x, x, np.ones((4, 2)))
    with pytest.raises(ValueError, match=r"^x: expected shape \(\.\.\., 2\)"):   # before: unnamed
        d_eta(np.zeros(3), np.zeros(2), w)
    with pytest.raises(ValueError, match=r"^y: expected shape \(\.\.\., 2\)"):   # before: AxisError
        d_eta(np.zeros(2), 0.0, w)
    with pytest.raises(ValueError, match=r"^x, y: shapes \(4, 2\) and \(3, 2\)"):
        d_eta(x, np.zeros((3, 2)), w)


def test_rectitude_overflowing_sums_are_refused():
    """Finite states whose total variation overflows to inf. Before, with only a
    RuntimeWarning: η = 0 where the exact η is 1/3 (net finite, total variation inf), and
    η = NaN where it is 1 (both inf)."""
    with pytest.raises(ValueError, match="^trajectories: coordinates too large"):
        rectitude([np.array([[0.0], [1e308], [-1e308]])])
    with pytest.raises(ValueError, match="^trajectories: coordinates too large"):
        rectitude([np.array([[-1e308, 0.0], [1e308, 1.0]])])


@pytest.mark.parametrize("bad, match", [
    ("ab", r"^trajectories: expected a sequence"),      # before: "could not convert string"
    (5, r"^trajectories: expected a sequence"),         # before: TypeError
    (np.array(5.0), r"^trajectories: expected a sequence"),   # before: TypeError from len()
    ([[[0.0, 1.0], [2.0]]], r"^trajectories\[0\]: not a rectangular"),   # before: unnamed
])
def test_as_trajectories_containers_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        as_trajectories(bad)


def test_as_trajectories_name_must_be_a_string(trajs):
    """Before: any object accepted as the name used in the error messages."""
    with pytest.raises(ValueError, match="^name: expected a string"):
        as_trajectories(trajs, name=3)
