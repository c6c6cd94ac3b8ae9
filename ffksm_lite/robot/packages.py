"""Robot descriptions' files as ROS finds them: ``package://`` paths, ``$(find NAME)``, and xacro.

Steps 1 and 2 of reading a published description (:mod:`ffksm_lite.robot.description`):

1. **xacro** sources (``*.xacro``) are expanded without ROS by the ``xacro`` package
   (:func:`expand_xacro`), ``$(find NAME)`` answered by step 2's look-up.
2. **Paths as ROS resolves them** (:class:`PackageFinder`, :func:`resolve_uri`):
   ``package://NAME/rest`` is looked for in the nearest enclosing folder of the file that is the
   package NAME (its ``package.xml`` names it, or the folder is called NAME), then under every
   ``--package-path`` folder, then under ``ROS_PACKAGE_PATH`` (a folder that is the package or holds
   it, searched a few levels deep as ``rospack`` does). ``file://`` and plain paths (relative to the
   file) work too; a file that is not found is reported with every place that was looked at.

Explained in chapter 10 (``notebooks/10_your_own_arm``).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from pathlib import Path

from ffksm_lite.robot.urdf import RobotDescriptionError

__all__ = ["PackageFinder", "resolve_uri", "expand_xacro"]

_SEARCH_DEPTH = 4  # how deep a --package-path / ROS_PACKAGE_PATH folder is searched for packages


def _is_package(folder: Path, name: str) -> bool:
    """Whether ``folder`` is the package ``name``: its package.xml names it, or, without one, the
    folder is called so."""
    if (folder / "package.xml").is_file():
        return _package_name(folder) == name
    return folder.name == name


def _package_name(folder: Path) -> str | None:
    """The name a folder's package.xml gives, or None (no package.xml, or one without a name)."""
    xml = folder / "package.xml"
    if not xml.is_file():
        return None
    try:
        name = ET.parse(xml).getroot().findtext("name")
    except ET.ParseError as exc:
        raise RobotDescriptionError(str(xml), f"malformed XML (line {exc.position[0]}: {exc})") from exc
    return name.strip() if name else None


class PackageFinder:
    """Where the ROS package NAME lies, looked for as ROS does, remembering every place looked at.

    ``start``: the description's folder (its enclosing folders are searched first);
    ``package_paths``: the ``--package-path`` folders; ``ros_package_path``: ``ROS_PACKAGE_PATH``
    (colon-separated). Each of the last two is a package itself or holds packages a few levels down.
    """

    def __init__(self, start: Path, package_paths=(), ros_package_path: str | None = None):
        self.start = Path(start).resolve()
        self.package_paths = tuple(Path(p) for p in package_paths)
        rpp = os.environ.get("ROS_PACKAGE_PATH", "") if ros_package_path is None else ros_package_path
        self.ros_paths = tuple(Path(p) for p in rpp.split(os.pathsep) if p)
        self.found: dict[str, Path] = {}

    def find(self, name: str, source: str) -> Path:
        if name in self.found:
            return self.found[name]
        looked = []
        for folder in (self.start, *self.start.parents):
            looked.append(str(folder))
            if _is_package(folder, name):
                return self.found.setdefault(name, folder)
            if (folder / "package.xml").is_file():
                break  # the file's own package, and it is another: packages do not nest
        for label, roots in (("--package-path", self.package_paths), ("ROS_PACKAGE_PATH", self.ros_paths)):
            for root in roots:
                looked.append(f"{root} ({label})")
                hit = _search_package(root, name)
                if hit is not None:
                    return self.found.setdefault(name, hit)
        if not self.package_paths and not self.ros_paths:
            hint = "; give its folder (or one above it) with --package-path DIR, or set ROS_PACKAGE_PATH"
        else:
            hint = ""
        raise RobotDescriptionError(
            source, f"unknown package {name!r}: no folder is that package (looked in {', '.join(looked)}){hint}"
        )


