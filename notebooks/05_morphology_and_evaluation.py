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
# # 5. What the robot knows about its body: morphology, test error, end effector
#
# *Paper: Results "Morphology Prediction", Fig. 2B, Fig. 5; Methods "Evaluation".*
#
# This chapter opens the self-models shipped with the book (`data/checkpoints/`, each made by
# `python -m ffksm_lite ship NAME` at the paper's protocol: 8,000 training images of 100x100,
# scored on a fresh set of test poses) and asks three things:
#
# 1. **2D**, the paper's measure: per-pixel MSE of predicted silhouettes on unseen poses, against
#    Random Selection and Nearest Neighbour (Fig. 5);
# 2. **3D**, what the paper could not measure on a real robot: the predicted occupied points
#    against the simulator's true body (voxel IoU, Chamfer distance), and the figures of Fig. 2B;
# 3. **the end effector**: a model fine-tuned on the blue end-effector pixels only, whose occupied
#    points' mean is where the robot believes its end effector is, against forward kinematics.
#
# The recorded figures come from the checkpoints' `metrics.json`; every figure here is also
# re-measured on poses collected afresh at this notebook's profile.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"

# %%
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.paths import repository_root
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.body import RobotBody
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.evaluate import (
    end_effector_errors_mm,
    evaluate_3d,
    nearest_neighbour_rendered,
    offset_body_iou,
    training_overlap,
)
from ffksm_lite.selfmodel.query import RayRead, VolumeConfig, true_occupancy, volume_query
from ffksm_lite.selfmodel.shipped import load_shipped, load_train_poses
from ffksm_lite.viz import plots

P = get_profile(profile)
run = Path(run_dir)
models = {name: load_shipped(name) for name in ("arm1_body", "arm2_body", "arm2_ee")}
for name, (_, m) in models.items():
    r = m["recipe"]
    print(
        f"{name}: {r['robot']} {r['target']}, {r['steps']} steps in {m['train_minutes']:.1f} min "
        f"on {m['trained']['machine'].get('cpu', '?')}, {m['n_parameters']} parameters ({m['size_bytes'] / 1000:.0f} KB)"
    )

