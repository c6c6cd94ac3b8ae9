# 02: segmentation

- id: seg_body_iou
  text: 'segmented body masks vs the simulator''s exact masks: IoU'
  better: higher
  how: mean IoU over frames, robust median background (02_segmentation)
  paper: (masks shown, Ext. Data Fig. 1)
  paper_source: Ext. Data Fig. 1
  target: 0.95
  target_source: book
  floor: 0.95

- id: seg_ee_iou
  kind: check
  text: 'segmented end-effector masks vs the exact masks: IoU'
  better: higher
  how: mean IoU over frames, robust median background (02_segmentation)
  paper: (masks shown, Ext. Data Fig. 1)
  paper_source: Ext. Data Fig. 1
  target: 0.9
  target_source: book
  floor: 0.9

- id: seg_literal_median_loss
  text: 'the paper''s literal median background loses body pixels: IoU robust minus literal'
  better: higher
  how: body IoU with the robust median minus that with the literal one (02_segmentation)
  target: 0.0
  target_source: book's finding
  floor: 0.0
  strict: true

- id: seg_body_iou_literal
  text: 'segmented body masks with the paper''s literal median background: IoU'
  better: higher
  how: mean IoU over frames (02_segmentation)
  target: 0.95
  target_source: book
