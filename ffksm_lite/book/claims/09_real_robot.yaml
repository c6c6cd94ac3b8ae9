# 09: the real robot

- id: protocol_example_bytes
  kind: check
  text: the LX move packet equals the servo manual's example byte for byte (1 = yes)
  better: higher
  how: ffksm_lite.rig.protocol.encode (09_real_robot)
  target: 1.0
  target_source: the servo manual
  floor: 1.0

- id: rig_dataset_complete
  kind: check
  text: the rig filled its dataset and the film gave a sample for most commands (1 = yes)
  better: higher
  how: rig samples == asked, video samples >= 80% of the filmed commands (09_real_robot)
  target: 1.0
  target_source: book
  floor: 1.0

- id: rig_seg_body_iou
  text: 'rig frames segmented vs the simulator''s exact masks: body IoU'
  better: higher
  how: 09_real_robot
  target: 0.95
  target_source: chapter 2's target
  floor: 0.9
  floor_note: the emulated rig adds noise and lighting drift

- id: video_seg_iou
  text: 'ingested video frames segmented vs the exact masks: body IoU'
  better: higher
  how: 09_real_robot
  target: 0.95
  target_source: chapter 2's target
  floor: 0.9
  floor_note: as rig_seg_body_iou

- id: rig_om_over_nn
  text: 'self-model trained on the rig''s samples, scored on filmed poses: OM / NN'
  better: lower
  how: 09_real_robot
  paper: OM below NN (Fig. 5)
  paper_source: Fig. 5
  target: 1.0
  target_source: 'paper: OM beats NN'
  floor: 1.0
  strict: true
  book_floor: 0.33
  book_floor_note: 'the worst of the book runs recorded at this scale (8 runs of the rig''s 400 images at 1,500 steps, 2026-12-18 to 12-21: 0.270-0.296), 10% further, rounded outward'

- id: rig_iou_vs_truth
  text: 'rig self-model''s rendered silhouettes vs the simulator''s truth: IoU'
  better: higher
  how: 09_real_robot
  floor: 0.5
  floor_note: 'written before the first run; no target: the rig model trains for minutes'
  book_floor: 0.62
  book_floor_note: 'the worst of the book runs recorded at this scale (8 runs at 1,500 steps, 2026-12-18 to 12-21: 0.690-0.698), 10% further, rounded outward'
