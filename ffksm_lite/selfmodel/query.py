"""Asking the self-model where the robot is: the volume query, occupied points, the end effector.

The paper's volume query is what it renders an image from: the M = 64 samples of each of the
100 x 100 camera rays, 640,000 points, each asked for its occupancy. Occupancy is the product
visibility * density, not density alone: the image loss fixes only the product (a point the model
calls dense but invisible never shows in any image, so nothing trains its density down).

Two ways to answer the same question:

* ``fast=False`` (the plain query): every ray that meets the ball around J, all 64 samples;
* ``fast=True``: a coarse pass (every ``coarse_stride``-th pixel, ``coarse_samples`` samples)
  finds the pixels where the robot can be; only rays within ``dilate_px`` of a coarse pixel
  whose rendered value exceeds ``coarse_threshold`` get their 64 samples queried, the rest are
  empty. Where it queries, it computes exactly what the plain query computes;
  ``tests/test_query.py`` checks that the two give the same occupied points, and
  ``benchmarks/volume_query.py`` times both.

A point is occupied, in the paper's read, when its occupancy exceeds one threshold
(:attr:`Volume.occupied`). Occupancy along a ray through the body sums to about one, so it is
high on a thin chord and low on a thick one, and one threshold either thins the thick parts or
swells the thin ones: the 3D read is blurrier than the silhouettes. :class:`RayRead` reads each
ray by itself, as its silhouette does: where the pixel the samples render shows the body, the
samples whose occupancy reaches a share of that ray's peak. The threshold stays what the
collision test and the end effector use: they ask about points that lie on no camera ray.

The end effector of an end-effector model (paper, Methods "Utilizing FFKSM for Joint Angle
Optimization") is the mean of its occupied points; here each point weighs its occupancy above
the threshold, so that the estimate moves continuously with the angles.
:class:`EndEffectorModel` computes it on a grid of points fixed in the virtual frame X', where
only A2 and A3 move the body: the coordinate features of those points are computed once, so
one estimate costs only the predictive module's last layers, and it is differentiable in all
four angles (A0 and A1 exactly, by rotating the X' estimate into the world; A2 and A3 through
the network), which is what gradient IK needs.

Explained in chapters 5 (``notebooks/05_morphology_and_evaluation``) and 6 (``notebooks/06_ik_spiral``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ffksm_lite.config import option
from ffksm_lite.robot.body import RobotBody
from ffksm_lite.selfmodel.model import occupancy_from_heads
from ffksm_lite.selfmodel.precision import BF16_POLICIES, use_bf16
from ffksm_lite.selfmodel.rays import first_two_joints_rotation, sample_along, world_to_virtual_torch
from ffksm_lite.selfmodel.view import SelfModel

__all__ = [
    "VolumeConfig",
    "Volume",
    "RayRead",
    "EndEffectorConfig",
    "EndEffectorModel",
    "volume_query",
    "end_effector_world",
    "true_occupancy",
    "voxel_iou",
    "chamfer_mm",
]


@dataclass(frozen=True)
class VolumeConfig:
    """The 100x100x64 volume query of chapter 5: which points of the camera's rays the model occupies."""

    n_samples: int = option(64, "samples per ray, the paper's M")
    threshold: float = option(0.5, "a point is occupied when visibility * density exceeds this")
    coarse_stride: int = option(3, "coarse pass: every N-th pixel is rendered to find the robot")
    coarse_samples: int = option(32, "coarse pass: samples per ray")
    coarse_threshold: float = option(0.02, "coarse pass: rendered pixel value above which a pixel is robot")
    dilate_px: int = option(3, "pixels around a coarse robot pixel that are queried in full")
    chunk_points: int = option(1 << 17, "points per network call (memory, not results)")
    bf16: str = option(
        "off",
        "the bfloat16 policy (ffksm_lite.selfmodel.precision); off keeps the fast query identical to the plain one",
        choices=BF16_POLICIES,
    )

    def __post_init__(self):
        if self.n_samples < 1 or self.coarse_stride < 1 or self.coarse_samples < 1 or self.dilate_px < 0:
            raise ValueError(f"bad volume config {self}")


