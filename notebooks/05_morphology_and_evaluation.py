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
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ffksm_lite import viz
from ffksm_lite.body import RobotBody
from ffksm_lite.claims import ClaimChecks
from ffksm_lite.collect import CollectConfig, collect_in_sim
from ffksm_lite.evaluate import end_effector_errors_mm, evaluate_3d, nearest_neighbour_rendered, training_overlap
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile
from ffksm_lite.query import VolumeConfig, true_occupancy, volume_query
from ffksm_lite.robots import load_robot
from ffksm_lite.shipped import load_shipped, load_train_poses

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
# ## The same models on poses collected now
#
# An off-grid set of this notebook's own (its own seed) for each arm, scored here against the
# simulator's **exact** masks: how well each model knows its body. The Nearest Neighbour baseline
# needs the training images, which are not shipped; the models ship the poses they trained on
# (`train_poses.npz`), so NN is re-rendered: the exact silhouette at each test pose's nearest
# training pose. The same poses give the overlap check: no test pose may lie within 0.5 degree of
# a training one.

# %%
claims = ClaimChecks("05_morphology_and_evaluation")
fresh = {
    robot: collect_in_sim(
        load_robot(robot),
        run / "datasets" / f"{robot}_offgrid_n{P.fresh_poses}_s13",
        CollectConfig(n_samples=P.fresh_poses, seed=13, workers=2, schedule="offgrid"),
    )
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
        viz.morphology_3d(ax, v.occupied_points(), v.points_world[truth], f"{name} {np.round(pose).astype(int)}")
fig.tight_layout()

# %% [markdown]
# ## 3D accuracy against the true body
#
# Voxel IoU over the 640,000 query points of each pose, and the symmetric Chamfer distance
# (mean of the two mean nearest-neighbour distances) between the predicted and the true occupied
# points. The query points are 7.7 mm apart across a ray and 11 mm along it, which bounds how
# small a Chamfer distance can be.

# %%
metrics_3d = {}
for name in ("arm1_body", "arm2_body"):
    sm, m = models[name]
    ds = fresh[m["recipe"]["robot"]]
    e = evaluate_3d(sm, ds, np.arange(min(P.poses_3d, len(ds))), m["occupancy_threshold"]["chosen"]).summary()
    metrics_3d[name] = {"fresh": e, "recorded": m["3d"]}
    claims.check("voxel_iou", e["voxel_iou"]["mean"], name, f"{profile}, {e['voxel_iou']['n']} off-grid poses")
    print(
        f"{name}: voxel IoU {e['voxel_iou']['mean']:.3f} +- {e['voxel_iou']['sd']:.3f}, "
        f"Chamfer median {e['chamfer_mm']['median']:.1f} mm over {e['voxel_iou']['n']} fresh poses "
        f"(recorded: IoU {m['3d']['voxel_iou']['mean']:.3f}, Chamfer {m['3d']['chamfer_mm']['median']:.1f} mm)"
    )

# %% [markdown]
# ## The end effector
#
# The paper fine-tunes the whole-body model on images that keep only the blue end effector. Where
# the robot believes its end effector is: the occupancy-weighted mean of the points that model
# calls occupied. Truth: the centre of the end-effector link's geometry, from forward kinematics.

# %%
sm_ee, m_ee = models["arm2_ee"]
ds = fresh["arm2"]
err = end_effector_errors_mm(sm_ee, ds, np.arange(min(P.ee_poses, len(ds))), m_ee["occupancy_threshold"]["chosen"])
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
# ## The claims
#
# Each figure above was checked against its claim in the registry (`ffksm_lite.claims`); the
# chapter asserts the floors and reports the targets:
#
# * no fresh pose lies within 0.5 degree of a training pose (asserted: 0);
# * on fresh off-grid poses each model scores what was recorded, within four standard errors;
# * against the exact masks the whole-body models beat Nearest Neighbour by the required margin
#   (floor 0.52 x NN; target 0.45 x NN);
# * in 3D the predicted body overlaps the true one (a floor of 0.45 voxel IoU that only says the body
#   is there; the target, 0.7, is reported);
# * the end-effector model's median error is within 10 mm (the target itself).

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

from ffksm_lite.viewer import PoseViewer

viewer = PoseViewer("arm2_body")
start = (0.0, 20.0, -30.0, 30.0)
first = viewer.frame(start)
print("one update: " + ", ".join(f"{k} {1000 * v:.0f} ms" for k, v in first.seconds.items()))
viewer.figure(first)  # the starting pose, as a static figure (what the HTML book shows)

# %%
from ffksm_lite.notebooks import headless

if not headless():  # in JupyterLab: drag the sliders (executed headless, the static figure above stands)
    display(viewer.widget(start))
