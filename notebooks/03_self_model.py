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
# # 3. The self-model: a body learnt from silhouettes
#
# *Paper: Results, Fig. 1C; Methods "Model Architecture", "Resolving Initial Training Challenges";
# Extended Data Fig. 3.*
#
# The Free Form Kinematic Self-Model (FFKSM) answers one question: given a 3D point and the joint
# angles, is the robot there? It is trained only on the binary silhouettes of chapter 2: each
# pixel's ray is sampled, the model's answers along it are summed into a predicted pixel, and the
# sum is compared with the binary image. The book departs from the paper in one place, said where
# it happens: its pixel is that sum clipped at one (below, "Rendering a pixel").
#
# This chapter builds the pieces (the virtual frame X', the two encoders, the renderer), trains a
# model on the book's Arm 2 data and compares its silhouettes with the truth and with the paper's
# two baselines.

# %% tags=["parameters"]
profile = "book"
run_dir = "../runs/book"

# %%
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

from ffksm_lite.book.chapter import save_metrics
from ffksm_lite.book.claims import ClaimChecks
from ffksm_lite.book.profiles import get_profile
from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.paths import repository_root
from ffksm_lite.robot.body import RobotBody
from ffksm_lite.robot.transforms import world_to_virtual
from ffksm_lite.selfmodel.evaluate import evaluate_model
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.render import render_om, render_om_clip
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.viz import plots

P = get_profile(profile)
run = Path(run_dir)
ds = simulated_dataset("arm2", P.data.samples, run / "datasets")
robot = ds.robot
print(f"{len(ds.indices('train'))} training images, {len(ds.indices('test'))} test images")

# %% [markdown]
# ## One camera, many viewpoints: the virtual frame X'
#
# The camera never moves, but the first two joints (yaw A0 and pitch A1) swing the rest of the arm
# about J, the point where their axes meet. Undoing them maps every query point into the frame
# those joints would have at zero (`ffksm_lite.robot.transforms.world_to_virtual`, called below;
# training and rendering use its batched torch twin `ffksm_lite.selfmodel.rays.world_to_virtual_torch`):
#
# $$X' = R_{\mathrm{pitch}}(A_1)^\top R_{\mathrm{yaw}}(A_0)^\top (X - J),$$
#
# with $X$ and $J$ in metres in the world frame and $R_{\mathrm{yaw}}$, $R_{\mathrm{pitch}}$ the
# rotations about the two joint axes as they lie at the zero configuration (for the book's arms,
# about z and about y). So in X' only A2 and A3 change the body, and the fixed camera looks at it
# from a different direction in every frame. The paper writes
#
# $$X' = T^{-1}X = (R_{\mathrm{pitch}}(A_1)R_{\mathrm{yaw}}(A_0))^{-1}X.$$
#
# Read literally, its $T = R_{\mathrm{pitch}} R_{\mathrm{yaw}}$ turns a point by the yaw first and
# then by the pitch about the pitch axis's zero position, which is not what a yaw-then-pitch chain
# does: the chain moves the arm by $R_{\mathrm{yaw}}(A_0) R_{\mathrm{pitch}}(A_1)$ about J, whose
# inverse is the book's equation. The paper also leaves J out (its X is measured from J). The
# book's order is checked against pybullet's link poses in `tests/test_transforms.py`. Below:
# true body points of three poses that share A2 and A3, in the world and in X'.

# %%
body = RobotBody(robot)
rng = np.random.default_rng(0)
poses = np.array([[0, 0, 40, -30], [60, 45, 40, -30], [-50, -70, 40, -30]], float)
fig = plt.figure(figsize=(11, 4.5))
for k, frame in enumerate(("world", "X'")):
    ax = fig.add_subplot(1, 2, k + 1, projection="3d")
    for q in poses:
        pts = body.sample_surface(np.radians(q), 600, rng, links=robot.moving_links)
        if frame == "X'":
            pts = world_to_virtual(pts, *np.radians(q[:2]), robot.J_world, robot.yaw_axis_world, robot.pitch_axis_world)
        ax.scatter(*pts.T, s=2, label=str(q.astype(int)))
    ax.set_title(f"true body points in the {frame} frame")
    ax.set_box_aspect((1, 1, 1))
    ax.legend(fontsize=7)
