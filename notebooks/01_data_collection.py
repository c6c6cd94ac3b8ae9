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
# # 1. Data collection: a robot babbling in front of one camera
#
# *Paper: Results, first paragraphs and Fig. 2A; Methods, "Robot Hardware" and "Data Collection and Input Preparation".*
#
# The paper's robot learns its body from nothing but joint readings and pictures taken by one
# fixed camera while it moves at random ("motor babbling"). This chapter builds that setting in
# simulation:
#
# 1. three 4-joint arms designed from the paper's description (Arm 1, Arm 2, and Arm 3 = Arm 2 with
#    a bent link, the "damaged" robot);
# 2. a camera 1 m in front of the robot, aimed at the intersection of its first two joint axes,
#    42 degree field of view, 100x100 frames;
# 3. the paper's feedback rule: a frame is captured once every joint is within 0.5 degree of its
#    command, and a command not reached within 1 s counts as a collision and is dropped;
# 4. babbling over a 9 degree grid of the action space, saved as a dataset with a manifest.
#
# The simulator also records what the paper never had: the exact silhouette of the robot in every
# frame and the exact end-effector position. Later chapters measure the learned self-model against
# them.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.collection.babble import BabbleSchedule, move_with_feedback
from ffksm_lite.collection.segment import mask_iou
from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.robot.arms import ARM_NAMES, ArmDimensions, load_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.viz import plots

P = get_profile(profile)
run = Path(run_dir)
print(P)

# %% [markdown]
# ## The three arms
#
# Each arm is generated as a URDF from a handful of parameters (`ffksm_lite.robot.arms`). All share a
# base with a yaw joint A0 and a pitch joint A1 whose axes meet at the point **J**, 0.10 m above the
# floor; then two more joints A2, A3 and an end effector. Arm 1's third motor is turned 90 degrees
# (A2 turns about x instead of y); Arm 3's forearm is bent by 30 degrees. The parts the pitch joint
# carries are painted black with a blue end effector (Arm 2 and 3), as in the paper; the base and
# turntable are left unpainted grey (chapter 2 explains why that matters).

# %%
robots = {name: load_robot(name) for name in ARM_NAMES}
for name, r in robots.items():
    top = r.link_poses(np.zeros(4))[r.ee_link][2, 3] + ArmDimensions().ee_size_m
    axes = {j.name: np.round(j.axis, 3).tolist() for j in r.joints if j.kind == "revolute"}
    print(f"{name}: height at zero {top * 1000:.0f} mm, J = {r.J_world}, joint axes {axes}")

# %%
poses_deg = [(0, 0, 0, 0), (40, 30, -50, 60), (-60, -45, 70, -30), (80, 60, 40, 50), (-20, 75, -80, 0)]
images, titles = [], []
for name, robot in robots.items():
    with SimBackend(robot) as sim:
        for q in poses_deg:
            sim.set_joints_deg(q)
            images.append(sim.capture().rgb)
            titles.append(f"{name} {q}")
fig = plots.show_images(images, titles, ncols=len(poses_deg), size=2.2, suptitle="The arms as the camera sees them")

# %% [markdown]
# **Figure 1.1.** The three arms as the fixed camera renders them (100x100 RGB): one row per arm
# (Arm 1, Arm 2, Arm 3), one column per pose, each titled with its joint angles (A0, A1, A2, A3) in
# degrees. Look for Arm 1's sideways third joint, the blue end effector that only Arms 2 and 3
# carry, and Arm 3's bent forearm, which tilts it even at the zero pose; the grey base and turntable
# look the same in every frame.

