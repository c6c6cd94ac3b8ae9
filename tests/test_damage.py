"""Damage detection's statistics against closed forms."""

import numpy as np
import pytest

from ffksm_lite.tasks.detection import detect, roc_auc


def test_roc_auc_closed_forms():
    assert roc_auc([0, 1, 2], [3, 4]) == 1.0
    assert roc_auc([3, 4], [0, 1, 2]) == 0.0
    assert roc_auc([1, 1], [1, 1]) == 0.5
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, 4000), rng.normal(1, 1, 4000)
    # two unit normals one apart: AUC = Phi(1 / sqrt(2)) = 0.7602
    assert roc_auc(a, b) == pytest.approx(0.7602, abs=0.01)


def test_detection_delay_and_false_alarms():
    val = np.linspace(0.0, 1.0, 1001)  # the 0.995 quantile is 0.995
    stream = np.array([0.1, 0.999, 0.2, 0.3, 0.5, 0.99, 2.0, 3.0])
    r = detect(stream, damage_frame=4, validation_divergence=val)
    assert r.threshold == pytest.approx(0.995)
    assert r.false_alarms_before == 1 and r.detected_frame == 6 and r.delay_frames == 2
    with pytest.raises(ValueError, match="inside the stream"):
        detect(stream, 0, val)


def test_frame_scores_mse_and_pixels_wrong_against_hand_values():
    import torch

    from ffksm_lite.tasks.detection import frame_scores

    pred = np.array([[[0.6, 0.4], [0.0, 1.0]], [[0.5, 0.5], [0.9, 0.1]]], dtype=np.float32)
    masks = np.array([[[1, 0], [0, 1]], [[1, 1], [1, 0]]], dtype=bool)

    class Fixed:  # renders the frames in order, whatever the angles
        def render_images(self, angles_deg):
            return torch.from_numpy(pred[: len(angles_deg)])

    s = frame_scores(Fixed(), np.zeros((2, 4)), masks, batch=2)
    np.testing.assert_allclose(s["mse"], [(0.16 + 0.16 + 0 + 0) / 4, (0.25 + 0.25 + 0.01 + 0.01) / 4], rtol=1e-6)
    np.testing.assert_allclose(s["pixels_wrong"], [0.0, 0.5])  # 0.5 is not above 0.5: two pixels called empty
