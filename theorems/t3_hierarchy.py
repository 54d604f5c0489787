"""T3.hierarchy: the recursive topological gate hierarchy on PointMaze medium
(``sec:method-recursion``, Algorithm ``alg:discovery`` line 6).

Pipeline::

    D⁺ + position carrier (theorems.t3_gates.gate_data) ── route classes (t3_gates.route_classes, map side)
      └─ topogates.hierarchy.discover_hierarchy(carrier, D⁺, route_of=labels)
           └─ verify_hierarchy: every number re-derived independently of the hierarchy object
                └─ t3_hierarchy.json: depth per task and route, each segment's readout and
                   termination, each sub-gate's certificate

The claim (CLAIMS.md): "recursive re-application on inter-gate segments terminates (depth ≤ 2
observed) and every sub-gate carries its own segment certificate". The paper gives no
termination rule beyond "no persistent sub-neck above the elbow"; ours is documented in
``topogates.hierarchy`` (a survivor of the elbow, above the segment's permutation-null
noise-tail level C √(log n_ρ/n_ρ), re-found by 5 × 70% bootstraps), with a hard guard
``MAX_DEPTH`` = 3 (one level beyond the paper's observation; a guard stop is a finding).

Verdict (revised after issue #14; DESIGN.md "Verdicts"):

* the hierarchy is re-derived by :func:`verify_hierarchy` (pieces from the parent's radial
  band, the segment carrier's states and radial, the readout, the null, the bootstrap, the
  rule, the segment tree, each certificate recomputed on its own segment carrier with the
  T3.b separation function ``topogates.hierarchy.shell_separation``, which
  ``theorems.t3_gates.separation`` also uses). Any mismatch, or drift from the frozen
  registry → FAIL (the hierarchy is not what it says it is);
* a counted sub-gate whose certificate fails a check other than separation (elbow, noise
  level, gap) → FAIL;
* **separation is judged on the band reading, a choice** (:func:`band_rows`,
  ``topogates.hierarchy.band_separation``): clause (b) is a statement about continuous
  paths (its proof is the intermediate-value theorem), and a graph edge that steps over a
  segment shell thinner than its own radial span is not a continuous path avoiding the
  shell. The band at a sub-gate is [ρ_lo, ρ_lo + max(Δρ, L)), L = the longest radial span
  of the segment-carrier edges crossing ρ_lo. The registered certificate keeps the
  shell-width reading (``shell_separation`` on [ρ_lo, ρ_hi)), reported beside it
  ("shell-width reading"): on PointMaze medium its shells (e.g. Δρ = 0.0165 on
  medium/1) are thinner than thousands of edges and it fails by edges jumping the shell;
* a level-2 sub-gate (its segment's bounds are the main gates, independent of our rule)
  that counts and whose *band* does not separate → REFUTED, pinned and re-checked on a
  freshly rebuilt segment carrier; a deeper one → FAIL;
* segments stopped by the ``MAX_DEPTH`` guard → INCONCLUSIVE (cannot_discriminate):
  termination by the rule is not observed within the guard;
* otherwise the control decides: the same band test at every non-gate level of the same
  segment readouts. With L chosen so, the band separates at *every* level whose upper
  part reaches the goal set (the graph intermediate-value theorem), so the control is
  expected not to discriminate; then the narrowness reading (ours, as in T3.b.separation:
  the sub-gate's shell spread ranks in the lowest ``NULL_PERCENTILE`` of its segment's
  non-gate shells, with its own leave-one-out control) decides PASS, else INCONCLUSIVE
  (cannot_discriminate);
* the paper's "observed depth ≤ 2" is a reference, reported as agrees / differs (agrees iff
  every route's depth ≤ 2 and no guard stop), never a verdict by itself.

Both PointMaze backends (:func:`theorems.backends.on_backends`; issue 15): the same check on
OGBench's gate data (``theorems.t3_gates.GATE_EXP_OGBENCH``, registry
``ogbench_t3_hierarchy``, which decides) and on gymnasium-robotics' (``t3_hierarchy``).
"""
from __future__ import annotations

import numpy as np

from theorems.backends import backend_of, on_backends, registry_name, requires, with_backend
from theorems.claims import Evidence, claim, to_jsonable
from theorems.pointmaze_data import CARRIER_KW
from theorems.store import RegistryPayload, read_registry, registry_writer
from theorems.t3_gates import DISCRIMINATES_AT, NULL_PERCENTILE, null_control
from topogates.carrier import build_carrier, radial_coordinate
from topogates.gates import MARGINAL_READINGS, TIE_FACTOR, discover_gates
from topogates.hierarchy import (BOOT_REPS, NULL_REPS, band_separation, bootstrap_stability, certificate,
                                 counts, discover_hierarchy, gate_segments, noise_level, segment_pieces,
                                 shell_separation, state_radial)

