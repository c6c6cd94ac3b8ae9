"""The data verbs: ``collect`` (babble into a dataset, in the simulator or on a rig), ``record`` and
``ingest`` (film a rig while it babbles; a video and its joint log into a dataset), ``segment``
(re-segment a dataset) and ``export-urdf`` (a book arm's description for another simulator).

No chapter explains it; chapters 1, 2 and 9 run the same code, and the book's command-line page
lists every option.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from ffksm_lite.cli.robot import add_robot_options, robot_of
from ffksm_lite.cli.verbs import Section, Verb, report
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.segment import SegmentConfig
from ffksm_lite.rig.cli import add_rig_options, add_transform_options, frame_transform_of, rig_setup_of
from ffksm_lite.rig.video import IngestConfig
from ffksm_lite.robot.sim import SceneConfig

__all__ = ["VERBS"]

log = logging.getLogger("ffksm_lite")


def _collect_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_options(p)
    p.add_argument("--out", type=Path, required=True, help="dataset folder to create or resume")
    p.add_argument(
        "--backend",
        choices=("sim", "real"),
        default="sim",
        help="sim: pybullet (default); real: an LX bus-servo rig (or the emulator) through --port, --camera, --calibration",
    )
    add_rig_options(p, required=False)
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown)")


def _collect(args, configs) -> int:
    from ffksm_lite.collection.checks import check_collection
    from ffksm_lite.collection.collect import collect_in_sim

    cfg = configs["CollectConfig"]
    robot = robot_of(args)
    if args.backend == "real":
        from dataclasses import replace

        from ffksm_lite.rig.collect import collect_on_rig

        ds = collect_on_rig(rig_setup_of(args), robot, args.out, replace(cfg, workers=1), progress=not args.no_progress)
    else:
        log.info("collect %s into %s: %s", robot.name, args.out, json.dumps(cfg.identity()))
        ds = collect_in_sim(robot, args.out, cfg, configs["SceneConfig"], progress=not args.no_progress)
    checks = check_collection(ds, quiet=True)  # collect logged them
    m = ds.manifest
    out = {"dataset": str(ds.path), "samples": len(ds), "splits": m["splits"], "collisions": m["collection"]["n_collisions"]}
    return report(out | {"checks": checks.to_dict(), "warnings": checks.warnings()}, None)


def _record_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_options(p)
    add_rig_options(p, required=True)
    p.add_argument("--out", type=Path, required=True, help="folder for the three files")
    p.add_argument("--commands", type=int, default=100, help="babbling commands (default 100)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    p.add_argument("--hold-s", type=float, default=0.4, help="hold each reached pose this long (default 0.4 s)")
    p.add_argument(
        "--seed", type=int, default=CollectConfig().seed, help=f"seed of the babbling schedule (default {CollectConfig().seed})"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown)")


def _record(args, configs) -> int:
    from ffksm_lite.collection.babble import BabbleSchedule
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.rig.collect import babbling_limits_deg, camera_model_of, open_rig
    from ffksm_lite.rig.video import record_session

    robot = robot_of(args)
    setup = rig_setup_of(args)
    schedule = BabbleSchedule(babbling_limits_deg(robot, setup.calibration), seed=args.seed)
    commands = [schedule.command(k) for k in range(min(args.commands, len(schedule)))]
    with open_rig(setup) as backend:
        cam = camera_model_of(backend, setup)
        rec = record_session(backend, commands, args.out, args.fps, args.hold_s, progress=not args.no_progress)
    atomic_write_json(args.out / "camera.json", cam.to_dict())
    return report(
        {"video": str(rec.video), "frames": rec.frames, "commands": rec.commands, "camera_model": str(args.out / "camera.json")},
        None,
    )


def _ingest_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_options(p, joints_flag="--arm-joints")  # --joints is the joint log here
    p.add_argument("--video", type=Path, required=True, help="the video file")
    p.add_argument("--joints", type=Path, required=True, help="joint log CSV: time_s,a0_deg,a1_deg,a2_deg,a3_deg")
    p.add_argument(
        "--frame-times",
        type=Path,
        default=None,
        help="frames.csv (frame,time_s) on the joint log's clock (default: none, --fps and --start-s instead)",
    )
    p.add_argument("--fps", type=float, default=None, help="without --frame-times: frame rate (default: the file's)")
    p.add_argument(
        "--start-s",
        type=float,
        default=0.0,
        help="without --frame-times: time of the first frame on the log's clock (default: 0 s)",
    )
    p.add_argument("--camera-model", type=Path, required=True, help="camera model JSON of the transformed frames")
    add_transform_options(p)
    p.add_argument("--out", type=Path, required=True, help="dataset folder to write")


def _ingest(args, configs) -> int:
    from ffksm_lite.rig.collect import load_camera_model
    from ffksm_lite.rig.video import ingest_video

    ds = ingest_video(
        args.video,
        args.joints,
        load_camera_model(args.camera_model),
        robot_of(args),
        args.out,
        configs["IngestConfig"],
        args.frame_times,
        args.fps,
        args.start_s,
        frame_transform_of(args),
    )
    m = ds.manifest
    return report(
        {"dataset": str(ds.path), "samples": len(ds), "splits": m["splits"], "frames": m["collection"]["ingest_stats"]}, None
    )


def _segment_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, help="a finished dataset folder")


def _segment(args, configs) -> int:
    from ffksm_lite.collection.collect import segment_dataset
    from ffksm_lite.collection.segment import mask_iou

    cfg = configs["SegmentConfig"]
    ds = segment_dataset(args.dataset, cfg)
    out = {"dataset": str(ds.path), "segmentation": cfg.to_dict()}
    if ds.gt_body is not None:
        out["body_iou_mean"] = float(mask_iou(ds.body_mask, ds.gt_body).mean())
        out["ee_iou_mean"] = float(mask_iou(ds.ee_mask, ds.gt_ee).mean())
    return report(out, None)


def _export_urdf_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", choices=("arm1", "arm2", "arm3"), required=True, help="which arm")
    p.add_argument("--out", type=Path, required=True, help="the .urdf file to write")


def _export_urdf(args, configs) -> int:
    from ffksm_lite.robot.arms import make_arm

    print(make_arm(args.robot).write_urdf(args.out))
    return 0


VERBS = (
    Verb(
        "collect",
        "babble in the simulator (or on a rig: --backend real) and write a dataset",
        "Motor babbling with the paper's feedback rule in the pybullet world, or with --backend real on an LX "
        "bus-servo rig (--port, --camera, --calibration; the emulator with --port emulated://arm2); writes a dataset folder "
        "(manifest, robot.urdf, arrays.npz, segmentation.npz). Samples are appended as they come: re-running on an "
        "interrupted folder resumes it.",
        _collect,
        _collect_arguments,
        (
            Section(CollectConfig, skip=("segmentation",), names={"n_samples": "samples"}, defaults={"workers": 2}),
            Section(
                SceneConfig, only=("width", "height", "fov_deg", "camera_distance_m"), names={"camera_distance_m": "distance-m"}
            ),
        ),
        "what was collected so far is kept, run the same command again to resume",
        out="folder",
    ),
    Verb(
        "record",
        "film a rig while it babbles: video.avi, frames.csv, joints.csv (for ingest)",
        "Babbles through the first --commands of the babbling grid with the feedback rule while filming continuously; "
        "writes a lossless video, each frame's time and the joint readings. On an emulated port also camera.json (the "
        "emulator's camera model).",
        _record,
        _record_arguments,
        interrupted="the files of a recording are written only when it is complete; run it again",
        out="folder",
    ),
    Verb(
        "ingest",
        "a video of the babbling arm + its joint log -> a segmented dataset",
        "Aligns frames to joint readings (frames.csv times, or --start-s + i / fps), drops frames taken while moving or "
        "far from a reading, keeps one frame per still pose, segments with the median background and writes a dataset.",
        _ingest,
        _ingest_arguments,
        (Section(IngestConfig, skip=("segmentation",)),),
        out="folder",
    ),
    Verb(
        "segment",
        "(re-)segment a dataset with the paper's colour rule",
        "Median background, body where an RGB channel differs from it by more than --body-threshold, end effector where "
        "the RGB distance to --ee-color is below --ee-threshold. Replaces segmentation.npz.",
        _segment,
        _segment_arguments,
        (Section(SegmentConfig, names={"ee_color_rgb": "ee-color"}),),
    ),
    Verb(
        "export-urdf",
        "write one of the book's arms as a URDF file",
        "Writes the URDF the package generates for a book arm, for use in other simulators.",
        _export_urdf,
        _export_urdf_arguments,
        out="file",
    ),
)
