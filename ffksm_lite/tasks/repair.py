"""Estimating a damage: the mount correction of :mod:`ffksm_lite.selfmodel.correction` fitted to
what the camera sees, from K frames, through the differentiable renderer.

The loss is the per-pixel squared error between the corrected self-model's silhouette and the
segmented mask, on rays drawn each step from the pixels near either silhouette (the observed
mask or the undamaged model's prediction, dilated by ``margin_px``): elsewhere both are empty
and the rays carry nothing. Adam moves the rotation (radians) and the translation (metres) with
learning rates of their own, and a small ridge keeps the directions the frames cannot see at
zero. The fit has converged when its loss over the last tenth of the steps is below the
undamaged model's on the same frames; otherwise :class:`CorrectionDidNotConverge` says so.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ffksm_lite.config import option
from ffksm_lite.selfmodel.correction import CorrectedSelfModel

__all__ = ["FitConfig", "CorrectionFit", "CorrectionDidNotConverge", "fit_correction"]


class CorrectionDidNotConverge(RuntimeError):
    """The corrected model fits the frames no better than the undamaged one."""


@dataclass(frozen=True)
class FitConfig:
    """How a mount correction is fitted (the module docstring)."""

    steps: int = option(150, "Adam steps")
    rays_per_frame: int = option(256, "rays drawn from each frame's active pixels per step")
    n_samples: int = option(48, "samples per ray")
    lr_rad: float = option(0.02, "learning rate of the rotation, radians")
    lr_m: float = option(0.002, "learning rate of the translation, metres")
    ridge: float = option(1e-4, "weight of the squared rotation (rad) and translation (per 10 cm) in the loss")
    margin_px: int = option(3, "pixels around either silhouette that the rays are drawn from")
    seed: int = option(0, "seed of the ray draws")

    def __post_init__(self):
        if min(self.steps, self.rays_per_frame, self.n_samples) < 1 or self.margin_px < 0:
            raise ValueError(f"steps, rays_per_frame and n_samples must be >= 1 and margin_px >= 0, got {self}")
        if not (self.lr_rad > 0 and self.lr_m > 0 and self.ridge >= 0):
            raise ValueError(f"learning rates must be positive and the ridge non-negative, got {self}")


@dataclass
class CorrectionFit:
    """A fitted correction: its reading as a damage, the loss curve, and what it cost."""

    link: str
    joint: str
    reading: dict[str, float]
    loss_before: float  # the undamaged model on the frames (the same rays, every step)
    loss_after: float
    curve: list[float] = field(repr=False)
    seconds: float = 0.0
    frames: int = 0

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "curve"} | {"curve": [float(c) for c in self.curve]}


def _active(sm, angles_deg: np.ndarray, masks: np.ndarray, margin_px: int) -> list[torch.Tensor]:
    """Per frame, the pixel indices near the observed or the predicted silhouette."""
    from scipy.ndimage import binary_dilation

    pred = sm.render_images(angles_deg).numpy() > 0.5
    hits = sm.grid.hits.cpu().numpy().reshape(sm.image_shape)
    out = []
    for p, m in zip(pred, masks, strict=True):
        near = binary_dilation(p | m, iterations=margin_px) if margin_px else (p | m)
        idx = np.flatnonzero(near & hits)
        out.append(torch.as_tensor(idx if len(idx) else np.flatnonzero(hits), dtype=torch.long))
    return out


def fit_correction(
    sm, robot, link: str, joint: str, angles_deg: np.ndarray, masks: np.ndarray, config: FitConfig
) -> CorrectionFit:
    """Fit the mount correction of ``joint`` on ``link`` to K frames (angles (K, 4) in degrees,
    masks (K, H, W) bool) seen by the camera of ``sm``; returns the fit, or raises
    :class:`CorrectionDidNotConverge`."""
    angles_deg, masks = np.asarray(angles_deg, float).reshape(-1, 4), np.asarray(masks, bool)
    if len(angles_deg) == 0 or masks.shape != (len(angles_deg), *sm.image_shape):
        raise ValueError(
            f"need K >= 1 frames of {sm.image_shape} masks for K poses, got {masks.shape} for {len(angles_deg)} poses"
        )
    cfg, start = config, time.perf_counter()
    corrected = CorrectedSelfModel(sm, robot, link, joint)
    active = _active(sm, angles_deg, masks, cfg.margin_px)
    angles = torch.as_tensor(np.radians(angles_deg), dtype=torch.float32)
    target = torch.as_tensor(masks.reshape(len(masks), -1), dtype=torch.float32)
    opt = torch.optim.Adam([{"params": [corrected.omega], "lr": cfg.lr_rad}, {"params": [corrected.delta_m], "lr": cfg.lr_m}])
    gen = torch.Generator().manual_seed(cfg.seed)
    curve, before = [], []
    for _ in range(cfg.steps):
        idx = torch.stack([a[torch.randint(len(a), (cfg.rays_per_frame,), generator=gen)] for a in active])
        truth = torch.gather(target, 1, idx)
        with torch.no_grad():
            before.append(float(((sm.render_rays(angles, idx, cfg.n_samples) - truth) ** 2).mean()))
        fit = ((corrected.render_rays(angles, idx, cfg.n_samples) - truth) ** 2).mean()
        ridge = cfg.ridge * ((corrected.omega**2).sum() + ((corrected.delta_m / 0.1) ** 2).sum())
        opt.zero_grad()
        (fit + ridge).backward()
        opt.step()
        curve.append(float(fit.detach()))
    tail = max(1, cfg.steps // 10)
    loss_before, loss_after = float(np.mean(before[-tail:])), float(np.mean(curve[-tail:]))
    if not np.isfinite(loss_after) or loss_after >= loss_before:
        raise CorrectionDidNotConverge(
            f"the correction at {link}/{joint} did not converge: its loss {loss_after:.5f} over the last {tail} steps is not "
            f"below the undamaged model's {loss_before:.5f} on the same {len(angles_deg)} frames"
        )
    return CorrectionFit(
        link, joint, corrected.reading(), loss_before, loss_after, curve, time.perf_counter() - start, len(angles_deg)
    )
