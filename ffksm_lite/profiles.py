"""Scale profiles: one knob (``profile``) sizes every notebook and command.

* ``ci``: what the test suite runs on 2 CPU cores; small, but every assertion checks something real.
* ``book``: a reader's laptop; results a reader believes, minutes per notebook.
* ``paper``: the paper's own sizes (12,000 samples at 100x100, ...), for a long CPU run or a GPU.

Each notebook's ``parameters`` cell holds ``profile = "book"``; the tests inject ``"ci"``.
"""

from __future__ import annotations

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
    ablation_steps: int  # steps of each run without the paper's tricks (03_self_model)
    ablation_seeds: int  # seeds per variant of that comparison
    compare_steps: int  # steps of each renderer's training in 04_rendering_comparison
    compare_images: int  # test images scored there
    fresh_poses: int  # fresh test poses collected and scored in 2D in 05_morphology_and_evaluation
    poses_3d: int  # poses scored in 3D (voxel IoU, Chamfer) there
    ee_poses: int  # poses scored for the end-effector error there
    spiral_points: int  # points of the spiral solved and executed in 06_ik_spiral

    def to_dict(self) -> dict:
        return asdict(self)


PROFILES = {
    "ci": Profile("ci", collect_samples=400, image_size=100, iou_frames=300, train_steps=300, eval_images=24,
                  ablation_steps=120, ablation_seeds=1, compare_steps=200, compare_images=16,
                  fresh_poses=40, poses_3d=4, ee_poses=20, spiral_points=200),
    "book": Profile("book", collect_samples=3000, image_size=100, iou_frames=500, train_steps=4000, eval_images=200,
                    ablation_steps=600, ablation_seeds=3, compare_steps=2000, compare_images=100,
                    fresh_poses=300, poses_3d=50, ee_poses=200, spiral_points=1000),
    "paper": Profile("paper", collect_samples=12000, image_size=100, iou_frames=2000, train_steps=20000, eval_images=2000,
                     ablation_steps=600, ablation_seeds=5, compare_steps=20000, compare_images=2000,
                     fresh_poses=2000, poses_3d=200, ee_poses=1000, spiral_points=1000),
}


def get_profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}") from None