__all__ = ["verify_hierarchy", "hierarchy_entry", "task_hierarchy", "band_rows", "marginal_readings",
           "band_positive_control", "MAX_DEPTH", "TASKS", "QUICK_TASKS"]

MAX_DEPTH = 3                      # hard guard: one level beyond the paper's "depth ≤ 2"
TASKS = tuple(f"medium/{t}" for t in (1, 2, 3, 4, 5))
QUICK_TASKS = ("medium/1",)        # --quick: one task (≈ 15 s)
SEED = 0                           # seed of the nulls and bootstraps (fixed, recorded)


# =========================================================================== running
def task_hierarchy(D, *, hierarchy=discover_hierarchy, discover=discover_gates, max_depth=MAX_DEPTH,
                   readout=None):
    """(hierarchy, labels, trajectories) of one PointMaze task (position carrier)."""
    import theorems.t3_gates as t3g
    labels, _ = t3g.route_classes(D["trajs"], D["geom"])
    trajs = [t[:, :2] for t in D["trajs"]]
    H = hierarchy(D["carrier"], trajs, route_of=labels, max_depth=max_depth, discover=discover,
                  build_kw=CARRIER_KW, min_class=t3g.MIN_CLASS, seed=SEED, readout=readout)
    return H, labels, trajs


# =========================================================================== verification
def _same_readout(a, b) -> bool:
    return ([g.bin for g in a.gates] == [g.bin for g in b.gates]
            and np.allclose([g.persistence for g in a.gates], [g.persistence for g in b.gates], rtol=1e-9, atol=1e-12)
            and (a.tau == b.tau or np.isclose(a.tau, b.tau, rtol=1e-9))
            and ((a.gap is None) == (b.gap is None)) and (a.gap is None or np.isclose(a.gap, b.gap, rtol=1e-9)))


def _same_cert(a: dict, b: dict) -> bool:
    if a is None or b is None:
        return a is b
    keys = ("persistence", "tau", "noise", "bootstrap", "bin", "passed")
    if any(not np.isclose(a[k], b[k], rtol=1e-9) if isinstance(a[k], float) else a[k] != b[k] for k in keys):
        return False
    return ((a["gap"] is None) == (b["gap"] is None)) and a["separation"] == b["separation"]


def verify_hierarchy(H, carrier, trajectories, labels, *, discover=discover_gates, build_kw=None,
                     separate=shell_separation) -> dict:
    """Re-derive every level of the hierarchy ``H`` (see the module docstring). Returns
    dict(problems=[...], certificates=[per counted sub-gate: path, level, recomputed
    certificate]). ``separate`` is the T3.b separation function the certificates use."""
    cfg = H.config
    max_depth, min_class, min_piece = cfg["max_depth"], cfg["min_class"], cfg["min_piece"]
    null_reps, boot_reps, seed = cfg.get("null_reps", NULL_REPS), cfg.get("boot_reps", BOOT_REPS), cfg["seed"]
    problems, certs = [], []
    ro = discover(carrier)
    if not _same_readout(ro, H.readout):
        problems.append("main readout differs from discover(carrier)")
    bins, min_pts = int(ro.config["bins"]), int(ro.config["min_pts"])
    radials = state_radial(carrier, trajectories)
    node_cls = labels[carrier.traj_id]
    for c in sorted(set(labels.tolist())):
        members = np.flatnonzero(labels == c)
        if members.size < min_class:
            continue
        rh = H.routes.get(int(c))
        if rh is None:
            problems.append(f"route {c}: missing")
            continue
        chain = sorted([g for g in ro.gates if np.sum(node_cls[g.nodes] == c) >= min_class],
                       key=lambda g: g.radius_lo)
        if [g.bin for g in chain] != [g.bin for g in rh.chain]:
            problems.append(f"route {c}: level-1 chain {[g.bin for g in rh.chain]} != {[g.bin for g in chain]}")
            continue
        trajs_c = [trajectories[i] for i in members]
        rad_c = [radials[i] for i in members]
        expect = gate_segments(chain, 1, (int(c),))
        if len(expect) != len(rh.segments):
            problems.append(f"route {c}: {len(rh.segments)} level-1 segments, expected {len(expect)}")
            continue
        for k, (seg, ex) in enumerate(zip(rh.segments, expect)):
            _verify_segment(seg, ex, trajs_c, rad_c, members, 1, problems, certs, dict(
                discover=discover, build_kw=build_kw or {}, max_depth=max_depth, min_class=min_class,
                min_piece=min_piece, bins=bins, min_pts=min_pts, null_reps=null_reps,
                boot_reps=boot_reps, seed=seed, separate=separate))
    return dict(problems=problems, certificates=certs)


