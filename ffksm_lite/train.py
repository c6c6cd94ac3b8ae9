"""Training an FFKSM from a dataset's silhouettes (paper, Methods "Resolving Initial Training Challenges").

The paper trains on one whole image per step (about 7 s a step on this 2-core CPU). Here a step
is a batch of rays drawn across many images, which gives the optimiser many poses at once:

* ``images_per_batch`` images, ``rays_per_image`` rays each; a share ``silhouette_fraction``
  of each image's rays start on the robot's silhouette, the rest anywhere the robot could be
  (rays that miss the ball around J are background by construction and never cost anything);
* ``samples_per_ray`` stratified samples per ray in training, 64 midpoints in evaluation (the
  renderers' Riemann sums make both mean the same pixel);
* the kinematic encoder runs once per image (:meth:`FFKSM.image_bias`);
* Adam with warm-up and cosine decay.

The paper's two tricks are kept and switchable: the first ``crop_steps`` steps draw rays from the
central crop only (50x50 of 100x100), and a model that predicts only black at ``restart_check_step``
is re-initialised (``max_restarts`` times).

Runs are resumable: ``run_dir`` holds ``checkpoint.pt`` (written atomically every
``checkpoint_every`` steps), ``config.json`` and ``metrics.json``; calling :func:`train` again on
the same folder continues where it stopped. ``python -m ffksm_lite train`` is the command line.

Many processes: started by ``torchrun`` (``WORLD_SIZE`` > 1 in the environment), the same
``train`` joins the process group (NCCL on GPUs, gloo on CPUs) and wraps the renderer in
:class:`~torch.nn.parallel.DistributedDataParallel`. Every process draws the same global batch
from the same seed and renders its own slice of the images; DDP averages the gradients, so the
run follows the one-process run up to floating-point summation order (``tests/test_distributed.py``:
two gloo processes against one, float32). Rank 0 alone evaluates and writes files.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from .dataset import Dataset
from .io import atomic_write_json, atomic_write_with, read_json
from .model import FFKSM, ModelConfig
from .selfmodel import Geometry, SelfModel

__all__ = ["TrainConfig", "train", "load_checkpoint", "evaluate_mse", "choose_device", "cpu_has_amx"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 20000
    images_per_batch: int = 32
    rays_per_image: int = 64
    samples_per_ray: int = 24
    eval_samples: int = 64
    silhouette_fraction: float = 0.05  # measured: 0.05 gave 0.32 x NN where 0.15 gave 0.50 x NN (book data, 6000 steps)
    lr: float = 1e-3
    lr_final: float = 2e-5
    warmup_steps: int = 200
    crop_steps: int = 200  # the paper's trick: central crop first (0 disables)
    crop_fraction: float = 0.5  # 50x50 of 100x100
    restart_check_step: int = 500  # the paper's trick: restart a model that predicts only black (0 disables)
    black_threshold: float = 0.05
    max_restarts: int = 3
    target: str = "body"  # "body" (whole robot) or "ee" (end-effector masks, for fine-tuning)
    renderer: str = "om"
    seed: int = 0
    eval_every: int = 500
    eval_images: int = 64
    checkpoint_every: int = 500
    bf16: str = "auto"  # "auto": bfloat16 matmuls on CPUs with AMX, float32 elsewhere; "on"; "off"
    device: str = "auto"

    def __post_init__(self):
        if self.target not in ("body", "ee"):
            raise ValueError(f"target must be 'body' or 'ee', got {self.target!r}")
        if not 0 <= self.silhouette_fraction <= 1:
            raise ValueError("silhouette_fraction must be in [0, 1]")
        if self.bf16 not in ("auto", "on", "off"):
            raise ValueError("bf16 must be 'auto', 'on' or 'off'")
        if min(self.steps, self.images_per_batch, self.rays_per_image, self.samples_per_ray, self.eval_samples) < 1:
            raise ValueError("steps, batch sizes and sample counts must be >= 1")

    def to_dict(self) -> dict:
        return asdict(self)


def cpu_has_amx() -> bool:
    try:
        return "amx_bf16" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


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

    def __init__(self, masks: np.ndarray, hits: np.ndarray, height: int, width: int, crop_fraction: float):
        self.n, self.H, self.W = len(masks), height, width
        flat = masks.reshape(self.n, -1)
        rows, cols = np.divmod(np.arange(height * width), width)
        ch, cw = int(round(height * crop_fraction)), int(round(width * crop_fraction))
        r0, c0 = (height - ch) // 2, (width - cw) // 2
        in_crop = (rows >= r0) & (rows < r0 + ch) & (cols >= c0) & (cols < c0 + cw)
        self.pool = {False: np.flatnonzero(hits), True: np.flatnonzero(hits & in_crop)}
        self.sil = {}
        for crop in (False, True):
            allowed = hits & in_crop if crop else hits
            idx = [np.flatnonzero(f & allowed) for f in flat]
            self.sil[crop] = (np.concatenate(idx), np.cumsum([0] + [len(i) for i in idx]))

    def draw(self, images: np.ndarray, n_rays: int, silhouette_fraction: float, crop: bool, rng: np.random.Generator) -> np.ndarray:
        """Pixel indices (len(images), n_rays)."""
        pool = self.pool[crop]
        out = pool[rng.integers(0, len(pool), (len(images), n_rays))]
        n_sil = int(round(silhouette_fraction * n_rays))
        if n_sil:
            flat, offs = self.sil[crop]
            counts = offs[images + 1] - offs[images]
            has = counts > 0
            pick = offs[images][:, None] + (rng.random((len(images), n_sil)) * np.maximum(counts, 1)[:, None]).astype(np.int64)
            sil = flat[np.minimum(pick, len(flat) - 1)] if len(flat) else out[:, :n_sil]
            out[has, :n_sil] = sil[has]
        return out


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


def _save(run_dir: Path, sm: SelfModel, opt, step: int, restarts: int, history: list, cfg: TrainConfig, rng_state, extra: dict) -> None:
    state = {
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
    atomic_write_with(run_dir / "checkpoint.pt", lambda f: torch.save(state, f))
    atomic_write_json(run_dir / "metrics.json", {"step": step, "restarts": restarts, "history": history, **extra})


def load_checkpoint(path: str | Path, device: str = "cpu") -> SelfModel:
    """A :class:`SelfModel` from a checkpoint written by :func:`train` (a file or its run folder),
    or from a shipped ``model.pt`` (:mod:`ffksm_lite.shipped`)."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    try:
        state = torch.load(path, map_location=device, weights_only=False)
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise ValueError(f"{path}: not a readable checkpoint ({exc})") from exc
    model = FFKSM(ModelConfig.from_dict(state["model_config"]))
    model.load_state_dict(state["model"])
    renderer = state["renderer"] if "renderer" in state else state["train_config"]["renderer"]
    return SelfModel(model, Geometry.from_dict(state["geometry"]), renderer, device)


