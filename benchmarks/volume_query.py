"""Benchmark: the paper's 100x100x64 volume query, plain against coarse-to-fine, float32 and bfloat16.

    ./dev run python benchmarks/volume_query.py            # the shipped arm2 whole-body model

Times one pose's query (640,000 points: 64 samples on each of the 100x100 camera rays) over
``--poses`` test poses with the machine's threads, after one warm-up query, and checks that the
fast query calls the same points occupied as the plain one. The target is 0.1 s on 2 CPU cores
(the paper: 0.3 s on an RTX 3090; the authors' code measured here: 1.7 to 4.1 s). Writes
benchmarks/results/volume_query.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from results_format import fmt, where, write

from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.query import VolumeConfig, volume_query
from ffksm_lite.selfmodel.shipped import load_shipped


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def present(result: dict) -> dict:
    """Its rows of the results table (one per variant: its time, and its disagreement with the
    plain query) and its table on the measurements page (:mod:`results_format`)."""
    total = result["poses"] * result["occupied_points_mean"]
    rows, table = [], []
    for variant, sec in result["seconds_median"].items():
        bad = result["occupied_mismatch_points_total"][variant]
        rows.append(
            {
                "claim": "volume_query_s",
                "text": f"{sec:.3f} s; {bad} of {total:.0f} occupied points differ from plain fp32",
                "values": {"volume_query_s": sec, "volume_query_mismatch": bad},
                "scale": f"{result['poses']} random poses, {result['model']}",
                "label": variant.replace("_", " "),
            }
        )
        table.append([variant.replace("_", " "), fmt(sec), fmt(result["seconds_max"][variant]), str(bad)])
    return {
        "rows": rows,
        "tables": [
            {
                "title": f"The 100x100x64 volume query ({result['points_per_query']} points), {where(result)}",
                "header": ["variant", "median s", "max s", "occupied points that differ from plain fp32"],
                "rows": table,
                "note": f"{result['poses']} random poses of {result['model']}; the book's goal is {result['target_s']} s on 2 CPU cores",
            }
        ],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="arm2_body", help="a shipped checkpoint")
    ap.add_argument("--poses", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "volume_query.json")
    args = ap.parse_args()
    sm, shipped_metrics = load_shipped(args.model)
    threshold = shipped_metrics["occupancy_threshold"]["chosen"]
    rng = np.random.default_rng(args.seed)
    poses = rng.uniform(-90, 90, (args.poses, 4))
    variants = {
        "plain_fp32": (VolumeConfig(threshold=threshold), False),
        "fast_fp32": (VolumeConfig(threshold=threshold), True),
        "plain_bf16": (VolumeConfig(threshold=threshold, bf16="on"), False),
        "fast_bf16": (VolumeConfig(threshold=threshold, bf16="on"), True),
    }
    seconds = {k: [] for k in variants}
    mismatch = {k: 0 for k in variants}
    occupied = []
    for pose in poses:
        ref = volume_query(sm, pose, variants["plain_fp32"][0], fast=False).occupied
        occupied.append(int(ref.sum()))
        for name, (cfg, fast) in variants.items():
            volume_query(sm, pose, cfg, fast=fast)  # warm-up
            seconds[name] += _time(lambda cfg=cfg, fast=fast, pose=pose: volume_query(sm, pose, cfg, fast=fast), 2)
            mismatch[name] += int((volume_query(sm, pose, cfg, fast=fast).occupied != ref).sum())
    result = {
        "benchmark": "volume_query",
        "date_utc": utc_timestamp(),
        **provenance(),
        "torch_threads": torch.get_num_threads(),
        "model": args.model,
        "poses": args.poses,
        "points_per_query": 100 * 100 * 64,
        "threshold": threshold,
        "occupied_points_mean": float(np.mean(occupied)),
        "seconds_median": {k: statistics.median(v) for k, v in seconds.items()},
        "seconds_max": {k: max(v) for k, v in seconds.items()},
        "occupied_mismatch_points_total": mismatch,
        "speedup_fast_bf16_over_plain_fp32": statistics.median(seconds["plain_fp32"]) / statistics.median(seconds["fast_bf16"]),
        "target_s": 0.1,
    }
    write(args.out, result, present)
    print(
        json.dumps({k: result[k] for k in ("seconds_median", "occupied_mismatch_points_total", "occupied_points_mean")}, indent=2)
    )


if __name__ == "__main__":
    main()
