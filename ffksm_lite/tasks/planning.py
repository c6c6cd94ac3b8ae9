"""The planning experiment: random start and goal problems in a scene of boxes, planned by RRT with
the shipped Arm 2 self-models and every plan replayed on the true robot in pybullet.

The planner and its collision test are :mod:`ffksm_lite.tasks.rrt`'s; what lives here is the
protocol: the problems, their outcome on the true robot, and how often the self-model's collision
test disagrees with the truth. :class:`PlanningConfig` sets it, so chapter 7
(``planning_experiment(P.planning)``) and ``python -m ffksm_lite plan --profile P`` run the same one.

Explained in chapter 7 (``notebooks/07_rrt_planning``).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ffksm_lite.config import option
from ffksm_lite.files import json_fields
from ffksm_lite.paths import scenes_dir
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.stats import Summary
from ffksm_lite.tasks.rrt import CollisionChecker, PlannerConfig, load_scene, path_length_deg, plan_rrt, verify_on_robot

__all__ = [
    "PlanningConfig",
    "CollisionTestScore",
    "PlanningProblem",
    "PlanningResult",
    "NoFreeProblemError",
    "planning_experiment",
]


@dataclass(frozen=True)
class PlanningConfig:
    """The planning experiment (chapter 7): the scene, how many problems and checked configurations,
    the safety margin, when a plan counts as a success, and the planner."""

    scene: str | None = option(None, "scene JSON of boxes (default: the book's, data/scenes/rrt_scene.json)")
    problems: int = option(100, "random start / goal problems planned and verified on the true robot")
    check_configs: int = option(5000, "random configurations whose self-model collision test is scored against the truth")
    margin_m: float = option(0.02, "safety margin around obstacles and the ground")
    goal_tol_m: float = option(
        0.02, "a free plan succeeds when the true end effector ends this close to the goal (fixed before measuring)"
    )
    seed: int = option(0, "seed of the problems and the planner")
    max_draws: int = option(
        10000, "start / goal pairs drawn at most while looking for the problems (a scene with no free pose fails here)"
    )
    planner: PlannerConfig = option(
        default_factory=PlannerConfig,
        help="the RRT planner (its seed is replaced by the experiment's seed plus the problem's number)",
    )

    def __post_init__(self):
        if min(self.problems, self.check_configs, self.max_draws) < 1:
            raise ValueError("problems, check_configs and max_draws must be >= 1")
        if not (self.margin_m >= 0 and self.goal_tol_m > 0):
            raise ValueError(f"margin_m must be >= 0 and goal_tol_m positive, got {self.margin_m} and {self.goal_tol_m}")

    def scene_path(self) -> Path:
        return Path(self.scene) if self.scene else scenes_dir() / "rrt_scene.json"

    def to_dict(self) -> dict:
        return json_fields(self)


class NoFreeProblemError(ValueError):
    """The scene leaves too few configurations free of its boxes (with the margin) to draw the problems."""


@dataclass(frozen=True)
class CollisionTestScore:
    """The self-model's collision test against the true robot on random configurations."""

    configs: int
    checks_per_s: float
    false_alarms: int  # believed colliding, truly free
    misses: int  # believed free, truly colliding
    true_collisions: int
    free: int
    false_alarm_rate: float  # of the free configurations
    miss_rate: float  # of the colliding ones
    # the test grows every obstacle (and the ground) by the planner's margin, so a configuration free
    # but within the margin of something is called colliding by design; these count the alarms
    # among the configurations clear of the margin too (no link within it), the model's own error
    clear: int = 0  # truly free with the margin
    false_alarms_clear: int = 0  # of those, believed colliding
    false_alarm_rate_clear: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class PlanningProblem:
    """One start / goal problem: planned with the self-model, verified on the true robot."""

    problem: int
    planned: bool
    reason: str
    seconds: float
    nodes: int
    checks: int
    verified: bool  # the plan, replayed densely on the true robot, touched nothing
    verification: str
    free: bool  # planned and verified
    success: bool  # free, and the true end effector ends within the goal tolerance
    path_length_deg: float | None = None
    true_goal_error_mm: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class PlanningResult:
    """The planning experiment: its problems, their outcome on the true robot, the collision test."""

    scene: str
    problems: int
    margin_m: float
    planner: PlannerConfig
    seed: int
    goal_tol_mm: float
    success_rate: float
    free_rate: float
    planned: int
    true_goal_error_mm: Summary  # over the free plans (n = 0 when none was free)
    planned_but_collided_on_robot: int
    seconds_median: float
    seconds_max: float
    path_length_deg_median: float | None
    collision_test: CollisionTestScore
    rows: list[PlanningProblem]

    def to_dict(self) -> dict:
        return json_fields(self)


