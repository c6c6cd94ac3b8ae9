"""A self-model with the body beyond one joint mount moved rigidly: the few-parameter correction
a damaged link asks for (:mod:`ffksm_lite.robot.damage_family`).

The learned model stays as it is. At joint angles ``A`` the robot's description gives the mount's
pose ``T_world_mount(A) = T_world_link(A) Trans(t)`` (the link's frame, moved to where it carries
the next joint), and the correction is a rigid motion ``C = Trans(delta) Rot(omega)`` in that
frame (``omega`` an axis-angle, radians; ``delta`` metres). The damaged body is the undamaged
body's part before the mount, plus its part beyond the mount moved by ``C``:

    o'(X) = o(X) (1 - w(X)) + o(Y) w(Y),     Y = T_world_mount C^-1 T_world_mount^-1 X,

with ``o`` the self-model's occupancy (visibility times density) and ``w`` a soft indicator of
"beyond the mount": a sigmoid of the distance past the plane through the mount across the link,
over ``softness_m``. The self-model has no links, so the plane stands in for where the link ends
(the body within a few centimetres of the joint straddles it; the fit absorbs that). Pixels are
OM's sum of ``o'`` along the ray (clipped at one for ``om_clip``), which is what the OM family of
renderers computes from ``o``; the VR renderers weigh density and visibility apart and are refused.

Its parameters read as the family's damages: the rotation about the axis of the joint that moves
the link is the in-plane bend, about ``a x t`` the out-of-plane bend, and ``-delta . t / |t|`` the
shortening.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ffksm_lite.robot.transforms import make_T
from ffksm_lite.robot.urdf import RobotModel
from ffksm_lite.selfmodel.model import occupancy_from_heads
from ffksm_lite.selfmodel.rays import sample_along, world_to_virtual_torch
from ffksm_lite.selfmodel.render import render_om, render_om_clip
from ffksm_lite.selfmodel.view import SelfModel

__all__ = ["CorrectedSelfModel", "axis_angle_matrix"]


def axis_angle_matrix(omega: torch.Tensor) -> torch.Tensor:
    """Rodrigues' rotation (3, 3) of an axis-angle ``omega`` (3,), differentiable at zero too."""
    theta2 = (omega * omega).sum()
    K = torch.zeros(3, 3, dtype=omega.dtype, device=omega.device)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -omega[2], omega[1], omega[2], -omega[0], -omega[1], omega[0]
    theta = torch.sqrt(theta2 + 1e-24)
    a = torch.where(theta2 > 1e-8, torch.sin(theta) / theta, 1 - theta2 / 6)
    b = torch.where(theta2 > 1e-8, (1 - torch.cos(theta)) / (theta2 + 1e-24), 0.5 - theta2 / 24)
    return torch.eye(3, dtype=omega.dtype, device=omega.device) + a * K + b * (K @ K)


