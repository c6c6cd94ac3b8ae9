"""Benchmark: rendering whole silhouettes, by points per network call, in float32.

    ./dev run python benchmarks/render_chunks.py            # the shipped arm2 whole-body model

Every test score, validation curve and damage score of the book renders silhouettes with
:meth:`ffksm_lite.selfmodel.view.SelfModel.render_images` (coarse to fine, 64 samples per ray). Its
``chunk_points`` sets how many points go through the network in one call; this script renders
``--images`` random poses at each size, in rounds that start with another size each time (the
machine's speed drifts), at one thread (what a chapter gets in one of the book's two lanes) and
at all of the machine's, and checks that every size gives the pixels of one call per image (the
size before ``render_rays_chunked``). Writes ``benchmarks/results/render_chunks.json`` with the
machine; the ratios to one call per image are the result, the seconds are this machine's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from ffksm_lite.files import atomic_write_json, utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.shipped import load_shipped

ONE_CALL = 10**9  # points per call that no image reaches: one call per image, as before chunking
SIZES = (ONE_CALL, 65536, 16384, 8192, 4096, 2048)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="arm2_body", help="a shipped checkpoint")
    ap.add_argument("--images", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "render_chunks.json")
    args = ap.parse_args()
    if min(args.images, args.rounds) < 1:
        ap.error("--images and --rounds must be at least 1")
    sm, _ = load_shipped(args.model)
    poses = np.random.default_rng(args.seed).uniform(-80, 80, (args.images, 4))
    reference = sm.render_images(poses, chunk_points=ONE_CALL)
    all_threads = torch.get_num_threads()
    by_threads = {}
    for threads in sorted({1, all_threads}):
        torch.set_num_threads(threads)
        seconds: dict[int, list[float]] = {n: [] for n in SIZES}
        worst = {n: 0.0 for n in SIZES}
        sm.render_images(poses[:2])  # warm-up
        for r in range(args.rounds):
            for n in SIZES[r % len(SIZES) :] + SIZES[: r % len(SIZES)]:
                t = time.perf_counter()
                out = sm.render_images(poses, chunk_points=n)
                seconds[n].append(time.perf_counter() - t)
                worst[n] = max(worst[n], float((out - reference).abs().max()))
        one = statistics.median(seconds[ONE_CALL])
        by_threads[str(threads)] = {
            ("one_call_per_image" if n == ONE_CALL else str(n)): {
                "seconds_median": round(statistics.median(seconds[n]), 3),
                "over_one_call": round(statistics.median(seconds[n]) / one, 3),
                "max_pixel_difference": worst[n],
            }
            for n in SIZES
        }
    torch.set_num_threads(all_threads)
    result = {
        "benchmark": "render_chunks",
        "date_utc": utc_timestamp(),
        **provenance(),
        "model": args.model,
        "images": args.images,
        "rounds": args.rounds,
        "by_threads": by_threads,
    }
    atomic_write_json(args.out, result)
    print(json.dumps(by_threads, indent=1))


if __name__ == "__main__":
    main()
