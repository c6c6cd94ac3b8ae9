"""Forward kinematics and the arms' geometry against pybullet and the paper's description."""

import numpy as np
import pytest

from ffksm_lite.robot.arms import ArmDimensions, load_robot, make_arm
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.robot.urdf import load_urdf


@pytest.mark.parametrize("arm", ["arm1", "arm2", "arm3"])
def test_fk_matches_pybullet_link_poses(arm, rng):
    robot = load_robot(arm)
    with SimBackend(robot) as sim:
        for _ in range(15):
            q_deg = rng.uniform(-90, 90, 4)
            sim.set_joints_deg(q_deg)
            poses = robot.link_poses(np.radians(q_deg))
            for link, T in poses.items():
                np.testing.assert_allclose(sim.link_world_pose(link), T, atol=1e-6, err_msg=f"{arm} {link} at {q_deg}")


def test_arms_match_the_papers_description():
    arm1, arm2, arm3 = (load_robot(n) for n in ("arm1", "arm2", "arm3"))
    top = arm2.link_poses(np.zeros(4))["end_effector"][2, 3] + ArmDimensions().ee_size_m
    assert top == pytest.approx(0.439, abs=1e-6)
    for r in (arm1, arm2, arm3):
        assert r.joint_names == ("A0_yaw", "A1_pitch", "A2", "A3")
        np.testing.assert_allclose(r.limits_deg, [[-90, 90]] * 4)
        np.testing.assert_allclose(r.yaw_axis_world, [0, 0, 1])
        np.testing.assert_allclose(r.pitch_axis_world, [0, 1, 0])
        np.testing.assert_allclose(r.J_world, [0, 0, 0.10], atol=1e-9)
    # arm1's third motor is turned 90 degrees relative to arm2's
    a2 = {r.name: next(j for j in r.joints if j.name == "A2").axis for r in (arm1, arm2)}
    assert abs(a2["arm1"] @ a2["arm2"]) < 1e-9
    # arm3's bent forearm moves the end effector sideways at zero
    d = arm3.ee_position_world(np.zeros(4)) - arm2.ee_position_world(np.zeros(4))
    assert abs(d[1]) > 0.03
    colors = {g.rgba[:3] for g in arm2.links["end_effector"]}
    assert colors == {(0.05, 0.15, 1.0)}
    assert {g.rgba[:3] for g in arm1.links["end_effector"]} == {(0.06, 0.06, 0.06)}


def test_exported_urdf_loads_with_the_same_kinematics(tmp_path, rng):
    path = make_arm("arm1").write_urdf(tmp_path / "arm1.urdf")
    from_file = load_urdf(path, ee_link="end_effector")
    builtin = load_robot("arm1")
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 4)
        np.testing.assert_allclose(from_file.ee_position_world(q), builtin.ee_position_world(q), atol=1e-9)
    with SimBackend(from_file) as sim:  # pybullet loads the exported file itself
        sim.set_joints_deg([10, 20, 30, 40])
        np.testing.assert_allclose(
            sim.link_world_pose("end_effector"), from_file.link_poses(np.radians([10, 20, 30, 40]))["end_effector"], atol=1e-6
        )


def test_ee_position_projects_onto_the_rendered_end_effector(small_dataset):
    """FK end effector, projected by the camera model, lands on pybullet's end-effector pixels."""
    gaps = small_dataset.ee_projection_gap_px()
    assert len(gaps) > 30
    assert np.median(gaps) < 1.0 and gaps.max() < 3.0  # the cube is about 5 px wide; its centre can be hidden


def test_fk_refuses_bad_angles(arm2):
    with pytest.raises(ValueError, match="finite"):
        arm2.link_poses([0, np.nan, 0, 0])
    with pytest.raises(ValueError, match="4 joint angles"):
        arm2.link_poses([0, 0, 0])
