"""Collecting a dataset: babbling with feedback on any backend, durably, resumably.

:func:`collect` runs the schedule of :mod:`ffksm_lite.babble` on a backend, appends every
outcome to the record log as it happens, and when enough samples are in, splits them (train /
val / test), segments them, and writes the finished dataset (:mod:`ffksm_lite.dataset`).
Run it again on the same folder after an interruption and it resumes at the next command;
run it on a finished folder with the same configuration and it returns that dataset.

``python -m ffksm_lite collect`` is the command line for it; notebook ``01_data_collection``
calls it at book scale.
"""

from __future__ import annotations

import json
import logging
import shutil
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm.auto import tqdm

from .babble import BabbleSchedule, move_with_feedback, retreat
from .backend import RobotBackend
from .dataset import Dataset, assign_splits, load_dataset, robot_manifest, write_dataset, write_segmentation
from .io import atomic_write_json, read_json
from .records import KIND_COLLISION, KIND_SAMPLE, Record, RecordLayout, RecordWriter
from .segment import SegmentConfig, segment_frames
from .urdf import RobotModel

__all__ = ["CollectConfig", "CollectionMismatchError", "collect", "collect_in_sim", "book_dataset", "segment_dataset"]

log = logging.getLogger(__name__)


class CollectionMismatchError(ValueError):
    """The output folder already holds a collection made with another configuration or robot."""


@dataclass(frozen=True)
class CollectConfig:
    """How to babble. Angles in degrees, times in the backend's seconds.

    Defaults are the paper's: 9 degree grid, capture within 0.5 degree, 1 s to reach a command,
    12,000 samples, of which 1/6 (2,000) are test and 20% of the other 10,000 validation.
    """

    n_samples: int = 12000
    step_deg: float = 9.0
    tol_deg: float = 0.5
    timeout_s: float = 1.0
    poll_s: float = 1.0 / 120.0  # how often the joints are read while moving
    seed: int = 0
    test_fraction: float = 1.0 / 6.0
    val_fraction: float = 0.2
    block_size: int = 100
    fsync_every: int = 64
    segmentation: SegmentConfig = field(default_factory=SegmentConfig)

    def __post_init__(self):
        if self.n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {self.n_samples}")
        if not 0 < self.tol_deg < self.step_deg:
            raise ValueError(f"tol_deg must be in (0, step_deg), got {self.tol_deg}")
        if self.timeout_s <= 0 or self.poll_s <= 0:
            raise ValueError("timeout_s and poll_s must be positive")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["segmentation"] = self.segmentation.to_dict()
        return d

    def identity(self) -> dict:
        """The fields that decide what is collected (a resumed run must agree on these)."""
        d = self.to_dict()
        for k in ("fsync_every", "segmentation"):
            d.pop(k)
        return d


