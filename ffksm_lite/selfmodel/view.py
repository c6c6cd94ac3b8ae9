"""A trained FFKSM together with the geometry it lives in: camera rays, J and the joint axes.

:class:`SelfModel` is what the later chapters use: render the silhouette the robot expects to
see at some joint angles, or ask which world points it occupies. All of it is differentiable
in the joint angles. ``render_rays`` is the training path (a batch of rays from many images).

Explained in chapter 3 (``notebooks/03_self_model``); chapters 5 to 8 use it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch

from ffksm_lite.robot.camera import PinholeCamera
from ffksm_lite.selfmodel.model import FFKSM, occupancy_from_heads
from ffksm_lite.selfmodel.rays import RayGrid, sample_along, world_to_virtual_torch
from ffksm_lite.selfmodel.render import RENDERERS

__all__ = ["ViewGeometry", "SelfModel", "SetupMismatchError", "setup_of_dataset", "setup_differences", "require_same_setup"]

log = logging.getLogger(__name__)

INFERENCE_CHUNK_POINTS = 8192  # points per network call when rendering without gradients (render_rays_chunked)
GPU_CHUNK_POINTS = 1 << 18  # at least this many on a GPU


@dataclass
class ViewGeometry:
    """Where the model's rays come from: the dataset's camera, the robot's J and first two axes."""

    camera: PinholeCamera
    J_world: np.ndarray
    yaw_axis_world: np.ndarray
    pitch_axis_world: np.ndarray

    @classmethod
    def from_dataset(cls, ds) -> ViewGeometry:
        r = ds.manifest["robot"]
        return cls(ds.camera, np.asarray(r["J_world"]), np.asarray(r["yaw_axis_world"]), np.asarray(r["pitch_axis_world"]))

    def to_dict(self) -> dict:
        return {
            "camera": self.camera.to_dict(),
            "J_world": self.J_world.tolist(),
            "yaw_axis_world": self.yaw_axis_world.tolist(),
            "pitch_axis_world": self.pitch_axis_world.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> ViewGeometry:
        return cls(
            PinholeCamera.from_dict(d["camera"]),
            np.asarray(d["J_world"]),
            np.asarray(d["yaw_axis_world"]),
            np.asarray(d["pitch_axis_world"]),
        )


class SelfModel:
    """An :class:`~ffksm_lite.selfmodel.model.FFKSM` placed in its camera's world."""

    def __init__(self, model: FFKSM, geometry: ViewGeometry, renderer: str = "om", device: str | torch.device = "cpu"):
        if renderer not in RENDERERS:
            raise ValueError(f"unknown renderer {renderer!r}; choose one of {list(RENDERERS)}")
        self.model = model.to(device)
        self.geometry = geometry
        self.renderer = renderer
        self.device = torch.device(device)
        self.trained_on: dict | None = None  # the setup of its training data (setup_of_dataset), when known
        self.target: str | None = None  # what it learned: "body" or "ee" (the end effector), when its file says
        self.grid = RayGrid.from_camera(geometry.camera, geometry.J_world, model.config.reach_m)
        for name in ("origin", "directions", "t_near", "t_far", "hits"):
            setattr(self.grid, name, getattr(self.grid, name).to(self.device))
        f32 = dict(dtype=torch.float32, device=self.device)
        self.J = torch.as_tensor(geometry.J_world, **f32)
        self.yaw_axis = torch.as_tensor(geometry.yaw_axis_world, **f32)
        self.pitch_axis = torch.as_tensor(geometry.pitch_axis_world, **f32)

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.grid.height, self.grid.width

    def render_rays(
        self, angles_rad: torch.Tensor, pixel_index: torch.Tensor, n_samples: int, jitter: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Pixels (B, R) of the rays ``pixel_index`` (B, R) in B images with angles (B, 4).

        ``jitter`` (B, R, n_samples): stratified sample positions (see :func:`~ffksm_lite.selfmodel.rays.sample_along`).
        """
        B, R = pixel_index.shape
        X, dt = sample_along(self.grid, pixel_index, n_samples, jitter)  # (B, R, M, 3), (B, R)
        Xv = world_to_virtual_torch(X.reshape(B, R * n_samples, 3), angles_rad, self.J, self.yaw_axis, self.pitch_axis)
        vis, raw = self.model.points(Xv, self.model.image_bias(angles_rad[:, 2:4]))
        if vis.dtype in (torch.bfloat16, torch.float16):  # sum along rays in float32 under autocast
            vis, raw = vis.float(), raw.float()
        pix = RENDERERS[self.renderer](vis.view(B, R, n_samples), raw.view(B, R, n_samples), dt, self.grid.reference_spacing_m)
        return torch.where(self.grid.hits[pixel_index], pix, torch.zeros_like(pix))

    def render_rays_chunked(
        self, angles_rad: torch.Tensor, pixel_index: torch.Tensor, n_samples: int, chunk_points: int = INFERENCE_CHUNK_POINTS
    ) -> torch.Tensor:
        """:meth:`render_rays` at the midpoints, ``chunk_points`` points per network call (inference).

        The same pixels (B, R), computed a few thousand points at a time: a call's activations
        (points x 128 floats per layer) then stay near the core instead of streaming through memory.
        ``benchmarks/render_chunks.py`` measures the sizes against one call per image (the coarse
        pass of a batch of images was one call of up to 300,000 points before);
        ``tests/test_model.py`` checks that the pixels do not depend on the size. A GPU, which
        wants large calls, takes at least ``GPU_CHUNK_POINTS`` (the 4,096 rays of 64 samples per
        call of before).
        """
        B, R = pixel_index.shape
        if self.device.type != "cpu":
            chunk_points = max(chunk_points, GPU_CHUNK_POINTS)
        rays = max(1, chunk_points // max(1, B * n_samples))
        if R <= rays:
            return self.render_rays(angles_rad, pixel_index, n_samples)
        return torch.cat([self.render_rays(angles_rad, pixel_index[:, s : s + rays], n_samples) for s in range(0, R, rays)], 1)

    @torch.no_grad()
    def render_images(
        self, angles_deg, n_samples: int = 64, chunk_points: int = INFERENCE_CHUNK_POINTS, fast: bool = True
    ) -> torch.Tensor:
        """Whole silhouettes (B, H, W) at joint angles (B, 4) in degrees; rays that miss the ball are 0.

        ``fast``: coarse to fine (:meth:`active_pixels`): only pixels near where a coarse pass
        sees the robot are rendered with all ``n_samples``, the rest are 0. ``fast=False``
        renders every pixel (the reference). ``chunk_points``: points per network call (speed,
        not results: :meth:`render_rays_chunked`). Without gradients: training renders with
        :meth:`render_rays`.
        """
        angles = torch.as_tensor(np.radians(np.asarray(angles_deg, dtype=np.float64)), dtype=torch.float32, device=self.device)
        angles = angles.reshape(-1, 4)
        H, W = self.image_shape
        out = torch.zeros(len(angles), H * W, device=self.device)
        hits = self.grid.hits
        if not fast:
            hit_idx = torch.nonzero(hits).squeeze(1)
            out[:, hit_idx] = self.render_rays_chunked(angles, hit_idx.expand(len(angles), -1), n_samples, chunk_points)
            return out.view(-1, H, W)
        for b, idx in enumerate(self.active_pixels(angles, chunk_points=chunk_points)):
            out[b, idx] = self.render_rays_chunked(angles[b : b + 1], idx[None], n_samples, chunk_points)[0]
        return out.view(-1, H, W)

    @torch.no_grad()
    def active_pixels(
        self,
        angles_rad: torch.Tensor,
        stride: int = 3,
        n_samples: int = 32,
        threshold: float = 0.02,
        dilate_px: int = 3,
        chunk_points: int = INFERENCE_CHUNK_POINTS,
    ) -> list[torch.Tensor]:
        """The coarse pass: for each pose (B, 4) in radians, the pixel indices worth rendering in full.

        Every ``stride``-th pixel is rendered with ``n_samples`` samples; the pixels within
        ``dilate_px`` of one above ``threshold`` (and on a ray that meets the ball) are returned.
        """
        H, W = self.image_shape
        hits = self.grid.hits
        rows, cols = torch.meshgrid(torch.arange(stride // 2, H, stride), torch.arange(stride // 2, W, stride), indexing="ij")
        coarse_idx = (rows * W + cols).reshape(-1).to(self.device)
        coarse_idx = coarse_idx[hits[coarse_idx]]
        coarse = self.render_rays_chunked(angles_rad, coarse_idx.expand(len(angles_rad), -1), n_samples, chunk_points)
        offsets = torch.arange(-dilate_px, dilate_px + 1, device=self.device)
        out = []
        for b in range(len(angles_rad)):
            on = coarse_idx[coarse[b] > threshold]
            r = ((on // W)[:, None, None] + offsets[None, :, None]).clamp(0, H - 1)
            c = ((on % W)[:, None, None] + offsets[None, None, :]).clamp(0, W - 1)
            active = torch.zeros(H * W, dtype=torch.bool, device=self.device)
            active[(r * W + c).reshape(-1)] = True
            out.append(torch.nonzero(active & hits).squeeze(1))
        return out

    def occupancy(self, X_world: torch.Tensor, angles_rad: torch.Tensor) -> torch.Tensor:
        """Occupancy = visibility * density of world points (B, P, 3) at angles (B, 4); returns (B, P).

        The image loss fixes only this product, so it, not density alone, is the 3D body.
        """
        Xv = world_to_virtual_torch(X_world, angles_rad, self.J, self.yaw_axis, self.pitch_axis)
        return occupancy_from_heads(*self.model.points(Xv, self.model.image_bias(angles_rad[:, 2:4])))


class SetupMismatchError(ValueError):
    """A self-model paired with data from another camera, image size or robot; the message says what differs."""


def setup_of_dataset(ds) -> dict:
    """What a self-model learns to be true of its training data: the camera (intrinsics, pose, image
    size) and the robot (name and the checksum of its description)."""
    r = ds.manifest["robot"]
    return {"camera": ds.manifest["camera"], "robot": {"name": r["name"], "urdf_sha256": r.get("urdf_sha256")}}


def _numbers_differ(a, b, tol: float = 1e-6) -> bool:
    try:
        return not np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=tol, rtol=0)
    except (TypeError, ValueError):
        return a != b


def setup_differences(sm: SelfModel, ds) -> dict[str, str]:
    """How ``ds``'s setup differs from the one ``sm`` was trained with: {"camera" | "image" | "robot": what}.

    The camera and image size are compared with the model's own geometry (every checkpoint has it),
    the robot with what the checkpoint recorded of its training data (its name, and the checksum of
    its description where recorded), and the robot's pivot J and first two axes with the geometry.
    """
    out = {}
    mine, theirs = sm.geometry.camera.to_dict(), ds.manifest["camera"]
    if (mine["width"], mine["height"]) != (theirs["width"], theirs["height"]):
        out["image"] = f"images of {mine['width']}x{mine['height']} in training, {theirs['width']}x{theirs['height']} here"
    keys = [k for k in ("fx", "fy", "cx", "cy", "T_world_cam") if _numbers_differ(mine[k], theirs[k])]
    if keys:
        out["camera"] = (
            f"camera {', '.join(keys)} differ from the training camera's (e.g. {keys[0]}: {mine[keys[0]]} there, {theirs[keys[0]]} here)"
        )
    r = ds.manifest["robot"]
    geo = [k for k in ("J_world", "yaw_axis_world", "pitch_axis_world") if _numbers_differ(getattr(sm.geometry, k), r[k])]
    robot = (sm.trained_on or {}).get("robot") or {}
    why = []
    if robot.get("name") and robot["name"] != r["name"]:
        why.append(f"trained on {robot['name']!r}, this is {r['name']!r}")
    elif robot.get("urdf_sha256") and r.get("urdf_sha256") and robot["urdf_sha256"] != r["urdf_sha256"]:
        why.append(f"robot {r['name']!r} has another description than in training (URDF checksum differs)")
    if geo:
        why.append(f"{', '.join(geo)} differ")
    if why:
        out["robot"] = "; ".join(why)
    return out


def require_same_setup(sm: SelfModel, ds, where: str, allow: tuple[str, ...] = ()) -> dict[str, str]:
    """Refuse (:class:`SetupMismatchError`) to pair ``sm`` with ``ds`` if their setups differ, except
    in what ``allow`` names ("camera", "robot"), which is logged as a warning; returns the
    differences. Images of another size are refused whatever ``allow`` says: nothing compares them."""
    diffs = setup_differences(sm, ds)
    if "image" in diffs:  # no allowance makes images of two sizes comparable
        raise SetupMismatchError(
            f"{where}: the dataset {ds.path} has other images than the model's ({diffs['image']}): the model renders its own "
            "size, so no figure can compare the two; use data of the model's image size"
        )
    refused = {k: v for k, v in diffs.items() if k not in allow}
    for k, v in diffs.items():
        if k in allow:
            log.warning("%s: %s differs from the model's training data (allowed): %s", where, k, v)
    if refused:
        raise SetupMismatchError(
            f"{where}: the dataset {ds.path} was not taken with the setup the model was trained with "
            f"({'; '.join(refused.values())}); its figures would be wrong. Use data from the same "
            f"setup, or allow it (--allow-mismatch {' '.join(refused)})"
        )
    return diffs
