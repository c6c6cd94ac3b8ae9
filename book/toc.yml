# Chapter order of ffksm-book: the paper's order. Each entry is a notebook in notebooks/ (without
# suffix). tests/test_notebooks.py checks that this list and notebooks/ agree; the HTML book
# is built from it. `reads` lists the chapters whose outputs in the run folder a chapter reads
# (the arm2 dataset chapter 1 collects): `reproduce` re-runs a chapter when one of them changed.
title: "Teaching Robots to Build Simulations of Themselves: an executable reproduction"
chapters:
  - file: 01_data_collection
    title: "1. Data collection"
  - file: 02_segmentation
    title: "2. Segmentation"
    reads: [01_data_collection]
  - file: 03_self_model
    title: "3. The self-model"
    reads: [01_data_collection]
  - file: 04_rendering_comparison
    title: "4. OM against NeRF's renderers"
    reads: [01_data_collection]
  - file: 05_morphology_and_evaluation
    title: "5. Morphology and evaluation"
  - file: 06_ik_spiral
    title: "6. Following a spiral by gradient IK"
  - file: 07_rrt_planning
    title: "7. Collision-free planning with RRT"
  - file: 08_damage_recovery
    title: "8. Damage: detection and recovery"
  - file: 09_real_robot
    title: "9. The real robot"
  - file: 10_your_own_arm
    title: "10. Your own arm"
