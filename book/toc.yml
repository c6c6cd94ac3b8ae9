# Chapter order of ffksm-book: the paper's order. Each entry is a notebook in notebooks/ (without
# suffix). tests/test_notebooks.py checks that this list and notebooks/ agree; the HTML book is
# built from it. `reads` lists the chapters whose outputs in the run folder a chapter reads (the
# arm2 dataset chapter 1 collects): `reproduce` re-runs a chapter when one of them changed. `claim`
# (with `claim_label` where a chapter checks it more than once) is the chapter's main claim, the
# README's headline row for it; `headline` lists the shipped models' rows shown there first.
# `pages` are the book's own pages (book/<page>.md), built beside the chapters.
title: "Teaching Robots to Build Simulations of Themselves: an executable reproduction"
# the README's figure: the image of the cell captioned so in that chapter of the recorded run
figure: {chapter: 05_morphology_and_evaluation, caption: "Figure 5.5."}
headline:
  - {claim: om_mse_exact, label: arm2_body}
  - {claim: voxel_iou, label: arm2_body}
  - {claim: voxel_iou_per_ray, label: arm2_body}
  - {claim: om_over_nn_exact, label: arm1_body}
  - {claim: ee_error_median_mm, label: arm2_ee}
chapters:
  - file: 01_data_collection
    title: "1. Data collection"
    claim: ee_projection_gap_px
  - file: 02_segmentation
    title: "2. Segmentation"
    reads: [01_data_collection]
    claim: seg_body_iou
    claim_label: arm2
  - file: 03_self_model
    title: "3. The self-model"
    reads: [01_data_collection]
    claim: ch3_om_over_nn
  - file: 04_rendering_comparison
    title: "4. OM against NeRF's renderers"
    reads: [01_data_collection]
    claim: ch4_om_over_black
  - file: 05_morphology_and_evaluation
    title: "5. Morphology and evaluation"
    claim: om_over_nn_exact
    claim_label: "arm2_body, NN re-rendered"
  - file: 06_ik_spiral
    title: "6. Following a spiral by gradient IK"
    claim: spiral_error_median_mm
  - file: 07_rrt_planning
    title: "7. Collision-free planning with RRT"
    claim: rrt_true_success
  - file: 08_damage_recovery
    title: "8. Damage: detection and recovery"
    claim: damage_auc_mse
  - file: 09_real_robot
    title: "9. The real robot"
    claim: rig_om_over_nn
  - file: 10_your_own_arm
    title: "10. Your own arm"
    claim: byo_om_over_nn
pages:
  - file: results
    title: "Results"
  - file: decisions
    title: "Decisions and known limits"
  - file: measurements
    title: "Measurements"
  - file: cli
    title: "The command line"
  - file: package
    title: "The package"
