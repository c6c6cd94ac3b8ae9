"""An emulated LX servo bus: answers the real protocol bytes and drives a pybullet arm.

The driver (:mod:`ffksm_lite.rig.bus`) reaches it through pyserial as ``emulated://ROBOT?options``
(:mod:`ffksm_lite.rig.protocol_emulated`), so the exact code path of a real rig runs without
hardware. Servo ``k + 1`` turns joint ``k`` of the simulated arm; its horn is mounted with an
offset and a sign (:class:`Mounting`, like a real arm's, so that a calibration is needed). A move
command ramps the servo's set point over the commanded time; the simulated motor follows at its
finite speed and torque, so the arm stalls where it collides, and a position read reports where
the joint really is. Time is wall-clock time scaled by ``speed``: the emulator steps the physics
up to "now" whenever bytes arrive. The host reads the same clock (:meth:`EmulatedServoBus.now_s`,
:meth:`EmulatedServoBus.wait_s`, which :class:`~ffksm_lite.rig.arm.ServoArmBackend` uses on an
emulated port), so that its timeouts and poll intervals are the emulated rig's seconds: a rig
emulated at ``speed=4`` behaves as a real one at 1, in a quarter of the wall-clock time.

Fault injection (URL options, seeded): ``drop`` (probability that a reply is lost), ``corrupt``
(probability that a reply's checksum is wrong), ``dead`` (ids that never answer nor obey), ``echo``
(the adapter echoes every transmitted byte), ``kill`` ("ID:N": servo ID stops answering after the
bus has received N packets, a servo that dies mid-run). The room around the arm (for the emulated camera,
:class:`ffksm_lite.rig.cameras.EmulatorCamera`): ``clutter`` (static boxes behind the arm, out of its
reach, that a median background must remove), ``lighting`` (relative amplitude of a slow
brightness drift), ``noise`` (sensor noise SD in grey levels) and ``nofr`` (probability that a
camera try returns no frame).

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ffksm_lite.config import option
from ffksm_lite.rig.protocol import BROADCAST_ID, TICKS_PER_DEG, Command, PacketReader, encode, pack_u16, u16

__all__ = ["Mounting", "EmulatorConfig", "EmulatedServoBus", "CLUTTER"]


@dataclass(frozen=True)
class Mounting:
    """How each servo's ticks relate to its joint: angle_deg = sign * (ticks - center_ticks) / TICKS_PER_DEG."""

    center_ticks: tuple[float, ...] = (500.0, 507.0, 493.0, 503.0)  # a few ticks off, as horns are
    sign: tuple[int, ...] = (1, -1, -1, -1)  # three joints flipped, as on the paper's arm


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated rig, set by the options of its URL (``emulated://arm2?drop=0.1&seed=3``)."""

    robot: str = option("arm2", "which book arm the emulated servos drive")
    mounting: Mounting = option(default_factory=Mounting, help="how the servo horns are mounted")
    speed: float = option(1.0, "emulated seconds per wall-clock second")
    drop: float = option(0.0, "probability that a reply is lost")
    corrupt: float = option(0.0, "probability that a reply's checksum is damaged")
    dead: tuple[int, ...] = option((), "servo ids that never answer")
    kill: tuple[int, int] | None = option(None, "(servo id, packets received before it goes silent)")
    echo: bool = option(False, "the adapter echoes what is sent, as half-duplex adapters do")
    seed: int = option(0, "seed of the faults and the camera noise")
    temperature_c: int = option(34, "temperature every servo reports")
    voltage_mv: int = option(7400, "supply voltage every servo reports")
    clutter: bool = option(False, "static boxes behind the arm, out of its reach")
    lighting: float = option(0.0, "brightness drift: brightness = 1 + lighting * sin(2 pi t / lighting_period_s)")
    lighting_period_s: float = option(40.0, "period of the brightness drift")
    noise: float = option(3.0, "camera sensor noise SD, grey levels")
    nofr: float = option(0.0, "probability that one camera try gives no frame")

    def __post_init__(self):
        for name in ("drop", "corrupt", "nofr"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} is a probability in [0, 1], got {getattr(self, name)}")
        if self.speed <= 0 or self.noise < 0 or not 0 <= self.lighting < 1 or self.lighting_period_s <= 0:
            raise ValueError(f"need speed > 0, noise >= 0, 0 <= lighting < 1, lighting_period_s > 0: {self}")


# Static boxes (centre relative to J on the ground plane: behind the arm, seen by the camera on +x;
# size in m; colour) out of the book arms' reach: things on a real bench that the median removes.
CLUTTER = (
    ((-0.65, 0.28), (0.12, 0.10, 0.22), (0.80, 0.42, 0.20, 1.0)),
    ((-0.70, -0.30), (0.16, 0.14, 0.12), (0.30, 0.62, 0.32, 1.0)),
    ((-0.80, 0.02), (0.30, 0.06, 0.05), (0.62, 0.55, 0.45, 1.0)),
)


@dataclass
class _Servo:
    servo_id: int
    joint: int
    loaded: bool = False
    limits_ticks: tuple[int, int] = (0, 1000)
    ramp_from_deg: float = 0.0
    ramp_to_deg: float = 0.0
    ramp_start_s: float = 0.0
    ramp_s: float = 0.0


class EmulatedServoBus:
    """Bytes in, bytes out: :meth:`receive` takes what the host wrote and returns what the bus answers."""

    def __init__(self, config: EmulatorConfig | None = None, clock=time.monotonic):
        from ffksm_lite.robot.arms import load_robot
        from ffksm_lite.robot.sim import SimBackend

        self.config = cfg = config or EmulatorConfig()
        self.robot = load_robot(cfg.robot)
        self.sim = SimBackend(self.robot)
        self.sim.connect()
        if cfg.clutter:
            J = self.robot.J_world
            for (dx, dy), size, rgba in CLUTTER:
                self.sim.add_box((J[0] + dx, J[1] + dy, size[2] / 2), size, rgba)
        self._clock = clock
        self._t0 = clock()
        self._rng = np.random.default_rng(cfg.seed)
        self._reader = PacketReader()
        self.packets_received = 0
        self.dead = set(cfg.dead)  # grows when the ``kill`` fault fires
        q = self.sim.read_joints_deg()
        # powered up holding the pose the arm stands in (a rig's servos keep their last command)
        self.servos = {k + 1: _Servo(k + 1, k, loaded=True, ramp_from_deg=float(q[k]), ramp_to_deg=float(q[k])) for k in range(4)}
        self.log: list[tuple[str, bytes]] = []  # ("rx"|"tx", bytes), for the notebook and the tests

    def close(self) -> None:
        self.sim.disconnect()

    # --- time and physics --------------------------------------------------------------------
    def emulated_s(self) -> float:
        return (self._clock() - self._t0) * self.config.speed

    def now_s(self) -> float:
        """The emulated rig's clock, for the host: seconds of emulated time since the bus opened."""
        return self.emulated_s()

    def wait_s(self, dt_s: float) -> None:
        """Let ``dt_s`` emulated seconds pass (``dt_s / speed`` of wall-clock time)."""
        time.sleep(max(0.0, dt_s) / self.config.speed)

    def brightness(self) -> float:
        """The room's light now, relative to the scene's (1.0 without a ``lighting`` drift)."""
        c = self.config
        return 1.0 + c.lighting * float(np.sin(2 * np.pi * self.emulated_s() / c.lighting_period_s))

    def advance(self) -> None:
        """Step the physics up to now, with the servos' ramped set points."""
        now = self.emulated_s()
        while self.sim.now_s() < now:
            dt = min(now - self.sim.now_s(), 0.02)
            self._apply_setpoints(self.sim.now_s())
            self.sim.wait_s(dt)

    def _setpoint_deg(self, s: _Servo, t: float) -> float:
        if s.ramp_s <= 0 or t >= s.ramp_start_s + s.ramp_s:
            return s.ramp_to_deg
        f = max(0.0, (t - s.ramp_start_s) / s.ramp_s)
        return s.ramp_from_deg + f * (s.ramp_to_deg - s.ramp_from_deg)

    def _apply_setpoints(self, t: float) -> None:
        lim = self.sim.limits_deg
        loaded = [s for s in self.servos.values() if s.loaded]
        if not loaded:
            return
        q = self.sim.read_joints_deg()
        for s in loaded:
            q[s.joint] = np.clip(self._setpoint_deg(s, t), lim[s.joint, 0], lim[s.joint, 1])
        self.sim.command_joints_deg(np.clip(q, lim[:, 0], lim[:, 1]))
        for s in self.servos.values():
            if not s.loaded:
                self.sim.release_joint(s.joint)

    # --- ticks <-> joint angles (the hidden mounting) ----------------------------------------
    def _ticks(self, s: _Servo, angle_deg: float) -> int:
        m = self.config.mounting
        return int(round(m.center_ticks[s.joint] + m.sign[s.joint] * angle_deg * TICKS_PER_DEG))

    def _angle_deg(self, s: _Servo, ticks: float) -> float:
        m = self.config.mounting
        return m.sign[s.joint] * (ticks - m.center_ticks[s.joint]) / TICKS_PER_DEG

    # --- the bus -----------------------------------------------------------------------------
    def receive(self, data: bytes) -> bytes:
        self.log.append(("rx", bytes(data)))
        out = bytearray(data if self.config.echo else b"")
        self.advance()
        for p in self._reader.feed(data):
            self.packets_received += 1
            if self.config.kill is not None and self.packets_received > self.config.kill[1]:
                self.dead.add(self.config.kill[0])
            targets = (
                list(self.servos.values())
                if p.servo_id == BROADCAST_ID
                else [self.servos[p.servo_id]]
                if p.servo_id in self.servos
                else []
            )
            targets = [s for s in targets if s.servo_id not in self.dead]
            replies = [r for s in targets if (r := self._execute(s, p.command, p.params)) is not None]
            if not replies:
                continue
            reply = (
                replies[0] if len(replies) == 1 else bytes(a ^ b for a, b in zip(replies[0], replies[1], strict=False))
            )  # two talk at once
            if self._rng.random() < self.config.drop:
                continue
            if self._rng.random() < self.config.corrupt:
                reply = reply[:-1] + bytes([reply[-1] ^ 0x5A])
            out += reply
        if out:
            self.log.append(("tx", bytes(out)))
        return bytes(out)

    def _execute(self, s: _Servo, command: int, params: bytes) -> bytes | None:
        """Apply one command to one servo; the reply packet for reads, None for writes."""
        q = self.sim.read_joints_deg()
        sid = s.servo_id
        if command == Command.MOVE_TIME_WRITE and len(params) == 4:
            ticks = min(max(u16(params, 0), s.limits_ticks[0]), s.limits_ticks[1])
            s.ramp_from_deg = self._setpoint_deg(s, self.sim.now_s()) if s.loaded else float(q[s.joint])
            s.ramp_to_deg = self._angle_deg(s, ticks)
            s.ramp_start_s, s.ramp_s = self.sim.now_s(), u16(params, 2) / 1000.0
            s.loaded = True
        elif command == Command.MOVE_STOP:
            s.ramp_from_deg = s.ramp_to_deg = float(q[s.joint])
            s.ramp_s = 0.0
        elif command == Command.LOAD_OR_UNLOAD_WRITE and len(params) == 1:
            s.loaded = params[0] == 1
            if s.loaded:
                s.ramp_from_deg = s.ramp_to_deg = float(q[s.joint])
                s.ramp_s = 0.0
            else:
                self.sim.release_joint(s.joint)
        elif command == Command.ANGLE_LIMIT_WRITE and len(params) == 4:
            lo, hi = u16(params, 0), u16(params, 2)
            if 0 <= lo < hi <= 1000:
                s.limits_ticks = (lo, hi)
        elif command == Command.ID_WRITE and len(params) == 1 and params[0] < BROADCAST_ID:
            self.servos.pop(sid)
            s.servo_id = params[0]
            self.servos[s.servo_id] = s
        elif command == Command.POS_READ:
            return encode(sid, command, int(self._ticks(s, q[s.joint])).to_bytes(2, "little", signed=True))
        elif command == Command.ID_READ:
            return encode(sid, command, bytes([sid]))
        elif command == Command.TEMP_READ:
            return encode(sid, command, bytes([self.config.temperature_c]))
        elif command == Command.VIN_READ:
            return encode(sid, command, pack_u16(self.config.voltage_mv))
        elif command == Command.LOAD_OR_UNLOAD_READ:
            return encode(sid, command, bytes([1 if s.loaded else 0]))
        elif command == Command.ANGLE_LIMIT_READ:
            return encode(sid, command, pack_u16(s.limits_ticks[0]) + pack_u16(s.limits_ticks[1]))
        elif command == Command.MOVE_TIME_READ:
            ticks = min(max(self._ticks(s, s.ramp_to_deg), 0), 1000)
            return encode(sid, command, pack_u16(ticks) + pack_u16(int(round(1000 * s.ramp_s))))
        return None
