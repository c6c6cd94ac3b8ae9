"""The experiments' verbs: ``ik`` (the spiral, chapter 6; with a model of your own arm, chapter 10),
``plan`` (RRT around obstacles, chapter 7) and ``damage`` (chapter 8). Each builds its experiment's
config from ``--profile`` and the options given, so ``VERB --profile P`` runs the chapter's
experiment at P.

No chapter explains it; the book's command-line page lists every option.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ffksm_lite.cli.verbs import Section, Verb, report
from ffksm_lite.tasks.damage import DamageConfig
from ffksm_lite.tasks.planning import PlanningConfig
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
    _out_and_progress(p)


def _damage(args, configs) -> int:
    from ffksm_lite.tasks.damage import damage_experiment

    res = damage_experiment(args.work, configs["DamageConfig"], progress=not args.no_progress)
    shown = {
        "detection": res.detection.to_dict(),
        "recovery": {str(n): r.test_mse for n, r in res.recovery.items()},
        "undamaged_mse": res.undamaged_mse,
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
        (Section(DamageConfig, "damage"),),
        "finished datasets and the fine-tuning runs' checkpoints are kept, run the same command again to resume",
        out="file",
    ),
)
