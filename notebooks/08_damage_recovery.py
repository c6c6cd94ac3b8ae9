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
# *Paper: Results "Abnormality Detection and Damage Recovery", Fig. 4; Fig. 6C (Robot Arm 3).*
#
# The damage is Arm 2 with its second link bent (the book's `arm3`). The paper 3D-prints a bent
# link for its real arm and gives no angle; the book bends the forearm (A2 to A3, length
# $L_2 = 0.12$ m) by $\beta = 30$ degrees at mid-length (`ffksm_lite.robot.arms.make_arm`): the
# proximal half stays straight and the distal half turns by $\beta$ about the link's $x$ axis, so
# in the forearm's frame the joint A3 moves from $(0, 0, L_2)$ to
#
# $$p_{A_3} = \left(0,\ -\frac{L_2}{2}\sin\beta,\ \frac{L_2}{2}(1 + \cos\beta)\right), \qquad R_{A_3} = R_x(\beta),$$
#
# a shift of $L_2 \sin(\beta/2) \approx 3.1$ cm, and the wrist and end effector beyond it lean by
# $\beta$ as well.
#
# The robot keeps comparing the silhouette its self-model predicts for the measured joint angles
# with the one its camera segments; when that divergence rises above what undamaged frames show,
# it has noticed. It then fine-tunes its self-model on a few post-damage samples, and plans with
# the new body. `ffksm_lite.tasks.damage.damage_experiment` (the cell after the parameters) does
# it all in the simulator: it collects fresh undamaged Arm 2 frames and a dataset of the bent arm,
# scores a stream of undamaged then bent frames, fine-tunes the shipped Arm 2 models on the bent
# arm's frames, and runs the spiral on the bent arm before and after. It prints warnings that the
# robot differs from the models' training data (trained on 'arm2', this is 'arm3'): expected here,
# since using Arm 2's models on the bent arm is the experiment, and asked for (`allow_mismatch`).
#
# The paper stops there; its robot never says what broke. The second half of the chapter does
# what a kinematic self-model allows: it names the damaged link over a whole family of damaged
# arms and estimates the damage, then runs detection, localisation and repair online on the
# stream, and repairs the model from ten frames with a three-parameter correction and a short
# fine-tuning through it, measured against the paper's fine-tuning on the same samples.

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
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.body import RobotBody
from ffksm_lite.selfmodel.checkpoint import load_checkpoint
from ffksm_lite.selfmodel.query import VolumeConfig, true_occupancy, volume_query
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.damage import damage_experiment
from ffksm_lite.tasks.detection import alarms
from ffksm_lite.viz import plots

P = get_profile(profile)
run = Path(run_dir)
res = damage_experiment(run / "damage", P.damage)

