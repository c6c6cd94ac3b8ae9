"""``python -m ffksm_lite servo ...``: bring-up tools for a rig's LX servo bus (and the emulator).

    servo scan      --port P [--miss-chance 0.001]  which ids answer (a silent id is asked until a servo there would show)
    servo read      --port P [--id N ...]           position, voltage, temperature, torque of each
    servo move      --port P --id N (--ticks T | --deg D --calibration F) [--time-ms 1000] [--hold]
    servo set-id    --port P --id N --new-id M      refused if M answers; the new id is read back
    servo calibrate --port P --out rig.json [--id 1 2 3 4] [--sign 1 -1 -1 -1] [--yes]

``--port`` is a device (``/dev/ttyUSB0``) or a pyserial URL (``emulated://arm2`` for the book's
emulator). Every verb releases the torque of the servos it touched and closes the port when it
ends, also on an error or Ctrl-C; ``move --hold`` keeps the moved servo's torque on.

The rig's options of ``collect --backend real`` and ``record`` (port, camera, calibration, the
frames' crop, rotation and size) live here too: :func:`add_rig_options`, :func:`rig_setup_of`.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["add_servo_arguments", "run_servo", "add_rig_options", "add_transform_options", "frame_transform_of", "rig_setup_of"]


def add_transform_options(p: argparse.ArgumentParser) -> None:
    """The crop, rotation and size that turn a rig camera's raw frames into the dataset's."""
    p.add_argument(
        "--crop", type=int, nargs=4, default=None, metavar=("X", "Y", "W", "H"), help="crop of the raw frames (default: none)"
    )
    p.add_argument("--rotate-deg", type=int, default=0, help="rotation after the crop (multiple of 90; default 0)")
    p.add_argument(
        "--size", type=int, nargs=2, default=None, metavar=("W", "H"), help="resize after the rotation (default: none)"
    )


def frame_transform_of(args: argparse.Namespace):
    from ffksm_lite.rig.cameras import FrameTransform

    return FrameTransform(tuple(args.crop) if args.crop else None, args.rotate_deg, tuple(args.size) if args.size else None)


def add_rig_options(p: argparse.ArgumentParser, required: bool) -> None:
    """What names one rig: its port, camera, calibration, camera model and the frames' transform."""
    p.add_argument(
        "--port",
        required=required,
        default=None,
        help="the rig's serial device or pyserial URL (emulated://arm2?... for the emulator; default: none)",
    )
    p.add_argument("--camera", default="emulated", help="camera: a device index, a device path, or 'emulated' (default)")
    p.add_argument(
        "--calibration",
        type=Path,
        required=required,
        default=None,
        help="the rig's calibration file (servo calibrate; default: none)",
    )
    p.add_argument(
        "--camera-model",
        type=Path,
        default=None,
        help="camera model JSON (intrinsics, T_world_cam) of the transformed frames (default: an emulated port's own)",
    )
    add_transform_options(p)


def rig_setup_of(args: argparse.Namespace):
    """The :class:`~ffksm_lite.rig.collect.RigSetup` the rig options name."""
    from ffksm_lite.rig.calibration import load_calibration
    from ffksm_lite.rig.collect import RigSetup, load_camera_model

    if args.port is None or args.calibration is None:
        raise ValueError("a real rig needs --port and --calibration")
    return RigSetup(
        args.port,
        load_calibration(args.calibration),
        args.camera,
        load_camera_model(args.camera_model) if args.camera_model else None,
        frame_transform_of(args),
    )


