"""A driver for an LX bus-servo chain over pyserial (half duplex, 115200 baud).

Every request is one packet (:mod:`ffksm_lite.rig.protocol`); a read waits for the servo's reply
and validates it (header, length, checksum by the parser; then the replying id, the command and
the parameter count). A timeout or a bad reply is retried ``retries`` times, then
:class:`ServoBusError` names the servo, the command and what went wrong. USB adapters for the
one-wire bus often echo every transmitted byte back: the driver drops any received packet equal
to the one it sent, so it works with and without echo and needs no setting for it.

``port`` is anything pyserial opens: a device (``/dev/ttyUSB0``, ``COM3``) or a URL, including
the book's emulator (``emulated://arm2``, :mod:`ffksm_lite.rig.protocol_emulated`).

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

from ffksm_lite.config import option
from ffksm_lite.rig.protocol import BROADCAST_ID, REPLY_PARAMS, Command, Packet, PacketReader, encode, pack_u16, s16, u16

__all__ = ["ServoBusError", "BusConfig", "LXBus", "open_port"]

log = logging.getLogger(__name__)


class ServoBusError(RuntimeError):
    """A servo did not answer, or answered wrongly, after the allowed retries."""

    def __init__(self, servo_id: int | None, command: int | None, why: str):
        self.servo_id, self.command, self.reason = servo_id, command, why
        if servo_id is None:  # the port itself
            super().__init__(why)
            return
        name = Command(command).name if command in Command._value2member_map_ else str(command)
        super().__init__(f"servo {servo_id}, command {name} ({command}): {why}")


@dataclass(frozen=True)
class BusConfig:
    """The serial line of an LX servo bus."""

    baudrate: int = option(115200, "baud rate of the bus")
    timeout_s: float = option(0.05, "wait for one reply this long (a reply of 8 bytes takes 0.7 ms on the wire)")
    retries: int = option(3, "retries after a lost or bad reply, after the first try")

    def __post_init__(self):
        if self.baudrate < 1 or not self.timeout_s > 0 or self.retries < 0:
            raise ValueError(
                f"a servo bus needs a positive baud rate and reply timeout and retries >= 0, got baudrate={self.baudrate}, "
                f"timeout {1000 * self.timeout_s:g} ms, retries={self.retries}"
            )


def open_port(port: str, config: BusConfig):
    """Open a device path or pyserial URL; ``emulated://`` URLs reach the book's emulator."""
    import serial

    if port.startswith("emulated://") and "ffksm_lite.rig" not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append("ffksm_lite.rig")  # pyserial finds ffksm_lite.rig.protocol_emulated
    try:
        return serial.serial_for_url(port, baudrate=config.baudrate, timeout=config.timeout_s)
    except (serial.SerialException, ValueError) as exc:
        raise ServoBusError(None, None, f"cannot open port {port!r}: {exc}") from exc


