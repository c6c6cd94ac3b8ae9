# 05 and the shipped checkpoints

- id: om_mse
  text: per-pixel MSE of the self-model against the segmented masks
  better: lower
  how: mean over test images, 64 samples per ray (ffksm_lite.selfmodel.evaluate.evaluate_model)
  paper: 0.0046 (Arm 2, OM)
  paper_source: Fig. 5
  target: 0.0046
  target_source: paper

- id: om_mse_exact
  text: per-pixel MSE of the self-model against the simulator's exact masks
  better: lower
  how: as om_mse, against the exact silhouettes (ffksm_lite.selfmodel.evaluate.evaluate_model)
  paper: 0.0046 (Arm 2, OM; segmented truth)
  paper_source: Fig. 5
  target: 0.004
  target_source: 'the book''s goal: sharper than the paper''s 0.0046, a 2-degree image (a 1-degree one is 0.0023, measured)'
  book_floor: 0.0025
  book_floor_note: 'the shipped arm2_body re-scored in chapter 5 at book scale (0.00234 on 300 off-grid poses) plus three
    standard errors of those poses (3 x 0.00080 / sqrt(300) = 0.00014, the SD of its 2,000-pose record), rounded up: its
    weights are fixed, so a fresh test set is all a re-run varies; derived again whenever the model is re-shipped'

- id: om_mse_other_arm
  text: per-pixel MSE of the self-model against the segmented masks
  better: lower
  how: as om_mse; an arm whose Fig. 5 bar the paper gives only as a plot
  paper: (Fig. 5 bar)
  paper_source: Fig. 5

- id: om_mse_exact_other_arm
  text: per-pixel MSE of the self-model against the simulator's exact masks
  better: lower
  how: as om_mse_exact
  book_floor: 0.0026
  book_floor_note: 'the shipped arm1_body re-scored in chapter 5 at book scale (0.00243 on 300 off-grid poses) plus three
    standard errors (3 x 0.0010 / sqrt(300) = 0.00017, the SD of its 500-pose record), rounded up; as om_mse_exact'

- id: om_over_nn
  text: self-model / Nearest Neighbour per-pixel MSE
  better: lower
  how: 'NN: the train-split image with the nearest joint angles (L2); segmented masks (ffksm_lite.selfmodel.evaluate)'
  paper: OM below NN (Fig. 5)
  paper_source: Fig. 5
  target: 0.45
  target_source: 'the book''s goal: less than half of Nearest Neighbour''s error'
  floor: 0.52
  floor_note: the book's first bar (0.52 x NN), judged on the shipped models' recorded scores; chapter 5 asserts
    it against the exact masks on its own off-grid poses (om_over_nn_exact)

- id: om_over_nn_exact
  text: self-model / Nearest Neighbour per-pixel MSE against the exact masks
  better: lower
  how: as om_over_nn, both scored against the exact silhouettes (ffksm_lite.selfmodel.evaluate; chapter 5 re-renders NN from
    the recorded training poses)
  target: 0.45
  target_source: 'the book''s goal: less than half of Nearest Neighbour''s error'
  floor: 0.52
  floor_note: the book's first bar (0.52 x NN), asserted in chapter 5 on fresh off-grid poses
  book_floor: 0.24
  book_floor_note: 'the worse of the two shipped body models re-scored in chapter 5 at book scale (arm1_body 0.205, arm2_body
    0.202, 300 off-grid poses each) times one plus three relative standard errors of the ratio (0.135, taking OM''s and NN''s
    errors as independent, which overstates it, from their recorded SDs), rounded up; as om_mse_exact'

- id: nn_mse
  text: 'Nearest Neighbour baseline: per-pixel MSE'
  better: lower
  how: ffksm_lite.selfmodel.evaluate.baseline_mse
  paper: '0.0102'
  paper_source: the authors' released code and weights on their own simulated robot, measured on this kind of 2-core
    machine, 2026-12-13

- id: rs_mse
  text: 'Random Selection baseline: per-pixel MSE'
  better: lower
  how: ffksm_lite.selfmodel.evaluate.baseline_mse
  paper: '0.032'
  paper_source: the authors' released code and weights on their own simulated robot, measured on this kind of 2-core
    machine, 2026-12-13

- id: black_mse
  text: 'all-black image: per-pixel MSE'
  better: lower
  how: ffksm_lite.selfmodel.evaluate.baseline_mse
  paper: '0.0227'
  paper_source: the authors' released code and weights on their own simulated robot, measured on this kind of 2-core
    machine, 2026-12-13

- id: silhouette_iou
  text: 'rendered silhouette (> 0.5) vs the segmented mask: IoU'
  better: higher
  how: ffksm_lite.selfmodel.evaluate.evaluate_model

- id: test_overlap
  kind: check
  text: test poses within 0.5 deg (every joint) of a pose of the training run
  better: lower
  how: ffksm_lite.selfmodel.evaluate.training_overlap against the training set's train and validation poses
  target: 0.0
  target_source: 'required: a test set never overlaps training'
  floor: 0.0

