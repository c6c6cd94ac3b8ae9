"""A family of damaged arms, generated from any robot description: every painted link that carries
a joint bent at its far end, in the plane its joint turns in and out of it, by several angles,
shortened by several lengths, and one undamaged control.

A damage moves the mount of the joint that a link carries (the link's far end): with ``T_L_m``
that joint's origin in the link's frame, translation ``t`` (the link's length vector from its own
joint to the next) and rotation ``R_o``,

* **in-plane bend** by theta: ``T_L_m' = Trans(t) Rot(a, theta) R_o``, ``a`` the axis of the joint
  that moves the link, expressed in the link's frame (the arm's bend stays in the plane that joint
  turns it in; where the next joint's axis is parallel to ``a`` it is an offset of that joint's zero);
* **out-of-plane bend** by theta: the same about ``b = a x t / |a x t|`` (the book's Arm 3 is such a
  bend of the forearm, at mid-length rather than at its end);
* **shortening** by s metres: ``T_L_m' = Trans(t - s t / |t|) R_o``: everything beyond the link
  slides back along it (the link's own solids stay, so the far body overlaps the link's tip).

Everything beyond the mount moves rigidly with it; the links before it do not change. The
damaged description is written back as URDF text and parsed again, so the simulator renders and
the forward kinematics follow the damaged arm exactly. Signs follow the right-hand rule about
``a`` and ``b``.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ffksm_lite.config import option
from ffksm_lite.robot.transforms import matrix_to_rpy, rot_axis
from ffksm_lite.robot.urdf import RobotDescriptionError, RobotModel, parse_urdf

__all__ = ["Damage", "FamilyConfig", "damageable_links", "damage_family", "damaged_robot"]

Kind = Literal["none", "bend_in_plane", "bend_out_of_plane", "shorten"]


@dataclass(frozen=True)
class Damage:
    """One case of the family: ``kind`` of damage to ``link`` at the mount of ``joint`` (its far end),
    by ``amount`` (degrees for a bend, signed; metres for a shortening). The control has kind "none"."""

    kind: Kind = "none"
    link: str | None = None
    joint: str | None = None
    amount: float = 0.0

    def __post_init__(self):
        if self.kind == "none":
            if self.link is not None or self.joint is not None or self.amount != 0.0:
                raise ValueError(f"the undamaged control names no link, joint or amount, got {self}")
            return
        if self.kind not in ("bend_in_plane", "bend_out_of_plane", "shorten"):
            raise ValueError(f"damage kind must be none, bend_in_plane, bend_out_of_plane or shorten, got {self.kind!r}")
        if not self.link or not self.joint:
            raise ValueError(f"a {self.kind} names the damaged link and the joint it carries, got {self}")
        if not math.isfinite(self.amount) or self.amount == 0.0 or (self.kind == "shorten" and self.amount < 0):
            raise ValueError(f"a {self.kind} needs a finite, non-zero amount (a shortening a positive length), got {self.amount}")

    @property
    def name(self) -> str:
        """A file-safe name: ``undamaged``, ``forearm_bend_out_of_plane+20deg``, ``forearm_shorten10mm``."""
        if self.kind == "none":
            return "undamaged"
        if self.kind == "shorten":
            return f"{self.link}_shorten{1000 * self.amount:g}mm"
        return f"{self.link}_{self.kind}{self.amount:+g}deg"

    @property
    def damaged_link(self) -> str:
        """The link a localiser must name: the damaged one, or ``none`` for the control."""
        return self.link or "none"

    def to_dict(self) -> dict:
        return {"name": self.name, **dataclasses.asdict(self)}


@dataclass(frozen=True)
class FamilyConfig:
    """Which damages the family holds, for each damageable link (:func:`damageable_links`)."""

    bends_deg: tuple[float, ...] = option((10.0, 20.0, 30.0), "bend angles, each applied with both signs, in and out of plane")
    shortenings_m: tuple[float, ...] = option((0.01, 0.02), "shortenings of each link, metres")

    def __post_init__(self):
        bad = [b for b in self.bends_deg if not (math.isfinite(b) and 0 < b < 90)]
        bad += [s for s in self.shortenings_m if not (math.isfinite(s) and s > 0)]
        if bad or not (self.bends_deg or self.shortenings_m):
            raise ValueError(
                f"bends must lie in (0, 90) degrees and shortenings be positive lengths, at least one of either; "
                f"got bends_deg={tuple(self.bends_deg)}, shortenings_m={tuple(self.shortenings_m)}"
            )


def damageable_links(robot: RobotModel) -> list[tuple[str, str]]:
    """``(link, joint)`` pairs, in chain order: each painted (moving) link that carries a joint, and
    that joint. The last link carries none and is damaged through the link before it. A link that
    carries several (a palm with fingers and a tool frame) is bent where it carries the one towards
    the end effector, or the first where none leads there. A link fixed to the one before it (a
    palm on a wrist) is part of that link's body, damaged through it: it has no joint of its own
    to bend in the plane of."""
    moving = {j.child for j in robot.joints if j.kind == "revolute" and j.child in set(robot.moving_links)}
    by_child = {j.child: j for j in robot.joints}
    towards_ee, link = set(), robot.ee_link
    while link in by_child:
        towards_ee.add(by_child[link].name)
        link = by_child[link].parent
    chosen: dict[str, str] = {}
    for j in robot.joints:
        if j.parent in moving and j.child in robot.moving_links and (j.parent not in chosen or j.name in towards_ee):
            chosen[j.parent] = j.name
    return list(chosen.items())


def damage_family(robot: RobotModel, config: FamilyConfig | None = None) -> list[Damage]:
    """The undamaged control, then for each damageable link its bends (in plane, out of plane, each
    angle with both signs) and shortenings. A shortening is skipped where it would leave the link
    no length (the next joint closer than the shortening)."""
    cfg = config or FamilyConfig()
    joints = {j.name: j for j in robot.joints}
    cases = [Damage()]
    for link, joint in damageable_links(robot):
        for kind in ("bend_in_plane", "bend_out_of_plane"):
            cases += [Damage(kind, link, joint, s * b) for b in cfg.bends_deg for s in (1.0, -1.0)]
        length = float(np.linalg.norm(joints[joint].T_parent_joint[:3, 3]))
        cases += [Damage("shorten", link, joint, s) for s in cfg.shortenings_m if s < length]
    return cases


def _mount_axes(robot: RobotModel, link: str, joint: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The in-plane axis ``a``, the out-of-plane axis ``b`` and the length vector ``t`` of ``link``
    (its frame) at the mount of ``joint``."""
    moved_by = [j for j in robot.joints if j.child == link and j.kind == "revolute"]
    carried = next(j for j in robot.joints if j.name == joint)
    t = carried.T_parent_joint[:3, 3]
    if not moved_by:
        raise RobotDescriptionError(robot.source, f"link {link!r} is moved by no revolute joint: no plane to bend it in")
    a = moved_by[0].axis / np.linalg.norm(moved_by[0].axis)
    b = np.cross(a, t)
    if np.linalg.norm(b) < 1e-9:  # the link lies along its own axis: any perpendicular will do
        b = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    return a, b / np.linalg.norm(b), t


