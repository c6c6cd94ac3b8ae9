"""Evaluation in 2D (paper, Fig. 5): per-pixel MSE of predicted silhouettes, and the baselines.

* OM: the self-model's rendered silhouette (64 samples per ray).
* Random Selection (RS): a random training image.
* Nearest Neighbour (NN): the training image whose joint angles are nearest (L2, degrees).
* All black: the empty image, the level a collapsed model sits at.

And in 3D, which the paper could not measure on a real robot (:func:`evaluate_3d`): the occupied
points of the volume query against the simulator's true body at the same points, as voxel IoU
and Chamfer distance in mm, read by the model's threshold or along each ray
(:class:`~ffksm_lite.selfmodel.query.RayRead`), each chosen on validation poses
(:func:`choose_occupancy_threshold`, :func:`choose_ray_read`); and the end-effector model's
estimate against forward kinematics (:func:`end_effector_errors_mm`).

Scores are per test image (mean over its pixels); reported as mean and standard deviation,
against two truths where the test set has both: the segmented masks the model learns from (the
paper's only truth) and the simulator's exact masks (how well the model knows its body).

A test pose is only worth scoring if the model never trained on it: :func:`training_overlap`
measures each test pose's distance to the nearest pose of the training run, and
:func:`evaluate_model` refuses a test set with any pose within the capture tolerance (0.5 degree)
of a training pose (:class:`OverlappingTestSetError`). Fresh test sets are collected off the babbling
grid (``CollectConfig(schedule="offgrid")``, at least 2 degrees on some joint from every grid
point), so they cannot overlap a grid-babbled training set by construction; the paper's
own protocol (a random split of one babbling run) cannot either, since the grid visits each
command once. ``python -m ffksm_lite evaluate`` writes the scores and the overlap as JSON.

Explained in chapter 5 (``notebooks/05_morphology_and_evaluation``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ffksm_lite.collection.dataset import Dataset
from ffksm_lite.collection.segment import mask_iou
from ffksm_lite.robot.body import RobotBody
from ffksm_lite.selfmodel.query import (
    EndEffectorConfig,
    EndEffectorModel,
    RayRead,
    VolumeConfig,
    chamfer_mm,
    true_occupancy,
    volume_query,
    voxel_iou,
)
from ffksm_lite.selfmodel.rays import sample_along
from ffksm_lite.selfmodel.view import SelfModel, require_same_setup
from ffksm_lite.stats import Summary

__all__ = [
    "evaluate_mse",
    "nearest_neighbour_images",
    "nearest_neighbour_rendered",
    "nearest_pose_distance_deg",
    "training_overlap",
    "OverlappingTestSetError",
    "baseline_mse",
    "summarise",
    "evaluate_model",
    "Evaluation",
    "Evaluation3D",
    "evaluate_3d",
    "choose_occupancy_threshold",
    "choose_ray_read",
    "offset_body_iou",
    "end_effector_errors_mm",
    "OVERLAP_TOL_DEG",
]

OVERLAP_TOL_DEG = 0.5  # the paper's capture tolerance: two captures of one command differ by up to this per joint


class OverlappingTestSetError(ValueError):
    """A test set shares poses with the training data (within the capture tolerance)."""


@torch.no_grad()
def evaluate_mse(sm: SelfModel, angles_deg: np.ndarray, masks: np.ndarray, n_samples: int = 64, batch: int = 8) -> np.ndarray:
    """Per-image mean squared error (N,) of rendered silhouettes against binary masks (N, H, W)."""
    errs = []
    for s in range(0, len(angles_deg), batch):
        pred = sm.render_images(angles_deg[s : s + batch], n_samples).cpu().numpy()
        errs.append(((pred - masks[s : s + batch].astype(np.float32)) ** 2).mean(axis=(1, 2)))
    return np.concatenate(errs) if errs else np.zeros(0)


def nearest_neighbour_images(train_angles_deg: np.ndarray, query_angles_deg: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Index (Q,) of the training pose nearest (L2 in degrees) to each query pose."""
    out = np.empty(len(query_angles_deg), dtype=np.int64)
    for s in range(0, len(query_angles_deg), chunk):
        q = query_angles_deg[s : s + chunk]
        d = ((q[:, None, :] - train_angles_deg[None, :, :]) ** 2).sum(-1)
        out[s : s + chunk] = d.argmin(1)
    return out


