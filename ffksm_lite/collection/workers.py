"""The babbling loop of one worker, and the simulator processes that run several at once.

:func:`babble_worker` runs one worker's share of the schedule on a backend (worker ``w`` of ``W``
takes the blocks w, w + W, ...), appending every outcome to its own record log as it happens
(:mod:`ffksm_lite.collection.records`) and retreating after a collision; it resumes an existing log
after its last command. :func:`run_sim_workers` starts ``W`` simulator processes that each babble
their share; a worker watches its parent and stops when it dies.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ffksm_lite.collection.babble import move_with_feedback, retreat
from ffksm_lite.collection.config import CollectConfig, CollectionError
from ffksm_lite.collection.dataset import outside_limits
from ffksm_lite.collection.records import KIND_COLLISION, KIND_SAMPLE, Record, RecordLayout, RecordWriter
from ffksm_lite.robot.backend import RobotBackend
from ffksm_lite.robot.urdf import RobotModel

__all__ = ["babble_worker", "log_path", "run_sim_workers"]

log = logging.getLogger(__name__)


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


def log_path(out: Path, worker: int, workers: int) -> Path:
    return out / "collection" / ("samples.rec" if workers == 1 else f"samples_w{worker}.rec")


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
                log_path(out, worker, cfg.workers),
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


def run_sim_workers(robot, scene, out, cfg, layout, progress) -> None:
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