def damaged_robot(robot: RobotModel, damage: Damage) -> RobotModel:
    """``robot`` with ``damage`` applied to its description (the module docstring), parsed again:
    the same links, solids and joints, one joint mount moved. The control returns ``robot``."""
    if damage.kind == "none":
        return robot
    pairs = dict(damageable_links(robot))
    if pairs.get(damage.link) != damage.joint:
        raise ValueError(
            f"{robot.name}: {damage.name} names link {damage.link!r} carrying joint {damage.joint!r}; "
            f"the damageable links and their joints are {pairs}"
        )
    a, b, t = _mount_axes(robot, damage.link, damage.joint)
    carried = next(j for j in robot.joints if j.name == damage.joint)
    R, xyz = carried.T_parent_joint[:3, :3], t
    if damage.kind == "shorten":
        xyz = t - damage.amount * t / np.linalg.norm(t)
    else:
        R = rot_axis(a if damage.kind == "bend_in_plane" else b, math.radians(damage.amount)) @ R
    root = ET.fromstring(robot.urdf_text)
    elem = next(je for je in root.findall("joint") if je.get("name") == damage.joint)
    origin = elem.find("origin")
    if origin is None:
        origin = ET.SubElement(elem, "origin")
    origin.set("xyz", " ".join(f"{v:.12g}" for v in xyz))
    origin.set("rpy", " ".join(f"{v:.12g}" for v in matrix_to_rpy(R)))
    text = ET.tostring(root, encoding="unicode")
    base = Path(robot.base_dir) if robot.base_dir else None
    parsed = parse_urdf(text, f"{robot.source} [{damage.name}]", ee_link=robot.ee_link, base_dir=base)
    record = {**(robot.description or {}), "damage": damage.to_dict()}
    return dataclasses.replace(parsed, name=f"{robot.name}_{damage.name}", description=record)
