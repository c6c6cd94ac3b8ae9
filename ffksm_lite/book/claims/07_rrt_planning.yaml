# 07: RRT

- id: rrt_collided
  text: 'RRT: planned paths that collide on the true robot'
  better: lower
  how: every plan replayed in pybullet (07_rrt_planning)
  paper: '(Fig. 3b: collision-free)'
  paper_source: Fig. 3b
  target: 0.0
  target_source: required
  floor: 0.0

- id: rrt_true_success
  text: 'RRT: problems solved on the true robot (collision-free and true goal error within the tolerance)'
  better: higher
  how: forward kinematics of the executed final configuration vs the goal; tolerance 20 mm, stated before measuring
    (07_rrt_planning)
  paper: (Fig. 3b shows one plan)
  paper_source: Fig. 3b
  floor: 0.5
  floor_note: 'half the problems solved; no target: the paper reports no rate'
  book_floor: 0.8
  book_floor_note: 'the worst of the book runs recorded at this scale (2 runs of 20 problems, 2026-12-18 and 12-21: 0.90-0.95 (one problem is 0.05)), 10% further, rounded outward'

- id: rrt_true_goal_error_median_mm
  text: 'RRT: true end-effector goal error of the executed plans, median'
  better: lower
  how: as rrt_true_success
  book_floor: 2.2
  book_floor_note: 'the book run recorded with the IK stopping at 0.5 mm (20 problems, one thread, 2026-12-24: 1.95 mm; 4.13
    at the paper''s 3.2 mm, 5.0 from the end effector''s masks alone, 8.0 at the voxel-IoU threshold), 10% further, rounded
    outward'
  bar_changed: 'the book floor moved from 5.5 to 4.6 when the end effector''s position was supervised (4.13 mm), and to 2.2
    when the goal''s IK stopped at 0.5 mm rather than 3.2 (1.95 mm)'

- id: rrt_time_max_s
  text: 'RRT: planning time, worst problem'
  better: lower
  how: wall time (07_rrt_planning)
  target: 30.0
  target_source: 'the book''s goal: every problem inside the planner''s 30 s limit'

- id: collision_false_alarms
  text: 'self-model collision test: false alarms on random configurations'
  better: lower
  how: share of free configurations called colliding (07_rrt_planning)
  target: 0.03
  target_source: 'the book''s goal: a collision test that rarely refuses a free pose'

- id: collision_false_alarms_clear
  text: 'self-model collision test: false alarms among configurations clear of the planner''s margin'
  better: lower
  how: 'share of the configurations with no link within the margin of an obstacle or the ground that are called
    colliding: the model''s own error, without the alarms the margin raises by design (07_rrt_planning)'

- id: collision_misses
  text: 'self-model collision test: misses on random configurations'
  better: lower
  how: share of colliding configurations called free (07_rrt_planning)
  target: 0.0
  target_source: a planner's safety
