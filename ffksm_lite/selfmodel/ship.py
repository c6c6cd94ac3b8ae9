"""Making and scoring the shipped self-models (``python -m ffksm_lite ship NAME [--rescore]``).

:func:`ship` runs a recipe of :mod:`ffksm_lite.selfmodel.shipped` end to end with the package's
own collection, training and evaluation: it collects the recipe's dataset in the simulator (under
``cache``, resumable), trains (under ``runs``, resumable), chooses the occupancy threshold on
validation poses, writes ``model.pt``, ``config.json`` and ``metrics.json`` into
``data/checkpoints/NAME`` and scores it (:func:`score_shipped`): on a fresh test set collected off
the babbling grid, which shares no pose with the training data, and on the paper's own split. The
scoring chooses the 3D read along each ray (:class:`~ffksm_lite.selfmodel.query.RayRead`) on the
same validation poses as the threshold, and scores the 3D body by both reads; an end-effector
model's read of its end effector gets its own threshold, chosen against forward kinematics on
validation poses off the babbling grid (:func:`ee_validation_set`, :mod:`ffksm_lite.selfmodel.ee_read`),
and its error is scored with it.
The recipes fix every size: the shipped models are made at the paper's protocol whatever profile
the chapters run at, so ``ship`` takes no ``--profile``.

Explained in chapter 5 (``notebooks/05_morphology_and_evaluation``).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.files import atomic_write_json, read_json, sha256_file, utc_timestamp
from ffksm_lite.paths import shipped_dir
from ffksm_lite.provenance import provenance
from ffksm_lite.selfmodel.checkpoint import export_model, load_checkpoint
from ffksm_lite.selfmodel.ee_read import choose_ee_threshold
from ffksm_lite.selfmodel.evaluate import (
    choose_occupancy_threshold,
    choose_ray_read,
    end_effector_errors_mm,
    evaluate_3d,
    evaluate_model,
)
from ffksm_lite.selfmodel.query import RayRead
from ffksm_lite.selfmodel.shipped import Recipe, ShippedMetrics, load_shipped, recipe, write_train_poses
from ffksm_lite.selfmodel.train import train
from ffksm_lite.stats import Summary

__all__ = ["ship", "score_shipped", "choose_threshold", "choose_read", "choose_ee_read", "ee_validation_set"]

log = logging.getLogger(__name__)

#: what scoring rewrites of a shipped model's metrics.json (the rest is what its training recorded)
SCORED_KEYS = (
    "test_set",
    "mse",
    "mse_paper_split",
    "3d",
    "ray_read",
    "3d_ray",
    "ee_read",
    "ee_error_mm",
    "eval_minutes",
    "machine",
    "date_utc",
    "scored",
)


def _training_set(r: Recipe, cache: Path, progress: bool):
    return simulated_dataset(r.robot, r.train_samples, cache, r.train_seed, progress=progress)


def _links(ds, r: Recipe) -> tuple[str, ...]:
    return ds.robot.moving_links if r.target == "body" else (ds.robot.ee_link,)


def choose_threshold(sm, ds, r: Recipe, poses: int = 10) -> tuple[float, dict, np.ndarray]:
    """The occupancy threshold with the best voxel IoU on the first ``poses`` validation poses of
    the training set: (threshold, {threshold: IoU}, the poses' indices)."""
    val = ds.indices("val")[:poses]
    threshold, by_threshold = choose_occupancy_threshold(sm, ds, val, links=_links(ds, r))
    return threshold, by_threshold, val


def choose_read(sm, ds, r: Recipe, poses: int = 10) -> tuple[RayRead, dict]:
    """The read along each ray with the best voxel IoU on the poses :func:`choose_threshold` uses:
    the read and the metrics' ``ray_read`` entry."""
    val = ds.indices("val")[:poses]
    read, by_read = choose_ray_read(sm, ds, val, links=_links(ds, r))
    return read, {"chosen": read.to_dict(), "val_voxel_iou": by_read, "val_poses": len(val)}


def ee_validation_set(r: Recipe, cache: Path, progress: bool):
    """The poses an end-effector model's read is chosen on: collected off the babbling grid with
    the recipe's own seed, which neither the training data nor the test set shares."""
    return simulated_dataset(r.robot, r.ee_val_samples, cache, r.ee_val_seed, "offgrid", progress=progress)


def choose_ee_read(sm_ee, val, poses: int = 80) -> tuple[float, dict]:
    """The end-effector read's threshold, with the least median error against forward kinematics
    on the first ``poses`` poses of the validation set ``val`` (:func:`ee_validation_set`): the
    threshold and the metrics' ``ee_read`` entry (:func:`~ffksm_lite.selfmodel.ee_read.choose_ee_threshold`)."""
    threshold, entry = choose_ee_threshold(sm_ee, val, np.arange(min(poses, len(val))))
    return threshold, {
        **entry,
        "val_set": {"path": str(val.path), "schedule": "offgrid", "sha256": val.manifest["files"]["arrays.npz"]},
    }


def ship(
    name: str,
    out_root: str | Path | None = None,
    cache: str | Path = "data/cache",
    runs: str | Path = "runs/ship",
    progress: bool = True,
    seed: int | None = None,
) -> ShippedMetrics:
    """Make the shipped checkpoint ``name`` from its recipe (resumes an interrupted run); returns its metrics.

    ``seed`` trains the same recipe from another training seed (the spread of the recipe over
    seeds); such a model is written under ``out_root``, which may then not be the shipped folder.
    """
    r = recipe(name) if seed is None else recipe(name).with_seed(seed)
    out_root, cache, runs = Path(out_root) if out_root else shipped_dir(), Path(cache), Path(runs)
    if r.init_seed != recipe(name).init_seed and out_root.resolve() == shipped_dir().resolve():
        raise ValueError(
            f"{out_root}: seed {r.init_seed} is not the shipped {name}'s seed ({recipe(name).init_seed}); "
            "write it elsewhere (--out), the shipped model stays as it is"
        )
    ds = _training_set(r, cache, progress)
    init = out_root / r.init_from / "model.pt" if r.init_from else None
    if init is not None and not init.exists():
        raise FileNotFoundError(
            f"{init}: {name} fine-tunes the shipped {r.init_from}; run `python -m ffksm_lite ship {r.init_from}` first"
        )
    run_dir = runs / (name if r.init_seed == recipe(name).init_seed else f"{name}_seed{r.init_seed}")
    train(ds, run_dir, r.train_config(), init_from=init, progress=progress)
    run_metrics = read_json(run_dir / "metrics.json")
    history = run_metrics["history"]
    sm = load_checkpoint(run_dir)
    threshold, by_threshold, val = choose_threshold(sm, ds, r)
    trained = {
        "date_utc": utc_timestamp(),
        **provenance(),
        "restarts": run_metrics.get("restarts"),
        "restart_log": run_metrics.get("restart_log"),
        "init_from": {"shipped": r.init_from, "model_sha256": sha256_file(init)} if init else None,
    }
    metrics = {
        "recipe": r.to_dict(),
        "train_minutes": history[-1]["train_s"] / 60,
        "train_wall_minutes": history[-1]["wall_s"] / 60,
        "history": history,
        "n_parameters": sm.model.n_parameters(),
        "size_bytes": sm.model.size_bytes(),
        "trained": trained,
        "occupancy_threshold": {"chosen": threshold, "val_voxel_iou": by_threshold, "val_poses": len(val)},
    }
    folder = out_root / name
    folder.mkdir(parents=True, exist_ok=True)
    export_model(sm, folder / "model.pt", {"occupancy_threshold": threshold, "target": r.target, "robot": r.robot})
    config = {
        "recipe": r.to_dict(),
        "command": r.command,
        "train": read_json(run_dir / "config.json"),
        "dataset_manifest_sha256": ds.manifest["files"]["arrays.npz"],
    }
    atomic_write_json(folder / "config.json", config)
    atomic_write_json(folder / "metrics.json", metrics)
    return score_shipped(name, out_root, cache, progress)


def _scores(sm, ds, test, r: Recipe, threshold: float, ray_read: RayRead, ee_threshold: float | None) -> dict:
    """The scores a shipped model's metrics.json holds: 2D on the off-grid test set and on the
    paper's split, 3D by the threshold and along each ray, and (an end-effector model) the
    end-effector error, read at ``ee_threshold``."""
    ev = evaluate_model(sm, ds, test, r.target, split=None)
    paper = evaluate_model(sm, ds, ds, r.target, split="test")
    all_test = np.arange(len(test))
    out = {
        "test_set": {
            "path": str(test.path),
            "samples": len(test),
            "seed": r.test_seed,
            "schedule": r.test_schedule,
            "sha256": test.manifest["files"]["arrays.npz"],
            "overlap": ev.overlap,
        },
        "mse": ev.summary(),
        "mse_paper_split": {
            "protocol": "the test split of the training run (a random split of one babbling run, the paper's)",
            **paper.summary(),
        },
        "3d": evaluate_3d(sm, test, all_test[: r.poses_3d], threshold, _links(ds, r)).summary(),
        "3d_ray": evaluate_3d(sm, test, all_test[: r.poses_3d], threshold, _links(ds, r), ray_read=ray_read).summary(),
    }
    if r.target == "ee":
        err = end_effector_errors_mm(sm, test, all_test[: r.ee_poses], ee_threshold)
        ok = err[np.isfinite(err)]  # NaN: the model saw no end effector at that pose
        out["ee_error_mm"] = {**Summary.of(ok).to_dict(), "poses": int(len(err)), "n_nothing_occupied": int(len(err) - len(ok))}
    return out


def score_shipped(
    name: str, root: str | Path | None = None, cache: str | Path = "data/cache", progress: bool = True
) -> ShippedMetrics:
    """Score the shipped checkpoint ``name`` (under ``root``) on its recipe's off-grid test set and
    on the paper's split; rewrites its metrics.json (what training recorded is kept) and returns it,
    read into fields. A model trained from another seed is scored on the same test set.

    The occupancy threshold is the one shipped with the model (chosen on validation poses); the
    read along each ray is chosen here, on the same poses (:func:`choose_read`), and an
    end-effector model's read of its end effector on its own off-grid validation poses (:func:`choose_ee_read`).
    """
    folder = (Path(root) if root else shipped_dir()) / name
    cache = Path(cache)
    sm, old = load_shipped(name, folder.parent)
    r = recipe(name).with_seed(int(old.get("recipe", {}).get("init_seed", 0)))  # a model of another seed stays one
    ds = _training_set(r, cache, progress)
    config = read_json(folder / "config.json")
    if config.get("dataset_manifest_sha256") != ds.manifest["files"]["arrays.npz"]:
        raise ValueError(
            f"{ds.path}: not the dataset {name} was trained on (its arrays' hash differs from config.json's); "
            "its baselines and overlap would be measured against other poses"
        )
    test = simulated_dataset(r.robot, r.test_samples, cache, r.test_seed, r.test_schedule, progress=progress)
    write_train_poses(folder, ds)
    t0 = time.perf_counter()
    metrics = {k: v for k, v in old.items() if k not in SCORED_KEYS}
    ray_read, metrics["ray_read"] = choose_read(sm, ds, r)
    ee_threshold = None
    if r.target == "ee":
        ee_threshold, metrics["ee_read"] = choose_ee_read(sm, ee_validation_set(r, cache, progress))
    threshold = float(old["occupancy_threshold"]["chosen"])
    metrics.update(recipe=r.to_dict(), **_scores(sm, ds, test, r, threshold, ray_read, ee_threshold))
    metrics["eval_minutes"] = (time.perf_counter() - t0) / 60
    metrics["scored"] = {"date_utc": utc_timestamp(), **provenance()}
    atomic_write_json(folder / "config.json", {**config, "recipe": r.to_dict(), "test_set_sha256": metrics["test_set"]["sha256"]})
    typed = ShippedMetrics.from_dict(metrics, str(folder / "metrics.json"))  # every entry the results table reads is there
    atomic_write_json(folder / "metrics.json", metrics)
    log.info(
        "%s: off-grid test MSE %.5f (NN %.5f) segmented, %.5f exact; written to %s",
        name,
        metrics["mse"]["OM"]["mean"],
        metrics["mse"]["NN"]["mean"],
        metrics["mse"]["exact"]["OM"]["mean"],
        folder,
    )
    return typed
