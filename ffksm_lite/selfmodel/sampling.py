"""The batch of rays a training step draws (paper, Methods "Resolving Initial Training Challenges").

A step draws ``images_per_batch`` images and ``rays_per_image`` rays from each
(:class:`~ffksm_lite.selfmodel.train_config.TrainConfig`). Silhouettes are sparse (2 to 4% of a frame), so
uniform rays would spend most of the work on background: a share of each image's rays starts on
its silhouette, a share within ``edge_px`` pixels of the silhouette's edge (either side: where a
sharp model and a blurred one differ), the rest anywhere the robot could be (rays that miss the
ball around J are background by construction and never drawn). During the paper's first trick the
rays come from the central crop only.

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["RaySampler", "edge_band"]


class RaySampler:
    """Draws the rays of a training batch (see the module docstring): one per training image's pools, built once."""

    def __init__(self, masks: np.ndarray, hits: np.ndarray, height: int, width: int, crop_fraction: float, edge_px: int = 0):
        self.n, self.H, self.W = len(masks), height, width
        flat = masks.reshape(self.n, -1)
        rows, cols = np.divmod(np.arange(height * width), width)
        ch, cw = int(round(height * crop_fraction)), int(round(width * crop_fraction))
        r0, c0 = (height - ch) // 2, (width - cw) // 2
        in_crop = (rows >= r0) & (rows < r0 + ch) & (cols >= c0) & (cols < c0 + cw)
        self.pool = {False: np.flatnonzero(hits), True: np.flatnonzero(hits & in_crop)}
        edges = edge_band(masks.astype(bool), edge_px).reshape(self.n, -1) if edge_px else None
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


def edge_band(masks: np.ndarray, radius_px: int) -> np.ndarray:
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
