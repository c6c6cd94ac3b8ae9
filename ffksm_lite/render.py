"""Renderers: from per-sample outputs along a ray to a pixel value (paper, Methods and Extended Data Fig. 2).

Each takes tensors of shape (..., M) for the M samples of each ray and the spacing ``dt`` (...,)
of those samples, and returns pixels (...). Sums are written as Riemann sums in units of the
paper's spacing ``dt_ref`` (64 samples across the robot's ball), so that a pixel means the same
whatever the number of samples: with M = 64 samples across the ball, ``dt / dt_ref = 1`` and each
formula is exactly the paper's sum.

Explained in chapter 4 (``notebooks/04_rendering_comparison``).
"""

from __future__ import annotations

import torch

from .model import density_from_raw

__all__ = ["render_om", "render_vr", "render_vr_at", "RENDERERS"]


def render_om(visibility: torch.Tensor, raw_density: torch.Tensor, dt: torch.Tensor, dt_ref: float) -> torch.Tensor:
    """The paper's method (OM): pixel = sum_k visibility_k * (1 - exp(-ReLU(B_k))) * dt / dt_ref."""
    return (visibility * density_from_raw(raw_density)).sum(-1) * (dt / dt_ref)


def render_vr(visibility: torch.Tensor, raw_density: torch.Tensor, dt: torch.Tensor, dt_ref: float) -> torch.Tensor:
    """Volume rendering with density alone (VR): pixel = sum_k (1 - exp(-ReLU(B_k))) * dt / dt_ref.

    The paper's question: does one output (density) suffice? The visibility output is ignored.
    """
    del visibility
    return density_from_raw(raw_density).sum(-1) * (dt / dt_ref)


def render_vr_at(visibility: torch.Tensor, raw_density: torch.Tensor, dt: torch.Tensor, dt_ref: float) -> torch.Tensor:
    """NeRF's volume rendering with accumulated transmittance (VR+AT).

    alpha_k = 1 - exp(-ReLU(B_k) * dt / dt_ref),   T_k = prod_{j<k} (1 - alpha_j),
    pixel   = sum_k T_k * alpha_k  (= 1 - prod_k (1 - alpha_k), the ray's opacity)
    """
    del visibility
    alpha = 1.0 - torch.exp(-torch.relu(raw_density) * (dt / dt_ref)[..., None])
    trans = torch.cumprod(torch.cat([torch.ones_like(alpha[..., :1]), 1.0 - alpha[..., :-1]], dim=-1), dim=-1)
    return (trans * alpha).sum(-1)


RENDERERS = {"om": render_om, "vr": render_vr, "vr_at": render_vr_at}