@dataclass
class Volume:
    """Occupancy of the query points of one pose: ``occupancy`` (H*W, M), ``points_world`` (H*W, M, 3).

    Rays never queried (outside the ball, or skipped by the coarse pass) hold occupancy 0.
    """

    occupancy: np.ndarray
    points_world: np.ndarray
    queried_rays: np.ndarray  # (H*W,) bool
    threshold: float
    ray_scale: np.ndarray | None = None  # (H*W,) the OM renderer's dt / dt_ref of each ray
    renderer: str = "om"  # the model's renderer (ffksm_lite.selfmodel.render.RENDERERS)

    def rendered(self) -> np.ndarray:
        """The silhouette (H*W,) these samples give, what
        :meth:`~ffksm_lite.selfmodel.view.SelfModel.render_images` computes at the same samples: the sum
        of occupancy * dt / dt_ref along each ray, clipped at one for a clipped-OM model. VR and
        VR+AT read density alone, which a volume does not keep."""
        if self.ray_scale is None:
            raise ValueError("this volume was made without its rays' spacing")
        if self.renderer not in ("om", "om_clip"):
            raise ValueError(f"a volume renders OM and clipped OM only, not {self.renderer!r} (it keeps occupancy, not density)")
        pixels = self.occupancy.sum(axis=1) * self.ray_scale
        return np.minimum(pixels, 1.0) if self.renderer == "om_clip" else pixels

    @property
    def occupied(self) -> np.ndarray:
        return self.occupancy > self.threshold

    def occupied_points(self) -> np.ndarray:
        """World points (N, 3) of the occupied samples."""
        return self.points_world[self.occupied]

    def weighted_mean(self) -> np.ndarray:
        """Mean of the occupied points (3,), each weighted by its occupancy above the threshold; NaN if none."""
        occ = self.occupied
        if not occ.any():
            return np.full(3, np.nan)
        w = self.occupancy[occ] - self.threshold
        return (self.points_world[occ] * w[:, None]).sum(0) / w.sum()


@dataclass(frozen=True)
class RayRead:
    """The 3D read that follows the silhouette (the module docstring): sample ``k`` of ray ``i`` is
    occupied when the ray's rendered pixel exceeds ``pixel_threshold`` and its occupancy reaches
    ``ray_fraction`` of the ray's largest, ``o_ik >= ray_fraction * max_k' o_ik'``."""

    ray_fraction: float = option(0.5, "share of its ray's peak occupancy a sample must reach")
    pixel_threshold: float = option(0.7, "rendered pixel value above which a ray shows the body")

    def __post_init__(self):
        if not (0 < self.ray_fraction <= 1 and 0 <= self.pixel_threshold < 1):
            raise ValueError(
                f"ray_fraction must lie in (0, 1] and pixel_threshold in [0, 1), got {self.ray_fraction} and {self.pixel_threshold}"
            )

    def occupied(self, volume: Volume) -> np.ndarray:
        """(H*W, M) bool: the samples of ``volume`` this read calls occupied."""
        occ = volume.occupancy
        shows = volume.rendered() > self.pixel_threshold
        return shows[:, None] & (occ >= self.ray_fraction * occ.max(axis=1, keepdims=True))

    def label(self) -> str:
        return f"{self.ray_fraction:g} of each ray's peak where its pixel exceeds {self.pixel_threshold:g}"

    def to_dict(self) -> dict:
        return {"ray_fraction": self.ray_fraction, "pixel_threshold": self.pixel_threshold}


def _angles_rad(angles_deg, device) -> torch.Tensor:
    a = np.asarray(angles_deg, dtype=np.float64).reshape(-1, 4)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"joint angles must be finite, got {a.tolist()}")
    return torch.as_tensor(np.radians(a), dtype=torch.float32, device=device)


def _occupancy_of_rays(sm: SelfModel, angles_rad: torch.Tensor, pix: torch.Tensor, n_samples: int, chunk_points: int):
    """Occupancy (R, M) and world points (R, M, 3) of the rays ``pix`` (R,) of one pose (1, 4)."""
    X, _ = sample_along(sm.grid, pix, n_samples)  # (R, M, 3), midpoints
    Xv = world_to_virtual_torch(X.reshape(1, -1, 3), angles_rad, sm.J, sm.yaw_axis, sm.pitch_axis)
    bias = sm.model.image_bias(angles_rad[:, 2:4])
    occ = torch.empty(Xv.shape[1], device=sm.device)
    for s in range(0, Xv.shape[1], chunk_points):
        vis, raw = sm.model.points(Xv[:, s : s + chunk_points], bias)
        occ[s : s + chunk_points] = occupancy_from_heads(vis, raw)[0]
    return occ.view(len(pix), n_samples), X


