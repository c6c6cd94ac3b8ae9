"""What a finished collection says about the robot and its camera: segmentation and framing.

Every collection ends with these checks (:func:`check_collection`), logged and printed by
``python -m ffksm_lite collect``:

* **segmentation IoU against the exact masks** (simulated collections, which have them), body and
  end effector, mean over frames: the paper's colour rule only finds a robot painted as the
  paper paints its arm (black body, blue end effector); below :data:`MIN_SEGMENTATION_IOU` the
  collection is warned about, since the model would learn from wrong masks;
* **the field of view**: the share of frames whose silhouette touches the image border (the
  robot leaves the camera's view there, and the model cannot learn what it never sees), and the
  camera distance from ``J`` at which the robot's reach ball (:meth:`RobotModel.reach_ball_m`) fits
  inside the view: ``reach / sin(half field of view)``, the camera aimed at ``J``.

Explained in chapter 10 (``notebooks/10_your_own_arm``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass

import numpy as np

from ffksm_lite.collection.segment import mask_iou

__all__ = ["MIN_SEGMENTATION_IOU", "CollectionChecks", "check_collection", "border_share", "distance_to_frame_m"]

log = logging.getLogger(__name__)

MIN_SEGMENTATION_IOU = 0.9


@dataclass(frozen=True)
class CollectionChecks:
    frames: int
    body_iou: float | None  # None: no exact masks (a real robot) or no segmentation
    ee_iou: float | None  # over the frames whose exact end-effector mask is not empty; None: none
    ee_painted: bool  # the end-effector link's colour is one the paper's blue rule finds
    described: bool  # a description of the reader's own (the book's arm1 has a black end effector by design)
    border_share: float  # frames whose silhouette (exact, else segmented) touches the image border
    reach_m: float
    camera_distance_m: float
    distance_to_frame_m: float  # camera distance from J that keeps the reach ball in view

    def to_dict(self) -> dict:
        return asdict(self)

    def warnings(self) -> list[str]:
        out = []
        if self.body_iou is not None and self.body_iou < MIN_SEGMENTATION_IOU:
            out.append(
                f"segmented body masks agree with the exact ones at IoU {self.body_iou:.2f} only (below "
                f"{MIN_SEGMENTATION_IOU}): the paper's colour rule finds a body painted black on a light background; "
                "collect with --paint paper"
            )
        if self.described and not self.ee_painted:
            out.append(
                "the end effector is not painted blue: no end-effector model can be trained from this collection "
                f"(segmented end-effector IoU {self.ee_iou if self.ee_iou is None else round(self.ee_iou, 2)}); "
                "collect with --paint paper"
            )
        elif self.ee_painted and self.ee_iou is not None and self.ee_iou < MIN_SEGMENTATION_IOU:
            out.append(
                f"segmented end-effector masks agree with the exact ones at IoU {self.ee_iou:.2f} only (below "
                f"{MIN_SEGMENTATION_IOU}): the blue rule misses the end effector"
            )
        if self.border_share > 0:
            out.append(
                f"the robot touches the image border in {100 * self.border_share:.1f}% of the frames: it leaves the "
                f"camera's view; a camera {self.distance_to_frame_m:.2f} m from J (now {self.camera_distance_m:.2f} m; collect "
                f"--distance-m) keeps its reach ball of {self.reach_m:.2f} m in view"
            )
        return out


def border_share(masks: np.ndarray) -> float:
    """Share of masks (N, H, W) with a pixel in the first or last row or column."""
    m = np.asarray(masks, bool)
    if len(m) == 0:
        return 0.0
    touches = m[:, 0, :].any(1) | m[:, -1, :].any(1) | m[:, :, 0].any(1) | m[:, :, -1].any(1)
    return float(touches.mean())


def distance_to_frame_m(reach_m: float, camera) -> float:
    """Camera distance from the aim point at which a ball of ``reach_m`` fits the view of ``camera``
    (a :class:`~ffksm_lite.robot.camera.PinholeCamera`): the narrower half-angle of its view decides."""
    half = min(math.atan2(camera.width / 2, camera.fx), math.atan2(camera.height / 2, camera.fy))
    return reach_m / math.sin(half)


def check_collection(ds, quiet: bool = False) -> CollectionChecks:
    """The checks of a finished dataset (see the module docstring), logged (warnings where they
    fail) unless ``quiet``."""
    robot, cam = ds.robot, ds.camera
    reach = robot.reach_ball_m()
    body_iou = ee_iou = None
    if ds.gt_body is not None and ds.body_mask is not None:
        body_iou = float(mask_iou(ds.body_mask, ds.gt_body).mean())
        has_ee = ds.gt_ee.any(axis=(1, 2))
        ee_iou = float(mask_iou(ds.ee_mask[has_ee], ds.gt_ee[has_ee]).mean()) if has_ee.any() else None
    silhouettes = ds.gt_body if ds.gt_body is not None else ds.body_mask
    seg = ds.manifest.get("segmentation") or {}
    ee_rgb = np.asarray(seg.get("ee_color_rgb", (0.0, 0.0, 1.0)))
    ee_shapes = robot.links.get(robot.ee_link, ())
    checks = CollectionChecks(
        frames=len(ds),
        body_iou=body_iou,
        ee_iou=ee_iou,
        ee_painted=bool(ee_shapes)
        and all(np.linalg.norm(np.asarray(g.rgba[:3]) - ee_rgb) < seg.get("ee_threshold", 0.4) for g in ee_shapes),
        described=robot.description is not None,
        border_share=border_share(silhouettes) if silhouettes is not None else 0.0,
        reach_m=reach,
        camera_distance_m=float(np.linalg.norm(cam.position_world - robot.J_world)),
        distance_to_frame_m=distance_to_frame_m(reach, cam),
    )
    if quiet:
        return checks
    log.info(
        "%s: segmentation IoU against the exact masks: body %s, end effector %s; silhouettes at the border: %.1f%%",
        ds.path,
        "-" if body_iou is None else f"{body_iou:.3f}",
        "-" if ee_iou is None else f"{ee_iou:.3f}",
        100 * checks.border_share,
    )
    for w in checks.warnings():
        log.warning("%s: %s", ds.path, w)
    return checks
