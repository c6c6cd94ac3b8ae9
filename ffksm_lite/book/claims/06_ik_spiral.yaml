# 06: IK along the spiral

- id: spiral_reached
  text: spiral waypoints reached on the true arm (share)
  better: higher
  how: executed IK solutions, pybullet (06_ik_spiral)
  target: 1.0
  target_source: every waypoint
  floor: 1.0

- id: spiral_error_median_mm
  text: 'spiral: true end-effector error, median'
  better: lower
  how: forward kinematics of the executed configuration vs the target point (06_ik_spiral)
  paper: (Fig. 3a, shown)
  paper_source: Fig. 3a
  target: 3.0
  target_source: 'the book''s goal: a half-degree self-model (0.5 deg on every joint moves the end effector 3 mm, measured; the first bar was 5 mm)'
  floor: 10.0
  floor_note: 'twice the book''s first bar of 5 mm: the end-effector model''s own median error is about 7 mm'

- id: spiral_error_p90_mm
  text: 'spiral: true end-effector error, 90th percentile'
  better: lower
  how: as spiral_error_median_mm
  target: 6.0
  target_source: 'the book''s goal, twice the median''s (the first bar was 10 mm)'

- id: spiral_solve_s_per_1000
  text: 'spiral: IK solve time per 1000 points'
  better: lower
  how: wall time of the solves (06_ik_spiral)
  target: 120.0
  target_source: 'the book''s goal: the whole spiral in two minutes on 2 CPU cores'
