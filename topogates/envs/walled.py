"""Synthetic walled planar domains (ground truth for T2 and the door test).

A domain is the box [0, width] × [0, height] with axis-aligned wall rectangles
(slabs). Trajectories are noisy waypoint followers with states (x, y, vx, vy); they
never enter a wall (``asm:wall``: ρ = 0 on the walls). The wall geometry is ground
truth for checks only: no discovery function receives it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

__all__ = ["WalledDomain", "two_rooms", "vertical_walls", "segment_crosses", "grid_geodesic", "visibility_geodesic"]


def segment_crosses(p: np.ndarray, q: np.ndarray, rect) -> np.ndarray:
    """Whether segments p→q ((N, 2) arrays) intersect the closed rectangle
    ``rect = (x0, y0, x1, y1)`` — exact slab clipping (Liang–Barsky). Returns (N,) bool."""
    p = np.atleast_2d(np.asarray(p, float))
    q = np.atleast_2d(np.asarray(q, float))
    t0, t1 = _clip_interval(p, q, rect)
    return t0 <= t1


def _clip_interval(p, q, rect):
    """Liang–Barsky parameters [t0, t1] of the chord p→q inside ``rect`` (t0 > t1: miss).
    ``rect`` is one (x0, y0, x1, y1) or an (R, 4) array of them; then [t0, t1] are (N, R),
    each column computed with exactly the operations of its rectangle alone."""
    d = q - p
    if np.ndim(rect) == 2:
        rects = np.asarray(rect, float)
        x0, y0, x1, y1 = (rects[:, i][None, :] for i in range(4))
        d, p = d[:, :, None], p[:, :, None]
        shape = (len(p), rects.shape[0])
    else:
        x0, y0, x1, y1 = rect
        shape = (len(p),)
    t0 = np.zeros(shape)
    t1 = np.ones(shape)
    for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
        di, pi = d[:, axis], p[:, axis]
        par = np.abs(di) < 1e-15
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - pi) / di, (hi - pi) / di
        t0 = np.maximum(t0, np.where(par, np.where((pi < lo) | (pi > hi), np.inf, -np.inf),
                                     np.minimum(ta, tb)))
        t1 = np.minimum(t1, np.where(par, np.inf, np.maximum(ta, tb)))
    return t0, t1


@dataclass(frozen=True)
class WalledDomain:
    """Box [0, width] × [0, height] with wall rectangles ``walls`` = ((x0, y0, x1, y1), ...).

    ``start_box`` / ``goal`` / ``goal_radius``: where trajectories start and end;
    ``waypoints``: a list of routes, each a sequence of (x, y) points a trajectory
    follows between start and goal (e.g. through a door centre).
    """
    width: float
    height: float
    walls: tuple
    start_box: tuple
    goal: tuple
    goal_radius: float
    routes: tuple = field(default_factory=tuple)

    @property
    def w_min(self) -> float:
        """Smallest wall-slab width (``asm:wall``)."""
        return float(min(min(x1 - x0, y1 - y0) for x0, y0, x1, y1 in self.walls))

    def free(self, pts: np.ndarray, margin: float = 0.0) -> np.ndarray:
        pts = np.atleast_2d(pts)
        ok = (pts[:, 0] >= margin) & (pts[:, 0] <= self.width - margin) & \
             (pts[:, 1] >= margin) & (pts[:, 1] <= self.height - margin)
        for x0, y0, x1, y1 in self.walls:
            ok &= ~((pts[:, 0] >= x0 - margin) & (pts[:, 0] <= x1 + margin) &
                    (pts[:, 1] >= y0 - margin) & (pts[:, 1] <= y1 + margin))
        return ok

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` i.i.d. points uniform on the free space F (rejection sampling; the
        sampling model of ``asm:sampling``/``asm:wall`` with ρ = 1/area(F))."""
        out = np.empty((0, 2))
        while len(out) < n:
            m = max(64, int(1.3 * (n - len(out))) + 16)
            cand = rng.uniform([0.0, 0.0], [self.width, self.height], size=(m, 2))
            out = np.vstack([out, cand[self.free(cand)]])
        return out[:n]

    @property
    def free_area(self) -> float:
        """Area of F (walls are disjoint rectangles inside the box)."""
        walls = sum((min(x1, self.width) - max(x0, 0)) * (min(y1, self.height) - max(y0, 0))
                    for x0, y0, x1, y1 in self.walls)
        return float(self.width * self.height - walls)

    def crossing_length(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N,) length of the longest intersection of chord p→q with a single wall slab
        (the ``lem:filter`` (iii) crossing interval |I|; 0 where the chord misses)."""
        p = np.atleast_2d(np.asarray(p, float))
        q = np.atleast_2d(np.asarray(q, float))
        L = np.linalg.norm(q - p, axis=1)
        if not self.walls:
            return np.zeros(len(p))
        # all walls at once (the max over walls is exact in any order)
        t0, t1 = _clip_interval(p, q, np.asarray(self.walls, float))
        return np.maximum(0.0, np.max(np.clip(t1 - t0, 0.0, None) * L[:, None], axis=1))

    def crosses_wall(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N,) bool: the chord p→q meets some wall slab."""
        p = np.atleast_2d(np.asarray(p, float))
        q = np.atleast_2d(np.asarray(q, float))
        if not self.walls:
            return np.zeros(len(p), dtype=bool)
        t0, t1 = _clip_interval(p, q, np.asarray(self.walls, float))   # all walls in one pass
        return np.any(t0 <= t1, axis=1)

    def trajectories(self, rng: np.random.Generator, n: int, *, step: float = 0.1,
                     noise: float = 0.3, dt: float = 0.1, max_steps: int = 5000):
        """``n`` successful trajectories (T_i, 4) = (x, y, vx, vy), truncated at first
        arrival within ``goal_radius`` of ``goal``. Each follows a random route's
        waypoints with step length ``step`` and angular noise; a step that would enter
        a wall (or leave the box) is redrawn, so states stay in free space and every
        consecutive pair is a free chord."""
        out = []
        routes = self.routes or (((),),)
        while len(out) < n:
            x0, y0, x1, y1 = self.start_box
            p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            if not self.free(p)[0]:
                continue
            route = routes[int(rng.integers(len(routes)))]
            targets = [np.asarray(w, float) for w in route] + [np.asarray(self.goal, float)]
            pts = [p.copy()]
            ti = 0
            for _ in range(max_steps):
                tgt = targets[ti]
                d = tgt - p
                dist = np.linalg.norm(d)
                if ti < len(targets) - 1 and dist < 2 * step:
                    ti += 1
                    continue
                ang = np.arctan2(d[1], d[0])
                for _try in range(20):
                    a = ang + noise * rng.standard_normal()
                    s = step * rng.uniform(0.5, 1.5)
                    q = p + s * np.array([np.cos(a), np.sin(a)])
                    if self.free(q)[0] and not self.crosses_wall(p[None], q[None])[0]:
                        break
                else:
                    q = p
                p = q
                pts.append(p.copy())
                if ti == len(targets) - 1 and np.linalg.norm(p - targets[-1]) < self.goal_radius:
                    break
            else:
                continue
            xy = np.asarray(pts)
            if len(xy) < 3:
                continue
            v = np.vstack([np.diff(xy, axis=0) / dt, np.zeros((1, 2))])
            v[-1] = v[-2]
            out.append(np.hstack([xy, v]))
        return out


