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

from . import __version__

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
    p.add_argument("--allow-mismatch", nargs="+", choices=("camera", "image", "robot"), default=[], metavar="WHAT",
                   help="use a dataset whose camera, image size or robot differs from the model's training data, with a "
                   "warning (refused by default: the figures would be wrong)")


def _add_robot_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--robot", choices=("arm1", "arm2", "arm3"), default=None, help="one of the book's arms (default: arm2)")
    g.add_argument("--urdf", type=Path, default=None, help="a URDF of your own 4-revolute-joint yaw-pitch arm instead")
    p.add_argument("--ee-link", default=None, help="the end-effector link of --urdf (default: its deepest link)")


def _add_transform_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--crop", type=int, nargs=4, default=None, metavar=("X", "Y", "W", "H"), help="crop of the raw frames")
    p.add_argument("--rotate-deg", type=int, default=0, help="rotation after the crop (multiple of 90)")
    p.add_argument("--size", type=int, nargs=2, default=None, metavar=("W", "H"), help="resize after the rotation")


def _frame_transform(args):
    from .rig.cameras import FrameTransform

    return FrameTransform(tuple(args.crop) if args.crop else None, args.rotate_deg, tuple(args.size) if args.size else None)


def _add_rig_args(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument("--port", required=required, default=None, help="the rig's serial device or pyserial URL (emulated://arm2?... for the emulator)")
    p.add_argument("--camera", default="emulated", help="camera: a device index, a device path, or 'emulated' (default)")
    p.add_argument("--calibration", type=Path, required=required, default=None, help="the rig's calibration file (servo calibrate)")
    p.add_argument("--camera-model", type=Path, default=None,
                   help="camera model JSON (intrinsics, T_world_cam) of the transformed frames; an emulated port has its own")
    _add_transform_args(p)


def _rig_setup(args):
    from .rig.calibration import load_calibration
    from .rig.collect import RigSetup, load_camera_model

    if args.port is None or args.calibration is None:
        raise ValueError("a real rig needs --port and --calibration")
    return RigSetup(args.port, load_calibration(args.calibration), args.camera,
                    load_camera_model(args.camera_model) if args.camera_model else None, _frame_transform(args))


def build_parser() -> argparse.ArgumentParser:
    from .collect import CollectConfig
    from .rig.cli import add_servo_parser
    from .segment import SegmentConfig
    from .sim import SceneConfig

    cc, sc, sg = CollectConfig(), SceneConfig(), SegmentConfig()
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
    p.add_argument("--samples", type=int, default=cc.n_samples, help=f"frames to capture (default {cc.n_samples}: 10,000 train/val + 2,000 test)")
    p.add_argument("--width", type=int, default=sc.width, help=f"image width in pixels (default {sc.width})")
    p.add_argument("--height", type=int, default=sc.height, help=f"image height in pixels (default {sc.height})")
    p.add_argument("--fov-deg", type=float, default=sc.fov_deg, help=f"vertical field of view (default {sc.fov_deg:g})")
    p.add_argument("--distance-m", type=float, default=sc.camera_distance_m, help=f"camera distance from J (default {sc.camera_distance_m:g} m)")
    p.add_argument("--step-deg", type=float, default=cc.step_deg, help=f"babbling grid step (default {cc.step_deg:g} deg)")
    p.add_argument("--tol-deg", type=float, default=cc.tol_deg, help=f"capture when every joint is this close to its command (default {cc.tol_deg:g} deg)")
    p.add_argument("--timeout-s", type=float, default=cc.timeout_s, help=f"a command not reached in this time is a collision (default {cc.timeout_s:g} s)")
    p.add_argument("--test-fraction", type=float, default=cc.test_fraction, help="share of samples held out for test (default 1/6)")
    p.add_argument("--val-fraction", type=float, default=cc.val_fraction, help=f"share of the rest for validation (default {cc.val_fraction:g})")
    p.add_argument("--seed", type=int, default=cc.seed, help=f"seed of the schedule and the splits (default {cc.seed})")
    p.add_argument("--schedule", choices=("grid", "offgrid"), default=cc.schedule,
                   help="grid: the paper's 9 degree babbling (default); offgrid: commands drawn uniformly at least 2 deg "
                   "(on some joint) from every grid point, a test set no grid-babbled training set can share a pose with")
    p.add_argument("--workers", type=int, default=2,
                   help="simulator processes babbling in parallel (default 2); part of the dataset's identity, so keep it to resume")
    p.add_argument("--backend", choices=("sim", "real"), default="sim",
                   help="sim: pybullet (default); real: an LX bus-servo rig (or the emulator) through --port, --camera, --calibration")
    _add_rig_args(p, required=False)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("record", help="film a rig while it babbles: video.avi, frames.csv, joints.csv (for ingest)",
                       description="Babbles through the first --commands of the babbling grid with the feedback rule while "
                       "filming continuously; writes a lossless video, each frame's time and the joint readings. On an "
                       "emulated port also camera.json (the emulator's camera model).")
    _add_robot_args(p)
    _add_rig_args(p, required=True)
    p.add_argument("--out", type=Path, required=True, help="folder for the three files")
    p.add_argument("--commands", type=int, default=100, help="babbling commands (default 100)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    p.add_argument("--hold-s", type=float, default=0.4, help="hold each reached pose this long (default 0.4 s)")
    p.add_argument("--seed", type=int, default=cc.seed, help=f"seed of the babbling schedule (default {cc.seed})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("ingest", help="a video of the babbling arm + its joint log -> a segmented dataset",
                       description="Aligns frames to joint readings (frames.csv times, or --start-s + i / fps), drops frames "
                       "taken while moving or far from a reading, keeps one frame per still pose, segments with the median "
                       "background and writes a dataset.")
    _add_robot_args(p)
    p.add_argument("--video", type=Path, required=True, help="the video file")
    p.add_argument("--joints", type=Path, required=True, help="joint log CSV: time_s,a0_deg,a1_deg,a2_deg,a3_deg")
    p.add_argument("--frame-times", type=Path, default=None, help="frames.csv (frame,time_s) on the joint log's clock")
    p.add_argument("--fps", type=float, default=None, help="without --frame-times: frame rate (default: the file's)")
    p.add_argument("--start-s", type=float, default=0.0, help="without --frame-times: time of the first frame on the log's clock")
    p.add_argument("--camera-model", type=Path, required=True, help="camera model JSON of the transformed frames")
    _add_transform_args(p)
    p.add_argument("--tol-deg", type=float, default=0.5, help="still: no joint moves more than this around the frame (default 0.5)")
    p.add_argument("--per-still", type=int, default=1, help="frames kept per still pose (default 1)")
    p.add_argument("--out", type=Path, required=True, help="dataset folder to write")

    p = sub.add_parser(
        "segment",
        help="(re-)segment a dataset with the paper's colour rule",
        description="Median background, body where an RGB channel differs from it by more than --body-threshold, "
        "end effector where the RGB distance to --ee-color is below --ee-threshold. Replaces segmentation.npz.",
    )
    p.add_argument("dataset", type=Path, help="a finished dataset folder")
    p.add_argument("--background", choices=("median", "median_unpainted"), default=sg.background,
                   help="'median': the paper's rule as written; 'median_unpainted' (default): leave frames where a pixel shows robot paint out of its median")
    p.add_argument("--body-threshold", type=float, default=sg.body_threshold, help=f"default {sg.body_threshold:g}")
    p.add_argument("--ee-threshold", type=float, default=sg.ee_threshold, help=f"default {sg.ee_threshold:g}")
    p.add_argument("--ee-color", type=float, nargs=3, default=sg.ee_color_rgb, metavar=("R", "G", "B"), help="end-effector colour in [0, 1] (default 0 0 1)")

    from .train import TrainConfig

    tc = TrainConfig()
    p = sub.add_parser("train", help="train a self-model (FFKSM) on a dataset's silhouettes (also under torchrun)",
                       description="Trains on the dataset's train split; RUN folder gets checkpoint.pt, config.json, metrics.json. "
                       "Running the same command again resumes an interrupted run. Under torchrun "
                       "(torchrun --nproc_per_node=N -m ffksm_lite train ...) the processes share each batch "
                       "through DistributedDataParallel (NCCL on GPUs, gloo on CPUs).")
    p.add_argument("--dataset", type=Path, required=True, help="a finished, segmented dataset folder")
    p.add_argument("--out", type=Path, required=True, help="the run folder")
    p.add_argument("--steps", type=int, default=tc.steps, help=f"optimiser steps (default {tc.steps})")
    p.add_argument("--images-per-batch", type=int, default=tc.images_per_batch, help=f"images per step (default {tc.images_per_batch})")
    p.add_argument("--rays-per-image", type=int, default=tc.rays_per_image, help=f"rays per image per step (default {tc.rays_per_image})")
    p.add_argument("--samples-per-ray", type=int, default=tc.samples_per_ray, help=f"samples per ray in training (default {tc.samples_per_ray}; evaluation uses 64)")
    p.add_argument("--silhouette-fraction", type=float, default=tc.silhouette_fraction,
                   help=f"share of each image's rays started on its silhouette (default {tc.silhouette_fraction:g})")
    p.add_argument("--warmup-steps", type=int, default=tc.warmup_steps, help=f"linear learning-rate warm-up (default {tc.warmup_steps})")
    p.add_argument("--crop-steps", type=int, default=tc.crop_steps,
                   help=f"the paper's trick: first N steps on the central crop (default {tc.crop_steps}; 0 disables)")
    p.add_argument("--restart-check-step", type=int, default=tc.restart_check_step,
                   help=f"the paper's trick: re-initialise a model predicting only black at this step (default {tc.restart_check_step}; 0 disables)")
    p.add_argument("--lr", type=float, default=tc.lr, help=f"peak learning rate of Adam (default {tc.lr:g})")
    p.add_argument("--target", choices=("body", "ee"), default="body", help="whole-body masks or end-effector masks (default body)")
    p.add_argument("--renderer", choices=("om", "vr", "vr_at"), default="om", help="OM (the paper's), VR or VR+AT (default om)")
    p.add_argument("--init-from", type=Path, default=None, help="start from this checkpoint (fine-tuning)")
    p.add_argument("--seed", type=int, default=tc.seed, help=f"seed (default {tc.seed})")
    p.add_argument("--bf16", choices=("auto", "on", "off"), default=tc.bf16,
                   help="bfloat16 matmuls: auto = on CPUs with AMX units, off elsewhere (default auto)")
    p.add_argument("--device", default=tc.device, help="cpu, cuda, cuda:N or auto (default auto: CUDA when present)")
    p.add_argument("--eval-every", type=_positive_int, default=tc.eval_every, help=f"validation MSE every N steps (default {tc.eval_every})")
    p.add_argument("--checkpoint-every", type=_positive_int, default=tc.checkpoint_every,
                   help=f"save a checkpoint every N steps (default {tc.checkpoint_every}) ...")
    p.add_argument("--checkpoint-every-s", type=float, default=tc.checkpoint_every_s,
                   help=f"... and at least every this many seconds (default {tc.checkpoint_every_s:g}); Ctrl-C or SIGTERM "
                   "also saves one, after the step in flight")
    _add_mismatch_arg(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("evaluate", help="test MSE of a self-model and of the RS / NN baselines",
                       description="Renders the test split at 64 samples per ray; writes per-image means and SDs as JSON.")
    p.add_argument("--checkpoint", type=Path, required=True, help="checkpoint.pt or its run folder")
    p.add_argument("--dataset", type=Path, required=True, help="dataset whose test split is scored")
    p.add_argument("--train-dataset", type=Path, default=None, help="dataset whose train split the baselines draw from (default --dataset)")
    p.add_argument("--target", choices=("body", "ee"), default="body", help="score against body or end-effector masks")
    p.add_argument("--images", type=_positive_int, default=None, help="score only the first N test images")
    p.add_argument("--split", choices=("test", "val", "all"), default="test",
                   help="which frames of --dataset are scored (default test; a fresh, off-grid test set: all)")
    p.add_argument("--allow-overlap", action="store_true",
                   help="score a test set even if some of its poses lie within 0.5 deg of a training pose (reported either way)")
    _add_mismatch_arg(p)
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")

    from .shipped import RECIPES

    p = sub.add_parser("ship", help="make one of the trained self-models shipped in data/checkpoints",
                       description="Runs a recipe end to end: collects its dataset and a fresh test set in the simulator "
                       "(under --cache), trains (resumable, under --runs), scores it in 2D and 3D and writes "
                       "model.pt, config.json and metrics.json into data/checkpoints/NAME.")
    p.add_argument("name", choices=tuple(RECIPES), help="which checkpoint")
    p.add_argument("--cache", type=Path, default=Path("data/cache"), help="dataset folder (default data/cache)")
    p.add_argument("--runs", type=Path, default=Path("runs/ship"), help="training runs folder (default runs/ship)")
    p.add_argument("--out", type=Path, default=None, help="where NAME/ is written (default data/checkpoints)")
    p.add_argument("--rescore", action="store_true",
                   help="only score the shipped NAME again (off-grid test set and the paper's split), keeping what its training recorded")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser("ik", help="follow the paper's spiral by gradient IK through an end-effector self-model",
                       description="Solves IK for every spiral point through a shipped end-effector model (warm starts), "
                       "executes the joint trajectory on the simulated arm and reports the true end-effector error in mm.")
    p.add_argument("--model", default="arm2_ee", choices=tuple(n for n, r in RECIPES.items() if r.target == "ee"),
                   help="shipped end-effector model (default arm2_ee)")
    p.add_argument("--points", type=int, default=1000, help="points along the spiral (default 1000, the paper's)")
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser("plan", help="RRT planning around obstacles with the shipped Arm 2 self-models, verified in pybullet",
                       description="Random start/goal problems in a scene of boxes: the whole-body model tests collision, "
                       "the end-effector model gives goal configurations; every plan is replayed on the true robot.")
    p.add_argument("--scene", type=Path, default=None, help="scene JSON (default the book's, data/scenes/rrt_scene.json)")
    p.add_argument("--problems", type=int, default=20, help="random problems (default 20)")
    p.add_argument("--margin-m", type=float, default=0.02, help="safety margin around obstacles (default 0.02 m)")
    p.add_argument("--seed", type=int, default=0, help="seed of the problems and the planner (default 0)")
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser("damage", help="bend Arm 2's second link: detect it, fine-tune the self-models, plan again",
                       description="Detection (divergence of predicted vs observed silhouettes, threshold from undamaged frames, "
                       "ROC AUC), recovery by fine-tuning the shipped models on N post-damage samples, and the spiral on the damaged arm "
                       "before and after.")
    p.add_argument("--work", type=Path, default=Path("runs/damage"), help="folder for datasets and fine-tuning runs (default runs/damage)")
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000], help="post-damage sample counts (default the paper's)")
    p.add_argument("--steps", type=int, default=5000, help="fine-tuning steps per size (default 5000)")
    p.add_argument("--damaged-samples", type=int, default=16000, help="babbling samples of the damaged arm (default 16000)")
    p.add_argument("--stream-frames", type=int, default=500, help="frames before and after the damage (default 500)")
    p.add_argument("--spiral-points", type=int, default=1000, help="spiral points (default 1000)")
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")

    p = sub.add_parser("export-urdf", help="write one of the book's arms as a URDF file",
                       description="Writes the URDF the package generates for a book arm, for use in other simulators.")
    p.add_argument("--robot", choices=("arm1", "arm2", "arm3"), required=True, help="which arm")
    p.add_argument("--out", type=Path, required=True, help="the .urdf file to write")

    p = sub.add_parser("reproduce", help="execute the book's notebooks at a profile",
                       description="Runs every notebook in notebooks/ in order with papermill into a run folder "
                       "(executed .ipynb with figures, datasets, metrics, summary.json); notebooks whose source, code and "
                       "inputs are unchanged since their last successful run there are skipped (content hashes in "
                       "state.json); stops at the first failing notebook and shows its failing cell.")
    p.add_argument("--profile", choices=("ci", "book", "paper"), default="book", help="scale of every notebook (default book)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<profile>)")
    p.add_argument("--only", nargs="*", default=None, help="run only notebooks whose name starts with one of these (e.g. 01 02)")
    p.add_argument("--force", action="store_true", help="re-run notebooks whose inputs and code are unchanged (skipped otherwise)")
    p.add_argument("--no-html", action="store_true", help="do not build the HTML book (book/_build/html) after a successful run")

    p = sub.add_parser("book", help="build the HTML book from a run folder's executed notebooks (offline)",
                       description="Writes book/_build/html: the introduction, one page per chapter (book/toc.yml order) "
                       "with its figures, and the results table of the run. Nothing is downloaded.")
    p.add_argument("--run", type=Path, default=None, help="run folder (default: the one under runs/ with the newest summary.json)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default book/_build/html)")

    add_servo_parser(sub)
    return parser


def _cmd_collect(args) -> int:
    from .collect import CollectConfig, collect_in_sim
    from .robots import load_robot
    from .sim import SceneConfig

    robot = load_robot(name=None if args.urdf else (args.robot or "arm2"), urdf=args.urdf, ee_link=args.ee_link)
    if args.backend == "real":
        from .rig.collect import collect_on_rig

        cfg = CollectConfig(n_samples=args.samples, step_deg=args.step_deg, tol_deg=args.tol_deg, timeout_s=args.timeout_s,
                            seed=args.seed, test_fraction=args.test_fraction, val_fraction=args.val_fraction, schedule=args.schedule)
        ds = collect_on_rig(_rig_setup(args), robot, args.out, cfg, progress=not args.no_progress)
        m = ds.manifest
        print(json.dumps({"dataset": str(ds.path), "samples": len(ds), "splits": m["splits"], "collisions": m["collection"]["n_collisions"]}))
        return 0
    scene = SceneConfig(width=args.width, height=args.height, fov_deg=args.fov_deg, camera_distance_m=args.distance_m)
    cfg = CollectConfig(
        n_samples=args.samples, step_deg=args.step_deg, tol_deg=args.tol_deg, timeout_s=args.timeout_s,
        seed=args.seed, test_fraction=args.test_fraction, val_fraction=args.val_fraction, workers=args.workers,
        schedule=args.schedule,
    )
    log.info("collect %s into %s: %s", robot.name, args.out, json.dumps(cfg.identity()))
    ds = collect_in_sim(robot, args.out, cfg, scene, progress=not args.no_progress)
    m = ds.manifest
    print(json.dumps({"dataset": str(ds.path), "samples": len(ds), "splits": m["splits"], "collisions": m["collection"]["n_collisions"]}))
    return 0


def _cmd_record(args) -> int:
    from .babble import BabbleSchedule
    from .io import atomic_write_json
    from .rig.collect import babbling_limits_deg, camera_model_of, open_rig
    from .robots import load_robot
    from .rig.video import record_session

    robot = load_robot(name=None if args.urdf else (args.robot or "arm2"), urdf=args.urdf, ee_link=args.ee_link)
    setup = _rig_setup(args)
    schedule = BabbleSchedule(babbling_limits_deg(robot, setup.calibration), seed=args.seed)
    commands = [schedule.command(k) for k in range(min(args.commands, len(schedule)))]
    with open_rig(setup) as backend:
        cam = camera_model_of(backend, setup)
        rec = record_session(backend, commands, args.out, args.fps, args.hold_s, progress=not args.no_progress)
    atomic_write_json(args.out / "camera.json", cam.to_dict())
    print(json.dumps({"video": str(rec.video), "frames": rec.frames, "commands": rec.commands, "camera_model": str(args.out / "camera.json")}))
    return 0


def _cmd_ingest(args) -> int:
    from .rig.collect import load_camera_model
    from .robots import load_robot
    from .rig.video import IngestConfig, ingest_video

    robot = load_robot(name=None if args.urdf else (args.robot or "arm2"), urdf=args.urdf, ee_link=args.ee_link)
    transform = _frame_transform(args)
    ds = ingest_video(args.video, args.joints, load_camera_model(args.camera_model), robot, args.out,
                      IngestConfig(tol_deg=args.tol_deg, per_still=args.per_still), args.frame_times, args.fps, args.start_s, transform)
    print(json.dumps({"dataset": str(ds.path), "samples": len(ds), "splits": ds.manifest["splits"],
                      "frames": ds.manifest["collection"]["ingest_stats"]}))
    return 0


def _cmd_segment(args) -> int:
    from .collect import segment_dataset
    from .segment import SegmentConfig, mask_iou

    cfg = SegmentConfig(body_threshold=args.body_threshold, ee_threshold=args.ee_threshold,
                        ee_color_rgb=tuple(args.ee_color), background=args.background)
    ds = segment_dataset(args.dataset, cfg)
    out = {"dataset": str(ds.path), "segmentation": cfg.to_dict()}
    if ds.gt_body is not None:
        out["body_iou_mean"] = float(mask_iou(ds.body_mask, ds.gt_body).mean())
        out["ee_iou_mean"] = float(mask_iou(ds.ee_mask, ds.gt_ee).mean())
    print(json.dumps(out))
    return 0


def _cmd_train(args) -> int:
    from .dataset import load_dataset
    from .train import TrainConfig, train

    cfg = TrainConfig(steps=args.steps, images_per_batch=args.images_per_batch, rays_per_image=args.rays_per_image,
                      samples_per_ray=args.samples_per_ray, lr=args.lr, target=args.target, renderer=args.renderer, seed=args.seed,
                      eval_every=args.eval_every, silhouette_fraction=args.silhouette_fraction, crop_steps=args.crop_steps,
                      restart_check_step=args.restart_check_step, warmup_steps=args.warmup_steps, bf16=args.bf16, device=args.device,
                      checkpoint_every=args.checkpoint_every, checkpoint_every_s=args.checkpoint_every_s)
    log.info("train %s -> %s: %s", args.dataset, args.out, json.dumps(cfg.to_dict()))
    train(load_dataset(args.dataset), args.out, cfg, init_from=args.init_from, progress=not args.no_progress,
          allow_mismatch=tuple(args.allow_mismatch))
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
    from .dataset import load_dataset
    from .evaluate import evaluate_model
    from .io import atomic_write_json
    from .train import load_checkpoint

    test = load_dataset(args.dataset)
    train_ds = load_dataset(args.train_dataset) if args.train_dataset else test
    ev = evaluate_model(load_checkpoint(args.checkpoint), train_ds, test, args.target, args.images,
                        split=None if args.split == "all" else args.split, allow_overlap=args.allow_overlap,
                        allow_mismatch=tuple(args.allow_mismatch))
    summary = {"checkpoint": str(args.checkpoint), "dataset": str(args.dataset), "target": args.target, **ev.summary()}
    if args.out:
        atomic_write_json(args.out, summary)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_ship(args) -> int:
    from .shipped import score_shipped, ship

    if args.rescore:
        m = score_shipped(args.name, args.out, args.cache, progress=not args.no_progress)
    else:
        m = ship(args.name, args.out, args.cache, args.runs, progress=not args.no_progress)
    print(json.dumps({"name": args.name, "OM": m["mse"]["OM"], "NN": m["mse"]["NN"], "OM_over_NN": m["mse"]["OM_over_NN"],
                      "exact": {k: m["mse"]["exact"][k] for k in ("OM", "NN", "OM_over_NN")} if "exact" in m["mse"] else None,
                      "overlap": m["test_set"]["overlap"], "3d": m["3d"], "ee_error_mm": m.get("ee_error_mm")}))
    return 0


def _cmd_ik(args) -> int:
    from .ik import spiral_experiment
    from .io import atomic_write_json
    from .machine import machine_info

    summary = {**spiral_experiment(args.model, args.points, progress=not args.no_progress)["summary"], "machine": machine_info()}
    if args.out:
        atomic_write_json(args.out, summary)
    print(json.dumps(summary))
    return 0


def _cmd_plan(args) -> int:
    from .io import atomic_write_json
    from .machine import machine_info
    from .plan import planning_experiment

    from .shipped import data_dir

    scene = args.scene or data_dir() / "scenes" / "rrt_scene.json"
    res = planning_experiment(scene, args.problems, args.margin_m, args.seed, progress=not args.no_progress)
    out = {**res["summary"], "rows": res["rows"], "machine": machine_info()}
    if args.out:
        atomic_write_json(args.out, out)
    print(json.dumps(res["summary"]))
    return 0


def _cmd_damage(args) -> int:
    from .damage import damage_experiment
    from .io import atomic_write_json
    from .machine import machine_info

    res = damage_experiment(args.work, tuple(args.sizes), args.steps, args.damaged_samples, args.stream_frames, args.spiral_points,
                            progress=not args.no_progress)
    out = {k: v for k, v in res.items() if k != "spiral_paths"}
    out["recovery"] = {str(n): r for n, r in res["recovery"].items()}
    out["machine"] = machine_info()
    if args.out:
        atomic_write_json(args.out, out)
    print(json.dumps({"detection": res["detection"], "recovery": {str(n): r["test_mse"] for n, r in res["recovery"].items()},
                      "undamaged_mse": res["undamaged_mse"]}))
    return 0


def _cmd_export_urdf(args) -> int:
    from .robots import make_arm

    path = make_arm(args.robot).write_urdf(args.out)
    print(path)
    return 0


def _cmd_book(args) -> int:
    from .htmlbook import build_html_book, latest_run

    run = args.run or latest_run()
    build = build_html_book(run, args.out)
    print(f"{build.out_dir}: {len(build.pages)} pages, {len(build.figures)} figures from {run}"
          + (f"; not executed in that run: {', '.join(build.missing)}" if build.missing else ""))
    print(f"open {build.out_dir / 'index.html'}")
    return 0


def _cmd_servo(args) -> int:
    from .rig.cli import run_servo

    return run_servo(args)


def _cmd_reproduce(args) -> int:
    from .notebooks import run_book

    out = args.out or Path("runs") / args.profile
    summary = run_book(args.profile, out, only=args.only, force=args.force)
    for n in summary["notebooks"]:
        missed = f"; targets missed: {', '.join(n['targets_missed'])}" if n.get("targets_missed") else ""
        print(f"{n['notebook']}: {'ran' if n.get('ran_now') else 'unchanged, skipped'}, {n['seconds']:.0f} s, "
              f"{n.get('floors_asserted', 0)} floors held, {n.get('targets_met', 0)} of {n.get('targets_checked', 0)} targets met{missed}")
    if summary["failure"]:
        print(f"FAILED {summary['failure']['notebook']}:\n{summary['failure']['error']}", file=sys.stderr)
    print(f"summary: {out / 'summary.json'}")
    if summary["ok"] and not args.no_html:
        from .htmlbook import build_html_book

        build = build_html_book(out)
        print(f"HTML book: {build.out_dir / 'index.html'}" + (f" (not executed: {', '.join(build.missing)})" if build.missing else ""))
    return 0 if summary["ok"] else 1


def main(argv: list[str] | None = None) -> int:
    from .rig.cameras import CameraError
    from .dataset import DatasetNotFinishedError
    from .htmlbook import BookBuildError
    from .rig.bus import ServoBusError
    from .records import CorruptFileError
    from .runlock import RunFolderBusyError
    from .urdf import RobotDescriptionError

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    handlers = {"collect": _cmd_collect, "record": _cmd_record, "ingest": _cmd_ingest, "segment": _cmd_segment, "train": _cmd_train, "evaluate": _cmd_evaluate,
                "export-urdf": _cmd_export_urdf, "reproduce": _cmd_reproduce, "ship": _cmd_ship, "ik": _cmd_ik, "plan": _cmd_plan, "damage": _cmd_damage, "servo": _cmd_servo,
                "book": _cmd_book}
    try:
        return handlers[args.verb](args)
    except (ServoBusError, CameraError) as exc:
        hint = "; what was collected so far is kept, run the same command again to resume" if args.verb == "collect" else ""
        print(f"error: {exc}{hint}", file=sys.stderr)
        return 2
    except (RobotDescriptionError, CorruptFileError, DatasetNotFinishedError, BookBuildError, RunFolderBusyError, ValueError,
            FileNotFoundError) as exc:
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
