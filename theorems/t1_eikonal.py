"""T1 — the discrete Eikonal triplet (``thm:t1-app``, ``lem:deta``, ``def:eta``,
``lem:latent``, ``cor:unique-min``, ``cor:compat``).

Every check takes its implementation as a keyword override, so a negative test can
inject a deliberately wrong one (tests/test_t1.py) and see the check FAIL.
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components, shortest_path

from theorems.claims import Evidence, claim
from theorems.properties import run_property
from theorems.strategies import carrier_specs, points_and_weights, trajectory_sets
from topogates.carrier import build_carrier, radial_coordinate
from topogates.metric import d_eta, rectitude, transport_weights

__all__ = ["eta_range", "deta_metric", "deta_bilipschitz", "t1a_metric", "t1b_lipschitz",
           "t1c_characteristic", "cor_unique_min", "latent_eikonal", "cor_compat"]

RTOL = 1e-9   # float slack for identities that hold exactly in real arithmetic


def _evidence(out, measured, what="hypothesis examples", **kw):
    tried = f"{out.n_examples} {what}" if out.passed else out.tried
    return Evidence(passed=out.passed, measured=measured if out.passed else out.message,
                    tried=tried, counterexample=out.counterexample,
                    details={"message": out.message}, **kw)


def _radial_on_carrier(spec, radial):
    """Build the spec's carrier and apply ``radial``; returns (carrier, r, parent, goal mask)."""
    cfg, trajs = spec
    c = build_carrier(trajs, k=cfg["k"], allow_disconnected=True)
    r, parent = radial(c.graph, c.goal_nodes, allow_disconnected=True)
    goal = np.zeros(c.n_nodes, bool)
    goal[c.goal_nodes] = True
    return c, r, parent, goal


def carrier_graph(trajs, k):
    """Default graph builder for the T1 checks: the carrier's graph and goal nodes."""
    c = build_carrier(trajs, k=k, allow_disconnected=True)
    return c.graph, c.goal_nodes


# ------------------------------------------------------------------ η and d_η
@claim("T1.eta.range", kind="P", paper="def:eta (eq:eta-app)",
       statement="rectitude η_d ∈ [0,1] for any trajectory set; η̃ = η^σ with σ = 1/2",
       code=("topogates.metric.rectitude", "topogates.metric.transport_weights"),
       node="def:eta")
def eta_range(ctx, *, rectitude=rectitude, transport_weights=transport_weights):
    def prop(trajs):
        eta = rectitude(trajs)
        w = transport_weights(eta)                       # the default σ must be 1/2
        ok = bool(np.all((eta >= 0) & (eta <= 1)) and np.allclose(w, np.sqrt(eta), rtol=1e-12, atol=0))
        return ok, {"eta": eta, "weights": w}
    out = run_property(trajectory_sets(), prop, ctx=ctx, tag="T1.eta.range")
    return _evidence(out, "η ∈ [0,1], η̃ = √η on every draw")


@claim("T1.deta.metric", kind="P", paper="lem:deta (i)",
       statement="d_η is a metric when all η̃_d > 0; a semi-metric with frozen dims, metric on the quotient",
       code=("topogates.metric.d_eta",),
       node="lem:deta", uses=("def:eta",))
def deta_metric(ctx, *, d_eta=d_eta):
    def prop(arg):
        (x, y, z), w = arg[0], arg[1]
        dxy, dyx, dxz, dzy, dxx = (float(d_eta(a, b, w)) for a, b in
                                   ((x, y), (y, x), (x, z), (z, y), (x, x)))
        scale = 1.0 + dxz + dzy
        quotient_equal = bool(np.all((w == 0) | (x == y)))
        # float64 representability: when every |η̃_d (x_d − y_d)| is below the smallest
        # normal double (e.g. 1e-308 × 1e-308), the exact d_η is not representable and 0 is
        # the correctly rounded result; positive definiteness is asserted wherever the
        # exact value is representable (log-domain test, no underflow).
        with np.errstate(divide="ignore"):
            log_terms = np.log(w) + np.log(np.abs(x - y))
        representable = bool(np.any(log_terms >= np.log(np.finfo(float).tiny)))
        definite = (dxy > 0) if representable else True
        ok = (dxx == 0 and dxy >= 0 and abs(dxy - dyx) <= RTOL * scale
              and dxy <= dxz + dzy + RTOL * scale
              and (dxy == 0 if quotient_equal else definite))
        return ok, {"d(x,y)": dxy, "d(y,x)": dyx, "d(x,z)+d(z,y)": dxz + dzy}
    strat = st.one_of(points_and_weights(3, allow_frozen=False), points_and_weights(3, allow_frozen=True))
    # pinned: two points differing only in a frozen dimension are at distance 0 (semi-metric)
    pinned = ((np.array([[1.0, 2.0], [1.0, 5.0], [0.0, 0.0]]), np.array([0.5, 0.0])),
              # found by this check: squaring a subnormal weight underflowed d_η to 0
              (np.array([[0.0], [1.0], [1.0]]), np.array([7.48e-291])),
              # found in CI: the exact d_η = 1.2e-616 is below float64's range (not a defect)
              (np.array([[0.0], [1.1125369292536007e-308], [1.1125369292536007e-308]]),
               np.array([1.1125369292536007e-308])))
    out = run_property(strat, prop, ctx=ctx, examples=pinned, tag="T1.deta.metric")
    return _evidence(out, "identity, symmetry, triangle; d = 0 ⇔ equal on the quotient")


