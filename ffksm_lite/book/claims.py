"""The claims registry: every figure the book reports, with its bar, its floor and its source.

A :class:`Claim` says what is measured and how, the paper's figure and where the paper gives it
(or, for a reference figure the book did not compute, where it comes from), the **target** (the
bar of the claim: the paper's figure or an issue's) and the **floor** (what the notebook asserts at
every profile, ci included; equal to the target where the book asserts the target itself, below it
where a small ci run cannot be asked for the target, and then labelled a floor). A claim without a
floor is reported, not asserted; one without a target has no bar (a description).

Notebooks check their figures through :class:`ClaimChecks` (the floors are asserted there and
nowhere else); the results table (:mod:`ffksm_lite.book.results`) shows, for every row, whether its
floor held and whether its target is met. An unknown claim id is an error.

Infrastructure of the book, not the paper: no chapter explains it; the README does. Every chapter checks its figures with it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

__all__ = ["Claim", "CLAIMS", "claim", "Verdict", "ClaimChecks", "ClaimFloorError"]


@dataclass(frozen=True)
class Claim:
    """One measured quantity and the bars it is held to (``better``: "lower" or "higher")."""

    id: str
    text: str
    better: str
    how: str  # how the figure is computed, and where
    paper: str = "(not reported)"  # the paper's figure, as the paper gives it
    paper_source: str = ""  # where the paper (or another source) gives it
    target: float | None = None
    target_source: str = ""
    floor: float | None = None
    floor_note: str = ""  # why the floor sits where it does (required where floor != target)
    strict: bool = False  # a floor / target that must be beaten, not only reached

    def __post_init__(self):
        if self.better not in ("lower", "higher"):
            raise ValueError(f"claim {self.id}: better must be 'lower' or 'higher', got {self.better!r}")
        if self.floor is not None and self.target is not None and self.floor != self.target and not self.floor_note:
            raise ValueError(f"claim {self.id}: a floor below the target needs a floor_note saying why")

    def _meets(self, value: float, bar: float | None) -> bool | None:
        if bar is None or value is None:
            return None
        if self.better == "lower":
            return value < bar if self.strict else value <= bar
        return value > bar if self.strict else value >= bar

    def floor_held(self, value: float) -> bool | None:
        return self._meets(value, self.floor)

    def target_met(self, value: float) -> bool | None:
        return self._meets(value, self.target)

    @property
    def asserts(self) -> str:
        """What a notebook's assertion of this claim checks: "target", "floor" or "nothing"."""
        if self.floor is None:
            return "nothing"
        return "target" if self.floor == self.target else "floor"

    def bar_text(self) -> str:
        op = {("lower", False): "<=", ("lower", True): "<", ("higher", False): ">=", ("higher", True): ">"}[
            (self.better, self.strict)
        ]
        parts = []
        if self.target is not None:
            parts.append(f"target {op} {self.target:g}" + (f" ({self.target_source})" if self.target_source else ""))
        if self.floor is not None and self.floor != self.target:
            parts.append(f"floor {op} {self.floor:g}")
        return "; ".join(parts)


_AUTHORS = (
    "the authors' released code and weights on their own simulated robot, measured on this kind of 2-core machine, 2026-12-13"
)