class _TrueRobot:
    """Arm 2 in pybullet with the scene's boxes: what is truly free."""

    def __init__(self, sim: SimBackend):
        self.sim = sim

    def free(self, q_deg, margin_m: float = 0.0) -> bool:
        self.sim.set_joints_deg(q_deg)
        return not self.sim.in_collision(margin_m)


def _score_collision_test(checker: CollisionChecker, truth: _TrueRobot, qs: np.ndarray, margin_m: float) -> CollisionTestScore:
    """How often the self-model's collision test disagrees with the true robot on configurations ``qs`` (N, 4)."""
    t = time.perf_counter()
    believed = checker.collides(qs)
    rate = len(qs) / (time.perf_counter() - t)
    colliding = np.array([not truth.free(q) for q in qs])
    clear = np.zeros(len(qs), dtype=bool)  # only a free configuration can be clear of the margin
    for i in np.flatnonzero(~colliding):
        clear[i] = truth.free(qs[i], margin_m)
    false_alarms, misses = int((believed & ~colliding).sum()), int((~believed & colliding).sum())
    false_alarms_clear = int((believed & clear).sum())
    n_free, n_colliding = int((~colliding).sum()), int(colliding.sum())
    return CollisionTestScore(
        configs=len(qs),
        checks_per_s=rate,
        false_alarms=false_alarms,
        misses=misses,
        true_collisions=n_colliding,
        free=n_free,
        false_alarm_rate=false_alarms / max(1, n_free),
        miss_rate=misses / max(1, n_colliding),
        clear=int(clear.sum()),
        false_alarms_clear=false_alarms_clear,
        false_alarm_rate_clear=false_alarms_clear / max(1, int(clear.sum())),
    )


