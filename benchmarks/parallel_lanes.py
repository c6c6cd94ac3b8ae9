"""Do two trainings at once, one thread each, get more done than one training on every core?

The book's chapters run one after another, each with torch's default threads (every core). This
measures, on this machine, the book's training recipe for ``--steps`` steps (no evaluation) run
(a) alone with every core's threads, (b) alone with one thread, and (c) twice at once, one thread
each, in separate processes; and prints the throughput of (c) against (a): above 1, two lanes of
independent chapters would finish the book sooner. Results: ``benchmarks/results/parallel_lanes.json``.

    ./dev run python benchmarks/parallel_lanes.py --dataset runs/book/datasets/arm2_n3000_s0_w2 [--steps 400]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ffksm_lite.files import atomic_write_json
from ffksm_lite.paths import repository_root
from ffksm_lite.provenance import machine_info

TRAIN = """
import sys, time, torch
from ffksm_lite.collection.dataset import load_dataset
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.selfmodel.train import train
ds = load_dataset(sys.argv[1])
t0 = time.perf_counter()
train(ds, sys.argv[2], TrainConfig(steps=int(sys.argv[3]), eval_every=10**9, checkpoint_every=10**9, restart_check_step=0), progress=False)
print(time.perf_counter() - t0, torch.get_num_threads())
"""


def _start(dataset: str, steps: int, threads: int | None, out: Path) -> subprocess.Popen:
    env = dict(os.environ)
    if threads is not None:
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(threads)
    return subprocess.Popen(
        [sys.executable, "-c", TRAIN, dataset, str(out), str(steps)], env=env, stdout=subprocess.PIPE, text=True
    )


def _wait(procs: list[subprocess.Popen]) -> list[tuple[float, int]]:
    out = []
    for p in procs:
        stdout, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"a training failed (exit {p.returncode})")
        seconds, threads = stdout.split()[-2:]
        out.append((float(seconds), int(threads)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        (alone_all, threads_all) = _wait([_start(args.dataset, args.steps, None, tmp / "a")])[0]
        (alone_one, _) = _wait([_start(args.dataset, args.steps, 1, tmp / "b")])[0]
        t_pair = time.perf_counter()
        pair = _wait([_start(args.dataset, args.steps, 1, tmp / f"c{k}") for k in range(2)])
        pair_wall = time.perf_counter() - t_pair
        total = time.perf_counter() - t0
    result = {
        "steps": args.steps,
        "alone_all_threads_s": alone_all,
        "threads_default": threads_all,
        "alone_one_thread_s": alone_one,
        "pair_one_thread_each_s": [s for s, _ in pair],
        "pair_wall_s": pair_wall,
        "throughput_pair_over_alone_all": 2 * alone_all / pair_wall,
        "machine": machine_info(),
        "benchmark_s": total,
    }
    print(json.dumps(result, indent=1))
    print(
        f"{args.steps} steps: alone with {threads_all} threads {alone_all:.1f} s, alone with 1 thread {alone_one:.1f} s; "
        f"two at once, 1 thread each: {pair_wall:.1f} s for both -> {result['throughput_pair_over_alone_all']:.2f}x the work per second"
    )
    atomic_write_json(repository_root() / "benchmarks" / "results" / "parallel_lanes.json", result)


if __name__ == "__main__":
    main()
