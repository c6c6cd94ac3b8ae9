"""Loading and checking arm descriptions (URDF), and their forward kinematics.

Any URDF is accepted if it is a serial arm with exactly four revolute joints from its root to
the end-effector link, the first a yaw joint (axis along world z at the zero configuration),
the second a pitch joint (axis horizontal) whose axis intersects the first's, and every revolute
joint has limits. What does not fit raises :class:`RobotDescriptionError` with the file and the
reason; pybullet is never asked to load a file that failed these checks.

:class:`RobotModel` is what the rest of the package uses: joint names, limits, the pivot ``J``,
the zero-configuration axes of the first two joints, the visual geometry of each link, and
forward kinematics in numpy (tested against pybullet link poses in ``tests/test_kinematics.py``).

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ffksm_lite.robot.meshes import check_mesh, resolve_mesh
from ffksm_lite.robot.shapes import LinkShape, shape_mesh, shapes_centroid
from ffksm_lite.robot.transforms import make_T, rot_axis, rpy_to_matrix

__all__ = ["RobotDescriptionError", "Joint", "RobotModel", "load_urdf", "parse_urdf", "portable_urdf"]

N_JOINTS = 4
_MESH_FILENAME = re.compile(r'(<mesh\b[^>]*?\bfilename=")([^"]*)(")')
_PARALLEL_TOL = np.cos(np.radians(1.0))  # axes within 1 degree count as parallel
_INTERSECT_TOL_M = 1e-3


class RobotDescriptionError(ValueError):
    """A robot description that the book cannot use; the message says which file and why."""

    def __init__(self, source: str, reason: str):
        self.source, self.reason = source, reason
        super().__init__(f"{source}: {reason}")


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # 'revolute' or 'fixed' (other kinds are refused)
    parent: str
    child: str
    T_parent_joint: np.ndarray  # (4, 4), the joint origin in the parent link frame
    axis: np.ndarray  # (3,), unit, in the joint frame
    lower_deg: float = 0.0
    upper_deg: float = 0.0
    effort_nm: float = 0.0
    velocity_rad_s: float = 0.0


@dataclass(frozen=True)
class RobotModel:
    """A checked arm description with numpy forward kinematics.

    ``joint_names`` are the four revolute joints in chain order (A0 yaw, A1 pitch, A2, A3).
    ``J_world`` is the intersection of the A0 and A1 axes; ``yaw_axis_world`` and
    ``pitch_axis_world`` are their directions at the zero configuration (robot base at the world
    origin, which is where the simulator puts it).
    """

    name: str
    source: str
    urdf_text: str
    root_link: str
    ee_link: str
    links: dict[str, tuple[LinkShape, ...]]
    joints: tuple[Joint, ...]  # every joint of the tree, in file order
    joint_names: tuple[str, ...]
    limits_deg: np.ndarray  # (4, 2)
    J_world: np.ndarray
    yaw_axis_world: np.ndarray
    pitch_axis_world: np.ndarray
    base_dir: str | None = None  # where relative mesh paths were resolved (None: the text has none)
    # what :func:`ffksm_lite.robot.description.load_description` chose (the arm's joints, the held ones,
    # the limits, the paint, the packages found), and the xacro output it started from; None for
    # a description read as it is
    description: dict | None = None
    expanded_urdf: str | None = None

    @functools.cached_property
    def urdf_sha256(self) -> str:
        """Checksum of the description, independent of where its meshes lie: each mesh
        ``filename`` counts by its file's contents (a text without meshes is hashed as it is).
        Computed once, when first asked (the meshes need not stay where they were)."""
        text = self.urdf_text
        if "<mesh" in text:
            base = Path(self.base_dir) if self.base_dir else None

            def by_content(m: re.Match) -> str:
                path = resolve_mesh(m.group(2), base, "a <mesh>", lambda r: RobotDescriptionError(self.source, r))
                return f"{m.group(1)}sha256:{hashlib.sha256(path.read_bytes()).hexdigest()}{m.group(3)}"

            text = _MESH_FILENAME.sub(by_content, text)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def link_poses(self, q_rad) -> dict[str, np.ndarray]:
        """World pose T_world_link (4, 4) of every link for joint angles ``q_rad`` (4,)."""
        q = np.asarray(q_rad, dtype=float).reshape(-1)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"expected {N_JOINTS} joint angles, got shape {np.shape(q_rad)}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"joint angles must be finite, got {q.tolist()}")
        index = {n: i for i, n in enumerate(self.joint_names)}
        poses = {self.root_link: np.eye(4)}
        for j in _topological(self.joints, self.root_link):
            T = poses[j.parent] @ j.T_parent_joint
            if j.kind == "revolute":
                T = T @ make_T(rot_axis(j.axis, q[index[j.name]]))
            poses[j.child] = T
        return poses

    @property
    def moving_links(self) -> tuple[str, ...]:
        """Links carried by the pitch joint A1: the part of the robot the self-model models.

        The base and whatever turns only with A0 (a turntable) are static in the camera image up
        to symmetry, so the paper's median background absorbs them; they also cannot be written
        as a function of X' and (A2, A3), the self-model's inputs.
        """
        pitch = next(j for j in self.joints if j.name == self.joint_names[1])
        out, frontier = [pitch.child], [pitch.child]
        while frontier:
            parent = frontier.pop()
            for j in self.joints:
                if j.parent == parent:
                    out.append(j.child)
                    frontier.append(j.child)
        return tuple(out)

    def ee_position_world(self, q_rad) -> np.ndarray:
        """Centre of the end-effector link's geometry in the world, (3,) metres."""
        T = self.link_poses(q_rad)[self.ee_link]
        return T[:3, :3] @ self.ee_centroid_link + T[:3, 3]

    def farthest_from_J_m(self, grid_points: int = 19) -> float:
        """How far the moving geometry (:attr:`moving_links`) gets from ``J`` over the joint limits.

        A point the pitch joint carries keeps its distance from J whatever A0 and A1 do (both axes
        pass through J), so the farthest point is found over a ``grid_points`` x ``grid_points``
        grid of (A2, A3) within their limits, on every vertex of the links' shapes.
        """
        vertices = {
            link: np.vstack([shape_mesh(g).vertices for g in self.links[link]])
            for link in self.moving_links
            if self.links.get(link)
        }
        if not vertices:
            raise RobotDescriptionError(self.source, "the links the pitch joint carries have no visual geometry")
        farthest = 0.0
        for a2 in np.linspace(*np.radians(self.limits_deg[2]), grid_points):
            for a3 in np.linspace(*np.radians(self.limits_deg[3]), grid_points):
                poses = self.link_poses([0.0, 0.0, a2, a3])
                for link, v in vertices.items():
                    w = v @ poses[link][:3, :3].T + poses[link][:3, 3]
                    farthest = max(farthest, float(np.linalg.norm(w - self.J_world, axis=1).max()))
        return farthest

    def reach_ball_m(self, margin_fraction: float = 0.05) -> float:
        """Radius (m) of the ball around ``J`` a self-model of this robot covers
        (``ModelConfig.reach_m``): the farthest moving geometry (:meth:`farthest_from_J_m`) plus
        ``margin_fraction`` of it, rounded up to the centimetre. The book's three arms get 0.36 m
        (the constant it replaces)."""
        return math.ceil(self.farthest_from_J_m() * (1.0 + margin_fraction) * 100.0 - 1e-9) / 100.0

    @property
    def ee_centroid_link(self) -> np.ndarray:
        """Volume centroid of the end-effector geometry in its link frame (the origin if none)."""
        geoms = self.links.get(self.ee_link, ())
        return shapes_centroid(geoms) if geoms else np.zeros(3)