_CLAIMS = (
    # 01: data collection
    Claim(
        "camera_centre_error",
        "J projects to the image centre at 1 m (largest error of depth, u and v)",
        "lower",
        "the sim camera's pinhole model (01_data_collection)",
        "1 m, aimed at J",
        "Methods, Data Collection",
        1e-9,
        "float64 round-off",
        1e-9,
        strict=True,
    ),
    Claim(
        "feedback_rule_outcomes",
        "the feedback rule captures a free move and flags a move into the floor (1 = both)",
        "higher",
        "two commands on the simulated arm (01_data_collection)",
        "0.5 deg / 1 s rule",
        "Methods, Data Collection",
        1.0,
        "paper",
        1.0,
    ),
    Claim(
        "schedule_prefix_covers_grid",
        "the first 400 babbling commands visit all 21 grid values of every joint (1 = yes)",
        "higher",
        "ffksm_lite.collection.babble.BabbleSchedule (01_data_collection)",
        "9 deg grid over the action space",
        "Methods, Data Collection",
        1.0,
        "book",
        1.0,
    ),
    Claim(
        "capture_error_deg",
        "recorded angles lie within the capture tolerance of their commands (largest joint error)",
        "lower",
        "max over samples and joints of |reached - commanded| (01_data_collection)",
        "0.5 deg (the capture rule)",
        "Methods, Data Collection",
        0.5,
        "paper",
        0.5,
    ),
    Claim(
        "ee_projection_gap_px",
        "the projected end effector (forward kinematics) lands on its exact mask: median gap",
        "lower",
        "median over frames of the pixel distance from the projected FK point to the mask (01_data_collection)",
        target=1.0,
        target_source="book: angles and images agree to a pixel",
        floor=1.0,
        strict=True,
    ),
    Claim(
        "rerender_iou_min",
        "re-posing the arm at a sample's recorded angles renders its image: worst silhouette IoU",
        "higher",
        "pybullet exact masks, 8 samples (01_data_collection)",
        target=0.95,
        target_source="book",
        floor=0.95,
        strict=True,
    ),
    Claim(
        "ee_projection_gap_max_px",
        "the projected end effector lands on its exact mask: worst gap",
        "lower",
        "as ee_projection_gap_px, max over frames (the cube is about 5 px wide)",
        target=3.0,
        target_source="book",
        floor=3.0,
        strict=True,
    ),
    Claim(
        "dropped_in_samples",
        "commands dropped as collisions that appear among the samples",
        "lower",
        "01_data_collection",
        target=0.0,
        target_source="required",
        floor=0.0,
    ),
    Claim(
        "splits_as_paper",
        "splits are the paper's: 1/6 test, 8:2 train:validation (1 = yes)",
        "higher",
        "01_data_collection",
        "10,000 train/validation (8:2), 2,000 test",
        "Methods, Data Collection",
        1.0,
        "paper",
        1.0,
    ),
    Claim(
        "collision_share",
        "babbling commands dropped as collisions",
        "lower",
        "collisions / commands of the chapter's collection (01_data_collection)",
    ),
    # 02: segmentation
    Claim(
        "seg_body_iou",
        "segmented body masks vs the simulator's exact masks: IoU",
        "higher",
        "mean IoU over frames, robust median background (02_segmentation)",
        "(masks shown, Ext. Data Fig. 1)",
        "Ext. Data Fig. 1",
        0.95,
        "book",
        0.95,
    ),
    Claim(
        "seg_ee_iou",
        "segmented end-effector masks vs the exact masks: IoU",
        "higher",
        "mean IoU over frames, robust median background (02_segmentation)",
        "(masks shown, Ext. Data Fig. 1)",
        "Ext. Data Fig. 1",
        0.90,
        "book",
        0.90,
    ),
    Claim(
        "seg_literal_median_loss",
        "the paper's literal median background loses body pixels: IoU robust minus literal",
        "higher",
        "body IoU with the robust median minus that with the literal one (02_segmentation)",
        target=0.0,
        target_source="book's finding",
        floor=0.0,
        strict=True,
    ),
    Claim(
        "seg_body_iou_literal",
        "segmented body masks with the paper's literal median background: IoU",
        "higher",
        "mean IoU over frames (02_segmentation)",
        target=0.95,
        target_source="book",
    ),
    # 03: the self-model
    Claim(
        "xprime_spread_m",
        "X' undoes the first two joints: the same body points at different (A0, A1) coincide (spread)",
        "lower",
        "max spread in X' of the same surface points at three poses differing only in A0, A1 (03_self_model)",
        target=1e-9,
        target_source="float64 round-off",
        floor=1e-9,
        strict=True,
    ),
    Claim(
        "model_size_kb",
        "self-model size",
        "lower",
        "float32 parameters x 4 bytes / 1000 (ffksm_lite.selfmodel.model)",
        "333 KB",
        "Introduction",
        333.0,
        "paper",
        333.0,
    ),
    Claim(
        "ch3_om_over_black",
        "chapter 3's training run: OM test MSE / all-black MSE",
        "lower",
        "test split of the chapter's dataset, 64 samples per ray (03_self_model)",
        target=1.0,
        target_source="learns at all",
        floor=1.0,
        strict=True,
    ),
    Claim(
        "ch3_om_over_nn",
        "chapter 3's training run: OM / Nearest Neighbour test MSE",
        "lower",
        "test split of the chapter's dataset (the paper's protocol), segmented masks (03_self_model)",
        "OM below NN (Fig. 5)",
        "Fig. 5",
        1.0,
        "paper: OM beats NN",
        1.0,
        strict=True,
    ),
    Claim(
        "ch3_collapses",
        "short runs that collapse to all black without the restart trick",
        "lower",
        "runs whose peak validation pixel stays below the black threshold (03_self_model)",
        "restart when only black is predicted",
        "Methods, Resolving Initial Training Challenges",
    ),
    # 04: rendering comparison
    Claim(
        "ch4_om_over_black",
        "chapter 4: OM learns (OM test MSE / all-black MSE)",
        "lower",
        "same budget, data and seed for OM, VR, VR+AT and clipped OM (04_rendering_comparison)",
        target=1.0,
        target_source="learns at all",
        floor=1.0,
        strict=True,
    ),
    Claim(
        "ch4_vr_over_black",
        "VR and VR+AT give only black images: the better one's MSE / all-black",
        "higher",
        "min over VR, VR+AT of test MSE, over the all-black MSE (04_rendering_comparison)",
        "only black images",
        "Methods, Comparative Study with NeRF Rendering",
        0.9,
        "paper's finding reproduced when within 10% of black",
    ),
    Claim(
        "ch4_om_clip_over_om",
        "chapter 4: the book's clipped OM against the paper's OM (test MSE ratio)",
        "lower",
        "same budget, data and seed (04_rendering_comparison); the paper-scale comparison is chapter 3's ablation table",
    ),
    # 05 and the shipped checkpoints
    Claim(
        "om_mse",
        "per-pixel MSE of the self-model against the segmented masks",
        "lower",
        "mean over test images, 64 samples per ray (ffksm_lite.selfmodel.evaluate.evaluate_model)",
        "0.0046 (Arm 2, OM)",
        "Fig. 5",
        0.0046,
        "paper",
    ),
    Claim(
        "om_mse_exact",
        "per-pixel MSE of the self-model against the simulator's exact masks",
        "lower",
        "as om_mse, against the exact silhouettes (ffksm_lite.selfmodel.evaluate.evaluate_model)",
        "0.0046 (Arm 2, OM; segmented truth)",
        "Fig. 5",
        0.0040,
        "issue 16, required: sharper than the paper's 0.0046 (its 1-degree target is 0.0023)",
    ),
    Claim(
        "om_mse_other_arm",
        "per-pixel MSE of the self-model against the segmented masks",
        "lower",
        "as om_mse; an arm whose Fig. 5 bar the paper gives only as a plot",
        "(Fig. 5 bar)",
        "Fig. 5",
    ),
    Claim(
        "om_mse_exact_other_arm",
        "per-pixel MSE of the self-model against the simulator's exact masks",
        "lower",
        "as om_mse_exact",
    ),
    Claim(
        "om_over_nn",
        "self-model / Nearest Neighbour per-pixel MSE",
        "lower",
        "NN: the train-split image with the nearest joint angles (L2); segmented masks (ffksm_lite.selfmodel.evaluate)",
        "OM below NN (Fig. 5)",
        "Fig. 5",
        0.45,
        "issue 3 target",
        0.52,
        "issue 3's required bar (0.52 x NN), judged on the shipped models' recorded scores; chapter 5 asserts it "
        "against the exact masks on its own off-grid poses (om_over_nn_exact)",
    ),
    Claim(
        "om_over_nn_exact",
        "self-model / Nearest Neighbour per-pixel MSE against the exact masks",
        "lower",
        "as om_over_nn, both scored against the exact silhouettes (ffksm_lite.selfmodel.evaluate; chapter 5 re-renders NN from the "
        "recorded training poses)",
        target=0.45,
        target_source="issue 3 target",
        floor=0.52,
        floor_note="issue 3's required bar, asserted in chapter 5 on fresh off-grid poses",
    ),
    Claim(
        "nn_mse",
        "Nearest Neighbour baseline: per-pixel MSE",
        "lower",
        "ffksm_lite.selfmodel.evaluate.baseline_mse",
        "0.0102",
        _AUTHORS,
    ),
    Claim(
        "rs_mse",
        "Random Selection baseline: per-pixel MSE",
        "lower",
        "ffksm_lite.selfmodel.evaluate.baseline_mse",
        "0.032",
        _AUTHORS,
    ),
    Claim(
        "black_mse", "all-black image: per-pixel MSE", "lower", "ffksm_lite.selfmodel.evaluate.baseline_mse", "0.0227", _AUTHORS
    ),
    Claim(
        "silhouette_iou",
        "rendered silhouette (> 0.5) vs the segmented mask: IoU",
        "higher",
        "ffksm_lite.selfmodel.evaluate.evaluate_model",
    ),
    Claim(
        "test_overlap",
        "test poses within 0.5 deg (every joint) of a pose of the training run",
        "lower",
        "ffksm_lite.selfmodel.evaluate.training_overlap against the training set's train and validation poses",
        target=0.0,
        target_source="required: a test set never overlaps training",
        floor=0.0,
    ),
    Claim(
        "rescore_z",
        "a shipped model re-scored on fresh off-grid poses agrees with its record: abs(fresh - recorded) / SE",
        "lower",
        "SE of the difference of the two means, from the recorded per-image SD and both sets' sizes "
        "(05_morphology_and_evaluation)",
        target=4.0,
        target_source="four standard errors",
        floor=4.0,
    ),
    Claim(
        "voxel_iou",
        "predicted 3D body vs the simulator's true body: voxel IoU",
        "higher",
        "100x100x64 query points, threshold chosen on validation poses (ffksm_lite.selfmodel.evaluate.evaluate_3d)",
        "(not measurable on the real robot)",
        "Results, Morphology Prediction",
        0.7,
        "issue 3 target",
        0.45,
        "says the body is there at all; set in session 5 after the book-scale 0.50-0.55 was known, so it is no claim",
    ),
    Claim(
        "voxel_iou_ee",
        "predicted end-effector link vs its true geometry: voxel IoU",
        "higher",
        "as voxel_iou, the end-effector link only (ffksm_lite.selfmodel.evaluate.evaluate_3d)",
    ),
    Claim(
        "ee_error_median_mm",
        "end-effector estimate vs forward kinematics: median error",
        "lower",
        "the occupancy-weighted mean of the end-effector model's occupied points (ffksm_lite.selfmodel.evaluate.end_effector_errors_mm)",
        target=3.0,
        target_source="issue 16 moonshot",
        floor=10.0,
        floor_note="issue 3's target (10 mm), asserted at every scale",
    ),
    Claim(
        "ee_error_p90_mm", "end-effector estimate vs forward kinematics: 90th percentile error", "lower", "as ee_error_median_mm"
    ),
    Claim(
        "ee_mse",
        "end-effector model: per-pixel MSE against the segmented blue masks",
        "lower",
        "ffksm_lite.selfmodel.evaluate.evaluate_model",
    ),
    # 06: IK along the spiral
    Claim(
        "spiral_reached",
        "spiral waypoints reached on the true arm (share)",
        "higher",
        "executed IK solutions, pybullet (06_ik_spiral)",
        target=1.0,
        target_source="every waypoint",
        floor=1.0,
    ),
    Claim(
        "spiral_error_median_mm",
        "spiral: true end-effector error, median",
        "lower",
        "forward kinematics of the executed configuration vs the target point (06_ik_spiral)",
        "(Fig. 3a, shown)",
        "Fig. 3a",
        3.0,
        "issue 16 moonshot (issue 4's was 5 mm)",
        10.0,
        "twice issue 4's 5 mm: the end-effector model's own median error is about 7 mm",
    ),
    Claim(
        "spiral_error_p90_mm",
        "spiral: true end-effector error, 90th percentile",
        "lower",
        "as spiral_error_median_mm",
        target=6.0,
        target_source="issue 16 moonshot (issue 4's was 10 mm)",
    ),
    Claim(
        "spiral_solve_s_per_1000",
        "spiral: IK solve time per 1000 points",
        "lower",
        "wall time of the solves (06_ik_spiral)",
        target=120.0,
        target_source="issue 4 target",
    ),
    # 07: RRT
    Claim(
        "rrt_collided",
        "RRT: planned paths that collide on the true robot",
        "lower",
        "every plan replayed in pybullet (07_rrt_planning)",
        "(Fig. 3b: collision-free)",
        "Fig. 3b",
        0.0,
        "required",
        0.0,
    ),
    Claim(
        "rrt_true_success",
        "RRT: problems solved on the true robot (collision-free and true goal error within the tolerance)",
        "higher",
        "forward kinematics of the executed final configuration vs the goal; tolerance 20 mm, stated before measuring "
        "(07_rrt_planning)",
        "(Fig. 3b shows one plan)",
        "Fig. 3b",
        floor=0.5,
        floor_note="half the problems solved; no target: the paper reports no rate",
    ),
    Claim(
        "rrt_true_goal_error_median_mm",
        "RRT: true end-effector goal error of the executed plans, median",
        "lower",
        "as rrt_true_success",
    ),
    Claim(
        "rrt_time_max_s",
        "RRT: planning time, worst problem",
        "lower",
        "wall time (07_rrt_planning)",
        target=30.0,
        target_source="issue 4 target",
    ),
    Claim(
        "collision_false_alarms",
        "self-model collision test: false alarms on random configurations",
        "lower",
        "share of free configurations called colliding (07_rrt_planning)",
        target=0.03,
        target_source="issue 16 target",
    ),
    Claim(
        "collision_false_alarms_clear",
        "self-model collision test: false alarms among configurations clear of the planner's margin",
        "lower",
        "share of the configurations with no link within the margin of an obstacle or the ground that are called "
        "colliding: the model's own error, without the alarms the margin raises by design (07_rrt_planning)",
    ),
    Claim(
        "collision_misses",
        "self-model collision test: misses on random configurations",
        "lower",
        "share of colliding configurations called free (07_rrt_planning)",
        target=0.0,
        target_source="a planner's safety",
    ),
    # 08: damage
    Claim(
        "damage_auc_mse",
        "damage detection ROC AUC with the paper's per-pixel MSE score",
        "higher",
        "undamaged vs damaged frames of the detection stream (08_damage_recovery)",
        "(detected; Fig. 4)",
        "Fig. 4",
        0.99,
        "issue 4 target",
        0.5,
        "better than chance; the book-scale 0.82 misses the target",
        strict=True,
    ),
    Claim(
        "damage_auc_selected",
        "damage detection ROC AUC with the score chosen on the selection set",
        "higher",
        "the frame score (MSE or pixels wrong) that separates a selection set outside the stream best (08_damage_recovery)",
        target=0.99,
        target_source="issue 4 target",
    ),
    Claim(
        "damage_detected",
        "the damage is detected in the stream (1 = yes)",
        "higher",
        "08_damage_recovery",
        target=1.0,
        target_source="Fig. 4",
        floor=1.0,
    ),
    Claim(
        "damage_recovery_vs_pre",
        "fine-tuning lowers the divergence: recovered MSE / pre-recovery MSE (largest size)",
        "lower",
        "test MSE on the damaged arm (08_damage_recovery)",
        "decreasing divergence",
        "Fig. 4C",
        1.0,
        "paper",
        1.0,
        strict=True,
    ),
    Claim(
        "damage_recovery_ratio",
        "recovered MSE on the damaged arm / undamaged MSE, 100 samples",
        "lower",
        "08_damage_recovery",
        target=1.5,
        target_source="issue 4 target, at 100 samples",
    ),
    Claim("damage_recovery_ratio_n", "recovered MSE on the damaged arm / undamaged MSE", "lower", "08_damage_recovery"),
    Claim(
        "damage_spiral_after_over_before",
        "spiral on the damaged arm: true median error after / before recovery",
        "lower",
        "08_damage_recovery",
        "recovery re-enables the task",
        "Fig. 4",
        1.0,
        "paper",
        1.0,
        strict=True,
    ),
    # 09: the real robot
    Claim(
        "protocol_example_bytes",
        "the LX move packet equals the servo manual's example byte for byte (1 = yes)",
        "higher",
        "ffksm_lite.rig.protocol.encode (09_real_robot)",
        target=1.0,
        target_source="the servo manual",
        floor=1.0,
    ),
    Claim(
        "rig_dataset_complete",
        "the rig filled its dataset and the film gave a sample for most commands (1 = yes)",
        "higher",
        "rig samples == asked, video samples >= 80% of the filmed commands (09_real_robot)",
        target=1.0,
        target_source="book",
        floor=1.0,
    ),
    Claim(
        "rig_seg_body_iou",
        "rig frames segmented vs the simulator's exact masks: body IoU",
        "higher",
        "09_real_robot",
        target=0.95,
        target_source="chapter 2's target",
        floor=0.9,
        floor_note="the emulated rig adds noise and lighting drift",
    ),
    Claim(
        "video_seg_iou",
        "ingested video frames segmented vs the exact masks: body IoU",
        "higher",
        "09_real_robot",
        target=0.95,
        target_source="chapter 2's target",
        floor=0.9,
        floor_note="as rig_seg_body_iou",
    ),
    Claim(
        "rig_om_over_nn",
        "self-model trained on the rig's samples, scored on filmed poses: OM / NN",
        "lower",
        "09_real_robot",
        "OM below NN (Fig. 5)",
        "Fig. 5",
        1.0,
        "paper: OM beats NN",
        1.0,
        strict=True,
    ),
    Claim(
        "rig_iou_vs_truth",
        "rig self-model's rendered silhouettes vs the simulator's truth: IoU",
        "higher",
        "09_real_robot",
        floor=0.5,
        floor_note="written before the first run; no target: the rig model trains for minutes",
    ),
    # 10: your own arm (the book's desk_arm package, or a reader's description)
    Claim(
        "byo_description_read",
        "a published description (xacro, package:// meshes in mm, continuous yaw, gripper) read into the four-joint arm (1 = yes)",
        "higher",
        "ffksm_lite.robot.description.load_description, no edit by hand (10_your_own_arm)",
        target=1.0,
        target_source="issue 15",
        floor=1.0,
    ),
    Claim(
        "byo_fk_error",
        "forward kinematics of the read description vs pybullet's own: largest difference (m, rotation entries)",
        "lower",
        "every link at 6 random poses, held fingers included (10_your_own_arm)",
        target=1e-6,
        target_source="book",
        floor=1e-6,
    ),
    Claim(
        "byo_seg_body_iou",
        "your own arm, painted as the paper paints its arm: segmented body vs exact masks, IoU",
        "higher",
        "ffksm_lite.collection.checks.check_collection on a small off-grid collection (10_your_own_arm)",
        target=0.95,
        target_source="chapter 2's target",
        floor=0.9,
        floor_note="the warning threshold of every collection",
    ),
    Claim(
        "byo_seg_ee_iou",
        "your own arm, painted: segmented end effector vs exact masks, IoU",
        "higher",
        "ffksm_lite.collection.checks.check_collection, frames where the end effector shows (10_your_own_arm)",
        target=0.9,
        target_source="the warning threshold of every collection",
        floor=0.9,
    ),
    Claim(
        "byo_kept_colours_ee_iou",
        "the desk arm in its own colours: segmented end effector vs exact masks, IoU",
        "lower",
        "ffksm_lite.collection.checks.check_collection, --paint keep (10_your_own_arm)",
        target=0.9,
        target_source="book's finding: a description's own colours defeat the paper's colour rule",
        floor=0.9,
        strict=True,
    ),
    Claim(
        "byo_reach_m",
        "your own arm's reach: farthest moving geometry from J + 5%, to the cm (m)",
        "lower",
        "RobotModel.reach_ball_m, stored with every model trained on it (10_your_own_arm)",
    ),
    Claim(
        "byo_border_share_at_1m",
        "the desk arm with the book's camera (1 m from J): frames whose silhouette touches the border",
        "higher",
        "ffksm_lite.collection.checks.check_collection (10_your_own_arm)",
        target=0.0,
        target_source="book's finding: a longer arm leaves the book's view, and the collection says so",
        floor=0.0,
        strict=True,
    ),
    Claim(
        "byo_border_share_advised",
        "your own arm with the camera at the advised distance: frames whose silhouette touches the border",
        "lower",
        "ffksm_lite.collection.checks.check_collection on the training collection (10_your_own_arm)",
        target=0.0,
        target_source="book: the reach ball fits the view",
        floor=0.0,
    ),
    Claim(
        "byo_om_over_nn",
        "your own arm, the book's recipe unchanged: self-model / Nearest Neighbour MSE against exact masks",
        "lower",
        "fresh off-grid poses (10_your_own_arm)",
        "OM below NN (Fig. 5)",
        "Fig. 5",
        0.45,
        "issue 3 target (the book's arms)",
        1.0,
        "OM below NN: what a ci run of a few hundred steps can be asked",
        strict=True,
    ),
    Claim(
        "byo_om_over_black",
        "your own arm: self-model / all-black prediction MSE against exact masks",
        "lower",
        "fresh off-grid poses (10_your_own_arm)",
        floor=1.0,
        floor_note="a model that learned anything beats predicting nothing",
        strict=True,
    ),
    Claim(
        "byo_spiral_median_mm",
        "your own arm: the paper's spiral by gradient IK through its end-effector model, true error median (mm)",
        "lower",
        "executed on the simulated arm, error against forward kinematics (10_your_own_arm)",
    ),
    # benchmarks
    Claim(
        "volume_query_s",
        "100x100x64 volume query time",
        "lower",
        "benchmarks/volume_query.py, median over random poses",
        "0.3 s (one RTX 3090)",
        "Methods, Data Collection",
        0.1,
        "issue 3 target, on 2 CPU cores",
    ),
    Claim(
        "volume_query_mismatch",
        "occupied points where a fast query variant differs from the plain query",
        "lower",
        "benchmarks/volume_query.py, summed over its poses",
        target=0.0,
        target_source="required: identical",
    ),
    Claim(
        "collision_check_rate", "self-model collision test speed (configurations/s)", "higher", "benchmarks/collision_check.py"
    ),
    Claim("viewer_update_ms", "pose viewer: one slider update", "lower", "benchmarks/viewer_update.py, median"),
    Claim(
        "collect_speed",
        "collection speed at 100x100 (samples/s)",
        "higher",
        "benchmarks/collect_speed.py",
        "50-75 images/s (the authors' loop)",
        _AUTHORS,
    ),
)

