# 01: data collection

- id: camera_centre_error
  kind: check
  text: J projects to the image centre at 1 m (largest error of depth, u and v)
  better: lower
  how: the sim camera's pinhole model (01_data_collection)
  paper: 1 m, aimed at J
  paper_source: Methods, Data Collection
  target: 1.0e-09
  target_source: float64 round-off
  floor: 1.0e-09
  strict: true

- id: feedback_rule_outcomes
  kind: check
  text: the feedback rule captures a free move and flags a move into the floor (1 = both)
  better: higher
  how: two commands on the simulated arm (01_data_collection)
  paper: 0.5 deg / 1 s rule
  paper_source: Methods, Data Collection
  target: 1.0
  target_source: paper
  floor: 1.0

- id: schedule_prefix_covers_grid
  kind: check
  text: the first 400 babbling commands visit all 21 grid values of every joint (1 = yes)
  better: higher
  how: ffksm_lite.collection.babble.BabbleSchedule (01_data_collection)
  paper: 9 deg grid over the action space
  paper_source: Methods, Data Collection
  target: 1.0
  target_source: book
  floor: 1.0

- id: capture_error_deg
  kind: check
  text: recorded angles lie within the capture tolerance of their commands (largest joint error)
  better: lower
  how: max over samples and joints of |reached - commanded| (01_data_collection)
  paper: 0.5 deg (the capture rule)
  paper_source: Methods, Data Collection
  target: 0.5
  target_source: paper
  floor: 0.5

- id: ee_projection_gap_px
  text: 'the projected end effector (forward kinematics) lands on its exact mask: median gap'
  better: lower
  how: median over frames of the pixel distance from the projected FK point to the mask (01_data_collection)
  target: 1.0
  target_source: 'book: angles and images agree to a pixel'
  floor: 1.0
  strict: true

- id: rerender_iou_min
  kind: check
  text: 're-posing the arm at a sample''s recorded angles renders its image: worst silhouette IoU'
  better: higher
  how: pybullet exact masks, 8 samples (01_data_collection)
  target: 0.95
  target_source: book
  floor: 0.95
  strict: true

- id: ee_projection_gap_max_px
  text: 'the projected end effector lands on its exact mask: worst gap'
  better: lower
  how: as ee_projection_gap_px, max over frames (the cube is about 5 px wide)
  target: 3.0
  target_source: book
  floor: 3.0
  strict: true

- id: dropped_in_samples
  kind: check
  text: commands dropped as collisions that appear among the samples
  better: lower
  how: 01_data_collection
  target: 0.0
  target_source: required
  floor: 0.0

- id: splits_as_paper
  kind: check
  text: 'splits are the paper''s: 1/6 test, 8:2 train:validation (1 = yes)'
  better: higher
  how: 01_data_collection
  paper: 10,000 train/validation (8:2), 2,000 test
  paper_source: Methods, Data Collection
  target: 1.0
  target_source: paper
  floor: 1.0

- id: collision_share
  text: babbling commands dropped as collisions
  better: lower
  how: collisions / commands of the chapter's collection (01_data_collection)