@torch.no_grad()
def volume_query(sm: SelfModel, angles_deg, config: VolumeConfig | None = None, fast: bool = True) -> Volume:
    """The 100x100x64 query of one pose (4,) in degrees (see the module docstring)."""
    cfg = config or VolumeConfig()
    a = _angles_rad(angles_deg, sm.device)
    if len(a) != 1:
        raise ValueError(f"volume_query takes one pose of 4 angles, got {np.shape(angles_deg)}")
    bf16 = use_bf16(cfg.bf16, sm.device)
    H, W = sm.image_shape
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        if fast:
            pix = sm.active_pixels(a, cfg.coarse_stride, cfg.coarse_samples, cfg.coarse_threshold, cfg.dilate_px)[0]
        else:
            pix = torch.nonzero(sm.grid.hits).squeeze(1)
        occ, X = _occupancy_of_rays(sm, a, pix, cfg.n_samples, cfg.chunk_points)
    all_pix = torch.arange(H * W, device=sm.device)
    points, dt = sample_along(sm.grid, all_pix, cfg.n_samples)
    points = points.cpu().numpy()
    ray_scale = (dt / sm.grid.reference_spacing_m).float().cpu().numpy()
    occupancy = np.zeros((H * W, cfg.n_samples), dtype=np.float32)
    occupancy[pix.cpu().numpy()] = occ.float().cpu().numpy()
    queried = np.zeros(H * W, dtype=bool)
    queried[pix.cpu().numpy()] = True
    return Volume(occupancy, points, queried, cfg.threshold, ray_scale, renderer=sm.renderer)


def end_effector_world(sm: SelfModel, angles_deg, config: VolumeConfig | None = None) -> np.ndarray:
    """The end effector as the mean of the volume query's occupied points: (3,) world metres (NaN if nowhere)."""
    return volume_query(sm, angles_deg, config).weighted_mean()


@dataclass(frozen=True)
class EndEffectorConfig:
    """Where an end-effector self-model believes the end effector is (chapter 6): two point grids."""

    threshold: float = option(help="occupancy above which a point counts (the one shipped with the model)")
    coarse_spacing_m: float = option(0.015, "spacing of the coarse grid over the whole ball")
    fine_spacing_m: float = option(0.004, "spacing of the fine grid around the coarse estimate")
    fine_half_width_m: float = option(0.036, "half width of the fine cube around the coarse estimate")
    recentre_m: float = option(0.008, "rebuild the fine cube when the estimate moves this far from its centre")


def _cube(centre: torch.Tensor, half_width: float, spacing: float) -> torch.Tensor:
    n = int(round(2 * half_width / spacing)) + 1
    a = torch.linspace(-half_width, half_width, n, device=centre.device)
    g = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    return g + centre


