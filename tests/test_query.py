"""The volume query (plain and coarse-to-fine), the end-effector estimate and the 3D metrics."""

import numpy as np
import pytest
import torch

from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.query import (
    RayRead,
    Volume,
    VolumeConfig,
    chamfer_mm,
    end_effector_world,
    true_occupancy,
    volume_query,
    voxel_iou,
)
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry


def _ball_model(small_dataset, centre_virtual, radius_m=0.04):
    """A self-model whose body is an analytic ball in X' (occupancy 0.25 inside, 0 outside)."""
    sm = SelfModel(FFKSM(ModelConfig().for_robot(small_dataset.robot)), ViewGeometry.from_dataset(small_dataset))
    centre = torch.tensor(centre_virtual, dtype=torch.float32)

    def ball_points(X_virtual, image_bias):
        inside = ((X_virtual - centre).norm(dim=-1) < radius_m).float()
        return 0.25 * inside + 0.0 * image_bias[:, None, :1].sum(-1), torch.where(
            inside > 0, torch.tensor(30.0), torch.tensor(-1.0)
        )

    sm.model.points = ball_points
    return sm


def test_fast_volume_query_finds_the_same_occupied_points(small_dataset):
    sm = _ball_model(small_dataset, [0.05, 0.0, 0.18])
    for angles in ([10.0, 20.0, 0.0, 0.0], [-40.0, 60.0, 30.0, -20.0]):
        plain = volume_query(sm, angles, VolumeConfig(threshold=0.1), fast=False)
        fast = volume_query(sm, angles, VolumeConfig(threshold=0.1), fast=True)
        assert plain.occupied.sum() > 50  # the ball is in view and sampled
        np.testing.assert_array_equal(fast.occupied, plain.occupied)
        assert fast.queried_rays.sum() < 0.5 * plain.queried_rays.sum()  # and it skipped most rays


@pytest.mark.parametrize("renderer", ["om", "om_clip"])
def test_a_volume_renders_the_image_its_model_renders(small_dataset, renderer):
    sm = _ball_model(small_dataset, [0.05, 0.0, 0.18], radius_m=0.06)
    sm.renderer = renderer
    angles = [10.0, 20.0, 0.0, 0.0]
    with torch.no_grad():
        image = sm.render_images(np.array([angles]), fast=False)[0].numpy().reshape(-1)
    pixels = volume_query(sm, angles, VolumeConfig(threshold=0.1), fast=False).rendered()
    np.testing.assert_allclose(pixels, image, atol=1e-5)
    assert (image > 1).any() if renderer == "om" else image.max() == pytest.approx(1.0)  # the ball is thick enough to clip


def test_end_effector_is_the_centre_of_the_occupied_ball(small_dataset):
    """The ball sits at X' = c; in the world it is at J + R(A0, A1) c (closed form)."""
    from ffksm_lite.robot.transforms import rot_axis

    c = np.array([0.05, 0.0, 0.18])
    sm = _ball_model(small_dataset, c)
    g = sm.geometry
    for a0, a1 in ((0.0, 0.0), (30.0, -45.0)):
        est = end_effector_world(sm, [a0, a1, 10.0, 10.0], VolumeConfig(threshold=0.1))
        R = rot_axis(g.yaw_axis_world, np.radians(a0)) @ rot_axis(g.pitch_axis_world, np.radians(a1))
        expected = g.J_world + R @ c
        assert np.linalg.norm(est - expected) < 0.006  # within the spacing of the query points


def test_nan_angles_are_refused(small_dataset):
    sm = _ball_model(small_dataset, [0.05, 0.0, 0.18])
    with pytest.raises(ValueError, match="finite"):
        volume_query(sm, [0.0, np.nan, 0.0, 0.0])


def test_true_occupancy_of_the_query_points_matches_the_simulators_mask(small_dataset):
    """Rays whose query points hit the true moving body are (almost) the pixels of the exact mask."""
    from ffksm_lite.robot.body import RobotBody

    sm = _ball_model(small_dataset, [0.0, 0.0, 0.0])
    ds = small_dataset
    i = int(ds.indices("train")[0])
    v = volume_query(sm, ds.angles_deg[i], VolumeConfig(n_samples=128), fast=False)
    truth = true_occupancy(RobotBody(ds.robot), v.points_world, ds.angles_deg[i], ds.robot.moving_links)
    seen = truth.any(axis=1).reshape(ds.image_shape)
    inter = (seen & ds.gt_body[i]).sum()
    assert inter / (seen | ds.gt_body[i]).sum() > 0.85


def test_metrics_closed_forms():
    a = np.zeros((10, 10), bool)
    b = np.zeros((10, 10), bool)
    a[:4], b[2:6] = True, True
    assert voxel_iou(a, b) == pytest.approx(20 / 60)
    assert voxel_iou(a & False, b & False) == 1.0
    p = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    q = np.array([[0.0, 0.0, 0.0]])
    # p->q: (0 + 10 mm) / 2 = 5 mm; q->p: 0 mm; symmetric mean 2.5 mm
    assert chamfer_mm(p, q) == pytest.approx(2.5)
    assert chamfer_mm(p, q[:0]) == float("inf")


