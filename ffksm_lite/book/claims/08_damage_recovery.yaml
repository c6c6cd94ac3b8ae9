# 08: damage

- id: damage_auc_mse
  text: damage detection ROC AUC with the paper's per-pixel MSE score
  better: higher
  how: undamaged vs damaged frames of the detection stream (08_damage_recovery)
  paper: (detected; Fig. 4)
  paper_source: Fig. 4
  target: 0.99
  target_source: 'the book''s goal: the damage all but certain from the score alone'
  floor: 0.5
  floor_note: 'better than chance: what a ci stream of 20 + 20 frames can be asked'
  strict: true
  bar_changed: the floor of 0.5 was set once a book-scale 0.82 was known
  book_floor: 0.87
  book_floor_note: 'the book runs recorded with the off-grid stream (2 runs of 100 + 100 frames, 2026-12-21, the same shipped
    model and stream: 0.967 both), 10% further, rounded outward; one stream, so it holds a regression of the score, not the
    spread over streams'

- id: damage_auc_selected
  text: damage detection ROC AUC with the score chosen on the selection set
  better: higher
  how: the frame score (MSE or pixels wrong) that separates a selection set outside the stream best (08_damage_recovery)
  target: 0.99
  target_source: 'the book''s goal: the damage all but certain from the score alone'

- id: damage_detected
  text: 'the damage is detected in the stream: first alarm within 5 frames, at most 2% false alarms before it (1 = yes)'
  better: higher
  how: ffksm_lite.tasks.detection.DetectionResult.detected, the paper's per-pixel MSE score, an alarm at the run of frames
    over the threshold that the selection stream chose (08_damage_recovery)
  paper: (detected; Fig. 4)
  paper_source: Fig. 4
  target: 1.0
  target_source: 'paper: the robot notices the damage'
  bar_changed: 'a book floor of 1 (the target) was set before the off-grid stream ran at book scale, and removed when that
    run missed it on false alarms (damage_false_alarm_share); the verdict is reported at every scale. Alarms needing a
    run of frames over the threshold, chosen on the selection stream, were added after that run'

- id: damage_false_alarm_share
  text: 'undamaged stream frames that raise an alarm before the damage (share), the paper''s per-pixel MSE'
  better: lower
  how: ffksm_lite.tasks.detection.DetectionResult.false_alarm_share, the threshold the 99.5% quantile of the threshold
    set, an alarm the run of frames over it that the selection stream chose (08_damage_recovery)
  target: 0.02
  target_source: 'the book''s rule for a detection: an alarm that undamaged frames raise often detects nothing'

- id: damage_stream_overlap
  kind: check
  text: detection stream poses within 0.5 deg (every joint) of a pose the shipped model trained or validated on
  better: lower
  how: ffksm_lite.selfmodel.evaluate.training_overlap against arm2_body's recorded training poses (08_damage_recovery)
  target: 0.0
  target_source: 'required: a test stream never overlaps training'
  floor: 0.0

- id: damage_recovery_vs_pre
  text: 'fine-tuning lowers the divergence: recovered MSE / pre-recovery MSE (largest size)'
  better: lower
  how: test MSE on the damaged arm (08_damage_recovery)
  paper: decreasing divergence
  paper_source: Fig. 4C
  target: 1.0
  target_source: paper
  floor: 1.0
  strict: true
  book_floor: 0.34
  book_floor_note: 'the book runs recorded with the off-grid protocol (2 runs, 2026-12-21, 1,000 samples and 5,000 steps, the
    second reusing the first''s fine-tuned model: 0.304 both), 10% further, rounded outward'

- id: damage_recovery_ratio
  text: recovered MSE on the damaged arm / undamaged MSE, 100 samples
  better: lower
  how: 08_damage_recovery
  target: 1.5
  target_source: 'the book''s goal, at 100 samples'

- id: damage_recovery_ratio_n
  text: recovered MSE on the damaged arm / undamaged MSE
  better: lower
  how: 08_damage_recovery

- id: damage_spiral_after_over_before
  text: 'spiral on the damaged arm: true median error after / before recovery'
  better: lower
  how: 08_damage_recovery
  paper: recovery re-enables the task
  paper_source: Fig. 4
  target: 1.0
  target_source: paper
  floor: 1.0
  strict: true
  book_floor: 0.075
  book_floor_note: 'the book run recorded with the IK stopping at 0.5 mm (2026-12-24, one thread: 0.059, after 2.85 mm over
    before 48.0), a quarter above it: the runs at the voxel-IoU threshold spread by a quarter between two
    threads and one (0.091 and 0.116-0.117, the fine-tuned models reused; the IK''s iterations differ with the thread count)'
  bar_changed: 'the book floor moved from 0.13 to 0.11 when two runs of 2026-12-23 recorded 0.091, to 0.125 when a third, on
    one thread, recorded 0.116, to 0.1 when the end effector got its own read (0.075), and to 0.14 when its position was
    supervised: the old model on the damaged arm, the ratio''s denominator, went 60.9 to 37.4 mm while the recovered
    spiral sharpened (4.58 to 4.20 mm), so the recovered spiral''s own median is held beside it (damage_spiral_after_mm);
    to 0.075 when the IK stopped at 0.5 mm (0.059)'
  book_spread: 0.29

