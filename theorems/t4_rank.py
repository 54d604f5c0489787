r"""T4 — the Jacobian spectral gap and the effective dimension (``sec:t4``: ``def:jac``,
``lem:jac-bound``, ``asm:mix``, ``thm:t4-second``, ``thm:t4``, ``rem:t4-empirical``,
``open:t4``).

Checks:

* ``T4.lem.jac_bound`` (P)   ‖J_ψ(x)‖_op ≤ ∏‖W_ℓ‖_op on random ReLU-family MLPs, and
  ‖J_iJ_iᵀ − Ĝ‖_F ≤ 2√m M²; plus M and max ‖J‖_op of the trained ψθ.
* ``T4.a.rank`` (P)          rank G_ψ = d_ψ, d_ψ computed directly (pivoted QR of the
  stacked Jacobians), on generic nets and on maps whose image dimension is known by
  construction (last layer of rank k; linear map of rank k); a rank-k *first* layer is
  drawn too, where each J(x) has rank ≤ k but d_ψ can exceed k. The trained ψθ's d_ψ is
  reported.
* ``T4.b.weyl`` (P)          max_i |λ_i(Ĝ) − λ_i(G)| ≤ ‖Ĝ − G‖_op ≤ ‖Ĝ − G‖_F.
* ``T4.b.recovery`` (E)      m̂_eff under every λ₊ estimator across sample sizes, training
  seeds and training lengths; full spectrum, input-dimension shares of the leading
  eigenvectors, the theorem's spectral window.
* ``T4.second_moment`` (E)   E‖Ĝ − G‖²_F against P_eff (eq:peff) with the covariance-decay
  length d* measured as in ``rem:t4-empirical``; the bound of eq:t4-second.
* ``T4.second_moment.corrected`` (E)  our restatement (not a paper claim): the measured
  design effect P·E‖Ĝ−G‖²/E‖X−G‖² at every design point (512 dedicated replicates)
  against the cluster-sampling prediction ≈ 1 + (m − 1)ρ̄_w, ρ̄_w measured on the bank
  (:func:`cluster_prediction`), within the replicates' own Monte-Carlo error.

Controls (``Evidence.control``; the same check on an input where the answer is known):
``T4.b.recovery`` — a rank-3 leaky-ReLU map on the sweep's carriers (positive,
:func:`recovery_control`); ``T4.second_moment`` — a Gaussian random field on the bank's
states, MSE = σ²S̄/P by construction (positive; negative: plus a trajectory effect,
:func:`field_control`); ``T4.second_moment.corrected`` — a wrong prediction, the pair
term halved (negative; positive: a synthetic cluster bank, :func:`corrected_control`).

Data. Two state spaces. (1) :data:`CARRIER_SOURCE` = ``"pointmaze"``: D⁺ of live OGBench
PointMaze-medium task 1 (MuJoCo, ``topogates.envs.oracle``; 200 successful trajectories,
data seed = the run's ``--seed``: the same cached ``pointmaze_dplus`` entry as
``theorems.t5_cascade``), on the simulator's full state (x, y, vx, vy), D = 4 (the
T3/T5 planning carriers use (x, y) only; T4 needs the state ψθ actually reads). The
second-moment population is an independent D⁺ of the same task (data seed ``--seed`` +
1, 400 trajectories; ``--quick`` uses its first 200). ``--quick`` reads PointMaze data
from the cache only (no MuJoCo, as in ``theorems.t5_cascade``): missing data → SKIP for
the E claims, and the P claims report the trained ψθ as skipped. (2)
``"two_rooms_gait29"``: trajectories of the synthetic two-room walled domain
(``topogates.envs.walled.two_rooms``) lifted to D = 29 with 25 smooth "gait" nuisance
dimensions (the construction of ``benchmarks/synthetic.py``, re-implemented in
:func:`gait_lift`; the AntMaze-like case the paper's m_eff = 3 was measured on). The
plain synthetic ``"two_rooms"`` source (D = 4) remains for the unit tests, which must
not need MuJoCo data.

The paper's numbers (m_eff = 3 on AntMaze, 4 on task 3; d* ≈ 1.65, r_NN ≈ 0.37) were
measured on a different state space: they are reported next to ours as structure, never
compared as numbers.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
from hypothesis import strategies as st

from theorems.claims import Evidence, SkipClaim, claim
from theorems.properties import run_property
from theorems.store import RegistryPayload, arrays_sha256, checkpoint_cache, read_registry, registry_writer
from topogates import spectral
from topogates.carrier import build_carrier
from topogates.envs.walled import two_rooms

__all__ = ["jac_bound", "t4a_rank", "t4b_weyl", "recovery", "second_moment",
           "second_moment_corrected", "write_jacobian_spectrum", "POINTMAZE_N", "CarrierSpec",
           "trajectories", "make_carrier", "train", "fit_quality", "analyse", "build_rank_case",
           "Sweep", "RECOVERY_ALPHA", "recovery_judgement", "RECOVERY_NO_NEGATIVE_CONTROL",
           "rank_d_map", "recovery_control", "MomentDesign", "s_bar", "de_replicates",
           "trajectory_stats", "cluster_prediction", "slope_bootstrap", "SLOPE_RANGE",
           "FIELD_TRAJ_EFFECT", "field_control", "second_moment_control", "log_mean_se", "DE_REPS",
           "halved_pair_term", "doubled_pair_term", "independent_frames", "design_effect_measured",
           "design_effect_check", "cluster_bank_control", "corrected_control"]

#: The D = 4 source of the live T4 checks: "pointmaze" = D⁺ of PointMaze-medium task 1
#: (topogates.envs.oracle, MuJoCo; see POINTMAZE_*). "two_rooms" = the synthetic stand-in the
#: checks ran on before the PointMaze stack was committed (still used by tests/test_t4.py).
CARRIER_SOURCE = "pointmaze"

SOURCES = ("two_rooms", "two_rooms_gait29", "pointmaze")
TOL = 1e-9              # relative float slack for inequalities that hold exactly
N_BOOT = 200            # bootstrap replicates of the noise-floor estimator
FIT_R2 = 0.99           # precondition (asm:iso): radial R² on held-out nodes


def _emb():
    """topogates.embedding, imported lazily (it imports torch)."""
    import topogates.embedding as emb
    return emb


# =========================================================================== data
def gait_lift(trajs, D: int = 29, seed: int = 0):
    """(x, y, vx, vy) trajectories lifted to D dims with D − 4 gait dimensions
    sin(phase_t · f_j + φ_j) + 0.05 ε, phase_t advancing 0.7 per step from a random
    start — the construction of ``benchmarks/synthetic.py`` (the nuisance motion of
    ``sec:method-setup``), seeded."""
    if D < 5:
        raise ValueError(f"D: the lift needs D >= 5, got {D}")
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(0.5, 2.0, size=D - 4)
    phases0 = rng.uniform(0, 2 * np.pi, size=D - 4)
    out = []
    for tr in trajs:
        T = len(tr)
        phase = rng.uniform(0, 2 * np.pi) + 0.7 * np.arange(T)
        gait = np.sin(np.outer(phase, freqs) + phases0) + 0.05 * rng.standard_normal((T, D - 4))
        out.append(np.hstack([tr, gait]))
    return out


#: The (maze, task) whose D⁺ feeds source "pointmaze", and its size (those of
#: theorems.t5_cascade's D⁺, so its cached "pointmaze_dplus" is reused)
POINTMAZE_TASK = ("medium", 1)
POINTMAZE_N = 200


def _pointmaze_arrays(n_traj: int, seed: int, ctx=None) -> dict:
    """D⁺ of :data:`POINTMAZE_TASK` from the OGBench-style oracle
    (``topogates.envs.oracle.generate``: MuJoCo rollouts, truncated at first goal arrival),
    through the shared data cache ``pointmaze_dplus`` when a ctx is given. SKIP when the
    PointMaze stack is not importable, and in ``--quick`` when the data is not cached
    (``--quick`` runs no MuJoCo; ``verify.py --all`` makes it)."""
    try:
        from topogates.envs.oracle import OracleConfig, generate
    except ImportError as exc:
        raise SkipClaim(f"PointMaze data generator not available ({exc})") from None
    cfg = OracleConfig(maze=POINTMAZE_TASK[0], task=POINTMAZE_TASK[1], n_success=int(n_traj), seed=int(seed))
    if ctx is None:
        arr = generate(cfg)
    else:
        def compute():
            if ctx.quick:
                from theorems.store import config_hash
                raise SkipClaim(f"--quick reads cached data only and pointmaze_dplus (config "
                                f"{config_hash(cfg.as_dict())[:12]}, {cfg.maze} task {cfg.task}, "
                                f"{cfg.n_success} trajectories, seed {cfg.seed}) is not in {ctx.cache_dir}; "
                                "run `python verify.py --all` once (no MuJoCo in --quick)")
            return generate(cfg, log=ctx.log)
        arr = ctx.cached("pointmaze_dplus", cfg.as_dict(), compute).arrays
    return {"states": np.asarray(arr["states"], dtype=np.float64), "lengths": np.asarray(arr["lengths"])}


@dataclass(frozen=True)
class CarrierSpec:
    """One T4 carrier; everything derives from these fields."""
    source: str          # one of SOURCES
    n_traj: int          # trajectories generated
    max_nodes: int       # carrier subsample size P (def:graph: uniform subsample)
    traj_seed: int       # seed of the trajectories (and of the lift)
    k: int = 12          # kNN (def:graph)

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"CarrierSpec.source: one of {SOURCES}, got {self.source!r}")


def trajectories(spec: CarrierSpec, ctx=None):
    """The spec's trajectories (cached as arrays under ctx.cache_dir when ctx is given)."""
    def compute():
        trajs = two_rooms().trajectories(np.random.default_rng(spec.traj_seed), spec.n_traj)
        if spec.source == "two_rooms_gait29":
            trajs = gait_lift(trajs, 29, spec.traj_seed + 1)
        return {"states": np.concatenate(trajs), "lengths": np.array([len(t) for t in trajs])}
    if spec.source == "pointmaze":
        arr = _pointmaze_arrays(spec.n_traj, spec.traj_seed, ctx)
    elif ctx is None:
        arr = compute()
    else:
        arr = ctx.cached("t4_trajectories", {"source": spec.source, "n_traj": spec.n_traj,
                                             "traj_seed": spec.traj_seed}, compute).arrays
    cuts = np.cumsum(arr["lengths"])[:-1]
    return np.split(arr["states"], cuts)


def make_carrier(spec: CarrierSpec, ctx=None):
    return build_carrier(trajectories(spec, ctx), k=spec.k, max_nodes=spec.max_nodes,
                         seed=spec.traj_seed)


def train(ctx, carrier, config):
    """ψθ on ``carrier`` (checkpoint cached under ctx.cache_dir, keyed by content)."""
    return _emb().train_embedding(carrier, config, cache=checkpoint_cache(ctx.cache_dir), log=ctx.log)


def fit_quality(carrier, emb) -> dict:
    r"""asm:iso's premise on held-out data (reported; only ``radial_R2`` is judged, by
    :func:`recovery`'s precondition).

    radial_R2      1 − (held-out radial loss)/Var r
    iso_rel_rms    √(held-out isometry loss / mean w²): the RMS edge-length error
                   relative to the edge lengths, against c = 1
    stretch        asm:iso's own statement is c-isometry, "singular values of J_ψ on the
                   tangent spaces concentrate at c(1 ± o(1))" for *some* c: on the
                   held-out edges (i, j) (at least one endpoint in a held-out trajectory;
                   the training split, recomputed), the ratios
                   ρ_ij = ‖ψ(x_i) − ψ(x_j)‖ / w_ij — their median ĉ and the relative spread
                   (q90 − q10)/ĉ and q25–q75 / ĉ, the finite-difference reading of that
                   concentration along the carrier's edges (tangent directions).
    """
    E = _emb()
    rep = emb.report
    u, v, w = carrier.edges()
    r = carrier.radial
    cfg = rep.config
    _, val, _ = E._split(carrier, E.EmbeddingConfig(seed=int(cfg["seed"]), val_fraction=float(cfg["val_fraction"])))
    ve = val[u] | val[v]
    Z = E.embed(emb.model, carrier.states)
    rho = np.linalg.norm(Z[u[ve]] - Z[v[ve]], axis=1) / w[ve]
    q10, q25, c, q75, q90 = (float(x) for x in np.quantile(rho, [0.1, 0.25, 0.5, 0.75, 0.9]))
    return {"radial_R2": 1.0 - rep.val["radial"] / float(np.var(r)),
            "iso_rel_rms": math.sqrt(rep.val["isometry"] / float(np.mean(w ** 2))),
            "stretch": {"n_edges": int(ve.sum()), "c_hat": round(c, 6),
                        "spread_q90_q10": round((q90 - q10) / c, 6), "spread_q75_q25": round((q75 - q25) / c, 6)}}


def _dim_groups(D: int) -> dict:
    g = {"xy": [0, 1], "velocity": [2, 3]}
    if D > 4:
        g["gait"] = list(range(4, D))
    return g


def analyse(model, carrier, *, boot_seed: int = 0, n_boot: int = N_BOOT, k_shares: int = 6) -> dict:
    """Everything T4 reports about one trained ψθ on one carrier (JSON-able)."""
    E = _emb()
    J = E.jacobians(model, carrier.states)
    spec = spectral.activity_spectrum(J)
    est = spectral.m_eff_estimates(spec.eigenvalues, n_samples=spec.P, J=J, groups=carrier.traj_id,
                            n_boot=n_boot, seed=boot_seed)
    d_psi = spectral.span_dimension(J)
    lam = spec.eigenvalues
    k = min(k_shares, spec.m)
    shares = spectral.input_shares(J, spec, k)
    groups = {f"u{i + 1}": {g: round(float(shares[i, idx].sum()), 6) for g, idx in _dim_groups(spec.D).items()}
              for i in range(k)}
    eps = est["noise_floor"]["lambda_plus"]
    lam_min = float(lam[d_psi - 1]) if d_psi > 0 else 0.0
    opJ = np.linalg.norm(J, ord=2, axis=(1, 2))
    return dict(
        P=spec.P, m=spec.m, D=spec.D, eigenvalues=[float(x) for x in lam],
        estimators={e: {kk: (round(v, 12) if isinstance(v, float) else v) for kk, v in est[e].items()}
                    for e in spectral.ESTIMATORS},
        m_eff={e: int(est[e]["m_eff"]) for e in spectral.ESTIMATORS},
        numerical_rank=int(est["numerical_rank"]), d_psi=int(d_psi),
        max_pointwise_rank=int(spectral.pointwise_ranks(J).max()),
        window={"eps_hat": eps, "lambda_min_plus": lam_min, "nonempty": bool(eps < lam_min - eps)},
        M=E.jacobian_bound(model), max_op_J=float(opJ.max()),
        shares=[[round(float(v), 6) for v in row] for row in shares], group_shares=groups)


# =========================================================================== T4.lem.jac_bound
#: ReLU-family activations (subgradients of modulus ≤ 1): (name, parameter)
ACTIVATIONS = (("relu", 0.0), ("leaky_relu", 0.01), ("leaky_relu", 0.3), ("leaky_relu", 1.0),
               ("abs", 0.0), ("hardtanh", 0.0), ("tanh", 0.0))


def _activation(name: str, a: float):
    import torch
    if name == "relu":
        return torch.relu
    if name == "leaky_relu":
        return lambda x: torch.nn.functional.leaky_relu(x, a)
    if name == "abs":
        return torch.abs
    if name == "hardtanh":
        return torch.nn.functional.hardtanh
    if name == "tanh":
        return torch.tanh
    if name == "scaled_relu":          # slope a > 1: outside lem:jac-bound's hypothesis
        return lambda x: a * torch.relu(x)
    if name == "identity":
        return lambda x: x
    raise ValueError(f"activation: unknown {name!r}")


def _spec_mlp(Ws, bs, act):
    """A float64 torch MLP with the given weights (numpy) and activation."""
    import torch

    class SpecMLP(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.layers = torch.nn.ModuleList()
            for W, b in zip(Ws, bs):
                lin = torch.nn.Linear(W.shape[1], W.shape[0]).double()
                with torch.no_grad():
                    lin.weight.copy_(torch.as_tensor(W))
                    lin.bias.copy_(torch.as_tensor(b))
                self.layers.append(lin)
            self.act = _activation(*act)

        def forward(self, x):
            for lin in self.layers[:-1]:
                x = self.act(lin(x))
            return self.layers[-1](x)

        def weight_matrices(self):          # for topogates.embedding.jacobian_bound
            return [lin.weight.detach().cpu().numpy() for lin in self.layers]

    return SpecMLP()


@st.composite
def mlp_cases(draw, activations=ACTIVATIONS):
    """(weights, biases, activation, inputs) of a random MLP; weights from a drawn seed."""
    D, m = draw(st.integers(1, 8)), draw(st.integers(1, 8))
    widths = draw(st.lists(st.integers(1, 16), min_size=0, max_size=3))
    act = draw(st.sampled_from(activations))
    scale = draw(st.sampled_from([0.1, 0.5, 1.0, 2.0, 3.0]))
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 24))
    xscale = draw(st.sampled_from([0.01, 1.0, 10.0]))
    rng = np.random.default_rng(seed)
    dims = [D, *widths, m]
    Ws = [rng.normal(size=(b, a)) * scale / math.sqrt(a) for a, b in zip(dims[:-1], dims[1:])]
    bs = [rng.normal(size=b) * draw(st.sampled_from([0.0, 1.0])) for b in dims[1:]]
    X = rng.normal(size=(n, D)) * xscale
    return dict(Ws=Ws, bs=bs, act=act, X=X, seed=seed, dims=dims)


