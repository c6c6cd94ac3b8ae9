"""Benchmark: samples per second of `collect` at 100x100 on this machine.

Measures, in one run and on the same machine:
  * end to end: `collect_in_sim` from an empty folder to a finished, segmented dataset, with one
    simulator process and with two (the default of `collect` and of the notebooks);
  * the babbling loop alone (command, feedback, capture; no disk), with the default poll
    interval and with one physics step per poll, as a ratio.
The paper's authors' own pybullet collection loop, run headless on this 2-core machine, kept 50 to
75 images per second (figure from the issue that asked for this benchmark); the aim is 4x that.

    ./dev run python benchmarks/collect_speed.py [--samples 6000] [--robot arm2]

Prints a summary and writes benchmarks/results/collect_speed.json.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from results_format import fmt, where, write

from ffksm_lite.collection.babble import BabbleSchedule, move_with_feedback, retreat
from ffksm_lite.collection.collect import collect_in_sim
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.sim import SimBackend

AUTHORS_IMAGES_PER_S = (50, 75)


def loop_only(robot, n_commands: int, poll_s: float) -> dict:
    cfg = CollectConfig()
    schedule = BabbleSchedule(robot.limits_deg, cfg.step_deg, seed=1)
    with SimBackend(robot) as sim:
        t0, n = time.perf_counter(), 0
        for k in range(n_commands):
            res = move_with_feedback(sim, schedule.command(k), cfg.tol_deg, cfg.timeout_s, poll_s)
            if res.reached:
                sim.capture()
                n += 1
            else:
                retreat(sim, [np.zeros(4)], cfg.tol_deg, cfg.timeout_s, poll_s)
        dt = time.perf_counter() - t0
    return {"poll_s": poll_s, "commands": n_commands, "samples": n, "seconds": dt, "samples_per_s": n / dt}


def present(result: dict) -> dict:
    """Its rows of the results table and its table on the measurements page (:mod:`results_format`)."""
    rows = [
        {
            "claim": "collect_speed",
            "text": f"{e['samples_per_s']:.0f} samples/s",
            "values": {"collect_speed": e["samples_per_s"]},
            "scale": f"{e['samples']} samples",
            "label": f"{e['workers']} worker(s)",
        }
        for e in result["end_to_end"]
    ]
    table = [
        [f"{e['workers']} simulator process(es), end to end", str(e["samples"]), fmt(e["seconds"]), fmt(e["samples_per_s"])]
        for e in result["end_to_end"]
    ]
    table += [
        [
            f"the babbling loop only, joints read every {1000 * lp['poll_s']:.1f} ms",
            str(lp.get("samples", "")),
            fmt(lp.get("seconds")),
            fmt(lp["samples_per_s"]),
        ]
        for lp in result["loop_only"]
    ]
    return {
        "rows": rows,
        "tables": [
            {
                "title": f"Collection at 100x100 ({result['robot']}), {where(result)}",
                "header": ["what", "samples", "seconds", "samples/s"],
                "rows": table,
                "note": f"the authors' collection loop: {result['authors_images_per_s'][0]}-{result['authors_images_per_s'][1]} images/s",
            }
        ],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=6000)
    ap.add_argument("--robot", default="arm2")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "collect_speed.json")
    args = ap.parse_args()
    robot = load_robot(args.robot)

    end_to_end = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            ds = collect_in_sim(
                robot, Path(tmp) / "ds", CollectConfig(n_samples=args.samples, seed=1, workers=workers), progress=False
            )
            dt = time.perf_counter() - t0
        end_to_end[workers] = {
            "workers": workers,
            "samples": len(ds),
            "collisions": ds.manifest["collection"]["n_collisions"],
            "seconds": dt,
            "samples_per_s": len(ds) / dt,
        }
    loops = [loop_only(robot, args.samples, p) for p in (CollectConfig().poll_s, 1.0 / 240.0)]
    result = {
        "benchmark": "collect_speed",
        "date_utc": utc_timestamp(),
        **provenance(),
        "robot": args.robot,
        "image": [100, 100],
        "end_to_end": list(end_to_end.values()),
        "loop_only": loops,
        "authors_images_per_s": AUTHORS_IMAGES_PER_S,
        "speedup_vs_authors": [end_to_end[2]["samples_per_s"] / a for a in AUTHORS_IMAGES_PER_S[::-1]],
        "two_workers_vs_one": end_to_end[2]["samples_per_s"] / end_to_end[1]["samples_per_s"],
        "poll_every_step_vs_default": loops[1]["samples_per_s"] / loops[0]["samples_per_s"],
    }
    write(args.out, result, present)
    print(f"machine: {result['machine']['cpu']} ({result['machine']['cores']} cores)")
    for e in result["end_to_end"]:
        print(
            f"collect end to end, {e['workers']} worker(s): {e['samples']} samples in {e['seconds']:.1f} s = {e['samples_per_s']:.0f} samples/s"
        )
    print(
        f"two workers: {result['speedup_vs_authors'][0]:.1f}x to {result['speedup_vs_authors'][1]:.1f}x the authors' 50-75/s; "
        f"{result['two_workers_vs_one']:.2f}x one worker"
    )
    for lp in loops:
        print(f"babbling loop only, poll every {lp['poll_s'] * 1000:.1f} ms: {lp['samples_per_s']:.0f} samples/s")
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