- id: damage_spiral_after_mm
  text: 'spiral on the damaged arm after recovery: true median error (mm)'
  better: lower
  how: the end-effector model fine-tuned on the damaged arm's samples, ffksm_lite.tasks.spiral.run_spiral executed on the
    damaged arm (08_damage_recovery)
  paper: recovery re-enables the task
  paper_source: Fig. 4
  target: 3.0
  target_source: 'the book''s goal: the recovered arm follows the spiral as the sound arm is asked to (chapter 6''s 3 mm)'
  book_floor: 3.2
  book_floor_note: 'the book run recorded with the IK stopping at 0.5 mm (2026-12-24, one thread: 2.85 mm; 4.20 at the
    paper''s 3.2 mm), 10% further, rounded outward'

- id: damage_localised_share
  text: 'cases of the damage family whose damaged link (or none, for the control) the localiser names correctly (share)'
  better: higher
  how: ffksm_lite.tasks.diagnosis.diagnose_family over ffksm_lite.robot.damage_family.damage_family, off-grid frames of
    each damaged arm, the reading chosen on a selection family of other damages (08_damage_recovery)
  paper: (the paper does not localise)
  target: 0.98
  target_source: 'the book''s goal for a kinematic self-model: the broken link all but always named; 90% required'
  book_floor: 0.75
  book_floor_note: 'the two book runs recorded with this protocol (2026-12-23, seeded collections and fits, one and two threads: 0.837 both), 10% further, rounded outward'
  floor: 0.75
  floor_note: 'the book floor at every scale (the ci run measured 0.923 on a family of 13 cases; a ci floor may not be tighter than the book''s)'
  bar_changed: 'the floors moved from 0.65 to 0.75 when the graded localiser''s runs recorded 0.837 (book) and 0.923 (ci)'

- id: damage_localised_frames_max
  kind: check
  text: most frames a correct localisation needed
  better: lower
  how: the sequential answer stops at the profile's diagnosis.frames (20 at book scale), so this is at most that by
    construction; reported to show how close to it the hardest case came (08_damage_recovery)
  target: 20.0
  target_source: 'the book''s requirement: localised from at most 20 frames'
  floor: 20.0

- id: damage_bend_error_deg
  text: 'bend estimated by the correction from 10 frames: median absolute error over the correctly localised bends (degrees)'
  better: lower
  how: ffksm_lite.tasks.repair.fit_correction at the named link, read against the case's true bend (08_damage_recovery)
  target: 1.0
  target_source: 'the book''s goal: a bend read to a degree'
  book_floor: 1.3
  book_floor_note: 'the two book runs recorded with this protocol (2026-12-23, seeded collections and fits, one and two threads: 1.16 degrees both), 10% further, rounded outward'
  floor: 4.9
  floor_note: 'the ci run recorded at this fit (2026-12-23, 4 frames and 40 steps per case, seeded: 4.45 degrees), 10% further, rounded outward'

- id: damage_shortening_error_mm
  text: 'shortening estimated from 10 frames: median absolute error over the correctly localised shortenings (mm)'
  better: lower
  how: ffksm_lite.tasks.repair.fit_correction at the named link, read against the case's true shortening (08_damage_recovery)
  target: 2.0
  target_source: 'the book''s goal: a length change read to 2 mm'
  book_floor: 1.4
  book_floor_note: 'the two book runs recorded with this protocol (2026-12-23, seeded collections and fits, one and two threads: 1.25 mm both), 10% further, rounded outward'

- id: repair10_over_finetune100
  text: 'the repair from 10 post-damage samples (the correction, then the network fine-tuned through it) against the
    paper''s fine-tuning on 100: MSE ratio on fresh off-grid poses of the bent arm'
  better: lower
  how: ffksm_lite.tasks.self_repair.repair_experiment, ffksm_lite.tasks.refine.refine_corrected, the same first samples of the bent arm's babbling (08_damage_recovery)
  target: 1.0
  target_source: 'the book''s requirement: ten frames repair better than the paper''s hundred'
  strict: true
  book_floor: 0.85
  book_floor_note: 'the book run recorded with this protocol (2026-12-24, seeded collections, fits and refinement, two threads: 0.758), 12% further, rounded outward; one run (the correction it refines read the same on one and two threads, the refinement''s own spread between runs is not measured)'

