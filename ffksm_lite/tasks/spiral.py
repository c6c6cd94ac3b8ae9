"""The spiral experiment: the paper's spiral by gradient IK through an end-effector self-model,
executed on a simulated arm and measured against its true kinematics.

The IK and the spiral are :mod:`ffksm_lite.tasks.ik`'s; what lives here is the protocol around
them: which model and arm, how many points, what is measured. :class:`SpiralConfig` sets it, so
chapter 6 (``spiral_experiment(P.spiral)``) and ``python -m ffksm_lite ik --profile P`` run the
same experiment; chapter 10 runs it through a model of your own arm
(:func:`spiral_experiment_own`, ``ik --checkpoint ... --dataset ...``, sized by the profile's
``own_arm.spiral``), and chapter 8 on the damaged arm (:func:`run_spiral`).

The result is a dataclass with the figures as fields and ``to_dict()`` for the JSON a chapter or
the command line writes, so a chapter reads ``result.true_error_mm.median``, not nested keys that
only fail during a book run.

Explained in chapter 6 (``notebooks/06_ik_spiral``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ffksm_lite.config import option
from ffksm_lite.files import json_fields
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.selfmodel.checkpoint import load_checkpoint
from ffksm_lite.selfmodel.ee_read import choose_ee_threshold, shipped_ee_threshold
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import RECIPES, load_shipped
from ffksm_lite.stats import Summary
from ffksm_lite.tasks.ik import SPIRAL_OFFSET_M, IKConfig, execute_trajectory, solve_trajectory, spiral_world

__all__ = ["SpiralConfig", "SpiralResult", "spiral_experiment", "spiral_experiment_own", "run_spiral"]

#: the shipped end-effector models the spiral can run through
END_EFFECTOR_MODELS = tuple(n for n, r in RECIPES.items() if r.target == "ee")


@dataclass(frozen=True)
class SpiralConfig:
    """The spiral experiment (chapter 6): which end-effector model, how many points, where the IK
    starts and how it solves."""

    model: str = option("arm2_ee", "shipped end-effector model the IK runs through", choices=END_EFFECTOR_MODELS)
    points: int = option(1000, "points along the spiral (the paper's 1000, t from 0 to 4 pi)")
    start_deg: tuple[float, float, float, float] = option(
        (0.0, 30.0, 45.0, 45.0), "joint angles the first solve starts from", metavar=("A0", "A1", "A2", "A3")
    )
    threshold_poses: int = option(
        10, "with a model of your own arm: validation poses its end-effector threshold is chosen on (against forward kinematics)"
    )
    ik: IKConfig = option(default_factory=IKConfig, help="the gradient IK")

    def __post_init__(self):
        if self.points < 1 or self.threshold_poses < 1:
            raise ValueError(f"points and threshold_poses must be >= 1, got {self.points} and {self.threshold_poses}")
        if len(self.start_deg) != 4 or not np.all(np.isfinite(self.start_deg)):
            raise ValueError(f"start_deg must be 4 finite angles, got {self.start_deg}")

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass
class SpiralResult:
    """IK along the spiral through an end-effector model, executed on a simulated arm."""

    robot: str
    points: int
    ik: IKConfig
    solve_seconds: float
    converged_fraction: float  # points whose IK loss fell below its threshold
    iterations_mean: float
    retried_points: int  # points solved again from map starts after the warm start failed
    # waypoints whose every joint was within 0.5 degree when read (once settled to 0.1 degree, or at 1 s)
    waypoints_reached_fraction: float
    settle_error_max_deg: float  # largest joint's distance from its command when read, over the waypoints
    true_error_mm: Summary  # executed end effector (forward kinematics) to the target
    belief_error_mm: Summary  # where the self-model believed the end effector was, to the target
    belief_vs_truth_mm: Summary
    targets_world_m: np.ndarray = field(repr=False)  # (N, 3)
    believed_world_m: np.ndarray = field(repr=False)  # (N, 3)
    true_world_m: np.ndarray = field(repr=False)  # (N, 3)
    measured_deg: np.ndarray = field(repr=False)  # (N, 4) joint readings after each waypoint
    true_error_per_point_mm: np.ndarray = field(repr=False)  # (N,)
    model: str | None = None
    offset_m: tuple[float, float, float] = SPIRAL_OFFSET_M

    ARRAYS = ("targets_world_m", "believed_world_m", "true_world_m", "measured_deg", "true_error_per_point_mm")

    def to_dict(self) -> dict:
        return json_fields(self, self.ARRAYS)


def spiral_experiment(config: SpiralConfig | None = None, progress: bool = True) -> SpiralResult:
    """The book's spiral experiment with a shipped end-effector model on its own (simulated) arm."""
    cfg = config or SpiralConfig()
    sm, meta = load_shipped(cfg.model)
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=shipped_ee_threshold(meta, cfg.model)))
    out = run_spiral(ee, load_robot(meta["recipe"]["robot"]), cfg, progress)
    out.model = cfg.model
    return out


