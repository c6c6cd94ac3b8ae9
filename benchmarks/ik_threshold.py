"""Benchmark: where the gradient IK stops, and what that costs the spiral, on a validation spiral.

    ./dev run python benchmarks/ik_threshold.py [--points 1000] [--thresholds 1e-5 1e-6 2.5e-7]

The IK stops once the squared distance from the self-model's end effector to the target is below
``IKConfig.loss_threshold_m2``. The paper gives "10e-5" for an MSE loss; read as 1e-5 m^2 of
squared distance, a solve may stop 3.2 mm short of its target. Along the paper's 1000-point
spiral consecutive targets are about 0.4 mm apart, so a warm start already "converged" for the
next target is kept as it is, and the solution trails the spiral by most of that distance.

This script measures the spiral's true error (the executed end effector, by forward kinematics,
against the target) at several thresholds, through the shipped ``arm2_ee`` model. The choice is
made here, so the targets are a **validation** spiral: the chapter's spiral
(:func:`ffksm_lite.tasks.ik.spiral_world`) turned 90 degrees about its own axis (the line
y = 0, z = 0.22 m), the same shape through other points of the workspace; chapter 6's spiral
is not solved here. The rule, fixed before the runs: the loosest threshold (the cheapest)
whose median and p90 are both within 10% of the best tested.

Writes ``benchmarks/results/ik_threshold.json`` with the machine, each threshold's errors,
iterations and solve seconds, and the choice.
"""

from __future__ import annotations

import argparse

import numpy as np
from results_format import fmt, write

from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.stats import Summary
from ffksm_lite.tasks.ik import IKConfig, execute_trajectory, solve_trajectory, spiral_world
from ffksm_lite.tasks.spiral import SpiralConfig

#: the spiral's axis in the book's world (y, z), metres: the validation spiral turns about it
AXIS_YZ_M = (0.0, 0.22)


def validation_spiral(points: int) -> np.ndarray:
    """The chapter's spiral turned 90 degrees about its axis: (y, z) -> (-(z - z0), y + z0)."""
    s = spiral_world(points)
    y0, z0 = AXIS_YZ_M
    out = s.copy()
    out[:, 1] = y0 - (s[:, 2] - z0)
    out[:, 2] = z0 + (s[:, 1] - y0)
    return out


def fresh_estimator(sm, config: EndEffectorConfig) -> EndEffectorModel:
    """An end-effector estimator with nothing cached. The estimator keeps the cube it reads the
    end effector in from call to call (moved only when the estimate leaves it), so a variant solved
    with the estimator another variant used would read through the cubes the other left."""
    return EndEffectorModel(sm, config)


def measure(ee, robot, targets: np.ndarray, start_deg, config: IKConfig) -> dict:
    """Solve ``targets`` (N, 3) through ``ee`` with ``config``, execute the solution in pybullet, and
    the true (forward kinematics) and believed errors, iterations and solve seconds."""
    sol = solve_trajectory(ee, targets, start_deg, config, progress=False)
    with SimBackend(robot) as sim:
        sim.set_joints_deg(sol["angles_deg"][0])
        run = execute_trajectory(sim, robot, sol["angles_deg"], progress=False)
    true_mm = Summary.of(1000 * np.linalg.norm(run["true_world"] - targets, axis=1))
    belief_mm = Summary.of(1000 * np.linalg.norm(sol["predicted_world"] - targets, axis=1))
    return {
        "threshold_m2": config.loss_threshold_m2,
        "stop_distance_mm": 1000 * float(np.sqrt(config.loss_threshold_m2)),
        "true_median_mm": true_mm.median,
        "true_p90_mm": true_mm.p90,
        "belief_median_mm": belief_mm.median,
        "converged_fraction": float(sol["converged"].mean()),
        "retried": int(sol["retried"]),
        "iterations_mean": float(sol["iterations"].mean()),
        "solve_seconds": float(sol["seconds"]),
    }


def choose(variants: list[dict]) -> dict:
    """The loosest threshold whose median and p90 are both within 10% of the best tested."""
    best_median = min(v["true_median_mm"] for v in variants)
    best_p90 = min(v["true_p90_mm"] for v in variants)
    ok = [v for v in variants if v["true_median_mm"] <= 1.1 * best_median and v["true_p90_mm"] <= 1.1 * best_p90]
    return max(ok, key=lambda v: v["threshold_m2"])


def present(result: dict) -> dict:
    """Its table on the measurements page (:mod:`results_format`)."""
    table = {
        "title": "Where the IK stops: the spiral's true error by stopping threshold (validation spiral, arm2_ee)",
        "header": [
            "threshold (m^2)",
            "stops within (mm)",
            "median (mm)",
            "p90 (mm)",
            "belief median (mm)",
            "iterations per point",
            "solve (s)",
        ],
        "rows": [
            [
                f"{v['threshold_m2']:g}",
                fmt(v["stop_distance_mm"], 2),
                fmt(v["true_median_mm"], 3),
                fmt(v["true_p90_mm"], 3),
                fmt(v["belief_median_mm"], 2),
                fmt(v["iterations_mean"], 3),
                fmt(v["solve_seconds"], 3),
            ]
            for v in result["variants"]
        ],
        "note": (
            f"{result['points']} points of the chapter's spiral turned 90 degrees about its axis, solved through the "
            f"shipped arm2_ee model and executed in pybullet; true error by forward kinematics. Chosen: "
            f"{result['chosen_threshold_m2']:g} m^2 (the loosest within 10% of the best median and p90)."
        ),
    }
    return {"tables": [table]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=1000, help="spiral points (the book's 1000)")
    ap.add_argument("--thresholds", type=float, nargs="+", default=[1e-5, 1e-6, 2.5e-7], help="m^2")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.points < 2 or min(args.thresholds) <= 0:
        ap.error("--points must be at least 2 and every threshold positive")
    sm, meta = load_shipped("arm2_ee")
    ee_cfg = EndEffectorConfig(threshold=shipped_ee_threshold(meta, "arm2_ee"))
    robot = load_robot(meta["recipe"]["robot"])
    targets = validation_spiral(args.points)
    start = np.asarray(SpiralConfig().start_deg, float)
    variants = []
    for thr in args.thresholds:
        ee = fresh_estimator(sm, ee_cfg)
        variants.append(measure(ee, robot, targets, start, IKConfig(loss_threshold_m2=thr)))
        v = variants[-1]
        print(f"{thr:g} m^2: median {v['true_median_mm']:.2f} mm, p90 {v['true_p90_mm']:.2f}, {v['solve_seconds']:.0f} s")
    chosen = choose(variants)
    result = {
        "benchmark": "ik_threshold",
        "date_utc": utc_timestamp(),
        **provenance(),
        "model": "arm2_ee",
        "points": args.points,
        "targets": "validation spiral: the chapter's turned 90 deg about its axis",
        "variants": variants,
        "chosen_threshold_m2": chosen["threshold_m2"],
    }
    path = write(args.out, result, present)
    print(f"chosen {chosen['threshold_m2']:g} m^2; written to {path}")


if __name__ == "__main__":
    main()
