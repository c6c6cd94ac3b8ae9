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
# # 6. Following a spiral with the self-model as the only kinematics
#
# *Paper: Results "Motion Planning" (Fig. 3a); Methods "Generation of Spiral Trajectory",
# "Utilizing FFKSM for Joint Angle Optimization"; Extended Data Fig. 4.*
#
# The robot has no kinematic equations, only its end-effector self-model (chapter 5): where it
# believes its end effector is, for any joint angles, differentiably. Inverse kinematics is then
# gradient descent on the angles: Adam (lr 0.04) lowers the squared distance between the believed
# end effector and the target until it is below 2.5e-7 m^2 (0.5 mm), or 1000 iterations pass. Along the
# spiral each point starts from the previous solution. Where that warm start stalls in a local
# minimum, the solver restarts from the configurations the model itself maps nearest to the
# target (`ffksm_lite.tasks.ik.map_starts`: the self-model puts the end effector at J + R(A0, A1) e'(A2, A3),
# and a coarse table of e' is cheap), and keeps the converged one nearest the previous
# configuration.
#
# What the paper could not do on hardware, the simulator can: execute the solved joint trajectory
# on the true arm and measure, by forward kinematics, how far the real end effector is from the
# spiral.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"

# %%
from pathlib import Path

import matplotlib.pyplot as plt

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.tasks.ik import SPIRAL_OFFSET_M, spiral_paper_frame
from ffksm_lite.tasks.spiral import spiral_experiment

P = get_profile(profile)
run = Path(run_dir)

# %% [markdown]
# ## The spiral (Extended Data Fig. 4)
#
# 1000 points, $t$ evenly spaced over $[0, 4\pi]$ (`ffksm_lite.tasks.ik.spiral_paper_frame`), in metres:
#
# $$x = 0.01\, t + 0.02, \qquad y = 0.008\, t \sin t, \qquad z = 0.008\, t \cos t + 0.08 .$$
#
# The paper prints the third equation as "$y = 0.008 \times t \times \cos(t) + 0.08$"; its text calls
# it the z-coordinate, so it means z. It is given in the paper robot's frame, and its near end is
# closer to the base than the book's arm can reach, so the book moves it by a fixed offset into
# Arm 2's workspace (`ffksm_lite.tasks.ik.spiral_world`, checked against the true kinematics in
# `tests/test_ik.py`): the $n$-th of $N$ targets is
#
# $$x^*_n = \left(x(t_n), y(t_n), z(t_n)\right) + (0.08, 0, 0.14),
# \qquad t_n = \frac{4 \pi n}{N - 1}, \quad n = 0, \dots, N - 1,$$
#
# with $N = 1000$ at the book profile and fewer points along the same curve at smaller ones.

# %%
spiral = spiral_paper_frame(1000)
fig = plt.figure(figsize=(4.5, 4))
ax = fig.add_subplot(projection="3d")
ax.plot(*spiral.T, lw=1)
ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="the paper's spiral (its robot's frame)")
print(f"placed in the book's world by + {SPIRAL_OFFSET_M} m")

# %% [markdown]
# **Figure 6.1.** The paper's spiral in its own robot's frame, axes in metres: 1000 points for
# $t \in [0, 4\pi]$, advancing along x from 0.02 to about 0.15 m while circling in the y-z plane
# with a radius that grows from 0 to about 0.1 m around z = 0.08 m. It is drawn before the book's
# offset; the targets solved below are this curve moved by (0.08, 0, 0.14) m.

