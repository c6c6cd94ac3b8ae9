"""Collecting a dataset: babbling with feedback on any backend, durably, resumably.

:func:`collect` runs the schedule of :mod:`ffksm_lite.collection.babble` on a backend, appends every
outcome to the record log as it happens, and when enough samples are in, splits them (train /
val / test), segments them, and writes the finished dataset (:mod:`ffksm_lite.collection.dataset`).
Run it again on the same folder after an interruption and it resumes at the next command;
run it on a finished folder with the same configuration and it returns that dataset (with other
split fractions, it re-splits it: the splits do not change what is collected). Every setting is
checked when the :class:`CollectConfig` is made, before any babbling; a folder that holds a
collection made with other settings is refused with the settings that differ.

One writer per folder: the collection holds the folder's lock (:mod:`ffksm_lite.runlock`) and each
worker its record log's, so a second ``collect`` on a folder that a live run (or a worker that
outlived it) still writes is refused. The settings are :mod:`ffksm_lite.collection.config`'s, each
worker's babbling loop :mod:`ffksm_lite.collection.workers`'.

``python -m ffksm_lite collect`` is the command line for it; notebook ``01_data_collection``
calls it at book scale.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ffksm_lite.collection.babble import BabbleSchedule
from ffksm_lite.collection.checks import check_collection
from ffksm_lite.collection.config import SPLIT_FIELDS, CollectConfig, CollectionError, CollectionMismatchError
from ffksm_lite.collection.dataset import (
    Dataset,
    assign_splits,
    finish_dataset,
    load_dataset,
    read_manifest,
    resplit_dataset,
    robot_manifest,
    write_segmentation,
)
from ffksm_lite.collection.records import KIND_COLLISION, KIND_SAMPLE, CorruptFileError, RecordLayout, scan
from ffksm_lite.collection.segment import SegmentConfig, segment_frames
from ffksm_lite.collection.workers import babble_worker, log_path, run_sim_workers
from ffksm_lite.files import atomic_write_json, read_json
from ffksm_lite.robot.backend import RobotBackend
from ffksm_lite.robot.urdf import RobotModel
from ffksm_lite.runlock import RunFolderBusyError, file_is_held, run_lock

__all__ = ["collect", "collect_in_sim", "segment_dataset"]

log = logging.getLogger(__name__)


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
    degrees (4,); it must give the same commands when the collection is resumed. One backend is
    one worker: ``config.workers`` must be 1 here (:func:`collect_in_sim` runs several).
    """
    cfg = config or CollectConfig()
    if cfg.workers != 1:
        raise ValueError(f"collect() drives one backend; workers={cfg.workers} needs collect_in_sim()")
    out = Path(out_dir)
    header = _header(cfg, robot, camera_dict, scene_dict)
    done = _already_collected(out, header)
    if done is not None:
        return done
    with run_lock(out, "collect"):
        done, layout = _begin(out, header, backend, cfg)
        if done is not None:
            return done
        schedule = schedule if schedule is not None else cfg.make_schedule(robot.limits_deg)
        with tqdm(total=cfg.n_samples, desc=f"collect {robot.name}", unit="sample", disable=not progress) as bar:

            def counted(n_done: int) -> None:
                bar.update(n_done - bar.n)
                if on_sample is not None:
                    on_sample(n_done)

            babble_worker(
                backend, robot, log_path(out, 0, 1), layout, cfg, schedule, worker=0, quota=cfg.n_samples, on_sample=counted
            )
        return _finalize(out, robot, cfg, header, layout)


def _header(cfg: CollectConfig, robot: RobotModel, camera_dict, scene_dict) -> dict:
    return {"config": cfg.identity(), "robot": robot_manifest(robot), "camera": camera_dict, "scene": scene_dict}


def _already_collected(out: Path, header: dict) -> Dataset | None:
    """The finished dataset in ``out`` if it was made with exactly these settings (no lock needed to read it)."""
    if not (out / "manifest.json").exists():
        return None
    if _identity(_manifest_header(read_manifest(out)), with_splits=True) != _identity(header, with_splits=True):
        return None
    ds = load_dataset(out)
    log.info("%s: already collected (%d samples)", out, len(ds))
    return ds


