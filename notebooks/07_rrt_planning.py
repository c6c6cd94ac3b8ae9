# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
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

from ffksm_lite.notebooks import save_metrics
from ffksm_lite.plan import PlannerConfig, load_scene, planning_experiment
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
# reverse, the dangerous kind).

# %%
result = planning_experiment(scene_path, n_problems=P.plan_problems, margin_m=0.02, seed=0,
                             config=PlannerConfig(time_limit_s=30.0), n_check_configs=P.plan_check_configs)
s = result["summary"]
c = s["collision_test"]
print(f"collision test: {c['checks_per_s']:.0f} configurations/s; on {c['configs']} random configurations "
      f"{c['false_alarms']} false alarms ({100 * c['false_alarm_rate']:.1f}% of the free ones), "
      f"{c['misses']} misses ({100 * c['miss_rate']:.1f}% of the colliding ones)")
print(f"{s['problems']} problems: {s['planned']} planned, {int(s['success_rate'] * s['problems'])} verified free on the true robot, "
      f"{s['planned_but_collided_on_robot']} planned paths touched something on the true robot")
print(f"planning time median {s['seconds_median']:.1f} s (max {s['seconds_max']:.1f} s); "
      f"path length median {s['path_length_deg_median']} deg; true end-effector error at the goal median {s['true_goal_error_mm_median']} mm")
for r in result["rows"]:
    if not r["success"]:
        print(f"  problem {r['problem']}: {r['reason']}; {r['verification']}")

# %%
rows = result["rows"]
fig, ax = plt.subplots(1, 2, figsize=(10, 3))
ax[0].bar(["verified", "planned,\ncollided", "not planned"],
          [sum(r["success"] for r in rows), s["planned_but_collided_on_robot"], sum(not r["planned"] for r in rows)], color=["C2", "C3", "grey"])
ax[0].set(ylabel="problems")
ax[1].hist([r["seconds"] for r in rows], bins=15)
ax[1].set(xlabel="planning time (s)", ylabel="problems")
fig.tight_layout()
save_metrics(run, "07_rrt_planning", {"profile": profile, **s})

# %% [markdown]
# ## The claims
#
# No plan the self-model produced touched an obstacle, the ground or the robot itself when played
# on the true robot (the goal is zero; the margin and the dense verification are what make it
# hold), and the planner solves most problems.

# %%
assert s["planned_but_collided_on_robot"] == 0, f"{s['planned_but_collided_on_robot']} planned paths collided on the true robot"
assert s["success_rate"] >= 0.5, f"success rate {s['success_rate']:.2f}"
print("claims hold")
