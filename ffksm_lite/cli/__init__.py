"""Command line: ``python -m ffksm_lite <verb> ...`` for everything a researcher runs at scale.

Verbs: ``collect`` (babble into a dataset, in the simulator or on a rig), ``record`` and ``ingest``
(film a rig while it babbles; a video + joint log into a dataset), ``segment`` (re-segment a dataset),
``train`` and ``evaluate`` (the self-model),
``ship``, ``ik``, ``plan``, ``damage`` (the experiments of chapters 5 to 8), ``servo`` (bring-up
tools for a real LX bus-servo rig or the emulator), ``book`` (build the HTML book from a run), ``export-urdf`` (write a book arm's URDF for
another simulator) and ``reproduce`` (execute the book's notebooks at a profile). ``--help`` on each lists every option. Errors about inputs
(a URDF that does not fit, a damaged dataset, a bad option) print one line and exit with 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from ffksm_lite import __version__

__all__ = ["main", "build_parser"]

log = logging.getLogger("ffksm_lite")


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {n}")
    return n


def _add_mismatch_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-mismatch",
        nargs="+",
        choices=("camera", "image", "robot"),
        default=[],
        metavar="WHAT",
        help="use a dataset whose camera, image size or robot differs from the model's training data, with a "
        "warning (refused by default: the figures would be wrong)",
    )


def _add_profile_arg(p: argparse.ArgumentParser) -> None:
    from ffksm_lite.book.profiles import PROFILES

    p.add_argument(
        "--profile",
        choices=tuple(PROFILES),
        default="paper",
        help="the scale (ffksm_lite.book.profiles) that sets every size option not given (default paper: the paper's sizes)",
    )


def _scale(args, name: str, field: str):
    """An option's value, or the profile's ``field`` when the option was not given."""
    from ffksm_lite.book.profiles import get_profile

    value = getattr(args, name)
    return value if value is not None else getattr(get_profile(args.profile), field)


def _add_robot_args(p: argparse.ArgumentParser, joints_flag: str = "--joints") -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--robot", choices=("arm1", "arm2", "arm3"), default=None, help="one of the book's arms (default: arm2)")
    g.add_argument(
        "--urdf",
        type=Path,
        default=None,
        help="your own arm's description instead: a URDF or xacro file, as published in a ROS description package",
    )
    d = p.add_argument_group("your own arm (--urdf): see ffksm_lite.robot.description")
    d.add_argument(
        "--ee-link", default=None, help="its end-effector link (default: the deepest link the last arm joint carries rigidly)"
    )
    d.add_argument(
        joints_flag,
        dest="arm_joints",
        nargs=4,
        default=None,
        metavar=("A0", "A1", "A2", "A3"),
        help="the arm's four joints, yaw and pitch first (default: the first four movable joints from the root)",
    )
    d.add_argument(
        "--hold",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="hold another movable joint (gripper, finger) at VALUE: degrees if it turns, metres if it slides "
        "(default: zero clipped to its limits); repeatable",
    )
    d.add_argument(
        "--limits-deg",
        type=float,
        nargs=2,
        default=(-90.0, 90.0),
        metavar=("LO", "HI"),
        help="babbling range of every arm joint, intersected with its own limits; continuous joints take it as theirs "
        "(default: the paper's -90 90)",
    )
    d.add_argument(
        "--paint",
        choices=("paper", "keep"),
        default="paper",
        help="paper (default): recolour as the paper paints its arm (static parts grey, what the pitch joint carries "
        "black, the end effector blue, textures off); keep: the description's own colours",
    )
    d.add_argument(
        "--package-path",
        action="append",
        default=[],
        type=Path,
        metavar="DIR",
        help="a folder that is or holds ROS packages, for package:// and $(find); repeatable (ROS_PACKAGE_PATH is read too)",
    )
    d.add_argument(
        "--xacro-arg", action="append", default=[], metavar="NAME=VALUE", help="an argument of a xacro --urdf; repeatable"
    )


def _robot_of(args):
    """The robot that ``--robot`` / ``--urdf`` and the description options name."""
    from ffksm_lite.robot.arms import load_robot
    from ffksm_lite.robot.description import DescriptionOptions, parse_assignments

    if not args.urdf:
        given = [
            flag
            for flag, value, default in (
                ("--joints", args.arm_joints, None),
                ("--hold", args.hold, []),
                ("--limits-deg", tuple(args.limits_deg), (-90.0, 90.0)),
                ("--paint", args.paint, "paper"),
                ("--package-path", args.package_path, []),
                ("--xacro-arg", args.xacro_arg, []),
            )
            if value != default
        ]
        if given:
            raise ValueError(f"{', '.join(given)} describe a --urdf of your own; the book's arms take none")
        return load_robot(args.robot or "arm2", ee_link=args.ee_link)
    options = DescriptionOptions(
        joints=tuple(args.arm_joints) if args.arm_joints else None,
        hold=parse_assignments(args.hold, "--hold", as_float=True),
        limits_deg=tuple(args.limits_deg),
        paint=args.paint,
        package_paths=tuple(str(p) for p in args.package_path),
        xacro_args=parse_assignments(args.xacro_arg, "--xacro-arg"),
        ee_link=args.ee_link,
    )
    return load_robot(urdf=args.urdf, options=options)


def _add_transform_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--crop", type=int, nargs=4, default=None, metavar=("X", "Y", "W", "H"), help="crop of the raw frames")
    p.add_argument("--rotate-deg", type=int, default=0, help="rotation after the crop (multiple of 90)")
    p.add_argument("--size", type=int, nargs=2, default=None, metavar=("W", "H"), help="resize after the rotation")


def _frame_transform(args):
    from ffksm_lite.rig.cameras import FrameTransform

    return FrameTransform(tuple(args.crop) if args.crop else None, args.rotate_deg, tuple(args.size) if args.size else None)


def _add_rig_args(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument(
        "--port",
        required=required,
        default=None,
        help="the rig's serial device or pyserial URL (emulated://arm2?... for the emulator)",
    )
    p.add_argument("--camera", default="emulated", help="camera: a device index, a device path, or 'emulated' (default)")
    p.add_argument(
        "--calibration", type=Path, required=required, default=None, help="the rig's calibration file (servo calibrate)"
    )
    p.add_argument(
        "--camera-model",
        type=Path,
        default=None,
        help="camera model JSON (intrinsics, T_world_cam) of the transformed frames; an emulated port has its own",
    )
    _add_transform_args(p)


def _rig_setup(args):
    from ffksm_lite.rig.calibration import load_calibration
    from ffksm_lite.rig.collect import RigSetup, load_camera_model

    if args.port is None or args.calibration is None:
        raise ValueError("a real rig needs --port and --calibration")
    return RigSetup(
        args.port,
        load_calibration(args.calibration),
        args.camera,
        load_camera_model(args.camera_model) if args.camera_model else None,
        _frame_transform(args),
    )


def build_parser() -> argparse.ArgumentParser:
    from ffksm_lite.collection.collect import CollectConfig
    from ffksm_lite.collection.segment import SegmentConfig
    from ffksm_lite.config import add_options
    from ffksm_lite.rig.cli import add_servo_parser
    from ffksm_lite.rig.video import IngestConfig
    from ffksm_lite.robot.sim import SceneConfig
    from ffksm_lite.selfmodel.model import ModelConfig

    cc = CollectConfig()
    parser = argparse.ArgumentParser(prog="python -m ffksm_lite", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"ffksm_lite {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")

    p = sub.add_parser(
        "collect",
        help="babble in the simulator (or on a rig: --backend real) and write a dataset",
        description="Motor babbling with the paper's feedback rule in the pybullet world, or with --backend real on an LX "
        "bus-servo rig (--port, --camera, --calibration; the emulator with --port emulated://arm2); writes a dataset folder "
        "(manifest, robot.urdf, arrays.npz, segmentation.npz). Samples are appended as they come: re-running on an "
        "interrupted folder resumes it.",
    )
    _add_robot_args(p)
    p.add_argument("--out", type=Path, required=True, help="dataset folder to create or resume")
    add_options(p, CollectConfig, skip=("segmentation",), names={"n_samples": "samples"}, defaults={"workers": 2})
    add_options(
        p, SceneConfig, only=("width", "height", "fov_deg", "camera_distance_m"), names={"camera_distance_m": "distance-m"}
    )
    p.add_argument(
        "--backend",
        choices=("sim", "real"),
        default="sim",
        help="sim: pybullet (default); real: an LX bus-servo rig (or the emulator) through --port, --camera, --calibration",
    )
    _add_rig_args(p, required=False)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser(
        "record",
        help="film a rig while it babbles: video.avi, frames.csv, joints.csv (for ingest)",
        description="Babbles through the first --commands of the babbling grid with the feedback rule while "
        "filming continuously; writes a lossless video, each frame's time and the joint readings. On an "
        "emulated port also camera.json (the emulator's camera model).",
    )
    _add_robot_args(p)
    _add_rig_args(p, required=True)
    p.add_argument("--out", type=Path, required=True, help="folder for the three files")
    p.add_argument("--commands", type=int, default=100, help="babbling commands (default 100)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    p.add_argument("--hold-s", type=float, default=0.4, help="hold each reached pose this long (default 0.4 s)")
    p.add_argument("--seed", type=int, default=cc.seed, help=f"seed of the babbling schedule (default {cc.seed})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser(
        "ingest",
        help="a video of the babbling arm + its joint log -> a segmented dataset",
        description="Aligns frames to joint readings (frames.csv times, or --start-s + i / fps), drops frames "
        "taken while moving or far from a reading, keeps one frame per still pose, segments with the median "
        "background and writes a dataset.",
    )
    _add_robot_args(p, joints_flag="--arm-joints")  # --joints is the joint log here
    p.add_argument("--video", type=Path, required=True, help="the video file")
    p.add_argument("--joints", type=Path, required=True, help="joint log CSV: time_s,a0_deg,a1_deg,a2_deg,a3_deg")
    p.add_argument("--frame-times", type=Path, default=None, help="frames.csv (frame,time_s) on the joint log's clock")
    p.add_argument("--fps", type=float, default=None, help="without --frame-times: frame rate (default: the file's)")
    p.add_argument("--start-s", type=float, default=0.0, help="without --frame-times: time of the first frame on the log's clock")
    p.add_argument("--camera-model", type=Path, required=True, help="camera model JSON of the transformed frames")
    _add_transform_args(p)
    add_options(p, IngestConfig, skip=("segmentation",))
    p.add_argument("--out", type=Path, required=True, help="dataset folder to write")

    p = sub.add_parser(
        "segment",
        help="(re-)segment a dataset with the paper's colour rule",
        description="Median background, body where an RGB channel differs from it by more than --body-threshold, "
        "end effector where the RGB distance to --ee-color is below --ee-threshold. Replaces segmentation.npz.",
    )
    p.add_argument("dataset", type=Path, help="a finished dataset folder")
    add_options(p, SegmentConfig, names={"ee_color_rgb": "ee-color"})

    from ffksm_lite.selfmodel.train import TrainConfig

    p = sub.add_parser(
        "train",
        help="train a self-model (FFKSM) on a dataset's silhouettes (also under torchrun)",
        description="Trains on the dataset's train split; RUN folder gets checkpoint.pt, config.json, metrics.json. "
        "Running the same command again resumes an interrupted run. Under torchrun "
        "(torchrun --nproc_per_node=N -m ffksm_lite train ...) the processes share each batch "
        "through DistributedDataParallel (NCCL on GPUs, gloo on CPUs).",
    )
    p.add_argument("--dataset", type=Path, required=True, help="a finished, segmented dataset folder")
    p.add_argument("--out", type=Path, required=True, help="the run folder")
    p.add_argument("--init-from", type=Path, default=None, help="start from this checkpoint (fine-tuning)")
    add_options(p, TrainConfig)
    add_options(p, ModelConfig)
    _add_mismatch_arg(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser(
        "evaluate",
        help="test MSE of a self-model and of the RS / NN baselines",
        description="Renders the test split at 64 samples per ray; writes per-image means and SDs as JSON.",
    )
    p.add_argument("--checkpoint", type=Path, required=True, help="checkpoint.pt or its run folder")
    p.add_argument("--dataset", type=Path, required=True, help="dataset whose test split is scored")
    p.add_argument(
        "--train-dataset", type=Path, default=None, help="dataset whose train split the baselines draw from (default --dataset)"
    )
    p.add_argument("--target", choices=("body", "ee"), default="body", help="score against body or end-effector masks")
    p.add_argument("--images", type=_positive_int, default=None, help="score only the first N test images")
    p.add_argument(
        "--split",
        choices=("test", "val", "all"),
        default="test",
        help="which frames of --dataset are scored (default test; a fresh, off-grid test set: all)",
    )
    p.add_argument(
        "--allow-overlap",
        action="store_true",
        help="score a test set even if some of its poses lie within 0.5 deg of a training pose (reported either way)",
    )
    _add_mismatch_arg(p)
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")

    from ffksm_lite.selfmodel.shipped import RECIPES

    p = sub.add_parser(
        "ship",
        help="make one of the trained self-models shipped in data/checkpoints",
        description="Runs a recipe end to end: collects its dataset and a fresh test set in the simulator "
        "(under --cache), trains (resumable, under --runs), scores it in 2D and 3D and writes "
        "model.pt, config.json and metrics.json into data/checkpoints/NAME.",
    )
    p.add_argument("name", choices=tuple(RECIPES), help="which checkpoint")
    p.add_argument("--cache", type=Path, default=Path("data/cache"), help="dataset folder (default data/cache)")
    p.add_argument("--runs", type=Path, default=Path("runs/ship"), help="training runs folder (default runs/ship)")
    p.add_argument("--out", type=Path, default=None, help="where NAME/ is written (default data/checkpoints)")
    p.add_argument(
        "--rescore",
        action="store_true",
        help="only score the shipped NAME again (off-grid test set and the paper's split), keeping what its training recorded",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser(
        "ik",
        help="follow the paper's spiral by gradient IK through an end-effector self-model",
        description="Solves IK for every spiral point through a shipped end-effector model, or one of your own arm "
        "(--checkpoint, --dataset), with warm starts, "
        "executes the joint trajectory on the simulated arm and reports the true end-effector error in mm.",
    )
    p.add_argument(
        "--model",
        default="arm2_ee",
        choices=tuple(n for n, r in RECIPES.items() if r.target == "ee"),
        help="shipped end-effector model (default arm2_ee)",
    )
    p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="instead of --model: an end-effector model you trained (checkpoint.pt or its run folder), with --dataset",
    )
    p.add_argument(
        "--dataset",
        type=Path,
        default=None,
        help="with --checkpoint: the dataset it was trained on (its robot, and its validation poses choose the threshold)",
    )
    _add_profile_arg(p)
    p.add_argument(
        "--points", type=_positive_int, default=None, help="points along the spiral (default: the profile's spiral_points)"
    )
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser(
        "plan",
        help="RRT planning around obstacles with the shipped Arm 2 self-models, verified in pybullet",
        description="Random start/goal problems in a scene of boxes: the whole-body model tests collision, "
        "the end-effector model gives goal configurations; every plan is replayed on the true robot.",
    )
    p.add_argument("--scene", type=Path, default=None, help="scene JSON (default the book's, data/scenes/rrt_scene.json)")
    _add_profile_arg(p)
    p.add_argument("--problems", type=_positive_int, default=None, help="random problems (default: the profile's plan_problems)")
    p.add_argument(
        "--check-configs",
        type=_positive_int,
        default=None,
        help="random configurations whose collision test is scored (default: the profile's plan_check_configs)",
    )
    p.add_argument("--margin-m", type=float, default=0.02, help="safety margin around obstacles (default 0.02 m)")
    p.add_argument("--seed", type=int, default=0, help="seed of the problems and the planner (default 0)")
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser(
        "damage",
        help="bend Arm 2's second link: detect it, fine-tune the self-models, plan again",
        description="Detection (divergence of predicted vs observed silhouettes, threshold from undamaged frames, "
        "ROC AUC), recovery by fine-tuning the shipped models on N post-damage samples, and the spiral on the damaged arm "
        "before and after.",
    )
    p.add_argument(
        "--work", type=Path, default=Path("runs/damage"), help="folder for datasets and fine-tuning runs (default runs/damage)"
    )
    _add_profile_arg(p)
    p.add_argument(
        "--sizes",
        type=_positive_int,
        nargs="+",
        default=None,
        help="post-damage sample counts (default: the profile's damage_sizes)",
    )
    p.add_argument(
        "--steps", type=_positive_int, default=None, help="fine-tuning steps per size (default: the profile's damage_steps)"
    )
    p.add_argument(
        "--damaged-samples",
        type=_positive_int,
        default=None,
        help="babbling samples of the damaged arm (default: the profile's damage_samples)",
    )
    p.add_argument(
        "--stream-frames",
        type=_positive_int,
        default=None,
        help="frames before and after the damage (default: the profile's damage_stream)",
    )
    p.add_argument(
        "--spiral-points", type=_positive_int, default=None, help="spiral points (default: the profile's spiral_points)"
    )
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser(
        "export-urdf",
        help="write one of the book's arms as a URDF file",
        description="Writes the URDF the package generates for a book arm, for use in other simulators.",
    )
    p.add_argument("--robot", choices=("arm1", "arm2", "arm3"), required=True, help="which arm")
    p.add_argument("--out", type=Path, required=True, help="the .urdf file to write")

    p = sub.add_parser(
        "reproduce",
        help="execute the book's notebooks at a profile",
        description="Runs every notebook in notebooks/ in order with papermill into a run folder "
        "(executed .ipynb with figures, datasets, metrics, summary.json); a chapter whose code cells, profile, "
        "imported package modules, shipped data and the chapters it reads are unchanged since its last successful "
        "run there is skipped (content hashes in state.json; new prose is copied in without re-running); stops at "
        "the first failing notebook and shows its failing cell.",
    )
    p.add_argument("--profile", choices=("ci", "book", "paper"), default="book", help="scale of every notebook (default book)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<profile>)")
    p.add_argument("--only", nargs="*", default=None, help="run only notebooks whose name starts with one of these (e.g. 01 02)")
    p.add_argument(
        "--force", action="store_true", help="re-run notebooks whose inputs and code are unchanged (skipped otherwise)"
    )
    p.add_argument(
        "--jobs",
        type=_positive_int,
        default=None,
        help="lanes: chapters run at once, each with cores / JOBS threads, a chapter once the chapters it reads are done "
        "(default 2 on two cores or more, else 1; 1 runs them one after another)",
    )
    p.add_argument("--no-html", action="store_true", help="do not build the HTML book (book/_build/html) after a successful run")

    p = sub.add_parser(
        "book",
        help="build the HTML book from a run folder's executed notebooks (offline)",
        description="Writes book/_build/html: the introduction, one page per chapter (book/toc.yml order) "
        "with its figures, and the results table of the run. Nothing is downloaded.",
    )
    p.add_argument(
        "--run", type=Path, default=None, help="run folder (default: the one under runs/ with the newest summary.json)"
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default book/_build/html)")

    add_servo_parser(sub)
    return parser


def _cmd_collect(args) -> int:
    from ffksm_lite.collection.checks import check_collection
    from ffksm_lite.collection.collect import CollectConfig, collect_in_sim
    from ffksm_lite.config import from_options
    from ffksm_lite.robot.sim import SceneConfig

    cfg = from_options(CollectConfig, args, **({"workers": 1} if args.backend == "real" else {}))  # checked before any work
    robot = _robot_of(args)
    if args.backend == "real":
        from ffksm_lite.rig.collect import collect_on_rig

        ds = collect_on_rig(_rig_setup(args), robot, args.out, cfg, progress=not args.no_progress)
    else:
        log.info("collect %s into %s: %s", robot.name, args.out, json.dumps(cfg.identity()))
        ds = collect_in_sim(robot, args.out, cfg, from_options(SceneConfig, args), progress=not args.no_progress)
    m = ds.manifest
    checks = check_collection(ds, quiet=True)  # collect logged them
    out = {"dataset": str(ds.path), "samples": len(ds), "splits": m["splits"], "collisions": m["collection"]["n_collisions"]}
    print(json.dumps(out | {"checks": checks.to_dict(), "warnings": checks.warnings()}))
    return 0


def _cmd_record(args) -> int:
    from ffksm_lite.collection.babble import BabbleSchedule
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.rig.collect import babbling_limits_deg, camera_model_of, open_rig
    from ffksm_lite.rig.video import record_session

    robot = _robot_of(args)
    setup = _rig_setup(args)
    schedule = BabbleSchedule(babbling_limits_deg(robot, setup.calibration), seed=args.seed)
    commands = [schedule.command(k) for k in range(min(args.commands, len(schedule)))]
    with open_rig(setup) as backend:
        cam = camera_model_of(backend, setup)
        rec = record_session(backend, commands, args.out, args.fps, args.hold_s, progress=not args.no_progress)
    atomic_write_json(args.out / "camera.json", cam.to_dict())
    print(
        json.dumps(
            {
                "video": str(rec.video),
                "frames": rec.frames,
                "commands": rec.commands,
                "camera_model": str(args.out / "camera.json"),
            }
        )
    )
    return 0


def _cmd_ingest(args) -> int:
    from ffksm_lite.config import from_options
    from ffksm_lite.rig.collect import load_camera_model
    from ffksm_lite.rig.video import IngestConfig, ingest_video

    cfg = from_options(IngestConfig, args)
    robot = _robot_of(args)
    transform = _frame_transform(args)
    ds = ingest_video(
        args.video,
        args.joints,
        load_camera_model(args.camera_model),
        robot,
        args.out,
        cfg,
        args.frame_times,
        args.fps,
        args.start_s,
        transform,
    )
    print(
        json.dumps(
            {
                "dataset": str(ds.path),
                "samples": len(ds),
                "splits": ds.manifest["splits"],
                "frames": ds.manifest["collection"]["ingest_stats"],
            }
        )
    )
    return 0


def _cmd_segment(args) -> int:
    from ffksm_lite.collection.collect import segment_dataset
    from ffksm_lite.collection.segment import SegmentConfig, mask_iou
    from ffksm_lite.config import from_options

    cfg = from_options(SegmentConfig, args)
    ds = segment_dataset(args.dataset, cfg)
    out = {"dataset": str(ds.path), "segmentation": cfg.to_dict()}
    if ds.gt_body is not None:
        out["body_iou_mean"] = float(mask_iou(ds.body_mask, ds.gt_body).mean())
        out["ee_iou_mean"] = float(mask_iou(ds.ee_mask, ds.gt_ee).mean())
    print(json.dumps(out))
    return 0


def _cmd_train(args) -> int:
    from ffksm_lite.collection.dataset import load_dataset
    from ffksm_lite.config import from_options
    from ffksm_lite.selfmodel.model import ModelConfig
    from ffksm_lite.selfmodel.train import TrainConfig, train

    cfg, model_cfg = from_options(TrainConfig, args), from_options(ModelConfig, args)  # checked before any work
    log.info("train %s -> %s: %s", args.dataset, args.out, json.dumps(cfg.to_dict()))
    train(
        load_dataset(args.dataset),
        args.out,
        cfg,
        model_cfg,
        init_from=args.init_from,
        progress=not args.no_progress,
        allow_mismatch=tuple(args.allow_mismatch),
    )
    import torch.distributed as dist

    if dist.is_initialized():  # under torchrun: wait for every rank, then leave the group
        dist.barrier()
        is_main = dist.get_rank() == 0
        dist.destroy_process_group()
        if not is_main:
            return 0
    print(json.dumps(json.loads((args.out / "metrics.json").read_text())["history"][-1:]))
    return 0


def _cmd_evaluate(args) -> int:
    from ffksm_lite.collection.dataset import load_dataset
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.selfmodel.evaluate import evaluate_model
    from ffksm_lite.selfmodel.train import load_checkpoint

    test = load_dataset(args.dataset)
    train_ds = load_dataset(args.train_dataset) if args.train_dataset else test
    ev = evaluate_model(
        load_checkpoint(args.checkpoint),
        train_ds,
        test,
        args.target,
        args.images,
        split=None if args.split == "all" else args.split,
        allow_overlap=args.allow_overlap,
        allow_mismatch=tuple(args.allow_mismatch),
    )
    summary = {"checkpoint": str(args.checkpoint), "dataset": str(args.dataset), "target": args.target, **ev.summary()}
    if args.out:
        atomic_write_json(args.out, summary)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_ship(args) -> int:
    from dataclasses import asdict

    from ffksm_lite.tasks.experiments import score_shipped, ship

    if args.rescore:
        m = score_shipped(args.name, args.out, args.cache, progress=not args.no_progress)
    else:
        m = ship(args.name, args.out, args.cache, args.runs, progress=not args.no_progress)
    ex = m.mse.exact
    summary = {
        "name": m.name,
        "OM": asdict(m.mse.OM),
        "NN": asdict(m.mse.NN),
        "OM_over_NN": m.mse.OM_over_NN,
        "exact": {"OM": asdict(ex.OM), "NN": asdict(ex.NN), "OM_over_NN": ex.OM_over_NN} if ex else None,
        "overlap": asdict(m.overlap),
        "3d": asdict(m.body_3d),
        "ee_error_mm": asdict(m.ee_error_mm) if m.ee_error_mm else None,
    }
    print(json.dumps(summary))
    return 0


def _cmd_ik(args) -> int:
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.provenance import machine_info
    from ffksm_lite.tasks.experiments import spiral_experiment

    points = _scale(args, "points", "spiral_points")
    if (args.checkpoint is None) != (args.dataset is None):
        raise ValueError("--checkpoint and --dataset go together (an end-effector model of your own arm and its dataset)")
    if args.checkpoint is not None:
        from ffksm_lite.collection.dataset import load_dataset
        from ffksm_lite.tasks.experiments import spiral_experiment_own

        res = spiral_experiment_own(args.checkpoint, load_dataset(args.dataset), points, progress=not args.no_progress)
    else:
        res = spiral_experiment(args.model, points, progress=not args.no_progress)
    summary = {**res.to_dict(), "machine": machine_info()}
    if args.out:
        atomic_write_json(args.out, summary)
    print(json.dumps(summary))
    return 0


def _cmd_plan(args) -> int:
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.provenance import machine_info
    from ffksm_lite.selfmodel.shipped import data_dir
    from ffksm_lite.tasks.experiments import planning_experiment

    scene = args.scene or data_dir() / "scenes" / "rrt_scene.json"
    res = planning_experiment(
        scene,
        _scale(args, "problems", "plan_problems"),
        _scale(args, "check_configs", "plan_check_configs"),
        margin_m=args.margin_m,
        seed=args.seed,
        progress=not args.no_progress,
    )
    out = {**res.to_dict(), "machine": machine_info()}
    if args.out:
        atomic_write_json(args.out, out)
    print(json.dumps({k: v for k, v in res.to_dict().items() if k != "rows"}))
    return 0


def _cmd_damage(args) -> int:
    from ffksm_lite.files import atomic_write_json
    from ffksm_lite.provenance import machine_info
    from ffksm_lite.tasks.experiments import damage_experiment

    res = damage_experiment(
        args.work,
        tuple(_scale(args, "sizes", "damage_sizes")),
        _scale(args, "steps", "damage_steps"),
        _scale(args, "damaged_samples", "damage_samples"),
        _scale(args, "stream_frames", "damage_stream"),
        _scale(args, "spiral_points", "spiral_points"),
        progress=not args.no_progress,
    )
    out = {**res.to_dict(), "machine": machine_info()}
    if args.out:
        atomic_write_json(args.out, out)
    print(
        json.dumps(
            {
                "detection": res.detection.to_dict(),
                "recovery": {str(n): r.test_mse for n, r in res.recovery.items()},
                "undamaged_mse": res.undamaged_mse,
            }
        )
    )
    return 0


def _cmd_export_urdf(args) -> int:
    from ffksm_lite.robot.arms import make_arm

    path = make_arm(args.robot).write_urdf(args.out)
    print(path)
    return 0


def _cmd_book(args) -> int:
    from ffksm_lite.book.htmlbook import build_html_book, latest_run

    run = args.run or latest_run()
    build = build_html_book(run, args.out)
    print(
        f"{build.out_dir}: {len(build.pages)} pages, {len(build.figures)} figures from {run}"
        + (f"; not executed in that run: {', '.join(build.missing)}" if build.missing else "")
    )
    print(f"open {build.out_dir / 'index.html'}")
    return 0


def _cmd_servo(args) -> int:
    from ffksm_lite.rig.cli import run_servo

    return run_servo(args)


def _cmd_reproduce(args) -> int:
    from ffksm_lite.book.reproduce import default_jobs, run_book

    out = args.out or Path("runs") / args.profile
    jobs = default_jobs() if args.jobs is None else args.jobs
    summary = run_book(args.profile, out, only=args.only, force=args.force, jobs=jobs)
    for n in summary["notebooks"]:
        missed = f"; targets missed: {', '.join(n['targets_missed'])}" if n.get("targets_missed") else ""
        print(
            f"{n['notebook']}: {'ran' if n.get('ran_now') else 'unchanged, skipped'}, {n['seconds']:.0f} s, "
            f"{n.get('floors_asserted', 0)} floors held, {n.get('targets_met', 0)} of {n.get('targets_checked', 0)} targets met{missed}"
        )
    if summary["failure"]:
        failed = summary["failure"]["notebook"]
        kept = [n["notebook"] for n in summary["notebooks"]]
        print(
            f"FAILED {failed}:\n{summary['failure']['error']}\n"
            f"{'the chapters before it are kept (' + ', '.join(kept) + '); ' if kept else ''}"
            f"fix it and run the same command again: it resumes at {failed}",
            file=sys.stderr,
        )
    print(f"{summary['wall_seconds'] / 60:.1f} min in {jobs} lane{'s' if jobs > 1 else ''}; summary: {out / 'summary.json'}")
    if summary["ok"] and not args.no_html:
        from ffksm_lite.book.htmlbook import build_html_book

        build = build_html_book(out)
        print(
            f"HTML book: {build.out_dir / 'index.html'}"
            + (f" (not executed: {', '.join(build.missing)})" if build.missing else "")
        )
    return 0 if summary["ok"] else 1


def main(argv: list[str] | None = None) -> int:
    from ffksm_lite.book.htmlbook import BookBuildError
    from ffksm_lite.collection.collect import CollectionError
    from ffksm_lite.collection.dataset import DatasetNotFinishedError
    from ffksm_lite.collection.records import CorruptFileError
    from ffksm_lite.rig.bus import ServoBusError
    from ffksm_lite.rig.cameras import CameraError
    from ffksm_lite.robot.urdf import RobotDescriptionError
    from ffksm_lite.runlock import RunFolderBusyError
    from ffksm_lite.selfmodel.train import TrainingDiverged

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    handlers = {
        "collect": _cmd_collect,
        "record": _cmd_record,
        "ingest": _cmd_ingest,
        "segment": _cmd_segment,
        "train": _cmd_train,
        "evaluate": _cmd_evaluate,
        "export-urdf": _cmd_export_urdf,
        "reproduce": _cmd_reproduce,
        "ship": _cmd_ship,
        "ik": _cmd_ik,
        "plan": _cmd_plan,
        "damage": _cmd_damage,
        "servo": _cmd_servo,
        "book": _cmd_book,
    }
    try:
        return handlers[args.verb](args)
    except (ServoBusError, CameraError, CollectionError) as exc:
        hint = "; what was collected so far is kept, run the same command again to resume" if args.verb == "collect" else ""
        print(f"error: {exc}{hint}", file=sys.stderr)
        return 2
    except (
        RobotDescriptionError,
        CorruptFileError,
        DatasetNotFinishedError,
        BookBuildError,
        RunFolderBusyError,
        TrainingDiverged,
        ValueError,
        FileNotFoundError,
    ) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        if getattr(exc, "signal_name", None):  # train.TrainingInterrupted: its checkpoint is saved, it says where
            print(f"interrupted: {exc}", file=sys.stderr)
            return 143 if exc.signal_name == "SIGTERM" else 130
        print(f"interrupted; {_INTERRUPTED.get(args.verb, 'nothing half-written is left behind')}", file=sys.stderr)
        return 130


_INTERRUPTED = {
    "collect": "what was collected so far is kept, run the same command again to resume",
    "record": "the files of a recording are written only when it is complete; run it again",
    "train": "the last checkpoint is kept, run the same command again to resume from it",
    "ship": "the training run keeps its last checkpoint, run the same command again to resume",
    "reproduce": "chapters that finished are kept, run the same command again to resume at the next one",
    "damage": "finished datasets and the fine-tuning runs' checkpoints are kept, run the same command again to resume",
}