# %% [markdown]
# ## Detection
#
# `ffksm_lite.tasks.detection.frame_scores` scores a frame, joint angles $A$ and segmented mask $M$ of
# $H \times W$ pixels, against the silhouette $\hat{I}(A)$ that the shipped Arm 2 body model
# renders for those angles (`SelfModel.render_images`: 64 samples per ray, coarse to fine, with the
# model's own renderer, clipped OM; chapter 3). The paper names this divergence without a formula;
# the book reads it as the per-pixel MSE with which the paper scores its models (Fig. 5):
#
# $$D_{\mathrm{mse}}(A, M) = \frac{1}{HW} \sum_{i=1}^{H} \sum_{j=1}^{W} \left(\hat{I}_{ij}(A) - M_{ij}\right)^2 .$$
#
# The second score is the share of pixels where the prediction, thresholded at 0.5, disagrees
# with the mask (blind to the soft edges every prediction has):
#
# $$D_{\mathrm{wrong}}(A, M) = \frac{1}{HW} \sum_{i,j} \mathbf{1}\left[\, (\hat{I}_{ij}(A) > 0.5) \ne (M_{ij} > 0.5) \,\right].$$
#
# Every frame the detection sees is commanded off the babbling grid, so none is a pose the shipped
# model trained on, and it uses three sets of frames that share none
# (`ffksm_lite.tasks.damage.DetectionSets`). A fresh Arm 2 collection of $3n$ off-grid poses gives
# the *threshold set* (its first $n$ frames, scores $D^{\mathrm{thr}}_v$), the undamaged half of a
# *selection set* (the next $n$) and the undamaged half of the *stream* (the last $n$); the stream
# goes on with $n$ frames of the bent arm from an off-grid collection of its own, so the link is
# bent at frame $t_d = n$ (frames counted from 0; $D_t$ is the score of frame $t$).
# `ffksm_lite.tasks.detection.detect` raises an alarm at frame $t$ when it and the $k - 1$ frames
# before it all score above the threshold (`ffksm_lite.tasks.detection.alarms`); alarms before $t_d$
# are false alarms:
#
# $$\tau = Q_{0.995}\left(D_1^{\mathrm{thr}}, \dots, D_n^{\mathrm{thr}}\right), \qquad
# a_t = \mathbf{1}\left[ D_{t-k+1} > \tau, \dots, D_t > \tau \right], \qquad
# t^{*} = \min\{ t \ge t_d \mid a_t \}, \qquad F = \sum_{t < t_d} a_t ,$$
#
# with $Q_{0.995}$ numpy's linearly interpolated quantile (for $n \le 201$ it lies between the two
# largest threshold-set scores); the delay printed is $t^{*} - t_d$. An alarm that every frame
# raises would find any damage at once, so the damage counts as **detected** only when both hold:
# the first alarm comes within $\Delta$ frames of it and the undamaged frames raised at most a share
# $f$ of false alarms,
#
# $$t^{*} - t_d \le \Delta \quad \text{and} \quad F / n \le f \qquad (\Delta = 5,\ f = 0.02:
# \text{ the profile's } \texttt{damage.detect\_within\_frames},\ \texttt{damage.max\_false\_alarm\_share}).$$
#
# The persistence $k$ is what a bent link allows and a badly rendered pose does not: the bend stays
# in every frame after it, while the stream's undamaged poses are fresh draws, so a lone frame over
# $\tau$ is more often a pose the model renders poorly than a damage. Each detector's $k$ is the
# smallest of `P.damage.alarm_persistence` (1, 2, 3) under which the damage is detected in the
# *selection stream*, the selection set's undamaged frames followed by its bent ones
# (`ffksm_lite.tasks.detection.choose_persistence`); the stream never chooses it. (Alarms at single
# frames, $k = 1$, were the book's first rule; its first book run of the off-grid stream raised 5
# false alarms in 100 undamaged frames, and the persistence was added after that run.)
#
# The chapter reports the verdict and the false-alarm share beside it, and asserts neither (at ci
# scale the stream's 20 undamaged frames cannot even show a 2% share: one alarm is 5%; the results
# page gives the book's figures). How well a score separates the
# two halves of the stream, whatever the threshold, is the ROC AUC (`ffksm_lite.tasks.detection.roc_auc`,
# the Mann-Whitney statistic, computed from ranks with ties averaged; here $n_{-} = n_{+} = n$):
#
# $$\mathrm{AUC} = \frac{1}{n_{-} n_{+}} \sum_{a \in \mathrm{bent}} \sum_{b \in \mathrm{undamaged}}
# \left( \mathbf{1}[D_a > D_b] + \tfrac{1}{2} \mathbf{1}[D_a = D_b] \right).$$
#
# The paper's score $D_{\mathrm{mse}}$ is the headline detector (left). The second detector (right)
# runs with whichever of $D_{\mathrm{mse}}$ and $D_{\mathrm{wrong}}$ has the larger AUC on a
# *selection set* outside the stream (its undamaged half against the last $n$ validation frames of
# the bent arm's babbling, which the fine-tuning below neither trains on nor scores its curves
# with), so it is $D_{\mathrm{mse}}$ again when that separates better. $D_{\mathrm{wrong}}$
# was added after the MSE missed the book's first AUC bar, so it is a labelled alternative, never
# the headline.

# %%
d, dsel = res.detection, res.detection_selected
fig, axes = plt.subplots(1, 2, figsize=(11, 3), sharex=True)
for ax, det, score in zip(axes, (d, dsel), (res.detection_score, res.selected_score), strict=True):
    ax.plot(res.stream_scores[score], ".-", lw=0.8)
    alarm = alarms(res.stream_scores[score], det.threshold, det.persistence_frames)
    ax.plot(
        np.flatnonzero(alarm), res.stream_scores[score][alarm], "rx", ms=5, label=f"alarm ({det.persistence_frames} in a row)"
    )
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
        f"{name}, alarms at {det.persistence_frames} frame(s) in a row over the threshold: first alarm "
        f"{det.delay_frames} frames after the damage; {det.false_alarms_before} false alarms of "
        f"{det.damage_frame} before it; detected: {det.detected}; ROC AUC {det.auc:.3f}"
    )
ov = res.stream_overlap
print(
    f"stream poses within {ov['tol_deg']} deg of a pose the model trained on: {ov['within_tol']} of {ov['n_test']} (nearest {ov['min_deg']:.1f} deg)"
)

# %% [markdown]
# **Figure 8.1.** The score of every frame of the detection stream (frame index across, score on a
# log scale up), left the paper's per-pixel MSE, right the score chosen on the selection set, each
# panel's title giving its ROC AUC on the stream; the dashed black line marks where the link is bent,
# the red line is the threshold, the 99.5% quantile of the score on the threshold set's undamaged
# frames, and red crosses are the frames that raise an alarm (the legend gives the run of frames
# over the threshold an alarm needs). Look for the bent-arm frames right of the dashed line standing
# above the red line, and for undamaged frames left of it that cross the line too: crosses there
# are false alarms, a lone point over the line without one is what the persistence silenced.

