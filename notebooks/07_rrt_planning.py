# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 7. Planning around obstacles with two self-models
#
# *Paper: Results "Motion Planning" (Fig. 3b).*
#
# Two learnt models and no kinematic equations: the whole-body self-model says whether a
# configuration touches an obstacle (any occupied query point inside an obstacle grown by a safety
# margin), the end-effector self-model turns the goal position into goal configurations by
# gradient IK. RRT searches joint space between them. The simulator then plays every plan on the
# true robot, densely, and checks contact with pybullet: a plan that touches anything there is a
# failure, whatever the self-model believed.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"

# %%
from pathlib import Path

import matplotlib.pyplot as plt

from ffksm_lite.claims import ClaimChecks
from ffksm_lite.experiments import planning_experiment
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.plan import PlannerConfig, load_scene
from ffksm_lite.profiles import get_profile
from ffksm_lite.shipped import data_dir

P = get_profile(profile)
run = Path(run_dir)
scene_path = data_dir() / "scenes" / "rrt_scene.json"
scene = load_scene(scene_path)
print(scene.description)
for b in scene.boxes:
    print(f"  box at {b.center_m} m, size {b.size_m} m")

# %% [markdown]
# ## The experiment
#
# Random problems in the book's scene: a start configuration that is free on the true robot and a
# goal end-effector position that some other free configuration reaches, both free with the
# safety margin (a planner that keeps 2 cm from everything cannot start or end closer). Safety
# margin 2 cm, chosen before measuring; the collision test is also scored against pybullet on random
# configurations (false alarms: free configurations the self-model calls colliding; misses: the
# reverse, the dangerous kind). A problem counts as **solved** only on the true robot: its plan is
# collision-free there and the true end effector (forward kinematics of the final configuration)
# ends within 2 cm of the goal, a tolerance fixed before measuring (the planner stops when the
# self-model *believes* it is within 1 cm).

# %%
result = planning_experiment(
    scene_path,
    n_problems=P.plan_problems,
    n_check_configs=P.plan_check_configs,
    margin_m=0.02,
    seed=0,
    config=PlannerConfig(time_limit_s=30.0),
)
c = result.collision_test
print(
    f"collision test: {c.checks_per_s:.0f} configurations/s; on {c.configs} random configurations "
    f"{c.false_alarms} false alarms ({100 * c.false_alarm_rate:.1f}% of the free ones), "
    f"{c.misses} misses ({100 * c.miss_rate:.1f}% of the colliding ones)"
)
print(
    f"{result.problems} problems: {result.planned} planned, {round(result.free_rate * result.problems)} verified free on the "
    f"true robot, {result.planned_but_collided_on_robot} planned paths touched something on the true robot, "
    f"{round(result.success_rate * result.problems)} solved (free and within {result.goal_tol_mm:.0f} mm of the goal)"
)
e = result.true_goal_error_mm
print(
    f"planning time median {result.seconds_median:.1f} s (max {result.seconds_max:.1f} s); "
    f"path length median {result.path_length_deg_median} deg"
)
if e:
    print(f"true end-effector error at the goal: median {e.median:.1f} mm, p90 {e.p90:.1f} mm, max {e.max:.1f} mm")
for r in result.rows:
    if not r.success:
        goal = f", true goal error {r.true_goal_error_mm:.1f} mm" if r.true_goal_error_mm is not None else ""
        print(f"  problem {r.problem}: {r.reason}; {r.verification}{goal}")

# %%
rows = result.rows
fig, ax = plt.subplots(1, 2, figsize=(10, 3))
ax[0].bar(
    ["solved", "free, goal\nmissed", "planned,\ncollided", "not planned"],
    [
        sum(r.success for r in rows),
        sum(r.free and not r.success for r in rows),
        result.planned_but_collided_on_robot,
        sum(not r.planned for r in rows),
    ],
    color=["C2", "C1", "C3", "grey"],
)
ax[0].set(ylabel="problems")
ax[1].hist([r.seconds for r in rows], bins=15)
ax[1].set(xlabel="planning time (s)", ylabel="problems")
fig.tight_layout()

# %% [markdown]
# ## The claims
#
# No plan the self-model produced touched an obstacle, the ground or the robot itself when played
# on the true robot (required: zero; the margin and the dense verification are what make it hold),
# and, as a floor, the planner solves at least half the problems on the true robot. The paper shows
# one plan and reports no rate, so the solved share, the true goal errors and the collision test's
# disagreement with the truth are reported beside it.

# %%
claims = ClaimChecks("07_rrt_planning")
scale = f"{profile}, {result.problems} problems, margin {result.margin_m:g} m"
claims.check("rrt_collided", result.planned_but_collided_on_robot, scale=scale)
claims.check("rrt_true_success", result.success_rate, scale=scale)
claims.check("rrt_true_goal_error_median_mm", e.median if e else None, scale=scale)
claims.check("rrt_time_max_s", result.seconds_max, scale=scale)
checked = f"{profile}, {c.configs} random configurations"
claims.check("collision_false_alarms", c.false_alarm_rate, scale=checked)
claims.check("collision_misses", c.miss_rate, scale=checked)
save_metrics(run, "07_rrt_planning", {"profile": profile, **{k: v for k, v in result.to_dict().items() if k != "rows"}}, claims)
print(claims.summary())
claims.assert_floors()