def _draw_problems(
    truth: _TrueRobot, robot, cfg: PlanningConfig, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``cfg.problems`` (start configuration, goal end-effector position) pairs, both configurations
    free with the margin on the true robot; at most ``cfg.max_draws`` pairs are drawn."""
    problems = []
    for _ in range(cfg.max_draws):
        if len(problems) == cfg.problems:
            return problems
        a, b = rng.uniform(*cfg.planner.limits_deg, (2, 4))
        if truth.free(a, cfg.margin_m) and truth.free(b, cfg.margin_m):
            problems.append((a, robot.ee_position_world(np.radians(b))))
    if len(problems) == cfg.problems:
        return problems
    raise NoFreeProblemError(
        f"{cfg.scene_path()}: after {cfg.max_draws} random start / goal pairs only {len(problems)} of the {cfg.problems} "
        f"problems had both configurations free of the boxes and the ground with the {100 * cfg.margin_m:g} cm margin; "
        "the scene leaves too little of the workspace free (make its boxes smaller, the margin smaller, or raise --max-draws)"
    )


def _solve(k, start, goal, checker, ee, truth: _TrueRobot, robot, cfg: PlanningConfig) -> PlanningProblem:
    """Plan problem ``k`` with the self-model; replay a found plan on the true robot."""
    p = plan_rrt(checker, ee, start, goal, replace(cfg.planner, seed=cfg.seed + k))
    if not p.success:
        return PlanningProblem(k, False, p.reason, p.seconds, p.nodes, p.checks, False, "not planned", False, False)
    free, why = verify_on_robot(truth.sim, p.path_deg)
    truth.sim.set_joints_deg(p.path_deg[-1])
    end = robot.ee_position_world(np.radians(truth.sim.read_joints_deg()))
    error_mm = 1000 * float(np.linalg.norm(end - goal))
    success = free and error_mm <= 1000 * cfg.goal_tol_m
    return PlanningProblem(
        k, True, p.reason, p.seconds, p.nodes, p.checks, free, why, free, success, path_length_deg(p.path_deg), error_mm
    )


def planning_experiment(config: PlanningConfig | None = None, progress: bool = True) -> PlanningResult:
    """The book's planning experiment on Arm 2 with the shipped models; every plan verified in pybullet.

    A problem is solved (``success``) when its plan is collision-free on the true robot **and** the
    true end effector (forward kinematics of the final configuration, as executed) ends within
    ``goal_tol_m`` of the goal. The 2 cm default was fixed before measuring: the planner stops when
    the self-model believes it is within 1 cm, and the end-effector model's own error is about
    another centimetre at its 90th percentile. ``free_rate`` is the share whose plan is merely
    collision-free (what the planner believes it solved).

    Problems: a start configuration and a goal end-effector position taken from another
    configuration (true kinematics), both drawn with ``seed`` among the configurations that are
    free on the true robot *with the margin* (no link within ``margin_m`` of an obstacle or the
    ground): a planner that keeps that margin cannot start or end inside it. A scene with too few
    such configurations is refused (:class:`NoFreeProblemError`) after ``max_draws`` draws. Also
    measures how often the self-model's collision test disagrees with the truth on random configurations.
    """
    cfg = config or PlanningConfig()
    scene = load_scene(cfg.scene_path())
    body, body_meta = load_shipped("arm2_body")
    ee_sm, ee_meta = load_shipped("arm2_ee")
    checker = CollisionChecker(body, scene, body_meta["occupancy_threshold"]["chosen"], cfg.margin_m)
    ee = EndEffectorModel(ee_sm, EndEffectorConfig(threshold=shipped_ee_threshold(ee_meta)))
    robot = load_robot("arm2")
    rng = np.random.default_rng(cfg.seed)
    with SimBackend(robot) as sim:
        for b in scene.boxes:
            sim.add_box(b.center_m, b.size_m)
        truth = _TrueRobot(sim)
        agreement = _score_collision_test(
            checker, truth, rng.uniform(*cfg.planner.limits_deg, (cfg.check_configs, 4)), cfg.margin_m
        )
        problems = _draw_problems(truth, robot, cfg, rng)
        rows = [
            _solve(k, start, goal, checker, ee, truth, robot, cfg)
            for k, (start, goal) in enumerate(tqdm(problems, desc="plan", unit="problem", disable=not progress))
        ]
    free = [r for r in rows if r.free]
    return PlanningResult(
        scene=str(cfg.scene_path()),
        problems=cfg.problems,
        margin_m=cfg.margin_m,
        planner=cfg.planner,
        seed=cfg.seed,
        goal_tol_mm=1000 * cfg.goal_tol_m,
        success_rate=sum(r.success for r in rows) / cfg.problems,
        free_rate=len(free) / cfg.problems,
        planned=sum(r.planned for r in rows),
        true_goal_error_mm=Summary.of([r.true_goal_error_mm for r in free]),
        planned_but_collided_on_robot=sum(1 for r in rows if r.planned and not r.verified),
        seconds_median=float(np.median([r.seconds for r in rows])),
        seconds_max=float(max(r.seconds for r in rows)),
        path_length_deg_median=float(np.median([r.path_length_deg for r in free])) if free else None,
        collision_test=agreement,
        rows=rows,
    )
