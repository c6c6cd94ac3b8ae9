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
# # 2. Segmentation: from camera frames to binary silhouettes
#
# *Paper: Methods, "Data Collection and Input Preparation" (last paragraphs) and Extended Data Fig. 1.*
#
# The self-model is trained on binary images: robot = 1, background = 0. The paper gets them by
# colour segmentation:
#
# * pixel values are scaled to [0, 1];
# * the background is the per-pixel **median** over the video (the robot is the only thing moving);
# * the robot body is where a pixel differs from that background by more than **0.15** in the RGB
#   channels (we take the largest per-channel difference);
# * the blue end effector (Arms 2 and 3) is where the RGB distance to pure blue is below **0.4**;
# * images are 100x100.
#
# In simulation we can score this against pybullet's exact masks, which the paper could not.
# The exact "body" is what the pitch joint carries: the base and the turntable do not change in
# the image (the turntable is a cylinder turning about its own axis), so the median background
# absorbs them, and the self-model could not represent them anyway (its input frame X' moves
# with the first two joints; see chapter 3).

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
from ffksm_lite.collection.segment import SegmentConfig, mask_iou, segment_frames
from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.viz import plots

P = get_profile(profile)
run = Path(run_dir)
ds = simulated_dataset("arm2", P.data.samples, run / "datasets")
frames = ds.rgb[: P.data.iou_frames]
print(f"{len(frames)} frames of {ds.manifest['robot']['name']} scored against the exact masks")

# %% [markdown]
# ## The paper's rule, step by step
#
# The paper gives the rule in words: "A threshold of 0.15 in RGB channels was used to segment the
# robot body. For the blue end-effector on Robot Arms 2 and 3, a threshold of 0.4 was applied for
# pixel distance to the blue color", against a background "synthesized from these median values".
# `ffksm_lite.collection.segment.segment_frames` computes it on frames $I_n$ whose pixel values $I_{n,c}(p)$
# (pixel $p$, channel $c \in \{R, G, B\}$) are the 8-bit values divided by 255. The background is
# the per-pixel, per-channel median over a set $S$ of up to 500 frames spread evenly over the video
# (here over the frames this chapter scores; `ffksm_lite.collection.segment.median_background`):
#
# $$B_c(p) = \operatorname{median}_{n \in S} I_{n,c}(p).$$
#
# The body mask reads "a threshold of 0.15 in RGB channels" as the largest per-channel difference
# from the background (README, "The 0.15 threshold"; `ffksm_lite.collection.segment.segment_body`), and the
# end-effector mask takes the Euclidean distance to pure blue, with no background
# (`ffksm_lite.collection.segment.segment_ee`):
#
# $$M_n(p) = \left[ \max_{c} |I_{n,c}(p) - B_c(p)| > 0.15 \right],
# \qquad E_n(p) = \left[ \lVert I_n(p) - (0, 0, 1) \rVert_2 < 0.4 \right],$$
#
# where $[\cdot]$ is 1 where its condition holds. Both comparisons are strict and exact on the
# 8-bit values. First the literal rule: the plain median background.

# %%
literal = SegmentConfig(background="median")
bg_literal, body_literal, ee_literal = segment_frames(frames, literal)
i = int(np.argmax(ds.gt_ee[: len(frames)].sum(axis=(1, 2))))  # a frame where the end effector shows well
fig = plots.show_images(
    [frames[i], bg_literal, body_literal[i], ee_literal[i], plots.mask_comparison(body_literal[i], ds.gt_body[i])],
    [
        "raw frame",
        "median background",
        "body mask (> 0.15 from background)",
        "end effector (< 0.4 from blue)",
        "body vs exact: white both, red extra, blue missed",
    ],
    ncols=5,
    size=2.6,
    cmap="gray",
)

# %% [markdown]
# **Figure 2.1.** The literal rule on one Arm 2 frame (the one showing the most end effector), left
# to right: the raw RGB frame; the plain median background; the body mask (white where some channel
# differs from the background by more than 0.15); the end-effector mask (white within 0.4 of pure
# blue); and the body mask against the exact one (white in both, red only in the segmentation, blue
# only in the exact mask). Look at the dark smudge the median keeps above the turntable, and at the
# blue, missed pixels at the root of the arm in the last panel.