@claim("T1.deta.bilipschitz", kind="P", paper="lem:deta (ii) (eq:equiv)",
       statement="η̃_min‖x−y‖ ≤ d_η(x,y) ≤ η̃_max‖x−y‖",
       code=("topogates.metric.d_eta",),
       node="lem:deta", uses=("def:eta",))
def deta_bilipschitz(ctx, *, d_eta=d_eta):
    def prop(arg):
        (x, y, _), w = arg[0], arg[1]
        e = math.dist(x.tolist(), y.tolist())   # scaled (hypot) Euclidean norm: no underflow
        d = float(d_eta(x, y, w))
        ok = w.min() * e * (1 - RTOL) - 1e-300 <= d <= w.max() * e * (1 + RTOL) + 1e-300
        return ok, {"d_eta": d, "lower": w.min() * e, "upper": w.max() * e}
    pinned = ((np.array([[0.0], [1.0], [1.0]]), np.array([3.39e-212])),   # found: underflow
              # found: np.linalg.norm of the reference itself underflowed to 0
              (np.array([[5.788214822701712e-242], [0.0], [0.0]]), np.array([1.0])))
    out = run_property(points_and_weights(3, allow_frozen=True), prop, ctx=ctx, examples=pinned,
                       tag="T1.deta.bilipschitz")
    return _evidence(out, "both bounds held")


# ------------------------------------------------------------------ T1 (a)-(c)
def _all_pairs(graph):
    return shortest_path(graph, method="FW", directed=True)  # Floyd–Warshall: another algorithm


@claim("T1.a.metric", kind="P", paper="thm:t1-app (a)",
       statement="d_G is an extended metric (∞ across components), a metric when connected",
       code=("topogates.carrier.build_carrier",),
       node="thm:t1-app", proof_uses=("lem:deta",))
def t1a_metric(ctx, *, build_graph=carrier_graph):
    def prop(spec):
        cfg, trajs = spec
        g, _ = build_graph(trajs, cfg["k"])
        D = _all_pairs(g)
        n = D.shape[0]
        ncomp, lab = connected_components(g, directed=False)
        same = lab[:, None] == lab[None, :]
        fin = np.isfinite(D)
        off = ~np.eye(n, dtype=bool)
        ok_inf = bool(np.array_equal(fin, same))
        ok_id = bool(np.all(np.diag(D) == 0) and np.all(D[off & fin] > 0))
        with np.errstate(invalid="ignore"):      # inf − inf where both are infinite
            ok_sym = bool(np.all((D == D.T) | (np.abs(D - D.T) <= RTOL * np.maximum(1, np.abs(D)))))
        # d(u,w) <= d(u,v) + d(v,w) for every v: the minimum over v of the right side
        via = np.min(D[:, :, None] + D[None, :, :], axis=1)      # (n, n, n) -> (n, n)
        ok_tri = bool(np.all(D <= via * (1 + RTOL) + 1e-12))
        return ok_inf and ok_id and ok_sym and ok_tri, {
            "P": n, "components": int(ncomp), "inf_iff_components": ok_inf,
            "identity": ok_id, "symmetry": ok_sym, "triangle": ok_tri}
    out = run_property(carrier_specs(), prop, ctx=ctx, tag="T1.a.metric")
    return _evidence(out, "identity, symmetry, triangle, ∞ exactly across components",
                     what="carriers")


