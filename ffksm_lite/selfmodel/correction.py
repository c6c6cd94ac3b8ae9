"""A self-model with the body beyond a cut of one link moved rigidly: the few-parameter correction
a damaged link asks for (:mod:`ffksm_lite.robot.damage_family`).

The learned model stays as it is. The link is cut at a fraction ``f`` of its length (``f = 1``:
at the mount, where it carries the next joint; the family's damages sit there, the book's Arm 3
bends at ``f = 1/2``). At joint angles ``A`` the robot's description gives the cut's pose
``T_world_cut(A) = T_world_link(A) Trans(f t)`` (``t`` the link's length vector), and the
correction is a rigid motion ``C = Trans(delta) Rot(omega)`` in that frame (``omega`` an
axis-angle, radians; ``delta`` metres). The damaged body is the undamaged body's part before the
cut, plus its part beyond the cut moved by ``C``:

    o'(X) = o(X) (1 - w(X)) + o(Y) w(Y),     Y = T_world_cut C^-1 T_world_cut^-1 X,

with ``o`` the self-model's occupancy (visibility times density) and ``w`` a soft indicator of
"beyond the cut": a sigmoid of the distance past the plane through the cut across the link,
over ``softness_m``. The self-model has no links, so the plane stands in for where the link
breaks (the body within a few centimetres of it straddles the plane; the fit absorbs that).
The cut's pose is computed in torch from the description's joints, so a point carried by the
corrected body (the end effector, :class:`CorrectedEndEffector`) is differentiable in all four
angles, which gradient IK needs. Pixels are
OM's sum of ``o'`` along the ray (clipped at one for ``om_clip``), which is what the OM family of
renderers computes from ``o``; the VR renderers weigh density and visibility apart and are refused.

Its parameters read as the family's damages: the rotation about the axis ``a`` of the joint that
moves the link is the in-plane bend, about ``a x t`` the out-of-plane bend, and ``-delta . t / |t|``
the shortening (a bend at the cut leaves ``delta`` at zero). ``dof`` says how many it has:
``rigid``, all six (``omega`` and ``delta`` free: a twist and a sideways shift too), or
``bends_and_length``, the family's three (``omega = theta_in a + theta_out (a x t)/|a x t|``,
``delta = -s t / |t|``).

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

__all__ = ["CorrectedSelfModel", "CorrectedEndEffector", "axis_angle_matrix", "link_pose_torch", "DOFS", "WEIGHT_FLOOR"]

#: weight of a term of the blend below which its occupancy is not computed (:meth:`CorrectedSelfModel.occupancy`)
WEIGHT_FLOOR = 1e-4
#: the corrections' parameterisations (the module docstring)
DOFS = ("rigid", "bends_and_length")


def axis_angle_matrix(omega: torch.Tensor) -> torch.Tensor:
    """Rodrigues' rotation (3, 3) of an axis-angle ``omega`` (3,), differentiable at zero too."""
    theta2 = (omega * omega).sum()
    K = torch.zeros(3, 3, dtype=omega.dtype, device=omega.device)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -omega[2], omega[1], omega[2], -omega[0], -omega[1], omega[0]
    theta = torch.sqrt(theta2 + 1e-24)
    a = torch.where(theta2 > 1e-8, torch.sin(theta) / theta, 1 - theta2 / 6)
    b = torch.where(theta2 > 1e-8, (1 - torch.cos(theta)) / (theta2 + 1e-24), 0.5 - theta2 / 24)
    return torch.eye(3, dtype=omega.dtype, device=omega.device) + a * K + b * (K @ K)


def link_pose_torch(robot: RobotModel, link: str, angles_rad: torch.Tensor) -> torch.Tensor:
    """T_world_link (B, 4, 4) at angles (B, 4) in radians, differentiable in the angles: the
    description's chain of joints from the root to ``link`` (what :meth:`RobotModel.link_poses`
    computes in numpy)."""
    by_child = {j.child: j for j in robot.joints}
    chain = []
    while link != robot.root_link:
        if link not in by_child:
            raise ValueError(f"{robot.name}: link {link!r} is not reached from the root {robot.root_link!r}")
        chain.append(by_child[link])
        link = by_child[link].parent
    index = {n: i for i, n in enumerate(robot.joint_names)}
    B, kw = angles_rad.shape[0], {"dtype": angles_rad.dtype, "device": angles_rad.device}
    T = torch.eye(4, **kw).expand(B, 4, 4)
    for j in reversed(chain):
        T = T @ torch.as_tensor(j.T_parent_joint, **kw)
        if j.kind == "revolute":
            axis = torch.as_tensor(j.axis / np.linalg.norm(j.axis), **kw)
            R = torch.stack([axis_angle_matrix(axis * q) for q in angles_rad[:, index[j.name]]])
            M = torch.zeros(B, 4, 4, **kw)
            M[:, :3, :3], M[:, 3, 3] = R, 1.0
            T = T @ M
    return T


