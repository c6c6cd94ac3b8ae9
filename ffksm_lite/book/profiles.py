"""Scale profiles: one knob (``profile``) sizes every notebook and command.

* ``ci``: what the test suite runs on 2 CPU cores; small, but every assertion checks something real.
* ``book``: a reader's laptop; results a reader believes, minutes per notebook.
* ``paper``: the paper's own sizes (12,000 samples at 100x100, ...), for a long CPU run or a GPU.

Each notebook's ``parameters`` cell holds ``profile = "book"``; the tests inject ``"ci"``.

Infrastructure of the book, not the paper: no chapter explains it; the README does. Every chapter reads its scale from it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

__all__ = ["Profile", "PROFILES", "get_profile"]


@dataclass(frozen=True)
class Profile:
    name: str
    collect_samples: int  # babbling samples per robot (train + val + test)
    image_size: int  # frames are image_size x image_size
    iou_frames: int  # frames scored against the exact masks in 02_segmentation
    train_steps: int  # optimiser steps of the self-model trained in 03_self_model
    eval_images: int  # test images scored in 03_self_model
    val_images: int  # validation images scored at each of a training's evaluations (its learning curve) in 03, 08, 09, 10
    ablation_steps: int  # steps of each run without the paper's tricks (03_self_model)
    ablation_seeds: int  # seeds per variant of that comparison
    compare_steps: int  # steps of each renderer's training in 04_rendering_comparison
    compare_images: int  # test images scored there
    fresh_poses: int  # fresh off-grid test poses collected and scored in 2D in 05_morphology_and_evaluation
    poses_3d: int  # poses scored in 3D (voxel IoU, Chamfer) there
    ee_poses: int  # poses scored for the end-effector error there
    spiral_points: int  # points of the spiral solved and executed in 06_ik_spiral
    plan_problems: int  # random start/goal problems planned and verified in 07_rrt_planning
    plan_check_configs: int  # random configurations whose self-model collision test is scored there
    damage_sizes: tuple[int, ...]  # post-damage samples fine-tuned on in 08_damage_recovery
    damage_steps: int  # fine-tuning steps for each size
    damage_samples: int  # babbling samples of the damaged arm (train/val/test)
    damage_stream: int  # frames before and after the damage in the detection stream
    rig_samples: int  # samples babbled on the (emulated) rig in 09_real_robot
    rig_video_commands: int  # babbling commands filmed for the video-ingestion path there
    rig_train_steps: int  # steps of the self-model trained on the rig's dataset there
    byo_samples: int  # babbling samples of your own arm (the desk arm) in 10_your_own_arm
    byo_train_steps: int  # steps of its whole-body self-model there
    byo_ee_steps: int  # steps of its end-effector model, fine-tuned from the whole-body one
    byo_spiral_points: int  # spiral points solved and executed there

    def to_dict(self) -> dict:
        return asdict(self)

    def values_sha256(self) -> str:
        """SHA-256 of this profile's values: what a chapter run at this profile depends on of this
        module (``ffksm_lite.book.fingerprint``), so that editing another profile re-runs nothing."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


PROFILES = {
    "ci": Profile(
        "ci",
        collect_samples=400,
        image_size=100,
        iou_frames=150,
        train_steps=200,
        eval_images=24,
        val_images=4,
        ablation_steps=60,
        ablation_seeds=1,
        compare_steps=120,
        compare_images=8,
        fresh_poses=60,
        poses_3d=8,
        ee_poses=60,
        spiral_points=100,
        plan_problems=4,
        plan_check_configs=200,
        damage_sizes=(10, 50),
        damage_steps=80,
        damage_samples=200,
        damage_stream=20,
        rig_samples=150,
        rig_video_commands=30,
        rig_train_steps=400,
        byo_samples=300,
        byo_train_steps=250,
        byo_ee_steps=50,
        byo_spiral_points=1,
    ),
    "book": Profile(
        "book",
        collect_samples=3000,
        image_size=100,
        iou_frames=500,
        train_steps=2000,
        eval_images=200,
        val_images=64,
        ablation_steps=300,
        ablation_seeds=2,
        compare_steps=800,
        compare_images=100,
        fresh_poses=300,
        poses_3d=50,
        ee_poses=200,
        spiral_points=1000,
        plan_problems=20,
        plan_check_configs=1000,
        damage_sizes=(10, 100, 1000),
        damage_steps=500,
        damage_samples=1600,
        damage_stream=100,
        rig_samples=600,
        rig_video_commands=120,
        rig_train_steps=1500,
        byo_samples=2000,
        byo_train_steps=1500,
        byo_ee_steps=400,
        byo_spiral_points=50,
    ),
    "paper": Profile(
        "paper",
        collect_samples=12000,
        image_size=100,
        iou_frames=2000,
        train_steps=20000,
        eval_images=2000,
        val_images=64,
        ablation_steps=600,
        ablation_seeds=5,
        compare_steps=20000,
        compare_images=2000,
        fresh_poses=2000,
        poses_3d=200,
        ee_poses=1000,
        spiral_points=1000,
        plan_problems=100,
        plan_check_configs=5000,
        damage_sizes=(10, 100, 1000, 10000),
        damage_steps=5000,
        damage_samples=16000,
        damage_stream=500,
        rig_samples=12000,
        rig_video_commands=1000,
        rig_train_steps=20000,
        byo_samples=12000,
        byo_train_steps=20000,
        byo_ee_steps=4000,
        byo_spiral_points=200,
    ),
}


def get_profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}") from None