def load_urdf(path: str | Path, ee_link: str | None = None) -> RobotModel:
    """Read and check a URDF file. See :func:`parse_urdf`."""
    path = Path(path)
    if not path.exists():
        raise RobotDescriptionError(str(path), "file not found")
    if path.is_dir():
        raise RobotDescriptionError(str(path), "is a folder, expected a .urdf file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise RobotDescriptionError(str(path), f"not a text file ({exc})") from exc
    return parse_urdf(text, source=str(path), ee_link=ee_link, base_dir=path.parent)


def parse_urdf(text: str, source: str = "<urdf>", ee_link: str | None = None, base_dir: Path | None = None) -> RobotModel:
    """Parse URDF text into a :class:`RobotModel`, raising :class:`RobotDescriptionError` on misfit.

    ``ee_link`` defaults to the deepest link of the chain. Mesh paths are resolved against
    ``base_dir`` (``package://`` prefixes are stripped).
    """
    fail = lambda reason: RobotDescriptionError(source, reason)  # noqa: E731
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise fail(f"malformed XML ({exc})") from exc
    if root.tag != "robot":
        raise fail(f"root element is <{root.tag}>, expected <robot>")

    materials = {  # named at the top level, referred to by name in a visual
        m.get("name"): _floats(m.find("color").get("rgba"), 4, f"material {m.get('name')!r} color", fail)
        for m in root.findall("material")
        if m.find("color") is not None
    }
    links: dict[str, tuple[LinkShape, ...]] = {}
    for le in root.findall("link"):
        name = le.get("name")
        if not name:
            raise fail("a <link> has no name")
        if name in links:
            raise fail(f"link {name!r} is defined twice")
        links[name] = tuple(_parse_visual(v, name, base_dir, materials, fail) for v in le.findall("visual"))
    if not links:
        raise fail("no <link> elements")
    for el in root.iter("mesh"):  # collision meshes too: pybullet loads them, and a dataset copies them
        path = resolve_mesh(el.get("filename") or "", base_dir, "a <mesh>", fail)
        check_mesh(path, _floats(el.get("scale"), 3, f"mesh {el.get('filename')!r} scale", fail, (1.0, 1.0, 1.0)), fail)

    joints = tuple(_parse_joint(je, links, fail) for je in root.findall("joint"))
    names = [j.name for j in joints]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # pybullet crashes on such a file (a segfault, not an error)
        raise fail(f"joint {twice[0]!r} is defined twice: joint names must be unique")
    root_link = _check_tree(links, joints, fail)

    if ee_link is None:
        ee_link = _deepest_link(joints, root_link)
    if ee_link not in links:
        raise fail(f"end-effector link {ee_link!r} not found; links are {sorted(links)}")
    chain = _chain_to(joints, root_link, ee_link)
    movable = [j for j in chain if j.kind == "revolute"]
    if len(movable) != N_JOINTS:
        names = [j.name for j in movable]
        raise fail(
            f"expected exactly {N_JOINTS} revolute joints from {root_link!r} to the end effector "
            f"{ee_link!r}, found {len(movable)}: {names}"
        )
    off_chain = [j.name for j in joints if j.kind == "revolute" and j not in chain]
    if off_chain:
        raise fail(f"revolute joints outside the chain to the end effector: {off_chain}")

    model = RobotModel(
        name=root.get("name") or Path(source).stem,
        source=source,
        urdf_text=text,
        root_link=root_link,
        ee_link=ee_link,
        links=links,
        joints=joints,
        joint_names=tuple(j.name for j in movable),
        limits_deg=np.array([[j.lower_deg, j.upper_deg] for j in movable]),
        J_world=np.zeros(3),
        yaw_axis_world=np.zeros(3),
        pitch_axis_world=np.zeros(3),
        base_dir=str(base_dir) if base_dir is not None else None,
    )
    J, yaw_axis, pitch_axis = _check_yaw_pitch(model, movable, fail)
    object.__setattr__(model, "J_world", J)
    object.__setattr__(model, "yaw_axis_world", yaw_axis)
    object.__setattr__(model, "pitch_axis_world", pitch_axis)
    return model


def _floats(text: str | None, n: int, what: str, fail, default=None) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise fail(f"{what} is missing")
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError as exc:
        raise fail(f"{what}: not numbers ({text!r})") from exc
    if len(vals) != n or not all(np.isfinite(vals)):
        raise fail(f"{what}: expected {n} finite numbers, got {text!r}")
    return vals


def _origin(elem, what: str, fail) -> np.ndarray:
    o = elem.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz"), 3, f"{what} origin xyz", fail, (0.0, 0.0, 0.0))
    rpy = _floats(o.get("rpy"), 3, f"{what} origin rpy", fail, (0.0, 0.0, 0.0))
    return make_T(rpy_to_matrix(rpy), xyz)


def _parse_visual(v, link: str, base_dir: Path | None, materials: dict, fail) -> LinkShape:
    what = f"link {link!r} visual"
    g = v.find("geometry")
    if g is None or len(g) == 0:
        raise fail(f"{what} has no geometry")
    shape = g[0]
    rgba = (0.5, 0.5, 0.5, 1.0)
    mat = v.find("material")
    if mat is not None and mat.find("color") is not None:
        rgba = _floats(mat.find("color").get("rgba"), 4, f"{what} color", fail)
    elif mat is not None and mat.get("name") in materials:
        rgba = materials[mat.get("name")]
    T = _origin(v, what, fail)
    if shape.tag == "box":
        return LinkShape("box", _floats(shape.get("size"), 3, f"{what} box size", fail), T, rgba)
    if shape.tag == "cylinder":
        r = _floats(shape.get("radius"), 1, f"{what} cylinder radius", fail)
        h = _floats(shape.get("length"), 1, f"{what} cylinder length", fail)
        return LinkShape("cylinder", r + h, T, rgba)
    if shape.tag == "sphere":
        return LinkShape("sphere", _floats(shape.get("radius"), 1, f"{what} sphere radius", fail), T, rgba)
    if shape.tag == "mesh":
        fname = shape.get("filename")
        if not fname:
            raise fail(f"{what} mesh has no filename")
        path = resolve_mesh(fname, base_dir, what, fail)
        scale = _floats(shape.get("scale"), 3, f"{what} mesh scale", fail, (1.0, 1.0, 1.0))
        return LinkShape("mesh", scale, T, rgba, mesh_path=str(path))
    raise fail(f"{what}: unsupported geometry <{shape.tag}>")


def portable_urdf(robot: RobotModel, dest_dir: str | Path) -> tuple[str, list[str]]:
    """The robot's URDF with every mesh it uses (visual and collision) copied into
    ``dest_dir/meshes/`` and its ``filename`` pointing there, relative to ``dest_dir``.

    Returns (the URDF text, the copied files relative to ``dest_dir``). A description without
    meshes comes back unchanged (its text, and so its checksum, is the same).
    """
    root = ET.fromstring(robot.urdf_text)
    meshes = list(root.iter("mesh"))
    if not meshes:
        return robot.urdf_text, []
    fail = lambda reason: RobotDescriptionError(robot.source, reason)  # noqa: E731
    base = Path(robot.base_dir) if robot.base_dir else None
    dest_dir = Path(dest_dir)
    copied: dict[Path, str] = {}
    for el in meshes:
        src = resolve_mesh(el.get("filename") or "", base, "a <mesh>", fail).resolve()
        if src not in copied:
            rel = f"meshes/{len(copied):02d}_{src.name}"
            (dest_dir / "meshes").mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dest_dir / rel)
            copied[src] = rel
        el.set("filename", copied[src])
    return ET.tostring(root, encoding="unicode") + "\n", list(copied.values())


