"""The book's experiments: making and scoring the shipped self-models (``ship``, chapter 5's
models) and the experiments of chapters 6, 7 and 8. Each sets up the simulator and the models,
runs its protocol on the package's algorithms (:mod:`ffksm_lite.selfmodel.train`, :mod:`ffksm_lite.selfmodel.evaluate`,
:mod:`ffksm_lite.tasks.ik`, :mod:`ffksm_lite.tasks.rrt`, :mod:`ffksm_lite.tasks.detection`), and returns a typed result.

The algorithms stay in those modules (IK, RRT and the collision test, detection scores); what
lives here is the protocol around them: which models, which robot, which problems, what is
measured against the truth. Each result is a dataclass with the figures as fields and
``to_dict()`` for the JSON a chapter or ``python -m ffksm_lite ik | plan | damage`` writes, so a
chapter reads ``result.true_error_mm.median``, not nested keys that only fail during a book run.

Explained in chapters 5 to 8 (``notebooks/05_morphology_and_evaluation`` to ``08_damage_recovery``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ffksm_lite.collection.collect import CollectConfig, collect_in_sim
from ffksm_lite.files import atomic_write_json, read_json, sha256_file
from ffksm_lite.provenance import provenance
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.selfmodel.evaluate import choose_occupancy_threshold, end_effector_errors_mm, evaluate_3d, evaluate_model
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import (
    Recipe,
    ShippedMetrics,
    export_model,
    load_shipped,
    recipe,
    shipped_dir,
    write_train_poses,
)
from ffksm_lite.selfmodel.train import TrainConfig, load_checkpoint, train
from ffksm_lite.selfmodel.view import require_same_setup
from ffksm_lite.tasks.detection import DetectionResult, detect, divergence, frame_scores, roc_auc
from ffksm_lite.tasks.ik import SPIRAL_OFFSET_M, IKConfig, execute_trajectory, solve_trajectory, spiral_world
from ffksm_lite.tasks.rrt import CollisionChecker, PlannerConfig, load_scene, path_length_deg, plan_rrt, verify_on_robot

__all__ = [
    "ErrorStats",
    "SpiralResult",
    "spiral_experiment",
    "run_spiral",
    "CollisionTestScore",
    "PlanningProblem",
    "PlanningResult",
    "planning_experiment",
    "RecoveryRun",
    "DamageResult",
    "damage_experiment",
    "load_json_history",
]


log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ErrorStats:
    """Median, 90th percentile and maximum of errors (mm), and how many there were."""

    median: float
    p90: float
    max: float
    n: int

    @classmethod
    def of(cls, values) -> ErrorStats | None:
        v = np.asarray(values, dtype=float)
        if len(v) == 0:
            return None
        return cls(float(np.median(v)), float(np.percentile(v, 90)), float(v.max()), int(len(v)))

    def to_dict(self) -> dict:
        return asdict(self)


def _plain(value):
    """A result field as JSON holds it: configs and nested results by their to_dict(), arrays left out by the caller."""
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _to_dict(result, arrays: tuple[str, ...]) -> dict:
    return {f: _plain(getattr(result, f)) for f in result.__dataclass_fields__ if f not in arrays}


# --- the shipped self-models (chapter 5) ------------------------------------------------------
def _dataset(robot: str, n: int, seed: int, cache: Path, progress: bool, schedule: str = "grid"):
    """A simulated dataset (collected and segmented on first use, two simulator processes)."""
    if schedule == "grid":
        out = cache / (f"{robot}_paper" if (n, seed) == (12000, 0) else f"{robot}_n{n}_s{seed}")
    else:
        out = cache / f"{robot}_{schedule}_n{n}_s{seed}"
    cfg = CollectConfig(n_samples=n, seed=seed, workers=2, schedule=schedule)
    return collect_in_sim(load_robot(robot), out, cfg, progress=progress)


def ship(
    name: str,
    out_root: str | Path | None = None,
    cache: str | Path = "data/cache",
    runs: str | Path = "runs/ship",
    progress: bool = True,
) -> ShippedMetrics:
    """Make the shipped checkpoint ``name`` from its recipe (resumes an interrupted run); returns its metrics."""
    r = recipe(name)
    out_root, cache, runs = Path(out_root) if out_root else shipped_dir(), Path(cache), Path(runs)
    ds = _dataset(r.robot, r.train_samples, r.train_seed, cache, progress)
    init = out_root / r.init_from / "model.pt" if r.init_from else None
    if init is not None and not init.exists():
        raise FileNotFoundError(
            f"{init}: {name} fine-tunes the shipped {r.init_from}; run `python -m ffksm_lite ship {r.init_from}` first"
        )
    run_dir = runs / name
    train(ds, run_dir, r.train_config(), init_from=init, progress=progress)
    run_metrics = read_json(run_dir / "metrics.json")
    history = run_metrics["history"]
    sm = load_checkpoint(run_dir)
    threshold, by_threshold, val = _choose_threshold(sm, ds, r)
    trained = {
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **provenance(profile=""),  # the shipped recipes read no profile
        "restarts": run_metrics.get("restarts"),
        "restart_log": run_metrics.get("restart_log"),
        "init_from": {"shipped": r.init_from, "model_sha256": sha256_file(init)} if init else None,
    }
    metrics = {
        "recipe": r.to_dict(),
        "train_minutes": history[-1]["train_s"] / 60,
        "train_wall_minutes": history[-1]["wall_s"] / 60,
        "history": history,
        "n_parameters": sm.model.n_parameters(),
        "size_bytes": sm.model.size_bytes(),
        "trained": trained,
        "occupancy_threshold": {"chosen": threshold, "val_voxel_iou": by_threshold, "val_poses": len(val)},
    }
    folder = out_root / name
    folder.mkdir(parents=True, exist_ok=True)
    export_model(sm, folder / "model.pt", {"occupancy_threshold": threshold, "target": r.target, "robot": r.robot})
    train_meta = read_json(run_dir / "config.json")
    atomic_write_json(
        folder / "config.json",
        {
            "recipe": r.to_dict(),
            "command": r.command,
            "train": train_meta,
            "dataset_manifest_sha256": ds.manifest["files"]["arrays.npz"],
        },
    )
    atomic_write_json(folder / "metrics.json", metrics)
    return score_shipped(name, out_root, cache, progress)


def _choose_threshold(sm, ds, r: Recipe) -> tuple[float, dict, np.ndarray]:
    """The occupancy threshold with the best voxel IoU on 10 validation poses of the training set."""
    links = ds.robot.moving_links if r.target == "body" else (ds.robot.ee_link,)
    val = ds.indices("val")[:10]
    threshold, by_threshold = choose_occupancy_threshold(sm, ds, val, links=links)
    return threshold, by_threshold, val


def score_shipped(
    name: str, root: str | Path | None = None, cache: str | Path = "data/cache", progress: bool = True
) -> ShippedMetrics:
    """Score the shipped checkpoint ``name`` on its recipe's off-grid test set and on the paper's
    split; rewrites its metrics.json (what training recorded is kept) and returns it, read into fields.

    The occupancy threshold is the one shipped with the model (chosen on validation poses).
    """
    r = recipe(name)
    folder = (Path(root) if root else shipped_dir()) / name
    cache = Path(cache)
    sm, old = load_shipped(name, folder.parent)
    threshold = float(old["occupancy_threshold"]["chosen"])
    ds = _dataset(r.robot, r.train_samples, r.train_seed, cache, progress)
    config = read_json(folder / "config.json")
    if config.get("dataset_manifest_sha256") != ds.manifest["files"]["arrays.npz"]:
        raise ValueError(
            f"{ds.path}: not the dataset {name} was trained on (its arrays' hash differs from config.json's); "
            "its baselines and overlap would be measured against other poses"
        )
    test = _dataset(r.robot, r.test_samples, r.test_seed, cache, progress, schedule=r.test_schedule)
    write_train_poses(folder, ds)

    t0 = time.perf_counter()
    ev = evaluate_model(sm, ds, test, r.target, split=None)
    paper = evaluate_model(sm, ds, ds, r.target, split="test")
    all_test = np.arange(len(test))
    links = ds.robot.moving_links if r.target == "body" else (ds.robot.ee_link,)
    metrics = {
        k: v
        for k, v in old.items()
        if k not in ("test_set", "mse", "mse_paper_split", "3d", "ee_error_mm", "eval_minutes", "machine", "date_utc", "scored")
    }
    metrics["recipe"] = r.to_dict()
    metrics["test_set"] = {
        "path": str(test.path),
        "samples": len(test),
        "seed": r.test_seed,
        "schedule": r.test_schedule,
        "sha256": test.manifest["files"]["arrays.npz"],
        "overlap": ev.overlap,
    }
    metrics["mse"] = ev.summary()
    metrics["mse_paper_split"] = {
        "protocol": "the test split of the training run (a random split of one babbling run, the paper's)",
        **paper.summary(),
    }
    metrics["3d"] = evaluate_3d(sm, test, all_test[: r.poses_3d], threshold, links).summary()
    if r.target == "ee":
        err = end_effector_errors_mm(sm, test, all_test[: r.ee_poses], threshold)
        ok = err[np.isfinite(err)]  # NaN: the model saw no end effector at that pose
        stats = (
            {"median": float(np.median(ok)), "p90": float(np.percentile(ok, 90)), "mean": float(ok.mean())}
            if len(ok)
            else {"median": None, "p90": None, "mean": None}
        )
        metrics["ee_error_mm"] = {**stats, "n": int(len(err)), "n_nothing_occupied": int(len(err) - len(ok))}
    metrics["eval_minutes"] = (time.perf_counter() - t0) / 60
    metrics["scored"] = {"date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **provenance(profile="")}
    if "trained" not in metrics:  # a checkpoint trained before the book recorded provenance
        metrics["trained"] = {
            "date_utc": old.get("date_utc"),
            "machine": old.get("machine"),
            "code": None,
            "restarts": None,
            "init_from": {"shipped": r.init_from} if r.init_from else None,
            "note": "trained before the book recorded code and restarts; they are unknown",
        }
    atomic_write_json(folder / "config.json", {**config, "recipe": r.to_dict(), "test_set_sha256": metrics["test_set"]["sha256"]})
    typed = ShippedMetrics.from_dict(metrics, str(folder / "metrics.json"))  # every entry the results table reads is there
    atomic_write_json(folder / "metrics.json", metrics)
    log.info(
        "%s: off-grid test MSE %.5f (NN %.5f) segmented, %.5f exact; written to %s",
        name,
        metrics["mse"]["OM"]["mean"],
        metrics["mse"]["NN"]["mean"],
        metrics["mse"]["exact"]["OM"]["mean"],
        folder,
    )
    return typed


# --- chapter 6: the spiral ---------------------------------------------------------------------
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
    true_error_mm: ErrorStats  # executed end effector (forward kinematics) to the target
    belief_error_mm: ErrorStats  # where the self-model believed the end effector was, to the target
    belief_vs_truth_mm: ErrorStats
    targets_world_m: np.ndarray = field(repr=False)  # (N, 3)
    believed_world_m: np.ndarray = field(repr=False)  # (N, 3)
    true_world_m: np.ndarray = field(repr=False)  # (N, 3)
    measured_deg: np.ndarray = field(repr=False)  # (N, 4) joint readings after each waypoint
    true_error_per_point_mm: np.ndarray = field(repr=False)  # (N,)
    model: str | None = None
    offset_m: tuple[float, float, float] = SPIRAL_OFFSET_M

    ARRAYS = ("targets_world_m", "believed_world_m", "true_world_m", "measured_deg", "true_error_per_point_mm")

    def to_dict(self) -> dict:
        return _to_dict(self, self.ARRAYS)


def spiral_experiment(
    model: str, n_points: int, config: IKConfig | None = None, start_deg=(0.0, 30.0, 45.0, 45.0), progress: bool = True
) -> SpiralResult:
    """The book's spiral experiment with a shipped end-effector model on its own (simulated) arm."""
    sm, meta = load_shipped(model)
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=meta["occupancy_threshold"]["chosen"]))
    out = run_spiral(ee, load_robot(meta["recipe"]["robot"]), n_points, config, start_deg, progress)
    out.model = model
    return out