# %% [markdown]
# ## Recovery (Fig. 4B): divergence on held-out damaged frames while fine-tuning
#
# For each $N$ of `P.damage.sizes`, `ffksm_lite.selfmodel.train.train` with `init_from` (the shipped Arm 2
# body model's weights $\theta_0$) and `train_images=N` fine-tunes on the first $N$ training frames
# of the bent arm, with chapter 3's loss and recipe (its renderer, edge rays and central-crop start
# included): every step draws $B = 32$ of those frames at random and $R = 64$ rays from each, and
# Adam lowers
#
# $$\mathcal{L}(\theta) = \frac{1}{BR} \sum_{b=1}^{B} \sum_{r=1}^{R} \left(\hat{I}_{r}(A_b; \theta) - M_{b,r}\right)^2$$
#
# for $S$ = `P.damage.steps` steps, its learning rate warmed up over $\min(100, S/4)$ steps and
# then cosine-decayed from 0.001 to 0.00002, with no restart check. Each curve is the mean
# $D_{\mathrm{mse}}$ of the model being fine-tuned on the first `P.damage.eval_images` validation frames of
# the bent arm, every eighth of the run. The printed figure compares the mean divergence $\bar{D}$ on the test
# split of the bent arm's babbling (the stream's bent-arm frames are a collection of their own) with the
# undamaged model's on the undamaged stream frames:
#
# $$\rho_N = \frac{\bar{D}_{\mathrm{test}}^{\mathrm{bent}}(\theta_N)}{\bar{D}_{\mathrm{stream}}^{\mathrm{undamaged}}(\theta_0)} ,$$
#
# so $\rho_N = 1$ means the recovered model fits the bent arm as well as the old one fits the sound
# arm. The paper's plot shows 10, 100, 1,000 and 10,000 samples (the book's profile sets the sizes);
# its text calls the plot Fig. 4C, its caption Fig. 4B, which is followed here.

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
# **Figure 8.2.** Divergence (per-pixel MSE on held-out validation frames of the bent arm, log scale)
# against the fine-tuning step, one line per number of post-damage samples; the dotted black line is
# the undamaged model on undamaged frames, the dotted red line the same model on the bent arm before
# any fine-tuning. Look for how far each curve falls from the red level towards the black one, and
# how that depends on the number of samples.

# %% [markdown]
# ## Fig. 4C: the believed body over the damaged one, before and after
#
# Chapter 5's volume query (`ffksm_lite.selfmodel.query.volume_query`, the 100 x 100 x 64 samples of the
# camera's rays) at one pose, $A = (20, 30, 40, -30)$ degrees: a point is believed occupied where
# visibility times density exceeds the threshold $\tau_{\mathrm{occ}}$ shipped with the Arm 2 body
# model (the fine-tuned model keeps that model's renderer, so the same threshold applies to both).
# The truth is the set of those points inside the bent arm's moving links
# (`ffksm_lite.selfmodel.query.true_occupancy`).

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
    plots.morphology_3d(fig.add_subplot(1, 2, k + 1, projection="3d"), v.occupied_points(), v.points_world[truth], label)
fig.tight_layout()

# %% [markdown]
# **Figure 8.3.** The bent arm at joint angles (20, 30, 40, -30) degrees in two 3D panels (x, y, z
# in metres): black points are the query points inside the true bent arm, green points those the
# self-model believes occupied, left the shipped Arm 2 model before fine-tuning, right the model
# fine-tuned on the largest number of post-damage samples. Look at the green points beyond the bend:
# whether they follow the straight forearm the old model learned or the bent one.

# %% [markdown]
# ## Planning again: the spiral on the damaged arm
#
# Chapter 6's spiral and gradient IK, through two end-effector models
# (`ffksm_lite.tasks.spiral.run_spiral`): the shipped Arm 2 one, and that model fine-tuned on the
# bent arm's blue end-effector masks (`train` with `target="ee"`, on the largest $N$ of at most
# 1,000, for the same number of steps); both use the shipped end-effector threshold. Each solved
# joint trajectory is executed on the bent arm in the simulator, and the error at target $p^{*}_k$
# is the true end effector's distance from it,
#
# $$e_k = 1000 \, \lVert \mathrm{FK}_{\mathrm{bent}}(\tilde{A}_k) - p^{*}_k \rVert \ \mathrm{mm},$$
#
# with $\tilde{A}_k$ the joint angles the motors reached and $\mathrm{FK}_{\mathrm{bent}}$ the bent
# arm's forward kinematics to the centre of its end-effector block. (The end-effector model is
# fine-tuned from the old end-effector model, not from the recovered body model as the paper makes
# its first one; the paper does not say how its end-effector model recovers.)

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
# **Figure 8.4.** The spiral in 3D (world coordinates, metres): the target (black) and the paths the
# bent arm's true end effector took when its joint angles were solved through the old Arm 2
# end-effector model (red) and through that model fine-tuned on post-damage samples (green). Look
# for how closely each coloured path follows the black one.