def _live_sweeps(ctx):
    return sweeps_for(live_traj_seed(ctx), ctx.quick)


def _base_spec(ctx) -> CarrierSpec:
    """The base configuration of the live sweep's first state space (so the P checks,
    the recovery sweep and the second-moment experiment share one trained ψθ)."""
    sw = _live_sweeps(ctx)[0]
    return CarrierSpec(sw.source, sw.n_traj, sw.base_size, sw.traj_seed)


def _base_trained(ctx):
    """The base ψθ (default config) on the base carrier, shared by the P checks' reports."""
    spec = _base_spec(ctx)
    c = make_carrier(spec, ctx)
    emb = train(ctx, c, _emb().EmbeddingConfig())
    return spec, c, emb


def _trained_or_none(ctx, base_fn):
    """(spec, carrier, ψθ) of the base configuration, or (None, reason) when its data is
    unavailable (``--quick`` without cached PointMaze data): the P claims then report the
    trained ψθ as skipped instead of skipping the property check."""
    try:
        return (base_fn or _base_trained)(ctx), None
    except SkipClaim as exc:
        return None, str(exc)


@claim("T4.lem.jac_bound", kind="P", paper="lem:jac-bound (eq:jac-bound)",
       statement="‖J_ψ(x)‖_op ≤ ∏ ‖W_ℓ‖_op for ReLU-family MLPs (and ‖J_iJ_iᵀ − Ĝ‖_F ≤ 2√m M²)",
       code=("topogates.embedding.jacobians", "topogates.embedding.jacobian_bound"),
       node="lem:jac-bound")
def jac_bound(ctx, *, jacobian_fn=None, bound_fn=None, activations=ACTIVATIONS,
              include_trained: bool = True, base_fn=None):
    """Random MLPs (depth 1–4, widths 1–16, weight scales 0.1–3, with/without biases,
    every ReLU-family activation incl. |x|, hardtanh, tanh), inputs at three scales."""
    ctx.require("torch")
    E = _emb()
    jacobian_fn = jacobian_fn or E.jacobians
    bound_fn = bound_fn or E.jacobian_bound
    worst = {"ratio": 0.0}

    def prop(case):
        model = _spec_mlp(case["Ws"], case["bs"], case["act"])
        J = jacobian_fn(model, case["X"])
        M = float(bound_fn(case["Ws"]))
        op = np.linalg.norm(J, ord=2, axis=(1, 2))
        G = J.reshape(J.shape[0], J.shape[1], -1)
        G = np.einsum("pad,pbd->ab", G, G) / J.shape[0]
        Xf = np.linalg.norm(np.einsum("pad,pbd->pab", J, J) - G[None], axis=(1, 2))
        m = J.shape[1]
        ok = bool(np.all(op <= M * (1 + TOL) + 1e-300)
                  and np.all(Xf <= 2 * math.sqrt(m) * M ** 2 * (1 + TOL) + 1e-300))
        if M > 0:
            worst["ratio"] = max(worst["ratio"], float(op.max() / M))
        return ok, {"max ‖J‖_op": float(op.max()), "M": M, "max ‖X_i‖_F": float(Xf.max()),
                    "2√m M²": 2 * math.sqrt(m) * M ** 2, "activation": list(case["act"]),
                    "dims": case["dims"]}
    out = run_property(mlp_cases(activations), prop, ctx=ctx, tag="T4.lem.jac_bound")
    measured = {"max ‖J‖_op / M over draws": round(worst["ratio"], 6)} if out.passed else out.message
    details = {"message": out.message}
    base, why = _trained_or_none(ctx, base_fn) if out.passed and include_trained else (None, None)
    if why is not None:
        measured = {**measured, "trained ψθ": f"skipped: {why}"}
    if base is not None:
        spec, c, emb = base
        J = E.jacobians(emb.model, c.states)
        M = E.jacobian_bound(emb.model)
        opmax = float(np.linalg.norm(J, ord=2, axis=(1, 2)).max())
        trained = {"carrier": asdict(spec), "M (checkpoint norms, incl. input map)": M,
                   "max ‖J‖_op on the carrier": opmax, "slack M / max‖J‖": M / opmax}
        measured = {**measured, "trained ψθ": {"M": round(M, 4), "max‖J‖_op": round(opmax, 4)}}
        details["trained"] = trained
        if not opmax <= M * (1 + TOL):
            return Evidence(passed=False, measured=measured, tried=out.tried,
                            counterexample=trained, details=details)
    return Evidence(passed=out.passed, measured=measured,
                    tried=(f"{out.n_examples} random MLPs" if out.passed else out.tried)
                    + (" + the trained ψθ" if base is not None else ""),
                    counterexample=out.counterexample, details=details)


# =========================================================================== T4.a.rank
RANK_KINDS = ("generic", "last_rank_k", "linear_rank_k", "first_rank_k")


def _orth(rng, a, b):
    """An a×b matrix with orthonormal columns (a ≥ b) or rows (a < b)."""
    q, _ = np.linalg.qr(rng.normal(size=(max(a, b), min(a, b))))
    return q if a >= b else q.T


def _rank_k_matrix(rng, rows, cols, k):
    """rows×cols of rank exactly k: U diag(s) Vᵀ, s ∈ [0.5, 2] (well conditioned)."""
    U, V = _orth(rng, rows, k), _orth(rng, cols, k)
    return (U * rng.uniform(0.5, 2.0, size=k)) @ V.T


@st.composite
def rank_cases(draw):
    kind = draw(st.sampled_from(RANK_KINDS))
    D, m = draw(st.integers(1, 8)), draw(st.integers(1, 10))
    k = draw(st.integers(1, min(m, D)))
    depth = draw(st.integers(1, 3))
    n = draw(st.integers(1, 40))
    seed = draw(st.integers(0, 2**31 - 1))
    return dict(kind=kind, D=D, m=m, k=k, depth=depth, n=n, seed=seed,
                width=draw(st.integers(max(D, k), 16)),
                act=draw(st.sampled_from(["relu", "leaky_relu"])))


def build_rank_case(case):
    """(model, inputs X, known d_ψ or None) for one rank case.

    generic       random MLP; d_ψ unknown
    last_rank_k   leaky-ReLU (slope 0.2–1) MLP, widths ≥ D ≥ k, well-conditioned hidden
                  layers, last layer of rank exactly k: the image lies in a k-dim
                  subspace and each J(x) has rank k, so d_ψ = k
    linear_rank_k ψ(x) = W x, rank W = k exactly: J ≡ W, d_ψ = k
    first_rank_k  first layer of rank k: rank J(x) ≤ k at every x, d_ψ unknown (≥ k
                  possible: the image directions rotate with x)
    """
    rng = np.random.default_rng(case["seed"])
    D, m, k, h, L = case["D"], case["m"], case["k"], case["width"], case["depth"]
    X = rng.normal(size=(case["n"], D)) * 2.0
    if case["kind"] == "linear_rank_k":
        return _spec_mlp([_rank_k_matrix(rng, m, D, k)], [rng.normal(size=m)], ("identity", 0.0)), X, k
    dims = [D] + [h] * L + [m]
    Ws = [rng.normal(size=(b, a)) / math.sqrt(a) for a, b in zip(dims[:-1], dims[1:])]
    bs = [rng.normal(size=b) * 0.5 for b in dims[1:]]
    act = ("relu", 0.0) if case["act"] == "relu" else ("leaky_relu", 0.3)
    known = None
    if case["kind"] == "last_rank_k":
        Ws = [_orth(rng, b, a) * rng.uniform(0.5, 2.0) for a, b in zip(dims[:-2], dims[1:-1])]
        Ws.append(_rank_k_matrix(rng, m, h, k))
        act = ("leaky_relu", float(rng.uniform(0.2, 1.0)))
        known = k
    elif case["kind"] == "first_rank_k":
        Ws[0] = _rank_k_matrix(rng, h, D, k)
    return _spec_mlp(Ws, bs, act), X, known


def _rank_G(G):
    return spectral.numerical_rank(spectral.sorted_eigenvalues(G))


@claim("T4.a.rank", kind="P", paper="thm:t4 (a) (eq:t4-rank)",
       statement="rank G_ψ = d_ψ exactly (dimension of the span of the Jacobian images), noise eigenvalues exactly zero",
       code=("topogates.spectral.span_dimension", "topogates.spectral.numerical_rank",
             "topogates.spectral.activity_spectrum"),
             node="thm:t4", proof_uses=("thm:t4-second", "lem:jac-bound"))
def t4a_rank(ctx, *, span_dim=None, rank_fn=None, build_case=build_rank_case,
             include_trained: bool = True, base_fn=None):
    """d_ψ by pivoted QR of the stacked J(x_i) (span_dim) vs rank Ĝ by its eigenvalues
    (rank_fn); both numerical ranks at matching tolerances (λ ratio 1e-10 ⇔ singular-value
    ratio 1e-5). Cases whose stacked singular values fall within a factor 100 of that
    tolerance are numerically ambiguous and counted, not judged."""
    ctx.require("torch")
    E = _emb()
    span_dim = span_dim or spectral.span_dimension
    rank_fn = rank_fn or _rank_G
    seen = {k: 0 for k in RANK_KINDS}
    seen.update(ambiguous=0, rotating=0)

    def prop(case):
        model, X, known = build_case(case)
        J = E.jacobians(model, X)
        A = np.transpose(J, (1, 0, 2)).reshape(J.shape[1], -1)
        s = np.linalg.svd(A, compute_uv=False)
        rel = s / s[0] if s.size and s[0] > 0 else s
        if np.any((rel > 1e-7) & (rel < 1e-3)):
            seen["ambiguous"] += 1
            return True, {}
        d = int(span_dim(J))
        G = spectral.gram_matrix(J)
        rk = int(rank_fn(G))
        pw = int(spectral.pointwise_ranks(J).max())
        seen[case["kind"]] += 1
        seen["rotating"] += int(d > pw)
        ok = d == rk and (known is None or d == known)
        if case["kind"] == "first_rank_k":
            ok = ok and pw <= case["k"]
        return ok, {"kind": case["kind"], "d_psi (QR span)": d, "rank G": rk, "known": known,
                    "max_x rank J(x)": pw, "k": case["k"]}
    out = run_property(rank_cases(), prop, ctx=ctx, tag="T4.a.rank")
    measured = ({"cases": {k: seen[k] for k in RANK_KINDS},
                 "d_ψ > max_x rank J(x) (images rotate)": seen["rotating"],
                 "ambiguous (not judged)": seen["ambiguous"]} if out.passed else out.message)
    details = {"message": out.message}
    base, why = _trained_or_none(ctx, base_fn) if out.passed and include_trained else (None, None)
    if why is not None:
        measured = {**measured, "trained ψθ": f"skipped: {why}"}
    if base is not None:
        spec, c, emb = base
        J = E.jacobians(emb.model, c.states)
        sp = spectral.activity_spectrum(J)
        d, rk = spectral.span_dimension(J), spectral.numerical_rank(sp.eigenvalues)
        tr = {"carrier": asdict(spec), "m": sp.m, "D": sp.D, "d_psi": int(d), "rank_G": int(rk),
              "max_x rank J(x)": int(spectral.pointwise_ranks(J).max()),
              "lambda_m / lambda_1": float(sp.eigenvalues[-1] / sp.eigenvalues[0]),
              "zero eigenvalues (m − d_ψ)": int(sp.m - d)}
        details["trained"] = tr
        measured = {**measured, "trained ψθ": {"carrier": f"{spec.source} (D = {sp.D}, P = {sp.P})",
                                               "d_ψ": int(d), "rank Ĝ": int(rk), "m": sp.m,
                                               "max rank J(x)": tr["max_x rank J(x)"],
                                               "λ_m/λ_1": float(f"{tr['lambda_m / lambda_1']:.3g}")}}
        span = f"all of ℝ^{sp.m}" if d == sp.m else f"a {d}-dimensional subspace of ℝ^{sp.m}"
        rot = ("but the images rotate across linear regions and together span"
               if d > tr["max_x rank J(x)"] else "and together they span")
        details["note"] = (
            f"On the trained ReLU ψθ on the {spec.source} carrier (D = {sp.D}, P = {sp.P}) d_ψ = {d} "
            f"of m = {sp.m}: each J(x) has rank ≤ {min(sp.D, sp.m)} (max over the carrier "
            f"{tr['max_x rank J(x)']}), {rot} {span}. "
            f"The reading 'the remaining m − d_ψ eigenvalues are exactly zero' presumes d_ψ < m; "
            f"here there are {sp.m - d} of them (λ_m/λ_1 = {tr['lambda_m / lambda_1']:.3g}).")
        measured["trained ψθ"]["reading"] = (f"d_ψ = {d} = m: no exactly-zero eigenvalue" if d == sp.m
                                             else f"d_ψ = {d} < m = {sp.m}")
        if d != rk:
            return Evidence(passed=False, measured=measured, tried=out.tried, counterexample=tr,
                            details=details)
    return Evidence(passed=out.passed, measured=measured,
                    tried=(f"{out.n_examples} maps" if out.passed else out.tried)
                    + (" + the trained ψθ" if base is not None else ""),
                    counterexample=out.counterexample, details=details)


# =========================================================================== T4.b.weyl
WEYL_KINDS = ("symmetric", "psd_gram", "jacobian_subsample", "degenerate")


@st.composite
def weyl_cases(draw):
    return dict(kind=draw(st.sampled_from(WEYL_KINDS)), m=draw(st.integers(1, 16)),
                seed=draw(st.integers(0, 2**31 - 1)),
                scale=draw(st.sampled_from([1e-3, 1.0, 1e3])),
                eps=draw(st.sampled_from([1e-8, 1e-4, 1e-2, 0.3, 1.0])))


