"""Transforms against closed forms and against pybullet's own conversions and link poses."""

import numpy as np
import pybullet
import pytest

from ffksm_lite.robot import transforms as tf
from ffksm_lite.robot.sim import SimBackend


def test_rotations_are_orthonormal_and_right_handed(rng):
    for _ in range(20):
        for R in (
            tf.rot_x(rng.normal()),
            tf.rot_y(rng.normal()),
            tf.rot_z(rng.normal()),
            tf.rot_axis(rng.normal(size=3), rng.normal()),
        ):
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(tf.rot_z(np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(tf.rot_axis([0, 0, 2], 0.3), tf.rot_z(0.3), atol=1e-12)


def test_rpy_and_quaternions_agree_with_pybullet(rng):
    for _ in range(50):
        rpy = rng.uniform(-np.pi, np.pi, 3)
        q = pybullet.getQuaternionFromEuler(rpy.tolist())
        R_pb = np.array(pybullet.getMatrixFromQuaternion(q)).reshape(3, 3)
        np.testing.assert_allclose(tf.rpy_to_matrix(rpy), R_pb, atol=1e-9)
        np.testing.assert_allclose(tf.quat_to_matrix(q), R_pb, atol=1e-9)
        q2 = tf.matrix_to_quat(R_pb)
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9


def test_invert_and_apply(rng):
    T = tf.make_T(tf.rot_axis(rng.normal(size=3), 1.1), rng.normal(size=3))
    X = rng.normal(size=(7, 3))
    np.testing.assert_allclose(tf.apply_T(tf.invert_T(T), tf.apply_T(T, X)), X, atol=1e-12)
    np.testing.assert_allclose(tf.invert_T(T), np.linalg.inv(T), atol=1e-12)


@pytest.mark.parametrize("arm", ["arm1", "arm2", "arm3"])
def test_virtual_frame_undoes_the_first_two_joints_in_pybullet(arm, rng):
    """A point fixed on the upper arm has the same X' whatever A0 and A1 are (pybullet's poses)."""
    from ffksm_lite.robot.arms import load_robot

    robot = load_robot(arm)
    P_link = np.array([0.01, -0.02, 0.09])  # a point on the upper arm, in its link frame
    with SimBackend(robot) as sim:
        sim.set_joints_deg([0, 0, 0, 0])
        T0 = sim.link_world_pose("upper_arm")
        X_ref = tf.apply_T(T0, P_link) - robot.J_world  # at A0 = A1 = 0, X' = X - J
        for _ in range(10):
            q_deg = rng.uniform(-90, 90, 4)
            sim.set_joints_deg(q_deg)
            X_world = tf.apply_T(sim.link_world_pose("upper_arm"), P_link)
            a0, a1 = np.radians(q_deg[:2])
            X_virtual = tf.world_to_virtual(X_world, a0, a1, robot.J_world, robot.yaw_axis_world, robot.pitch_axis_world)
            np.testing.assert_allclose(X_virtual, X_ref, atol=1e-6)
            np.testing.assert_allclose(
                tf.virtual_to_world(X_virtual, a0, a1, robot.J_world, robot.yaw_axis_world, robot.pitch_axis_world),
                X_world,
                atol=1e-6,
            )


def test_the_papers_literal_order_does_not_match_the_robot(arm2):
    """X' = (R_pitch R_yaw)^-1 (X - J) read literally (yaw applied first) misplaces points."""
    q = np.radians([60.0, 45.0, 0.0, 0.0])
    T = arm2.link_poses(q)["upper_arm"]
    P = tf.apply_T(T, [0.0, 0.0, 0.1])
    right = tf.world_to_virtual(P, q[0], q[1], arm2.J_world)
    literal = (tf.rot_y(q[1]) @ tf.rot_z(q[0])).T @ (P - arm2.J_world)
    np.testing.assert_allclose(right, [0.0, 0.0, 0.1], atol=1e-9)
    assert np.linalg.norm(literal - [0.0, 0.0, 0.1]) > 0.02