def spiral_experiment_own(
    checkpoint,
    ds,
    n_points: int,
    config: IKConfig | None = None,
    start_deg=(0.0, 30.0, 45.0, 45.0),
    val_poses: int = 10,
    progress: bool = True,
) -> SpiralResult:
    """The spiral experiment with an end-effector model trained on your own arm's dataset ``ds``.

    The occupancy threshold is chosen on ``val_poses`` validation poses of ``ds`` (voxel IoU of
    the end-effector link, :func:`~ffksm_lite.selfmodel.evaluate.choose_occupancy_threshold`), as the shipped
    models' are; the trajectory is executed on ``ds.robot`` in the simulator.
    """
    from ffksm_lite.selfmodel.evaluate import choose_occupancy_threshold
    from ffksm_lite.selfmodel.train import load_checkpoint

    sm = load_checkpoint(checkpoint)
    robot = ds.robot
    val = ds.indices("val")[:val_poses]
    if len(val) == 0:
        raise ValueError(f"{ds.path}: no validation poses to choose the end-effector threshold on")
    threshold, _ = choose_occupancy_threshold(sm, ds, val, links=(robot.ee_link,))
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=threshold))
    out = run_spiral(ee, robot, n_points, config, start_deg, progress)
    out.model = str(checkpoint)
    return out