def test_end_effector_model_uses_the_models_own_occupancy_and_is_differentiable(small_dataset):
    """Its cached-feature occupancy equals SelfModel.occupancy; its gradient matches finite differences."""
    from ffksm_lite.selfmodel.model import ModelConfig
    from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel

    torch.manual_seed(2)
    sm = SelfModel(
        FFKSM(ModelConfig(init_density_bias=1.0).for_robot(small_dataset.robot)), ViewGeometry.from_dataset(small_dataset)
    )
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=0.3))
    X_virtual = ee.coarse[::50]
    a23 = torch.tensor([0.3, -0.5])
    with torch.no_grad():
        cached = ee._occupancy(ee._features(X_virtual), a23)
        plain = sm.occupancy((sm.J + X_virtual)[None], torch.tensor([[0.0, 0.0, 0.3, -0.5]]))[0]  # A0 = A1 = 0: X = J + X'
    torch.testing.assert_close(cached, plain, atol=1e-5, rtol=1e-4)

    # a compact blob whose centre c(A2, A3) is known: the estimate is J + R(A0, A1) c, and its gradient is right
    def centre(a23):
        return torch.stack([0.1 * torch.cos(a23[0]), 0.1 * torch.sin(a23[0]), 0.15 + 0.05 * a23[1]])

    ee._features = lambda X: X
    ee._occupancy = lambda X, a23: torch.exp(-((X - centre(a23)) ** 2).sum(-1) / 0.02**2)
    ee.coarse_features, ee.fine = ee.coarse, None
    a = torch.tensor([0.2, -0.3, 0.4, 0.1], requires_grad=True)
    e = ee.world(a)
    from ffksm_lite.selfmodel.rays import first_two_joints_rotation

    with torch.no_grad():
        expected = sm.J + first_two_joints_rotation(a[None], sm.yaw_axis, sm.pitch_axis)[0] @ centre(a[2:])
    assert (e.detach() - expected).norm() < 1e-3
    e.sum().backward()
    fd = []
    for j in range(4):
        d = torch.zeros(4)
        d[j] = 1e-3
        with torch.no_grad():
            fd.append(((ee.world(a + d) - ee.world(a - d)).sum() / 2e-3).item())
    np.testing.assert_allclose(a.grad.numpy(), fd, rtol=0.02, atol=1e-4)
    assert np.abs(fd).max() > 0.01


def test_the_read_along_each_ray_keeps_the_samples_near_its_peak_where_the_pixel_shows_the_body():
    occupancy = np.array(
        [
            [0.2, 0.2, 0.2, 0.2, 0.2],  # a thick chord: low everywhere, the pixel full
            [0.0, 0.9, 0.1, 0.0, 0.0],  # a thin one: one high sample
            [0.05, 0.3, 0.05, 0.0, 0.0],  # a faint ray, its pixel 0.4: no body there
        ],
        np.float32,
    )
    v = Volume(occupancy, np.zeros((3, 5, 3)), np.ones(3, bool), 0.25, np.ones(3, np.float32))
    by_ray = RayRead(ray_fraction=0.5, pixel_threshold=0.7).occupied(v)
    np.testing.assert_array_equal(by_ray, [[1, 1, 1, 1, 1], [0, 1, 0, 0, 0], [0, 0, 0, 0, 0]])
    # one threshold cannot say the same: the thick chord's samples lie below the faint ray's peak
    np.testing.assert_array_equal(v.occupied, [[0, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 1, 0, 0, 0]])
    with pytest.raises(ValueError, match="ray_fraction"):
        RayRead(ray_fraction=0.0)
    with pytest.raises(ValueError, match="pixel_threshold"):
        RayRead(pixel_threshold=1.0)


def test_the_chosen_ray_read_scores_in_evaluate_3d_what_it_scored_when_chosen(small_dataset):
    from ffksm_lite.selfmodel.evaluate import choose_ray_read, evaluate_3d

    sm = _ball_model(small_dataset, [0.05, 0.0, 0.18], radius_m=0.06)
    poses = np.arange(2)
    read, by_read = choose_ray_read(sm, small_dataset, poses, fractions=(0.3, 0.9), pixel_thresholds=(0.2, 0.6))
    assert set(by_read) == {"0.3/0.2", "0.3/0.6", "0.9/0.2", "0.9/0.6"}
    assert by_read[f"{read.ray_fraction:g}/{read.pixel_threshold:g}"] == max(by_read.values())
    scored = evaluate_3d(sm, small_dataset, poses, 0.1, ray_read=read).summary()
    assert scored["voxel_iou"]["mean"] == pytest.approx(max(by_read.values()))
    assert scored["ray_read"] == read.to_dict()
