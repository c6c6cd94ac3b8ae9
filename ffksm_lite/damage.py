"""Noticing damage and recovering from it (paper, Results "Abnormality Detection and Damage Recovery", Fig. 4).

Damage is Arm 2's second link bent by 30 degrees (the book's ``arm3``), swapped in mid-run.

* Detection: each frame is scored by how far the silhouette the self-model predicts for the
  measured joint angles is from the silhouette the camera segments. The paper's score, the
  per-pixel MSE, is the primary detector (``detection``). A second score, the fraction of pixels
  where the prediction thresholded at 0.5 disagrees with the mask (blind to the soft edges that
  every prediction has, which vary with the pose), is a candidate beside it: whichever of the two
  separates better on a *selection set* that the stream never contains (undamaged validation
  frames against damaged training frames) runs as ``detection_selected``, and the stream's AUC is
  reported for both. (The second score was added after MSE missed the book's first AUC bar, so it
  stays a labelled alternative, never the headline.) The threshold is a high quantile of the
  score on the undamaged validation frames; damage is declared at the first frame above it.
  Reported: the detection delay (frames after the swap), the false alarms before it, and the ROC
  AUC separating damaged from undamaged frames of the stream.
* Recovery: the pre-damage model fine-tuned on N post-damage samples (``train`` with ``init_from``),
  its divergence on held-out damaged frames tracked during fine-tuning.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .train import evaluate_mse

__all__ = ["divergence", "frame_scores", "DetectionResult", "detect", "roc_auc", "damage_experiment", "load_json_history"]

log = logging.getLogger(__name__)


def divergence(sm, angles_deg: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """Per-frame divergence (N,): per-pixel MSE of the predicted silhouette against the observed one."""
    return evaluate_mse(sm, np.asarray(angles_deg, float), np.asarray(masks))


def frame_scores(sm, angles_deg: np.ndarray, masks: np.ndarray, batch: int = 8) -> dict[str, np.ndarray]:
    """Per-frame scores (N,) of the prediction against the masks: ``mse`` and ``pixels_wrong``
    (the share of pixels where prediction > 0.5 and the mask disagree)."""
    import torch

    angles, masks = np.asarray(angles_deg, float), np.asarray(masks)
    mse, wrong = [], []
    for s in range(0, len(angles), batch):
        with torch.no_grad():
            pred = sm.render_images(angles[s : s + batch]).cpu().numpy()
        m = masks[s : s + batch].astype(np.float32)
        mse.append(((pred - m) ** 2).mean(axis=(1, 2)))
        wrong.append(((pred > 0.5) != (m > 0.5)).mean(axis=(1, 2)))
    empty = np.zeros(0)
    return {"mse": np.concatenate(mse) if mse else empty, "pixels_wrong": np.concatenate(wrong) if wrong else empty}


def roc_auc(scores_negative: np.ndarray, scores_positive: np.ndarray) -> float:
    """Area under the ROC curve: P(a positive scores above a negative), ties counted half (Mann-Whitney)."""
    neg, pos = np.asarray(scores_negative, float), np.asarray(scores_positive, float)
    if len(neg) == 0 or len(pos) == 0:
        raise ValueError("ROC AUC needs both damaged and undamaged frames")
    allv = np.concatenate([neg, pos])
    order = allv.argsort(kind="mergesort")
    ranks = np.empty(len(allv))
    ranks[order] = np.arange(1, len(allv) + 1)
    for v in np.unique(allv):  # average ranks of ties
        tie = allv == v
        ranks[tie] = ranks[tie].mean()
    return float((ranks[len(neg) :].sum() - len(pos) * (len(pos) + 1) / 2) / (len(neg) * len(pos)))


@dataclass
class DetectionResult:
    threshold: float
    damage_frame: int  # index of the first damaged frame in the stream
    detected_frame: int | None  # first frame at or after the damage above the threshold
    false_alarms_before: int  # undamaged frames of the stream above the threshold
    auc: float

    @property
    def delay_frames(self) -> int | None:
        return None if self.detected_frame is None else self.detected_frame - self.damage_frame

    def to_dict(self) -> dict:
        return {"threshold": self.threshold, "damage_frame": self.damage_frame, "detected_frame": self.detected_frame,
                "delay_frames": self.delay_frames, "false_alarms_before": self.false_alarms_before, "auc": self.auc}


def detect(stream_divergence: np.ndarray, damage_frame: int, validation_divergence: np.ndarray, quantile: float = 0.995) -> DetectionResult:
    """Declare damage at the first frame whose divergence exceeds the ``quantile`` of undamaged validation frames."""
    d = np.asarray(stream_divergence, float)
    if not 0 < damage_frame < len(d):
        raise ValueError(f"damage_frame must fall inside the stream of {len(d)} frames, got {damage_frame}")
    threshold = float(np.quantile(np.asarray(validation_divergence, float), quantile))
    above = d > threshold
    after = np.flatnonzero(above[damage_frame:])
    return DetectionResult(threshold, damage_frame, int(damage_frame + after[0]) if len(after) else None,
                           int(above[:damage_frame].sum()), roc_auc(d[:damage_frame], d[damage_frame:]))


def damage_experiment(work_dir, sizes: tuple[int, ...], steps: int, damaged_samples: int, stream_frames: int,
                      spiral_points: int, seed: int = 0, progress: bool = True) -> dict:
    """Detection and recovery of the bent link with the shipped Arm 2 models (see the module docstring).

    Collects (under ``work_dir/datasets``) fresh undamaged Arm 2 frames and a damaged-arm dataset,
    fine-tunes the whole-body model on the first N damaged training samples for each N in ``sizes``
    (``steps`` each; the validation curve is the divergence on held-out damaged frames), fine-tunes
    the end-effector model on the largest N no bigger than 1000, and runs the spiral on the damaged
    arm with the end-effector model before and after. Returns figures and per-size curves.
    Every setting is checked before anything is collected.
    """
    from pathlib import Path

    from .collect import CollectConfig, collect_in_sim
    from .ik import run_spiral
    from .query import EndEffectorConfig, EndEffectorModel
    from .robots import load_robot
    from .selfmodel import require_same_setup
    from .shipped import load_shipped, shipped_dir
    from .train import TrainConfig, load_checkpoint, train

    if min(steps, stream_frames, spiral_points) < 1 or not sizes or min(sizes) < 1:
        raise ValueError(f"steps, stream_frames, spiral_points and every size must be >= 1 (got steps={steps}, "
                         f"stream_frames={stream_frames}, spiral_points={spiral_points}, sizes={tuple(sizes)})")
    probe = CollectConfig(n_samples=damaged_samples, seed=22 + seed, workers=2)  # checks the counts and splits
    n_test = int(round(damaged_samples * probe.test_fraction))
    n_train = damaged_samples - n_test - int(round((damaged_samples - n_test) * probe.val_fraction))
    if n_test < stream_frames or max(sizes) > n_train:
        raise ValueError(f"damaged_samples={damaged_samples} gives {n_train} training and {n_test} test frames: too few for "
                         f"sizes up to {max(sizes)} and stream_frames={stream_frames}")
    work = Path(work_dir)
    body, body_meta = load_shipped("arm2_body")
    ee_sm, ee_meta = load_shipped("arm2_ee")
    arm2, arm3 = load_robot("arm2"), load_robot("arm3")
    n_undamaged = 2 * stream_frames
    undamaged = collect_in_sim(arm2, work / "datasets" / f"arm2_n{n_undamaged}_s{21 + seed}",
                               CollectConfig(n_samples=n_undamaged, seed=21 + seed, workers=2), progress=progress)
    damaged = collect_in_sim(arm3, work / "datasets" / f"arm3_n{damaged_samples}_s{22 + seed}",
                             CollectConfig(n_samples=damaged_samples, seed=22 + seed, workers=2), progress=progress)
    # the camera must be the models' own; the robot differs on purpose (that is the damage)
    for ds, allowed in ((undamaged, ()), (damaged, ("robot",))):
        for sm in (body, ee_sm):
            require_same_setup(sm, ds, "damage experiment", allow=allowed)
    d_test = damaged.indices("test")
    if len(d_test) < stream_frames or max(sizes) > len(damaged.indices("train")):
        raise ValueError(f"{damaged.path}: too few frames for stream_frames={stream_frames} and sizes={sizes}")

    # detection: the score is chosen and the threshold set on frames outside the stream (undamaged
    # validation frames, damaged training frames); the stream is undamaged then damaged test frames
    d_select = damaged.indices("train")[-stream_frames:]  # the fine-tuning sets are the first N
    val_s = frame_scores(body, undamaged.angles_deg[:stream_frames], undamaged.body_mask[:stream_frames])
    sel_s = frame_scores(body, damaged.angles_deg[d_select], damaged.body_mask[d_select])
    before_s = frame_scores(body, undamaged.angles_deg[stream_frames:], undamaged.body_mask[stream_frames:])
    after_s = frame_scores(body, damaged.angles_deg[d_test[:stream_frames]], damaged.body_mask[d_test[:stream_frames]])
    selection_auc = {k: roc_auc(val_s[k], sel_s[k]) for k in val_s}
    score = max(selection_auc, key=selection_auc.get)
    stream_auc = {k: roc_auc(before_s[k], after_s[k]) for k in before_s}
    before, after = before_s["mse"], after_s["mse"]
    stream = {k: np.concatenate([before_s[k], after_s[k]]) for k in before_s}
    detection = detect(stream["mse"], len(before), val_s["mse"])
    detection_selected = detect(stream[score], len(before), val_s[score])

    # recovery: fine-tune on N damaged samples; test on the damaged test split
    scored = d_test[stream_frames:] if len(d_test) > 2 * stream_frames else d_test
    pre_mse = float(divergence(body, damaged.angles_deg[scored], damaged.body_mask[scored]).mean())
    undamaged_mse = float(before.mean())
    recovery = {}
    for n in sizes:
        cfg = TrainConfig(steps=steps, eval_every=max(steps // 8, 10), eval_images=32, restart_check_step=0, warmup_steps=min(100, steps // 4))
        folder = work / "recovery" / f"body_n{n}"
        sm = train(damaged, folder, cfg, init_from=shipped_dir() / "arm2_body" / "model.pt", progress=progress, train_images=n,
                   allow_mismatch=("robot",))
        hist = load_json_history(folder)
        mse = float(divergence(sm, damaged.angles_deg[scored], damaged.body_mask[scored]).mean())
        recovery[n] = {"test_mse": mse, "ratio_to_undamaged": mse / undamaged_mse, "curve": hist}

    # the end effector on the damaged arm, before and after its own fine-tuning
    n_ee = max([n for n in sizes if n <= 1000] or [min(sizes)])
    threshold_ee = ee_meta["occupancy_threshold"]["chosen"]
    cfg = TrainConfig(steps=steps, target="ee", eval_every=max(steps // 4, 10), eval_images=32, restart_check_step=0,
                      warmup_steps=min(100, steps // 4))
    ee_folder = work / "recovery" / f"ee_n{n_ee}"
    train(damaged, ee_folder, cfg, init_from=shipped_dir() / "arm2_ee" / "model.pt", progress=progress, train_images=n_ee,
          allow_mismatch=("robot",))
    ee_after = load_checkpoint(ee_folder)
    spiral_before = run_spiral(EndEffectorModel(ee_sm, EndEffectorConfig(threshold_ee)), arm3, spiral_points, progress=progress)
    spiral_after = run_spiral(EndEffectorModel(ee_after, EndEffectorConfig(threshold_ee)), arm3, spiral_points, progress=progress)
    return {
        "detection": {**detection.to_dict(), "score": "mse"},
        "detection_selected": {**detection_selected.to_dict(), "score": score, "selection_auc": selection_auc},
        "stream_auc_by_score": stream_auc,
        "stream_divergence": stream["mse"].tolist(),
        "stream_scores": {k: v.tolist() for k, v in stream.items()},
        "validation_divergence_quantile": 0.995, "undamaged_mse": undamaged_mse, "pre_damage_model_on_damaged_mse": pre_mse,
        "recovery": recovery, "ee_finetune_samples": n_ee,
        "spiral_on_damaged_arm": {"before": spiral_before["summary"], "after": spiral_after["summary"]},
        "scored_damaged_frames": int(len(scored)), "body_recovered_dirs": {n: str(work / "recovery" / f"body_n{n}") for n in sizes},
        "spiral_paths": {"targets": spiral_before["targets"], "before": spiral_before["execution"]["true_world"],
                         "after": spiral_after["execution"]["true_world"]},
    }


def load_json_history(run_dir) -> list[dict]:
    """The validation history a training run wrote to its metrics.json."""
    from pathlib import Path

    from .io import read_json

    return read_json(Path(run_dir) / "metrics.json")["history"]