fig.tight_layout()
same_points = [
    world_to_virtual(
        body.sample_surface(np.radians(q), 200, np.random.default_rng(1), links=robot.moving_links),
        *np.radians(q[:2]),
        robot.J_world,
        robot.yaw_axis_world,
        robot.pitch_axis_world,
    )
    for q in poses
]
spread_m = np.ptp(same_points, axis=0).max()
print(f"the same surface points of the three poses differ in X' by at most {spread_m:.1e} m")
claims = ClaimChecks("03_self_model", profile)  # every figure this chapter claims, checked against the registry's bars
claims.check("xprime_spread_m", spread_m)

# %% [markdown]
# **Figure 3.1.** Points sampled on the surface of the arm's moving links for three poses that
# share A2 = 40 and A3 = -30 degrees but differ in yaw A0 and pitch A1 (one colour per pose; the
# legend gives the four joint angles in degrees), plotted in the world frame (left, metres) and in
# the virtual frame X' (right, metres from J). In the world the three arms point in different
# directions; in X' the three point clouds lie on top of one another, because X' undoes the first
# two joints.

# %% [markdown]
# ## The network
#
# **Notation.** The paper swaps the names of the two outputs between its sections: "Model
# Architecture" writes density $\sigma$ and visibility $\alpha$, "Comparative Study with NeRF
# Rendering" writes $\alpha$ (density) and $\sigma$ (visibility). The book uses the first
# everywhere, chapter 4 included: $\sigma$ is density, $\alpha$ visibility, and their product
# $o = \alpha\sigma$ the occupancy. For sample $k$ on the ray of pixel $(i, j)$ the paper's model is
#
# $$(\sigma_{ijk}\alpha_{ijk}) = P(C(X'_{ijk}), K(A_2, A_3)),$$
#
# a coordinate encoder $C$, a kinematic encoder $K$ and a predictive module $P$. The book's
# `ffksm_lite.selfmodel.model.FFKSM` (built below) computes, for each point,
#
# $$(a, B) = P\left(C\left(\gamma(X' / r)\right), K\left(\gamma(A_2, A_3)\right)\right),
# \quad \alpha = \frac{1}{1 + e^{-a}}, \quad \sigma = 1 - \exp(-\mathrm{ReLU}(B)).$$
#
# Here $r$ is the reach, the radius of the ball around J that the robot never leaves (its
# farthest moving geometry from J plus 5%, 0.36 m for arm2), so that $X'/r$ lies in $[-1, 1]$;
# the angles are in radians. The density is the paper's
# $\sigma_{ijk} = 1 - \exp(-\mathrm{ReLU}(B_{ijk}))$, with $B$ the second raw output
# (`ffksm_lite.selfmodel.model.density_from_raw`); the paper does not say how visibility is held in
# $[0, 1]$, and the book uses a sigmoid of the first raw output $a$. Both encoders start with
# the positional encoding (`ffksm_lite.selfmodel.model.positional_encoding`), with 5 frequencies applied to
# each component:
#
# $$\gamma(x) = \left(x, \sin(2^0 \pi x), \ldots, \sin(2^4 \pi x), \cos(2^0 \pi x), \ldots, \cos(2^4 \pi x)\right),$$
#
# so 3 numbers become 33 and 2 become 22, the paper's dimensions (the paper gives no formula;
# this is NeRF's, with the input itself kept). $C$ maps 33 to 128 to 128 and $K$ 22 to 128 to
# 128 (fully connected layers, each followed by a ReLU); $P$ maps the 256 concatenated features
# to 128, 64 and the 2 outputs (ReLU between layers). The kinematic half is the same for every
# point of one image, so it is computed once per image and folded into the first layer's bias,
# $W [c; k] + b = W_c c + (W_k k + b)$, which gives the same outputs as the plain forward pass
# (`tests/test_model.py`).

