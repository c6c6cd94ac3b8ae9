"""Where and from what a figure was measured: the machine and the code, written next to every
benchmark, chapter metric and shipped checkpoint's metrics, so that a reader can check a figure
against the code and the machine that made it.

What a recorded hash means later (whether a figure is stale) is the book's to judge
(:mod:`ffksm_lite.book.fingerprint`); this module only records.

Used by every chapter (through its metrics) and by the shipped models; no chapter explains it.
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from ffksm_lite.files import sha256_file
from ffksm_lite.paths import repository_root

__all__ = [
    "machine_info",
    "code_version",
    "package_code_sha256",
    "loaded_modules_sha256",
    "cpu_identity",
    "modules_edited_during_run",
    "process_start_epoch",
    "package_versions",
    "provenance",
]

_VERSIONED = ("torch", "numpy", "pybullet", "trimesh", "scipy")

#: vector and matrix units that change how fast torch runs on a CPU, as /proc/cpuinfo names them
_UNITS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile", "asimd", "sve")


def cpu_identity(cpuinfo: str | None = None) -> dict:
    """The first CPU's identity from ``/proc/cpuinfo`` (or the text given): name, vendor, family,
    model and stepping (numbers, as the kernel prints them), clock in MHz when read (it changes
    under frequency scaling), and which of the units torch uses it has. Keys it cannot read are ``None`` (another OS, a container without /proc)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    first: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if first:
                break  # the first processor's block is enough: the cores of a VM are alike
            continue
        key, _, value = line.partition(":")
        first.setdefault(key.strip(), value.strip())

    def number(key: str) -> int | None:
        try:
            return int(first[key], 0)
        except (KeyError, ValueError):
            return None

    try:
        mhz = round(float(first["cpu MHz"]))
    except (KeyError, ValueError):
        mhz = None
    flags = set((first.get("flags") or first.get("Features") or "").split())
    return {
        "name": first.get("model name"),
        "vendor": first.get("vendor_id"),
        "family": number("cpu family"),
        "model": number("model"),
        "stepping": number("stepping"),
        "mhz": mhz,
        "units": [u for u in _UNITS if u in flags],
    }


def machine_info() -> dict:
    """The CPU's name and identity (:func:`cpu_identity`: two machines that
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


def code_version(root: Path | None = None) -> dict:
    """The git commit of the code and whether tracked files differ from it (``dirty``), the
    package modules this process imported (``modules``: path -> SHA-256) and those edited while it
    ran (``edited_during_run``: the hash recorded for them may not be the code that ran).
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
    return {
        "commit": commit,
        "dirty": bool(status) if status is not None else None,
        "package_sha256": package_code_sha256(root),
        "modules": modules,
        "edited_during_run": edited,
    }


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


def package_versions(names: tuple[str, ...] = _VERSIONED) -> dict:
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance(root: Path | None = None) -> dict:
    """Code (:func:`code_version`), package versions and machine of a measurement."""
    return {"code": code_version(root), "versions": package_versions(), "machine": machine_info()}
