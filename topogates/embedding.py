"""The rectification embedding ψθ: ℝ^D → ℝ^m and its training objective (torch).

Paper: ``def:embedding`` (eq. ``eq:loss-app``), ``lem:latent``, ``cor:compat``.
This module is imported explicitly (``topogates/__init__`` does not import torch).
So far it holds the objective and the latent potential; the MLP, its training and
the Jacobian activity spectrum (T4) build on these.
"""
from __future__ import annotations

import torch

__all__ = ["potential", "radial_loss", "isometry_loss", "rectification_loss"]


def potential(z: torch.Tensor) -> torch.Tensor:
    r"""Latent potential Φ = ‖z‖ over the last axis (``lem:latent``: ∇‖z‖ = z/‖z‖, norm 1)."""
    return torch.linalg.vector_norm(z, dim=-1)


def radial_loss(psi_x: torch.Tensor, radial: torch.Tensor) -> torch.Tensor:
    r"""E_i[(‖ψ(x_i)‖ − r(x_i))²], the radial term of eq. ``eq:loss-app``."""
    return torch.mean((potential(psi_x) - radial) ** 2)


def isometry_loss(psi_x: torch.Tensor, edge_u: torch.Tensor, edge_v: torch.Tensor,
                  edge_w: torch.Tensor) -> torch.Tensor:
    r"""E_{(i,j)∈E}[(‖ψ(x_i) − ψ(x_j)‖ − w_ij)²], the isometry term of eq. ``eq:loss-app``."""
    d = torch.linalg.vector_norm(psi_x[edge_u] - psi_x[edge_v], dim=-1)
    return torch.mean((d - edge_w) ** 2)


def rectification_loss(psi_x, radial, edge_u, edge_v, edge_w, lam: float = 1.0):
    r"""ℒ(θ) = radial loss + λ · isometry loss, λ = 1 (``def:embedding``; never tuned).

    Returns (total, radial term, isometry term) as tensors.
    """
    lr = radial_loss(psi_x, radial)
    li = isometry_loss(psi_x, edge_u, edge_v, edge_w)
    return lr + lam * li, lr, li