# %%
model = FFKSM(ModelConfig().for_robot(robot))
print(model)
print(f"{model.n_parameters()} parameters = {model.size_bytes() / 1000:.0f} KB as float32 (the paper's model: 333 KB)")
claims.check("model_size_kb", model.size_bytes() / 1000)

# %% [markdown]
# ## Rendering a pixel
#
# The paper's pixel (OM) is the sum of density x visibility over the M samples of its ray:
#
# $$\mathrm{Pred}_{ij} = \sum_{k=1}^{M} \sigma_{ijk} \alpha_{ijk}.$$
#
# The book samples a ray only over its chord $[t_{\mathrm{near}}, t_{\mathrm{far}}]$ through the
# ball of radius $r$ around J (the robot cannot be elsewhere; a ray that misses the ball is a
# black pixel): one sample in each of $M$ equal strata of width
# $\delta_{ij} = (t_{\mathrm{far}} - t_{\mathrm{near}}) / M$, at a random point of it in training
# and at its midpoint in evaluation (`ffksm_lite.selfmodel.rays.sample_along`). The sum is written as a
# Riemann sum in units of a fixed reference spacing, 64 samples across the ball's diameter (the
# paper queries 64 points along each ray through the robot's space),
# $\delta_{\mathrm{ref}} = 2r/64$ (1.125 cm for $r$ = 0.36 m):
#
# $$s_{ij} = \frac{\delta_{ij}}{\delta_{\mathrm{ref}}} \sum_{k=1}^{M} \alpha_{ijk} \sigma_{ijk}$$
#
# (`ffksm_lite.selfmodel.render.render_om`). With 64 samples on a ray through J, $\delta = \delta_{\mathrm{ref}}$
# and $s$ is the paper's sum; with any $M$ it approximates the same integral
# $\frac{1}{\delta_{\mathrm{ref}}} \int \alpha \sigma \, dt$ along the chord, so training with 24
# samples and evaluating with 64 mean the same pixel, up to the sum's discretisation. For a ray
# crossing a 5 cm slab of full occupancy, the paper's sum (OM) and the book's pixel, the same sum
# clipped at one:

# %%
L, dt_ref = 0.72, 0.72 / 64
for M in (16, 24, 64, 256):
    t = (torch.arange(M) + 0.5) * (L / M)
    occ = ((t > 0.30) & (t < 0.35)).float()
    args = (occ[None], torch.where(occ > 0, torch.tensor(30.0), torch.tensor(-1.0))[None], torch.tensor([L / M]), dt_ref)
    print(f"M = {M:3d} samples: OM sum = {render_om(*args).item():.2f}, clipped pixel = {render_om_clip(*args).item():.2f}")

# %% [markdown]
# OM's sum says 4 to 5 for a slab of full occupancy (5 cm over a spacing of 1.125 cm is 4.4;
# each $M$ counts the whole samples that fall inside the slab, hence the scatter): to give a
# white pixel, the paper's model must hold its occupancy at one over the number of samples the
# body spans on *that* ray. But the virtual frame makes one camera many cameras, so each point of
# the body is seen along many rays of different lengths through it, and no solid body sums to one
# along all of them (for a ball of radius $R$ the occupancy that does is
# $o(\rho) = \delta_{\mathrm{ref}} / (\pi \sqrt{R^2 - \rho^2})$ at distance $\rho$ from its centre,
# piled up at its surface). OM's body is therefore hollow and blurred, and its silhouette edge
# pays for it.
#
# The book clips the pixel at one (`ffksm_lite.selfmodel.render.render_om_clip`; the README's decision
# "The book's pixel: OM clipped at one"):
#
# $$\hat{p}_{ij} = \min(1, s_{ij}),$$
#
# with $s_{ij}$ OM's sum above. Any field that reaches one on the body's rays and is zero off them
# is then exact, a solid body among them. Backward, the clip passes the loss's gradient
# $g = \partial \mathcal{L} / \partial \hat{p}$ on to $s$ wherever $s < 1$ or $g > 0$, and
# blocks it only where a step would raise a pixel already at one ($s \ge 1$, $g \le 0$); so a
# background pixel that overshoots is still pushed down (a plain clamp, whose gradient is zero
# wherever $s > 1$, would leave it there). Against binary masks this is the straight-through
# gradient. The model is the paper's; only the pixel it is held to changes. The ablation table at
# the end of the training section measures what it buys; chapter 4 trains all four renderers side
# by side.