def _verify_segment(seg, ex, parent_trajs, parent_radials, index_map, level, problems, certs, o):
    where = f"segment {seg.path}"
    if seg.path != ex.path or not np.allclose(seg.band, ex.band) or seg.level != level:
        problems.append(f"{where}: band/path/level {seg.band} {seg.level} != expected {ex.path} {ex.band} {level}")
        return
    pieces = segment_pieces(parent_trajs, parent_radials, *ex.band, min_piece=o["min_piece"])
    mapped = [(int(index_map[i]) if index_map is not None else i, a, b) for i, a, b in pieces]
    if [tuple(p) for p in seg.pieces] != mapped:
        problems.append(f"{where}: pieces are not the band's traversing pieces of the parent")
        return
    trajs = [parent_trajs[i][a:b] for i, a, b in pieces]
    n_states = sum(len(t) for t in trajs)
    small = len(pieces) < o["min_class"] or n_states < o["bins"] * o["min_pts"]
    if seg.carrier is None:
        if seg.termination != "data":
            problems.append(f"{where}: not read but termination={seg.termination!r}")
        elif not small:
            try:        # "not readable" must be true: the carrier cannot be built or read
                o["discover"](build_carrier(trajs, **o["build_kw"]))
                problems.append(f"{where}: enough data ({len(pieces)} pieces, {n_states} states) but not read")
            except ValueError:
                pass
        return
    if small:
        problems.append(f"{where}: read although it has too little data")
    car = seg.carrier
    # the segment carrier is built from the pieces (states, goal = the pieces' last states)
    try:
        st = np.stack([trajs[t][i] for t, i in zip(car.traj_id, car.time_index)])
        terminal = np.array([i == len(trajs[t]) - 1 for t, i in zip(car.traj_id, car.time_index)])
    except IndexError:
        problems.append(f"{where}: carrier nodes do not index the pieces")
        return
    if not np.array_equal(st, car.states) or car.config.get("n_states") != n_states:
        problems.append(f"{where}: the segment carrier is not built from the segment's pieces")
        return
    if not np.array_equal(np.flatnonzero(terminal), np.sort(car.goal_nodes)):
        problems.append(f"{where}: goal set is not the pieces' last states")
        return
    r, _ = radial_coordinate(car.graph, car.goal_nodes)
    if not np.allclose(r, car.radial, rtol=1e-9, atol=1e-12):
        problems.append(f"{where}: radial is not d_G to the segment's goal set")
        return
    sro = o["discover"](car)
    if not _same_readout(sro, seg.readout):
        problems.append(f"{where}: readout differs from discover(segment carrier)")
        return
    noise = noise_level(car, sro, reps=o["null_reps"], seed=[int(o["seed"]), 0, *map(int, seg.path)])
    if seg.noise is None or not np.isclose(noise["C"], seg.noise["C"], rtol=1e-9):
        problems.append(f"{where}: noise level differs from the permutation null")
    lb = sro.gates
    stab = bootstrap_stability(car, sro, lb, reps=o["boot_reps"], seed=[int(o["seed"]), 1, *map(int, seg.path)])
    cnt = [counts(g, sro, noise, s, o["boot_reps"]) for g, s in zip(lb, stab)]
    stored = {g["gate"].bin: g for g in seg.gates}
    if sorted(stored) != sorted(g.bin for g in lb):
        problems.append(f"{where}: gate list is not the readout's survivors")
    for g, s, c in zip(lb, stab, cnt):
        x = stored.get(g.bin)
        if x is None:
            continue
        if bool(x["counted"]) != c:
            problems.append(f"{where}: gate bin {g.bin} counted={x['counted']} but the rule says {c}")
        if c:
            cert = certificate(car, sro, g, noise, s, separate=o["separate"])
            certs.append(dict(path=list(seg.path), level=level + 1, bin=int(g.bin), certificate=cert))
            if not _same_cert(x["certificate"], cert):
                problems.append(f"{where}: certificate of bin {g.bin} differs from its recomputation "
                                "on the segment carrier")
    sub = [g for g, c in zip(lb, cnt) if c]
    want = "rule" if not sub else ("guard" if level >= o["max_depth"] else "split")
    if seg.termination != want:
        problems.append(f"{where}: termination={seg.termination!r}, the rule says {want!r}")
        return
    if want != "split":
        if seg.children:
            problems.append(f"{where}: has children although terminated ({want})")
        return
    expect = gate_segments(sub, level + 1, seg.path)
    if len(expect) != len(seg.children):
        problems.append(f"{where}: {len(seg.children)} children, expected {len(expect)}")
        return
    sub_rad = state_radial(car, trajs)
    for ch, exc in zip(seg.children, expect):
        _verify_segment(ch, exc, trajs, sub_rad, None, level + 1, problems, certs, o)


