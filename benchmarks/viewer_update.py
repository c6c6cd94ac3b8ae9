"""Benchmark: one update of the pose viewer (chapter 5's sliders), with and without the figure.

    ./dev run python benchmarks/viewer_update.py

Times, over ``--poses`` random poses after one warm-up, the view computation (the true
silhouette, the volume query that also gives the rendered silhouette, the true body's surface
points) and the matplotlib redraw of the figure (Agg). The viewer is "fast enough to drag" when
the sum stays well under a second. Writes benchmarks/results/viewer_update.json.
"""

from __future__ import annotations

import argparse
import statistics
import time

import matplotlib
import numpy as np
import torch
from results_format import write

from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.viz.viewer import PoseViewer


def present(result: dict) -> dict:
    """Its row of the results table (:mod:`results_format`)."""
    med = result["seconds_median"]
    return {
        "rows": [
            {
                "claim": "viewer_update_ms",
                "text": f"{1000 * med['view']:.0f} ms view + {1000 * med['draw']:.0f} ms redraw = {1000 * med['total']:.0f} ms "
                f"median, max {1000 * result['seconds_max']['total']:.0f} ms",
                "values": {"viewer_update_ms": 1000 * med["total"]},
                "scale": f"{result['poses']} random poses, {result['model']}",
                "label": "",
            }
        ]
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="arm2_body")
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    matplotlib.use("Agg")
    rng = np.random.default_rng(args.seed)
    frame_s, draw_s = [], []
    with PoseViewer(args.model) as viewer:
        lo, hi = viewer.robot.limits_deg[:, 0], viewer.robot.limits_deg[:, 1]
        fig = viewer.figure(viewer.frame(np.zeros(4)))
        fig.canvas.draw()
        for _ in range(args.poses):
            f = viewer.frame(rng.uniform(lo, hi))
            frame_s.append(f.seconds["total"])
            t = time.perf_counter()
            viewer.figure(f, fig)
            fig.canvas.draw()
            draw_s.append(time.perf_counter() - t)
        bf16 = viewer.bf16
    total = [a + b for a, b in zip(frame_s, draw_s, strict=True)]
    out = {
        "benchmark": "viewer_update",
        "model": args.model,
        "poses": args.poses,
        "bf16": bf16,
        "torch_threads": torch.get_num_threads(),
        **provenance(),
        "date_utc": utc_timestamp(),
        "seconds_median": {
            "view": statistics.median(frame_s),
            "draw": statistics.median(draw_s),
            "total": statistics.median(total),
        },
        "seconds_max": {"total": max(total)},
    }
    path = write(None, out, present)
    print(
        f"{args.poses} poses: view {1000 * out['seconds_median']['view']:.0f} ms, draw {1000 * out['seconds_median']['draw']:.0f} ms, "
        f"total median {1000 * out['seconds_median']['total']:.0f} ms, max {1000 * out['seconds_max']['total']:.0f} ms -> {path}"
    )


if __name__ == "__main__":
    main()
