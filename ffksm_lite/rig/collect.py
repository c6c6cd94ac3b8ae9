"""Collecting on a rig of LX bus servos and a camera: the babbling loop of the simulator, unchanged.

A rig is a serial port (a device such as ``/dev/ttyUSB0``, or ``emulated://arm2?...`` for the
book's emulator), the calibration file of its four servos (``servo calibrate``), a camera (a device
index, a video device path, or ``emulated`` for the emulator's view) with the rig's crop, rotation
and resize, and the camera's pose and intrinsics (a :class:`~ffksm_lite.robot.camera.PinholeCamera` JSON
file; the emulator knows its own). :func:`collect_on_rig` opens it as a
:class:`~ffksm_lite.rig.arm.ServoArmBackend` and runs :func:`ffksm_lite.collection.collect.collect` on it:
samples are appended to the record log as they come (flushed and fsync'ed one by one here), a
servo that stops answering or a camera that gives no frame stops the run with one clear error,
the torque is released and the port closed, and the same call resumes it.

:func:`simulator_truth` renders, for the angles a rig recorded, the exact silhouettes the
simulator would have given: the emulated rig's ground truth, for checking its segmentation and
the self-model trained on it.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ffksm_lite.collection.collect import collect
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.dataset import Dataset
from ffksm_lite.files import read_json
from ffksm_lite.rig.arm import ServoArmBackend, ServoArmConfig
from ffksm_lite.rig.calibration import RigCalibration
from ffksm_lite.rig.cameras import EmulatorCamera, FrameTransform, open_camera
from ffksm_lite.robot.camera import PinholeCamera
from ffksm_lite.robot.urdf import RobotModel

__all__ = [
    "RigSetup",
    "babbling_limits_deg",
    "open_rig",
    "camera_model_of",
    "collect_on_rig",
    "rig_feedback_timeout_s",
    "simulator_truth",
    "load_camera_model",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RigSetup:
    """Everything that names one rig. ``camera_model`` None: the emulator's own camera (emulated ports only)."""

    port: str
    calibration: RigCalibration
    camera: str = "emulated"
    camera_model: PinholeCamera | None = None
    transform: FrameTransform = field(default_factory=FrameTransform)
    arm: ServoArmConfig = field(default_factory=ServoArmConfig)

    @property
    def emulated(self) -> bool:
        return self.port.startswith("emulated://")

    def __post_init__(self):
        if self.camera == "emulated" and not self.emulated:
            raise ValueError(f"camera 'emulated' needs an emulated:// port, got {self.port!r}")
        if self.camera_model is None and not self.emulated:
            raise ValueError(f"port {self.port!r}: a real rig needs its camera model (intrinsics and T_world_cam, a JSON file)")