def nearest_pose_distance_deg(train_angles_deg: np.ndarray, query_angles_deg: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Distance (Q,) in degrees from each query pose to its nearest training pose.

    The distance between two poses is their largest joint difference (max over joints of
    |a_j - b_j|), so "within 0.5 degree" means what the capture tolerance means: every joint
    within 0.5 degree.
    """
    train = np.asarray(train_angles_deg, dtype=np.float64)
    query = np.asarray(query_angles_deg, dtype=np.float64)
    if len(train) == 0:
        return np.full(len(query), np.inf)
    out = np.empty(len(query))
    for s in range(0, len(query), chunk):
        q = query[s : s + chunk]
        out[s : s + chunk] = np.abs(q[:, None, :] - train[None, :, :]).max(-1).min(1)
    return out


def training_overlap(train_angles_deg: np.ndarray, test_angles_deg: np.ndarray, tol_deg: float = OVERLAP_TOL_DEG) -> dict:
    """How far a test set lies from the training poses: the statistics every evaluation reports.

    ``within_tol`` counts the test poses with every joint within ``tol_deg`` of some training pose
    (for a headline figure it must be 0).
    """
    d = nearest_pose_distance_deg(train_angles_deg, test_angles_deg)
    return {
        "distance": "largest joint difference (deg) to the nearest training pose",
        "n_test": int(len(d)),
        "n_train": int(len(train_angles_deg)),
        "min_deg": float(d.min()) if len(d) else None,
        "median_deg": float(np.median(d)) if len(d) else None,
        "tol_deg": float(tol_deg),
        "within_tol": int((d <= tol_deg).sum()),
        "share_within_tol": float((d <= tol_deg).mean()) if len(d) else 0.0,
    }


def nearest_neighbour_rendered(
    robot, train_angles_deg: np.ndarray, test_angles_deg: np.ndarray, target: str = "body", scene=None
) -> np.ndarray:
    """The Nearest Neighbour baseline without the training images: the simulator's exact
    silhouettes (N, H, W) at each test pose's nearest training pose (L2 in degrees, as
    :func:`nearest_neighbour_images`), so that a shipped model's NN can be scored from its recorded
    training poses alone. The poses are clipped to the joint limits (a reading can lie up to the
    capture tolerance outside them). Against exact masks this NN is a little stronger than the
    paper's, whose images carry the segmentation's errors.
    """
    from ffksm_lite.robot.sim import SceneConfig, SimBackend

    nn = nearest_neighbour_images(np.asarray(train_angles_deg, float), np.asarray(test_angles_deg, float))
    lo, hi = robot.limits_deg.T
    out = []
    with SimBackend(robot, scene or SceneConfig()) as sim:
        for q in np.asarray(train_angles_deg, float)[nn]:
            sim.set_joints_deg(np.clip(q, lo, hi))
            gt = sim.capture().ground_truth
            out.append(gt.body_mask if target == "body" else gt.ee_mask)
    return np.stack(out)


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
    """Each figure's :class:`~ffksm_lite.stats.Summary`, as a metrics file holds it."""
    return {k: Summary.of(v).to_dict() for k, v in per_image.items()}


@dataclass
class Evaluation:
    """OM and baseline scores on one test set, against each truth it has, and its overlap with training."""

    per_image_mse: dict[str, np.ndarray]  # against the segmented masks: "OM", "NN", "RS", "black" -> (N,)
    iou: np.ndarray  # (N,) silhouette IoU of OM against the segmented masks
    predictions: np.ndarray  # (N, H, W) of the OM model
    overlap: dict  # :func:`training_overlap` of the test poses
    exact_mse: dict[str, np.ndarray] | None = None  # the same against the simulator's exact masks (None: a rig's data)
    exact_iou: np.ndarray | None = None

    def summary(self) -> dict:
        """The segmented-mask scores at the top level (the paper's protocol), ``exact`` beside them."""
        s = _scores(self.per_image_mse, self.iou)
        if self.exact_mse is not None:
            s["exact"] = _scores(self.exact_mse, self.exact_iou)
        s["overlap"] = self.overlap
        return s


def _scores(per_image: dict[str, np.ndarray], iou: np.ndarray) -> dict:
    s = summarise(per_image)
    s["OM_iou"] = Summary.of(iou).to_dict()
    om, nn = s["OM"]["mean"], s["NN"]["mean"]
    s["OM_over_NN"] = om / nn if nn > 0 else (float("nan") if om == 0 else float("inf"))
    return s


