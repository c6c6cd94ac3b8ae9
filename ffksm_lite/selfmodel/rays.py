"""Rays through the camera's pixels, samples along them, and the move into the virtual frame X'.

The self-model never sees the world frame. Every query point X on a pixel's ray is mapped into
the frame that the first two joints would have at zero,

    X' = Rot(pitch_axis, A1)^T Rot(yaw_axis, A0)^T (X - J),

(see :func:`ffksm_lite.robot.transforms.world_to_virtual`, tested there against pybullet), which is
what lets one fixed camera act as many cameras around the arm (paper, Methods). Here the same
map is written in torch, batched over images and differentiable in the angles (IK needs that).

Sampling: the robot never leaves the ball of radius ``reach_m`` around J, so each ray is
sampled only over its chord through that ball; rays that miss it are background by
construction. Notebook ``03_self_model`` draws the frames and the samples.

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ffksm_lite.robot.camera import PinholeCamera

__all__ = ["RayGrid", "rotation_about", "first_two_joints_rotation", "world_to_virtual_torch", "sample_along"]


def rotation_about(axis: torch.Tensor, angle_rad: torch.Tensor) -> torch.Tensor:
    """Rodrigues: rotations about a fixed unit ``axis`` (3,) by ``angle_rad`` (B,); returns (B, 3, 3)."""
    a = axis / axis.norm()
    K = torch.zeros(3, 3, dtype=angle_rad.dtype, device=angle_rad.device)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -a[2], a[1], a[2], -a[0], -a[1], a[0]
    s, c = torch.sin(angle_rad)[:, None, None], torch.cos(angle_rad)[:, None, None]
    eye = torch.eye(3, dtype=angle_rad.dtype, device=angle_rad.device)
    return eye + s * K + (1 - c) * (K @ K)


def first_two_joints_rotation(angles_rad: torch.Tensor, yaw_axis: torch.Tensor, pitch_axis: torch.Tensor) -> torch.Tensor:
    """R = Rot(yaw_axis, A0) Rot(pitch_axis, A1) for angles (B, >=2); returns (B, 3, 3)."""
    return rotation_about(yaw_axis, angles_rad[:, 0]) @ rotation_about(pitch_axis, angles_rad[:, 1])


def world_to_virtual_torch(
    X_world: torch.Tensor, angles_rad: torch.Tensor, J: torch.Tensor, yaw_axis, pitch_axis
) -> torch.Tensor:
    """X' = R^T (X - J) for points (B, P, 3) of B images with angles (B, 4); returns (B, P, 3)."""
    R = first_two_joints_rotation(angles_rad, yaw_axis, pitch_axis)
    return torch.einsum("bpi,bij->bpj", X_world - J, R)


@dataclass
class RayGrid:
    """All pixel rays of one fixed camera, clipped to the ball of radius ``reach_m`` around J.

    ``directions`` (H*W, 3) unit, world frame, row-major pixels; ``t_near``/``t_far`` (H*W,) the
    chord through the ball (equal where the ray misses it); ``hits`` (H*W,) bool.
    """

    origin: torch.Tensor  # (3,)
    directions: torch.Tensor  # (H*W, 3)
    t_near: torch.Tensor
    t_far: torch.Tensor
    hits: torch.Tensor
    height: int
    width: int
    reach_m: float

    @classmethod
    def from_camera(cls, camera: PinholeCamera, J_world, reach_m: float, dtype=torch.float32) -> RayGrid:
        o, d = camera.pixel_rays()
        oc = o[0] - np.asarray(J_world, float)
        b = d @ oc
        disc = b * b - (oc @ oc - reach_m**2)
        hits = disc > 0
        root = np.sqrt(np.where(hits, disc, 0.0))
        t0, t1 = np.maximum(-b - root, camera.near_m), np.maximum(-b + root, camera.near_m)
        t1 = np.where(hits, t1, t0)
        as_t = lambda a: torch.as_tensor(np.asarray(a), dtype=dtype)  # noqa: E731
        return cls(as_t(o[0]), as_t(d), as_t(t0), as_t(t1), torch.as_tensor(hits), camera.height, camera.width, reach_m)

    @property
    def reference_spacing_m(self) -> float:
        """The paper's sample spacing: 64 samples across the ball's diameter."""
        return 2 * self.reach_m / 64


def sample_along(grid: RayGrid, pixel_index: torch.Tensor, n_samples: int, jitter: torch.Tensor | None = None):
    """Points on the rays of ``pixel_index`` (..., R): midpoints, or stratified by ``jitter``.

    ``jitter`` (..., R, n_samples) in [0, 1) places sample k at fraction (k + jitter) of its
    stratum (training draws it from a seeded generator); ``None`` takes the midpoints (k + 0.5).
    Returns X_world (..., R, n_samples, 3) and the spacing dt (..., R) of each ray's samples.
    """
    t0, t1 = grid.t_near[pixel_index], grid.t_far[pixel_index]
    k = torch.arange(n_samples, dtype=t0.dtype, device=t0.device)
    u = torch.full((*pixel_index.shape, n_samples), 0.5, dtype=t0.dtype, device=t0.device) if jitter is None else jitter.to(t0)
    dt = (t1 - t0) / n_samples
    t = t0[..., None] + (k + u) * dt[..., None]  # (..., R, M)
    X = grid.origin + t[..., None] * grid.directions[pixel_index][..., None, :]
    return X, dt
