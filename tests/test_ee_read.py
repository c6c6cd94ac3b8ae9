"""The end-effector read's threshold: the least median error on validation poses among the
thresholds that lose the end effector at the fewest poses, and a shipped model without one named."""

from types import SimpleNamespace

import numpy as np
import pytest

from ffksm_lite.selfmodel import ee_read
from ffksm_lite.selfmodel.ee_read import choose_ee_threshold, shipped_ee_threshold


def _errors_by_threshold(table):
    """A stand-in for end_effector_errors_mm that returns ``table[threshold]`` at the poses asked."""

    def errors(sm_ee, ds, indices, threshold):
        return np.asarray(table[threshold], dtype=float)[: len(indices)]

    return errors


def test_the_threshold_with_the_least_median_error_is_chosen_and_each_recorded(monkeypatch):
    table = {0.0: [3.0, 4.0, 9.0], 0.1: [2.0, 5.0, 5.0], 0.2: [6.0, 6.0, 6.0]}
    monkeypatch.setattr(ee_read, "end_effector_errors_mm", _errors_by_threshold(table))
    chosen, entry = choose_ee_threshold(None, SimpleNamespace(path="ds"), np.arange(3), thresholds=(0.0, 0.1, 0.2))
    assert chosen == 0.0  # median 4 against 5 and 6, though its mean (5.3) is above that of 0.1 (4.0)
    assert entry["chosen"] == 0.0 and entry["val_poses"] == 3
    assert entry["val_median_mm"] == {"0": 4.0, "0.1": 5.0, "0.2": 6.0}
    assert entry["val_p90_mm"]["0"] == pytest.approx(np.percentile([3.0, 4.0, 9.0], 90))


def test_a_threshold_that_loses_the_end_effector_at_more_poses_is_not_chosen(monkeypatch):
    table = {0.0: [5.0, 5.0], 0.3: [1.0, np.nan]}
    monkeypatch.setattr(ee_read, "end_effector_errors_mm", _errors_by_threshold(table))
    chosen, entry = choose_ee_threshold(None, SimpleNamespace(path="ds"), np.arange(2), thresholds=(0.0, 0.3))
    assert chosen == 0.0 and entry["val_median_mm"]["0.3"] == 1.0 and entry["val_lost"] == {"0": 0, "0.3": 1}


def test_a_barely_trained_model_that_loses_a_pose_at_every_threshold_still_gets_a_read(monkeypatch):
    table = {0.0: [6.0, 2.0, np.nan], 0.1: [1.0, np.nan, np.nan], 0.2: [4.0, 3.0, np.nan]}
    monkeypatch.setattr(ee_read, "end_effector_errors_mm", _errors_by_threshold(table))
    chosen, entry = choose_ee_threshold(None, SimpleNamespace(path="ds"), np.arange(3), thresholds=(0.0, 0.1, 0.2))
    assert chosen == 0.2  # of the two that lose one pose, the lower median (3.5 against 4); 0.1 loses two
    assert entry["val_lost"] == {"0": 1, "0.1": 2, "0.2": 1}


def test_a_model_that_finds_its_end_effector_nowhere_is_read_whole_with_a_warning(monkeypatch, caplog):
    monkeypatch.setattr(ee_read, "end_effector_errors_mm", _errors_by_threshold({0.0: [np.nan], 0.5: [np.nan]}))
    chosen, entry = choose_ee_threshold(None, SimpleNamespace(path="ds"), np.arange(1), thresholds=(0.5, 0.0))
    assert chosen == 0.0 and entry["val_lost"] == {"0.5": 1, "0": 1} and entry["val_median_mm"]["0"] is None
    assert "nothing occupied at any of the 1 validation poses" in caplog.text


def test_no_poses_is_one_clear_error():
    with pytest.raises(ValueError, match="no poses"):
        choose_ee_threshold(None, SimpleNamespace(path="ds"), np.arange(0))


def test_a_shipped_model_without_an_end_effector_read_is_named_with_the_command_that_adds_it():
    assert shipped_ee_threshold({"ee_read": {"chosen": 0.02}}) == 0.02
    with pytest.raises(ValueError, match=r"arm2_ee: .*no end-effector read.*ship arm2_ee --rescore"):
        shipped_ee_threshold({"occupancy_threshold": {"chosen": 0.14}})


def test_the_shipped_end_effector_model_records_its_read():
    from ffksm_lite.selfmodel.shipped import load_shipped

    _, metrics = load_shipped("arm2_ee")
    read = metrics["ee_read"]
    assert read["chosen"] == shipped_ee_threshold(metrics)
    scored = {float(t): v for t, v in read["val_median_mm"].items() if v is not None}
    assert scored[read["chosen"]] == min(scored.values())


class _Collection(SimpleNamespace):
    """A stand-in for a collected dataset: its path, manifest and number of poses."""

    def __len__(self):
        return self.n


def test_a_shipped_end_effector_read_is_chosen_off_the_grid_on_a_collection_of_its_own(monkeypatch):
    from ffksm_lite.selfmodel import ship
    from ffksm_lite.selfmodel.shipped import recipe

    asked = {}

    def fake_collection(robot, n_samples, root, seed, schedule, progress):
        asked.update(robot=robot, n=n_samples, seed=seed, schedule=schedule)
        return _Collection(path="val", manifest={"files": {"arrays.npz": "abc"}}, n=n_samples)

    monkeypatch.setattr(ship, "simulated_dataset", fake_collection)
    r = recipe("arm2_ee")
    val = ship.ee_validation_set(r, "cache", progress=False)
    assert asked == {"robot": "arm2", "n": r.ee_val_samples, "seed": r.ee_val_seed, "schedule": "offgrid"}
    assert r.ee_val_seed not in (r.train_seed, r.test_seed)  # shares its poses with neither

    monkeypatch.setattr(
        ee_read, "end_effector_errors_mm", _errors_by_threshold({t: [2.0 + t] * 80 for t in ee_read.EE_THRESHOLDS})
    )
    chosen, entry = ship.choose_ee_read(None, val)
    assert (
        chosen == 0.0 and entry["val_poses"] == 80 and entry["val_set"] == {"path": "val", "schedule": "offgrid", "sha256": "abc"}
    )