# =========================================================================== registry entry
def _band(b):
    return [float(b[0]), None if not np.isfinite(b[1]) else float(b[1])]


def _cert_json(c):
    return None if c is None else to_jsonable({k: v for k, v in c.items()})


def hierarchy_entry(H) -> dict:
    """JSON-able summary of a hierarchy (the registry's per-task value)."""
    routes = {}
    for rid, rh in H.routes.items():
        segs = []
        term = {"rule": 0, "data": 0, "guard": 0, "split": 0}
        for s in rh.walk():
            term[s.termination] += 1
            segs.append(dict(path=[int(v) for v in s.path], level=int(s.level), band=_band(s.band),
                             lower=s.lower, upper=s.upper, n_pieces=len(s.pieces),
                             n_nodes=None if s.carrier is None else int(s.carrier.n_nodes),
                             tau=None if s.readout is None or not np.isfinite(s.readout.tau) else float(s.readout.tau),
                             gap=None if s.readout is None or s.readout.gap is None else float(s.readout.gap),
                             noise_C=None if s.noise is None else float(s.noise["C"]),
                             termination=s.termination, reason=s.reason,
                             sub_gates=[dict(bin=int(g["gate"].bin), level=int(g["level"]),
                                             persistence=float(g["gate"].persistence),
                                             noise=float(s.noise["levels"][g["gate"].bin]),
                                             bootstrap=int(g["bootstrap"]), counted=bool(g["counted"]),
                                             certificate=_cert_json(g["certificate"]))
                                        for g in s.gates]))
        routes[str(rid)] = dict(n_traj=int(rh.n_traj), depth=int(rh.depth),
                                terminated_by_rule=bool(rh.terminated_by_rule), terminations=term,
                                chain=[dict(bin=int(g.bin), persistence=float(g.persistence),
                                            radius_lo=float(g.radius_lo), radius_hi=float(g.radius_hi),
                                            xy=[float(v) for v in g.xy]) for g in rh.chain],
                                segments=segs)
    return dict(routes=routes, skipped_routes={str(k): int(v) for k, v in H.skipped_routes.items()},
                max_depth=int(max((rh.depth for rh in H.routes.values()), default=0)))


_MEMO: dict = {}


def _run(ctx, tasks, hierarchy, discover, max_depth):
    import theorems.t3_gates as t3g
    data = t3g.gate_data(ctx)
    default = hierarchy is discover_hierarchy and discover is discover_gates
    out = {}
    for key in tasks:
        maze, t = key.split("/")
        memo = (str(ctx.cache_dir), backend_of(ctx), key, max_depth)
        if default and memo in _MEMO:
            out[key] = _MEMO[memo]
            continue
        D = data[(maze, int(t))]
        ctx.log(f"T3.hierarchy ({backend_of(ctx)}): {key}")
        H, labels, trajs = task_hierarchy(D, hierarchy=hierarchy, discover=discover, max_depth=max_depth)
        out[key] = (H, labels, trajs, D)
        if default:
            _MEMO[memo] = out[key]
    return out


# =========================================================================== registry
@registry_writer("t3_hierarchy", description="T3.hierarchy: recursive gate hierarchy on PointMaze medium (position carrier)")
def write_t3_hierarchy(ctx):
    from theorems.t3_gates import gate_experiment
    res = _run(ctx, TASKS, discover_hierarchy, discover_gates, MAX_DEPTH)
    values = {k: hierarchy_entry(H) for k, (H, _, _, _) in res.items()}
    any_H = next(iter(res.values()))[0]
    return RegistryPayload(values=dict(tasks=values),
                           config=dict(experiment=gate_experiment(ctx).key(),
                                       tasks=list(TASKS), max_depth=MAX_DEPTH, carrier=CARRIER_KW,
                                       hierarchy={k: v for k, v in any_H.config.items() if k != "build_kw"},
                                       discover="topogates.gates.discover_gates(defaults)"),
                           seeds=[SEED], data_sha256={k: D["sha"] for k, (_, _, _, D) in res.items()},
                           tolerances={})


@registry_writer("ogbench_t3_hierarchy", description="T3.hierarchy on OGBench's PointMaze medium (the paper's environment; position carrier)")
@requires("ogbench")
def write_ogbench_t3_hierarchy(ctx):
    """``t3_hierarchy`` on OGBench's PointMaze (the D⁺ and carriers of ``GATE_EXP_OGBENCH``)."""
    return write_t3_hierarchy(with_backend(ctx, "ogbench"))


def _registry(ctx) -> str:
    return registry_name("t3_hierarchy", backend_of(ctx))