def add_servo_arguments(p: argparse.ArgumentParser) -> None:
    """The servo verb's own verbs (scan, read, move, set-id, calibrate) and their options."""
    verbs = p.add_subparsers(dest="servo_verb", required=True, metavar="SERVO_VERB", help="what to do on the bus")

    def common(q):
        q.add_argument("--port", required=True, help="serial device or pyserial URL (emulated://arm2 for the emulator)")
        q.add_argument("--timeout-ms", type=float, default=50.0, help="wait for a reply this long (default 50 ms)")
        q.add_argument(
            "--retries", type=int, default=3, help="retries after a lost or bad reply (scan: of its first pass) (default 3)"
        )

    q = verbs.add_parser("scan", help="list the servo ids that answer")
    common(q)
    q.add_argument(
        "--miss-chance",
        type=float,
        default=1e-3,
        help="ask a silent id again until a servo there would be missed with at most this probability, given the share "
        "of replies the bus loses (default 0.001)",
    )
    q.add_argument(
        "--max-id",
        type=int,
        default=253,
        choices=range(254),
        metavar="0..253",
        help="scan ids 0..this (default 253; 254 is the broadcast id, which every servo answers)",
    )
    q = verbs.add_parser("read", help="position, voltage, temperature and torque of servos")
    common(q)
    q.add_argument("--id", type=int, nargs="+", default=[1, 2, 3, 4], help="servo ids (default 1 2 3 4)")
    q.add_argument("--calibration", type=Path, default=None, help="a calibration file: also print joint angles (default: none)")
    q = verbs.add_parser("move", help="move one servo, in ticks or (with a calibration) in degrees")
    common(q)
    q.add_argument("--id", type=int, required=True, help="the servo to move")
    g = q.add_mutually_exclusive_group(required=True)
    g.add_argument("--ticks", type=int, help="target position 0..1000 (no default: this or --deg)")
    g.add_argument(
        "--deg", type=float, help="target joint angle (needs --calibration; its limits are enforced; no default: this or --ticks)"
    )
    q.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="a calibration file: degrees, and the joint's limits enforced (default: none)",
    )
    q.add_argument("--time-ms", type=int, default=1000, help="duration of the move (default 1000 ms)")
    q.add_argument("--hold", action="store_true", help="keep the torque on afterwards (default: released)")
    q = verbs.add_parser("set-id", help="give a servo a new id (refused if another servo answers to it)")
    common(q)
    q.add_argument("--id", type=int, required=True, help="the servo's id now (254, the broadcast id: the only servo on the bus)")
    q.add_argument("--new-id", type=int, required=True, help="the id it gets")
    q = verbs.add_parser("calibrate", help="record each joint's zero (ticks), sign and limits into a calibration file")
    common(q)
    q.add_argument("--out", type=Path, required=True, help="calibration file to write")
    q.add_argument("--id", type=int, nargs=4, default=[1, 2, 3, 4], help="servo ids of joints 0..3 (default 1 2 3 4)")
    q.add_argument(
        "--sign", type=int, nargs=4, default=[1, -1, -1, -1], help="+1/-1 per joint (default: the paper's, 1 -1 -1 -1)"
    )
    q.add_argument("--joint-names", nargs=4, default=None, help="joint names (default: the book arm's)")
    q.add_argument(
        "--limits-deg", type=float, nargs=2, default=[-90.0, 90.0], help="every joint's limits (default: the paper's -90 90)"
    )
    q.add_argument(
        "--ticks-per-deg",
        type=float,
        default=1000.0 / 240.0,
        help="servo scale (default the LX datasheet's 1000 ticks over 240 deg; the paper's nominal 500+-380 = +-90 deg is 4.222)",
    )
    q.add_argument("--yes", action="store_true", help="do not wait for Enter (the arm already stands at zero; default: wait)")


def _bus(args):
    from ffksm_lite.rig.bus import BusConfig, LXBus

    return LXBus(args.port, BusConfig(timeout_s=args.timeout_ms / 1000.0, retries=args.retries))  # checked before the port opens


def _set_id(bus, servo_id: int, new_id: int) -> str:
    """Give the servo ``servo_id`` (the broadcast id: the only servo on the bus) the id ``new_id``,
    refusing an id another servo answers to, and reading the new id back."""
    from ffksm_lite.rig.bus import ServoBusError
    from ffksm_lite.rig.protocol import BROADCAST_ID

    if not 0 <= new_id < BROADCAST_ID:
        raise ValueError(f"--new-id {new_id}: a servo id is 0..{BROADCAST_ID - 1}")
    try:
        source = bus.read_id(servo_id)
    except ServoBusError as exc:
        if servo_id == BROADCAST_ID:
            raise ValueError(
                f"--id {BROADCAST_ID} (broadcast) needs exactly one servo on the bus, and no clean reply came ({exc.reason}): none "
                "answered, or several answered at once and their replies collided; connect the servo alone, or give its own id"
            ) from None
        raise ValueError(f"--id {servo_id}: no servo answers to it ({exc.reason}); `servo scan` lists the ids that do") from None
    if source == new_id:
        return f"servo {source} already has id {new_id}"
    try:
        other = bus.read_id(new_id)
    except ServoBusError:
        other = None
    if other is not None:
        raise ValueError(
            f"--new-id {new_id}: servo {other} already answers to it on this bus, so two servos would share an id; "
            "choose a free id (`servo scan` lists those taken)"
        )
    bus.write_id(source, new_id)
    time.sleep(0.05)
    try:
        back = bus.read_id(new_id)
    except ServoBusError as exc:
        raise ServoBusError(
            new_id, None, f"the id was written to servo {source} but no servo answers to {new_id} ({exc.reason})"
        ) from None
    if back != new_id:
        raise ServoBusError(new_id, None, f"the id was written to servo {source}, but the servo at {new_id} says it is {back}")
    return f"servo {source} is now servo {new_id} (read back)"


