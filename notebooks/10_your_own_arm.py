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
# Chapters 1 to 9 ran on the book's own arms, written by `ffksm_lite.robot.arms`. A researcher who
# reproduces the paper will first try it on the arm on their desk, and will bring its description
# the way robot descriptions are published: a ROS description package with xacro sources,
# `package://` meshes in millimetres, a continuous base joint, a gripper. This chapter runs the
# book on such a package, `desk_arm_description` (written here by `ffksm_lite.robot.desk_arm` with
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

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.collection.checks import check_collection
from ffksm_lite.collection.collect import collect_in_sim
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.robot.description import DescriptionOptions, load_description
from ffksm_lite.robot.desk_arm import write_desk_arm_package
from ffksm_lite.robot.sim import SceneConfig, SimBackend
from ffksm_lite.selfmodel.evaluate import evaluate_model
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.tasks.spiral import spiral_experiment_own
from ffksm_lite.viz.plots import show_images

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
claims = ClaimChecks("10_your_own_arm", profile)  # every figure this chapter claims, checked against the registry's bars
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
# into the joint's origin (in the normalised URDF that `load_description` writes). A URDF joint
# places its child at
# $T_{\mathrm{parent}}\, T_{\mathrm{origin}}\, M(q)$, where $M(q)$ turns by $q$ about the joint's axis
# $u$ (revolute, continuous) or slides by $q\,u$ (prismatic); a joint held at $q_h$ becomes a fixed
# joint with the origin
#
# $$T'_{\mathrm{origin}} = T_{\mathrm{origin}}\, M(q_h), \qquad q_h = \operatorname{clip}(0, q_{\min}, q_{\max}) \ \text{by default},$$
#
# or $q_h = h$ for a value $h$ given in `hold` (refused outside the joint's limits), and a mimic
# joint not named in `hold` follows its leader, $q_h = \operatorname{clip}(m\, q_h^{\mathrm{leader}} + c, q_{\min}, q_{\max})$
# with the `<mimic>` multiplier $m$ and offset $c$. The book's forward kinematics of that URDF
# (`RobotModel.link_poses`) must agree with pybullet's own, link by link, fingers included, at six
# random poses within the limits; the figure printed is the largest entry of the difference of the
# 4 x 4 link poses (rotation entries and metres alike),
#
# $$\varepsilon = \max_{q} \max_{\mathrm{link}} \max_{a, b} \left\lvert T^{\mathrm{book}}_{ab}(q) - T^{\mathrm{pybullet}}_{ab}(q) \right\rvert :$$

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
# The paper's segmentation is a colour rule (chapter 2): the body is what differs from the median
# background $B$, $\max_c \lvert I_c - B_c \rvert > 0.15$ over the RGB channels $c$, the end effector
# what is close to pure blue, $\lVert I - (0, 0, 1) \rVert < 0.4$. A description's own
# colours (a CAD export's grey, translucent orange links, a silver gripper) defeat it; so by
# default the robot is recoloured like the book's arms (static parts grey, everything the pitch
# joint carries black, the end-effector link blue, textures off; `--paint keep` keeps its own).
# Every collection ends by scoring its segmentation against the simulator's exact masks
# (`ffksm_lite.collection.checks.check_collection`, with `ffksm_lite.collection.segment.mask_iou`): per frame, with
# $S$ the segmented mask and $G$ the exact one,
#
# $$\mathrm{IoU}(S, G) = \frac{\lvert S \cap G \rvert}{\lvert S \cup G \rvert},$$
#
# counted as 1 where both are empty, averaged over all frames for the body and over the frames
# whose exact end-effector mask is not empty for the end effector; either mean below 0.9 is warned
# about. It also warns when the end-effector link is not coloured for the blue rule (every visual
# of that link within 0.4 of pure blue). A small collection with each:

# %%
kept = load_description(source, dataclasses.replace(options, paint="keep"))
small = CollectConfig(n_samples=P.own_arm.framing_samples, seed=5, workers=2, schedule="offgrid")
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
# **Figure 10.1.** One pose of the arm (by default the book's desk arm) in four panels: the camera
# image with the description's own colours and the body mask the paper's colour rule segments from
# it, then the same pose painted as the paper paints its arm (grey static parts, black body, blue
# end effector) and its body mask (robot in yellow). Look for how closely each mask follows the
# moving arm; the end-effector masks, which the own colours lose, are not drawn but scored in the
# printed IoUs.