# %% [markdown]
# ## Fig. 5: test error against the baselines (as recorded when the models were scored)
#
# Each shipped model was scored on its own fresh test set, collected **off the babbling grid**:
# joint angles drawn uniformly at random, commanded with the same feedback rule, colliding
# commands dropped. A second grid permutation would share about 7% of its commands with the
# training run; an off-grid set shares none (the recorded distance from each test pose to the
# nearest training pose is printed). Scores against the segmented masks, as in the paper.
#
# The score (`ffksm_lite.selfmodel.evaluate.evaluate_model`) is the paper's training loss used as a metric:
# the per-pixel MSE of one test image of $W \times H = 100 \times 100$ pixels, pixel values in
# $[0, 1]$,
#
# $$\mathrm{MSE} = \frac{1}{W \times H} \sum_{i=1}^{W} \sum_{j=1}^{H} (\mathrm{Pred}_{ij} - \mathrm{GT}_{ij})^2 ;$$
#
# a bar is its mean over the test images, its error bar the standard deviation over them, as in
# the paper's Fig. 5. OM's pixel (`ffksm_lite.selfmodel.view.SelfModel.render_images`, with the book's
# `ffksm_lite.selfmodel.render.render_om_clip`) sums occupancy, density $\sigma$ times visibility $\alpha$,
# over 64 samples at the midpoints of equal steps along the ray's chord through the ball of radius
# $r = 0.36$ m around J:
#
# $$\mathrm{Pred}_{ij} = \min\left(1, \frac{\delta_{ij}}{\delta_{\mathrm{ref}}} \sum_{k=1}^{64} \sigma_{ijk}\, \alpha_{ijk}\right),
# \qquad \delta_{ij} = \frac{t^{\mathrm{far}}_{ij} - t^{\mathrm{near}}_{ij}}{64}, \qquad \delta_{\mathrm{ref}} = \frac{2 r}{64} .$$
#
# The paper's pixel is $\mathrm{Pred}_{ij} = \sum_{k=1}^{M} \sigma_{ijk} \alpha_{ijk}$ over $M = 64$ random
# points: the book clips it at one (README, "The book's pixel: OM clipped at one"), takes midpoints
# rather than random points, and scales the sum by $\delta_{ij} / \delta_{\mathrm{ref}}$, which is one on
# a ray through J and makes the pixel independent of the number of samples (README, "Self-model
# sampling"). Pixels farther than 3 pixels from where a coarse pass (every third pixel, 32 samples)
# sees the robot are left at 0.
#
# The baselines (`ffksm_lite.selfmodel.evaluate.baseline_mse`) copy one of the $N$ segmented training images
# $\mathrm{GT}_n$, taken at joint angles $a_n$ (degrees), for a test pose $a$:
#
# $$\mathrm{RS}(a) = \mathrm{GT}_{u}, \quad u \text{ drawn uniformly from } \{1, \dots, N\};
# \qquad \mathrm{NN}(a) = \mathrm{GT}_{n^*}, \quad n^* = \operatorname{argmin}_{n} \lVert a - a_n \rVert_2 .$$
#
# "black" is the empty image, where a collapsed model sits: its MSE is the share of robot pixels.

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
for ax, name in zip(axes, ("arm1_body", "arm2_body"), strict=True):
    s = models[name][1]["mse"]
    keys = ["OM", "NN", "RS", "black"]
    ax.bar(keys, [s[k]["mean"] for k in keys], yerr=[s[k]["sd"] for k in keys], capsize=4, color=["C2", "C0", "C1", "k"])
    ax.set(title=f"{name}: {s['OM']['n']} off-grid test poses", ylabel="per-pixel MSE")
    ov = models[name][1]["test_set"]["overlap"]
    print(
        f"{name}: OM {s['OM']['mean']:.4f} +- {s['OM']['sd']:.4f}, NN {s['NN']['mean']:.4f}, RS {s['RS']['mean']:.4f}, "
        f"black {s['black']['mean']:.4f}; OM / NN = {s['OM_over_NN']:.2f}; against the exact masks OM {s['exact']['OM']['mean']:.4f}; "
        f"nearest training pose: min {ov['min_deg']:.1f} deg, median {ov['median_deg']:.1f} deg"
    )
fig.tight_layout()

# %% [markdown]
# **Figure 5.1.** Recorded per-pixel MSE on each whole-body model's off-grid test set, Arm 1 on the
# left and Arm 2 on the right (shared vertical axis), for the self-model (OM, green), Nearest
# Neighbour (NN, blue), Random Selection (RS, orange) and the all-black image (black); bars are
# means over the test images, error bars one standard deviation, against the segmented masks as in
# the paper's Fig. 5. The self-model's bar should be the lowest, well below NN (the paper's Arm 2
# figure is 0.0046).

# %% [markdown]
# ## The same models on poses collected now
#
# An off-grid set of this notebook's own (its own seed) for each arm, scored here against the
# simulator's **exact** masks: how well each model knows its body. The Nearest Neighbour baseline
# needs the training images, which are not shipped; the models ship the poses they trained on
# (`train_poses.npz`), so NN is re-rendered: the exact silhouette at each test pose's nearest
# training pose. The same poses give the overlap check: no test pose may lie within 0.5 degree of
# a training one.
#
# The MSE is the one above, against the exact masks. The re-rendered baseline
# (`ffksm_lite.selfmodel.evaluate.nearest_neighbour_rendered`) keeps the paper's choice of neighbour,
# $n^* = \operatorname{argmin}_{n} \lVert a - a_n \rVert_2$ over the training split, and takes the
# simulator's exact silhouette at $a_{n^*}$ (clipped to the joint limits) instead of the stored
# image. The overlap check (`ffksm_lite.selfmodel.evaluate.training_overlap`) measures a test pose's distance
# to the training run, its training and validation poses, by the largest joint difference, so that
# "within 0.5 degree" means every joint within the capture tolerance:
#
# $$d(a) = \min_{n} \max_{j} |a_j - a_{n,j}| , \qquad \text{counted when } d(a) \le 0.5^{\circ} .$$
#
# Agreement with the recorded score is measured in standard errors of a difference of two means,
# $z = |\bar{m} - \bar{m}_{\mathrm{rec}}| / (s_{\mathrm{rec}} \sqrt{1/n + 1/n_{\mathrm{rec}}})$, with $\bar{m}$
# the mean over this notebook's $n$ poses and $\bar{m}_{\mathrm{rec}}$, $s_{\mathrm{rec}}$, $n_{\mathrm{rec}}$ the
# recorded mean, standard deviation and number of test images.

