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
  floor_note: better than chance; the book-scale 0.82 misses the target
  strict: true

- id: damage_auc_selected
  text: damage detection ROC AUC with the score chosen on the selection set
  better: higher
  how: the frame score (MSE or pixels wrong) that separates a selection set outside the stream best (08_damage_recovery)
  target: 0.99
  target_source: 'the book''s goal: the damage all but certain from the score alone'

- id: damage_detected
  text: the damage is detected in the stream (1 = yes)
  better: higher
  how: 08_damage_recovery
  target: 1.0
  target_source: Fig. 4
  floor: 1.0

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
