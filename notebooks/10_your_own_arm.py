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
# # 10. Your own arm: from a published robot description to a self-model
#
# *Paper: Methods "Robot Arm Design" (a 4-DOF arm, yaw and pitch at the base); the authors
# released their arm as a ROS description package.*
#
# Chapters 1 to 9 ran on the book's own arms, written by `ffksm_lite.robots`. A researcher who
# reproduces the paper will first try it on the arm on their desk, and will bring its description
# the way robot descriptions are published: a ROS description package with xacro sources,
# `package://` meshes in millimetres, a continuous base joint, a gripper. This chapter runs the
# book on such a package, `desk_arm_description` (written here by `ffksm_lite.desk_arm` with
# trimesh; nothing is copied from anywhere), with the same commands a researcher runs:
#
# ```
# python -m ffksm_lite collect --urdf desk_arm_description/urdf/desk_arm.urdf.xacro --out ds --distance-m 1.20
# python -m ffksm_lite train --dataset ds --out body
# python -m ffksm_lite train --dataset ds --out ee --target ee --init-from body
# python -m ffksm_lite ik --checkpoint ee --dataset ds
# ```
#
# Set `urdf` to your own description (and `package_paths`, `xacro_args`, `joints`, `hold` as
# your description needs) to run the same cells on your arm.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"
urdf = None  # your own description (.urdf or .xacro); None: the book's desk_arm package, written below
package_paths = []  # folders that are or hold the ROS packages its package:// and $(find) name
xacro_args = {}  # e.g. {"forearm_length": "0.13"}
joints = None  # the arm's four joints, yaw and pitch first; None: the first four movable ones from the root
hold = {}  # other movable joints held at a value (degrees, or metres if they slide); default zero

# %%
import dataclasses
import json
import logging
from pathlib import Path

import numpy as np

from ffksm_lite.claims import ClaimChecks
from ffksm_lite.collect import CollectConfig, collect_in_sim
from ffksm_lite.description import DescriptionOptions, load_description
from ffksm_lite.desk_arm import write_desk_arm_package
from ffksm_lite.evaluate import evaluate_model
from ffksm_lite.experiments import spiral_experiment_own
from ffksm_lite.framing import check_collection
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile
from ffksm_lite.sim import SceneConfig, SimBackend
from ffksm_lite.train import TrainConfig, train
from ffksm_lite.viz import show_images

logging.getLogger("ffksm_lite").setLevel(logging.WARNING)
P = get_profile(profile)
run = Path(run_dir)
work = run / "your_own_arm"
work.mkdir(parents=True, exist_ok=True)
source = Path(urdf) if urdf is not None else write_desk_arm_package(work / "src")
options = DescriptionOptions(
    joints=tuple(joints) if joints else None,
    hold=tuple((k, float(v)) for k, v in hold.items()),
    package_paths=tuple(map(str, package_paths)),
    xacro_args=tuple((k, str(v)) for k, v in xacro_args.items()),
)
claims = ClaimChecks("10_your_own_arm")  # every figure this chapter claims, checked against the registry's bars
metrics = {"source": str(source)}
if urdf is None:
    for f in sorted(p for p in (work / "src").rglob("*") if p.is_file()):
        print(f.relative_to(work / "src"), f"({f.stat().st_size} bytes)")

# %% [markdown]
# ## Reading the description
#
# `load_description` (what `collect --urdf` calls) takes five steps, each refusing what does not
# fit with one message naming the file: it expands the xacro source without ROS; finds every
# `package://desk_arm_description/...` as ROS does (the nearest enclosing folder that is the
# package, then `--package-path`, then `ROS_PACKAGE_PATH`); takes the first four movable joints
# from the root as the arm (a continuous yaw, three pitches) and **holds** every other one (the
# two fingers, at zero); intersects the arm's limits with the paper's -90..+90 degrees (a
# continuous joint takes that range); and paints the robot as the paper paints its arm. What it
# chose is recorded with the robot, and so in every dataset collected from it:

# %%
robot = load_description(source, options)
print(json.dumps({k: v for k, v in robot.description.items() if k != "source_sha256"}, indent=1))
print("arm joints:", robot.joint_names, "| end effector:", robot.ee_link, "| J =", robot.J_world.round(4).tolist())
metrics["description"] = robot.description

# %% [markdown]
# The held joints become fixed joints of the URDF the simulator loads, their held motion folded
# into the joint's origin; the book's forward kinematics of that URDF must agree with pybullet's
# own, link by link, fingers included, at random poses:

# %%
rng = np.random.default_rng(0)
fk_error_m = 0.0
with SimBackend(robot) as sim:
    for q_deg in rng.uniform(*robot.limits_deg.T, (6, 4)):
        sim.set_joints_deg(q_deg)
        poses = robot.link_poses(np.radians(q_deg))
        fk_error_m = max(fk_error_m, max(np.abs(sim.link_world_pose(n) - T).max() for n, T in poses.items()))
print(f"forward kinematics vs pybullet: largest difference {fk_error_m:.1e}")
claims.check("byo_fk_error", fk_error_m)
if urdf is None:  # what the desk arm's package describes, read without an edit by hand
    d = robot.description
    types = {"shoulder_pan": "continuous", "shoulder_lift": "revolute", "elbow": "revolute", "wrist_pitch": "revolute"}
    read = (
        d["arm_joint_types"] == types
        and sorted(d["held"]) == ["finger_left_joint", "finger_right_joint"]
        and robot.ee_link == "palm"
        and np.allclose(robot.limits_deg, [[-90.0, 90.0]] * 4)
    )
    claims.check("byo_description_read", read)

# %% [markdown]
# ## Painted as the paper paints its arm
#
# The paper's segmentation is a colour rule: the body is what differs from the median background,
# the end effector what is close to pure blue. A description's own colours (a CAD export's grey,
# translucent orange links, a silver gripper) defeat it; so by default the robot is recoloured like
# the book's arms (static parts grey, everything the pitch joint carries black, the end-effector
# link blue, textures off; `--paint keep` keeps its own). Every collection ends by scoring its
# segmentation against the simulator's exact masks and warns below 0.9. A small collection with
# each:

# %%
kept = load_description(source, dataclasses.replace(options, paint="keep"))
small = CollectConfig(n_samples=max(30, P.fresh_poses // 4), seed=5, workers=2, schedule="offgrid")
kept_ds = collect_in_sim(kept, work / f"{robot.name}_kept_colours", small, progress=False)
painted_ds = collect_in_sim(robot, work / f"{robot.name}_painted", small, progress=False)
kept_checks, painted_checks = check_collection(kept_ds, quiet=True), check_collection(painted_ds, quiet=True)
for name, c in (("own colours", kept_checks), ("painted", painted_checks)):
    print(f"{name:12s} body IoU {c.body_iou:.3f}, end-effector IoU {c.ee_iou if c.ee_iou is None else round(c.ee_iou, 3)}")
show_images(
    [kept_ds.rgb[0], kept_ds.body_mask[0], painted_ds.rgb[0], painted_ds.body_mask[0]],
    titles=["own colours", "segmented", "painted", "segmented"],
    ncols=4,
    suptitle="the same pose with the description's colours and painted as the paper paints its arm",
)
metrics["segmentation"] = {"kept": kept_checks.to_dict(), "painted": painted_checks.to_dict()}
claims.check("byo_seg_body_iou", painted_checks.body_iou, scale=f"{profile}, {len(painted_ds)} frames")
claims.check("byo_seg_ee_iou", painted_checks.ee_iou, scale=f"{profile}, {len(painted_ds)} frames")
if urdf is None:  # what the desk arm's own colours do; your description's may segment well as they are
    kept_ee_iou = 1.0 if kept_checks.ee_iou is None else kept_checks.ee_iou  # no end effector in view: no finding
    claims.check("byo_kept_colours_ee_iou", kept_ee_iou, scale=f"{profile}, {len(kept_ds)} frames")

# %% [markdown]
# ## Reach and framing, from the robot
#
# The self-model covers a ball around J (its coordinates are scaled by the ball's radius). The
# book's arms need 0.36 m; this one reaches farther, so the radius is computed from the
# description: the farthest point of the moving geometry from J over the joint limits (a point
# the pitch joint carries keeps its distance from J whatever A0 and A1 do, so a grid over A2 and
# A3 finds it) plus 5%, to the centimetre. It is stored with every model trained on the robot.
#
# The camera sits 1 m from J with a 42 degree view, which frames the book's arms; the collection
# above reports how often this arm touches the image border, and the camera distance that keeps
# the whole reach ball in view.

# %%
print(
    f"farthest moving geometry from J: {robot.farthest_from_J_m():.3f} m; reach {robot.reach_ball_m():.2f} m (book's arms 0.36 m)"
)
for w in painted_checks.warnings():
    print("warning:", w)
distance_m = float(np.ceil(painted_checks.distance_to_frame_m * 100) / 100)
metrics["reach_m"], metrics["camera_distance_m"] = robot.reach_ball_m(), distance_m
claims.check("byo_reach_m", robot.reach_ball_m())
if urdf is None:  # the desk arm is longer than the book's arms; yours may fit the view as it is
    claims.check("byo_border_share_at_1m", painted_checks.border_share, scale=f"{profile}, {len(painted_ds)} frames")

# %% [markdown]
# ## Collecting at the advised distance, training, scoring on fresh poses
#
# Chapter 1's babbling, chapter 3's recipe (clipped OM, edge rays) and chapter 5's protocol,
# unchanged: the dataset babbles the grid with the camera at the advised distance, a fresh test set
# is collected off the grid, and the model is scored against the exact masks beside the nearest
# neighbour baseline.

# %%
scene = SceneConfig(camera_distance_m=distance_m)
ds = collect_in_sim(
    robot, work / f"{robot.name}_n{P.byo_samples}", CollectConfig(n_samples=P.byo_samples, workers=2), scene, progress=False
)
test_ds = collect_in_sim(
    robot,
    work / f"{robot.name}_fresh_n{P.fresh_poses}",
    CollectConfig(n_samples=P.fresh_poses, seed=13, workers=2, schedule="offgrid"),
    scene,
    progress=False,
)
ds_checks = check_collection(ds, quiet=True)
print(f"{len(ds)} samples, border share {ds_checks.border_share:.3f}, body IoU {ds_checks.body_iou:.3f}")
claims.check("byo_border_share_advised", ds_checks.border_share, scale=f"{profile}, {len(ds)} frames at {distance_m} m")
body_cfg = TrainConfig(steps=P.byo_train_steps, eval_every=max(P.byo_train_steps // 4, 1))
body_dir = work / f"{robot.name}_body_{P.byo_train_steps}"
body = train(ds, body_dir, body_cfg, progress=False)
ev = evaluate_model(body, ds, test_ds, split=None)
s = ev.summary()
exact = s["exact"]
scale = f"{profile}, {P.byo_train_steps} steps on {len(ds.indices('train'))} images, {len(test_ds)} off-grid poses"
print(
    f"exact-mask MSE: self-model {exact['OM']['mean']:.5f}, NN {exact['NN']['mean']:.5f}, all black {exact['black']['mean']:.5f}"
)
print(f"model reach {body.model.config.reach_m} m")
metrics["body"] = s
claims.check("test_overlap", s["overlap"]["within_tol"], "desk_arm", scale)
claims.check("byo_om_over_nn", exact["OM_over_NN"], scale=scale)
claims.check("byo_om_over_black", exact["OM"]["mean"] / exact["black"]["mean"], scale=scale)

# %%
k = np.arange(6)
show_images(
    list(test_ds.gt_body[k]) + list(ev.predictions[k]),
    ncols=6,
    suptitle="fresh poses of the desk arm: exact silhouette (top), its self-model's rendering (bottom)",
)

# %% [markdown]
# ## The end effector, and the spiral
#
# As chapter 6 does for arm2: the end-effector model is fine-tuned from the whole-body one on the
# blue masks, its occupancy threshold chosen on validation poses, and the first points of the
# paper's spiral are followed by gradient IK through it and executed on the simulated arm.

# %%
ee_cfg = TrainConfig(steps=P.byo_ee_steps, target="ee", eval_every=max(P.byo_ee_steps // 2, 1))
ee_dir = work / f"{robot.name}_ee_{P.byo_train_steps}_{P.byo_ee_steps}"
train(ds, ee_dir, ee_cfg, init_from=body_dir, progress=False)
spiral = spiral_experiment_own(ee_dir, ds, P.byo_spiral_points, val_poses=max(2, P.poses_3d // 5), progress=False)
sp = spiral.to_dict()
print(json.dumps({k: sp[k] for k in ("points", "converged_fraction", "true_error_mm")}, indent=1))
metrics["spiral"] = {k: sp[k] for k in ("points", "converged_fraction", "true_error_mm", "solve_seconds")}
claims.check("byo_spiral_median_mm", sp["true_error_mm"]["median"], scale=f"{profile}, {sp['points']} spiral points")

# %% [markdown]
# ## The claims
#
# A published description, read as ROS reads it, became the book's four-joint arm without an edit
# by hand; painted as the paper paints its arm it segments as well as the book's arms, while its
# own colours lose the end effector; its reach and the camera distance that frames it came from
# the description; and the book's recipe, unchanged, learned its body better than the nearest
# neighbour on poses it never saw.

# %%
save_metrics(run, "10_your_own_arm", metrics, claims)
print(claims.summary())
claims.assert_floors()