def run_spiral(
    ee: EndEffectorModel,
    robot,
    n_points: int,
    config: IKConfig | None = None,
    start_deg=(0.0, 30.0, 45.0, 45.0),
    progress: bool = True,
) -> SpiralResult:
    """IK for the spiral through ``ee``, executed on ``robot`` in the simulator (which may differ:
    a damaged arm). Returns the targets, the solution, the self-model's belief and the true path,
    the true error in mm (median, 90th percentile, max) and the solve time.
    """
    targets = spiral_world(n_points)
    sol = solve_trajectory(ee, targets, np.asarray(start_deg, float), config, progress)
    with SimBackend(robot) as sim:
        sim.set_joints_deg(sol["angles_deg"][0])
        run = execute_trajectory(sim, robot, sol["angles_deg"], progress=progress)
    err_true = 1000 * np.linalg.norm(run["true_world"] - targets, axis=1)
    err_belief = 1000 * np.linalg.norm(sol["predicted_world"] - targets, axis=1)
    model_vs_truth = 1000 * np.linalg.norm(sol["predicted_world"] - run["true_world"], axis=1)
    return SpiralResult(
        robot=robot.name,
        points=n_points,
        ik=config or IKConfig(),
        solve_seconds=sol["seconds"],
        converged_fraction=float(sol["converged"].mean()),
        iterations_mean=float(sol["iterations"].mean()),
        retried_points=int(sol["retried"]),
        waypoints_reached_fraction=float(run["reached"].mean()),
        settle_error_max_deg=float(run["settle_error_deg"].max()),
        true_error_mm=ErrorStats.of(err_true),
        belief_error_mm=ErrorStats.of(err_belief),
        belief_vs_truth_mm=ErrorStats.of(model_vs_truth),
        targets_world_m=targets,
        believed_world_m=sol["predicted_world"],
        true_world_m=run["true_world"],
        measured_deg=run["measured_deg"],
        true_error_per_point_mm=err_true,
    )


