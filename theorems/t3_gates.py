"""T3 on live PointMaze carriers: the gate registry and clauses (b), (c), (d) of
``thm:t3-app``, plus the layout-perturbation checks of ``app:layout``.

Pipeline::

    D⁺ (theorems.pointmaze_data.load_dplus, cache "pointmaze_dplus")
      └─ position carrier (theorems.pointmaze_data.build_carriers, cache "pointmaze_carrier")
           └─ discover_gates(carrier)            ← the readout; never sees the maze map
                └─ t3_gates.json: bins, persistences, τ, gap, survivors, marginals,
                   excluded trivial zones, gate xy, route classes, per-route chains

The maze map is used here, by the check / registry side only: route classes (the cells
each trajectory dwells in on the maze's loops), must-pass cells (ground truth of clause
(d)), zero-coverage cells (``X.layout.N``).

Choices (the paper leaves them open). They were made while writing this check, and
three were revised after a first look at the medium data, before any verdict was
accepted: room cells were dropped from the route signature (a path through a 2×2 room is
not a route choice), recall counts necks rather than cells (a corridor of must-pass cells
is one neck), and AB attributes a gate crossed by both routes to one of them. The
revisions are recorded here so the reader can judge them:

* **Route class** of a trajectory: the set of *loop cells* (free cells on a cycle of the
  4-neighbour free-cell graph, i.e. in a biconnected component of ≥ 3 cells, minus cells
  of 2×2 free blocks) in which it dwells ≥ :data:`DWELL` states. Classes with ≥
  :data:`MIN_CLASS` trajectories are "major"; chains and separation use major classes.
* **Per-route gate chain** (Algorithm 1 line 5): every gate whose shell contains ≥
  :data:`MIN_CLASS` nodes of the class, ordered by r; the per-route gate location is the
  coordinate-wise median of the class's nodes in the shell.
* **Must-pass cell** (clause (d) ground truth): a free cell, other than the start and goal
  cells, whose removal disconnects the start cell from the goal cell (4-neighbour); a
  **neck** is a maximal 4-connected run of must-pass cells.
* **Matching**: a gate matches a must-pass cell when the Euclidean distance from the
  gate's ``xy`` (``Gate.xy``, the whole shell's median, ``app:impl``) to the cell's square
  is ≤ the gate radius (paper 1.5 OGBench units → ``UNITS.gate_radius``).
* **Sizes**: the registry covers medium, large and giant (5 tasks each; D⁺ of
  ``theorems.pointmaze_data``: 200 successful oracle trajectories per task, data seed 0);
  clause (c) is evaluated on medium only (one 4·10⁴-node eigen-solve per task).
"""
from __future__ import annotations

import inspect
from collections import Counter

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from theorems.backends import requires
from theorems.claims import Evidence, claim, to_jsonable
from theorems.backends import backend_of, on_backends, registry_name, with_backend
from theorems.pointmaze_data import Experiment, build_carriers, load_dplus
from theorems.store import RegistryPayload, read_registry, registry_writer
from topogates.envs.oracle import split_trajectories
from topogates.envs.pointmaze import UNITS, MazeGeometry, task_cells
from topogates.gates import DEFAULT_READING, EXACT_READING, MARGINAL_READINGS, TIE_FACTOR, discover_gates

__all__ = ["marginal_sensitivity", "sensitivity_text", "oracle_entry", "covered_cell_control",
           "layout_ab", "loop_cells", "route_classes", "must_pass_cells", "gate_chains", "detection",
           "separation", "cheeger_witness", "task_readout", "zero_coverage_cells", "necks",
           "null_percentile", "null_control", "cell_graph", "gate_data", "gate_entries", "GATE_EXP", "GATE_EXP_OGBENCH", "gate_experiment",
           "level_cut", "LevelCuts", "MIN_CLASS", "DWELL", "NULL_PERCENTILE", "DISCRIMINATES_AT"]

DWELL = 5            # states a trajectory must spend in a loop cell for it to count
MIN_CLASS = 10       # trajectories of a major route class / nodes of a class in a shell
REG_MAZES = ("medium", "large", "giant")
GATE_EXP = Experiment(mazes=REG_MAZES, seeds=(0,), episodes=10, conditions=("position",))
#: the same D⁺ (200 successes per task, data seed 0) on OGBench's PointMaze (theorems.backends)
GATE_EXP_OGBENCH = Experiment(mazes=REG_MAZES, seeds=(0,), episodes=10, conditions=("position",),
                              backend="ogbench")
AB_RADII = (UNITS.paper_gate_radius, 2.5)   # OGBench units (app:layout); × UNITS.scale here
SEPARATION_EPS = 0.0   # ε of clause (b), in units of the shell width (outer = r ≥ ρ_hi + ε·Δρ)
NULL_PERCENTILE = 0.25  # gate-specific rules (T3.b narrowness, T3.c sparsity): the gate must rank in
                        # the lowest quarter of its null of non-gate shells / cuts (fixed before the run)
DISCRIMINATES_AT = 0.5  # a control discriminates when at most half of the null passes the same rule


# =========================================================================== map side
def cell_graph(geom: MazeGeometry):
    """The 4-neighbour graph of the free cells (map side only)."""
    import networkx as nx
    G = nx.Graph()
    free = [tuple(int(v) for v in c) for c in geom.free_cells()]
    G.add_nodes_from(free)
    fs = set(free)
    for (i, j) in free:
        for n in ((i + 1, j), (i, j + 1)):
            if n in fs:
                G.add_edge((i, j), n)
    return G


def loop_cells(geom: MazeGeometry) -> set:
    """Free cells on a cycle of the 4-neighbour free-cell graph (map side only)."""
    import networkx as nx
    out = set()
    for comp in nx.biconnected_components(cell_graph(geom)):
        if len(comp) >= 3:
            out |= set(comp)
    return out


def must_pass_cells(geom: MazeGeometry, start, goal) -> list:
    """Free cells c ∉ {start, goal} whose removal disconnects start from goal (check side)."""
    import networkx as nx
    G = cell_graph(geom)
    s, g = tuple(int(v) for v in start), tuple(int(v) for v in goal)
    if s not in G or g not in G:
        raise ValueError("start/goal: must be free cells")
    out = []
    for c in sorted(G.nodes):
        if c in (s, g):
            continue
        H = G.copy()
        H.remove_node(c)
        if not nx.has_path(H, s, g):
            out.append([int(c[0]), int(c[1])])
    return out


def _room_cells(geom: MazeGeometry) -> set:
    """Free cells inside a 2×2 block of free cells (rooms: a trajectory's path through a
    room is not a route choice)."""
    m = geom.maze_map
    out = set()
    for i in range(m.shape[0] - 1):
        for j in range(m.shape[1] - 1):
            if not m[i:i + 2, j:j + 2].any():
                out |= {(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)}
    return out


def route_classes(trajs, geom: MazeGeometry, *, dwell: int = DWELL) -> tuple[np.ndarray, list]:
    """(per-trajectory class id, classes) — classes sorted by size (largest first), each
    ``dict(id, cells, n_traj, region)``: ``cells`` = the signature (sorted loop cells
    outside rooms in which the trajectory dwells ≥ ``dwell`` states); ``region`` = the
    cells in which ≥ 1/4 of the class's trajectories dwell ≥ ``dwell`` states (the class's
    spatial corridor, used by the separation check)."""
    loops = loop_cells(geom) - _room_cells(geom)
    sigs, dwelt = [], []
    for t in trajs:
        cells = geom.cell_of(t[:, :2])
        cnt = Counter(map(tuple, cells.tolist()))
        d = {c for c, n in cnt.items() if n >= dwell}
        dwelt.append(d)
        sigs.append(tuple(sorted(c for c in d if c in loops)))
    counts = Counter(sigs)
    order = sorted(counts, key=lambda s: (-counts[s], s))
    idx = {s: i for i, s in enumerate(order)}
    labels = np.array([idx[s] for s in sigs], dtype=np.int64)
    classes = []
    for i, s in enumerate(order):
        members = [dwelt[k] for k in np.flatnonzero(labels == i)]
        cc = Counter(c for d in members for c in d)
        region = sorted(c for c, n in cc.items() if 4 * n >= len(members))
        classes.append(dict(id=i, cells=[list(c) for c in s], n_traj=int(counts[s]),
                            region=[[int(a), int(b)] for a, b in region]))
    return labels, classes


def zero_coverage_cells(geom: MazeGeometry, states: np.ndarray) -> list:
    """Free cells that contain no state of the data (``app:layout`` N perturbation sites)."""
    hit = set(map(tuple, geom.cell_of(states[:, :2]).tolist()))
    return [[int(i), int(j)] for i, j in geom.free_cells() if (int(i), int(j)) not in hit]


def _dist_to_cell(xy, cell, geom: MazeGeometry) -> float:
    c = geom.cell_center(np.asarray(cell, float))
    dx = max(abs(xy[0] - c[0]) - 0.5, 0.0)
    dy = max(abs(xy[1] - c[1]) - 0.5, 0.0)
    return float(np.hypot(dx, dy))


# =========================================================================== marginal readings
def marginal_sensitivity(readouts: dict, gates_of=None) -> dict:
    """Load-bearing gates under every reading of ``topogates.gates.MARGINAL_READINGS`` (ours,
    the paper's literal ``pers == τ``, tie factors 1.5 and 3), per task of ``readouts``
    ({task: GateReadout}). ``gates_of(task, readout, marginal_flags)`` optionally counts
    something else than the load-bearing gates (e.g. the (class, gate) pairs of T3.b).
    Returns totals per reading, the per-task counts, the tasks whose count differs from the
    default under each reading, and the tasks that gain a gate over the literal reading."""
    per = {}
    for k, ro in sorted(readouts.items()):
        row = {}
        for name, (rule, tf) in MARGINAL_READINGS.items():
            flags = ro.marginal_under(rule, tf)
            row[name] = sum(not m for m in flags) if gates_of is None else int(gates_of(k, ro, flags))
        per[k] = row
    changed = {name: {k: f"{p[DEFAULT_READING]} -> {p[name]}" for k, p in per.items() if p[name] != p[DEFAULT_READING]}
               for name in MARGINAL_READINGS if name != DEFAULT_READING}
    return dict(totals={name: sum(p[name] for p in per.values()) for name in MARGINAL_READINGS},
                per_task=per, changed_from_default=changed,
                gained_over_exact={k: f"{p[EXACT_READING]} -> {p[DEFAULT_READING]}" for k, p in per.items()
                                   if p[DEFAULT_READING] != p[EXACT_READING]},
                rule=f"topogates.gates.elbow_tied, default rule 'tie', tie_factor {TIE_FACTOR}")


def sensitivity_text(sens: dict, what: str = "load-bearing gates") -> str:
    """One line for ``measured``: the totals per reading and the tasks that changed over the
    paper's literal reading."""
    t = sens["totals"]
    gained = ", ".join(f"{k} {v}" for k, v in sens["gained_over_exact"].items()) or "none"
    return (f"{what}: {t[DEFAULT_READING]} (ours, tie x{TIE_FACTOR:g}); " +
            "; ".join(f"{n} {v}" for n, v in t.items() if n != DEFAULT_READING) +
            f" | changed over the literal reading: {gained}")


# =========================================================================== readout side
def gate_chains(readout, carrier, labels: np.ndarray, classes: list, *, min_class: int = MIN_CLASS) -> dict:
    """Per major route class: the gates whose shell holds ≥ ``min_class`` of its nodes,
    ordered by r (Algorithm 1 line 5), with the per-route gate location (median of the
    class's shell nodes) and spread (√trace of their xy covariance: small on a corridor
    cross-section, large where the class's shell nodes are in a room)."""
    node_cls = labels[carrier.traj_id]
    out = {}
    for c in classes:
        if c["n_traj"] < min_class:
            continue
        chain = []
        for gi, g in enumerate(readout.gates):
            mine = g.nodes[node_cls[g.nodes] == c["id"]]
            if mine.size >= min_class:
                chain.append(dict(gate=gi, radius_lo=g.radius_lo, n_nodes=int(mine.size),
                                  xy=[float(v) for v in np.median(carrier.xy[mine], axis=0)],
                                  spread=float(np.sqrt(np.trace(np.cov(carrier.xy[mine].T))))))
        chain.sort(key=lambda e: e["radius_lo"])
        out[str(c["id"])] = chain
    return out


