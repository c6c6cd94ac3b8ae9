"""Ground truth of the robot's body: is a 3D point inside the robot at a given pose?

The paper could only compare its predictions against a CAD model by eye; the book measures them
(voxel IoU, Chamfer distance) against this. Primitive shapes (box, cylinder, sphere) are tested
in closed form, mesh files through trimesh (``Trimesh.contains``). Everything is vectorised over
points: (N, 3) in, (N,) bool out.

Notebook ``05_morphology_and_evaluation`` uses it; ``tests/test_body.py`` checks it against
pybullet's own renderings and closed-form volumes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh

from .transforms import apply_T, invert_T
from .urdf import Geometry, RobotModel

__all__ = ["RobotBody", "geometry_centroid", "geometry_mesh"]


def geometry_mesh(g: Geometry, sections: int = 32) -> trimesh.Trimesh:
    """A trimesh of one link geometry, in the link frame."""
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


def _volume_and_centroid(g: Geometry) -> tuple[float, np.ndarray]:
    if g.kind == "box":
        return float(np.prod(g.size_m)), g.T_link_geom[:3, 3].copy()
    if g.kind == "cylinder":
        return float(np.pi * g.size_m[0] ** 2 * g.size_m[1]), g.T_link_geom[:3, 3].copy()
    if g.kind == "sphere":
        return float(4 / 3 * np.pi * g.size_m[0] ** 3), g.T_link_geom[:3, 3].copy()
    m = geometry_mesh(g)
    return float(abs(m.volume)), np.asarray(m.center_mass)


def geometry_centroid(geoms) -> np.ndarray:
    """Volume-weighted centroid (3,) of several geometries of one link, in the link frame."""
    vc = [_volume_and_centroid(g) for g in geoms]
    total = sum(v for v, _ in vc)
    return sum(v * c for v, c in vc) / total


def _inside_primitive(g: Geometry, X_geom: np.ndarray) -> np.ndarray:
    """Closed-form containment for points already in the geometry's own frame; (N,) bool."""
    if g.kind == "box":
        half = np.asarray(g.size_m) / 2
        return np.all(np.abs(X_geom) <= half, axis=1)
    if g.kind == "cylinder":
        r, h = g.size_m
        return (X_geom[:, 0] ** 2 + X_geom[:, 1] ** 2 <= r * r) & (np.abs(X_geom[:, 2]) <= h / 2)
    r = g.size_m[0]
    return np.einsum("ij,ij->i", X_geom, X_geom) <= r * r


@dataclass
class RobotBody:
    """The true solid body of a :class:`RobotModel`, posed by joint angles."""

    model: RobotModel

    @cached_property
    def _mesh_cache(self) -> dict[tuple[str, int], trimesh.Trimesh]:
        return {
            (link, i): geometry_mesh(g)
            for link, geoms in self.model.links.items()
            for i, g in enumerate(geoms)
            if g.kind == "mesh"
        }

    def contains(self, X_world: np.ndarray, q_rad, links: tuple[str, ...] | None = None) -> np.ndarray:
        """Which of the points ``X_world`` (N, 3) lie inside the robot at joint angles ``q_rad`` (4,).

        ``links`` restricts the test to some links (e.g. ``(model.ee_link,)``). Returns (N,) bool.
        """
        X = np.asarray(X_world, dtype=float).reshape(-1, 3)
        inside = np.zeros(len(X), dtype=bool)
        poses = self.model.link_poses(q_rad)
        for link, geoms in self.model.links.items():
            if links is not None and link not in links:
                continue
            for i, g in enumerate(geoms):
                T_geom_world = invert_T(poses[link] @ g.T_link_geom)
                todo = ~inside
                if not todo.any():
                    return inside
                if g.kind == "mesh":
                    X_link = apply_T(invert_T(poses[link]), X[todo])
                    inside[todo] = self._mesh_cache[(link, i)].contains(X_link)
                else:
                    inside[todo] = _inside_primitive(g, apply_T(T_geom_world, X[todo]))
        return inside

    def mesh(self, q_rad, links: tuple[str, ...] | None = None) -> trimesh.Trimesh:
        """The posed body (or some of its links) as one trimesh in the world frame."""
        poses = self.model.link_poses(q_rad)
        parts = []
        for link, geoms in self.model.links.items():
            if links is not None and link not in links:
                continue
            for g in geoms:
                m = geometry_mesh(g)
                m.apply_transform(poses[link])
                parts.append(m)
        return trimesh.util.concatenate(parts)

    def sample_surface(self, q_rad, n_points: int, rng: np.random.Generator, links=None) -> np.ndarray:
        """``n_points`` points (n, 3) spread uniformly over the posed body's surface."""
        m = self.mesh(q_rad, links)
        pts, _ = trimesh.sample.sample_surface(m, n_points, seed=int(rng.integers(2**31)))
        return np.asarray(pts)
