"""Training an FFKSM from a dataset's silhouettes (paper, Methods "Resolving Initial Training Challenges").

The paper trains on one whole image per step (about 7 s a step on this 2-core CPU). Here a step
is a batch of rays drawn across many images, which gives the optimiser many poses at once:

* ``images_per_batch`` images, ``rays_per_image`` rays each; a share ``silhouette_fraction``
  of each image's rays start on the robot's silhouette, a share ``edge_fraction`` within
  ``edge_px`` pixels of its edge (either side: where a sharp model and a blurred one differ), the
  rest anywhere the robot could be (rays that miss the ball around J are background by
  construction and never cost anything);
* ``samples_per_ray`` stratified samples per ray in training (``sample_positions``: or the
  strata's midpoints), 64 midpoints in evaluation (the renderers' Riemann sums make both mean the
  same pixel);
* the kinematic encoder runs once per image (:meth:`FFKSM.image_bias`);
* Adam with warm-up and cosine decay;
* the renderer: by default the book's OM clipped at one (:func:`~ffksm_lite.selfmodel.render.render_om_clip`);
  the paper's OM and the two NeRF renderers of chapter 4 are one option away.

A loss that turns NaN or infinite stops training (:class:`TrainingDiverged`) with the step, the
last good checkpoint kept; every restart after an all-black start is recorded (``restart_log``
in the metrics).

The paper's two tricks are kept and switchable: the first ``crop_steps`` steps draw rays from the
central crop only (50x50 of 100x100), and a model that predicts only black at ``restart_check_step``
is re-initialised (``max_restarts`` times).

Runs are resumable: ``run_dir`` holds ``checkpoint.pt`` (written atomically every
``checkpoint_every`` steps and every ``checkpoint_every_s`` seconds, whichever comes first, and on
SIGINT or SIGTERM after the step in flight), ``config.json`` and ``metrics.json``; calling
:func:`train` again on the same folder continues where it stopped, so no run loses more than one
interval (an interrupt loses nothing). A rerun with other settings is refused with the settings
that differ (those that do not change the result, like the checkpoint interval, may change). One
run per folder: training holds the folder's lock (:mod:`ffksm_lite.runlock`). Checkpoints hold
tensors and plain data only and load without running code (:mod:`ffksm_lite.selfmodel.checkpoint`); they
record the camera and robot they were trained with, and a dataset from another setup is refused
(:func:`~ffksm_lite.selfmodel.view.require_same_setup`). ``python -m ffksm_lite train`` is the command line.

Many processes: started by ``torchrun`` (``WORLD_SIZE`` > 1 in the environment), the same
``train`` joins the process group (NCCL on GPUs, gloo on CPUs) and wraps the renderer in
:class:`~torch.nn.parallel.DistributedDataParallel`. Every process draws the same global batch
from the same seed and renders its own slice of the images; DDP averages the gradients, so the
run follows the one-process run up to floating-point summation order (``tests/test_distributed.py``:
two gloo processes against one, float32). Rank 0 alone evaluates and writes files.

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from ffksm_lite.collection.dataset import Dataset
from ffksm_lite.config import option
from ffksm_lite.files import atomic_write_json, read_json
from ffksm_lite.runlock import run_lock
from ffksm_lite.selfmodel.checkpoint import CheckpointError, read_checkpoint, save_checkpoint
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.precision import BF16_POLICIES, check_bf16, use_bf16
from ffksm_lite.selfmodel.render import RENDERERS
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry, require_same_setup, setup_of_dataset

__all__ = ["TrainConfig", "TrainingInterrupted", "TrainingDiverged", "train", "load_checkpoint", "evaluate_mse", "choose_device"]

log = logging.getLogger(__name__)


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

    def to_dict(self) -> dict:
        return asdict(self)

    #: fields that change when checkpoints are written or progress is reported, not what is trained
    NOT_IDENTITY = ("checkpoint_every", "checkpoint_every_s")

    #: what a run trained before a setting existed did, for config files that lack it
    BEFORE_IT_EXISTED = (("edge_fraction", 0.0), ("edge_px", 2), ("sample_positions", "stratified"))


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by SIGINT or SIGTERM after its checkpoint was saved; rerun to resume."""

    def __init__(self, run_dir: Path, step: int, steps: int, signal_name: str):
        self.run_dir, self.step, self.signal_name = run_dir, step, signal_name
        super().__init__(
            f"training interrupted by {signal_name} at step {step} of {steps}; the checkpoint of step {step} "
            f"is saved in {run_dir}: run the same command again to resume there"
        )


