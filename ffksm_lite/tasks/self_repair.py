"""Repair from few samples: the correction fitted at the link the loop named, against the paper's
whole-network fine-tuning, on the same damaged arm and the same post-damage samples.

It follows :func:`ffksm_lite.tasks.damage.damage_experiment` (whose fine-tuned models it scores)
and reads the same collections. Three things are measured:

* **the loop** (:mod:`ffksm_lite.tasks.online_repair`) on the damage experiment's stream, with
  its threshold and alarm persistence, the region scores' calibration from its threshold set: the
  link it names, the frames and the seconds from the damage to the repaired model, and the false
  alarms it raised and dismissed;
* **the repair curves**: for each post-damage sample count N of the damage experiment, the
  correction fitted at the named link from the first N training samples of the damaged arm's
  babbling (the samples its fine-tuning trained on), and that correction refined
  (:mod:`ffksm_lite.tasks.refine`, on the same N samples), against the fine-tuned model; all scored by
  the per-pixel MSE on ``eval_frames`` fresh poses of the damaged arm off the babbling grid (exact
  masks), with the minutes each took. The reference is the shipped model on as many fresh off-grid
  poses of the undamaged arm;
* **the spiral** on the damaged arm through the end-effector model carried by the loop's
  correction (:class:`ffksm_lite.selfmodel.correction.CorrectedEndEffector`), against the
  undamaged spiral (the same model on the undamaged arm).

The spiral's end-effector model carries the correction alone: the refinement fine-tunes the
whole-body network, which the spiral does not read.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.config import option
from ffksm_lite.files import json_fields, read_json
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.damage_family import damageable_links
from ffksm_lite.selfmodel.checkpoint import load_checkpoint
from ffksm_lite.selfmodel.correction import CorrectedEndEffector
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.evaluate import evaluate_mse
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.damage import DamageConfig, DamageResult, DetectionSets, damage_collections
from ffksm_lite.tasks.localisation import LinkCalibration, LocaliseConfig, link_labels_at, region_scores
from ffksm_lite.tasks.online_repair import LoopConfig, LoopResult, online_repair
from ffksm_lite.tasks.refine import RefineDiverged, refine_corrected
from ffksm_lite.tasks.repair import CorrectionDidNotConverge, CorrectionFit, fit_correction
from ffksm_lite.tasks.spiral import SpiralConfig, SpiralResult, run_spiral

__all__ = ["RepairConfig", "RepairPoint", "RepairResult", "repair_experiment"]

log = logging.getLogger(__name__)

#: seeds of the fresh off-grid collections the repairs and the reference are scored on, offset by RepairConfig.eval_seed
DAMAGED_EVAL_SEED, UNDAMAGED_EVAL_SEED = 24, 25


@dataclass(frozen=True)
class RepairConfig:
    """The loop and the fresh poses the repairs are scored on (the module docstring; the spiral is
    the damage experiment's, ``DamageConfig.spiral_points``)."""

    loop: LoopConfig = option(LoopConfig(), "the online loop, and the correction's fit (loop.fit)")
    eval_frames: int = option(100, "fresh off-grid poses of the damaged arm, and of the undamaged arm, scored")
    eval_seed: int = option(0, "offset of the fresh collections' seeds")

    def __post_init__(self):
        if self.eval_frames < 1:
            raise ValueError(f"eval_frames must be >= 1, got {self.eval_frames}")

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass
class RepairPoint:
    """One repair from ``samples`` post-damage samples, scored on the fresh damaged poses."""

    method: str  # correction, refined (the correction, then the refinement) or finetune
    samples: int
    mse: float
    ratio_to_undamaged: float
    seconds: float
    fit: CorrectionFit | None = None

    def to_dict(self) -> dict:
        return json_fields(self, ("fit",)) | {"fit": None if self.fit is None else self.fit.to_dict()}


@dataclass
class RepairResult:
    loop: LoopResult
    undamaged_mse: float  # the shipped model on fresh off-grid poses of the undamaged arm
    unrepaired_mse: float  # the shipped model on the fresh damaged poses
    loop_repaired_mse: float | None  # the loop's repaired model on them (the correction refined)
    loop_corrected_mse: float | None = None  # the loop's correction alone on them
    points: list[RepairPoint] = field(default_factory=list)
    spiral_undamaged: SpiralResult | None = None
    spiral_corrected: SpiralResult | None = None
    eval_frames: int = 0
    note: str = ""  # why a part was not run, where one was not

    def curve(self, method: str) -> dict[int, RepairPoint]:
        return {p.samples: p for p in self.points if p.method == method}

    def to_dict(self) -> dict:
        return json_fields(self, ("loop", "points")) | {
            "loop": self.loop.to_dict(),
            "points": [p.to_dict() for p in self.points],
        }


def _calibration(sm, robot, undamaged, sets: DetectionSets, grow_px: int, scene) -> LinkCalibration:
    idx = sets.threshold
    pred = sm.render_images(undamaged.angles_deg[idx]).cpu().numpy()
    labels = link_labels_at(robot, undamaged.angles_deg[idx], scene)
    scores = region_scores(pred, undamaged.body_mask[idx], labels, len(robot.moving_links), grow_px)
    return LinkCalibration.fit(robot.moving_links, scores, grow_px)


def _finetune_seconds(run_dir: str) -> float:
    history = read_json(Path(run_dir) / "metrics.json")["history"]
    return float(history[-1].get("train_s", history[-1]["wall_s"])) if history else float("nan")


def repair_experiment(
    work_dir,
    damage_config: DamageConfig,
    damage: DamageResult,
    config: RepairConfig | None = None,
    progress: bool = True,
    localise: LocaliseConfig | None = None,
) -> RepairResult:
    """The loop, the repair curves and the spiral (the module docstring) after
    ``damage_experiment(work_dir, damage_config)`` returned ``damage``; ``localise``, where given,
    replaces the loop's reading (chapter 8 passes the one its damage family chose)."""
    cfg = config or RepairConfig()
    if localise is not None:
        cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, localise=localise))
    work, datasets = Path(work_dir), Path(work_dir) / "datasets"
    body, _ = load_shipped("arm2_body")
    ee_sm, ee_meta = load_shipped("arm2_ee")
    arm2, arm3 = load_robot("arm2"), load_robot("arm3")
    undamaged, damaged, stream = damage_collections(work, damage_config, progress)
    sets = DetectionSets.of(undamaged, damaged, stream, damage_config.stream_frames)

    calibration = _calibration(body, arm2, undamaged, sets, cfg.loop.localise.grow_px, None)
    angles = np.concatenate([undamaged.angles_deg[sets.stream_undamaged], stream.angles_deg[sets.stream_damaged]])
    masks = np.concatenate([undamaged.body_mask[sets.stream_undamaged], stream.body_mask[sets.stream_damaged]])
    det = damage.detection
    loop = online_repair(
        body, arm2, angles, masks, len(sets.stream_undamaged), det.threshold, det.persistence_frames, calibration, cfg.loop
    )
    log.info("the loop: %s", [f"{e.frame}:{e.kind}" for e in loop.events])

    fresh = simulated_dataset(
        arm3, cfg.eval_frames, datasets, DAMAGED_EVAL_SEED + cfg.eval_seed, schedule="offgrid", progress=progress
    )
    reference = simulated_dataset(
        arm2, cfg.eval_frames, datasets, UNDAMAGED_EVAL_SEED + cfg.eval_seed, schedule="offgrid", progress=progress
    )
    undamaged_mse = float(evaluate_mse(body, reference.angles_deg, reference.body_mask).mean())
    score = lambda model: float(evaluate_mse(model, fresh.angles_deg, fresh.body_mask).mean())  # noqa: E731
    result = RepairResult(loop, undamaged_mse, score(body), None, eval_frames=cfg.eval_frames)

    for n, run in sorted(damage.recovery.items()):
        mse = score(load_checkpoint(run.run_dir))
        result.points.append(RepairPoint("finetune", n, mse, mse / undamaged_mse, _finetune_seconds(run.run_dir)))
    if loop.fit is None:
        result.note = "the loop named no link and fitted no correction: no correction to score"
        return result
    result.loop_repaired_mse = score(loop.repaired_model(body, arm2))
    result.loop_corrected_mse = score(loop.fit.corrected(body, arm2))
    joint = dict(damageable_links(arm2))[loop.named_link]
    train_idx = damaged.indices("train")
    for n in sorted(damage.recovery):
        idx, start = train_idx[:n], time.perf_counter()
        try:
            fit = fit_correction(
                body, arm2, loop.named_link, joint, damaged.angles_deg[idx], damaged.body_mask[idx], cfg.loop.fit
            )
        except CorrectionDidNotConverge as err:
            log.warning("%s samples: %s", n, err)
            continue
        seconds = time.perf_counter() - start
        mse = score(fit.corrected(body, arm2))
        result.points.append(RepairPoint("correction", n, mse, mse / undamaged_mse, seconds, fit))
        try:
            refined = refine_corrected(fit, body, arm2, damaged.angles_deg[idx], damaged.body_mask[idx], cfg.loop.refine)
        except RefineDiverged as err:
            log.warning("%s samples: %s", n, err)
            continue
        mse = score(refined.model)
        result.points.append(RepairPoint("refined", n, mse, mse / undamaged_mse, seconds + refined.seconds))

    threshold_ee = shipped_ee_threshold(ee_meta)
    spiral = SpiralConfig(points=damage_config.spiral_points)
    ee = EndEffectorModel(ee_sm, EndEffectorConfig(threshold_ee))
    result.spiral_undamaged = run_spiral(ee, arm2, spiral, progress)
    corrected_ee = CorrectedEndEffector(EndEffectorModel(ee_sm, EndEffectorConfig(threshold_ee)), loop.fit.corrected(ee_sm, arm2))
    result.spiral_corrected = run_spiral(corrected_ee, arm3, spiral, progress)
    return result
