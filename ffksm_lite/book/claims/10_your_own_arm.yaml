# 10: your own arm (the book's desk_arm package, or a reader's description)

- id: byo_description_read
  kind: check
  text: a published description (xacro, package:// meshes in mm, continuous yaw, gripper) read into the four-joint
    arm (1 = yes)
  better: higher
  how: ffksm_lite.robot.description.load_description, no edit by hand (10_your_own_arm)
  target: 1.0
  target_source: 'the book''s goal: a published description reads without ROS'
  floor: 1.0

- id: byo_fk_error
  kind: check
  text: 'forward kinematics of the read description vs pybullet''s own: largest difference (m, rotation entries)'
  better: lower
  how: every link at 6 random poses, held fingers included (10_your_own_arm)
  target: 1.0e-06
  target_source: book
  floor: 1.0e-06

- id: byo_seg_body_iou
  text: 'your own arm, painted as the paper paints its arm: segmented body vs exact masks, IoU'
  better: higher
  how: ffksm_lite.collection.checks.check_collection on a small off-grid collection (10_your_own_arm)
  target: 0.95
  target_source: chapter 2's target
  floor: 0.9
  floor_note: the warning threshold of every collection

- id: byo_seg_ee_iou
  text: 'your own arm, painted: segmented end effector vs exact masks, IoU'
  better: higher
  how: ffksm_lite.collection.checks.check_collection, frames where the end effector shows (10_your_own_arm)
  target: 0.9
  target_source: the warning threshold of every collection
  floor: 0.9

- id: byo_kept_colours_ee_iou
  kind: check
  text: 'the desk arm in its own colours: segmented end effector vs exact masks, IoU'
  better: lower
  how: ffksm_lite.collection.checks.check_collection, --paint keep (10_your_own_arm)
  target: 0.9
  target_source: 'book''s finding: a description''s own colours defeat the paper''s colour rule'
  floor: 0.9
  strict: true

- id: byo_reach_m
  text: 'your own arm''s reach: farthest moving geometry from J + 5%, to the cm (m)'
  better: lower
  how: RobotModel.reach_ball_m, stored with every model trained on it (10_your_own_arm)

- id: byo_border_share_at_1m
  text: 'the desk arm with the book''s camera (1 m from J): frames whose silhouette touches the border'
  better: higher
  how: ffksm_lite.collection.checks.check_collection (10_your_own_arm)
  target: 0.0
  target_source: 'book''s finding: a longer arm leaves the book''s view, and the collection says so'
  floor: 0.0
  strict: true

- id: byo_border_share_advised
  text: 'your own arm with the camera at the advised distance: frames whose silhouette touches the border'
  better: lower
  how: ffksm_lite.collection.checks.check_collection on the training collection (10_your_own_arm)
  target: 0.0
  target_source: 'book: the reach ball fits the view'
  floor: 0.0

- id: byo_om_over_nn
  text: 'your own arm, the book''s recipe unchanged: self-model / Nearest Neighbour MSE against exact masks'
  better: lower
  how: fresh off-grid poses (10_your_own_arm)
  paper: OM below NN (Fig. 5)
  paper_source: Fig. 5
  target: 0.45
  target_source: 'the book''s goal for its own arms (om_over_nn)'
  floor: 1.0
  floor_note: 'OM below NN: what a ci run of a few hundred steps can be asked'
  strict: true
  book_floor: 0.31
  book_floor_note: 'the worst of the book runs recorded at this scale (2 runs at 1,500 steps, 2026-12-19 and 12-21: 0.279 both), 10% further, rounded outward'

- id: byo_om_over_black
  text: 'your own arm: self-model / all-black prediction MSE against exact masks'
  better: lower
  how: fresh off-grid poses (10_your_own_arm)
  floor: 1.0
  floor_note: a model that learned anything beats predicting nothing
  strict: true
  book_floor: 0.29
  book_floor_note: 'the worst of the book runs recorded at this scale (2 runs at 1,500 steps, 2026-12-19 and 12-21: 0.256-0.257), 10% further, rounded outward'

- id: byo_spiral_median_mm
  text: 'your own arm: the paper''s spiral by gradient IK through its end-effector model, true error median (mm)'
  better: lower
  how: executed on the simulated arm, error against forward kinematics (10_your_own_arm)

- id: byo_localised_share
  text: 'the desk arm''s damage family: cases whose damaged link (or none) the localiser names correctly (share)'
  better: higher
  how: ffksm_lite.tasks.diagnosis.diagnose_family with the desk arm's whole-body model, a small family read as given
    (10_your_own_arm)
  target: 0.9
  target_source: 'the book''s requirement for Arm 2 (chapter 8), asked of an arm of your own'
