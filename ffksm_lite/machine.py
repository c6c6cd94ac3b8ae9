"""What machine a figure was measured on: written next to every benchmark and chapter metric."""

from __future__ import annotations

import os
import platform
from pathlib import Path

__all__ = ["machine_info"]


def machine_info() -> dict:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()}
