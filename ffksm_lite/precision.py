"""One bfloat16 policy for every place the self-model runs: training, the volume query, the
collision test, the viewer.

A policy is ``"auto"`` (bfloat16 matmuls on CPUs with AMX units, float32 elsewhere), ``"on"``
(bfloat16 on any CPU) or ``"off"`` (float32). bfloat16 only ever applies on the CPU (autocast);
on a GPU every policy runs float32. The sums along rays and the occupancy are float32 either way
(:func:`~ffksm_lite.model.occupancy`). Measured on this book's machine (README): bfloat16 speeds
training up about 1.5x on AMX and changes occupancy values by about 1e-2.

Infrastructure of the book, not the paper: no chapter explains it; the README does. Chapter 3 measures what bfloat16 buys.
"""

from __future__ import annotations

from pathlib import Path

import torch

__all__ = ["BF16_POLICIES", "check_bf16", "use_bf16", "cpu_has_amx"]

BF16_POLICIES = ("auto", "on", "off")


def cpu_has_amx() -> bool:
    """Whether this CPU has AMX units for bfloat16 (Linux: ``amx_bf16`` in /proc/cpuinfo)."""
    try:
        return "amx_bf16" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


def check_bf16(policy: str) -> str:
    """``policy`` if it is one of :data:`BF16_POLICIES`; ValueError otherwise."""
    if policy not in BF16_POLICIES:
        raise ValueError(f"bf16 must be one of {', '.join(BF16_POLICIES)}, got {policy!r}")
    return policy


def use_bf16(policy: str, device: torch.device | str) -> bool:
    """Whether to run bfloat16 autocast under ``policy`` on ``device``."""
    check_bf16(policy)
    if torch.device(device).type != "cpu" or policy == "off":
        return False
    return policy == "on" or cpu_has_amx()
