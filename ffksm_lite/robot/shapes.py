"""The visual shapes of a robot's links: boxes, cylinders, spheres and meshes, in their link frames.

What a URDF's ``<visual>`` describes (:mod:`ffksm_lite.robot.urdf` reads it) and what the ground truth of
the body is built from (:mod:`ffksm_lite.robot.body`): one :class:`LinkShape` per visual, its trimesh,
its volume and centroid (the end effector's centre, chapter 5's forward kinematics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

__all__ = ["LinkShape", "shape_mesh", "shapes_centroid"]


@dataclass(frozen=True)
class LinkShape:
    """One visual shape of a link. ``T_link_geom`` places it in the link frame.

    ``kind`` is 'box' (size_m = full extents), 'cylinder' (radius, length along z),
    'sphere' (radius,) or 'mesh' (``mesh_path``, ``size_m`` = scale per axis).
    """

    kind: str
    size_m: tuple[float, ...]
    T_link_geom: np.ndarray
    rgba: tuple[float, float, float, float]
    mesh_path: str | None = None


def shape_mesh(g: LinkShape, sections: int = 32) -> trimesh.Trimesh:
    """A trimesh of one link shape, in the link frame."""
    if g.kind == "box":
        m = trimesh.creation.box(extents=g.size_m)
    elif g.kind == "cylinder":
        m = trimesh.creation.cylinder(radius=g.size_m[0], height=g.size_m[1], sections=sections)
    elif g.kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=g.size_m[0])
    else:
        m = trimesh.load(g.mesh_path, force="mesh")
        m.apply_scale(np.asarray(g.size_m))
    m.apply_transform(g.T_link_geom)
    return m


def _volume_and_centroid(g: LinkShape) -> tuple[float, np.ndarray]:
    if g.kind == "box":
        return float(np.prod(g.size_m)), g.T_link_geom[:3, 3].copy()
    if g.kind == "cylinder":
        return float(np.pi * g.size_m[0] ** 2 * g.size_m[1]), g.T_link_geom[:3, 3].copy()
    if g.kind == "sphere":
        return float(4 / 3 * np.pi * g.size_m[0] ** 3), g.T_link_geom[:3, 3].copy()
    m = shape_mesh(g)
    return float(abs(m.volume)), np.asarray(m.center_mass)


def shapes_centroid(shapes) -> np.ndarray:
    """Volume-weighted centroid (3,) of several shapes of one link, in the link frame."""
    vc = [_volume_and_centroid(g) for g in shapes]
    total = sum(v for v, _ in vc)
    return sum(v * c for v, c in vc) / total
