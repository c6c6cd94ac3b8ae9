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

The end effector of an end-effector model (paper, Methods "Utilizing FFKSM for Joint Angle
Optimization") is the mean of its occupied points; here each point weighs its occupancy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .body import RobotBody
from .model import density_from_raw
from .rays import sample_along, world_to_virtual_torch
from .selfmodel import SelfModel

__all__ = ["VolumeConfig", "Volume", "volume_query", "end_effector_world", "true_occupancy",
           "voxel_iou", "chamfer_mm"]


@dataclass(frozen=True)
class VolumeConfig:
    n_samples: int = 64  # samples per ray, the paper's M
    threshold: float = 0.5  # a point is occupied when visibility * density exceeds this
    coarse_stride: int = 3
    coarse_samples: int = 32
    coarse_threshold: float = 0.02  # rendered pixel value above which a coarse pixel is "robot"
    dilate_px: int = 3
    chunk_points: int = 1 << 17
    bf16: bool = False  # bfloat16 matmuls (faster on CPUs with AMX; occupancy then differs by ~1e-2)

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

    @property
    def occupied(self) -> np.ndarray:
        return self.occupancy > self.threshold

    def occupied_points(self) -> np.ndarray:
        """World points (N, 3) of the occupied samples."""
        return self.points_world[self.occupied]

    def weighted_mean(self) -> np.ndarray:
        """Occupancy-weighted mean of the occupied points (3,), NaN if none."""
        occ = self.occupied
        if not occ.any():
            return np.full(3, np.nan)
        w = self.occupancy[occ]
        return (self.points_world[occ] * w[:, None]).sum(0) / w.sum()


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
        occ[s : s + chunk_points] = (vis.float() * density_from_raw(raw.float()))[0]
    return occ.view(len(pix), n_samples), X


@torch.no_grad()
def volume_query(sm: SelfModel, angles_deg, config: VolumeConfig | None = None, fast: bool = True) -> Volume:
    """The 100x100x64 query of one pose (4,) in degrees (see the module docstring)."""
    cfg = config or VolumeConfig()
    a = _angles_rad(angles_deg, sm.device)
    if len(a) != 1:
        raise ValueError(f"volume_query takes one pose of 4 angles, got {np.shape(angles_deg)}")
    use_bf16 = cfg.bf16 and sm.device.type == "cpu"
    H, W = sm.image_shape
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
        if fast:
            pix = sm.active_pixels(a, cfg.coarse_stride, cfg.coarse_samples, cfg.coarse_threshold, cfg.dilate_px)[0]
        else:
            pix = torch.nonzero(sm.grid.hits).squeeze(1)
        occ, X = _occupancy_of_rays(sm, a, pix, cfg.n_samples, cfg.chunk_points)
    all_pix = torch.arange(H * W, device=sm.device)
    points = sample_along(sm.grid, all_pix, cfg.n_samples)[0].cpu().numpy()
    occupancy = np.zeros((H * W, cfg.n_samples), dtype=np.float32)
    occupancy[pix.cpu().numpy()] = occ.float().cpu().numpy()
    queried = np.zeros(H * W, dtype=bool)
    queried[pix.cpu().numpy()] = True
    return Volume(occupancy, points, queried, cfg.threshold)


def end_effector_world(sm: SelfModel, angles_deg, config: VolumeConfig | None = None) -> np.ndarray:
    """Where an end-effector self-model puts the end effector at one pose: (3,) world metres (NaN if nowhere)."""
    return volume_query(sm, angles_deg, config).weighted_mean()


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