def evaluate_model(
    sm,
    train_ds: Dataset,
    test_ds: Dataset,
    target: str = "body",
    n_images: int | None = None,
    n_samples: int = 64,
    seed: int = 0,
    split: str | None = "test",
    allow_overlap: bool = False,
    allow_mismatch: tuple[str, ...] = (),
) -> Evaluation:
    """OM and the baselines on ``test_ds``'s ``split`` (all its frames if None or if it has none that split).

    The baselines draw from ``train_ds``'s train split (its segmented masks, what the model learns
    from) and are scored against the test set's segmented masks and, where it has them, its exact
    ones. A freshly collected test set is scored whole (``split=None``). The test poses' distance
    to every pose of the training run (``train_ds``'s train and validation splits, less the scored
    frames when ``test_ds`` is ``train_ds``, as for ``split="val"``) is measured;
    any within :data:`OVERLAP_TOL_DEG` raises :class:`OverlappingTestSetError` unless ``allow_overlap``.
    Both datasets must come from the setup the model was trained with (camera, image size, robot;
    :func:`~ffksm_lite.selfmodel.view.require_same_setup`), except for what ``allow_mismatch`` names.
    """
    if target not in ("body", "ee"):
        raise ValueError(f"target must be 'body' or 'ee', got {target!r}")
    if n_images is not None and n_images < 1:
        raise ValueError(f"n_images must be >= 1 (or None for all), got {n_images}")
    for ds in {id(test_ds): test_ds, id(train_ds): train_ds}.values():
        require_same_setup(sm, ds, "evaluate", allow=allow_mismatch)
        if (ds.body_mask if target == "body" else ds.ee_mask) is None:
            raise ValueError(f"{ds.path}: not segmented; run `python -m ffksm_lite segment {ds.path}` first")
    if len(train_ds.indices("train")) == 0:
        raise ValueError(f"{train_ds.path}: its train split is empty, and the baselines draw from it")
    test_idx = test_ds.indices(split) if split else np.arange(len(test_ds))
    if len(test_idx) == 0:
        test_idx = np.arange(len(test_ds))
    test_idx = test_idx[:n_images] if n_images else test_idx
    tr = train_ds.indices("train")
    seen = np.concatenate([tr, train_ds.indices("val")])
    if test_ds is train_ds:  # scoring a split of the training set itself: the scored frames are not "seen"
        seen = np.setdiff1d(seen, test_idx)
    test_angles = test_ds.angles_deg[test_idx]
    overlap = training_overlap(train_ds.angles_deg[seen], test_angles)
    if overlap["within_tol"] and not allow_overlap:
        raise OverlappingTestSetError(
            f"{test_ds.path}: {overlap['within_tol']} of {len(test_idx)} test poses lie within {OVERLAP_TOL_DEG} deg (every joint) "
            f"of a pose of the training set {train_ds.path}; collect the test set off the grid "
            "(collect --schedule offgrid) or pass allow_overlap=True (--allow-overlap) to score it anyway"
        )
    segmented = test_ds.body_mask if target == "body" else test_ds.ee_mask
    exact = test_ds.gt_body if target == "body" else test_ds.gt_ee
    train_masks = (train_ds.body_mask if target == "body" else train_ds.ee_mask)[tr]
    preds = []
    for s in range(0, len(test_idx), 8):
        preds.append(sm.render_images(test_angles[s : s + 8], n_samples).detach().cpu().numpy())
    pred = np.concatenate(preds)

    def scored(truth: np.ndarray) -> tuple[dict, np.ndarray]:
        per = baseline_mse(train_masks, train_ds.angles_deg[tr], truth, test_angles, seed)
        per["OM"] = ((pred - truth.astype(np.float32)) ** 2).mean(axis=(1, 2))
        return per, mask_iou(pred > 0.5, truth)

    per, iou = scored(segmented[test_idx])
    ev = Evaluation(per, iou, pred, overlap)
    if exact is not None:
        ev.exact_mse, ev.exact_iou = scored(exact[test_idx])
    return ev


@dataclass
class Evaluation3D:
    iou: np.ndarray  # (N,) voxel IoU per pose
    chamfer_mm: np.ndarray  # (N,)
    threshold: float
    ray_read: RayRead | None = None  # the read along each ray, where it replaced the threshold

    def summary(self) -> dict:
        finite = self.chamfer_mm[np.isfinite(self.chamfer_mm)]
        chamfer = Summary.of(finite).to_dict() if len(finite) else {"median": float("inf"), "mean": float("inf"), "n": 0}
        return {
            "voxel_iou": Summary.of(self.iou).to_dict(),
            "chamfer_mm": {**chamfer, "n_empty": int((~np.isfinite(self.chamfer_mm)).sum())},
            "threshold": self.threshold,
            "ray_read": None if self.ray_read is None else self.ray_read.to_dict(),
        }


def _volumes(sm, ds: Dataset, indices, links, config: VolumeConfig):
    """Per pose of ``indices``: its volume query and the true body of ``links`` at its points."""
    body = RobotBody(ds.robot)
    links = links or ds.robot.moving_links
    for i in indices:
        v = volume_query(sm, ds.angles_deg[i], config)
        yield v, true_occupancy(body, v.points_world, ds.angles_deg[i], links)


