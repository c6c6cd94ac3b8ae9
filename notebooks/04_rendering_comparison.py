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
# # 4. Why not NeRF's renderer? OM against VR and VR+AT, and OM clipped
#
# *Paper: Methods "Comparative Study with NeRF Rendering", Extended Data Fig. 2.*
#
# The self-model renders a pixel as the plain sum of visibility x density along its ray (OM,
# chapter 3). The paper compares it with two renderers taken from NeRF, both using the density
# output alone (the book's reading of a text that is ambiguous here; the equations are below,
# before the training):
#
# * **VR**, volume rendering without transmittance: the pixel is the sum of the densities along
#   the ray;
# * **VR+AT**, NeRF's compositing with accumulated transmittance: each sample's opacity is
#   weighted by the probability that the ray reaches it, and the pixel never exceeds one.
#
# The paper reports that both produce only black images. A fourth renderer is the book's own:
#
# * **OM clipped**, OM whose pixel stops at one (its gradient still lowers a background pixel that
#   overshoots). OM asks the occupancy to sum to exactly one along *every* ray through the body,
#   from every viewpoint the first two joints give; no solid body does that (the field that does
#   it for a ball is a shell piled up at its surface), so OM learns a hollow, blurred body.
#   Clipped, a solid body is an exact answer. Chapter 3's ablation table measures what that buys;
#   the book trains with it by default.
#
# Here the four are trained with the same budget, data, seed and tricks, and scored on the same
# test poses (the end of the chapter says what the book finds: not the paper's result).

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
from ffksm_lite.selfmodel.evaluate import evaluate_model
from ffksm_lite.selfmodel.render import RENDERERS
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.viz import plots

P = get_profile(profile)


def _label(name: str) -> str:
    return {"om": "OM", "om_clip": "OM clipped", "vr": "VR", "vr_at": "VR+AT"}.get(name, name)


run = Path(run_dir)
ds = simulated_dataset("arm2", P.data.samples, run / "datasets")
print(f"{len(ds.indices('train'))} training images; {P.renderers.steps} steps per renderer")
for name, fn in RENDERERS.items():
    print(f"--- {name}: {fn.__doc__.splitlines()[0]}")

# %% [markdown]
# ## The four renderers
#
# Notation as in chapter 3: for the $M$ samples $k$ of one pixel's ray,
# $\sigma_k = 1 - \exp(-\mathrm{ReLU}(B_k))$ is the density (`ffksm_lite.selfmodel.model.density_from_raw`)
# and $\alpha_k$ the visibility (the paper's "Model Architecture" names; its section
# on NeRF rendering swaps them, writing $\alpha$ for density and $\sigma$ for visibility),
# $\delta$ the spacing of the ray's samples (its chord through the ball around J over $M$) and
# $\delta_{\mathrm{ref}}$ the paper's spacing, 64 samples across the ball's diameter. Every
# renderer (`ffksm_lite.selfmodel.render.RENDERERS`, which `ffksm_lite.selfmodel.train.train` picks from by name
# below) returns a black pixel for a ray that misses the ball.
#
# **OM** (`ffksm_lite.selfmodel.render.render_om`), the paper's
# $\mathrm{Pred}_{ij} = \sum_{k=1}^{M} \sigma_{ijk} \alpha_{ijk}$ as a Riemann sum in units of
# $\delta_{\mathrm{ref}}$, and **OM clipped** (`ffksm_lite.selfmodel.render.render_om_clip`), the book's:
#
# $$s = \frac{\delta}{\delta_{\mathrm{ref}}} \sum_{k=1}^{M} \alpha_k \sigma_k, \qquad \hat{p} = \min(1, s),$$
#
# the clip passing the loss's gradient on to $s$ wherever $s < 1$ or the step lowers $s$.
#
# **VR.** The paper writes, in its section's names (there $\alpha$ is density, $\sigma$
# visibility),
#
# $$\alpha_{ijk} = 1 - \exp(-\mathrm{ReLU}(\mathrm{raw}_{\mathrm{density},ijk})), \qquad \text{image pixel}_{ij} = \sum_{k=1}^{M} \sigma_{ijk} \alpha_{ijk}.$$
#
# Read literally, with the visibility in the product, that is OM itself. The paper introduces
# VR "questioning if a singular output—volume density—might suffice", so the book reads it as
# density alone (`ffksm_lite.selfmodel.render.render_vr`, the visibility output ignored; the README's
# decision "VR and VR+AT"):
#
# $$p^{\mathrm{VR}} = \frac{\delta}{\delta_{\mathrm{ref}}} \sum_{k=1}^{M} \sigma_k.$$
#
# **VR+AT.** The paper puts the sample spacing into the density,
#
# $$\alpha_{ijk} = 1 - \exp(-\mathrm{ReLU}(\mathrm{raw}_{\mathrm{density},ijk})\,(x_{\mathrm{vals},ij(k+1)} - x_{\mathrm{vals},ijk})\,\mathrm{ray\_d}_{ij}),$$
#
# names the transmittance $T(t)$, and then writes the pixel, "similar to the VR method", as the
# sum of visibility x density, without $T$. The book reads it as NeRF's compositing
# (`ffksm_lite.selfmodel.render.render_vr_at`, the visibility output ignored):
#
# $$\tilde{\sigma}_k = 1 - \exp\left(-\mathrm{ReLU}(B_k)\,\frac{\delta}{\delta_{\mathrm{ref}}}\right), \qquad T_k = \prod_{l=1}^{k-1} (1 - \tilde{\sigma}_l),
# \qquad p^{\mathrm{AT}} = \sum_{k=1}^{M} T_k \tilde{\sigma}_k = 1 - \prod_{k=1}^{M} (1 - \tilde{\sigma}_k).$$
#
# $\tilde{\sigma}_k$ is NeRF's alpha (the paper's $\alpha_{ijk}$ above); $T_k$, with $T_1 = 1$,
# is the probability that the ray reaches sample $k$ unstopped, and the paper's wording, from the
# camera through to the background, is $T_{M+1} = 1 - p^{\mathrm{AT}}$. Where the paper (and
# NeRF) multiply by the metric distance between consecutive samples times the norm of the ray's
# direction, the book uses the stratum width $\delta$ in units of $\delta_{\mathrm{ref}}$, the same
# for every sample of a ray, with no open-ended last interval: with 64 samples on a ray through
# J, $\tilde{\sigma}_k = \sigma_k$.
#
# ## Same budget, same seed
#
# Only the renderer differs. The restart trick applies to all four (a model still black at the
# check is re-initialised, at most three times); the number of restarts is part of the result.
# The check comes when the central-crop start ends (step 200; halfway in shorter runs), not at
# step 500 as in chapter 3: a VR run that collapses is black by then (in a book-scale run that
# checked at step 400, both VR renderers restarted twice, each time still at the black MSE at step 200), and
# every step before the check is lost with the seed.

