"""Evaluation in 2D (paper, Fig. 5): per-pixel MSE of predicted silhouettes, and the baselines.

* OM: the self-model's rendered silhouette (64 samples per ray).
* Random Selection (RS): a random training image.
* Nearest Neighbour (NN): the training image whose joint angles are nearest (L2, degrees).
* All black: the empty image, the level a collapsed model sits at.

And in 3D, which the paper could not measure on a real robot (:func:`evaluate_3d`): the occupied
points of the volume query against the simulator's true body at the same points, as voxel IoU
and Chamfer distance in mm; and the end-effector model's estimate against forward kinematics
(:func:`end_effector_errors_mm`).

Scores are per test image (mean over its pixels); reported as mean and standard deviation.
``python -m ffksm_lite evaluate`` writes them as JSON.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import RobotBody
from .dataset import Dataset
from .query import EndEffectorConfig, EndEffectorModel, VolumeConfig, chamfer_mm, true_occupancy, volume_query, voxel_iou
from .segment import mask_iou

__all__ = ["nearest_neighbour_images", "baseline_mse", "summarise", "evaluate_model", "Evaluation3D", "evaluate_3d",
           "choose_occupancy_threshold", "end_effector_errors_mm"]


def nearest_neighbour_images(train_angles_deg: np.ndarray, query_angles_deg: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Index (Q,) of the training pose nearest (L2 in degrees) to each query pose."""
    out = np.empty(len(query_angles_deg), dtype=np.int64)
    for s in range(0, len(query_angles_deg), chunk):
        q = query_angles_deg[s : s + chunk]
        d = ((q[:, None, :] - train_angles_deg[None, :, :]) ** 2).sum(-1)
        out[s : s + chunk] = d.argmin(1)
    return out


def _mse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((a.astype(np.float32) - b.astype(np.float32)) ** 2).mean(axis=(1, 2))


def baseline_mse(train_masks, train_angles_deg, test_masks, test_angles_deg, seed: int = 0) -> dict[str, np.ndarray]:
    """Per-image MSE of the RS, NN and all-black baselines on a test set."""
    rng = np.random.default_rng(seed)
    rs = rng.integers(0, len(train_masks), len(test_masks))
    nn = nearest_neighbour_images(train_angles_deg, test_angles_deg)
    return {
        "RS": _mse(train_masks[rs], test_masks),
        "NN": _mse(train_masks[nn], test_masks),
        "black": _mse(np.zeros_like(test_masks), test_masks),
    }


def summarise(per_image: dict[str, np.ndarray]) -> dict[str, dict]:
    return {k: {"mean": float(v.mean()), "sd": float(v.std()), "n": int(len(v))} for k, v in per_image.items()}


@dataclass
class Evaluation:
    per_image_mse: dict[str, np.ndarray]
    iou: np.ndarray
    predictions: np.ndarray  # (N, H, W) of the OM model

    def summary(self) -> dict:
        s = summarise(self.per_image_mse)
        s["OM_iou"] = {"mean": float(self.iou.mean()), "sd": float(self.iou.std()), "n": int(len(self.iou))}
        s["OM_over_NN"] = s["OM"]["mean"] / s["NN"]["mean"]
        return s


def evaluate_model(sm, train_ds: Dataset, test_ds: Dataset, target: str = "body", n_images: int | None = None,
                   n_samples: int = 64, seed: int = 0, split: str | None = "test") -> Evaluation:
    """OM and the baselines on ``test_ds``'s ``split`` (all its frames if None or if it has none that split).

    The baselines draw from ``train_ds``'s train split. A freshly collected test set is scored
    whole (``split=None``).
    """
    masks_of = (lambda d: d.body_mask) if target == "body" else (lambda d: d.ee_mask)
    test_idx = test_ds.indices(split) if split else np.arange(len(test_ds))
    if len(test_idx) == 0:
        test_idx = np.arange(len(test_ds))
    test_idx = test_idx[:n_images] if n_images else test_idx
    tr = train_ds.indices("train")
    test_masks, test_angles = masks_of(test_ds)[test_idx], test_ds.angles_deg[test_idx]
    per = baseline_mse(masks_of(train_ds)[tr], train_ds.angles_deg[tr], test_masks, test_angles, seed)
    preds = []
    for s in range(0, len(test_idx), 8):
        preds.append(sm.render_images(test_angles[s : s + 8], n_samples).detach().cpu().numpy())
    pred = np.concatenate(preds)
    per["OM"] = ((pred - test_masks.astype(np.float32)) ** 2).mean(axis=(1, 2))
    return Evaluation(per, mask_iou(pred > 0.5, test_masks), pred)