class TrainingDiverged(RuntimeError):
    """The loss or the gradients became NaN or infinite; that step was not taken, the last checkpoint is kept."""

    def __init__(self, run_dir: Path, step: int, what: str, saved_step: int | None):
        self.run_dir, self.step, self.saved_step = run_dir, step, saved_step
        kept = (
            f"the checkpoint of step {saved_step} in {run_dir} is kept (rerunning resumes there and, with the same "
            "settings, may diverge again)"
            if saved_step is not None
            else "no checkpoint had been written yet"
        )
        super().__init__(
            f"training diverged at step {step}: {what}; {kept}. Train again with a lower --lr, "
            f"or with --init-from {run_dir} in a new folder"
        )


@contextmanager
def _stop_requests():
    """A dict whose "signal" is set by SIGINT or SIGTERM while the block runs (main thread only;
    elsewhere the signals keep their handlers). The training loop checks it after every step."""
    req = {"signal": None}
    if threading.current_thread() is not threading.main_thread():
        yield req
        return

    def handler(signum, frame):
        if req["signal"] is not None:  # a second Ctrl-C while saving: give up at once
            raise KeyboardInterrupt
        req["signal"] = signal.Signals(signum).name

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield req
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _config_differences(old: dict, new: dict) -> list[str]:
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


def choose_device(name: str = "auto") -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


@dataclass(frozen=True)
class _Dist:
    """This process's place in a torchrun job (rank 0 of 1 when run alone)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0

    def share(self, n: int) -> slice:
        """This rank's slice of ``n`` items (``n`` must divide evenly)."""
        if n % self.world:
            raise ValueError(f"images_per_batch={n} does not divide among {self.world} processes")
        k = n // self.world
        return slice(self.rank * k, (self.rank + 1) * k)


def _join_process_group(device_name: str) -> tuple[_Dist, torch.device]:
    import torch.distributed as dist

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return _Dist(), choose_device(device_name)
    d = _Dist(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
    device = choose_device(device_name)
    if device.type == "cuda":
        device = torch.device("cuda", d.local_rank)
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return d, device


class _BatchRenderer(nn.Module):
    """``SelfModel.render_rays`` as a module, so that DistributedDataParallel can wrap it."""

    def __init__(self, sm: SelfModel):
        super().__init__()
        self.model = sm.model
        self._sm = (sm,)  # not a submodule: its parameters are self.model's

    def forward(self, angles_rad, pixel_index, n_samples: int, jitter):
        return self._sm[0].render_rays(angles_rad, pixel_index, n_samples, jitter)


def _lr_at(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    p = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * min(1.0, p)))


class RaySampler:
    """Draws the rays of a training batch (see the module docstring)."""

    def __init__(self, masks: np.ndarray, hits: np.ndarray, height: int, width: int, crop_fraction: float, edge_px: int = 0):
        self.n, self.H, self.W = len(masks), height, width
        flat = masks.reshape(self.n, -1)
        rows, cols = np.divmod(np.arange(height * width), width)
        ch, cw = int(round(height * crop_fraction)), int(round(width * crop_fraction))
        r0, c0 = (height - ch) // 2, (width - cw) // 2
        in_crop = (rows >= r0) & (rows < r0 + ch) & (cols >= c0) & (cols < c0 + cw)
        self.pool = {False: np.flatnonzero(hits), True: np.flatnonzero(hits & in_crop)}
        edges = _edge_band(masks.astype(bool), edge_px).reshape(self.n, -1) if edge_px else None
        self.sil, self.edge = {}, {}
        for crop in (False, True):
            allowed = hits & in_crop if crop else hits
            self.sil[crop] = _per_image_pools(flat, allowed)
            if edges is not None:
                self.edge[crop] = _per_image_pools(edges, allowed)

    def draw(
        self,
        images: np.ndarray,
        n_rays: int,
        silhouette_fraction: float,
        crop: bool,
        rng: np.random.Generator,
        edge_fraction: float = 0.0,
    ) -> np.ndarray:
        """Pixel indices (len(images), n_rays): the first rays from each image's silhouette, the
        next from its edge band, the rest uniform over the rays that meet the ball."""
        pool = self.pool[crop]
        out = pool[rng.integers(0, len(pool), (len(images), n_rays))]
        n_sil = int(round(silhouette_fraction * n_rays))
        n_edge = int(round(edge_fraction * n_rays)) if self.edge else 0
        if n_sil:
            out[:, :n_sil] = _draw_from(self.sil[crop], images, out[:, :n_sil], rng)
        if n_edge:
            out[:, n_sil : n_sil + n_edge] = _draw_from(self.edge[crop], images, out[:, n_sil : n_sil + n_edge], rng)
        return out