CLAIMS: dict[str, Claim] = {c.id: c for c in _CLAIMS}


def claim(claim_id: str) -> Claim:
    """The registered claim ``claim_id``; an unknown id is an error (every figure must be registered)."""
    try:
        return CLAIMS[claim_id]
    except KeyError:
        raise KeyError(
            f"claim {claim_id!r} is not in the registry (ffksm_lite/book/claims.py); register it with its bars first"
        ) from None


@dataclass
class Verdict:
    claim: str
    value: float | None
    label: str = ""
    scale: str = ""  # what the figure was measured on (the results table's scale column)
    floor_held: bool | None = None
    target_met: bool | None = None
    asserts: str = "nothing"

    def to_dict(self) -> dict:
        return asdict(self)

    def line(self) -> str:
        """One line a reader can take in: the figure and what it held."""
        said = {True: "held", False: "NOT held", None: None}
        parts = [f"floor {said[self.floor_held]}" if self.floor_held is not None else ""]
        parts.append(f"target {'met' if self.target_met else 'missed'}" if self.target_met is not None else "")
        value = "(none)" if self.value is None else f"{self.value:.4g}"
        verdict = ", ".join(p for p in parts if p) or "reported only"
        return f"{self.claim}{f' [{self.label}]' if self.label else ''} = {value}: {verdict}"

    def _repr_pretty_(self, printer, cycle: bool) -> None:
        """What a notebook cell ending in ``claims.check(...)`` shows (IPython's display hook)."""
        printer.text(self.line())