def weyl_pair(case):
    """(G, Ĝ) of one case: symmetric + symmetric perturbation; PSD Grams of two samples;
    Ĝ a subsample mean of J_iJ_iᵀ of a random ReLU net vs its full-sample G; a spectrum
    with repeated eigenvalues plus a small perturbation."""
    rng = np.random.default_rng(case["seed"])
    m, s, eps = case["m"], case["scale"], case["eps"]
    sym = lambda A: 0.5 * (A + A.T)
    if case["kind"] == "symmetric":
        G = sym(rng.normal(size=(m, m))) * s
        return G, G + sym(rng.normal(size=(m, m))) * s * eps
    if case["kind"] == "psd_gram":
        B = rng.normal(size=(m, 3 * m + 1))
        B2 = B + eps * rng.normal(size=B.shape)
        return s * B @ B.T / B.shape[1], s * B2 @ B2.T / B.shape[1]
    if case["kind"] == "degenerate":
        Q = _orth(rng, m, m)
        lam = np.repeat(rng.uniform(0, 1, size=max(1, m // 3)), 3)[:m]
        if lam.size < m:
            lam = np.r_[lam, np.zeros(m - lam.size)]
        G = s * (Q * lam) @ Q.T
        return G, G + sym(rng.normal(size=(m, m))) * s * eps
    E = _emb()
    D, n = int(rng.integers(1, 6)), int(rng.integers(4, 60))
    dims = [D, 12, m]
    Ws = [rng.normal(size=(b, a)) / math.sqrt(a) for a, b in zip(dims[:-1], dims[1:])]
    J = E.jacobians(_spec_mlp(Ws, [rng.normal(size=b) for b in dims[1:]], ("relu", 0.0)),
                    rng.normal(size=(n, D)))
    sub = rng.choice(n, size=max(1, n // 2), replace=False)
    return s * spectral.gram_matrix(J), s * spectral.gram_matrix(J[sub])


@claim("T4.b.weyl", kind="P", paper="thm:t4 (b) proof (Weyl)",
       statement="max_i |λ_i(Ĝ)−λ_i(G)| ≤ ‖Ĝ−G‖_F",
       code=("topogates.spectral.sorted_eigenvalues",),
       node="thm:t4", proof_uses=("thm:t4-second", "lem:jac-bound"))
def t4b_weyl(ctx, *, eigvals_fn=None):
    """Both spectra sorted descending by the implementation under check; the proof's
    chain max|Δλ| ≤ ‖Ĝ−G‖_op ≤ ‖Ĝ−G‖_F is checked link by link (op norm by SVD)."""
    eigvals_fn = eigvals_fn or spectral.sorted_eigenvalues
    worst = {"ratio": 0.0}

    def prop(case):
        G, Gh = weyl_pair(case)
        dl = float(np.max(np.abs(np.asarray(eigvals_fn(Gh)) - np.asarray(eigvals_fn(G)))))
        op = float(np.linalg.norm(Gh - G, 2))
        fro = float(np.linalg.norm(Gh - G, "fro"))
        slack = 64 * np.finfo(float).eps * case["m"] * (np.linalg.norm(G, 2) + np.linalg.norm(Gh, 2))
        ok = dl <= op + slack and op <= fro * (1 + TOL) + slack
        if fro > 0:
            worst["ratio"] = max(worst["ratio"], dl / fro)
        return ok, {"max|Δλ|": dl, "‖Ĝ−G‖_op": op, "‖Ĝ−G‖_F": fro, "kind": case["kind"], "m": case["m"]}
    out = run_property(weyl_cases(), prop, ctx=ctx, tag="T4.b.weyl")
    return Evidence(passed=out.passed,
                    measured={"max over draws of max|Δλ| / ‖Ĝ−G‖_F": round(worst["ratio"], 6)}
                    if out.passed else out.message,
                    tried=f"{out.n_examples} matrix pairs ({', '.join(WEYL_KINDS)})" if out.passed else out.tried,
                    counterexample=out.counterexample, details={"message": out.message})


# =========================================================================== T4.b.recovery
@dataclass(frozen=True)
class Sweep:
    """One-at-a-time sweep around a base configuration (sizes, training seeds, lengths)."""
    source: str
    n_traj: int
    sizes: tuple          # carrier sizes P (max_nodes)
    seeds: tuple          # training seeds (initialisation and split)
    lengths: tuple        # max_steps (early stopping on)
    base_size: int
    traj_seed: int

    def configs(self):
        """[(axis, P, seed, max_steps)]: the base, then each axis varied alone."""
        L0 = self.lengths[0]
        out = [("base", self.base_size, self.seeds[0], L0)]
        out += [("size", P, self.seeds[0], L0) for P in self.sizes if P != self.base_size]
        out += [("seed", self.base_size, s, L0) for s in self.seeds[1:]]
        out += [("length", self.base_size, self.seeds[0], L) for L in self.lengths[1:]]
        return out


REGISTRY_TRAJ_SEED = 20260905


def live_traj_seed(ctx) -> int:
    """Trajectory seed of the live checks: the registry's at --seed 0 (so the quick
    sweep is a subset of the frozen one and reuses its cached checkpoints)."""
    return REGISTRY_TRAJ_SEED + int(ctx.seed)


def sweeps_for(traj_seed: int, quick: bool):
    """Both state spaces (D = 4 and the D = 29 gait lift), 140 trajectories each.
    full:  sizes 1000/2000/4000/8000, training seeds 0/1/2, lengths L/2L (base 4000);
    quick: sizes 1000/4000, seeds 0/1, length L — a subset of the full configurations."""
    L = _emb().EmbeddingConfig().max_steps
    if quick:
        sizes, seeds, lengths = (1000, 4000), (0, 1), (L,)
    else:
        sizes, seeds, lengths = (1000, 2000, 4000, 8000), (0, 1, 2), (L, 2 * L)
    out = []
    for src in (CARRIER_SOURCE, "two_rooms_gait29"):
        if src == "pointmaze":   # its D⁺ size and data seed (= the run's --seed)
            n, ts = POINTMAZE_N, traj_seed - REGISTRY_TRAJ_SEED
        else:
            n, ts = 140, traj_seed
        out.append(Sweep(src, n, sizes, seeds, lengths, 4000, ts))
    return out


def run_sweep(ctx, sw: Sweep, *, train_fn=None, analyse_fn=None, timings: bool = True,
              carriers: dict | None = None):
    """Train and analyse every configuration of a sweep; rows in sweep order. ``timings``
    adds the training wall time (of the original run when loaded from the cache) —
    left out of the registry, whose bytes must not depend on the machine's load.
    ``carriers``, when given, receives the carriers by configured size P (for the
    control of ``T4.b.recovery``)."""
    E = _emb()
    if train_fn is None:      # the default training: every configuration's ψθ side by side first
        from theorems.training import prefetch_embeddings
        carriers = {} if carriers is None else carriers
        for _, P, _, _ in sw.configs():
            if P not in carriers:
                carriers[P] = make_carrier(CarrierSpec(sw.source, sw.n_traj, P, sw.traj_seed), ctx)
        prefetch_embeddings(ctx, [(carriers[P], replace(E.EmbeddingConfig(), seed=int(seed), max_steps=int(L)))
                                  for _, P, seed, L in sw.configs()])
    train_fn = train_fn or train
    analyse_fn = analyse_fn or analyse
    rows = []
    for axis, P, seed, L in sw.configs():
        spec = CarrierSpec(sw.source, sw.n_traj, P, sw.traj_seed)
        c = carriers[P] if carriers is not None and P in carriers else make_carrier(spec, ctx)
        if carriers is not None:
            carriers[P] = c
        cfg = replace(E.EmbeddingConfig(), seed=int(seed), max_steps=int(L))
        emb = train_fn(ctx, c, cfg)
        rep = emb.report
        a = dict(analyse_fn(emb.model, c, boot_seed=int(seed)))
        a.pop("P", None)
        rows.append(dict(axis=axis, P=int(c.n_nodes), seed=int(seed), max_steps=int(L), traj_seed=int(sw.traj_seed),
                         training=dict(steps=rep.steps, best_step=rep.best_step,
                                       stopped_early=rep.stopped_early, train=rep.train, val=rep.val,
                                       n_val_trajectories=rep.n_val_trajectories,
                                       **({"seconds": round(rep.seconds, 2), "from_cache": rep.from_cache}
                                          if timings else {})),
                         fit=fit_quality(c, emb), **a))
        ctx.log(f"T4 sweep {sw.source} {axis} P={c.n_nodes} seed={seed} steps={L}: "
                f"m̂_eff {rows[-1]['m_eff']} d_ψ={a['d_psi']}")
    return rows


def stability(rows) -> dict:
    out = {}
    for e in spectral.ESTIMATORS:
        vals = [r["m_eff"][e] for r in rows]
        out[e] = {"values": vals, "distinct": sorted(set(vals)), "stable": len(set(vals)) == 1}
    return out


MP_ESTIMATORS = ("isotropic", "bulk")

#: thm:t4 (b) is a high-probability statement (m̂_eff = d_ψ with probability ≥ 1 − η) and
#: leaves η free; the re-judged rule (issue #14) fixes η = 0.05 and a one-sided binomial
#: test at level α = 0.05 for "violation rate > η". Fixed at that revision, when no
#: configuration of the frozen sweep was in the theorem's regime (so it was not tuned).
RECOVERY_ETA = 0.05
RECOVERY_ALPHA = 0.05


def in_regime(row, estimator: str) -> bool:
    """thm:t4 (b)'s premise for one (configuration, λ₊ estimator): the spectral window
    (ε̂, λ_min⁺ − ε̂) is nonempty and the estimator's threshold λ₊ lies inside it ("any
    threshold λ₊ inside it gives m̂_eff = d_ψ"; where the MP edge falls outside, the
    theorem says nothing about its count — the calibration of λ₊ is open:t4 (iii))."""
    w = row["window"]
    lp = row["estimators"][estimator]["lambda_plus"]
    return bool(w["nonempty"]) and w["eps_hat"] < lp < w["lambda_min_plus"] - w["eps_hat"]


def _binom_tail(k: int, n: int, p: float) -> float:
    """P(X ≥ k), X ~ Bin(n, p)."""
    return float(sum(math.comb(n, i) * p ** i * (1 - p) ** (n - i) for i in range(k, n + 1)))


def recovery_judgement(per: dict, *, estimators=MP_ESTIMATORS, eta: float = RECOVERY_ETA,
                       alpha: float = RECOVERY_ALPHA) -> dict:
    """thm:t4 (b) judged in its own regime, per (state space, MP estimator).

    per: {source: rows} (rows as :func:`run_sweep` returns them). For each cell: the
    configurations in the regime (:func:`in_regime`), the in-regime configurations where
    m̂_eff ≠ d_ψ (a violation: the theorem's conclusion, which also makes "m̂_eff moves
    across in-regime configurations of the same d_ψ" a violation), the one-sided binomial
    p-value of "violation rate > η", and — beside it, not judged — our stricter reading
    (one m̂_eff value over the whole sweep, window or not) with its values."""
    out = {}
    for src, rows in per.items():
        for e in estimators:
            reg = [i for i, r in enumerate(rows) if in_regime(r, e)]
            viol = [i for i in reg if rows[i]["m_eff"][e] != rows[i]["d_psi"]]
            vals = [r["m_eff"][e] for r in rows]
            out[f"{src}:{e}"] = dict(
                source=src, estimator=e, n=len(rows), in_regime=reg, violations=viol,
                moves_in_regime=len({rows[i]["m_eff"][e] for i in reg}) > 1,
                p_value=_binom_tail(len(viol), len(reg), eta) if reg else None,
                significant=bool(viol) and _binom_tail(len(viol), len(reg), eta) < alpha,
                strict={"values": vals, "distinct": sorted(set(vals)), "stable": len(set(vals)) == 1})
    return out


def _premise_text(per: dict) -> str:
    parts = []
    for src, rows in per.items():
        ne = sum(bool(r["window"]["nonempty"]) for r in rows)
        eps = [r["window"]["eps_hat"] for r in rows]
        lmin = [r["window"]["lambda_min_plus"] for r in rows]
        parts.append(f"{src}: window nonempty on {ne}/{len(rows)} configurations, d_ψ ∈ "
                     f"{sorted({r['d_psi'] for r in rows})} of m = {rows[0]['m']}, λ_min⁺ ∈ "
                     f"[{min(lmin):.3g}, {max(lmin):.3g}] vs ε̂ ∈ [{min(eps):.3g}, {max(eps):.3g}]")
    return "; ".join(parts)


def _instability_text(judg: dict) -> str:
    return "; ".join(f"{k}: {v['strict']['distinct']}" + ("" if v["strict"]["stable"] else " (moves)")
                     for k, v in judg.items())


RECOVERY_NOTE = (
    "thm:t4 (b) promises m̂_eff = d_ψ (with probability ≥ 1 − η) only for a threshold inside "
    "the window (ε_P, λ_min⁺ − ε_P), ε_P estimated by the noise floor ε̂. Where d_ψ = m (a ReLU "
    "ψθ whose Jacobian images rotate across linear regions and span ℝ^m) and λ_m < 2ε̂, the "
    "window is empty and the theorem does not cover the MP counts; what they count then "
    "depends on the σ² estimator (the noise segment is not MP-shaped, open:t4 (ii)). See 'd_ψ' "
    "and 'window nonempty' per state space; 'in regime' counts configurations whose window is "
    "nonempty and whose λ₊ lies inside it.")

RECOVERY_NO_NEGATIVE_CONTROL = (
    "no negative control exists for a PASS of this check: the window is built from the sample "
    "spectrum (λ_min⁺ = λ̂_{d_ψ}, ε̂ the noise floor) and d_ψ is the sample's QR rank, so inside the "
    "regime (ε̂ < λ₊ < λ̂_{d_ψ} − ε̂) the top d_ψ sample eigenvalues exceed λ₊ and the rest are "
    "numerically zero (< ε̂ < λ₊): m̂_eff = d_ψ follows by arithmetic on any input, and a PASS "
    "certifies only that some configuration entered the regime (a population λ_min⁺ and ε_P "
    "would be needed to test the implication)")

RECOVERY_EXPLANATION = (
    "In thm:t4 (b)'s own regime (spectral window (ε̂, λ_min⁺ − ε̂) nonempty and the MP edge "
    "({estimator} σ²) inside it) on the {source} carriers, m̂_eff ≠ d_ψ on {k} of {n} such "
    "configurations (one-sided binomial p = {p:.3g} against the rate η = {eta}): the count moves "
    "although the theorem fixes it at d_ψ (the counterexample gives both spectra, λ₊, d_ψ and "
    "the input dimensions u_{kk} draws on).")


def recovery_outcome(judg: dict):
    """The verdict part of ``T4.b.recovery`` from a :func:`recovery_judgement` (the fit
    precondition aside): ("refuted", cell) | ("not_significant", {cell: text}) |
    ("premise", None) | ("pass", {cell: configurations in the regime})."""
    sig = [v for v in judg.values() if v["significant"]]
    if sig:
        return "refuted", sig[0]
    viol = {k: f"{len(v['violations'])}/{len(v['in_regime'])} (p = {v['p_value']:.3g})"
            for k, v in judg.items() if v["violations"]}
    if viol:
        return "not_significant", viol
    n_reg = {k: len(v["in_regime"]) for k, v in judg.items()}
    if not any(n_reg.values()):
        return "premise", None
    return "pass", n_reg


#: the recovery control's map: its image dimension (the paper's m_eff = 3) and the
#: negative slope of its leaky ReLU
CONTROL_D_PSI = 3
CONTROL_SLOPE = 0.5


def rank_d_map(states, m: int, d: int = CONTROL_D_PSI, *, seed: int):
    """ψ(x) = U·lrelu(V·(x − μ)/s + b): a one-hidden-layer leaky-ReLU MLP ℝ^D → ℝ^d → ℝ^m
    (negative slope :data:`CONTROL_SLOPE`), V (d × D) orthonormal rows on the standardised
    state (μ, s: mean and sd of ``states``), b ~ N(0, 0.5²), U (m × d) orthonormal columns.
    J(x) = U·diag(lrelu'(·))·V/s varies with x (each unit's slope is 1 or 0.5), its image
    always lies in range U: d_ψ = d < m, the m − d population noise eigenvalues are exactly
    zero, and the d signal eigenvalues are E[slope²] ∈ [0.25, 1] (up to the scale s): a
    spectral gap by construction, thm:t4 (b)'s setting."""
    X = np.asarray(states, float)
    D = X.shape[1]
    if not 1 <= d <= min(D, m):
        raise ValueError(f"d: need 1 <= d <= min(D, m) = {min(D, m)}, got {d}")
    rng = np.random.default_rng(seed)
    mu, sd = X.mean(0), X.std(0)
    sd = np.where(sd > 0, sd, 1.0)
    V = _orth(rng, d, D) / sd
    b = -V @ mu + 0.5 * rng.normal(size=d)
    U = _orth(rng, m, d)
    return _spec_mlp([V, U], [b, np.zeros(m)], ("leaky_relu", CONTROL_SLOPE))


def recovery_control(sweeps, per: dict, carriers: dict, *, analyse_fn=None, seed: int = 0):
    """``T4.b.recovery``'s positive control: the same analysis (``analyse_fn``, default
    :func:`analyse`: spectrum, the four λ₊ estimators, d_ψ by QR, noise floor and window)
    and the same judgement (:func:`recovery_judgement`, :func:`recovery_outcome`) on every
    (carrier size, seed) of the sweep, with the trained ψθ replaced by
    :func:`rank_d_map` (d_ψ = 3 < m by construction, seeded by ``seed`` and the
    configuration's training seed) on the sweep's own carriers. thm:t4 (b)'s premise and
    conclusion hold there, so the check must PASS. Returns (outcome, judgement, rows)."""
    analyse_fn = analyse_fn or analyse
    rows_by = {}
    for sw in sweeps:
        m = per[sw.source][0]["m"]
        rows, seen = [], set()
        for axis, P, s_tr, _ in sw.configs():
            if (P, s_tr) in seen:
                continue
            seen.add((P, s_tr))
            c = carriers[sw.source][P]
            model = rank_d_map(c.states, m, min(CONTROL_D_PSI, c.states.shape[1], m),
                               seed=int(seed) * 1000 + int(s_tr))
            a = dict(analyse_fn(model, c, boot_seed=int(s_tr)))
            a.pop("P", None)
            rows.append(dict(axis=axis, P=int(c.n_nodes), seed=int(s_tr), **a))
        rows_by[sw.source] = rows
    judg = recovery_judgement(rows_by)
    return recovery_outcome(judg), judg, rows_by


@claim("T4.b.recovery", kind="E", paper="thm:t4 (b), def:jac, rem:t4-empirical, open:t4",
       statement="on the trained ψθ, where the spectral window (ε_P, λ_min⁺ − ε_P) is nonempty and λ_+ (Marchenko–Pastur edge) lies in it: m̂_eff = #{λ̂_i > λ_+} = d_ψ, hence stable across sample sizes, seeds and training length",
       code=("topogates.embedding.train_embedding", "topogates.spectral.m_eff_estimates"),
       registry="jacobian_spectrum", depends=("T4.a.rank", "T4.b.weyl", "T4.second_moment"),
       node="thm:t4", proof_uses=("thm:t4-second", "lem:jac-bound"))
def recovery(ctx, *, sweeps=None, train_fn=None, analyse_fn=None):
    r"""Verdict rule (re-judged after issue #14; the first rule below is kept as a
    reported reading). thm:t4 (b) promises: when the spectral window (ε_P, λ_min⁺ − ε_P)
    is nonempty, any threshold λ₊ inside it gives m̂_eff = d_ψ with probability ≥ 1 − η.
    "Stable" in the paper's sense is therefore m̂_eff = d_ψ on each configuration in that
    regime — not one value everywhere: d_ψ is a property of each trained ψθ, and the
    guarantee is per draw with probability ≥ 1 − η. Per state space and MP-edge estimator
    (isotropic null σ² = tr Ĝ/m; bulk re-estimation), a configuration is in the regime when
    the window (ε̂, λ_min⁺ − ε̂), ε̂ the noise-floor estimate, is nonempty and that
    estimator's λ₊ lies inside it (:func:`in_regime`); there m̂_eff ≠ d_ψ is a violation
    (:func:`recovery_judgement`).

    * precondition (asm:iso, "approximately minimizes the loss"): every ψθ fits the radial
      term (held-out R² ≥ :data:`FIT_R2` = 0.99, fixed before any run), else FAIL (our bug);
    * violations in the regime at a rate significantly above η (one-sided binomial,
      :data:`RECOVERY_ETA`, :data:`RECOVERY_ALPHA`) → REFUTED, the counterexample an
      in-regime configuration with m̂_eff ≠ d_ψ beside another in-regime one (recomputed
      every run);
    * violations, not significant → INCONCLUSIVE (not_significant);
    * no configuration in the regime for any MP estimator → INCONCLUSIVE (premise), with
      the window numbers, and the instability of m̂_eff per estimator reported beside it as
      a finding (not a verdict);
    * otherwise (every in-regime count equals d_ψ) → PASS, ``tried`` naming how many
      configurations were in the regime.

    Our stricter first reading — "m̂_eff takes exactly one value over the whole sweep
    (sizes × training seeds × lengths, one axis at a time), window or not", fixed before
    the first run — is stronger than the theorem; it is reported as ``measured["stricter
    reading (ours, not the verdict)"]``. The largest-gap and noise-floor estimators are
    reported, not judged.

    The isometry half of asm:iso is **reported only**, and that decision was **taken after
    seeing the data**: the held-out RMS relative edge-length error came out at 0.1–0.33 on
    the first (two-room) runs, and no threshold was fixed before them. A pre-registered
    form from the paper's text would test asm:iso as written — c-isometry, "singular
    values of J_ψ on the tangent spaces concentrate at c(1 ± o(1))", for some c — not an
    edge error against c = 1; its finite-difference reading along held-out edges is
    ``fit.stretch`` (median ĉ and relative spread of ‖ψ(x_i) − ψ(x_j)‖/w_ij). The text
    gives no number for o(1) nor the parameter it is asymptotic in, so it does not
    support a numeric rule: any cut-off would be ours, chosen now, after the data; the
    spread is reported per configuration (and along the size axis) instead.

    Control (``Evidence.control``). Not passed (INCONCLUSIVE, REFUTED, FAIL): positive
    control :func:`recovery_control` — the same analysis and judgement on every carrier
    size × seed of the sweep with ψθ replaced by :func:`rank_d_map` (d_ψ = 3 < m, exact
    zeros, a spectral gap by construction); discriminates iff the judgement passes there,
    i.e. the premise can be met and is then judged. Passed: no negative control exists
    (:data:`RECOVERY_NO_NEGATIVE_CONTROL`: with the window built from the sample spectrum
    and d_ψ the sample's QR rank, m̂_eff = d_ψ inside the regime follows by arithmetic), so
    discriminates is False and a PASS reads INCONCLUSIVE (cannot_discriminate).
    """
    ctx.require("torch")
    sweeps = sweeps if sweeps is not None else _live_sweeps(ctx)
    per, stab, bad_fit, carriers = {}, {}, [], {}
    for sw in sweeps:
        carriers[sw.source] = {}
        rows = run_sweep(ctx, sw, train_fn=train_fn, analyse_fn=analyse_fn, carriers=carriers[sw.source])
        per[sw.source] = rows
        stab[sw.source] = stability(rows)
        bad_fit += [dict(source=sw.source, axis=r["axis"], P=r["P"], seed=r["seed"], fit=r["fit"])
                    for r in rows if not r["fit"]["radial_R2"] >= FIT_R2]
    frozen = _frozen_summary(ctx, per)
    judg = recovery_judgement(per)
    base = {src: rows[0] for src, rows in per.items()}
    measured = {src: {"m̂_eff by estimator (base)": b["m_eff"],
                      "values over sweep": {e: s["distinct"] for e, s in stab[src].items()},
                      "d_ψ": sorted({r["d_psi"] for r in per[src]}),
                      "window nonempty": f"{sum(r['window']['nonempty'] for r in per[src])}/{len(per[src])}",
                      "in regime (window nonempty, λ₊ inside)": {
                          e: f"{len(judg[f'{src}:{e}']['in_regime'])}/{len(per[src])}" for e in MP_ESTIMATORS},
                      "held-out fit (reported)": {
                          "radial R² min": round(min(r["fit"]["radial_R2"] for r in per[src]), 4),
                          "edge error rms range": [round(min(r["fit"]["iso_rel_rms"] for r in per[src]), 3),
                                                   round(max(r["fit"]["iso_rel_rms"] for r in per[src]), 3)],
                          "stretch ĉ range": [round(min(r["fit"]["stretch"]["c_hat"] for r in per[src]), 3),
                                              round(max(r["fit"]["stretch"]["c_hat"] for r in per[src]), 3)],
                          "stretch (q90−q10)/ĉ range": [
                              round(min(r["fit"]["stretch"]["spread_q90_q10"] for r in per[src]), 3),
                              round(max(r["fit"]["stretch"]["spread_q90_q10"] for r in per[src]), 3)]}}
                for src, b in base.items()}
    measured["stricter reading (ours, not the verdict)"] = {
        "rule": "one m̂_eff value over the whole sweep, window or not",
        **{k: ("stable" if v["strict"]["stable"] else f"moves: {v['strict']['distinct']}") for k, v in judg.items()}}
    details = {"sweeps": [asdict(s) for s in sweeps], "rows": per, "stability": stab, "frozen_registry": frozen,
               "judgement": judg, "eta": RECOVERY_ETA, "alpha": RECOVERY_ALPHA,
               "note": RECOVERY_NOTE,
               "paper": "m_eff = 3 on AntMaze (4 on task 3), '2 base-space + 1–2 residual fiber directions' "
                        "(open:t4 (i)); a different state space: compare the structure (which input "
                        "dimensions the leading eigenvectors draw on, group_shares per row), not the number"}
    (c_kind, c_info), c_judg, c_rows = recovery_control(sweeps, per, carriers, analyse_fn=analyse_fn,
                                                         seed=int(ctx.seed))
    details["control"] = {"outcome": c_kind, "judgement": c_judg,
                          "rows": {src: [{k: r[k] for k in ("axis", "P", "seed", "m_eff", "d_psi", "window")}
                                         | {"eigenvalues[:5]": [round(x, 6) for x in r["eigenvalues"][:5]]}
                                         for r in rr] for src, rr in c_rows.items()}}
    control = {"what": ("positive control: the same analysis (spectrum, λ₊ estimators, d_ψ by QR, trajectory-block "
                        "noise floor, window) and the same judgement (window nonempty and λ₊ inside it ⇒ m̂_eff must "
                        "equal d_ψ; binomial rule) on every carrier size × seed of the sweep, with ψθ replaced by a "
                        f"leaky-ReLU map whose image is a {CONTROL_D_PSI}-dimensional subspace of ℝ^m (d_ψ = "
                        f"{CONTROL_D_PSI} < m, noise eigenvalues exactly zero, a spectral gap by construction): "
                        "thm:t4 (b)'s premise and conclusion hold there, so the check must pass (the fit "
                        "precondition does not apply: the map is not trained)"),
               "result": {"outcome": c_kind,
                          "in regime": {k: f"{len(v['in_regime'])}/{v['n']}" for k, v in c_judg.items()},
                          "violations": {k: len(v["violations"]) for k, v in c_judg.items()},
                          "d_ψ": sorted({r["d_psi"] for rr in c_rows.values() for r in rr})},
               "discriminates": bool(c_kind == "pass")}
    n_cfg = sum(len(r) for r in per.values())
    tried = f"{n_cfg} trained ψθ ({', '.join(f'{s.source}: {len(s.configs())}' for s in sweeps)}), 4 λ₊ estimators each"
    if bad_fit:
        return Evidence(passed=False, measured={"precondition asm:iso violated": bad_fit[:4]},
                        tried=tried, counterexample=bad_fit[0], details=details, control=control,
                        explanation="a ψθ did not fit eq:loss-app's radial term on held-out data: not the paper's setting")
    sig = [v for v in judg.values() if v["significant"]]
    if sig:
        v = sig[0]
        src, e, rows = v["source"], v["estimator"], per[v["source"]]
        j = v["violations"][0]
        others = [i for i in v["in_regime"] if i != j]
        i0 = next((i for i in others if rows[i]["m_eff"][e] != rows[j]["m_eff"][e]), others[0] if others else j)
        k_edge = min(rows[i0]["m_eff"][e], rows[j]["m_eff"][e], rows[j]["d_psi"]) + 1
        pick = lambda r: {**{k: r[k] for k in ("axis", "P", "seed", "max_steps")},
                          "m_eff": r["m_eff"][e], "lambda_plus": r["estimators"][e]["lambda_plus"],
                          "eigenvalues[:6]": [round(x, 6) for x in r["eigenvalues"][:6]],
                          f"input shares of u{k_edge}": r["group_shares"].get(f"u{k_edge}"),
                          "d_psi": r["d_psi"], "window": r["window"]}
        cex = {"source": src, "estimator": e, "sweep": asdict(next(s for s in sweeps if s.source == src)),
               "a": pick(rows[i0]), "b": pick(rows[j]),
               "violations in regime": f"{len(v['violations'])}/{len(v['in_regime'])}", "p_value": v["p_value"],
               "all refuting": [kk for kk, vv in judg.items() if vv["significant"]]}
        return Evidence(passed=False, refuted=True, measured=measured, tried=tried, counterexample=cex,
                        explanation=RECOVERY_EXPLANATION.format(
                            source=src, estimator=e, k=len(v["violations"]), n=len(v["in_regime"]),
                            p=v["p_value"], eta=RECOVERY_ETA, kk=k_edge),
                        details=details, control=control)
    n_reg = {k: len(v["in_regime"]) for k, v in judg.items()}
    viol = {k: f"{len(v['violations'])}/{len(v['in_regime'])} (p = {v['p_value']:.3g})"
            for k, v in judg.items() if v["violations"]}
    if viol:
        return Evidence(passed=False, measured=measured, tried=tried, details=details,
                        inconclusive=dict(category="not_significant", reason=(
                            f"in thm:t4 (b)'s regime m̂_eff ≠ d_ψ on {viol}: not significantly above "
                            f"η = {RECOVERY_ETA} at α = {RECOVERY_ALPHA}")),
                        explanation=RECOVERY_NOTE, control=control)
    if not any(n_reg.values()):
        return Evidence(passed=False, measured=measured, tried=tried, details=details,
                        inconclusive=dict(category="premise", reason=(
                            "thm:t4 (b)'s premise is not met on any configuration: the spectral window "
                            "(ε̂, λ_min⁺ − ε̂) is empty (" + _premise_text(per) + "), so the theorem does not "
                            "fix the MP counts. Finding beside it (not a verdict): m̂_eff over the sweep per "
                            "estimator " + _instability_text(judg))),
                        explanation=RECOVERY_NOTE, control=control)
    control = {"what": RECOVERY_NO_NEGATIVE_CONTROL,
               "result": {"positive control (reported)": control["result"]}, "discriminates": False}
    return Evidence(passed=True, measured=measured, details=details, control=control,
                    tried=tried + "; in thm:t4 (b)'s regime: " + ", ".join(f"{k} {n}" for k, n in n_reg.items()),
                    explanation="m̂_eff = d_ψ on every configuration in the regime; outside it reported only")


def _frozen_summary(ctx, live=None) -> dict:
    """The frozen full-size sweep (registry jacobian_spectrum), re-checked for internal
    consistency (every stored m̂_eff equals #{stored λ̂ > stored λ₊}), and compared with
    the live rows of the same configuration where there are any (same m̂_eff under every
    estimator; informational: float32 training can differ across CPUs)."""
    doc = read_registry("jacobian_spectrum", registry_dir=ctx.registry_dir)
    out = {}
    for src, d in doc.values["carriers"].items():
        ok = all(r["m_eff"][e] == int(np.sum(np.asarray(r["eigenvalues"]) > r["estimators"][e]["lambda_plus"]))
                 for r in d["rows"] for e in ("isotropic", "bulk", "noise_floor"))
        same = None
        if live and src in live and d["sweep"]["traj_seed"] == live[src][0].get("traj_seed", None):
            frozen_by = {(r["P"], r["seed"], r["max_steps"]): r["m_eff"] for r in d["rows"]}
            hits = [frozen_by.get((r["P"], r["seed"], r["max_steps"])) == r["m_eff"]
                    for r in live[src] if (r["P"], r["seed"], r["max_steps"]) in frozen_by]
            same = f"{sum(hits)}/{len(hits)} live configurations reproduce the frozen m̂_eff" if hits else None
        out[src] = {"base m̂_eff": d["rows"][0]["m_eff"], "stable": {e: v["stable"] for e, v in d["stability"].items()},
                    "values": {e: v["distinct"] for e, v in d["stability"].items()},
                    "d_ψ": d["rows"][0]["d_psi"], "consistent": ok, "live vs frozen": same}
    if not all(v["consistent"] for v in out.values()):
        from theorems.store import RegistryError
        raise RegistryError(doc.path, "$.values.carriers", "stored m_eff != #{eigenvalues > lambda_plus}")
    return out


# =========================================================================== T4.second_moment
@dataclass(frozen=True)
class MomentDesign:
    """The sampling designs of the second-moment experiment."""
    n_bank: int           # trajectories in the bank (its states are the population ρ)
    n_trajs: tuple        # rollout design: trajectories drawn from the bank per replicate
    sizes: tuple          # P: states subsampled uniformly from the drawn trajectories
    reps: int             # replicates per design point
    n_pairs_pts: int      # points used for the correlation–distance curve
    n_bins: int           # distance bins of the curve
    n_anchor: int = 400   # anchors of the S̄ estimate (all points when P ≤ n_anchor)


QUICK_MOMENT = MomentDesign(n_bank=200, n_trajs=(6, 24, 96), sizes=(100, 400, 1600), reps=16,
                            n_pairs_pts=2000, n_bins=40)
FULL_MOMENT = MomentDesign(n_bank=400, n_trajs=(6, 24, 96), sizes=(100, 400, 1600, 3200), reps=32,
                           n_pairs_pts=3000, n_bins=40)


def correlation_decay(XX, S, w, n_bins, rng, n_pts):
    """rem:t4-empirical (a): binned mean cosine similarity, as a function of
    d_η(x_i, x_j) = ‖η̃ ⊙ (s_i − s_j)‖, of the raw J_iJ_iᵀ and of the centred
    fluctuation X_i = J_iJ_iᵀ − G. Returns bin edges, both curves, pair counts, and

    d*_0   = left edge of the first bin whose mean centred cosine is ≤ 0
             ("turning to zero"), the decay length used for α below;
    d*_1/e = left edge of the first bin below 1/e of the first bin's centred cosine.
    """
    idx = rng.choice(len(S), size=min(n_pts, len(S)), replace=False)
    Y = S[idx] * w
    Xc = (XX[idx] - XX.mean(0)).reshape(len(idx), -1)
    Xr = XX[idx].reshape(len(idx), -1)
    nc = Xc / np.maximum(np.linalg.norm(Xc, axis=1, keepdims=True), 1e-300)
    nr = Xr / np.maximum(np.linalg.norm(Xr, axis=1, keepdims=True), 1e-300)
    from scipy.spatial.distance import pdist
    iu = np.triu_indices(len(idx), 1)
    d = pdist(Y)                                   # same (i < j) order as triu_indices
    cc, cr = (nc @ nc.T)[iu], (nr @ nr.T)[iu]
    edges = np.linspace(0.0, float(np.quantile(d, 0.9)), n_bins + 1)
    b = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, n_bins - 1)
    keep = d <= edges[-1]
    cnt = np.bincount(b[keep], minlength=n_bins)
    mc = np.bincount(b[keep], weights=cc[keep], minlength=n_bins) / np.maximum(cnt, 1)
    mr = np.bincount(b[keep], weights=cr[keep], minlength=n_bins) / np.maximum(cnt, 1)
    first = int(np.argmax(cnt > 0))
    zero = next((i for i in range(first, n_bins) if cnt[i] > 0 and mc[i] <= 0), n_bins - 1)
    efold = next((i for i in range(first, n_bins) if cnt[i] > 0 and mc[i] <= mc[first] / math.e), zero)
    return dict(edges=edges, centred=mc, raw=mr, counts=cnt, d_star_0=float(edges[zero]),
                d_star_1e=float(edges[efold]))


def measured_alpha(dec):
    """α of eq:peff as the check measures it: the binned centred cosine of
    :func:`correlation_decay` clipped to [0, 1], and the cut-off d_max (right edge of the
    last bin with α > 0; α = 0 beyond)."""
    a = np.clip(np.asarray(dec["centred"], float), 0.0, 1.0)
    pos = np.flatnonzero(a > 0)
    return a, (float(dec["edges"][pos[-1] + 1]) if pos.size else 0.0)


def s_bar(Y, alpha_edges, alpha_vals, d_max, *, n_anchor: int | None = None, rng=None):
    """S̄ of eq:peff: (1/P) Σ_i (1 + Σ_{j≠i} α(d_η(x_i, x_j))), α piecewise constant on the
    bins ``alpha_edges`` and 0 beyond ``d_max``. With ``n_anchor`` < P the outer mean runs
    over that many anchors i drawn without replacement by ``rng`` (an unbiased estimate)."""
    from scipy.spatial import cKDTree
    P = len(Y)
    if d_max <= 0 or P < 2:
        return 1.0
    idx = np.arange(P) if n_anchor is None or n_anchor >= P else rng.choice(P, size=n_anchor, replace=False)
    sdm = cKDTree(Y[idx]).sparse_distance_matrix(cKDTree(Y), d_max, output_type="coo_matrix")
    off = idx[sdm.row] != sdm.col                           # drop the i = j pairs
    d = sdm.data[off]
    b = np.clip(np.searchsorted(alpha_edges, d, side="right") - 1, 0, len(alpha_vals) - 1)
    return 1.0 + float(alpha_vals[b].sum()) / idx.size


def second_moment_experiment(ctx, model, weights, design: MomentDesign, *, traj_seed: int,
                             source: str = CARRIER_SOURCE, gram_fn=None, stats_fn=None,
                             de_reps: int = 0, keep_bank: bool = False):
    """Population G from a bank of trajectories; Ĝ from rollout designs (n_traj
    trajectories drawn from the bank, P states subsampled uniformly — the paper's
    design) and from i.i.d. draws of bank states; MSE = mean ‖Ĝ − G‖²_F; P_eff = P/S̄
    with α the measured centred correlation (clipped to [0, 1]) and, for comparison,
    the step α = 1[d ≤ d*_0].

    For source "pointmaze" the bank is the first ``design.n_bank`` trajectories of one
    D⁺ of :data:`FULL_MOMENT`'s size (generated once by MuJoCo, cached; D⁺ keeps the
    first successes in episode order), so ``--quick`` needs no new data.

    ``slope_bootstrap``: the pooled rollout slope of log MSE on log P_eff recomputed on
    :data:`N_SLOPE_BOOT` resamples of the replicates of every design point (MSE and S̄
    resampled together, replicates with replacement; seeded), and its 2.5–97.5%
    interval — the sampling uncertainty the verdict rule of ``T4.second_moment`` uses.

    ``cluster``: the cluster-sampling prediction of the design effect at every rollout
    design point (:func:`cluster_prediction`, from the bank's per-trajectory statistics
    ``stats_fn`` (default :func:`trajectory_stats`) and its own seeded draws of trajectory
    sets — it never sees Ĝ, ``gram_fn`` or the replicates); ``replicates_iid``: the
    per-replicate errors of the i.i.d. design. Both are used by
    ``T4.second_moment.corrected``; their RNG streams are separate from the replicates'.

    ``de_reps`` > 0 adds ``replicates_de`` / ``replicates_de_iid``: ``de_reps`` further
    replicates of ‖Ĝ − G‖²_F alone (no S̄) at every retained design point
    (:func:`de_replicates`, own seeded stream ``traj_seed + 37``), the measured side of
    ``T4.second_moment.corrected``. ``keep_bank`` adds ``_bank`` (states, trajectory ids,
    carrier weights; arrays, not JSON) for the claims' controls. Neither is asked for by
    the registry writer: what the registry stores is unchanged by them."""
    E = _emb()
    user_gram = gram_fn
    gram_fn = gram_fn or (lambda XXs: XXs.mean(0))
    n_bank = max(design.n_bank, FULL_MOMENT.n_bank) if source == "pointmaze" else design.n_bank
    spec = CarrierSpec(source, n_bank, 10**9, traj_seed)
    trajs = trajectories(spec, ctx)[:design.n_bank]
    S = np.concatenate(trajs)
    tid = np.repeat(np.arange(len(trajs)), [len(t) for t in trajs])
    J = E.jacobians(model, S)
    XX = np.einsum("pad,pbd->pab", J, J, optimize=True)
    G = XX.mean(0)
    EX2 = float(np.mean(np.sum((XX - G) ** 2, axis=(1, 2))))
    rng = np.random.default_rng(traj_seed + 17)
    dec = correlation_decay(XX, S, weights, design.n_bins, rng, design.n_pairs_pts)
    a_meas, dmax = measured_alpha(dec)
    a_step = (dec["edges"][:-1] < dec["d_star_0"]).astype(float)
    m = J.shape[1]
    M = E.jacobian_bound(model)
    C = 16 * m ** 3 * M ** 4
    by_traj = [np.flatnonzero(tid == t) for t in range(len(trajs))]
    rows, reps_ro, replicates = [], [], []
    for nt in design.n_trajs:
        for P in design.sizes:
            err, sb, sbs, rnn = [], [], [], []
            for _ in range(design.reps):
                ts = rng.choice(len(trajs), size=nt, replace=False)
                pool = np.concatenate([by_traj[t] for t in ts])
                if P > 0.9 * pool.size:
                    break
                sel = rng.choice(pool, size=P, replace=False)
                err.append(float(np.sum((gram_fn(XX[sel]) - G) ** 2)))
                Y = S[sel] * weights
                sb.append(s_bar(Y, dec["edges"], a_meas, dmax, n_anchor=design.n_anchor, rng=rng))
                sbs.append(s_bar(Y, dec["edges"], a_step, dec["d_star_0"], n_anchor=design.n_anchor, rng=rng))
                from scipy.spatial import cKDTree
                rnn.append(float(np.median(cKDTree(Y).query(Y, k=2)[0][:, 1])))
            if len(err) < design.reps:
                continue
            mse, Sb = float(np.mean(err)), float(np.mean(sb))
            reps_ro.append((P, np.asarray(err), np.asarray(sb)))
            replicates.append(dict(n_traj=int(nt), P=int(P), mse=[float(x) for x in err],
                                   S_bar=[float(x) for x in sb]))
            rows.append(dict(design="rollout", n_traj=int(nt), P=int(P), mse=mse, S_bar=Sb,
                             P_eff=P / Sb, S_bar_step=float(np.mean(sbs)), r_NN=float(np.median(rnn)),
                             design_effect=mse * P / EX2, bound=C * Sb / P))
    replicates_iid = []
    for P in design.sizes:
        err, sb = [], []
        for _ in range(design.reps):
            sel = rng.integers(0, len(S), size=P)
            err.append(float(np.sum((gram_fn(XX[sel]) - G) ** 2)))
            sb.append(s_bar(S[sel] * weights, dec["edges"], a_meas, dmax, n_anchor=design.n_anchor, rng=rng))
        mse, Sb = float(np.mean(err)), float(np.mean(sb))
        replicates_iid.append(dict(P=int(P), mse=[float(x) for x in err]))
        rows.append(dict(design="iid", n_traj=None, P=int(P), mse=mse, S_bar=Sb, P_eff=P / Sb,
                         design_effect=mse * P / EX2, bound=C * Sb / P))
    stats = (stats_fn or trajectory_stats)(XX, tid, G)
    pts = [(r["n_traj"], r["P"]) for r in rows if r["design"] == "rollout"]
    cluster = cluster_prediction(stats, EX2, pts, seed=traj_seed + 31)
    out = dict(rows=rows, decay={k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dec.items()},
               E_X2=EX2, M=M, C=C, m=m, population_states=int(len(S)), population_trajectories=len(trajs),
               slope_bootstrap=slope_bootstrap(reps_ro, seed=traj_seed + 29), replicates=replicates,
               replicates_iid=replicates_iid, cluster=cluster, data_sha256=arrays_sha256({"states": S}))
    if de_reps:
        if user_gram is None:           # ‖Ĝ − G‖²_F = ‖mean of the Frobenius-flattened Y‖²
            Yf = frobenius_flat(XX - G)
            err_fn = lambda sel: float(np.sum(Yf[sel].mean(0) ** 2))
        else:
            err_fn = lambda sel: float(np.sum((gram_fn(XX[sel]) - G) ** 2))
        out["replicates_de"], out["replicates_de_iid"] = de_replicates(
            err_fn, by_traj, pts, list(design.sizes), n_frames=len(S), reps=int(de_reps), seed=traj_seed + 37)
    if keep_bank:
        out["_bank"] = {"states": S, "tid": tid, "weights": np.asarray(weights, float),
                        "r_NN": float(np.median([r["r_NN"] for r in rows if r["design"] == "rollout"]))
                        if pts else float("nan")}
    return out


def frobenius_flat(Y):
    """(n, m, m) symmetric → (n, m(m+1)/2) with ‖row‖² = ‖Y_i‖²_F (diagonal, √2·upper
    triangle), so ‖mean of rows‖² = ‖mean of Y_i‖²_F at half the arithmetic."""
    Y = np.asarray(Y, float)
    iu = np.triu_indices(Y.shape[1], 1)
    return np.hstack([np.diagonal(Y, axis1=1, axis2=2), math.sqrt(2.0) * Y[:, iu[0], iu[1]]])


def de_replicates(err_fn, by_traj, points, sizes_iid, *, n_frames: int, reps: int, seed: int,
                  pool_share: float | None = None):
    """``reps`` replicates of the error ``err_fn(sel)`` (sel: sampled frame indices) at
    every rollout point (n_traj, P) — n_traj trajectories without replacement, redrawn
    until P ≤ ``pool_share``·(their frames) (the conditioning of :func:`cluster_prediction`),
    then P frames without replacement from the pool — and at every i.i.d. size P (P
    draws with replacement from the ``n_frames`` bank frames; ``pool_share`` defaults to
    :data:`POOL_SHARE`). One seeded stream."""
    pool_share = POOL_SHARE if pool_share is None else float(pool_share)
    rng = np.random.default_rng(seed)
    ro, iid = [], []
    for nt, P in points:
        err, tries = [], 0
        while len(err) < reps:
            tries += 1
            if tries > 100 * reps:
                raise ValueError(f"points: P = {P} rarely fits {nt} trajectories")
            ts = rng.choice(len(by_traj), size=int(nt), replace=False)
            pool = np.concatenate([by_traj[t] for t in ts])
            if P > pool_share * pool.size:
                continue
            err.append(err_fn(rng.choice(pool, size=int(P), replace=False)))
        ro.append(dict(n_traj=int(nt), P=int(P), mse=err))
    for P in sizes_iid:
        iid.append(dict(P=int(P), mse=[err_fn(rng.integers(0, n_frames, size=int(P))) for _ in range(reps)]))
    return ro, iid


#: trajectory sets T drawn per rollout design row by :func:`cluster_prediction`
N_DESIGN_DRAWS = 20000
#: the experiment's rule: a replicate needs P ≤ POOL_SHARE · (frames of its trajectories)
POOL_SHARE = 0.9


def trajectory_stats(XX, tid, G) -> dict:
    r"""Per-trajectory sufficient statistics of the centred summands Y_f = X_f − G
    (X_f = J_fJ_fᵀ, G their bank mean, so Σ_f Y_f = 0): L_t = #frames, Z_t = Σ_{f∈t} Y_f
    (flattened), Q_t = Σ_{f∈t} ‖Y_f‖²_F. ``tid[f]`` = trajectory of frame f."""
    XX, tid = np.asarray(XX, float), np.asarray(tid)
    if XX.ndim != 3 or len(XX) != len(tid):
        raise ValueError("XX must be (n, m, m) and tid (n,)")
    from scipy.sparse import csr_matrix
    Y = (XX - np.asarray(G, float)).reshape(len(XX), -1)
    n = int(tid.max()) + 1
    ind = csr_matrix((np.ones(len(tid)), (tid, np.arange(len(tid)))), shape=(n, len(tid)))
    return dict(L=np.bincount(tid, minlength=n).astype(float), Z=np.asarray(ind @ Y),
                Q=np.bincount(tid, weights=np.einsum("ij,ij->i", Y, Y), minlength=n))


def cluster_prediction(stats, sigma2, points, *, seed: int, n_draws: int = N_DESIGN_DRAWS,
                       pool_share: float = POOL_SHARE) -> dict:
    r"""Design effect of the rollout design predicted from the bank (cluster sampling).

    The design (:func:`second_moment_experiment`): T = n_traj trajectories drawn without
    replacement from the N of the bank, pool = their n_T = Σ_{t∈T} L_t frames, then P
    frames drawn without replacement from the pool; Ĝ − G = P⁻¹ Σ_i Y_{s_i}. Given T,
    (s_i, s_j), i ≠ j, is a uniform ordered pair of distinct pool frames, so the proof's
    identity E‖Ĝ−G‖² = P⁻² Σ_ij E⟨Y_{s_i}, Y_{s_j}⟩ is exactly

        DE := P·E‖Ĝ−G‖²_F / σ² = d + (P − 1)·[π_w ρ̄_w + (1 − π_w) ρ_b],   σ² = E_ρ‖X − G‖²_F,

    d = E_T[Q_T/n_T]/σ² (≈ 1), π_w = E_T[Σ_{t∈T} L_t(L_t−1) / n_T(n_T−1)] the chance that
    two sampled frames share a trajectory, ρ̄_w = E_T[Σ_{t∈T} W_t / n_T(n_T−1)]/(σ²π_w)
    (W_t = ‖Z_t‖² − Q_t = Σ_{f≠g∈t} ⟨Y_f, Y_g⟩) the mean within-trajectory correlation
    of those pairs, ρ_b the same over cross-trajectory pairs (< 0: Σ_t Z_t = 0, the
    finite-bank correction of drawing trajectories without replacement). With
    m* := 1 + (P − 1)π_w ≈ P/n_traj this is Kish's 1 + (m* − 1)ρ̄_w plus the cross term.
    The expectations over T are Monte-Carlo means over ``n_draws`` seeded draws of T,
    conditioned (as the experiment's replicates are) on P ≤ ``pool_share``·n_T; within a
    pool everything is exact. Returns the bank-level ρ̄_w / ρ_b (all same- / cross-
    trajectory pairs of the bank equally weighted) and, per design point, the
    prediction with its Monte-Carlo standard error and the decomposition.
    """
    L, Z, Q = (np.asarray(stats[k], float) for k in ("L", "Z", "Q"))
    if not sigma2 > 0:
        raise ValueError("sigma2 must be > 0")
    N = len(L)
    K = Z @ Z.T
    W = np.diag(K) - Q
    nf = L.sum()
    out = {"sigma2": float(sigma2), "n_draws": int(n_draws), "seed": int(seed), "pool_share": float(pool_share),
           "rho_w_bank": float(W.sum() / (sigma2 * np.sum(L * (L - 1)))),
           "rho_b_bank": float(-np.diag(K).sum() / (sigma2 * (nf ** 2 - np.sum(L ** 2)))),
           "frames_per_trajectory_mean": float(L.mean()), "points": []}
    rng = np.random.default_rng(seed)
    draws = {}
    for nt in sorted({int(nt) for nt, _ in points}):
        if not 1 <= nt <= N:
            raise ValueError(f"points: n_traj = {nt} outside 1..{N}")
        cols = {k: [] for k in ("n", "Q", "ZZ", "W", "LL")}
        for c0 in range(0, n_draws, 500):
            c = min(500, n_draws - c0)
            idx = np.argsort(rng.random((c, N)), axis=1)[:, :nt]
            cols["n"].append(L[idx].sum(1))
            cols["Q"].append(Q[idx].sum(1))
            cols["ZZ"].append(K[idx[:, :, None], idx[:, None, :]].sum((1, 2)))
            cols["W"].append(W[idx].sum(1))
            cols["LL"].append((L * (L - 1))[idx].sum(1))
        draws[nt] = {k: np.concatenate(v) for k, v in cols.items()}
    for nt, P in points:
        dr = draws[int(nt)]
        ok = P <= pool_share * dr["n"]
        if not ok.any():
            raise ValueError(f"points: P = {P} never fits {nt} trajectories")
        n, Qt, ZZ, Wt, LL = (dr[k][ok] for k in ("n", "Q", "ZZ", "W", "LL"))
        den = n * (n - 1)
        d_T, pair_T = Qt / (n * sigma2), (ZZ - Qt) / (den * sigma2)
        f = d_T + (P - 1) * pair_T
        pi_w = float(np.mean(LL / den))
        rho_w = float(np.mean(Wt / den) / (sigma2 * pi_w))
        rho_b = (float(np.mean((ZZ - Qt - Wt) / den) / (sigma2 * (1 - pi_w)))
                 if 1 - pi_w > 1e-12 else 0.0)                  # n_traj = 1: no cross pairs
        de = float(f.mean())
        out["points"].append(dict(n_traj=int(nt), P=int(P), DE_pred=de,
                                  DE_pred_se=float(f.std(ddof=1) / math.sqrt(f.size)),
                                  d=float(d_T.mean()), pi_w=pi_w, rho_w=rho_w, rho_b=rho_b,
                                  m_star=float(1 + (P - 1) * pi_w), accepted_share=float(ok.mean())))
    return out


N_SLOPE_BOOT = 2000


def slope_bootstrap(reps, *, seed: int, n_boot: int = N_SLOPE_BOOT) -> dict:
    """Replicate bootstrap of the pooled slope of log MSE on log P_eff over design points
    ``reps`` = [(P, errors (R,), S̄ values (R,)), ...]: each resample redraws the R
    replicates of every point with replacement (MSE and S̄ of one replicate stay paired)."""
    if len(reps) < 2:
        return {"n_boot": 0, "ci95": None, "nan_share": None}
    rng = np.random.default_rng(seed)
    sl = np.empty(n_boot)
    for b in range(n_boot):
        x, y = [], []
        for P, err, sb in reps:
            i = rng.integers(0, err.size, size=err.size)
            x.append(P / float(sb[i].mean()))
            y.append(float(err[i].mean()))
        sl[b] = _slope(x, y)
    ok = np.isfinite(sl)
    lo, hi = (np.quantile(sl[ok], [0.025, 0.975]) if ok.any() else (np.nan, np.nan))
    return {"n_boot": int(n_boot), "seed": int(seed), "ci95": [float(lo), float(hi)],
            "median": float(np.median(sl[ok])) if ok.any() else float("nan"),
            "nan_share": float(1 - ok.mean())}


def _slope(x, y):
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(x, y, 1)[0]) if len(x) >= 2 and np.ptp(x) > 0 else float("nan")


def second_moment_summary(res) -> dict:
    ro = [r for r in res["rows"] if r["design"] == "rollout"]
    iid = [r for r in res["rows"] if r["design"] == "iid"]
    dec = res["decay"]
    far = [c for c, e in zip(dec["raw"], dec["edges"][:-1]) if e >= 2 * dec["d_star_0"]]
    rnn = float(np.median([r["r_NN"] for r in ro])) if ro else float("nan")
    return {
        "d*_0": round(dec["d_star_0"], 4), "d*_1/e": round(dec["d_star_1e"], 4),
        "r_NN (median over rollout samples)": round(rnn, 4),
        "raw cosine beyond 2 d* (mean)": round(float(np.mean(far)), 4) if far else None,
        "slope log MSE ~ log P_eff (rollout)": round(_slope([r["P_eff"] for r in ro], [r["mse"] for r in ro]), 3),
        "slope log MSE ~ log P (rollout)": round(_slope([r["P"] for r in ro], [r["mse"] for r in ro]), 3),
        "slope log MSE ~ log P (iid)": round(_slope([r["P"] for r in iid], [r["mse"] for r in iid]), 3),
        "ρ̄_w within-trajectory (bank pairs)": round(res["cluster"]["rho_w_bank"], 5) if "cluster" in res else None,
        "design effect MSE·P/E‖X‖² (rollout) range": [round(min(r["design_effect"] for r in ro), 3),
                                                      round(max(r["design_effect"] for r in ro), 3)] if ro else None,
        "S̄ (rollout) range": [round(min(r["S_bar"] for r in ro), 3), round(max(r["S_bar"] for r in ro), 3)] if ro else None,
        "design effect (iid) range": [round(min(r["design_effect"] for r in iid), 3),
                                      round(max(r["design_effect"] for r in iid), 3)],
        "S̄ (iid) range": [round(min(r["S_bar"] for r in iid), 3), round(max(r["S_bar"] for r in iid), 3)],
        "bound slack min (bound/MSE)": float(f"{min(r['bound'] / r['mse'] for r in res['rows']):.3g}"),
    }


#: the 1/P_eff rate to ±0.5 in the log–log exponent (our tolerance, fixed before the first
#: run; the paper states the exponent −1 but no tolerance)
SLOPE_RANGE = (-1.5, -0.5)

SECOND_MOMENT_EXPLANATION = (
    "On the {source} rollout design (fixed, seeded) the measured E‖Ĝ−G‖²_F against "
    "P_eff = P/S̄ of eq:peff has log–log slope {slope} (95% replicate-bootstrap interval "
    "[{lo}, {hi}]), entirely outside −1 ± 0.5, while against P it is {slope_p}: the error "
    "does not scale like 1/P_eff. Why: eq:peff sums α(d_η(x_i, x_j)) over all pairs, so S̄ "
    "counts every spatially close pair whether or not the two frames are dependent; on a fixed "
    "support S̄ − 1 ≈ (P − 1)·ā (ā the mean of α over pairs) and P_eff saturates below 1/ā — "
    "eq:sbar says the same, P(r_NN/d*)^d with r_NN ∝ P^(−1/d). The bound eq:t4-second holds, "
    "but it does not vanish as P grows.")


def _saturation(res):
    """Diagnostic (no longer a verdict input; its thresholds were fixed after seeing the
    data, see :func:`second_moment`): on the rollout design with the most trajectories,
    from the smallest to the largest P, does P_eff grow by ≤ 2× while MSE falls by ≥ 4×?"""
    ro = [r for r in res["rows"] if r["design"] == "rollout"]
    if not ro:
        return None
    nt = max(r["n_traj"] for r in ro)
    row = sorted((r for r in ro if r["n_traj"] == nt), key=lambda r: r["P"])
    if len(row) < 2:
        return None
    a, b = row[0], row[-1]
    peff_ratio, mse_ratio = b["P_eff"] / a["P_eff"], a["mse"] / b["mse"]
    pick = lambda r: {k: r[k] for k in ("n_traj", "P", "mse", "S_bar", "P_eff", "design_effect")}
    return dict(a=pick(a), b=pick(b), P_ratio=b["P"] / a["P"], P_eff_ratio=peff_ratio, mse_ratio=mse_ratio,
                confirmed=bool(peff_ratio <= 2.0 and mse_ratio >= 4.0),
                P_eff_ceiling_1_over_abar=float((b["P"] - 1) / (b["S_bar"] - 1)) if b["S_bar"] > 1 else None)


#: the random-field control of T4.second_moment (:func:`field_control`): random Fourier
#: features per realisation, field components, replicates per design point
FIELD_FEATURES = 256
FIELD_COMPONENTS = 32
FIELD_REPS = 8
#: the negative control's trajectory effect: its standard deviation relative to the field's
FIELD_TRAJ_EFFECT = 1.0


def field_control(bank, design: MomentDesign, *, seed: int, ell: float | None = None,
                  traj_effect: float = 0.0, reps: int | None = None, gram_fn=None) -> dict:
    r"""``T4.second_moment``'s rate rule on a summand field whose covariance is known by
    construction (rem:mixcov's model): on the bank's own states (d_η = ‖η̃ ⊙ (s_i − s_j)‖,
    the carrier weights) a Gaussian random field Φ: ℝ^D → ℝ^K (K = :data:`FIELD_COMPONENTS`,
    :data:`FIELD_FEATURES` random Fourier features, redrawn independently for every
    replicate) with Cov(Φ_k(y), Φ_k(y')) = exp(−‖y − y'‖²/2ℓ²) exactly, ℓ = the median
    nearest-neighbour distance r_NN of the check's own rollout samples (``bank["r_NN"]``)
    unless given. Ĝ − G is the mean of Φ over the P sampled frames (G = E Φ = 0), so given
    the frames E‖Ĝ − G‖² = σ²·S̄_true/P: the 1/P_eff rate of thm:t4-second holds exactly.

    Everything after the summands is the check's own code: α measured as the centred cosine
    (:func:`correlation_decay` on one realisation at ``2·design.n_pairs_pts`` bank frames),
    clipped with the check's cut-off (:func:`measured_alpha`), S̄ by :func:`s_bar` with the
    design's anchors, the rollout design of :func:`second_moment_experiment` (n_traj
    trajectories, P frames, a point dropped when a draw does not fit), the pooled slope of
    log MSE on log P_eff, its replicate bootstrap (:func:`slope_bootstrap`) and
    :func:`_rate_outcome`. ``reps`` defaults to min(design.reps, :data:`FIELD_REPS`).

    ``traj_effect`` τ > 0 adds τ·u_t, u_t ~ N(0, I_K) shared by all frames of trajectory t
    (redrawn per replicate): a dependence S̄'s spatial α does not count (the bank has
    hundreds of trajectories, so the measured cosine hardly sees it), MSE gains
    τ²·K·Σ_t(n_t/P)² and stops falling like 1/P_eff — the negative control.

    ``gram_fn`` is the check's own estimator override (default: the mean), applied to the
    sampled field values as (P, K, 1) summands, so a broken estimator breaks the control
    too."""
    S, tid, w = (np.asarray(bank[k]) for k in ("states", "tid", "weights"))
    ell = float(bank["r_NN"] if ell is None else ell)
    if not ell > 0:
        raise ValueError(f"ell must be > 0, got {ell}")
    reps = int(min(design.reps, FIELD_REPS) if reps is None else reps)
    rng = np.random.default_rng(seed)
    Y = S * w
    n, D = Y.shape
    F, K = FIELD_FEATURES, FIELD_COMPONENTS
    n_t = int(tid.max()) + 1
    by_traj = [np.flatnonzero(tid == t) for t in range(n_t)]

    def draw():
        return rng.normal(size=(F, D)) / ell, rng.uniform(0, 2 * np.pi, F), rng.normal(size=(F, K))

    def values(Ys, tids, f, u):          # Φ at the rows of Ys (+ trajectory effect)
        om, b, A = f
        v = math.sqrt(2.0 / F) * np.cos(Ys @ om.T + b) @ A
        return v + traj_effect * u[tids] if traj_effect else v

    sub = rng.choice(n, size=min(n, 2 * design.n_pairs_pts), replace=False)
    f0, u0 = draw(), rng.normal(size=(n_t, K))
    dec = correlation_decay(values(Y[sub], tid[sub], f0, u0), S[sub], w, design.n_bins, rng, design.n_pairs_pts)
    a_meas, dmax = measured_alpha(dec)
    sigma2 = K * (1.0 + traj_effect ** 2)
    rows, reps_ro = [], []
    for nt in design.n_trajs:
        for P in design.sizes:
            err, sb = [], []
            for _ in range(reps):
                ts = rng.choice(n_t, size=nt, replace=False)
                pool = np.concatenate([by_traj[t] for t in ts])
                if P > POOL_SHARE * pool.size:
                    break
                sel = rng.choice(pool, size=P, replace=False)
                v = values(Y[sel], tid[sel], draw(), rng.normal(size=(n_t, K)))
                err.append(float(np.sum((v.mean(0) if gram_fn is None else gram_fn(v[:, :, None])) ** 2)))
                sb.append(s_bar(Y[sel], dec["edges"], a_meas, dmax, n_anchor=design.n_anchor, rng=rng))
            if len(err) < reps:
                continue
            e, b_ = np.asarray(err), np.asarray(sb)
            reps_ro.append((P, e, b_))
            rows.append(dict(n_traj=int(nt), P=int(P), mse=float(e.mean()), S_bar=float(b_.mean()),
                             P_eff=float(P / b_.mean()), DE=float(e.mean() * P / sigma2)))
    slope = _slope([r["P_eff"] for r in rows], [r["mse"] for r in rows])
    slope_p = _slope([r["P"] for r in rows], [r["mse"] for r in rows])
    boot = slope_bootstrap(reps_ro, seed=seed + 1)
    outcome = _rate_outcome(slope, boot["ci95"]) if np.isfinite(slope) and slope_p < 0 else "inconclusive"
    return {"ell": round(ell, 5), "traj_effect": float(traj_effect), "replicates": reps,
            "d*_0": round(dec["d_star_0"], 4), "d_max": round(dmax, 4),
            "slope log MSE ~ log P_eff": round(slope, 3),
            "slope 95% interval": [round(x, 3) for x in boot["ci95"]] if boot.get("ci95") else None,
            "slope log MSE ~ log P": round(slope_p, 3), "outcome": outcome,
            "rows": [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]}


def second_moment_control(res, passed: bool, gram_fn=None):
    """(control, field_control result) of ``T4.second_moment`` (:func:`field_control` on
    the run's bank).
    Not passed (REFUTED/FAIL): positive control, the field without trajectory effect,
    where MSE = σ²S̄/P by construction — discriminates iff the same rule says "pass" there.
    Passed: negative control, the field plus a trajectory effect S̄ does not count —
    discriminates iff the rule does not say "pass"."""
    bank = res["_bank"]
    if passed:
        fc = field_control(bank, bank["design"], seed=bank["seed"] + 43, traj_effect=FIELD_TRAJ_EFFECT,
                           gram_fn=gram_fn)
        return {"what": ("negative control: the same rate rule (measured centred-cosine α, S̄ of eq:peff, "
                         "pooled slope on log P_eff, replicate bootstrap, −1 ± 0.5) on a Gaussian random field "
                         f"over the bank's own states (ℓ = r_NN = {fc['ell']}) plus a per-trajectory effect "
                         f"(sd {FIELD_TRAJ_EFFECT}× the field's) that S̄ does not count: MSE does not scale like "
                         "1/P_eff there, so the rule must not say pass"),
                "result": {k: fc[k] for k in ("outcome", "slope log MSE ~ log P_eff", "slope 95% interval",
                                              "slope log MSE ~ log P")},
                "discriminates": bool(fc["outcome"] != "pass")}, fc
    fc = field_control(bank, bank["design"], seed=bank["seed"] + 41, gram_fn=gram_fn)
    return {"what": ("positive control: the same rate rule (measured centred-cosine α, S̄ of eq:peff, pooled "
                     "slope on log P_eff, replicate bootstrap, −1 ± 0.5) on a Gaussian random field over the "
                     f"bank's own states and rollout design (covariance exp(−d²/2ℓ²), ℓ = r_NN = {fc['ell']}, "
                     "redrawn per replicate: rem:mixcov's model), where E‖Ĝ−G‖² = σ²S̄/P holds by "
                     "construction — the rule must say pass there, so the refutation is not an artefact "
                     "of the α/S̄/slope machinery"),
            "result": {k: fc[k] for k in ("outcome", "slope log MSE ~ log P_eff", "slope 95% interval",
                                          "slope log MSE ~ log P")},
            "discriminates": bool(fc["outcome"] == "pass")}, fc


def moment_seed(ctx, source: str = CARRIER_SOURCE) -> int:
    """Seed of the second-moment bank of ``source`` (independent of the carriers'
    trajectories; for "pointmaze" a D⁺ data seed next to the carriers' one, generated once
    by MuJoCo)."""
    return int(ctx.seed) + 1 if source == "pointmaze" else live_traj_seed(ctx) + 1000


_MOMENT_MEMO: dict = {}
#: keys of the experiment kept out of the evidence: arrays (the bank) and the corrected
#: claim's 512-replicate lists (summarised per point in its design_effect_check rows)
_NOT_IN_DETAILS = ("_bank", "replicates_de", "replicates_de_iid")


def _moment_run(ctx, gram_fn, design, base_fn=None, stats_fn=None):
    design = design or (QUICK_MOMENT if ctx.quick else FULL_MOMENT)
    key = (ctx.seed, ctx.mode, str(ctx.cache_dir), design, base_fn)
    faithful = gram_fn is None and stats_fn is None
    if faithful and key in _MOMENT_MEMO:              # the literal and corrected claims share one run
        return _MOMENT_MEMO[key]
    spec, c, emb = (base_fn or _base_trained)(ctx)
    res = second_moment_experiment(ctx, emb.model, c.weights, design,
                                   traj_seed=moment_seed(ctx, spec.source),
                                   source=spec.source, gram_fn=gram_fn, stats_fn=stats_fn,
                                   de_reps=DE_REPS, keep_bank=True)
    res["_bank"]["design"] = design
    res["_bank"]["seed"] = moment_seed(ctx, spec.source)
    summ = second_moment_summary(res)
    tried = (f"{sum(1 for r in res['rows'] if r['design'] == 'rollout')} rollout + "
             f"{sum(1 for r in res['rows'] if r['design'] == 'iid')} iid design points × {design.reps} "
             f"replicates; population {res['population_states']} states")
    details = {"summary": summ, "design": asdict(design), "carrier": asdict(spec),
               "experiment": {k: v for k, v in res.items() if k not in _NOT_IN_DETAILS},
               "paper": "d* ≈ 1.65 (d_η units), r_NN ≈ 0.37, P_eff ~ 1e2–1e3 on AntMaze (25k points): "
                        "a different state space; compare the structure (short-range centred "
                        "correlation, long-range raw baseline), not the numbers"}
    out = (res, summ, tried, details)
    if faithful:
        _MOMENT_MEMO.clear()
        _MOMENT_MEMO[key] = out
    return out


@claim("T4.second_moment", kind="E", paper="thm:t4-second (eq:t4-second), asm:mix (eq:peff, eq:sbar), rem:t4-empirical",
       statement="E‖Ĝ−G‖²_F ≤ 16 m³M⁴/P_eff and scales like 1/P_eff (covariance-decay length d* measured as in rem:t4-empirical)",
       code=("topogates.embedding.jacobians", "topogates.spectral.gram_matrix"),
       depends=("T4.lem.jac_bound",),
       node="thm:t4-second", proof_uses=("lem:jac-bound",))
def second_moment(ctx, *, gram_fn=None, design=None, base_fn=None):
    r"""Verdict rule (what the paper's text states, and where our constants come from).

    1. **Bound** (eq:t4-second, the theorem's literal inequality): 16 m³M⁴ S̄/P ≥ the
       measured MSE at every design point (M from the checkpoint norms, S̄ of eq:peff with
       α the measured centred correlation, clipped to [0, 1]) — else FAIL. Fixed before
       any run. Precondition, not from the paper but from the law of large numbers: Ĝ is
       a sample mean, so its error must fall with P (pooled rollout slope on P < 0), else
       FAIL (our bug, e.g. a Ĝ that sums instead of averaging; added with the
       must-FAIL test, independent of any verdict on real data).
    2. **Rate** (thm:t4-second: "dependence enters the convergence rate through the
       covariance mass S̄", i.e. MSE ∝ 1/P_eff; thm:t4 (b) uses it as ε_P ∝ P_eff^(−1/2);
       CLAIMS.md: "scales like 1/P_eff"): PASS iff the pooled log–log slope of MSE against
       P_eff on the rollout design lies in :data:`SLOPE_RANGE` = −1 ± 0.5. The exponent −1
       is the paper's; the ±0.5 is ours, fixed before the first run (the paper gives no
       tolerance).
    3. **Refutation** (pre-registered form): REFUTED iff the bound holds and the slope's
       95% replicate-bootstrap interval (``slope_bootstrap`` of
       :func:`second_moment_experiment`) lies entirely outside SLOPE_RANGE — the rate
       differs from 1/P_eff beyond the design's own sampling noise. It uses only the
       statement's exponent, the tolerance of rule 2 and the conventional 95% level;
       otherwise (slope outside the range but the interval overlapping it) FAIL:
       inconclusive, not a refutation. In ``--quick`` (16 replicates, P ≤ 1600: less
       power) an inconclusive live design defers to the frozen full design of registry
       ``jacobian_spectrum``: its interval is recomputed from the stored replicates
       (and must equal the stored one) and judged by the same rule; the evidence says
       which design decided.

    History, stated because it matters: the first version's REFUTED rule was a
    "saturation certificate" (from the smallest to the largest P of the design row with
    most trajectories, P_eff grows ≤ 2× while MSE falls ≥ 4×). Its form and its 2×/4×
    thresholds were **fixed after seeing the data** (the first run, on the synthetic
    two-room carriers, had shown P_eff saturating); it is still computed and reported
    (``details["saturation"]``) but no longer decides anything. The paper's text also
    predicts P_eff "of the same order as the cross-trajectory independence benchmark"
    (rem:t4-empirical (b)) — reported next to the number of trajectories per design row,
    not judged (no tolerance is stated for "same order"). The i.i.d. design is a
    diagnostic of what eq:peff's spatial α measures.

    Control (``Evidence.control``, :func:`second_moment_control`). Not passed (REFUTED,
    FAIL): positive control — rules 2–3 on a Gaussian random field over the bank's own
    states and rollout design (:func:`field_control`, rem:mixcov's model, correlation
    length = the run's median r_NN), where E‖Ĝ−G‖² = σ²S̄/P holds by construction and S̄
    grows with P; discriminates iff the rule says pass there. Passed: negative control —
    the same field plus a per-trajectory effect S̄ does not count; discriminates iff the
    rule does not say pass. (On the PointMaze quick design that negative control is *not*
    rejected — slope −0.75 —, so a PASS here would read cannot_discriminate: the pooled
    slope within ±0.5 is a weak test of "scales like 1/P_eff".)
    """
    ctx.require("torch")
    res, summ, tried, details = _moment_run(ctx, gram_fn, design, base_fn)
    details = dict(details)              # the memoised run is shared with the corrected claim
    bound_ok = all(r["mse"] <= r["bound"] for r in res["rows"])
    slope = summ["slope log MSE ~ log P_eff (rollout)"]
    boot = res.get("slope_bootstrap") or {}
    ci = boot.get("ci95")
    outcome = _rate_outcome(slope, ci)
    decided_by, slope_p = "live design", summ["slope log MSE ~ log P (rollout)"]
    if (outcome == "inconclusive" and bound_ok and ctx.quick
            and gram_fn is None and design is None and base_fn is None):
        frozen = _frozen_moment(ctx)
        details["frozen_full_design"] = frozen
        slope, ci, outcome = frozen["slope"], frozen["ci95"], _rate_outcome(frozen["slope"], frozen["ci95"])
        bound_ok, slope_p = frozen["bound holds"], frozen["slope on P"]
        decided_by = "frozen full design (registry jacobian_spectrum; live quick design inconclusive)"
    sat = _saturation(res)
    details["saturation"] = sat
    details["rule"] = ("bound at every design point (else FAIL); PASS iff slope in SLOPE_RANGE; REFUTED iff "
                       "the slope's 95% replicate-bootstrap interval lies outside SLOPE_RANGE; else INCONCLUSIVE (not significant)")
    measured = {**{k: summ[k] for k in ("d*_0", "r_NN (median over rollout samples)",
                                        "slope log MSE ~ log P_eff (rollout)",
                                        "slope log MSE ~ log P (rollout)", "bound slack min (bound/MSE)")},
                "slope 95% interval": [round(x, 3) for x in boot["ci95"]] if boot.get("ci95") else None,
                "bound holds": bound_ok, "decided by": decided_by}
    if decided_by != "live design":
        measured["frozen: slope, 95% interval"] = [round(slope, 3), [round(x, 3) for x in ci]]
    if sat is not None:
        measured["P_eff ceiling 1/ā"] = round(sat["P_eff_ceiling_1_over_abar"] or float("nan"), 3)
        measured["P_eff range (rows with most trajectories)"] = [round(sat["a"]["P_eff"], 2),
                                                                 round(sat["b"]["P_eff"], 2)]
    control, fc = second_moment_control(
        res, passed=bool(bound_ok and summ["slope log MSE ~ log P (rollout)"] < 0 and outcome == "pass"),
        gram_fn=gram_fn)
    details["control_field"] = fc
    if not bound_ok:
        bad = next((r for r in res["rows"] if r["mse"] > r["bound"]), "frozen design")
        return Evidence(passed=False, measured=measured, tried=tried, counterexample=bad, details=details,
                        control=control,
                        explanation="eq:t4-second's bound failed at a design point (suspect our M or S̄)")
    if not summ["slope log MSE ~ log P (rollout)"] < 0:
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=control,
                        counterexample={"slope on P": summ["slope log MSE ~ log P (rollout)"]},
                        explanation="the error of Ĝ does not fall as P grows: not a consistent sample mean (our bug)")
    if outcome == "pass":
        return Evidence(passed=True, measured=measured, tried=tried, details=details, control=control)
    cex = {"slope": slope, "ci95": ci, "range": list(SLOPE_RANGE), "decided by": decided_by,
           "bootstrap": boot if decided_by == "live design" else details["frozen_full_design"]["bootstrap"],
           "slope on P (live)": summ["slope log MSE ~ log P (rollout)"], "saturation (diagnostic)": sat,
           "carrier": details["carrier"], "design": details["design"]}
    if outcome == "refuted":
        return Evidence(passed=False, refuted=True, measured=measured, tried=tried, counterexample=cex,
                        explanation=SECOND_MOMENT_EXPLANATION.format(
                            source=details["carrier"]["source"], slope=round(slope, 3), lo=round(ci[0], 3),
                            hi=round(ci[1], 3), slope_p=slope_p),
                        details=details, control=control)
    return Evidence(passed=False, measured=measured, tried=tried, counterexample=cex, details=details,
                    control=control,
                    inconclusive={"category": "not_significant", "reason": (
                        f"the slope on P_eff ({slope:.3f}) is outside −1 ± 0.5 but its 95% interval "
                        f"[{ci[0]:.3f}, {ci[1]:.3f}] overlaps the range: neither a pass nor a significant "
                        f"violation on this design")},
                    explanation="the slope on P_eff is outside −1 ± 0.5 but its 95% interval overlaps the "
                                "range: inconclusive on this design, not a refutation")


def _rate_outcome(slope, ci) -> str:
    """Rules 2–3 of :func:`second_moment`: 'pass' | 'refuted' | 'inconclusive'."""
    if SLOPE_RANGE[0] <= slope <= SLOPE_RANGE[1]:
        return "pass"
    if ci is not None and np.all(np.isfinite(ci)) and (ci[1] < SLOPE_RANGE[0] or ci[0] > SLOPE_RANGE[1]):
        return "refuted"
    return "inconclusive"


def _frozen_moment(ctx) -> dict:
    """The frozen full second-moment design, re-checked: the slope and its bootstrap
    interval recomputed from the stored replicates must equal the stored ones."""
    from theorems.store import RegistryError
    doc = read_registry("jacobian_spectrum", registry_dir=ctx.registry_dir)
    fm = doc.values["second_moment"]
    reps = [(r["P"], np.asarray(r["mse"], float), np.asarray(r["S_bar"], float)) for r in fm["replicates"]]
    boot = slope_bootstrap(reps, seed=int(fm["slope_bootstrap"]["seed"]), n_boot=int(fm["slope_bootstrap"]["n_boot"]))
    slope = _slope([P / e_sb.mean() for P, _, e_sb in reps], [e.mean() for _, e, _ in reps])
    stored = fm["slope_bootstrap"]["ci95"]
    if not (np.allclose(boot["ci95"], stored, rtol=1e-9, atol=0)
            and abs(round(slope, 3) - fm["summary"]["slope log MSE ~ log P_eff (rollout)"]) <= 1e-9):
        raise RegistryError(doc.path, "$.values.second_moment", "stored slope / interval != recomputation "
                                                                  "from the stored replicates")
    return {"slope": slope, "ci95": boot["ci95"], "bootstrap": boot, "carrier": fm["carrier"],
            "bound holds": bool(all(r["mse"] <= r["bound"] for r in fm["rows"])),
            "population_states": fm["population_states"],
            "slope on P": fm["summary"]["slope log MSE ~ log P (rollout)"]}


#: the corrected claim's family-wise error rate: Bonferroni over its design points
DE_FAMILY_ALPHA = 0.05
#: replicate-bootstrap resamples for the Monte-Carlo error of each measured MSE
DE_N_BOOT = 2000
DE_BOOT_SEED = 43


def log_mean_se(errors, *, seed, n_boot: int = DE_N_BOOT) -> float:
    """Replicate-bootstrap standard deviation of log(mean of ``errors``): the Monte-Carlo
    error of one design point's log MSE (replicates resampled with replacement)."""
    e = np.asarray(errors, float)
    if e.ndim != 1 or e.size < 2 or not np.all(e >= 0):
        raise ValueError("errors must be ≥ 2 non-negative replicate errors")
    rng = np.random.default_rng(seed)
    m = e[rng.integers(0, e.size, size=(n_boot, e.size))].mean(1)
    return float(np.std(np.log(np.maximum(m, 1e-300)), ddof=1))


#: replicates per design point of the corrected claim's measured side (:func:`de_replicates`;
#: fixed, with the rest of the rule, before it was run on the PointMaze data — see
#: :func:`second_moment_corrected`, "History")
DE_REPS = 512


def cluster_predict(q, P):
    """The corrected claim's prediction: DE_pred of :func:`cluster_prediction` (with its
    relative Monte-Carlo error) at a rollout point ``q``; 1 exactly on the i.i.d. design."""
    return (q["DE_pred"], q["DE_pred_se"] / q["DE_pred"]) if q else (1.0, 0.0)


def halved_pair_term(q, P):
    """A deliberately wrong prediction (the control): the proof's double sum Σ_{i≠j} read
    as a sum over unordered pairs i < j, so the correlation term (P − 1)[π_w ρ̄_w + (1 −
    π_w)ρ_b] is halved: DE = d + (DE_pred − d)/2 (i.i.d.: still 1, there is no pair term)."""
    return (q["d"] + 0.5 * (q["DE_pred"] - q["d"]), q["DE_pred_se"] / q["DE_pred"]) if q else (1.0, 0.0)


def doubled_pair_term(q, P):
    """The opposite slip (each pair counted twice): DE = d + 2(DE_pred − d). Reported."""
    return (q["d"] + 2.0 * (q["DE_pred"] - q["d"]), q["DE_pred_se"] / q["DE_pred"]) if q else (1.0, 0.0)


def independent_frames(q, P):
    """DE = 1 everywhere (frames treated as independent: the naive 1/P rate). Reported."""
    return (1.0, 0.0)


def design_effect_measured(res, *, n_boot: int = DE_N_BOOT, boot_seed: int = DE_BOOT_SEED) -> list:
    """The measured side of :func:`design_effect_check`, computed once: per design point
    (design, n_traj, P, DE_measured = P·mean(errors)/σ², se of log MSE, R) from the
    dedicated replicates ``res["replicates_de"]`` / ``res["replicates_de_iid"]``
    (:func:`de_replicates`)."""
    s2 = res["E_X2"]
    pts = [("rollout", r["n_traj"], r["P"], r["mse"]) for r in res["replicates_de"]]
    pts += [("iid", None, r["P"], r["mse"]) for r in res["replicates_de_iid"]]
    return [(dsg, nt, P, float(np.mean(errs)) * P / s2, log_mean_se(errs, seed=boot_seed + k, n_boot=n_boot),
             len(errs)) for k, (dsg, nt, P, errs) in enumerate(pts)]


def design_effect_check(res, *, alpha: float = DE_FAMILY_ALPHA, n_boot: int = DE_N_BOOT,
                        boot_seed: int = DE_BOOT_SEED, predict=cluster_predict, measured=None) -> list:
    r"""Measured vs predicted design effect at every design point of ``res``.

    Measured: DE_meas = P·mean(errors)/σ² over the R = :data:`DE_REPS` dedicated
    replicates of the point (``measured``, default :func:`design_effect_measured`).
    Predicted (``predict(q, P)`` → (DE, relative se)): by default :func:`cluster_predict`
    — rollout points DE_pred of ``res["cluster"]`` (:func:`cluster_prediction`), i.i.d.
    points (P draws with replacement from the bank) DE_pred = 1 exactly; the control
    passes a wrong one (:func:`halved_pair_term`) through the same comparison.
    Tolerance on |log(DE_meas/DE_pred)|: z·√(se_meas² + se_pred²), se_meas the
    replicate-bootstrap sd of log MSE (:func:`log_mean_se`), se_pred the relative
    Monte-Carlo error of DE_pred, z = the 1 − α/(2K) quantile of Student's t with R − 1
    degrees of freedom (K points: Bonferroni, family-wise level α). Every number of the
    tolerance comes from the replicates and the prediction's own draws; nothing is a
    chosen factor. Student's t (≈ normal at R = 512) because the replicate errors are
    right-skewed (heavy-tailed ‖X − G‖²): on the synthetic two-room bank the
    normal-quantile interval missed the exact DE 2–5× more often than nominal at R =
    16–32, the t-quantile one 1–2.4× (nominal 1% per point)."""
    from scipy.stats import t as student_t
    measured = design_effect_measured(res, n_boot=n_boot, boot_seed=boot_seed) if measured is None else measured
    pred = {(q["n_traj"], q["P"]): q for q in res["cluster"]["points"]}
    out = []
    for dsg, nt, P, de_m, se_m, R in measured:
        q = pred.get((nt, P)) if dsg == "rollout" else None
        if dsg == "rollout" and q is None:
            raise ValueError(f"no cluster prediction for the rollout point n_traj = {nt}, P = {P}")
        de_p, se_p = predict(q, P)
        z = float(student_t.ppf(1 - alpha / (2 * len(measured)), df=R - 1))
        tol = z * math.hypot(se_m, se_p)
        lr = math.log(de_m / de_p) if de_m > 0 and de_p > 0 else -math.inf
        row = dict(design=dsg, n_traj=nt, P=P, frames_per_trajectory=round(P / nt, 1) if nt else None,
                   replicates=int(R), DE_measured=round(de_m, 4), DE_predicted=round(de_p, 4),
                   log_ratio=round(lr, 4), tolerance=round(tol, 4), se_log_mse=round(se_m, 4),
                   se_log_pred=round(se_p, 5), z=round(z, 3), within=bool(abs(lr) <= tol))
        if q:
            row.update(rho_w=round(q["rho_w"], 5), rho_b=round(q["rho_b"], 5), pi_w=round(q["pi_w"], 5),
                       m_star=round(q["m_star"], 2), d=round(q["d"], 4),
                       kish_1_plus_m_minus_1_rho=round(1 + (P / nt - 1) * res["cluster"]["rho_w_bank"], 4))
        out.append(row)
    return out


def cluster_bank_control(res, *, seed: int, reps: int = DE_REPS, n_comp: int = 16,
                         n_boot: int = DE_N_BOOT, predict=cluster_predict, gram_fn=None, stats_fn=None) -> dict:
    r"""The corrected claim's positive control: its whole chain (:func:`trajectory_stats`,
    :func:`cluster_prediction`, :func:`de_replicates`, :func:`design_effect_check`) on a
    synthetic bank where the two-stage design's DE is known in form by construction: the
    bank's own trajectory lengths, summands Y_f = √ρ·Z_t + √(1 − ρ)·ε_f (Z_t, ε_f ~
    N(0, I_K) independent, K = ``n_comp``), ρ = the bank's measured ρ̄_w, so DE ≈ 1 +
    (m − 1)ρ at the run's own design points. Light-tailed: if this passes and the real
    bank does not, the failure is not in the prediction or the comparison code.
    ``gram_fn`` / ``stats_fn``: the check's own overrides (defaults: the mean,
    :func:`trajectory_stats`), so a broken estimator breaks the control too; ``predict``
    is for the tests (a wrong prediction must make it fail)."""
    bank = res["_bank"]
    tid = np.asarray(bank["tid"])
    rho = float(np.clip(res["cluster"]["rho_w_bank"], 0.0, 0.99))
    rng = np.random.default_rng(seed)
    n_t = int(tid.max()) + 1
    Y = math.sqrt(rho) * rng.normal(size=(n_t, n_comp))[tid] + math.sqrt(1 - rho) * rng.normal(size=(len(tid), n_comp))
    XX = Y[:, :, None]
    G = XX.mean(0)
    s2 = float(np.mean(np.sum((XX - G) ** 2, axis=(1, 2))))
    pts = [(q["n_traj"], q["P"]) for q in res["cluster"]["points"]]
    cl = cluster_prediction((stats_fn or trajectory_stats)(XX, tid, G), s2, pts, seed=seed + 1)
    Yf = (XX - G).reshape(len(tid), -1)
    by_traj = [np.flatnonzero(tid == t) for t in range(n_t)]
    err_fn = ((lambda sel: float(np.sum(Yf[sel].mean(0) ** 2))) if gram_fn is None
              else (lambda sel: float(np.sum((gram_fn(XX[sel]) - G) ** 2))))
    ro, iid = de_replicates(err_fn, by_traj, pts,
                            [r["P"] for r in res["replicates_de_iid"]], n_frames=len(tid), reps=reps, seed=seed + 2)
    rows = design_effect_check({"E_X2": s2, "cluster": cl, "replicates_de": ro, "replicates_de_iid": iid},
                               n_boot=n_boot, predict=predict)
    return {"rho": round(rho, 5), "points within tolerance": f"{sum(r['within'] for r in rows)}/{len(rows)}",
            "passes": bool(all(r["within"] for r in rows)),
            "rows": [[r["n_traj"], r["P"], r["DE_measured"], r["DE_predicted"], r["tolerance"]] for r in rows]}


def corrected_control(res, rows, meas, ok: bool, *, gram_fn=None, stats_fn=None):
    """(control, details) of ``T4.second_moment.corrected``. Passed: negative control —
    the same comparison (same replicates, same tolerances) against the deliberately wrong
    :func:`halved_pair_term` prediction; discriminates iff some point rejects it (the
    doubled pair term and DE = 1 are reported beside it). Not passed: positive control
    :func:`cluster_bank_control`; discriminates iff it passes."""
    if ok:
        alt = {name: design_effect_check(res, predict=fn, measured=meas)
               for name, fn in (("halved pair term", halved_pair_term), ("doubled pair term", doubled_pair_term),
                                ("DE = 1", independent_frames))}
        summary = {name: {"rejected": not all(r["within"] for r in rr),
                          "points outside tolerance": sum(not r["within"] for r in rr),
                          "max |log ratio| / tolerance": round(max(abs(r["log_ratio"]) / max(r["tolerance"], 1e-300)
                                                                   for r in rr), 3)}
                   for name, rr in alt.items()}
        h = alt["halved pair term"]
        worst = max(h, key=lambda r: abs(r["log_ratio"]) / max(r["tolerance"], 1e-300))
        control = {"what": ("negative control: the same comparison (the same 512 replicates per point, the same "
                            "t-quantile × replicate-bootstrap tolerances, Bonferroni over the same points) against a "
                            "deliberately wrong prediction — the proof's Σ_{i≠j} read as a sum over unordered pairs "
                            "i < j, halving the correlation term: DE = d + (DE_pred − d)/2. The predicted design "
                            f"effects here span {min(r['DE_predicted'] for r in rows):.3g}–"
                            f"{max(r['DE_predicted'] for r in rows):.3g}, so a factor-2 slip in the pair term "
                            "must be rejected somewhere"),
                   "result": {**summary["halved pair term"],
                              "worst point": [worst["n_traj"], worst["P"], worst["DE_measured"], worst["DE_predicted"],
                                              worst["tolerance"]]},
                   "discriminates": bool(summary["halved pair term"]["rejected"])}
        return control, {"wrong predictions": summary}
    pc = cluster_bank_control(res, seed=int(res["_bank"]["seed"]) + 47, gram_fn=gram_fn, stats_fn=stats_fn)
    control = {"what": ("positive control: the same chain (per-trajectory statistics, cluster prediction, 512 "
                        "replicates per point, the same tolerances) on a synthetic bank with the bank's own "
                        f"trajectory lengths and Gaussian summands √ρ·Z_t + √(1−ρ)·ε_f, ρ = ρ̄_w = {pc['rho']}: "
                        "the prediction is right there by construction, so the check must pass"),
               "result": {k: pc[k] for k in ("passes", "points within tolerance")},
               "discriminates": pc["passes"]}
    return control, {"positive control": pc}


@claim("T4.second_moment.corrected", kind="E", paper="thm:t4-second (proof), asm:mix, rem:t4-empirical (b)",
       statement="E‖Ĝ−G‖²_F = E‖X−G‖²_F·DE/P with the cluster-sampling design effect DE = d + (P−1)[π_w ρ̄_w + "
                 "(1−π_w)ρ_b] ≈ 1 + (m−1)ρ̄_w (m frames per trajectory, ρ̄_w measured on the bank) at every "
                 "rollout design point, DE = 1 on the i.i.d. design: 1/P only at fixed m",
       code=("topogates.embedding.jacobians", "topogates.spectral.gram_matrix"),
       depends=("T4.second_moment",),
       node="thm:t4-second", proof_uses=("lem:jac-bound",))
def second_moment_corrected(ctx, *, gram_fn=None, design=None, base_fn=None, stats_fn=None):
    r"""Our restatement of the second-moment rate (not the paper's claim; the paper's
    ``T4.second_moment`` stays REFUTED), from the proof's own identity.

    Derivation. Ĝ − G = P⁻¹ Σ_i Y_i with Y_i = X_i − G, X_i = J_iJ_iᵀ, so
    E‖Ĝ−G‖²_F = P⁻² Σ_ij E⟨Y_i, Y_j⟩ (thm:t4-second's proof). The normaliser is the
    centred σ² = E_ρ‖X − G‖²_F (the i = j terms), not E‖X‖². On the rollout design
    (n_traj trajectories without replacement from the bank, P frames without replacement
    from their pool) the i ≠ j pairs fall in one trajectory with probability π_w and then
    have mean correlation ρ̄_w, else ρ_b, so DE = P·MSE/σ² = d + (P−1)[π_w ρ̄_w + (1−π_w)ρ_b]
    exactly (:func:`cluster_prediction`; d ≈ 1, (P−1)π_w ≈ m − 1 with m = P/n_traj frames
    per trajectory, ρ_b < 0 the finite-bank term): Kish/Bartlett's 1 + (m − 1)ρ̄_w. DE is
    therefore not bounded as m grows: MSE ≈ σ²(1/P + ρ̄_w/n_traj) falls like 1/P at fixed
    m, but like 1/n_traj once (m − 1)ρ̄_w ≫ 1. On the i.i.d. design DE = 1 exactly.

    What is measured independently. ρ̄_w, ρ_b, π_w, d come from the bank alone: the
    per-trajectory sums of the faithful Y (``stats_fn``, default :func:`trajectory_stats`)
    and fresh seeded draws of trajectory sets (exact within a pool); nothing is fitted
    to the MSEs and ``gram_fn`` enters only the measured side.

    Verdict rule (this revision fixed before it was run on the PointMaze data): PASS iff at
    every design point (rollout and i.i.d.) |log(DE_measured/DE_predicted)| ≤
    z·√(se_meas² + se_pred²), where DE_measured comes from :data:`DE_REPS` = 512 dedicated
    replicates of ‖Ĝ − G‖²_F at that point (:func:`de_replicates`, their own seeded stream;
    the experiment's 16–32 replicates, which also carry S̄, are not used), se_meas is the
    replicate-bootstrap sd of the point's log MSE (:data:`DE_N_BOOT` resamples), se_pred the
    Monte-Carlo error of the prediction, z the 1 − α/2K quantile of Student's t with R − 1
    degrees of freedom (K points: Bonferroni, α = :data:`DE_FAMILY_ALPHA` = 0.05
    family-wise; see :func:`design_effect_check`). Every part of the tolerance is measured
    Monte-Carlo spread; none is a chosen factor. Else FAIL, with the worst point.

    Control (``Evidence.control``). Passed: the same comparison against a deliberately
    wrong prediction, the correlation term halved (:func:`halved_pair_term`: Σ_{i≠j} read
    as Σ_{i<j}, the factor-2 slip the proof's double sum invites); discriminates iff it is
    rejected at some point. Not passed: the positive control :func:`cluster_bank_control`;
    discriminates iff it passes.

    History, stated because it matters: (1) the first form of this restatement was "DE ≤ 4
    at every design point and slope of log MSE on log P in [−1.5, −0.5]"; the bound 4 was
    a guess made on the synthetic two-room carrier (~70 frames per trajectory). It was
    refuted by the live PointMaze data (trajectories ~261 frames): DE = 7.40 at 24
    trajectories × P = 3200 (133 frames per trajectory). (2) It was replaced by the
    quantitative rule above, but with DE_measured from the experiment's own 32 replicates
    per point; their heavy-tailed errors gave tolerances of 0.47–0.87 in |log ratio|
    (factors 1.6–2.4: DE 3.24 measured against 5.34 predicted passed), too wide to reject a
    factor-2 error in the pair term. A review pointed that out; the measured side was moved
    to 512 dedicated replicates per point (tolerance formula unchanged) and the control
    added, both written, and the coverage of the interval checked on the synthetic
    two-room bank, before this revision was run on the PointMaze data.
    """
    ctx.require("torch")
    res, summ, tried, details = _moment_run(ctx, gram_fn, design, base_fn, stats_fn)
    details = dict(details)              # the memoised run is shared with the literal claim
    meas = design_effect_measured(res)
    rows = design_effect_check(res, measured=meas)
    worst = max(rows, key=lambda r: abs(r["log_ratio"]) / max(r["tolerance"], 1e-300))
    ok = all(r["within"] for r in rows)
    cl = res["cluster"]
    rw = [q["rho_w"] for q in cl["points"]]
    tol = [r["tolerance"] for r in rows]
    measured = {"ρ̄_w (bank, within-trajectory pairs)": round(cl["rho_w_bank"], 5),
                "ρ̄_w (design-weighted) range": [round(min(rw), 5), round(max(rw), 5)] if rw else None,
                "ρ_b (bank, cross-trajectory pairs)": round(cl["rho_b_bank"], 6),
                "DE measured/predicted": [[r["n_traj"], r["P"], r["DE_measured"], r["DE_predicted"]] for r in rows],
                "points within tolerance": f"{sum(r['within'] for r in rows)}/{len(rows)}",
                "tolerance |log ratio| range": [min(tol), max(tol)],
                "replicates per point": DE_REPS,
                "worst |log ratio| / tolerance": [round(abs(worst["log_ratio"]), 4), worst["tolerance"]],
                "slope log MSE ~ log P (rollout)": summ["slope log MSE ~ log P (rollout)"]}
    details["design_effect_check"] = rows
    details["cluster"] = {k: v for k, v in cl.items() if k != "points"}
    details["rule"] = ("PASS iff |log(DE_meas/DE_pred)| ≤ z·√(se_meas² + se_pred²) at every design point, "
                       f"DE_meas from {DE_REPS} dedicated replicates per point, "
                       f"z = t_(R−1) quantile at 1 − {DE_FAMILY_ALPHA}/2K, K = {len(rows)} (Bonferroni)")
    control, cdet = corrected_control(res, rows, meas, ok, gram_fn=gram_fn, stats_fn=stats_fn)
    details["control"] = cdet
    tried = (tried + f"; {DE_REPS} further replicates of ‖Ĝ−G‖² per point for the design effect; "
             f"prediction from {cl['n_draws']} trajectory-set draws per rollout row")
    rev = {"what": (f"DE_measured from {DE_REPS} dedicated replicates per design point instead of the "
                    "experiment's 16–32 (tolerance formula unchanged); the wrong-prediction control added"),
           "reason": ("review: with 32 heavy-tailed replicates the tolerances were 0.47–0.87 in |log ratio| "
                      "(DE 3.24 measured vs 5.34 predicted passed), too wide to reject a factor-2 error in the "
                      "pair term; revised before this rule was run on the PointMaze data")}
    if ok:
        return Evidence(passed=True, measured=measured, tried=tried, details=details, control=control,
                        revised_after_data=rev)
    return Evidence(passed=False, measured=measured, tried=tried, details=details, counterexample=worst,
                    control=control, revised_after_data=rev,
                    explanation=(f"Our corrected statement (not the paper's) fails: at {worst['design']} "
                                 f"n_traj = {worst['n_traj']}, P = {worst['P']} the measured design effect "
                                 f"{worst['DE_measured']} differs from the cluster-sampling prediction "
                                 f"{worst['DE_predicted']} by |log ratio| {abs(worst['log_ratio']):.3f} > "
                                 f"tolerance {worst['tolerance']} (Monte-Carlo error of {DE_REPS} replicates, "
                                 "Bonferroni over the design points)"))


# =========================================================================== registry
@registry_writer("jacobian_spectrum", description="T4: spectra, λ₊ per estimator, m̂_eff, training metadata, second moment")
def write_jacobian_spectrum(ctx):
    from theorems.claims import Context
    fixed = Context(seed=0, mode="regenerate", quiet=ctx.quiet, registry_dir=ctx.registry_dir,
                    cache_dir=ctx.cache_dir)
    carriers, hashes = {}, {}
    sweeps = sweeps_for(REGISTRY_TRAJ_SEED, quick=False)
    for sw in sweeps:
        rows = run_sweep(fixed, sw, timings=False)
        carriers[sw.source] = {"sweep": asdict(sw), "rows": rows, "stability": stability(rows)}
        hashes[sw.source] = arrays_sha256({"states": np.concatenate(trajectories(
            CarrierSpec(sw.source, sw.n_traj, 10**9, sw.traj_seed), fixed))})
    E = _emb()
    base, c, emb = _base_trained(fixed)
    res = second_moment_experiment(fixed, emb.model, c.weights, FULL_MOMENT,
                                   traj_seed=moment_seed(fixed, base.source), source=base.source)
    hashes["second_moment_population"] = res.pop("data_sha256")
    values = {"carriers": carriers,
              "second_moment": {"carrier": asdict(base), "summary": second_moment_summary(res), **res}}
    config = {"embedding": E.EmbeddingConfig().to_json(), "sweeps": [asdict(s) for s in sweeps],
              "moment_design": asdict(FULL_MOMENT), "n_boot": N_BOOT, "carrier_source": CARRIER_SOURCE}
    return RegistryPayload(values=values, config=config, seeds=[REGISTRY_TRAJ_SEED],
                           data_sha256=hashes, tolerances={"**": {"atol": 1e-12, "rtol": 1e-6}})
