"""Brief raw video to a dataset: a video of the babbling arm plus a joint log become samples.

A rig owner may not run the book's collection loop at all: film the arm while it babbles (any
camera software), log its joints with timestamps, and ingest both. The inputs:

* the video (anything OpenCV reads; lossless FFV1 in an .avi is what :func:`record_session`
  writes) and, per frame, its time on the joint log's clock: a ``frames.csv`` (``frame,time_s``)
  or, without one, ``start_s + i / fps`` (``fps`` from the file unless given);
* the joint log, a CSV with header ``time_s,a0_deg,a1_deg,a2_deg,a3_deg`` (times increasing, in
  seconds; angles in degrees as the servos report them);
* the camera model (intrinsics and ``T_world_cam`` of the frames after the rig's crop / rotate /
  resize) and the robot model, as for :mod:`ffksm_lite.rig.collect`.

:func:`ingest_video` aligns each frame with the log, drops frames taken while the arm moved (any
joint moving more than ``tol_deg``, the paper's capture tolerance, within ``window_s`` of the
frame) or too far from any reading, groups the remaining frames into still periods (one pose
each) and keeps ``per_still`` frames of each, evenly spread (default 1, the middle: one sample
per reached pose, as the babbling loop takes). The frames' angles are the log interpolated at the
frame's time. Background (median), segmentation and splits follow the foundation's rules, and
the dataset is written like a collected one.

:func:`record_session` is the recording side for a :class:`~ffksm_lite.rig.arm.ServoArmBackend`
(the emulator included): it babbles with the feedback rule while filming continuously, and
writes the three files above.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import csv
import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ffksm_lite.collection.dataset import Dataset, assign_splits, finish_dataset, load_dataset
from ffksm_lite.collection.segment import SegmentConfig
from ffksm_lite.config import option
from ffksm_lite.files import atomic_write_text, sha256_file
from ffksm_lite.rig.cameras import CameraError, FrameTransform
from ffksm_lite.robot.camera import PinholeCamera
from ffksm_lite.robot.urdf import RobotModel

__all__ = [
    "JOINT_LOG_HEADER",
    "JointLog",
    "read_joint_log",
    "joint_log_text",
    "read_frame_times",
    "IngestConfig",
    "still_frames",
    "ingest_video",
    "record_session",
    "RecordedSession",
]

log = logging.getLogger(__name__)

JOINT_LOG_HEADER = ("time_s", "a0_deg", "a1_deg", "a2_deg", "a3_deg")


@dataclass(frozen=True)
class JointLog:
    time_s: np.ndarray  # (N,), strictly increasing
    angles_deg: np.ndarray  # (N, 4)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Angles (M, 4) linearly interpolated at times ``t_s`` (M,)."""
        return np.stack([np.interp(t_s, self.time_s, self.angles_deg[:, k]) for k in range(4)], axis=1)


def read_joint_log(path: str | Path) -> JointLog:
    """Read a joint log CSV; ValueError naming the file and line of anything malformed."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the joint log ({exc})") from exc
    if not rows or tuple(c.strip() for c in rows[0]) != JOINT_LOG_HEADER:
        raise ValueError(f"{path}:1: a joint log starts with the header {','.join(JOINT_LOG_HEADER)}")
    values = []
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            v = [float(c) for c in row]
        except ValueError:
            raise ValueError(f"{path}:{line}: not numbers: {','.join(row)}") from None
        if len(v) != 5 or not np.all(np.isfinite(v)):
            raise ValueError(f"{path}:{line}: expected 5 finite values (time and 4 angles), got {','.join(row)}")
        if values and v[0] <= values[-1][0]:
            raise ValueError(f"{path}:{line}: time {v[0]} s does not increase (previous {values[-1][0]} s)")
        values.append(v)
    if len(values) < 2:
        raise ValueError(f"{path}: a joint log needs at least two readings, it has {len(values)}")
    a = np.array(values)
    return JointLog(a[:, 0], a[:, 1:])


def joint_log_text(time_s, angles_deg) -> str:
    lines = [",".join(JOINT_LOG_HEADER)]
    lines += [
        f"{t:.6f}," + ",".join(f"{x:.4f}" for x in q) for t, q in zip(time_s, np.asarray(angles_deg).reshape(-1, 4), strict=True)
    ]
    return "\n".join(lines) + "\n"


def read_frame_times(path: str | Path) -> np.ndarray:
    """``frame,time_s`` rows (frames 0, 1, 2, ... in order); ValueError naming the line otherwise."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the frame times ({exc})") from exc
    if not rows or [c.strip() for c in rows[0]] != ["frame", "time_s"]:
        raise ValueError(f"{path}:1: frame times start with the header frame,time_s")
    times = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            i, t = int(row[0]), float(row[1])
        except (ValueError, IndexError):
            raise ValueError(f"{path}:{line}: expected 'frame,time_s', got {','.join(row)}") from None
        if i != len(times) or not np.isfinite(t):
            raise ValueError(f"{path}:{line}: frame {i} out of order or time {t} not finite")
        times.append(t)
    return np.array(times)


