"""T3.hierarchy: the recursive topological gate hierarchy on PointMaze medium
(``sec:method-recursion``, Algorithm ``alg:discovery`` line 6).

Pipeline::

    D⁺ + position carrier (theorems.t3_gates._data) ── route classes (t3_gates.route_classes, map side)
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

Verdict:

* the hierarchy is re-derived by :func:`verify_hierarchy` (pieces from the parent's radial
  band, the segment carrier's states and radial, the readout, the null, the bootstrap, the
  rule, the segment tree, each certificate recomputed on its own segment carrier with the
  T3.b separation function ``topogates.hierarchy.shell_separation``, which
  ``theorems.t3_gates.separation`` also uses). Any mismatch → FAIL (the hierarchy is not
  what it says it is);
* a sub-gate found in a level-1 segment (whose bounds are the main gates, independent of
  our rule) that counts by the rule but whose certificate fails → REFUTED, pinned and
  re-checked on a freshly rebuilt segment carrier (with the default implementations);
* a recursion stopped by the guard, or any other failing certificate → FAIL;
* otherwise PASS; the paper's "observed depth ≤ 2" is a reference (agrees iff every
  route's depth ≤ 2).
"""
from __future__ import annotations

import numpy as np

from theorems.claims import Evidence, claim, to_jsonable
from theorems.store import RegistryPayload, read_registry, registry_writer
from theorems.t5_cascade import CARRIER_KW
from topogates.carrier import build_carrier, radial_coordinate
from topogates.gates import discover_gates
from topogates.hierarchy import (BOOT_REPS, NULL_REPS, _segments, bootstrap_stability, certificate,
                                 counts, discover_hierarchy, noise_level, segment_pieces,
                                 shell_separation, state_radial)

__all__ = ["verify_hierarchy", "hierarchy_entry", "task_hierarchy", "MAX_DEPTH", "TASKS", "QUICK_TASKS"]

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
        expect = _segments(chain, 1, (int(c),))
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
    expect = _segments(sub, level + 1, seg.path)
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
    data = t3g._data(ctx)
    default = hierarchy is discover_hierarchy and discover is discover_gates
    out = {}
    for key in tasks:
        maze, t = key.split("/")
        memo = (str(ctx.cache_dir), key, max_depth)
        if default and memo in _MEMO:
            out[key] = _MEMO[memo]
            continue
        D = data[(maze, int(t))]
        ctx.log(f"T3.hierarchy: {key}")
        H, labels, trajs = task_hierarchy(D, hierarchy=hierarchy, discover=discover, max_depth=max_depth)
        out[key] = (H, labels, trajs, D)
        if default:
            _MEMO[memo] = out[key]
    return out


# =========================================================================== registry
@registry_writer("t3_hierarchy", description="T3.hierarchy: recursive gate hierarchy on PointMaze medium (position carrier)")
def write_t3_hierarchy(ctx):
    res = _run(ctx, TASKS, discover_hierarchy, discover_gates, MAX_DEPTH)
    values = {k: hierarchy_entry(H) for k, (H, _, _, _) in res.items()}
    any_H = next(iter(res.values()))[0]
    return RegistryPayload(values=dict(tasks=values),
                           config=dict(tasks=list(TASKS), max_depth=MAX_DEPTH, carrier=CARRIER_KW,
                                       hierarchy={k: v for k, v in any_H.config.items() if k != "build_kw"},
                                       discover="topogates.gates.discover_gates(defaults)"),
                           seeds=[SEED], data_sha256={k: D["sha"] for k, (_, _, _, D) in res.items()},
                           tolerances={})


def registry_diff(ctx, entries: dict):
    """The frozen per-task entries of ``t3_hierarchy`` against the live ones (every field:
    depths, segment readouts, noise levels, sub-gates and their certificates) for the tasks
    this run computed, under the registry's tolerances and float round-off."""
    from theorems.rederive import as_registry_json, compare_at, with_float_tol
    doc = read_registry("t3_hierarchy", registry_dir=ctx.registry_dir)
    return compare_at(doc.values, ("tasks",), as_registry_json(entries, doc.path),
                      with_float_tol(doc.tolerances))


def _drift(ctx, values: dict) -> list:
    """Tasks whose live depth / counted sub-gates differ from the frozen registry."""
    try:
        doc = read_registry("t3_hierarchy", registry_dir=ctx.registry_dir)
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


# =========================================================================== claim
@claim("T3.hierarchy", kind="E", paper="sec:method-recursion, alg:discovery line 6",
       statement="recursive re-application of the readout on inter-gate segments terminates (depth ≤ 2 observed) and every sub-gate carries its own segment certificate",
       code=("topogates.hierarchy.discover_hierarchy", "topogates.gates.discover_gates",
             "theorems.t3_hierarchy.verify_hierarchy"),
       registry="t3_hierarchy", reference={"max depth": 2}, tolerance={"max depth": 0},
       tolerance_reason="the paper prints an observed bound (depth ≤ 2); agreement = every route's depth ≤ 2",
       depends=("T3.b.separation",))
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
            return mismatch_evidence(rdiff, registry="t3_hierarchy", how=how,
                                     tried=f"{len(per)} task(s) recomputed against the frozen registry")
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
    measured = {"max depth": max_d, "depth per task/route": {k: p["depth"] for k, p in per.items()},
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
               "problems": problems[:50], "failing_certificates": bad_certs[:50]}
    if problems or drift:
        return Evidence(passed=False, measured=measured, tried=tried, details=details,
                        explanation="the hierarchy is not what its own readout, rule and certificates "
                                    "re-derive (or the live hierarchy drifted from the frozen registry)", **ref)
    if level1_bad and default:
        pin = level1_bad[0]
        recheck = _recheck(res[pin["task"]], pin)
        return Evidence(passed=False, refuted=bool(recheck["rechecked"]), measured=measured, tried=tried,
                        counterexample={**to_jsonable(pin), **recheck},
                        explanation="A sub-neck of a segment between two main gates survives the elbow, "
                                    "exceeds the segment's noise-tail level and is re-found by every "
                                    "bootstrap, yet its shell does not separate the segment's upper part from "
                                    "its lower gate region on the segment carrier (edges of the carrier jump "
                                    "over the thin segment shell): the recursive gate does not carry the "
                                    "T3 (b) certificate that sec:method-recursion attributes to it.",
                        details=details, **ref)
    passed = bool(per) and guard == 0 and not bad_certs
    return Evidence(passed=passed, measured=measured, tried=tried, details=details,
                    explanation="" if passed else ("the recursion was stopped by the max_depth guard (no "
                                                   "termination by the rule observed)" if guard else
                                                   "a sub-gate's certificate fails"), **ref)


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
    sep = shell_separation(car, g.radius_lo, g.radius_hi)
    return dict(rechecked=bool(ok and not sep["separated"]), recheck_counts=bool(ok),
                recheck_separation=sep)