def vertical_walls(width: float, height: float, walls) -> WalledDomain:
    """Box with vertical wall slabs, each given as (x_left, wall_width, door_y, door_width):
    the slab [x_left, x_left + wall_width] × [0, height] minus the door interval.
    Start box at the left edge, goal near the right edge (for trajectory use)."""
    rects = []
    for x, w, dy, dw in walls:
        lo, hi = dy - dw / 2, dy + dw / 2
        if lo > 0:
            rects.append((x, 0.0, x + w, lo))
        if hi < height:
            rects.append((x, hi, x + w, height))
    return WalledDomain(width=width, height=height, walls=tuple(rects),
                        start_box=(0.1, 0.1, 0.5, height - 0.1), goal=(width - 0.5, height / 2),
                        goal_radius=0.4)


def two_rooms(door_width: float = 0.6, wall_width: float = 0.4, room: float = 4.0,
              door_y: float | None = None) -> WalledDomain:
    """Two square rooms side by side joined by one door in the separating wall slab.

    Start box: the far half of the left room; goal: the far side of the right room.
    Trajectories head for the door centre, then for the goal, so the only place all of
    them must pass is the door.
    """
    door_y = room / 2 if door_y is None else door_y
    xw0, xw1 = room, room + wall_width
    walls = ((xw0, 0.0, xw1, door_y - door_width / 2),
             (xw0, door_y + door_width / 2, xw1, room))
    width = 2 * room + wall_width
    return WalledDomain(width=width, height=room, walls=walls,
                        start_box=(0.2, 0.2, room / 2, room - 0.2),
                        goal=(width - 0.6, room / 2), goal_radius=0.4,
                        routes=((((xw0 + xw1) / 2, door_y),),))


