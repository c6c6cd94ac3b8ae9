"""Where and from what a figure was measured: the machine and the code, written next to every
benchmark, chapter metric and shipped checkpoint's metrics (the provenance a reviewer checks).

Infrastructure of the book, not the paper: no chapter explains it; the README does.
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from ffksm_lite.book.hardware import cpu_identity
from ffksm_lite.files import sha256_file

__all__ = [
    "machine_info",
    "code_version",
    "package_code_sha256",
    "loaded_modules_sha256",
    "modules_changed",
    "modules_edited_during_run",
    "process_start_epoch",
    "package_versions",
    "provenance",
    "repository_root",
]

_VERSIONED = ("torch", "numpy", "pybullet", "trimesh", "scipy")


def repository_root() -> Path:
    """The folder that holds the ``ffksm_lite`` package (the repository, for a checkout)."""
    return Path(__file__).resolve().parents[1]


def machine_info() -> dict:
    """The CPU's name and identity (:func:`~ffksm_lite.book.hardware.cpu_identity`: two machines that
    both call themselves "AMD EPYC" ran the book's tests at 12 and 32 minutes), its core count,
    Python, the platform and the allocator settings."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    # the allocator settings ./dev exports change timings (benchmarks/allocator.py), never results
    allocator = {k: v for k, v in sorted(os.environ.items()) if k.startswith("MALLOC_") and k.endswith("_")}
    return {
        "cpu": cpu,
        "cpu_identity": cpu_identity(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "allocator": allocator,
    }


def code_version(root: Path | None = None, profile: str | None = None) -> dict:
    """The git commit of the code and whether tracked files differ from it (``dirty``), and the
    package modules this process imported (``modules``).

    ``profile``: the profile the measurement ran at, recorded in place of the profiles module's
    file (``ffksm_lite/book/profiles.py#profile=NAME``, :func:`~ffksm_lite.book.fingerprint.profile_sha256`):
    editing another profile's values leaves the figure current. ``""``: a measurement that reads
    no profile (the shipped models), current whatever the profiles' values. ``None``: the whole
    file. An edit of the file during the run still marks the figure stale (``edited_during_run``).
    ``{"commit": None, ...}`` outside a git checkout (an installed package, an exported tree).
    """
    root = root or repository_root()

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    modules = loaded_modules_sha256(root)
    edited = modules_edited_during_run(modules, root)
    if profile is not None:
        _tag_profiles_module(modules, profile, root)
    return {
        "commit": commit,
        "dirty": bool(status) if status is not None else None,
        "package_sha256": package_code_sha256(root),
        "modules": modules,
        "edited_during_run": edited,
    }


def _tag_profiles_module(modules: dict[str, str], profile: str, root: Path) -> None:
    """Replace the profiles module's file hash in ``modules`` by what a measurement at ``profile``
    depends on of it (see :func:`code_version`); a profile the file lacks keeps the whole file."""
    from ffksm_lite.book.fingerprint import PROFILE_TAG, PROFILES_MODULE, profile_sha256

    if PROFILES_MODULE not in modules:
        return
    try:
        sha = profile_sha256(root, profile)
    except ValueError:
        return
    del modules[PROFILES_MODULE]
    modules[f"{PROFILES_MODULE}{PROFILE_TAG}{profile}"] = sha


def package_code_sha256(root: Path | None = None) -> str:
    """SHA-256 over the package's Python sources and the pinned environment: a figure measured
    under another value was measured with other code (the results table marks it stale)."""
    root = root or repository_root()
    h = hashlib.sha256()
    for f in sorted((root / "ffksm_lite").rglob("*.py")) + [root / "environment.txt"]:
        if f.exists():
            h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def loaded_modules_sha256(root: Path | None = None) -> dict[str, str]:
    """SHA-256 of every package module this process has imported, by path from the repository root:
    the code a measurement actually ran (a figure is stale once one of them changes)."""
    root = root or repository_root()
    pkg = (root / "ffksm_lite").resolve()
    out = {}
    for mod in list(sys.modules.values()):
        f = getattr(mod, "__file__", None)
        if f and Path(f).resolve().is_relative_to(pkg) and Path(f).exists():
            out[str(Path(f).resolve().relative_to(root.resolve()))] = sha256_file(f)
    return dict(sorted(out.items()))


def process_start_epoch() -> float | None:
    """When this process started (seconds since the epoch; Linux's /proc), None where unknown."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        boot = next(int(ln.split()[1]) for ln in Path("/proc/stat").read_text().splitlines() if ln.startswith("btime"))
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def modules_edited_during_run(modules: dict[str, str], root: Path | None = None) -> list[str]:
    """The recorded modules whose file changed after this process started: the hash recorded for
    them may not be the code that ran (the results table treats such a figure as stale)."""
    start = process_start_epoch()
    root = root or repository_root()
    if start is None:
        return []
    return [p for p in modules if (root / p).exists() and (root / p).stat().st_mtime > start]


def modules_changed(modules: dict[str, str] | None, root: Path | None = None) -> list[str]:
    """Which of the recorded ``modules`` (path -> sha256) differ from this checkout's files now;
    every one of them when nothing was recorded (a figure of unknown code). A path ending in
    ``#code`` is a notebook whose code cells were recorded (:func:`ffksm_lite.book.fingerprint.code_sha256`):
    editing its prose leaves its figures current; ``ffksm_lite/book/profiles.py#profile=NAME`` is the
    values of the profile the figure was measured at: editing another profile leaves it current."""
    if not modules:
        return ["(no code recorded)"]
    root = root or repository_root()
    return [p for p, sha in modules.items() if _recorded_sha(root, p) != sha]


CODE_CELLS = "#code"  # a recorded path ending so is a notebook's code cells (its prose left out)


def _recorded_sha(root: Path, recorded: str) -> str | None:
    from ffksm_lite.book.fingerprint import PROFILE_TAG, PROFILES_MODULE, code_sha256, profile_sha256

    rel, tag, profile = recorded.partition(PROFILE_TAG)
    path = root / rel.removesuffix(CODE_CELLS)
    if not path.exists():
        return None
    if tag:
        if rel != PROFILES_MODULE:
            return None  # not a key this book writes: of unknown code
        try:
            return profile_sha256(root, profile)
        except Exception:  # the profile is gone, or the file does not run now: of other code
            return None
    if recorded.endswith(CODE_CELLS):
        return code_sha256(path)
    return sha256_file(path)


def package_versions(names: tuple[str, ...] = _VERSIONED) -> dict:
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance(root: Path | None = None, profile: str | None = None) -> dict:
    """Code (commit, dirty, modules: ``profile`` as in :func:`code_version`), package versions and
    machine of a measurement."""
    return {"code": code_version(root, profile), "versions": package_versions(), "machine": machine_info()}