def registry_diff(ctx, entries: dict):
    """The frozen per-task entries of ``t3_hierarchy`` against the live ones (every field:
    depths, segment readouts, noise levels, sub-gates and their certificates) for the tasks
    this run computed, under the registry's tolerances and float round-off."""
    from theorems.rederive import as_registry_json, compare_at, with_float_tol
    doc = read_registry(_registry(ctx), registry_dir=ctx.registry_dir)
    return compare_at(doc.values, ("tasks",), as_registry_json(entries, doc.path),
                      with_float_tol(doc.tolerances))


def _drift(ctx, values: dict) -> list:
    """Tasks whose live depth / counted sub-gates differ from the frozen registry."""
    try:
        doc = read_registry(_registry(ctx), registry_dir=ctx.registry_dir)
    except Exception as e:  # noqa: BLE001 - a missing registry is reported, not fatal
        return [f"registry unreadable: {e}"]

    def sig(entry):
        return {rid: (r["depth"], [(tuple(s["path"]), g["bin"]) for s in r["segments"]
                                   for g in s["sub_gates"] if g["counted"]])
                for rid, r in entry["routes"].items()}
    bad = []
    for k, v in values.items():
        f = doc.values["tasks"].get(k)
        if f is None or sig(f) != sig(v):
            bad.append(k)
    return bad


# =========================================================================== band reading
def band_rows(H, *, separate=band_separation) -> dict:
    """The band reading of clause (b) (issue #14; ``topogates.hierarchy.band_separation``)
    for every counted sub-gate of ``H`` on its own segment carrier, and its control: the same
    band test at every non-gate level of the same segment readouts (each shell edge ρ_lo of a
    bin that is no survivor's bin, outside the trivial zones, holding ≥ the readout's
    ``min_pts`` nodes). Returns dict(gates=[rows], null=[rows]); a row carries path, level,
    bin and the band_separation fields; gate rows also the spread percentile of the shell
    among the null shells of the same segment."""
    from theorems.t3_gates import null_percentile
    gates, null = [], []
    for s in H.walk():
        if not s.counted or s.carrier is None:
            continue
        car, ro = s.carrier, s.readout
        edges = np.asarray(ro.edges, float)
        skip = {int(g.bin) for g in ro.gates} | {int(b) for b in ro.zones["goal_bins"]} \
            | {int(b) for b in ro.zones["start_bins"]}
        seg_null = []
        for i in range(edges.size - 1):
            if i in skip:
                continue
            n_i = int(np.sum((car.radial >= edges[i]) & (car.radial < edges[i + 1])))
            if n_i < int(ro.config["min_pts"]):
                continue
            seg_null.append(dict(path=list(s.path), level=int(s.level) + 1, bin=i,
                                 **separate(car, float(edges[i]), float(edges[i + 1]))))
        null += seg_null
        for g in s.counted:
            gg = g["gate"]
            row = dict(path=list(s.path), level=int(g["level"]), bin=int(gg.bin),
                       **separate(car, float(gg.radius_lo), float(gg.radius_hi)))
            row["shell_separated"] = None if g["certificate"] is None else \
                bool(g["certificate"]["separation"]["separated"])
            row["spread_percentile"] = null_percentile(row["spread"], [x["spread"] for x in seg_null])
            row["n_null"] = len(seg_null)
            gates.append(row)
    return dict(gates=gates, null=null)


# =========================================================================== marginal readings / controls
def marginal_readings(res: dict) -> dict:
    """The marginal rule (``topogates.gates.elbow_tied``) is not used by the hierarchy: every
    main survivor is a chain link and a sub-gate counts by the recursion's own rule
    (survivor, above the noise level, bootstrap-stable; ``topogates.hierarchy.counts``).
    Reported beside the verdict: per reading of ``MARGINAL_READINGS``, the main-chain links
    that are load-bearing and the counted sub-gates that are elbow-tied marginals of their
    segment readout."""
    out = {}
    for name, (rule, tf) in MARGINAL_READINGS.items():
        links = lb_links = sub = tied = 0
        for k, (H, _, _, _) in res.items():
            m = dict(zip([g.bin for g in H.readout.gates], H.readout.marginal_under(rule, tf)))
            for rh in H.routes.values():
                links += len(rh.chain)
                lb_links += sum(not m.get(g.bin, False) for g in rh.chain)
            for s in H.walk():
                if not s.counted or s.readout is None:
                    continue
                sm = dict(zip([g.bin for g in s.readout.gates], s.readout.marginal_under(rule, tf)))
                sub += len(s.counted)
                tied += sum(bool(sm.get(g["gate"].bin, False)) for g in s.counted)
        out[name] = {"main-chain links load-bearing": f"{lb_links}/{links}",
                     "counted sub-gates elbow-tied": f"{tied}/{sub}"}
    return out


