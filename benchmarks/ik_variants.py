"""Benchmark: two speed-ups of the gradient IK that were measured and not adopted.

    ./dev run python benchmarks/ik_variants.py [--points 100] [--rounds 2]

Chapter 6's spiral (``ffksm_lite.tasks.spiral.spiral_experiment`` with the shipped ``arm2_ee``
model, executed in pybullet) solved three ways, at one thread (what a chapter gets in one of the
book's two lanes), in rounds that start with another variant each time (the machine's speed
drifts):

* ``plain``: the book's IK (:func:`ffksm_lite.tasks.ik.solve_ik`);
* ``frozen_weights``: the same with the model's parameters set not to require gradients during
  each solve, so that the backward pass computes the angles' gradient only;
* ``bf16``: the end-effector estimate's network passes under bfloat16 autocast (the occupancy
  cast back to float32 before the weighted mean).

The variants are applied here by wrapping the package's functions for the length of one run, not
by changing the package. Records each variant's solve seconds, its ratio to ``plain``, the true
error along the spiral and whether its executed path equals ``plain``'s to the bit. Writes
``benchmarks/results/ik_variants.json`` with the machine; the ratios and errors are the result.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
from pathlib import Path

import numpy as np
import torch

import ffksm_lite.selfmodel.query as query
import ffksm_lite.tasks.ik as ik
import ffksm_lite.tasks.spiral as spiral
from ffksm_lite.files import atomic_write_json, utc_timestamp
from ffksm_lite.provenance import provenance


@contextlib.contextmanager
def _wrapped(module, name: str, make):
    """``module.name`` replaced by ``make(original)`` inside the block, restored after it."""
    original = getattr(module, name)
    setattr(module, name, make(original))
    try:
        yield
    finally:
        setattr(module, name, original)


def _frozen_weights(solve_ik):
    def solve(ee, *args, **kwargs):
        params = list(ee.sm.model.parameters())
        flags = [p.requires_grad for p in params]
        for p in params:
            p.requires_grad_(False)
        try:
            return solve_ik(ee, *args, **kwargs)
        finally:
            for p, flag in zip(params, flags, strict=True):
                p.requires_grad_(flag)

    return solve


def _bf16(occupancy):
    def occ(self, features, a23_rad):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = occupancy(self, features, a23_rad)
        return out.float()

    return occ


VARIANTS = {
    "plain": contextlib.nullcontext,
    # run_spiral calls ik.solve_trajectory, which looks solve_ik up in ik's namespace
    "frozen_weights": lambda: _wrapped(ik, "solve_ik", _frozen_weights),
    "bf16": lambda: _wrapped(query.EndEffectorModel, "_occupancy", _bf16),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=100, help="spiral points (chapter 6 at ci: 100)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "ik_variants.json")
    args = ap.parse_args()
    if min(args.points, args.rounds) < 1:
        ap.error("--points and --rounds must be at least 1")
    all_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    names = list(VARIANTS)
    seconds: dict[str, list[float]] = {n: [] for n in names}
    runs = {}
    for r in range(args.rounds):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            with VARIANTS[name]():
                res = spiral.spiral_experiment(spiral.SpiralConfig(points=args.points), progress=False)
            seconds[name].append(res.solve_seconds)
            runs[name] = res
    torch.set_num_threads(all_threads)
    plain = statistics.median(seconds["plain"])
    variants = {
        name: {
            "solve_seconds_median": round(statistics.median(seconds[name]), 2),
            "over_plain": round(statistics.median(seconds[name]) / plain, 3),
            "true_error_mm_median": round(runs[name].true_error_mm.median, 3),
            "true_error_mm_p90": round(runs[name].true_error_mm.p90, 3),
            "converged_fraction": runs[name].converged_fraction,
            "path_equals_plain": bool(np.array_equal(runs[name].true_world_m, runs["plain"].true_world_m)),
        }
        for name in names
    }
    result = {
        "benchmark": "ik_variants",
        "date_utc": utc_timestamp(),
        **provenance(),
        "model": "arm2_ee",
        "points": args.points,
        "rounds": args.rounds,
        "threads": 1,
        "variants": variants,
    }
    atomic_write_json(args.out, result)
    print(json.dumps(variants, indent=1))


if __name__ == "__main__":
    main()