# %% [markdown]
# ## The camera
#
# The camera is a pinhole model (`ffksm_lite.robot.camera.PinholeCamera`) whose intrinsics and pose are
# written into every dataset, so that the self-model can cast a ray through each pixel. The paper
# gives no formula for this step, only that the pixels are mapped "into a 3D space using a
# perspective transformation, which accounts for the camera's intrinsic parameters". The book's
# camera (`ffksm_lite.robot.camera.look_at`) stands at $C = J + (1, 0, 0)\,\mathrm{m}$, looks at J with
# the world's z axis up, and has square pixels. Its rotation $R$ has as columns the camera's x
# (right), y (down) and z (forward) axes in world coordinates, OpenCV's convention. For a vertical
# field of view $\phi = 42^\circ$ and $W \times H = 100 \times 100$ pixels its intrinsics are
#
# $$f_x = f_y = f = \frac{H/2}{\tan(\phi/2)}, \qquad c_x = \frac{W-1}{2} + \delta_u,
# \qquad c_y = \frac{H-1}{2} + \delta_v.$$
#
# Pixel coordinates are (u, v) = (column, row) with the centre of pixel (c, r) at (c, r), so a
# centred camera would have its principal point at $((W-1)/2, (H-1)/2)$. pybullet's headless
# renderer (TinyRenderer) samples each pixel half a pixel off its centre; the camera model carries
# that offset, $(\delta_u, \delta_v) = (0.5, -0.5)$ pixels, in its principal point (README, "Pixel
# convention"; tested by rendering; a real camera has no offset). A world point X projects
# (`PinholeCamera.project`) to
#
# $$u = f\,\frac{x_c}{z_c} + c_x, \qquad v = f\,\frac{y_c}{z_c} + c_y, \qquad (x_c, y_c, z_c)^\top = R^\top (X - C),$$
#
# with $z_c$ its depth in metres, and the ray through pixel (c, r) (`PinholeCamera.pixel_rays`,
# which chapter 3 samples) starts at $C$ and runs along the unit vector
#
# $$d_{rc} = \frac{R\,\tilde{d}_{rc}}{\lVert R\,\tilde{d}_{rc} \rVert},
# \qquad \tilde{d}_{rc} = \left(\frac{c - c_x}{f}, \frac{r - c_y}{f}, 1\right)^\top.$$
#
# J lies on the optical axis, so it lands on the principal point $(c_x, c_y)$ at depth 1 m: the
# cell checks that.

# %%
arm2 = robots["arm2"]
with SimBackend(arm2) as sim:
    cam = sim.camera
print("K =\n", np.round(cam.K, 2))
print("camera position (world, m):", cam.position_world, " looking at J =", arm2.J_world)
u, v, depth = cam.project(arm2.J_world[None])
print(f"J projects to (u, v) = ({u[0]:.2f}, {v[0]:.2f}) at depth {depth[0]:.3f} m")
claims = ClaimChecks("01_data_collection", profile)  # every figure this chapter claims, checked against the registry's bars
claims.check("camera_centre_error", max(abs(depth[0] - 1.0), abs(u[0] - cam.cx), abs(v[0] - cam.cy)))

# %% [markdown]
# ## The feedback rule
#
# The paper: "When a joint reaches within 0.5 degrees of its target position, the camera captures
# and saves the frame. If a joint fails to reach this threshold within one second, we interpret this
# as a collision, halting movement in that direction." `ffksm_lite.collection.babble.move_with_feedback` sends
# the command $A^{*}$ once, then reads the joints, $\hat{A}(t_n)$ at the time $t_n$ since the
# command on the backend's clock (the simulation's here, the wall clock on a rig), one reading per
# polling interval (1/240 s in this demonstration, 1/120 s in a collection). The first reading with
#
# $$\max_{k \in \{0,1,2,3\}} |\hat{A}_k(t_n) - A^{*}_k| \le 0.5^\circ$$
#
# ends the move as reached, and the frame is captured; a reading taken at $t_n \ge 1\,\mathrm{s}$
# that does not meet it ends the move as a collision. The book asks all four joints to be within the
# tolerance. In a collection (`ffksm_lite.collection.collect`) a collision's command is dropped and logged, and
# the arm goes back to the last command it reached (older ones, then home, if contact holds it), so
# motion "in that direction" stops. Here the forearm is driven into the floor. The shaded bands are
# the 0.5 degree capture windows.

# %%
traces, targets, reached = {}, {}, []
with SimBackend(arm2) as sim:
    for label, target in {"free move": (45, -30, 60, -45), "into the floor": (0, 90, 90, 0)}.items():
        sim.set_joints_deg((0, 0, 0, 0))
        trace = []
        res = move_with_feedback(sim, np.array(target, float), trace=trace)
        key = f"{label}: reached={res.reached} after {res.elapsed_s:.2f} s"
        traces[key], targets[key] = trace, target
        reached.append(res.reached)
fig = plots.plot_joint_traces(traces, targets, arm2.joint_names, tol_deg=0.5, timeout_s=1.0)
claims.check("feedback_rule_outcomes", reached == [True, False])

# %% [markdown]
# **Figure 1.2.** Arm 2's four joint angles (degrees) against the time since the command (seconds)
# for two commands from the zero pose: a free move (left) and one that drives the forearm into the
# floor (right); each title says whether the move was reached and when it ended. The shaded bands
# are each joint's 0.5 degree capture window around its target and the dashed line is the 1 s
# timeout: the free move ends as soon as all four curves are inside their bands, while on the right
# the pitch joint A1 stalls outside its band until the timeout.

