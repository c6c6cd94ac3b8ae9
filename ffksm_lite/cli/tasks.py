"""The experiments' verbs: ``ik`` (the spiral, chapter 6; with a model of your own arm, chapter 10),
``plan`` (RRT around obstacles, chapter 7), ``damage`` and ``diagnose`` (chapter 8; ``diagnose``
on your own arm, chapter 10). Each builds its experiment's
config from ``--profile`` and the options given, so ``VERB --profile P`` runs the chapter's
experiment at P.

No chapter explains it; the book's command-line page lists every option.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ffksm_lite.cli.robot import add_robot_options
from ffksm_lite.cli.verbs import Section, Verb, report
from ffksm_lite.tasks.damage import DamageConfig
from ffksm_lite.tasks.diagnosis import DiagnosisConfig
from ffksm_lite.tasks.planning import PlanningConfig
from ffksm_lite.tasks.self_repair import RepairConfig
from ffksm_lite.tasks.spiral import SpiralConfig

__all__ = ["VERBS"]


def _out_and_progress(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write, with the machine (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: shown)")


def _ik_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="instead of --model: an end-effector model you trained (checkpoint.pt or its run folder), with --dataset "
        "(default: the shipped --model)",
    )
    p.add_argument(
        "--dataset",
        type=Path,
        default=None,
        help="with --checkpoint: the dataset it was trained on (its robot, and its validation poses choose the threshold; "
        "default: none)",
    )
    _out_and_progress(p)


def _ik(args, configs) -> int:
    from ffksm_lite.tasks.spiral import spiral_experiment, spiral_experiment_own

    cfg = configs["SpiralConfig"]
    if (args.checkpoint is None) != (args.dataset is None):
        raise ValueError("--checkpoint and --dataset go together (an end-effector model of your own arm and its dataset)")
    if args.checkpoint is not None:
        from ffksm_lite.collection.dataset import load_dataset

        res = spiral_experiment_own(args.checkpoint, load_dataset(args.dataset), cfg, progress=not args.no_progress)
    else:
        res = spiral_experiment(cfg, progress=not args.no_progress)
    return report(res.to_dict(), args.out)


def _plan(args, configs) -> int:
    from ffksm_lite.tasks.planning import planning_experiment

    res = planning_experiment(configs["PlanningConfig"], progress=not args.no_progress).to_dict()
    return report(res, args.out, {k: v for k, v in res.items() if k != "rows"})


def _damage_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--work", type=Path, default=Path("runs/damage"), help="folder for datasets and fine-tuning runs (default runs/damage)"
    )
    p.add_argument(
        "--no-repair",
        action="store_true",
        help="stop after the paper's fine-tuning: no online loop, no correction, no repair curves (default: run them)",
    )
    _out_and_progress(p)


def _damage(args, configs) -> int:
    from ffksm_lite.tasks.damage import damage_experiment

    cfg = configs["DamageConfig"]
    res = damage_experiment(args.work, cfg, progress=not args.no_progress)
    shown = {
        "detection": res.detection.to_dict(),
        "recovery": {str(n): r.test_mse for n, r in res.recovery.items()},
        "undamaged_mse": res.undamaged_mse,
    }
    out = {"damage": res.to_dict()}
    if not args.no_repair:
        from ffksm_lite.tasks.self_repair import repair_experiment

        rep = repair_experiment(args.work, cfg, res, configs["RepairConfig"], progress=not args.no_progress)
        out["repair"] = rep.to_dict()
        loop = rep.loop.to_dict()
        shown["loop"] = {k: loop[k] for k in ("named_link", "frames_to_repair", "seconds_to_repair", "false_alarms")}
        shown["repair_mse"] = {f"{p.method} {p.samples}": p.mse for p in rep.points} | {"undamaged": rep.undamaged_mse}
    return report(out, args.out, shown)


def _diagnose_arguments(p: argparse.ArgumentParser) -> None:
    add_robot_options(p)
    p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="the whole-body self-model of the undamaged arm (checkpoint.pt or its run folder; default: the shipped "
        "arm2_body, with --robot arm2)",
    )
    p.add_argument(
        "--work", type=Path, default=Path("runs/diagnosis"), help="folder for the cases' collections (default runs/diagnosis)"
    )
    _out_and_progress(p)


def _diagnose(args, configs) -> int:
    from ffksm_lite.cli.robot import robot_of
    from ffksm_lite.tasks.diagnosis import confusion, diagnose_family

    robot = robot_of(args)
    if args.checkpoint is None:
        if robot.name != "arm2":
            raise ValueError(f"the shipped whole-body model is Arm 2's; for {robot.name} give --checkpoint")
        from ffksm_lite.selfmodel.shipped import load_shipped

        sm, _ = load_shipped("arm2_body")
    else:
        from ffksm_lite.selfmodel.checkpoint import load_checkpoint

        sm = load_checkpoint(args.checkpoint)
    res = diagnose_family(sm, robot, args.work, configs["DiagnosisConfig"], progress=not args.no_progress)
    rows, cols, counts = confusion(res.cases, res.links)
    shown = {
        "accuracy": res.accuracy,
        "frames_needed_max": res.frames_needed_max,
        "confusion": {r: dict(zip(cols, map(int, row), strict=True)) for r, row in zip(rows, counts, strict=True)},
    }
    return report(res.to_dict(), args.out, shown)


VERBS = (
    Verb(
        "ik",
        "follow the paper's spiral by gradient IK through an end-effector self-model",
        "Solves IK for every spiral point through a shipped end-effector model, or one of your own arm (--checkpoint, "
        "--dataset: then sized by the profile's own_arm.spiral, chapter 10's), with warm starts, executes the joint "
        "trajectory on the simulated arm and reports the true end-effector error in mm.",
        _ik,
        _ik_arguments,
        (Section(SpiralConfig, "spiral", ("own_arm.spiral", "with --checkpoint", lambda a: a.checkpoint is not None)),),
        out="file",
    ),
    Verb(
        "plan",
        "RRT planning around obstacles with the shipped Arm 2 self-models, verified in pybullet",
        "Random start/goal problems in a scene of boxes: the whole-body model tests collision, the end-effector model "
        "gives goal configurations; every plan is replayed on the true robot.",
        _plan,
        _out_and_progress,
        (Section(PlanningConfig, "planning"),),
        out="file",
    ),
    Verb(
        "damage",
        "bend Arm 2's second link: detect it, fine-tune the self-models, follow the spiral again",
        "Detection (divergence of predicted vs observed silhouettes, threshold from undamaged frames, ROC AUC), recovery "
        "by fine-tuning the shipped models on N post-damage samples, and the spiral on the damaged arm before and after.",
        _damage,
        _damage_arguments,
        (Section(DamageConfig, "damage"), Section(RepairConfig, "repair")),
        "finished datasets and the fine-tuning runs' checkpoints are kept, run the same command again to resume",
        out="file",
    ),
    Verb(
        "diagnose",
        "damage an arm's links in every way of its damage family: name the link, estimate the damage",
        "For each case of the damage family generated from the arm's description (every link that carries a joint "
        "bent in and out of plane and shortened, and an undamaged control), the damaged arm babbles off the grid; the "
        "localiser names the damaged link (or none, or undecided) from the divergence link by link, and the "
        "correction fitted at that link estimates the bend or the shortening. Reports the confusion matrix.",
        _diagnose,
        _diagnose_arguments,
        (Section(DiagnosisConfig, "diagnosis"),),
        "finished collections are kept; run the same command again to reuse them",
        out="file",
    ),
)