# %% [markdown]
# ## Which link, and how much: the damage family
#
# The paper's robot notices that its body changed and fine-tunes the whole network; it never says
# what broke. A kinematic self-model can say more, because the body is a chain: a bent or shortened
# link moves everything beyond it and nothing before it. `ffksm_lite.robot.damage_family.damage_family`
# generates the family from the robot's description, so that an arm of your own gets the same one:
# every painted link that carries a joint (Arm 2's upper arm, forearm and wrist) bent at its far end
# in the plane its joint turns it in and out of that plane, by each angle of
# `P.diagnosis.family.bends_deg` with both signs, shortened by each length of
# `P.diagnosis.family.shortenings_m`, and one undamaged control. Each case is a description the
# simulator renders exactly (`damaged_robot` moves one joint's `<origin>` and parses the text again).
#
# **Localisation** (`ffksm_lite.tasks.localisation`). The self-model has no links, but the robot's
# own description, posed at the measured angles, says which link each pixel of the undamaged body
# belongs to (`SimBackend.link_labels`). A moved link also covers pixels the description leaves
# empty, so link $k$'s region $\Omega_k(A_t)$ is its labelled pixels and the empty ones within $g$
# pixels that lie nearest to it. For frame $t$ the region score is the per-pixel MSE over it,
#
# $$s_{t,k} = \frac{1}{|\Omega_k(A_t)|} \sum_{(i,j) \in \Omega_k(A_t)} \left(\hat{I}_{ij}(A_t) - M_{t,ij}\right)^2 ,$$
#
# graded by its rank $u_{t,k} \in (0, 1)$ among the same link's scores on undamaged off-grid
# frames (a calibration collection no case contains). On an undamaged arm $u$ is uniform; a moved
# link's ranks are taken to crowd towards 1 as $a u^{a-1}$ in a share $\eta$ of its frames and to stay
# uniform in the rest (a pose that hides the move costs $\log(1 - \eta)$, not a veto). The hypothesis
# "link $j$ is damaged" says the links after $j$ moved and those up to $j$ did not, "none" that
# nothing moved; against none each has the log-likelihood
#
# $$\ell(h) = \sum_{k \text{ moved under } h} \; \sum_{t \text{ showing } k} \log\left(\eta\, a\, u_{t,k}^{a-1} + 1 - \eta\right).$$
#
# The answer is the hypothesis of largest posterior (uniform prior), read frame by frame from the
# fifth on: the first answer whose posterior reaches 0.9 is given, and the frames it took counted;
# a case that never reaches it within `P.diagnosis.frames` frames is **undecided**, never a guess.
# $g$, $a$ and $\eta$ are chosen on a *selection family* of other angles and lengths, on collections
# of other seeds (`P.diagnosis.selection`; at ci scale the book's choice is kept), and the family
# below is scored once with the choice. (The book first counted *elevations*, scores over a
# quantile of the undamaged ones, in a Bernoulli likelihood: 72% of this family, the wrist's
# damages read as none, because the end effector's undamaged scores have a long tail that a
# slightly moved end effector stays under. Grading every score keeps that evidence.)
#
# **Estimation** (`ffksm_lite.selfmodel.correction`, `ffksm_lite.tasks.repair`). The learned network
# stays as it is; the body beyond a cut of the named link, at a fraction $f$ of its length, is
# moved by a rigid motion $C = (\omega, \delta)$ in the cut's frame $T_{\mathrm{cut}}(A)$ (from the
# description's joints):
#
# $$o'(X) = o(X)\,(1 - w(X)) + o(Y)\,w(Y), \qquad Y = T_{\mathrm{cut}}(A)\, C^{-1}\, T_{\mathrm{cut}}(A)^{-1} X,$$
#
# with $o$ the model's occupancy and $w$ a sigmoid of the distance past the cut (1 cm soft). Adam
# fits $\omega$ and $\delta$ through the differentiable renderer to the first
# `P.diagnosis.fit_frames` frames of the case, for $f = 1$ (the far end) and $f = 1/2$ (mid-length)
# of the named link, and for $f = 1/2$ of the next link in the chain, keeping the cut that fits
# best: a link bent part-way along (the book's Arm 3) moves only part of its region, and the
# localiser, reading regions whole, names the link before it. The rotation about the moving
# joint's axis reads as the in-plane bend, about $a \times t$ as the out-of-plane bend, and
# $-\delta \cdot t / |t|$ as the shortening.

