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
# *Paper: Methods, "Data Collection" (last paragraphs) and Extended Data Fig. 1.*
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

from ffksm_lite import viz
from ffksm_lite.claims import ClaimChecks
from ffksm_lite.collect import book_dataset
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile
from ffksm_lite.segment import SegmentConfig, mask_iou, segment_frames

P = get_profile(profile)
run = Path(run_dir)
ds = book_dataset("arm2", P.collect_samples, run / "datasets")
frames = ds.rgb[: P.iou_frames]
print(f"{len(frames)} frames of {ds.manifest['robot']['name']} scored against the exact masks")

# %% [markdown]
# ## The paper's rule, step by step
#
# First the literal rule: the plain median background.

# %%
literal = SegmentConfig(background="median")
bg_literal, body_literal, ee_literal = segment_frames(frames, literal)
i = int(np.argmax(ds.gt_ee[: len(frames)].sum(axis=(1, 2))))  # a frame where the end effector shows well
fig = viz.show_images(
    [frames[i], bg_literal, body_literal[i], ee_literal[i], viz.mask_comparison(body_literal[i], ds.gt_body[i])],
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
# ## A robust median
#
# The fix keeps the paper's thresholds and its median, but leaves out of each pixel's median the
# frames in which that pixel shows robot paint (black: every channel below 0.15; blue: within 0.4
# of pure blue). That is why the static base and turntable are left unpainted grey: painted black,
# they would be mistaken for the robot by the same rule. This is the default (`background =
# "median_unpainted"`); the literal rule stays available (`--background median`).

# %%
robust = SegmentConfig()
bg_robust, body_robust, ee_robust = segment_frames(frames, robust)
fig = viz.show_images(
    [
        bg_robust,
        body_robust[i],
        viz.mask_comparison(body_robust[i], ds.gt_body[i]),
        ee_robust[i],
        viz.mask_comparison(ee_robust[i], ds.gt_ee[i]),
    ],
    ["robust median background", "body mask", "body vs exact", "end-effector mask", "end effector vs exact"],
    ncols=5,
    size=2.6,
    cmap="gray",
)

# %% [markdown]
# ## Intersection over union against the exact masks
#
# Mean IoU per frame, for Arm 2 and for the damaged Arm 3 (same paint, bent forearm), and Arm 1
# (no blue end effector, so only its body is scored). The end-effector score counts the frames in
# which the end effector is visible in either mask.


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
    d = ds if name == "arm2" else book_dataset(name, P.iou_frames, run / "datasets")
    n = min(P.iou_frames, len(d))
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
claims = ClaimChecks("02_segmentation")
scale = f"{profile}, {P.iou_frames} frames"
for name in ("arm2", "arm3", "arm1"):
    robust_iou, literal_iou = table[(name, "median_unpainted")]["body IoU"], table[(name, "median")]["body IoU"]
    claims.check("seg_body_iou", robust_iou, name, scale)
    claims.check("seg_body_iou_literal", literal_iou, name, scale)
    claims.check("seg_literal_median_loss", robust_iou - literal_iou, name, scale)
for name in ("arm2", "arm3"):
    claims.check("seg_ee_iou", table[(name, "median_unpainted")]["end-effector IoU"], name, scale)
save_metrics(run, "02_segmentation", {"profile": profile, "frames_per_robot": P.iou_frames, "iou": rows}, claims)
print(claims.summary())
claims.assert_floors()
