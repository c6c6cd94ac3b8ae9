"""Supervising an end-effector self-model's position directly, beside its masks.

The paper learns the end-effector model from the end effector's masks alone, and reads its
position as the mean of the occupied query points. A mask fixes the end effector's silhouette to
a pixel (about 3 mm here) but its read position only as well as the field's blur is symmetric:
the shipped model trained on masks alone is about 4 mm off forward kinematics on poses it never
saw (chapter 5). Where the end effector's position is known at the training poses (forward
kinematics of the robot description in simulation; on a rig, a measured marker), it can be
learned directly: :func:`ee_position_loss_mm2` is the squared distance (mm^2) between the model's
own read of its end effector and the known one, over a few training poses per step, and
:class:`~ffksm_lite.selfmodel.train_config.TrainConfig`'s ``ee_position_weight`` adds it to the
image loss. The read is the one IK and the evaluation use (the occupancy-weighted mean over a fine
cube, :class:`~ffksm_lite.selfmodel.query.EndEffectorModel` at threshold 0), with the cube centred
on the known position: training asks the read to come out where the end effector is.

This is a departure from the paper (its self-model sees only images) and is off by default; the
shipped ``arm2_ee`` uses it (chapter 5 gives its effect, measured on validation poses off the
babbling grid). A damaged arm's forward kinematics is not its description's, so repair after
damage (chapter 8) fine-tunes on masks alone.
"""

from __future__ import annotations

import numpy as np
import torch

from ffksm_lite.collection.dataset import Dataset
from ffksm_lite.selfmodel.model import FFKSM, occupancy_from_heads
from ffksm_lite.selfmodel.query import _cube
from ffksm_lite.selfmodel.rays import world_to_virtual_torch

__all__ = ["ee_positions_virtual", "ee_position_loss_mm2", "CUBE_HALF_WIDTH_M", "CUBE_SPACING_M"]

#: the read's fine cube (EndEffectorConfig's defaults): 19^3 points, 4 mm apart, +-36 mm
CUBE_HALF_WIDTH_M = 0.036
CUBE_SPACING_M = 0.004


def ee_positions_virtual(ds: Dataset, frames: np.ndarray, J_world, yaw_axis, pitch_axis) -> torch.Tensor:
    """The end effector's known position at ``frames`` of ``ds`` in the model's frame X' (metres,
    (N, 3)): forward kinematics of the dataset's robot description at the recorded angles, moved
    into X' = R(A0, A1)^T (x - J) by the model's geometry (``J_world`` and the two axes, tensors)."""
    angles_deg = np.asarray(ds.angles_deg[frames], dtype=np.float64)
    if not np.all(np.isfinite(angles_deg)):
        raise ValueError(f"{ds.path}: non-finite joint angles among the frames whose end effector is supervised")
    robot = ds.robot
    world = np.stack([robot.ee_position_world(np.radians(a)) for a in angles_deg])
    angles = torch.as_tensor(np.radians(angles_deg), dtype=torch.float32)
    X_world = torch.as_tensor(world, dtype=torch.float32)[:, None]
    J, yaw, pitch = (t.cpu().float() for t in (J_world, yaw_axis, pitch_axis))
    return world_to_virtual_torch(X_world, angles, J, yaw, pitch)[:, 0]


def ee_position_loss_mm2(
    model: FFKSM,
    true_virtual: torch.Tensor,
    a23_rad: torch.Tensor,
    half_width_m: float = CUBE_HALF_WIDTH_M,
    spacing_m: float = CUBE_SPACING_M,
) -> torch.Tensor:
    """Mean squared distance (mm^2) between the model's read of its end effector and the known one.

    ``true_virtual`` (B, 3): the known positions in X' (metres); ``a23_rad`` (B, 2): the poses'
    last two angles. For each pose the read is the occupancy-weighted mean of a cube of points
    around the known position; a pose where the model calls nothing occupied there contributes the
    cube's half width squared (the read is lost), with the gradient of the total occupancy pulling
    it back.
    """
    offsets = _cube(torch.zeros(3, device=true_virtual.device), half_width_m, spacing_m)
    X = true_virtual[:, None, :] + offsets[None]  # (B, P, 3)
    visibility, raw = model.points(X, model.image_bias(a23_rad))
    w = occupancy_from_heads(visibility, raw)  # (B, P)
    total = w.sum(dim=1)
    found = total > 1e-6
    est = (w[..., None] * X).sum(dim=1) / total.clamp_min(1e-6)[:, None]
    err_m2 = ((est - true_virtual) ** 2).sum(dim=1)
    lost_m2 = half_width_m**2 * torch.ones_like(err_m2) - total  # decreases as occupancy appears
    return 1e6 * torch.where(found, err_m2, lost_m2).mean()
