"""Ground-truth occupancy: closed forms, meshes, and agreement with pybullet's renderings."""

import numpy as np
import trimesh

from ffksm_lite.robot.body import RobotBody
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.robot.urdf import parse_urdf


def test_ray_casting_the_true_body_reproduces_pybullets_mask(arm2, rng):
    """March every pixel's ray through RobotBody.contains: the first link hit decides the pixel.

    A pixel is "body" when a moving link is hit before any static one (the base can hide the arm),
    which is exactly what pybullet's segmentation mask reports.
    """
    body = RobotBody(arm2)
    static = tuple(n for n in arm2.links if n not in arm2.moving_links)
    depths = np.arange(0.55, 1.45, 0.002)
    with SimBackend(arm2) as sim:
        for _ in range(3):
            q_deg = rng.uniform(-80, 80, 4)
            sim.set_joints_deg(q_deg)
            truth = sim.capture().ground_truth.body_mask
            rows, cols = np.nonzero(truth)  # rays of a box around the silhouette, 4 pixels wider
            r0, r1, c0, c1 = rows.min() - 4, rows.max() + 5, cols.min() - 4, cols.max() + 5
            rr, cc = np.meshgrid(np.arange(max(r0, 0), min(r1, 100)), np.arange(max(c0, 0), min(c1, 100)), indexing="ij")
            o, d = sim.camera.pixel_rays(rr, cc)
            pts = o[:, None, :] + depths[None, :, None] * d[:, None, :]  # (n_rays, n_depths, 3)
            q = np.radians(q_deg)
            first = {}
            for name, links in (("moving", arm2.moving_links), ("static", static)):
                hit = body.contains(pts.reshape(-1, 3), q, links=links).reshape(pts.shape[:2])
                first[name] = np.where(hit.any(1), hit.argmax(1), len(depths))
            mask = np.zeros_like(truth)
            mask[rr.ravel(), cc.ravel()] = first["moving"] < first["static"]
            iou = (mask & truth).sum() / (mask | truth).sum()
            assert iou > 0.97, f"ray-cast body IoU {iou:.3f} at {q_deg}"


def test_primitive_containment_closed_forms(arm2):
    body = RobotBody(arm2)
    q = np.zeros(4)
    # points on the upper arm's axis are inside, points far away are not
    J = arm2.J_world
    assert body.contains(J + [[0, 0, 0.05], [0, 0, 0.12]], q).all()
    assert not body.contains(J + [[0.2, 0, 0.05], [0, 0, 0.6]], q).any()
    # the turntable is a cylinder of radius 0.032: in at 0.03 m, out at 0.034 m
    z = 0.085
    assert body.contains([[0.03, 0, z]], q)[0] and not body.contains([[0.034, 0, z]], q)[0]
    # restricting to the end effector
    ee = arm2.ee_position_world(q)
    assert body.contains([ee], q, links=("end_effector",))[0]
    assert not body.contains([J + [0, 0, 0.05]], q, links=("end_effector",))[0]


def test_mesh_geometry_agrees_with_the_primitive(tmp_path, rng):
    """A URDF whose link is a mesh file gives the same occupancy as the same box as a primitive."""
    from ffksm_lite.robot.arms import make_arm

    text = make_arm("arm2").to_urdf()
    trimesh.creation.box(extents=(0.039, 0.039, 0.039)).export(tmp_path / "ee.stl")
    marker = '<box size="0.039 0.039 0.039"/>'
    assert text.count(marker) == 2  # the end effector's visual and collision
    meshed = text.replace(marker, '<mesh filename="ee.stl"/>', 1)
    (tmp_path / "arm.urdf").write_text(meshed)
    from ffksm_lite.robot.urdf import load_urdf

    m_mesh = load_urdf(tmp_path / "arm.urdf", ee_link="end_effector")
    m_box = parse_urdf(text, ee_link="end_effector")
    q = rng.uniform(-1, 1, 4)
    pts = m_box.ee_position_world(q) + rng.uniform(-0.03, 0.03, (2000, 3))
    a = RobotBody(m_mesh).contains(pts, q, links=("end_effector",))
    b = RobotBody(m_box).contains(pts, q, links=("end_effector",))
    assert a.sum() > 100 and (a == b).mean() > 0.995
    np.testing.assert_allclose(m_mesh.ee_position_world(q), m_box.ee_position_world(q), atol=1e-6)


def test_surface_samples_lie_on_the_body(arm2, rng):
    q = np.radians([30, -20, 45, 10])
    pts = RobotBody(arm2).sample_surface(q, 500, rng)
    assert pts.shape == (500, 3)
    m = RobotBody(arm2).mesh(q)
    assert np.abs(trimesh.proximity.signed_distance(m, pts[:50])).max() < 1e-6
