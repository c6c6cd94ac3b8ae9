"""Renderers: from per-sample outputs along a ray to a pixel value (paper, Methods and Extended Data Fig. 2).

Each takes tensors of shape (..., M) for the M samples of each ray and the spacing ``dt`` (...,)
of those samples, and returns pixels (...). Sums are written as Riemann sums in units of the
paper's spacing ``dt_ref`` (64 samples across the robot's ball), so that a pixel means the same
whatever the number of samples: with M = 64 samples across the ball, ``dt / dt_ref = 1`` and each
formula is exactly the paper's sum.

Four renderers: the paper's OM, the two NeRF renderers the paper compares it with (VR, VR+AT), and
the book's own, OM clipped at one (``om_clip``), which the book trains with by default
(:class:`~ffksm_lite.selfmodel.train_config.TrainConfig`): see :func:`render_om_clip` for why, and chapter 3's
ablation table (``benchmarks/recipe_ablation.py``) for what it changes.

Explained in chapter 4 (``notebooks/04_rendering_comparison``).
"""

from __future__ import annotations

import torch

from ffksm_lite.selfmodel.model import density_from_raw

__all__ = ["render_om", "render_om_clip", "render_vr", "render_vr_at", "RENDERERS"]


def render_om(visibility: torch.Tensor, raw_density: torch.Tensor, dt: torch.Tensor, dt_ref: float) -> torch.Tensor:
    """The paper's method (OM): pixel = sum_k visibility_k * (1 - exp(-ReLU(B_k))) * dt / dt_ref."""
    return (visibility * density_from_raw(raw_density)).sum(-1) * (dt / dt_ref)


class _ClipFromAbove(torch.autograd.Function):
    """min(s, 1), whose gradient still flows where it would lower a sum above 1 (see :func:`render_om_clip`)."""

    @staticmethod
    def forward(ctx, s):
        ctx.save_for_backward(s)
        return s.clamp(max=1.0)

    @staticmethod
    def backward(ctx, grad):
        (s,) = ctx.saved_tensors
        return torch.where((s < 1.0) | (grad > 0), grad, torch.zeros_like(grad))


def render_om_clip(visibility: torch.Tensor, raw_density: torch.Tensor, dt: torch.Tensor, dt_ref: float) -> torch.Tensor:
    """OM with the pixel clipped at one (the book's change): pixel = min(1, OM's sum).

    OM asks the occupancy to sum to exactly one along every ray that meets the body, from every
    view the first two joints give. No solid body does that (a ball's chords differ in length;
    the field that meets them all is a shell, 1 / (pi sqrt(R^2 - r^2)) for a ball of radius R),
    so OM learns a hollow, blurred body and pays for it at the silhouette's edge. Clipped, any
    field whose sum reaches one on the body's rays and is zero elsewhere is exact, a solid body
    among them. The clip's gradient is zero only where it would raise a pixel already at one: a
    background pixel predicted above one is still pushed down (a plain clamp would leave it there).
    For the squared error against binary masks that is the straight-through gradient (a target of
    one never asks a pixel above one to rise); the guard matters for soft targets.
    """
    return _ClipFromAbove.apply(render_om(visibility, raw_density, dt, dt_ref))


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


RENDERERS = {"om": render_om, "om_clip": render_om_clip, "vr": render_vr, "vr_at": render_vr_at}
