"""The trained self-models shipped in ``data/checkpoints/``: how each is made, and loading them.

Each shipped model is a :class:`Recipe`: which arm, which dataset (collected by the simulator
from a seed), which training configuration, which model it starts from, and which fresh test set
scores it. ``python -m ffksm_lite ship arm2_body`` runs the recipe end to end with the package's
own ``collect``/``train``/``evaluate`` code and writes

    data/checkpoints/<name>/model.pt      weights + model config + geometry (no optimiser state)
    data/checkpoints/<name>/config.json   the recipe, the training config, the datasets' hashes, the command
    data/checkpoints/<name>/metrics.json  what it scored on its fresh test set, the training time, the machine

Later chapters open them with :func:`load_shipped`, so a reader can start at any chapter without
training; ``tests/test_shipped.py`` re-scores each on a test set generated afresh.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from .io import atomic_write_json, atomic_write_with, read_json

__all__ = ["Recipe", "RECIPES", "ship", "load_shipped", "shipped_dir", "data_dir", "export_model"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Recipe:
    name: str
    robot: str
    target: str  # "body" or "ee"
    train_samples: int  # babbling samples of the training dataset (train + val + test splits)
    train_seed: int
    steps: int
    test_samples: int  # size of the fresh test set (collected with its own seed)
    test_seed: int
    init_from: str | None = None  # another recipe whose checkpoint this one fine-tunes
    eval_every: int = 2000
    poses_3d: int = 50  # poses of the fresh test set scored in 3D (voxel IoU, Chamfer)
    ee_poses: int = 200  # poses scored for end-effector error (end-effector models)

    def to_dict(self) -> dict:
        return asdict(self)

    def train_config(self):
        from .train import TrainConfig

        return TrainConfig(steps=self.steps, target=self.target, eval_every=self.eval_every)

    @property
    def command(self) -> str:
        return f"python -m ffksm_lite ship {self.name}"


RECIPES = {
    r.name: r
    for r in (
        # the paper's protocol: 12,000 samples (8,000 train), a fresh set of 2,000 test poses
        Recipe("arm2_body", "arm2", "body", 12000, 0, 20000, 2000, 7),
        Recipe("arm2_ee", "arm2", "ee", 12000, 0, 4000, 500, 7, init_from="arm2_body", eval_every=1000),
        Recipe("arm1_body", "arm1", "body", 12000, 0, 12000, 500, 7),
    )
}


def data_dir() -> Path:
    """``data/`` of this repository (shipped checkpoints, scenes, the spiral)."""
    return Path(__file__).resolve().parents[1] / "data"


def shipped_dir() -> Path:
    """``data/checkpoints`` of this repository."""
    return data_dir() / "checkpoints"


def _dataset(robot: str, n: int, seed: int, cache: Path, progress: bool):
    """A simulated dataset (collected and segmented on first use, two simulator processes)."""
    from .collect import CollectConfig, collect_in_sim
    from .robots import load_robot

    out = cache / (f"{robot}_paper" if (n, seed) == (12000, 0) else f"{robot}_n{n}_s{seed}")
    return collect_in_sim(load_robot(robot), out, CollectConfig(n_samples=n, seed=seed, workers=2), progress=progress)


def export_model(sm, path: Path, extra: dict) -> Path:
    """Write a self-model's weights, model config and geometry (no optimiser) atomically to ``path``."""
    state = {"model": sm.model.state_dict(), "model_config": sm.model.config.to_dict(), "geometry": sm.geometry.to_dict(),
             "renderer": sm.renderer, **extra}
    return atomic_write_with(path, lambda f: torch.save(state, f))


def load_shipped(name: str, root: str | Path | None = None, device: str = "cpu"):
    """A shipped self-model and its metrics: ``(SelfModel, metrics dict)``."""
    from .model import FFKSM, ModelConfig
    from .selfmodel import Geometry, SelfModel

    folder = Path(root) if root else shipped_dir()
    path = folder / name / "model.pt"
    if not path.exists():
        known = ", ".join(RECIPES)
        raise FileNotFoundError(f"{path}: no shipped checkpoint {name!r} (known: {known}); make it with "
                                f"`python -m ffksm_lite ship {name}`")
    try:
        state = torch.load(path, map_location=device, weights_only=False)
        model = FFKSM(ModelConfig.from_dict(state["model_config"]))
        model.load_state_dict(state["model"])
    except Exception as exc:
        raise ValueError(f"{path}: not a readable shipped checkpoint ({exc})") from exc
    sm = SelfModel(model, Geometry.from_dict(state["geometry"]), state["renderer"], device)
    return sm, read_json(folder / name / "metrics.json")