def spiral_experiment_own(checkpoint, ds, config: SpiralConfig | None = None, progress: bool = True) -> SpiralResult:
    """The spiral experiment with an end-effector model trained on your own arm's dataset ``ds``.

    The end-effector read's threshold is chosen on ``config.threshold_poses`` validation poses of
    ``ds`` (the least median error against forward kinematics,
    :func:`~ffksm_lite.selfmodel.ee_read.choose_ee_threshold`), as the shipped model's is; the
    trajectory is executed on ``ds.robot`` in the simulator.
    """
    cfg = config or SpiralConfig()
    sm = load_checkpoint(checkpoint)
    if sm.target == "body":
        raise ValueError(
            f"{checkpoint}: a whole-body model; the spiral needs an end-effector model (train one with --target ee "
            "--init-from this one)"
        )
    val = ds.indices("val")[: cfg.threshold_poses]
    if len(val) == 0:
        raise ValueError(f"{ds.path}: no validation poses to choose the end-effector threshold on")
    threshold, _ = choose_ee_threshold(sm, ds, val)
    out = run_spiral(EndEffectorModel(sm, EndEffectorConfig(threshold=threshold)), ds.robot, cfg, progress)
    out.model = str(checkpoint)
    return out


def run_spiral(ee: EndEffectorModel, robot, config: SpiralConfig | None = None, progress: bool = True) -> SpiralResult:
    """IK for the spiral through ``ee``, executed on ``robot`` in the simulator (which may differ:
    a damaged arm). Returns the targets, the solution, the self-model's belief and the true path,
    the true error in mm and the solve time. ``config.model`` is not read: ``ee`` is the model.
    """
    cfg = config or SpiralConfig()
    targets = spiral_world(cfg.points)
    sol = solve_trajectory(ee, targets, np.asarray(cfg.start_deg, float), cfg.ik, progress)
    with SimBackend(robot) as sim:
        sim.set_joints_deg(sol["angles_deg"][0])
        run = execute_trajectory(sim, robot, sol["angles_deg"], progress=progress)
    err_true = 1000 * np.linalg.norm(run["true_world"] - targets, axis=1)
    err_belief = 1000 * np.linalg.norm(sol["predicted_world"] - targets, axis=1)
    model_vs_truth = 1000 * np.linalg.norm(sol["predicted_world"] - run["true_world"], axis=1)
    return SpiralResult(
        robot=robot.name,
        points=cfg.points,
        ik=cfg.ik,
        solve_seconds=sol["seconds"],
        converged_fraction=float(sol["converged"].mean()),
        iterations_mean=float(sol["iterations"].mean()),
        retried_points=int(sol["retried"]),
        waypoints_reached_fraction=float(run["reached"].mean()),
        settle_error_max_deg=float(run["settle_error_deg"].max()),
        true_error_mm=Summary.of(err_true),
        belief_error_mm=Summary.of(err_belief),
        belief_vs_truth_mm=Summary.of(model_vs_truth),
        targets_world_m=targets,
        believed_world_m=sol["predicted_world"],
        true_world_m=run["true_world"],
        measured_deg=run["measured_deg"],
        true_error_per_point_mm=err_true,
    )
