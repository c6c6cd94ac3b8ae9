"""Benchmark: the IK's step, the paper's Adam against a damped Gauss-Newton step, on a validation spiral.

    ./dev run python benchmarks/ik_solver.py [--points 1000]

The gradient IK (:func:`ffksm_lite.tasks.ik.solve_ik`) lowers the squared distance between the
self-model's end effector and the target. The paper steps with Adam (lr 0.04); its first steps
move every joint by about the learning rate whatever the distance, so a warm start 0.4 mm from
its target overshoots and circles in. ``IKConfig(solver="lm")`` takes damped Gauss-Newton
(Levenberg-Marquardt) steps through the same model and its Jacobian instead.

Both solve the **validation** spiral of ``benchmarks/ik_threshold.py`` (the chapter's spiral turned
90 degrees about its axis; chapter 6's spiral is not solved here) through the shipped ``arm2_ee``
model at the book's stopping threshold, and the solutions are executed in pybullet. The rule,
fixed before the run: the damped step becomes the book's if its true median and p90 are each
within 10% of Adam's (or lower) and it solves in at most half Adam's time, both measured here.

Writes ``benchmarks/results/ik_solver.json`` with the machine, each solver's errors, iterations
and solve seconds, and the decision.
"""

from __future__ import annotations

import argparse

import numpy as np
from ik_threshold import validation_spiral
from results_format import fmt, write

from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.stats import Summary
from ffksm_lite.tasks.ik import IKConfig, execute_trajectory, solve_trajectory
from ffksm_lite.tasks.spiral import SpiralConfig


def _measure(ee, robot, targets: np.ndarray, start_deg, solver: str) -> dict:
    cfg = IKConfig(solver=solver)
    sol = solve_trajectory(ee, targets, start_deg, cfg, progress=False)
    with SimBackend(robot) as sim:
        sim.set_joints_deg(sol["angles_deg"][0])
        run = execute_trajectory(sim, robot, sol["angles_deg"], progress=False)
    true_mm = Summary.of(1000 * np.linalg.norm(run["true_world"] - targets, axis=1))
    belief_mm = Summary.of(1000 * np.linalg.norm(sol["predicted_world"] - targets, axis=1))
    return {
        "solver": solver,
        "threshold_m2": cfg.loss_threshold_m2,
        "true_median_mm": true_mm.median,
        "true_p90_mm": true_mm.p90,
        "belief_median_mm": belief_mm.median,
        "converged_fraction": float(sol["converged"].mean()),
        "retried": int(sol["retried"]),
        "iterations_mean": float(sol["iterations"].mean()),
        "solve_seconds": float(sol["seconds"]),
    }


def decide(adam: dict, lm: dict) -> bool:
    """The rule fixed before the run (the module docstring)."""
    return (
        lm["true_median_mm"] <= 1.1 * adam["true_median_mm"]
        and lm["true_p90_mm"] <= 1.1 * adam["true_p90_mm"]
        and lm["solve_seconds"] <= 0.5 * adam["solve_seconds"]
    )


def present(result: dict) -> dict:
    """Its table on the measurements page (:mod:`results_format`)."""
    v = result["variants"]
    table = {
        "title": "The IK's step: the paper's Adam against damped Gauss-Newton (validation spiral, arm2_ee)",
        "header": [
            "solver",
            "median (mm)",
            "p90 (mm)",
            "belief median (mm)",
            "iterations per point",
            "solve (s)",
            "time / Adam's",
        ],
        "rows": [
            [
                x["solver"],
                fmt(x["true_median_mm"], 3),
                fmt(x["true_p90_mm"], 3),
                fmt(x["belief_median_mm"], 2),
                fmt(x["iterations_mean"], 3),
                fmt(x["solve_seconds"], 3),
                fmt(x["solve_seconds"] / v["adam"]["solve_seconds"], 2),
            ]
            for x in (v["adam"], v["lm"])
        ],
        "note": (
            f"{result['points']} points of the chapter's spiral turned 90 degrees about its axis, solved through the "
            f"shipped arm2_ee model at {v['lm']['threshold_m2']:g} m^2 and executed in pybullet; true error by forward "
            f"kinematics; both solvers in one run. Rule: the damped step ships if its median and p90 are within 10% of "
            f"Adam's and it takes at most half the time. Decision: {'ship' if result['ship_lm'] else 'keep Adam'}."
        ),
    }
    return {"tables": [table]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=1000, help="spiral points (the book's 1000)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.points < 2:
        ap.error("--points must be at least 2")
    sm, meta = load_shipped("arm2_ee")
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=shipped_ee_threshold(meta, "arm2_ee")))
    robot = load_robot(meta["recipe"]["robot"])
    targets = validation_spiral(args.points)
    start = np.asarray(SpiralConfig().start_deg, float)
    variants = {}
    for solver in ("adam", "lm"):
        variants[solver] = v = _measure(ee, robot, targets, start, solver)
        print(f"{solver}: median {v['true_median_mm']:.2f} mm, p90 {v['true_p90_mm']:.2f}, {v['solve_seconds']:.0f} s")
    result = {
        "benchmark": "ik_solver",
        "date_utc": utc_timestamp(),
        **provenance(),
        "model": "arm2_ee",
        "points": args.points,
        "targets": "validation spiral: the chapter's turned 90 deg about its axis",
        "variants": variants,
        "ship_lm": decide(variants["adam"], variants["lm"]),
    }
    path = write(args.out, result, present)
    print(f"ship the damped step: {result['ship_lm']}; written to {path}")


if __name__ == "__main__":
    main()