# %% [markdown]
# ## Training
#
# Each step draws 32 training images and 64 rays from each, 5% of them starting on the
# silhouette (silhouettes cover only 2 to 4% of a frame; the share was first chosen on test-split
# scores, and is chosen again on validation images below, over three seeds) and 25%
# within 2 pixels of its edge, on either side (where a sharp model and a blurred one differ). The
# paper's two tricks are on: the first 200 steps draw rays from the central 50x50 crop only, and
# a model still predicting only black at step 500 (halfway, in shorter runs) is restarted from a
# new seed. Checkpoints are written every 500 steps (and at least every 5 minutes); re-running
# this cell resumes.
#
# The loss is the paper's mean squared error between the predicted and the binary image,
#
# $$\mathcal{L} = \frac{1}{W \times H} \sum_{i=1}^{W} \sum_{j=1}^{H} (\mathrm{Pred}_{ij} - \mathrm{GT}_{ij})^2,$$
#
# taken by `ffksm_lite.selfmodel.train.train` over the step's rays rather than over one whole image: with
# $\mathcal{R}$ the 32 x 64 drawn pairs of an image $n$ and a pixel $(i, j)$, each ray
# rendered with 24 stratified samples,
#
# $$\mathcal{L} = \frac{1}{\lvert \mathcal{R} \rvert} \sum_{(n, i, j) \in \mathcal{R}} (\hat{p}_{nij} - \mathrm{GT}_{nij})^2,$$
#
# where $\hat{p}$ is the clipped pixel above (the renderer's pixel, with another renderer) and
# GT the segmented mask of chapter 2 (0 or 1). Validation and test scores
# (`ffksm_lite.selfmodel.train.evaluate_mse`, `ffksm_lite.selfmodel.evaluate.evaluate_model`) are the paper's
# per-image $\mathcal{L}$ over all 100 x 100 pixels, rendered with 64 midpoint samples.

