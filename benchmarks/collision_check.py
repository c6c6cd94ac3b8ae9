"""Benchmark: the planner's self-model collision test, every grid point against coarse to fine.

    ./dev run python benchmarks/collision_check.py           # the book's scene, shipped arm2 body model

Draws ``--configs`` random configurations in the joint limits, times the collision test on them
in one batch with every grid point (the reference) and coarse to fine (the planner's), in
float32 and in bfloat16 (the ``"auto"`` policy: on CPUs with AMX or AVX-512 BF16; elsewhere both
rows run float32), and counts the configurations where a variant disagrees with the float32
reference. The issue asks for a test fast enough for RRT. Writes benchmarks/results/collision_check.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from results_format import write

from ffksm_lite.files import utc_timestamp
from ffksm_lite.paths import data_dir
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.rrt import CollisionChecker, load_scene


def present(result: dict) -> dict:
    """Its rows of the results table, one per variant (:mod:`results_format`)."""
    return {
        "rows": [
            {
                "claim": "collision_check_rate",
                "text": f"{v['configs_per_s']:.0f}/s; {v.get('disagree_with_reference', 0)} disagree with every point fp32",
                "values": {"collision_check_rate": v["configs_per_s"]},
                "scale": f"{result['configs']} random configurations, book scene",
                "label": variant.replace("_", " "),
            }
            for variant, v in result["variants"].items()
        ]
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", type=Path, default=data_dir() / "scenes" / "rrt_scene.json")
    ap.add_argument("--configs", type=int, default=500)
    ap.add_argument("--margin-m", type=float, default=0.02)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "collision_check.json")
    args = ap.parse_args()
    sm, meta = load_shipped("arm2_body")
    scene = load_scene(args.scene)
    threshold = meta["occupancy_threshold"]["chosen"]
    q = np.random.default_rng(args.seed).uniform(-90, 90, (args.configs, 4))
    rows, reference = {}, None
    for name, floor, bf16 in [
        ("every_point_fp32", None, "off"),
        ("coarse_to_fine_fp32", 0.25, "off"),
        ("every_point_bf16", None, "auto"),
        ("coarse_to_fine_bf16", 0.25, "auto"),
    ]:
        checker = CollisionChecker(sm, scene, threshold, args.margin_m, bf16=bf16, coarse_floor=floor)
        checker.collides(q[:8])  # warm-up
        t = time.perf_counter()
        hit = checker.collides(q)
        seconds = time.perf_counter() - t
        reference = hit if reference is None else reference
        rows[name] = {
            "configs_per_s": args.configs / seconds,
            "collides": int(hit.sum()),
            "bf16": checker.bf16,
            "disagree_with_reference": int((hit != reference).sum()),
            "missed_vs_reference": int((~hit & reference).sum()),
            "points": len(checker.points_world),
        }
        print(
            f"{name:22s} {rows[name]['configs_per_s']:7.1f} configurations/s, {rows[name]['collides']} collide, "
            f"{rows[name]['disagree_with_reference']} disagree with every_point_fp32"
        )
    result = {
        "benchmark": "collision_check",
        "date_utc": utc_timestamp(),
        "torch_threads": torch.get_num_threads(),
        "scene": str(args.scene),
        "configs": args.configs,
        "margin_m": args.margin_m,
        "threshold": threshold,
        "seed": args.seed,
        **provenance(),
        "variants": rows,
    }
    write(args.out, result, present)
    print(json.dumps({k: round(v["configs_per_s"], 1) for k, v in rows.items()}))


if __name__ == "__main__":
    main()
