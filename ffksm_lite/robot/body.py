"""Ground truth of the robot's body: is a 3D point inside the robot at a given pose?

The paper could only compare its predictions against a CAD model by eye; the book measures them
(voxel IoU, Chamfer distance) against this. Primitive shapes (box, cylinder, sphere) are tested
in closed form, mesh files through trimesh (``Trimesh.contains``). Everything is vectorised over
points: (N, 3) in, (N,) bool out.

Notebook ``05_morphology_and_evaluation`` uses it; ``tests/test_body.py`` checks it against
pybullet's own renderings and closed-form volumes.

Explained in chapter 5 (``notebooks/05_morphology_and_evaluation``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh

from ffksm_lite.robot.shapes import LinkShape, shape_mesh
from ffksm_lite.robot.transforms import apply_T, invert_T
from ffksm_lite.robot.urdf import RobotModel

__all__ = ["RobotBody"]


def _inside_primitive(g: LinkShape, X_geom: np.ndarray) -> np.ndarray:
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
            (link, i): shape_mesh(g) for link, geoms in self.model.links.items() for i, g in enumerate(geoms) if g.kind == "mesh"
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
                m = shape_mesh(g)
                m.apply_transform(poses[link])
                parts.append(m)
        return trimesh.util.concatenate(parts)

    def sample_surface(self, q_rad, n_points: int, rng: np.random.Generator, links=None) -> np.ndarray:
        """``n_points`` points (n, 3) spread uniformly over the posed body's surface."""
        m = self.mesh(q_rad, links)
        pts, _ = trimesh.sample.sample_surface(m, n_points, seed=int(rng.integers(2**31)))
        return np.asarray(pts)