class EndEffectorModel:
    """Where an end-effector self-model believes the end effector is, differentiably (see the module docstring)."""

    def __init__(self, sm: SelfModel, config: EndEffectorConfig):
        self.sm, self.cfg = sm, config
        reach = sm.model.config.reach_m
        coarse = _cube(torch.zeros(3, device=sm.device), reach, config.coarse_spacing_m)
        self.coarse = coarse[coarse.norm(dim=-1) <= reach]
        with torch.no_grad():
            self.coarse_features = self._features(self.coarse)
        self.fine = None
        self.fine_centre = None
        self.fine_features = None
        self._table: tuple[np.ndarray, np.ndarray] | None = None

    def _features(self, X_virtual: torch.Tensor) -> torch.Tensor:
        """W_c c(X') for points (P, 3): what is cached per grid point."""
        return self.sm.model.coordinate_features(X_virtual)

    def _occupancy(self, features: torch.Tensor, a23_rad: torch.Tensor) -> torch.Tensor:
        m = self.sm.model
        return occupancy_from_heads(*m.heads(features + m.image_bias(a23_rad.reshape(1, 2))))

    def _weighted_mean(self, X: torch.Tensor, occ: torch.Tensor) -> torch.Tensor:
        # weights fall to zero at the threshold, so a point crossing it does not jump the mean
        # and the gradient is that of the whole estimator (a hard mask's gradient missed 4/5 of it)
        w = torch.relu(occ - self.cfg.threshold)
        total = w.sum()
        if total <= 0:
            return torch.full((3,), float("nan"), device=X.device)
        return (w[:, None] * X).sum(0) / total

    @torch.no_grad()
    def _locate(self, a23_rad: torch.Tensor) -> None:
        centre = self._weighted_mean(self.coarse, self._occupancy(self.coarse_features, a23_rad))
        if not torch.isfinite(centre).all():
            self.fine = self.fine_centre = self.fine_features = None
            return
        self.fine_centre = centre
        self.fine = _cube(centre, self.cfg.fine_half_width_m, self.cfg.fine_spacing_m)
        self.fine_features = self._features(self.fine)

    def virtual(self, a23_rad: torch.Tensor) -> torch.Tensor:
        """The end effector in X' (3,) for angles (A2, A3) in radians; NaN if nothing is occupied."""
        if self.fine is None:
            self._locate(a23_rad.detach())
        if self.fine is None:
            return torch.full((3,), float("nan"), device=self.sm.device)
        est = self._weighted_mean(self.fine, self._occupancy(self.fine_features, a23_rad))
        if not torch.isfinite(est).all() or (est.detach() - self.fine_centre).norm() > self.cfg.recentre_m:
            self._locate(a23_rad.detach())
            if self.fine is None:
                return torch.full((3,), float("nan"), device=self.sm.device)
            est = self._weighted_mean(self.fine, self._occupancy(self.fine_features, a23_rad))
        return est

    @torch.no_grad()
    def virtual_table(
        self, step_deg: float = 10.0, limits_deg: tuple[float, float] = (-90.0, 90.0)
    ) -> tuple[np.ndarray, np.ndarray]:
        """The end effector in X' on a grid of (A2, A3): angles (M, 2) degrees and positions (M, 3) metres.

        From the coarse grid only (spacing ``coarse_spacing_m``): a map for choosing IK starts,
        not an IK answer. Grid cells where nothing is occupied are left out. Cached.
        """
        if self._table is None:
            a = np.arange(limits_deg[0], limits_deg[1] + 1e-9, step_deg)
            a23 = np.stack(np.meshgrid(a, a, indexing="ij"), -1).reshape(-1, 2)
            pos = np.full((len(a23), 3), np.nan)
            for k, q in enumerate(torch.as_tensor(np.radians(a23), dtype=torch.float32, device=self.sm.device)):
                pos[k] = self._weighted_mean(self.coarse, self._occupancy(self.coarse_features, q)).cpu().numpy()
            ok = np.all(np.isfinite(pos), axis=1)
            self._table = (a23[ok], pos[ok])
        return self._table

    def world(self, angles_rad: torch.Tensor) -> torch.Tensor:
        """The end effector in the world (3,) for four angles (4,) in radians: J + R(A0, A1) e'(A2, A3)."""
        R = first_two_joints_rotation(angles_rad.reshape(1, 4), self.sm.yaw_axis, self.sm.pitch_axis)[0]
        return self.sm.J + R @ self.virtual(angles_rad[2:4])

    @torch.no_grad()
    def world_np(self, angles_deg) -> np.ndarray:
        """:meth:`world` for angles in degrees, as numpy (3,) metres."""
        return self.world(_angles_rad(angles_deg, self.sm.device)[0]).cpu().numpy().astype(np.float64)


def true_occupancy(body: RobotBody, points_world: np.ndarray, angles_deg, links: tuple[str, ...]) -> np.ndarray:
    """Which query points (..., 3) the true robot (restricted to ``links``) occupies at one pose."""
    shape = points_world.shape[:-1]
    inside = body.contains(points_world.reshape(-1, 3), np.radians(np.asarray(angles_deg, float)), links)
    return inside.reshape(shape)


def voxel_iou(pred: np.ndarray, true: np.ndarray) -> float:
    """Intersection over union of two boolean occupancies of the same query points (1 if both empty)."""
    union = np.logical_or(pred, true).sum()
    return float(np.logical_and(pred, true).sum() / union) if union else 1.0


def chamfer_mm(a_m: np.ndarray, b_m: np.ndarray) -> float:
    """Symmetric Chamfer distance in mm: the mean of the two mean nearest-neighbour distances.

    ``a_m`` (N, 3), ``b_m`` (K, 3) in metres; infinite if exactly one set is empty.
    """
    from scipy.spatial import cKDTree

    if len(a_m) == 0 or len(b_m) == 0:
        return 0.0 if len(a_m) == len(b_m) else float("inf")
    d_ab = cKDTree(b_m).query(a_m)[0]
    d_ba = cKDTree(a_m).query(b_m)[0]
    return float(500.0 * (d_ab.mean() + d_ba.mean()))