def _release(bus, ids) -> None:
    from ffksm_lite.rig.bus import ServoBusError

    for i in ids:
        try:
            bus.set_torque(i, False)
        except (ServoBusError, OSError):
            pass


def run_servo(args: argparse.Namespace, configs: dict | None = None) -> int:
    """``servo VERB``: see the module docstring."""
    from ffksm_lite.rig.calibration import calibrate_at_zero, load_calibration

    with _bus(args) as bus:
        if args.servo_verb == "scan":
            rep = bus.scan_report(range(0, args.max_id + 1), args.retries, miss_chance=args.miss_chance)
            print(" ".join(map(str, rep.found)) if rep.found else "no servo answered")
            where = ", ".join(f"id {i}: {n}" for i, n in sorted(rep.bad_replies.items()))
            sure = (
                f"the bus lost about {100 * rep.loss:.0f}% of the replies of the servos that answered, so a servo there "
                f"went unseen with probability {rep.miss_chance:.1g}"
                if rep.found
                else "with no servo answering, how many replies the bus loses cannot be told"
            )
            print(
                f"scanned ids 0..{args.max_id}, up to {rep.tries_per_id} tries each: {len(rep.found)} answered, "
                f"{rep.n_bad} bad replies{f' ({where})' if where else ''}; {sure}",
                file=sys.stderr,
            )
            if rep.n_bad:
                print(
                    "error: the bus gave bad replies, so a servo may have been missed: check the wiring, the power and the "
                    "baud rate, or scan again with more --retries",
                    file=sys.stderr,
                )
                return 1
            return 0 if rep.found else 1
        if args.servo_verb == "read":
            cal = {j.servo_id: j for j in load_calibration(args.calibration).joints} if args.calibration else {}
            for i in args.id:
                pos = bus.read_position(i)
                angle = f"  {cal[i].joint} {cal[i].to_deg(pos):+.1f} deg" if i in cal else ""
                print(
                    f"servo {i}: {pos} ticks{angle}  {bus.read_voltage_v(i):.2f} V  {bus.read_temperature_c(i)} C  "
                    f"torque {'on' if bus.torque_on(i) else 'off'}"
                )
            return 0
        if args.servo_verb == "move":
            ticks = args.ticks
            if args.deg is not None and args.calibration is None:
                raise ValueError("--deg needs --calibration (ticks <-> degrees and the joint limits)")
            if args.calibration is not None:
                joint = {j.servo_id: j for j in load_calibration(args.calibration).joints}.get(args.id)
                if joint is None:
                    raise ValueError(f"{args.calibration}: no joint uses servo {args.id}")
                if args.deg is not None:
                    ticks = joint.to_ticks(args.deg)
                else:  # ticks with a calibration: its limits hold too, compared in ticks (--deg rounds to them)
                    lo, hi = sorted((joint.to_ticks(joint.min_deg), joint.to_ticks(joint.max_deg)))
                    if not lo <= ticks <= hi:
                        raise ValueError(
                            f"--ticks {ticks}: joint {joint.joint} is calibrated to {lo}..{hi} ticks "
                            f"({joint.to_deg(ticks):.1f} deg outside its limits [{joint.min_deg:g}, {joint.max_deg:g}] deg; "
                            f"{args.calibration})"
                        )
            try:
                bus.move(args.id, ticks, args.time_ms)
                time.sleep(args.time_ms / 1000.0 + 0.3)
                print(f"servo {args.id}: commanded {ticks} ticks, at {bus.read_position(args.id)} ticks")
            finally:
                if not args.hold:
                    _release(bus, [args.id])
            return 0
        if args.servo_verb == "set-id":
            print(_set_id(bus, args.id, args.new_id))
            return 0
        if args.servo_verb == "calibrate":
            from ffksm_lite.robot.arms import load_robot

            names = args.joint_names or list(load_robot("arm2").joint_names)
            _release(bus, args.id)
            if not args.yes:
                input("torque is off: pose every joint at its zero by hand, then press Enter ")
            cal = calibrate_at_zero(bus, names, args.id, args.sign, args.limits_deg, args.ticks_per_deg)
            centers = [int(j.center_ticks) for j in cal.joints]
            print(f"{cal.save(args.out)}: zero at {centers} ticks, signs {args.sign}")
            return 0
    raise ValueError(f"unknown servo verb {args.servo_verb}")
