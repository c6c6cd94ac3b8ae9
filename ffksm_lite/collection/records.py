"""An append-only log of babbling records, durable sample by sample.

While a collection runs, every command's outcome (a captured sample, or a collision) is appended
to ``samples.rec`` as one self-checking record::

    b"FFKR" | payload length (uint32 LE) | CRC-32 of the payload (uint32 LE) | payload

A crash or a pulled cable can only cut the last record short; :func:`scan` finds the last
complete record, and :meth:`RecordWriter.open` truncates the partial tail before appending, so
a resumed collection loses at most the sample that was in flight. A damaged record anywhere
but at the end (a disk fault, an edited file) is never skipped silently: :func:`scan` refuses it
(:class:`CorruptFileError`), and :meth:`RecordWriter.open`, which resumes a collection, cuts the
log at the last good record with a warning, keeping every record before the damage and saving
the cut-off bytes beside the log (``samples.rec.damaged-at-<byte>``); the commands after the cut
are babbled again. The writer holds an exclusive lock on its log while it is open
(:func:`~ffksm_lite.runlock.hold_file`), so two processes never append to one log.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import logging
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ffksm_lite.files import atomic_write_bytes
from ffksm_lite.runlock import hold_file

__all__ = ["CorruptFileError", "RecordLayout", "Record", "RecordWriter", "scan"]

log = logging.getLogger(__name__)

MAGIC = b"FFKR"
_HEAD = struct.Struct("<4sII")
_FIXED = struct.Struct("<Bq4d4dd")  # kind, command index, commanded (4), reached (4), time
KIND_SAMPLE, KIND_COLLISION = 0, 1
RECORD_HEADER_BYTES = _HEAD.size
COLLISION_PAYLOAD_BYTES = _FIXED.size


class CorruptFileError(ValueError):
    """A dataset file that is truncated, damaged or inconsistent; the message names it."""

    def __init__(self, path, reason: str):
        self.path, self.reason = str(path), reason
        super().__init__(f"{path}: {reason}")


@dataclass(frozen=True)
class RecordLayout:
    """Shapes of the per-sample payload: image size and whether ground truth is recorded."""

    height: int
    width: int
    ground_truth: bool

    @property
    def _mask_bytes(self) -> int:
        return (self.height * self.width + 7) // 8

    @property
    def sample_payload_bytes(self) -> int:
        n = _FIXED.size + self.height * self.width * 3
        if self.ground_truth:
            n += 2 * self._mask_bytes + 3 * 8
        return n

    def to_dict(self) -> dict:
        return {"height": self.height, "width": self.width, "ground_truth": self.ground_truth}


@dataclass(frozen=True)
class Record:
    kind: int
    command_index: int
    commanded_deg: np.ndarray
    reached_deg: np.ndarray
    time_s: float
    rgb: np.ndarray | None = None  # (H, W, 3) uint8
    gt_body: np.ndarray | None = None  # (H, W) bool
    gt_ee: np.ndarray | None = None
    ee_position_world_m: np.ndarray | None = None


def encode(rec: Record, layout: RecordLayout) -> bytes:
    fixed = _FIXED.pack(rec.kind, rec.command_index, *map(float, rec.commanded_deg), *map(float, rec.reached_deg), rec.time_s)
    parts = [fixed]
    if rec.kind == KIND_SAMPLE:
        rgb = np.ascontiguousarray(rec.rgb, dtype=np.uint8)
        if rgb.shape != (layout.height, layout.width, 3):
            raise ValueError(f"frame has shape {rgb.shape}, the dataset expects {(layout.height, layout.width, 3)}")
        parts.append(rgb.tobytes())
        if layout.ground_truth:
            parts.append(np.packbits(np.asarray(rec.gt_body, bool).reshape(-1)).tobytes())
            parts.append(np.packbits(np.asarray(rec.gt_ee, bool).reshape(-1)).tobytes())
            parts.append(np.asarray(rec.ee_position_world_m, dtype="<f8").tobytes())
    payload = b"".join(parts)
    return _HEAD.pack(MAGIC, len(payload), zlib.crc32(payload)) + payload


def decode(payload: bytes, layout: RecordLayout) -> Record:
    vals = _FIXED.unpack_from(payload, 0)
    kind, idx = vals[0], vals[1]
    cmd, reached, t = np.array(vals[2:6]), np.array(vals[6:10]), vals[10]
    if kind == KIND_COLLISION:
        return Record(kind, idx, cmd, reached, t)
    H, W = layout.height, layout.width
    off = _FIXED.size
    rgb = np.frombuffer(payload, np.uint8, H * W * 3, off).reshape(H, W, 3)
    off += H * W * 3
    body = ee = ee_pos = None
    if layout.ground_truth:
        nb = layout._mask_bytes
        body = np.unpackbits(np.frombuffer(payload, np.uint8, nb, off))[: H * W].reshape(H, W).astype(bool)
        off += nb
        ee = np.unpackbits(np.frombuffer(payload, np.uint8, nb, off))[: H * W].reshape(H, W).astype(bool)
        off += nb
        ee_pos = np.frombuffer(payload, "<f8", 3, off).copy()
    return Record(kind, idx, cmd, reached, t, rgb, body, ee, ee_pos)


def scan(path: str | Path, layout: RecordLayout, stop_at_damage: bool = False) -> tuple[list[Record], int, str]:
    """Read every complete record; returns (records, bytes of the good records, tail) where tail is
    "" (the log ends cleanly), "partial" (an interrupted last write) or "damaged".

    A bad record followed by more data is corruption, not an interrupted write: it raises
    :class:`CorruptFileError`, or with ``stop_at_damage`` ends the scan there (tail "damaged").
    """
    path = Path(path)
    data = path.read_bytes() if path.exists() else b""
    records, off = [], 0
    sizes = {_FIXED.size, layout.sample_payload_bytes}

    def damaged(reason: str):
        if stop_at_damage:
            return records, off, "damaged"
        raise CorruptFileError(path, reason)

    while off < len(data):
        if len(data) - off < _HEAD.size:
            return records, off, "partial"
        magic, n, crc = _HEAD.unpack_from(data, off)
        if magic != MAGIC or n not in sizes:
            return damaged(f"bad record header at byte {off} (record {len(records)})")
        end = off + _HEAD.size + n
        if end > len(data):
            return records, off, "partial"
        payload = data[off + _HEAD.size : end]
        if zlib.crc32(payload) != crc:
            if end == len(data):
                return records, off, "partial"
            return damaged(f"checksum mismatch in record {len(records)} at byte {off}")
        kind = payload[0]
        expected = _FIXED.size if kind == KIND_COLLISION else layout.sample_payload_bytes
        if kind not in (KIND_SAMPLE, KIND_COLLISION) or n != expected:
            return damaged(f"record {len(records)} at byte {off} has kind {kind} and {n} bytes, expected {expected}")
        records.append(decode(payload, layout))
        off = end
    return records, off, ""


class RecordWriter:
    """Appends records durably: flushed after each record, fsync'ed every ``fsync_every``."""

    def __init__(self, path: str | Path, layout: RecordLayout, fsync_every: int = 64):
        self.path, self.layout, self.fsync_every = Path(path), layout, max(1, fsync_every)
        self._f = None
        self._since_sync = 0

    def open(self) -> list[Record]:
        """Open for appending (holding the log's lock); returns the good records already there,
        after dropping a partial tail or cutting the log at a damaged record (see the module)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = open(self.path, "ab")
        try:
            hold_file(f, str(self.path))
            records, good_bytes, tail = scan(self.path, self.layout, stop_at_damage=True)
            if tail == "partial":
                log.warning("%s: dropping an incomplete last record (an interrupted write) at byte %d", self.path, good_bytes)
            elif tail == "damaged":
                with open(self.path, "rb") as r:
                    r.seek(good_bytes)
                    cut = atomic_write_bytes(self.path.with_name(f"{self.path.name}.damaged-at-{good_bytes}"), r.read())
                log.warning(
                    "%s: record %d at byte %d is damaged; the log is cut there: the %d records before it are kept, "
                    "the %d bytes from it on are saved in %s, and the commands after the cut are babbled again",
                    self.path,
                    len(records),
                    good_bytes,
                    len(records),
                    cut.stat().st_size,
                    cut.name,
                )
            f.truncate(good_bytes)
            f.seek(good_bytes)
        except BaseException:
            f.close()
            raise
        self._f = f
        return records

    def append(self, rec: Record) -> None:
        self._f.write(encode(rec, self.layout))
        self._f.flush()
        self._since_sync += 1
        if self._since_sync >= self.fsync_every:
            os.fsync(self._f.fileno())
            self._since_sync = 0

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
            self._f = None

    def __enter__(self) -> RecordWriter:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