# --- chapter 7: planning ------------------------------------------------------------------------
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
    true_goal_error_mm: ErrorStats | None  # over the free plans
    planned_but_collided_on_robot: int
    seconds_median: float
    seconds_max: float
    path_length_deg_median: float | None
    collision_test: CollisionTestScore
    rows: list[PlanningProblem]

    def to_dict(self) -> dict:
        return _to_dict(self, ())


def planning_experiment(
    scene_path: str | Path,
    n_problems: int,
    n_check_configs: int,
    margin_m: float = 0.02,
    seed: int = 0,
    config: PlannerConfig | None = None,
    progress: bool = True,
    goal_tol_m: float = 0.02,
) -> PlanningResult:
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
    ground): a planner that keeps that margin cannot start or end inside it. Also measures how
    often the self-model's collision test disagrees with the truth on random configurations.
    """
    cfg = config or PlannerConfig()
    scene = load_scene(scene_path)
    body, body_meta = load_shipped("arm2_body")
    ee_sm, ee_meta = load_shipped("arm2_ee")
    checker = CollisionChecker(body, scene, body_meta["occupancy_threshold"]["chosen"], margin_m)
    ee = EndEffectorModel(ee_sm, EndEffectorConfig(threshold=ee_meta["occupancy_threshold"]["chosen"]))
    robot = load_robot("arm2")
    rng = np.random.default_rng(seed)
    with SimBackend(robot) as sim:
        for b in scene.boxes:
            sim.add_box(b.center_m, b.size_m)

        def truly_free(q, margin=0.0):
            sim.set_joints_deg(q)
            return not sim.in_collision(margin)

        # the self-model's collision test against the truth, on random configurations
        qs = rng.uniform(*cfg.limits_deg, (n_check_configs, 4))
        t = time.perf_counter()
        believed = checker.collides(qs)
        check_rate = n_check_configs / (time.perf_counter() - t)
        truth = np.array([not truly_free(q) for q in qs])
        clear = np.zeros(n_check_configs, dtype=bool)  # only a free configuration can be clear of the margin
        for i in np.flatnonzero(~truth):
            clear[i] = truly_free(qs[i], margin_m)
        false_alarms, misses = int((believed & ~truth).sum()), int((~believed & truth).sum())
        false_alarms_clear = int((believed & clear).sum())
        agreement = CollisionTestScore(
            configs=n_check_configs,
            checks_per_s=check_rate,
            false_alarms=false_alarms,
            misses=misses,
            true_collisions=int(truth.sum()),
            free=int((~truth).sum()),
            false_alarm_rate=false_alarms / max(1, int((~truth).sum())),
            miss_rate=misses / max(1, int(truth.sum())),
            clear=int(clear.sum()),
            false_alarms_clear=false_alarms_clear,
            false_alarm_rate_clear=false_alarms_clear / max(1, int(clear.sum())),
        )

        problems = []
        while len(problems) < n_problems:
            a, b = rng.uniform(*cfg.limits_deg, (2, 4))
            if truly_free(a, margin_m) and truly_free(b, margin_m):
                problems.append((a, robot.ee_position_world(np.radians(b))))
        rows = []
        for k, (start, goal) in enumerate(tqdm(problems, desc="plan", unit="problem", disable=not progress)):
            p = plan_rrt(checker, ee, start, goal, PlannerConfig(**{**cfg.to_dict(), "seed": seed + k}))
            if p.success:
                free, why = verify_on_robot(sim, p.path_deg)
                sim.set_joints_deg(p.path_deg[-1])
                end = robot.ee_position_world(np.radians(sim.read_joints_deg()))
                error_mm = 1000 * float(np.linalg.norm(end - goal))
                rows.append(
                    PlanningProblem(
                        k,
                        True,
                        p.reason,
                        p.seconds,
                        p.nodes,
                        p.checks,
                        free,
                        why,
                        free,
                        free and error_mm <= 1000 * goal_tol_m,
                        path_length_deg(p.path_deg),
                        error_mm,
                    )
                )
            else:
                rows.append(PlanningProblem(k, False, p.reason, p.seconds, p.nodes, p.checks, False, "not planned", False, False))
    free = [r for r in rows if r.free]
    return PlanningResult(
        scene=str(scene_path),
        problems=n_problems,
        margin_m=margin_m,
        planner=cfg,
        seed=seed,
        goal_tol_mm=1000 * goal_tol_m,
        success_rate=sum(r.success for r in rows) / n_problems,
        free_rate=len(free) / n_problems,
        planned=sum(r.planned for r in rows),
        true_goal_error_mm=ErrorStats.of([r.true_goal_error_mm for r in free]),
        planned_but_collided_on_robot=sum(1 for r in rows if r.planned and not r.verified),
        seconds_median=float(np.median([r.seconds for r in rows])),
        seconds_max=float(max(r.seconds for r in rows)),
        path_length_deg_median=float(np.median([r.path_length_deg for r in free])) if free else None,
        collision_test=agreement,
        rows=rows,
    )


# --- chapter 8: damage -------------------------------------------------------------------------
@dataclass(frozen=True)
class RecoveryRun:
    """The whole-body model fine-tuned on ``samples`` post-damage samples."""

    samples: int
    test_mse: float  # divergence on held-out damaged frames
    ratio_to_undamaged: float  # test_mse over the undamaged model's divergence on the undamaged arm
    curve: list[dict]  # the fine-tuning run's validation history
    run_dir: str

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class DamageResult:
    """Detection of the bent link, recovery by fine-tuning, and the spiral on the damaged arm."""

    detection: DetectionResult  # the paper's score, the per-pixel MSE
    detection_selected: DetectionResult  # the score chosen on the selection set
    selected_score: str
    selection_auc: dict[str, float]
    stream_auc_by_score: dict[str, float]
    stream_scores: dict[str, np.ndarray] = field(repr=False)  # per score, undamaged then damaged frames
    undamaged_mse: float = 0.0
    pre_damage_model_on_damaged_mse: float = 0.0
    recovery: dict[int, RecoveryRun] = field(default_factory=dict)
    ee_finetune_samples: int = 0
    spiral_before: SpiralResult | None = None
    spiral_after: SpiralResult | None = None
    scored_damaged_frames: int = 0
    detection_score: str = "mse"
    validation_divergence_quantile: float = 0.995

    def to_dict(self) -> dict:
        return _to_dict(self, ("stream_scores",))


def damage_experiment(
    work_dir,
    sizes: tuple[int, ...],
    steps: int,
    damaged_samples: int,
    stream_frames: int,
    spiral_points: int,
    seed: int = 0,
    progress: bool = True,
    eval_images: int = 32,
) -> DamageResult:
    """Detection and recovery of the bent link with the shipped Arm 2 models (see the module docstring).

    Collects (under ``work_dir/datasets``) fresh undamaged Arm 2 frames and a damaged-arm dataset,
    fine-tunes the whole-body model on the first N damaged training samples for each N in ``sizes``
    (``steps`` each; the validation curve is the divergence on held-out damaged frames), fine-tunes
    the end-effector model on the largest N no bigger than 1000, and runs the spiral on the damaged
    arm with the end-effector model before and after. Returns figures and per-size curves (each
    point of a curve scores ``eval_images`` held-out damaged frames). Every setting is checked
    before anything is collected.
    """
    if min(steps, stream_frames, spiral_points, eval_images) < 1 or not sizes or min(sizes) < 1:
        raise ValueError(
            f"steps, stream_frames, spiral_points, eval_images and every size must be >= 1 (got steps={steps}, "
            f"stream_frames={stream_frames}, spiral_points={spiral_points}, eval_images={eval_images}, sizes={tuple(sizes)})"
        )
    probe = CollectConfig(n_samples=damaged_samples, seed=22 + seed, workers=2)  # checks the counts and splits
    n_test = int(round(damaged_samples * probe.test_fraction))
    n_train = damaged_samples - n_test - int(round((damaged_samples - n_test) * probe.val_fraction))
    if n_test < stream_frames or max(sizes) > n_train:
        raise ValueError(
            f"damaged_samples={damaged_samples} gives {n_train} training and {n_test} test frames: too few for "
            f"sizes up to {max(sizes)} and stream_frames={stream_frames}"
        )
    work = Path(work_dir)
    body, body_meta = load_shipped("arm2_body")
    ee_sm, ee_meta = load_shipped("arm2_ee")
    arm2, arm3 = load_robot("arm2"), load_robot("arm3")
    n_undamaged = 2 * stream_frames
    undamaged = collect_in_sim(
        arm2,
        work / "datasets" / f"arm2_n{n_undamaged}_s{21 + seed}",
        CollectConfig(n_samples=n_undamaged, seed=21 + seed, workers=2),
        progress=progress,
    )
    damaged = collect_in_sim(
        arm3,
        work / "datasets" / f"arm3_n{damaged_samples}_s{22 + seed}",
        CollectConfig(n_samples=damaged_samples, seed=22 + seed, workers=2),
        progress=progress,
    )
    # the camera must be the models' own; the robot differs on purpose (that is the damage)
    for ds, allowed in ((undamaged, ()), (damaged, ("robot",))):
        for sm in (body, ee_sm):
            require_same_setup(sm, ds, "damage experiment", allow=allowed)
    d_test = damaged.indices("test")
    if len(d_test) < stream_frames or max(sizes) > len(damaged.indices("train")):
        raise ValueError(f"{damaged.path}: too few frames for stream_frames={stream_frames} and sizes={sizes}")

    # detection: the score is chosen and the threshold set on frames outside the stream (undamaged
    # validation frames, damaged training frames); the stream is undamaged then damaged test frames
    d_select = damaged.indices("train")[-stream_frames:]  # the fine-tuning sets are the first N
    val_s = frame_scores(body, undamaged.angles_deg[:stream_frames], undamaged.body_mask[:stream_frames])
    sel_s = frame_scores(body, damaged.angles_deg[d_select], damaged.body_mask[d_select])
    before_s = frame_scores(body, undamaged.angles_deg[stream_frames:], undamaged.body_mask[stream_frames:])
    after_s = frame_scores(body, damaged.angles_deg[d_test[:stream_frames]], damaged.body_mask[d_test[:stream_frames]])
    selection_auc = {k: roc_auc(val_s[k], sel_s[k]) for k in val_s}
    score = max(selection_auc, key=selection_auc.get)
    stream_auc = {k: roc_auc(before_s[k], after_s[k]) for k in before_s}
    before = before_s["mse"]
    stream = {k: np.concatenate([before_s[k], after_s[k]]) for k in before_s}
    detection = detect(stream["mse"], len(before), val_s["mse"])
    detection_selected = detect(stream[score], len(before), val_s[score])

    # recovery: fine-tune on N damaged samples; test on the damaged test split
    scored = d_test[stream_frames:] if len(d_test) > 2 * stream_frames else d_test
    pre_mse = float(divergence(body, damaged.angles_deg[scored], damaged.body_mask[scored]).mean())
    undamaged_mse = float(before.mean())
    recovery = {}
    for n in sizes:
        cfg = TrainConfig(  # recovery keeps the shipped model's renderer, so that its occupancy threshold still fits
            steps=steps,
            eval_every=max(steps // 8, 10),
            eval_images=eval_images,
            restart_check_step=0,
            warmup_steps=min(100, steps // 4),
            renderer=body.renderer,
        )
        folder = work / "recovery" / f"body_n{n}"
        sm = train(
            damaged,
            folder,
            cfg,
            init_from=shipped_dir() / "arm2_body" / "model.pt",
            progress=progress,
            train_images=n,
            allow_mismatch=("robot",),
        )
        hist = load_json_history(folder)
        mse = float(divergence(sm, damaged.angles_deg[scored], damaged.body_mask[scored]).mean())
        recovery[n] = RecoveryRun(n, mse, mse / undamaged_mse, hist, str(folder))

    # the end effector on the damaged arm, before and after its own fine-tuning
    n_ee = max([n for n in sizes if n <= 1000] or [min(sizes)])
    threshold_ee = ee_meta["occupancy_threshold"]["chosen"]
    cfg = TrainConfig(
        steps=steps,
        target="ee",
        eval_every=max(steps // 4, 10),
        eval_images=eval_images,
        restart_check_step=0,
        warmup_steps=min(100, steps // 4),
        renderer=ee_sm.renderer,
    )
    ee_folder = work / "recovery" / f"ee_n{n_ee}"
    train(
        damaged,
        ee_folder,
        cfg,
        init_from=shipped_dir() / "arm2_ee" / "model.pt",
        progress=progress,
        train_images=n_ee,
        allow_mismatch=("robot",),
    )
    ee_after = load_checkpoint(ee_folder)
    spiral_before = run_spiral(EndEffectorModel(ee_sm, EndEffectorConfig(threshold_ee)), arm3, spiral_points, progress=progress)
    spiral_after = run_spiral(EndEffectorModel(ee_after, EndEffectorConfig(threshold_ee)), arm3, spiral_points, progress=progress)
    return DamageResult(
        detection=detection,
        detection_selected=detection_selected,
        selected_score=score,
        selection_auc=selection_auc,
        stream_auc_by_score=stream_auc,
        stream_scores=stream,
        undamaged_mse=undamaged_mse,
        pre_damage_model_on_damaged_mse=pre_mse,
        recovery=recovery,
        ee_finetune_samples=n_ee,
        spiral_before=spiral_before,
        spiral_after=spiral_after,
        scored_damaged_frames=int(len(scored)),
    )


def load_json_history(run_dir) -> list[dict]:
    """The validation history a training run wrote to its metrics.json."""
    return read_json(Path(run_dir) / "metrics.json")["history"]