# %%
claims = ClaimChecks("05_morphology_and_evaluation", profile)
fresh = {
    robot: simulated_dataset(robot, P.evaluation.fresh_poses, run / "datasets", seed=13, schedule="offgrid")
    for robot in ("arm1", "arm2")
}
fresh_2d = {}
for name, (sm, m) in models.items():
    ds, target = fresh[m["recipe"]["robot"]], m["recipe"]["target"]
    exact = (ds.gt_body if target == "body" else ds.gt_ee).astype(np.float32)
    poses = load_train_poses(name)
    overlap = training_overlap(np.concatenate([poses["train_deg"], poses["val_deg"]]), ds.angles_deg)
    pred = np.concatenate([sm.render_images(ds.angles_deg[i : i + 8]).detach().cpu().numpy() for i in range(0, len(ds), 8)])
    om = ((pred - exact) ** 2).mean(axis=(1, 2))
    nn = ((nearest_neighbour_rendered(ds.robot, poses["train_deg"], ds.angles_deg, target) - exact) ** 2).mean(axis=(1, 2))
    black = float((exact**2).mean())
    rec = m["mse"]["exact"]["OM"]
    fresh_2d[name] = {
        "mse_exact": float(om.mean()),
        "nn_rendered": float(nn.mean()),
        "black": black,
        "n": int(len(om)),
        "recorded_exact": rec["mean"],  # z: the difference over the standard error of a difference of two means
        "z": float(abs(om.mean() - rec["mean"]) / (rec["sd"] * np.sqrt(1 / len(om) + 1 / rec["n"]))),
        "overlap": overlap,
    }
    scale = f"{profile}, {len(om)} off-grid poses (nearest training pose: median {overlap['median_deg']:.1f} deg)"
    claims.check("test_overlap", overlap["within_tol"], name, scale)
    claims.check("rescore_z", fresh_2d[name]["z"], name, scale)
    if target == "body":  # the paper's 0.0046 is Arm 2's figure; Arm 1's bar is only plotted in Fig. 5
        claims.check("om_mse_exact" if m["recipe"]["robot"] == "arm2" else "om_mse_exact_other_arm", om.mean(), name, scale)
        claims.check("om_over_nn_exact", om.mean() / nn.mean(), f"{name}, NN re-rendered", scale)
    print(
        f"{name}: exact-mask MSE {om.mean():.4f} (recorded {rec['mean']:.4f}, z = {fresh_2d[name]['z']:.1f}); "
        f"NN re-rendered {nn.mean():.4f}, OM / NN {om.mean() / nn.mean():.2f}; all-black {black:.4f}; "
        f"nearest training pose: min {overlap['min_deg']:.1f}, median {overlap['median_deg']:.1f} deg, "
        f"{overlap['within_tol']} within 0.5 deg"
    )

