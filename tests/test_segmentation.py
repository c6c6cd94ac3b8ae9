"""The paper's colour segmentation, scored against pybullet's exact masks."""

import numpy as np
import pytest

from ffksm_lite.collection.segment import (
    SegmentConfig,
    mask_iou,
    median_background,
    median_unpainted_background,
    resize_frames,
    segment_body,
    segment_ee,
    segment_frames,
)


def test_iou_against_the_exact_masks(small_dataset):
    """Body IoU >= 0.95 and end-effector IoU >= 0.90 with the paper's thresholds (issue target)."""
    ds = small_dataset
    assert mask_iou(ds.body_mask, ds.gt_body).mean() >= 0.95
    has_ee = ds.gt_ee.any(axis=(1, 2)) | ds.ee_mask.any(axis=(1, 2))
    assert has_ee.sum() > 30
    assert mask_iou(ds.ee_mask[has_ee], ds.gt_ee[has_ee]).mean() >= 0.90


def test_the_literal_median_loses_the_pixels_the_arm_covers_most_of_the_time(small_dataset):
    ds = small_dataset
    _, body_literal, _ = segment_frames(ds.rgb, SegmentConfig(background="median"))
    literal = mask_iou(body_literal, ds.gt_body).mean()
    robust = mask_iou(ds.body_mask, ds.gt_body).mean()
    assert literal < robust - 0.05
    missed = ds.gt_body & ~body_literal
    J_px = np.array([49.5, 49.0])  # J projects near the image centre
    rows, cols = np.nonzero(missed.any(0))
    assert np.median(np.hypot(rows - J_px[1], cols - J_px[0])) < 15  # the losses sit around J


def _reference_body(frames, background, thr):
    return np.abs(frames.astype(np.float64) / 255 - background).max(-1) > thr


def test_integer_rules_equal_the_float_formulas(rng):
    frames = rng.integers(0, 256, (20, 16, 12, 3), dtype=np.uint8)
    bg = rng.uniform(0, 1, (16, 12, 3)).astype(np.float32)
    for thr in (0.15, 0.3):
        np.testing.assert_array_equal(segment_body(frames, bg, thr), _reference_body(frames, bg.astype(np.float64), thr))
    d = np.linalg.norm(frames / 255.0 - [0.0, 0.0, 1.0], axis=-1)
    np.testing.assert_array_equal(segment_ee(frames, 0.4), d < 0.4)


def test_median_backgrounds_on_a_synthetic_video():
    """A static grey scene; a black square that sits on the left 70% of the time and moves elsewhere."""
    n, H, W = 50, 20, 20
    frames = np.full((n, H, W, 3), 200, np.uint8)
    for t in range(n):
        x = 2 if t < 35 else 2 + (t - 35)
        frames[t, 5:9, x : x + 4] = 10
    cfg = SegmentConfig()
    plain = median_background(frames)
    robust = median_unpainted_background(frames, cfg)
    assert plain[6, 3].max() < 0.1  # covered most of the time: the plain median turns black there
    np.testing.assert_allclose(robust[6, 3], 200 / 255, atol=1e-6)
    np.testing.assert_allclose(robust[15, 15], 200 / 255, atol=1e-6)
    body = segment_body(frames, robust, cfg.body_threshold)
    assert body[0, 6, 3] and not body[0, 15, 15]


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="RGB"):
        segment_ee(np.zeros((2, 5, 5)))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        segment_ee(np.full((1, 4, 4, 3), 1.5))
    with pytest.raises(ValueError, match="differ in size"):
        segment_body(np.zeros((1, 4, 4, 3), np.uint8), np.zeros((5, 5, 3)))
    with pytest.raises(ValueError, match="background"):
        SegmentConfig(background="mean")


def test_resize_frames():
    frames = np.zeros((2, 200, 200, 3), np.uint8)
    frames[:, :100] = 255
    small = resize_frames(frames, 100, 100)
    assert small.shape == (2, 100, 100, 3) and small[0, 10, 10, 0] == 255 and small[0, 90, 10, 0] == 0