def collect(
    backend: RobotBackend,
    robot: RobotModel,
    out_dir: str | Path,
    config: CollectConfig | None = None,
    camera_dict: dict | None = None,
    scene_dict: dict | None = None,
    progress: bool = True,
    on_sample: Callable[[int], None] | None = None,
    schedule=None,
) -> Dataset:
    """Babble on ``backend`` until ``config.n_samples`` frames are captured; returns the dataset.

    ``camera_dict`` (the camera's intrinsics and extrinsics) and ``scene_dict`` go into the
    manifest; for the simulator pass ``sim.camera.to_dict()`` and ``sim.scene.to_dict()``.
    ``on_sample(n)`` is called after each captured sample (tests use it to interrupt).
    ``schedule`` replaces the babbling grid: anything with ``len()`` and ``command(k)`` returning
    degrees (4,); it must give the same commands when the collection is resumed.
    """
    cfg = config or CollectConfig()
    out = Path(out_dir)
    header = {
        "config": cfg.identity(),
        "robot": robot_manifest(robot),
        "camera": camera_dict,
        "scene": scene_dict,
    }
    want = _identity(header)
    if (out / "manifest.json").exists():
        ds = load_dataset(out)
        m = ds.manifest
        have = _identity({"config": m["collection"]["config"], "robot": m["robot"], "scene": m["scene"], "camera": m["camera"]})
        if have != want:
            raise CollectionMismatchError(f"{out} already holds a finished dataset made differently ({_differences(have, want)})")
        log.info("%s: already collected (%d samples)", out, len(ds))
        return ds

    log_dir = out / "collection"
    head_path = log_dir / "collect.json"
    if head_path.exists():
        have = _identity(read_json(head_path))
        if have != want:
            raise CollectionMismatchError(
                f"{log_dir} holds an unfinished collection made differently ({_differences(have, want)}); "
                "finish it with its own settings, or choose another output folder"
            )
    else:
        atomic_write_json(head_path, header | {"layout": None})
    first = backend.capture()
    H, W = first.rgb.shape[:2]
    layout = RecordLayout(H, W, first.ground_truth is not None)
    atomic_write_json(head_path, header | {"layout": layout.to_dict()})

    if schedule is None:
        schedule = BabbleSchedule(robot.limits_deg, cfg.step_deg, cfg.seed, cfg.block_size)
    writer = RecordWriter(log_dir / "samples.rec", layout, cfg.fsync_every)
    records = writer.open()
    n_done = sum(r.kind == KIND_SAMPLE for r in records)
    k = records[-1].command_index + 1 if records else 0
    if records:
        log.info("%s: resuming after %d commands (%d samples)", out, k, n_done)
    # Where to retreat after a collision: the last commands that were reached, newest first, then
    # home (readings can sit a hair outside the joint limits, commands never do).
    home = np.clip(np.zeros(4), *robot.limits_deg.T)
    good = deque((r.commanded_deg for r in records if r.kind == KIND_SAMPLE), maxlen=8)
    try:
        with tqdm(total=cfg.n_samples, initial=n_done, desc=f"collect {robot.name}", unit="sample", disable=not progress) as bar:
            while n_done < cfg.n_samples and k < len(schedule):
                cmd = schedule.command(k)
                res = move_with_feedback(backend, cmd, cfg.tol_deg, cfg.timeout_s, cfg.poll_s)
                if res.reached:
                    cap = backend.capture()
                    gt = cap.ground_truth
                    writer.append(
                        Record(
                            KIND_SAMPLE, k, cmd, cap.angles_deg, cap.time_s, cap.rgb,
                            gt.body_mask if gt else None, gt.ee_mask if gt else None,
                            gt.ee_position_world_m if gt else None,
                        )
                    )
                    good.append(cmd)
                    n_done += 1
                    bar.update(1)
                    if on_sample is not None:
                        on_sample(n_done)
                else:
                    log.debug("command %d %s not reached in %.2f s: collision, dropped", k, cmd, res.elapsed_s)
                    writer.append(Record(KIND_COLLISION, k, cmd, res.angles_deg, backend.now_s()))
                    retreat(backend, [*reversed(good), home], cfg.tol_deg, cfg.timeout_s, cfg.poll_s)
                k += 1
    finally:
        writer.close()
    if n_done < cfg.n_samples:
        log.warning("the whole grid (%d commands) gave only %d of %d samples", len(schedule), n_done, cfg.n_samples)
    return _finalize(out, robot, cfg, header, layout)


def _identity(header: dict) -> str:
    """What must agree between a collection and its resumption: config, robot, scene, camera."""
    keep = {"config": header.get("config"), "robot": (header.get("robot") or {}).get("urdf_sha256"),
            "scene": header.get("scene"), "camera": header.get("camera")}
    return json.dumps(keep, sort_keys=True)


def _differences(have: str, want: str) -> str:
    a, b = json.loads(have), json.loads(want)
    diffs = []
    for section in a:
        if isinstance(a[section], dict) and isinstance(b.get(section), dict):
            diffs += [f"{section}.{k}: {a[section].get(k)!r} there, {b[section].get(k)!r} asked"
                      for k in sorted(set(a[section]) | set(b[section])) if a[section].get(k) != b[section].get(k)]
        elif a[section] != b.get(section):
            diffs.append(f"{section} differs")
    return "; ".join(diffs[:4]) or "unknown difference"