class LXBus:
    """One servo bus. Use as a context manager; :meth:`close` releases the port."""

    def __init__(self, port, config: BusConfig | None = None):
        self.config = config or BusConfig()
        self.port = open_port(port, self.config) if isinstance(port, str) else port
        self.stats = {"requests": 0, "retries": 0, "echo_packets": 0, "bad_packets": 0}

    def close(self) -> None:
        if self.port is not None and self.port.is_open:
            self.port.close()

    def __enter__(self) -> LXBus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- transport ---------------------------------------------------------------------------
    def _write(self, frame: bytes) -> None:
        self.port.reset_input_buffer()
        self.port.write(frame)

    def _read_reply(self, sent: bytes, servo_id: int, command: int) -> Packet | None:
        reader = PacketReader()
        deadline = time.monotonic() + self.config.timeout_s
        while time.monotonic() < deadline:
            data = self.port.read(max(1, self.port.in_waiting or 1))
            if not data:
                continue
            for p in reader.feed(data):
                if p.to_bytes() == sent:
                    self.stats["echo_packets"] += 1
                elif p.command == command:  # a late echo of an earlier write has another command
                    self.stats["bad_packets"] += len(reader.errors)
                    return p
        self.stats["bad_packets"] += len(reader.errors)
        if reader.errors:
            raise _BadReply(reader.errors[-1])
        return None

    def request(self, servo_id: int, command: Command, params: bytes = b"", retries: int | None = None) -> bytes:
        """Send a read command and return the validated reply's parameters."""
        want = REPLY_PARAMS[command]
        frame = encode(servo_id, command, params)
        why = "no reply"
        retries = self.config.retries if retries is None else retries
        for attempt in range(retries + 1):
            self.stats["requests"] += 1
            if attempt:
                self.stats["retries"] += 1
            self._write(frame)
            try:
                reply = self._read_reply(frame, servo_id, command)
            except _BadReply as exc:
                why = f"bad reply ({exc})"
                continue
            if reply is None:
                why = f"no reply within {1000 * self.config.timeout_s:.0f} ms"
                continue
            if len(reply.params) != want:
                why = f"reply has {len(reply.params)} parameter bytes, expected {want}"
                continue
            if servo_id != BROADCAST_ID and reply.servo_id != servo_id:
                why = f"reply came from servo {reply.servo_id}"
                continue
            return reply.params
        raise ServoBusError(servo_id, command, f"{why}, after {retries + 1} tries")

    def send(self, servo_id: int, command: Command, params: bytes = b"") -> None:
        """Send a write command (servos do not acknowledge writes)."""
        self.stats["requests"] += 1
        frame = encode(servo_id, command, params)
        self._write(frame)
        # the adapter's echo of a write, if any, is discarded by the next request's reset

    # --- commands ----------------------------------------------------------------------------
    def move(self, servo_id: int, ticks: int, time_ms: int = 0) -> None:
        """Move to ``ticks`` (0..1000) over ``time_ms`` (0 = as fast as it can). Loads torque."""
        if not 0 <= int(ticks) <= 1000:
            raise ValueError(f"servo {servo_id}: position {ticks} ticks outside 0..1000")
        if not 0 <= int(time_ms) <= 30000:
            raise ValueError(f"servo {servo_id}: move time {time_ms} ms outside 0..30000")
        self.send(servo_id, Command.MOVE_TIME_WRITE, pack_u16(ticks) + pack_u16(time_ms))

    def stop(self, servo_id: int) -> None:
        self.send(servo_id, Command.MOVE_STOP)

    def read_position(self, servo_id: int) -> int:
        """Current position in ticks (signed: a little below 0 or above 1000 past the ends)."""
        return s16(self.request(servo_id, Command.POS_READ))

    def set_torque(self, servo_id: int, on: bool) -> None:
        self.send(servo_id, Command.LOAD_OR_UNLOAD_WRITE, bytes([1 if on else 0]))

    def torque_on(self, servo_id: int) -> bool:
        return self.request(servo_id, Command.LOAD_OR_UNLOAD_READ)[0] == 1

    def write_angle_limits(self, servo_id: int, min_ticks: int, max_ticks: int) -> None:
        if not 0 <= min_ticks < max_ticks <= 1000:
            raise ValueError(f"servo {servo_id}: angle limits {min_ticks}..{max_ticks} ticks must satisfy 0 <= min < max <= 1000")
        self.send(servo_id, Command.ANGLE_LIMIT_WRITE, pack_u16(min_ticks) + pack_u16(max_ticks))

    def read_angle_limits(self, servo_id: int) -> tuple[int, int]:
        p = self.request(servo_id, Command.ANGLE_LIMIT_READ)
        return u16(p, 0), u16(p, 2)

    def read_id(self, servo_id: int = BROADCAST_ID, retries: int | None = None) -> int:
        """The id of a servo (broadcast: of the only servo on the bus)."""
        return self.request(servo_id, Command.ID_READ, retries=retries)[0]

    def write_id(self, servo_id: int, new_id: int) -> None:
        if not 0 <= new_id < BROADCAST_ID:
            raise ValueError(f"new servo id {new_id} outside 0..253")
        self.send(servo_id, Command.ID_WRITE, bytes([new_id]))

    def read_temperature_c(self, servo_id: int) -> int:
        return self.request(servo_id, Command.TEMP_READ)[0]

    def read_voltage_v(self, servo_id: int) -> float:
        return u16(self.request(servo_id, Command.VIN_READ)) / 1000.0

    def scan(self, ids=range(0, BROADCAST_ID), retries: int | None = None) -> list[int]:
        """The ids that answer an id read (see :meth:`scan_report`)."""
        return self.scan_report(ids, retries).found

    def _asks(self, i: int, tries: int, bad: dict) -> int | None:
        """Ask id ``i`` up to ``tries`` times; the try (1-based) it answered at, or None."""
        for k in range(1, tries + 1):
            before = self.stats["bad_packets"]
            try:
                answered = self.read_id(i, retries=0) == i
            except ServoBusError as exc:
                answered = False
                if "reply came from servo" in str(exc):
                    bad[i] = bad.get(i, 0) + 1
            if self.stats["bad_packets"] > before:
                bad[i] = bad.get(i, 0) + self.stats["bad_packets"] - before
            if answered:
                return k
        return None

    def scan_report(
        self, ids=range(0, BROADCAST_ID), retries: int | None = None, miss_chance: float = 1e-3, max_tries: int = 40
    ) -> ScanReport:
        """Which ids answer an id read, asked until a servo that is there would be missed with
        probability below ``miss_chance``.

        Every id is first asked up to ``retries`` + 1 times (default: the bus's retries). The share
        of replies lost is then estimated from the ids that answered (their lost tries, with one
        lost and one answered try added, so that a few answers do not make the bus look perfect),
        and every silent id is asked again until that share to the power of its tries is below
        ``miss_chance`` (at most ``max_tries`` tries); with no id answering, the losses cannot be
        estimated and the report says so (``loss`` NaN). Bad replies (checksum errors, garbled
        packets, the wrong id) are counted per id.
        """
        if not 0 < miss_chance < 1 or max_tries < 1:
            raise ValueError(f"miss_chance must be in (0, 1) and max_tries >= 1, got {miss_chance} and {max_tries}")
        first = (self.config.retries if retries is None else retries) + 1
        found, bad, tries, lost = [], {}, {}, 0
        for i in ids:
            k = self._asks(i, first, bad)
            tries[i] = first if k is None else k
            if k is not None:
                found.append(i)
                lost += k - 1
        if not found:  # nothing to estimate the bus's losses from: no second pass
            return ScanReport([], bad, first, float("nan"), float("nan"))
        asked = sum(tries[i] for i in found)
        loss = (lost + 1) / (asked + 2)
        need = min(max_tries, max(first, math.ceil(math.log(miss_chance) / math.log(loss))))
        for i in [i for i in ids if i not in found]:
            k = self._asks(i, need - first, bad) if need > first else None
            tries[i] = need if k is None else first + k
            if k is not None:
                found.append(i)
        silent = [tries[i] for i in ids if i not in found]
        return ScanReport(sorted(found), bad, max(tries.values(), default=0), loss, loss ** min(silent, default=need))


@dataclass(frozen=True)
class ScanReport:
    """What :meth:`LXBus.scan_report` saw: the ids that answered, bad replies per id, the most tries
    an id got, the share of replies the bus lost (estimated), and the chance that a servo that is
    there went unseen (that share to the power of a silent id's tries)."""

    found: list[int]
    bad_replies: dict[int, int]
    tries_per_id: int
    loss: float = 0.0
    miss_chance: float = 0.0

    @property
    def n_bad(self) -> int:
        return sum(self.bad_replies.values())


class _BadReply(Exception):
    pass
