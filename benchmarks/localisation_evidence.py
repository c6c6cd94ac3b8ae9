"""Benchmark: how much a single frame tells the localiser, link by link and by the size of the damage.

    ./dev run python benchmarks/localisation_evidence.py [--work runs/benchmarks/localisation]

Chapter 8's localiser (:mod:`ffksm_lite.tasks.localisation`) reads, per frame and moving link, a
*region score*: the per-pixel MSE between the self-model's silhouette and the camera's mask over
the link's region (its pixels in the undamaged description, grown by ``grow_px``). A damage moves
the links after the damaged one; how well one frame's score tells a moved link from an unmoved
one is the ROC AUC of its scores on damaged frames against the same link's scores on undamaged
frames (:func:`ffksm_lite.tasks.detection.roc_auc`: 0.5 tells nothing, 1 separates every frame).

This script measures that AUC on the book-scale damage family of Arm 2 (the chapter's collections:
the same seeds, 20 off-grid frames per case, the 100 undamaged calibration frames) through the
shipped ``arm2_body`` model, for each pair (damaged link, moved link), by damage size, for

* ``book``: the localiser's score (MSE over the region grown by the book's ``grow_px``);
* ``self-model, one sign``: only the pixels the self-model fills and the camera leaves empty, within
  the self-model's own silhouette (prediction > 0.5) of the link's grown region;
* ``description``: a reference that does not use the self-model at all, the share of the link's
  pixels in the undamaged description that the camera sees empty. In the simulator the
  description is exact, so this is what a localiser reading the robot's own kinematic model
  would see; the self-model's scores fall short of it by the self-model's own errors.

Nothing is chosen here; the figures say where the localiser's evidence runs out. Writes
``benchmarks/results/localisation_evidence.json`` with the machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from results_format import fmt, write

from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.damage_family import damage_family, damaged_robot
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.detection import roc_auc
from ffksm_lite.tasks.diagnosis import CALIBRATION_SEED, FIRST_CASE_SEED, DiagnosisConfig
from ffksm_lite.tasks.localisation import grow_labels, link_labels_at, region_scores

SCORES = ("book", "self-model, one sign", "description")


def _link_means(values: np.ndarray, region: np.ndarray, n_links: int, labels: np.ndarray) -> np.ndarray:
    """Per frame and link (N, L), the mean of ``values`` over ``region`` & (labels == link); NaN where empty."""
    out = np.full((len(values), n_links), np.nan)
    for k in range(n_links):
        inside = region & (labels == k)
        count = inside.sum(axis=(1, 2))
        out[:, k] = np.where(count > 0, (values * inside).sum(axis=(1, 2)) / np.maximum(count, 1), np.nan)
    return out


def frame_scores(pred: np.ndarray, mask: np.ndarray, labels: np.ndarray, n_links: int, grow_px: int) -> dict[str, np.ndarray]:
    """Each of :data:`SCORES` per frame and link (N, L)."""
    grown = grow_labels(labels, grow_px)
    one_sign = np.clip(pred - mask, 0.0, None) ** 2
    return {
        "book": region_scores(pred, mask, labels, n_links, grow_px),
        "self-model, one sign": _link_means(one_sign, pred > 0.5, n_links, grown),
        "description": _link_means(1.0 - mask, labels >= 0, n_links, labels),
    }


def _size(damage) -> str:
    return f"shortened {1000 * damage.amount:g} mm" if damage.kind == "shorten" else f"bent {abs(damage.amount):g} deg"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="runs/benchmarks/localisation", help="where the collections are made (or found)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(2)
    start = time.perf_counter()
    cfg = DiagnosisConfig()
    grow = cfg.localise.grow_px
    robot = load_robot("arm2")
    sm, _ = load_shipped("arm2_body")
    links = list(robot.moving_links)
    root = Path(args.work) / "datasets"

    def seen(damaged, n, seed):
        ds = simulated_dataset(damaged, n, root, seed, schedule="offgrid", progress=False)
        pred = sm.render_images(ds.angles_deg).cpu().numpy().astype(float)
        labels = link_labels_at(robot, ds.angles_deg)
        return frame_scores(pred, ds.body_mask.astype(float), labels, len(links), grow)

    calibration = seen(robot, cfg.calibration_frames, CALIBRATION_SEED + cfg.seed)
    by_pair: dict[tuple[str, str, str], dict[str, list[np.ndarray]]] = {}
    for i, damage in enumerate(damage_family(robot, cfg.family)):
        if damage.kind == "none":
            continue
        scores = seen(damaged_robot(robot, damage), cfg.frames, FIRST_CASE_SEED + cfg.seed + i)
        j = links.index(damage.link)
        for k, link in enumerate(links):
            moved = "moved" if k > j else "unmoved"
            entry = by_pair.setdefault((damage.link, link, moved), {})
            for name in SCORES:
                entry.setdefault(f"{name}|{_size(damage)}", []).append(scores[name][:, k])
                entry.setdefault(f"{name}|all", []).append(scores[name][:, k])
    rows = []
    for (damaged, link, moved), entry in by_pair.items():
        k = links.index(link)
        row = {"damaged": damaged, "link": link, "moved": moved == "moved", "auc": {}}
        for key, parts in entry.items():
            name = key.split("|")[0]
            pos = np.concatenate(parts)
            neg = calibration[name][:, k]
            pos, neg = pos[~np.isnan(pos)], neg[~np.isnan(neg)]
            row["auc"][key] = roc_auc(neg, pos) if len(pos) and len(neg) else None
        rows.append(row)
    sizes = sorted({key.split("|")[1] for r in rows for key in r["auc"]} - {"all"}, key=lambda s: (s.startswith("short"), s))
    result = {
        "benchmark": "localisation_evidence",
        "date_utc": utc_timestamp(),
        **provenance(),
        "model": "arm2_body",
        "grow_px": grow,
        "frames_per_case": cfg.frames,
        "calibration_frames": cfg.calibration_frames,
        "sizes": sizes,
        "pairs": rows,
        "seconds": time.perf_counter() - start,
    }
    path = write(args.out, result, present)
    for r in rows:
        if r["moved"]:
            print(
                f"{r['damaged']} damaged, {r['link']}: " + ", ".join(f"{name} {r['auc'][name + '|all']:.3f}" for name in SCORES)
            )
    print(f"written to {path}")


def present(result: dict) -> dict:
    """Its table on the measurements page (:mod:`results_format`)."""
    sizes = result["sizes"]
    moved = [r for r in result["pairs"] if r["moved"]]
    unmoved = [r for r in result["pairs"] if not r["moved"]]
    table = {
        "title": "What one frame tells the localiser: ROC AUC of a moved link's region score against undamaged frames (arm2_body)",
        "header": [
            "damaged link",
            "moved link",
            *[f"book score, {s}" for s in sizes],
            "book score, all",
            "self-model, one sign",
            "description (reference)",
        ],
        "rows": [
            [
                r["damaged"],
                r["link"],
                *[fmt(r["auc"].get(f"book|{s}"), 3) for s in sizes],
                fmt(r["auc"]["book|all"], 3),
                fmt(r["auc"]["self-model, one sign|all"], 3),
                fmt(r["auc"]["description|all"], 3),
            ]
            for r in moved
        ],
        "note": (
            f"The chapter's book-scale damage family ({result['frames_per_case']} off-grid frames per case; bends in and "
            f"out of plane, both signs) against its {result['calibration_frames']} undamaged calibration frames; regions "
            f"grown {result['grow_px']} px. 0.5 tells nothing. Links the damage does not move score "
            f"{fmt(min(r['auc']['book|all'] for r in unmoved), 3)} to {fmt(max(r['auc']['book|all'] for r in unmoved), 3)} "
            "with the book's score. The description reference reads the exact robot description, not the self-model."
        ),
    }
    return {"tables": [table]}


if __name__ == "__main__":
    main()
