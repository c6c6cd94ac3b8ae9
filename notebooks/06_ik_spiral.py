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
# end effector and the target until it is below 1e-5 m^2, or 1000 iterations pass. Along the
# spiral each point starts from the previous solution. Where that warm start stalls in a local
# minimum, the solver restarts from the configurations the model itself maps nearest to the
# target (`ffksm_lite.ik.map_starts`: the self-model puts the end effector at J + R(A0, A1) e'(A2, A3),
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

from ffksm_lite.claims import ClaimChecks
from ffksm_lite.experiments import spiral_experiment
from ffksm_lite.ik import SPIRAL_OFFSET_M, spiral_paper_frame
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile

P = get_profile(profile)
run = Path(run_dir)

# %% [markdown]
# ## The spiral (Extended Data Fig. 4)
#
# 1000 points, t from 0 to 4 pi: x = 0.01 t + 0.02, y = 0.008 t sin t, z = 0.008 t cos t + 0.08
# (the paper prints the third as y; it means z). It is given in the paper robot's frame, and its
# near end is closer to the base than the book's arm can reach, so the book moves it by a fixed
# offset into Arm 2's workspace (checked against the true kinematics in `tests/test_ik.py`).

# %%
spiral = spiral_paper_frame(1000)
fig = plt.figure(figsize=(4.5, 4))
ax = fig.add_subplot(projection="3d")
ax.plot(*spiral.T, lw=1)
ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="the paper's spiral (its robot's frame)")
print(f"placed in the book's world by + {SPIRAL_OFFSET_M} m")

# %% [markdown]
# ## Solve, then execute on the true arm

# %%
n_points = P.spiral_points
result = spiral_experiment("arm2_ee", n_points)
err = result.true_error_mm
print(
    f"{n_points} points solved in {result.solve_seconds:.1f} s ({result.iterations_mean:.1f} iterations per point, "
    f"{100 * result.converged_fraction:.0f}% below the loss threshold, {result.retried_points} retried from map starts)"
)
print(f"true end-effector error: median {err.median:.1f} mm, 90th percentile {err.p90:.1f} mm, max {err.max:.1f} mm")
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

# %%
fig, ax = plt.subplots(figsize=(6, 2.8))
ax.plot(result.true_error_per_point_mm)
ax.set(xlabel="spiral point", ylabel="true error (mm)", yscale="log")
fig.tight_layout()

# %% [markdown]
# ## The claim
#
# The true end effector follows the spiral. The chapter asserts that every waypoint was reached
# by the simulated motors and, as a floor, a median true error under 10 mm at any profile; the
# book's targets (5 mm median, 10 mm 90th percentile) are reported beside it. IK through the
# end-effector model cannot be much more accurate than that model itself (chapter 5 measures its
# error against forward kinematics); the authors' stored end-effector comparisons show 14 to 21 mm.

# %%
claims = ClaimChecks("06_ik_spiral")
scale = f"{profile}, {n_points} points"
claims.check("spiral_reached", result.waypoints_reached_fraction, scale=scale)
claims.check("spiral_error_median_mm", err.median, scale=scale)
claims.check("spiral_error_p90_mm", err.p90, scale=scale)
claims.check("spiral_solve_s_per_1000", result.solve_seconds * 1000 / n_points, scale=scale)
save_metrics(run, "06_ik_spiral", {"profile": profile, **result.to_dict()}, claims)
print(claims.summary())
claims.assert_floors()
