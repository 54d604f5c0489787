"""Frame-selection rules of ``lem:rules`` and the task-aligned distribution μ_path
(``def:mu``, ``def:mpath``, ``def:nu``) on a PointMaze frame pool.

A *frame* is a full simulator state f = (x, y, vx, vy) of the demonstrations D⁺. The
planner's carrier lives on positions (x, y) (the ``position`` condition of T5, OGBench's
observation); the subgoal w handed to a goal-conditioned executor is a full frame, so
the rules below pick or synthesise 4-D frames around the planner's waypoint node.

Notation, at a live planning step with state s (4-D), anchor node q(s) and waypoint
node n = w(q(s)) (``def:planner``), node position p_n:

* path direction u(s) = (p_n − s_xy)/‖p_n − s_xy‖ — the direction of the ℓ-ahead chord.
  (A choice: ``def:mpath`` uses the outgoing-edge direction of the shortest-path tree;
  single kNN edges of the carrier are short and noisy, the ℓ-chord is their smoothed
  version along the same tree path.)
* frame pool P(n, r) = {f ∈ D⁺ : ‖f_xy − p_n‖ ≤ r} (the node's neighbourhood frames);
* aligned(f, u, c) ⇔ f_v · u ≥ c ‖f_v‖ (velocity direction within arccos c of u).

Rules (each returns the atoms of a uniform empirical measure ν_rule(·|s)):

==========  ==================================================================
off         every frame of P(n, r)
loose       aligned frames of P(n, r), c = cos 60°
tight       aligned frames of P(n, r/2), c = cos 30°
synth       the loose frames with xy replaced by p_n
retarget    the single frame (p_n, s_v): path position + current posture (velocity)
stand       the single frame (p_n, 0): terminal standing posture
==========  ==================================================================

μ_path(·|s) (``def:mpath``): μ(·|s) of ``def:mu`` — HER pairs (s', s'_{+Δ}) of D⁺ with
s' near s (‖s'_xy − s_xy‖ ≤ r) and Δ ∈ [1, H_max] — conditioned on the future frame lying
in the lookahead neighbourhood ahead (‖s'_{+Δ,xy} − p_n‖ ≤ r) with displacement direction
aligned with u (cos ≥ cos 60°). Atoms keep their pair multiplicity.

Choices the paper leaves open (stated, fixed in :class:`RuleConfig`, never tuned): r =
ℓ/2 = 0.25 cell units (half the lookahead, so the waypoint neighbourhood never contains
the agent's own position at an ℓ-ahead waypoint), H_max = 50 control steps (≈ 3× the
steps to travel ℓ at the data's mean speed), alignment cosines 60° / 30°, and at most
``max_atoms`` atoms per measure (seeded subsample) to bound the LP size.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["RuleConfig", "FramePool", "path_direction", "RULES", "mu_path", "RULE_ORDER"]

RULE_ORDER = ("loose", "tight", "synth", "retarget", "stand", "off")


@dataclass(frozen=True)
class RuleConfig:
    radius: float = 0.25            # r (cell units): ℓ/2 with ℓ = UNITS.lookahead = 0.5
    cos_loose: float = 0.5          # alignment within 60°
    tight_radius: float = 0.125     # r/2
    cos_tight: float = float(np.cos(np.pi / 6))   # within 30°
    h_max: int = 50                 # H_max of def:mu (control steps)
    max_atoms: int = 200            # atoms per empirical measure (seeded subsample)
    min_frames: int = 4             # asm:cover: "candidate frame count ≥ 4"

    def __post_init__(self):
        if not (self.radius > 0 and self.tight_radius > 0):
            raise ValueError("radius and tight_radius must be positive")
        if not (-1 <= self.cos_loose <= 1 and -1 <= self.cos_tight <= 1):
            raise ValueError("cos_loose and cos_tight must lie in [-1, 1]")
        if self.h_max < 1 or self.max_atoms < 1 or self.min_frames < 1:
            raise ValueError("h_max, max_atoms and min_frames must be >= 1")

    def as_dict(self) -> dict:
        return asdict(self)


class FramePool:
    """The frames of D⁺ (N, 4) with their trajectory bookkeeping and an xy KD-tree."""

    def __init__(self, states: np.ndarray, lengths: np.ndarray):
        s = np.asarray(states, float)
        L = np.asarray(lengths, np.int64)
        if s.ndim != 2 or s.shape[1] != 4:
            raise ValueError(f"states must be (N, 4) frames (x, y, vx, vy), got {s.shape}")
        if L.sum() != len(s) or np.any(L < 1):
            raise ValueError("lengths must be positive and sum to len(states)")
        self.states = s
        ends = np.cumsum(L)
        self.last = np.repeat(ends - 1, L)          # index of the last frame of each frame's trajectory
        self.tree = cKDTree(s[:, :2])

    def near(self, xy, radius: float) -> np.ndarray:
        return np.asarray(self.tree.query_ball_point(np.asarray(xy, float), radius), np.int64)


def path_direction(s_xy, node_xy) -> np.ndarray:
    """u(s): unit vector from the agent's position to the waypoint node (zero if equal)."""
    d = np.asarray(node_xy, float) - np.asarray(s_xy, float)
    n = np.linalg.norm(d)
    return d / n if n > 0 else np.zeros(2)


def _aligned(v: np.ndarray, u: np.ndarray, c: float) -> np.ndarray:
    return (v @ u) >= c * np.linalg.norm(v, axis=1)


def rule_off(pool, s, node_xy, u, cfg):
    return pool.states[pool.near(node_xy, cfg.radius)]


def rule_loose(pool, s, node_xy, u, cfg):
    f = pool.states[pool.near(node_xy, cfg.radius)]
    return f[_aligned(f[:, 2:], u, cfg.cos_loose)]


def rule_tight(pool, s, node_xy, u, cfg):
    f = pool.states[pool.near(node_xy, cfg.tight_radius)]
    return f[_aligned(f[:, 2:], u, cfg.cos_tight)]


def rule_synth(pool, s, node_xy, u, cfg):
    f = rule_loose(pool, s, node_xy, u, cfg).copy()
    f[:, :2] = node_xy
    return f


def rule_retarget(pool, s, node_xy, u, cfg):
    return np.r_[np.asarray(node_xy, float), np.asarray(s, float)[2:4]][None]


def rule_stand(pool, s, node_xy, u, cfg):
    return np.r_[np.asarray(node_xy, float), 0.0, 0.0][None]


RULES = {"off": rule_off, "loose": rule_loose, "tight": rule_tight, "synth": rule_synth,
         "retarget": rule_retarget, "stand": rule_stand}


def mu_path(pool: FramePool, s, node_xy, u, cfg: RuleConfig) -> np.ndarray:
    """Atoms of μ_path(·|s) (module docstring): coherent futures s'_{+Δ}, Δ ∈ [1, H_max],
    of D⁺ frames s' within r of s, landing within r of the waypoint, displacement aligned."""
    i = pool.near(np.asarray(s, float)[:2], cfg.radius)
    if i.size == 0:
        return np.zeros((0, 4))
    j = i[:, None] + np.arange(1, cfg.h_max + 1)[None, :]
    ok = j <= pool.last[i][:, None]
    src = np.broadcast_to(i[:, None], j.shape)[ok]
    j = j[ok]
    fut = pool.states[j]
    near_w = np.linalg.norm(fut[:, :2] - np.asarray(node_xy, float), axis=1) <= cfg.radius
    disp = fut[:, :2] - pool.states[src, :2]
    al = _aligned(disp, u, cfg.cos_loose)
    return fut[near_w & al]