def _check_tree(links: dict, joints, fail) -> str:
    """The root link of a tree of ``links`` joined by ``joints``; refuses anything else in one line:
    a link with two parent joints, a cycle, more than one root, links no joint reaches."""
    parents: dict[str, list[str]] = {}
    for j in joints:
        parents.setdefault(j.child, []).append(j.name)
    twice = {c: names for c, names in parents.items() if len(names) > 1}
    if twice:
        c, names = next(iter(twice.items()))
        raise fail(
            f"link {c!r} is the child of {len(names)} joints ({', '.join(map(repr, names))}); a robot description "
            "must be a tree, every link with at most one parent joint"
        )
    self_loops = [j.name for j in joints if j.parent == j.child]
    if self_loops:
        raise fail(f"joint {self_loops[0]!r} joins link {next(j.parent for j in joints if j.name == self_loops[0])!r} to itself")
    roots = [n for n in links if n not in parents]
    if len(roots) != 1:
        raise fail(f"expected one root link, found {roots or 'none (the joints form a cycle)'}")
    reached, frontier = {roots[0]}, [roots[0]]
    by_parent: dict[str, list[str]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j.child)
    while frontier:
        for c in by_parent.get(frontier.pop(), []):
            if c not in reached:
                reached.add(c)
                frontier.append(c)
    cut_off = sorted(set(links) - reached)
    if cut_off:
        raise fail(f"links {cut_off} are not reachable from the root link {roots[0]!r}: the joints form a cycle among them")
    return roots[0]