def grid_geodesic(domain: WalledDomain, sources_xy: np.ndarray, h: float = 0.05,
                  margin: float = 0.0):
    """Free-space geodesic distance field on a grid of spacing ``h`` with 16-neighbour
    moves (knight moves included; max metric error ≈ 2.7% vs the Euclidean), edges only
    between free cells whose connecting chord misses every wall. Returns
    ``(field (ny, nx), xs, ys, lookup)`` where ``lookup(points)`` gives the distance
    at the nearest free grid node plus the offset to it."""
    xs = np.arange(0.0, domain.width + 1e-9, h)
    ys = np.arange(0.0, domain.height + 1e-9, h)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    free = domain.free(pts, margin=margin)
    nx, ny = len(xs), len(ys)
    idx = np.arange(nx * ny).reshape(ny, nx)
    moves = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2)]
    rows, cols, ws = [], [], []
    for dx, dy in moves:
        sy0, sy1 = max(0, -dy), ny - max(0, dy)
        sx0, sx1 = max(0, -dx), nx - max(0, dx)
        a = idx[sy0:sy1, sx0:sx1].ravel()
        b = idx[sy0 + dy:sy1 + dy, sx0 + dx:sx1 + dx].ravel()
        m = free[a] & free[b]
        a, b = a[m], b[m]
        m2 = ~domain.crosses_wall(pts[a], pts[b])
        a, b = a[m2], b[m2]
        rows.append(a); cols.append(b); ws.append(np.full(a.size, h * np.hypot(dx, dy)))
    rows, cols, ws = map(np.concatenate, (rows, cols, ws))
    g = sp.coo_matrix((np.concatenate([ws, ws]), (np.concatenate([rows, cols]),
                       np.concatenate([cols, rows]))), shape=(nx * ny, nx * ny)).tocsr()
    src = np.atleast_2d(sources_xy)
    free_idx = np.flatnonzero(free)
    from scipy.spatial import cKDTree
    ftree = cKDTree(pts[free_idx])
    d_src, j_src = ftree.query(src)
    field_ = dijkstra(g, indices=free_idx[j_src], min_only=True)

    def lookup(q):
        dq, jq = ftree.query(np.atleast_2d(q))
        return field_[free_idx[jq]] + dq

    return field_.reshape(ny, nx), xs, ys, lookup


def visibility_geodesic(domain: WalledDomain, source, points, *, eps: float = 1e-9) -> np.ndarray:
    """Exact free-space geodesic distance from ``source`` to each of ``points``.

    With axis-aligned rectangular walls a shortest path is a polyline through wall
    corners, so the distance is a Dijkstra over the visibility graph of
    {source, reachable corners} followed by one visible hop to each point. Corners are
    moved outward by ``eps`` so that grazing a corner counts as free. Returns +inf for
    points that see neither the source nor any reachable corner.
    """
    src = np.asarray(source, float).reshape(1, 2)
    pts = np.atleast_2d(np.asarray(points, float))
    corners = []
    for x0, y0, x1, y1 in domain.walls:
        for cx, cy, sx, sy in ((x0, y0, -1, -1), (x0, y1, -1, 1), (x1, y0, 1, -1), (x1, y1, 1, 1)):
            corners.append((cx + sx * eps, cy + sy * eps))
    corners = np.asarray(corners, float).reshape(-1, 2)
    corners = corners[domain.free(corners)] if len(corners) else corners
    nodes = np.vstack([src, corners])
    n = len(nodes)
    ii, jj = np.triu_indices(n, 1)
    vis = ~domain.crosses_wall(nodes[ii], nodes[jj]) if ii.size else np.zeros(0, bool)
    w = np.linalg.norm(nodes[ii] - nodes[jj], axis=1)
    g = sp.coo_matrix((np.r_[w[vis], w[vis]], (np.r_[ii[vis], jj[vis]], np.r_[jj[vis], ii[vis]])),
                      shape=(n, n)).tocsr()
    D = dijkstra(g, indices=0)
    out = np.full(len(pts), np.inf)
    for c in range(n):
        if not np.isfinite(D[c]):
            continue
        seen = ~domain.crosses_wall(pts, np.repeat(nodes[c:c + 1], len(pts), axis=0))
        cand = np.linalg.norm(pts - nodes[c], axis=1) + D[c]
        out = np.where(seen & (cand < out), cand, out)
    return out
