"""The simulated datasets the book shares, one name for each: a folder says what it holds.

``arm2_n3000_s0_w2`` is 3,000 samples of Arm 2 babbled on the paper's grid from seed 0 by two
simulator processes; ``arm2_offgrid_n300_s13_w2`` is a fresh test set drawn off the grid. The first
chapter (or command) that needs a dataset collects it, later ones load it, and an interrupted
collection resumes (:func:`~ffksm_lite.collection.collect.collect_in_sim`). Everything that keeps
simulated datasets (the chapters' run folders, ``ship``'s cache, the damage experiment) names them
with :func:`dataset_folder`.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

from pathlib import Path

from ffksm_lite.collection.collect import collect_in_sim
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.dataset import Dataset
from ffksm_lite.robot.urdf import RobotModel

__all__ = ["dataset_folder", "simulated_dataset"]


def dataset_folder(
    root: str | Path, robot: str | RobotModel, n_samples: int, seed: int = 0, schedule: str = "grid", workers: int = 2
) -> Path:
    """Where the dataset of ``n_samples`` of ``robot`` (a book arm's name, or a robot model)
    babbled by ``schedule`` from ``seed`` in ``workers`` processes lives under ``root``."""
    name = robot if isinstance(robot, str) else robot.name
    kind = "" if schedule == "grid" else f"_{schedule}"
    return Path(root) / f"{name}{kind}_n{n_samples}_s{seed}_w{workers}"


def simulated_dataset(
    robot: str | RobotModel,
    n_samples: int,
    root: str | Path,
    seed: int = 0,
    schedule: str = "grid",
    workers: int = 2,
    scene=None,
    progress: bool = True,
) -> Dataset:
    """The dataset :func:`dataset_folder` names, collected in the simulator on first use (with
    ``scene``, a :class:`~ffksm_lite.robot.sim.SceneConfig`, default the book's camera), loaded after."""
    from ffksm_lite.robot.arms import load_robot

    model = load_robot(robot) if isinstance(robot, str) else robot
    cfg = CollectConfig(n_samples=n_samples, seed=seed, workers=workers, schedule=schedule)
    return collect_in_sim(model, dataset_folder(root, model, n_samples, seed, schedule, workers), cfg, scene, progress)
