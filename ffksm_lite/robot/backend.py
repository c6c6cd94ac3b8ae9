"""The interface every robot backend speaks: the simulator now, the real bus-servo arm later.

The babbling and feedback loop (:mod:`ffksm_lite.collection.babble`) only talks to this interface, so the
same loop drives pybullet and real hardware. Time is the backend's own: simulated seconds for
the simulator (``wait_s`` steps physics), wall-clock seconds for hardware.

Explained in chapters 1 (``notebooks/01_data_collection``) and 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["GroundTruth", "Capture", "RobotBackend", "check_joint_command"]


@dataclass(frozen=True)
class GroundTruth:
    """What only a simulator knows about a frame (the paper had none of it)."""

    body_mask: np.ndarray  # (H, W) bool, exact silhouette of the links the pitch joint carries
    ee_mask: np.ndarray  # (H, W) bool, exact end-effector silhouette
    ee_position_world_m: np.ndarray  # (3,), forward kinematics of the reached angles


@dataclass(frozen=True)
class Capture:
    """One captured frame with the joint angles read when it was taken."""

    rgb: np.ndarray  # (H, W, 3) uint8
    angles_deg: np.ndarray  # (4,)
    time_s: float
    ground_truth: GroundTruth | None = None


@runtime_checkable
class RobotBackend(Protocol):
    """connect / move / read joints / grab frame / disconnect, plus the backend's clock."""

    joint_names: tuple[str, ...]
    limits_deg: np.ndarray  # (4, 2) lower, upper

    def connect(self) -> None: ...

    def disconnect(self) -> None: ...

    def command_joints_deg(self, q_deg: np.ndarray) -> None:
        """Send a position command to all four joints (degrees); returns at once."""

    def read_joints_deg(self) -> np.ndarray:
        """Current joint angles (4,) in degrees, as the encoders report them."""

    def capture(self) -> Capture:
        """Grab a camera frame now, with the joint angles at that moment."""

    def now_s(self) -> float: ...

    def wait_s(self, dt_s: float) -> None: ...


def check_joint_command(q_deg, limits_deg: np.ndarray, joint_names) -> np.ndarray:
    """Validate a joint command: four finite angles inside the limits. Returns a float array (4,).

    Raises ``ValueError`` naming the offending joint; nothing is sent to a robot before this.
    """
    q = np.asarray(q_deg, dtype=float).reshape(-1)
    if q.shape != (len(joint_names),):
        raise ValueError(f"a joint command needs {len(joint_names)} angles, got shape {np.shape(q_deg)}")
    for i, name in enumerate(joint_names):
        if not np.isfinite(q[i]):
            raise ValueError(f"joint command for {name} (index {i}) is {q[i]}, not a finite angle")
        lo, hi = limits_deg[i]
        if not lo - 1e-6 <= q[i] <= hi + 1e-6:
            raise ValueError(f"joint command for {name} (index {i}) is {q[i]:.3f} deg, outside its limits [{lo:g}, {hi:g}] deg")
    return q