def train(ds: Dataset, run_dir: str | Path, config: TrainConfig | None = None, model_config: ModelConfig | None = None,
          init_from: str | Path | None = None, progress: bool = True, callback=None, train_images: int | None = None) -> SelfModel:
    """Train (or resume training) a self-model on ``ds``'s train split; returns it.

    ``init_from``: a checkpoint to start from (fine-tuning, e.g. the end-effector model from the
    whole-body one, or recovery after damage). ``callback(step, loss)`` runs after every step
    (a notebook can plot with it; an exception from it stops training, the last checkpoint kept).
    ``train_images``: use only the first N images of the train split (e.g. few post-damage samples).
    """
    cfg = config or TrainConfig()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    dist, device = _join_process_group(cfg.device)
    progress = progress and dist.main
    use_bf16 = device.type == "cpu" and (cfg.bf16 == "on" or (cfg.bf16 == "auto" and cpu_has_amx()))
    meta = {"dataset": str(ds.path), "dataset_sha256": ds.manifest["files"]["arrays.npz"], "train_config": cfg.to_dict(),
            "model_config": (model_config or ModelConfig()).to_dict(), "init_from": str(init_from) if init_from else None}
    if train_images is not None:
        meta["train_images"] = int(train_images)
    if (run_dir / "config.json").exists():
        old = read_json(run_dir / "config.json")
        if {k: old.get(k) for k in meta} != meta:
            raise ValueError(f"{run_dir} holds a training run with another configuration or dataset; use another folder")
    if dist.main:
        atomic_write_json(run_dir / "config.json", {**meta, "processes": dist.world})

    masks = _targets(ds, cfg.target)
    train_idx, val_idx = ds.indices("train"), ds.indices("val")
    if train_images is not None:
        if not 0 < train_images <= len(train_idx):
            raise ValueError(f"train_images={train_images}: the train split of {ds.path} has {len(train_idx)} images")
        train_idx = train_idx[:train_images]
    if len(train_idx) == 0:
        raise ValueError(f"{ds.path}: empty train split")
    val_idx = val_idx[: cfg.eval_images] if len(val_idx) else train_idx[: cfg.eval_images]
    geometry = Geometry.from_dataset(ds)

    def fresh(seed: int) -> tuple[SelfModel, nn.Module, torch.optim.Optimizer]:
        torch.manual_seed(seed)
        if init_from is not None:
            sm = load_checkpoint(init_from, device=str(device))
            sm.renderer = cfg.renderer
        else:
            sm = SelfModel(FFKSM(model_config), geometry, cfg.renderer, device)
        renderer = _BatchRenderer(sm)
        if dist.world > 1:
            renderer = nn.parallel.DistributedDataParallel(renderer, device_ids=[device.index] if device.type == "cuda" else None)
        return sm, renderer, torch.optim.Adam(sm.model.parameters(), lr=cfg.lr)

    ckpt = run_dir / "checkpoint.pt"
    step, restarts, history = 0, 0, []
    sm, renderer, opt = fresh(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    if ckpt.exists():
        state = torch.load(ckpt, map_location=device, weights_only=False)
        restarts = state["restarts"]
        sm, renderer, opt = fresh(cfg.seed + restarts)
        sm.model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step, history = state["step"], state["history"]
        rng.bit_generator.state = state["rng"]["numpy"]
        gen.set_state(state["rng"]["torch"])
        log.info("%s: resuming at step %d", run_dir, step)

    sampler = RaySampler(masks[train_idx], sm.grid.hits.cpu().numpy(), *sm.image_shape, cfg.crop_fraction)
    angles_all = torch.as_tensor(np.radians(ds.angles_deg), dtype=torch.float32)
    targets_flat = torch.as_tensor(masks.reshape(len(masks), -1))
    t_start = time.perf_counter() - (history[-1]["wall_s"] if history else 0.0)
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.target}", unit="step", disable=not progress)
    loss_ema = None
    # a short run (fewer steps than the paper's check) checks for all-black halfway instead
    check_step = min(cfg.restart_check_step, cfg.steps // 2) if cfg.restart_check_step else 0
    eval_s = history[-1].get("eval_s", 0.0) if history else 0.0
    try:
        while step < cfg.steps:
            for g in opt.param_groups:
                g["lr"] = _lr_at(cfg, step)
            local = rng.integers(0, len(train_idx), cfg.images_per_batch)
            crop = step < cfg.crop_steps
            pix = sampler.draw(local, cfg.rays_per_image, cfg.silhouette_fraction, crop, rng)
            jitter = torch.rand((cfg.images_per_batch, cfg.rays_per_image, cfg.samples_per_ray), generator=gen)
            mine = dist.share(cfg.images_per_batch)  # every process drew the same batch; each renders its share
            images, pix, jitter = train_idx[local][mine], pix[mine], jitter[mine]
            pix_t = torch.as_tensor(pix, device=device)
            target = targets_flat[images[:, None], pix].float().to(device)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
                pred = renderer(angles_all[images].to(device), pix_t, cfg.samples_per_ray, jitter.to(device))
            loss = torch.mean((pred.float() - target) ** 2)
            opt.zero_grad(set_to_none=True)
            loss.backward()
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
                    sm, renderer, opt = fresh(cfg.seed + restarts)
                    step = 0
                    bar.reset(total=cfg.steps)
                    continue
            if dist.main and (step % cfg.eval_every == 0 or step == cfg.steps):
                t_eval = time.perf_counter()
                mse = float(evaluate_mse(sm, ds.angles_deg[val_idx], masks[val_idx], cfg.eval_samples).mean())
                eval_s += time.perf_counter() - t_eval
                wall_s = time.perf_counter() - t_start
                history.append({"step": step, "wall_s": wall_s, "train_s": wall_s - eval_s, "eval_s": eval_s,
                                "train_loss": loss_ema, "val_mse": mse})
                log.info("step %d: val MSE %.5f", step, mse)
            if dist.main and (step % cfg.checkpoint_every == 0 or step == cfg.steps):
                _save(run_dir, sm, opt, step, restarts, history, cfg,
                      {"numpy": rng.bit_generator.state, "torch": gen.get_state()},
                      {"n_parameters": sm.model.n_parameters(), "size_bytes": sm.model.size_bytes(), "bf16": use_bf16, "device": str(device)})
    finally:
        bar.close()
    return sm