# %% [markdown]
# The median background contains a dark smudge around **J**, the point where the first two joint
# axes meet: the root of the upper arm is there in most frames, so the median takes the robot's
# colour and those pixels are lost from every silhouette (blue in the last panel). Where the robot
# loses pixels is easy to map:

# %%
missed = (ds.gt_body[: len(frames)] & ~body_literal).mean(axis=0)
fig, ax = plt.subplots(1, 2, figsize=(8, 3.5))
ax[0].imshow(bg_literal)
ax[0].set_title("plain median background")
im = ax[1].imshow(missed, cmap="magma")
ax[1].set_title("share of frames where a robot pixel is missed")
fig.colorbar(im, ax=ax[1])
for a in ax:
    a.axis("off")
fig.tight_layout()

# %% [markdown]
# **Figure 2.2.** Left: the plain median background again. Right: for every pixel, the share of the
# scored frames (colour bar, 0 to 1) in which the exact mask shows the robot there but the literal
# segmentation misses it. The misses gather in one small patch around J, where the root of the upper
# arm is in most frames and the median took the robot's colour; elsewhere the share is zero.

# %% [markdown]
# ## A robust median
#
# The fix keeps the paper's thresholds and its median, but leaves out of each pixel's median the
# frames in which that pixel shows robot paint (black: every channel below 0.15; blue: within 0.4
# of pure blue; `ffksm_lite.collection.segment.painted`). The background becomes
# (`ffksm_lite.collection.segment.median_unpainted_background`)
#
# $$B_c(p) = \operatorname{median} \{ I_{n,c}(p) \mid n \in S,\; \lnot P_n(p) \},
# \qquad P_n(p) = \left[ \max_{c} I_{n,c}(p) < 0.15 \right] \lor E_n(p),$$
#
# the same frames for the three channels of a pixel; a pixel that shows paint in more than 95% of
# $S$ keeps the plain median. The body and end-effector masks are those above. This is why the
# static base and turntable are left unpainted grey: painted black, they would be mistaken for the
# robot by the same rule. The robust median departs from the paper's rule as written (README,
# "Segmentation"); it is the default (`background = "median_unpainted"`), and the literal rule stays
# available (`--background median`).

# %%
robust = SegmentConfig()
bg_robust, body_robust, ee_robust = segment_frames(frames, robust)
fig = plots.show_images(
    [
        bg_robust,
        body_robust[i],
        plots.mask_comparison(body_robust[i], ds.gt_body[i]),
        ee_robust[i],
        plots.mask_comparison(ee_robust[i], ds.gt_ee[i]),
    ],
    ["robust median background", "body mask", "body vs exact", "end-effector mask", "end effector vs exact"],
    ncols=5,
    size=2.6,
    cmap="gray",
)

# %% [markdown]
# **Figure 2.3.** The same frame with the robust median, left to right: the robust median
# background; the body mask; the body mask against the exact one (white in both, red only in the
# segmentation, blue only in the exact mask); the end-effector mask; and the end-effector mask
# against the exact one, in the same colours. Compare with Figure 2.1: the smudge around J has left
# the background, and the body mask now covers the root of the arm, up to a few pixels at most.

# %% [markdown]
# ## Intersection over union against the exact masks
#
# Each frame's segmented mask $M$ is scored against the exact mask $T$ that pybullet renders for
# it (`ffksm_lite.collection.segment.mask_iou`):
#
# $$\mathrm{IoU}(M, T) = \frac{|M \cap T|}{|M \cup T|},$$
#
# counting pixels, with a frame in which both masks are empty scoring 1. The table gives the mean
# over frames and the 5th percentile, for Arm 2 and for the damaged Arm 3 (same paint, bent
# forearm), and Arm 1 (no blue end effector, so only its body is scored). The end-effector score
# counts the frames in which the end effector is visible in either mask.


