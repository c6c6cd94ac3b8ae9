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
outlived it) still writes is refused. Worker processes watch their parent and stop when it dies.

``python -m ffksm_lite collect`` is the command line for it; notebook ``01_data_collection``
calls it at book scale.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ffksm_lite.collection.babble import SCHEDULES, BabbleSchedule, make_schedule, move_with_feedback, retreat
from ffksm_lite.collection.checks import check_collection
from ffksm_lite.collection.dataset import (
    Dataset,
    assign_splits,
    finish_dataset,
    load_dataset,
    outside_limits,
    read_manifest,
    resplit_dataset,
    robot_manifest,
    write_segmentation,
)
from ffksm_lite.collection.records import KIND_COLLISION, KIND_SAMPLE, CorruptFileError, Record, RecordLayout, RecordWriter, scan
from ffksm_lite.collection.segment import SegmentConfig, segment_frames
from ffksm_lite.config import option
from ffksm_lite.files import atomic_write_json, read_json
from ffksm_lite.robot.backend import RobotBackend
from ffksm_lite.robot.urdf import RobotModel
from ffksm_lite.runlock import RunFolderBusyError, file_is_held, run_lock

__all__ = [
    "CollectConfig",
    "CollectionError",
    "CollectionMismatchError",
    "collect",
    "collect_in_sim",
    "book_dataset",
    "segment_dataset",
]

log = logging.getLogger(__name__)


class CollectionMismatchError(ValueError):
    """The output folder already holds a collection made with another configuration or robot."""


class CollectionError(RuntimeError):
    """A collection could not finish (its workers failed, nothing was captured); what was collected is kept."""


@dataclass(frozen=True)
class CollectConfig:
    """How to babble. Angles in degrees, times in the backend's seconds.

    Defaults are the paper's: 9 degree grid, capture within 0.5 degree, 1 s to reach a command,
    12,000 samples, of which 1/6 (2,000) are test and 20% of the other 10,000 validation.
    ``schedule="offgrid"`` draws the commands uniformly, at least 2 degrees (on some joint) from
    every point of the ``step_deg`` grid, instead (fresh test sets,
    :class:`~ffksm_lite.collection.babble.UniformSchedule`).
    """

    n_samples: int = option(12000, "frames to capture (the paper's 10,000 train/val + 2,000 test)")
    step_deg: float = option(9.0, "babbling grid step")
    tol_deg: float = option(0.5, "capture when every joint is this close to its command")
    timeout_s: float = option(1.0, "a command not reached in this time is a collision (dropped)")
    poll_s: float = option(1.0 / 120.0, "how often the joints are read while moving")
    seed: int = option(0, "seed of the schedule and the splits")
    test_fraction: float = option(1.0 / 6.0, "share of samples held out for test")
    val_fraction: float = option(0.2, "share of the rest for validation")
    block_size: int = option(100, "commands per block; workers take every W-th block")
    fsync_every: int = option(64, "records between fsyncs of the record log")
    workers: int = option(
        1,
        "simulator processes babbling in parallel, each its own share of the blocks; part of the "
        "dataset's identity, so keep it to resume",
    )
    schedule: str = option(
        "grid",
        "grid: the paper's 9 degree babbling; offgrid: commands drawn uniformly at least 2 deg "
        "(on some joint) from every grid point, a test set no grid-babbled training set shares a pose with",
        choices=SCHEDULES,
    )
    segmentation: SegmentConfig = option(default_factory=SegmentConfig, help="how the finished dataset is segmented")

    def __post_init__(self):
        if self.n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {self.n_samples}")
        if not 0 < self.tol_deg < self.step_deg:
            raise ValueError(f"tol_deg must be in (0, step_deg), got {self.tol_deg}")
        if self.timeout_s <= 0 or self.poll_s <= 0:
            raise ValueError("timeout_s and poll_s must be positive")
        if self.workers < 1 or self.block_size < 1:
            raise ValueError("workers and block_size must be >= 1")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        if not (0 <= self.test_fraction < 1 and 0 <= self.val_fraction < 1):
            raise ValueError(
                f"test_fraction and val_fraction must be in [0, 1), got {self.test_fraction:g} and {self.val_fraction:g}"
            )
        n_test = int(round(self.n_samples * self.test_fraction))
        if self.n_samples - n_test - int(round((self.n_samples - n_test) * self.val_fraction)) < 1:
            raise ValueError(
                f"test_fraction={self.test_fraction:g} and val_fraction={self.val_fraction:g} leave no training "
                f"sample of {self.n_samples}"
            )
        if not self.step_deg > 0 or self.fsync_every < 1:
            raise ValueError("step_deg must be positive and fsync_every >= 1")

    def make_schedule(self, limits_deg: np.ndarray):
        """The command schedule this config babbles over the joint limits ``limits_deg``."""
        return make_schedule(self.schedule, limits_deg, self.step_deg, self.seed, self.block_size)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["segmentation"] = self.segmentation.to_dict()
        return d

    def identity(self) -> dict:
        """The collection's settings as the manifest records them (all but durability and segmentation).

        A resumed run must agree on all of them except :data:`SPLIT_FIELDS`, which change only
        how the samples are split.
        """
        d = self.to_dict()
        for k in ("fsync_every", "segmentation"):
            d.pop(k)
        return d


