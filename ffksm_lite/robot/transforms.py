"""Rigid transforms: the one place where rotations and homogeneous matrices are written.

Conventions (used everywhere in ffksm_lite):

* ``T_a_b`` is a 4x4 homogeneous matrix mapping points expressed in frame ``b`` into frame ``a``:
  ``X_a = T_a_b @ X_b``.
* Rotations are right-handed; ``rot_z(yaw)`` turns +x towards +y.
* Quaternions follow pybullet: ``(x, y, z, w)``.
* Angles are radians here; callers convert degrees at the boundary (``np.deg2rad``).

The notebook ``03_self_model`` explains the virtual frame X' used by the self-model; the
function computing it, :func:`world_to_virtual`, lives here so that it is tested against
pybullet link poses once (``tests/test_transforms.py``).

Explained in chapter 3 (``notebooks/03_self_model``).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "rot_x",
    "rot_y",
    "rot_z",
    "rot_axis",
    "rpy_to_matrix",
    "matrix_to_rpy",
    "quat_to_matrix",
    "matrix_to_quat",
    "make_T",
    "invert_T",
    "apply_T",
    "world_to_virtual",
    "virtual_to_world",
]


def rot_x(angle_rad: float) -> np.ndarray:
    """Rotation about +x by ``angle_rad``; shape (3, 3)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    """Rotation about +y by ``angle_rad``; shape (3, 3)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation about +z by ``angle_rad``; shape (3, 3)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_axis(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rodrigues' rotation about a (not necessarily unit) ``axis`` by ``angle_rad``; (3, 3)."""
    a = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(a)
    if norm == 0.0:
        raise ValueError("rotation axis must be non-zero")
    a = a / norm
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * (K @ K)


def rpy_to_matrix(rpy_rad) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, then y, then z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = (float(v) for v in rpy_rad)
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """The URDF roll-pitch-yaw (3,), radians, of a rotation matrix: the inverse of :func:`rpy_to_matrix`
    (pitch in [-pi/2, pi/2]; at gimbal lock, roll is 0 and yaw carries the rest)."""
    R = np.asarray(R, dtype=float)
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:
        roll = 0.0
        yaw = float(np.arctan2(-R[0, 1], R[1, 1]))
    return np.array([roll, pitch, yaw])


def quat_to_matrix(quat_xyzw) -> np.ndarray:
    """Unit quaternion (x, y, z, w), pybullet's order, to a (3, 3) rotation matrix."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    n = x * x + y * y + z * z + w * w
    if n == 0.0:
        raise ValueError("zero quaternion")
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix to a unit quaternion (x, y, z, w) with w >= 0."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    q = q / np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def make_T(R: np.ndarray | None = None, t=None) -> np.ndarray:
    """Homogeneous (4, 4) matrix from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float)
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform without a general matrix inverse."""
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def apply_T(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to points ``X`` of shape (..., 3)."""
    X = np.asarray(X, dtype=float)
    return X @ T[:3, :3].T + T[:3, 3]


def _first_two_joints_rotation(yaw_rad: float, pitch_rad: float, yaw_axis_world, pitch_axis_world) -> np.ndarray:
    """R = Rot(yaw_axis, A0) Rot(pitch_axis, A1), both axes taken at the zero configuration."""
    return rot_axis(np.asarray(yaw_axis_world, float), yaw_rad) @ rot_axis(np.asarray(pitch_axis_world, float), pitch_rad)


def world_to_virtual(
    X_world: np.ndarray,
    yaw_rad: float,
    pitch_rad: float,
    J_world,
    yaw_axis_world=(0.0, 0.0, 1.0),
    pitch_axis_world=(0.0, 1.0, 0.0),
) -> np.ndarray:
    """Map world points into the virtual frame X' of the self-model.

    With the joint axes taken at the zero configuration (product of exponentials), the first two
    joints move the rest of the arm by R = Rot(yaw_axis, A0) Rot(pitch_axis, A1) about the
    intersection ``J`` of their axes. Undoing them is

        X' = Rot(pitch_axis, A1)^T Rot(yaw_axis, A0)^T (X - J)

    which for the book's arms (yaw about z, pitch about y) is Ry(A1)^T Rz(A0)^T (X - J). The paper
    writes X' = (R_pitch(A1) R_yaw(A0))^-1 X; read literally that applies the yaw first, which does
    not match a yaw-then-pitch chain (checked against pybullet in ``tests/test_transforms.py``).
    ``X_world`` has shape (..., 3); the result has the same shape.
    """
    R = _first_two_joints_rotation(yaw_rad, pitch_rad, yaw_axis_world, pitch_axis_world)
    return (np.asarray(X_world, dtype=float) - np.asarray(J_world, dtype=float)) @ R


def virtual_to_world(
    X_virtual: np.ndarray,
    yaw_rad: float,
    pitch_rad: float,
    J_world,
    yaw_axis_world=(0.0, 0.0, 1.0),
    pitch_axis_world=(0.0, 1.0, 0.0),
) -> np.ndarray:
    """Inverse of :func:`world_to_virtual`: X = Rot(yaw_axis, A0) Rot(pitch_axis, A1) X' + J."""
    R = _first_two_joints_rotation(yaw_rad, pitch_rad, yaw_axis_world, pitch_axis_world)
    return np.asarray(X_virtual, dtype=float) @ R.T + np.asarray(J_world, dtype=float)
