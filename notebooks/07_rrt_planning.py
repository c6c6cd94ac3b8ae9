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

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.tasks.planning import planning_experiment
from ffksm_lite.tasks.rrt import load_scene

P = get_profile(profile)
run = Path(run_dir)
scene = load_scene(P.planning.scene_path())
print(scene.description)
for b in scene.boxes:
    print(f"  box at {b.center_m} m, size {b.size_m} m")

# %% [markdown]
# ## The collision test, the goal and RRT
#
# The whole-body model's collision test (`ffksm_lite.tasks.rrt.CollisionChecker`) asks the model about a
# grid $G$ of points 1 cm apart inside every obstacle box grown by the margin $m$ (a point $x$ with
# $|x_k - c_k| \le s_k / 2 + m$ on each axis $k$, for a box of centre $c$ and size $s$) and inside the
# layer from the ground up to $m$, keeping the points within the reach $r$ of J. A configuration
# $\theta = (A_0, A_1, A_2, A_3)$ collides when any of them is occupied:
#
# $$\mathrm{collides}(\theta) \iff \max_{x \in G} \sigma(x; \theta)\, \alpha(x; \theta) > \tau ,$$
#
# with the occupancy evaluated at $X' = R_{\mathrm{pitch}}(A_1)^\top R_{\mathrm{yaw}}(A_0)^\top (x - J)$ and
# $(A_2, A_3)$, and $\tau$ the whole-body model's threshold (chapter 5). Coarse to fine
# (`CollisionChecker.collides`): every second grid point on each axis first, an eighth of $G$; a
# maximum there above $\tau$ collides, one at most $\tau / 4$ is called free without the other points,
# and only the configurations in between are tested on the rest. The paper's test is "query points
# with non-zero density" inside the obstacle region: the book thresholds occupancy, grows the
# obstacles by $m = 2$ cm and adds the ground (README, "Planning").
#
# The end-effector model gives the goal. The goal is a position $x_{\mathrm{goal}}$; chapter 6's IK
# through the end-effector model (400 iterations per start), from the start configuration and then
# from up to 11 map starts, looks for a configuration with
# $\lVert p_{ee}(\theta_{\mathrm{goal}}) - x_{\mathrm{goal}} \rVert \le 1$ cm that the collision test
# calls free; the first one becomes the goal of the search. The paper says only that this model
# "provides heuristics and guides the trajectory generation process"; here its guidance is that goal
# configuration, and the goal-biased sampling below that pulls the tree toward it.
#
# RRT (`ffksm_lite.tasks.rrt.plan_rrt`) searches joint space in degrees with a seeded generator. It first
# tries the straight edge from the start to the goal; otherwise, at every extension, with
# $\mathcal{T}$ the tree,
#
# $$s = \theta_{\mathrm{goal}} \text{ with probability } 0.2, \text{ else } s \sim \mathcal{U}([-90, 90]^4),
# \qquad \theta_{\mathrm{near}} = \operatorname{argmin}_{\theta \in \mathcal{T}} \lVert \theta - s \rVert_2 ,$$
#
# $$\theta_{\mathrm{new}} = \theta_{\mathrm{near}} +
# \min\left(1, \frac{10^{\circ}}{\lVert s - \theta_{\mathrm{near}} \rVert_2}\right) (s - \theta_{\mathrm{near}}) ,$$
#
# and $\theta_{\mathrm{new}}$ joins the tree if the edge to it is free. An edge from $a$ to $b$ is free when
# the collision test calls every configuration on it free, checked every 2 degrees of the largest
# joint:
#
# $$a + \frac{k}{n} (b - a), \quad k = 1, \dots, n,
# \qquad n = \left\lceil \frac{\lVert b - a \rVert_{\infty}}{2^{\circ}} \right\rceil .$$
#
# The tree reaches the goal when a new node lies within 10 degrees (Euclidean) of $\theta_{\mathrm{goal}}$
# and the edge to it is free, and gives up after 3000 nodes or 30 s. The path found is shortened
# (100 random shortcuts, kept where the edge is free), smoothed by two passes of corner cutting,
# $\theta_i \leftarrow \theta_i + \frac{1}{2} \left( \frac{1}{2} (\theta_{i-1} + \theta_{i+1}) - \theta_i \right)$
# where both new edges are free, and resampled every 2 degrees.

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
#
# The problems (`ffksm_lite.tasks.planning.planning_experiment`): two configurations $a$ and $b$ drawn
# uniformly from $[-90, 90]^4$ degrees, kept when both are free on the true robot with the margin
# (pybullet's closest points); the start is $a$, the goal $x_{\mathrm{goal}} = p_{\mathrm{FK}}(b)$. The
# verification (`ffksm_lite.tasks.rrt.verify_on_robot`) resamples the plan every 0.5 degree of the largest
# joint, sets each configuration in pybullet and fails at the first contact with an obstacle, the
# ground (other than the base) or the robot itself. With $\tilde{\theta}_K$ the joints read at the
# plan's last configuration,
#
# $$\mathrm{solved} \iff \text{no contact on the replayed plan} \ \text{and}
# \ \lVert p_{\mathrm{FK}}(\tilde{\theta}_K) - x_{\mathrm{goal}} \rVert \le 2\ \mathrm{cm} .$$
#
# The collision test's scores count, among random configurations, the free ones it calls colliding
# (false alarms, as a share of the free) and the colliding ones it calls free (misses, as a share of
# the colliding), with pybullet's contact as the truth. That truth has no margin, so configurations
# that only come within 2 cm of an obstacle or the ground count as false alarms: the margin makes
# some by design. So the chapter also counts the false alarms among the configurations *clear* of
# the margin (no link within 2 cm of anything, by pybullet's distance query), which are the
# self-model's own error.

