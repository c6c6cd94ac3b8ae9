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
# # 8. Noticing damage, and learning the new body
#
# *Paper: Results "Abnormality Detection and Damage Recovery", Fig. 4.*
#
# Mid-run, Arm 2's second link is bent by 30 degrees (the book's `arm3`). The robot keeps
# comparing what its self-model predicts it should see with what the camera sees; when the
# divergence jumps above what undamaged frames ever show, it has noticed. It then fine-tunes its
# self-model on a few post-damage samples, and plans with the new body.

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
from ffksm_lite.experiments import damage_experiment
from ffksm_lite.notebooks import save_metrics
from ffksm_lite.profiles import get_profile
from ffksm_lite.query import VolumeConfig, true_occupancy, volume_query
from ffksm_lite.robots import load_robot
from ffksm_lite.shipped import load_shipped
from ffksm_lite.train import load_checkpoint

P = get_profile(profile)
run = Path(run_dir)
res = damage_experiment(
    run / "damage",
    sizes=P.damage_sizes,
    steps=P.damage_steps,
    damaged_samples=P.damage_samples,
    stream_frames=P.damage_stream,
    spiral_points=P.spiral_points,
)

# %% [markdown]
# ## Detection
#
# The paper's divergence, the per-pixel MSE of the predicted silhouette against the camera's
# mask, scores every frame of a stream of undamaged then damaged frames; damage is declared at the
# first frame above the 99.5% quantile of that score on undamaged validation frames. A second
# score, the share of pixels where the prediction thresholded at 0.5 disagrees with the mask
# (blind to the soft edges every prediction has), is shown beside it, run only if it separates a
# selection set outside the stream better. It was added after the MSE missed the book's first
# AUC bar, so it is a labelled alternative, never the headline.

# %%
d, dsel = res.detection, res.detection_selected
fig, axes = plt.subplots(1, 2, figsize=(11, 3), sharex=True)
for ax, det, score in zip(axes, (d, dsel), (res.detection_score, res.selected_score), strict=True):
    ax.plot(res.stream_scores[score], ".-", lw=0.8)
    ax.axvline(det.damage_frame - 0.5, color="k", ls="--", label="link bent")
    ax.axhline(det.threshold, color="r", lw=0.8, label="threshold")
    ax.set(
        xlabel="frame",
        ylabel=f"score ({score})",
        yscale="log",
        title=("the paper's score" if det is d else "selected on the selection set") + f": AUC {det.auc:.3f}",
    )
axes[0].legend()
fig.tight_layout()
print(
    "selection-set AUC: " + ", ".join(f"{k} {v:.3f}" for k, v in res.selection_auc.items()) + f"; selected: {res.selected_score}"
)
print("stream AUC: " + ", ".join(f"{k} {v:.3f}" for k, v in res.stream_auc_by_score.items()))
for name, det in (("per-pixel MSE (the paper's)", d), (f"selected ({res.selected_score})", dsel)):
    print(
        f"{name}: detected {det.delay_frames} frames after the damage; {det.false_alarms_before} false alarms before it; "
        f"ROC AUC {det.auc:.3f}"
    )

# %% [markdown]
# ## Recovery (Fig. 4B): divergence on held-out damaged frames while fine-tuning

# %%
fig, ax = plt.subplots(figsize=(7, 3.2))
for n, r in res.recovery.items():
    ax.plot([h["step"] for h in r.curve], [h["val_mse"] for h in r.curve], "o-", label=f"{n} samples")
ax.axhline(res.undamaged_mse, color="k", ls=":", label="undamaged model on undamaged arm")
ax.axhline(res.pre_damage_model_on_damaged_mse, color="r", ls=":", label="before fine-tuning")
ax.set(xlabel="fine-tuning step", ylabel="divergence", yscale="log")
ax.legend(fontsize=7)
fig.tight_layout()
for n, r in res.recovery.items():
    print(
        f"{n:6d} samples: test MSE on the damaged arm {r.test_mse:.4f} = {r.ratio_to_undamaged:.2f} x the undamaged level "
        f"({res.undamaged_mse:.4f}); before fine-tuning {res.pre_damage_model_on_damaged_mse:.4f}"
    )

