"""Which link is damaged: the divergence between what the camera sees and what the self-model
renders, counted link by link, and read along the chain.

A bent or shortened link moves everything beyond it and nothing before it
(:mod:`ffksm_lite.robot.damage_family`). The self-model says where the body should be; the robot's
own description, posed at the measured joint angles in the simulator, says which link each pixel
of that body belongs to (:meth:`ffksm_lite.robot.sim.SimBackend.link_labels`: a free-form model
has no links to name). For each frame and each moving link ``k``, the **region score** is the
per-pixel MSE between prediction and mask over the pixels the description gives to ``k``:

    s_k = mean over {pixels labelled k} of (prediction - mask)^2.

A link **elevates** in a frame when ``s_k`` exceeds the ``quantile`` of its scores on undamaged
frames (the calibration, :class:`LinkCalibration`). Over K frames, with ``n_k`` elevations of the
``m_k`` frames that show link ``k``, each hypothesis ``h`` (no damage, or link ``j`` damaged: the
links after ``j`` in the chain moved, those up to ``j`` did not) has the Bernoulli log-likelihood

    LL(h) = sum_k n_k log p_k(h) + (m_k - n_k) log(1 - p_k(h)),

``p_k(h)`` the undamaged elevation rate (``1 - quantile``) for an unmoved link and ``moved_rate``
for a moved one. The answer is the hypothesis of largest posterior under a uniform prior, its
posterior the confidence; below ``min_confidence``, or with fewer than ``min_frames`` frames, the
answer is **undecided** rather than a guess.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ffksm_lite.config import option

__all__ = [
    "LocaliseConfig",
    "LinkCalibration",
    "Localisation",
    "link_labels_at",
    "region_scores",
    "localise",
    "UNDECIDED",
    "NO_DAMAGE",
]

UNDECIDED, NO_DAMAGE = "undecided", "none"


@dataclass(frozen=True)
class LocaliseConfig:
    """How a region score becomes an answer (the module docstring)."""

    quantile: float = option(0.98, "a link elevates above this quantile of its undamaged region scores")
    moved_rate: float = option(0.5, "the share of frames in which a moved link is taken to elevate")
    min_confidence: float = option(0.9, "posterior below which the answer is undecided")
    min_frames: int = option(5, "frames below which the answer is undecided")

    def __post_init__(self):
        if not 0.5 <= self.quantile < 1 or not (1 - self.quantile) < self.moved_rate < 1:
            raise ValueError(
                f"quantile must lie in [0.5, 1) and moved_rate between 1 - quantile and 1, got {self.quantile} and {self.moved_rate}"
            )
        if not 0 < self.min_confidence < 1 or self.min_frames < 1:
            raise ValueError(
                f"min_confidence must lie in (0, 1) and min_frames be >= 1, got {self.min_confidence}, {self.min_frames}"
            )


def link_labels_at(robot, angles_deg: np.ndarray, scene=None) -> np.ndarray:
    """Which moving link of ``robot`` (its description, undamaged) the camera would see at each
    pixel at each pose (N, H, W) int, -1 for none: the simulator posed at ``angles_deg`` (N, 4)."""
    from ffksm_lite.robot.sim import SimBackend

    angles = np.asarray(angles_deg, float).reshape(-1, 4)
    with SimBackend(robot, scene) as sim:
        out = []
        for q in angles:
            sim.set_joints_deg(q)
            out.append(sim.link_labels())
    return np.stack(out) if out else np.zeros((0, sim.scene.height, sim.scene.width), np.int64)


def region_scores(predictions: np.ndarray, masks: np.ndarray, labels: np.ndarray, n_links: int) -> np.ndarray:
    """Region scores (N, n_links): per frame, the MSE of prediction against mask over the pixels
    labelled with each link (NaN where a frame shows none of that link)."""
    pred, mask, lab = np.asarray(predictions, float), np.asarray(masks, float), np.asarray(labels)
    if pred.shape != mask.shape or pred.shape != lab.shape or pred.ndim != 3:
        raise ValueError(f"predictions, masks and labels must be (N, H, W) alike, got {pred.shape}, {mask.shape}, {lab.shape}")
    err = (pred - mask) ** 2
    out = np.full((len(pred), n_links), np.nan)
    for k in range(n_links):
        inside = lab == k
        count = inside.sum(axis=(1, 2))
        total = (err * inside).sum(axis=(1, 2))
        out[:, k] = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return out


@dataclass(frozen=True)
class LinkCalibration:
    """Per-link elevation thresholds from region scores on undamaged frames (NaN for a link fewer
    than 10 of them show: it is not read)."""

    links: tuple[str, ...]  # the moving links, in chain order
    thresholds: np.ndarray  # (L,)
    quantile: float

    @classmethod
    def fit(cls, links, undamaged_scores: np.ndarray, quantile: float) -> LinkCalibration:
        s = np.asarray(undamaged_scores, float)
        if s.ndim != 2 or s.shape[1] != len(links):
            raise ValueError(f"undamaged scores must be (frames, {len(links)} links), got {s.shape}")
        seen = (~np.isnan(s)).sum(axis=0)
        if seen.max() < 10:
            raise ValueError(
                f"calibration needs at least 10 undamaged frames showing a link; the most any link shows is {seen.max()}"
            )
        # a link the camera (almost) never shows (a frame with no geometry, ``tool0``) is not read
        thresholds = np.full(len(links), np.nan)
        read = seen >= 10
        thresholds[read] = np.nanquantile(s[:, read], quantile, axis=0)
        return cls(tuple(links), thresholds, quantile)


@dataclass(frozen=True)
class Localisation:
    """The answer: a link name, ``none`` or ``undecided``, and the posterior of every hypothesis."""

    answer: str
    confidence: float
    posterior: dict[str, float]
    elevated: dict[str, tuple[int, int]]  # per link: frames elevated, frames showing it
    frames: int

    def to_dict(self) -> dict:
        return {
            "answer": self.answer,
            "confidence": self.confidence,
            "posterior": self.posterior,
            "elevated": {k: list(v) for k, v in self.elevated.items()},
            "frames": self.frames,
        }


def localise(scores: np.ndarray, calibration: LinkCalibration, damageable: list[str], config: LocaliseConfig) -> Localisation:
    """Which of ``damageable`` links (chain order, each moving every link after it in
    ``calibration.links``) is damaged, or none, from K frames' region scores (K, L)."""
    links = calibration.links
    s = np.asarray(scores, float)
    if s.ndim != 2 or s.shape[1] != len(links):
        raise ValueError(f"scores must be (frames, {len(links)} links), got {s.shape}")
    unknown = [d for d in damageable if d not in links]
    if unknown:
        raise ValueError(f"damageable links {unknown} are not among the moving links {list(links)}")
    shown = ~np.isnan(s) & ~np.isnan(calibration.thresholds)  # an unread link counts for no hypothesis
    up = shown & (np.nan_to_num(s, nan=-np.inf) > np.nan_to_num(calibration.thresholds, nan=np.inf))
    n, m = up.sum(axis=0), shown.sum(axis=0)
    p0, p1 = 1.0 - calibration.quantile, config.moved_rate
    ll_still = n * math.log(p0) + (m - n) * math.log(1 - p0)
    ll_moved = n * math.log(p1) + (m - n) * math.log(1 - p1)
    hypotheses = {NO_DAMAGE: np.zeros(len(links), bool)}
    for d in damageable:
        hypotheses[d] = np.arange(len(links)) > links.index(d)
    ll = np.array([np.where(moved, ll_moved, ll_still).sum() for moved in hypotheses.values()])
    post = np.exp(ll - ll.max())
    post /= post.sum()
    posterior = {h: float(p) for h, p in zip(hypotheses, post, strict=True)}
    best = max(posterior, key=posterior.get)
    frames = len(s)
    decided = frames >= config.min_frames and posterior[best] >= config.min_confidence
    elevated = {link: (int(a), int(b)) for link, a, b in zip(links, n, m, strict=True)}
    return Localisation(best if decided else UNDECIDED, posterior[best], posterior, elevated, frames)
