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
# *Paper: Results, first paragraphs and Fig. 2A; Methods, "Robot Arm Design" and "Data Collection".*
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

from ffksm_lite import viz
from ffksm_lite.babble import BabbleSchedule, move_with_feedback
from ffksm_lite.claims import ClaimChecks
from ffksm_lite.collect import book_dataset
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile
from ffksm_lite.robots import ARM_NAMES, ArmDimensions, load_robot
from ffksm_lite.segment import mask_iou
from ffksm_lite.sim import SimBackend

P = get_profile(profile)
run = Path(run_dir)
print(P)

# %% [markdown]
# ## The three arms
#
# Each arm is generated as a URDF from a handful of parameters (`ffksm_lite.robots`). All share a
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
fig = viz.show_images(images, titles, ncols=len(poses_deg), size=2.2, suptitle="The arms as the camera sees them")

# %% [markdown]
# ## The camera
#
# The camera is a pinhole model whose intrinsics and pose are written into every dataset, so that
# the self-model can cast a ray through each pixel. pybullet's headless renderer (TinyRenderer)
# samples each pixel half a pixel off its centre; the camera model carries that offset in its
# principal point (`ffksm_lite.pinhole`, tested by rendering). A point at J lands at the image centre.

# %%
arm2 = robots["arm2"]
with SimBackend(arm2) as sim:
    cam = sim.camera
print("K =\n", np.round(cam.K, 2))
print("camera position (world, m):", cam.position_world, " looking at J =", arm2.J_world)
u, v, depth = cam.project(arm2.J_world[None])
print(f"J projects to (u, v) = ({u[0]:.2f}, {v[0]:.2f}) at depth {depth[0]:.3f} m")
claims = ClaimChecks("01_data_collection")  # every figure this chapter claims, checked against the registry's bars
claims.check("camera_centre_error", max(abs(depth[0] - 1.0), abs(u[0] - cam.cx), abs(v[0] - cam.cy)))

# %% [markdown]
# ## The feedback rule
#
# After each command the joints are read until every one is within 0.5 degree of its target, and
# only then is a frame captured. A command the arm cannot reach within 1 s is a collision: here
# the forearm is driven into the floor. The shaded bands are the 0.5 degree capture windows.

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
fig = viz.plot_joint_traces(traces, targets, arm2.joint_names, tol_deg=0.5, timeout_s=1.0)
claims.check("feedback_rule_outcomes", reached == [True, False])

# %% [markdown]
# ## The babbling schedule
#
# The action space is discretised at 9 degrees (21 values per joint, 194,481 grid points). The
# commands are a seeded random order of the grid, cut into blocks of 100 and each block
# traversed in snake order: the first joints change slowly and the last ones jump, so consecutive
# moves mix small and large perturbations, as the paper's traversal does, and every block (so
# every prefix of the schedule, up to its last block) covers the whole action space.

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
# ## Collecting the dataset
#
# `book_dataset` runs the babbling loop on the simulated Arm 2 into the run folder. Every outcome is
# appended to a self-checking record log as it happens, so an interrupted collection resumes where
# it stopped; the finished dataset (manifest, URDF, arrays, segmentation) is written atomically.
# The same loop, unchanged, will later drive the real robot. The command line for researchers is
# `python -m ffksm_lite collect --robot arm2 --samples 12000 --out DIR`.

# %%
ds = book_dataset("arm2", P.collect_samples, run / "datasets")
m = ds.manifest
print(f"{len(ds)} samples from {m['collection']['n_commands']} commands, {m['collection']['n_collisions']} collisions dropped")
print("splits:", m["splits"])
print("manifest keys:", sorted(m))

# %%
idx = np.random.default_rng(0).choice(len(ds), 12, replace=False)
fig = viz.show_images(
    ds.rgb[idx],
    [str(np.round(ds.angles_deg[i]).astype(int)) for i in idx],
    ncols=6,
    suptitle="Frames and the joint angles read when they were captured",
)

# %% [markdown]
# ## Checks: the dataset's angles and images agree
#
# * every captured reading is within 0.5 degree of its command;
# * re-posing the simulated arm at a sample's recorded angles renders (almost) the same image;
# * the end-effector position from forward kinematics projects onto the end effector's exact mask
#   (within a pixel or two: the cube's centre can be hidden behind another link);
# * no dropped (colliding) command appears among the samples, and the splits are 8:2 plus a held-out test set.
#
# Each check is a claim of the book's registry (`ffksm_lite.claims`): the chapter asserts its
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