# %% [markdown]
# ## Solve, then execute on the true arm
#
# The paper's end effector (Results, "Motion Planning Using FFKSM") is the mean of the query points
# of non-zero density, for joint angles $-90^{\circ} \le \theta_i \le 90^{\circ}$:
#
# $$Q_{occupied} = \{q \in Q \mid \sigma(q) > 0\},
# \qquad p_{ee}(\theta) = \frac{1}{|Q_{occupied}|} \sum_{q \in Q_{occupied}} q .$$
#
# The book's (`ffksm_lite.selfmodel.query.EndEffectorModel.world`, measured against forward kinematics in
# chapter 5) weighs the points of a grid $G$ fixed in the virtual frame X' (4 mm apart around the
# end effector) by their occupancy above the model's threshold $\tau$, and rotates the result into
# the world, for $\theta = (A_0, A_1, A_2, A_3)$ in radians:
#
# $$p_{ee}(\theta) = J + R_{\mathrm{yaw}}(A_0)\, R_{\mathrm{pitch}}(A_1)\, \frac{\sum_{q' \in G} w(q')\, q'}{\sum_{q' \in G} w(q')},
# \qquad w(q') = \max\left(0, \sigma(q')\, \alpha(q') - \tau\right),$$
#
# with $\sigma \alpha$ evaluated at $(A_2, A_3)$. The plain mean of a set of fixed points moves only
# when points enter or leave the set: it jumps, and on a fixed grid it has no gradient in $A_2$ and
# $A_3$; the weights fall to zero at the threshold instead, and occupancy, not density alone, is what
# the images fix (chapter 5; the decisions page, "The end effector"). The book's $p_{ee}$ is differentiable in all
# four angles: in $A_0$ and $A_1$ through the rotation, in $A_2$ and $A_3$ through the network.
#
# IK for one target $x^*$ (`ffksm_lite.tasks.ik.solve_ik`) minimises
#
# $$\mathcal{L}(\theta) = \lVert p_{ee}(\theta) - x^* \rVert^2$$
#
# with Adam at the paper's learning rate, on the angles in radians, clipped to the joint limits after
# every step (a fresh optimiser for every start, $m_0 = v_0 = 0$; PyTorch's $\beta_1 = 0.9$,
# $\beta_2 = 0.999$, $\epsilon = 10^{-8}$, which the paper does not give):
#
# $$g_t = \nabla_{\theta} \mathcal{L}(\theta_{t-1}), \qquad m_t = \beta_1 m_{t-1} + (1 - \beta_1)\, g_t,
# \qquad v_t = \beta_2 v_{t-1} + (1 - \beta_2)\, g_t^2,$$
#
# $$\theta_t = \mathrm{clip}_{[-\pi/2,\, \pi/2]}\left(\theta_{t-1} -
# \eta\, \frac{m_t / (1 - \beta_1^t)}{\sqrt{v_t / (1 - \beta_2^t)} + \epsilon}\right), \qquad \eta = 0.04 .$$
#
# It stops at the first $t$ with $\mathcal{L}(\theta_t) < 2.5 \times 10^{-7}\ \mathrm{m}^2$ (0.5 mm), at $t = 1000$, or
# when the best loss has fallen by less than 1% over the last 100 iterations (the book's patience),
# and answers with the iterate of lowest loss. Two readings of the paper here: it names an MSE loss,
# and the book sums the three squared coordinate differences (three times their mean); and it prints
# the threshold as "10e-5", read as ${10}^{-5}$ (literally ${10}^{-4}$; as a mean over coordinates that
# would stop up to 17 mm from the target). The book departs from it and stops at $2.5 \times {10}^{-7}$: at
# ${10}^{-5}\ \mathrm{m}^2$ a solve may stop 3.2 mm short, and the spiral's consecutive targets are
# about 0.4 mm apart, so a warm start that "converged" for the last target is kept unmoved for the
# next ones and the solution trails the spiral. The threshold was chosen on a validation spiral (this
# chapter's, turned 90 degrees about its axis; `benchmarks/ik_threshold.py`, the measurements page):
# the loosest whose median and p90 come within 10% of the best tested.
#
# Along the spiral (`ffksm_lite.tasks.ik.solve_trajectory`) point $n$ starts from the solution of point
# $n - 1$, the first from $(0, 30, 45, 45)$ degrees. A point whose warm start does not converge is
# retried from up to four map starts (`ffksm_lite.tasks.ik.map_starts`: the configurations of a 10 degree
# grid, at least 30 degrees apart, that minimise
# $\lVert J + R_{\mathrm{yaw}}(A_0) R_{\mathrm{pitch}}(A_1)\, e'(A_2, A_3) - x^* \rVert$ over a coarse table
# of the end effector $e'$ in X'), and of the converged tries the one that moves least
# is kept, $\operatorname{argmin} \max_j |\theta_j - \theta_{n-1,j}|$ (the paper's rule for several
# solutions; with none converged, the lowest loss).
#
# Executed (`ffksm_lite.tasks.ik.execute_trajectory`), each solution is commanded on the simulated arm and
# held until every joint is within 0.1 degree or 1 s passes; the joints $\tilde{\theta}_n$ are then
# read, the waypoint counts as reached if every joint is within 0.5 degree of its command (chapter 1's
# capture rule, the paper's), and the true error is
#
# $$e_n = \lVert p_{\mathrm{FK}}(\tilde{\theta}_n) - x^*_n \rVert$$
#
# in mm, beside the self-model's belief $\lVert p_{ee}(\theta_n) - x^*_n \rVert$ and the gap between the
# two, $\lVert p_{ee}(\theta_n) - p_{\mathrm{FK}}(\tilde{\theta}_n) \rVert$. Until a book run showed
# otherwise the book also counted a waypoint as reached only within 0.1 degree: pybullet's position
# motors settle up to about 0.11 degree off under gravity at some of the spiral's poses, and 6 of its
# 1,000 waypoints counted as not reached although nothing blocked them. The error above is measured
# at the angles read, so the rule decides only what counts as reached; the largest settling error is
# printed below.