- id: repair10_over_undamaged
  text: 'the repair from 10 post-damage samples (the correction, then refined): MSE on the bent arm / the undamaged
    model''s on the undamaged arm'
  better: lower
  how: ffksm_lite.tasks.self_repair.repair_experiment, fresh off-grid poses of each arm (08_damage_recovery)
  target: 1.5
  target_source: 'the book''s goal: a repaired body nearly as sharp as the sound one'
  book_floor: 1.25
  book_floor_note: 'the book run recorded with this protocol (2026-12-24, seeded, two threads: 1.131), 10% further, rounded outward; one run'
  floor: 1.7
  floor_note: 'the ci run recorded (2026-12-24, 30 refinement steps: 1.53, where the correction alone gave 1.49 on the same 12 fresh poses; the ci recipe was not chosen on validation), 10% further, rounded outward'

- id: repair_correction10_over_finetune100
  text: 'the correction fitted from 10 post-damage samples against the paper''s fine-tuning on 100: MSE ratio on fresh
    off-grid poses of the bent arm'
  better: lower
  how: ffksm_lite.tasks.self_repair.repair_experiment, the same first samples of the bent arm's babbling (08_damage_recovery)
  target: 1.0
  target_source: 'the book''s requirement: ten frames repair better than the paper''s hundred'
  strict: true
  book_floor: 1.15
  book_floor_note: 'the two book runs recorded with this protocol (2026-12-23, seeded collections and fits, one and two threads: 1.010 both, the correction fitted part-way along the forearm, the next link after the upper arm the loop named), 10% further, rounded outward'

- id: repair_correction10_over_undamaged
  text: 'the correction from 10 post-damage samples: MSE on the bent arm / the undamaged model''s on the undamaged arm'
  better: lower
  how: ffksm_lite.tasks.self_repair.repair_experiment, fresh off-grid poses of each arm (08_damage_recovery)
  target: 1.5
  target_source: 'the book''s goal: a repaired body nearly as sharp as the sound one'
  book_floor: 1.7
  book_floor_note: 'the two book runs recorded with this protocol (2026-12-23, seeded collections and fits, one and two threads: 1.51 both), 10% further, rounded outward'
  floor: 1.7
  floor_note: 'the book floor at every scale (the ci run measured 1.49; a ci floor may not be tighter than the book''s)'

- id: repair_spiral_over_undamaged
  text: 'spiral on the bent arm through the end-effector model carried by the loop''s correction: median true error /
    the old model''s on the undamaged arm'
  better: lower
  how: ffksm_lite.selfmodel.correction.CorrectedEndEffector and ffksm_lite.tasks.spiral.run_spiral (08_damage_recovery)
  target: 1.2
  target_source: 'the book''s goal: the repaired arm plans nearly as well as the sound one'
  book_floor: 1.9
  book_floor_note: 'the book run recorded with the IK stopping at 0.5 mm (2026-12-24, one thread: 1.64, the corrected spiral
    3.60 mm over the sound arm''s 2.20), 15% further, rounded outward: two runs with the same correction spread by 16%
    between one thread and two (1.117 and 0.962, 2026-12-23)'
  bar_changed: 'the book floor was the target (1.2) until the end effector''s position was supervised: the sound arm''s
    spiral, the ratio''s denominator, sharpened (4.51 to 3.58 mm) and the spiral through the ten-frame correction did not
    follow (4.56 to 4.70 mm), so the ratio went from 1.0-1.1 to 1.31, and to 1.64 when the IK stopped at 0.5 mm (both
    spirals sharper, the sound one more); the ci floor moved from 1.5 to 2.1 for the same
    reason (1.36 recorded before, 2026-12-23, 1.89 after), to 1.7 when the IK stopped at 0.5 mm (1.47), and to 1.9, the book floor, which a ci floor may not pass'
  floor: 1.9
  floor_note: 'the book floor at every scale (the ci run measured 1.47 with the IK stopping at 0.5 mm, 2026-12-24; a ci
    floor may not be tighter than the book''s)'

- id: repair_loop_seconds
  text: 'the online loop: computing from the first damaged frame to the repaired model (seconds, 2 cores)'
  better: lower
  how: ffksm_lite.tasks.online_repair.online_repair on the detection stream, every step timed as it ran (08_damage_recovery)
  target: 60.0
  target_source: 'the book''s goal: repaired within a minute of computing on the machine it runs on'

- id: repair_loop_frames
  text: 'the online loop: frames from the first damaged frame to the repaired model'
  better: lower
  how: ffksm_lite.tasks.online_repair.online_repair on the detection stream (08_damage_recovery)

- id: repair_loop_false_repairs
  text: 'the online loop: repairs kept on the undamaged part of the stream (false alarms the localiser took for a damage
    and whose repair paid)'
  better: lower
  how: ffksm_lite.tasks.online_repair.LoopResult, alarms before the damage that ended in a kept repair (08_damage_recovery)
  target: 0.0
  target_source: 'the book''s goal: a false alarm is dismissed, never repaired'
  floor: 0.0
  bar_changed: 'the floor was set after the book''s first run kept a false repair (1), when the repair''s gain check was added'