def _begin(out: Path, header: dict, backend: RobotBackend, cfg: CollectConfig) -> tuple[Dataset | None, RecordLayout | None]:
    """(the finished dataset, None) if ``out`` holds it; else (None, the record layout), ready to babble.

    Call with the folder's lock held.
    """
    done = _finished_or_check(out, header, cfg)
    if done is not None:
        return done, None
    held = [p.name for p in sorted((out / "collection").glob("*.rec")) if file_is_held(p)]
    if held:
        raise RunFolderBusyError(
            f"{out / 'collection'}: {', '.join(held)} still held by a live process (a worker of an "
            "earlier collection?); stop it before collecting again"
        )
    first = backend.capture()
    layout = RecordLayout(first.rgb.shape[0], first.rgb.shape[1], first.ground_truth is not None)
    atomic_write_json(out / "collection" / "collect.json", header | {"layout": layout.to_dict()})
    return None, layout


def _manifest_header(m: dict) -> dict:
    return {"config": m["collection"]["config"], "robot": m["robot"], "scene": m["scene"], "camera": m["camera"]}


def _finished_or_check(out: Path, header: dict, cfg: CollectConfig) -> Dataset | None:
    """The finished dataset in ``out`` if it matches ``header`` (re-split if only the split
    fractions differ); None if there is work to do.

    Refuses (:class:`CollectionMismatchError`) a finished or unfinished collection made differently.
    """
    want = _identity(header)
    if (out / "manifest.json").exists():
        man = read_manifest(out)
        have = _identity(_manifest_header(man))
        if have != want:
            raise CollectionMismatchError(f"{out} already holds a finished dataset made differently ({_differences(have, want)})")
        old = {k: man["collection"]["config"].get(k) for k in SPLIT_FIELDS}
        new = {k: getattr(cfg, k) for k in SPLIT_FIELDS}
        if old != new:
            log.warning("%s: re-splitting the finished dataset (%s there, %s asked)", out, old, new)
            return resplit_dataset(out, cfg.test_fraction, cfg.val_fraction)
        ds = load_dataset(out)
        log.info("%s: already collected (%d samples)", out, len(ds))
        return ds
    head_path = out / "collection" / "collect.json"
    if head_path.exists():
        have = _identity(read_json(head_path))
        if have != want:
            raise CollectionMismatchError(
                f"{head_path.parent} holds an unfinished collection made differently ({_differences(have, want)}); "
                "finish it with its own settings, or choose another output folder"
            )
    else:
        atomic_write_json(head_path, header | {"layout": None})
    return None


def _identity(header: dict, with_splits: bool = False) -> str:
    """What must agree between a collection and its resumption: config (but the split fractions,
    unless ``with_splits``), robot, scene, camera."""
    config = dict(header.get("config") or {})
    if not with_splits:
        for k in SPLIT_FIELDS:
            config.pop(k, None)
    keep = {
        "config": config,
        "robot": (header.get("robot") or {}).get("urdf_sha256"),
        "scene": header.get("scene"),
        "camera": header.get("camera"),
    }
    return json.dumps(keep, sort_keys=True)


def _differences(have: str, want: str) -> str:
    a, b = json.loads(have), json.loads(want)
    diffs = []
    for section in a:
        if isinstance(a[section], dict) and isinstance(b.get(section), dict):
            diffs += [
                f"{section}.{k}: {a[section].get(k)!r} there, {b[section].get(k)!r} asked"
                for k in sorted(set(a[section]) | set(b[section]))
                if a[section].get(k) != b[section].get(k)
            ]
        elif a[section] != b.get(section):
            diffs.append(f"{section} differs")
    return "; ".join(diffs[:4]) or "unknown difference"


