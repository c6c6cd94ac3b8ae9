"""Does glibc's allocator, kept from handing large blocks back to the kernel, train faster?

torch allocates every activation of a step afresh. glibc serves blocks above its mmap threshold
(at most 32 MB by default) with a new ``mmap`` and returns them on ``free``, so each step touches
fresh pages and the kernel zero-fills every one of them; on a virtual machine that page fault is
dear. ``./dev`` therefore sets ``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_`` and
``MALLOC_TOP_PAD_`` (glibc's documented tunables; see ``ALLOCATOR_ENV`` below) unless the caller
set them. This measures, on this machine, the book's training recipe for ``--steps`` steps and one
validation (``eval_images`` images at ``eval_samples`` samples per ray), each in a fresh process,
with glibc's defaults and with those settings, alternately ``--repeats`` times; it prints the
ratio of the medians and the peak resident memory of each. Results: ``benchmarks/results/allocator.json``.

    ./dev run python benchmarks/allocator.py --dataset runs/book/datasets/arm2_n3000_s0_w2 [--steps 150]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ffksm_lite.files import atomic_write_json
from ffksm_lite.paths import repository_root
from ffksm_lite.provenance import machine_info

#: what ./dev exports (kept in step with it by tests/test_dev_allocator.py)
ALLOCATOR_ENV = {
    "MALLOC_MMAP_THRESHOLD_": "4294967296",
    "MALLOC_TRIM_THRESHOLD_": "68719476736",
    "MALLOC_TOP_PAD_": "1073741824",
}

TRAIN = """
import json, resource, sys, time
from pathlib import Path
from ffksm_lite.collection.dataset import load_dataset
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.selfmodel.train import train
ds = load_dataset(sys.argv[1])
steps = int(sys.argv[3])
train(ds, sys.argv[2], TrainConfig(steps=steps, eval_every=steps, checkpoint_every=10**9, restart_check_step=0, crop_steps=0),
      progress=False)
last = json.loads((Path(sys.argv[2]) / "metrics.json").read_text())["history"][-1]
print(json.dumps({"train_s": last["train_s"], "eval_s": last["eval_s"],
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _run(dataset: str, steps: int, tuned: bool, out: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ALLOCATOR_ENV}
    if tuned:
        env.update(ALLOCATOR_ENV)
    p = subprocess.run([sys.executable, "-c", TRAIN, dataset, str(out), str(steps)], env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"a training failed (exit {p.returncode}):\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {"glibc_defaults": [], "tuned": []}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for name in runs:
                runs[name].append(_run(args.dataset, args.steps, name == "tuned", Path(tmp) / f"{name}{k}"))

    def med(name: str, key: str) -> float:
        return statistics.median(r[key] for r in runs[name])

    result = {
        "steps": args.steps,
        "repeats": args.repeats,
        "allocator_env": ALLOCATOR_ENV,
        "runs": runs,
        "train_steps_per_s": {n: args.steps / med(n, "train_s") for n in runs},
        "eval_s": {n: med(n, "eval_s") for n in runs},
        "peak_rss_mb": {n: max(r["peak_rss_mb"] for r in runs[n]) for n in runs},
        "train_speedup_tuned_over_defaults": med("glibc_defaults", "train_s") / med("tuned", "train_s"),
        "eval_speedup_tuned_over_defaults": med("glibc_defaults", "eval_s") / med("tuned", "eval_s"),
        "machine": machine_info(),
        "benchmark_s": time.perf_counter() - t0,
    }
    print(json.dumps(result, indent=1))
    print(
        f"training: {result['train_steps_per_s']['glibc_defaults']:.2f} -> {result['train_steps_per_s']['tuned']:.2f} steps/s "
        f"({result['train_speedup_tuned_over_defaults']:.2f}x); validation: {result['eval_s']['glibc_defaults']:.1f} -> "
        f"{result['eval_s']['tuned']:.1f} s ({result['eval_speedup_tuned_over_defaults']:.2f}x); peak memory "
        f"{result['peak_rss_mb']['glibc_defaults']:.0f} -> {result['peak_rss_mb']['tuned']:.0f} MB"
    )
    atomic_write_json(repository_root() / "benchmarks" / "results" / "allocator.json", result)


if __name__ == "__main__":
    main()
