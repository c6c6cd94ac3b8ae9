"""Benchmark: validation MSE of a trained self-model against the RS / NN / black baselines, with its training cost.

    ./dev run python benchmarks/selfmodel_eval.py --run runs/train_arm2_book --images 300

Training variants (the silhouette-ray share, the schedule, ...) are compared here, so it scores
the **validation** split: a choice made on the test split would leave the test figure no longer
unseen. Evaluates the run's checkpoint on its dataset's validation split (64 samples per ray) and writes
benchmarks/results/selfmodel_arm2_book.json with the training steps and wall-clock time taken
from the run's metrics.json and the machine it was measured on.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ffksm_lite.collection.dataset import load_dataset
from ffksm_lite.files import atomic_write_json, utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.checkpoint import load_checkpoint
from ffksm_lite.selfmodel.evaluate import evaluate_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--images", type=int, default=300)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "selfmodel_arm2_book.json")
    args = ap.parse_args()
    cfg = json.loads((args.run / "config.json").read_text())
    metrics = json.loads((args.run / "metrics.json").read_text())
    ds = load_dataset(cfg["dataset"])
    t0 = time.perf_counter()
    ev = evaluate_model(load_checkpoint(args.run), ds, ds, cfg["train_config"]["target"], args.images, split="val")
    result = {
        "benchmark": "selfmodel_eval",
        "date_utc": utc_timestamp(),
        **provenance(),
        "split": "val",
        "run": str(args.run),
        "dataset": cfg["dataset"],
        "train_images": int(len(ds.indices("train"))),
        "steps": metrics["step"],
        "train_minutes": metrics["history"][-1]["wall_s"] / 60,
        "learning_curve": metrics["history"],
        "n_parameters": metrics["n_parameters"],
        "size_bytes": metrics["size_bytes"],
        "eval_seconds": time.perf_counter() - t0,
        **ev.summary(),
    }
    atomic_write_json(args.out, result)
    print(json.dumps({k: result[k] for k in ("OM", "NN", "RS", "black", "OM_over_NN", "steps", "train_minutes")}, indent=2))


if __name__ == "__main__":
    main()