class CorrectedSelfModel(torch.nn.Module):
    """``sm`` with the body beyond ``joint``'s mount on ``link`` moved by a learnable rigid motion
    (the module docstring); ``parameters()`` are ``omega`` and ``delta_m``, both zero at first."""

    def __init__(self, sm: SelfModel, robot: RobotModel, link: str, joint: str, softness_m: float = 0.01):
        super().__init__()
        if sm.renderer not in ("om", "om_clip"):
            raise ValueError(f"a mount correction renders OM's occupancy sum; the self-model's renderer is {sm.renderer!r}")
        carried = [j for j in robot.joints if j.name == joint and j.parent == link]
        moved_by = [j for j in robot.joints if j.child == link and j.kind == "revolute"]
        if not carried or not moved_by:
            raise ValueError(f"{robot.name}: no joint {joint!r} carried by link {link!r} moved by a revolute joint")
        if not (math.isfinite(softness_m) and softness_m > 0):
            raise ValueError(f"softness_m must be a positive length, got {softness_m}")
        self.sm, self.robot, self.link, self.joint, self.softness_m = sm, robot, link, joint, softness_m
        t = carried[0].T_parent_joint[:3, 3]
        length = float(np.linalg.norm(t))
        if length < 1e-6:
            raise ValueError(f"{robot.name}: joint {joint!r} sits at the origin of {link!r}: no length to cut the link at")
        self.t_link_m, self.along = t, t / length
        a = moved_by[0].axis / np.linalg.norm(moved_by[0].axis)
        b = np.cross(a, self.along)
        self.in_plane_axis, self.out_of_plane_axis = a, b / np.linalg.norm(b)
        for p in self.sm.model.parameters():
            p.requires_grad_(False)
        self.omega = torch.nn.Parameter(torch.zeros(3))
        self.delta_m = torch.nn.Parameter(torch.zeros(3))

    @property
    def renderer(self) -> str:
        return self.sm.renderer

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.sm.image_shape

    def reading(self) -> dict[str, float]:
        """The correction as the family's damages: bends in degrees, shortening in metres."""
        w, d = self.omega.detach().cpu().numpy().astype(float), self.delta_m.detach().cpu().numpy().astype(float)
        return {
            "bend_in_plane_deg": math.degrees(float(w @ self.in_plane_axis)),
            "bend_out_of_plane_deg": math.degrees(float(w @ self.out_of_plane_axis)),
            "twist_deg": math.degrees(float(w @ self.along)),
            "shorten_m": -float(d @ self.along),
        }

    def _mounts(self, angles_rad: torch.Tensor) -> torch.Tensor:
        """T_world_mount (B, 4, 4) from the description's forward kinematics (no gradient)."""
        q = angles_rad.detach().cpu().numpy().astype(float)
        T = [self.robot.link_poses(qb)[self.link] @ make_T(t=self.t_link_m) for qb in q]
        return torch.as_tensor(np.stack(T), dtype=torch.float32, device=angles_rad.device)

    def _occupancy(self, X_world: torch.Tensor, angles_rad: torch.Tensor) -> torch.Tensor:
        sm = self.sm
        Xv = world_to_virtual_torch(X_world, angles_rad, sm.J, sm.yaw_axis, sm.pitch_axis)
        return occupancy_from_heads(*sm.model.points(Xv, sm.model.image_bias(angles_rad[:, 2:4]))).float()

    def occupancy(self, X_world: torch.Tensor, angles_rad: torch.Tensor) -> torch.Tensor:
        """The corrected occupancy (B, P) of world points (B, P, 3) at angles (B, 4) in radians."""
        T = self._mounts(angles_rad)
        R_wm, p_wm = T[:, :3, :3], T[:, :3, 3]
        along = torch.as_tensor(self.along, dtype=torch.float32, device=X_world.device)
        C = axis_angle_matrix(self.omega)
        X_m = torch.einsum("bji,bpj->bpi", R_wm, X_world - p_wm[:, None])  # X in the mount's frame
        Y_m = (X_m - self.delta_m) @ C  # C^-1 applied: C^T (X - delta), rows as points
        Y_world = torch.einsum("bij,bpj->bpi", R_wm, Y_m) + p_wm[:, None]
        beyond = lambda P_m: torch.sigmoid((P_m @ along) / self.softness_m)  # noqa: E731
        return self._occupancy(X_world, angles_rad) * (1 - beyond(X_m)) + self._occupancy(Y_world, angles_rad) * beyond(Y_m)

    def render_rays(self, angles_rad: torch.Tensor, pixel_index: torch.Tensor, n_samples: int) -> torch.Tensor:
        """Pixels (B, R) of the rays ``pixel_index`` (B, R) at angles (B, 4), at the samples' midpoints."""
        B, R = pixel_index.shape
        X, dt = sample_along(self.sm.grid, pixel_index, n_samples)
        occ = self.occupancy(X.reshape(B, R * n_samples, 3), angles_rad).view(B, R, n_samples)
        render = render_om_clip if self.renderer == "om_clip" else render_om
        pix = render(occ, torch.full_like(occ, 1e4), dt, self.sm.grid.reference_spacing_m)  # density 1: o' is the occupancy
        return torch.where(self.sm.grid.hits[pixel_index], pix, torch.zeros_like(pix))

    @torch.no_grad()
    def render_images(self, angles_deg, n_samples: int = 64, chunk_rays: int = 1024) -> torch.Tensor:
        """Whole silhouettes (B, H, W) at joint angles (B, 4) in degrees, every pixel rendered."""
        angles = torch.as_tensor(np.radians(np.asarray(angles_deg, float)), dtype=torch.float32).reshape(-1, 4)
        H, W = self.image_shape
        hit = torch.nonzero(self.sm.grid.hits).squeeze(1)
        out = torch.zeros(len(angles), H * W)
        for b in range(len(angles)):
            for s in range(0, len(hit), chunk_rays):
                idx = hit[s : s + chunk_rays][None]
                out[b, idx[0]] = self.render_rays(angles[b : b + 1], idx, n_samples)[0]
        return out.view(-1, H, W)
