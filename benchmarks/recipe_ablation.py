"""Benchmark: training recipes for the whole-body self-model, compared at one step budget on validation poses.

    ./dev run python benchmarks/recipe_ablation.py --variant base --variant om_clip --steps 3500
    ./dev run python benchmarks/recipe_ablation.py --variant om_clip_edge25 --seed 1 --out benchmarks/results/silhouette_share.json

Each variant changes one thing of the shipped recipe (or combines changes that each paid alone)
and is trained from the same seed on the same data (the arm2 dataset the shipped model learns
from, ``data/cache/arm2_n12000_s0_w2``, collected by ``ship arm2_body`` on first use) for the same
number of steps. Choices are made here, so everything is scored on the **validation** split:
per-pixel MSE against the simulator's exact masks and against the segmented masks (images 64 to
64 + ``--images`` of the split; the first 64 are those training reports), and voxel IoU of the
3D body, its occupancy threshold chosen on validation poses 0..9 and scored on poses 10..29.
Training minutes come from the run's own metrics (evaluation excluded, restarts after an
all-black start included). Runs live in ``--runs`` (resumable; a finished run is only re-scored).

Writes benchmarks/results/recipe_ablation.json (one entry per variant, with the machine and code
it was measured on), which chapter 3's ablation table reads; ``--out`` another file keeps a
comparison of its own (its stem names the record: ``silhouette_share.json``, chapter 3's
silhouette-share table).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from results_format import write

from ffksm_lite.collection.dataset import load_dataset
from ffksm_lite.files import read_json, utc_timestamp
from ffksm_lite.paths import repository_root
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.checkpoint import load_checkpoint
from ffksm_lite.selfmodel.evaluate import choose_occupancy_threshold, evaluate_3d, evaluate_mse
from ffksm_lite.selfmodel.model import ModelConfig
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig

#: the shipped recipe before this ablation: the paper's OM, rays drawn uniformly (5% on the silhouette)
PAPER_OM = {"renderer": "om", "edge_fraction": 0.0}

#: name -> (what it changes, TrainConfig overrides, ModelConfig overrides); every variant names
#: its renderer and edge share, so that none depends on TrainConfig's defaults
VARIANTS = {
    "base": ("the paper's OM recipe (64 rays x 24 stratified samples per image)", PAPER_OM, {}),
    "rays32_samples48": (
        "half the rays, twice the samples per ray",
        {**PAPER_OM, "rays_per_image": 32, "samples_per_ray": 48},
        {},
    ),
    "rays24_midpoints64": (
        "24 rays per image at evaluation's 64 midpoints",
        {**PAPER_OM, "rays_per_image": 24, "samples_per_ray": 64, "sample_positions": "midpoints"},
        {},
    ),
    "edge25": ("a quarter of the rays within 2 px of the silhouette's edge", {**PAPER_OM, "edge_fraction": 0.25}, {}),
    "vr_at": ("NeRF's renderer (density alone, accumulated transmittance)", {**PAPER_OM, "renderer": "vr_at"}, {}),
    "om_clip": ("OM with the pixel clipped at one", {**PAPER_OM, "renderer": "om_clip"}, {}),
    "om_clip_edge25": (
        "OM clipped, a quarter of the rays at the edge (the book's recipe)",
        {"renderer": "om_clip", "edge_fraction": 0.25},
        {},
    ),
    "om_clip_rays96_samples16": (
        "OM clipped, 1.5 x the rays with 2/3 of the samples",
        {**PAPER_OM, "renderer": "om_clip", "rays_per_image": 96, "samples_per_ray": 16},
        {},
    ),
    "om_clip_edge25_rays48_samples32": (
        "the book's recipe with 3/4 of the rays and 4/3 of the samples",
        {"renderer": "om_clip", "edge_fraction": 0.25, "rays_per_image": 48, "samples_per_ray": 32},
        {},
    ),
    "om_clip_edge25_sil0": (
        "the book's recipe with no ray started on the silhouette",
        {"renderer": "om_clip", "edge_fraction": 0.25, "silhouette_fraction": 0.0},
        {},
    ),
    "om_clip_edge25_sil15": (
        "the book's recipe with 15% of the rays started on the silhouette (5% in the book's)",
        {"renderer": "om_clip", "edge_fraction": 0.25, "silhouette_fraction": 0.15},
        {},
    ),
    "om_clip_pe10": (
        "OM clipped, 10 frequencies (the authors' code) in encoders of width 120 (324 KB)",
        {**PAPER_OM, "renderer": "om_clip"},
        {"n_frequencies": 10, "coord_width": 120, "kin_width": 120},
    ),
}


def score(run: Path, ds, n_images: int) -> dict:
    sm = load_checkpoint(run)
    val = ds.indices("val")
    images = val[64 : 64 + n_images]
    t0 = time.perf_counter()
    exact = evaluate_mse(sm, ds.angles_deg[images], ds.gt_body[images], 64)
    segmented = evaluate_mse(sm, ds.angles_deg[images], ds.body_mask[images], 64)
    t1 = time.perf_counter()
    links = ds.robot.moving_links
    threshold, by_threshold = choose_occupancy_threshold(sm, ds, val[:10], links=links)
    body = evaluate_3d(sm, ds, val[10:30], threshold, links)
    return {
        "val_images": int(len(images)),
        "exact_mse": {"mean": float(exact.mean()), "sd": float(exact.std())},
        "segmented_mse": {"mean": float(segmented.mean()), "sd": float(segmented.std())},
        "threshold": threshold,
        "voxel_iou_by_threshold": by_threshold,
        "voxel_iou": {"mean": float(body.iou.mean()), "sd": float(body.iou.std()), "n": int(len(body.iou))},
        "mse_seconds": t1 - t0,
        "body_seconds": time.perf_counter() - t1,
    }


#: a record's benchmark name (its file's stem) -> its table's title on the measurements page
TITLES = {
    "recipe_ablation": "The training recipe, one change at a time (validation poses only)",
    "silhouette_share": "The share of rays started on the silhouette, chosen again (validation poses only)",
}


def present(record: dict) -> dict:
    """Its table on the measurements page: the variants, worst exact-mask MSE first, with where and
    when each was measured (:mod:`results_format`)."""
    rows = sorted(record["results"].values(), key=lambda r: -r["exact_mse"]["mean"])
    table = []
    for r in rows:
        code = r.get("code") or {}
        commit = (code.get("commit") or "?")[:7] + (" (dirty)" if code.get("dirty") else "")
        table.append(
            [
                r["variant"] + (f" (seed {r['seed']})" if r.get("seed") else ""),
                r["changes"],
                str(r["steps"]),
                f"{r['train_minutes']:.1f}",
                f"{r['exact_mse']['mean']:.5f}",
                f"{r['segmented_mse']['mean']:.5f}",
                f"{r['voxel_iou']['mean']:.3f} ({r['threshold']})",
                str(r["restarts"]),
                f"{r['machine'].get('cpu', '?')}, {r['date_utc'][:10]}, {commit}",
            ]
        )
    n_2d, n_3d = (rows[0]["val_images"], rows[0]["voxel_iou"]["n"]) if rows else (0, 0)
    return {
        "tables": [
            {
                "title": TITLES.get(record.get("benchmark"), TITLES["recipe_ablation"]),
                "header": [
                    "variant",
                    "what it changes",
                    "steps",
                    "training min",
                    "val MSE, exact masks",
                    "val MSE, segmented",
                    "val voxel IoU (threshold)",
                    "restarts",
                    "machine, date, commit",
                ],
                "rows": table,
                "note": f"{n_2d} validation images in 2D; voxel IoU on {n_3d} validation poses; each variant trained from the same "
                "seed on the paper-scale Arm 2 data",
            }
        ]
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variant", action="append", choices=sorted(VARIANTS), required=True)
    ap.add_argument("--steps", type=int, default=3500)
    ap.add_argument("--seed", type=int, default=0, help="training seed (entries of seed N > 0 are keyed VARIANT@STEPS#sN)")
    ap.add_argument("--dataset", type=Path, default=repository_root() / "data" / "cache" / "arm2_n12000_s0_w2")
    ap.add_argument("--runs", type=Path, default=repository_root() / "runs" / "ablation")
    ap.add_argument("--images", type=int, default=256, help="validation images scored in 2D")
    ap.add_argument("--out", type=Path, default=repository_root() / "benchmarks" / "results" / "recipe_ablation.json")
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    for name in args.variant:
        what, train_overrides, model_overrides = VARIANTS[name]
        tag = f"#s{args.seed}" if args.seed else ""
        run = args.runs / (f"{name}_{args.steps}" + (f"_s{args.seed}" if args.seed else ""))
        # validation MSE in training only at the end (eval_every > steps): the variants are scored below
        base = {"steps": args.steps, "eval_every": 100000, "checkpoint_every": 100000, "seed": args.seed}
        cfg = TrainConfig(**{**base, **train_overrides})
        train(ds, run, cfg, ModelConfig(**model_overrides), progress=False)
        metrics = read_json(run / "metrics.json")
        result = {
            "variant": name,
            "changes": what,
            "train_overrides": train_overrides,
            "model_overrides": model_overrides,
            "steps": args.steps,
            "seed": args.seed,
            "dataset": str(args.dataset),
            "train_minutes": metrics["history"][-1]["train_s"] / 60,
            "restarts": metrics["restarts"],
            "learning_curve": metrics["history"],
            "size_bytes": metrics["size_bytes"],
            **score(run, ds, args.images),
            "date_utc": utc_timestamp(),
            **provenance(),
        }
        table = read_json(args.out) if args.out.exists() else {"benchmark": args.out.stem, "results": {}}
        table["results"][f"{name}@{args.steps}{tag}"] = result
        # the record's own date and provenance are its latest entry's (each entry keeps its own)
        latest = {k: result[k] for k in ("date_utc", "machine", "code", "versions") if k in result}
        write(args.out, {**{k: v for k, v in table.items() if k != "tables"}, **latest}, present)
        print(
            f"{name:22s} {args.steps} steps {result['train_minutes']:5.1f} min  exact MSE {result['exact_mse']['mean']:.5f}  "
            f"segmented {result['segmented_mse']['mean']:.5f}  voxel IoU {result['voxel_iou']['mean']:.3f} "
            f"(threshold {result['threshold']})  restarts {result['restarts']}",
            flush=True,
        )
    print(json.dumps({k: v["exact_mse"]["mean"] for k, v in read_json(args.out)["results"].items()}, indent=1))


if __name__ == "__main__":
    main()