# %% [markdown]
# ## The babbling schedule
#
# The paper "discretized the action space using a 9-degree interval". Each joint takes the values
# from its lower limit $\ell_k$ in steps of 9 degrees up to its upper limit $h_k$
# (`ffksm_lite.collection.babble.grid_values_deg`), which for limits of $\pm 90^\circ$ gives 21 values a joint:
#
# $$\mathcal{G} = \prod_{k=0}^{3} \{\ell_k + 9 i \mid i = 0, 1, \dots, \lfloor (h_k - \ell_k)/9 \rfloor\}
# = \{-90, -81, \dots, 90\}^4, \qquad |\mathcal{G}| = 21^4 = 194\,481.$$
#
# The commands are a seeded random order of the grid, cut into blocks of 100 and each block
# traversed in snake order (`ffksm_lite.collection.babble.BabbleSchedule.command`): with $\pi$ a seeded random
# permutation of the grid's points, command $k$ is the $(k \bmod 100)$-th of the block
# $\{\pi(100 b), \dots, \pi(100 b + 99)\}$, $b = \lfloor k / 100 \rfloor$, sorted by the reflected
# rank of each point's grid indices $(i_0, i_1, i_2, i_3)$,
#
# $$\rho = \sum_{j=0}^{3} \tilde{i}_j \, 21^{3-j}, \qquad \tilde{i}_0 = i_0,$$
#
# where $\tilde{i}_j = i_j$ if $\tilde{i}_{j-1}$ is even and $\tilde{i}_j = 20 - i_j$ if it is odd.
# The first joints change slowly and the last ones jump, so consecutive moves mix small and large
# perturbations, as the paper's traversal does, and every block (so every prefix of the schedule, up
# to its last block) covers the whole action space. (With an odd number of values per joint this
# rule is not a strict boustrophedon of the whole grid, which would reflect $i_j$ by the parity of
# the whole preceding rank: A2 restarts instead of turning back where $\tilde{i}_0$ is odd, and A3
# where $\tilde{i}_0 + \tilde{i}_1$ is odd. A block of 100 points is so sparse in the grid that this
# only changes which of its commands follow each other, not what the schedule covers.)

# %%
schedule = BabbleSchedule(arm2.limits_deg, step_deg=9.0, seed=0)
cmds = np.array([schedule.command(k) for k in range(2000)])
claims.check("schedule_prefix_covers_grid", all(len(np.unique(cmds[:400, j])) == 21 for j in range(4)))
moves = np.abs(np.diff(cmds, axis=0)).max(axis=1)
fig, ax = plt.subplots(1, 2, figsize=(11, 3))
for j, name in enumerate(arm2.joint_names):
    ax[0].plot(cmds[:60, j], ".-", label=name)
ax[0].set(xlabel="command", ylabel="angle (deg)", title="the first 60 commands")
ax[0].legend(fontsize=7)
ax[1].hist(moves, bins=np.arange(0, 190, 9))
ax[1].set(xlabel="largest joint move between consecutive commands (deg)", ylabel="count", title="small and large moves")
fig.tight_layout()

# %% [markdown]
# **Figure 1.3.** Left: the first 60 commands of Arm 2's babbling schedule, each joint's commanded
# angle (degrees) against the command's index; A0 climbs in slow steps within the block while A2 and
# A3 jump across their range. Right: a histogram (9 degree bins) of the largest joint move between
# consecutive commands (degrees) over the first 2,000 commands, which spreads from a single grid step
# to the full 180 degree range.

# %% [markdown]
# ## Collecting the dataset
#
# `simulated_dataset` runs the babbling loop on the simulated Arm 2 into the run folder. Every outcome is
# appended to a self-checking record log as it happens, so an interrupted collection resumes where
# it stopped; the finished dataset (manifest, URDF, arrays, segmentation) is written atomically.
# The same loop, unchanged, will later drive the real robot. The command line for researchers is
# `python -m ffksm_lite collect --robot arm2 --samples 12000 --out DIR`.

# %%
ds = simulated_dataset("arm2", P.data.samples, run / "datasets")
m = ds.manifest
print(f"{len(ds)} samples from {m['collection']['n_commands']} commands, {m['collection']['n_collisions']} collisions dropped")
print("splits:", m["splits"])
print("manifest keys:", sorted(m))

# %%
idx = np.random.default_rng(0).choice(len(ds), 12, replace=False)
fig = plots.show_images(
    ds.rgb[idx],
    [str(np.round(ds.angles_deg[i]).astype(int)) for i in idx],
    ncols=6,
    suptitle="Frames and the joint angles read when they were captured",
)

