"""Every T4 check is shown to FAIL on a deliberately wrong implementation or input
(STYLE.md §8); the faithful checks are run once each (small sizes) for their verdict.

Data: the unit-level tests use the synthetic "two_rooms" source explicitly (no MuJoCo,
no .cache); the PointMaze route is exercised on a tiny D⁺ generated in the test (8
trajectories, ~1 s of MuJoCo) and through --quick's cached-data-only refusal, so every
test runs (none skips) on a clean clone. The frozen-registry tests read the committed
registries/jacobian_spectrum.json.

Budget: tiny nets (16-16, ≤ 400 steps) throughout, one module-scoped checkpoint cache.
Every E claim's control is asserted where the claim is run, and its helper is made to
flip on a small input (test_*_control*, test_corrected_controls_flip_*).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

import theorems  # noqa: E402
import theorems.t4_rank as t4  # noqa: E402
from theorems.claims import Context, Verdict, run_claim  # noqa: E402

CLAIMS = theorems.load_claims()
ROOT = Path(__file__).resolve().parents[1]
TINY = dict(hidden=(16, 16), max_steps=150, eval_every=25, patience=3, lr=1e-2)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("t4cache")


@pytest.fixture
def ctx(cache):
    return Context(seed=0, mode="quick", max_examples=40, registry_dir=ROOT / "registries",
                   cache_dir=cache, quiet=True)


def _run(cid, ctx, **ov):
    return run_claim(CLAIMS[cid], ctx, **ov)


# ---------------------------------------------------------------- broken implementations
def bound_without_first_layer(Ws):
    """Forgets W_1 in the product: too small whenever ‖W_1‖_op > 1."""
    return float(np.prod([np.linalg.norm(W, 2) for W in Ws[1:]])) if len(Ws) > 1 else 0.0


def max_pointwise_rank(J):
    """'d_ψ' read as the largest rank of a single J(x): misses the rotating images."""
    from topogates.spectral import pointwise_ranks
    return int(pointwise_ranks(J).max())


def lying_rank_case(case):
    """Builds a last-layer rank-(k+1) map but reports rank k (when k+1 fits)."""
    c = dict(case)
    if c["kind"] in ("last_rank_k", "linear_rank_k") and c["k"] < min(c["m"], c["D"]):
        c["k"] += 1
        model, X, _ = t4.build_rank_case(c)
        return model, X, case["k"]
    return t4.build_rank_case(case)


def unsorted_eigvals(A):
    """LAPACK geev order (no sorting): pairs λ_i(Ĝ) with the wrong λ_j(G)."""
    return np.linalg.eigvals(A).real


def untrained(ctx, carrier, cfg):
    """One optimiser step at a negligible learning rate: ψθ stays at its initialisation."""
    return t4.train(ctx, carrier, dataclasses.replace(cfg, max_steps=1, eval_every=1, lr=1e-9,
                                                      hidden=(8,)))


def tiny_train(ctx, carrier, cfg):
    """The sweep's config on a tiny net: L = 2000 steps becomes 150 (2L: 300)."""
    return t4.train(ctx, carrier, dataclasses.replace(cfg, **{**TINY, "max_steps": 150 * cfg.max_steps // 2000}))


TINY_SWEEP = [t4.Sweep("two_rooms", 20, (600, 1200), (0, 1), (2000,), 1200, 5)]


def summed_gram(XX):
    """Σ instead of mean: Ĝ grows with P."""
    return XX.sum(0) / 50.0


def tiny_base(ctx):
    """A small carrier and a tiny ψθ standing in for the base configuration."""
    spec = t4.CarrierSpec("two_rooms", 40, 2000, 7)
    c = t4.make_carrier(spec, ctx)
    return spec, c, t4.train(ctx, c, dataclasses.replace(t4._emb().EmbeddingConfig(), **{**TINY, "max_steps": 400}))


SMALL_MOMENT = t4.MomentDesign(n_bank=60, n_trajs=(4, 16), sizes=(50, 800), reps=16, n_pairs_pts=600, n_bins=20)


# ---------------------------------------------------------------- T4.lem.jac_bound
@pytest.mark.claim("T4.lem.jac_bound", expect="FAIL")
@pytest.mark.claim("T4.lem.jac_bound", expect="PASS")
def test_jac_bound_passes_and_fails_on_wrong_bound(ctx, must_fail):
    assert _run("T4.lem.jac_bound", ctx, include_trained=False).verdict is Verdict.PASS
    must_fail("T4.lem.jac_bound", ctx, include_trained=False, bound_fn=bound_without_first_layer)


@pytest.mark.claim("T4.lem.jac_bound", expect="FAIL")
def test_jac_bound_needs_its_hypothesis(ctx, must_fail):
    """Slope-2 activations break |a'| ≤ 1: the same check must then FAIL."""
    must_fail("T4.lem.jac_bound", ctx, include_trained=False, activations=(("scaled_relu", 2.0),))


# ---------------------------------------------------------------- T4.a.rank
@pytest.mark.claim("T4.a.rank", expect="FAIL")
@pytest.mark.claim("T4.a.rank", expect="PASS")
def test_rank_passes_and_fails_on_pointwise_rank(ctx, must_fail):
    r = _run("T4.a.rank", ctx, include_trained=False)
    assert r.verdict is Verdict.PASS, r.evidence.measured
    assert r.evidence.measured["d_ψ > max_x rank J(x) (images rotate)"] > 0
    must_fail("T4.a.rank", ctx, include_trained=False, span_dim=max_pointwise_rank)


@pytest.mark.claim("T4.a.rank", expect="FAIL")
def test_rank_fails_on_a_map_that_misreports_its_rank(ctx, must_fail):
    must_fail("T4.a.rank", ctx, include_trained=False, build_case=lying_rank_case)


@pytest.mark.claim("T4.a.rank", expect="PASS")
def test_rank_reports_the_trained_d_psi(ctx):
    r = run_claim(CLAIMS["T4.a.rank"], dataclasses.replace(ctx, max_examples=5), base_fn=tiny_base)
    assert r.verdict is Verdict.PASS
    tr = r.evidence.details["trained"]
    assert tr["d_psi"] == tr["rank_G"] and tr["d_psi"] > tr["max_x rank J(x)"]


# ---------------------------------------------------------------- T4.b.weyl
@pytest.mark.claim("T4.b.weyl", expect="FAIL")
@pytest.mark.claim("T4.b.weyl", expect="PASS")
def test_weyl_passes_and_fails_on_unsorted_eigenvalues(ctx, must_fail):
    assert _run("T4.b.weyl", ctx).verdict is Verdict.PASS
    must_fail("T4.b.weyl", ctx, eigvals_fn=unsorted_eigvals)


# ---------------------------------------------------------------- T4.b.recovery
@pytest.mark.claim("T4.b.recovery", expect="FAIL")
def test_recovery_fails_when_psi_is_not_trained(ctx, must_fail):
    r = must_fail("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=untrained)
    assert "precondition" in str(r.evidence.measured)


def _in_window(a, m_eff_iso, d_psi=1):
    """Force thm:t4 (b)'s regime on an analysis: window (0.01, 0.99) nonempty, isotropic
    λ₊ = 0.5 inside it, bulk λ₊ outside it (not in the regime)."""
    a["window"] = {"eps_hat": 0.01, "lambda_min_plus": 1.0, "nonempty": True}
    a["estimators"] = {**a["estimators"], "isotropic": {**a["estimators"]["isotropic"], "lambda_plus": 0.5},
                       "bulk": {**a["estimators"]["bulk"], "lambda_plus": 0.0}}
    a["d_psi"] = d_psi
    a["m_eff"] = {**a["m_eff"], "isotropic": m_eff_iso}
    return a


def _empty_window(a):
    a["window"] = {"eps_hat": 1.0, "lambda_min_plus": 1e-4, "nonempty": False}
    return a


@pytest.mark.claim("T4.b.recovery", expect=("INCONCLUSIVE", "REFUTED"))
def test_recovery_runs_a_sweep_and_judges_in_the_theorem_regime(ctx):
    r = _run("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=tiny_train)
    assert r.verdict in (Verdict.PASS, Verdict.REFUTED, Verdict.INCONCLUSIVE), r.evidence.measured
    assert set(r.evidence.details["rows"]["two_rooms"][0]["m_eff"]) == {"isotropic", "bulk", "gap", "noise_floor"}
    assert "stricter reading (ours, not the verdict)" in r.evidence.measured
    if r.verdict is not Verdict.PASS:       # positive control: the rank-3 map on the same carriers passes
        assert r.evidence.control["discriminates"] is True, r.evidence.control
        assert r.evidence.control["what"].startswith("positive control")

    def size_dependent(model, carrier, boot_seed=0):   # an MP count that grows with P, window empty
        a = t4.analyse(model, carrier, boot_seed=boot_seed, n_boot=20)
        a["m_eff"] = {**a["m_eff"], "isotropic": carrier.n_nodes // 500}
        return _empty_window(a)
    r2 = _run("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=tiny_train, analyse_fn=size_dependent)
    assert r2.verdict is Verdict.INCONCLUSIVE, r2.evidence.measured
    assert r2.evidence.inconclusive["category"] == "premise"
    assert "window" in r2.evidence.inconclusive["reason"]
    assert "two_rooms:isotropic: [1, 2] (moves)" in r2.evidence.inconclusive["reason"]   # the finding beside
    assert "moves" in r2.evidence.measured["stricter reading (ours, not the verdict)"]["two_rooms:isotropic"]
    # the control runs through the same (here: forced empty-window) analysis, so it cannot pass either
    assert r2.evidence.control["discriminates"] is False and r2.evidence.control["result"]["outcome"] == "premise"

    def moving_in_window(model, carrier, boot_seed=0):   # window nonempty, λ₊ inside, count moves off d_ψ
        a = t4.analyse(model, carrier, boot_seed=boot_seed, n_boot=20)
        return _in_window(a, carrier.n_nodes // 500 + 1)
    r3 = _run("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=tiny_train, analyse_fn=moving_in_window)
    assert r3.verdict is Verdict.REFUTED, r3.evidence.measured
    cex = r3.evidence.counterexample
    assert cex["estimator"] == "isotropic" and cex["a"]["m_eff"] != cex["b"]["m_eff"]
    assert cex["b"]["window"]["nonempty"] and cex["b"]["m_eff"] != cex["b"]["d_psi"]


def test_recovery_control_rank_map_passes_and_flips(cache):
    """The positive control directly: the rank-3 map has d_ψ = 3 < m with exact zeros and
    enters thm:t4 (b)'s regime on the sweep's carriers (outcome pass); an analysis that
    miscounts (m̂_eff = d_ψ + 1 inside a forced window) makes the same control fail."""
    c_ctx = Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=cache, quiet=True)
    sw = TINY_SWEEP[0]
    carriers = {sw.source: {P: t4.make_carrier(t4.CarrierSpec(sw.source, sw.n_traj, P, sw.traj_seed), c_ctx)
                            for P in {P for _, P, _, _ in sw.configs()}}}
    per = {sw.source: [{"m": 16}]}
    model = t4.rank_d_map(carriers[sw.source][600].states, 16, seed=0)
    a = t4.analyse(model, carriers[sw.source][600], n_boot=50)
    assert a["d_psi"] == 3 and a["numerical_rank"] == 3 and a["window"]["nonempty"]
    (kind, info), judg, rows = t4.recovery_control(TINY_SWEEP, per, carriers, seed=0)
    assert kind == "pass" and info[f"{sw.source}:isotropic"] >= 1, judg
    assert all(r["d_psi"] == 3 for r in rows[sw.source])

    def miscount(model, carrier, boot_seed=0):
        a = t4.analyse(model, carrier, boot_seed=boot_seed, n_boot=20)
        return _in_window(a, a["d_psi"] + 1, a["d_psi"])
    (kind, _), _, _ = t4.recovery_control(TINY_SWEEP, per, carriers, analyse_fn=miscount, seed=0)
    assert kind == "refuted"
    with pytest.raises(ValueError, match="d:"):
        t4.rank_d_map(np.zeros((5, 2)), 16, 3, seed=0)


@pytest.mark.claim("T4.b.recovery", expect="INCONCLUSIVE")
def test_recovery_pass_has_no_negative_control(ctx):
    """A PASS of T4.b.recovery certifies nothing beyond 'some configuration entered the
    regime' (m̂_eff = d_ψ there by arithmetic): its control says so, and the harness turns
    the PASS into INCONCLUSIVE (cannot_discriminate)."""
    def consistent(model, carrier, boot_seed=0):
        a = t4.analyse(model, carrier, boot_seed=boot_seed, n_boot=20)
        return _in_window(a, 1, 1)
    r = _run("T4.b.recovery", ctx, sweeps=TINY_SWEEP, train_fn=tiny_train, analyse_fn=consistent)
    assert r.evidence.control["discriminates"] is False
    assert r.evidence.control["what"] == t4.RECOVERY_NO_NEGATIVE_CONTROL
    assert r.verdict is Verdict.INCONCLUSIVE and r.evidence.inconclusive["category"] == "cannot_discriminate"


def _toy_row(m_eff, d_psi=2, nonempty=True, lp=0.5):
    w = ({"eps_hat": 0.01, "lambda_min_plus": 1.0, "nonempty": True} if nonempty
         else {"eps_hat": 0.05, "lambda_min_plus": 1e-4, "nonempty": False})
    return {"m_eff": {"isotropic": m_eff, "bulk": m_eff}, "d_psi": d_psi, "window": w,
            "estimators": {"isotropic": {"lambda_plus": lp}, "bulk": {"lambda_plus": lp}}}


def test_recovery_judgement_empty_window_is_out_of_regime():
    j = t4.recovery_judgement({"s": [_toy_row(2, 16, False), _toy_row(3, 16, False), _toy_row(15, 16, False)]})
    v = j["s:isotropic"]
    assert v["in_regime"] == [] and v["violations"] == [] and not v["significant"]
    assert v["strict"] == {"values": [2, 3, 15], "distinct": [2, 3, 15], "stable": False}


def test_recovery_judgement_moving_count_in_window_is_significant():
    rows = [_toy_row(2), _toy_row(3), _toy_row(4), _toy_row(2), _toy_row(3)]
    v = t4.recovery_judgement({"s": rows})["s:isotropic"]
    assert v["in_regime"] == [0, 1, 2, 3, 4] and v["violations"] == [1, 2, 4] and v["moves_in_regime"]
    assert v["significant"] and v["p_value"] < t4.RECOVERY_ALPHA


def test_recovery_judgement_threshold_outside_window_and_single_violation():
    # λ₊ outside the (nonempty) window: the theorem says nothing about that count
    v = t4.recovery_judgement({"s": [_toy_row(2, lp=0.995), _toy_row(5, lp=0.005)]})["s:isotropic"]
    assert v["in_regime"] == [] and not v["significant"]
    # one violation in three in-regime rows: P(X ≥ 1; 3, 0.05) ≈ 0.14 — not significant
    v = t4.recovery_judgement({"s": [_toy_row(2), _toy_row(2), _toy_row(3)]})["s:isotropic"]
    assert v["violations"] == [2] and not v["significant"] and v["p_value"] > t4.RECOVERY_ALPHA
    # in-regime counts equal to d_ψ while d_ψ itself moves: no violation
    v = t4.recovery_judgement({"s": [_toy_row(2, 2), _toy_row(3, 3)]})["s:isotropic"]
    assert v["violations"] == [] and v["moves_in_regime"]


def test_recovery_frozen_registry_window_is_empty_everywhere(ctx):
    """The committed full sweep: no configuration is in thm:t4 (b)'s regime (d_ψ = m = 16,
    λ_min⁺ ≪ 2ε̂), so the registry's rows give INCONCLUSIVE (premise), not REFUTED."""
    doc = ctx.read_registry("jacobian_spectrum").values["carriers"]
    j = t4.recovery_judgement({src: d["rows"] for src, d in doc.items()})
    assert all(v["in_regime"] == [] for v in j.values())
    assert any(not v["strict"]["stable"] for v in j.values())      # the stricter reading moves


# ---------------------------------------------------------------- T4.second_moment
@pytest.mark.claim("T4.second_moment", expect="REFUTED")
def test_second_moment_refuted_with_interval_outside_the_rate(ctx):
    """The pre-registered refutation: the slope's bootstrap interval misses −1 ± 0.5."""
    r = _run("T4.second_moment", ctx, design=SMALL_MOMENT, base_fn=tiny_base)
    assert r.verdict is Verdict.REFUTED, r.evidence.measured
    cex = r.evidence.counterexample
    lo, hi = cex["ci95"]
    assert hi < t4.SLOPE_RANGE[0] or lo > t4.SLOPE_RANGE[1]
    assert cex["decided by"] == "live design" and r.evidence.measured["bound holds"]
    assert "saturation" in r.evidence.details          # the post-hoc certificate: reported only
    ctl = r.evidence.control                           # positive control: the random field passes the same rule
    assert ctl["what"].startswith("positive control") and ctl["discriminates"] is True, ctl
    assert ctl["result"]["outcome"] == "pass"


@pytest.mark.claim("T4.second_moment", expect="INCONCLUSIVE")
def test_second_moment_overlapping_interval_is_inconclusive_not_fail(ctx, monkeypatch):
    """A slope outside −1 ± 0.5 whose interval overlaps the range is not significant:
    INCONCLUSIVE (not_significant), neither FAIL nor REFUTED (DESIGN.md, "Verdicts")."""
    real = t4._rate_outcome
    monkeypatch.setattr(t4, "_rate_outcome", lambda slope, ci: "inconclusive" if ci is not None else real(slope, ci))
    r = _run("T4.second_moment", ctx, design=SMALL_MOMENT, base_fn=tiny_base)
    assert r.verdict is Verdict.INCONCLUSIVE, (r.verdict, r.evidence.measured)
    assert r.evidence.inconclusive["category"] == "not_significant"
    assert "overlaps the range" in r.evidence.inconclusive["reason"]
    assert r.evidence.control is not None


def _field_bank():
    trajs = t4.trajectories(t4.CarrierSpec("two_rooms", 60, 10**9, 5))
    S = np.concatenate(trajs)
    from scipy.spatial import cKDTree
    sub = S[np.random.default_rng(0).choice(len(S), 800, replace=False)]
    return {"states": S, "tid": np.repeat(np.arange(len(trajs)), [len(t) for t in trajs]),
            "weights": np.ones(S.shape[1]), "r_NN": float(np.median(cKDTree(sub).query(sub, k=2)[0][:, 1]))}


FIELD_DESIGN = t4.MomentDesign(n_bank=60, n_trajs=(16,), sizes=(50, 200, 600), reps=8, n_pairs_pts=600, n_bins=20)


def test_field_control_passes_by_construction_and_fails_with_a_trajectory_effect():
    """T4.second_moment's control helper on a small bank: the random field (MSE = σ²S̄/P by
    construction) passes the rate rule; the same field plus a per-trajectory effect that
    S̄ does not count must not — and second_moment_control picks the right one."""
    bank = _field_bank()
    pos = t4.field_control(bank, FIELD_DESIGN, seed=3)
    assert pos["outcome"] == "pass", pos
    res = {"_bank": {**bank, "design": FIELD_DESIGN, "seed": 0}}
    ctl, neg = t4.second_moment_control(res, passed=True)
    assert neg["traj_effect"] == t4.FIELD_TRAJ_EFFECT and neg["ell"] == pos["ell"]
    assert neg["outcome"] != "pass" and neg["slope log MSE ~ log P_eff"] > t4.SLOPE_RANGE[1], neg
    assert ctl["what"].startswith("negative control") and ctl["discriminates"] is True
    with pytest.raises(ValueError, match="ell"):
        t4.field_control(bank, FIELD_DESIGN, seed=3, ell=0.0)


def test_rate_outcome_rule():
    assert t4._rate_outcome(-1.2, [-3.0, 0.0]) == "pass"
    assert t4._rate_outcome(-9.0, [-12.0, -2.0]) == "refuted"
    assert t4._rate_outcome(0.4, [-0.1, 0.9]) == "refuted"
    assert t4._rate_outcome(-9.0, [-12.0, -1.4]) == "inconclusive"
    assert t4._rate_outcome(-9.0, None) == "inconclusive"


def test_slope_bootstrap_is_seeded_and_brackets_the_slope():
    rng = np.random.default_rng(3)
    reps = [(P, rng.gamma(4.0, 1.0 / P, size=12), 1.0 + rng.uniform(0, 0.2, size=12)) for P in (50, 200, 800)]
    a, b = t4.slope_bootstrap(reps, seed=1, n_boot=300), t4.slope_bootstrap(reps, seed=1, n_boot=300)
    assert a == b
    s = t4._slope([P / sb.mean() for P, _, sb in reps], [e.mean() for _, e, _ in reps])
    assert a["ci95"][0] <= s <= a["ci95"][1]


def test_frozen_moment_is_rechecked(ctx, tmp_path):
    """--quick defers an inconclusive live design to the frozen one, recomputed from the
    stored replicates (committed registry: no PointMaze data needed); a tampered
    interval is caught."""
    import json
    import shutil
    from theorems.store import RegistryError
    import hashlib
    from theorems.store import canonical_dumps
    fz = t4._frozen_moment(ctx)
    assert fz["ci95"][0] <= fz["ci95"][1] and np.isfinite(fz["slope"])
    d = tmp_path / "registries"
    shutil.copytree(ROOT / "registries", d)
    path = d / "jacobian_spectrum.json"
    doc = json.loads(path.read_text())
    doc["values"]["second_moment"]["slope_bootstrap"]["ci95"][0] -= 1.0
    blob = canonical_dumps(doc).encode()
    path.write_bytes(blob)
    man = d / "MANIFEST.sha256"
    man.write_text("".join(f"{hashlib.sha256(blob).hexdigest()}  jacobian_spectrum.json\n"
                           if line.endswith("  jacobian_spectrum.json") else line + "\n"
                           for line in man.read_text().splitlines()))
    with pytest.raises(RegistryError, match="recomputation"):
        t4._frozen_moment(dataclasses.replace(ctx, registry_dir=d))


@pytest.mark.claim("T4.second_moment", expect="FAIL")
def test_second_moment_fails_on_summed_gram(ctx, must_fail):
    r = must_fail("T4.second_moment", ctx, design=SMALL_MOMENT, base_fn=tiny_base, gram_fn=summed_gram)
    # the positive control uses the same broken estimator: the field no longer passes either
    assert r.evidence.control["discriminates"] is False, r.evidence.control


def uncentred_stats(XX, tid, G):
    """ρ̄_w read from the raw summands X = JJᵀ instead of X − G (normaliser mix-up)."""
    return t4.trajectory_stats(XX, tid, np.zeros_like(G))


@pytest.mark.claim("T4.second_moment.corrected", expect="FAIL")
@pytest.mark.claim("T4.second_moment.corrected", expect="PASS")
def test_second_moment_corrected_passes_and_fails_on_summed_gram(ctx, must_fail):
    r = _run("T4.second_moment.corrected", ctx, design=SMALL_MOMENT, base_fn=tiny_base)
    assert r.verdict is Verdict.PASS, r.evidence.measured
    rows = r.evidence.details["design_effect_check"]
    assert {x["design"] for x in rows} == {"rollout", "iid"} and all(x["within"] for x in rows)
    assert all(x["DE_predicted"] == 1.0 for x in rows if x["design"] == "iid")
    assert all(x["replicates"] == t4.DE_REPS for x in rows)
    ctl = r.evidence.control                  # negative control: the halved pair term is rejected
    assert ctl["what"].startswith("negative control") and ctl["discriminates"] is True, ctl
    assert r.evidence.revised_after_data["what"]
    f = must_fail("T4.second_moment.corrected", ctx, design=SMALL_MOMENT, base_fn=tiny_base, gram_fn=summed_gram)
    # the positive control runs the same (broken) estimator on a synthetic bank: it fails too, which says
    # the FAIL comes from the estimator, not from the bank
    assert f.evidence.control["what"].startswith("positive control")
    assert f.evidence.control["discriminates"] is False


def _synthetic_de_res(rho, *, reps=256, seed=0):
    """A bank of 60 trajectories with summands √ρ·Z_t + √(1−ρ)·ε_f and everything the
    corrected claim's comparison needs (prediction, 256 replicates per point)."""
    rng = np.random.default_rng(seed)
    tid = np.repeat(np.arange(60), rng.integers(40, 80, size=60))
    Y = np.sqrt(rho) * rng.normal(size=(60, 8))[tid] + np.sqrt(1 - rho) * rng.normal(size=(tid.size, 8))
    XX = Y[:, :, None]
    G = XX.mean(0)
    s2 = float(np.mean(np.sum((XX - G) ** 2, axis=(1, 2))))
    pts = [(4, 100), (16, 400), (16, 800)]
    cl = t4.cluster_prediction(t4.trajectory_stats(XX, tid, G), s2, pts, seed=1, n_draws=4000)
    Yf = (XX - G).reshape(tid.size, -1)
    by = [np.flatnonzero(tid == t) for t in range(60)]
    ro, iid = t4.de_replicates(lambda sel: float(np.sum(Yf[sel].mean(0) ** 2)), by, pts, [100, 800],
                               n_frames=tid.size, reps=reps, seed=2)
    return {"E_X2": s2, "cluster": cl, "replicates_de": ro, "replicates_de_iid": iid, "_bank": {"tid": tid, "seed": 3}}


def test_corrected_controls_flip_on_a_synthetic_cluster_bank():
    """The corrected claim's comparison on a bank with a strong trajectory effect (ρ = 0.3,
    DE up to ≈ 15): the right prediction passes, the halved / doubled pair term and DE = 1
    are rejected (negative control discriminates); the positive control passes with the
    right prediction and fails with the halved one."""
    res = _synthetic_de_res(0.3)
    meas = t4.design_effect_measured(res, n_boot=300)
    rows = t4.design_effect_check(res, measured=meas)
    assert all(r["within"] for r in rows), rows
    assert max(r["DE_predicted"] for r in rows) > 8
    for wrong in (t4.halved_pair_term, t4.doubled_pair_term, t4.independent_frames):
        assert not all(r["within"] for r in t4.design_effect_check(res, predict=wrong, measured=meas)), wrong
    ctl, det = t4.corrected_control(res, rows, meas, ok=True)
    assert ctl["discriminates"] is True and det["wrong predictions"]["halved pair term"]["rejected"]
    res["cluster"]["rho_w_bank"] = 0.3
    pc = t4.cluster_bank_control(res, seed=5, reps=256, n_boot=300)
    assert pc["passes"], pc
    ctl, det = t4.corrected_control(res, rows, meas, ok=False)      # the positive control, as the claim uses it
    assert ctl["what"].startswith("positive control") and ctl["discriminates"] is True, det
    assert not t4.cluster_bank_control(res, seed=5, reps=256, n_boot=300, predict=t4.halved_pair_term)["passes"]
    with pytest.raises(ValueError, match="no cluster prediction"):
        t4.design_effect_check({**res, "cluster": {**res["cluster"], "points": []}}, measured=meas)


@pytest.mark.claim("T4.second_moment.corrected", expect="FAIL")
def test_second_moment_corrected_fails_on_uncentred_rho(ctx, must_fail):
    """A wrong ρ̄_w (correlations of X, not of X − G) predicts DE ≈ m: FAIL."""
    r = must_fail("T4.second_moment.corrected", ctx, design=SMALL_MOMENT, base_fn=tiny_base, stats_fn=uncentred_stats)
    assert r.evidence.counterexample["design"] == "rollout"


def test_cluster_prediction_is_exact_on_an_enumerated_design():
    """DE of the two-stage design (trajectories, then frames, both without replacement;
    P ≤ 0.9·pool) by full enumeration equals cluster_prediction within its MC error."""
    import itertools
    rng = np.random.default_rng(0)
    tid = np.repeat(np.arange(5), [3, 4, 2, 5, 3])
    XX = rng.normal(size=(tid.size, 2, 2)) + 0.5 * tid[:, None, None]
    G = XX.mean(0)
    s2 = float(np.mean(np.sum((XX - G) ** 2, axis=(1, 2))))
    pts = [(2, 3), (3, 4)]
    pred = t4.cluster_prediction(t4.trajectory_stats(XX, tid, G), s2, pts, seed=1, n_draws=40000)
    for (nt, P), q in zip(pts, pred["points"]):
        per_T = []
        for T in itertools.combinations(range(5), nt):
            pool = np.flatnonzero(np.isin(tid, T))
            if P <= 0.9 * pool.size:
                per_T.append(np.mean([np.sum((XX[list(c)].mean(0) - G) ** 2)
                                      for c in itertools.combinations(pool, P)]))
        exact = float(np.mean(per_T)) * P / s2
        assert abs(q["DE_pred"] - exact) <= 4 * q["DE_pred_se"], (nt, P, q, exact)
        parts = q["d"] + (P - 1) * (q["pi_w"] * q["rho_w"] + (1 - q["pi_w"]) * q["rho_b"])
        assert parts == pytest.approx(q["DE_pred"], rel=1e-9)
    with pytest.raises(ValueError, match="sigma2"):
        t4.cluster_prediction(t4.trajectory_stats(XX, tid, G), 0.0, pts, seed=1)
    with pytest.raises(ValueError, match="errors"):
        t4.log_mean_se([1.0], seed=0)


def test_s_bar_counts_pairs_with_alpha():
    """S̄ of eq:peff against a plain double loop."""
    rng = np.random.default_rng(0)
    Y = rng.uniform(size=(60, 2))
    edges = np.linspace(0, 0.5, 6)
    alpha = np.array([1.0, 0.8, 0.5, 0.2, 0.0])
    ref = 0.0
    for i in range(60):
        ref += 1.0
        for j in range(60):
            d = np.linalg.norm(Y[i] - Y[j])
            if i != j and d <= 0.5:
                ref += alpha[min(int(np.searchsorted(edges, d, side="right") - 1), 4)]
    assert t4.s_bar(Y, edges, alpha, 0.5) == pytest.approx(ref / 60)


# ---------------------------------------------------------------- the PointMaze route
def test_pointmaze_quick_reads_cached_data_only(tmp_path):
    """--quick runs no MuJoCo: a missing D⁺ is a SKIP (E claims) ..."""
    from theorems.claims import SkipClaim
    q = Context(seed=0, mode="quick", registry_dir=ROOT / "registries", cache_dir=tmp_path, quiet=True)
    with pytest.raises(SkipClaim, match="cached data only"):
        t4._pointmaze_arrays(t4.POINTMAZE_N, 0, q)


@pytest.mark.claim("T4.a.rank", "T4.lem.jac_bound", expect="PASS")
def test_p_claims_report_the_trained_psi_as_skipped_without_data(tmp_path):
    """... and the P claims still judge their property, reporting the trained ψθ as skipped."""
    q = Context(seed=0, mode="quick", max_examples=5, registry_dir=ROOT / "registries", cache_dir=tmp_path,
                quiet=True)
    for cid in ("T4.a.rank", "T4.lem.jac_bound"):
        r = run_claim(CLAIMS[cid], q)
        assert r.verdict is Verdict.PASS, (cid, r.verdict, r.evidence.measured)
        assert str(r.evidence.measured["trained ψθ"]).startswith("skipped")


@pytest.mark.claim("T4.a.rank", expect="PASS")
def test_pointmaze_tiny_dplus_end_to_end(tmp_path):
    """A tiny live D⁺ (8 MuJoCo trajectories, ~1 s) through the same route as the live
    checks: carrier (x, y, vx, vy), ψθ, spectrum; d_ψ stated for the trained ReLU ψθ."""
    pytest.importorskip("mujoco")
    full = Context(seed=0, mode="all", max_examples=5, registry_dir=ROOT / "registries", cache_dir=tmp_path,
                   quiet=True)
    spec = t4.CarrierSpec("pointmaze", 8, 800, 0)

    def pm_base(c):
        car = t4.make_carrier(spec, c)
        return spec, car, t4.train(c, car, dataclasses.replace(t4._emb().EmbeddingConfig(), **TINY))
    r = run_claim(CLAIMS["T4.a.rank"], full, base_fn=pm_base)
    assert r.verdict is Verdict.PASS, r.evidence.measured
    tr = r.evidence.measured["trained ψθ"]
    assert tr["carrier"].startswith("pointmaze (D = 4") and tr["d_ψ"] == tr["rank Ĝ"]
    assert f"d_ψ = {tr['d_ψ']}" in r.evidence.details["note"]
    _, car, emb = pm_base(full)
    fit = t4.fit_quality(car, emb)
    assert fit["stretch"]["n_edges"] > 0 and fit["stretch"]["c_hat"] > 0
    q = dataclasses.replace(full, mode="quick")        # now cached: --quick reads it
    assert t4._pointmaze_arrays(8, 0, q)["states"].shape[1] == 4