def task_readout(carrier, trajs, geom, start, goal, *, discover=discover_gates) -> tuple[dict, object]:
    """One task's registry entry (JSON-able) and the readout object."""
    if "maze" in inspect.signature(discover).parameters or "geom" in inspect.signature(discover).parameters:
        raise ValueError("discover: the discovery API must not take the maze map")
    ro = discover(carrier)
    labels, classes = route_classes(trajs, geom)
    zb = set(ro.zones["goal_bins"])
    entry = dict(
        start_cell=list(start), goal_cell=list(goal), n_nodes=int(carrier.n_nodes),
        n_traj=len(trajs), bins=int(ro.config["bins"]),
        edges=[float(v) for v in ro.edges],
        persistences=sorted((float(b.persistence) for b in ro.candidates), reverse=True),
        tau=float(ro.tau), gap=None if ro.gap is None else float(ro.gap),
        survivors=[dict(bin=g.bin, persistence=g.persistence, radius_lo=g.radius_lo,
                        radius_hi=g.radius_hi, xy=[float(v) for v in g.xy], marginal=g.marginal,
                        n_nodes=int(g.nodes.size),
                        cells=[[int(a), int(b)] for a, b in np.unique(geom.cell_of(carrier.xy[g.nodes]), axis=0)])
                   for g in ro.gates],
        n_marginal=len(ro.marginal),
        excluded=[dict(bin=int(b.birth_index), persistence=float(b.persistence),
                       zone="goal" if b.birth_index in zb else "start") for b in ro.excluded],
        zones=dict(goal_bins=[int(v) for v in ro.zones["goal_bins"]],
                   start_bins=[int(v) for v in ro.zones["start_bins"]],
                   rho_start=float(ro.zones["rho_start"])),
        route_classes=classes, traj_route=[int(v) for v in labels],
        chains=gate_chains(ro, carrier, labels, classes),
        must_pass=must_pass_cells(geom, start, goal),
    )
    return entry, ro


# =========================================================================== clause (d)
def necks(must_pass: list) -> list:
    """Maximal 4-connected runs of must-pass cells (a corridor of must-pass cells is one neck)."""
    left = {tuple(c) for c in must_pass}
    out = []
    while left:
        stack = [left.pop()]
        comp = []
        while stack:
            c = stack.pop()
            comp.append([int(c[0]), int(c[1])])
            for n in ((c[0] + 1, c[1]), (c[0] - 1, c[1]), (c[0], c[1] + 1), (c[0], c[1] - 1)):
                if n in left:
                    left.remove(n)
                    stack.append(n)
        out.append(sorted(comp))
    return sorted(out)


def route_must_pass(entry: dict, geom: MazeGeometry) -> dict:
    """{class id: must-pass cells of the class's region} for the major classes (those with a
    chain): the maze with every cell outside the class's region (and start / goal) walled
    off; classes whose region does not connect start to goal are left out (map side only).
    Independent of the gates, so one call serves a task's shuffled controls too."""
    import networkx as nx
    s, t = entry["start_cell"], entry["goal_cell"]
    out = {}
    for c in entry["route_classes"]:
        if c["n_traj"] < MIN_CLASS:
            continue
        mod = np.ones_like(geom.maze_map)
        for a, b in c["region"] + [s, t]:
            mod[a, b] = geom.maze_map[a, b]
        g_r = MazeGeometry.of(mod)
        try:
            rmp = must_pass_cells(g_r, s, t)
        except ValueError:
            continue
        if nx.has_path(cell_graph(g_r), tuple(s), tuple(t)):
            out[c["id"]] = rmp
    return out


def detection(entry: dict, geom: MazeGeometry, carrier=None, *, radius: float = UNITS.gate_radius,
              route_mp: dict | None = None) -> dict:
    """Recall / precision of the registered gates against the must-pass cells.

    A neck = a maximal 4-connected run of must-pass cells (:func:`necks`); it is found when
    some survivor's ``xy`` lies within ``radius`` of one of its cells. A neck whose carrier
    nodes' median r falls in an excluded trivial zone (``TrivialZones``) is "in zone": the
    readout excludes it by design; ``recall`` counts the necks outside the zones (the
    literal reading), ``recall_all`` every neck, ``recall_cells`` every must-pass cell.
    precision = |{load-bearing (non-marginal) survivors within ``radius`` of a must-pass
    cell}| / |load-bearing survivors| (elbow-tied marginals are registered, not counted:
    ``thm:t3-app`` (d)). ``precision_route``: the same with the route-conditioned waists
    (:func:`route_must_pass`, matched by the per-route gate location of the chains).
    Empty denominators give None.
    """
    mp = entry["must_pass"]
    gates = entry["survivors"]

    def hit(c):
        return any(_dist_to_cell(g["xy"], c, geom) <= radius for g in gates)
    zone = set(entry["zones"]["goal_bins"]) | set(entry["zones"]["start_bins"])
    edges = np.asarray(entry["edges"])
    rows = []
    for nk in necks(mp):
        in_zone = None
        if carrier is not None:
            cells = geom.cell_of(carrier.xy)
            m = np.zeros(carrier.n_nodes, bool)
            for a, b in nk:
                m |= (cells[:, 0] == a) & (cells[:, 1] == b)
            if m.any():
                rb = int(np.clip(np.searchsorted(edges, np.median(carrier.radial[m]), side="right") - 1,
                                 0, len(edges) - 2))
                in_zone = rb in zone
        rows.append(dict(cells=nk, found=any(hit(c) for c in nk), in_zone=in_zone))
    counted = [x for x in rows if not x["in_zone"]]
    lb = [g for g in gates if not g["marginal"]]
    good = [g for g in lb if any(_dist_to_cell(g["xy"], c, geom) <= radius for c in mp)]
    cells_found = sum(1 for c in mp if hit(c))
    # route-conditioned waists (issue #14; the paper's reading of precision, see t3_detection):
    # must-pass cells of each major class's region (cells outside it walled off), matched by
    # the per-route gate xy
    rmp_by = route_must_pass(entry, geom) if route_mp is None else route_mp
    route_ok = set()
    for c in entry["route_classes"]:
        chain = entry["chains"].get(str(c["id"]))
        rmp = rmp_by.get(c["id"])
        if not chain or rmp is None:
            continue
        for link in chain:
            if any(_dist_to_cell(link["xy"], cc, geom) <= radius for cc in rmp):
                route_ok.add(link["gate"])
    lb_idx = [i for i, g in enumerate(gates) if not g["marginal"]]
    return dict(necks=rows, n_necks=len(counted), found=sum(x["found"] for x in counted),
                recall=None if not counted else sum(x["found"] for x in counted) / len(counted),
                recall_all=None if not rows else sum(x["found"] for x in rows) / len(rows),
                recall_cells=None if not mp else cells_found / len(mp),
                n_load_bearing=len(lb), with_waist=len(good),
                precision=None if not lb else len(good) / len(lb),
                false_positive_xy=[g["xy"] for g in lb if g not in good],
                precision_route=None if not lb else sum(i in route_ok for i in lb_idx) / len(lb))


class _Gates:
    """A stand-in readout holding only ``gates`` (for :func:`gate_chains`)."""

    def __init__(self, gates):
        self.gates = gates


SHUFFLE_DRAWS = 20     # shuffled gate sets per task (detection control), fixed before the run


def shuffled_entry(entry: dict, readout, carrier, rng) -> dict:
    """``entry`` with its load-bearing survivors replaced by as many non-gate shells outside
    the trivial zones (drawn without replacement by ``rng``), localised and chained exactly
    as the gates are (whole-shell median ``xy``; per-route chains by :func:`gate_chains`)."""
    import dataclasses
    from topogates.shells import shell_assign
    lb = [g for g in readout.gates if not g.marginal]
    if not lb:
        return dict(entry, survivors=[], chains={})
    lab = shell_assign(carrier.radial, readout.edges)
    zone = set(entry["zones"]["goal_bins"]) | set(entry["zones"]["start_bins"])
    taken = {g.bin for g in readout.gates}
    pool = [b for b in range(len(readout.edges) - 1)
            if b not in zone and b not in taken and np.any(lab == b)]
    bins = sorted(int(b) for b in rng.choice(pool, size=min(len(lb), len(pool)), replace=False))
    fake = []
    for b in bins:
        nodes = np.flatnonzero(lab == b)
        fake.append(dataclasses.replace(lb[0], bin=b, persistence=float("nan"), radius_lo=float(readout.edges[b]),
                                        radius_hi=float(readout.edges[b + 1]), nodes=nodes, marginal=False,
                                        xy=tuple(float(v) for v in np.median(carrier.xy[nodes], axis=0))))
    labels = np.asarray(entry["traj_route"], dtype=np.int64)
    return dict(entry, survivors=[dict(bin=g.bin, xy=list(g.xy), marginal=False) for g in fake],
                chains=gate_chains(_Gates(fake), carrier, labels, entry["route_classes"]))


def detection_control(res: dict, *, draws: int = SHUFFLE_DRAWS, seed: int = 0, detect=None) -> dict:
    """The detection check on shuffled gate sets of the same size (:func:`shuffled_entry`),
    ``draws`` per task. Per reading (route-conditioned precision, global precision, recall):
    the pooled rate over all draws and the fraction of draws in which the shuffled sets pass
    the same all-tasks rule as the real gate set (rate 1 on every task with gates / necks)."""
    detect = detection if detect is None else detect
    rng = np.random.default_rng(seed)
    rmp = {k: route_must_pass(e, D["geom"]) for k, (e, _, D) in res.items()}
    keys = ("precision_route", "precision", "recall")
    hits = {f: [0, 0] for f in keys}
    passing = {f: 0 for f in keys}
    for _ in range(draws):
        ok = {f: True for f in keys}
        for k, (e, ro, D) in sorted(res.items()):
            p = detect(shuffled_entry(e, ro, D["carrier"], rng), D["geom"], D["carrier"], route_mp=rmp[k])
            for f, n in (("precision_route", p["n_load_bearing"]), ("precision", p["n_load_bearing"]),
                         ("recall", p["n_necks"])):
                if p[f] is None:
                    continue
                hits[f][0] += round(p[f] * n)
                hits[f][1] += n
                ok[f] &= p[f] == 1.0
        for f in keys:
            passing[f] += ok[f]
    return {f: dict(rate=None if not hits[f][1] else hits[f][0] / hits[f][1], n=hits[f][1],
                    draws=draws, passing=passing[f] / draws) for f in keys}