# %%
def iou_row(name, ds_frames, gt_body, gt_ee, cfg):
    _, body, ee = segment_frames(ds_frames, cfg)
    seen = gt_ee.any(axis=(1, 2)) | ee.any(axis=(1, 2))
    ee_iou = float(mask_iou(ee[seen], gt_ee[seen]).mean()) if name != "arm1" else float("nan")
    return {
        "robot": name,
        "background": cfg.background,
        "body IoU": float(mask_iou(body, gt_body).mean()),
        "body IoU 5th pct": float(np.percentile(mask_iou(body, gt_body), 5)),
        "end-effector IoU": ee_iou,
    }


rows = []
for name in ("arm2", "arm3", "arm1"):
    d = ds if name == "arm2" else simulated_dataset(name, P.data.iou_frames, run / "datasets")
    n = min(P.data.iou_frames, len(d))
    for cfg in (literal, robust):
        rows.append(iou_row(name, d.rgb[:n], d.gt_body[:n], d.gt_ee[:n], cfg))

print(f"{'robot':6} {'background':18} {'body IoU':>9} {'5th pct':>8} {'EE IoU':>7}")
for r in rows:
    print(f"{r['robot']:6} {r['background']:18} {r['body IoU']:9.3f} {r['body IoU 5th pct']:8.3f} {r['end-effector IoU']:7.3f}")

# %% [markdown]
# ## The claim
#
# With the paper's thresholds, segmentation recovers the robot's silhouette: body IoU at least
# 0.95 and end-effector IoU at least 0.90 against the exact masks. It holds with the robust median;
# the literal median loses the pixels around J (its figure is printed above and asserted to be
# lower, so that a change that makes the difference vanish is noticed).

# %%
table = {(r["robot"], r["background"]): r for r in rows}
claims = ClaimChecks("02_segmentation", profile)
scale = f"{profile}, {P.data.iou_frames} frames"
for name in ("arm2", "arm3", "arm1"):
    robust_iou, literal_iou = table[(name, "median_unpainted")]["body IoU"], table[(name, "median")]["body IoU"]
    claims.check("seg_body_iou", robust_iou, name, scale)
    claims.check("seg_body_iou_literal", literal_iou, name, scale)
    claims.check("seg_literal_median_loss", robust_iou - literal_iou, name, scale)
for name in ("arm2", "arm3"):
    claims.check("seg_ee_iou", table[(name, "median_unpainted")]["end-effector IoU"], name, scale)
save_metrics(run, "02_segmentation", {"profile": profile, "frames_per_robot": P.data.iou_frames, "iou": rows}, claims)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** The body threshold is 0.15 (an RGB channel must differ
#    from the background by that much). Predict how the body IoU changes from 0.05 to 0.90 before
#    running the cell below, where it breaks, and which kind of error (pixels missed, pixels added)
#    grows at each end. *Hint:* the arm is nearly black and the floor a light grey: how far apart
#    are they in each channel?
# 2. **Implement a variant.** Replace the median background by the mean of the same frames
#    (`frames[::k].mean(axis=0)`) and segment with it (`segment_frames(frames, robust, background=...)`).
#    Predict first whether the IoU falls, and where in the image the error concentrates.
#    *Hint:* Figure 2.2 shows where the robot sits most often.
# 3. **Explain a failure.** The end-effector rule is a distance to pure blue. Why does an arm
#    painted in its own colours (chapter 10) lose its end effector, although its body segments well?
#    *Hint:* the body rule asks only for a difference from the background; the blue rule asks for one colour.

# %%
truth = ds.gt_body[: len(frames)][:20]
for threshold in (0.05, 0.15, 0.30, 0.60, 0.90):
    _, body_t, _ = segment_frames(frames[:20], SegmentConfig(body_threshold=threshold), background=bg_robust)
    missed, added = (truth & ~body_t).mean(), (body_t & ~truth).mean()
    print(
        f"body threshold {threshold:.2f}: IoU {mask_iou(body_t, truth).mean():.3f}, missed {missed:.4f}, added {added:.4f} of the pixels"
    )
