"""Benchmark: the headline recipe over training seeds, each scored on the same off-grid test set.

    ./dev run python -m ffksm_lite ship arm2_body --seed 1 --out data/seeds/seed1   # and --seed 2
    ./dev run python benchmarks/seed_spread.py

The shipped ``arm2_body`` is the recipe trained from seed 0; ``ship --seed N`` trains the same
recipe (same dataset, same steps) from another training seed (initialisation, batches, jitter)
and scores it exactly as the shipped model is scored: on the recipe's 2,000 off-grid test poses
(2D, against segmented and exact masks, beside Nearest Neighbour) and its first 50 in 3D. This
script reads those metrics (it measures nothing again), checks that every model was scored on
the same test set and trained on the same data, and gives the mean and spread of each headline
figure over the seeds: exact- and segmented-mask MSE, OM/NN (exact masks) and voxel IoU. A
book floor derived from repeated runs reads its spread from here.

Writes benchmarks/results/seed_spread.json (per-seed figures, mean, SD, worst, the shipped seed).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from results_format import fmt, write

from ffksm_lite.files import read_json, utc_timestamp
from ffksm_lite.paths import repository_root, shipped_dir
from ffksm_lite.provenance import provenance

#: figure -> (how it is read from a shipped model's metrics.json, better, the results table's claim)
FIGURES = {
    "om_mse_exact": (lambda m: m["mse"]["exact"]["OM"]["mean"], "lower", "seeds_om_mse_exact"),
    "om_mse": (lambda m: m["mse"]["OM"]["mean"], "lower", "seeds_om_mse"),
    "om_over_nn_exact": (
        lambda m: m["mse"]["exact"]["OM"]["mean"] / m["mse"]["exact"]["NN"]["mean"],
        "lower",
        "seeds_om_over_nn_exact",
    ),
    "voxel_iou": (lambda m: m["3d"]["voxel_iou"]["mean"], "higher", "seeds_voxel_iou"),
}


def seed_of(metrics: dict) -> int:
    return int(metrics["recipe"].get("init_seed", 0))


def spread(models: dict[str, dict]) -> dict:
    """Per-seed figures and their mean, SD and worst over ``models`` (folder -> metrics.json);
    ValueError when two were scored on different test sets or trained on different data."""
    if len(models) < 2:
        raise ValueError(f"{len(models)} model(s): a spread needs at least two seeds of the recipe")
    first = next(iter(models.values()))
    for folder, m in models.items():
        if m["test_set"]["sha256"] != first["test_set"]["sha256"]:
            raise ValueError(
                f"{folder}: scored on another test set than {next(iter(models))}; the seeds' figures would not compare"
            )
        same = {k: v for k, v in m["recipe"].items() if k != "init_seed"}
        if same != {k: v for k, v in first["recipe"].items() if k != "init_seed"}:
            raise ValueError(f"{folder}: another recipe than {next(iter(models))} (only the seed may differ)")
    seeds = sorted(seed_of(m) for m in models.values())
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {seeds}: each model must come from its own training seed")
    per_seed = {seed_of(m): {name: read(m) for name, (read, _, _) in FIGURES.items()} for m in models.values()}
    summary = {}
    for name, (_, better, _) in FIGURES.items():
        values = [per_seed[s][name] for s in seeds]
        summary[name] = {
            "mean": statistics.fmean(values),
            "sd": statistics.stdev(values),
            "worst": max(values) if better == "lower" else min(values),
            "best": min(values) if better == "lower" else max(values),
        }
    return {"seeds": seeds, "per_seed": {str(s): per_seed[s] for s in seeds}, "summary": summary}


def trained(folder: Path, metrics: dict) -> dict:
    """Where and from what a model was trained: date, CPU, commit, edits during the run, minutes, data."""
    t = metrics["trained"]
    code = t.get("code") or {}
    return {
        "seed": seed_of(metrics),
        "date_utc": t.get("date_utc"),
        "cpu": (t.get("machine") or {}).get("cpu"),
        "commit": code.get("commit"),
        "dirty": code.get("dirty"),
        "edited_during_run": code.get("edited_during_run"),
        "train_minutes": metrics.get("train_minutes"),
        "dataset_manifest_sha256": read_json(folder / "config.json").get("dataset_manifest_sha256"),
    }


def present(result: dict) -> dict:
    """Its rows of the results table and its table on the measurements page (:mod:`results_format`)."""
    s, seeds = result["summary"], result["seeds"]
    scale = (
        f"{result['recipe']} trained from seeds {', '.join(map(str, seeds))} (the shipped model is seed {result['shipped_seed']}), "
        f"each scored on the same {result['test_poses']} off-grid poses ({result['poses_3d']} in 3D)"
    )
    rows = []
    for name, (_, _better, claim) in FIGURES.items():
        f = s[name]
        per = ", ".join(fmt(result["per_seed"][str(k)][name], 3) for k in seeds)
        rows.append(
            {
                "claim": claim,
                "text": f"{fmt(f['mean'], 3)} mean, SD {fmt(f['sd'], 2)}, worst {fmt(f['worst'], 3)} (seeds: {per})",
                "values": {claim: f["mean"]},
                "scale": scale,
                "label": f"{len(seeds)} seeds",
            }
        )
    table = {
        "title": f"The headline recipe over {len(seeds)} training seeds",
        "header": ["seed", "exact-mask MSE", "segmented MSE", "OM/NN (exact)", "voxel IoU"],
        "rows": [
            [
                f"{k}{' (shipped)' if k == result['shipped_seed'] else ''}",
                *(fmt(result["per_seed"][str(k)][n], 3) for n in FIGURES),
            ]
            for k in seeds
        ]
        + [["mean (SD)", *(f"{fmt(s[n]['mean'], 3)} ({fmt(s[n]['sd'], 2)})" for n in FIGURES)]],
        "note": scale + "; the figures are those each model's metrics.json records (python -m ffksm_lite ship NAME --seed N).",
    }
    return {"rows": rows, "tables": [table]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", default="arm2_body", help="the recipe (default arm2_body)")
    ap.add_argument(
        "--seeds-root",
        type=Path,
        default=repository_root() / "data" / "seeds",
        help="where ship --seed N wrote seedN/NAME (default data/seeds)",
    )
    args = ap.parse_args()
    folders = [shipped_dir() / args.name, *sorted(args.seeds_root.glob(f"seed*/{args.name}"))]
    models = {str(f): read_json(f / "metrics.json") for f in folders}
    first = models[str(folders[0])]
    out = {
        "benchmark": "seed_spread",
        "recipe": args.name,
        "shipped_seed": seed_of(first),
        "test_poses": first["test_set"]["samples"],
        "poses_3d": first["3d"]["voxel_iou"]["n"],
        "models": {str(f.relative_to(repository_root())): trained(f, models[str(f)]) for f in folders},
        **spread(models),
        **provenance(),
        "date_utc": utc_timestamp(),
    }
    data = {m["dataset_manifest_sha256"] for m in out["models"].values()}
    if len(data) != 1:
        raise ValueError(f"the models were trained on {len(data)} different datasets; the seeds' spread needs one")
    path = write(None, out, present)
    for name, f in out["summary"].items():
        print(f"{name}: mean {f['mean']:.5g}, SD {f['sd']:.2g}, worst {f['worst']:.5g} over seeds {out['seeds']}")
    print(f"-> {path}")


if __name__ == "__main__":
    main()