def _finalize(out: Path, robot: RobotModel, cfg: CollectConfig, header: dict, layout: RecordLayout) -> Dataset:
    records = []
    for w in range(cfg.workers):
        records += scan(log_path(out, w, cfg.workers), layout)[0]
    records.sort(key=lambda r: r.command_index)
    indices = np.array([r.command_index for r in records], dtype=np.int64)
    if len(indices) and np.any(np.diff(indices) == 0):
        dup = sorted(set(indices[1:][np.diff(indices) == 0].tolist()))
        raise CorruptFileError(
            out / "collection",
            f"{len(dup)} commands were recorded twice (e.g. {dup[:5]}): two runs "
            "wrote this collection at once; it cannot be finished safely, collect it again in a new folder",
        )
    samples = [r for r in records if r.kind == KIND_SAMPLE]
    collisions = [r for r in records if r.kind == KIND_COLLISION]
    n = len(samples)
    if n == 0:
        raise CollectionError(f"{out}: no sample was captured (every command collided?)")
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
    n_commands = len(records)
    manifest = {
        "camera": header["camera"],
        "scene": header["scene"],
        "collection": {
            "config": cfg.identity(),
            "n_commands": int(n_commands),
            "n_collisions": len(collisions),
            "grid_size": int(np.prod([len(v) for v in BabbleSchedule(robot.limits_deg, cfg.step_deg).values]))
            if cfg.schedule == "grid"
            else None,
        },
        "splits_seed": cfg.seed + 1,
    }
    ds = finish_dataset(out, manifest, robot, arrays, cfg.segmentation)
    for cut in sorted((out / "collection").glob("*.damaged-at-*")):  # what a damaged log lost: kept for inspection
        (out / "damaged_records").mkdir(exist_ok=True)
        shutil.move(cut, out / "damaged_records" / cut.name)
        log.warning("%s: kept %s, the bytes cut off a damaged record log", out, out / "damaged_records" / cut.name)
    shutil.rmtree(out / "collection")
    check_collection(ds)  # segmentation against the exact masks, the field of view: logged, warned
    return ds


def segment_dataset(path: str | Path, config: SegmentConfig | None = None) -> Dataset:
    """(Re-)segment a finished dataset with the paper's colour rule, its folder's lock held; returns
    the reloaded dataset."""
    cfg = config or SegmentConfig()
    with run_lock(path, "segment"):
        background, body, ee = segment_frames(load_dataset(path).rgb, cfg)
        write_segmentation(path, background, body, ee, cfg.to_dict())
    return load_dataset(path)


def _free_at_home(sim, robot: RobotModel) -> None:
    """Refuse a robot that is in collision at its home pose (the pose a collision retreats to):
    every command would fail. Says which two links touch."""
    home = np.clip(np.zeros(4), *robot.limits_deg.T)
    sim.set_joints_deg(home)
    if not sim.in_collision():
        return
    touching = sim.self_contacts()
    what = f"links {touching[0][0]!r} and {touching[0][1]!r} touch" if touching else "it touches the ground"
    raise CollectionError(
        f"{robot.name} is in collision at its home pose {home.tolist()} deg ({what}), so every command would fail: "
        "check the description's collision geometry (links joined rigidly or by a joint may overlap; others may not)"
    )


def collect_in_sim(
    robot: RobotModel,
    out_dir: str | Path,
    config: CollectConfig | None = None,
    scene=None,
    progress: bool = True,
) -> Dataset:
    """Collect in the simulator; with ``config.workers`` > 1, in that many processes at once.

    Each worker babbles its own share of the schedule's blocks in its own pybullet world and
    record log; the dataset merges them in command order. The result depends on the number of
    workers (it is part of the dataset's identity), not on how many cores ran them.
    """
    from ffksm_lite.robot.sim import SceneConfig, SimBackend

    cfg = config or CollectConfig()
    scene = scene or SceneConfig()
    out = Path(out_dir)
    with SimBackend(robot, scene) as sim:
        _free_at_home(sim, robot)
    if cfg.workers == 1:
        with SimBackend(robot, scene) as sim:
            return collect(sim, robot, out, cfg, sim.camera.to_dict(), sim.scene.to_dict(), progress=progress)
    with ExitStack() as stack:
        sim = stack.enter_context(SimBackend(robot, scene))
        header = _header(cfg, robot, sim.camera.to_dict(), sim.scene.to_dict())
        done = _already_collected(out, header)
        if done is not None:
            return done
        stack.enter_context(run_lock(out, "collect"))
        done, layout = _begin(out, header, sim, cfg)
        if done is not None:
            return done
        run_sim_workers(robot, scene, out, cfg, layout, progress)
        return _finalize(out, robot, cfg, header, layout)