SPLIT_FIELDS = ("test_fraction", "val_fraction")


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
                backend, robot, _log_path(out, 0, 1), layout, cfg, schedule, worker=0, quota=cfg.n_samples, on_sample=counted
            )
        return _finalize(out, robot, cfg, header, layout)


def babble_worker(
    backend: RobotBackend,
    robot: RobotModel,
    log_path: Path,
    layout: RecordLayout,
    cfg: CollectConfig,
    schedule,
    worker: int,
    quota: int,
    on_sample: Callable[[int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> int:
    """One worker's babbling loop: its blocks of the schedule, appended to its own record log.

    Worker ``w`` of ``cfg.workers`` takes the schedule's blocks w, w + W, w + 2W, ... in order and
    stops after ``quota`` samples (or, between commands, when ``should_stop()`` says so); an
    existing log is resumed after its last command. Returns the number of samples in the log.
    """
    writer = RecordWriter(log_path, layout, cfg.fsync_every)
    records = writer.open()
    n_done = sum(r.kind == KIND_SAMPLE for r in records)
    if records:
        log.info("%s: resuming after command %d (%d samples)", log_path, records[-1].command_index, n_done)
    if on_sample is not None and n_done:
        on_sample(n_done)
    # Where to retreat after a collision: the last commands that were reached, newest first, then
    # home (readings can sit a hair outside the joint limits, commands never do).
    home = np.clip(np.zeros(4), *robot.limits_deg.T)
    good = deque((r.commanded_deg for r in records if r.kind == KIND_SAMPLE), maxlen=8)
    start = records[-1].command_index + 1 if records else 0
    try:
        for k in _worker_commands(len(schedule), cfg.block_size, worker, cfg.workers, start):
            if n_done >= quota:
                break
            if should_stop is not None and should_stop():
                log.warning("worker %d: stopping after %d samples (its parent process ended)", worker, n_done)
                break
            cmd = schedule.command(k)
            res = move_with_feedback(backend, cmd, cfg.tol_deg, cfg.timeout_s, cfg.poll_s)
            if res.reached:
                cap = backend.capture()
                if outside_limits(cap.angles_deg, robot.limits_deg, cfg.tol_deg)[0]:
                    # the reading taken with the frame left the limits (a servo settling, noise): a
                    # dataset refuses such angles, so the command is dropped here, not at the end
                    log.warning(
                        "command %d: the angles read with the frame, %s, lie outside the limits; dropped", k, cap.angles_deg
                    )
                    writer.append(Record(KIND_COLLISION, k, cmd, cap.angles_deg, backend.now_s()))
                    continue
                gt = cap.ground_truth
                writer.append(
                    Record(
                        KIND_SAMPLE,
                        k,
                        cmd,
                        cap.angles_deg,
                        cap.time_s,
                        cap.rgb,
                        gt.body_mask if gt else None,
                        gt.ee_mask if gt else None,
                        gt.ee_position_world_m if gt else None,
                    )
                )
                good.append(cmd)
                n_done += 1
                if on_sample is not None:
                    on_sample(n_done)
            else:
                log.debug("command %d %s not reached in %.2f s: collision, dropped", k, cmd, res.elapsed_s)
                writer.append(Record(KIND_COLLISION, k, cmd, res.angles_deg, backend.now_s()))
                retreat(backend, [*reversed(good), home], cfg.tol_deg, cfg.timeout_s, cfg.poll_s)
    finally:
        writer.close()
    if n_done < quota and not (should_stop is not None and should_stop()):
        log.warning("worker %d ran out of grid after %d of %d samples", worker, n_done, quota)
    return n_done


def _worker_commands(n_commands: int, block_size: int, worker: int, workers: int, start: int):
    """Command indices of one worker, from ``start`` on: blocks worker, worker + workers, ..."""
    first_block = start // block_size
    b = first_block + (worker - first_block) % workers
    while b * block_size < n_commands:
        lo = max(b * block_size, start)
        yield from range(lo, min((b + 1) * block_size, n_commands))
        b += workers


def _quotas(n_samples: int, workers: int) -> list[int]:
    return [n_samples // workers + (w < n_samples % workers) for w in range(workers)]


def _log_path(out: Path, worker: int, workers: int) -> Path:
    return out / "collection" / ("samples.rec" if workers == 1 else f"samples_w{worker}.rec")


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
        records += scan(_log_path(out, w, cfg.workers), layout)[0]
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
    """(Re-)segment a finished dataset with the paper's colour rule; returns the reloaded dataset."""
    cfg = config or SegmentConfig()
    background, body, ee = segment_frames(load_dataset(path).rgb, cfg)
    write_segmentation(path, background, body, ee, cfg.to_dict())
    return load_dataset(path)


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
        _run_sim_workers(robot, scene, out, cfg, layout, progress)
        return _finalize(out, robot, cfg, header, layout)


def _watch_parent(parent_pid: int, grace_s: float = 10.0) -> threading.Event:
    """An event set when this process's parent dies; ``grace_s`` later the process exits anyway.

    A worker checks it between commands and stops cleanly (its log closed and flushed); the hard
    exit is for a worker stuck elsewhere, whose partial last record the next run drops.
    """
    orphaned = threading.Event()

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.2)
        orphaned.set()
        time.sleep(grace_s)
        os._exit(3)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()
    return orphaned


def _sim_worker(robot, scene, out, cfg, layout, worker, quota, queue, parent_pid) -> None:
    """Entry point of one collection process: reports progress and errors through ``queue``."""
    from ffksm_lite.robot.sim import SimBackend

    orphaned = _watch_parent(parent_pid)
    try:
        schedule = cfg.make_schedule(robot.limits_deg)
        with SimBackend(robot, scene) as sim:
            n = babble_worker(
                sim,
                robot,
                _log_path(out, worker, cfg.workers),
                layout,
                cfg,
                schedule,
                worker,
                quota,
                on_sample=lambda n: queue.put(("progress", worker, n)),
                should_stop=orphaned.is_set,
            )
        queue.put(("done", worker, n))
    except BaseException as exc:  # the parent reports it; the log keeps what was collected
        queue.put(("error", worker, f"{type(exc).__name__}: {exc}"))


def _run_sim_workers(robot, scene, out, cfg, layout, progress) -> None:
    import multiprocessing as mp
    import queue as queue_mod

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    quotas = _quotas(cfg.n_samples, cfg.workers)
    procs = [
        ctx.Process(target=_sim_worker, args=(robot, scene, out, cfg, layout, w, quotas[w], q, os.getpid()), daemon=True)
        for w in range(cfg.workers)
    ]
    counts, finished, errors = [0] * cfg.workers, set(), []
    try:
        for p in procs:
            p.start()
        with tqdm(
            total=cfg.n_samples, desc=f"collect {robot.name} ({cfg.workers} workers)", unit="sample", disable=not progress
        ) as bar:
            while len(finished) < cfg.workers:
                try:
                    kind, w, payload = q.get(timeout=1.0)
                except queue_mod.Empty:
                    dead = [w for w, p in enumerate(procs) if not p.is_alive() and w not in finished]
                    if dead and q.empty():
                        errors += [f"worker {w} exited with code {procs[w].exitcode}" for w in dead]
                        finished.update(dead)
                    continue
                if kind == "progress":
                    counts[w] = payload
                    bar.update(sum(counts) - bar.n)
                else:
                    finished.add(w)
                    if kind == "error":
                        errors.append(f"worker {w}: {payload}")
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
    if errors:
        raise CollectionError(f"{out}: collection failed ({'; '.join(errors)}); what was collected is kept, run again to resume")


def book_dataset(
    robot_name: str, n_samples: int, root: str | Path, seed: int = 0, progress: bool = True, workers: int = 2
) -> Dataset:
    """The simulated dataset of a book arm that the notebooks share, under ``root``.

    Its folder name says what it holds (``arm2_n3000_s0_w2``); the first notebook that needs it
    collects it, later ones load it (and an interrupted collection resumes). Two simulator
    processes babble in parallel by default.
    """
    from ffksm_lite.robot.arms import load_robot

    out = Path(root) / f"{robot_name}_n{n_samples}_s{seed}_w{workers}"
    cfg = CollectConfig(n_samples=n_samples, seed=seed, workers=workers)
    return collect_in_sim(load_robot(robot_name), out, cfg, progress=progress)
