"""Noticing damage and recovering from it (paper, Results "Abnormality Detection and Damage Recovery", Fig. 4).

Damage is Arm 2's second link bent by 30 degrees (the book's ``arm3``), swapped in mid-run.

* Detection: each frame is scored by how far the silhouette the self-model predicts for the
  measured joint angles is from the silhouette the camera segments. The paper's score, the
  per-pixel MSE, is the primary detector (``detection``). A second score, the fraction of pixels
  where the prediction thresholded at 0.5 disagrees with the mask (blind to the soft edges that
  every prediction has, which vary with the pose), is a candidate beside it: whichever of the two
  separates better on a *selection set* that the stream never contains (undamaged frames against
  held-out frames of the damaged arm's babbling) runs as ``detection_selected``, and the stream's AUC is
  reported for both. (The second score was added after MSE missed the book's first AUC bar, so it
  stays a labelled alternative, never the headline.) The threshold is a high quantile of the
  score on undamaged frames outside the stream. A frame raises an **alarm** when it and the
  ``persistence_frames - 1`` frames before it all score above the threshold: a bent link stays bent,
  while an undamaged pose that the model renders badly is one frame among fresh ones, so asking
  for a run of frames over the threshold trades a frame or two of delay for far fewer false
  alarms. The persistence is chosen on the selection set (:func:`choose_persistence`); it was
  added after the book's stream, alarming at single frames, raised 5 false alarms in its 100
  undamaged frames, so the stream never chooses it. The damage
  is **detected** when the first alarm after it comes within ``max_delay_frames`` and the undamaged
  frames of the stream raised at most ``max_false_alarm_share`` alarms: an alarm that any frame
  raises is no detection. Reported: the detection delay (frames after the swap), the false alarms
  before it, and the ROC AUC separating damaged from undamaged frames of the stream.
* Recovery: the pre-damage model fine-tuned on N post-damage samples (``train`` with ``init_from``),
  its divergence on held-out damaged frames tracked during fine-tuning.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ffksm_lite.selfmodel.evaluate import evaluate_mse

__all__ = ["divergence", "frame_scores", "DetectionResult", "alarms", "detect", "choose_persistence", "roc_auc"]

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
    damage_frame: int  # index of the first damaged frame in the stream (= the undamaged frames before it)
    detected_frame: int | None  # first alarm at or after the damage
    false_alarms_before: int  # alarms the undamaged frames of the stream raised
    auc: float
    max_delay_frames: int = 5
    max_false_alarm_share: float = 0.02
    persistence_frames: int = 1  # an alarm needs this many frames in a row above the threshold

    @property
    def delay_frames(self) -> int | None:
        return None if self.detected_frame is None else self.detected_frame - self.damage_frame

    @property
    def false_alarm_share(self) -> float:
        return self.false_alarms_before / self.damage_frame

    @property
    def detected(self) -> bool:
        """The first alarm after the damage within the stated delay, and few enough false alarms before it."""
        return (
            self.delay_frames is not None
            and self.delay_frames <= self.max_delay_frames
            and self.false_alarm_share <= self.max_false_alarm_share
        )

    def to_dict(self) -> dict:
        return {
            "threshold": self.threshold,
            "damage_frame": self.damage_frame,
            "detected_frame": self.detected_frame,
            "delay_frames": self.delay_frames,
            "false_alarms_before": self.false_alarms_before,
            "false_alarm_share": self.false_alarm_share,
            "max_delay_frames": self.max_delay_frames,
            "max_false_alarm_share": self.max_false_alarm_share,
            "persistence_frames": self.persistence_frames,
            "detected": self.detected,
            "auc": self.auc,
        }


def alarms(stream_score: np.ndarray, threshold: float, persistence_frames: int = 1) -> np.ndarray:
    """Which frames raise an alarm (N,) bool: the frame and the ``persistence_frames - 1`` before it
    all above ``threshold`` (the first frames, with too few before them, raise none unless the
    persistence is 1)."""
    if persistence_frames < 1:
        raise ValueError(f"persistence_frames must be >= 1, got {persistence_frames}")
    above = np.asarray(stream_score, float) > threshold
    run = np.zeros(len(above), int)  # length of the run of frames above the threshold ending at each frame
    for t, a in enumerate(above):
        run[t] = (run[t - 1] + 1 if t else 1) if a else 0
    return run >= persistence_frames


def detect(
    stream_divergence: np.ndarray,
    damage_frame: int,
    threshold_divergence: np.ndarray,
    quantile: float = 0.995,
    max_delay_frames: int = 5,
    max_false_alarm_share: float = 0.02,
    persistence_frames: int = 1,
) -> DetectionResult:
    """Alarms (:func:`alarms`) over the ``quantile`` of ``threshold_divergence`` (undamaged frames
    outside the stream); the damage is detected as :attr:`DetectionResult.detected` says."""
    d = np.asarray(stream_divergence, float)
    if not 0 < damage_frame < len(d):
        raise ValueError(f"damage_frame must fall inside the stream of {len(d)} frames, got {damage_frame}")
    if max_delay_frames < 0 or not 0 <= max_false_alarm_share < 1:
        raise ValueError(
            f"max_delay_frames must be >= 0 and max_false_alarm_share in [0, 1), got {max_delay_frames} and {max_false_alarm_share}"
        )
    threshold = float(np.quantile(np.asarray(threshold_divergence, float), quantile))
    alarm = alarms(d, threshold, persistence_frames)
    after = np.flatnonzero(alarm[damage_frame:])
    return DetectionResult(
        threshold,
        damage_frame,
        int(damage_frame + after[0]) if len(after) else None,
        int(alarm[:damage_frame].sum()),
        roc_auc(d[:damage_frame], d[damage_frame:]),
        max_delay_frames,
        max_false_alarm_share,
        persistence_frames,
    )


def choose_persistence(
    selection_stream: np.ndarray, damage_frame: int, threshold_divergence: np.ndarray, candidates=(1, 2, 3), **rule
) -> int:
    """The persistence the detector runs with: the smallest of ``candidates`` under which the damage
    is detected (:func:`detect` with ``rule``) in a selection stream, undamaged frames then damaged
    ones that the test stream never contains; the largest candidate when none is."""
    if not candidates or min(candidates) < 1:
        raise ValueError(f"persistence candidates must be >= 1, got {tuple(candidates)}")
    for k in sorted(candidates):
        if detect(selection_stream, damage_frame, threshold_divergence, persistence_frames=k, **rule).detected:
            return int(k)
    return int(max(candidates))