# %% [markdown]
# ## Fig. 2B: the predicted body in 3D
#
# Occupancy is visibility x density (the image loss fixes only this product). Under the paper's OM
# it sums to about one along a ray through the body, so a point's occupancy is about one over the
# number of samples the body spans there; under the book's clipped OM (chapter 3) the sum needs to
# reach one only on the thinnest chords, and the body's interior settles near one over their
# length in samples (about 0.25). Either way not one: the threshold that calls a point occupied
# was chosen on validation poses (never test ones) when each model was shipped, by the best voxel IoU.
# Green: the query points the model calls occupied; black: the true body at the same points.
#
# The volume query (`ffksm_lite.selfmodel.query.volume_query`) asks about the paper's
# $W \times H \times M = 100 \times 100 \times 64$ points, the samples the rendering above uses: on
# the ray of pixel $(i, j)$, from the camera centre $o$ along the unit direction $d_{ij}$,
#
# $$q_{ijk} = o + \left(t^{\mathrm{near}}_{ij} + \left(k - \frac{1}{2}\right) \delta_{ij}\right) d_{ij},
# \qquad k = 1, \dots, 64,$$
#
# and a point is occupied when its occupancy, evaluated at
# $X' = R_{\mathrm{pitch}}(A_1)^\top R_{\mathrm{yaw}}(A_0)^\top (q - J)$ with $(A_2, A_3)$ (chapter 3),
# exceeds the model's threshold $\tau$:
#
# $$Q_{\mathrm{occupied}} = \{ q_{ijk} \mid \sigma_{ijk}\, \alpha_{ijk} > \tau \} .$$
#
# The paper's set keeps the points of non-zero density, $\sigma > 0$ (chapter 6 quotes it). Rays that
# miss the ball, and those the coarse pass finds far from the robot, hold occupancy 0. The true
# body (`ffksm_lite.selfmodel.query.true_occupancy`) is the set of the same points inside the simulator's solid
# geometry of the modelled links (for the end-effector model, its link only).

# %%
fig = plt.figure(figsize=(11, 7.5))
for row, name in enumerate(("arm1_body", "arm2_body", "arm2_ee")):
    sm, m = models[name]
    robot = load_robot(m["recipe"]["robot"])
    links = robot.moving_links if m["recipe"]["target"] == "body" else (robot.ee_link,)
    body = RobotBody(robot)
    pose_set = fresh[m["recipe"]["robot"]].angles_deg[:3]
    for col, pose in enumerate(pose_set):
        v = volume_query(sm, pose, VolumeConfig(threshold=m["occupancy_threshold"]["chosen"]))
        truth = true_occupancy(body, v.points_world, pose, links)
        ax = fig.add_subplot(3, 3, 3 * row + col + 1, projection="3d")
        plots.morphology_3d(ax, v.occupied_points(), v.points_world[truth], f"{name} {np.round(pose).astype(int)}")
fig.tight_layout()

# %% [markdown]
# **Figure 5.2.** The predicted body in 3D, in the style of the paper's Fig. 2B: rows are the Arm 1
# whole-body model, the Arm 2 whole-body model and the Arm 2 end-effector model, columns three
# fresh off-grid poses (each panel's title gives the model and its joint angles in degrees); green
# points are the query points the model calls occupied, black points the true body (for the last
# row the end-effector link alone) at the same points, on world axes in metres. Look for the green
# covering the black, arm and ball head alike, with few green points off the body.

# %% [markdown]
# ## 3D accuracy against the true body
#
# Voxel IoU over the 640,000 query points of each pose, and the symmetric Chamfer distance (the
# mean of the two mean nearest-neighbour distances) between the predicted occupied points $P$
# ($Q_{\mathrm{occupied}}$ above) and the true ones $T$ (`ffksm_lite.selfmodel.evaluate.evaluate_3d`, with
# `ffksm_lite.selfmodel.query.voxel_iou` and `ffksm_lite.selfmodel.query.chamfer_mm`):
#
# $$\mathrm{IoU} = \frac{|P \cap T|}{|P \cup T|}, \qquad
# d_{\mathrm{CD}} = \frac{1}{2} \left( \frac{1}{|P|} \sum_{p \in P} \min_{t \in T} \lVert p - t \rVert +
# \frac{1}{|T|} \sum_{t \in T} \min_{p \in P} \lVert t - p \rVert \right),$$
#
# $d_{\mathrm{CD}}$ in mm (IoU is 1 and $d_{\mathrm{CD}}$ is 0 when both sets are empty; $d_{\mathrm{CD}}$ is
# infinite when one is, and such poses are left out of its median). The IoU is reported as mean and
# standard deviation over the poses, the Chamfer distance as a median. $P$ and $T$ are drawn from the
# same query points, about 7.7 mm apart across the rays (a pixel at J's distance) and up to 11 mm
# along a ray (a chord through the ball's centre, 0.72 m / 64). A point both sets hold adds 0 to the
# Chamfer distance, one that only one set holds about one spacing or more: the distance reflects how
# many points disagree, in steps of that spacing, and falls well below the spacing when most agree.
# It cannot see errors smaller than the spacing.

