"""How a self-model is trained: :class:`TrainConfig`, every setting of a training run, checked
before any work, and what makes two runs' settings the same run (:func:`config_differences`).

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass

from ffksm_lite.config import option
from ffksm_lite.selfmodel.model import ModelConfig
from ffksm_lite.selfmodel.precision import BF16_POLICIES, check_bf16
from ffksm_lite.selfmodel.render import RENDERERS

__all__ = ["TrainConfig", "config_differences"]


@dataclass(frozen=True)
class TrainConfig:
    """How a self-model is trained (chapter 3): the batch of rays, the schedule, the paper's two
    tricks, evaluation and checkpoints. The defaults are the book's recipe: the paper's 20,000 steps,
    OM clipped at one, a quarter of the rays at the silhouette's edge (``--renderer om
    --edge-fraction 0`` is the paper's)."""

    steps: int = option(20000, "optimiser steps")
    images_per_batch: int = option(32, "images per step")
    rays_per_image: int = option(64, "rays per image per step")
    samples_per_ray: int = option(24, "stratified samples per ray in training (evaluation uses --eval-samples)")
    eval_samples: int = option(64, "samples per ray when validation images are rendered (the paper's M)")
    sample_positions: str = option(
        "stratified",
        "where a training ray's samples lie: stratified (a random point of each stratum) or midpoints (those of evaluation)",
        choices=("stratified", "midpoints"),
    )
    # measured: 0.05 gave 0.32 x NN where 0.15 gave 0.50 x NN (book data, 6000 steps)
    silhouette_fraction: float = option(0.05, "share of each image's rays started on its silhouette")
    # measured (benchmarks/recipe_ablation.py, 3,500 steps, validation poses): 0.25 took the exact-mask
    # MSE from 0.0032 to 0.0027 with clipped OM, from 0.0056 to 0.0052 with OM
    edge_fraction: float = option(0.25, "share of each image's rays started within --edge-px pixels of its silhouette's edge")
    edge_px: int = option(2, "how near the silhouette's edge (either side, in pixels) those rays start")
    lr: float = option(1e-3, "peak learning rate of Adam")
    lr_final: float = option(2e-5, "learning rate at the end of the cosine decay")
    warmup_steps: int = option(200, "linear learning-rate warm-up, in steps")
    crop_steps: int = option(200, "the paper's trick: the first N steps draw rays from the central crop only (0 disables)")
    crop_fraction: float = option(0.5, "side of that central crop as a share of the image (50x50 of 100x100)")
    restart_check_step: int = option(
        500, "the paper's trick: re-initialise a model that predicts only black at this step (0 disables)"
    )
    black_threshold: float = option(0.05, "a model whose brightest validation pixel is below this predicts only black")
    max_restarts: int = option(3, "re-initialisations allowed by that check")
    target: str = option("body", "masks to learn: the whole robot, or the end effector (fine-tuning)", choices=("body", "ee"))
    # the book's change to the paper (ffksm_lite.selfmodel.render.render_om_clip); measured as above: exact-mask
    # MSE 0.0032 clipped against 0.0056 with the paper's OM, voxel IoU 0.70 against 0.57
    renderer: str = option(
        "om_clip",
        "renderer: OM clipped at one (the book's), OM (the paper's), VR or VR+AT",
        choices=tuple(RENDERERS),
    )
    # measured on validation poses off the babbling grid (chapter 5, benchmarks/ee_position_supervision.py)
    ee_position_weight: float = option(
        0.0,
        "weight of the end effector's position loss (mm^2, against forward kinematics) beside the image loss; "
        "0 learns from images alone, as the paper does (ffksm_lite.selfmodel.ee_position)",
    )
    ee_position_poses: int = option(8, "training poses per step whose end-effector position is supervised")
    seed: int = option(0, "seed of the initialisation, the batches and the jitter")
    eval_every: int = option(500, "validation MSE every N steps")
    eval_images: int = option(64, "validation images scored each time")
    checkpoint_every: int = option(500, "save a checkpoint every N steps ...")
    checkpoint_every_s: float = option(
        300.0, "... and at least every this many seconds; Ctrl-C or SIGTERM also saves one, after the step in flight"
    )
    bf16: str = option(
        "auto", "bfloat16 matmuls: auto = on CPUs with AMX or AVX-512 BF16 units, float32 elsewhere", choices=BF16_POLICIES
    )
    device: str = option("auto", "cpu, cuda, cuda:N or auto (CUDA when present)")

    def __post_init__(self):
        if self.target not in ("body", "ee"):
            raise ValueError(f"target must be 'body' or 'ee', got {self.target!r}")
        if self.sample_positions not in ("stratified", "midpoints"):
            raise ValueError(f"sample_positions must be 'stratified' or 'midpoints', got {self.sample_positions!r}")
        if not (0 <= self.silhouette_fraction <= 1 and 0 <= self.edge_fraction <= 1):
            raise ValueError("silhouette_fraction and edge_fraction must be in [0, 1]")
        if self.silhouette_fraction + self.edge_fraction > 1:
            raise ValueError("silhouette_fraction + edge_fraction must be at most 1")
        if self.edge_px < 1:
            raise ValueError(f"edge_px must be >= 1, got {self.edge_px}")
        check_bf16(self.bf16)
        if not (math.isfinite(self.ee_position_weight) and self.ee_position_weight >= 0):
            raise ValueError(f"ee_position_weight must be a finite number >= 0, got {self.ee_position_weight}")
        if self.ee_position_weight > 0 and self.target != "ee":
            raise ValueError("ee_position_weight supervises an end-effector model's position: it needs target='ee'")
        if self.ee_position_poses < 1:
            raise ValueError(f"ee_position_poses must be >= 1, got {self.ee_position_poses}")
        if min(self.steps, self.images_per_batch, self.rays_per_image, self.samples_per_ray, self.eval_samples) < 1:
            raise ValueError("steps, batch sizes and sample counts must be >= 1")
        for name in ("eval_every", "eval_images", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.checkpoint_every_s > 0:
            raise ValueError(f"checkpoint_every_s must be positive, got {self.checkpoint_every_s}")
        if (
            not (self.lr > 0 and self.lr_final >= 0)
            or min(self.crop_steps, self.restart_check_step, self.max_restarts, self.warmup_steps) < 0
        ):
            raise ValueError("lr must be positive; lr_final, warmup_steps, crop_steps, restart_check_step and max_restarts >= 0")
        if not 0 < self.crop_fraction <= 1:
            raise ValueError(f"crop_fraction must be in (0, 1], got {self.crop_fraction}")
        if not re.fullmatch(r"auto|cpu|cuda(:\d+)?", self.device):
            raise ValueError(f"device must be auto, cpu, cuda or cuda:N, got {self.device!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    #: fields that change when checkpoints are written or where the work runs, not what is trained
    NOT_IDENTITY = ("checkpoint_every", "checkpoint_every_s", "device")

    #: what a run trained before a setting existed did, for config files that lack it
    BEFORE_IT_EXISTED = (
        ("edge_fraction", 0.0),
        ("edge_px", 2),
        ("sample_positions", "stratified"),
        ("ee_position_weight", 0.0),
        ("ee_position_poses", 8),
    )


def config_differences(old: dict, new: dict) -> list[str]:
    """The settings of ``new`` (config.json entries) that differ from a run folder's ``old`` ones,
    ignoring :attr:`TrainConfig.NOT_IDENTITY` and where the dataset lies (its checksum is compared);
    a setting the old file lacks counts as what runs did before it existed
    (:attr:`TrainConfig.BEFORE_IT_EXISTED`), else as its default."""
    defaults = {
        "train_config": {**TrainConfig().to_dict(), **dict(TrainConfig.BEFORE_IT_EXISTED)},
        "model_config": ModelConfig().to_dict(),
    }
    diffs = []
    for key in sorted((set(old) | set(new)) - {"processes"}):  # a setting dropped on the rerun counts too
        value = new.get(key)
        if key == "dataset" and old.get("dataset_sha256") == new.get("dataset_sha256"):
            continue  # the same data, moved: datasets are self-contained
        if isinstance(value, dict) and isinstance(old.get(key), dict):
            for k in value:
                if key == "train_config" and k in TrainConfig.NOT_IDENTITY:
                    continue
                have = old[key].get(k, defaults.get(key, {}).get(k))
                if have != value[k]:
                    diffs.append(f"{key}.{k}: {have!r} there, {value[k]!r} asked")
        elif old.get(key) != value:
            diffs.append(f"{key}: {old.get(key)!r} there, {value!r} asked")
    return diffs
