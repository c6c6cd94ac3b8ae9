"""Durable file writing: atomic replaces, checksums, JSON and the time stamps records carry.

Every file the book writes goes through here, so that an interrupted run never leaves a
half-written file under the final name: data goes to a temporary file in the same folder,
is flushed and fsync'ed, then renamed over the target (atomic on POSIX).

Used by every layer; no chapter explains it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_write_with",
    "sha256_file",
    "read_json",
    "utc_timestamp",
    "json_fields",
    "check_writable",
]


def atomic_write_with(path: str | Path, write: Callable[[Any], None], mode: str = "wb") -> Path:
    """Call ``write(fileobj)`` on a temporary file next to ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write_with(path, lambda f: f.write(data), "wb")


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json(path: str | Path) -> Any:
    """Read a JSON file; a missing or malformed file raises ``ValueError`` naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc


def sha256_file(path: str | Path, chunk_bytes: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(chunk_bytes):
            h.update(chunk)
    return h.hexdigest()


def utc_timestamp() -> str:
    """Now, as every record of the book writes it: ``2026-12-21T14:34:01Z``."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _plain(value):
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def json_fields(result, leave_out: tuple[str, ...] = ()) -> dict:
    """A dataclass result as the JSON a chapter or a command writes: its fields, nested results
    and configs by their ``to_dict()``, less ``leave_out`` (its arrays, say)."""
    return {f: _plain(getattr(result, f)) for f in result.__dataclass_fields__ if f not in leave_out}


def check_writable(path: str | Path, folder: bool = False) -> Path:
    """Refuse, before any work, an output path that cannot be written: a file where a folder is
    asked (``folder``) or a folder where a file is, or a place this process may not write (the
    nearest folder that exists, read-only). ValueError saying which path and what to do."""
    path = Path(path)
    if path.exists():
        if folder and not path.is_dir():
            raise ValueError(f"{path}: a file, not a folder; choose another --out")
        if not folder and path.is_dir():
            raise ValueError(f"{path}: a folder, not a file; give a file name with --out")
    existing = path if path.exists() else next((p for p in path.parents if p.exists()), Path("."))
    if not existing.is_dir():
        raise ValueError(f"{path}: {existing} is a file, so nothing can be written under it; choose another --out")
    if not os.access(existing if existing != path or folder else path.parent, os.W_OK):
        raise ValueError(f"{path}: {existing} cannot be written by this user; choose another --out")
    return path
