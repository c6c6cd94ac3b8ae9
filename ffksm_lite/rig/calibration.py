"""Per-joint calibration of a bus-servo arm: ticks <-> degrees, and the limits enforced before sending.

For joint k: ``angle_deg = sign * (ticks - center_ticks) / ticks_per_deg``. The LX servos turn
240 degrees over 1000 ticks (``ticks_per_deg`` = 1000 / 240 = 4.17, the default here). The paper's
arm maps 500 +- 380 ticks to +-90 degrees, i.e. 4.22 ticks a degree, 1.3% more than the servo's
own scale: at +-90 degrees that nominal mapping is 1.2 degrees off a servo that follows its
datasheet, more than the 0.5 degree capture tolerance, so it is kept only as
:func:`paper_calibration` (measured against the emulator, whose servos follow the datasheet:
with it, most commands near the limits are never "reached" and count as collisions). A rig's file
(JSON, written atomically) holds, per joint, the servo id, the centre (the ticks read with the
joint at zero, ``servo calibrate`` records them), the sign, the scale and the joint limits in degrees.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

from ffksm_lite.files import atomic_write_json, read_json
from ffksm_lite.rig.protocol import TICKS_PER_DEG

__all__ = ["JointCalibration", "RigCalibration", "load_calibration", "paper_calibration", "calibrate_at_zero"]


@dataclass(frozen=True)
class JointCalibration:
    joint: str
    servo_id: int
    center_ticks: float = 500.0
    sign: int = 1
    ticks_per_deg: float = TICKS_PER_DEG  # the servo's 1000 ticks over 240 degrees
    min_deg: float = -90.0
    max_deg: float = 90.0

    def __post_init__(self):
        if not 0 <= self.servo_id < 254:
            raise ValueError(f"joint {self.joint}: servo id {self.servo_id} outside 0..253")
        if self.sign not in (1, -1):
            raise ValueError(f"joint {self.joint}: sign must be +1 or -1, got {self.sign}")
        if not (self.ticks_per_deg > 0 and math.isfinite(self.center_ticks) and self.min_deg < self.max_deg):
            raise ValueError(f"joint {self.joint}: bad calibration {self}")
        for deg in (self.min_deg, self.max_deg):
            t = self.center_ticks + self.sign * deg * self.ticks_per_deg
            if not 0 <= t <= 1000:
                raise ValueError(f"joint {self.joint}: limit {deg:g} deg is {t:.0f} ticks, outside the servo's 0..1000")

    def to_ticks(self, angle_deg: float) -> int:
        """The servo position for an angle; ValueError (naming the joint) outside the limits or not finite."""
        a = float(angle_deg)
        if not math.isfinite(a):
            raise ValueError(f"joint {self.joint}: angle {a} is not finite")
        if not self.min_deg - 1e-6 <= a <= self.max_deg + 1e-6:
            raise ValueError(f"joint {self.joint}: {a:.3f} deg outside its limits [{self.min_deg:g}, {self.max_deg:g}] deg")
        return int(round(self.center_ticks + self.sign * a * self.ticks_per_deg))

    def to_deg(self, ticks: float) -> float:
        return self.sign * (float(ticks) - self.center_ticks) / self.ticks_per_deg


@dataclass(frozen=True)
class RigCalibration:
    joints: tuple[JointCalibration, ...]

    def __post_init__(self):
        ids = [j.servo_id for j in self.joints]
        if len(set(ids)) != len(ids):
            raise ValueError(f"two joints share a servo id: {ids}")

    def save(self, path: str | Path) -> Path:
        return atomic_write_json(path, {"format": "ffksm-lx-calibration/1", "joints": [asdict(j) for j in self.joints]})

    @property
    def limits_deg(self):
        import numpy as np

        return np.array([[j.min_deg, j.max_deg] for j in self.joints], dtype=float)


def load_calibration(path: str | Path) -> RigCalibration:
    """Read a calibration file; ValueError naming the file and the entry on anything malformed."""
    path = Path(path)
    try:
        d = read_json(path)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable calibration file ({exc})") from exc
    if not isinstance(d, dict) or d.get("format") != "ffksm-lx-calibration/1" or not isinstance(d.get("joints"), list):
        raise ValueError(f"{path}: not an ffksm-lx-calibration/1 file")
    joints = []
    for k, j in enumerate(d["joints"]):
        try:
            joints.append(JointCalibration(**j))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: joint entry {k}: {exc}") from exc
    try:
        return RigCalibration(tuple(joints))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def paper_calibration(joint_names, servo_ids=(1, 2, 3, 4), signs=(1, -1, -1, -1)) -> RigCalibration:
    """The paper's nominal mapping (500 +- 380 ticks = +-90 deg, three joints flipped), before any rig calibration."""
    return RigCalibration(
        tuple(
            JointCalibration(n, i, sign=s, ticks_per_deg=380.0 / 90.0)
            for n, i, s in zip(joint_names, servo_ids, signs, strict=True)
        )
    )


def calibrate_at_zero(
    bus,
    joint_names,
    servo_ids=(1, 2, 3, 4),
    signs=(1, -1, -1, -1),
    limits_deg=(-90.0, 90.0),
    ticks_per_deg: float = TICKS_PER_DEG,
) -> RigCalibration:
    """Read each servo's position with the arm standing at its zero pose: that is its centre.

    ``bus`` is an open :class:`~ffksm_lite.rig.bus.LXBus`; the caller poses the arm first (``servo
    calibrate`` releases the torque and waits for Enter). Signs and limits are the rig's choice.
    """
    lo, hi = limits_deg
    centers = [bus.read_position(i) for i in servo_ids]
    return RigCalibration(
        tuple(
            JointCalibration(n, i, float(c), s, ticks_per_deg, min_deg=lo, max_deg=hi)
            for n, i, c, s in zip(joint_names, servo_ids, centers, signs, strict=True)
        )
    )
