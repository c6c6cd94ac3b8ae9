"""Benchmark: the end-effector model learned from its masks alone, against the same recipe with its
end effector's position supervised beside them, on validation poses off the babbling grid.

    ./dev run python -m ffksm_lite ship arm2_ee          # the shipped recipe (position supervised)
    ./dev run python benchmarks/ee_position_supervision.py

Both models are ``arm2_ee``'s recipe (4,000 steps from the shipped ``arm2_body``, the same data,
seed and schedule); they differ only in ``ee_position_weight`` (0: the paper's images alone;
1e-3: :mod:`ffksm_lite.selfmodel.ee_position`). The images-only model is the one the book shipped
before the change, read from the repository's history (``--baseline-commit``); the supervised one
is the shipped model (``--root``). Neither is trained here.

The decision to ship supervision is made here, so everything is scored on **validation** poses:
the recipe's own off-grid validation collection (seed 9, which neither the training data nor the
test set shares). Each model's read threshold is chosen as its scoring chooses it, on poses
0..79 of that collection; the end-effector error is scored on poses 80..199, which no choice has seen, and the
end-effector masks (what both learn from) on the same poses' segmented masks, so that a position
bought with blurrier masks would show. The rule, fixed before the runs: supervision is shipped if
its median error there is lower and its mask MSE is at most 10% above the images-only model's.

Writes benchmarks/results/ee_position_supervision.json (both models' figures and the decision).
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import numpy as np
from results_format import fmt, write

from ffksm_lite.files import atomic_write_bytes, utc_timestamp
from ffksm_lite.paths import repository_root, shipped_dir
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.evaluate import end_effector_errors_mm, evaluate_mse
from ffksm_lite.selfmodel.ship import choose_ee_read, ee_validation_set
from ffksm_lite.selfmodel.shipped import load_shipped, recipe

#: the last commit whose shipped arm2_ee was learned from its masks alone
IMAGES_ONLY_COMMIT = "511b0a5"

#: the validation poses the read's threshold was chosen on, and those scored here
CHOSEN_ON = slice(0, 80)
SCORED_ON = slice(80, 200)


def _baseline_folder(commit: str, out: Path, name: str) -> Path:
    """The shipped ``name`` of ``commit`` (model.pt, config.json, metrics.json) under ``out/name``."""
    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    for f in ("model.pt", "config.json", "metrics.json"):
        blob = subprocess.run(
            ["git", "show", f"{commit}:data/checkpoints/{name}/{f}"], cwd=repository_root(), check=True, capture_output=True
        ).stdout
        atomic_write_bytes(folder / f, blob)
    return out


def _score(sm, metrics: dict, val) -> dict:
    threshold, entry = choose_ee_read(sm, val, poses=CHOSEN_ON.stop)
    scored = np.arange(len(val))[SCORED_ON]
    err = end_effector_errors_mm(sm, val, scored, threshold)
    ok = err[np.isfinite(err)]
    mse = evaluate_mse(sm, val.angles_deg[scored], val.ee_mask[scored])
    return {
        "threshold": threshold,
        "ee_read": entry,
        "ee_median_mm": float(np.median(ok)),
        "ee_p90_mm": float(np.percentile(ok, 90)),
        "ee_lost": int(len(err) - len(ok)),
        "ee_mask_mse": float(mse.mean()),
        "train_minutes": metrics.get("train_minutes"),
        "recipe": metrics.get("recipe"),
    }


def present(result: dict) -> dict:
    """Its table on the measurements page (:mod:`results_format`)."""
    v = result["variants"]
    table = {
        "title": "The end effector's position supervised beside its masks (arm2_ee)",
        "header": ["model", "read threshold", "median (mm)", "p90 (mm)", "lost", "ee-mask MSE", "training (min)"],
        "rows": [
            [
                label,
                fmt(v[key]["threshold"], 2),
                fmt(v[key]["ee_median_mm"], 3),
                fmt(v[key]["ee_p90_mm"], 3),
                str(v[key]["ee_lost"]),
                fmt(v[key]["ee_mask_mse"], 3),
                fmt(v[key]["train_minutes"], 3),
            ]
            for key, label in (("images_only", "masks alone (the paper's)"), ("supervised", "masks + position (shipped)"))
        ],
        "note": (
            f"Validation poses {result['scored_poses']} of the off-grid collection of seed {result['val_seed']} "
            "(the read's threshold chosen on poses 0-79 of it), against forward kinematics and the segmented "
            f"end-effector masks. Decision: {result['decision']}."
        ),
    }
    return {"tables": [table]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", default="arm2_ee")
    ap.add_argument("--root", default=None, help="where the supervised model lies (default: the shipped models)")
    ap.add_argument("--baseline-commit", default=IMAGES_ONLY_COMMIT, help="the commit of the images-only model")
    ap.add_argument("--work", default="runs/ee_position", help="where the images-only model is unpacked")
    ap.add_argument("--cache", default="data/cache")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()

    r = recipe(args.name)
    val = ee_validation_set(r, Path(args.cache), progress=True)
    baseline_root = _baseline_folder(args.baseline_commit, Path(args.work), args.name)
    variants = {}
    for key, root in (("images_only", baseline_root), ("supervised", Path(args.root) if args.root else shipped_dir())):
        sm, metrics = load_shipped(args.name, root)
        variants[key] = _score(sm, metrics, val)
    a, b = variants["images_only"], variants["supervised"]
    adopt = b["ee_median_mm"] < a["ee_median_mm"] and b["ee_mask_mse"] <= 1.1 * a["ee_mask_mse"]
    result = {
        "benchmark": "ee_position_supervision",
        "date_utc": utc_timestamp(),
        **provenance(),
        "val_seed": r.ee_val_seed,
        "scored_poses": f"{SCORED_ON.start}-{SCORED_ON.stop - 1}",
        "baseline_commit": args.baseline_commit,
        "variants": variants,
        "decision": (
            "ship the supervision (lower median, mask MSE within 10%)"
            if adopt
            else "keep the masks alone (the supervision did not pay on validation)"
        ),
        "adopt": adopt,
    }
    path = write(args.out, result, present)
    for key, v in variants.items():
        print(f"{key}: median {v['ee_median_mm']:.2f} mm, p90 {v['ee_p90_mm']:.2f}, mask MSE {v['ee_mask_mse']:.5f}")
    print(f"{result['decision']}; written to {path}")


if __name__ == "__main__":
    main()
