"""The evaluation protocol against hand-computed cases: nearest neighbours, overlap with training,
the baselines, both truths, 3D metrics and where thresholds are chosen."""

from pathlib import Path

import numpy as np
import pytest
import torch

from ffksm_lite.collection.babble import BabbleSchedule, UniformSchedule, make_schedule
from ffksm_lite.collection.dataset import SPLITS, Dataset
from ffksm_lite.selfmodel.evaluate import (
    OverlappingTestSetError,
    baseline_mse,
    evaluate_model,
    nearest_neighbour_images,
    nearest_pose_distance_deg,
    training_overlap,
)
from ffksm_lite.selfmodel.query import RayRead, chamfer_mm, voxel_iou

TRAIN_DEG = np.array([[0.0, 0, 0, 0], [10, 0, 0, 0], [0, 20, 0, 0], [0, 0, 30, 0]])


def test_nearest_neighbour_of_known_poses():
    query = np.array([[9.0, 1, 0, 0], [1, 15, 0, 0], [0, 0, 0, 0], [0, 0, 40, 0]])
    np.testing.assert_array_equal(nearest_neighbour_images(TRAIN_DEG, query), [1, 2, 0, 3])


def test_overlap_distance_is_the_largest_joint_difference():
    query = np.array([[0.3, -0.2, 0.1, 0.4], [10.0, 0, 0, 3.0], [5, 5, 5, 5]])
    d = nearest_pose_distance_deg(TRAIN_DEG, query)
    np.testing.assert_allclose(d, [0.4, 3.0, 5.0])
    ov = training_overlap(TRAIN_DEG, query)
    assert ov["within_tol"] == 1 and ov["min_deg"] == pytest.approx(0.4) and ov["median_deg"] == pytest.approx(3.0)
    assert ov["share_within_tol"] == pytest.approx(1 / 3) and ov["n_train"] == 4 and ov["n_test"] == 3
    # 0.5 degree on every joint overlaps; 0.51 on one joint does not
    assert training_overlap(TRAIN_DEG, [[0.5, 0.5, 0.5, 0.5]])["within_tol"] == 1
    assert training_overlap(TRAIN_DEG, [[0.51, 0, 0, 0]])["within_tol"] == 0


def test_baselines_by_hand():
    train = np.zeros((3, 2, 2), bool)
    train[0, 0, 0] = train[1, :, 0] = train[2] = True
    test = np.zeros((2, 2, 2), bool)
    test[0, 0, 0] = True  # equals train[0]
    test[1, 1, 1] = True
    train_deg = np.array([[0.0, 0, 0, 0], [50, 0, 0, 0], [90, 0, 0, 0]])
    test_deg = np.array([[1.0, 0, 0, 0], [85, 0, 0, 0]])
    per = baseline_mse(train, train_deg, test, test_deg, seed=3)
    np.testing.assert_allclose(per["black"], [0.25, 0.25])
    np.testing.assert_allclose(per["NN"], [0.0, 0.75])  # NN of the second is train[2] (all on): 3 of 4 pixels wrong
    rs = np.random.default_rng(3).integers(0, 3, 2)
    np.testing.assert_allclose(per["RS"], [(train[rs[k]] != test[k]).mean() for k in range(2)])


class _Fixed:
    """A stand-in self-model whose renderings are given per pose (by its first joint angle)."""

    def __init__(self, images_by_a0: dict[float, np.ndarray]):
        self.images = images_by_a0

    def render_images(self, angles_deg, n_samples=64):
        return torch.from_numpy(np.stack([self.images[float(a[0])] for a in angles_deg]).astype(np.float32))


def _dataset(angles_deg, split, segmented, exact=None, cls=Dataset) -> Dataset:
    n = len(angles_deg)
    return cls(
        path=Path(f"/virtual/{n}"),
        manifest={},
        angles_deg=np.asarray(angles_deg, float),
        angles_cmd_deg=np.asarray(angles_deg, float),
        rgb=np.zeros((n, 2, 2, 3), np.uint8),
        split=np.array([SPLITS[s] for s in split]),
        command_index=np.arange(n),
        collisions_cmd_deg=np.zeros((0, 4)),
        gt_body=exact,
        body_mask=segmented,
    )


@pytest.fixture
def stand_in_setup(monkeypatch):
    """The stand-in model and datasets below have no camera or robot; their setup is taken as matching
    (the setup check itself is tested in tests/test_reliability.py)."""
    from ffksm_lite.selfmodel import evaluate

    monkeypatch.setattr(evaluate, "require_same_setup", lambda *a, **k: {})


