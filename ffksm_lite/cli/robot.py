"""The options that name a robot: one of the book's arms (``--robot``), or your own arm's published
description (``--urdf`` with the options of :class:`~ffksm_lite.robot.description.DescriptionOptions`).

No chapter explains it; chapter 10 reads a description the way these options do.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_robot_options", "robot_of"]

#: the description options and the value each takes when not given (the book's arms take none)
_DESCRIPTION_DEFAULTS = (
    ("--joints", "arm_joints", None),
    ("--hold", "hold", []),
    ("--limits-deg", "limits_deg", (-90.0, 90.0)),
    ("--paint", "paint", "paper"),
    ("--package-path", "package_path", []),
    ("--xacro-arg", "xacro_arg", []),
)


def add_robot_options(p: argparse.ArgumentParser, joints_flag: str = "--joints") -> None:
    """``--robot`` or ``--urdf``, and the options of a description (``joints_flag`` names the arm's
    joints: ``ingest`` calls it ``--arm-joints``, its ``--joints`` being the joint log)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--robot", choices=("arm1", "arm2", "arm3"), default=None, help="one of the book's arms (default: arm2)")
    g.add_argument(
        "--urdf",
        type=Path,
        default=None,
        help="your own arm's description instead: a URDF or xacro file, as published in a ROS description package "
        "(default: none, one of the book's arms)",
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
        help="a folder that is or holds ROS packages, for package:// and $(find); repeatable (default: none; "
        "ROS_PACKAGE_PATH is read too)",
    )
    d.add_argument(
        "--xacro-arg",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an argument of a xacro --urdf; repeatable (default: none)",
    )


def robot_of(args: argparse.Namespace):
    """The robot that ``--robot`` / ``--urdf`` and the description options name."""
    from ffksm_lite.robot.arms import load_robot
    from ffksm_lite.robot.description import DescriptionOptions, parse_assignments

    if not args.urdf:
        given = [
            flag
            for flag, dest, default in _DESCRIPTION_DEFAULTS
            if (tuple(getattr(args, dest)) if dest == "limits_deg" else getattr(args, dest)) != default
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