# %%
from ffksm_lite.tasks.diagnosis import confusion, diagnose_family, true_reading

arm2 = load_robot("arm2")
diag = diagnose_family(before_sm, arm2, run / "damage" / "family", P.diagnosis)
rows, cols, counts = confusion(diag.cases, diag.links)
needed = [c.frames_needed for c in diag.cases if c.correct and c.frames_needed is not None]
print(
    f"{len(diag.cases)} cases, localised correctly {sum(c.correct for c in diag.cases)} ({diag.accuracy:.0%}), "
    f"undecided {sum(c.answer == 'undecided' for c in diag.cases)}; frames a correct answer needed: "
    f"median {np.median(needed) if needed else float('nan'):.0f}, most {diag.frames_needed_max}; "
    f"{diag.seconds / 60:.1f} min for the family"
)
if diag.selection:
    chosen = diag.localise
    print(
        f"reading chosen on {len(diag.selection)} candidates of the selection family: regions grown {chosen.grow_px} px, "
        f"shape a = {chosen.moved_shape:g}, share eta = {chosen.moved_share:g}"
    )
for c in diag.cases:
    if not c.correct:
        print(f"  wrong: {c.damage['name']} answered {c.answer} ({c.confidence:.2f}) after {c.frames_needed} frames")
est = [(c, true_reading(c.damage)) for c in diag.cases if c.estimate is not None and c.correct]
elsewhere = [c.damage["name"] for c, _ in est if c.estimate["link"] != c.damage["link"]]
if elsewhere:
    print(f"  fitted part-way along the next link (left out of the estimates): {', '.join(elsewhere)}")
est = [(c, t) for c, t in est if c.estimate["link"] == c.damage["link"]]
bends = [
    (t[c.damage["kind"] + "_deg"], c.estimate[c.damage["kind"] + "_deg"], c.damage["kind"])
    for c, t in est
    if "bend" in c.damage["kind"]
]
shortenings = [
    (1000 * t["shorten_m"], 1000 * c.estimate["shorten_m"], c.damage["link"]) for c, t in est if c.damage["kind"] == "shorten"
]
bend_err = np.abs([e - t for t, e, _ in bends]) if bends else np.array([np.nan])
short_err = np.abs([e - t for t, e, _ in shortenings]) if shortenings else np.array([np.nan])
print(
    f"bends estimated within {np.median(bend_err):.1f} degrees (median; worst {np.max(bend_err):.1f}), shortenings within "
    f"{np.median(short_err):.1f} mm (median; worst {np.max(short_err):.1f}), from {P.diagnosis.fit_frames} frames each"
)
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), gridspec_kw={"width_ratios": [1.3, 1, 1]})
plots.confusion_matrix(axes[0], rows, cols, counts, f"localisation: {diag.accuracy:.0%} correct")
if bends:
    plots.estimates_vs_truth(axes[1], *zip(*[(t, e) for t, e, _ in bends]), [k for *_, k in bends], "degrees", "bends")
if shortenings:
    plots.estimates_vs_truth(
        axes[2], *zip(*[(t, e) for t, e, _ in shortenings]), [k for *_, k in shortenings], "mm", "shortenings"
    )
fig.tight_layout()

# %% [markdown]
# **Figure 8.5.** Left, the confusion matrix of the localiser over the damage family: rows the
# damaged link (none for the control), columns the answer (undecided last), each cell the number
# of cases; a perfect localiser fills the diagonal. Middle, the bend angle the correction estimated
# against the true one (degrees, both signs; circles in plane, squares out of plane) for every case
# the localiser named correctly; right, the same for the shortenings (mm, one marker per link). The
# dotted line is a perfect estimate. Look for cases off the diagonal on the left, and for points
# that fall short of the dotted line (a bend seen only partly).

# %% [markdown]
# **Where the evidence runs out.** Most of the cases the localiser gets wrong at book scale are the smallest
# damages at the far end of the chain: a wrist bent by 10 degrees moves the end effector by a few
# pixels, and a forearm bent by 10 degrees barely moves the wrist's region, which turns about its
# own joint. `benchmarks/localisation_evidence.py` measures, on this chapter's family and
# calibration frames, how well a single frame's region score tells a moved link from the same link
# on undamaged frames (the ROC AUC, 0.5 telling nothing), by damage size; its table is on the
# measurements page. For those two pairs one frame's score is little better than a coin at 10
# degrees, while a score that reads the exact robot description instead of the self-model (the
# share of the link's described pixels the camera sees empty) separates them far better: the
# reading of the scores is not what limits the localiser, the self-model's own error at the end of
# the chain is. The book keeps the localiser on the self-model: in the simulator the undamaged arm
# is its description exactly, which no real arm is, and the paper's robot knows only what it
# learned. (A one-signed score, only the body the self-model fills and the camera leaves empty,
# tells less than the book's.)