def test_evaluate_model_scores_both_truths_and_refuses_an_overlapping_test_set(stand_in_setup):
    seg = np.zeros((3, 2, 2), bool)
    seg[:, 0, 0] = True
    exact = seg.copy()
    exact[:, 0, 1] = True  # the exact silhouettes have one more pixel than the segmented ones
    train = _dataset([[0, 0, 0, 0], [40, 0, 0, 0], [80, 0, 0, 0]], ["train", "train", "val"], seg, exact)
    pred = np.array([[1.0, 0.5], [0.0, 0.0]])
    sm = _Fixed({20.0: pred, 60.0: pred})
    test = _dataset([[20, 0, 0, 0], [60, 0, 0, 0]], ["test", "test"], seg[:2], exact[:2])
    s = evaluate_model(sm, train, test, split=None).summary()
    assert s["OM"]["mean"] == pytest.approx(0.25 * 0.25)  # one pixel off by 0.5 against the segmented masks
    assert s["exact"]["OM"]["mean"] == pytest.approx(0.25 * 0.25)  # the same pixel, off by 0.5 the other way
    assert s["NN"]["mean"] == 0.0 and s["exact"]["NN"]["mean"] == pytest.approx(0.25)  # NN copies a segmented image
    assert s["overlap"]["within_tol"] == 0 and s["overlap"]["min_deg"] == pytest.approx(20.0)
    assert s["overlap"]["n_train"] == 3  # train and validation poses count as seen

    near = _dataset([[80.3, 0, 0, 0], [60, 0, 0, 0]], ["test", "test"], seg[:2], exact[:2])
    sm.images[80.3] = pred
    with pytest.raises(OverlappingTestSetError, match="1 of 2 test poses lie within 0.5 deg"):
        evaluate_model(sm, train, near, split=None)
    assert evaluate_model(sm, train, near, split=None, allow_overlap=True).summary()["overlap"]["within_tol"] == 1
    # the validation split of the training set itself is scored against its train poses only
    sm.images[80.0] = pred
    val = evaluate_model(sm, train, train, split="val").summary()
    assert val["overlap"]["n_train"] == 2 and val["overlap"]["min_deg"] == pytest.approx(40.0)


def test_a_rig_dataset_without_exact_masks_is_scored_on_its_segmented_ones(stand_in_setup):
    seg = np.ones((2, 2, 2), bool)
    ds = _dataset([[0, 0, 0, 0], [30, 0, 0, 0]], ["train", "test"], seg)
    s = evaluate_model(_Fixed({30.0: np.ones((2, 2))}), ds, ds).summary()
    assert "exact" not in s and s["OM"]["mean"] == 0.0


def test_voxel_iou_and_chamfer_on_known_shapes():
    a = np.zeros(10, bool)
    b = np.zeros(10, bool)
    a[:4], b[2:6] = True, True
    assert voxel_iou(a, b) == pytest.approx(2 / 6)
    assert voxel_iou(np.zeros(3, bool), np.zeros(3, bool)) == 1.0
    p = np.array([[0.0, 0, 0], [0.01, 0, 0]])
    q = p + [0, 0.002, 0]  # every nearest neighbour 2 mm away
    assert chamfer_mm(p, q) == pytest.approx(2.0)
    assert chamfer_mm(p, p[:0]) == float("inf")


def test_the_shipped_threshold_and_ray_read_are_chosen_on_validation_poses_only(monkeypatch):
    from ffksm_lite.selfmodel import ship, shipped

    seen = {}

    def spy(sm, ds, indices, links=None):
        seen["indices"] = np.asarray(indices)
        return 0.1, {0.1: 0.5}

    monkeypatch.setattr(ship, "choose_occupancy_threshold", spy)

    class _Robot:
        moving_links, ee_link = ("a", "b"), "b"

    class _WithRobot(Dataset):
        robot = _Robot()

    ds = _dataset(np.zeros((30, 4)), ["train"] * 10 + ["val"] * 10 + ["test"] * 10, np.zeros((30, 2, 2), bool), cls=_WithRobot)
    ship.choose_threshold(None, ds, shipped.RECIPES["arm2_body"])
    assert len(seen["indices"]) and set(seen["indices"]) <= set(ds.indices("val"))

    def spy_read(sm, ds, indices, links=None):
        seen["read_indices"] = np.asarray(indices)
        return RayRead(), {"0.5/0.7": 0.5}

    monkeypatch.setattr(ship, "choose_ray_read", spy_read)
    read, entry = ship.choose_read(None, ds, shipped.RECIPES["arm2_body"])
    assert entry["chosen"] == read.to_dict() and entry["val_poses"] == len(seen["read_indices"])
    assert set(seen["read_indices"]) <= set(ds.indices("val"))


def test_uniform_schedule_is_off_grid_seeded_and_resumable():
    limits = np.array([[-90.0, 90.0]] * 4)
    u = UniformSchedule(limits, seed=5)
    cmds = np.array([u.command(k) for k in range(500)])
    assert np.all(cmds >= -90) and np.all(cmds <= 90)
    np.testing.assert_array_equal(UniformSchedule(limits, seed=5).command(321), cmds[321])  # a pure function of (seed, k)
    assert not np.allclose(UniformSchedule(limits, seed=6).command(0), cmds[0])
    # every command is at least 2 deg (on some joint) from every grid point, so a pose captured
    # within 0.5 deg of it stays 1.5 deg away, and so more than 0.5 deg from any grid-babbled pose
    assert np.all(np.abs(cmds - 9.0 * np.round(cmds / 9.0)).max(axis=1) >= 2.0)
    grid = np.array([BabbleSchedule(limits, 9.0, seed=0).command(k) for k in range(2000)])
    jitter = np.random.default_rng(1).uniform(-0.5, 0.5, grid.shape)
    captured = cmds + np.random.default_rng(2).uniform(-0.5, 0.5, cmds.shape)
    assert nearest_pose_distance_deg(grid + jitter, captured).min() > 0.5
    assert isinstance(make_schedule("offgrid", limits, 9.0, 0, 100), UniformSchedule)
    with pytest.raises(ValueError, match="min_grid_distance_deg"):
        UniformSchedule(limits, min_grid_distance_deg=5.0)
    with pytest.raises(ValueError, match="unknown schedule"):
        make_schedule("spiral", limits, 9.0, 0, 100)