# %% [markdown]
# ## Fig. 4C: the believed body over the damaged one, before and after

# %%
arm3 = load_robot("arm3")
before_sm, meta = load_shipped("arm2_body")
largest = max(res.recovery)
after_sm = load_checkpoint(res.recovery[largest].run_dir)
pose = np.array([20.0, 30.0, 40.0, -30.0])
threshold = meta["occupancy_threshold"]["chosen"]
fig = plt.figure(figsize=(9, 4))
for k, (label, sm) in enumerate((("before", before_sm), (f"after ({largest} samples)", after_sm))):
    v = volume_query(sm, pose, VolumeConfig(threshold=threshold))
    truth = true_occupancy(RobotBody(arm3), v.points_world, pose, arm3.moving_links)
    viz.morphology_3d(fig.add_subplot(1, 2, k + 1, projection="3d"), v.occupied_points(), v.points_world[truth], label)
fig.tight_layout()

# %% [markdown]
# ## Planning again: the spiral on the damaged arm

# %%
before, after = res.spiral_before, res.spiral_after
fig = plt.figure(figsize=(5, 4))
ax = fig.add_subplot(projection="3d")
ax.plot(*before.targets_world_m.T, "k-", lw=1, label="target")
ax.plot(*before.true_world_m.T, "r-", lw=1, label="old end-effector model")
ax.plot(*after.true_world_m.T, "g-", lw=1, label=f"fine-tuned ({res.ee_finetune_samples} samples)")
ax.legend(fontsize=7)
for k, sp in (("before", before), ("after", after)):
    print(
        f"spiral on the damaged arm, {k} recovery: true error median {sp.true_error_mm.median:.1f} mm, "
        f"90th percentile {sp.true_error_mm.p90:.1f} mm"
    )
summary = res.to_dict()
summary["recovery"] = {n: {k: v for k, v in r.items() if k != "curve"} for n, r in summary["recovery"].items()}

# %% [markdown]
# ## The claims
#
# The damage is detected with the paper's score; its ROC AUC is held to a floor of 0.5 (better
# than chance) and reported against the 0.99 target, with the selected score's beside it;
# fine-tuning on the largest sample count lowers the divergence below the pre-damage model's; the
# recovered end-effector model follows the spiral on the damaged arm better than the old one.

# %%
claims = ClaimChecks("08_damage_recovery")
stream_scale = f"{profile}, {P.damage_stream} + {P.damage_stream} stream frames"
claims.check("damage_detected", d.detected_frame is not None, "per-pixel MSE", stream_scale)
claims.check("damage_auc_mse", d.auc, scale=stream_scale)
claims.check("damage_auc_selected", dsel.auc, res.selected_score, stream_scale)
claims.check(
    "damage_recovery_vs_pre",
    res.recovery[largest].test_mse / res.pre_damage_model_on_damaged_mse,
    f"{largest} samples",
    f"{profile}, {P.damage_steps} steps",
)
for n, r in res.recovery.items():
    claims.check(
        "damage_recovery_ratio" if n == 100 else "damage_recovery_ratio_n",
        r.ratio_to_undamaged,
        f"{n} samples",
        f"{profile}, {P.damage_steps} steps",
    )
claims.check(
    "damage_spiral_after_over_before",
    after.true_error_mm.median / before.true_error_mm.median,
    f"end-effector model fine-tuned on {res.ee_finetune_samples} samples",
    f"{profile}, {P.spiral_points} points",
)
save_metrics(run, "08_damage_recovery", {"profile": profile, **summary}, claims)
print(claims.summary())
claims.assert_floors()