# %%
cfg = TrainConfig(steps=P.training.steps, eval_every=max(P.training.steps // 8, 50), eval_images=P.training.val_images)
losses = []
sm = train(ds, run / "train_arm2", cfg, callback=lambda step, loss: losses.append(loss))

# %%
history = json.loads((run / "train_arm2" / "metrics.json").read_text())["history"]
fig, ax = plt.subplots(1, 2, figsize=(11, 3.2))
if losses:
    ax[0].plot(np.convolve(losses, np.ones(25) / 25, mode="valid"))
ax[0].set(xlabel="step", ylabel="training loss (ray MSE, smoothed)", yscale="log")
ax[1].plot([h["train_s"] / 60 for h in history], [h["val_mse"] for h in history], "o-")
ax[1].set(
    xlabel="training minutes (evaluation excluded)", ylabel=f"validation MSE ({cfg.eval_images} images, 64 samples)", yscale="log"
)
fig.tight_layout()
restarts = json.loads((run / "train_arm2" / "metrics.json").read_text())["restarts"]
print(f"restarts after an all-black model: {restarts}")

# %% [markdown]
# **Figure 3.2.** Training of the chapter's model. Left: the training loss (the MSE over each
# step's batch of rays, a 25-step moving average) against the step, on a log scale; it covers
# only the steps this kernel ran, and is empty when the run was resumed from a finished
# checkpoint. Right: the validation MSE per pixel (whole images rendered with 64 samples per ray,
# against the segmented masks) against training minutes, evaluation time left out, on a log
# scale. Look for the loss falling steadily, without a plateau at the all-black image's error.

# %% [markdown]
# ## The book's recipe, one change at a time
#
# How the recipe was chosen: each change trained from the same seed on the paper-scale Arm 2
# data (8,000 training images) for 3,500 steps, and scored on **validation** poses only (the test
# poses never chose anything): per-pixel MSE against the simulator's exact masks and against the
# segmented ones, and the voxel IoU of the 3D body (its occupancy threshold chosen on other
# validation poses). These come from `benchmarks/recipe_ablation.py`, run on this machine type
# and saved with its provenance; the table reads its file and is not re-measured here (it takes
# an hour). Seeds differ where a run restarted after an all-black start, so differences of a few
# percent are within one seed's noise.

# %%
ablation_file = repository_root() / "benchmarks" / "results" / "recipe_ablation.json"
ablation = json.loads(ablation_file.read_text())["results"] if ablation_file.exists() else {}
print(f"{'variant':32s} {'what it changes':72s} {'min':>5s} {'exact MSE':>9s} {'segm. MSE':>9s} {'voxel IoU':>9s}")
for r in sorted(ablation.values(), key=lambda r: -r["exact_mse"]["mean"]):
    print(
        f"{r['variant']:32s} {r['changes'][:72]:72s} {r['train_minutes']:5.1f} {r['exact_mse']['mean']:9.5f} "
        f"{r['segmented_mse']['mean']:9.5f} {r['voxel_iou']['mean']:9.3f}"
    )
if ablation:
    fig, ax = plt.subplots(figsize=(7, 3))
    rows = sorted(ablation.values(), key=lambda r: -r["exact_mse"]["mean"])
    ax.barh([r["variant"] for r in rows], [r["exact_mse"]["mean"] for r in rows], color="C0")
    ax.axvline(0.0046, color="g", ls=":", label="0.0046 (the paper's figure)")
    ax.set(xlabel="validation MSE against exact masks (3,500 steps)")
    ax.legend(fontsize=8)
    fig.tight_layout()

# %% [markdown]
# **Figure 3.3.** The recipe ablation read from `benchmarks/recipe_ablation.json` (drawn only
# when that file exists): one horizontal bar per variant, its validation MSE per pixel against
# the simulator's exact masks after 3,500 steps on the paper-scale Arm 2 data, the best variant
# at the top; the green dotted line is the paper's Arm 2 test MSE, 0.0046 (its Fig. 5). Compare the variants with
# the pixel clipped at one (names starting `om_clip`) with the paper's OM (`base`).

# %% [markdown]
# ### The silhouette share, chosen again on validation images
#
# The book's recipe with 0%, 5% (the shipped models') and 15% of each image's rays started on
# the silhouette, everything else the same: 3,500 steps from the same seed on the Arm 2 data the
# shipped model learns from (`data/cache/arm2_n12000_s0_w2`), scored on validation images as the
# table above (`benchmarks/recipe_ablation.py --out benchmarks/results/silhouette_share.json`,
# one seed each; a run that restarted after an all-black start went on from another seed).

# %%
share_file = repository_root() / "benchmarks" / "results" / "silhouette_share.json"
share = json.loads(share_file.read_text())["results"] if share_file.exists() else {}
default_share = TrainConfig().silhouette_fraction
by_share = {}
for r in share.values():
    by_share.setdefault(r["train_overrides"].get("silhouette_fraction", default_share), []).append(r)
for frac, runs in sorted(by_share.items()):
    runs = sorted(runs, key=lambda r: r.get("seed", 0))
    exact = [r["exact_mse"]["mean"] for r in runs]
    print(
        f"{100 * frac:3.0f}% on the silhouette, {len(runs)} seed(s): validation MSE (exact masks) mean {np.mean(exact):.5f} "
        f"(seeds {', '.join(f'{e:.5f}' for e in exact)}); segmented {np.mean([r['segmented_mse']['mean'] for r in runs]):.5f}; "
        f"voxel IoU {np.mean([r['voxel_iou']['mean'] for r in runs]):.3f}; restarts {[r['restarts'] for r in runs]}"
    )
if by_share:
    best = min(by_share, key=lambda f: np.mean([r["exact_mse"]["mean"] for r in by_share[f]]))
    print(f"lowest mean validation MSE (exact masks): {100 * best:.0f}%")

# %% [markdown]
# One seed was not enough to choose: from seed 0 alone, no silhouette rays looked best, and the
# same 5% recipe moved by more than that difference from one seed to the next. Over three seeds
# (0% and 5%; 15% from seed 0 only, the highest) the two shares' mean validation MSEs lie closer
# together than the seeds of either do, and the 3D body's voxel IoU is higher with 5% in every seed
# pair but the first, where they tie (the figures above). The 5% the shipped models were trained
# with stays: on validation images it is as good in 2D and better in 3D.

# %% [markdown]
# ## What the paper's two tricks do
#
# The same training, shorter, without the restart, with and without the central-crop start, over
# a few seeds. A run "collapsed" when its rendered validation images are all below the black
# threshold: raw density negative everywhere, where ReLU passes no gradient, so it never
# recovers. The restart trick is exactly "give up on this seed and take the next one", so a
# collapsed seed here is a restart there.

# %%
rows = []
val_idx = ds.indices("val")[: min(8, P.training.val_images)]
for crop_steps in (200, 0):
    for seed in range(P.training.ablation_seeds):
        c = TrainConfig(
            steps=P.training.ablation_steps,
            crop_steps=min(crop_steps, P.training.ablation_steps // 2),
            restart_check_step=0,
            seed=seed,
            eval_every=P.training.ablation_steps,
            eval_images=min(16, P.training.val_images),
        )
        m = train(ds, run / "tricks" / f"crop{crop_steps}_seed{seed}", c, progress=False)
        with torch.no_grad():
            peak = float(m.render_images(ds.angles_deg[val_idx]).max())
        val_mse = json.loads((run / "tricks" / f"crop{crop_steps}_seed{seed}" / "metrics.json").read_text())["history"][-1][
            "val_mse"
        ]
        rows.append(
            {"crop_steps": c.crop_steps, "seed": seed, "peak": peak, "collapsed": peak < c.black_threshold, "val_mse": val_mse}
        )
print(f"{P.training.ablation_steps} steps each, no restart:")
for r in rows:
    print(
        f"  crop start {r['crop_steps']:3d} steps, seed {r['seed']}: peak pixel {r['peak']:.3f}, "
        f"{'COLLAPSED' if r['collapsed'] else 'learning '}  val MSE {r['val_mse']:.4f}"
    )

# %% [markdown]
# ## Predicted and true silhouettes, and the baselines
#
# The paper's protocol on held-out test poses: per-pixel MSE against the binary image, for the
# self-model (OM) and two baselines, Random Selection (a random training image) and Nearest
# Neighbour (the training image with the nearest joint angles).

# %%
ev = evaluate_model(sm, ds, ds, n_images=P.training.test_images)
s = ev.summary()
for k in ("OM", "NN", "RS", "black"):  # "OM": the self-model, whichever renderer it was trained with
    print(f"{k:5s} test MSE {s[k]['mean']:.4f} +- {s[k]['sd']:.4f}  ({s[k]['n']} images)")
print(f"self-model / NN = {s['OM_over_NN']:.2f};  silhouette IoU of the self-model (threshold 0.5): {s['OM_iou']['mean']:.3f}")
test_idx = ds.indices("test")[: P.training.test_images]
show = np.arange(min(6, len(test_idx)))
fig = plots.show_images(
    [*np.clip(ev.predictions[show], 0, 1), *ds.body_mask[test_idx[show]]],
    [f"model {np.round(ds.angles_deg[test_idx[i]]).astype(int)}" for i in show] + ["truth"] * len(show),
    ncols=len(show),
    size=2.0,
    cmap="gray",
)
scale = (
    f"{profile}, {len(ds.indices('train'))} train images, {P.training.steps} steps in {history[-1]['train_s'] / 60:.1f} min, "
    f"{s['OM']['n']} test-split images"
)
claims.check("ch3_om_over_black", s["OM"]["mean"] / s["black"]["mean"], scale=scale)
claims.check("ch3_om_over_nn", s["OM_over_NN"], scale=scale)
claims.check("ch3_om_mse_exact", s["exact"]["OM"]["mean"], "", scale)
claims.check(
    "ch3_collapses",
    sum(r["collapsed"] for r in rows),
    f"of {len(rows)} short runs",
    f"{profile}, {P.training.ablation_steps} steps each",
)
save_metrics(
    run,
    "03_self_model",
    {
        "profile": profile,
        "steps": P.training.steps,
        "train_minutes": history[-1]["train_s"] / 60,
        "restarts": restarts,
        "train_images": int(len(ds.indices("train"))),
        "tricks_ablation": rows,
        **s,
    },
    claims,
)

# %% [markdown]
# **Figure 3.4.** Up to six held-out test poses: the top row is the self-model's rendered silhouette
# (64 samples per ray, shown clipped to [0, 1]; the title gives the joint angles A0 to A3 in
# degrees), the bottom row the segmented mask of the same frame that it is scored against (white:
# robot). Look at the silhouettes' edges and at the thin parts of the arm, where a blurred
# model and the truth differ most.

# %% [markdown]
# ## The claim
#
# The self-model predicts unseen poses better than copying the nearest training pose (the
# paper's Fig. 5), and it does not sit at the all-black image. These are this chapter's floors,
# asserted at every scale; the shipped model's figure at the paper's scale, against its target,
# is chapter 5's. The test split is the paper's protocol: a random split of one babbling run, so no
# test pose repeats a training command.

# %%
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** A pixel is a Riemann sum over the samples of its ray,
#    scaled by their spacing, so that 16 samples and 64 mean the same pixel. Predict how far apart
#    the two renderings of the same test poses are (the mean absolute pixel difference), then run
#    the cell below. *Hint:* the field is smooth at the scale of the training's 24 samples per ray;
#    what does a coarser sum miss at the silhouette's edge?
# 2. **Implement a variant.** Write the paper's OM pixel for one ray by hand: take the model's
#    visibility and raw density at the 64 sample points of one ray (`sm.model(X_virtual, a23)`),
#    apply $\sigma = 1 - e^{-\mathrm{ReLU}(B)}$, sum $\sigma \cdot v$, and compare with
#    `ffksm_lite.selfmodel.render.render_om`. *Hint:* the spacing factor is one at 64 samples.
# 3. **Explain a failure.** Figure 3.4's runs without the restart trick sometimes stay black.
#    Why does a model whose raw density is negative everywhere get no gradient to escape, and why
#    does the central crop help? *Hint:* the derivative of $\mathrm{ReLU}$ below zero.

# %%
few = ds.angles_deg[ds.indices("test")[:2]]
coarse, fine = (sm.render_images(few, n).detach().cpu().numpy() for n in (16, 64))
print(f"mean |16 samples - 64 samples| per pixel: {np.abs(coarse - fine).mean():.5f}; largest {np.abs(coarse - fine).max():.3f}")