# %%
n_points = P.spiral.points
result = spiral_experiment(P.spiral)
err = result.true_error_mm
print(
    f"{n_points} points solved in {result.solve_seconds:.1f} s ({result.iterations_mean:.1f} iterations per point, "
    f"{100 * result.converged_fraction:.0f}% below the loss threshold, {result.retried_points} retried from map starts)"
)
print(f"true end-effector error: median {err.median:.1f} mm, 90th percentile {err.p90:.1f} mm, max {err.max:.1f} mm")
print(
    f"{100 * result.waypoints_reached_fraction:.1f}% of the waypoints reached; the motors settled at most "
    f"{result.settle_error_max_deg:.2f} degree from a command"
)
print(
    f"what the self-model believed: median {result.belief_error_mm.median:.1f} mm from the target; "
    f"belief vs truth median {result.belief_vs_truth_mm.median:.1f} mm"
)

# %%
targets, belief, true = result.targets_world_m, result.believed_world_m, result.true_world_m
fig = plt.figure(figsize=(12, 4))
ax = fig.add_subplot(1, 2, 1, projection="3d")
ax.plot(*targets.T, "k-", lw=1, label="target")
ax.plot(*belief.T, "g--", lw=1, label="self-model's belief")
ax.plot(*true.T, "r-", lw=1, label="true path (FK)")
ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
ax.legend(fontsize=7)
ax = fig.add_subplot(1, 2, 2)
q = result.measured_deg
for j in range(4):
    ax.plot(q[:, j], label=f"A{j}")
ax.set(xlabel="spiral point", ylabel="joint angle (deg)", title="executed joint trajectory")
ax.legend(fontsize=7)
fig.tight_layout()

# %% [markdown]
# **Figure 6.2.** Left: the spiral in the book's world frame, axes in metres, as the target (black),
# where the self-model believes its end effector is at each solution (green, dashed) and where the
# true end effector is, by forward kinematics of the executed joints (red). Right: the four executed
# joint angles $A_0$ to $A_3$ in degrees against the index of the spiral point. Look for the red path
# lying on the black one, and for joint curves without jumps (a jump is a change of configuration).

# %%
fig, ax = plt.subplots(figsize=(6, 2.8))
ax.plot(result.true_error_per_point_mm)
ax.set(xlabel="spiral point", ylabel="true error (mm)", yscale="log")
fig.tight_layout()

# %% [markdown]
# **Figure 6.3.** The true end-effector error $e_n$ in mm (logarithmic axis) at each point of the
# spiral, against the point's index. Look for an error that stays at a few millimetres along the whole
# spiral; stretches or spikes above 10 mm mark points where IK stalled or where the self-model's end
# effector is off.

# %% [markdown]
# ## The claim
#
# The true end effector follows the spiral. The chapter asserts that every waypoint was reached
# by the simulated motors and, as a floor, a median true error under 10 mm at any profile and
# the book floors at book scale (set near what the book measured); the book's targets (3 mm
# median, 6 mm 90th percentile: a half-degree end effector) are reported beside it. IK through the
# end-effector model cannot be much more accurate than that model itself (chapter 5 measures its
# error against forward kinematics); the authors' stored end-effector comparisons show 14 to 21 mm.

# %%
claims = ClaimChecks("06_ik_spiral", profile)
scale = f"{profile}, {n_points} points"
claims.check("spiral_reached", result.waypoints_reached_fraction, scale=scale)
claims.check("spiral_error_median_mm", err.median, scale=scale)
claims.check("spiral_error_p90_mm", err.p90, scale=scale)
claims.check("spiral_solve_s_per_1000", result.solve_seconds * 1000 / n_points, scale=scale)
save_metrics(run, "06_ik_spiral", {"profile": profile, **result.to_dict()}, claims)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** Solve one target of the spiral from two starts, the
#    chapter's and the mirror image of its elbow. Predict whether both converge, and whether to the
#    same joint angles, before running the cell below. *Hint:* a 4-joint arm reaches most points of
#    its workspace in more than one way; gradient descent finds the nearest.
# 2. **Explain a failure.** The paper's rule starts each target from the previous solution. Why
#    does that keep the path smooth, and when does it fail (chapter 6's retries from the map)?
#    *Hint:* a local minimum of the learnt field near the spiral's far end.
# 3. **Implement a variant.** Replace the spiral by a straight line of 50 points between its first
#    and its last target (`np.linspace`) and solve it with `ffksm_lite.tasks.ik.solve_trajectory`.
#    Predict where the true error is largest. *Hint:* the end-effector model's own error grows
#    toward the edge of the workspace.

# %%
import numpy as np

from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.ik import IKConfig, solve_ik

ee_sm, ee_meta = load_shipped("arm2_ee")
ee_model = EndEffectorModel(ee_sm, EndEffectorConfig(threshold=shipped_ee_threshold(ee_meta)))
target = result.targets_world_m[len(result.targets_world_m) // 2]
for start in ((0.0, 30.0, 45.0, 45.0), (0.0, 30.0, -45.0, -45.0)):
    sol = solve_ik(ee_model, target, start, IKConfig(max_iterations=200))
    print(f"start {start}: converged={sol.converged} after {sol.iterations} iterations at {np.round(sol.angles_deg, 1)} deg")
