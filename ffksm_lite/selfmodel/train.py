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
* for an end-effector model, optionally (``ee_position_weight``), its read position against the
  known one at a few training poses per step (:mod:`ffksm_lite.selfmodel.ee_position`);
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

Many processes: started by ``torchrun``, the same ``train`` shares each batch among them
(:mod:`ffksm_lite.selfmodel.distributed`). The batch of rays is :mod:`ffksm_lite.selfmodel.sampling`'s.

The loop reads top to bottom in :class:`_Training`: :meth:`~_Training.start` (a fresh model, the
``init_from`` one, or the run's own checkpoint), then for each step :meth:`~_Training.step`,
:meth:`~_Training.restart_if_black`, :meth:`~_Training.evaluate` and :meth:`~_Training.save`, all
over one :class:`_State`.

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from ffksm_lite.collection.dataset import Dataset
from ffksm_lite.files import atomic_write_json, read_json
from ffksm_lite.runlock import run_lock
from ffksm_lite.selfmodel.checkpoint import CheckpointError, read_checkpoint, save_training_state, self_model_from_state
from ffksm_lite.selfmodel.distributed import BatchRenderer, Dist, agree, join_process_group
from ffksm_lite.selfmodel.ee_position import ee_position_loss_mm2, ee_positions_virtual
from ffksm_lite.selfmodel.evaluate import evaluate_mse
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.precision import use_bf16
from ffksm_lite.selfmodel.sampling import RaySampler
from ffksm_lite.selfmodel.train_config import TrainConfig, config_differences
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry, require_same_setup, setup_of_dataset

__all__ = ["TrainingInterrupted", "TrainingDiverged", "train"]

log = logging.getLogger(__name__)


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


def _lr_at(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    p = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * min(1.0, p)))


def _targets(ds: Dataset, target: str) -> np.ndarray:
    masks = ds.body_mask if target == "body" else ds.ee_mask
    if masks is None:
        raise ValueError(f"{ds.path}: not segmented; run `python -m ffksm_lite segment {ds.path}` first")
    return masks


