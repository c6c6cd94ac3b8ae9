"""How fast this machine is, measured: which CPU it is, and how fast it multiplies the training
step's matrices.

A CPU's name alone does not tell two machines apart. The book's test suite ran on machines that
both call themselves "AMD EPYC", the same code on both: 12.3 minutes on
one, 32.5 on the other (chapter 4 at ci scale: 229 s against 670 s). A book time (``reproduce``'s
``summary.json``) or a benchmark can only be compared with another if it says which machine it
ran on, and how fast that machine was. So this module records the CPU's vendor, family, model and
stepping, its clock when probed and its vector units, and one measurement:

* ``gemm_gflops``: the float32 throughput of the training step's largest matrix product (one
  batch of 32 images x 64 rays x 24 samples through a 128-wide layer: (49,152 x 128) @
  (128 x 128)), at the given number of threads. Matrix products take most of a training step's
  time (``benchmarks/train_step.py`` measures how much), so the book's training chapters scale
  with this figure. It drifts on a shared machine (15 and 29 GFLOP/s on one thread within half an hour
  here): one reading says how fast the machine was then, not for a whole run.
* the same product in bfloat16, on a CPU where :mod:`ffksm_lite.selfmodel.precision`'s ``"auto"`` policy
  trains in bfloat16 (AMX or AVX-512 BF16 units): there the book's training scales with that
  figure instead (815 against 146 GFLOP/s in float32 on both cores of a Zen 5 EPYC).

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import time

from ffksm_lite.provenance import cpu_identity

__all__ = ["gemm_gflops", "speed_probe", "describe_speed", "TRAIN_STEP_GEMM"]

#: (rows, inner, columns) of the book's training step's largest matrix product
TRAIN_STEP_GEMM = (32 * 64 * 24, 128, 128)


def gemm_gflops(
    threads: int, shape: tuple[int, int, int] = TRAIN_STEP_GEMM, min_seconds: float = 0.25, dtype: str = "float32"
) -> float:
    """GFLOP/s of ``(rows x inner) @ (inner x columns)`` in ``dtype`` (``"float32"`` or
    ``"bfloat16"``) with ``threads`` torch threads:
    the best of a few timed repetitions after a warm-up, at least ``min_seconds`` in all. The
    thread count torch had before is restored."""
    import torch

    if threads < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    if dtype not in ("float32", "bfloat16"):
        raise ValueError(f"dtype must be float32 or bfloat16, got {dtype!r}")
    rows, inner, cols = shape
    before = torch.get_num_threads()
    g = torch.Generator().manual_seed(0)
    kind = getattr(torch, dtype)
    a, b = torch.randn(rows, inner, generator=g).to(kind), torch.randn(inner, cols, generator=g).to(kind)
    out = torch.empty(rows, cols, dtype=kind)
    try:
        torch.set_num_threads(threads)
        torch.mm(a, b, out=out)
        best, spent = float("inf"), 0.0
        while spent < min_seconds or best == float("inf"):
            t0 = time.perf_counter()
            torch.mm(a, b, out=out)
            dt = time.perf_counter() - t0
            best, spent = min(best, dt), spent + dt
    finally:
        torch.set_num_threads(before)
    return 2.0 * rows * inner * cols / best / 1e9


def speed_probe(threads: int | None = None, min_seconds: float = 0.25) -> dict:
    """The CPU's identity and the training step's matrix product's float32 GFLOP/s at one thread
    and at ``threads`` (default: torch's, every core), rounded to one decimal, and its bfloat16
    GFLOP/s too (``gemm_bf16_gflops_by_threads``) on a CPU with native bfloat16 units: about a
    second for each."""
    import torch

    from ffksm_lite.selfmodel.precision import cpu_has_native_bf16

    threads = threads or torch.get_num_threads()
    cpu = cpu_identity()
    out = {"cpu": cpu, "gemm": "x".join(map(str, TRAIN_STEP_GEMM))}
    dtypes = {"gemm_gflops_by_threads": "float32"}
    if cpu_has_native_bf16():  # where the "auto" policy trains in bfloat16
        dtypes["gemm_bf16_gflops_by_threads"] = "bfloat16"
    for key, dtype in dtypes.items():
        counts = (1, threads) if threads > 1 else (1,)
        out[key] = {str(t): round(gemm_gflops(t, min_seconds=min_seconds, dtype=dtype), 1) for t in counts}
    return out


def describe_speed(speed: dict | None) -> str:
    """One line for a reader: ``speed_probe``'s record as the CPU's identity and its GFLOP/s,
    e.g. "family 23 model 1, 2.0 GHz, avx2 fma; the step's matrix product 28.6 GFLOP/s on 1
    thread, 51.3 on 2". An empty string for a record from before the probe existed."""
    if not speed:
        return ""
    cpu = speed.get("cpu") or {}
    parts = []
    if cpu.get("family") is not None:
        parts.append(f"family {cpu['family']} model {cpu.get('model')}")
    if cpu.get("mhz"):
        parts.append(f"{cpu['mhz'] / 1000:.1f} GHz")
    if cpu.get("units"):
        parts.append(" ".join(cpu["units"]))

    def rates(key: str) -> str:
        by_threads = sorted((int(k), v) for k, v in (speed.get(key) or {}).items())
        if not by_threads:
            return ""
        (t1, g1), *rest = by_threads
        return f"{g1:.1f} GFLOP/s on {t1} thread{'s' if t1 > 1 else ''}" + "".join(f", {g:.1f} on {t}" for t, g in rest)

    fp32, bf16 = rates("gemm_gflops_by_threads"), rates("gemm_bf16_gflops_by_threads")
    gemm = f"the step's matrix product {fp32}" if fp32 else ""
    if gemm and bf16:
        gemm += f" (bfloat16: {bf16})"
    return "; ".join(filter(None, (", ".join(parts), gemm)))