def band_positive_control(n_rows: list) -> dict:
    """Positive control: the band test at the non-gate levels of the same segment readouts,
    where it holds by construction (the band is at least as wide as every edge crossing its
    lower level: the graph intermediate-value theorem); discriminates iff it holds there."""
    tested = [x for x in n_rows if x["reach_before"] > 0]
    ok = sum(bool(x["separated"]) for x in tested)
    return {"what": "positive control (the claim is not a PASS): the same band test at every non-gate level of the "
                    "same segment readouts, where it separates by construction (no edge spans the band); a failure "
                    "at a sub-gate is an artefact of the test unless it holds there",
            "result": f"{ok}/{len(tested)} non-gate segment levels separate",
            "discriminates": bool(tested) and ok == len(tested)}


NO_CHEAP_POSITIVE = {"what": "no cheap positive control for the re-derivation itself: a hierarchy right by construction "
                             "needs a fresh recursion (minutes per task on two shared cores), so this FAIL (the "
                             "hierarchy is not what its readout, rule and certificates re-derive) stands on its own",
                     "result": None, "discriminates": False}


# =========================================================================== claim
@claim("T3.hierarchy", kind="E", paper="sec:method-recursion, alg:discovery line 6",
       statement="recursive re-application of the readout on inter-gate segments terminates (depth ≤ 2 observed) and every sub-gate carries its own segment certificate",
       code=("topogates.hierarchy.discover_hierarchy", "topogates.gates.discover_gates",
             "theorems.t3_hierarchy.verify_hierarchy"),
       registry="t3_hierarchy", reference={"max depth": 2}, tolerance={"max depth": 0},
       tolerance_reason="the paper prints an observed bound (depth ≤ 2); agreement = every route's depth ≤ 2",
       depends=("T3.b.separation",),
       node="sec:method-recursion", proof_uses=("thm:t3-app",))