# %% [markdown]
# ## The loop, online, and a repair from ten frames
#
# On the detection stream above, `ffksm_lite.tasks.online_repair.online_repair` runs detection,
# localisation and repair one frame at a time, as the robot would: each arriving frame is rendered
# and scored, whole and link by link; an alarm (the detection's threshold and persistence) starts
# the localiser on the frames from the alarm on, for at most `P.repair.loop.max_frames` frames. An
# answer of "none" dismisses the alarm; a link starts the repair, the correction fitted at that link
# from the first `P.repair.loop.fit_frames` frames from the alarm on, kept only if it removes at
# least `P.repair.loop.min_repair_gain` of the old model's loss on those frames (a false alarm the
# localiser took for a damage leaves little to remove). A kept correction is then refined
# (`ffksm_lite.tasks.refine`): `P.repair.loop.refine.steps` steps of Adam fine-tune a copy of the
# network through the fitted correction, on the same frames, so that the network takes up what a
# rigid motion beyond a cut cannot say (the true break is no plane, and the network's body near the
# cut straddles it) while the correction keeps the bulk of the damage. Its recipe was chosen on the
# validation split of the bent arm's babbling. The loop reads the region scores as the family above
# chose (`diag.localise`). Every step is timed as it runs, so the seconds from the damage to the
# repaired model are what these two cores spent on it.
#
# The repair is then scored against the paper's fine-tuning (`ffksm_lite.tasks.self_repair.repair_experiment`):
# for each $N$ of `P.damage.sizes`, the correction fitted at the named link from the same first $N$
# training samples of the bent arm's babbling that the fine-tuning above trained on, that
# correction refined on the same samples, and the fine-tuned model, all scored by the per-pixel
# MSE on `P.repair.eval_frames` fresh poses of the
# bent arm commanded off the babbling grid (exact masks). The reference is the shipped model on as
# many fresh off-grid poses of the undamaged arm. The end-effector model carried by the loop's
# correction (`ffksm_lite.selfmodel.correction.CorrectedEndEffector`: the old end effector moved by
# $T_{\mathrm{cut}}\, C\, T_{\mathrm{cut}}^{-1}$, differentiable in all four angles) follows the
# spiral on the bent arm, against the old model's spiral on the undamaged arm (the refinement
# fine-tunes the whole-body network, which the spiral does not read).

# %%
from ffksm_lite.tasks.self_repair import repair_experiment

rep = repair_experiment(run / "damage", P.damage, res, P.repair, localise=diag.localise)
loop = rep.loop
fig, ax = plt.subplots(figsize=(9, 3))
ax.plot(loop.frame_mse, ".-", lw=0.8, color="tab:blue", label="divergence of each frame the loop read")
ax.axvline(loop.damage_frame - 0.5, color="k", ls="--", label="link bent")
ax.axhline(d.threshold, color="r", lw=0.8, label="alarm threshold")
marks = {
    "rejected": ("cs", "repair rejected: it did not pay"),
    "alarm": ("rx", "alarm"),
    "dismissed": ("gv", "dismissed: no damage"),
    "named": ("m^", "link named"),
    "repaired": ("k*", "repaired"),
    "undecided": ("yo", "undecided"),
}
for kind, (style, label) in marks.items():
    at = [e.frame for e in loop.events if e.kind == kind]
    if at:
        ax.plot(at, np.nan_to_num(loop.frame_mse[at], nan=d.threshold), style, ms=8, label=label)
ax.set(xlabel="stream frame", ylabel="divergence (MSE)", yscale="log")
ax.legend(fontsize=7, ncol=3)
fig.tight_layout()
summary_loop = loop.to_dict()
print(
    f"false alarms before the damage: {summary_loop['false_alarms']} (dismissed by the localiser: "
    f"{summary_loop['false_alarms_dismissed']}; named a link: {summary_loop['names_before_damage']}, of which repairs "
    f"rejected: {summary_loop['repairs_rejected_before_damage']}, kept: {summary_loop['repairs_before_damage']})"
)
if loop.fit is not None:
    print(
        f"named {loop.named_link}; repaired model {loop.frames_to_repair} frames after the damage, "
        f"{loop.seconds_to_repair:.1f} s of computing (the refinement {loop.refined.seconds if loop.refined else 0:.1f} s); "
        f"correction at {loop.fit.cut_fraction:g} of the {loop.fit.link}: "
        + ", ".join(f"{k} {v:+.3f}" for k, v in loop.fit.reading.items())
    )
else:
    print(f"no repair: {rep.note or [e.detail for e in loop.events[-1:]]}")

