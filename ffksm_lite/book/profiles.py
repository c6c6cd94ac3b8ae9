"""Scale profiles: one knob (``profile``) sizes every chapter and every command.

* ``ci``: what the test suite runs on 2 CPU cores; small, but every assertion checks something real.
* ``book``: a reader's laptop; results a reader believes, minutes per chapter.
* ``paper``: the paper's own sizes (12,000 samples at 100x100, ...), for a long CPU run or a GPU.

A :class:`Profile` is the set of every chapter's configuration at one scale: the experiments'
own configs (:class:`~ffksm_lite.tasks.spiral.SpiralConfig`,
:class:`~ffksm_lite.tasks.planning.PlanningConfig`, :class:`~ffksm_lite.tasks.damage.DamageConfig`)
and a small scale dataclass for each chapter that has no command of its own. A chapter passes
its section on (``spiral_experiment(P.spiral)``) and ``python -m ffksm_lite ik --profile book``
builds the same config from the same profile, so the two cannot drift; an option given on the
command line replaces that one field.

Each notebook's ``parameters`` cell holds ``profile = "book"``; the tests inject ``"ci"``.

No chapter explains it; every chapter reads its scale from it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

from ffksm_lite.config import option
from ffksm_lite.robot.damage_family import FamilyConfig
from ffksm_lite.tasks.damage import DamageConfig
from ffksm_lite.tasks.diagnosis import DiagnosisConfig
from ffksm_lite.tasks.online_repair import LoopConfig
from ffksm_lite.tasks.planning import PlanningConfig
from ffksm_lite.tasks.refine import RefineConfig
from ffksm_lite.tasks.repair import FitConfig
from ffksm_lite.tasks.rrt import PlannerConfig
from ffksm_lite.tasks.self_repair import RepairConfig
from ffksm_lite.tasks.spiral import SpiralConfig

__all__ = [
    "DataScale",
    "TrainingScale",
    "RendererScale",
    "EvaluationScale",
    "RigScale",
    "OwnArmScale",
    "Profile",
    "PROFILES",
    "get_profile",
]


@dataclass(frozen=True)
class DataScale:
    """Chapters 1 and 2: the shared Arm 2 dataset and how much of it segmentation is scored on."""

    samples: int = option(12000, "babbling samples of the chapters' Arm 2 dataset (train + validation + test)")
    image_size: int = option(100, "frames are image_size x image_size pixels")
    iou_frames: int = option(2000, "frames of each arm scored against the exact masks (chapter 2)")


@dataclass(frozen=True)
class TrainingScale:
    """Chapter 3: the self-model trained on the shared dataset, and the ablation of the paper's tricks."""

    steps: int = option(20000, "optimiser steps of chapter 3's self-model")
    test_images: int = option(2000, "test-split images it is scored on")
    val_images: int = option(64, "validation images of a training's learning curve (chapters 3, 9, 10)")
    ablation_steps: int = option(600, "steps of each run of the tricks' ablation")
    ablation_seeds: int = option(5, "seeds per variant of that ablation")


@dataclass(frozen=True)
class RendererScale:
    """Chapter 4: OM against the NeRF renderers, one training each."""

    steps: int = option(20000, "steps of each renderer's training")
    test_images: int = option(2000, "test-split images each is scored on")


@dataclass(frozen=True)
class EvaluationScale:
    """Chapter 5: the shipped models scored on fresh poses off the babbling grid."""

    fresh_poses: int = option(2000, "fresh off-grid test poses collected and scored in 2D")
    poses_3d: int = option(200, "of those, poses scored in 3D (voxel IoU, Chamfer)")
    ee_poses: int = option(1000, "poses scored for the end-effector error")


#: the correction's fit at ci scale: fewer, cheaper steps (the family's figures are the book's)
_CI_FIT = FitConfig(steps=40)
#: a small damage family, read as given: ci's Arm 2 family and the desk arm's at every profile
_SMALL_DIAGNOSIS = DiagnosisConfig(
    family=FamilyConfig(bends_deg=(30.0,), shortenings_m=()),
    frames=10,
    calibration_frames=30,
    fit_frames=4,
    fit=_CI_FIT,
    select=False,
)


@dataclass(frozen=True)
class RigScale:
    """Chapter 9: the (emulated) rig's collection, its filmed session and its self-model."""

    samples: int = option(12000, "samples babbled on the rig")
    video_commands: int = option(1000, "babbling commands filmed for the video-ingestion path")
    train_steps: int = option(20000, "steps of the self-model trained on the rig's dataset")


