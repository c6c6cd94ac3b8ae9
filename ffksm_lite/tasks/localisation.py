"""Which link is damaged: the divergence between what the camera sees and what the self-model
renders, counted link by link, graded against undamaged frames, and read along the chain.

A bent or shortened link moves everything beyond it and nothing before it
(:mod:`ffksm_lite.robot.damage_family`). The self-model says where the body should be; the robot's
own description, posed at the measured joint angles in the simulator, says which link each pixel
of that body belongs to (:meth:`ffksm_lite.robot.sim.SimBackend.link_labels`: a free-form model
has no links to name). A moved link also covers pixels that the description leaves empty, so the
**region** of link ``k`` is its labelled pixels and the empty pixels within ``grow_px`` of it that
lie nearer to it than to any other link. For each frame ``t`` and moving link ``k`` the **region
score** is the per-pixel MSE between prediction and mask over that region,

    s_tk = mean over {pixels of region k} of (prediction - mask)^2.

Each score is graded by its **rank** among the same link's scores on undamaged frames (the
calibration, :class:`LinkCalibration`): ``u_tk`` in (0, 1), the mid-rank among the ``n``
calibration scores plus one half, over ``n + 1``. On an undamaged arm ``u`` is uniform. A moved
link's ranks are taken to follow ``a u^(a-1)`` (``a`` = ``moved_shape``: mass towards 1) in a share
``w`` (``moved_share``) of its frames and to stay uniform in the rest, a pose where the move hides
(along the line of sight, behind another link) costing a bounded ``log(1 - w)`` rather than
vetoing the hypothesis. Each hypothesis ``h`` (no damage, or link ``j`` damaged: the links after
``j`` in the chain moved, those up to ``j`` did not) then has the log-likelihood, against none,

    LL(h) = sum over links k moved under h, frames t showing k, of log(w a u_tk^(a-1) + 1 - w).

The answer is the hypothesis of largest posterior under a uniform prior, its posterior the
confidence; below ``min_confidence``, or with fewer than ``min_frames`` frames, the answer is
**undecided** rather than a guess.

The book first counted *elevations* (a score over its link's 0.95 quantile) in a Bernoulli
likelihood. The end effector's undamaged scores have a long tail (its few pixels are mostly
edge), so a slightly moved end effector rarely crossed the quantile and the wrist's damages read
as none; the graded ranks keep the evidence of every score below the tail as well.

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
    "grow_labels",
    "region_scores",
    "localise",
    "UNDECIDED",
    "NO_DAMAGE",
]

UNDECIDED, NO_DAMAGE = "undecided", "none"

#: undamaged frames that must show a link for its scores to be read
MIN_CALIBRATION_FRAMES = 10


@dataclass(frozen=True)
class LocaliseConfig:
    """How region scores become an answer (the module docstring)."""

    grow_px: int = option(3, "empty pixels within this distance of a link count in its region")
    moved_shape: float = option(4.0, "a: a moved link's ranks follow a u^(a-1)")
    moved_share: float = option(0.8, "w: the share of a moved link's frames that show the move")
    min_confidence: float = option(0.9, "posterior below which the answer is undecided")
    min_frames: int = option(5, "frames below which the answer is undecided")

    def __post_init__(self):
        if self.grow_px < 0 or not self.moved_shape > 1 or not 0 < self.moved_share <= 1:
            raise ValueError(
                f"grow_px must be >= 0, moved_shape > 1 and moved_share in (0, 1], got {self.grow_px}, "
                f"{self.moved_shape} and {self.moved_share}"
            )
        if not 0 < self.min_confidence < 1 or self.min_frames < 1:
            raise ValueError(
                f"min_confidence must lie in (0, 1) and min_frames be >= 1, got {self.min_confidence}, {self.min_frames}"
            )

    def log_ratio(self, ranks: np.ndarray) -> np.ndarray:
        """Per rank ``u`` in (0, 1), log of its density under a moved link over an unmoved one."""
        a, w = self.moved_shape, self.moved_share
        return np.log(w * a * np.asarray(ranks, float) ** (a - 1) + (1 - w))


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


def grow_labels(labels: np.ndarray, grow_px: int) -> np.ndarray:
    """Link labels (N, H, W) with each empty pixel (-1) within ``grow_px`` pixels of a labelled
    one given the label of the nearest (Euclidean distance; a frame with no labels stays empty)."""
    from scipy.ndimage import distance_transform_edt

    lab = np.asarray(labels)
    if grow_px == 0:
        return lab
    out = lab.copy()
    for frame, grown in zip(lab, out, strict=True):
        empty = frame < 0
        if empty.all() or not empty.any():
            continue
        dist, (rows, cols) = distance_transform_edt(empty, return_indices=True)
        near = empty & (dist <= grow_px)
        grown[near] = frame[rows[near], cols[near]]
    return out


def region_scores(predictions: np.ndarray, masks: np.ndarray, labels: np.ndarray, n_links: int, grow_px: int = 0) -> np.ndarray:
    """Region scores (N, n_links): per frame, the MSE of prediction against mask over each link's
    region, its labelled pixels grown by ``grow_px`` (NaN where a frame shows none of that link)."""
    pred, mask, lab = np.asarray(predictions, float), np.asarray(masks, float), np.asarray(labels)
    if pred.shape != mask.shape or pred.shape != lab.shape or pred.ndim != 3:
        raise ValueError(f"predictions, masks and labels must be (N, H, W) alike, got {pred.shape}, {mask.shape}, {lab.shape}")
    lab = grow_labels(lab, grow_px)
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
    """Each link's region scores on undamaged frames, sorted, that a score is ranked among (empty
    for a link fewer than :data:`MIN_CALIBRATION_FRAMES` of them show: it is not read), and the
    ``grow_px`` the scores were taken with."""

    links: tuple[str, ...]  # the moving links, in chain order
    sorted_scores: tuple[np.ndarray, ...]  # per link, ascending
    grow_px: int

    @classmethod
    def fit(cls, links, undamaged_scores: np.ndarray, grow_px: int) -> LinkCalibration:
        s = np.asarray(undamaged_scores, float)
        if s.ndim != 2 or s.shape[1] != len(links):
            raise ValueError(f"undamaged scores must be (frames, {len(links)} links), got {s.shape}")
        seen = (~np.isnan(s)).sum(axis=0)
        if seen.max() < MIN_CALIBRATION_FRAMES:
            raise ValueError(
                f"calibration needs at least {MIN_CALIBRATION_FRAMES} undamaged frames showing a link; the most any "
                f"link shows is {seen.max()}"
            )
        # a link the camera (almost) never shows (a frame with no geometry, ``tool0``) is not read
        columns = tuple(
            np.sort(col[~np.isnan(col)]) if n >= MIN_CALIBRATION_FRAMES else np.zeros(0) for col, n in zip(s.T, seen, strict=True)
        )
        return cls(tuple(links), columns, int(grow_px))

    @property
    def read(self) -> np.ndarray:
        """(L,) bool: the links whose scores are read."""
        return np.array([len(c) > 0 for c in self.sorted_scores])

    def ranks(self, scores: np.ndarray) -> np.ndarray:
        """Each score's mid-rank among its link's undamaged scores, (rank + 1/2) / (n + 1) in (0, 1);
        NaN where the frame shows no such link or the link is not read."""
        s = np.asarray(scores, float)
        out = np.full(s.shape, np.nan)
        for k, ref in enumerate(self.sorted_scores):
            shown = ~np.isnan(s[:, k])
            if not len(ref) or not shown.any():
                continue
            below = np.searchsorted(ref, s[shown, k], side="left")
            at_most = np.searchsorted(ref, s[shown, k], side="right")
            out[shown, k] = (0.5 * (below + at_most) + 0.5) / (len(ref) + 1)
        return out


@dataclass(frozen=True)
class Localisation:
    """The answer: a link name, ``none`` or ``undecided``, and the posterior of every hypothesis."""

    answer: str
    confidence: float
    posterior: dict[str, float]
    evidence: dict[str, tuple[float, int]]  # per link: summed log ratio (moved over unmoved), frames showing it
    frames: int

    def to_dict(self) -> dict:
        return {
            "answer": self.answer,
            "confidence": self.confidence,
            "posterior": self.posterior,
            "evidence": {k: list(v) for k, v in self.evidence.items()},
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
    if calibration.grow_px != config.grow_px:
        raise ValueError(
            f"the calibration's region scores were taken with grow_px {calibration.grow_px}, the reading asks for {config.grow_px}"
        )
    u = calibration.ranks(s)
    shown = ~np.isnan(u)  # an unread link counts for no hypothesis
    per_link = np.where(shown, config.log_ratio(np.nan_to_num(u, nan=0.5)), 0.0).sum(axis=0)
    hypotheses = [NO_DAMAGE, *damageable]
    ll = np.array([0.0] + [per_link[links.index(d) + 1 :].sum() for d in damageable])
    post = np.exp(ll - ll.max())
    post /= post.sum()
    posterior = {h: float(p) for h, p in zip(hypotheses, post, strict=True)}
    best = max(posterior, key=posterior.get)
    frames = len(s)
    decided = frames >= config.min_frames and math.isfinite(posterior[best]) and posterior[best] >= config.min_confidence
    evidence = {link: (float(e), int(m)) for link, e, m in zip(links, per_link, shown.sum(axis=0), strict=True)}
    return Localisation(best if decided else UNDECIDED, posterior[best], posterior, evidence, frames)