# %% [markdown]
# **Figure 8.6.** The loop on the stream (frame across, per-pixel MSE on a log scale up; frames the
# loop did not need to read are left out): red crosses are alarms, green triangles alarms the
# localiser dismissed (it found no damaged link), the magenta triangle the frame at which it named
# a link, the black star the repaired model. Look for the gap between the dashed line (the damage)
# and the star: that is how long the robot ran with a wrong body.

# %%
fig, ax = plt.subplots(figsize=(6, 3.4))
curves = (
    ("finetune", "o-", "the paper's fine-tuning"),
    ("correction", "s-", "correction at the named link"),
    ("refined", "D-", "the correction, then refined"),
)
for method, style, label in curves:
    pts = rep.curve(method)
    if pts:
        ax.plot(list(pts), [p.mse for p in pts.values()], style, label=label)
ax.axhline(rep.undamaged_mse, color="k", ls=":", label="undamaged model on the undamaged arm")
ax.axhline(rep.unrepaired_mse, color="r", ls=":", label="no repair")
if rep.loop_repaired_mse is not None:
    ax.plot([P.repair.loop.fit_frames], [rep.loop_repaired_mse], "k*", ms=10, label="the loop's repair (stream frames)")
ax.set(xscale="log", yscale="log", xlabel="post-damage samples", ylabel="MSE on fresh bent-arm poses")
ax.legend(fontsize=7)
fig.tight_layout()
for p in rep.points:
    print(
        f"{p.method:10s} {p.samples:5d} samples: MSE {p.mse:.5f} = {p.ratio_to_undamaged:.2f} x undamaged, {p.seconds / 60:.2f} min"
    )
print(
    f"undamaged {rep.undamaged_mse:.5f}, no repair {rep.unrepaired_mse:.5f}, the loop's correction "
    f"{rep.loop_corrected_mse}, refined {rep.loop_repaired_mse}"
)
if rep.spiral_corrected is not None:
    print(
        f"spiral median error: undamaged arm {rep.spiral_undamaged.true_error_mm.median:.1f} mm, bent arm through the "
        f"corrected end-effector model {rep.spiral_corrected.true_error_mm.median:.1f} mm, fine-tuned "
        f"{after.true_error_mm.median:.1f} mm, old model {before.true_error_mm.median:.1f} mm"
    )

# %% [markdown]
# **Figure 8.7.** The repair curves: per-pixel MSE on fresh off-grid poses of the bent arm (log
# scale) against the number of post-damage samples (log scale), for the paper's whole-network
# fine-tuning (circles), the correction fitted at the named link (squares) and that correction
# refined (diamonds), all from the same samples; the black star is the loop's repair (refined) from
# its stream frames. The dotted black line is the
# undamaged model on the undamaged arm (the level a perfect repair reaches), the dotted red line the
# old model on the bent arm. Look for where each curve meets the black line, and how many samples
# each needs to get there.

# %% [markdown]
# ## The claims
#
# Whether the damage is detected with the paper's score (the first alarm within five frames, at most
# 2% false alarms before it, an alarm the run of frames over the threshold that the selection
# stream chose) is reported with its false-alarm share, and no stream frame is a pose the
# model trained on (a check); its ROC AUC is held to a floor of 0.5 (better than chance; at book
# scale to its book floor, the results page) and reported against the 0.99 target, with the
# selected score's beside it; fine-tuning on the largest sample count lowers the divergence below
# the pre-damage model's (at book scale to a third of it); the
# recovered end-effector model follows the spiral on the damaged arm better than the old one, and
# its own median error is reported against the sound arm's goal (chapter 6's 3 mm).
#
# Beyond the paper: the share of the damage family localised correctly (required 90%, the goal
# 98%) and the most frames a correct answer needed (at most `P.diagnosis.frames` by construction:
# a check); the median errors of the estimated bends (goal 1 degree) and shortenings (goal 2 mm);
# the repair from 10 samples (the correction refined) against the paper's fine-tuning from 100
# (required below it) and against the undamaged model on its own arm (goal 1.5 times), and the same
# two ratios for the correction alone; the spiral through the corrected
# end-effector model against the undamaged spiral (goal 1.2 times); and the loop's seconds and
# frames from the damage to the repaired model (goal under a minute), with the repairs it started
# on the undamaged arm (goal none). These are reported against their targets; the results page
# gives the book's figures.

