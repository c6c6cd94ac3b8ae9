"""Estimating a damage: the correction of :mod:`ffksm_lite.selfmodel.correction` fitted to what the
camera sees, from K frames, through the differentiable renderer.

The loss is the per-pixel squared error between the corrected self-model's silhouette and the
segmented mask, on rays drawn each step from the pixels near either silhouette (the observed
mask or the undamaged model's prediction, dilated by ``margin_px``): elsewhere both are empty
and the rays carry nothing. Each step reads ``frames_per_step`` of the K frames (all of them
when K is smaller). Adam moves the rotation (radians) and the translation (metres) with
learning rates of their own, decayed to zero on a cosine over the steps, and a small ridge keeps
the directions the frames cannot see at zero.

The settings were chosen for speed and steadiness on three damages of the selection family's
amounts (a wrist bent 25 degrees out of plane, a forearm bent 15 degrees in plane and shortened
15 mm): 64 rays of 32 samples per frame read the bends as 256 rays of 48 did, in a seventh of the
time; the three-parameter correction (``dof``) read the wrist's bend about the right axis where
the rigid one, free to twist, turned it about another, and the two read the forearm alike.

Where the link breaks is not known, so the correction is fitted once for each cut of
``cut_fractions`` (the far end, where the family's damages sit, and mid-length), and once for
each cut of ``next_link_cuts`` along the link after the named one in the chain: a link bent
part-way along (the book's Arm 3, its forearm bent at mid-length) moves only the far part of its
region, and the localiser, which reads regions whole, names the link before it (a break at that
link's far end moves all of it). The cut whose corrected model fits best is kept, at whichever
link it lies: each fit, and the undamaged model, is scored on one fresh draw of
``check_rays_per_frame`` rays from every frame. The fit has converged when that score is below
the undamaged model's by at least ``min_gain`` of it (a correction that gains less has found
nothing); otherwise :class:`CorrectionDidNotConverge` says so.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ffksm_lite.config import option
from ffksm_lite.robot.damage_family import damageable_links
from ffksm_lite.selfmodel.correction import DOFS, CorrectedSelfModel

__all__ = [
    "FitConfig",
    "CorrectionFit",
    "CorrectionDidNotConverge",
    "fit_correction",
    "checked_frames",
    "near_silhouettes",
    "draw_rays",
]


class CorrectionDidNotConverge(RuntimeError):
    """The corrected model fits the frames no better than the undamaged one."""


@dataclass(frozen=True)
class FitConfig:
    """How a correction is fitted (the module docstring)."""

    steps: int = option(100, "Adam steps")
    rays_per_frame: int = option(64, "rays drawn from each frame's active pixels per step")
    frames_per_step: int = option(16, "frames each step reads (all K when fewer)")
    n_samples: int = option(32, "samples per ray")
    lr_rad: float = option(0.04, "learning rate of the rotation, radians")
    lr_m: float = option(0.004, "learning rate of the translation, metres")
    ridge: float = option(1e-4, "weight of the squared rotation (rad) and translation (per 10 cm) in the loss")
    margin_px: int = option(3, "pixels around either silhouette that the rays are drawn from")
    cut_fractions: tuple[float, ...] = option((1.0, 0.5), "where along the link the break is tried (1: at the far end)")
    next_link_cuts: tuple[float, ...] = option((0.5,), "where along the next link in the chain the break is also tried")
    softness_m: float = option(0.01, "width of the soft cut, metres")
    dof: str = option(
        "bends_and_length", "the correction's parameters: bends_and_length (the family's three) or rigid (six)", choices=DOFS
    )
    check_rays_per_frame: int = option(512, "rays of each frame the fits and the undamaged model are scored on")
    min_gain: float = option(0.01, "share of the undamaged model's loss a converged fit must gain")
    seed: int = option(0, "seed of the ray draws")

    def __post_init__(self):
        counts = (self.steps, self.rays_per_frame, self.frames_per_step, self.n_samples, self.check_rays_per_frame)
        if min(counts) < 1 or self.margin_px < 0:
            raise ValueError(f"steps, ray, frame and sample counts must be >= 1 and margin_px >= 0, got {self}")
        if self.dof not in DOFS:
            raise ValueError(f"dof must be one of {', '.join(DOFS)}, got {self.dof!r}")
        if not self.softness_m > 0:
            raise ValueError(f"softness_m must be a positive length, got {self.softness_m}")
        if not self.cut_fractions or not all(0 < f <= 1 for f in (*self.cut_fractions, *self.next_link_cuts)):
            raise ValueError(
                f"cut_fractions (non-empty) and next_link_cuts must be fractions of a link's length in (0, 1], "
                f"got {self.cut_fractions} and {self.next_link_cuts}"
            )
        if not (self.lr_rad > 0 and self.lr_m > 0 and self.ridge >= 0 and 0 <= self.min_gain < 1):
            raise ValueError(f"learning rates must be positive, the ridge non-negative and min_gain in [0, 1), got {self}")


@dataclass
class CorrectionFit:
    """A fitted correction: its reading as a damage, the loss curve, and what it cost. ``link`` is
    where the best cut lies (the named link, or the next one in the chain)."""

    link: str
    joint: str
    cut_fraction: float
    softness_m: float
    reading: dict[str, float]
    loss_before: float  # the undamaged model on the check rays
    loss_after: float  # the corrected model on the same rays
    omega_rad: list[float]
    delta_m: list[float]
    curve: list[float] = field(repr=False)
    loss_by_cut: dict[str, float] = field(default_factory=dict)  # per trial ("forearm@0.5"): its check loss
    seconds: float = 0.0
    frames: int = 0

    def corrected(self, sm, robot) -> CorrectedSelfModel:
        """The self-model ``sm`` (or another of the same arm: the end-effector model) with this correction."""
        out = CorrectedSelfModel(sm, robot, self.link, self.joint, softness_m=self.softness_m, cut_fraction=self.cut_fraction)
        with torch.no_grad():  # the rigid form holds any correction, the three-parameter one's too
            out.rotation_rad.copy_(torch.as_tensor(self.omega_rad))
            out.translation_m.copy_(torch.as_tensor(self.delta_m))
        return out

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("curve", "loss_by_cut")} | {
            "curve": [float(c) for c in self.curve],
            "loss_by_cut": {k: float(v) for k, v in self.loss_by_cut.items()},
        }


def checked_frames(sm, angles_deg, masks) -> tuple[np.ndarray, np.ndarray]:
    """K frames to fit to, as arrays (angles (K, 4) degrees, masks (K, H, W) bool), or ValueError
    saying what is wrong with them."""
    angles_deg, masks = np.asarray(angles_deg, float).reshape(-1, 4), np.asarray(masks, bool)
    if len(angles_deg) == 0 or masks.shape != (len(angles_deg), *sm.image_shape):
        raise ValueError(
            f"need K >= 1 frames of {sm.image_shape} masks for K poses, got {masks.shape} for {len(angles_deg)} poses"
        )
    if not np.all(np.isfinite(angles_deg)):
        raise ValueError(f"the {len(angles_deg)} frames' joint angles must be finite")
    return angles_deg, masks


def near_silhouettes(model, grid, angles_deg: np.ndarray, masks: np.ndarray, margin_px: int) -> list[torch.Tensor]:
    """Per frame, the indices of the pixels of ``grid`` within ``margin_px`` of the observed
    silhouette or of the one ``model`` renders (all the grid's pixels where there are none)."""
    from scipy.ndimage import binary_dilation

    pred = model.render_images(angles_deg).numpy() > 0.5
    hits = grid.hits.cpu().numpy().reshape(model.image_shape)
    out = []
    for p, m in zip(pred, masks, strict=True):
        near = binary_dilation(p | m, iterations=margin_px) if margin_px else (p | m)
        idx = np.flatnonzero(near & hits)
        out.append(torch.as_tensor(idx if len(idx) else np.flatnonzero(hits), dtype=torch.long))
    return out


def draw_rays(active: list[torch.Tensor], rays: int, gen: torch.Generator) -> torch.Tensor:
    """``rays`` pixel indices from each frame's pool (len(active), rays)."""
    return torch.stack([a[torch.randint(len(a), (rays,), generator=gen)] for a in active])


def _fit_at_cut(sm, robot, link, joint, cut, angles, target, active, cfg: FitConfig):
    corrected = CorrectedSelfModel(sm, robot, link, joint, softness_m=cfg.softness_m, cut_fraction=cut, dof=cfg.dof)
    opt = torch.optim.Adam(
        [
            {"params": corrected.rotation_parameters(), "lr": cfg.lr_rad},
            {"params": corrected.translation_parameters(), "lr": cfg.lr_m},
        ]
    )
    # the learning rates fall to zero on a cosine, so the last steps settle rather than jitter by a step's size
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda t: 0.5 * (1 + math.cos(math.pi * t / cfg.steps)))
    gen = torch.Generator().manual_seed(cfg.seed)
    K, curve = len(angles), []
    for _ in range(cfg.steps):
        frames = torch.randperm(K, generator=gen)[: cfg.frames_per_step] if K > cfg.frames_per_step else torch.arange(K)
        idx = draw_rays([active[int(f)] for f in frames], cfg.rays_per_frame, gen)
        fit = ((corrected.render_rays(angles[frames], idx, cfg.n_samples) - torch.gather(target[frames], 1, idx)) ** 2).mean()
        ridge = cfg.ridge * ((corrected.omega**2).sum() + ((corrected.delta_m / 0.1) ** 2).sum())
        opt.zero_grad()
        (fit + ridge).backward()
        opt.step()
        sched.step()
        curve.append(float(fit.detach()))
    return corrected, curve