def _parse_joint(je, links, fail) -> Joint:
    name = je.get("name") or "<unnamed>"
    kind = je.get("type")
    what = f"joint {name!r}"
    if kind not in ("revolute", "fixed"):
        raise fail(f"{what} has type {kind!r}; only revolute (with limits) and fixed joints are supported")
    parent, child = je.find("parent"), je.find("child")
    if parent is None or child is None:
        raise fail(f"{what} needs <parent> and <child>")
    p, c = parent.get("link"), child.get("link")
    for ln in (p, c):
        if ln not in links:
            raise fail(f"{what} refers to unknown link {ln!r}")
    T = _origin(je, what, fail)
    if kind == "fixed":
        return Joint(name, kind, p, c, T, np.array([0.0, 0.0, 1.0]))
    ax_el = je.find("axis")
    axis = np.array(_floats(ax_el.get("xyz") if ax_el is not None else None, 3, f"{what} axis", fail, (1.0, 0.0, 0.0)))
    if np.linalg.norm(axis) < 1e-9:
        raise fail(f"{what} has a zero axis")
    lim = je.find("limit")
    if lim is None or lim.get("lower") is None or lim.get("upper") is None:
        raise fail(f"{what} has no <limit lower=... upper=...>; every revolute joint needs limits")
    lower = _floats(lim.get("lower"), 1, f"{what} lower limit", fail)[0]
    upper = _floats(lim.get("upper"), 1, f"{what} upper limit", fail)[0]
    if not lower < upper:
        raise fail(f"{what} has lower limit {lower} >= upper limit {upper}")
    effort = _floats(lim.get("effort"), 1, f"{what} effort", fail, (2.45,))[0]
    velocity = _floats(lim.get("velocity"), 1, f"{what} velocity", fail, (5.2,))[0]
    return Joint(
        name, kind, p, c, T, axis / np.linalg.norm(axis), float(np.degrees(lower)), float(np.degrees(upper)), effort, velocity
    )


