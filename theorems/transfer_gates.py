"""The source side of ``X.transfer.frozen`` (:mod:`theorems.x_transfer`): the keypoint set of
every method on the source embodiment's carrier, and the writer of the registry
``transfer_gates`` that freezes them.

Kept apart from the claim so that the registry's code hash (``theorems.store``: the
modules its writer imports) covers what the frozen values depend on — the keypoint methods,
the data layer, the discovery chain — and not the deployment interface or the statistics.
The methods are described in :mod:`theorems.x_transfer`'s docstring.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from theorems.backends import requires
from theorems.embodiments import EMBODIMENTS, SOURCE, load_embodied, readouts
from theorems.store import RegistryPayload, registry_writer
from topogates.envs.pointmaze import UNITS, episode_seed

__all__ = ["RADIUS", "MAZES", "TASKS", "TARGETS", "METHODS", "COARSE_NODES", "KEYPOINT_SEED",
           "keypoints", "coarse_graph", "frozen_values", "write_transfer_gates"]

RADIUS = UNITS.gate_radius
MAZES = ("medium", "large")
TASKS = (2, 3, 4, 5)                    # tab:transfer's t2–t5
TARGETS = tuple(e for e in EMBODIMENTS if e != SOURCE)
METHODS = ("PH-pt", "direct", "random", "kmeans", "fps", "betweenness", "spectral", "PH-target")
COARSE_NODES = 600
KEYPOINT_SEED = 0


# =========================================================================== keypoints
def _snap(carrier, xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(xy, float).reshape(-1, 2)
    if not len(xy):
        return xy
    return carrier.xy[cKDTree(carrier.xy).query(xy, k=1)[1]]


def _suppress(order: np.ndarray, xy: np.ndarray, k: int, radius: float) -> list:
    """The first k indices of ``order`` none of which lies within ``radius`` of an earlier pick."""
    out = []
    for i in order:
        if all(np.hypot(*(xy[i] - xy[j])) > radius for j in out):
            out.append(int(i))
            if len(out) == k:
                break
    return out


def _fps(xy: np.ndarray, k: int, first: int) -> np.ndarray:
    idx = [int(first)]
    d = np.hypot(*(xy - xy[first]).T)
    while len(idx) < k:
        i = int(np.argmax(d))
        idx.append(i)
        d = np.minimum(d, np.hypot(*(xy - xy[i]).T))
    return np.asarray(idx, np.int64)


def coarse_graph(carrier, m: int = COARSE_NODES):
    """(representative node ids (m,), networkx Graph on 0..m-1 with weights = xy distance):
    farthest-point representatives of the carrier nodes, adjacent when some carrier edge
    joins their Voronoi cells (map-free: the carrier's own connectivity decides)."""
    import networkx as nx
    m = min(m, carrier.n_nodes)
    reps = _fps(carrier.xy, m, int(np.argmax(carrier.radial)))
    owner = cKDTree(carrier.xy[reps]).query(carrier.xy, k=1)[1]
    u, v, _ = carrier.edges()
    a, b = owner[u], owner[v]
    keep = a != b
    pairs = np.unique(np.sort(np.column_stack([a[keep], b[keep]]), axis=1), axis=0)
    G = nx.Graph()
    G.add_nodes_from(range(m))
    for i, j in pairs.tolist():
        G.add_edge(i, j, weight=float(np.hypot(*(carrier.xy[reps[i]] - carrier.xy[reps[j]]))))
    return reps, G


def keypoints(method: str, carrier, k: int, *, gates_xy=None, seed: int = KEYPOINT_SEED) -> np.ndarray:
    """(k', 2) keypoints of ``method`` on ``carrier`` (k' = k, fewer only if the carrier has
    fewer distinct candidates), snapped to carrier nodes. ``gates_xy``: the PH set (for
    ``PH-pt`` / ``PH-target``)."""
    rng = np.random.default_rng(episode_seed("transfer.keypoints", method, seed))
    if method in ("PH-pt", "PH-target"):
        return _snap(carrier, gates_xy)
    if method == "direct" or k == 0:
        return np.zeros((0, 2))
    xy = carrier.xy
    if method == "random":
        return xy[rng.choice(carrier.n_nodes, size=min(k, carrier.n_nodes), replace=False)]
    if method == "kmeans":
        from scipy.cluster.vq import kmeans2
        cent, _ = kmeans2(xy, k, minit="++", seed=rng)
        return _snap(carrier, cent)
    if method == "fps":
        return xy[_fps(xy, k + 1, int(np.argmax(carrier.radial)))[1:]]   # the start-most node is the seed, not a pick
    if method in ("betweenness", "spectral"):
        import networkx as nx
        reps, G = coarse_graph(carrier)
        rxy = xy[reps]
        if method == "betweenness":
            bc = nx.betweenness_centrality(G, k=min(200, G.number_of_nodes()), seed=int(rng.integers(2 ** 31)),
                                           weight="weight")
            score = np.array([bc[i] for i in range(len(reps))])
            pick = _suppress(np.argsort(-score, kind="stable"), rxy, k, RADIUS)
            return rxy[pick]
        L = nx.normalized_laplacian_matrix(G, nodelist=range(len(reps)), weight=None).toarray()
        _, vec = np.linalg.eigh(L)
        pick = []
        for i in range(1, min(len(reps), k + 1 + 3 * k)):
            if len(pick) == k:
                break
            v = vec[:, i] * np.sign(vec[np.argmax(np.abs(vec[:, i])), i])   # sign fixed: deterministic
            for c in np.argsort(np.abs(v), kind="stable"):
                if all(np.hypot(*(rxy[c] - rxy[j])) > RADIUS for j in pick):
                    pick.append(int(c))
                    break
        return rxy[pick]
    raise ValueError(f"method: expected one of {METHODS}, got {method!r}")


# =========================================================================== registry
def _source_and_targets(ctx):
    data = load_embodied(ctx, mazes=MAZES, tasks=TASKS)
    return data, readouts(ctx, data)


def frozen_values(ctx) -> tuple[dict, dict]:
    """(values of ``transfer_gates``, data hashes): every method's keypoints per task."""
    data, ros = _source_and_targets(ctx)
    tasks, sha = {}, {}
    for maze in MAZES:
        for task in TASKS:
            src = data[(SOURCE, maze, task)]
            car = src["carrier"]
            ph = [list(g.xy) for g in ros[(SOURCE, maze, task)].load_bearing]
            k = len(ph)
            entry = {"k": k}
            for m in METHODS:
                if m == "PH-target":
                    for t in TARGETS:
                        own = [list(g.xy) for g in ros[(t, maze, task)].load_bearing]
                        entry[f"PH-target:{t}"] = keypoints("PH-target", car, len(own), gates_xy=own).tolist()
                    continue
                entry[m] = keypoints(m, car, k, gates_xy=ph).tolist()
            tasks[f"{maze}/{task}"] = entry
            for e in EMBODIMENTS:
                sha[f"{e}/{maze}/{task}"] = data[(e, maze, task)]["sha"]
    return {"tasks": tasks, "methods": list(METHODS), "targets": list(TARGETS), "source": SOURCE}, sha


@registry_writer("transfer_gates", description="keypoint sets frozen on the source embodiment (PH gates and the reference methods) for X.transfer.frozen")
@requires("ogbench")
def write_transfer_gates(ctx):
    values, sha = frozen_values(ctx)
    return RegistryPayload(values=values,
                           config=dict(source=SOURCE, targets=list(TARGETS), mazes=list(MAZES), tasks=list(TASKS),
                                       methods=list(METHODS), coarse_nodes=COARSE_NODES, keypoint_seed=KEYPOINT_SEED,
                                       snap="nearest source-carrier node", discover="topogates.gates.discover_gates(defaults)"),
                           seeds=[KEYPOINT_SEED], data_sha256=sha,
                           tolerances={"*": {"atol": 1e-9, "rtol": 0.0}})