def load_camera_model(path: str | Path) -> PinholeCamera:
    """A camera model file (the ``camera`` entry of a dataset manifest); ValueError naming the file."""
    try:
        return PinholeCamera.from_dict(read_json(path))
    except (OSError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a camera model ({exc})") from exc


def open_rig(setup: RigSetup) -> ServoArmBackend:
    """A connected backend with its camera (use it in a with-block: torque off and port closed on exit)."""
    backend = ServoArmBackend(setup.port, setup.calibration, None, setup.arm)
    backend.connect()
    try:
        backend.camera = (
            EmulatorCamera(backend, transform=setup.transform)
            if setup.camera == "emulated"
            else open_camera(setup.camera, setup.transform)
        )
    except BaseException:
        backend.disconnect()
        raise
    return backend


def camera_model_of(backend: ServoArmBackend, setup: RigSetup) -> PinholeCamera:
    """The rig's camera model, checked against the size of the frames the camera gives."""
    cam = setup.camera_model
    if cam is None:
        cam = backend.camera.emulator().sim.camera
        if setup.transform != FrameTransform():
            raise ValueError(
                "the emulator's camera model holds for its raw frames; give a camera model with a crop/rotate/resize"
            )
    h, w = backend.camera.read().shape[:2]
    if (cam.width, cam.height) != (w, h):
        raise ValueError(
            f"the camera model is {cam.width}x{cam.height} but the camera gives {w}x{h} frames (after the rig's transform)"
        )
    return cam


def babbling_limits_deg(robot: RobotModel, calibration: RigCalibration) -> np.ndarray:
    """The robot model's joint limits (4, 2) cut to the calibration's; ValueError if nothing is left."""
    cal = calibration.limits_deg
    limits = np.stack([np.maximum(robot.limits_deg[:, 0], cal[:, 0]), np.minimum(robot.limits_deg[:, 1], cal[:, 1])], axis=1)
    if np.any(limits[:, 0] >= limits[:, 1]):
        raise ValueError(
            f"the calibration's joint limits {cal.tolist()} leave no range of the robot's {robot.limits_deg.tolist()}"
        )
    return limits


def rig_feedback_timeout_s(timeout_s: float, limits_deg: np.ndarray, arm: ServoArmConfig) -> float:
    """The feedback timeout on a rig: the paper's ``timeout_s`` after the slowest move's ramp.

    A servo ramps its set point over the move time the command gives it (largest joint change /
    ``arm.speed_deg_s``: a full 180 degrees takes 1 s at the default 180 degrees per second), so a
    1 s timeout counted from the command would call every long free move a collision. In the
    simulator a joint moves at once; on a rig the book waits ``timeout_s`` after the longest ramp
    the babbling limits allow (my decision: the paper gives only the 1 s).
    """
    limits = np.asarray(limits_deg, dtype=float)
    return timeout_s + float(np.max(limits[:, 1] - limits[:, 0])) / arm.speed_deg_s


def collect_on_rig(
    setup: RigSetup,
    robot: RobotModel,
    out_dir: str | Path,
    config: CollectConfig | None = None,
    progress: bool = True,
    on_sample: Callable[[int], None] | None = None,
) -> Dataset:
    """Babble on the rig into ``out_dir`` (resumable); the robot model describes the rig's arm.

    The babbling grid spans the robot model's joint limits cut to the calibration's (a rig's
    calibration is the truth about what its servos may do). A command not reached within
    ``config.timeout_s`` after its longest possible ramp (:func:`rig_feedback_timeout_s`) is a
    collision; the manifest records that whole timeout. The manifest's scene records the
    rig: the calibration and the frame transform (both must agree when a run resumes); the
    port is not recorded, so a resumed run may use another device name.
    """
    cfg = replace(config or CollectConfig(), fsync_every=1)
    limits = babbling_limits_deg(robot, setup.calibration)
    cfg = replace(cfg, timeout_s=rig_feedback_timeout_s(cfg.timeout_s, limits, setup.arm))
    if not np.allclose(limits, robot.limits_deg, atol=1e-4):
        log.warning(
            "babbling inside the calibration's limits %s (the robot model allows %s)", limits.tolist(), robot.limits_deg.tolist()
        )
    schedule = cfg.make_schedule(limits)
    scene = {
        "kind": "rig",
        "emulated": setup.emulated,
        "calibration": [asdict(j) for j in setup.calibration.joints],
        "frame_transform": setup.transform.to_dict(),
        "camera_source": "emulated" if setup.camera == "emulated" else "device",
    }
    with open_rig(setup) as backend:
        cam = camera_model_of(backend, setup)
        return collect(
            backend, robot, out_dir, cfg, cam.to_dict(), scene, progress=progress, on_sample=on_sample, schedule=schedule
        )


def simulator_truth(robot: RobotModel, angles_deg: np.ndarray, scene=None) -> tuple[np.ndarray, np.ndarray]:
    """The exact (body, end-effector) silhouettes pybullet renders at each of ``angles_deg`` (N, 4)."""
    from ffksm_lite.robot.sim import SimBackend

    angles = np.asarray(angles_deg, dtype=float).reshape(-1, 4)
    with SimBackend(robot, scene) as sim:
        lo, hi = sim.limits_deg[:, 0], sim.limits_deg[:, 1]
        body, ee = [], []
        for q in angles:
            sim.set_joints_deg(np.clip(q, lo, hi))  # tick readings can sit a hair outside the limits
            gt = sim.capture().ground_truth
            body.append(gt.body_mask)
            ee.append(gt.ee_mask)
    return np.stack(body), np.stack(ee)
