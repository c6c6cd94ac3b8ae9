"""Robot descriptions as they are published: xacro sources, ``package://`` meshes, grippers.

A researcher brings the arm on their desk the way robot descriptions are released: a ROS
description package (``package.xml``, ``urdf/`` with xacro sources and macros, ``meshes/`` in
millimetres with ``scale="0.001 0.001 0.001"``), continuous joints, a gripper on more joints.
:func:`load_description` turns such a file into the strict four-joint description the book works
with (:func:`ffksm_lite.robot.urdf.parse_urdf`), in five steps, each refusing what does not fit with one
message naming the file and what is wrong, before anything is written anywhere:

1. **xacro** sources (``*.xacro``) are expanded without ROS by the ``xacro`` package, with the
   ``--xacro-arg NAME=VALUE`` arguments; ``$(find NAME)`` is answered by step 2's look-up
   (steps 1 and 2 are :mod:`ffksm_lite.robot.packages`').
2. **Paths as ROS resolves them.** ``package://NAME/rest`` is looked for in the nearest enclosing
   folder of the file that is the package NAME (its ``package.xml`` names it, or the folder is
   called NAME), then under every ``--package-path`` folder, then under ``ROS_PACKAGE_PATH``
   (a folder that is the package or holds it, searched a few levels deep as ``rospack`` does).
   ``file://`` and plain paths (relative to the file) work too; a mesh that is not found is
   reported with every place that was looked at. Meshes are STL, OBJ or DAE with their ``<scale>``.
3. **Which joints are the arm**: by default the first four movable joints met walking from the
   root (depth first, in file order); ``joints`` names them. They must lie on one chain and turn
   (a prismatic joint cannot be one of them). Every other movable joint (gripper fingers,
   a prismatic slide, a continuous wrist) is **held**: at ``hold`` (degrees for a turning joint,
   metres for a prismatic one), by default zero clipped to its limits.
4. **Babbling limits**: each arm joint's limits intersected with ``limits_deg`` (default the
   paper's -90..+90); a continuous joint takes ``limits_deg`` itself.
5. **Painted as the paper paints its arm** (``paint="paper"``, the default): the static parts
   grey, everything the pitch joint carries black, the end-effector link blue, textures off;
   ``paint="keep"`` keeps the description's own colours.

The result is written out as a normalised URDF, which is what the simulator loads and the dataset
stores (``robot.urdf``): the held joints are fixed joints whose origin includes the held motion,
the arm's joints are revolute with the babbling limits, meshes are absolute paths, and a link
without ``<inertial>`` (a frame such as ``tool0``) weighs 1 g (pybullet would make it 1 kg,
more than a desk arm's servos lift). What was chosen
is recorded in :attr:`RobotModel.description` (and so in a dataset's manifest), with the expanded
source (``expanded_urdf``) kept beside it.

The hand-written reader stays (rather than a general URDF library such as yourdfpy): it reads what
the book needs (links' visuals, the joint tree) and refuses anything it cannot use with the file,
the line for XML errors and the element at fault, where a general library logs and goes on
(a missing mesh, an unknown joint type); the simulator's own loader (pybullet) checks the same file
again. The README's decisions say so.

Explained in chapter 10 (``notebooks/10_your_own_arm``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ffksm_lite.robot.packages import PackageFinder, expand_xacro, resolve_uri
from ffksm_lite.robot.transforms import make_T, matrix_to_rpy, rot_axis, rpy_to_matrix
from ffksm_lite.robot.urdf import N_JOINTS, RobotDescriptionError, RobotModel, _check_tree, parse_urdf

__all__ = ["DescriptionOptions", "PAINT_CHOICES", "load_description", "parse_assignments"]

PAINT_CHOICES = ("paper", "keep")
MESH_SUFFIXES = (".stl", ".obj", ".dae")
_MOVABLE = ("revolute", "continuous", "prismatic")
_KNOWN_JOINT_TYPES = (*_MOVABLE, "fixed")
FRAME_MASS_KG = 0.001  # what a link without <inertial> weighs in the simulator
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_PAPER_COLORS = {  # robots.COLORS_RGBA's grey, black, blue (robots imports this module; a test checks they agree)
    "static": (0.55, 0.55, 0.55, 1.0),
    "moving": (0.06, 0.06, 0.06, 1.0),
    "ee": (0.05, 0.15, 1.0, 1.0),
}
_DEFAULT_EFFORT_NM, _DEFAULT_VELOCITY_RAD_S = "2.45", "5.2"  # the paper's servos (robots.JointSpec's defaults)


@dataclass(frozen=True)
class DescriptionOptions:
    """How to read a published description; every field has a command-line option of ``collect``.

    ``hold`` and ``xacro_args`` are (name, value) pairs; ``hold`` values are degrees for turning
    joints and metres for prismatic ones.
    """

    joints: tuple[str, ...] | None = None
    hold: tuple[tuple[str, float], ...] = ()
    limits_deg: tuple[float, float] = (-90.0, 90.0)
    paint: str = "paper"
    package_paths: tuple[str, ...] = ()
    xacro_args: tuple[tuple[str, str], ...] = ()
    ee_link: str | None = None
    ros_package_path: str | None = field(default=None, compare=False)  # None: the environment's

    def __post_init__(self):
        if self.paint not in PAINT_CHOICES:
            raise ValueError(f"paint must be one of {PAINT_CHOICES}, got {self.paint!r}")
        lo, hi = (float(v) for v in self.limits_deg)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"limits_deg must be two finite numbers LO < HI, got {list(self.limits_deg)}")
        if self.joints is not None and len(self.joints) != N_JOINTS:
            raise ValueError(f"joints names the arm's {N_JOINTS} joints, got {len(self.joints)}: {list(self.joints)}")
        for name, value in self.hold:
            if not math.isfinite(float(value)):
                raise ValueError(f"hold value of {name!r} must be a finite number, got {value!r}")


def parse_assignments(items, what: str, as_float: bool = False) -> tuple[tuple[str, object], ...]:
    """``["a=1", "b=x"]`` -> ``(("a", 1.0), ("b", "x"))``; one clear error for a malformed item."""
    out = []
    for item in items or ():
        name, sep, value = str(item).partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ValueError(f"{what} {item!r}: expected NAME=VALUE")
        if as_float:
            try:
                value = float(value)
            except ValueError as exc:
                raise ValueError(f"{what} {item!r}: {value!r} is not a number") from exc
        out.append((name.strip(), value if as_float else value.strip()))
    names = [n for n, _ in out]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{what} gives {twice[0]!r} twice")
    return tuple(out)


# --- steps 3 to 5 ----------------------------------------------------------------------------------
@dataclass
class _RawJoint:
    elem: ET.Element
    name: str
    kind: str
    parent: str
    child: str
    T: np.ndarray
    axis: np.ndarray
    lower: float | None  # radians or metres, None: none given
    upper: float | None
    mimic: tuple[str, float, float] | None = None  # (leader joint, multiplier, offset in radians or metres)

    @property
    def turns(self) -> bool:
        return self.kind in ("revolute", "continuous")

    def unit(self) -> str:
        return "deg" if self.turns else "m"

    def limits_in_units(self) -> tuple[float, float] | None:
        if self.lower is None or self.upper is None:
            return None
        if self.turns:
            return math.degrees(self.lower), math.degrees(self.upper)
        return self.lower, self.upper


def _floats(text, n, what, fail, default):
    if text is None:
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError as exc:
        raise fail(f"{what}: not numbers ({text!r})") from exc
    if len(vals) != n or not all(map(math.isfinite, vals)):
        raise fail(f"{what}: expected {n} finite numbers, got {text!r}")
    return vals


def _unique_names(root: ET.Element, tag: str, fail) -> None:
    """Refuse a description with two ``tag`` elements of one name (pybullet crashes on one)."""
    names = [e.get("name") for e in root.findall(tag)]
    twice = sorted({n for n in names if n is not None and names.count(n) > 1})
    if twice:
        raise fail(f"{tag} {twice[0]!r} is defined twice: {tag} names must be unique")


def _raw_joints(root: ET.Element, fail) -> list[_RawJoint]:
    _unique_names(root, "link", fail)
    _unique_names(root, "joint", fail)
    links = {le.get("name") for le in root.findall("link")}
    out = []
    for je in root.findall("joint"):
        name = je.get("name") or "<unnamed>"
        kind = je.get("type")
        if kind not in _KNOWN_JOINT_TYPES:
            raise fail(
                f"joint {name!r} has type {kind!r}; the book reads revolute, continuous, prismatic and fixed joints "
                "(an arm stands fixed to the world)"
            )
        p, c = je.find("parent"), je.find("child")
        if p is None or c is None or not p.get("link") or not c.get("link"):
            raise fail(f"joint {name!r} needs <parent link=...> and <child link=...>")
        for ln in (p.get("link"), c.get("link")):
            if ln not in links:
                raise fail(f"joint {name!r} refers to unknown link {ln!r}")
        o = je.find("origin")
        xyz = _floats(o.get("xyz") if o is not None else None, 3, f"joint {name!r} origin xyz", fail, (0.0, 0.0, 0.0))
        rpy = _floats(o.get("rpy") if o is not None else None, 3, f"joint {name!r} origin rpy", fail, (0.0, 0.0, 0.0))
        ax = je.find("axis")
        axis = np.array(_floats(ax.get("xyz") if ax is not None else None, 3, f"joint {name!r} axis", fail, (1.0, 0.0, 0.0)))
        if kind in _MOVABLE and np.linalg.norm(axis) < 1e-9:
            raise fail(f"joint {name!r} has a zero axis")
        lim = je.find("limit")
        lower = upper = None
        if lim is not None and kind in ("revolute", "prismatic"):  # lower and upper default to 0, as urdfdom reads them
            lower = _floats(lim.get("lower"), 1, f"joint {name!r} lower limit", fail, (0.0,))[0]
            upper = _floats(lim.get("upper"), 1, f"joint {name!r} upper limit", fail, (0.0,))[0]
        if kind in ("revolute", "prismatic") and lim is None:
            raise fail(f"joint {name!r} ({kind}) has no <limit>; URDF requires one for {kind} joints")
        if lower is not None and upper is not None and lower > upper:
            raise fail(f"joint {name!r} has lower limit {lower} > upper limit {upper}")
        norm = np.linalg.norm(axis)
        mimic = None
        mi = je.find("mimic")
        if mi is not None and mi.get("joint"):
            mult = _floats(mi.get("multiplier"), 1, f"joint {name!r} mimic multiplier", fail, (1.0,))[0]
            offset = _floats(mi.get("offset"), 1, f"joint {name!r} mimic offset", fail, (0.0,))[0]
            mimic = (mi.get("joint"), mult, offset)
        T = make_T(rpy_to_matrix(rpy), xyz)
        out.append(_RawJoint(je, name, kind, p.get("link"), c.get("link"), T, axis / (norm or 1.0), lower, upper, mimic))
    return out


def _walk_order(joints: list[_RawJoint], root_link: str) -> list[_RawJoint]:
    """Joints depth first from the root link, children in file order."""
    by_parent: dict[str, list[_RawJoint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    order, seen = [], set()

    def visit(link):
        for j in by_parent.get(link, []):
            if j.child in seen:
                continue
            seen.add(j.child)
            order.append(j)
            visit(j.child)

    visit(root_link)
    return order


def _choose_arm(movable: list[_RawJoint], joints: list[_RawJoint], opts: DescriptionOptions, fail) -> list[_RawJoint]:
    names = [j.name for j in movable]
    if opts.joints is None:
        if len(movable) < N_JOINTS:
            raise fail(f"the arm needs {N_JOINTS} movable joints, the description has {len(movable)}: {names}")
        arm = movable[:N_JOINTS]
        how = f"the first {N_JOINTS} movable joints from the root"
    else:
        unknown = [n for n in opts.joints if n not in names]
        if unknown:
            raise fail(f"--joints names {unknown}, which are not movable joints of this description; its movable joints: {names}")
        arm = [next(j for j in movable if j.name == n) for n in opts.joints]
        how = "the joints --joints names"
    prismatic = [j.name for j in arm if j.kind == "prismatic"]
    if prismatic:
        raise fail(
            f"{how} include the prismatic joint {prismatic[0]!r}: the arm's {N_JOINTS} joints must turn; "
            f"name them with --joints (movable joints: {names})"
        )
    by_child = {j.child: j for j in joints}
    for a, b in zip(arm, arm[1:], strict=False):
        link = b.parent  # walk up from b: a must be met (joints between them, fixed or held, may lie there)
        while link in by_child and by_child[link] is not a:
            link = by_child[link].parent
        if link not in by_child:
            raise fail(
                f"{how} ({[j.name for j in arm]}) are not one chain: {b.name!r} does not follow {a.name!r}; "
                f"name the arm's joints in order with --joints (movable joints: {names})"
            )
    return arm


def _holds(movable, arm, opts: DescriptionOptions, fail) -> dict[str, float]:
    """The value (radians or metres) each movable joint outside the arm is held at."""
    arm_names = {j.name for j in arm}
    asked = dict(opts.hold)
    for name in asked:
        if name in arm_names:
            raise fail(f"--hold {name}: {name!r} is one of the arm's joints {sorted(arm_names)}, which babble")
        if name not in {j.name for j in movable}:
            raise fail(f"--hold {name}: no movable joint of that name; movable joints: {[j.name for j in movable]}")
    holds = {}
    leaders = {}
    for j in movable:
        if j.name in arm_names:
            continue
        lim = j.limits_in_units()
        if j.mimic is not None and j.name not in asked:
            leaders[j.name] = j  # follows its leader's held value, below
            continue
        if j.name in asked:
            value = float(asked[j.name])
            if lim is not None and not lim[0] - 1e-9 <= value <= lim[1] + 1e-9:
                raise fail(f"--hold {j.name}={value:g}: outside its limits [{lim[0]:g}, {lim[1]:g}] {j.unit()}")
        else:
            value = 0.0 if lim is None else float(np.clip(0.0, *lim))
        holds[j.name] = math.radians(value) if j.turns else value
    for name, j in leaders.items():  # a mimic joint held where its leader puts it (URDF: leader x multiplier + offset)
        leader, mult, offset = j.mimic
        value_si = mult * holds.get(leader, 0.0) + offset
        lim = (j.lower, j.upper) if j.lower is not None else None
        holds[name] = float(np.clip(value_si, *lim)) if lim is not None else value_si
    return holds


def _babbling_limits(arm, opts: DescriptionOptions, fail) -> dict[str, tuple[float, float]]:
    lo, hi = (float(v) for v in opts.limits_deg)
    out = {}
    for j in arm:
        own = j.limits_in_units()
        a, b = (lo, hi) if own is None else (max(lo, own[0]), min(hi, own[1]))
        if not a < b:
            raise fail(
                f"joint {j.name!r}: its limits [{own[0]:g}, {own[1]:g}] deg and the babbling range [{lo:g}, {hi:g}] deg "
                "do not overlap; choose another range with --limits-deg LO HI"
            )
        out[j.name] = (a, b)
    return out


def _default_ee_link(arm, joints: list[_RawJoint], root: ET.Element) -> str:
    """The deepest link reached from the last arm joint's child through fixed joints (ties: file
    order), preferring one with geometry: the gripper's palm, the tip of the paper's arm."""
    visual = {le.get("name") for le in root.findall("link") if le.find("visual") is not None}
    start = arm[-1].child
    best, frontier = [(0, start)], [(0, start)]
    while frontier:
        depth, link = frontier.pop(0)
        for j in joints:
            if j.parent == link and j.kind == "fixed":
                best.append((depth + 1, j.child))
                frontier.append((depth + 1, j.child))
    with_geometry = [b for b in best if b[1] in visual]
    pool = with_geometry or best
    top = max(d for d, _ in pool)
    return next(n for d, n in pool if d == top)


def _carried_by(joint: _RawJoint, joints: list[_RawJoint]) -> set[str]:
    out, frontier = {joint.child}, [joint.child]
    while frontier:
        link = frontier.pop()
        for j in joints:
            if j.parent == link and j.child not in out:
                out.add(j.child)
                frontier.append(j.child)
    return out


def _set_origin(je: ET.Element, T: np.ndarray) -> None:
    o = je.find("origin")
    if o is None:
        o = ET.SubElement(je, "origin")
    o.set("xyz", " ".join(f"{v:.12g}" for v in T[:3, 3]))
    o.set("rpy", " ".join(f"{v:.12g}" for v in matrix_to_rpy(T[:3, :3])))


def _normalise(root, root_link, joints, arm, holds, limits, ee_link, opts, base_dir, finder, source) -> tuple[str, list[str]]:
    """The strict URDF text (see the module docstring) and the mesh files it uses."""
    arm_names = {j.name for j in arm}
    for j in joints:
        je = j.elem
        for m in je.findall("mimic"):
            je.remove(m)
        if j.name in arm_names:
            je.set("type", "revolute")
            lim = je.find("limit")
            if lim is None:
                lim = ET.SubElement(je, "limit")
            lo, hi = limits[j.name]
            lim.set("lower", f"{math.radians(lo):.17g}")
            lim.set("upper", f"{math.radians(hi):.17g}")
            lim.set("effort", lim.get("effort") or _DEFAULT_EFFORT_NM)
            lim.set("velocity", lim.get("velocity") or _DEFAULT_VELOCITY_RAD_S)
        elif j.name in holds:
            q = holds[j.name]
            motion = make_T(rot_axis(j.axis, q)) if j.turns else make_T(None, j.axis * q)
            je.set("type", "fixed")
            _set_origin(je, j.T @ motion)
            for tag in ("axis", "limit", "dynamics", "safety_controller", "calibration"):
                for el in je.findall(tag):
                    je.remove(el)
    for le in root.findall("link"):
        if le.find("inertial") is None and le.get("name") != root_link:
            # a frame such as tool0: pybullet would make it 1 kg, more than a desk arm's servos lift
            inertial = ET.SubElement(le, "inertial")
            ET.SubElement(inertial, "mass", {"value": f"{FRAME_MASS_KG:g}"})
            ET.SubElement(inertial, "inertia", {k: "1e-9" if k[1] == k[2] else "0" for k in _INERTIA_KEYS})
    meshes = []
    for le in root.findall("link"):
        for part in ("visual", "collision"):
            for mesh in le.findall(f"{part}/geometry/mesh"):
                what = f"link {le.get('name')!r} {part} mesh"
                path = resolve_uri(mesh.get("filename") or "", base_dir, finder, source, what)
                if path.suffix.lower() not in MESH_SUFFIXES:
                    raise RobotDescriptionError(
                        source, f"{what} {path}: format {path.suffix!r}; the book reads STL, OBJ and DAE meshes"
                    )
                mesh.set("filename", str(path.resolve()))
                meshes.append(str(path.resolve()))
    if opts.paint == "paper":
        pitch_carried = _carried_by(arm[1], joints)
        for le in root.findall("link"):
            name = le.get("name")
            part = "ee" if name == ee_link else "moving" if name in pitch_carried else "static"
            for v in le.findall("visual"):
                for mat in v.findall("material"):
                    v.remove(mat)
                mat = ET.SubElement(v, "material", {"name": f"ffksm_{part}"})
                ET.SubElement(mat, "color", {"rgba": " ".join(f"{c:g}" for c in _PAPER_COLORS[part])})
        for mat in root.findall("material"):  # top-level named materials (and their textures) are unused now
            root.remove(mat)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="unicode") + "\n", meshes


def load_description(path: str | Path, options: DescriptionOptions | None = None) -> RobotModel:
    """Read a published robot description (URDF or xacro) into the book's strict four-joint robot.

    See the module docstring for the steps; raises :class:`RobotDescriptionError` naming the file.
    """
    opts = options or DescriptionOptions()
    path = Path(path)
    source = str(path)
    fail = lambda reason: RobotDescriptionError(source, reason)  # noqa: E731
    if not path.exists():
        raise fail("file not found")
    if path.is_dir():
        raise fail("is a folder, expected a .urdf or .xacro file")
    try:
        raw_text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise fail(f"not a text file ({exc})") from exc
    finder = PackageFinder(path.parent, opts.package_paths, opts.ros_package_path)
    is_xacro = path.name.endswith(".xacro") or "xmlns:xacro" in raw_text
    if opts.xacro_args and not is_xacro:
        raise fail(f"--xacro-arg given ({dict(opts.xacro_args)}) but this is not a xacro file")
    text = expand_xacro(path, dict(opts.xacro_args), finder) if is_xacro else raw_text
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise fail(f"malformed XML (line {exc.position[0]}, column {exc.position[1]}: {exc})") from exc
    if root.tag != "robot":
        raise fail(f"root element is <{root.tag}>, expected <robot>")
    joints = _raw_joints(root, fail)
    links = [le.get("name") for le in root.findall("link")]
    if not links:
        raise fail("no <link> elements")
    root_link = _check_tree(dict.fromkeys(links, ()), joints, fail)  # one parent per link, no cycle
    movable = [j for j in _walk_order(joints, root_link) if j.kind in _MOVABLE]
    arm = _choose_arm(movable, joints, opts, fail)
    holds = _holds(movable, arm, opts, fail)
    limits = _babbling_limits(arm, opts, fail)
    ee_link = opts.ee_link or _default_ee_link(arm, joints, root)
    if ee_link not in _carried_by(arm[-1], joints):
        known = sorted(_carried_by(arm[-1], joints))
        raise fail(
            f"end-effector link {ee_link!r} is not carried by the arm's last joint {arm[-1].name!r}; links it carries: {known}"
        )
    strict_text, meshes = _normalise(root, root_link, joints, arm, holds, limits, ee_link, opts, path.parent, finder, source)
    record = {
        "source": source,
        "source_sha256": hashlib.sha256(raw_text.encode("utf-8")).hexdigest(),
        "xacro": is_xacro,
        "xacro_args": dict(opts.xacro_args),
        "arm_joints": [j.name for j in arm],
        "arm_joint_types": {j.name: j.kind for j in arm},
        "babbling_limits_deg": {k: list(v) for k, v in limits.items()},
        "held": {
            j.name: {"type": j.kind, "value": math.degrees(holds[j.name]) if j.turns else holds[j.name], "unit": j.unit()}
            for j in movable
            if j.name in holds
        },
        "paint": opts.paint,
        "packages": {k: str(v) for k, v in finder.found.items()},
        "meshes": len(meshes),
    }
    try:
        robot = parse_urdf(strict_text, source=source, ee_link=ee_link)
    except RobotDescriptionError as exc:
        if not any(w in exc.reason for w in ("yaw joint", "pitch joint", "do not intersect")):
            raise fail(exc.reason) from exc
        how = "named by --joints" if opts.joints else f"the first {N_JOINTS} movable joints from the root"
        raise fail(
            f"{exc.reason} (the arm's joints looked at: {[j.name for j in arm]}, {how}; choose others with --joints)"
        ) from exc
    return dataclasses.replace(robot, description=record, expanded_urdf=text if is_xacro else None)
