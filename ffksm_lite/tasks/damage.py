"""The damage experiment: Arm 2's second link bent (the book's Arm 3), noticed by the divergence
between what the camera sees and what the self-model renders, repaired by fine-tuning, and the
spiral followed on the damaged arm before and after.

The detection scores are :mod:`ffksm_lite.tasks.detection`'s, fine-tuning is training
(:mod:`ffksm_lite.selfmodel.train`) started from the shipped models; what lives here is the
protocol: which frames form the stream, which choose the score and the threshold, which are
fine-tuned on and which test the recovery. Detection uses three disjoint sets of frames, none of
them a pose the shipped model trained on:

* the **threshold set**: undamaged frames commanded off the babbling grid (the first
  ``stream_frames`` of an off-grid Arm 2 collection), whose score quantile is the threshold;
* the **selection set**: the next ``stream_frames`` of that collection against the last
  ``stream_frames`` validation frames of the damaged arm's babbling (which fine-tuning neither
  trains on nor scores its curve with), on which the second detector's score and each detector's
  alarm persistence are chosen;
* the **stream**: the last ``stream_frames`` of the undamaged collection, then as many frames of the
  damaged arm, also commanded off the grid (a collection of its own).

The stream's overlap with the shipped model's training and validation poses is computed and
reported (``stream_overlap``; 0 required). Fine-tuning draws from the damaged arm's babbling on the
grid, as the paper's robot babbles, and the recovery is scored on that collection's test split.
:class:`DamageConfig` sets it, so chapter 8 (``damage_experiment(run / "damage", P.damage)``) and
``python -m ffksm_lite damage --profile P`` run the same experiment.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.config import option
from ffksm_lite.files import json_fields, read_json, sha256_file
from ffksm_lite.paths import shipped_dir
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.selfmodel.checkpoint import load_checkpoint
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.evaluate import training_overlap
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import load_shipped, load_train_poses
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.selfmodel.view import require_same_setup
from ffksm_lite.tasks.detection import DetectionResult, choose_persistence, detect, divergence, frame_scores, roc_auc
from ffksm_lite.tasks.spiral import SpiralConfig, SpiralResult, run_spiral

__all__ = [
    "DamageConfig",
    "DetectionSets",
    "RecoveryRun",
    "DamageResult",
    "damage_collections",
    "damage_experiment",
    "finetune_config",
    "fine_tune_folder",
]

#: the seeds of the experiment's collections, offset by DamageConfig.seed
UNDAMAGED_SEED, DAMAGED_SEED, DAMAGED_STREAM_SEED = 21, 22, 23


@dataclass(frozen=True)
class DamageConfig:
    """The damage experiment (chapter 8): how many post-damage samples are fine-tuned on and for how
    long, how many frames the damaged arm babbles and the detection stream holds, and the spiral."""

    sizes: tuple[int, ...] = option((10, 100, 1000, 10000), "post-damage sample counts fine-tuned on (the paper's four)")
    steps: int = option(5000, "fine-tuning steps for each sample count")
    damaged_samples: int = option(16000, "babbling samples of the damaged arm (train, validation, test)")
    stream_frames: int = option(500, "frames before and after the damage in the detection stream")
    spiral_points: int = option(200, "points of the spiral followed on the damaged arm, before and after recovery")
    eval_images: int = option(32, "held-out damaged frames each point of a fine-tuning curve scores")
    detect_within_frames: int = option(5, "the damage counts as detected only if the first alarm comes this many frames after it")
    max_false_alarm_share: float = option(
        0.02, "and only if at most this share of the stream's undamaged frames raised an alarm before it"
    )
    alarm_persistence: tuple[int, ...] = option(
        (1, 2, 3), "frames in a row above the threshold an alarm may need; the selection set picks the smallest that detects"
    )
    seed: int = option(0, "offset of the collections' seeds")

    def __post_init__(self):
        if min(self.steps, self.stream_frames, self.spiral_points, self.eval_images) < 1 or not self.sizes or min(self.sizes) < 1:
            raise ValueError(
                f"steps, stream_frames, spiral_points, eval_images and every size must be >= 1 (got steps={self.steps}, "
                f"stream_frames={self.stream_frames}, spiral_points={self.spiral_points}, eval_images={self.eval_images}, "
                f"sizes={tuple(self.sizes)})"
            )
        if self.detect_within_frames < 0 or not 0 <= self.max_false_alarm_share < 1:
            raise ValueError(
                f"detect_within_frames must be >= 0 and max_false_alarm_share in [0, 1), got "
                f"{self.detect_within_frames} and {self.max_false_alarm_share}"
            )
        if (
            not self.alarm_persistence
            or min(self.alarm_persistence) < 1
            or max(self.alarm_persistence) > self.detect_within_frames + 1
        ):
            raise ValueError(
                f"alarm_persistence must be frame counts from 1 to detect_within_frames + 1 = {self.detect_within_frames + 1} "
                f"(a longer run cannot alarm in time), got {tuple(self.alarm_persistence)}"
            )
        probe = CollectConfig(n_samples=self.damaged_samples)  # checks the count and its splits
        n_test = int(round(self.damaged_samples * probe.test_fraction))
        n_val = int(round((self.damaged_samples - n_test) * probe.val_fraction))
        n_train = self.damaged_samples - n_test - n_val
        if n_test < 1 or max(self.sizes) > n_train or self.stream_frames + self.eval_images > n_val:
            raise ValueError(
                f"damaged_samples={self.damaged_samples} gives {n_train} training, {n_val} validation and {n_test} test "
                f"frames: too few for sizes up to {max(self.sizes)}, and for a selection set of stream_frames="
                f"{self.stream_frames} beside the eval_images={self.eval_images} of the fine-tuning curves"
            )

    @property
    def ee_samples(self) -> int:
        """The end-effector model is fine-tuned on the largest size of at most 1,000 (else the smallest)."""
        return max([n for n in self.sizes if n <= 1000] or [min(self.sizes)])

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass(frozen=True)
class RecoveryRun:
    """The whole-body model fine-tuned on ``samples`` post-damage samples."""

    samples: int
    test_mse: float  # divergence on held-out damaged frames
    ratio_to_undamaged: float  # test_mse over the undamaged model's divergence on the undamaged arm
    curve: list[dict]  # the fine-tuning run's validation history
    run_dir: str

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class DamageResult:
    """Detection of the bent link, recovery by fine-tuning, and the spiral on the damaged arm."""

    detection: DetectionResult  # the paper's score, the per-pixel MSE
    detection_selected: DetectionResult  # the score chosen on the selection set
    selected_score: str
    selection_auc: dict[str, float]
    stream_auc_by_score: dict[str, float]
    stream_scores: dict[str, np.ndarray] = field(repr=False)  # per score, undamaged then damaged frames
    undamaged_mse: float = 0.0
    pre_damage_model_on_damaged_mse: float = 0.0
    recovery: dict[int, RecoveryRun] = field(default_factory=dict)
    ee_finetune_samples: int = 0
    spiral_before: SpiralResult | None = None
    spiral_after: SpiralResult | None = None
    scored_damaged_frames: int = 0
    detection_score: str = "mse"
    validation_divergence_quantile: float = 0.995
    stream_overlap: dict = field(default_factory=dict)  # the stream's poses against the model's training poses

    def to_dict(self) -> dict:
        return json_fields(self, ("stream_scores",))


def finetune_config(steps: int, eval_images: int, renderer: str, target: str = "body", evaluations: int = 8) -> TrainConfig:
    """How the damage experiment fine-tunes a shipped model: chapter 3's recipe, ``evaluations``
    points on the validation curve, a short warm-up and no restart check, and the shipped model's
    own renderer, so that its occupancy threshold still fits."""
    return TrainConfig(
        steps=steps,
        target=target,
        eval_every=max(steps // evaluations, 10),
        eval_images=eval_images,
        restart_check_step=0,
        warmup_steps=min(100, steps // 4),
        renderer=renderer,
    )


@dataclass
class _Detection:
    result: DetectionResult
    selected: DetectionResult
    score: str
    selection_auc: dict[str, float]
    stream_auc: dict[str, float]
    stream: dict[str, np.ndarray]
    undamaged_mse: float


@dataclass(frozen=True)
class DetectionSets:
    """Which frames the detection uses (indices into the undamaged off-grid collection, the damaged
    babbling and the damaged off-grid collection): three disjoint sets (the module's docstring)."""

    threshold: np.ndarray  # undamaged
    selection_undamaged: np.ndarray
    selection_damaged: np.ndarray  # damaged babbling, the end of its validation split (the curves score its start)
    stream_undamaged: np.ndarray
    stream_damaged: np.ndarray  # damaged off-grid collection

    @classmethod
    def of(cls, undamaged, damaged, damaged_stream, n: int) -> DetectionSets:
        u = np.arange(len(undamaged))
        return cls(u[:n], u[n : 2 * n], damaged.indices("val")[-n:], u[2 * n : 3 * n], np.arange(len(damaged_stream))[:n])


def _detect(body, undamaged, damaged, damaged_stream, sets: DetectionSets, cfg: DamageConfig) -> _Detection:
    """Detection on :class:`DetectionSets`: the threshold from the threshold set, the second score
    chosen on the selection set, both detectors run on the stream."""

    def scores(ds, idx):
        return frame_scores(body, ds.angles_deg[idx], ds.body_mask[idx])

    thr_s = scores(undamaged, sets.threshold)
    sel_u, sel_d = scores(undamaged, sets.selection_undamaged), scores(damaged, sets.selection_damaged)
    before_s, after_s = scores(undamaged, sets.stream_undamaged), scores(damaged_stream, sets.stream_damaged)
    selection_auc = {k: roc_auc(sel_u[k], sel_d[k]) for k in sel_u}
    score = max(selection_auc, key=selection_auc.get)
    stream = {k: np.concatenate([before_s[k], after_s[k]]) for k in before_s}
    n_before = len(before_s["mse"])
    rule = {"max_delay_frames": cfg.detect_within_frames, "max_false_alarm_share": cfg.max_false_alarm_share}
    persistence = {
        k: choose_persistence(np.concatenate([sel_u[k], sel_d[k]]), len(sel_u[k]), thr_s[k], cfg.alarm_persistence, **rule)
        for k in sel_u
    }
    return _Detection(
        detect(stream["mse"], n_before, thr_s["mse"], persistence_frames=persistence["mse"], **rule),
        detect(stream[score], n_before, thr_s[score], persistence_frames=persistence[score], **rule),
        score,
        selection_auc,
        {k: roc_auc(before_s[k], after_s[k]) for k in before_s},
        stream,
        float(before_s["mse"].mean()),
    )


def fine_tune_folder(work: Path, name: str, init: Path) -> Path:
    """Where the fine-tune ``name`` of the checkpoint ``init`` lives under ``work``: named by the
    checkpoint's checksum as well, so that when a shipped model changes, its fine-tunes start afresh
    beside the old ones instead of resuming a folder fine-tuned from the old model (a run folder
    records the path it started from, not the checkpoint's content)."""
    return work / "recovery" / f"{name}_from_{sha256_file(init)[:12]}"


def _recover(body, damaged, scored: np.ndarray, cfg: DamageConfig, work: Path, undamaged_mse: float, progress: bool):
    """The whole-body model fine-tuned on the first N damaged training samples, for each N; scored on ``scored``."""
    recovery = {}
    init = shipped_dir() / "arm2_body" / "model.pt"
    for n in cfg.sizes:
        folder = fine_tune_folder(work, f"body_n{n}", init)
        sm = train(
            damaged,
            folder,
            finetune_config(cfg.steps, cfg.eval_images, body.renderer),
            init_from=init,
            progress=progress,
            train_images=n,
            allow_mismatch=("robot",),
        )
        mse = float(divergence(sm, damaged.angles_deg[scored], damaged.body_mask[scored]).mean())
        recovery[n] = RecoveryRun(n, mse, mse / undamaged_mse, read_json(folder / "metrics.json")["history"], str(folder))
    return recovery


def damage_collections(work_dir, config: DamageConfig, progress: bool = True):
    """The experiment's three collections under ``work_dir/datasets`` (made once, then read back):
    undamaged Arm 2 off the grid, the damaged arm's babbling, the damaged arm off the grid."""
    n, datasets = config.stream_frames, Path(work_dir) / "datasets"
    arm3 = load_robot("arm3")
    undamaged = simulated_dataset("arm2", 3 * n, datasets, UNDAMAGED_SEED + config.seed, schedule="offgrid", progress=progress)
    damaged = simulated_dataset(arm3, config.damaged_samples, datasets, DAMAGED_SEED + config.seed, progress=progress)
    stream = simulated_dataset(arm3, n, datasets, DAMAGED_STREAM_SEED + config.seed, schedule="offgrid", progress=progress)
    return undamaged, damaged, stream


def damage_experiment(work_dir, config: DamageConfig | None = None, progress: bool = True) -> DamageResult:
    """Detection and recovery of the bent link with the shipped Arm 2 models (see the module docstring).

    Collects (under ``work_dir/datasets``) fresh undamaged Arm 2 frames and a damaged-arm dataset,
    fine-tunes the whole-body model on the first N damaged training samples for each N in
    ``config.sizes`` (the validation curve is the divergence on held-out damaged frames), fine-tunes
    the end-effector model on :attr:`DamageConfig.ee_samples`, and runs the spiral on the damaged
    arm with the end-effector model before and after. Every setting is checked when the config is
    made, before anything is collected.
    """
    cfg = config or DamageConfig()
    work = Path(work_dir)
    body, _ = load_shipped("arm2_body")
    ee_sm, ee_meta = load_shipped("arm2_ee")
    arm3, n = load_robot("arm3"), cfg.stream_frames
    undamaged, damaged, damaged_stream = damage_collections(work, cfg, progress)
    # the camera must be the models' own; the robot differs on purpose (that is the damage)
    for ds, allowed in ((undamaged, ()), (damaged, ("robot",)), (damaged_stream, ("robot",))):
        for sm in (body, ee_sm):
            require_same_setup(sm, ds, "damage experiment", allow=allowed)
    sets = DetectionSets.of(undamaged, damaged, damaged_stream, n)
    stream_deg = np.concatenate([undamaged.angles_deg[sets.stream_undamaged], damaged_stream.angles_deg[sets.stream_damaged]])
    trained = load_train_poses("arm2_body")
    stream_overlap = training_overlap(np.concatenate([trained["train_deg"], trained["val_deg"]]), stream_deg)
    det = _detect(body, undamaged, damaged, damaged_stream, sets, cfg)

    scored = damaged.indices("test")  # the recovery's test frames: the damaged babbling's test split
    pre_mse = float(divergence(body, damaged.angles_deg[scored], damaged.body_mask[scored]).mean())
    recovery = _recover(body, damaged, scored, cfg, work, det.undamaged_mse, progress)

    # the end effector on the damaged arm, before and after its own fine-tuning
    threshold_ee = shipped_ee_threshold(ee_meta)
    ee_init = shipped_dir() / "arm2_ee" / "model.pt"
    ee_folder = fine_tune_folder(work, f"ee_n{cfg.ee_samples}", ee_init)
    train(
        damaged,
        ee_folder,
        finetune_config(cfg.steps, cfg.eval_images, ee_sm.renderer, target="ee", evaluations=4),
        init_from=ee_init,
        progress=progress,
        train_images=cfg.ee_samples,
        allow_mismatch=("robot",),
    )
    spiral = SpiralConfig(points=cfg.spiral_points)
    before = run_spiral(EndEffectorModel(ee_sm, EndEffectorConfig(threshold_ee)), arm3, spiral, progress)
    after = run_spiral(EndEffectorModel(load_checkpoint(ee_folder), EndEffectorConfig(threshold_ee)), arm3, spiral, progress)
    return DamageResult(
        detection=det.result,
        detection_selected=det.selected,
        selected_score=det.score,
        selection_auc=det.selection_auc,
        stream_auc_by_score=det.stream_auc,
        stream_scores=det.stream,
        undamaged_mse=det.undamaged_mse,
        pre_damage_model_on_damaged_mse=pre_mse,
        recovery=recovery,
        ee_finetune_samples=cfg.ee_samples,
        spiral_before=before,
        spiral_after=after,
        scored_damaged_frames=int(len(scored)),
        stream_overlap=stream_overlap,
    )
