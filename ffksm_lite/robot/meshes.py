"""The mesh files a robot description names: where each one is, and whether the book can use it.

Both are asked when the description is read (:mod:`ffksm_lite.robot.urdf`), so that a missing,
empty or unscalable mesh is reported then, naming the file, and not after a collection has run.
``fail`` is the reader's error factory: it turns a reason into the error that names the description.

Explained in chapter 10 (``notebooks/10_your_own_arm``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

__all__ = ["check_mesh", "resolve_mesh"]


def check_mesh(path: Path, scale: tuple[float, ...], fail) -> None:
    """A mesh file the simulator and the ground truth can use: it loads as a mesh with faces and a
    finite, non-zero scale (read when the description is, not after a collection)."""
    if not all(np.isfinite(scale)) or min(abs(s) for s in scale) == 0:
        raise fail(f"mesh {path.name} has scale {list(scale)}: every axis needs a finite, non-zero scale")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds for a file that is not a mesh
        raise fail(f"mesh {path} does not load as a mesh ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or not np.all(np.isfinite(mesh.vertices)):
        raise fail(f"mesh {path} holds no triangles the book can use (an empty, broken or non-mesh file)")


def resolve_mesh(fname: str, base_dir: Path | None, what: str, fail) -> Path:
    """The file a ``<mesh filename>`` names (a ``scheme://`` prefix dropped; relative to the
    description's folder), or ``fail(reason)`` raised when it is not there."""
    rel = fname.split("://", 1)[-1]
    path = Path(rel) if Path(rel).is_absolute() or base_dir is None else Path(base_dir) / rel
    if not path.is_file():
        raise fail(f"{what} mesh file {fname!r} not found (looked at {path})")
    return path
