"""Radial shells, shell measures (MVEE volume, Gaussian entropy, cardinality),
log-domain detrending and the JS phase-transition channel.

Paper: ``def:shell``, ``eq:shell-measure``, ``def:detrend``, ``def:jschan``, ``app:impl``.
STUB: to be implemented.
"""
from __future__ import annotations

import numpy as np

__all__ = ["shell_edges", "shell_assign", "shell_measure", "shell_profile", "detrend",
           "mvee", "mvee_volume", "js_channel"]


def shell_edges(radial, bins: int = 64) -> np.ndarray:
    raise NotImplementedError


def shell_assign(radial, edges) -> np.ndarray:
    raise NotImplementedError


def shell_measure(points, measure: str = "mvee") -> float:
    raise NotImplementedError


def shell_profile(radial, space, edges, *, measure: str = "mvee", min_pts: int = 8) -> np.ndarray:
    raise NotImplementedError


def detrend(profile, sigma_bins: float = 4.0):
    raise NotImplementedError


def mvee(points, tol: float = 1e-6):
    raise NotImplementedError


def mvee_volume(points, tol: float = 1e-6) -> float:
    raise NotImplementedError


def js_channel(radial, space, edges, *, min_pts: int = 8):
    raise NotImplementedError