# %%
metrics_3d = {}
for name in ("arm1_body", "arm2_body"):
    sm, m = models[name]
    ds = fresh[m["recipe"]["robot"]]
    e = evaluate_3d(sm, ds, np.arange(min(P.evaluation.poses_3d, len(ds))), m["occupancy_threshold"]["chosen"]).summary()
    metrics_3d[name] = {"fresh": e, "recorded": m["3d"]}
    claims.check("voxel_iou", e["voxel_iou"]["mean"], name, f"{profile}, {e['voxel_iou']['n']} off-grid poses")
    print(
        f"{name}: voxel IoU {e['voxel_iou']['mean']:.3f} +- {e['voxel_iou']['sd']:.3f}, "
        f"Chamfer median {e['chamfer_mm']['median']:.1f} mm over {e['voxel_iou']['n']} fresh poses "
        f"(recorded: IoU {m['3d']['voxel_iou']['mean']:.3f}, Chamfer {m['3d']['chamfer_mm']['median']:.1f} mm)"
    )

# %% [markdown]
# ## A 3D read that follows the silhouette
#
# One threshold $\tau$ reads every ray alike, but occupancy along a ray through the body sums to
# about one (chapter 3): high on a thin chord, low on a thick one. A threshold low enough for the
# thick parts swells the thin ones, one high enough for the thin parts hollows the thick ones, and
# the 3D body comes out blurrier than the silhouettes the model renders. Read each ray by itself
# instead, as its pixel is: where the rendered pixel $\hat I_{ij}$ shows the body, the samples whose
# occupancy reaches a share $f$ of that ray's peak (`ffksm_lite.selfmodel.query.RayRead`),
#
# $$Q^{\mathrm{ray}}_{\mathrm{occupied}} = \{ q_{ijk} \mid \hat I_{ij} > p,\;
# \sigma_{ijk}\, \alpha_{ijk} \ge f \max_{k'} \sigma_{ijk'}\, \alpha_{ijk'} \} ,$$
#
# with $f$ and $p$ chosen, like $\tau$, on validation poses when the model was scored
# (`ffksm_lite.selfmodel.evaluate.choose_ray_read`). The threshold stays the read of the collision
# test (chapter 7) and of the end effector (below): they ask about points that lie on no camera ray.
# What is a good IoU? The anchors are the exact body itself with every joint off by one or half a
# degree (signs at random, `ffksm_lite.selfmodel.evaluate.offset_body_iou`), at the same query
# points and poses. The target is the one-degree anchor, a 3D body as sharp as a model that knew
# its shape exactly and its angles to a degree: 0.77 on the poses it was first measured on (other
# poses move it by a few hundredths; the cell prints it for these). The half-degree anchor is the
# book's further goal.

# %%
for name in ("arm1_body", "arm2_body"):
    sm, m = models[name]
    ds = fresh[m["recipe"]["robot"]]
    read = RayRead(**m["ray_read"]["chosen"])
    poses = np.arange(min(P.evaluation.poses_3d, len(ds)))
    e = evaluate_3d(sm, ds, poses, m["occupancy_threshold"]["chosen"], ray_read=read).summary()
    metrics_3d[name]["fresh_per_ray"] = e
    metrics_3d[name]["exact_body_off_deg"] = {str(d): float(offset_body_iou(sm, ds, poses, d).mean()) for d in (1.0, 0.5)}
    claims.check("voxel_iou_per_ray", e["voxel_iou"]["mean"], name, f"{profile}, {e['voxel_iou']['n']} off-grid poses")
    print(
        f"{name}, read along each ray ({read.label()}): voxel IoU {e['voxel_iou']['mean']:.3f} +- "
        f"{e['voxel_iou']['sd']:.3f}, Chamfer median {e['chamfer_mm']['median']:.1f} mm "
        f"(by the threshold {metrics_3d[name]['fresh']['voxel_iou']['mean']:.3f}; recorded along each ray: "
        f"{m['3d_ray']['voxel_iou']['mean']:.3f}); the exact body with every joint 1 / 0.5 degree off: "
        + " / ".join(f"{v:.3f}" for v in metrics_3d[name]["exact_body_off_deg"].values())
    )