# %%
result = planning_experiment(P.planning)
c = result.collision_test
print(
    f"collision test: {c.checks_per_s:.0f} configurations/s; on {c.configs} random configurations "
    f"{c.false_alarms} false alarms ({100 * c.false_alarm_rate:.1f}% of the free ones), "
    f"{c.misses} misses ({100 * c.miss_rate:.1f}% of the colliding ones); among the {c.clear} clear of the "
    f"{100 * result.margin_m:.0f} cm margin, {c.false_alarms_clear} false alarms ({100 * c.false_alarm_rate_clear:.1f}%)"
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
if e.n:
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
# **Figure 7.1.** Left: the number of problems by outcome on the true robot: solved (green),
# collision-free but ending more than 2 cm from the goal (orange), planned but touching something
# when replayed in pybullet (red), and not planned (grey). Right: a histogram of the planning time in
# seconds over the problems. The red bar must be empty (no plan may touch anything on the true robot);
# look for most problems in the green bar and for planning times well inside the 30 s limit.

# %% [markdown]
# ## The claims
#
# No plan the self-model produced touched an obstacle, the ground or the robot itself when played
# on the true robot (required: zero; the margin and the dense verification are what make it hold),
# and, as a floor, the planner solves at least half the problems on the true robot. The paper shows
# one plan and reports no rate, so the solved share, the true goal errors and the collision test's
# disagreement with the truth are reported beside it.

# %%
claims = ClaimChecks("07_rrt_planning", profile)
scale = f"{profile}, {result.problems} problems, margin {result.margin_m:g} m"
claims.check("rrt_collided", result.planned_but_collided_on_robot, scale=scale)
claims.check("rrt_true_success", result.success_rate, scale=scale)
claims.check("rrt_true_goal_error_median_mm", e.median if e else None, scale=scale)
claims.check("rrt_time_max_s", result.seconds_max, scale=scale)
checked = f"{profile}, {c.configs} random configurations"
claims.check("collision_false_alarms", c.false_alarm_rate, scale=checked)
claims.check("collision_misses", c.miss_rate, scale=checked)
claims.check("collision_false_alarms_clear", c.false_alarm_rate_clear, scale=checked)
save_metrics(run, "07_rrt_planning", {"profile": profile, **{k: v for k, v in result.to_dict().items() if k != "rows"}}, claims)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** The collision test grows every obstacle and the ground by
#    the margin. Predict how many of 50 random configurations it calls colliding with no margin and
#    with 2 cm, before running the cell below. *Hint:* most of the book's arm's poses keep it well
#    away from the boxes, but not from the floor.
# 2. **Explain a failure.** A plan is checked every 2 degrees along its edges. Why can a plan still
#    touch an obstacle on the true robot between two checked configurations, and what bounds how
#    deep it can go? *Hint:* how far does the end effector move when the largest joint turns 2 degrees?
# 3. **Implement a variant.** Plan with the goal bias at zero
#    (`PlanningConfig(problems=2, planner=PlannerConfig(goal_bias=0.0))`) and compare the nodes and
#    seconds each problem takes. *Hint:* without it the tree grows without looking at the goal.

# %%
import numpy as np

from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.rrt import CollisionChecker

body_sm, body_meta = load_shipped("arm2_body")
qs = np.random.default_rng(1).uniform(-90, 90, (50, 4))
for margin_m in (0.0, 0.02):
    checker = CollisionChecker(body_sm, scene, body_meta["occupancy_threshold"]["chosen"], margin_m)
    print(f"margin {100 * margin_m:.0f} cm: {int(checker.collides(qs).sum())} of {len(qs)} configurations called colliding")
