"""One writer per run folder: a lock file that names its holder.

``collect``, ``train`` and ``record`` write into one folder for minutes or hours, and resume from
what is there. Two of them on the same folder would interleave their records (a collection with
duplicated commands split across train and test) or overwrite each other's checkpoints, so each
takes :func:`run_lock` first. The lock is ``.ffksm.lock`` in the folder, held with ``flock`` for as
long as the run lives; the operating system drops it when the process dies, however it dies, so
a stale lock of a dead process is simply taken over (and said so). The file holds the holder's
pid, host, verb and start time, for the message a second run gets.

:func:`hold_file` is the same rule for one file (a collection worker's record log): a worker
process that outlived its parent still holds its log, and a new collection refuses to start on
it instead of writing beside it.

Where ``fcntl`` is missing (Windows), the lock falls back to a pid file created exclusively; a
holder that is no longer running on this host counts as stale.

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import socket
from contextlib import contextmanager
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None

__all__ = ["LOCK_NAME", "RunFolderBusyError", "run_lock", "hold_file", "file_is_held", "folder_is_held"]

log = logging.getLogger(__name__)

LOCK_NAME = ".ffksm.lock"


class RunFolderBusyError(RuntimeError):
    """Another live process writes this folder (or file); the message names it."""


def _holder_text(info: dict) -> str:
    if not info:
        return "another process"
    return (
        f"`{info.get('verb', '?')}` (pid {info.get('pid', '?')} on {info.get('host', '?')}, since {info.get('started_utc', '?')})"
    )


def _read_info(path: Path) -> dict:
    try:
        info = json.loads(path.read_text(encoding="utf-8") or "{}")
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _my_info(verb: str) -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "verb": verb,
        "started_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


@contextmanager
def run_lock(folder: str | Path, verb: str):
    """Hold ``folder``'s lock while the block runs; :class:`RunFolderBusyError` if a live process holds it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    if fcntl is None:
        with _pid_file_lock(path, verb):
            yield path
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunFolderBusyError(
                f"{folder} is being written by {_holder_text(_read_info(path))}; one run per folder: wait for it to end "
                "or stop it, or choose another folder"
            ) from None
        old = _read_info(path)
        if old.get("pid") and old.get("pid") != os.getpid():
            log.info("%s: taking over the lock of %s, which is no longer running", folder, _holder_text(old))
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(_my_info(verb)).encode())
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # closing drops the flock


@contextmanager
def _pid_file_lock(path: Path, verb: str):
    for _ in range(2):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            break
        except FileExistsError:
            old = _read_info(path)
            if old.get("host") == socket.gethostname() and isinstance(old.get("pid"), int) and _pid_alive(old["pid"]):
                raise RunFolderBusyError(f"{path.parent} is being written by {_holder_text(old)}; one run per folder") from None
            log.info("%s: taking over the stale lock of %s", path.parent, _holder_text(old))
            path.unlink(missing_ok=True)
    else:
        raise RunFolderBusyError(f"{path.parent}: could not take its lock {path}")
    try:
        os.write(fd, json.dumps(_my_info(verb)).encode())
        os.close(fd)
        yield path
    finally:
        path.unlink(missing_ok=True)


def hold_file(f, what: str) -> None:
    """Take an exclusive lock on the open file ``f`` for as long as it stays open (POSIX); a held
    file raises :class:`RunFolderBusyError` naming it."""
    if fcntl is None:
        return
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise RunFolderBusyError(
            f"{what} is held by another live process (a worker of an earlier run still writing?); stop it before running again"
        ) from None


def file_is_held(path: str | Path) -> bool:
    """Whether another process holds :func:`hold_file`'s lock on ``path`` now."""
    if fcntl is None or not Path(path).exists():
        return False
    with open(path, "rb") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return False


def folder_is_held(folder: str | Path) -> bool:
    """Whether a live process holds ``folder``'s :func:`run_lock` now."""
    return file_is_held(Path(folder) / LOCK_NAME)