def _topological(joints, root_link):
    by_parent: dict[str, list[Joint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    order, stack = [], [root_link]
    while stack:
        link = stack.pop()
        for j in by_parent.get(link, []):
            order.append(j)
            stack.append(j.child)
    return order


def _chain_to(joints, root_link, link):
    by_child = {j.child: j for j in joints}
    chain = []
    while link != root_link:
        j = by_child[link]
        chain.append(j)
        link = j.parent
    return chain[::-1]


def _deepest_link(joints, root_link):
    depth = {root_link: 0}
    for j in _topological(joints, root_link):
        depth[j.child] = depth[j.parent] + 1
    return max(depth, key=lambda n: (depth[n], n))


def _check_yaw_pitch(model: RobotModel, movable, fail):
    """Find J and the first two axes at zero; refuse arms whose base is not yaw + pitch."""
    poses = model.link_poses(np.zeros(N_JOINTS))
    lines = []
    for j in movable[:2]:
        T = poses[j.parent] @ j.T_parent_joint
        lines.append((T[:3, 3], T[:3, :3] @ j.axis))
    (p0, a0), (p1, a1) = lines
    if abs(a0[2]) < _PARALLEL_TOL:
        raise fail(
            f"first revolute joint {movable[0].name!r} is not a yaw joint: its axis {np.round(a0, 3).tolist()} "
            "is not vertical (world z) at the zero configuration"
        )
    if abs(a1[2]) > np.sqrt(1 - _PARALLEL_TOL**2):
        raise fail(
            f"second revolute joint {movable[1].name!r} is not a pitch joint: its axis {np.round(a1, 3).tolist()} "
            "is not horizontal at the zero configuration"
        )
    # Closest points of the two axis lines p0 + s a0 and p1 + t a1 (they are not parallel here).
    w = p0 - p1
    b = a0 @ a1
    d, e = a0 @ w, a1 @ w
    denom = 1.0 - b * b
    s = (b * e - d) / denom
    t = (e - b * d) / denom
    c0, c1 = p0 + s * a0, p1 + t * a1
    gap = np.linalg.norm(c0 - c1)
    if gap > _INTERSECT_TOL_M:
        raise fail(
            f"the axes of {movable[0].name!r} (yaw) and {movable[1].name!r} (pitch) do not intersect: "
            f"they pass {gap * 1000:.1f} mm apart (tolerance {_INTERSECT_TOL_M * 1000:.0f} mm)"
        )
    return (c0 + c1) / 2, a0, a1