# %%
results, predictions = {}, {}
for name in RENDERERS:
    cfg = TrainConfig(
        steps=P.renderers.steps,
        renderer=name,
        eval_every=max(P.renderers.steps // 4, 50),
        eval_images=min(8, P.training.val_images),
        restart_check_step=200,
    )
    folder = run / "renderers" / name
    sm = train(ds, folder, cfg)
    metrics = json.loads((folder / "metrics.json").read_text())
    ev = evaluate_model(sm, ds, ds, n_images=P.renderers.test_images)
    s = ev.summary()
    results[name] = {
        "mse": s["OM"],
        "iou": s["OM_iou"],
        "restarts": metrics["restarts"],
        "history": metrics["history"],
        "peak_pixel": float(ev.predictions.max()),
        "train_minutes": metrics["history"][-1]["train_s"] / 60,
    }
    predictions[name] = ev.predictions
baselines = {k: s[k] for k in ("NN", "RS", "black")}

# %%
for name, r in results.items():
    print(
        f"{name:8s} test MSE {r['mse']['mean']:.4f} +- {r['mse']['sd']:.4f}   IoU {r['iou']['mean']:.3f}   "
        f"brightest pixel {r['peak_pixel']:.2f}   restarts {r['restarts']}   {r['train_minutes']:.1f} min"
    )
for k, v in baselines.items():
    print(f"{k:6s} test MSE {v['mean']:.4f}")

# %%
test_idx = ds.indices("test")[: P.renderers.test_images]
show = np.arange(min(5, len(test_idx)))
images, titles = [], []
for name in RENDERERS:
    images += list(np.clip(predictions[name][show], 0, 1))
    titles += [_label(name)] * len(show)
images += list(ds.body_mask[test_idx[show]])
titles += ["truth"] * len(show)
fig = plots.show_images(images, titles, ncols=len(show), size=1.9, cmap="gray")

# %% [markdown]
# **Figure 4.1.** The same held-out test poses (up to five, one per column) rendered by the model
# trained with each renderer, one row each in the order OM, OM clipped, VR, VR+AT, with the
# segmented masks the models are scored against in the bottom row (white: robot; predictions
# rendered with 64 samples per ray and shown clipped to [0, 1]). The paper's Extended Data Fig. 2
# shows all-black VR and VR+AT rows; look for whether these rows are black here and for how sharp
# each row's edges are.

# %%
fig, ax = plt.subplots(figsize=(6, 3.2))
names = list(results) + list(baselines)
means = [results[n]["mse"]["mean"] for n in results] + [baselines[k]["mean"] for k in baselines]
sds = [results[n]["mse"]["sd"] for n in results] + [baselines[k]["sd"] for k in baselines]
colors = [f"C{i}" for i in range(len(results))] + ["grey", "grey", "k"]
ax.bar([_label(n) for n in names], means, yerr=sds, capsize=4, color=colors)
ax.set(ylabel="test MSE per pixel", title=f"same budget: {P.renderers.steps} steps ({profile} profile)")
fig.tight_layout()

# %% [markdown]
# **Figure 4.2.** Mean test MSE per pixel (against the segmented masks; error bars one standard
# deviation over the test images) of the four renderers trained with the same budget (coloured
# bars), beside the Nearest Neighbour and Random Selection baselines (grey) and the all-black
# image (black). A renderer that learnt nothing sits at the all-black bar; compare the four
# renderers with one another and with Nearest Neighbour.

# %% [markdown]
# ## What this shows
#
# A renderer "learnt nothing" if its brightest predicted pixel stays below the black threshold
# (0.05): its test MSE is then the all-black image's. The cell below says, from the numbers above,
# which renderers learnt something at this budget. Why they can differ: VR sums density alone, so
# a ray's pixel grows with the length of body it crosses and the model must thin its density out
# along long chords; VR+AT saturates at 1 and passes gradient only to samples in front of the
# first dense one. OM's visibility output scales each point's density, but it is a function of the
# point and of A2, A3 only, not of the ray, so it cannot make every ray through the body count
# exactly one: OM's sum must do it with a hollow field. VR+AT and clipped OM both saturate, so a
# solid body satisfies them, and both learn a sharper one (chapter 3's ablation table measures
# it at the paper's scale, on validation poses).
#
# **What the book finds.** The paper reports that VR and VR+AT give only black images. Under the
# book's training (rays batched across images, silhouette rays, the restart trick) that does not
# reproduce: in the first run of this chapter at book scale (2000 steps, one seed, before the book
# added clipped OM and edge rays) all three of the paper's renderers learnt the body and VR+AT
# reached the lowest test MSE; every renderer now trains with the edge rays too (the results page
# has the latest run's figures); at ci scale the order can differ. One seed cannot rank them, so
# the ranking is printed below and reported, not asserted. What is asserted is what the book's self-model needs: OM learns the
# body.

# %%
black = baselines["black"]["mean"]
for name, r in results.items():
    learnt = r["peak_pixel"] >= 0.05
    print(f"{name}: {'learnt something' if learnt else 'only black'} (MSE {r['mse']['mean']:.4f} vs black {black:.4f})")
ranking = sorted(results, key=lambda n: results[n]["mse"]["mean"])
print("lowest test MSE first: " + ", ".join(f"{n} {results[n]['mse']['mean']:.4f}" for n in ranking))
claims = ClaimChecks("04_rendering_comparison", profile)
scale = f"{profile}, one seed, {P.renderers.steps} steps each, {len(test_idx)} test-split images"
claims.check("ch4_om_over_black", results["om"]["mse"]["mean"] / black, scale=scale)
claims.check("ch4_vr_over_black", min(results["vr"]["mse"]["mean"], results["vr_at"]["mse"]["mean"]) / black, scale=scale)
claims.check("ch4_om_clip_over_om", results["om_clip"]["mse"]["mean"] / results["om"]["mse"]["mean"], scale=scale)
save_metrics(
    run,
    "04_rendering_comparison",
    {
        "profile": profile,
        "steps": P.renderers.steps,
        "test_images": int(len(test_idx)),
        "renderers": {k: {kk: vv for kk, vv in v.items() if kk != "history"} for k, v in results.items()},
        "baselines": baselines,
        "ranking": ranking,
    },
    claims,
)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** A ray crosses a solid slab: $k$ of its 64 samples have raw
#    density $B$, visibility 1. In closed form OM gives $k(1 - e^{-B})$ and VR+AT
#    $1 - e^{-kB}$. Predict, for $B = 0.5$ and $k$ from 1 to 16, which pixel reaches one first and
#    which keeps growing past one, then check against the renderers in the cell below.
#    *Hint:* only one of them is an opacity.
# 2. **Explain a failure.** VR has no visibility output. Why can a VR model not hide the parts of
#    the arm the camera does not see from some views, while OM can? *Hint:* what must hold along a
#    ray that passes behind the arm's body in one pose and through empty space in another?
# 3. **Implement a variant.** Train VR+AT with the clipped OM's edge rays off
#    (`TrainConfig(renderer="vr_at", edge_fraction=0.0, steps=...)`) and compare its test MSE with
#    this chapter's run. *Hint:* keep the steps and the seed, or the comparison says nothing.

# %%
import torch

from ffksm_lite.selfmodel.render import render_om, render_vr_at

B, M = 0.5, 64
for k in (1, 2, 4, 8, 16):
    raw = torch.full((1, M), -10.0)
    raw[0, :k] = B
    vis, dt = torch.ones(1, M), torch.ones(1)
    om, vr_at = render_om(vis, raw, dt, 1.0).item(), render_vr_at(vis, raw, dt, 1.0).item()
    print(
        f"k={k:2d}: OM {om:.3f} (closed form {k * (1 - np.exp(-B)):.3f}), VR+AT {vr_at:.3f} (closed form {1 - np.exp(-k * B):.3f})"
    )