class CorrectedSelfModel(torch.nn.Module):
    """``sm`` with the body beyond a cut of ``link`` (at ``cut_fraction`` of its length towards the
    mount of ``joint``) moved by a learnable rigid motion (the module docstring); ``parameters()``
    are those of ``dof`` (:data:`DOFS`), all zero at first; ``omega`` and ``delta_m`` are the
    rotation (3,) and translation (3,) they make."""

    def __init__(
        self,
        sm: SelfModel,
        robot: RobotModel,
        link: str,
        joint: str,
        softness_m: float = 0.01,
        cut_fraction: float = 1.0,
        dof: str = "rigid",
    ):
        super().__init__()
        if dof not in DOFS:
            raise ValueError(f"dof must be one of {', '.join(DOFS)}, got {dof!r}")
        if sm.renderer not in ("om", "om_clip"):
            raise ValueError(f"a correction renders OM's occupancy sum; the self-model's renderer is {sm.renderer!r}")
        carried = [j for j in robot.joints if j.name == joint and j.parent == link]
        moved_by = [j for j in robot.joints if j.child == link and j.kind == "revolute"]
        if not carried or not moved_by:
            raise ValueError(f"{robot.name}: no joint {joint!r} carried by link {link!r} moved by a revolute joint")
        if not (math.isfinite(softness_m) and softness_m > 0):
            raise ValueError(f"softness_m must be a positive length, got {softness_m}")
        if not (math.isfinite(cut_fraction) and 0 < cut_fraction <= 1):
            raise ValueError(f"cut_fraction must lie in (0, 1] (1: at the mount), got {cut_fraction}")
        self.sm, self.robot, self.link, self.joint, self.softness_m = sm, robot, link, joint, softness_m
        self.cut_fraction = float(cut_fraction)
        t = carried[0].T_parent_joint[:3, 3]
        length = float(np.linalg.norm(t))
        if length < 1e-6:
            raise ValueError(f"{robot.name}: joint {joint!r} sits at the origin of {link!r}: no length to cut the link at")
        self.t_cut_m, self.along = self.cut_fraction * t, t / length
        a = moved_by[0].axis / np.linalg.norm(moved_by[0].axis)
        b = np.cross(a, self.along)
        self.in_plane_axis, self.out_of_plane_axis = a, b / np.linalg.norm(b)
        for p in self.sm.model.parameters():
            p.requires_grad_(False)
        self.dof = dof
        if dof == "rigid":
            self.rotation_rad, self.translation_m = torch.nn.Parameter(torch.zeros(3)), torch.nn.Parameter(torch.zeros(3))
        else:
            self.bends_rad, self.shortening_m = torch.nn.Parameter(torch.zeros(2)), torch.nn.Parameter(torch.zeros(1))
        axes = np.stack([self.in_plane_axis, self.out_of_plane_axis])
        self.register_buffer("_bend_axes", torch.as_tensor(axes, dtype=torch.float32), persistent=False)
        self.register_buffer("_along", torch.as_tensor(self.along, dtype=torch.float32), persistent=False)

    @property
    def omega(self) -> torch.Tensor:
        """The correction's rotation, an axis-angle (3,) in radians in the cut's frame."""
        return self.rotation_rad if self.dof == "rigid" else self.bends_rad @ self._bend_axes

    @property
    def delta_m(self) -> torch.Tensor:
        """The correction's translation (3,) in metres in the cut's frame."""
        return self.translation_m if self.dof == "rigid" else -self.shortening_m * self._along

    def rotation_parameters(self) -> list[torch.nn.Parameter]:
        return [self.rotation_rad] if self.dof == "rigid" else [self.bends_rad]

    def translation_parameters(self) -> list[torch.nn.Parameter]:
        return [self.translation_m] if self.dof == "rigid" else [self.shortening_m]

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

    def cut_poses(self, angles_rad: torch.Tensor) -> torch.Tensor:
        """T_world_cut (B, 4, 4) at angles (B, 4) in radians, differentiable in the angles."""
        cut = torch.as_tensor(make_T(t=self.t_cut_m), dtype=angles_rad.dtype, device=angles_rad.device)
        return link_pose_torch(self.robot, self.link, angles_rad) @ cut

    def move_points(self, X_world: torch.Tensor, angles_rad: torch.Tensor) -> torch.Tensor:
        """Points (B, P, 3) of the body beyond the cut, moved by the correction: T_cut C T_cut^-1 X."""
        T = self.cut_poses(angles_rad)
        R_wc, p_wc = T[:, :3, :3], T[:, :3, 3]
        X_c = torch.einsum("bji,bpj->bpi", R_wc, X_world - p_wc[:, None])
        Y_c = X_c @ axis_angle_matrix(self.omega).T + self.delta_m
        return torch.einsum("bij,bpj->bpi", R_wc, Y_c) + p_wc[:, None]

    def _occupancy(self, X_world: torch.Tensor, angles_rad: torch.Tensor, where: torch.Tensor) -> torch.Tensor:
        """The model's occupancy (B, P) at the points ``where`` (B, P) says, zero elsewhere."""
        sm = self.sm
        Xv = world_to_virtual_torch(X_world, angles_rad, sm.J, sm.yaw_axis, sm.pitch_axis)
        bias = sm.model.image_bias(angles_rad[:, 2:4])
        image = torch.arange(len(X_world), device=X_world.device)[:, None].expand(where.shape)[where]
        inside = occupancy_from_heads(*sm.model.heads(sm.model.coordinate_features(Xv[where]) + bias[image])).float()
        return torch.zeros(where.shape, dtype=inside.dtype, device=X_world.device).masked_scatter(where, inside)

    def occupancy(self, X_world: torch.Tensor, angles_rad: torch.Tensor) -> torch.Tensor:
        """The corrected occupancy (B, P) of world points (B, P, 3) at angles (B, 4) in radians.

        Each of the two terms is computed only where its weight exceeds ``WEIGHT_FLOOR`` (a point
        well before the cut needs only ``o(X)``, one well beyond it only ``o(Y)``), which halves
        the network's work and changes the occupancy by less than that floor."""
        with torch.no_grad():
            T = self.cut_poses(angles_rad.float())
        R_wm, p_wm = T[:, :3, :3], T[:, :3, 3]
        along = torch.as_tensor(self.along, dtype=torch.float32, device=X_world.device)
        C = axis_angle_matrix(self.omega)
        X_m = torch.einsum("bji,bpj->bpi", R_wm, X_world - p_wm[:, None])  # X in the cut's frame
        Y_m = (X_m - self.delta_m) @ C  # C^-1 applied: C^T (X - delta), rows as points
        Y_world = torch.einsum("bij,bpj->bpi", R_wm, Y_m) + p_wm[:, None]
        stay, move = 1 - torch.sigmoid((X_m @ along) / self.softness_m), torch.sigmoid((Y_m @ along) / self.softness_m)
        kept = self._occupancy(X_world, angles_rad, stay.detach() > WEIGHT_FLOOR)
        moved = self._occupancy(Y_world, angles_rad, move.detach() > WEIGHT_FLOOR)
        return kept * stay + moved * move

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


