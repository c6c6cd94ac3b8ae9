"""Evaluation in 2D (paper, Fig. 5): per-pixel MSE of predicted silhouettes, and the baselines.

* OM: the self-model's rendered silhouette (64 samples per ray).
* Random Selection (RS): a random training image.
* Nearest Neighbour (NN): the training image whose joint angles are nearest (L2, degrees).
* All black: the empty image, the level a collapsed model sits at.

Scores are per test image (mean over its pixels); reported as mean and standard deviation.
``python -m ffksm_lite evaluate`` writes them as JSON.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dataset import Dataset
from .segment import mask_iou

__all__ = ["nearest_neighbour_images", "baseline_mse", "summarise", "evaluate_model"]


def nearest_neighbour_images(train_angles_deg: np.ndarray, query_angles_deg: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Index (Q,) of the training pose nearest (L2 in degrees) to each query pose."""
    out = np.empty(len(query_angles_deg), dtype=np.int64)
    for s in range(0, len(query_angles_deg), chunk):
        q = query_angles_deg[s : s + chunk]
        d = ((q[:, None, :] - train_angles_deg[None, :, :]) ** 2).sum(-1)
        out[s : s + chunk] = d.argmin(1)
    return out


def _mse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((a.astype(np.float32) - b.astype(np.float32)) ** 2).mean(axis=(1, 2))


def baseline_mse(train_masks, train_angles_deg, test_masks, test_angles_deg, seed: int = 0) -> dict[str, np.ndarray]:
    """Per-image MSE of the RS, NN and all-black baselines on a test set."""
    rng = np.random.default_rng(seed)
    rs = rng.integers(0, len(train_masks), len(test_masks))
    nn = nearest_neighbour_images(train_angles_deg, test_angles_deg)
    return {
        "RS": _mse(train_masks[rs], test_masks),
        "NN": _mse(train_masks[nn], test_masks),
        "black": _mse(np.zeros_like(test_masks), test_masks),
    }


def summarise(per_image: dict[str, np.ndarray]) -> dict[str, dict]:
    return {k: {"mean": float(v.mean()), "sd": float(v.std()), "n": int(len(v))} for k, v in per_image.items()}


@dataclass
class Evaluation:
    per_image_mse: dict[str, np.ndarray]
    iou: np.ndarray
    predictions: np.ndarray  # (N, H, W) of the OM model

    def summary(self) -> dict:
        s = summarise(self.per_image_mse)
        s["OM_iou"] = {"mean": float(self.iou.mean()), "sd": float(self.iou.std()), "n": int(len(self.iou))}
        s["OM_over_NN"] = s["OM"]["mean"] / s["NN"]["mean"]
        return s


def evaluate_model(sm, train_ds: Dataset, test_ds: Dataset, target: str = "body", n_images: int | None = None,
                   n_samples: int = 64, seed: int = 0) -> Evaluation:
    """OM and the baselines on ``test_ds``'s test split (or all of it if it has none), baselines drawn from ``train_ds``'s train split."""
    masks_of = (lambda d: d.body_mask) if target == "body" else (lambda d: d.ee_mask)
    test_idx = test_ds.indices("test")
    if len(test_idx) == 0:
        test_idx = np.arange(len(test_ds))
    test_idx = test_idx[:n_images] if n_images else test_idx
    tr = train_ds.indices("train")
    test_masks, test_angles = masks_of(test_ds)[test_idx], test_ds.angles_deg[test_idx]
    per = baseline_mse(masks_of(train_ds)[tr], train_ds.angles_deg[tr], test_masks, test_angles, seed)
    preds = []
    for s in range(0, len(test_idx), 8):
        preds.append(sm.render_images(test_angles[s : s + 8], n_samples).detach().cpu().numpy())
    pred = np.concatenate(preds)
    per["OM"] = ((pred - test_masks.astype(np.float32)) ** 2).mean(axis=(1, 2))
    return Evaluation(per, mask_iou(pred > 0.5, test_masks), pred)