def _training_frames(ds: Dataset, cfg: TrainConfig, train_images: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The masks a run learns, its training frames and its validation frames; refuses data that
    cannot train (not segmented, no robot pixel in any training mask, too few frames)."""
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
    val_idx = val_idx[: cfg.eval_images] if len(val_idx) else train_idx[: cfg.eval_images]
    return masks, train_idx, val_idx


@dataclass
class _State:
    """What a training run changes as it goes: the model and its optimiser, the step, the random
    generators, the learning curve, the restarts, and the clocks."""

    sm: SelfModel
    renderer: nn.Module
    opt: torch.optim.Optimizer
    rng: np.random.Generator
    gen: torch.Generator
    step: int = 0
    restarts: int = 0
    history: list = field(default_factory=list)
    restart_log: list = field(default_factory=list)
    t_start: float = 0.0  # perf_counter() at the run's start, resumed runs included
    eval_s: float = 0.0  # of the time since, spent on the learning curve
    saved_step: int | None = None
    last_save: float = 0.0
    loss_ema: float | None = None


class _Training:
    """One training run: what it learns from and how (fixed), each stage a method over a :class:`_State`."""

    def __init__(self, ds: Dataset, run_dir: Path, cfg: TrainConfig, dist: Dist, device, model_config, init_from, allow_mismatch):
        self.ds, self.run_dir, self.cfg, self.dist, self.device = ds, run_dir, cfg, dist, device
        self.bf16 = use_bf16(cfg.bf16, device)
        self.model_config = (model_config or ModelConfig()).for_robot(ds.robot)
        self.init_from, self.allow_mismatch = init_from, allow_mismatch
        self.init_path = Path(init_from) / "checkpoint.pt" if init_from is not None and Path(init_from).is_dir() else init_from
        self._init_state: dict | None = None
        self.ee_true: torch.Tensor | None = None  # the supervised end-effector positions in X' (ee_position_weight)
        self.geometry = ViewGeometry.from_dataset(ds)
        self.ckpt = run_dir / "checkpoint.pt"

    # --- before the first step ------------------------------------------------------------
    def claim_folder(self, train_images: int | None) -> None:
        """Refuse a folder that holds a run with other settings; check the data; record the settings."""
        meta = {
            "dataset": str(self.ds.path),
            "dataset_sha256": self.ds.manifest["files"]["arrays.npz"],
            "train_config": self.cfg.to_dict(),
            "model_config": self.model_config.to_dict(),
            "init_from": str(self.init_from) if self.init_from else None,
        }
        if train_images is not None:
            meta["train_images"] = int(train_images)
        if (self.run_dir / "config.json").exists():
            diffs = config_differences(read_json(self.run_dir / "config.json"), meta)
            if diffs:
                raise ValueError(
                    f"{self.run_dir} holds a training run with another configuration or dataset ({'; '.join(diffs[:4])}"
                    f"{'; ...' if len(diffs) > 4 else ''}); run it with its own settings, or use another folder"
                )
        self.masks, self.train_idx, self.val_idx = _training_frames(self.ds, self.cfg, train_images)
        if self.dist.main:  # written once the data is known to be usable: a rerun after mending it is no "other dataset"
            atomic_write_json(self.run_dir / "config.json", {**meta, "processes": self.dist.world})

    def init_state(self) -> dict:
        """The init_from checkpoint, read once, when first needed (a resumed run needs it only to restart)."""
        if self._init_state is None:
            self._init_state = read_checkpoint(self.init_path, self.device, required=("model", "model_config", "geometry"))
        return self._init_state

    def fresh(self, seed: int, resumed: dict | None = None) -> tuple[SelfModel, nn.Module, torch.optim.Optimizer]:
        """A model to train in the dataset's own geometry: the run's own architecture when resuming
        (``resumed``: its checkpoint), else the ``init_from`` model, else a new one."""
        torch.manual_seed(seed)
        if resumed is not None:
            model = FFKSM(ModelConfig.from_dict(resumed["model_config"]))
        elif self.init_from is not None:  # a fresh copy of the init_from model (also after a restart)
            model = self_model_from_state(self.init_state(), self.init_path, self.device).model
        else:
            model = FFKSM(self.model_config)
        sm = SelfModel(model, self.geometry, self.cfg.renderer, self.device)
        sm.trained_on = setup_of_dataset(self.ds)
        renderer = BatchRenderer(sm)
        if self.dist.world > 1:
            ids = [self.device.index] if self.device.type == "cuda" else None
            renderer = nn.parallel.DistributedDataParallel(renderer, device_ids=ids)
        return sm, renderer, torch.optim.Adam(sm.model.parameters(), lr=self.cfg.lr)

    def check_init_from(self) -> None:
        """The ``init_from`` model must come from this dataset's setup; another renderer is warned about."""
        init_sm = self_model_from_state(self.init_state(), self.init_path, self.device)
        require_same_setup(init_sm, self.ds, f"--init-from {self.init_from}", allow=self.allow_mismatch)
        if init_sm.renderer != self.cfg.renderer:
            log.warning(
                "--init-from %s was trained with the %s renderer and is fine-tuned with %s: its pixels and occupancy "
                "change meaning (an occupancy threshold chosen for it may no longer fit); pass --renderer %s to keep it",
                self.init_from,
                init_sm.renderer,
                self.cfg.renderer,
                init_sm.renderer,
            )

    def start(self) -> _State:
        """The state of step 0, or of the run's own last checkpoint (a resumed run needs nothing else)."""
        cfg = self.cfg
        rng, gen = np.random.default_rng(cfg.seed), torch.Generator().manual_seed(cfg.seed)
        if not self.ckpt.exists():
            if self.init_from is not None:
                self.check_init_from()
            st = _State(*self.fresh(cfg.seed), rng, gen, t_start=time.perf_counter())
            st.last_save = time.perf_counter()
            return st
        saved = read_checkpoint(
            self.ckpt, self.device, required=("model", "model_config", "optimizer", "step", "restarts", "history", "rng")
        )
        st = _State(*self.fresh(cfg.seed + saved["restarts"], saved), rng, gen, restarts=saved["restarts"])
        try:
            st.sm.model.load_state_dict(saved["model"])
            st.opt.load_state_dict(saved["optimizer"])
            rng.bit_generator.state = saved["rng"]["numpy"]
            gen.set_state(saved["rng"]["torch"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(
                self.ckpt,
                f"does not fit this run ({type(exc).__name__}: {str(exc).splitlines()[0]}); move it away to start afresh",
            ) from exc
        st.step, st.history, st.restart_log = saved["step"], saved["history"], list(saved.get("restart_log", []))
        history = st.history
        elapsed_s = saved.get("elapsed_s", history[-1]["wall_s"] if history else 0.0)
        st.eval_s = saved.get("eval_s", history[-1].get("eval_s", 0.0) if history else 0.0)
        st.t_start, st.saved_step, st.last_save = time.perf_counter() - elapsed_s, st.step, time.perf_counter()
        log.info("%s: resuming at step %d", self.run_dir, st.step)
        return st

    # --- one step and what follows it -----------------------------------------------------
    def step(self, st: _State, sampler: RaySampler, angles_all: torch.Tensor, targets_flat: torch.Tensor) -> float:
        """One optimiser step on a batch of rays; the loss. A NaN or infinite loss or gradient is
        never applied: :class:`TrainingDiverged`, the last checkpoint kept."""
        cfg, dist, device = self.cfg, self.dist, self.device
        for g in st.opt.param_groups:
            g["lr"] = _lr_at(cfg, st.step)
        local = st.rng.integers(0, len(self.train_idx), cfg.images_per_batch)
        crop = st.step < cfg.crop_steps
        pix = sampler.draw(local, cfg.rays_per_image, cfg.silhouette_fraction, crop, st.rng, cfg.edge_fraction)
        jitter = torch.rand((cfg.images_per_batch, cfg.rays_per_image, cfg.samples_per_ray), generator=st.gen)
        if cfg.sample_positions == "midpoints":
            jitter.fill_(0.5)  # drawn all the same, so that both choices keep the generator's sequence
        mine = dist.share(cfg.images_per_batch)  # every process drew the same batch; each renders its share
        images, pix, jitter = self.train_idx[local][mine], pix[mine], jitter[mine]
        target = targets_flat[images[:, None], pix].float().to(device)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            pred = st.renderer(
                angles_all[images].to(device), torch.as_tensor(pix, device=device), cfg.samples_per_ray, jitter.to(device)
            )
        loss = torch.mean((pred.float() - target) ** 2)
        if cfg.ee_position_weight > 0:  # every process supervises the same poses: the mean over processes is the loss
            k = st.rng.integers(0, len(self.train_idx), cfg.ee_position_poses)
            a23 = angles_all[self.train_idx[k], 2:4].to(device)
            loss = loss + cfg.ee_position_weight * ee_position_loss_mm2(st.sm.model, self.ee_true[k].to(device), a23)
        st.opt.zero_grad(set_to_none=True)
        loss.backward()
        # before the step: a NaN loss or gradient must not reach the weights (nor a checkpoint)
        grad_norm = torch.nn.utils.clip_grad_norm_(st.sm.model.parameters(), float("inf"))
        if agree(not (bool(torch.isfinite(loss)) and bool(torch.isfinite(grad_norm))), dist, device):
            what = f"the loss is {loss.item()}" if not torch.isfinite(loss) else "the gradients are not finite"
            raise TrainingDiverged(self.run_dir, st.step + 1, what, st.saved_step)
        st.opt.step()
        st.step += 1
        st.loss_ema = loss.item() if st.loss_ema is None else 0.98 * st.loss_ema + 0.02 * loss.item()
        return loss.item()

    def restart_if_black(self, st: _State, check_step: int) -> bool:
        """The paper's second trick: at ``check_step``, a model whose brightest validation pixel is
        below the black threshold starts again from a new seed (at most ``max_restarts`` times)."""
        cfg = self.cfg
        if not check_step or st.step != check_step or st.restarts >= cfg.max_restarts:
            return False
        with torch.no_grad():
            peak = float(st.sm.render_images(self.ds.angles_deg[self.val_idx[:4]], cfg.samples_per_ray).max())
        if peak >= cfg.black_threshold:
            return False
        st.restarts += 1
        log.warning("only black predicted at step %d (peak %.3f): restart %d", st.step, peak, st.restarts)
        st.restart_log.append(
            {"restart": st.restarts, "at_step": st.step, "peak_pixel": peak, "wall_s": time.perf_counter() - st.t_start}
        )
        st.sm, st.renderer, st.opt = self.fresh(cfg.seed + st.restarts)
        st.step = 0
        return True

    def evaluate(self, st: _State) -> None:
        """A point of the learning curve: the validation MSE, in the training's precision."""
        cfg = self.cfg
        t_eval = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            mse = float(evaluate_mse(st.sm, self.ds.angles_deg[self.val_idx], self.masks[self.val_idx], cfg.eval_samples).mean())
        st.eval_s += time.perf_counter() - t_eval
        wall_s = time.perf_counter() - st.t_start
        st.history.append(
            {
                "step": st.step,
                "wall_s": wall_s,
                "train_s": wall_s - st.eval_s,
                "eval_s": st.eval_s,
                "train_loss": st.loss_ema,
                "val_mse": mse,
            }
        )
        log.info("step %d: val MSE %.5f", st.step, mse)

    def save(self, st: _State) -> None:
        """The checkpoint of this step, and the metrics beside it."""
        st.saved_step, st.last_save = st.step, time.perf_counter()
        save_training_state(
            self.run_dir,
            st.sm,
            st.opt,
            st.step,
            st.restarts,
            st.history,
            self.cfg.to_dict(),
            {"numpy": st.rng.bit_generator.state, "torch": st.gen.get_state()},
            {
                "n_parameters": st.sm.model.n_parameters(),
                "size_bytes": st.sm.model.size_bytes(),
                "bf16": self.bf16,
                "device": str(self.device),
                "elapsed_s": time.perf_counter() - st.t_start,
                "eval_s": st.eval_s,
                "restart_log": st.restart_log,
            },
        )

    # --- the run --------------------------------------------------------------------------
    def run(self, progress: bool, callback) -> SelfModel:
        cfg, dist = self.cfg, self.dist
        st = self.start()
        sampler = RaySampler(
            self.masks[self.train_idx],
            st.sm.grid.hits.cpu().numpy(),
            *st.sm.image_shape,
            cfg.crop_fraction,
            cfg.edge_px if cfg.edge_fraction else 0,
        )
        angles_all = torch.as_tensor(np.radians(self.ds.angles_deg), dtype=torch.float32)
        if cfg.ee_position_weight > 0:
            self.ee_true = ee_positions_virtual(self.ds, self.train_idx, st.sm.J, st.sm.yaw_axis, st.sm.pitch_axis)
        targets_flat = torch.as_tensor(self.masks.reshape(len(self.masks), -1))
        # a short run (fewer steps than the paper's check) checks for all-black halfway instead
        check_step = min(cfg.restart_check_step, cfg.steps // 2) if cfg.restart_check_step else 0
        bar = tqdm(total=cfg.steps, initial=st.step, desc=f"train {cfg.target}", unit="step", disable=not progress)
        with _stop_requests() as stop, bar:
            while st.step < cfg.steps:
                loss = self.step(st, sampler, angles_all, targets_flat)
                bar.update(1)
                bar.set_postfix(loss=f"{st.loss_ema:.4f}", lr=f"{_lr_at(cfg, st.step):.1e}")
                if callback is not None and dist.main:
                    callback(st.step, loss)
                if self.restart_if_black(st, check_step):
                    bar.reset(total=cfg.steps)
                    continue
                if dist.main and (st.step % cfg.eval_every == 0 or st.step == cfg.steps):
                    self.evaluate(st)
                stopping = agree(stop["signal"] is not None, dist, self.device)
                due = (
                    st.step % cfg.checkpoint_every == 0
                    or st.step == cfg.steps
                    or time.perf_counter() - st.last_save >= cfg.checkpoint_every_s
                )
                if dist.main and (due or stopping):
                    self.save(st)
                if stopping:
                    raise TrainingInterrupted(self.run_dir, st.step, cfg.steps, stop["signal"] or "another process's signal")
        return st.sm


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
    image size and robot, except for what ``allow_mismatch`` names ("camera", "robot":
    recovery after damage fine-tunes on a changed robot), which is only warned about.
    ``callback(step, loss)`` runs after every step (a notebook can plot with it; an exception from
    it stops training, the last checkpoint kept). SIGINT / SIGTERM stop training after the step in
    flight, save a checkpoint of that step and raise :class:`TrainingInterrupted`.
    ``train_images``: use only the first N images of the train split (e.g. few post-damage samples).
    """
    cfg = config or TrainConfig()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    dist, device = join_process_group(cfg.device)
    run = _Training(ds, run_dir, cfg, dist, device, model_config, init_from, allow_mismatch)
    if not dist.main:
        run.claim_folder(train_images)
        return run.run(False, callback)
    with run_lock(run_dir, "train"):
        run.claim_folder(train_images)
        return run.run(progress, callback)