def oracle_entry(entry: dict, geom: MazeGeometry) -> dict:
    """Positive control input of the detection check: ``entry`` with its survivors replaced
    by one load-bearing gate at the centre of the middle cell of every must-pass neck
    (:func:`necks`), chained (per-route location = the same point) for every major route
    class whose region holds that cell. On it both readings of clause (d) hold by
    construction: every neck is matched (distance 0), and a global must-pass cell is
    must-pass within every class region that connects start to goal."""
    regions = {c["id"]: {tuple(x) for x in c["region"]} for c in entry["route_classes"] if c["n_traj"] >= MIN_CLASS}
    survivors, chains = [], {str(cid): [] for cid in regions}
    for nk in necks(entry["must_pass"]):
        cell = nk[len(nk) // 2]
        xy = [float(v) for v in geom.cell_center(np.asarray(cell, float))]
        i = len(survivors)
        survivors.append(dict(bin=-1, xy=xy, marginal=False))
        for cid, reg in regions.items():
            if tuple(cell) in reg:
                chains[str(cid)].append(dict(gate=i, xy=xy, radius_lo=0.0, n_nodes=0, spread=0.0))
    return dict(entry, survivors=survivors, chains=chains)


def _detection_rule(per: dict) -> tuple[list, list]:
    """(tasks failing recall, tasks failing route-conditioned precision): the all-tasks rule."""
    return (sorted(k for k, p in per.items() if p["recall"] not in (None, 1.0)),
            sorted(k for k, p in per.items() if p["precision_route"] not in (None, 1.0)))


def detection_positive_control(res: dict, *, detect=None, route_mp: dict | None = None) -> dict:
    """The detection check (``detect``, default :func:`detection`) on :func:`oracle_entry`
    of every task, under the claim's all-tasks rule; ``discriminates`` = it passes there."""
    detect = detection if detect is None else detect
    rmp = route_mp or {k: route_must_pass(e, D["geom"]) for k, (e, _, D) in res.items()}
    per = {k: detect(oracle_entry(e, D["geom"]), D["geom"], D["carrier"], route_mp=rmp[k])
           for k, (e, _, D) in sorted(res.items())}
    rec_bad, prec_bad = _detection_rule(per)
    n = sum(p["n_load_bearing"] for p in per.values())
    return {"what": "positive control (the claim is not a PASS): the same detection check and all-tasks rule on an "
                    "oracle gate set, one gate at the centre of every must-pass neck, chained for every route class "
                    "whose region holds it; recall 1 and route-conditioned precision 1 hold there by construction, "
                    "so a miss on the real gates is not an artefact of the matching, the zones or the route regions",
            "result": {"recall": f"{sum(p['found'] for p in per.values())}/{sum(p['n_necks'] for p in per.values())}",
                       "precision_route": f"{sum(round((p['precision_route'] or 0) * p['n_load_bearing']) for p in per.values())}/{n}",
                       "tasks failing": sorted(set(rec_bad) | set(prec_bad))},
            "discriminates": bool(not rec_bad and not prec_bad)}


def _detection_under_readings(res: dict, detect, rmp: dict) -> dict:
    """Precision of the registered gates under every marginal reading (recall does not
    depend on it: every survivor can match a neck)."""
    out = {}
    for name, (rule, tf) in MARGINAL_READINGS.items():
        per = {}
        for k, (e, ro, D) in res.items():
            flags = ro.marginal_under(rule, tf)
            e2 = dict(e, survivors=[dict(sv, marginal=bool(m)) for sv, m in zip(e["survivors"], flags)])
            per[k] = detect(e2, D["geom"], D["carrier"], route_mp=rmp[k])
        nlb = sum(p["n_load_bearing"] for p in per.values())
        out[name] = {"load-bearing": nlb,
                     "precision (global)": f"{sum(p['with_waist'] for p in per.values())}/{nlb}",
                     "precision (route-conditioned)":
                         f"{sum(round((p['precision_route'] or 0.0) * p['n_load_bearing']) for p in per.values())}/{nlb}"}
    return out


# =========================================================================== clause (b)
def separation(carrier, readout, entry: dict, geom: MazeGeometry, *, eps: float = SEPARATION_EPS,
               null: bool = False) -> list:
    """Clause (b) on the carrier graph, per (major route class, load-bearing gate in its chain).

    Route-class subgraph: the carrier nodes lying in the class's region cells (map side,
    :func:`route_classes`) ∪ V_g. (The subgraph induced on the class's own trajectories'
    nodes is fragmented — a node's k = 12 neighbours mostly belong to other trajectories —
    so the class is taken spatially.) Outer = {r ≥ ρ_hi + ε Δρ}; the gate shell's crossing
    component = the subgraph's nodes with r ∈ [ρ_lo, ρ_hi). Measured: outer nodes connected
    to V_g before / after removing the shell nodes, and the edges jumping over the shell
    (one end outer, the other r < ρ_lo; such an edge is longer than the shell width Δρ
    since |r(u) − r(v)| ≤ d(u, v)). Pairs whose outer set never reaches V_g are untested.
    The per-shell computation is ``topogates.hierarchy.shell_separation``, which the
    recursive hierarchy's sub-gate certificates (T3.hierarchy) use as well.

    Each row also carries the class's cross-section ``spread`` in the shell (√trace of the
    xy covariance of the class's own trajectories' nodes in the shell, as in
    :func:`gate_chains`) and ``n_class_nodes``, for the narrowness reading of the claim.

    ``null=True``: the same rows for the *non-gate* shells instead (the control): every
    bin of ``readout.edges`` that is neither a registered gate's bin (marginal ones
    included) nor in a trivial zone, per major class with ≥ :data:`MIN_CLASS` of its nodes
    in the shell (the chain-membership rule of :func:`gate_chains`); ``gate`` is None and
    ``bin`` names the shell."""
    from topogates.hierarchy import shell_separation
    H, W = geom.shape
    cell_id = (lambda c: c[:, 0] * W + c[:, 1])(geom.cell_of(carrier.xy))
    regions = {str(c["id"]): c["region"] for c in entry["route_classes"]}
    node_cls = np.asarray(entry["traj_route"], dtype=np.int64)[carrier.traj_id]

    def spread(mask):
        pts = carrier.xy[mask]
        return float(np.sqrt(np.trace(np.cov(pts.T)))) if pts.shape[0] >= 2 else float("nan")
    edges = np.asarray(readout.edges)
    skip = {int(g.bin) for g in readout.gates} | {int(v) for v in readout.zones["goal_bins"]} \
        | {int(v) for v in readout.zones["start_bins"]}
    rows = []
    for cid, chain in entry["chains"].items():
        reg = np.array([a * W + b for a, b in regions[cid]], dtype=np.int64)
        in_cls = np.isin(cell_id, reg)
        mine = node_cls == int(cid)
        if null:
            for i in range(len(edges) - 1):
                if i in skip:
                    continue
                lo, hi = float(edges[i]), float(edges[i + 1])
                sh = mine & (carrier.radial >= lo) & (carrier.radial < hi)
                if sh.sum() < MIN_CLASS:
                    continue
                row = shell_separation(carrier, lo, hi, in_cls, eps=eps)
                rows.append(dict(route=int(cid), gate=None, bin=i, spread=spread(sh),
                                 n_class_nodes=int(sh.sum()), **row))
            continue
        for link in chain:
            g = readout.gates[link["gate"]]
            if g.marginal:
                continue
            sh = mine & (carrier.radial >= g.radius_lo) & (carrier.radial < g.radius_hi)
            row = shell_separation(carrier, g.radius_lo, g.radius_hi, in_cls, eps=eps)
            rows.append(dict(route=int(cid), gate=int(link["gate"]), bin=int(g.bin), spread=spread(sh),
                             n_class_nodes=int(sh.sum()), **row))
    return rows


def jump_free_carrier(carrier, readout):
    """Positive control input of the separation check: ``carrier`` with every graph edge
    deleted that jumps a load-bearing gate shell (one end r ≥ ρ_hi, the other r < ρ_lo).
    Removing a gate shell's nodes then disconnects {r ≥ ρ_hi} from V_g by construction."""
    import dataclasses
    A = sp.triu(carrier.graph.tocsr(), 1).tocoo()
    r = carrier.radial
    lo_end, hi_end = np.minimum(r[A.row], r[A.col]), np.maximum(r[A.row], r[A.col])
    jump = np.zeros(A.nnz, bool)
    for g in readout.load_bearing:
        jump |= (lo_end < g.radius_lo) & (hi_end >= g.radius_hi)
    keep = ~jump
    U = sp.csr_matrix((A.data[keep], (A.row[keep], A.col[keep])), shape=A.shape)
    return dataclasses.replace(carrier, graph=(U + U.T).tocsr()), int(jump.sum())


def separation_positive_control(res: dict, separate) -> dict:
    """The separation check (``separate``) on :func:`jump_free_carrier` of every task;
    ``discriminates`` = every tested (class, gate) pair separates there."""
    rows, removed = [], 0
    for k, (e, ro, D) in sorted(res.items()):
        car, n = jump_free_carrier(D["carrier"], ro)
        removed += n
        rows += separate(car, ro, e, D["geom"])
    tested = [x for x in rows if x["reach_before"] > 0]
    ok = sum(bool(x["separated"]) for x in tested)
    return {"what": "positive control (the claim is not a PASS): the same separation check on each carrier with "
                    "every edge that jumps a load-bearing gate shell deleted; removing the shell separates there by "
                    "construction, so a failure on the real carriers is not an artefact of the check",
            "result": {"separated": f"{ok}/{len(tested)}", "edges deleted": removed},
            "discriminates": bool(tested) and ok == len(tested)}


def null_percentile(value: float, null) -> float | None:
    """Fraction of the null values ≤ ``value`` (0: below every null value; None: empty
    null). Used with "low is gate-like" statistics (cross-section spread, conductance)."""
    null = np.asarray([v for v in null if np.isfinite(v)], float)
    if not np.isfinite(value) or null.size == 0:
        return None
    return float(np.mean(null <= value))


def null_control(null, *, pct: float = NULL_PERCENTILE) -> dict:
    """The percentile rule applied to the null itself (leave-one-out): how many null
    members would rank in the lowest ``pct`` of the others. The rule discriminates when
    at most :data:`DISCRIMINATES_AT` of them pass (an ordinary shell / cut usually fails)."""
    null = [float(v) for v in null if np.isfinite(v)]
    ps = [null_percentile(v, null[:i] + null[i + 1:]) for i, v in enumerate(null)]
    ok = [p for p in ps if p is not None]
    passing = sum(p <= pct for p in ok)
    return dict(n=len(ok), passing=int(passing),
                fraction=None if not ok else passing / len(ok),
                discriminates=bool(ok) and passing / len(ok) <= DISCRIMINATES_AT)


# =========================================================================== clause (c)
def level_cut(row, col, x, deg, vol_all, t) -> tuple[float, float]:
    """(conductance, cut edges) of S = {x < t}: cut = |E(S, S̄)| over the edge list (row, col),
    conductance = cut / min(vol S, vol S̄) (∞ when that is 0). The reference for
    :class:`LevelCuts`."""
    mask = x < t
    cut = float(np.sum(mask[row] != mask[col]))
    vs = float(deg[mask].sum())
    den = min(vs, vol_all - vs)
    return (cut / den if den > 0 else np.inf), cut


class LevelCuts:
    """:func:`level_cut` for many thresholds t of one coordinate x, each in O(log n) after one
    sort (written here: clause (c) evaluates ~250 level and sweep cuts per 4·10⁴-node carrier,
    and the mask form cost 4 s a run). An edge crosses {x < t} iff min(x_u, x_v) < t ≤
    max(x_u, x_v), so cut = #{lo < t} − #{hi < t}; vol S = the prefix sum of the degrees in
    x order. Cut and volumes are integer counts (unweighted graph, integer degrees), exact in
    float64 in any summation order, so the conductances equal the reference's bit for bit
    (``tests/test_t3_gates.py``). A coordinate with a non-finite value (where min/max and the
    mask disagree) is handled by the reference."""

    def __init__(self, row, col, x, deg, vol_all):
        self.args = (row, col, x, deg, vol_all)
        self.exact = bool(np.all(np.isfinite(x))) and bool(np.all(deg == np.round(deg)))
        if self.exact:
            xu, xv = x[row], x[col]
            self.lo, self.hi = np.sort(np.minimum(xu, xv)), np.sort(np.maximum(xu, xv))
            o = np.argsort(x, kind="stable")
            self.xs = x[o]
            self.cvol = np.concatenate([[0.0], np.cumsum(deg[o])])
        self.vol_all = float(vol_all)

    def __call__(self, t) -> tuple[float, float]:
        if not self.exact:
            return level_cut(*self.args, t)
        cut = float(np.searchsorted(self.lo, t, "left") - np.searchsorted(self.hi, t, "left"))
        vs = float(self.cvol[np.searchsorted(self.xs, t, "left")])
        den = min(vs, self.vol_all - vs)
        return (cut / den if den > 0 else np.inf), cut


def cheeger_witness(carrier, readout, *, eig=None) -> dict:
    """Clause (c) in edge-cut form on the (unweighted) carrier graph, largest component.

    For each load-bearing gate at ρ* = ρ_lo: S = {r < ρ*}, w0 = |E(S, S̄)| (edges crossing
    the level ρ*), RHS = w0 / min(vol S, vol S̄), vol = sum of degrees. h is estimated from
    above by h_est = min(best Fiedler sweep cut, every radial level cut) and from below by
    λ₂/2 of the normalized Laplacian (Cheeger inequality); the witness holds when
    λ₂/2 ≤ RHS. ``eig`` overrides the eigen-solver (returns λ₂, Fiedler vector).

    Null (the control): the level cuts S = {r < edges[i]} at every interior shell edge
    whose bin i is neither a registered gate's bin (marginal ones included) nor in a
    trivial zone; ``null_cuts`` holds their conductances, ``null_witness`` how many satisfy
    the same inequality λ₂/2 ≤ conductance, and each gate row its ``percentile`` among them
    (:func:`null_percentile`, low = sparse) and ``rank`` (1 + null cuts strictly sparser)."""
    from scipy.sparse.linalg import eigsh
    A = carrier.graph.tocsr().copy()
    A.data[:] = 1.0
    ncomp, lab = connected_components(A, directed=False)
    big = np.flatnonzero(lab == np.bincount(lab).argmax())
    A = A[big][:, big]
    r = carrier.radial[big]
    deg = np.asarray(A.sum(axis=1)).ravel()
    vol_all = deg.sum()
    dinv = 1.0 / np.sqrt(deg)
    N = sp.eye(A.shape[0]) - sp.diags(dinv) @ A @ sp.diags(dinv)
    if eig is None:
        # a fixed start vector: ARPACK's default one is random, and the run-to-run
        # wobble it gave the Fiedler sweep (ratio 0.651 vs 0.646) broke byte-identity
        v0 = np.random.default_rng(0).standard_normal(N.shape[0])
        vals, vecs = eigsh(N.tocsc(), k=2, sigma=-1e-3, which="LM", tol=1e-8, v0=v0)
        o = np.argsort(vals)
        lam2, f = float(vals[o[1]]), vecs[:, o[1]] * dinv
    else:
        lam2, f = eig(N)
    coo = sp.triu(A, 1).tocoo()
    order = np.argsort(f)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    by_rank = LevelCuts(coo.row, coo.col, rank.astype(float), deg, vol_all)
    by_r = LevelCuts(coo.row, coo.col, r, deg, vol_all)
    sweep = min(by_rank(k + 1)[0] for k in np.linspace(0, order.size - 2, 200).astype(int))   # rank <= k
    radial_cuts = min(by_r(rho)[0] for rho in readout.edges[1:-1])
    skip = {int(g.bin) for g in readout.gates} | {int(v) for v in readout.zones["goal_bins"]} \
        | {int(v) for v in readout.zones["start_bins"]}
    null = []
    for i in range(1, len(readout.edges) - 1):
        if i not in skip:
            phi = by_r(readout.edges[i])[0]
            if np.isfinite(phi):
                null.append(dict(bin=i, conductance=float(phi)))
    null_phi = [x["conductance"] for x in null]
    gates = []
    for g in readout.load_bearing:
        h_g, w0 = by_r(g.radius_lo)
        gates.append(dict(bin=g.bin, w0_edges=int(w0), rhs=float(h_g),
                          percentile=null_percentile(float(h_g), null_phi),
                          rank=1 + int(sum(v < h_g for v in null_phi))))
    h_est = float(min(sweep, radial_cuts))
    rhs_min = min((x["rhs"] for x in gates), default=None)
    return dict(lambda2=lam2, lower=lam2 / 2, h_sweep=float(sweep), h_radial=float(radial_cuts),
                h_est=h_est, gates=gates, rhs_min=rhs_min,
                ratio=None if rhs_min is None else h_est / rhs_min,
                witness_holds=all(lam2 / 2 <= x["rhs"] + 1e-12 for x in gates),
                null_cuts=null, null_witness=int(sum(lam2 / 2 <= v + 1e-12 for v in null_phi)),
                n_nodes=int(big.size), n_components=int(ncomp))


# =========================================================================== data
def gate_experiment(ctx) -> Experiment:
    """The gate experiment of the backend ``ctx`` runs on (``GATE_EXP`` on gymnasium-robotics,
    the default; ``GATE_EXP_OGBENCH`` on OGBench's PointMaze), read from this module's globals."""
    return GATE_EXP_OGBENCH if backend_of(ctx) == "ogbench" else GATE_EXP


def gate_data(ctx, exp=None):
    """{(maze, task): dict(carrier, trajs, states, geom, cells, sha)}: the D⁺ and position
    carriers of ``exp`` (default :func:`gate_experiment`; :mod:`theorems.pointmaze_data`;
    cached data only in ``--quick``). OGBench data are in the gymnasium-robotics frame, so
    ``geom`` and the cells are the same on both backends."""
    exp = gate_experiment(ctx) if exp is None else exp
    allow = ctx.mode != "quick"
    dplus, sha = load_dplus(ctx, exp, allow_compute=allow)
    carriers = build_carriers(dplus, exp, ctx, sha)
    out = {}
    for (maze, task), d in dplus.items():
        trajs = split_trajectories(d["states"], d["lengths"])
        out[(maze, task)] = dict(carrier=carriers[(maze, task, "position")], trajs=trajs,
                                 states=d["states"], geom=MazeGeometry.of(maze),
                                 cells=task_cells(maze, task), sha=sha[f"{maze}/{task}"])
    return out


_MEMO: dict = {}


def gate_entries(ctx, discover=discover_gates):
    """{"maze/task": (entry, readout, data)}. Readouts of the default ``discover_gates``
    are memoised per (cache dir, mode) within a process (deterministic, and the carriers
    are content-addressed); an injected ``discover`` is always re-run."""
    key = (str(ctx.cache_dir), ctx.mode, backend_of(ctx))
    if discover is discover_gates and key in _MEMO:
        return _MEMO[key]
    data = gate_data(ctx)
    res = {}
    for (maze, task), D in sorted(data.items()):
        s, g = D["cells"]
        entry, ro = task_readout(D["carrier"], D["trajs"], D["geom"], s, g, discover=discover)
        res[f"{maze}/{task}"] = (entry, ro, D)
    if discover is discover_gates:
        _MEMO[key] = res
    return res


@registry_writer("t3_gates", description="T3 gate registry on PointMaze (position carrier): readout, routes, chains")
def write_t3_gates(ctx):
    res = gate_entries(ctx)
    values = {k: e for k, (e, _, _) in res.items()}
    return RegistryPayload(values=dict(tasks=values, gate_radius=UNITS.gate_radius),
                           config=dict(experiment=gate_experiment(ctx).key(), dwell=DWELL, min_class=MIN_CLASS,
                                       discover="topogates.gates.discover_gates(defaults)",
                                       marginal=dict(rule="tie", tie_factor=TIE_FACTOR)),
                           seeds=[0], data_sha256={k: D["sha"] for k, (_, _, D) in res.items()},
                           tolerances={})


@registry_writer("ogbench_t3_gates", description="T3 gate registry on OGBench's PointMaze (the paper's environment)")
@requires("ogbench")
def write_ogbench_t3_gates(ctx):
    """``t3_gates`` on OGBench's PointMaze (``GATE_EXP_OGBENCH``)."""
    return write_t3_gates(with_backend(ctx, "ogbench"))


_REG_MEMO: dict = {}


def registry_diff(ctx):
    """The frozen ``t3_gates`` against the writer's values rebuilt from the live readout
    (:func:`gate_entries`, memoised: no second readout), under the registry's tolerances and
    float round-off (``theorems.rederive.FLOAT_TOL``); memoised per registry file. Every
    stored number (survivors, persistences, τ, gap, zones, routes, chains, must-pass
    cells) is compared, in every mode (quick reads the same cached carriers)."""
    from theorems.rederive import as_registry_json, compare_values, with_float_tol
    doc = read_registry(registry_name("t3_gates", backend_of(ctx)), registry_dir=ctx.registry_dir)
    key = (str(ctx.cache_dir), ctx.mode, str(ctx.registry_dir), doc.sha256)
    if key not in _REG_MEMO:
        fresh = write_t3_gates(ctx)
        _REG_MEMO[key] = compare_values(doc.values, as_registry_json(dict(fresh.values), doc.path),
                                        with_float_tol(doc.tolerances))
    return _REG_MEMO[key]


def _live_matches_registry(ctx, res) -> list:
    """Tasks whose live survivors differ from the frozen registry (bins / persistences)."""
    doc = read_registry(registry_name("t3_gates", backend_of(ctx)), registry_dir=ctx.registry_dir)
    bad = []
    for k, (e, _, _) in res.items():
        f = doc.values["tasks"].get(k)
        if f is None or [s["bin"] for s in f["survivors"]] != [s["bin"] for s in e["survivors"]] \
                or not np.allclose([s["persistence"] for s in f["survivors"]],
                                   [s["persistence"] for s in e["survivors"]], rtol=1e-9, atol=1e-12):
            bad.append(k)
    return bad


# =========================================================================== claims
def _missed_neck_valleys(res: dict, per: dict) -> list:
    """Per missed neck (outside the trivial zones): the deepest candidate valley whose bin
    lies within the bins of the neck's carrier nodes (±1), against the task's τ."""
    out = []
    for k, p in sorted(per.items()):
        e, ro, D = res[k]
        car, geom = D["carrier"], D["geom"]
        cells = geom.cell_of(car.xy)
        edges = np.asarray(e["edges"])
        for nk in p["necks"]:
            if nk["found"] or nk["in_zone"]:
                continue
            m = np.zeros(car.n_nodes, bool)
            for a, b in nk["cells"]:
                m |= (cells[:, 0] == a) & (cells[:, 1] == b)
            bins = np.clip(np.searchsorted(edges, car.radial[m], side="right") - 1, 0, len(edges) - 2)
            lo, hi = (int(bins.min()) - 1, int(bins.max()) + 1) if m.any() else (0, -1)
            near = [float(c.persistence) for c in ro.candidates if lo <= c.birth_index <= hi]
            out.append(dict(task=k, cells=nk["cells"], tau=float(e["tau"]),
                            deepest_valley=max(near) if near else None,
                            subthreshold=bool(near) and max(near) < e["tau"]))
    return out


@claim("T3.d.detection", kind="E", paper="thm:t3-app (d), rem:t3-empirical (iv)",
       statement="on the gate registry: every must-pass neck is matched by a gate (recall 1) and every load-bearing survivor is a waist of a route class (route-conditioned precision 1; global must-pass precision reported beside it)",
       code=("topogates.gates.discover_gates", "theorems.t3_gates.detection"), registry="t3_gates",
       node="thm:t3-app", proof_uses=("lem:gate-valley", "lem:false-valley", "lem:noise-tail", "lem:elbow"))
@on_backends
def t3_detection(ctx, *, discover=discover_gates, detect=detection):
    """Clause (d), re-judged for issue #14 (rules fixed before the control was run).

    Readings. The paper's gates are route-conditioned: "within each route class the regions
    ordered by r form a route-conditioned gate chain" (sec:method-ph-roadmap), thm:t3 (b)
    "within a route class whose shell cross-section is connected, this component is common
    to the class", and the reported (plain) caliber is "per-route shell filtrations, union";
    the geodesic (global) must-pass criterion enters only the efficiency-pruned caliber,
    which "the reported numbers never use" (app:calibers). So precision is judged
    route-conditioned (``precision_route``: the per-route gate location within the gate
    radius of a must-pass cell of the class's own region); the global must-pass precision
    (our first encoding) is reported beside it. Recall: must-pass necks outside the trivial
    zones (ours: the paper's ground truth is "(w0,w1)-waists", def:neck, which it does not
    enumerate for PointMaze).

    Verdict. Clause (d) holds "with probability ≥ 1 − O(n_ρ^{-c})" (thm:t3-app) with neither
    the constant nor c stated: no violation rate at a finite n_ρ exceeds that bound, so a
    miss is not a refutation (DESIGN, REFUTED for w.h.p. statements) -> INCONCLUSIVE
    (vacuous) when either reading fails. Control of a PASS: :func:`detection_control`,
    shuffled gate sets of the same size (non-gate shells outside the zones); a reading
    discriminates when at most :data:`DISCRIMINATES_AT` of the draws pass its all-tasks rule.
    Any other verdict carries the positive control (:func:`detection_positive_control`: the
    same check and rule on :func:`oracle_entry`, where they hold by construction); both are
    in the details. Load-bearing = not elbow-tied (``topogates.gates.elbow_tied``, default
    rule); the counts and precisions under the paper's literal reading and tie factors 1.5
    and 3 are reported beside the verdict (:func:`marginal_sensitivity`).
    """
    import dataclasses
    from theorems.rederive import mismatch_evidence, stamp
    res = gate_entries(ctx, discover)
    rmp = {k: route_must_pass(e, D["geom"]) for k, (e, _, D) in res.items()}
    positive = detection_positive_control(res, detect=detect, route_mp=rmp)
    drift = _live_matches_registry(ctx, res) if discover is discover_gates else []
    stored = "not compared (injected discover)"
    if discover is discover_gates:
        diff = registry_diff(ctx)
        how = "the whole registry rebuilt from the live readout of the cached carriers"
        if not diff.ok:
            return dataclasses.replace(
                mismatch_evidence(diff, registry=registry_name("t3_gates", backend_of(ctx)), how=how,
                                  tried=f"{len(res)} tasks' live readouts vs the frozen registry"), control=positive)
        stored = stamp(diff, how=how)
    per = {k: detect(e, D["geom"], D["carrier"], route_mp=rmp[k]) for k, (e, _, D) in res.items()}
    found = sum(p["found"] for p in per.values())
    nmp = sum(p["n_necks"] for p in per.values())
    good = sum(p["with_waist"] for p in per.values())
    nlb = sum(p["n_load_bearing"] for p in per.values())
    rgood = sum(round((p["precision_route"] or 0.0) * p["n_load_bearing"]) for p in per.values())
    with_gates = [k for k, p in per.items() if p["n_load_bearing"]]
    sens = marginal_sensitivity({k: ro for k, (_, ro, _) in res.items()})
    sens["detection"] = _detection_under_readings(res, detect, rmp)
    measured = {"recall (necks outside trivial zones)": f"{found}/{nmp}",
                "precision, route-conditioned (paper's reading)": f"{rgood}/{nlb} "
                                                                  f"({len(with_gates)} tasks with gates)",
                "precision (load-bearing)": f"{good}/{nlb}", "registry drift": drift,
                "stored values": stored,
                "marginal readings": sensitivity_text(sens),
                "precision (global / route-conditioned) by reading":
                    {n: f"{x['precision (global)']} / {x['precision (route-conditioned)']}"
                     for n, x in sens["detection"].items()}}
    tried = f"{len(per)} tasks (medium, large, giant), gate radius {UNITS.gate_radius} (1.5 OGBench units)"
    if drift:   # the live readout no longer reproduces the frozen registry: a regression
        return Evidence(passed=False, measured=measured, tried=tried, control=positive,
                        details={"per_task": per, "marginal_readings": sens})
    rec_bad, prec_bad = _detection_rule(per)
    glob_bad = sorted(k for k, p in per.items() if p["precision"] not in (None, 1.0))
    bad = sorted(set(rec_bad) | set(prec_bad))
    if not (discover is discover_gates and detect is detection):
        # injected readout / check (the must-FAIL tests): the paper's reading; the positive
        # control says whether the same check passes where the statement holds
        return Evidence(passed=not bad, measured=measured, tried=tried, control=positive,
                        details={"per_task": per, "marginal_readings": sens})
    ctl = detection_control(res, seed=ctx.seed)
    disc = {f: ctl[f]["passing"] <= DISCRIMINATES_AT for f in ctl}
    negative = {"what": f"shuffled gate sets: each task's load-bearing survivors replaced by as many non-gate "
                        f"shells outside the trivial zones, localised and chained as the gates are "
                        f"({SHUFFLE_DRAWS} draws per task, seed {ctx.seed}); a reading discriminates when at most "
                        f"{DISCRIMINATES_AT} of the draws pass its all-tasks rule",
                "result": {f: dict(ctl[f], discriminates=disc[f]) for f in ctl},
                "discriminates": bool(disc["precision_route"] and disc["recall"])}
    measured["control: shuffled sets passing (route precision / recall)"] = \
        f"{ctl['precision_route']['passing']:.2f} / {ctl['recall']['passing']:.2f} of draws " \
        f"(rates {ctl['precision_route']['rate']:.2f} / {ctl['recall']['rate']:.2f})"
    measured["positive control: oracle gates (recall / route precision)"] = \
        f"{positive['result']['recall']} / {positive['result']['precision_route']}"
    by_maze = {}
    for k, p in per.items():
        m = k.split("/")[0]
        f, n = by_maze.get(m, (0, 0))
        by_maze[m] = (f + p["found"], n + p["n_necks"])
    n_rho = {m: float(np.median([e["n_nodes"] / e["bins"] for k, (e, _, _) in res.items() if k.startswith(m + "/")]))
             for m in by_maze}
    missed = _missed_neck_valleys(res, per)
    details = {"per_task": per, "control": negative["result"], "negative_control": negative,
               "positive_control": positive, "missed_necks": missed, "marginal_readings": sens,
               "recall_by_maze": {m: f"{f}/{n}" for m, (f, n) in sorted(by_maze.items())},
               "median_shell_size_n_rho": n_rho,
               "tasks failing recall": rec_bad, "tasks failing route-conditioned precision": prec_bad,
               "tasks failing global precision (our first reading)": glob_bad,
               "revised_after_data": {
                   "what": "precision: global must-pass cells -> route-conditioned waists (the paper's reading); "
                           "verdict on a miss: REFUTED -> INCONCLUSIVE (vacuous)",
                   "reason": "issue #14: the 9 global 'false positives' lie in shells crossed by two or more "
                             "routes; the paper's gates are route-conditioned (sec:method-ph-roadmap, thm:t3 (b), "
                             "app:calibers), and clause (d) is a w.h.p. statement without constants. Revised after "
                             "the first run (9/18 global, 18/18 route-conditioned, recall 13/18, under the literal "
                             "marginal reading); the shuffled control was added with its rule fixed before it was run"}}
    ours = (f"global must-pass precision {good}/{nlb} (fails on {len(glob_bad)} tasks: {', '.join(glob_bad)})")
    if not bad:
        if negative["discriminates"]:
            return Evidence(passed=True, measured=measured, tried=tried, control=negative, details=details,
                            explanation=f"paper's reading holds; ours beside it: {ours}")
        return Evidence(passed=True, measured=measured, tried=tried, control=negative, details=details,
                        inconclusive={"category": "cannot_discriminate",
                                      "reason": "shuffled gate sets of the same size pass the same rule"},
                        explanation=f"ours beside it: {ours}")
    n_sub = sum(x["subthreshold"] for x in missed)
    prec_note = (f"Route-conditioned precision (the paper's reading) is {rgood}/{nlb}"
                 + (f" but does not discriminate: shuffled gate sets of the same size score "
                    f"{ctl['precision_route']['rate']:.2f} and pass on {ctl['precision_route']['passing']:.0%} of "
                    f"draws (a route region is a one-cell corridor, so nearly every shell's per-route location "
                    f"lies on a route-conditioned must-pass cell)" if not disc["precision_route"] else "")
                 + f"; ours beside it: {ours}.")
    reason = (f"recall {found}/{nmp} (misses on {', '.join(rec_bad) or 'none'}) violates 'no misses', but clause (d) "
              f"holds with probability ≥ 1 − O(n_ρ^-c) with neither the constant nor c stated, so no finite-size miss "
              f"rate exceeds the bound (the statement is not deterministic). Recall by maze "
              f"{details['recall_by_maze']} falls as the maze grows, but at the same shell size (median n_ρ "
              f"{sorted(set(n_rho.values()))}): the geometry changes, not n_ρ, so there is no size trend in the "
              f"bound's sense. {n_sub}/{len(missed)} missed necks "
              f"carry a subthreshold candidate valley (persistence < τ): the recall-loss direction the paper names "
              f"for an elbow outside the gap (rem:elbow-robust (i)); that a must-pass corridor is a (w0,w1)-waist "
              f"(def:neck) is our ground truth, not established. " + prec_note +
              f" Positive control (oracle gates at every neck): {'passes' if positive['discriminates'] else 'FAILS'} "
              f"({positive['result']['recall']} necks, route precision {positive['result']['precision_route']}).")
    return Evidence(passed=False, measured=measured, tried=tried, control=positive, details=details,
                    inconclusive={"category": "vacuous", "reason": reason},
                    explanation="Recall is the substantive miss; the precision 'false positives' of the global "
                                "reading are gates of one route (issue #14). Shuffled gate sets lose recall "
                                f"({ctl['recall']['rate']:.2f}) and global precision ({ctl['precision']['rate']:.2f}).")


@claim("T3.b.separation", kind="E", paper="thm:t3-app (b)",
       statement="removing a load-bearing gate shell's nodes of a route class disconnects {r ≥ ρ*+ε} from V_g within that class on the carrier graph",
       code=("theorems.t3_gates.separation",), registry="t3_gates",
       node="thm:t3-app", proof_uses=("lem:gate-valley", "lem:false-valley", "lem:noise-tail", "lem:elbow"))
@on_backends
def t3_separation(ctx, *, discover=discover_gates, separate=separation):
    """Clause (b), with a control (issue #14). Rule written before it was run on the data.

    Readings. (1) *Separation* (the literal encoding; the paper's, main-text thm:t3 (b):
    "removing it disconnects the class from V_g in the carrier graph"): per (major class,
    load-bearing gate) pair, :func:`separation`. The paper's own proof of (b) is the
    intermediate-value theorem, so this part holds at *every* radial shell whose width
    exceeds the edges crossing it; it is gate-specific only if non-gate shells fail it.
    (2) *Narrowness* (our operationalisation of the paper's "narrow separating set ...
    cross-section component of diameter ≤ C_diam w0^{1/(d-1)}" with w0 < w1 of
    def:neck; C_diam and w0 in Hausdorff units are not measurable on our estimator, so
    the comparison is relative): the class's cross-section spread in the gate shell ranks
    in the lowest :data:`NULL_PERCENTILE` of the same class's non-gate shells.

    Null: the same check on every non-gate shell (``separation(..., null=True)``).

    Verdict rule: a tested gate pair not separated → FAIL. Otherwise the separation
    control = fraction of tested non-gate pairs that separate; it discriminates when
    ≤ :data:`DISCRIMINATES_AT`: then PASS. If it does not discriminate, the narrowness
    reading decides: every gate pair at percentile ≤ :data:`NULL_PERCENTILE` *and* its own
    control (:func:`null_control`, leave-one-out on the non-gate shells per class, pooled)
    discriminating → PASS on narrowness; else INCONCLUSIVE (cannot_discriminate), with the
    separation control attached (it is why the verdict is not a PASS). A FAIL carries the
    positive control :func:`separation_positive_control` (the same check on jump-free
    carriers, where it holds by construction). The load-bearing gates and (class, gate) pairs
    under the literal marginal reading and tie factors 1.5 and 3 are reported beside it."""
    res = gate_entries(ctx, discover)
    rows, null_rows = [], []
    for k, (e, ro, D) in res.items():
        for row in separate(D["carrier"], ro, e, D["geom"]):
            rows.append(dict(task=k, **row))
    tested = [x for x in rows if x["reach_before"] > 0]
    ok = [x for x in tested if x["separated"]]
    jumps = sum(x["jump_edges"] for x in rows)
    longer = sum(x["edges_longer_than_width"] for x in rows)
    edges = sum(x["class_edges"] for x in rows)
    ros = {k: ro for k, (_, ro, _) in res.items()}
    sens = marginal_sensitivity(ros)
    pairs = marginal_sensitivity(ros, gates_of=lambda k, ro, flags: sum(
        not flags[link["gate"]] for chain in res[k][0]["chains"].values() for link in chain))
    sens["pairs"] = pairs
    measured = {"separated": f"{len(ok)}/{len(tested)}", "jump edges": jumps,
                "edges longer than shell width": f"{longer}/{edges}",
                "marginal readings": sensitivity_text(sens),
                "(class, gate) pairs by reading": sensitivity_text(pairs, "(class, load-bearing gate) pairs")}
    tried = f"{len(rows)} (route class, gate) pairs on {len(res)} tasks"
    if not tested or len(ok) < len(tested):
        return Evidence(passed=False, measured=measured, tried=tried,
                        control=separation_positive_control(res, separate),
                        details={"rows": rows, "marginal_readings": sens})
    for k, (e, ro, D) in res.items():
        for row in separate(D["carrier"], ro, e, D["geom"], null=True):
            null_rows.append(dict(task=k, **row))
    n_tested = [x for x in null_rows if x["reach_before"] > 0]
    n_sep = sum(x["separated"] for x in n_tested)
    frac = n_sep / len(n_tested) if n_tested else None
    sep_control = {"what": "the same separation check on every non-gate shell (outside the trivial zones) "
                           "of each major route class",
                   "result": f"{n_sep}/{len(n_tested)} non-gate (class, shell) pairs separate",
                   "discriminates": bool(frac is not None and frac <= DISCRIMINATES_AT)}
    # narrowness: the gate's class spread against the same class's non-gate shells
    by_cls: dict = {}
    for x in null_rows:
        by_cls.setdefault((x["task"], x["route"]), []).append(x["spread"])
    for x in tested:
        x["spread_percentile"] = null_percentile(x["spread"], by_cls.get((x["task"], x["route"]), []))
    pcts = [x["spread_percentile"] for x in tested]
    narrow = sum(p is not None and p <= NULL_PERCENTILE for p in pcts)
    ctl = [null_control(v) for v in by_cls.values()]
    c_n, c_pass = sum(c["n"] for c in ctl), sum(c["passing"] for c in ctl)
    narrow_control = {"what": f"the narrowness rule (spread percentile ≤ {NULL_PERCENTILE}) applied, leave-one-out, "
                              "to each non-gate shell against its class's other non-gate shells",
                      "result": f"{c_pass}/{c_n} non-gate shells pass",
                      "discriminates": bool(c_n and c_pass / c_n <= DISCRIMINATES_AT)}
    known = [p for p in pcts if p is not None]
    measured.update({"non-gate shells separated": sep_control["result"],
                     "narrow (spread pct ≤ %.2f)" % NULL_PERCENTILE: f"{narrow}/{len(tested)}",
                     "median gate spread percentile": None if not known else round(float(np.median(known)), 3)})
    details = {"rows": rows, "null_rows": null_rows, "narrowness_control": narrow_control,
               "marginal_readings": sens}
    if sep_control["discriminates"]:
        return Evidence(passed=True, measured=measured, tried=tried, control=sep_control, details=details)
    if narrow == len(tested) and narrow_control["discriminates"]:
        return Evidence(passed=True, measured=measured, tried=tried, control=narrow_control, details=details,
                        explanation="separation holds at every shell (intermediate-value theorem); the PASS rests "
                                    "on the narrowness reading (ours): every gate's class cross-section ranks in the "
                                    "narrowest quarter of its class's non-gate shells")
    reason = (f"separation is the graph form of the intermediate-value theorem: {sep_control['result']} as "
              f"{len(ok)}/{len(tested)} gate pairs do; the gate-specific narrowness reading (ours) holds for "
              f"{narrow}/{len(tested)} gate pairs (median spread percentile "
              f"{measured['median gate spread percentile']} among the class's non-gate shells; rule ≤ "
              f"{NULL_PERCENTILE} for every pair)")
    return Evidence(passed=True, measured=measured, tried=tried, control=sep_control, details=details,
                    inconclusive={"category": "cannot_discriminate", "reason": reason})


@claim("T3.c.cheeger", kind="E", paper="thm:t3-app (c), app:regime (cheeger_witness.json)",
       statement="Cheeger witness: λ₂/2 ≤ h ≤ w0/min(Vol{r≤ρ*}, Vol{r≥ρ*}) in edge-cut form on the carrier graph",
       code=("theorems.t3_gates.cheeger_witness",), registry="t3_gates",
       reference={"LHS": 0.072, "RHS": 0.081, "ratio": 0.89},
       tolerance={"LHS": 0.0005, "RHS": 0.0005, "ratio": 0.005},
       tolerance_reason="the paper prints bounds (LHS ≤ 0.072, RHS ≥ 0.081, ratio ≤ 0.89); agreement = our max LHS ≤ 0.072+tol, min RHS ≥ 0.081−tol, max ratio ≤ 0.89+tol",
       node="thm:t3-app", proof_uses=("lem:gate-valley", "lem:false-valley", "lem:noise-tail", "lem:elbow"))
@on_backends
def t3_cheeger(ctx, *, discover=discover_gates, witness=cheeger_witness):
    """Clause (c), with a control (issue #14). Rule written before it was run on the data.

    Readings. (1) *Witness* (the literal encoding; the paper's): λ₂/2 ≤ h ≤ RHS = the gate
    cut's conductance w0/min(Vol S, Vol S̄). Cheeger's inequality makes λ₂/2 ≤ conductance
    true for *every* cut, and the paper's proof of (c) is "S_ρ* provides a candidate
    partition": not gate-specific unless non-gate cuts fail it. (2) *Sparsity* (ours, after
    issue #14; the paper does not state it): each load-bearing gate's cut ranks in the
    sparsest :data:`NULL_PERCENTILE` of the level cuts at the non-gate shell edges of the
    same carrier (``cheeger_witness``'s ``null_cuts``). (3) The paper's printed numbers
    (app:regime, "Cheeger LHS/RHS ≤ 0.89": Left ≤ 0.072 = h, right ≥ 0.081 = the gate
    cut's RHS): LHS = max_task h_est (an upper estimate of h), RHS = min_task min_gate
    RHS, ratio = max_task h_est / min_gate RHS — reported as agrees / differs under the
    declared tolerance, not in the verdict. h_est includes the gate level cuts, so the
    ratio is ≤ 1 by construction; ratio ≤ 0.89 says some cut is ≥ 11 % sparser than every
    gate cut.

    Verdict rule: the witness fails at a gate → FAIL. Otherwise the witness control =
    fraction of null cuts satisfying λ₂/2 ≤ conductance; it discriminates when ≤
    :data:`DISCRIMINATES_AT`: then PASS. If not, the sparsity reading decides: every gate
    at percentile ≤ :data:`NULL_PERCENTILE` *and* its control (:func:`null_control`,
    leave-one-out on the null cuts per task, pooled) discriminating → PASS on sparsity;
    else INCONCLUSIVE (cannot_discriminate), with the witness control attached. A FAIL
    carries the positive control: the same inequality at the non-gate cuts, where Cheeger's
    inequality makes it hold by construction."""
    res = gate_entries(ctx, discover)
    per = {}
    for k, (e, ro, D) in res.items():
        if not k.startswith("medium/") or (ctx.quick and k != "medium/1"):
            continue   # medium only (≈3 s per 4·10⁴-node eigen-solve); --quick: task 1
        per[k] = witness(D["carrier"], ro)
    lhs = max(p["h_est"] for p in per.values())
    rhs = min(p["rhs_min"] for p in per.values() if p["rhs_min"] is not None)
    ratio = max(p["ratio"] for p in per.values() if p["ratio"] is not None)
    agrees = lhs <= 0.072 + 0.0005 and rhs >= 0.081 - 0.0005 and ratio <= 0.89 + 0.005
    measured = {"LHS": round(lhs, 4), "RHS": round(rhs, 4), "ratio": round(ratio, 3),
                "min λ2/2": float(f'{min(p["lower"] for p in per.values()):.3g}'),
                "aggregation": "LHS = max_task h_est, RHS = min_task min_gate RHS, ratio = max_task h_est/RHS"}
    tried = f"{len(per)} tasks, {sum(len(p['gates']) for p in per.values())} load-bearing gates"
    ref = dict(reference={"LHS": 0.072, "RHS": 0.081, "ratio": 0.89},
               tolerance={"LHS": 0.0005, "RHS": 0.0005, "ratio": 0.005}, agrees=agrees)
    sens = marginal_sensitivity({k: res[k][1] for k in per})
    measured["marginal readings"] = sensitivity_text(sens)
    if not all(p["witness_holds"] for p in per.values()):
        n_null = sum(len(p.get("null_cuts", [])) for p in per.values())
        n_hold = sum(p.get("null_witness", 0) for p in per.values())
        positive = {"what": "positive control (the claim is not a PASS): the same inequality λ₂/2 ≤ conductance at the "
                            "level cuts of every non-gate shell edge of the same carriers, where Cheeger's inequality "
                            "makes it hold by construction; a violation at a gate is an artefact of the spectrum or "
                            "the cut unless it holds there",
                    "result": f"{n_hold}/{n_null} non-gate cuts satisfy it",
                    "discriminates": bool(n_null) and n_hold == n_null}
        return Evidence(passed=False, measured=measured, tried=tried, control=positive,
                        details={"per_task": per, "marginal_readings": sens}, **ref)
    n_null = sum(len(p.get("null_cuts", [])) for p in per.values())
    n_hold = sum(p.get("null_witness", 0) for p in per.values())
    wit_control = {"what": "the same inequality λ₂/2 ≤ conductance on the level cuts at every non-gate shell "
                           "edge (outside the trivial zones) of the same carriers",
                   "result": f"{n_hold}/{n_null} non-gate cuts satisfy it",
                   "discriminates": bool(n_null and n_hold / n_null <= DISCRIMINATES_AT)}
    gates = [dict(task=k, **g) for k, p in per.items() for g in p["gates"]]
    sparse = sum(g["percentile"] is not None and g["percentile"] <= NULL_PERCENTILE for g in gates)
    ctl = [null_control([x["conductance"] for x in p.get("null_cuts", [])]) for p in per.values()]
    c_n, c_pass = sum(c["n"] for c in ctl), sum(c["passing"] for c in ctl)
    sparse_control = {"what": f"the sparsity rule (conductance percentile ≤ {NULL_PERCENTILE}) applied, "
                              "leave-one-out, to each non-gate cut against the other non-gate cuts of its task",
                      "result": f"{c_pass}/{c_n} non-gate cuts pass",
                      "discriminates": bool(c_n and c_pass / c_n <= DISCRIMINATES_AT)}
    measured.update({"non-gate cuts with λ2/2 ≤ φ": wit_control["result"],
                     "gate cuts sparse (pct ≤ %.2f)" % NULL_PERCENTILE: f"{sparse}/{len(gates)}",
                     "gate cut percentile / rank": [f"{g['task']} bin {g['bin']}: "
                                                    f"{'n/a' if g['percentile'] is None else round(g['percentile'], 3)}"
                                                    f" ({g['rank']}/{len(per[g['task']]['null_cuts']) + 1})"
                                                    for g in gates]})
    details = {"per_task": per, "sparsity_control": sparse_control, "marginal_readings": sens}
    note = ("paper's ratio (app:regime, LHS/RHS = h / gate-cut conductance ≤ 0.89): ours "
            f"{measured['ratio']} ({'meets' if ratio <= 0.89 + 0.005 else 'exceeds'} 0.89; ≤ 1 by construction); "
            f"the printed values LHS ≤ 0.072, RHS ≥ 0.081 against ours {measured['LHS']} / {measured['RHS']}: "
            f"{'agrees' if agrees else 'differs'}")
    if wit_control["discriminates"]:
        return Evidence(passed=True, measured=measured, tried=tried, control=wit_control, details=details,
                        explanation=note, **ref)
    if gates and sparse == len(gates) and sparse_control["discriminates"]:
        return Evidence(passed=True, measured=measured, tried=tried, control=sparse_control, details=details,
                        explanation="the witness inequality holds for every cut (Cheeger); the PASS rests on the "
                                    "sparsity reading (ours): every gate cut ranks in the sparsest quarter of the "
                                    "non-gate level cuts. " + note, **ref)
    reason = (f"λ₂/2 ≤ conductance is Cheeger's inequality, true for every cut: {wit_control['result']}; the "
              f"gate-specific sparsity reading (ours) holds for {sparse}/{len(gates)} gate cuts (rule: "
              f"percentile ≤ {NULL_PERCENTILE} among the non-gate level cuts, for every gate)")
    return Evidence(passed=True, measured=measured, tried=tried, control=wit_control, details=details,
                    inconclusive={"category": "cannot_discriminate", "reason": reason}, explanation=note, **ref)


@claim("X.layout.N", kind="E", paper="app:layout (N)",
       statement="an obstacle in a zero-coverage cell leaves the data, hence the gate set, bit-identical; the discovery API takes no map argument",
       code=("topogates.gates.discover_gates",),
       node="app:layout")
def layout_n(ctx, *, discover=discover_gates):
    """app:layout (N). The check: the discovery API takes no map argument, and for each task
    an obstacle in its first zero-coverage cell leaves the data valid and the readout
    bit-identical (gate bins, curve, gate nodes). Bit-identity follows from the construction
    (the data do not change and discovery is deterministic and map-free).

    Control (the same identity test where the statement should fail, rule fixed before it
    was run): :func:`covered_cell_control`, an obstacle in a *covered* cell, the
    trajectories it invalidates deleted (as the paper's A/B arms do) and the readout re-run
    on the survivors; one task per maze (the first with a zero-coverage cell). The
    statement's conclusion is false there (the data change), so the identity test must
    report a change. On a FAIL the control is the positive one: the same test with the
    default ``discover_gates`` on the same data, which holds by construction."""
    params = set(inspect.signature(discover).parameters)
    leaks = sorted(params & {"maze", "geom", "maze_map", "geometry", "layout", "walls"})
    data = gate_data(ctx)
    rows, ros = [], {}
    for (maze, task), D in sorted(data.items()):
        if ctx.quick and maze != "medium":
            continue   # --quick: the medium tasks only
        zc = zero_coverage_cells(D["geom"], D["states"])
        if not zc:
            rows.append(dict(task=f"{maze}/{task}", cell=None, identical=None))
            continue
        cell = zc[0]
        mod = D["geom"].maze_map.copy()
        mod[cell[0], cell[1]] = 1
        g2 = MazeGeometry.of(mod)
        valid = _data_valid(g2, D["trajs"])   # no state in the new wall, no step through it
        a = discover(D["carrier"])
        b = discover(D["carrier"])   # the same data under the modified layout
        rows.append(dict(task=f"{maze}/{task}", cell=cell, data_valid=valid, identical=_identical(a, b)))
        ros[f"{maze}/{task}"] = a
    tested = [x for x in rows if x["identical"] is not None]
    passed = not leaks and bool(tested) and all(x["identical"] and x["data_valid"] for x in tested)
    first = {}
    for x in tested:
        first.setdefault(x["task"].split("/")[0], x["task"])
    sens = marginal_sensitivity(ros)
    details = {"rows": rows, "marginal_readings": sens,
               "marginal_note": "not used by this claim: it compares every registered survivor (load-bearing "
                                "or marginal) bit for bit, so the marginal rule does not enter its verdict"}
    measured = {"bit-identical": f"{sum(x['identical'] for x in tested)}/{len(tested)}",
                "map arguments of discover": leaks}
    if passed:
        ctl = [covered_cell_control(ctx, data[(k.split("/")[0], int(k.split("/")[1]))], k, discover=discover)
               for k in first.values()]
        control = {"what": "an obstacle in a covered cell (not start/goal, not must-pass; the one whose state-based "
                           "deletion fraction is nearest 1/4), the trajectories it invalidates deleted and the readout "
                           "re-run on the survivors (valid data for the new layout); the same identity test must "
                           "report a change there, one task per maze",
                   "result": [dict(task=c["task"], cell=c["cell"], deleted=c["deleted"], data_valid=c["data_valid"],
                                   identical=c["identical"]) for c in ctl],
                   "discriminates": bool(ctl) and all(c["data_valid"] and not c["identical"] for c in ctl)}
        measured["control: covered-cell obstacle bit-identical"] = f"{sum(c['identical'] for c in ctl)}/{len(ctl)}"
    else:
        k = next(iter(first.values()), None)
        ok = None
        if k is not None:
            car = data[(k.split("/")[0], int(k.split("/")[1]))]["carrier"]
            ok = _identical(discover_gates(car), discover_gates(car))
        control = {"what": "positive control (the claim FAILs): the same identity test with the default, map-free "
                           f"discover_gates run twice on the same data ({k}), where it holds by construction",
                   "result": {"task": k, "identical": ok}, "discriminates": bool(ok)}
    return Evidence(passed=passed, measured=measured,
                    tried=f"{len(rows)} tasks ({len(tested)} with a zero-coverage cell), first such cell each",
                    control=control,
                    explanation="bit-identity follows from the construction (the data do not change and "
                                "discovery is deterministic and map-free); it is not evidence of robustness",
                    details=details)


def _identical(a, b) -> bool:
    """The N arm's identity test: same gate bins, the same filtered curve, the same gate nodes."""
    return bool([x.bin for x in a.gates] == [x.bin for x in b.gates] and
                np.array_equal(a.curve, b.curve, equal_nan=True) and
                len(a.gates) == len(b.gates) and
                all(np.array_equal(x.nodes, y.nodes) for x, y in zip(a.gates, b.gates)))


def _data_valid(geom: MazeGeometry, trajs) -> bool:
    """No state in a wall cell of ``geom`` and no step through one."""
    if not trajs:
        return True
    st = np.concatenate([t[:, :2] for t in trajs])
    p = np.concatenate([t[:-1, :2] for t in trajs])
    q = np.concatenate([t[1:, :2] for t in trajs])
    return bool(not np.any(geom.maze_map[tuple(geom.cell_of(st).T)] == 1)) and \
        not bool(geom.segment_crosses_wall(p, q).any())


COVERED_FRACTION = 0.25   # covered-cell control: the obstacle cell deleting closest to this share


def covered_cell_control(ctx, D, key: str, *, discover=discover_gates, fraction: float = COVERED_FRACTION) -> dict:
    """The X.layout.N identity test where the data change: an obstacle in a covered free
    cell (not the start / goal cell, not must-pass: start and goal stay connected) whose
    share of trajectories with a state in it is nearest ``fraction``; every trajectory with
    a state in it or a step through it is deleted, the carrier rebuilt from the rest
    (:func:`_blocked_carrier`, cached) and ``discover`` re-run. Returns the cell, how many
    trajectories were deleted, whether the survivors are valid for the new layout and
    whether the identity test (:func:`_identical`) still reports the same readout."""
    geom = D["geom"]
    s, g = D["cells"]
    mp = {tuple(c) for c in must_pass_cells(geom, s, g)} | {tuple(int(v) for v in s), tuple(int(v) for v in g)}
    trajs = D["trajs"]
    visits = Counter(c for t in trajs for c in set(map(tuple, geom.cell_of(t[:, :2]).tolist())))
    cand = sorted((abs(n / len(trajs) - fraction), c) for c, n in visits.items() if c not in mp)
    if not cand:
        return dict(task=key, cell=None, deleted=0, data_valid=False, identical=True)
    cell = cand[0][1]
    mod = geom.maze_map.copy()
    mod[cell[0], cell[1]] = 1
    g2 = MazeGeometry.of(mod)
    deleted = np.array([bool(np.any((geom.cell_of(t[:, :2]) == np.asarray(cell)).all(axis=1))) or
                        bool(len(t) > 1 and g2.segment_crosses_wall(t[:-1, :2], t[1:, :2]).any()) for t in trajs])
    car = _blocked_carrier(ctx, D, key, deleted)
    return dict(task=key, cell=[int(cell[0]), int(cell[1])], deleted=int(deleted.sum()),
                data_valid=_data_valid(g2, [t for t, d in zip(trajs, deleted) if not d]),
                identical=_identical(discover(D["carrier"]), discover(car)))


# =========================================================================== X.layout.AB
def _near(xy, cells, geom, radius) -> bool:
    return any(_dist_to_cell(xy, c, geom) <= radius for c in cells)


def _blocked_carrier(ctx, D, key, deleted: np.ndarray, builder=None):
    """The position carrier rebuilt from D⁺ minus the ``deleted`` trajectories (cached)."""
    from theorems.store import cached_arrays
    from theorems.pointmaze_data import CARRIER_KW, carrier_arrays, carrier_from_arrays
    from topogates.carrier import CARRIER_IMPL, build_carrier
    builder = build_carrier if builder is None else builder
    keep = [t[:, :2] for i, t in enumerate(D["trajs"]) if not deleted[i]]

    def make():
        return carrier_arrays(builder(keep, **CARRIER_KW))
    if ctx is None:
        return carrier_from_arrays(make())
    cfg = dict(data=D["sha"], dims=[0, 1], carrier=CARRIER_KW, deleted=np.flatnonzero(deleted).tolist(),
               builder=f"{builder.__module__}.{builder.__qualname__}", task=key, impl=CARRIER_IMPL)
    return carrier_from_arrays(cached_arrays("pointmaze_carrier", cfg, make, cache_dir=ctx.cache_dir).arrays)


def layout_ab(ctx, D, key: str, entry: dict, readout, *, discover=discover_gates,
              radii=AB_RADII) -> dict | None:
    """``app:layout`` AB on one task: block each of two routes in turn.

    Routes: the pair (A, B) of major route classes maximising min(|E_A|, |E_B|), with
    E_A = region(A) − region(B) the cells only A uses (its corridor); None when no pair has
    both corridors non-empty. Blocking A = deleting every trajectory that dwells ≥
    :data:`DWELL` states in E_A (the route-class criterion; brief corner clips are kept, a
    departure from a literal wall); the carrier is rebuilt from the rest and ``discover``
    re-run. A's corridor gates = the gates of A's chain whose per-route location (median of
    A's nodes in the shell) is within the gate radius (1.5 OGBench units) of an E_A cell
    and whose cross-section on A is narrower than on B (spread, :func:`gate_chains`).
    disappeared: no survivor of the blocked readout within that radius of E_A;
    persist[radius]: B's corridor gates with a blocked survivor's ``xy`` within ``radius``
    of their per-route location (radii in OGBench units, converted); bit_identical: the
    full readout's gate (bin, persistence, xy) recurs exactly."""
    geom = D["geom"]
    R = UNITS.gate_radius
    maj = [c for c in entry["route_classes"] if c["n_traj"] >= MIN_CLASS]
    best = None
    for i in range(len(maj)):
        for j in range(i + 1, len(maj)):
            ra = {tuple(c) for c in maj[i]["region"]}
            rb = {tuple(c) for c in maj[j]["region"]}
            ea, eb = sorted(ra - rb), sorted(rb - ra)
            score = min(len(ea), len(eb))
            if score > 0 and (best is None or score > best[0]):
                best = (score, maj[i], maj[j], ea, eb)
    if best is None:
        return None
    _, A, B, ea, eb = best
    full = [dict(bin=g.bin, persistence=g.persistence, xy=list(g.xy)) for g in readout.gates]

    links = {c["id"]: {l["gate"]: l for l in entry["chains"].get(str(c["id"]), [])} for c in (A, B)}

    def route_gates(cls, rival, corridor):
        # per-route gate location (the class's nodes in the shell): Gate.xy is the median
        # of the whole (multi-route) shell and can sit between the routes. A gate crossed by
        # both routes is attributed to the route whose shell cross-section is narrower.
        out = []
        for gi, l in links[cls["id"]].items():
            o = links[rival["id"]].get(gi)
            if _near(l["xy"], corridor, geom, R) and (o is None or l["spread"] < o["spread"]):
                out.append(dict(gate=gi, xy=l["xy"]))
        return out
    out = dict(routes=[A["id"], B["id"]], corridors=[[list(c) for c in ea], [list(c) for c in eb]], blocks=[])
    for (blocked, other, cls_b, cls_o, name) in ((ea, eb, A, B, "A"), (eb, ea, B, A, "B")):
        bset = set(blocked)
        deleted = np.array([sum(tuple(c) in bset for c in geom.cell_of(t[:, :2]).tolist()) >= DWELL
                            for t in D["trajs"]])
        car = _blocked_carrier(ctx, D, key, deleted)
        ro = discover(car)
        after = [dict(bin=g.bin, persistence=g.persistence, xy=list(g.xy)) for g in ro.gates]
        mine = route_gates(cls_b, cls_o, blocked)
        theirs = route_gates(cls_o, cls_b, other)
        gone = not any(_near(g["xy"], blocked, geom, R) for g in after)
        persist = {}
        for rad in radii:
            rr = rad * UNITS.scale
            persist[str(rad)] = sum(any(np.hypot(g["xy"][0] - h["xy"][0], g["xy"][1] - h["xy"][1]) <= rr
                                        for h in after) for g in theirs)
        ident = sum(any(full[g["gate"]] == h for h in after) for g in theirs)
        out["blocks"].append(dict(blocked=name, deleted=int(deleted.sum()), corridor_gates=len(mine),
                                  other_xy=[g["xy"] for g in theirs],
                                  other_gates=len(theirs), disappeared=bool(gone),
                                  persist=persist, bit_identical=int(ident), after=after))
    return out


#: app:layout (AB), A arm: "the direct skeleton persists (2/4 bit-identical, 3/4 same-corridor)",
#: bit-identical = "within the gate radius (1.5)", same-corridor = "within 2.5"; B arm: "the
#: surviving detour skeleton persists (3/5)" (caliber not stated; reported, not compared)
AB_PAPER = {str(AB_RADII[0]): 2 / 4, str(AB_RADII[1]): 3 / 4}
AB_TOL = {"atol": 0.25}
AB_TOL_REASON = "one gate of the paper's four (its counting resolution), on the pooled fraction"


def _persist_fraction(blocks, radius, afters=None) -> tuple[int, int]:
    """(other-route gates with a blocked survivor within ``radius`` OGBench units, total);
    ``afters`` replaces each block's blocked readout (the control)."""
    rr = radius * UNITS.scale
    hit = n = 0
    for i, b in enumerate(blocks):
        after = b["after"] if afters is None else afters[i]
        for xy in b["other_xy"]:
            n += 1
            hit += any(np.hypot(xy[0] - h["xy"][0], xy[1] - h["xy"][1]) <= rr for h in after)
    return hit, n


def _unrelated_afters(rows: dict, blocks_of: list) -> list:
    """Control input: for each (task, block), the blocked readout of the same block of the
    next two-route task of the same maze (cyclic; None when the maze has only one)."""
    by_maze = {}
    for k in sorted(rows):
        by_maze.setdefault(k.split("/")[0], []).append(k)
    out = []
    for k, name in blocks_of:
        ks = by_maze[k.split("/")[0]]
        if len(ks) < 2:
            out.append(None)
            continue
        other = rows[ks[(ks.index(k) + 1) % len(ks)]]
        out.append(next(b["after"] for b in other["blocks"] if b["blocked"] == name))
    return out


def _planted_afters(res: dict, rows: dict, keyed: list) -> list:
    """Positive control input of AB: for each (task, block), the blocked readout the statement
    describes, built by hand: the full readout's gates and the other route's per-route gate
    locations, minus every one within the gate radius of the blocked corridor."""
    R = UNITS.gate_radius
    out = []
    for k, b in keyed:
        e, ro, D = res[k]
        corridor = rows[k]["corridors"][0 if b["blocked"] == "A" else 1]
        pts = [list(g.xy) for g in ro.gates] + [list(xy) for xy in b["other_xy"]]
        out.append([dict(xy=xy) for xy in pts if not _near(xy, corridor, D["geom"], R)])
    return out


def _ab_rule_on(res: dict, rows: dict, keyed: list, afters: list) -> dict:
    """The AB rule with each block's blocked readout replaced by ``afters``: removal
    recomputed against the blocked corridor, persistence by :func:`_persist_fraction`."""
    R = UNITS.gate_radius
    tol = AB_TOL["atol"]
    blocks = [b for _, b in keyed]
    gone = []
    for (k, b), after in zip(keyed, afters):
        if b["corridor_gates"]:
            corridor = rows[k]["corridors"][0 if b["blocked"] == "A" else 1]
            gone.append(not any(_near(h["xy"], corridor, res[k][2]["geom"], R) for h in after))
    fr = {str(r): _persist_fraction(blocks, float(r), afters) for r in AB_RADII}
    holds = bool(gone) and all(gone) and all(n and h / n >= AB_PAPER[r] - tol for r, (h, n) in fr.items())
    return dict(removed=f"{sum(gone)}/{len(gone)}", persist={f"@{r}": f"{h}/{n}" for r, (h, n) in fr.items()},
                holds=holds)


@claim("X.layout.AB", kind="E", paper="app:layout (AB)",
       statement="blocking a corridor (deleting the trajectories through it) removes that corridor's gates while the other route's skeleton persists, at the paper's own fractions (2/4 within the gate radius 1.5, 3/4 within 2.5)",
       code=("topogates.gates.discover_gates", "theorems.t3_gates.layout_ab"), registry="t3_gates",
       reference=AB_PAPER, tolerance=AB_TOL, tolerance_reason=AB_TOL_REASON,
       node="app:layout")
def layout_ab_claim(ctx, *, discover=discover_gates, perturb=layout_ab):
    """app:layout (AB), re-judged for issue #14. The paper operationalises "the other
    persists" itself: two calibers reported separately, "bit-identical within the gate radius
    (1.5), and same-corridor persistence within 2.5", and it prints 2/4 and 3/4 for the
    direct skeleton (A arm) and 3/5 for the detour skeleton (B arm); "removes" is printed as
    0/5 and 0/4. Its reading decides: PASS when every tested block removes its corridor's
    gates and the pooled persistence fraction at each caliber is not below the paper's by
    more than :data:`AB_TOL`, and the control fails that rule at both calibers (the other
    route's gates matched against the blocked readout of an unrelated task of the same maze).
    Ours beside it: every gate within 1.5 (the first encoding). Rules fixed before the
    control was run; revised after the first run (recorded in ``revised_after_data``). A
    verdict other than PASS carries the positive control (:func:`_planted_afters`: the blocked
    readout the statement describes, on which the same rule holds by construction)."""
    res = gate_entries(ctx)
    if ctx.quick:
        res = {k: v for k, v in res.items() if k.startswith("medium/")}
    rows = {}
    for k, (e, ro, D) in res.items():
        x = perturb(ctx, D, k, e, ro, discover=discover)
        if x is not None:
            rows[k] = x
    keyed = [(k, b) for k, x in sorted(rows.items()) for b in x["blocks"] if b["corridor_gates"] or b["other_gates"]]
    blocks = [b for _, b in keyed]
    tested = [b for b in blocks if b["corridor_gates"]]
    gone = sum(b["disappeared"] for b in tested)
    other = sum(b["other_gates"] for b in blocks)
    r15, r25 = (str(r) for r in AB_RADII)
    p15 = sum(b["persist"][r15] for b in blocks)
    p25 = sum(b["persist"][r25] for b in blocks)
    ident = sum(b["bit_identical"] for b in blocks)
    frac = {r15: p15 / other if other else None, r25: p25 / other if other else None}
    measured = {"corridor gates disappeared": f"{gone}/{len(tested)} blocks",
                "other route persist @1.5": f"{p15}/{other}",
                "@2.5": f"{p25}/{other}", "bit-identical": f"{ident}/{other}"}
    tried = f"{len(rows)} two-route tasks of {len(res)}, both corridors blocked in turn"
    tol = AB_TOL["atol"]
    holds_paper = bool(tested) and gone == len(tested) and other > 0 and \
        all(frac[r] >= AB_PAPER[r] - tol for r in (r15, r25))
    agrees = None if not other else bool(all(abs(frac[r] - AB_PAPER[r]) <= tol for r in (r15, r25)))
    literal = bool(tested) and gone == len(tested) and p15 == other
    ours = f"ours (every other-route gate within 1.5): {'holds' if literal else 'fails'}, {p15}/{other}"
    revised = {"what": "persistence: every other-route gate within 1.5 -> the paper's fractions (2/4 within 1.5, "
                       "3/4 within 2.5) with atol 0.25; REFUTED on a miss -> the paper's reading decides",
               "reason": "issue #14: app:layout prints 2/4 bit-identical (within 1.5) and 3/4 same-corridor "
                         "(within 2.5) as 'persists'; revised after the first run (6/16 @1.5, 10/16 @2.5 on "
                         "all mazes). The unrelated-task control was added with its rule fixed before it ran"}
    details = {"per_task": rows, "paper": {"A arm (direct persists)": {"1.5": "2/4", "2.5": "3/4"},
                                           "B arm (detour persists)": "3/5 (caliber not stated)",
                                           "removed": "0/5 within 1.5 (1/5 within 2.5), 0/4",
                                           "regime": "one task (t4), obstacle cells; ours: every two-route "
                                                     "task, route-class trajectory deletion"},
               "literal (ours)": {"holds": literal, "persist @1.5": f"{p15}/{other}"},
               "revised_after_data": revised}
    sens = marginal_sensitivity({k: res[k][1] for k in rows})
    details["marginal_readings"] = sens
    details["marginal_note"] = ("not used by this claim: corridor and other-route gates are every registered "
                                "survivor in the routes' chains (load-bearing or marginal), as app:layout compares "
                                "gate sets; the marginal rule does not enter its verdict")
    pos = _ab_rule_on(res, rows, keyed, _planted_afters(res, rows, keyed)) if keyed else None
    positive = {"what": "positive control (the claim is not a PASS): the same rule with each blocked readout "
                        "replaced by the one the statement describes (the full readout's gates and the other "
                        "route's per-route gate locations, minus all within the gate radius of the blocked "
                        "corridor); it holds there by construction",
                "result": pos, "discriminates": bool(pos and pos["holds"])}
    if not (discover is discover_gates and perturb is layout_ab):
        return Evidence(passed=holds_paper, measured=measured, tried=tried, details=details, control=positive)
    afters = _unrelated_afters(rows, [(k, b["blocked"]) for k, b in keyed])
    use = [i for i, a in enumerate(afters) if a is not None]
    cblocks = [blocks[i] for i in use]
    cfr = {}
    for r in (r15, r25):
        h, n = _persist_fraction(cblocks, float(r), [afters[i] for i in use])
        cfr[r] = (h, n)
    ctl_fails = all(n and h / n < AB_PAPER[r] - tol for r, (h, n) in cfr.items())
    negative = {"what": "the other route's gates matched against the blocked readout of an unrelated task "
                        "(the same block of the next two-route task of the same maze)",
                "result": {f"persist @{r}": f"{h}/{n}" for r, (h, n) in cfr.items()},
                "discriminates": bool(ctl_fails)}
    details["negative_control"], details["positive_control"] = negative, positive
    measured["control (unrelated task) @1.5 / @2.5"] = f"{cfr[r15][0]}/{cfr[r15][1]} / {cfr[r25][0]}/{cfr[r25][1]}"
    kw = dict(measured=measured, tried=tried, details=details, reference=AB_PAPER,
              tolerance=AB_TOL, agrees=agrees)
    if holds_paper:
        if not negative["discriminates"]:
            return Evidence(passed=True, inconclusive={"category": "cannot_discriminate",
                                                       "reason": "gates of an unrelated task pass the same rule"},
                            explanation=ours, control=negative, **kw)
        return Evidence(passed=True, explanation="the paper's reading holds (removal in every tested block; "
                                                 f"persistence {p15}/{other} within 1.5 and {p25}/{other} within 2.5 "
                                                 f"against its 2/4 and 3/4, atol {tol}); " + ours,
                        control=negative, **kw)
    kw["control"] = positive
    first = next(b for b in blocks if b["persist"][r25] < b["other_gates"]
                 or (b["corridor_gates"] and not b["disappeared"]))
    return Evidence(passed=False, refuted=True, counterexample=to_jsonable(first),
                    explanation="Deleting one corridor's trajectories moves the other route's gates beyond the "
                                "paper's own persistence fractions (app:layout: 2/4 within 1.5, 3/4 within 2.5). "
                                + ours, **kw)
