"""The command line's table of verbs and its entry point: ``python -m ffksm_lite VERB ...``.

:data:`VERBS` lists every verb (a :class:`~ffksm_lite.cli.verbs.Verb`); :func:`build_parser` makes
the parser from it and :func:`main` runs the verb named, its configs built and checked first.
Errors about inputs print one line and exit with 2; an interrupted verb says what it kept.

No chapter explains it; the book's command-line page is generated from this parser.
"""

from __future__ import annotations

import argparse
import logging
import sys

from ffksm_lite import __version__
from ffksm_lite.cli import book, data, model, tasks
from ffksm_lite.cli.verbs import Verb, add_verb, check_out, configs_of
from ffksm_lite.rig.cli import add_servo_arguments, run_servo

__all__ = ["VERBS", "main", "build_parser"]

SERVO = Verb(
    "servo",
    "bring-up tools for an LX bus-servo rig (scan, read, move, set-id, calibrate)",
    "Bring-up tools for a rig's LX servo bus (and the emulator): scan, read, move, set-id, calibrate.",
    run_servo,
    add_servo_arguments,
    out="file",
)

#: every verb, in the order ``--help`` lists them
VERBS: tuple[Verb, ...] = (*data.VERBS, *model.VERBS, *tasks.VERBS, SERVO, *book.VERBS)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m ffksm_lite", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"ffksm_lite {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for verb in VERBS:
        add_verb(sub, verb)
    return parser


def _input_errors() -> tuple[type[BaseException], ...]:
    from ffksm_lite.book.htmlbook import BookBuildError
    from ffksm_lite.collection.dataset import DatasetNotFinishedError
    from ffksm_lite.collection.records import CorruptFileError
    from ffksm_lite.robot.urdf import RobotDescriptionError
    from ffksm_lite.runlock import RunFolderBusyError
    from ffksm_lite.selfmodel.train import TrainingDiverged

    return (
        RobotDescriptionError,
        CorruptFileError,
        DatasetNotFinishedError,
        BookBuildError,
        RunFolderBusyError,
        TrainingDiverged,
        ValueError,
        FileNotFoundError,
    )


def main(argv: list[str] | None = None) -> int:
    from ffksm_lite.collection.config import CollectionError
    from ffksm_lite.rig.bus import ServoBusError
    from ffksm_lite.rig.cameras import CameraError

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    verb = next(v for v in VERBS if v.name == args.verb)
    try:
        configs = configs_of(verb, args)
        check_out(verb, args)
        return verb.run(args, {**configs, "parser": build_parser()})
    except (ServoBusError, CameraError, CollectionError) as exc:
        kept = "kept" in str(exc)  # the error says so itself
        hint = (
            "; what was collected so far is kept, run the same command again to resume"
            if verb.name == "collect" and not kept
            else ""
        )
        print(f"error: {exc}{hint}", file=sys.stderr)
        return 2
    except _input_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system: a read-only folder, a full disk, a file where a folder should be
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"error: {where}{exc.strerror or exc}; check the path, its permissions and the free space ({verb.interrupted})",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as exc:
        if getattr(exc, "signal_name", None):  # train.TrainingInterrupted: its checkpoint is saved, it says where
            print(f"interrupted: {exc}", file=sys.stderr)
            return 143 if exc.signal_name == "SIGTERM" else 130
        print(f"interrupted; {verb.interrupted}", file=sys.stderr)
        return 130