class CorrectedEndEffector:
    """An end-effector model (:class:`ffksm_lite.selfmodel.query.EndEffectorModel`) whose end
    effector is carried by a fitted correction: ``world(A) = T_cut(A) C T_cut(A)^-1 e(A)``, with
    ``e`` the model's own estimate and ``C`` the correction of ``corrected`` (fitted on the body
    model: both models see the same arm). The end effector lies beyond every damageable link's
    cut, so the whole of it moves. Differentiable in all four angles, so gradient IK runs on it
    unchanged; its map of IK starts (:meth:`virtual_table`) is the model's own, corrected at
    A0 = A1 = 0."""

    def __init__(self, ee, corrected: CorrectedSelfModel):
        self.ee, self.corrected, self.sm = ee, corrected, ee.sm
        for p in corrected.parameters():
            p.requires_grad_(False)

    def world(self, angles_rad: torch.Tensor) -> torch.Tensor:
        """The corrected end effector in the world (3,) for four angles (4,) in radians."""
        a = angles_rad.reshape(1, 4)
        return self.corrected.move_points(self.ee.world(angles_rad).reshape(1, 1, 3), a).reshape(3)

    @torch.no_grad()
    def world_np(self, angles_deg) -> np.ndarray:
        a = torch.as_tensor(np.radians(np.asarray(angles_deg, float)), dtype=torch.float32, device=self.sm.device)
        return self.world(a.reshape(4)).cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def virtual_table(self, step_deg: float = 10.0, limits_deg: tuple[float, float] = (-90.0, 90.0)):
        """The model's table of (A2, A3) and end effector in X', each entry moved by the correction
        at A0 = A1 = 0 (where X' is the world about J)."""
        a23, e_virtual = self.ee.virtual_table(step_deg, limits_deg)
        J = self.sm.J.detach().cpu().numpy().astype(np.float64)
        q = torch.as_tensor(np.radians(np.concatenate([np.zeros_like(a23), a23], 1)), dtype=torch.float32)
        X = torch.as_tensor(e_virtual + J, dtype=torch.float32)[:, None]
        moved = self.corrected.move_points(X, q)[:, 0].cpu().numpy().astype(np.float64)
        return a23, moved - J