fig, ax = plt.subplots(figsize=(7.5, 3.2))
bars = {
    "threshold": [metrics_3d[n]["fresh"]["voxel_iou"]["mean"] for n in metrics_3d],
    "along each ray": [metrics_3d[n]["fresh_per_ray"]["voxel_iou"]["mean"] for n in metrics_3d],
    "exact body, 1 deg off": [metrics_3d[n]["exact_body_off_deg"]["1.0"] for n in metrics_3d],
    "exact body, 0.5 deg off": [metrics_3d[n]["exact_body_off_deg"]["0.5"] for n in metrics_3d],
}
for k, (label, values) in enumerate(bars.items()):
    ax.bar(np.arange(len(metrics_3d)) + 0.2 * (k - 1.5), values, 0.2, label=label)
ax.set_xticks(np.arange(len(metrics_3d)), list(metrics_3d))
ax.set_ylim(0.5, 1.0)
ax.set_ylabel("voxel IoU vs the true body")
ax.legend(fontsize=8, ncol=2, loc="upper left")
fig.tight_layout()

# %% [markdown]
# **Figure 5.3.** Voxel IoU against the true body on the fresh off-grid poses, per whole-body model:
# the model read by its threshold, the model read along each ray, and the exact body with every
# joint one and half a degree off at the same points. Look for how much of the gap between the
# threshold's bar and the one-degree anchor the read along each ray closes.

# %% [markdown]
# ## The end effector
#
# The paper fine-tunes the whole-body model on images that keep only the blue end effector. Where
# the robot believes its end effector is: the occupancy-weighted mean of the points that model
# calls occupied. Truth: the centre of the end-effector link's geometry, from forward kinematics.
#
# The estimate is the one IK uses in chapter 6 (`ffksm_lite.selfmodel.query.EndEffectorModel`, called by
# `ffksm_lite.selfmodel.evaluate.end_effector_errors_mm`). It is not taken on the camera's rays but on a grid
# $G$ of points fixed in the virtual frame X', where only $A_2$ and $A_3$ move the body: a 15 mm grid
# over the ball finds the end effector, then a cube of 4 mm spacing and 36 mm half-width around that
# first estimate (19 x 19 x 19 points, rebuilt when the estimate moves more than 8 mm from its
# centre) is weighed, and the result is rotated into the world:
#
# $$e'(A_2, A_3) = \frac{\sum_{q' \in G} w(q')\, q'}{\sum_{q' \in G} w(q')},
# \qquad w(q') = \max\left(0, \sigma(q')\, \alpha(q') - \tau\right),$$
#
# $$\hat{p}_{\mathrm{ee}} = J + R_{\mathrm{yaw}}(A_0)\, R_{\mathrm{pitch}}(A_1)\, e'(A_2, A_3),
# \qquad \mathrm{error} = \lVert \hat{p}_{\mathrm{ee}} - p_{\mathrm{FK}}(A) \rVert,$$
#
# with $p_{\mathrm{FK}}(A)$ the true end effector and the error reported in mm. Where no point exceeds
# $\tau$ the estimate is undefined (counted, left out of the statistics). The paper's estimate is the
# plain mean of the points of non-zero density (chapter 6); weights that fall to zero at the
# threshold keep the estimate and its gradient continuous (the decisions page, "The end effector").
#
# The threshold $\tau$ is the end-effector read's own, not the one the 3D body is read by. The
# voxel-IoU threshold keeps the field's confident core, and that core sits toward the side the
# camera sees; the whole field is better centred. So $\tau$ is chosen on validation poses, for
# the least median error against forward kinematics
# (`ffksm_lite.selfmodel.ee_read.choose_ee_threshold`): poses collected off the babbling grid with
# a seed of their own, which neither the training data nor the test set shares. The next cell
# prints what each threshold scored there. The fresh poses below are scored only at the chosen one.
#
# **A departure from the paper.** The paper's end-effector model learns from the end effector's
# masks alone. A mask pins the end effector's silhouette to a pixel, but the read above only as
# well as the field's blur is symmetric about it. Where the end effector's position is known at the
# training poses (forward kinematics in simulation, a measured marker on a rig), the book's
# `arm2_ee` also learns it directly: beside the image loss, each training step adds the squared
# distance (in mm², weighted 10⁻³) between this very read, at $\tau = 0$ on a cube centred on the
# known position, and the known position, over 8 training poses
# (`ffksm_lite.selfmodel.ee_position`, `TrainConfig.ee_position_weight`). The section after the
# histogram compares it with the masks alone, on validation poses.

