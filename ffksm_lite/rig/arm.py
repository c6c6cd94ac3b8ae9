"""The real arm behind :class:`~ffksm_lite.robot.backend.RobotBackend`: LX bus servos and a camera.

The babbling and feedback loop (:mod:`ffksm_lite.collection.babble`) drives this class exactly as it drives
the simulator. Angles go through the rig's calibration (:mod:`ffksm_lite.rig.calibration`), which
refuses anything outside the joint limits before a byte is sent. Safety: used as a context
manager, the servos' torque is released and the port closed on exit, on an exception and on
Ctrl-C; a servo that stops answering raises :class:`~ffksm_lite.rig.bus.ServoBusError` (after the
bus's bounded retries), which stops a collection with what it has already written kept.

Time (``now_s``, ``wait_s``) is the wall clock on a real port. On an ``emulated://`` port it is the
emulator's clock (:meth:`~ffksm_lite.rig.emulator.EmulatedServoBus.now_s`), which runs ``speed``
times faster than the wall clock: the feedback loop's timeouts and poll intervals then mean on the
emulated rig what they mean on a real one, and only the wall-clock time shrinks.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from ffksm_lite.config import option
from ffksm_lite.rig.bus import BusConfig, LXBus, ServoBusError
from ffksm_lite.rig.calibration import RigCalibration
from ffksm_lite.robot.backend import Capture, check_joint_command

__all__ = ["ServoArmConfig", "ServoArmBackend"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServoArmConfig:
    """How the rig's arm is driven."""

    speed_deg_s: float = option(180.0, "move time = largest joint change / this (the servo ramps over it)")
    bus: BusConfig = option(default_factory=BusConfig, help="the serial line")


class ServoArmBackend:
    """Four calibrated LX servos on one bus, and an optional camera (:mod:`ffksm_lite.rig.cameras`)."""

    def __init__(self, port: str, calibration: RigCalibration, camera=None, config: ServoArmConfig | None = None):
        if len(calibration.joints) != 4:
            raise ValueError(f"the arm needs 4 calibrated joints, the calibration has {len(calibration.joints)}")
        self.port_name, self.calibration, self.camera = port, calibration, camera
        self.config = config or ServoArmConfig()
        self.joint_names = tuple(j.joint for j in calibration.joints)
        self.limits_deg = calibration.limits_deg
        self.bus: LXBus | None = None
        self._last_command_deg: np.ndarray | None = None
        self._clock = None  # the emulator on an emulated:// port, else None (the wall clock)
        self.last_move_s = 0.0  # the move time of the last command: how long its servos ramp

    def connect(self) -> None:
        if self.bus is not None:
            return
        self.bus = LXBus(self.port_name, self.config.bus)
        self._clock = getattr(self.bus.port, "emulator", None)
        try:
            for j in self.calibration.joints:
                self.bus.read_id(j.servo_id)  # every servo answers before anything moves
            self._last_command_deg = self.read_joints_deg()
        except BaseException:
            self.bus.close()
            self.bus, self._clock = None, None
            raise

    def disconnect(self) -> None:
        """Torque off on every servo (best effort), then close the port and disconnect the camera."""
        if self.bus is None:
            return
        try:
            for j in self.calibration.joints:
                try:
                    self.bus.set_torque(j.servo_id, False)
                except (ServoBusError, OSError) as exc:  # keep releasing the others
                    log.warning("could not release servo %d: %s", j.servo_id, exc)
        finally:
            self.bus.close()
            self.bus, self._clock = None, None
            if self.camera is not None:
                self.camera.disconnect()

    def __enter__(self) -> ServoArmBackend:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def _bus(self) -> LXBus:
        if self.bus is None:
            raise RuntimeError("ServoArmBackend is not connected; call connect() or use it in a with-block")
        return self.bus

    def command_joints_deg(self, q_deg) -> None:
        q = check_joint_command(q_deg, self.limits_deg, self.joint_names)
        ticks = [j.to_ticks(a) for j, a in zip(self.calibration.joints, q, strict=True)]
        prev = self._last_command_deg if self._last_command_deg is not None else q
        time_ms = int(min(30000, round(1000 * float(np.abs(q - prev).max()) / self.config.speed_deg_s)))
        bus = self._bus()
        for j, t in zip(self.calibration.joints, ticks, strict=True):
            bus.move(j.servo_id, t, time_ms)
        self._last_command_deg = q
        self.last_move_s = time_ms / 1000.0

    def read_joints_deg(self) -> np.ndarray:
        bus = self._bus()
        return np.array([j.to_deg(bus.read_position(j.servo_id)) for j in self.calibration.joints])

    def capture(self) -> Capture:
        if self.camera is None:
            raise RuntimeError("this ServoArmBackend has no camera")
        rgb = self.camera.read()
        return Capture(rgb, self.read_joints_deg(), self.now_s())

    def now_s(self) -> float:
        return time.monotonic() if self._clock is None else self._clock.now_s()

    def wait_s(self, dt_s: float) -> None:
        if self._clock is None:
            time.sleep(max(0.0, dt_s))
        else:
            self._clock.wait_s(dt_s)
