# 03: the self-model

- id: xprime_spread_m
  text: 'X'' undoes the first two joints: the same body points at different (A0, A1) coincide (spread)'
  better: lower
  how: max spread in X' of the same surface points at three poses differing only in A0, A1 (03_self_model)
  target: 1.0e-09
  target_source: float64 round-off
  floor: 1.0e-09
  strict: true

- id: model_size_kb
  text: self-model size
  better: lower
  how: float32 parameters x 4 bytes / 1000 (ffksm_lite.selfmodel.model)
  paper: 333 KB
  paper_source: Introduction
  target: 333.0
  target_source: paper
  floor: 333.0

- id: ch3_om_over_black
  text: 'chapter 3''s training run: OM test MSE / all-black MSE'
  better: lower
  how: test split of the chapter's dataset, 64 samples per ray (03_self_model)
  target: 1.0
  target_source: learns at all
  floor: 1.0
  strict: true

- id: ch3_om_over_nn
  text: 'chapter 3''s training run: OM / Nearest Neighbour test MSE'
  better: lower
  how: test split of the chapter's dataset (the paper's protocol), segmented masks (03_self_model)
  paper: OM below NN (Fig. 5)
  paper_source: Fig. 5
  target: 1.0
  target_source: 'paper: OM beats NN'
  floor: 1.0
  strict: true

- id: ch3_collapses
  text: short runs that collapse to all black without the restart trick
  better: lower
  how: runs whose peak validation pixel stays below the black threshold (03_self_model)
  paper: restart when only black is predicted
  paper_source: Methods, Resolving Initial Training Challenges