# %% [markdown]
# ## Reach and framing, from the robot
#
# The self-model covers a ball of radius $r$ around J: its coordinate encoder reads $X'/r$, and
# rays are sampled only along their chord through the ball. The book's arms need $r = 0.36$ m;
# this one reaches farther, so the radius is computed from the description
# (`RobotModel.farthest_from_J_m`, `RobotModel.reach_ball_m`). Both first axes pass through J, so a
# point the pitch joint carries keeps its distance from J whatever A0 and A1 do, and a grid over A2
# and A3 finds the farthest one: with $V$ the vertices of the moving links' visual meshes, $T_v$ the
# pose of the link carrying vertex $v$, and $G$ a 19 x 19 grid of $(A_2, A_3)$ over their limits,
#
# $$r = \frac{1}{100} \left\lceil 100 \cdot 1.05 \max_{(A_2, A_3) \in G} \max_{v \in V} \lVert T_v(0, 0, A_2, A_3)\, v - J \rVert \right\rceil \ \mathrm{m},$$
#
# the farthest point plus 5%, rounded up to the centimetre (the 5% also absorbs what the grid may
# step over). It is stored with every model trained on the robot.
#
# The camera sits 1 m from J, aimed at J, with the paper's 42 degree vertical view, which frames the
# book's arms; the collection above reports the share of frames whose silhouette touches the image
# border (has a pixel in its first or last row or column), and the camera distance that keeps the
# whole reach ball in view (`ffksm_lite.collection.checks.distance_to_frame_m`). A ball of radius $r$ whose
# centre lies $d$ away on the optical axis fills a cone of half-angle $\arcsin(r/d)$, so with
# $\varphi$ the narrower half-angle of the view (an image of $W \times H$ pixels, focal lengths
# $f_x, f_y$ in pixels)
#
# $$d = \frac{r}{\sin\varphi}, \qquad \varphi = \min\left(\arctan\frac{W}{2 f_x}, \arctan\frac{H}{2 f_y}\right),$$
#
# which the cell below rounds up to the centimetre. For the book's square image $\varphi$ is 21
# degrees and $d \approx 2.79\, r$: the book's 0.36 m ball asks for about 1 m, the paper's distance.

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
ds = simulated_dataset(robot, P.own_arm.samples, work, scene=scene, progress=False)
test_ds = simulated_dataset(robot, P.own_arm.test_poses, work, seed=13, schedule="offgrid", scene=scene, progress=False)
ds_checks = check_collection(ds, quiet=True)
print(f"{len(ds)} samples, border share {ds_checks.border_share:.3f}, body IoU {ds_checks.body_iou:.3f}")
claims.check("byo_border_share_advised", ds_checks.border_share, scale=f"{profile}, {len(ds)} frames at {distance_m} m")
body_cfg = TrainConfig(
    steps=P.own_arm.train_steps, eval_every=max(P.own_arm.train_steps // 4, 1), eval_images=P.training.val_images
)
body_dir = work / f"{robot.name}_body_{P.own_arm.train_steps}"
body = train(ds, body_dir, body_cfg, progress=False)
ev = evaluate_model(body, ds, test_ds, split=None)
s = ev.summary()
exact = s["exact"]
scale = f"{profile}, {P.own_arm.train_steps} steps on {len(ds.indices('train'))} images, {len(test_ds)} off-grid poses"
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
# **Figure 10.2.** Six fresh off-grid poses of the arm, none of them in its training data: the
# exact silhouette from the simulator (top row) and the whole-body self-model's rendering for the
# same joint angles (bottom row, in the same colour map, robot bright). Look for whether each
# rendering reproduces its pose's outline, gripper included, and where its edges blur.

# %% [markdown]
# ## The end effector, and the spiral
#
# As chapter 6 does for arm2: the end-effector model is fine-tuned from the whole-body one on the
# blue masks (`train` with `target="ee"` and `init_from`), and its end-effector threshold $\tau$ is
# the candidate whose estimate lies nearest forward kinematics (least median error) on validation
# poses (`ffksm_lite.selfmodel.ee_read.choose_ee_threshold`, called by
# `ffksm_lite.tasks.spiral.spiral_experiment_own`), as the shipped model's is (chapter 5). The paper's end effector is the mean of the
# query points the model fills, for joint angles $\theta$:
#
# $$Q_{\mathrm{occupied}} = \{q \in Q \mid \sigma(q) > 0\}, \qquad
# p_{\mathrm{ee}}(\theta) = \frac{1}{\lvert Q_{\mathrm{occupied}} \rvert} \sum_{q \in Q_{\mathrm{occupied}}} q .$$
#
# The book's (`ffksm_lite.selfmodel.query.EndEffectorModel`; the decisions page, "The end effector") weighs each point
# by its occupancy $o$ (visibility times density, not density alone) above the threshold, so that
# the estimate and its gradient move continuously, and computes it in $X'$, on grid points whose
# coordinate features are cached, before turning it into the world:
#
# $$\hat{p}_{\mathrm{ee}}(A) = J + R_{\mathrm{yaw}}(A_0)\, R_{\mathrm{pitch}}(A_1) \frac{\sum_{q} w_q\, q}{\sum_{q} w_q},
# \qquad w_q = \max\left(0,\ o(q; A_2, A_3) - \tau\right),$$
#
# with $q$ on a 4 mm grid filling a 72 mm cube around a first estimate from a 15 mm grid over the
# reach ball (the cube is rebuilt when the estimate moves 8 mm from its centre). Gradient IK
# (`ffksm_lite.tasks.ik.solve_trajectory`, chapter 6) lowers $L(A) = \lVert \hat{p}_{\mathrm{ee}}(A) - p^{*} \rVert^2$
# with Adam (learning rate 0.04, the angles clipped to the limits after every step) until
# $L < 2.5 \times 10^{-7}\ \mathrm{m}^2$, 1000 iterations pass or the loss stalls, each target
# starting from the previous solution. The targets are chapter 6's spiral, $x = 0.01\,t + 0.02$,
# $y = 0.008\,t \sin t$, $z = 0.008\,t \cos t + 0.08$ (metres), moved by (0.08, 0, 0.14) m as for
# Arm 2 (not re-placed for this arm), with $t$ spread evenly over $[0, 4\pi]$ at
# `P.own_arm.spiral.points` points: the whole spiral, sampled more coarsely than in chapter 6. The
# solved angles are executed on the simulated arm, and the error is the distance from
# each target to the true end effector (the centre of the end-effector link's geometry, by forward
# kinematics of the angles the motors reached).

# %%
ee_cfg = TrainConfig(
    steps=P.own_arm.ee_steps, target="ee", eval_every=max(P.own_arm.ee_steps // 2, 1), eval_images=P.training.val_images
)
ee_dir = work / f"{robot.name}_ee_{P.own_arm.train_steps}_{P.own_arm.ee_steps}"
train(ds, ee_dir, ee_cfg, init_from=body_dir, progress=False)
spiral = spiral_experiment_own(ee_dir, ds, P.own_arm.spiral, progress=False)
sp = spiral.to_dict()
print(json.dumps({k: sp[k] for k in ("points", "converged_fraction", "true_error_mm")}, indent=1))
metrics["spiral"] = {k: sp[k] for k in ("points", "converged_fraction", "true_error_mm", "solve_seconds")}
claims.check("byo_spiral_median_mm", sp["true_error_mm"]["median"], scale=f"{profile}, {sp['points']} spiral points")

# %% [markdown]
# ## Damaged: naming the broken link of this arm
#
# Chapter 8's damage family, generated from this arm's own description
# (`ffksm_lite.robot.damage_family.damage_family`: every painted link that carries a joint, bent at
# its far end in and out of the plane its joint turns in, and an undamaged control), diagnosed with
# the whole-body model trained above (`ffksm_lite.tasks.diagnosis.diagnose_family`): each damaged
# arm babbles off the grid in front of the same camera, the localiser names the link or says none
# or undecided, and the correction fitted at the named link estimates the bend. The family is
# small here (`P.own_arm.diagnosis`, the same at every profile); chapter 8 gives the book-scale figures for Arm 2.

# %%
from ffksm_lite.tasks.diagnosis import confusion, diagnose_family

diag = diagnose_family(body, robot, work / "family", P.own_arm.diagnosis, scene=scene, progress=False)
rows, cols, counts = confusion(diag.cases, diag.links)
print(f"damageable links: {diag.links}; {len(diag.cases)} cases, {diag.accuracy:.0%} localised correctly")
for c in diag.cases:
    bend = c.estimate and c.estimate.get(f"{c.damage['kind']}_deg")
    print(
        f"  {c.damage['name']:40s} -> {c.answer:12s} ({c.confidence:.2f}, {c.frames_needed} frames)"
        + (f", estimated {bend:+.1f} deg" if bend is not None else "")
    )
metrics["diagnosis"] = diag.to_dict()
claims.check("byo_localised_share", diag.accuracy, "", f"{profile}, {len(diag.cases)} cases, {P.own_arm.diagnosis.frames} frames")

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

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** The gripper's fingers are held at zero, wide open. Predict
#    how the arm's reach (its farthest moving geometry from J) changes with the left finger held
#    1 cm closed (its joint slides it toward the palm's centre; the right one mimics it), and
#    whether the camera distance that frames the arm must change, before running the cell below.
#    *Hint:* the fingers slide sideways, across the arm, not along it.
# 2. **Explain a failure.** With the book's camera at 1 m, some of this arm's frames touch the
#    image border. Why does a self-model trained on such frames learn a body with parts cut off,
#    and why would no score against those frames show it? *Hint:* what the loss sees of a link
#    outside the image.
# 3. **Implement a variant.** Read the arm with its gripper's own joints as two of the four arm
#    joints (`DescriptionOptions(joints=...)`) and see what the book refuses, and why.
#    *Hint:* a prismatic joint cannot be one of the arm's.

# %%
closed = load_description(source, dataclasses.replace(options, hold=(("finger_left_joint", 0.01),)))
print(
    f"farthest moving geometry from J, fingers open: {robot.farthest_from_J_m():.4f} m; 1 cm closed: {closed.farthest_from_J_m():.4f} m"
)
