"""Colour segmentation of the paper (Methods, "Data Collection"), and its scoring against truth.

* Pixels are scaled to [0, 1].
* The background is the per-pixel median over the video: the robot is the only thing moving,
  so at every pixel the median frame shows the static scene.
* Body: a pixel is robot where it differs from the background by more than 0.15 in any RGB
  channel (the paper says "a threshold of 0.15 in RGB channels"; we read it as the largest
  per-channel difference, which catches a black body on a light scene and a blue end effector).
* End effector: a pixel is end effector where its Euclidean RGB distance to pure blue (0, 0, 1)
  is below 0.4.
* Where the robot covers a pixel in most frames (around J), the plain median takes the robot's
  colour; ``background="median_unpainted"`` (the default) leaves the frames in which a pixel
  shows robot paint out of that pixel's median. ``background="median"`` is the literal rule;
  notebook ``02_segmentation`` measures both.
* Frames of another size are resized to the dataset size (default 100x100) before segmenting.

Notebook ``02_segmentation`` shows each step and the IoU against pybullet's exact masks.

Explained in chapter 2 (``notebooks/02_segmentation``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ffksm_lite.config import option

__all__ = [
    "SegmentConfig",
    "to_uint8",
    "to_unit",
    "median_background",
    "median_unpainted_background",
    "painted",
    "segment_body",
    "segment_ee",
    "segment_frames",
    "mask_iou",
    "resize_frames",
]


@dataclass(frozen=True)
class SegmentConfig:
    """Thresholds of the paper's colour segmentation (pixel values in [0, 1])."""

    body_threshold: float = option(0.15, "body where an RGB channel differs from the background by more than this")
    ee_threshold: float = option(0.4, "end effector where the RGB distance to --ee-color is below this")
    ee_color_rgb: tuple[float, float, float] = option((0.0, 0.0, 1.0), "end-effector colour in [0, 1]", metavar="C")
    background_frames: int = option(500, "frames used for the median background (spread evenly over the collection)")
    background: str = option(
        "median_unpainted",
        "median: the paper's rule as written; median_unpainted: leave frames where a pixel shows robot paint out of its median",
        choices=("median", "median_unpainted"),
    )

    def __post_init__(self):
        if self.background not in ("median", "median_unpainted"):
            raise ValueError(f"background must be 'median' or 'median_unpainted', got {self.background!r}")
        if not 0 < self.body_threshold < 1:
            raise ValueError(f"body_threshold must be in (0, 1), got {self.body_threshold}")
        if not 0 < self.ee_threshold < np.sqrt(3):
            raise ValueError(f"ee_threshold must be in (0, sqrt 3), got {self.ee_threshold}")
        if self.background_frames < 1:
            raise ValueError("background_frames must be >= 1")
        if len(self.ee_color_rgb) != 3 or not all(0 <= c <= 1 for c in self.ee_color_rgb):
            raise ValueError(f"ee_color_rgb must be three values in [0, 1], got {list(self.ee_color_rgb)}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["method"] = f"{self.background} background; body: max_c |I - B| > body_threshold; ee: ||I - ee_color|| < ee_threshold"
        return d


def to_uint8(frames: np.ndarray) -> np.ndarray:
    """RGB frames (..., 3) as uint8; float frames must be finite and in [0, 1] (rounded to 8 bits)."""
    frames = np.asarray(frames)
    if frames.shape[-1] != 3:
        raise ValueError(f"expected RGB frames (..., 3), got shape {frames.shape}")
    if frames.dtype == np.uint8:
        return frames
    f = frames.astype(np.float32)
    if f.size and (not np.isfinite(f).all() or f.min() < 0 or f.max() > 1):
        raise ValueError("float frames must be finite and in [0, 1]")
    return np.round(f * 255).astype(np.uint8)


def to_unit(frames: np.ndarray) -> np.ndarray:
    """RGB frames (..., 3) as float32 in [0, 1]."""
    return to_uint8(frames).astype(np.float32) / 255.0


def _even_subset(frames: np.ndarray, max_frames: int) -> np.ndarray:
    frames = np.asarray(frames)
    if frames.ndim != 4 or len(frames) == 0:
        raise ValueError(f"expected frames (N, H, W, 3) with N >= 1, got shape {frames.shape}")
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))
    return to_uint8(frames[idx])


def median_background(frames: np.ndarray, max_frames: int = 500) -> np.ndarray:
    """The paper's background: per-pixel median over (up to ``max_frames`` evenly spaced) frames.

    frames (N, H, W, 3); returns (H, W, 3) in [0, 1]. A pixel that the robot covers in more than
    half of the frames (near J, the intersection of the first joint axes, where the arm's root
    always is) takes the robot's colour, and the robot is then lost there.
    """
    return (np.median(_even_subset(frames, max_frames), axis=0) / 255.0).astype(np.float32)