# %%
claims = ClaimChecks("08_damage_recovery", profile)
stream_scale = f"{profile}, {P.damage.stream_frames} + {P.damage.stream_frames} stream frames"
claims.check("damage_detected", d.detected, "per-pixel MSE", stream_scale)
claims.check("damage_false_alarm_share", d.false_alarm_share, "per-pixel MSE", stream_scale)
claims.check("damage_stream_overlap", res.stream_overlap["within_tol"], "", stream_scale)
claims.check("damage_auc_mse", d.auc, scale=stream_scale)
claims.check("damage_auc_selected", dsel.auc, res.selected_score, stream_scale)
claims.check(
    "damage_recovery_vs_pre",
    res.recovery[largest].test_mse / res.pre_damage_model_on_damaged_mse,
    f"{largest} samples",
    f"{profile}, {P.damage.steps} steps",
)
for n, r in res.recovery.items():
    claims.check(
        "damage_recovery_ratio" if n == 100 else "damage_recovery_ratio_n",
        r.ratio_to_undamaged,
        f"{n} samples",
        f"{profile}, {P.damage.steps} steps",
    )
spiral_scale = f"{profile}, {P.damage.spiral_points} points"
finetuned = f"end-effector model fine-tuned on {res.ee_finetune_samples} samples"
claims.check("damage_spiral_after_over_before", after.true_error_mm.median / before.true_error_mm.median, finetuned, spiral_scale)
claims.check("damage_spiral_after_mm", after.true_error_mm.median, finetuned, spiral_scale)
family_scale = f"{profile}, {len(diag.cases)} cases, {P.diagnosis.frames} frames each"
claims.check("damage_localised_share", diag.accuracy, "", family_scale)
claims.check("damage_localised_frames_max", diag.frames_needed_max or 0, "", family_scale)
fit_scale = f"{profile}, {P.diagnosis.fit_frames} frames, {P.diagnosis.fit.steps} steps"
if bends:
    claims.check("damage_bend_error_deg", float(np.median(bend_err)), f"{len(bends)} bends", fit_scale)
if shortenings:
    claims.check("damage_shortening_error_mm", float(np.median(short_err)), f"{len(shortenings)} shortenings", fit_scale)
corr, refined, fine = rep.curve("correction"), rep.curve("refined"), rep.curve("finetune")
repair_scale = f"{profile}, {P.repair.eval_frames} fresh poses"
if 10 in refined and 100 in fine:
    claims.check("repair10_over_finetune100", refined[10].mse / fine[100].mse, "", repair_scale)
if 10 in refined:
    claims.check("repair10_over_undamaged", refined[10].ratio_to_undamaged, "", repair_scale)
if 10 in corr and 100 in fine:
    claims.check("repair_correction10_over_finetune100", corr[10].mse / fine[100].mse, "", repair_scale)
if 10 in corr:
    claims.check("repair_correction10_over_undamaged", corr[10].ratio_to_undamaged, "", repair_scale)
if rep.spiral_corrected is not None:
    claims.check(
        "repair_spiral_over_undamaged",
        rep.spiral_corrected.true_error_mm.median / rep.spiral_undamaged.true_error_mm.median,
        "the loop's correction",
        spiral_scale,
    )
loop_scale = f"{profile}, {P.damage.stream_frames} + {P.damage.stream_frames} stream frames"
if loop.repaired_frame is not None:
    claims.check("repair_loop_seconds", loop.seconds_to_repair, "", loop_scale)
    claims.check("repair_loop_frames", loop.frames_to_repair, "", loop_scale)
claims.check("repair_loop_false_repairs", summary_loop["repairs_before_damage"], "", loop_scale)
summary["diagnosis"] = diag.to_dict()
summary["repair"] = rep.to_dict()
save_metrics(run, "08_damage_recovery", {"profile": profile, **summary}, claims)
print(claims.summary())
claims.assert_floors()

# %% [markdown]
# ## Exercises
#
# 1. **Change a parameter and predict.** The threshold is the 99.5% quantile of the threshold
#    set's undamaged frames. Predict what a threshold 20% lower does to the false alarms before the
#    damage and to the delay after it, then run the cell below on this chapter's stream.
#    *Hint:* Figure 8.1's undamaged frames are not all alike: some poses show more of the arm.
# 2. **Explain a failure.** A bend of the forearm changes only the silhouette beyond the elbow.
#    For which joint angles is the damage hardest to see from the camera, whatever the score?
#    *Hint:* what does the camera see when the forearm points along its line of sight?
# 3. **Implement a variant.** Score the stream with the mean over the 10 frames up to each frame
#    instead of each frame alone (`np.convolve`), and compute its ROC AUC with
#    `ffksm_lite.tasks.detection.roc_auc`. Predict the AUC and the delay. *Hint:* averaging trades
#    delay for certainty.

# %%
stream = res.stream_scores["mse"]
n = d.damage_frame
for scale in (1.0, 0.8):
    threshold = scale * d.threshold
    over = np.flatnonzero(stream[n:] > threshold)
    delay = int(over[0]) if len(over) else None
    print(
        f"threshold x {scale}: {int((stream[:n] > threshold).sum())} false alarms of {n}, first alarm {delay} frames after the damage"
    )