# %% [markdown]
# **Figure 1.4.** Twelve frames drawn at random from the collected Arm 2 dataset (100x100 RGB, as
# the self-model will see them), each titled with the joint angles (A0, A1, A2, A3) in degrees, read
# from the joints when the frame was captured and rounded for display. The readings, not the
# commands, are what the dataset stores; each lies within the 0.5 degree capture tolerance of its
# 9 degree grid command.

# %% [markdown]
# ## Checks: the dataset's angles and images agree
#
# * every captured reading is within 0.5 degree of its command;
# * re-posing the simulated arm at a sample's recorded angles renders (almost) the same image;
# * the end-effector position from forward kinematics projects onto the end effector's exact mask
#   (within a pixel or two: the cube's centre can be hidden behind another link);
# * no dropped (colliding) command appears among the samples, and the splits are 8:2 plus a held-out test set.
#
# Each check is a claim of the book's registry (`ffksm_lite.book.claims`): the chapter asserts its
# *floor* and reports whether its *target* is met (here the two are the same bar).

# %%
err = np.abs(ds.angles_deg - ds.angles_cmd_deg).max()
print(f"largest |reading - command|: {err:.3f} deg")
claims.check("capture_error_deg", err)

check = idx[:8]
with SimBackend(arm2) as sim:
    agree = []
    for i in check:
        sim.set_joints_deg(np.clip(ds.angles_deg[i], -90, 90))
        agree.append(mask_iou(sim.capture().ground_truth.body_mask, ds.gt_body[i]))
print("silhouette IoU of re-rendered samples:", np.round(agree, 3))
claims.check("rerender_iou_min", min(agree))

gap_px = ds.ee_projection_gap_px()  # projected FK end effector to the nearest pixel of its exact mask
print(f"FK end effector to its mask: median {np.median(gap_px):.2f} px, max {np.max(gap_px):.2f} px over {len(gap_px)} frames")
claims.check("ee_projection_gap_px", np.median(gap_px))
claims.check("ee_projection_gap_max_px", np.max(gap_px))

sample_set = {tuple(c) for c in ds.angles_cmd_deg}
claims.check("dropped_in_samples", sum(tuple(c) in sample_set for c in ds.collisions_cmd_deg))
n_test, n_val, n_train = m["splits"]["test"], m["splits"]["val"], m["splits"]["train"]
claims.check("splits_as_paper", abs(n_test - len(ds) / 6) <= 1 and abs(n_val / (n_val + n_train) - 0.2) < 0.01)
claims.check("collision_share", m["collection"]["n_collisions"] / m["collection"]["n_commands"])
save_metrics(
    run,
    "01_data_collection",
    {
        "profile": profile,
        "robot": "arm2",
        "samples": len(ds),
        "commands": m["collection"]["n_commands"],
        "collisions": m["collection"]["n_collisions"],
        "splits": m["splits"],
        "max_reading_error_deg": float(err),
        "ee_gap_px_median": float(np.median(gap_px)),
        "ee_gap_px_max": float(np.max(gap_px)),
    },
    claims,
)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** The capture rule waits until every joint is within
#    0.5 degree of its command. Before running the cell below, predict how much longer the free move
#    of Figure 1.2 takes to be captured with a tolerance ten times tighter (0.05 degree), and
#    whether any move that was reached now times out. *Hint:* the servo approaches its target
#    exponentially at the end of a move; count how many time constants a tenfold tighter band costs.
# 2. **Predict, then count.** The babbling grid has 21 values per joint at 9 degrees over
#    -90..+90. How many commands does a 4.5 degree grid hold, and how long would babbling all of
#    them take at this chapter's collection speed? `len(BabbleSchedule(arm2.limits_deg, step_deg=4.5))`
#    checks the first half. *Hint:* $41^4$.
# 3. **Explain a failure.** A collision's command is dropped, not recorded with the frame the camera
#    saw when the arm stopped. What would a self-model learn from such frames if they were kept,
#    given that their joint angles are read, not commanded? *Hint:* think about which joint angles
#    the frame would be paired with, and whether that pairing is wrong.

# %%
with SimBackend(arm2) as sim:
    for tol_deg in (0.5, 0.05):
        sim.set_joints_deg((0, 0, 0, 0))
        res = move_with_feedback(sim, np.array((45, -30, 60, -45), float), tol_deg=tol_deg)
        print(f"tolerance {tol_deg:4.2f} deg: reached={res.reached} after {res.elapsed_s:.3f} s (simulated)")
print(f"commands of the 9 deg grid: {len(schedule)}; of a 4.5 deg grid: {len(BabbleSchedule(arm2.limits_deg, step_deg=4.5))}")
