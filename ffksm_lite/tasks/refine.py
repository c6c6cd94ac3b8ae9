"""After the correction, a short fine-tuning of the network through it: the repair's second step.

The correction (:mod:`ffksm_lite.tasks.repair`) moves the body beyond a cut rigidly, and what a
rigid motion cannot say stays wrong: the true break is not a plane, the network's body near the
cut straddles it, and the shipped model's own errors remain. A few steps of Adam on the same K
frames, through the fitted correction (its parameters held), let the network take up that
residue while the correction keeps the bulk of the damage, which from 10 frames a whole-network
fine-tuning cannot learn (it overfits them: chapter 8's curves).

Each step reads ``frames_per_step`` of the K frames (all of them when K is smaller) and draws
``rays_per_frame`` rays from each: a share ``1 - uniform_share`` near either silhouette (the
observed mask or the undamaged model's prediction, dilated by ``margin_px``: the pools the
correction was fitted on), the rest uniform over the rays that meet the scene's ball, so that
the body far from the silhouettes is held too. The learning rate falls from ``lr`` to zero on a
cosine.

The pools were first drawn near the corrected model's prediction, which the corrected model had
to render whole, frame by frame, at every pixel: 15 of the 18 minutes a refinement from 1,000
samples took. Where the correction fits, its silhouette lies on the observed one, whose
neighbourhood is in the pools already; the undamaged model renders its own coarse to fine, all
frames at once.

The recipe (150 steps at 1e-4) was chosen on the validation split of the bent arm's babbling
(40 frames, never the fresh poses the repairs are scored on), from the correction fitted to 10
samples: 50, 150 and 400 steps at 1e-4 gave per-pixel MSE 0.00247, 0.00229 and 0.00233, and
50 and 150 at 3e-4 gave 0.00231 and 0.00234, from 0.00288 for the correction alone.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ffksm_lite.config import option
from ffksm_lite.files import json_fields
from ffksm_lite.selfmodel.correction import CorrectedSelfModel
from ffksm_lite.tasks.repair import checked_frames, draw_rays, near_silhouettes

__all__ = ["RefineConfig", "Refined", "RefineDiverged", "refine_corrected"]


class RefineDiverged(RuntimeError):
    """The refinement's loss or gradients stopped being finite."""


@dataclass(frozen=True)
class RefineConfig:
    """How the network is fine-tuned through a fitted correction (the module docstring); 0 steps: not at all."""

    steps: int = option(150, "Adam steps (0: the correction alone is the repair)")
    lr: float = option(1e-4, "learning rate of the network's weights, decayed to zero on a cosine")
    rays_per_frame: int = option(64, "rays drawn from each frame per step")
    frames_per_step: int = option(16, "frames each step reads (all K when fewer)")
    uniform_share: float = option(0.25, "share of the rays drawn uniformly over the image, not near the silhouettes")
    n_samples: int = option(32, "samples per ray")
    margin_px: int = option(3, "pixels around either silhouette that the near rays are drawn from")
    seed: int = option(0, "seed of the frame and ray draws")

    def __post_init__(self):
        if self.steps < 0 or min(self.rays_per_frame, self.frames_per_step, self.n_samples) < 1 or self.margin_px < 0:
            raise ValueError(f"steps must be >= 0, ray, frame and sample counts >= 1 and margin_px >= 0, got {self}")
        if not (self.lr > 0 and 0 <= self.uniform_share <= 1):
            raise ValueError(f"lr must be positive and uniform_share in [0, 1], got lr {self.lr}, share {self.uniform_share}")

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass
class Refined:
    """The refined model (a corrected model around its own copy of the network), its loss curve and its cost."""

    model: CorrectedSelfModel = field(repr=False)
    curve: list[float] = field(repr=False)
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return {"steps": len(self.curve), "seconds": self.seconds, "curve": [float(c) for c in self.curve]}


def refine_corrected(fit, sm, robot, angles_deg: np.ndarray, masks: np.ndarray, config: RefineConfig) -> Refined:
    """Fine-tune a copy of ``sm``'s network through the correction ``fit``
    (:class:`~ffksm_lite.tasks.repair.CorrectionFit`) on K frames (angles (K, 4) in degrees,
    masks (K, H, W) bool); ``sm`` itself is left as it was."""
    cfg, start = config, time.perf_counter()
    angles_deg, masks = checked_frames(sm, angles_deg, masks)
    model = fit.corrected(copy.deepcopy(sm), robot)
    for p in model.parameters():  # the correction is held where the fit left it
        p.requires_grad_(False)
    weights = list(model.sm.model.parameters())
    if cfg.steps == 0:
        return Refined(model, [], time.perf_counter() - start)
    near = near_silhouettes(sm, sm.grid, angles_deg, masks, cfg.margin_px)
    hits = torch.nonzero(model.sm.grid.hits).squeeze(1)
    angles = torch.as_tensor(np.radians(angles_deg), dtype=torch.float32)
    target = torch.as_tensor(masks.reshape(len(masks), -1), dtype=torch.float32)
    for p in weights:
        p.requires_grad_(True)
    opt = torch.optim.Adam(weights, lr=cfg.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda t: 0.5 * (1 + math.cos(math.pi * t / cfg.steps)))
    gen = torch.Generator().manual_seed(cfg.seed)
    K, n_uniform = len(angles), int(round(cfg.uniform_share * cfg.rays_per_frame))
    curve = []
    try:
        for step in range(cfg.steps):
            frames = torch.randperm(K, generator=gen)[: cfg.frames_per_step] if K > cfg.frames_per_step else torch.arange(K)
            drawn = draw_rays([near[int(f)] for f in frames], cfg.rays_per_frame - n_uniform, gen)
            uniform = hits[torch.randint(len(hits), (len(frames), n_uniform), generator=gen)]
            idx = torch.cat([drawn, uniform], 1)
            loss = ((model.render_rays(angles[frames], idx, cfg.n_samples) - torch.gather(target[frames], 1, idx)) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(weights, float("inf"))
            if not (torch.isfinite(loss) and torch.isfinite(grad_norm)):
                raise RefineDiverged(f"the refinement diverged at step {step + 1} of {cfg.steps}: loss {float(loss.detach())}")
            opt.step()
            sched.step()
            curve.append(float(loss.detach()))
    finally:
        for p in weights:
            p.requires_grad_(False)
    return Refined(model, curve, time.perf_counter() - start)