def evaluate_3d(
    sm,
    ds: Dataset,
    indices: np.ndarray,
    threshold: float,
    links: tuple[str, ...] | None = None,
    config: VolumeConfig | None = None,
    ray_read: RayRead | None = None,
) -> Evaluation3D:
    """Voxel IoU and Chamfer distance of the predicted body at the poses ``ds.angles_deg[indices]``.

    The true body is the simulator's solid geometry of ``links`` (default: the links the
    self-model models, those carried by the pitch joint), tested at the same 100x100x64 query
    points; a point is predicted occupied when visibility * density exceeds ``threshold``, or,
    given a ``ray_read``, where that read along its ray says so.
    """
    cfg = VolumeConfig(**{**(config.__dict__ if config else {}), "threshold": threshold})
    ious, chamfers = [], []
    for v, truth in _volumes(sm, ds, indices, links, cfg):
        occupied = v.occupied if ray_read is None else ray_read.occupied(v)
        ious.append(voxel_iou(occupied, truth))
        chamfers.append(chamfer_mm(v.points_world[occupied], v.points_world[truth]))
    return Evaluation3D(np.array(ious), np.array(chamfers), threshold, ray_read)


def choose_occupancy_threshold(
    sm,
    ds: Dataset,
    indices: np.ndarray,
    candidates=(0.02, 0.03, 0.05, 0.07, 0.1, 0.12, 0.14, 0.17, 0.2, 0.23, 0.26, 0.3, 0.4, 0.5),
    links: tuple[str, ...] | None = None,
) -> tuple[float, dict]:
    """The occupancy threshold with the best mean voxel IoU on ``indices`` (validation poses, never test ones).

    Under OM the product visibility * density sums to about 1 along a ray through the body, so a
    point's occupancy is about one over the number of samples the body spans on that ray (0.1 to
    0.3 for this book's arms), not 1; clipped OM needs the sum to reach 1 only on the thinnest
    chords, and its interior settles near one over their length in samples (about 0.25). A fixed
    0.5 finds nothing under either. Returns (threshold, {threshold: IoU}).
    """
    scores = {float(t): [] for t in candidates}
    for v, truth in _volumes(sm, ds, indices, links, VolumeConfig(threshold=min(candidates))):
        for t in scores:
            scores[t].append(voxel_iou(v.occupancy > t, truth))
    mean = {t: float(np.mean(s)) for t, s in scores.items()}
    return max(mean, key=mean.get), mean


def choose_ray_read(
    sm,
    ds: Dataset,
    indices: np.ndarray,
    fractions=(0.3, 0.4, 0.5, 0.6, 0.7),
    pixel_thresholds=(0.5, 0.6, 0.7, 0.8, 0.9),
    links: tuple[str, ...] | None = None,
) -> tuple[RayRead, dict]:
    """The read along each ray (:class:`~ffksm_lite.selfmodel.query.RayRead`) with the best mean
    voxel IoU on ``indices`` (validation poses, never test ones), over every pair of ``fractions``
    and ``pixel_thresholds``. Returns (read, {"fraction/pixel": IoU})."""
    reads = [RayRead(f, p) for f in fractions for p in pixel_thresholds]
    scores = {r: [] for r in reads}
    for v, truth in _volumes(sm, ds, indices, links, VolumeConfig()):
        for r in reads:
            scores[r].append(voxel_iou(r.occupied(v), truth))
    best = max(reads, key=lambda r: np.mean(scores[r]))
    return best, {f"{r.ray_fraction:g}/{r.pixel_threshold:g}": float(np.mean(scores[r])) for r in reads}


def offset_body_iou(
    sm, ds: Dataset, indices: np.ndarray, offset_deg: float, links: tuple[str, ...] | None = None, seed: int = 0
) -> np.ndarray:
    """(N,) voxel IoU, at ``sm``'s query points, of the true body at each pose of ``indices``
    against the true body with every joint ``offset_deg`` off (each joint's sign drawn at random,
    seeded): what a model that knew its body exactly but its angles only to ``offset_deg`` would
    score, the anchor the 3D reads are judged by."""
    body = RobotBody(ds.robot)
    links = links or ds.robot.moving_links
    H, W = sm.image_shape
    points = sample_along(sm.grid, torch.arange(H * W, device=sm.device), VolumeConfig().n_samples)[0].cpu().numpy()
    signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=(len(indices), 4))
    out = []
    for i, s in zip(indices, signs, strict=True):
        truth = true_occupancy(body, points, ds.angles_deg[i], links)
        out.append(voxel_iou(true_occupancy(body, points, ds.angles_deg[i] + offset_deg * s, links), truth))
    return np.array(out)


def end_effector_errors_mm(sm_ee, ds: Dataset, indices: np.ndarray, threshold: float) -> np.ndarray:
    """Distance (mm) between the end-effector model's estimate and forward kinematics at each pose.

    The estimate is :class:`~ffksm_lite.selfmodel.query.EndEffectorModel`'s, the one IK uses: the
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