@on_backends
def t3_hierarchy(ctx, *, hierarchy=discover_hierarchy, discover=discover_gates, tasks=None,
                 max_depth=MAX_DEPTH):
    if max_depth < 1:
        raise ValueError("max_depth: must be >= 1")
    tasks = (QUICK_TASKS if ctx.quick else TASKS) if tasks is None else tuple(tasks)
    for k in tasks:
        if k not in TASKS:
            raise ValueError(f"tasks: unknown task {k!r}; known {TASKS}")
    default = hierarchy is discover_hierarchy and discover is discover_gates
    res = _run(ctx, tasks, hierarchy, discover, max_depth)
    per, problems, bad_certs, level1_bad = {}, [], [], []
    for k, (H, labels, trajs, D) in res.items():
        v = verify_hierarchy(H, D["carrier"], trajs, labels, discover=discover, build_kw=CARRIER_KW)
        problems += [f"{k}: {p}" for p in v["problems"]]
        entry = hierarchy_entry(H)
        for c in v["certificates"]:
            if not c["certificate"]["passed"]:
                row = dict(task=k, route=int(c["path"][0]), path=c["path"], level=c["level"], bin=c["bin"],
                           **{f: c["certificate"][f] for f in ("persistence", "tau", "gap", "noise", "bootstrap",
                                                                "xy", "radius_lo", "radius_hi")},
                           checks=c["certificate"]["checks"], separation=c["certificate"]["separation"])
                bad_certs.append(row)
                if c["level"] == 2:
                    level1_bad.append(row)
        per[k] = dict(depth={rid: r["depth"] for rid, r in entry["routes"].items()},
                      terminations={rid: r["terminations"] for rid, r in entry["routes"].items()},
                      sub_gates=len(v["certificates"]),
                      passing_certificates=sum(c["certificate"]["passed"] for c in v["certificates"]),
                      skipped_routes=entry["skipped_routes"], entry=entry)
    depths = [d for p in per.values() for d in p["depth"].values()]
    guard = sum(t["guard"] for p in per.values() for t in p["terminations"].values())
    n_sub = sum(p["sub_gates"] for p in per.values())
    n_ok = sum(p["passing_certificates"] for p in per.values())
    drift = _drift(ctx, {k: p["entry"] for k, p in per.items()}) if default else []
    from theorems.rederive import mismatch_evidence, stamp
    stored = "not compared (injected hierarchy or discover)"
    if default:
        rdiff = registry_diff(ctx, {k: p["entry"] for k, p in per.items()})
        how = f"the per-task entries of {', '.join(per)} recomputed live"
        if not rdiff.ok:
            import dataclasses
            return dataclasses.replace(
                mismatch_evidence(rdiff, registry=_registry(ctx), how=how,
                                  tried=f"{len(per)} task(s) recomputed against the frozen registry"),
                control=NO_CHEAP_POSITIVE)
        stored = stamp(rdiff, how=how) + ("" if len(per) == len(TASKS) else
                                          f"; the other {len(TASKS) - len(per)} task(s) are not recomputed "
                                          "in this run (quick mode: one task; their frozen entries are "
                                          "not read by this claim)")
    max_d = max(depths, default=0)
    by_level: dict = {}
    for k, (H, _, _, _) in res.items():
        for s in H.walk():
            for g in s.counted:
                ok = g["certificate"] is not None and g["certificate"]["passed"]
                n, m = by_level.get(str(g["level"]), (0, 0))
                by_level[str(g["level"])] = (n + ok, m + 1)
    readings = marginal_readings(res)
    measured = {"max depth": max_d, "depth per task/route": {k: p["depth"] for k, p in per.items()},
                "marginal readings (not used by the recursion)":
                    {n: f"{x['main-chain links load-bearing']} main links load-bearing, "
                        f"{x['counted sub-gates elbow-tied']} counted sub-gates elbow-tied" for n, x in readings.items()},
                "segments stopped by the guard": guard,
                "sub-gates with a passing certificate": f"{n_ok}/{n_sub}",
                "passing certificates by level": {lv: f"{a}/{b}" for lv, (a, b) in sorted(by_level.items())},
                "verification problems": len(problems), "registry drift": drift,
                "stored values": stored}
    tried = (f"{len(per)} task(s) ({', '.join(per)}), {sum(len(p['depth']) for p in per.values())} route classes, "
             f"max_depth guard {max_depth}")
    ref = dict(reference={"max depth": 2}, tolerance={"max depth": 0},
               agrees=bool(depths) and max_d <= 2 and guard == 0)
    details = {"per_task": {k: {f: v for f, v in p.items() if f != "entry"} for k, p in per.items()},
               "problems": problems[:50], "failing_certificates": bad_certs[:50],
               "marginal_readings": readings,
               "marginal_note": "not used by this claim: the hierarchy chains every main survivor and counts a "
                                "sub-gate by its own rule (topogates.hierarchy.counts); elbow_tied, rule 'tie', "
                                f"tie_factor {TIE_FACTOR}, is reported beside it"}
    if problems or drift:
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=NO_CHEAP_POSITIVE,
                        explanation="the hierarchy is not what its own readout, rule and certificates "
                                    "re-derive (or the live hierarchy drifted from the frozen registry)", **ref)
    # ---- the band reading (issue #14): the certificate's shell test is kept as registered
    # (its `separated` check is the shell-width reading, reported); the verdict uses the band
    bands = {k: band_rows(H) for k, (H, _, _, _) in res.items()}
    g_rows = [dict(task=k, **x) for k, b in bands.items() for x in b["gates"]]
    n_rows = [dict(task=k, **x) for k, b in bands.items() for x in b["null"]]
    tested = [x for x in g_rows if x["reach_before"] > 0]
    band_ok = [x for x in tested if x["separated"]]
    n_tested = [x for x in n_rows if x["reach_before"] > 0]
    n_sep = sum(x["separated"] for x in n_tested)
    frac = n_sep / len(n_tested) if n_tested else None
    sep_control = {"what": "the same band test at every non-gate level of the same segment readouts "
                           "(no survivor's bin, outside the trivial zones)",
                   "result": f"{n_sep}/{len(n_tested)} non-gate segment levels separate",
                   "discriminates": bool(frac is not None and frac <= DISCRIMINATES_AT)}
    by_seg: dict = {}
    for x in n_rows:
        by_seg.setdefault((x["task"], tuple(x["path"])), []).append(x["spread"])
    pcts = [x["spread_percentile"] for x in tested]
    narrow = sum(q is not None and q <= NULL_PERCENTILE for q in pcts)
    ctl = [null_control(v) for v in by_seg.values()]
    c_n, c_pass = sum(c["n"] for c in ctl), sum(c["passing"] for c in ctl)
    narrow_control = {"what": f"the narrowness rule (shell spread percentile ≤ {NULL_PERCENTILE}) applied, "
                              "leave-one-out, to each non-gate shell against its segment's other non-gate shells",
                      "result": f"{c_pass}/{c_n} non-gate shells pass",
                      "discriminates": bool(c_n and c_pass / c_n <= DISCRIMINATES_AT)}
    shell_ok = sum(bool(x["shell_separated"]) for x in g_rows)
    known = [q for q in pcts if q is not None]
    measured.update({
        "sub-gates separated (band reading)": f"{len(band_ok)}/{len(tested)}",
        "sub-gates separated (shell-width reading, registered certificate)": f"{shell_ok}/{len(g_rows)}",
        "non-gate segment levels separated (band)": sep_control["result"],
        "narrow (shell spread pct ≤ %.2f)" % NULL_PERCENTILE: f"{narrow}/{len(tested)}",
        "median sub-gate spread percentile": None if not known else round(float(np.median(known)), 3)})
    positive = band_positive_control(n_rows)
    details.update(band_rows=g_rows, band_null_rows_sample=n_rows[:100],
                   narrowness_control=narrow_control, band_control=sep_control, positive_control=positive)
    other_bad = [c for c in bad_certs if not all(v for f, v in c["checks"].items() if f != "separated")]
    if other_bad:
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=positive,
                        explanation="a counted sub-gate's certificate fails a check other than separation "
                                    "(elbow, noise level or gap)", **ref)
    band_bad = [x for x in tested if not x["separated"]]
    if band_bad:
        lvl2 = [x for x in band_bad if x["level"] == 2]
        if lvl2 and default:
            pin = lvl2[0]
            recheck = _recheck(res[pin["task"]], pin)
            return Evidence(passed=False, refuted=bool(recheck["rechecked"]), measured=measured, tried=tried,
                            counterexample={**to_jsonable(pin), **recheck}, control=positive,
                            explanation="A sub-neck of a segment between two main gates counts by the rule, yet "
                                        "removing a radial band at its level at least as wide as every edge "
                                        "crossing that level does not separate the segment's upper part from its "
                                        "goal set: the recursive gate does not carry the T3 (b) certificate on "
                                        "the continuous-path reading.",
                            details=details, **ref)
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=positive,
                        explanation="a sub-gate's band separation fails", **ref)
    if not tested:
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=positive,
                        inconclusive={"category": "premise", "reason": "no counted sub-gate whose segment's "
                                                                       "upper part reaches its goal set"}, **ref)
    depth_note = (f"observed depth {max_d} (paper: ≤ 2): {'agrees' if ref['agrees'] else 'differs'}")
    if guard:
        return Evidence(passed=False, measured=measured, tried=tried, details=details, control=sep_control,
                        inconclusive={"category": "cannot_discriminate",
                                      "reason": f"{guard} segment(s) still hold a counted sub-neck at the "
                                                f"max_depth={max_depth} guard, so termination by the rule is not "
                                                f"observed within the guard ({depth_note}); the band separation "
                                                f"holds at {len(band_ok)}/{len(tested)} sub-gates (shell-width "
                                                f"reading {shell_ok}/{len(g_rows)}) as at {sep_control['result']} "
                                                f"(no discrimination); narrowness (ours) "
                                                f"{narrow}/{len(tested)}"}, **ref)
    if sep_control["discriminates"]:
        return Evidence(passed=True, measured=measured, tried=tried, control=sep_control, details=details,
                        explanation=depth_note, **ref)
    if narrow == len(tested) and narrow_control["discriminates"]:
        return Evidence(passed=True, measured=measured, tried=tried, control=narrow_control, details=details,
                        explanation="band separation holds at every level (intermediate-value theorem); the PASS "
                                    "rests on the narrowness reading (ours): every sub-gate's cross-section ranks in "
                                    f"the narrowest quarter of its segment's non-gate shells; {depth_note}", **ref)
    reason = (f"on the band reading separation is the graph form of the intermediate-value theorem: "
              f"{sep_control['result']} as {len(band_ok)}/{len(tested)} sub-gates do (shell-width reading: "
              f"{shell_ok}/{len(g_rows)}, edges jump the thin shells); the gate-specific narrowness reading (ours) "
              f"holds for {narrow}/{len(tested)} sub-gates (median spread percentile "
              f"{measured['median sub-gate spread percentile']} among the segment's non-gate shells; rule ≤ "
              f"{NULL_PERCENTILE} for every sub-gate); {depth_note}")
    return Evidence(passed=False, measured=measured, tried=tried, control=sep_control, details=details,
                    inconclusive={"category": "cannot_discriminate", "reason": reason}, **ref)


def _recheck(run, pin) -> dict:
    """Rebuild the pinned sub-gate's segment carrier from scratch (the level-1 segment's
    pieces) and recompute its readout, null, bootstrap and separation."""
    H, labels, trajs, D = run
    rh = H.routes[pin["route"]]
    seg = next(s for s in rh.walk() if list(s.path) == pin["path"])
    car = build_carrier([trajs[i][a:b] for i, a, b in seg.pieces], **CARRIER_KW)
    ro = discover_gates(car)
    g = next((x for x in ro.gates if x.bin == pin["bin"]), None)
    if g is None:
        return dict(rechecked=False, recheck="the sub-gate is not a survivor of the rebuilt segment")
    noise = noise_level(car, ro, reps=H.config["null_reps"], seed=[H.config["seed"], 0, *seg.path])
    st = bootstrap_stability(car, ro, [g], reps=H.config["boot_reps"], seed=[H.config["seed"], 1, *seg.path])[0]
    ok = counts(g, ro, noise, st, H.config["boot_reps"])
    sep = band_separation(car, g.radius_lo, g.radius_hi)
    return dict(rechecked=bool(ok and sep["reach_before"] > 0 and not sep["separated"]), recheck_counts=bool(ok),
                recheck_separation=sep)