@dataclass
class Evaluation3D:
    iou: np.ndarray  # (N,) voxel IoU per pose
    chamfer_mm: np.ndarray  # (N,)
    threshold: float

    def summary(self) -> dict:
        finite = self.chamfer_mm[np.isfinite(self.chamfer_mm)]
        return {"voxel_iou": {"mean": float(self.iou.mean()), "sd": float(self.iou.std()), "n": int(len(self.iou))},
                "chamfer_mm": {"median": float(np.median(finite)) if len(finite) else float("inf"),
                               "mean": float(finite.mean()) if len(finite) else float("inf"),
                               "n_empty": int((~np.isfinite(self.chamfer_mm)).sum())},
                "threshold": self.threshold}


def evaluate_3d(sm, ds: Dataset, indices: np.ndarray, threshold: float, links: tuple[str, ...] | None = None,
                config: VolumeConfig | None = None) -> Evaluation3D:
    """Voxel IoU and Chamfer distance of the predicted body at the poses ``ds.angles_deg[indices]``.

    The true body is the simulator's solid geometry of ``links`` (default: the links the
    self-model models, those carried by the pitch joint), tested at the same 100x100x64 query
    points; a point is predicted occupied when visibility * density exceeds ``threshold``.
    """
    body = RobotBody(ds.robot)
    links = links or ds.robot.moving_links
    cfg = VolumeConfig(**{**(config.__dict__ if config else {}), "threshold": threshold})
    ious, chamfers = [], []
    for i in indices:
        v = volume_query(sm, ds.angles_deg[i], cfg)
        truth = true_occupancy(body, v.points_world, ds.angles_deg[i], links)
        ious.append(voxel_iou(v.occupied, truth))
        chamfers.append(chamfer_mm(v.points_world[v.occupied], v.points_world[truth]))
    return Evaluation3D(np.array(ious), np.array(chamfers), threshold)


def choose_occupancy_threshold(sm, ds: Dataset, indices: np.ndarray, candidates=(0.02, 0.03, 0.05, 0.07, 0.1, 0.14, 0.2, 0.3, 0.5),
                               links: tuple[str, ...] | None = None) -> tuple[float, dict]:
    """The occupancy threshold with the best mean voxel IoU on ``indices`` (validation poses, never test ones).

    The product visibility * density sums to about 1 along a ray through the body, so a point's
    occupancy is about one over the number of samples the body spans on that ray (0.1 to 0.3
    for this book's arms), not 1; a fixed 0.5 finds nothing. Returns (threshold, {threshold: IoU}).
    """
    body = RobotBody(ds.robot)
    links = links or ds.robot.moving_links
    scores = {float(t): [] for t in candidates}
    for i in indices:
        v = volume_query(sm, ds.angles_deg[i], VolumeConfig(threshold=min(candidates)))
        truth = true_occupancy(body, v.points_world, ds.angles_deg[i], links)
        for t in scores:
            scores[t].append(voxel_iou(v.occupancy > t, truth))
    mean = {t: float(np.mean(s)) for t, s in scores.items()}
    return max(mean, key=mean.get), mean


def end_effector_errors_mm(sm_ee, ds: Dataset, indices: np.ndarray, threshold: float) -> np.ndarray:
    """Distance (mm) between the end-effector model's estimate and forward kinematics at each pose.

    The estimate is :class:`~ffksm_lite.query.EndEffectorModel`'s, the one IK uses: the
    occupancy-weighted mean of the points the model calls occupied (the paper's "mean of the
    occupied query points"); NaN where it calls nothing occupied.
    """
    ee = EndEffectorModel(sm_ee, EndEffectorConfig(threshold=threshold))
    robot = ds.robot
    out = []
    for i in indices:
        est = ee.world_np(ds.angles_deg[i])
        true = robot.ee_position_world(np.radians(ds.angles_deg[i]))
        out.append(1000.0 * float(np.linalg.norm(est - true)))
    return np.array(out)
