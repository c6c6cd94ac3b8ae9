"""The self-model's verbs: ``train`` (an FFKSM on a dataset's silhouettes, also under torchrun),
``evaluate`` (its test MSE beside the baselines) and ``ship`` (make or re-score one of the models
shipped in ``data/checkpoints``; its recipe fixes every size, so it takes no ``--profile``).

No chapter explains it; chapters 3 and 5 run the same code, and the book's command-line page lists
every option.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from ffksm_lite.cli.verbs import Section, Verb, positive_int, report
from ffksm_lite.selfmodel.model import ModelConfig
from ffksm_lite.selfmodel.shipped import RECIPES
from ffksm_lite.selfmodel.train_config import TrainConfig

__all__ = ["VERBS", "add_mismatch_option"]


MISMATCHES = ("camera", "robot")


class _Mismatches(argparse.Action):
    """``--allow-mismatch camera robot`` or ``camera,robot``: what may differ from the training data."""

    def __call__(self, parser, namespace, values, option_string=None):
        names = [n for v in values for n in v.replace(",", " ").split()]
        bad = [n for n in names if n not in MISMATCHES]
        if bad:
            parser.error(
                f"{option_string} {', '.join(bad)}: what may differ is {' or '.join(MISMATCHES)} (images of another size never compare)"
            )
        setattr(namespace, self.dest, sorted(set(getattr(namespace, self.dest) or []) | set(names)))


def add_mismatch_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-mismatch",
        nargs="+",
        action=_Mismatches,
        default=[],
        metavar="WHAT",
        help="use a dataset whose camera or robot differs from the model's training data, with a warning: camera, "
        "robot, or both (default: refused, the figures would be wrong)",
    )


def _train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", type=Path, required=True, help="a finished, segmented dataset folder")
    p.add_argument("--out", type=Path, required=True, help="the run folder")
    p.add_argument("--init-from", type=Path, default=None, help="start from this checkpoint (fine-tuning; default: a new model)")
    add_mismatch_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown)")


def _train(args, configs) -> int:
    import logging

    import torch.distributed as dist

    from ffksm_lite.collection.dataset import load_dataset
    from ffksm_lite.selfmodel.train import train

    cfg, model_cfg = configs["TrainConfig"], configs["ModelConfig"]
    logging.getLogger("ffksm_lite").info("train %s -> %s: %s", args.dataset, args.out, json.dumps(cfg.to_dict()))
    train(
        load_dataset(args.dataset),
        args.out,
        cfg,
        model_cfg,
        init_from=args.init_from,
        progress=not args.no_progress,
        allow_mismatch=tuple(args.allow_mismatch),
    )
    if dist.is_initialized():  # under torchrun: wait for every rank, then leave the group
        dist.barrier()
        is_main = dist.get_rank() == 0
        dist.destroy_process_group()
        if not is_main:
            return 0
    print(json.dumps(json.loads((args.out / "metrics.json").read_text())["history"][-1:]))
    return 0


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", type=Path, required=True, help="checkpoint.pt or its run folder")
    p.add_argument("--dataset", type=Path, required=True, help="dataset whose test split is scored")
    p.add_argument(
        "--train-dataset", type=Path, default=None, help="dataset whose train split the baselines draw from (default --dataset)"
    )
    p.add_argument(
        "--target", choices=("body", "ee"), default="body", help="score against body or end-effector masks (default body)"
    )
    p.add_argument("--images", type=positive_int, default=None, help="score only the first N test images (default: all)")
    p.add_argument(
        "--split",
        choices=("test", "val", "all"),
        default="test",
        help="which frames of --dataset are scored (default test; a fresh, off-grid test set: all)",
    )
    p.add_argument(
        "--allow-overlap",
        action="store_true",
        help="score a test set even if some of its poses lie within 0.5 deg of a training pose (reported either way; default: refused)",
    )
    add_mismatch_option(p)
    p.add_argument("--out", type=Path, default=None, help="metrics JSON to write (default: print only)")


def _evaluate(args, configs) -> int:
    from ffksm_lite.collection.dataset import load_dataset
    from ffksm_lite.selfmodel.checkpoint import load_checkpoint
    from ffksm_lite.selfmodel.evaluate import evaluate_model

    test = load_dataset(args.dataset)
    ev = evaluate_model(
        load_checkpoint(args.checkpoint),
        load_dataset(args.train_dataset) if args.train_dataset else test,
        test,
        args.target,
        args.images,
        split=None if args.split == "all" else args.split,
        allow_overlap=args.allow_overlap,
        allow_mismatch=tuple(args.allow_mismatch),
    )
    summary = {"checkpoint": str(args.checkpoint), "dataset": str(args.dataset), "target": args.target, **ev.summary()}
    return report(summary, args.out, indent=2)


def _ship_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", choices=tuple(RECIPES), help="which checkpoint")
    p.add_argument("--cache", type=Path, default=Path("data/cache"), help="dataset folder (default data/cache)")
    p.add_argument("--runs", type=Path, default=Path("runs/ship"), help="training runs folder (default runs/ship)")
    p.add_argument("--out", type=Path, default=None, help="where NAME/ is written (default data/checkpoints)")
    p.add_argument(
        "--rescore",
        action="store_true",
        help="only score the shipped NAME again (off-grid test set and the paper's split), keeping what its training "
        "recorded (default: make it)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="train the recipe from this training seed instead, into --out (the spread over seeds; default: the recipe's, 0)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: shown)")


def _ship(args, configs) -> int:
    from ffksm_lite.selfmodel import ship

    if args.rescore and args.seed is not None:
        raise ValueError("--seed trains a model; --rescore scores the one under --out as it was trained")
    if args.rescore:
        m = ship.score_shipped(args.name, args.out, args.cache, progress=not args.no_progress)
    else:
        m = ship.ship(args.name, args.out, args.cache, args.runs, progress=not args.no_progress, seed=args.seed)
    ex = m.mse.exact
    summary = {
        "name": m.name,
        "OM": asdict(m.mse.OM),
        "NN": asdict(m.mse.NN),
        "OM_over_NN": m.mse.OM_over_NN,
        "exact": {"OM": asdict(ex.OM), "NN": asdict(ex.NN), "OM_over_NN": ex.OM_over_NN} if ex else None,
        "overlap": asdict(m.overlap),
        "3d": asdict(m.body_3d),
        "3d_ray": asdict(m.body_3d_ray) if m.body_3d_ray else None,
        "ee_error_mm": asdict(m.ee_error_mm) if m.ee_error_mm else None,
    }
    return report(summary, None)


VERBS = (
    Verb(
        "train",
        "train a self-model (FFKSM) on a dataset's silhouettes (also under torchrun)",
        "Trains on the dataset's train split; RUN folder gets checkpoint.pt, config.json, metrics.json. Running the same "
        "command again resumes an interrupted run. Under torchrun (torchrun --nproc_per_node=N -m ffksm_lite train ...) "
        "the processes share each batch through DistributedDataParallel (NCCL on GPUs, gloo on CPUs).",
        _train,
        _train_arguments,
        (Section(TrainConfig), Section(ModelConfig)),
        "the last checkpoint is kept, run the same command again to resume from it",
        out="folder",
    ),
    Verb(
        "evaluate",
        "test MSE of a self-model and of the RS / NN baselines",
        "Renders the test split at 64 samples per ray; writes per-image means and SDs as JSON.",
        _evaluate,
        _evaluate_arguments,
        out="file",
    ),
    Verb(
        "ship",
        "make one of the trained self-models shipped in data/checkpoints",
        "Runs a recipe end to end: collects its dataset and a fresh test set in the simulator (under --cache), trains "
        "(resumable, under --runs), scores it in 2D and 3D and writes model.pt, config.json and metrics.json into "
        "data/checkpoints/NAME. The recipe fixes every size (the paper's protocol), whatever profile the chapters run at.",
        _ship,
        _ship_arguments,
        interrupted="the training run keeps its last checkpoint, run the same command again to resume",
    ),
)