def _search_package(root: Path, name: str) -> Path | None:
    """The package NAME at or under ``root`` (breadth first, a few levels deep), or None: a folder
    whose package.xml names it first (a colcon workspace's ``build/NAME`` has none), else one
    called NAME without a package.xml; a malformed package.xml is skipped, as rospack does."""
    if not root.is_dir():
        return None
    by_name = None
    level = [root]
    for _ in range(_SEARCH_DEPTH + 1):
        nxt = []
        for folder in level:
            if (folder / "package.xml").is_file():
                try:
                    if _package_name(folder) == name:
                        return folder.resolve()
                except RobotDescriptionError:
                    pass
                if folder != root:
                    continue  # packages do not nest
            elif folder.name == name and by_name is None:
                by_name = folder.resolve()
            try:
                nxt += sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
            except OSError:
                continue
        level = nxt
    return by_name


def resolve_uri(uri: str, base_dir: Path, finder: PackageFinder, source: str, what: str) -> Path:
    """The file a description's ``filename`` points to; every place looked at in the error."""
    if not uri:
        raise RobotDescriptionError(source, f"{what} has an empty filename")
    if uri.startswith("package://"):
        rest = uri[len("package://") :]
        name, _, rel = rest.partition("/")
        if not name or not rel:
            raise RobotDescriptionError(source, f"{what} {uri!r} is not package://PACKAGE/PATH")
        path = finder.find(name, source) / rel
        if not path.is_file():
            raise RobotDescriptionError(
                source, f"{what} {uri!r} not found: package {name!r} is {finder.found[name]}, which has no {rel}"
            )
        return path
    if uri.startswith("file://"):
        path = Path(uri[len("file://") :])
    elif "://" in uri:
        raise RobotDescriptionError(source, f"{what} {uri!r} has a scheme the book cannot read (package:// and file:// can)")
    else:
        path = Path(uri)
    if not path.is_absolute():
        path = base_dir / path
    if not path.is_file():
        raise RobotDescriptionError(source, f"{what} {uri!r} not found (looked at {path})")
    return path


# --- xacro ---------------------------------------------------------------------------------------
@contextmanager
def _xacro_find(finder: PackageFinder, source: str):
    """``$(find NAME)`` answered by ``finder`` while one file is expanded (xacro asks ROS otherwise)."""
    from xacro import substitution_args

    saved = substitution_args._eval_find, substitution_args._eval_dict.get("find")

    def find(name):
        return str(finder.find(name, source))

    substitution_args._eval_find = find
    substitution_args._eval_dict["find"] = find
    try:
        yield
    finally:
        substitution_args._eval_find = saved[0]
        if saved[1] is not None:
            substitution_args._eval_dict["find"] = saved[1]
        else:
            substitution_args._eval_dict.pop("find", None)


def _inner_description_error(exc: BaseException) -> RobotDescriptionError | None:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, RobotDescriptionError):
            return exc
        seen.add(id(exc))
        exc = getattr(exc, "exc", None) or exc.__cause__ or exc.__context__
    return None


def expand_xacro(path: Path, args: dict[str, str], finder: PackageFinder) -> str:
    """The URDF text of the xacro file ``path`` with ``args`` (``NAME:=VALUE`` on xacro's command line)."""
    import xml.parsers.expat

    import xacro

    source = str(path)
    try:
        with _xacro_find(finder, source):
            doc = xacro.process_file(str(path), mappings=dict(args))
    except Exception as exc:  # xacro.XacroException, the errors of the expressions it evaluates, XML errors
        inner = _inner_description_error(exc)
        if inner is not None:  # $(find NAME) of an unknown package: xacro wraps it
            raise inner from exc
        stack = [f for f in (getattr(xacro, "filestack", None) or []) if f]
        where = f" (in {stack[-1]})" if stack and str(stack[-1]) != source else ""
        if isinstance(exc, xml.parsers.expat.ExpatError):
            raise RobotDescriptionError(source, f"malformed XML in a xacro file{where} (line {exc.lineno}: {exc})") from exc
        raise RobotDescriptionError(source, f"xacro error{where}: {' '.join(str(exc).split())}") from exc
    finally:
        if hasattr(xacro, "init_stacks"):
            xacro.init_stacks(None)
    return doc.toprettyxml(indent="  ")