@dataclass(frozen=True)
class OwnArmScale:
    """Chapter 10: your own arm (the desk arm) from its description to the spiral."""

    framing_samples: int = option(500, "off-grid samples of the short collection that checks the framing")
    samples: int = option(12000, "babbling samples of its training collection")
    test_poses: int = option(2000, "fresh off-grid test poses")
    train_steps: int = option(20000, "steps of its whole-body self-model")
    ee_steps: int = option(4000, "steps of its end-effector model, fine-tuned from the whole-body one")
    spiral: SpiralConfig = option(
        default_factory=lambda: SpiralConfig(points=200, threshold_poses=40),
        help="the spiral through its end-effector model (ik --checkpoint ... --dataset ...)",
    )
    diagnosis: DiagnosisConfig = option(
        default_factory=lambda: _SMALL_DIAGNOSIS,
        help="its damage family diagnosed with its whole-body model (diagnose --urdf ... --checkpoint ...)",
    )


@dataclass(frozen=True)
class Profile:
    """Every chapter's configuration at one scale."""

    name: str
    data: DataScale
    training: TrainingScale
    renderers: RendererScale
    evaluation: EvaluationScale
    spiral: SpiralConfig
    planning: PlanningConfig
    damage: DamageConfig
    repair: RepairConfig
    diagnosis: DiagnosisConfig
    rig: RigScale
    own_arm: OwnArmScale

    def to_dict(self) -> dict:
        return asdict(self)

    def values_sha256(self) -> str:
        """SHA-256 of this profile's values: what a chapter run at this profile depends on of this
        module (``ffksm_lite.book.fingerprint``), so that editing another profile re-runs nothing."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


PROFILES = {
    "ci": Profile(
        "ci",
        data=DataScale(samples=400, image_size=100, iou_frames=150),
        training=TrainingScale(steps=200, test_images=24, val_images=4, ablation_steps=60, ablation_seeds=1),
        renderers=RendererScale(steps=120, test_images=8),
        evaluation=EvaluationScale(fresh_poses=60, poses_3d=8, ee_poses=60),
        spiral=SpiralConfig(points=100),
        planning=PlanningConfig(problems=4, check_configs=200, planner=PlannerConfig(time_limit_s=30.0)),
        damage=DamageConfig(sizes=(10, 50), steps=80, damaged_samples=200, stream_frames=20, spiral_points=20, eval_images=4),
        repair=RepairConfig(loop=LoopConfig(fit=_CI_FIT, refine=RefineConfig(steps=30)), eval_frames=12),
        diagnosis=_SMALL_DIAGNOSIS,
        rig=RigScale(samples=150, video_commands=30, train_steps=400),
        own_arm=OwnArmScale(
            framing_samples=30,
            samples=300,
            test_poses=60,
            train_steps=250,
            ee_steps=50,
            spiral=SpiralConfig(points=1, threshold_poses=2),
        ),
    ),
    "book": Profile(
        "book",
        data=DataScale(samples=3000, image_size=100, iou_frames=500),
        training=TrainingScale(steps=2000, test_images=200, val_images=64, ablation_steps=300, ablation_seeds=2),
        renderers=RendererScale(steps=800, test_images=100),
        evaluation=EvaluationScale(fresh_poses=300, poses_3d=50, ee_poses=200),
        spiral=SpiralConfig(points=1000),
        planning=PlanningConfig(problems=20, check_configs=1000, planner=PlannerConfig(time_limit_s=30.0)),
        damage=DamageConfig(
            sizes=(10, 100, 1000), steps=500, damaged_samples=1600, stream_frames=100, spiral_points=200, eval_images=32
        ),
        repair=RepairConfig(eval_frames=100),
        diagnosis=DiagnosisConfig(),
        rig=RigScale(samples=600, video_commands=120, train_steps=1500),
        own_arm=OwnArmScale(
            framing_samples=75,
            samples=2000,
            test_poses=300,
            train_steps=1500,
            ee_steps=400,
            spiral=SpiralConfig(points=50, threshold_poses=10),
        ),
    ),
    "paper": Profile(
        "paper",
        data=DataScale(samples=12000, image_size=100, iou_frames=2000),
        training=TrainingScale(steps=20000, test_images=2000, val_images=64, ablation_steps=600, ablation_seeds=5),
        renderers=RendererScale(steps=20000, test_images=2000),
        evaluation=EvaluationScale(fresh_poses=2000, poses_3d=200, ee_poses=1000),
        spiral=SpiralConfig(points=1000),
        planning=PlanningConfig(problems=100, check_configs=5000, planner=PlannerConfig(time_limit_s=30.0)),
        damage=DamageConfig(
            sizes=(10, 100, 1000, 10000), steps=5000, damaged_samples=16000, stream_frames=500, spiral_points=200, eval_images=32
        ),
        repair=RepairConfig(eval_frames=500),
        diagnosis=DiagnosisConfig(),
        rig=RigScale(samples=12000, video_commands=1000, train_steps=20000),
        own_arm=OwnArmScale(
            framing_samples=500,
            samples=12000,
            test_poses=2000,
            train_steps=20000,
            ee_steps=4000,
            spiral=SpiralConfig(points=200, threshold_poses=40),
        ),
    ),
}


def get_profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}") from None
