"""The Hiwonder/LewanSoul LX bus-servo protocol: packets, checksums and a stream parser (pure, no I/O).

A packet, host to servo and servo to host alike::

    0x55 0x55  id  length  command  parameters...  checksum

* ``id``: 0..253 one servo, 254 broadcast (every servo obeys; for a read only one may be on the bus);
* ``length`` = 3 + number of parameter bytes (it counts itself, the command and the checksum);
* 16-bit parameters are little-endian (low byte first); a position is 0..1000 ticks over
  0..240 degrees, 500 at the middle;
* ``checksum`` = bitwise NOT of the low byte of id + length + command + parameters.

Only the commands the book uses are named (:class:`Command`); :data:`REPLY_PARAMS` says how many
parameter bytes each read command's reply carries. Reference: LewanSoul "Bus Servo
Communication Protocol" (LX-16A/LX-224); ``tests/test_lx_protocol.py`` checks the bytes of the
manual's move example and the checksum rule.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "HEADER",
    "BROADCAST_ID",
    "TICKS_PER_DEG",
    "Command",
    "REPLY_PARAMS",
    "ProtocolError",
    "Packet",
    "checksum",
    "encode",
    "decode",
    "PacketReader",
    "u16",
    "s16",
    "pack_u16",
]

HEADER = b"\x55\x55"
BROADCAST_ID = 254
TICKS_PER_DEG = 1000.0 / 240.0  # 0..1000 ticks over 0..240 degrees


class Command(IntEnum):
    MOVE_TIME_WRITE = 1  # position (u16 ticks), time (u16 ms)
    MOVE_TIME_READ = 2
    MOVE_STOP = 12
    ID_WRITE = 13  # new id (u8)
    ID_READ = 14
    ANGLE_LIMIT_WRITE = 20  # min, max (u16 ticks)
    ANGLE_LIMIT_READ = 21
    TEMP_READ = 26  # reply: degrees C (u8)
    VIN_READ = 27  # reply: millivolts (u16)
    POS_READ = 28  # reply: position (s16 ticks; can go below 0 past the end)
    LOAD_OR_UNLOAD_WRITE = 31  # 0 torque off, 1 torque on
    LOAD_OR_UNLOAD_READ = 32


REPLY_PARAMS = {
    Command.MOVE_TIME_READ: 4,
    Command.ID_READ: 1,
    Command.ANGLE_LIMIT_READ: 4,
    Command.TEMP_READ: 1,
    Command.VIN_READ: 2,
    Command.POS_READ: 2,
    Command.LOAD_OR_UNLOAD_READ: 1,
}


class ProtocolError(ValueError):
    """Bytes that are not a valid packet; the message says which check failed."""


@dataclass(frozen=True)
class Packet:
    servo_id: int
    command: int
    params: bytes = b""

    def to_bytes(self) -> bytes:
        return encode(self.servo_id, self.command, self.params)


def checksum(body: bytes) -> int:
    """~(id + length + command + parameters) & 0xFF for ``body`` = id, length, command, parameters."""
    return (~sum(body)) & 0xFF


def encode(servo_id: int, command: int, params: bytes = b"") -> bytes:
    """The packet's bytes."""
    if not 0 <= servo_id <= BROADCAST_ID:
        raise ValueError(f"servo id {servo_id} outside 0..{BROADCAST_ID}")
    if not 0 <= command <= 255 or len(params) > 252:
        raise ValueError(f"bad command {command} or {len(params)} parameter bytes")
    body = bytes([servo_id, len(params) + 3, command]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])


def decode(frame: bytes) -> Packet:
    """One whole packet's bytes -> :class:`Packet`; :class:`ProtocolError` saying what is wrong."""
    frame = bytes(frame)
    if len(frame) < 6:
        raise ProtocolError(f"{len(frame)} bytes is shorter than any packet (6): {frame.hex(' ')}")
    if frame[:2] != HEADER:
        raise ProtocolError(f"bad header {frame[:2].hex(' ')} (expected 55 55)")
    length = frame[3]
    if length < 3 or len(frame) != length + 3:
        raise ProtocolError(f"length byte {length} does not match the {len(frame)}-byte packet {frame.hex(' ')}")
    if checksum(frame[2:-1]) != frame[-1]:
        raise ProtocolError(f"checksum {frame[-1]:#04x} should be {checksum(frame[2:-1]):#04x} in {frame.hex(' ')}")
    return Packet(frame[2], frame[4], frame[5:-1])


class PacketReader:
    """Packets out of a byte stream: skips noise before a header, waits for partial packets, and
    drops (and counts) packets whose length or checksum is wrong."""

    def __init__(self):
        self._buf = bytearray()
        self.errors: list[str] = []

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        out = []
        while True:
            start = self._buf.find(HEADER)
            if start < 0:
                del self._buf[: max(0, len(self._buf) - 1)]  # keep a trailing 0x55
                return out
            del self._buf[:start]
            if len(self._buf) < 4:
                return out
            length = self._buf[3]
            if length < 3:
                self.errors.append(f"length byte {length} < 3")
                del self._buf[:2]
                continue
            if len(self._buf) < length + 3:
                return out
            frame = bytes(self._buf[: length + 3])
            try:
                out.append(decode(frame))
                del self._buf[: length + 3]
            except ProtocolError as exc:
                self.errors.append(str(exc))
                del self._buf[:2]  # resynchronise on the next header


def pack_u16(v: int) -> bytes:
    if not 0 <= int(v) <= 0xFFFF:
        raise ValueError(f"{v} does not fit 16 bits")
    return struct.pack("<H", int(v))


def u16(b: bytes, offset: int = 0) -> int:
    return struct.unpack_from("<H", b, offset)[0]


def s16(b: bytes, offset: int = 0) -> int:
    return struct.unpack_from("<h", b, offset)[0]