@dataclass(frozen=True)
class IngestConfig:
    """How a video of the babbling arm and its joint log become a dataset (chapter 9)."""

    tol_deg: float = option(0.5, "still: no joint moves more than this around the frame")
    window_s: float | None = option(None, "the window each side of the frame; None: one frame period")
    max_gap_s: float = option(0.1, "frames with no joint reading this close are dropped")
    per_still: int = option(1, "frames kept per still pose")
    min_aligned_share: float = option(
        0.5, "refuse a joint log that covers fewer than this share of the video's frames (0: take whatever aligns)"
    )
    test_fraction: float = option(1.0 / 6.0, "share of samples held out for test")
    val_fraction: float = option(0.2, "share of the rest for validation")
    seed: int = option(0, "seed of the splits")
    segmentation: SegmentConfig = option(default_factory=SegmentConfig, help="how the dataset is segmented")

    def __post_init__(self):
        if self.tol_deg <= 0 or self.max_gap_s <= 0 or self.per_still < 1 or (self.window_s is not None and self.window_s <= 0):
            raise ValueError(f"need tol_deg, max_gap_s, window_s > 0 and per_still >= 1: {self}")
        if not 0 <= self.min_aligned_share <= 1:
            raise ValueError(f"min_aligned_share must be in [0, 1], got {self.min_aligned_share}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["segmentation"] = self.segmentation.to_dict()
        return d


def still_frames(frame_times_s: np.ndarray, joints: JointLog, cfg: IngestConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """Which frames to keep: (frame indices, their still-period ids, counts of what was dropped)."""
    t = np.asarray(frame_times_s, dtype=float)
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("frame times must increase")
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
    w = cfg.window_s if cfg.window_s is not None else period
    jt = joints.time_s
    # distance to the nearest reading
    pos = np.searchsorted(jt, t)
    gap = np.minimum(np.abs(t - jt[np.clip(pos - 1, 0, len(jt) - 1)]), np.abs(jt[np.clip(pos, 0, len(jt) - 1)] - t))
    aligned = (gap <= cfg.max_gap_s) & (t >= jt[0]) & (t <= jt[-1])
    # motion within [t - w, t + w]: readings inside plus the interpolated ends
    lo, hi = np.searchsorted(jt, t - w), np.searchsorted(jt, t + w, side="right")
    ends_lo, ends_hi = joints.at(t - w), joints.at(t + w)
    motion = np.zeros(len(t))
    for i in np.flatnonzero(aligned):
        q = np.vstack([ends_lo[i], joints.angles_deg[lo[i] : hi[i]], ends_hi[i]])
        motion[i] = (q.max(axis=0) - q.min(axis=0)).max()
    still = aligned & (motion <= cfg.tol_deg)
    # still periods: runs of consecutive still frames at one pose
    q_frames = joints.at(t)
    period_id = np.full(len(t), -1)
    current, anchor = -1, None
    for i in range(len(t)):
        if not still[i]:
            anchor = None
            continue
        if anchor is None or np.abs(q_frames[i] - q_frames[anchor]).max() > cfg.tol_deg:
            current += 1
            anchor = i
        period_id[i] = current
    keep = []
    for p in range(current + 1):
        members = np.flatnonzero(period_id == p)
        k = min(cfg.per_still, len(members))
        keep += list(members[np.round((np.arange(k) + 0.5) * len(members) / k - 0.5).astype(int)])
    keep = np.array(sorted(keep), dtype=int)
    stats = {
        "frames": int(len(t)),
        "unaligned": int((~aligned).sum()),
        "moving": int((aligned & ~still).sum()),
        "still": int(still.sum()),
        "still_periods": int(current + 1),
        "kept": int(len(keep)),
        "window_s": w,
    }
    return keep, period_id[keep], stats


def _video_frames(path: Path, transform: FrameTransform):
    """(fps, iterator of transformed RGB frames) of a video file."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ValueError(f"{path}: OpenCV cannot open this video")
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)

    def frames():
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    return
                yield transform.apply(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        finally:
            cap.release()

    return fps, frames()


def ingest_video(
    video: str | Path,
    joint_log: str | Path,
    camera: PinholeCamera,
    robot: RobotModel,
    out_dir: str | Path,
    config: IngestConfig | None = None,
    frame_times: str | Path | None = None,
    fps: float | None = None,
    start_s: float = 0.0,
    transform: FrameTransform | None = None,
) -> Dataset:
    """Turn a video and its joint log into a segmented dataset in ``out_dir``; returns it.

    A finished dataset already in ``out_dir`` made from the same files and settings is returned
    as it is; one made from other inputs is refused (choose another folder).
    """
    from ffksm_lite.runlock import run_lock

    cfg = config or IngestConfig()
    video, joint_log, out = Path(video), Path(joint_log), Path(out_dir)
    transform = transform or FrameTransform()
    if not video.exists():
        raise FileNotFoundError(f"{video}: no such video")
    if not video.is_file():
        raise ValueError(f"{video}: a folder, not a video file")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps {fps}: a frame rate must be a positive number of frames per second")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: a file, not a dataset folder; choose another --out")
    with run_lock(out, "ingest"):
        return _ingest(video, joint_log, camera, robot, out, cfg, frame_times, fps, start_s, transform)


def _ingest(video: Path, joint_log: Path, camera, robot, out: Path, cfg: IngestConfig, frame_times, fps, start_s, transform):
    """:func:`ingest_video`'s work, its folder's lock held."""
    joints = read_joint_log(joint_log)
    source = {
        "kind": "video",
        "video": video.name,
        "video_sha256": sha256_file(video),
        "joint_log": joint_log.name,
        "joint_log_sha256": sha256_file(joint_log),
        "frame_times_sha256": sha256_file(frame_times) if frame_times else None,
        "fps": fps,
        "start_s": start_s,
        "frame_transform": transform.to_dict(),
        "ingest": {k: v for k, v in cfg.to_dict().items() if k != "min_aligned_share"},  # a refusal, not the data
    }
    source = json.loads(json.dumps(source))  # as the manifest will hold it (tuples become lists)
    if (out / "manifest.json").exists():
        ds = load_dataset(out)
        if ds.manifest.get("scene") != source or ds.manifest.get("camera") != camera.to_dict():
            raise ValueError(f"{out} already holds a dataset made from other inputs or settings; choose another folder")
        return ds
    file_fps, frames = _video_frames(video, transform)
    times = read_frame_times(frame_times) if frame_times else None
    rate = fps or file_fps
    if times is None and not rate > 0:
        raise ValueError(f"{video}: the file gives no frame rate; pass fps or a frame-times file")
    rgb_by_index, n_frames = {}, 0
    keep_set = None
    if times is not None:
        keep, _, stats = still_frames(times, joints, cfg)
        keep_set = set(keep.tolist())
    for i, frame in enumerate(frames):  # one pass; with frame times only the kept frames stay in memory
        n_frames += 1
        if (frame.shape[1], frame.shape[0]) != (camera.width, camera.height):
            raise ValueError(
                f"{video}: frame {i} is {frame.shape[1]}x{frame.shape[0]} after the transform, "
                f"the camera model is {camera.width}x{camera.height}"
            )
        if keep_set is None or i in keep_set:
            rgb_by_index[i] = frame
    if times is None:
        times = start_s + np.arange(n_frames) / rate
        keep, _, stats = still_frames(times, joints, cfg)
    elif n_frames != len(times):
        raise ValueError(f"{video}: {n_frames} frames, but {frame_times} times {len(times)}")
    aligned = stats["frames"] - stats["unaligned"]
    if aligned < cfg.min_aligned_share * stats["frames"]:
        raise ValueError(
            f"{video}: only {aligned} of its {stats['frames']} frames have a joint reading in {joint_log} (within "
            f"{cfg.max_gap_s:g} s), below the share of {cfg.min_aligned_share:g} asked: the log covers part of the video, or "
            "the clocks differ (--start-s, --fps, --frame-times); --min-aligned-share 0 takes what aligns"
        )
    if len(keep) == 0:
        raise ValueError(f"{video}: no still frame aligned with {joint_log} ({stats}); check the clocks (start_s, fps)")
    log.info("%s: %d of %d frames aligned with the joint log; %s", video.name, aligned, stats["frames"], stats)
    n = len(keep)
    angles = joints.at(times[keep])
    arrays = {
        "angles_deg": angles,
        "angles_cmd_deg": angles.copy(),  # a video has no commands: the reached angles stand in
        "rgb": np.stack([rgb_by_index[i] for i in keep]),
        "command_index": keep.astype(np.int64),  # the frame number in the video
        "collisions_cmd_deg": np.zeros((0, 4)),
        "split": assign_splits(n, cfg.test_fraction, cfg.val_fraction, cfg.seed + 1),
    }
    manifest = {
        "camera": camera.to_dict(),
        "scene": source,
        "collection": {
            "config": {"source": "video"},
            "n_commands": stats["still_periods"],
            "n_collisions": 0,
            "grid_size": None,
            "ingest_stats": stats,
        },
        "splits_seed": cfg.seed + 1,
    }
    return finish_dataset(out, manifest, robot, arrays, cfg.segmentation)


@dataclass(frozen=True)
class RecordedSession:
    video: Path
    frame_times: Path
    joint_log: Path
    frames: int
    commands: int


def record_session(
    backend,
    commands_deg,
    out_dir: str | Path,
    fps: float = 15.0,
    hold_s: float = 0.4,
    timeout_s: float = 1.0,
    tol_deg: float = 0.5,
    progress: bool = True,
) -> RecordedSession:
    """Babble through ``commands_deg`` (K, 4) while filming at ``fps``; write video.avi, frames.csv, joints.csv.

    Each command is held ``hold_s`` after every joint is within ``tol_deg`` of it, or given up
    ``timeout_s`` after its servos' ramp ends (a collision; the next command follows). The ramp is
    the move time the backend commanded (``last_move_s`` of
    :class:`~ffksm_lite.rig.arm.ServoArmBackend`; none on a backend without one): counted from the
    command, a 1 s timeout would drop every free move longer than 180 degrees per second allows. Every frame is written with its time
    and the joint reading taken with it (the backend's clock from the first frame). The video is
    lossless (FFV1); the files are written under temporary names and renamed when complete.
    One recording per folder: it holds the folder's lock (:mod:`ffksm_lite.runlock`), and a folder
    that holds a finished recording is refused (nothing is overwritten).
    """
    from ffksm_lite.runlock import run_lock

    if not (np.isfinite(fps) and fps > 0) or not (np.isfinite(hold_s) and hold_s >= 0) or not timeout_s > 0:
        raise ValueError(
            f"a recording needs fps > 0, hold_s >= 0 and timeout_s > 0, got fps={fps}, hold_s={hold_s}, timeout_s={timeout_s}"
        )
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: a file, not a folder for a recording; choose another --out")
    with run_lock(out, "record"):
        done = [name for name in ("video.avi", "frames.csv", "joints.csv") if (out / name).exists()]
        if done:
            raise ValueError(
                f"{out} already holds a recording ({', '.join(done)}); record into another folder, or move it away first: "
                "nothing is overwritten"
            )
        return _record_session(backend, commands_deg, out, fps, hold_s, timeout_s, tol_deg, progress)


def _record_session(backend, commands_deg, out: Path, fps, hold_s, timeout_s, tol_deg, progress) -> RecordedSession:
    import cv2

    out.mkdir(parents=True, exist_ok=True)
    commands = np.asarray(commands_deg, dtype=float).reshape(-1, 4)
    tmp_video = out / "video.part.avi"
    writer, times, angles = None, [], []
    t0 = backend.now_s()
    period = 1.0 / fps

    def shoot() -> np.ndarray:
        nonlocal writer
        cap = backend.capture()
        if writer is None:
            h, w = cap.rgb.shape[:2]
            writer = cv2.VideoWriter(str(tmp_video), cv2.VideoWriter_fourcc(*"FFV1"), fps, (w, h))
            if not writer.isOpened():
                raise CameraError(f"{tmp_video}: OpenCV cannot write FFV1 video here")
        writer.write(cv2.cvtColor(cap.rgb, cv2.COLOR_RGB2BGR))
        times.append(cap.time_s - t0)
        angles.append(cap.angles_deg)
        wait = t0 + len(times) * period - backend.now_s()
        if wait > 0:
            backend.wait_s(wait)
        return cap.angles_deg

    try:
        for cmd in tqdm(commands, desc="record", unit="command", disable=not progress):
            backend.command_joints_deg(cmd)
            start, reached_at = backend.now_s() + getattr(backend, "last_move_s", 0.0), None
            while True:
                q = shoot()
                now = backend.now_s()
                if reached_at is None and np.abs(q - cmd).max() <= tol_deg:
                    reached_at = now
                if (reached_at is not None and now - reached_at >= hold_s) or (reached_at is None and now - start >= timeout_s):
                    break
    finally:
        if writer is not None:
            writer.release()
    if not times:
        raise ValueError("no command given: nothing recorded")
    tmp_video.replace(out / "video.avi")
    atomic_write_text(out / "frames.csv", "frame,time_s\n" + "".join(f"{i},{t:.6f}\n" for i, t in enumerate(times)))
    atomic_write_text(out / "joints.csv", joint_log_text(times, np.array(angles)))
    return RecordedSession(out / "video.avi", out / "frames.csv", out / "joints.csv", len(times), len(commands))
