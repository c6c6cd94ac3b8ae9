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
from ffksm_lite.collect import CollectConfig, collect_in_sim
from ffksm_lite.evaluate import end_effector_errors_mm, evaluate_3d
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile
from ffksm_lite.query import VolumeConfig, true_occupancy, volume_query
from ffksm_lite.robots import load_robot
from ffksm_lite.shipped import load_shipped
from ffksm_lite.train import evaluate_mse

P = get_profile(profile)
run = Path(run_dir)
models = {name: load_shipped(name) for name in ("arm1_body", "arm2_body", "arm2_ee")}
for name, (_, m) in models.items():
    r = m["recipe"]
    print(f"{name}: {r['robot']} {r['target']}, {r['steps']} steps in {m['train_minutes']:.1f} min "
          f"on {m['machine'].get('cpu', '?')}, {m['n_parameters']} parameters ({m['size_bytes'] / 1000:.0f} KB)")

# %% [markdown]
# ## Fig. 5: test error against the baselines (recorded at the paper's protocol)

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
for ax, name in zip(axes, ("arm1_body", "arm2_body"), strict=True):
    s = models[name][1]["mse"]
    keys = ["OM", "NN", "RS", "black"]
    ax.bar(keys, [s[k]["mean"] for k in keys], yerr=[s[k]["sd"] for k in keys], capsize=4, color=["C2", "C0", "C1", "k"])
    ax.set(title=f"{name}: {s['OM']['n']} fresh test poses", ylabel="per-pixel MSE")
    print(f"{name}: OM {s['OM']['mean']:.4f} +- {s['OM']['sd']:.4f}, NN {s['NN']['mean']:.4f}, RS {s['RS']['mean']:.4f}, "
          f"black {s['black']['mean']:.4f}; OM / NN = {s['OM_over_NN']:.2f}; silhouette IoU {s['OM_iou']['mean']:.3f}")
fig.tight_layout()

# %% [markdown]
# ## The same models on poses collected now
#
# A fresh babbling run (its own seed) for each arm; the shipped models have never seen these
# poses. Their MSE here should agree with the recorded one within its sampling error. (Whole
# babbling blocks of 100, one simulator process so that no block is split: a block is a uniform sample of the action space, but it is visited in
# snake order, so a part of a block covers only part of the space.)

# %%
fresh = {robot: collect_in_sim(load_robot(robot), run / "datasets" / f"{robot}_fresh_n{P.fresh_poses}_s13_w1",
                               CollectConfig(n_samples=P.fresh_poses, seed=13, workers=1))
         for robot in ("arm1", "arm2")}
fresh_2d = {}
for name, (sm, m) in models.items():
    ds = fresh[m["recipe"]["robot"]]
    masks = ds.body_mask if m["recipe"]["target"] == "body" else ds.ee_mask
    mse = evaluate_mse(sm, ds.angles_deg, masks)
    black = float((masks.astype(np.float32) ** 2).mean())
    fresh_2d[name] = {"mse": float(mse.mean()), "se": float(mse.std() / np.sqrt(len(mse))), "black": black,
                      "recorded": m["mse"]["OM"]["mean"], "n": int(len(mse))}
    print(f"{name}: fresh MSE {mse.mean():.4f} +- {fresh_2d[name]['se']:.4f} (SE, {len(mse)} poses); "
          f"recorded {m['mse']['OM']['mean']:.4f}; all-black {black:.4f}")

# %% [markdown]
# ## Fig. 2B: the predicted body in 3D
#
# Occupancy is visibility x density (the image loss fixes only this product). Along a ray through
# the body it sums to about one, so a point's occupancy is about one over the number of samples
# the body spans there, not one: the threshold that calls a point occupied was chosen on
# validation poses (never test ones) when each model was shipped, by the best voxel IoU.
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
    print(f"{name}: voxel IoU {e['voxel_iou']['mean']:.3f} +- {e['voxel_iou']['sd']:.3f}, "
          f"Chamfer median {e['chamfer_mm']['median']:.1f} mm over {e['voxel_iou']['n']} fresh poses "
          f"(recorded: IoU {m['3d']['voxel_iou']['mean']:.3f}, Chamfer {m['3d']['chamfer_mm']['median']:.1f} mm)")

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
ee = {"median_mm": float(np.median(ok)), "p90_mm": float(np.percentile(ok, 90)), "n": int(len(err)),
      "nothing_occupied": int((~np.isfinite(err)).sum()), "recorded": m_ee["ee_error_mm"]}
print(f"end-effector error over {len(err)} fresh poses: median {ee['median_mm']:.1f} mm, 90th percentile {ee['p90_mm']:.1f} mm "
      f"(recorded over {m_ee['ee_error_mm']['n']}: median {m_ee['ee_error_mm']['median']:.1f}, p90 {m_ee['ee_error_mm']['p90']:.1f})")
fig, ax = plt.subplots(figsize=(5, 3))
ax.hist(ok, bins=30)
ax.set(xlabel="end-effector error (mm)", ylabel="poses")
fig.tight_layout()
save_metrics(run, "05_morphology_and_evaluation", {"profile": profile, "recorded_2d": {n: m["mse"] for n, (_, m) in models.items()},
                                                   "fresh_2d": fresh_2d, "3d": metrics_3d, "end_effector": ee})

# %% [markdown]
# ## The claims
#
# * The shipped models beat Nearest Neighbour at the paper's protocol (recorded), and on fresh
#   poses they score what was recorded, within four standard errors, and beat the all-black image.
# * In 3D the predicted body overlaps the true one: voxel IoU above 0.5 (the target is 0.7; the
#   README reports the measured figure).
# * The end-effector model places the end effector within 20 mm (median; the target is 10 mm).

# %%
for name in ("arm1_body", "arm2_body"):
    assert models[name][1]["mse"]["OM_over_NN"] < 1.0, f"{name} does not beat NN"
for name, f in fresh_2d.items():
    assert f["mse"] < f["black"], f"{name} sits at the all-black image on fresh poses"
    assert abs(f["mse"] - f["recorded"]) < 4 * f["se"] + 1e-4, f"{name}: fresh {f['mse']:.4f} vs recorded {f['recorded']:.4f}"
for name, e in metrics_3d.items():
    assert e["fresh"]["voxel_iou"]["mean"] > 0.5, f"{name}: voxel IoU {e['fresh']['voxel_iou']['mean']:.3f}"
assert ee["median_mm"] < 20.0, f"end-effector median error {ee['median_mm']:.1f} mm"
print("claims hold")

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