@claim("T1.b.lipschitz", kind="P", paper="thm:t1-app (b) (eq:lip, eq:edge)",
       statement="|r(u)−r(v)| ≤ d_G(u,v) for all u,v; edge form |r(u)−r(v)| ≤ w_uv",
       code=("topogates.carrier.radial_coordinate",),
       node="thm:t1-app", proof_uses=("lem:deta",))
def t1b_lipschitz(ctx, *, radial=radial_coordinate):
    def prop(spec):
        c, r, _, _ = _radial_on_carrier(spec, radial)
        D = _all_pairs(c.graph)
        fin = np.isfinite(r)
        R = r[fin]
        with np.errstate(invalid="ignore"):      # finite r but different components: −inf
            gap = np.abs(R[:, None] - R[None, :]) - D[np.ix_(fin, fin)]
        gap = gap[np.isfinite(gap)]
        u, v, w = c.edges()
        e_ok = fin[u] & fin[v]
        egap = np.abs(r[u] - r[v])[e_ok] - w[e_ok]
        worst = float(max(gap.max(initial=-np.inf), egap.max(initial=-np.inf)))
        ok = worst <= RTOL * (1 + float(R.max(initial=0)))
        return ok, {"max(|Δr| − d_G)": worst, "P": c.n_nodes}
    out = run_property(carrier_specs(), prop, ctx=ctx, tag="T1.b.lipschitz")
    return _evidence(out, "|Δr| ≤ d_G on all pairs and edges", what="carriers")


@claim("T1.c.characteristic", kind="P", paper="thm:t1-app (c) (eq:char)",
       statement="u on a shortest path v→V_g ⇒ r(v) = r(u) + d_G(v,u); r strictly decreases along parents",
       code=("topogates.carrier.radial_coordinate",),
       node="thm:t1-app", proof_uses=("lem:deta",))
def t1c_characteristic(ctx, *, radial=radial_coordinate):
    def prop(spec):
        c, r, parent, goal = _radial_on_carrier(spec, radial)
        D = _all_pairs(c.graph)
        worst = 0.0
        for v in range(c.n_nodes):
            if not np.isfinite(r[v]) or goal[v]:
                continue
            u, steps = v, 0
            while not goal[u]:          # walk the parent chain v -> ... -> V_g
                p = int(parent[u])
                if p < 0 or c.graph[u, p] == 0 or not r[p] < r[u]:
                    return False, {"node": u, "parent": p, "r(u)": float(r[u]),
                                   "r(parent)": float(r[p]) if p >= 0 else None,
                                   "why": "parent missing, not an edge, or r not decreasing"}
                u, steps = p, steps + 1
                dev = abs(r[v] - (r[u] + D[v, u]))       # eq. (eq:char) at every u on the path
                worst = max(worst, dev / (1 + r[v]))
                if steps > c.n_nodes:
                    return False, {"node": v, "why": "parent chain has a cycle"}
        return worst <= RTOL, {"max relative |r(v) − r(u) − d_G(v,u)|": worst}
    out = run_property(carrier_specs(), prop, ctx=ctx, tag="T1.c.characteristic")
    return _evidence(out, "eq:char exact along every parent chain", what="carriers")


@claim("T1.cor.unique_min", kind="P", paper="cor:unique-min",
       statement="r ≥ 0 and r(u) = 0 ⇔ u ∈ V_g",
       code=("topogates.carrier.radial_coordinate",),
       node="cor:unique-min", proof_uses=("thm:t1-app",))
def cor_unique_min(ctx, *, radial=radial_coordinate):
    def prop(spec):
        _, r, _, goal = _radial_on_carrier(spec, radial)
        ok = bool(np.all(r >= 0) and np.array_equal(r == 0, goal))
        return ok, {"zeros outside V_g": int(((r == 0) & ~goal).sum()),
                    "goal nodes with r>0": int(((r != 0) & goal).sum())}
    out = run_property(carrier_specs(), prop, ctx=ctx, tag="T1.cor.unique_min")
    return _evidence(out, "r ≥ 0; zero set = V_g", what="carriers")


# ------------------------------------------------------------------ latent side
def _torch_norm(z):
    import torch
    return torch.linalg.vector_norm(z, dim=-1)