def painted(frames: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """Pixels showing robot paint (N, H, W) bool: black (every channel below the body threshold)
    or end-effector blue (closer than the end-effector threshold to its colour)."""
    u8 = to_uint8(frames)
    dark = u8.max(axis=-1) < 255.0 * config.body_threshold
    return dark | segment_ee(u8, config.ee_threshold, config.ee_color_rgb)


def median_unpainted_background(frames: np.ndarray, config: SegmentConfig, min_fraction: float = 0.05) -> np.ndarray:
    """Per-pixel median over the frames in which that pixel does not show robot paint.

    The paper's median, made robust where the robot is present more than half of the time: the
    frames where a pixel is black or blue are left out of its median (the same two thresholds
    read as colour rules). Pixels left unpainted in fewer than ``min_fraction`` of the frames
    keep the plain median. Returns (H, W, 3) in [0, 1].
    """
    u8 = _even_subset(frames, config.background_frames)  # (N, H, W, 3)
    paint = np.broadcast_to(painted(u8, config)[..., None], u8.shape)
    n_clean = (~paint).sum(axis=0)  # (H, W, 3)
    enough = n_clean >= min_fraction * len(u8)
    # Median of the unpainted values only: push painted ones above 255, sort, take the middle of
    # the first n_clean entries (much faster than np.nanmedian).
    s = np.sort(np.where(paint, np.uint16(1000), u8.astype(np.uint16)), axis=0)
    k = np.maximum(n_clean, 1)
    lo = np.take_along_axis(s, ((k - 1) // 2)[None], axis=0)[0].astype(np.float32)
    hi = np.take_along_axis(s, (k // 2)[None], axis=0)[0].astype(np.float32)
    plain = np.median(u8, axis=0)
    return (np.where(enough, (lo + hi) / 2, plain) / 255.0).astype(np.float32)


def segment_body(frames: np.ndarray, background: np.ndarray, threshold: float = 0.15) -> np.ndarray:
    """Body masks (N, H, W) bool: largest per-channel |frame - background| above ``threshold``.

    Computed exactly on 8-bit values: |I/255 - B| > t  <=>  I > 255 (B + t)  or  I < 255 (B - t).
    """
    u8 = to_uint8(frames)
    background = np.asarray(background, dtype=np.float64)
    if u8.shape[-3:] != background.shape:
        raise ValueError(f"frames {u8.shape[-3:]} and background {background.shape} differ in size")
    hi = np.clip(np.floor(255.0 * (background + threshold)), -1, 255).astype(np.int16)
    lo = np.clip(np.ceil(255.0 * (background - threshold)), 0, 256).astype(np.int16)
    out = np.empty(u8.shape[:-1], dtype=bool)
    flat, o = u8.reshape(-1, *u8.shape[-3:]), out.reshape(-1, *u8.shape[-3:-1])
    for s in range(0, len(flat), 500):
        chunk = flat[s : s + 500].astype(np.int16)
        o[s : s + 500] = ((chunk > hi) | (chunk < lo)).any(axis=-1)
    return out


def segment_ee(frames: np.ndarray, threshold: float = 0.4, color_rgb=(0.0, 0.0, 1.0)) -> np.ndarray:
    """End-effector masks (N, H, W) bool: RGB distance to ``color_rgb`` below ``threshold``.

    Exact on 8-bit values; a per-channel box test (every channel within the threshold of the
    colour) finds the few candidate pixels before the distance is computed.
    """
    u8 = to_uint8(frames)
    t = 255.0 * threshold
    target = 255.0 * np.asarray(color_rgb, dtype=np.float64)
    cand = np.ones(u8.shape[:-1], dtype=bool)
    for c in range(3):
        lo, hi = int(np.floor(target[c] - t)), int(np.ceil(target[c] + t))
        if lo >= 0:
            cand &= u8[..., c] >= lo
        if hi <= 255:
            cand &= u8[..., c] <= hi
    idx = np.nonzero(cand)
    d2 = ((u8[idx].astype(np.float64) - target) ** 2).sum(axis=-1)
    out = np.zeros(u8.shape[:-1], dtype=bool)
    out[idx] = d2 < t * t
    return out


def segment_frames(frames: np.ndarray, config: SegmentConfig | None = None, background: np.ndarray | None = None):
    """Segment a video: returns (background (H, W, 3) in [0, 1], body masks (N, H, W), ee masks (N, H, W))."""
    cfg = config or SegmentConfig()
    if background is None:
        if cfg.background == "median":
            background = median_background(frames, cfg.background_frames)
        else:
            background = median_unpainted_background(frames, cfg)
    return (
        background,
        segment_body(frames, background, cfg.body_threshold),
        segment_ee(frames, cfg.ee_threshold, cfg.ee_color_rgb),
    )


def mask_iou(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Intersection over union per frame, masks (N, H, W) or (H, W); frames with both empty score 1."""
    pred, truth = np.asarray(pred, bool), np.asarray(truth, bool)
    if pred.shape != truth.shape:
        raise ValueError(f"mask shapes differ: {pred.shape} vs {truth.shape}")
    axes = (-2, -1)
    inter = (pred & truth).sum(axis=axes)
    union = (pred | truth).sum(axis=axes)
    return np.where(union == 0, 1.0, inter / np.maximum(union, 1))


def resize_frames(frames: np.ndarray, width: int, height: int) -> np.ndarray:
    """Resize RGB uint8 frames (N, H, W, 3) to (N, height, width, 3) with area averaging (Pillow)."""
    from PIL import Image

    frames = np.asarray(frames)
    if frames.shape[1:3] == (height, width):
        return frames
    return np.stack([np.asarray(Image.fromarray(f).resize((width, height), Image.Resampling.BOX)) for f in frames])