# %%
sm_ee, m_ee = models["arm2_ee"]
ds = fresh["arm2"]
read = m_ee["ee_read"]
print(
    f"end-effector read chosen on {read['val_poses']} off-grid validation poses: threshold {read['chosen']:g} "
    f"(the 3D body's: {m_ee['occupancy_threshold']['chosen']:g}); validation median error by threshold (mm): "
    + ", ".join(f"{t}: {v:.2f}" for t, v in read["val_median_mm"].items() if v is not None)
)
err = end_effector_errors_mm(sm_ee, ds, np.arange(min(P.evaluation.ee_poses, len(ds))), shipped_ee_threshold(m_ee))
ok = err[np.isfinite(err)]
ee = {
    "median_mm": float(np.median(ok)),
    "p90_mm": float(np.percentile(ok, 90)),
    "n": int(len(err)),
    "nothing_occupied": int((~np.isfinite(err)).sum()),
    "recorded": m_ee["ee_error_mm"],
}
print(
    f"end-effector error over {len(err)} fresh poses: median {ee['median_mm']:.1f} mm, 90th percentile {ee['p90_mm']:.1f} mm "
    f"(recorded over {m_ee['ee_error_mm']['n']}: median {m_ee['ee_error_mm']['median']:.1f}, p90 {m_ee['ee_error_mm']['p90']:.1f})"
)
claims.check("ee_error_median_mm", ee["median_mm"], "arm2_ee", f"{profile}, {ee['n']} off-grid poses")
claims.check("ee_error_p90_mm", ee["p90_mm"], "arm2_ee", f"{profile}, {ee['n']} off-grid poses")
fig, ax = plt.subplots(figsize=(5, 3))
ax.hist(ok, bins=30)
ax.set(xlabel="end-effector error (mm)", ylabel="poses")
fig.tight_layout()
save_metrics(
    run,
    "05_morphology_and_evaluation",
    {
        "profile": profile,
        "recorded_2d": {n: m["mse"] for n, (_, m) in models.items()},
        "fresh_2d": fresh_2d,
        "3d": metrics_3d,
        "end_effector": ee,
    },
    claims,
)

# %% [markdown]
# **Figure 5.4.** Histogram of the end-effector model's error, the distance in mm between where it
# believes the end effector is and the true end effector by forward kinematics, over the fresh
# off-grid poses (vertical axis: number of poses). Look for the bulk of the poses below the 5 mm
# that the chapter asserts for the median at book scale.

# %% [markdown]
# ### The end effector's position supervised, against its masks alone
#
# The same recipe (4,000 steps from the shipped whole-body model, the same data and seed) trained
# with and without the position loss, both read at their own thresholds chosen on off-grid
# validation poses 0 to 79 and scored on poses 80 to 199 of the same collection, which no choice
# has seen: the end-effector error against forward kinematics, and the end-effector masks (what
# both learn from) against the segmented ones, so that a position bought with blurrier masks would
# show. The rule, fixed before either was scored: supervision ships if its median error is lower
# and its mask MSE at most 10% above that of the masks alone. These come from
# `benchmarks/ee_position_supervision.py` and are not re-measured here.

# %%
sup_file = repository_root() / "benchmarks" / "results" / "ee_position_supervision.json"
sup = json.loads(sup_file.read_text()) if sup_file.exists() else None
if sup is not None:
    for key, label in (("images_only", "masks alone (the paper's)"), ("supervised", "masks + position")):
        v = sup["variants"][key]
        print(
            f"{label:26s} threshold {v['threshold']:<5g} median {v['ee_median_mm']:.2f} mm, p90 {v['ee_p90_mm']:.2f} mm, "
            f"lost at {v['ee_lost']} poses; end-effector mask MSE {v['ee_mask_mse']:.5f}"
        )
    print(f"decision: {sup['decision']}")