@claim("T1.lem.latent_eikonal", kind="P", paper="lem:latent (eq:gradr)",
       statement="‖∇_z ‖z‖‖ = 1 on ℝ^m∖{0} (autograd)",
       code=("topogates.embedding.potential",),
       node="lem:latent")
def latent_eikonal(ctx, *, potential=None):
    ctx.require("torch")
    import torch
    from topogates.embedding import potential as default_potential
    potential = potential or default_potential

    def prop(z):
        z = np.asarray(z, dtype=np.float64)
        if not np.linalg.norm(z) > 1e-6:
            return True, {}
        zt = torch.tensor(z, dtype=torch.float64, requires_grad=True)
        (g,) = torch.autograd.grad(potential(zt), zt)
        n = float(torch.linalg.vector_norm(g))
        return abs(n - 1.0) <= 1e-12, {"|grad|": n}
    strat = st.integers(1, 16).flatmap(lambda m: st.lists(
        st.floats(-1e3, 1e3, allow_nan=False), min_size=m, max_size=m))
    out = run_property(strat, prop, ctx=ctx, tag="T1.lem.latent_eikonal")
    return _evidence(out, "‖∇‖z‖‖ = 1 to 1e-12")


@claim("T1.cor.compat", kind="P", paper="cor:compat",
       statement="radial and isometry loss vanish together on an isometric embedding whose nodes lie on spheres of their radial labels",
       code=("topogates.embedding.rectification_loss",),
       node="cor:compat")
def cor_compat(ctx, *, loss=None):
    """Isometric instances by construction: nodes on rays from the goal at the origin of
    ℝ^m, path edges along each ray (so r = ‖x‖ exactly and w = chord length), embedded
    by a random orthogonal map. Both terms must vanish; a 5% radial stretch of the same
    embedding must make both positive (the terms detect violation, not just agree on 0)."""
    ctx.require("torch")
    import torch
    from topogates.embedding import rectification_loss
    loss = loss or rectification_loss

    def prop(arg):
        seed, m, n_rays, n_per = arg
        rng = np.random.default_rng(seed)
        dirs = rng.normal(size=(n_rays, m))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        radii = np.cumsum(rng.uniform(0.1, 1.0, size=(n_rays, n_per)), axis=1)
        X = np.vstack([np.zeros((1, m))] + [radii[i][:, None] * dirs[i] for i in range(n_rays)])
        r = np.linalg.norm(X, axis=1)
        u, v = [], []
        for i in range(n_rays):
            base = 1 + i * n_per
            u += [0] + list(range(base, base + n_per - 1))
            v += list(range(base, base + n_per))
        u, v = np.array(u), np.array(v)
        w = np.linalg.norm(X[u] - X[v], axis=1)
        Q, _ = np.linalg.qr(rng.normal(size=(m, m)))
        T = lambda a: torch.tensor(a, dtype=torch.float64)
        _, lr, li = loss(T(X @ Q.T), T(r), torch.tensor(u), torch.tensor(v), T(w))
        _, lr2, li2 = loss(T(1.05 * X @ Q.T), T(r), torch.tensor(u), torch.tensor(v), T(w))
        # converse ("iff", issue #14): the same isometric embedding, but radial labels that
        # are NOT the sphere radii (compatibility fails): the radial term must not vanish,
        # while the isometry term (labels do not enter it) still does
        r_bad = r * (1.0 + 0.05 * rng.uniform(0.5, 1.0, size=r.shape))
        _, lr3, li3 = loss(T(X @ Q.T), T(r_bad), torch.tensor(u), torch.tensor(v), T(w))
        lr, li, lr2, li2, lr3, li3 = (float(t) for t in (lr, li, lr2, li2, lr3, li3))
        ok = lr <= 1e-20 and li <= 1e-20 and lr2 > 0 and li2 > 0 and lr3 > 0 and li3 <= 1e-20
        return ok, {"radial": lr, "isometry": li, "radial(stretched)": lr2, "isometry(stretched)": li2,
                    "radial(labels off the spheres)": lr3, "isometry(labels off the spheres)": li3}
    strat = st.tuples(st.integers(0, 2**31 - 1), st.integers(2, 8), st.integers(1, 5), st.integers(1, 6))
    out = run_property(strat, prop, ctx=ctx, tag="T1.cor.compat")
    return _evidence(out, "both terms 0 on isometric embeddings, both > 0 after a 5% stretch; "
                     "radial term > 0 when the labels are off the spheres (the converse)",
                     what="isometric instances")