class ClaimFloorError(AssertionError):
    """A chapter's figure fell below the floor its claim asserts."""


@dataclass
class ClaimChecks:
    """A chapter's claims: each figure checked against its claim's floor and target.

    ``check`` records a figure; ``assert_floors`` raises :class:`ClaimFloorError` naming every
    figure below its floor (the chapter's assertions), and ``to_list`` goes into the chapter's
    metrics so that the results table and the run summary can say which floors held and which
    targets were met.
    """

    chapter: str
    verdicts: list[Verdict] = field(default_factory=list)

    def check(self, claim_id: str, value, label: str = "", scale: str = "") -> Verdict:
        """Record ``value`` (a number or a bool; None: not measured, which misses any floor) for the claim."""
        c = claim(claim_id)
        v = None if value is None else float(value)
        verdict = Verdict(
            claim_id,
            v,
            label,
            scale,
            c.floor_held(v) if v is not None else (False if c.floor is not None else None),
            c.target_met(v) if v is not None else None,
            c.asserts,
        )
        self.verdicts.append(verdict)
        return verdict

    def failures(self) -> list[Verdict]:
        return [v for v in self.verdicts if v.floor_held is False]

    def assert_floors(self) -> None:
        bad = self.failures()
        if bad:
            lines = [
                f"{v.claim}{f' [{v.label}]' if v.label else ''} = {v.value} misses its floor ({claim(v.claim).bar_text()})"
                for v in bad
            ]
            raise ClaimFloorError(f"{self.chapter}: " + "; ".join(lines))

    def summary(self) -> str:
        """One line per figure: value, floor held, target met."""

        def mark(x):
            return "-" if x is None else ("yes" if x else "NO")

        return "\n".join(
            f"{v.claim}{f' [{v.label}]' if v.label else ''}: {v.value:.4g}  floor held: {mark(v.floor_held)}  "
            f"target met: {mark(v.target_met)}"
            if v.value is not None
            else f"{v.claim}: no value"
            for v in self.verdicts
        )

    def to_list(self) -> list[dict]:
        return [v.to_dict() for v in self.verdicts]
