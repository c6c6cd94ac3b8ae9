"""One bfloat16 policy for every place the self-model runs: training, the volume query, the
collision test, the viewer.

A policy is ``"auto"`` (bfloat16 matmuls on CPUs that multiply bfloat16 natively, float32
elsewhere), ``"on"`` (bfloat16 on any CPU) or ``"off"`` (float32). bfloat16 only ever applies on
the CPU (autocast); on a GPU every policy runs float32. The sums along rays and the occupancy are
float32 either way (:func:`~ffksm_lite.selfmodel.model.occupancy`).

Which CPUs ``"auto"`` picks, measured (the book's measurements page): a CPU whose /proc/cpuinfo lists AMX
(``amx_bf16``: Intel Sapphire Rapids and later) or AVX-512 BF16 (``avx512_bf16``: Intel Cooper
Lake, AMD Zen 4 and later). On an Intel Xeon with AMX bfloat16 trained the recipe about 1.5
times faster; on a 2-core AMD EPYC of family 26 (Zen 5) the training step's largest matrix product
ran at 815 GFLOP/s in bfloat16 against 146 in float32 on both cores, and the model's training step
took less than half its float32 time, and on one of family 25 model 17 (Zen 4) 0.52 of it
(``benchmarks/train_step.py``). A CPU with neither has no
bfloat16 product instructions, so ``"auto"`` keeps float32 there. bfloat16 changes occupancy values by about
1e-2; the shipped models were trained in it (on the Xeon) and every chapter's claims are asserted
under whichever policy the machine resolves. A training's learning curve (its validation MSE)
is scored in the training's precision; the chapters' test scores always in float32.

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

from pathlib import Path

import torch

__all__ = ["BF16_POLICIES", "NATIVE_BF16_UNITS", "check_bf16", "use_bf16", "cpu_has_native_bf16"]

BF16_POLICIES = ("auto", "on", "off")

#: /proc/cpuinfo flags of units that multiply bfloat16 matrices natively (oneDNN uses either)
NATIVE_BF16_UNITS = ("amx_bf16", "avx512_bf16")


def cpu_has_native_bf16(cpuinfo: str | None = None) -> bool:
    """Whether this CPU (or the /proc/cpuinfo text given) lists a unit of :data:`NATIVE_BF16_UNITS`
    in its flags. False where /proc/cpuinfo cannot be read (another OS)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return False
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            return any(unit in value.split() for unit in NATIVE_BF16_UNITS)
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
    return policy == "on" or cpu_has_native_bf16()
