"""The pinhole camera against pybullet's own matrices and TinyRenderer's pixels."""

import numpy as np
import pybullet
import pytest

from ffksm_lite.robot.camera import PinholeCamera, look_at
from ffksm_lite.robot.transforms import rot_z


@pytest.fixture
def client():
    cid = pybullet.connect(pybullet.DIRECT)
    yield cid
    pybullet.disconnect(cid)


def _render_seg(cam: PinholeCamera, cid: int) -> np.ndarray:
    _, _, _, _, seg = pybullet.getCameraImage(
        cam.width,
        cam.height,
        cam.pybullet_view_matrix(),
        cam.pybullet_projection_matrix(),
        renderer=pybullet.ER_TINY_RENDERER,
        physicsClientId=cid,
    )
    return np.asarray(seg).reshape(cam.height, cam.width)


def _ray_box_mask(cam: PinholeCamera, centre, half, R) -> np.ndarray:
    """Closed-form silhouette: which pixel rays hit an oriented box (slab test in the box frame)."""
    o, d = cam.pixel_rays()
    o_b, d_b = (o - centre) @ R, d @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o_b) / d_b, (half - o_b) / d_b
    t_near = np.nanmax(np.minimum(t1, t2), axis=1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=1)
    return (t_far >= np.maximum(t_near, 0)).reshape(cam.height, cam.width)


def test_matrices_match_pybullets_own():
    cam = look_at([1.0, 0.2, 0.3], [0.0, 0.0, 0.1], fov_deg=42, width=120, height=90)
    view = pybullet.computeViewMatrix([1.0, 0.2, 0.3], [0.0, 0.0, 0.1], [0, 0, 1])
    proj = pybullet.computeProjectionMatrixFOV(42, 120 / 90, cam.near_m, cam.far_m)
    np.testing.assert_allclose(cam.pybullet_view_matrix(), view, atol=1e-6)
    np.testing.assert_allclose(cam.pybullet_projection_matrix(), proj, atol=1e-6)


def test_target_projects_to_the_principal_point_and_rays_invert_projection(rng):
    cam = look_at([1.0, 0.0, 0.1], [0.0, 0.0, 0.1], width=100, height=100, sampling="centre")
    u, v, z = cam.project(np.array([[0.0, 0.0, 0.1]]))
    assert (u[0], v[0], z[0]) == pytest.approx((49.5, 49.5, 1.0))
    rows, cols = rng.integers(0, 100, 50), rng.integers(0, 100, 50)
    o, d = cam.pixel_rays(rows, cols)
    u, v, _ = cam.project(o + 0.7 * d)
    np.testing.assert_allclose(u, cols, atol=1e-9)
    np.testing.assert_allclose(v, rows, atol=1e-9)


def test_a_known_point_projects_to_the_pixel_where_tinyrenderer_draws_it(client, rng):
    """A small sphere lands in the pixel our camera model predicts (TinyRenderer's sampling)."""
    cam = look_at([1.0, 0.0, 0.1], [0.0, 0.0, 0.1], width=100, height=100)
    vis = pybullet.createVisualShape(pybullet.GEOM_SPHERE, radius=0.006, physicsClientId=client)
    body = pybullet.createMultiBody(0, -1, vis, physicsClientId=client)
    hits = 0
    for _ in range(40):
        p = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3), 0.1 + rng.uniform(-0.3, 0.3)])
        pybullet.resetBasePositionAndOrientation(body, p.tolist(), [0, 0, 0, 1], physicsClientId=client)
        seg = _render_seg(cam, client)
        rows, cols = np.nonzero(seg == body)
        u, v, _ = cam.project(p[None])
        assert abs(cols.mean() - u[0]) < 0.6 and abs(rows.mean() - v[0]) < 0.6
        hits += seg[int(round(v[0])), int(round(u[0]))] == body
    assert hits == 40


def test_rays_reproduce_the_rendered_silhouette_only_with_the_measured_offset(client, rng):
    """Ray-cast masks of boxes match TinyRenderer's with its sampling offset, and worse without."""
    scores = {"tiny_renderer": [], "centre": []}
    for _ in range(6):
        half = rng.uniform(0.02, 0.06, 3)
        centre = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.15, 0.15), 0.1 + rng.uniform(-0.15, 0.15)])
        R = rot_z(rng.uniform(0, np.pi))
        col = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
        from ffksm_lite.robot.transforms import matrix_to_quat

        body = pybullet.createMultiBody(0, -1, col, centre.tolist(), matrix_to_quat(R).tolist(), physicsClientId=client)
        for sampling in scores:
            cam = look_at([1.0, 0.0, 0.1], [0.0, 0.0, 0.1], width=100, height=100, sampling=sampling)
            seg = _render_seg(cam, client) == body
            mask = _ray_box_mask(cam, centre, half, R)
            scores[sampling].append((seg & mask).sum() / (seg | mask).sum())
        pybullet.removeBody(body, physicsClientId=client)
    assert np.mean(scores["tiny_renderer"]) > 0.97
    assert np.mean(scores["centre"]) < np.mean(scores["tiny_renderer"]) - 0.02


def test_dict_round_trip_and_validation():
    cam = look_at([1.0, 0.0, 0.1], [0.0, 0.0, 0.1], width=64, height=48)
    again = PinholeCamera.from_dict(cam.to_dict())
    np.testing.assert_allclose(again.K, cam.K)
    np.testing.assert_allclose(again.T_world_cam, cam.T_world_cam)
    with pytest.raises(ValueError, match="positive"):
        PinholeCamera(0, 10, 1, 1, 0, 0, np.eye(4))
    with pytest.raises(ValueError, match="rigid"):
        PinholeCamera(10, 10, 1, 1, 0, 0, 2 * np.eye(4))
    with pytest.raises(ValueError, match="lacks"):
        PinholeCamera.from_dict({"width": 3})
