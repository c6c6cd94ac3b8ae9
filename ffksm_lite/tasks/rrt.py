"""Collision-free planning with two self-models (paper, Results "Motion Planning", Fig. 3b).

* The whole-body model decides collision: a configuration collides when any query point inside
  an obstacle, grown by ``margin_m`` on every side, is occupied (visibility * density above the
  model's threshold). The query points are a grid of spacing ``spacing_m`` inside the grown boxes
  (only where the robot can be, within its reach of J); the ground is an obstacle too (the layer
  from the ground up to the margin).
* The end-effector model gives the heuristic: the goal is an end-effector position; gradient IK
  through that model (:mod:`ffksm_lite.tasks.ik`) turns it into goal configurations, tried from
  the start and from the model's map starts (:func:`~ffksm_lite.tasks.ik.map_starts`), and the first
  that the whole-body model calls free becomes RRT's goal, with
  goal-biased sampling.
* RRT in joint space (degrees) with a seeded generator, edges checked every ``edge_step_deg``,
  then random shortcutting, corner-cutting smoothing and densification.

:func:`verify_on_robot` replays the plan on the true robot in pybullet, densely, and checks contact
with the obstacles, the ground and itself; a plan that fails there is a failure, with the reason.

Explained in chapter 7 (``notebooks/07_rrt_planning``).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ffksm_lite.config import option
from ffksm_lite.selfmodel.model import occupancy_from_heads
from ffksm_lite.selfmodel.precision import use_bf16
from ffksm_lite.selfmodel.query import EndEffectorModel
from ffksm_lite.selfmodel.rays import world_to_virtual_torch
from ffksm_lite.tasks.ik import IKConfig, map_starts, solve_ik

__all__ = [
    "Box",
    "Scene",
    "load_scene",
    "CollisionChecker",
    "PlannerConfig",
    "Plan",
    "plan_rrt",
    "verify_on_robot",
    "path_length_deg",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Box:
    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]

    def __post_init__(self):
        if len(self.center_m) != 3 or len(self.size_m) != 3 or not np.all(np.isfinite([*self.center_m, *self.size_m])):
            raise ValueError(f"a box needs a 3D centre and 3 sizes, all finite numbers, got {self}")
        if min(self.size_m) <= 0:
            raise ValueError(f"a box needs 3 positive sizes, got {self}")

    def contains(self, X: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        half = np.asarray(self.size_m) / 2 + margin_m
        return np.all(np.abs(np.asarray(X) - np.asarray(self.center_m)) <= half, axis=-1)


@dataclass(frozen=True)
class Scene:
    boxes: tuple[Box, ...]
    description: str = ""

    def to_dict(self) -> dict:
        return {"description": self.description, "boxes": [asdict(b) for b in self.boxes]}


def load_scene(path: str | Path) -> Scene:
    """A scene of obstacle boxes from JSON: ``{"boxes": [{"center_m": [x, y, z], "size_m": [sx, sy, sz]}, ...]}``."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
        boxes = tuple(Box(tuple(map(float, b["center_m"])), tuple(map(float, b["size_m"]))) for b in d["boxes"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a scene of boxes ({exc})") from exc
    return Scene(boxes, d.get("description", ""))


class CollisionChecker:
    """The whole-body self-model's collision test, batched over configurations.

    Coarse to fine (:meth:`collides`): every second grid point along each axis first (1/8 of the
    points); a configuration with a coarse point above the threshold collides, one whose coarse
    maximum stays below ``coarse_floor`` x threshold is free, and only the rest are tested on the
    remaining points. ``coarse_floor=None`` tests every point (:meth:`max_occupancy`, the
    reference); ``benchmarks/collision_check.py`` measures the speed-up and the disagreements.
    """

    def __init__(
        self,
        sm,
        scene: Scene,
        threshold: float,
        margin_m: float = 0.02,
        spacing_m: float = 0.01,
        ground_z_m: float = 0.0,
        bf16: str = "auto",
        coarse_floor: float | None = 0.25,
    ):
        self.sm, self.threshold, self.margin_m = sm, threshold, margin_m
        self.bf16 = use_bf16(bf16, sm.device)  # the policy (ffksm_lite.selfmodel.precision), resolved for this device
        J = np.asarray(sm.geometry.J_world)
        reach = sm.model.config.reach_m
        # the obstacles grown by the margin, and the layer from the ground up to the margin: the
        # moving links hang from J above the ground, so a link that reaches below the ground
        # crosses that layer first (a slab grown below the ground too had 2.3x the points, which
        # were 80% of all points and of the test's time)
        grown = [
            (
                np.asarray(b.center_m) - np.asarray(b.size_m) / 2 - margin_m,
                np.asarray(b.center_m) + np.asarray(b.size_m) / 2 + margin_m,
            )
            for b in scene.boxes
        ]
        grown.append(
            (np.array([J[0] - reach, J[1] - reach, ground_z_m]), np.array([J[0] + reach, J[1] + reach, ground_z_m + margin_m]))
        )
        pts, coarse = [], []
        for lo, hi in grown:
            axes = [np.arange(lo[k], hi[k] + 1e-9, spacing_m) for k in range(3)]
            g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            idx = np.stack(np.meshgrid(*[np.arange(len(a)) for a in axes], indexing="ij"), -1).reshape(-1, 3)
            keep = np.linalg.norm(g - J, axis=1) <= reach
            pts.append(g[keep])
            coarse.append(np.all(idx[keep] % 2 == 0, axis=1))
        self.points_world = torch.as_tensor(np.concatenate(pts), dtype=torch.float32, device=sm.device)
        is_coarse = torch.as_tensor(np.concatenate(coarse), device=sm.device)
        self.coarse_points = self.points_world[is_coarse]
        self.fine_points = self.points_world[~is_coarse]
        self.coarse_floor = coarse_floor
        self.checks = 0

    @torch.no_grad()
    def max_occupancy(self, angles_deg: np.ndarray, chunk: int = 64, points: torch.Tensor | None = None) -> np.ndarray:
        """Highest occupancy inside the grown obstacles for configurations (B, 4) in degrees; (B,).

        Over every grid point, or over ``points`` (P, 3) world metres if given.
        """
        q = np.atleast_2d(np.asarray(angles_deg, dtype=np.float64))
        pts = self.points_world if points is None else points
        out = np.zeros(len(q))
        if len(pts) == 0 or len(q) == 0:
            return out
        m = self.sm.model
        for s in range(0, len(q), chunk):
            a = torch.as_tensor(np.radians(q[s : s + chunk]), dtype=torch.float32, device=self.sm.device)
            X = pts.expand(len(a), -1, -1)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
                Xv = world_to_virtual_torch(X, a, self.sm.J, self.sm.yaw_axis, self.sm.pitch_axis)
                vis, raw = m.points(Xv, m.image_bias(a[:, 2:4]))
            occ = occupancy_from_heads(vis, raw)
            out[s : s + chunk] = occ.max(dim=1).values.cpu().numpy()
        return out

    def collides(self, angles_deg: np.ndarray) -> np.ndarray:
        """(B,) bool: the self-model believes these configurations touch an obstacle or the ground."""
        q = np.atleast_2d(np.asarray(angles_deg, dtype=np.float64))
        self.checks += len(q)
        if self.coarse_floor is None:
            return self.max_occupancy(q) > self.threshold
        coarse = self.max_occupancy(q, points=self.coarse_points)
        hit = coarse > self.threshold
        unsure = ~hit & (coarse > self.coarse_floor * self.threshold)
        if unsure.any():
            hit[unsure] = self.max_occupancy(q[unsure], points=self.fine_points) > self.threshold
        return hit


@dataclass(frozen=True)
class PlannerConfig:
    """RRT in joint space with the self-model's collision test (chapter 7)."""

    max_nodes: int = option(3000, "nodes of the tree before giving up")
    step_deg: float = option(10.0, "tree extension step (Euclidean norm of the joint change, degrees)")
    edge_step_deg: float = option(2.0, "edges are checked every this many degrees (largest joint)")
    goal_bias: float = option(0.2, "share of extensions aimed at the goal")
    goal_tolerance_m: float = option(0.01, "end-effector distance (self-model) that counts as reaching the goal")
    goal_starts: int = option(12, "IK starts for goal configurations (the start, then map starts)")
    goal_ik_iterations: int = option(400, "IK iterations per start (with the IK's patience stop)")
    shortcut_tries: int = option(100, "random shortcuts tried on a found path")
    smooth_passes: int = option(2, "corner-cutting passes after shortcutting (0: none)")
    limits_deg: tuple[float, float] = option((-90.0, 90.0), "joint range searched")
    time_limit_s: float = option(30.0, "give up after this long")
    seed: int = option(0, "seed of the tree's samples")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Plan:
    success: bool
    reason: str
    path_deg: np.ndarray  # (K, 4) waypoints, start first
    goal_deg: np.ndarray | None
    seconds: float
    nodes: int
    checks: int
    stats: dict = field(default_factory=dict)


def path_length_deg(path: np.ndarray) -> float:
    """Joint-space length of a path (sum of Euclidean segment lengths, degrees)."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def _densify(path: np.ndarray, step_deg: float) -> np.ndarray:
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.abs(b - a).max() / step_deg)))
        out += [a + (b - a) * k / n for k in range(1, n + 1)]
    return np.array(out)


def _edge_free(checker: CollisionChecker, a: np.ndarray, b: np.ndarray, step_deg: float) -> bool:
    pts = _densify(np.stack([a, b]), step_deg)[1:]
    return not checker.collides(pts).any()


def _goal_configurations(ee: EndEffectorModel, checker: CollisionChecker, goal_world, start_deg, cfg: PlannerConfig):
    """Goal configurations by IK from the start, then from the model's map starts; stops at the first free one."""
    ik = IKConfig(limits_deg=cfg.limits_deg, max_iterations=cfg.goal_ik_iterations)
    starts = [np.asarray(start_deg, float), *map_starts(ee, goal_world, cfg.goal_starts - 1, ik)]
    for s in starts:
        r = solve_ik(ee, goal_world, s, ik)
        if np.sqrt(r.loss_m2) <= cfg.goal_tolerance_m and not checker.collides(r.angles_deg[None])[0]:
            return [r.angles_deg]
    return []


def plan_rrt(checker: CollisionChecker, ee: EndEffectorModel, start_deg, goal_world, config: PlannerConfig | None = None) -> Plan:
    """RRT from ``start_deg`` (4,) to a configuration whose self-model end effector is at ``goal_world`` (3,)."""
    cfg = config or PlannerConfig()
    t0 = time.perf_counter()
    checks0 = checker.checks
    rng = np.random.default_rng(cfg.seed)
    start = np.asarray(start_deg, dtype=np.float64)
    lo, hi = cfg.limits_deg

    def done(ok, reason, path, goal, nodes):
        return Plan(ok, reason, np.asarray(path), goal, time.perf_counter() - t0, nodes, checker.checks - checks0)

    if checker.collides(start[None])[0]:
        return done(False, "the self-model believes the start configuration collides", start[None], None, 0)
    goals = _goal_configurations(ee, checker, goal_world, start, cfg)
    if not goals:
        return done(False, "no collision-free configuration reaches the goal (end-effector IK)", start[None], None, 0)
    goal = goals[0]
    nodes, parent = [start], [-1]
    reached = -1
    if _edge_free(checker, start, goal, cfg.edge_step_deg):
        nodes.append(goal)
        parent.append(0)
        reached = 1
    while reached < 0 and len(nodes) < cfg.max_nodes and time.perf_counter() - t0 < cfg.time_limit_s:
        sample = goal if rng.random() < cfg.goal_bias else rng.uniform(lo, hi, 4)
        tree = np.asarray(nodes)
        i = int(np.argmin(np.linalg.norm(tree - sample, axis=1)))
        d = sample - tree[i]
        dist = float(np.linalg.norm(d))
        new = sample if dist <= cfg.step_deg else tree[i] + d * (cfg.step_deg / dist)
        if not _edge_free(checker, tree[i], new, cfg.edge_step_deg):
            continue
        nodes.append(new)
        parent.append(i)
        if np.linalg.norm(new - goal) <= cfg.step_deg and _edge_free(checker, new, goal, cfg.edge_step_deg):
            nodes.append(goal)
            parent.append(len(nodes) - 2)
            reached = len(nodes) - 1
    if reached < 0:
        why = "time limit" if time.perf_counter() - t0 >= cfg.time_limit_s else "node limit"
        return done(False, f"RRT found no path ({why}, {len(nodes)} nodes)", start[None], goal, len(nodes))
    path = []
    k = reached
    while k >= 0:
        path.append(nodes[k])
        k = parent[k]
    path = np.asarray(path[::-1])
    for _ in range(cfg.shortcut_tries):
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i > 1 and _edge_free(checker, path[i], path[j], cfg.edge_step_deg):
            path = np.concatenate([path[: i + 1], path[j:]])
    path = _smooth(checker, path, cfg)
    return done(True, "planned", _densify(path, cfg.edge_step_deg), goal, len(nodes))


def _smooth(checker: CollisionChecker, path: np.ndarray, cfg: PlannerConfig) -> np.ndarray:
    """Corner cutting: each inner waypoint moves halfway toward the midpoint of its neighbours
    where both new edges are free; ``smooth_passes`` passes over the path."""
    path = path.copy()
    for _ in range(cfg.smooth_passes):
        for i in range(1, len(path) - 1):
            moved = path[i] + 0.5 * (0.5 * (path[i - 1] + path[i + 1]) - path[i])
            if _edge_free(checker, path[i - 1], moved, cfg.edge_step_deg) and _edge_free(
                checker, moved, path[i + 1], cfg.edge_step_deg
            ):
                path[i] = moved
    return path


def verify_on_robot(sim, path_deg: np.ndarray, step_deg: float = 0.5, margin_m: float = 0.0) -> tuple[bool, str]:
    """Replay a path on the true robot (teleporting every ``step_deg``); first contact, if any.

    ``sim`` is a connected :class:`~ffksm_lite.robot.sim.SimBackend` holding the scene's obstacles
    (:meth:`~ffksm_lite.robot.sim.SimBackend.add_box`). Returns (free, what happened).
    """
    for q in _densify(np.asarray(path_deg, dtype=np.float64), step_deg):
        sim.set_joints_deg(np.clip(q, sim.limits_deg[:, 0], sim.limits_deg[:, 1]))
        if sim.in_collision(margin_m):
            return False, f"contact at {np.round(q, 1).tolist()} deg"
    return True, "no contact"