def _edge_band(masks: np.ndarray, radius_px: int) -> np.ndarray:
    """Pixels within ``radius_px`` (a square neighbourhood) of a change of mask value: (N, H, W) bool."""
    grown, shrunk = masks.copy(), masks.copy()
    H, W = masks.shape[1:]
    for dy in range(-radius_px, radius_px + 1):
        for dx in range(-radius_px, radius_px + 1):
            ys, yd = slice(max(0, dy), H + min(0, dy)), slice(max(0, -dy), H + min(0, -dy))
            xs, xd = slice(max(0, dx), W + min(0, dx)), slice(max(0, -dx), W + min(0, -dx))
            grown[:, yd, xd] |= masks[:, ys, xs]
            shrunk[:, yd, xd] &= masks[:, ys, xs]
    return grown & ~shrunk


def _per_image_pools(flat: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each image's allowed pixels where ``flat`` (N, H*W) is set, concatenated, with offsets (N + 1,)."""
    idx = [np.flatnonzero(f & allowed) for f in flat]
    return np.concatenate(idx) if idx else np.zeros(0, np.int64), np.cumsum([0] + [len(i) for i in idx])


def _draw_from(
    pools: tuple[np.ndarray, np.ndarray], images: np.ndarray, fallback: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Uniform draws from each image's pool (``fallback`` where an image's pool is empty)."""
    flat, offs = pools
    n = fallback.shape[1]
    counts = offs[images + 1] - offs[images]
    has = counts > 0
    pick = offs[images][:, None] + (rng.random((len(images), n)) * np.maximum(counts, 1)[:, None]).astype(np.int64)
    drawn = flat[np.minimum(pick, len(flat) - 1)] if len(flat) else fallback
    return np.where(has[:, None], drawn, fallback)


def _targets(ds: Dataset, target: str) -> np.ndarray:
    masks = ds.body_mask if target == "body" else ds.ee_mask
    if masks is None:
        raise ValueError(f"{ds.path}: not segmented; run `python -m ffksm_lite segment {ds.path}` first")
    return masks


@torch.no_grad()
def evaluate_mse(sm: SelfModel, angles_deg: np.ndarray, masks: np.ndarray, n_samples: int = 64, batch: int = 8) -> np.ndarray:
    """Per-image mean squared error (N,) of rendered silhouettes against binary masks (N, H, W)."""
    errs = []
    for s in range(0, len(angles_deg), batch):
        pred = sm.render_images(angles_deg[s : s + batch], n_samples).cpu().numpy()
        errs.append(((pred - masks[s : s + batch].astype(np.float32)) ** 2).mean(axis=(1, 2)))
    return np.concatenate(errs) if errs else np.zeros(0)


def _save(
    run_dir: Path, sm: SelfModel, opt, step: int, restarts: int, history: list, cfg: TrainConfig, rng_state, extra: dict
) -> None:
    state = {
        "trained_on": sm.trained_on,
        "model": sm.model.state_dict(),
        "model_config": sm.model.config.to_dict(),
        "optimizer": opt.state_dict(),
        "step": step,
        "restarts": restarts,
        "history": history,
        "train_config": cfg.to_dict(),
        "geometry": sm.geometry.to_dict(),
        "rng": rng_state,
        **extra,
    }
    save_checkpoint(run_dir / "checkpoint.pt", state)
    atomic_write_json(run_dir / "metrics.json", {"step": step, "restarts": restarts, "history": history, **extra})


def load_checkpoint(path: str | Path, device: str = "cpu") -> SelfModel:
    """A :class:`SelfModel` from a checkpoint written by :func:`train` (a file or its run folder),
    or from a shipped ``model.pt`` (:mod:`ffksm_lite.selfmodel.shipped`); no code from the file runs.
    :class:`~ffksm_lite.selfmodel.checkpoint.CheckpointError` names the file and what is wrong with it."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    state = read_checkpoint(path, device, required=("model", "model_config", "geometry"))
    return self_model_from_state(state, path, device)


def self_model_from_state(state: dict, path: Path, device: str | torch.device = "cpu") -> SelfModel:
    """The :class:`SelfModel` a checkpoint's ``state`` describes (``path`` for the messages)."""
    if "renderer" in state:
        renderer = state["renderer"]
    elif isinstance(state.get("train_config"), dict) and "renderer" in state["train_config"]:
        renderer = state["train_config"]["renderer"]
    else:
        raise CheckpointError(path, "names no renderer (neither 'renderer' nor 'train_config.renderer')")
    try:
        model = FFKSM(ModelConfig.from_dict(state["model_config"]))
        model.load_state_dict(state["model"])
        geometry = ViewGeometry.from_dict(state["geometry"])
        sm = SelfModel(model, geometry, renderer, device)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(path, f"its model does not load ({type(exc).__name__}: {str(exc).splitlines()[0]})") from exc
    sm.trained_on = state.get("trained_on") or (
        {"robot": {"name": state["robot"]}} if isinstance(state.get("robot"), str) else None
    )
    return sm


def train(
    ds: Dataset,
    run_dir: str | Path,
    config: TrainConfig | None = None,
    model_config: ModelConfig | None = None,
    init_from: str | Path | None = None,
    progress: bool = True,
    callback=None,
    train_images: int | None = None,
    allow_mismatch: tuple[str, ...] = (),
) -> SelfModel:
    """Train (or resume training) a self-model on ``ds``'s train split; returns it.

    ``init_from``: a checkpoint to start from (fine-tuning, e.g. the end-effector model from the
    whole-body one, or recovery after damage); it must have been trained with ``ds``'s camera,
    image size and robot, except for what ``allow_mismatch`` names ("camera", "image", "robot":
    recovery after damage fine-tunes on a changed robot), which is only warned about.
    ``callback(step, loss)`` runs after every step (a notebook can plot with it; an exception from
    it stops training, the last checkpoint kept). SIGINT / SIGTERM stop training after the step in
    flight, save a checkpoint of that step and raise :class:`TrainingInterrupted`.
    ``train_images``: use only the first N images of the train split (e.g. few post-damage samples).
    """
    cfg = config or TrainConfig()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    dist, device = _join_process_group(cfg.device)
    if not dist.main:
        return _train(ds, run_dir, cfg, dist, device, model_config, init_from, False, callback, train_images, allow_mismatch)
    with run_lock(run_dir, "train"):
        return _train(ds, run_dir, cfg, dist, device, model_config, init_from, progress, callback, train_images, allow_mismatch)


def _train(
    ds: Dataset,
    run_dir: Path,
    cfg: TrainConfig,
    dist: _Dist,
    device: torch.device,
    model_config,
    init_from,
    progress: bool,
    callback,
    train_images,
    allow_mismatch,
) -> SelfModel:
    bf16 = use_bf16(cfg.bf16, device)
    meta = {
        "dataset": str(ds.path),
        "dataset_sha256": ds.manifest["files"]["arrays.npz"],
        "train_config": cfg.to_dict(),
        "model_config": (model_config or ModelConfig()).for_robot(ds.robot).to_dict(),
        "init_from": str(init_from) if init_from else None,
    }
    if train_images is not None:
        meta["train_images"] = int(train_images)
    if (run_dir / "config.json").exists():
        diffs = _config_differences(read_json(run_dir / "config.json"), meta)
        if diffs:
            raise ValueError(
                f"{run_dir} holds a training run with another configuration or dataset ({'; '.join(diffs[:4])}"
                f"{'; ...' if len(diffs) > 4 else ''}); run it with its own settings, or use another folder"
            )
    masks = _targets(ds, cfg.target)
    train_idx, val_idx = ds.indices("train"), ds.indices("val")
    if train_images is not None:
        if not 0 < train_images <= len(train_idx):
            raise ValueError(f"train_images={train_images}: the train split of {ds.path} has {len(train_idx)} images")
        train_idx = train_idx[:train_images]
    if len(train_idx) == 0:
        raise ValueError(f"{ds.path}: empty train split")
    if not masks[train_idx].any():
        what = (
            "end-effector pixel (the blue paint segmentation looks for; is the end effector painted blue?)"
            if cfg.target == "ee"
            else "robot pixel (segmentation found the robot in none of them)"
        )
        raise ValueError(
            f"{ds.path}: not one {what} in its {len(train_idx)} training masks; nothing to learn a {cfg.target} model from"
        )
    if dist.main:  # written once the data is known to be usable: a rerun after mending it is no "other dataset"
        atomic_write_json(run_dir / "config.json", {**meta, "processes": dist.world})
    val_idx = val_idx[: cfg.eval_images] if len(val_idx) else train_idx[: cfg.eval_images]
    geometry = ViewGeometry.from_dataset(ds)

    def fresh(seed: int, resumed: dict | None = None) -> tuple[SelfModel, nn.Module, torch.optim.Optimizer]:
        """A model to train in the dataset's own geometry: the run's own architecture when resuming
        (``resumed``: its checkpoint), else the ``init_from`` model, else a new one."""
        torch.manual_seed(seed)
        if resumed is not None:
            model = FFKSM(ModelConfig.from_dict(resumed["model_config"]))
        elif init_from is not None:  # a fresh copy of the init_from model (also after a restart)
            model = self_model_from_state(init_state(), init_path, device).model
        else:
            model = FFKSM(ModelConfig.from_dict(meta["model_config"]))
        sm = SelfModel(model, geometry, cfg.renderer, device)
        sm.trained_on = setup_of_dataset(ds)
        renderer = _BatchRenderer(sm)
        if dist.world > 1:
            renderer = nn.parallel.DistributedDataParallel(renderer, device_ids=[device.index] if device.type == "cuda" else None)
        return sm, renderer, torch.optim.Adam(sm.model.parameters(), lr=cfg.lr)

    ckpt = run_dir / "checkpoint.pt"
    step, restarts, history, restart_log = 0, 0, [], []
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    elapsed_s, eval_s = 0.0, 0.0
    init_path = Path(init_from) / "checkpoint.pt" if init_from is not None and Path(init_from).is_dir() else init_from
    init_cache: dict = {}

    def init_state() -> dict:
        """The init_from checkpoint, read once, when first needed (a resumed run needs it only to restart)."""
        if "state" not in init_cache:
            init_cache["state"] = read_checkpoint(init_path, device, required=("model", "model_config", "geometry"))
        return init_cache["state"]

    state = None
    if ckpt.exists():  # a resumed run needs nothing but its own checkpoint (not the init_from file)
        state = read_checkpoint(
            ckpt, device, required=("model", "model_config", "optimizer", "step", "restarts", "history", "rng")
        )
    elif init_from is not None:  # its setup must be this dataset's (read once: init_state)
        init_sm = self_model_from_state(init_state(), init_path, device)
        require_same_setup(init_sm, ds, f"--init-from {init_from}", allow=allow_mismatch)
        if init_sm.renderer != cfg.renderer:
            log.warning(
                "--init-from %s was trained with the %s renderer and is fine-tuned with %s: its pixels and occupancy "
                "change meaning (an occupancy threshold chosen for it may no longer fit); pass --renderer %s to keep it",
                init_from,
                init_sm.renderer,
                cfg.renderer,
                init_sm.renderer,
            )
    if state is None:
        sm, renderer, opt = fresh(cfg.seed)
    else:
        restarts = state["restarts"]
        sm, renderer, opt = fresh(cfg.seed + restarts, state)
        try:
            sm.model.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
            rng.bit_generator.state = state["rng"]["numpy"]
            gen.set_state(state["rng"]["torch"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(
                ckpt, f"does not fit this run ({type(exc).__name__}: {str(exc).splitlines()[0]}); move it away to start afresh"
            ) from exc
        step, history, restart_log = state["step"], state["history"], list(state.get("restart_log", []))
        elapsed_s = state.get("elapsed_s", history[-1]["wall_s"] if history else 0.0)
        eval_s = state.get("eval_s", history[-1].get("eval_s", 0.0) if history else 0.0)
        log.info("%s: resuming at step %d", run_dir, step)

    sampler = RaySampler(
        masks[train_idx], sm.grid.hits.cpu().numpy(), *sm.image_shape, cfg.crop_fraction, cfg.edge_px if cfg.edge_fraction else 0
    )
    angles_all = torch.as_tensor(np.radians(ds.angles_deg), dtype=torch.float32)
    targets_flat = torch.as_tensor(masks.reshape(len(masks), -1))
    t_start = time.perf_counter() - elapsed_s
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.target}", unit="step", disable=not progress)
    loss_ema = None
    # a short run (fewer steps than the paper's check) checks for all-black halfway instead
    check_step = min(cfg.restart_check_step, cfg.steps // 2) if cfg.restart_check_step else 0
    last_save = time.perf_counter()
    saved_step = step if state is not None else None

    def save() -> None:
        nonlocal saved_step
        saved_step = step
        _save(
            run_dir,
            sm,
            opt,
            step,
            restarts,
            history,
            cfg,
            {"numpy": rng.bit_generator.state, "torch": gen.get_state()},
            {
                "n_parameters": sm.model.n_parameters(),
                "size_bytes": sm.model.size_bytes(),
                "bf16": bf16,
                "device": str(device),
                "elapsed_s": time.perf_counter() - t_start,
                "eval_s": eval_s,
                "restart_log": restart_log,
            },
        )

    with _stop_requests() as stop, bar:
        while step < cfg.steps:
            for g in opt.param_groups:
                g["lr"] = _lr_at(cfg, step)
            local = rng.integers(0, len(train_idx), cfg.images_per_batch)
            crop = step < cfg.crop_steps
            pix = sampler.draw(local, cfg.rays_per_image, cfg.silhouette_fraction, crop, rng, cfg.edge_fraction)
            jitter = torch.rand((cfg.images_per_batch, cfg.rays_per_image, cfg.samples_per_ray), generator=gen)
            if cfg.sample_positions == "midpoints":
                jitter.fill_(0.5)  # drawn all the same, so that both choices keep the generator's sequence
            mine = dist.share(cfg.images_per_batch)  # every process drew the same batch; each renders its share
            images, pix, jitter = train_idx[local][mine], pix[mine], jitter[mine]
            pix_t = torch.as_tensor(pix, device=device)
            target = targets_flat[images[:, None], pix].float().to(device)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                pred = renderer(angles_all[images].to(device), pix_t, cfg.samples_per_ray, jitter.to(device))
            loss = torch.mean((pred.float() - target) ** 2)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            # before the step: a NaN loss or gradient must not reach the weights (nor a checkpoint)
            grad_norm = torch.nn.utils.clip_grad_norm_(sm.model.parameters(), float("inf"))
            if _agree(not (bool(torch.isfinite(loss)) and bool(torch.isfinite(grad_norm))), dist, device):
                what = f"the loss is {loss.item()}" if not torch.isfinite(loss) else "the gradients are not finite"
                raise TrainingDiverged(run_dir, step + 1, what, saved_step)
            opt.step()
            step += 1
            loss_ema = loss.item() if loss_ema is None else 0.98 * loss_ema + 0.02 * loss.item()
            bar.update(1)
            bar.set_postfix(loss=f"{loss_ema:.4f}", lr=f"{_lr_at(cfg, step):.1e}")
            if callback is not None and dist.main:
                callback(step, loss.item())

            if check_step and step == check_step and restarts < cfg.max_restarts:
                with torch.no_grad():
                    peak = float(sm.render_images(ds.angles_deg[val_idx[:4]], cfg.samples_per_ray).max())
                if peak < cfg.black_threshold:
                    restarts += 1
                    log.warning("only black predicted at step %d (peak %.3f): restart %d", step, peak, restarts)
                    restart_log.append(
                        {"restart": restarts, "at_step": step, "peak_pixel": peak, "wall_s": time.perf_counter() - t_start}
                    )
                    sm, renderer, opt = fresh(cfg.seed + restarts)
                    step = 0
                    bar.reset(total=cfg.steps)
                    continue
            if dist.main and (step % cfg.eval_every == 0 or step == cfg.steps):
                t_eval = time.perf_counter()
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):  # the learning curve in the training's precision
                    mse = float(evaluate_mse(sm, ds.angles_deg[val_idx], masks[val_idx], cfg.eval_samples).mean())
                eval_s += time.perf_counter() - t_eval
                wall_s = time.perf_counter() - t_start
                history.append(
                    {
                        "step": step,
                        "wall_s": wall_s,
                        "train_s": wall_s - eval_s,
                        "eval_s": eval_s,
                        "train_loss": loss_ema,
                        "val_mse": mse,
                    }
                )
                log.info("step %d: val MSE %.5f", step, mse)
            stopping = _agree(stop["signal"] is not None, dist, device)
            due = (
                step % cfg.checkpoint_every == 0 or step == cfg.steps or time.perf_counter() - last_save >= cfg.checkpoint_every_s
            )
            if dist.main and (due or stopping):
                save()
                last_save = time.perf_counter()
            if stopping:
                raise TrainingInterrupted(run_dir, step, cfg.steps, stop["signal"] or "another process's signal")
    return sm


def _agree(flag: bool, dist: _Dist, device: torch.device) -> bool:
    """Whether any process of the job has ``flag`` set (the flag itself when alone), so that every
    process stops after the same step."""
    if dist.world <= 1:
        return flag
    import torch.distributed as tdist

    t = torch.tensor([1.0 if flag else 0.0], device=device)
    tdist.all_reduce(t, op=tdist.ReduceOp.MAX)
    return bool(t.item())