@torch.no_grad()
def _check_loss(model, angles, target, idx, n_samples: int, chunk_frames: int = 16) -> float:
    total = 0.0
    for s in range(0, len(angles), chunk_frames):
        sl = slice(s, s + chunk_frames)
        total += float(((model.render_rays(angles[sl], idx[sl], n_samples) - torch.gather(target[sl], 1, idx[sl])) ** 2).sum())
    return total / idx.numel()


def _trials(robot, link: str, joint: str, cfg: FitConfig) -> list[tuple[str, str, float]]:
    """(link, joint, cut) of every fit to try: the named link's cuts, then the next link's."""
    trials = [(link, joint, cut) for cut in cfg.cut_fractions]
    chain = damageable_links(robot)
    at = [i for i, (name, j) in enumerate(chain) if (name, j) == (link, joint)]
    if at and at[0] + 1 < len(chain):
        next_link, next_joint = chain[at[0] + 1]
        trials += [(next_link, next_joint, cut) for cut in cfg.next_link_cuts]
    return trials


def fit_correction(
    sm, robot, link: str, joint: str, angles_deg: np.ndarray, masks: np.ndarray, config: FitConfig
) -> CorrectionFit:
    """Fit the correction of ``link`` (towards ``joint``'s mount) to K frames (angles (K, 4) in
    degrees, masks (K, H, W) bool) seen by the camera of ``sm``, at each of the config's cuts
    (the named link's, then the next link's); returns the best fit, or raises
    :class:`CorrectionDidNotConverge`."""
    angles_deg, masks = checked_frames(sm, angles_deg, masks)
    cfg, start = config, time.perf_counter()
    active = near_silhouettes(sm, sm.grid, angles_deg, masks, cfg.margin_px)
    angles = torch.as_tensor(np.radians(angles_deg), dtype=torch.float32)
    target = torch.as_tensor(masks.reshape(len(masks), -1), dtype=torch.float32)
    check = draw_rays(active, cfg.check_rays_per_frame, torch.Generator().manual_seed(cfg.seed + 1))
    loss_before = _check_loss(sm, angles, target, check, cfg.n_samples)
    fits = {}
    for trial in _trials(robot, link, joint, cfg):
        corrected, curve = _fit_at_cut(sm, robot, *trial, angles, target, active, cfg)
        fits[trial] = (_check_loss(corrected, angles, target, check, cfg.n_samples), corrected, curve)
    best = min(fits, key=lambda t: fits[t][0])
    loss_after, corrected, curve = fits[best]
    if not np.isfinite(loss_after) or loss_after > (1 - cfg.min_gain) * loss_before:
        raise CorrectionDidNotConverge(
            f"the correction at {link}/{joint} did not converge: at its best cut ({best[2]:g} of the {best[0]}) it scores "
            f"{loss_after:.5f}, not {cfg.min_gain:.0%} below the undamaged model's {loss_before:.5f} on the same "
            f"{len(angles_deg)} frames"
        )
    return CorrectionFit(
        best[0],
        best[1],
        best[2],
        cfg.softness_m,
        corrected.reading(),
        loss_before,
        loss_after,
        corrected.omega.detach().tolist(),
        corrected.delta_m.detach().tolist(),
        curve,
        {f"{t[0]}@{t[2]:g}": f[0] for t, f in fits.items()},
        time.perf_counter() - start,
        len(angles_deg),
    )