def _finalize(out: Path, robot: RobotModel, cfg: CollectConfig, header: dict, layout: RecordLayout) -> Dataset:
    from .records import scan

    records, _, _ = scan(out / "collection" / "samples.rec", layout)
    samples = [r for r in records if r.kind == KIND_SAMPLE][: cfg.n_samples]
    collisions = [r for r in records if r.kind == KIND_COLLISION]
    n = len(samples)
    if n == 0:
        raise RuntimeError(f"{out}: no sample was captured (every command collided?)")
    arrays = {
        "angles_deg": np.stack([r.reached_deg for r in samples]),
        "angles_cmd_deg": np.stack([r.commanded_deg for r in samples]),
        "rgb": np.stack([r.rgb for r in samples]),
        "command_index": np.array([r.command_index for r in samples], dtype=np.int64),
        "collisions_cmd_deg": np.array([r.commanded_deg for r in collisions]).reshape(-1, 4),
        "split": assign_splits(n, cfg.test_fraction, cfg.val_fraction, cfg.seed + 1),
    }
    if layout.ground_truth:
        arrays["gt_body"] = np.stack([r.gt_body for r in samples])
        arrays["gt_ee"] = np.stack([r.gt_ee for r in samples])
        arrays["ee_position_world_m"] = np.stack([r.ee_position_world_m for r in samples])
    n_commands = samples[-1].command_index + 1
    manifest = {
        "camera": header["camera"],
        "scene": header["scene"],
        "collection": {
            "config": cfg.identity(),
            "n_commands": int(n_commands),
            "n_collisions": int(sum(r.command_index < n_commands for r in collisions)),
            "grid_size": int(np.prod([len(v) for v in BabbleSchedule(robot.limits_deg, cfg.step_deg).values])),
        },
        "splits_seed": cfg.seed + 1,
    }
    write_dataset(out, manifest, robot, arrays)
    background, body, ee = segment_frames(arrays["rgb"], cfg.segmentation)
    write_segmentation(out, background, body, ee, cfg.segmentation.to_dict())
    shutil.rmtree(out / "collection")
    return load_dataset(out)


def segment_dataset(path: str | Path, config: SegmentConfig | None = None) -> Dataset:
    """(Re-)segment a finished dataset with the paper's colour rule; returns the reloaded dataset."""
    cfg = config or SegmentConfig()
    ds = load_dataset(path)
    background, body, ee = segment_frames(ds.rgb, cfg)
    write_segmentation(path, background, body, ee, cfg.to_dict())
    return load_dataset(path)


def collect_in_sim(
    robot: RobotModel,
    out_dir: str | Path,
    config: CollectConfig | None = None,
    scene=None,
    progress: bool = True,
) -> Dataset:
    """:func:`collect` on a fresh :class:`~ffksm_lite.sim.SimBackend` of ``robot`` in ``scene``."""
    from .sim import SceneConfig, SimBackend

    with SimBackend(robot, scene or SceneConfig()) as sim:
        return collect(sim, robot, out_dir, config, sim.camera.to_dict(), sim.scene.to_dict(), progress=progress)


def book_dataset(robot_name: str, n_samples: int, root: str | Path, seed: int = 0, progress: bool = True) -> Dataset:
    """The simulated dataset of a book arm that the notebooks share, under ``root``.

    Its folder name says what it holds (``arm2_n3000_s0``); the first notebook that needs it
    collects it, later ones load it (and an interrupted collection resumes).
    """
    from .robots import load_robot

    out = Path(root) / f"{robot_name}_n{n_samples}_s{seed}"
    return collect_in_sim(load_robot(robot_name), out, CollectConfig(n_samples=n_samples, seed=seed), progress=progress)
