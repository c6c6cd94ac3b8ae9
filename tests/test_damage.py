"""Damage detection's statistics against closed forms."""

import numpy as np
import pytest

from ffksm_lite.tasks.detection import alarms, choose_persistence, detect, roc_auc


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
    r = detect(stream, damage_frame=4, threshold_divergence=val)
    assert r.threshold == pytest.approx(0.995)
    assert r.false_alarms_before == 1 and r.detected_frame == 6 and r.delay_frames == 2
    with pytest.raises(ValueError, match="inside the stream"):
        detect(stream, 0, val)


def test_damage_is_detected_only_soon_after_it_and_with_few_false_alarms():
    val = np.linspace(0.0, 1.0, 1001)
    quiet, loud = np.full(100, 0.1), np.full(10, 2.0)
    assert detect(np.concatenate([quiet, loud]), 100, val).detected
    late = np.concatenate([quiet, np.full(6, 0.1), loud])  # the first alarm 6 frames after the damage
    assert not detect(late, 100, val, max_delay_frames=5).detected and detect(late, 100, val, max_delay_frames=6).detected
    always = np.full(110, 2.0)  # an alarm every frame raises "finds" the damage at once: no detection
    r = detect(always, 100, val)
    assert r.delay_frames == 0 and r.false_alarm_share == 1.0 and not r.detected
    two = np.concatenate([quiet[:98], [2.0, 2.0], loud])  # 2 of 100 undamaged frames: the 2% allowed
    assert detect(two, 100, val).detected and not detect(two, 100, val, max_false_alarm_share=0.01).detected
    assert detect(two, 100, val).to_dict()["detected"] is True


def test_an_alarm_needs_its_run_of_frames_above_the_threshold():
    s = np.array([2.0, 0.0, 2.0, 2.0, 0.0, 2.0, 2.0, 2.0])
    np.testing.assert_array_equal(alarms(s, 1.0, 1), s > 1)
    np.testing.assert_array_equal(alarms(s, 1.0, 2), [0, 0, 0, 1, 0, 0, 1, 1])
    np.testing.assert_array_equal(alarms(s, 1.0, 3), [0, 0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(ValueError, match="persistence_frames"):
        alarms(s, 1.0, 0)


def test_persistence_silences_lone_false_alarms_and_is_chosen_on_the_selection_stream():
    val = np.linspace(0.0, 1.0, 1001)
    quiet = np.full(100, 0.1)
    quiet[::20] = 2.0  # 5 lone undamaged frames over the threshold: 5% false alarms at one frame
    stream = np.concatenate([quiet, np.full(10, 2.0)])
    one, two = detect(stream, 100, val), detect(stream, 100, val, persistence_frames=2)
    assert one.false_alarms_before == 5 and not one.detected
    assert two.false_alarms_before == 0 and two.delay_frames == 1 and two.detected
    assert two.to_dict()["persistence_frames"] == 2
    assert choose_persistence(stream, 100, val) == 2  # the smallest candidate that detects
    assert choose_persistence(np.concatenate([np.full(100, 0.1), np.full(10, 2.0)]), 100, val) == 1
    never = np.concatenate([np.full(100, 2.0), np.full(10, 2.0)])  # every frame alarms: none detects
    assert choose_persistence(never, 100, val, candidates=(1, 2, 4)) == 4
    with pytest.raises(ValueError, match="candidates"):
        choose_persistence(stream, 100, val, candidates=(0, 1))


def test_alarm_persistence_longer_than_the_allowed_delay_is_refused():
    from ffksm_lite.tasks.damage import DamageConfig

    with pytest.raises(ValueError, match="alarm_persistence"):
        DamageConfig(detect_within_frames=1, alarm_persistence=(1, 3))


def test_the_detection_sets_share_no_frame_and_miss_every_fine_tuning_set():
    from types import SimpleNamespace

    from ffksm_lite.book.profiles import get_profile
    from ffksm_lite.tasks.damage import DetectionSets

    for profile in ("ci", "book", "paper"):
        cfg = get_profile(profile).damage
        n = cfg.stream_frames
        n_test = round(cfg.damaged_samples / 6)
        n_val = round((cfg.damaged_samples - n_test) * 0.2)
        split = {"val": np.arange(n_val), "train": np.arange(n_val, cfg.damaged_samples - n_test)}
        damaged = SimpleNamespace(indices=split.get)
        sets = DetectionSets.of(np.zeros(3 * n), damaged, np.zeros(n), n)
        undamaged = [set(sets.threshold), set(sets.selection_undamaged), set(sets.stream_undamaged)]
        assert all(len(u) == n for u in undamaged) and not (undamaged[0] & undamaged[1] or undamaged[0] & undamaged[2])
        assert not undamaged[1] & undamaged[2] and len(sets.stream_damaged) == n
        curves = split["val"][: cfg.eval_images]  # what the fine-tuning curves score
        assert len(sets.selection_damaged) == n and set(sets.selection_damaged).isdisjoint(curves), profile
        assert set(sets.selection_damaged).isdisjoint(split["train"]), profile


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


def test_a_fine_tune_lives_in_a_folder_named_by_the_checkpoint_it_starts_from(tmp_path):
    from ffksm_lite.tasks.damage import fine_tune_folder

    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    a.write_bytes(b"one model")
    b.write_bytes(b"another model")
    assert fine_tune_folder(tmp_path, "ee_n1000", a) == fine_tune_folder(tmp_path, "ee_n1000", a)
    assert fine_tune_folder(tmp_path, "ee_n1000", a) != fine_tune_folder(tmp_path, "ee_n1000", b)  # a changed model starts afresh
    assert fine_tune_folder(tmp_path, "ee_n1000", a).parent == tmp_path / "recovery"