- id: rescore_z
  text: 'a shipped model re-scored on fresh off-grid poses agrees with its record: abs(fresh - recorded) / SE'
  better: lower
  how: SE of the difference of the two means, from the recorded per-image SD and both sets' sizes (05_morphology_and_evaluation)
  target: 4.0
  target_source: four standard errors
  floor: 4.0

- id: voxel_iou
  text: 'predicted 3D body vs the simulator''s true body: voxel IoU'
  better: higher
  how: 100x100x64 query points, threshold chosen on validation poses (ffksm_lite.selfmodel.evaluate.evaluate_3d)
  paper: (not measurable on the real robot)
  paper_source: Results, Morphology Prediction
  target: 0.7
  target_source: 'the book''s goal: most of the true body, and little else'
  floor: 0.45
  floor_note: says the body is there at all; set after the book-scale 0.50-0.55 was known, so it is
    no claim
  book_floor: 0.65
  book_floor_note: 'the worse of the two shipped body models in chapter 5 at book scale (arm1_body 0.681 on 50 off-grid poses,
    SD 0.052) minus three standard errors (0.022), rounded down; it binds both (arm2_body''s 0.715, SD 0.038, alone would
    allow 0.699); as om_mse_exact'
  bar_changed: the floor of 0.45 was set once the book-scale 0.50-0.55 was known

- id: voxel_iou_per_ray
  text: 'predicted 3D body read along each ray vs the simulator''s true body: voxel IoU'
  better: higher
  how: 100x100x64 query points; where a ray's pixel shows the body, its samples that reach a share of the ray's peak, share
    and pixel level chosen on validation poses (ffksm_lite.selfmodel.query.RayRead)
  paper: (not measurable on the real robot)
  paper_source: Results, Morphology Prediction
  target: 0.77
  target_source: 'the book''s goal: a 3D body as sharp as the exact one with every joint one degree off (0.77 on the Arm 2 poses
    it was first measured on, 0.76 to 0.80 on others: chapter 5 measures it beside the model)'
  floor: 0.65
  floor_note: 'the worse of the two shipped body models in chapter 5 at ci scale (arm1_body 0.695 on 8 off-grid poses, SD
    0.040) minus three standard errors (0.043), rounded down'
  book_floor: 0.69
  book_floor_note: 'the worse of the two shipped body models in chapter 5 at book scale (arm1_body 0.707 on 50 off-grid poses,
    SD 0.038) minus three standard errors (0.016), rounded down; it binds both (arm2_body''s 0.725, SD 0.047, alone would
    allow 0.705); the shipped records'' own 50 test poses gave 0.719 and 0.726'

- id: voxel_iou_ee
  text: 'predicted end-effector link vs its true geometry: voxel IoU'
  better: higher
  how: as voxel_iou, the end-effector link only (ffksm_lite.selfmodel.evaluate.evaluate_3d)

- id: ee_error_median_mm
  text: 'end-effector estimate vs forward kinematics: median error'
  better: lower
  how: the occupancy-weighted mean of the end-effector model's occupied points above the end-effector read's threshold,
    chosen on validation poses (ffksm_lite.selfmodel.ee_read; ffksm_lite.selfmodel.evaluate.end_effector_errors_mm)
  target: 3.0
  target_source: 'the book''s goal: a half-degree end effector (0.5 deg on every joint moves it 3 mm, measured)'
  floor: 10.0
  floor_note: the book's first bar (10 mm), asserted at every scale
  book_floor: 3.5
  book_floor_note: 'the shipped arm2_ee (its position supervised) in chapter 5 at book scale, read at its end-effector
    threshold (2.88 mm on 200 off-grid poses), plus two and a half standard errors of a median (2.5 x 1.2533 x 2.90 mm /
    sqrt(200) = 0.64 mm, the SD of its 200-pose record), rounded down to stay within a quarter of the figure'
  bar_changed: 'the book floor moved from 8.7 to 5.0 when the end effector got its own read (chapter 5 measured 7.64 mm at the
    voxel-IoU threshold (0.14), 4.17 mm at the read''s (0)), and to 3.5 when its position was supervised beside its masks
    (2.88 mm)'

- id: ee_error_p90_mm
  text: 'end-effector estimate vs forward kinematics: 90th percentile error'
  better: lower
  how: as ee_error_median_mm
  book_floor: 8.7
  book_floor_note: 'the shipped arm2_ee (its position supervised) in chapter 5 at book scale, read at its end-effector
    threshold (7.87 mm on 200 off-grid poses), 10% further, rounded outward'
  bar_changed: 'the book floor moved from 9.6 to 8.7 when the end effector''s position was supervised beside its masks (8.66
    mm before, from its masks alone)'

- id: ee_mse
  text: 'end-effector model: per-pixel MSE against the segmented blue masks'
  better: lower
  how: ffksm_lite.selfmodel.evaluate.evaluate_model