def ship(name: str, out_root: str | Path | None = None, cache: str | Path = "data/cache", runs: str | Path = "runs/ship",
         progress: bool = True) -> dict:
    """Make the shipped checkpoint ``name`` from its recipe (resumes an interrupted run); returns its metrics."""
    from .evaluate import choose_occupancy_threshold, end_effector_errors_mm, evaluate_3d, evaluate_model
    from .machine import machine_info
    from .train import load_checkpoint, train

    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; choose one of {', '.join(RECIPES)}")
    r = RECIPES[name]
    out_root, cache, runs = Path(out_root) if out_root else shipped_dir(), Path(cache), Path(runs)
    ds = _dataset(r.robot, r.train_samples, r.train_seed, cache, progress)
    init = runs / r.init_from if r.init_from else None
    if init is not None and not (init / "checkpoint.pt").exists():
        raise FileNotFoundError(f"{init}: {name} fine-tunes {r.init_from}; run `python -m ffksm_lite ship {r.init_from}` first")
    run_dir = runs / name
    sm = train(ds, run_dir, r.train_config(), init_from=init / "checkpoint.pt" if init else None, progress=progress)
    history = read_json(run_dir / "metrics.json")["history"]
    test = _dataset(r.robot, r.test_samples, r.test_seed, cache, progress)
    all_test = np.arange(len(test))

    t0 = time.perf_counter()
    ev = evaluate_model(sm, ds, test, r.target, split=None)
    metrics = {"recipe": r.to_dict(), "test_set": {"path": str(test.path), "samples": len(test), "seed": r.test_seed},
               "mse": ev.summary(), "train_minutes": history[-1]["train_s"] / 60, "train_wall_minutes": history[-1]["wall_s"] / 60,
               "history": history, "n_parameters": sm.model.n_parameters(), "size_bytes": sm.model.size_bytes()}
    links = ds.robot.moving_links if r.target == "body" else (ds.robot.ee_link,)
    val = ds.indices("val")[:10]
    threshold, by_threshold = choose_occupancy_threshold(sm, ds, val, links=links)
    metrics["occupancy_threshold"] = {"chosen": threshold, "val_voxel_iou": by_threshold, "val_poses": len(val)}
    metrics["3d"] = evaluate_3d(sm, test, all_test[: r.poses_3d], threshold, links).summary()
    if r.target == "ee":
        err = end_effector_errors_mm(sm, test, all_test[: r.ee_poses], threshold)
        ok = err[np.isfinite(err)]  # NaN: the model saw no end effector at that pose
        stats = {"median": float(np.median(ok)), "p90": float(np.percentile(ok, 90)), "mean": float(ok.mean())} if len(ok) else \
            {"median": None, "p90": None, "mean": None}
        metrics["ee_error_mm"] = {**stats, "n": int(len(err)), "n_nothing_occupied": int(len(err) - len(ok))}
    metrics["eval_minutes"] = (time.perf_counter() - t0) / 60
    metrics["machine"] = machine_info()
    metrics["date_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())

    folder = out_root / name
    folder.mkdir(parents=True, exist_ok=True)
    sm_final = load_checkpoint(run_dir)
    export_model(sm_final, folder / "model.pt", {"occupancy_threshold": threshold, "target": r.target, "robot": r.robot})
    train_meta = read_json(run_dir / "config.json")
    atomic_write_json(folder / "config.json", {"recipe": r.to_dict(), "command": r.command, "train": train_meta,
                                               "dataset_manifest_sha256": ds.manifest["files"]["arrays.npz"],
                                               "test_set_sha256": test.manifest["files"]["arrays.npz"]})
    atomic_write_json(folder / "metrics.json", metrics)
    log.info("%s: test MSE %.5f (NN %.5f), written to %s", name, metrics["mse"]["OM"]["mean"], metrics["mse"]["NN"]["mean"], folder)
    return metrics