# %% [markdown]
# ## The claims
#
# Each figure above was checked against its claim in the registry (`ffksm_lite.book.claims`); the
# chapter asserts the floors and reports the targets:
#
# * no fresh pose lies within 0.5 degree of a training pose (asserted: 0);
# * on fresh off-grid poses each model scores what was recorded, within four standard errors;
# * against the exact masks the whole-body models beat Nearest Neighbour by the required margin
#   (floor 0.52 x NN; target 0.45 x NN);
# * in 3D the predicted body overlaps the true one (a floor of 0.45 voxel IoU that only says the body
#   is there; the target, 0.7, is reported), and more of it read along each ray (target 0.77);
# * the end-effector model's median error, read at its own threshold, is within 10 mm at every scale
#   and within 5 mm at book scale (the target, 3 mm, is reported).

# %%
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Drag the joints: the self-model against the true body
#
# The notebook counterpart of the authors' pybullet demo with sliders: choose the four joint
# angles and see the true silhouette, the shipped Arm 2 model's rendering and its predicted body in
# 3D over the true one. In JupyterLab the sliders redraw the view as you drag (each update's time
# is in the title: the fast volume query is what makes it fast enough); executed headless (the
# tests, `reproduce`, hence the HTML book) only the static view of the starting pose is shown.

# %%
from IPython.display import display

from ffksm_lite.viz.viewer import PoseViewer

viewer = PoseViewer("arm2_body")
start = (0.0, 20.0, -30.0, 30.0)
first = viewer.frame(start)
print("one update: " + ", ".join(f"{k} {1000 * v:.0f} ms" for k, v in first.seconds.items()))
viewer.figure(first)  # the starting pose, as a static figure (what the HTML book shows)

# %% [markdown]
# **Figure 5.5.** The viewer at the starting pose $A = (0, 20, -30, 30)$ degrees, Arm 2: the true
# silhouette from pybullet (left), the shipped whole-body model's rendered silhouette on a grey scale
# from 0 to 1 (middle), and in 3D the points the model calls occupied (green) over points on the true
# body's surface (black), world axes in metres (right); the title gives the pose and the update time.
# The two silhouettes should match, edges included, and the green should fill the black.

# %%
from ffksm_lite.book.chapter import headless

if not headless():  # in JupyterLab: drag the sliders (executed headless, the static figure above stands)
    display(viewer.widget(start))

# %% [markdown]
# **Figure 5.6.** In JupyterLab only: four sliders, one per joint angle $A_0$ to $A_3$ in degrees,
# above the three panels of Figure 5.5, redrawn for the chosen angles as a slider moves. Executed
# headless (the tests, `reproduce`, the HTML book) this cell shows nothing and Figure 5.5 stands for it.

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** A point is called occupied when visibility times density
#    exceeds the threshold chosen on validation poses. Predict the shape of the voxel IoU against
#    the threshold at one fresh pose (rising, flat, falling where?) before running the cell below.
#    *Hint:* under clipped OM the interior of the body settles near one over the number of samples
#    a chord spans; see `ffksm_lite.selfmodel.evaluate.choose_occupancy_threshold`.
# 2. **Explain a failure.** The Nearest Neighbour baseline is scored on poses that lie at least
#    2 degrees off the babbling grid. Why would the same baseline look far better on the paper's own
#    split, whose test poses are grid points? *Hint:* how far is a grid point from its nearest
#    training pose on a 9 degree grid, and how far an off-grid pose?
# 3. **Implement a variant.** Score the shipped Arm 2 model against Arm 1's fresh poses
#    (`fresh["arm1"]`). Predict the MSE first: is it closer to the model's own or to the all-black
#    image's? *Hint:* the arms differ in the third motor's orientation.

# %%
from ffksm_lite.selfmodel.evaluate import choose_occupancy_threshold

sm_body, m_body = models["arm2_body"]
best, by_threshold = choose_occupancy_threshold(sm_body, fresh["arm2"], np.arange(1))
print(", ".join(f"{t:g}: {iou:.2f}" for t, iou in by_threshold.items()))
print(
    f"best at this pose {best:g}; the shipped threshold (chosen on validation poses) {m_body['occupancy_threshold']['chosen']:g}"
)
