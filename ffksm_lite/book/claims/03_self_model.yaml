# 03: the self-model

- id: xprime_spread_m
  kind: check
  text: 'X'' undoes the first two joints: the same body points at different (A0, A1) coincide (spread)'
  better: lower
  how: max spread in X' of the same surface points at three poses differing only in A0, A1 (03_self_model)
  target: 1.0e-09
  target_source: float64 round-off
  floor: 1.0e-09
  strict: true

- id: model_size_kb
  kind: check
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
  book_floor: 0.18
  book_floor_note: 'the worst of the book runs recorded at this scale (6 runs at 2,000 steps, 2026-12-18 to 12-21, same seed, the code changing between them: 0.157-0.161), 10% further, rounded outward'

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
  book_floor: 0.25
  book_floor_note: 'the worst of the book runs recorded at this scale (6 runs at 2,000 steps, 2026-12-18 to 12-21: 0.218-0.223), 10% further, rounded outward'

- id: ch3_om_mse_exact
  text: 'chapter 3''s training run: per-pixel MSE against the simulator''s exact masks'
  better: lower
  how: test split of the chapter's dataset, 64 samples per ray (03_self_model)
  target: 0.004
  target_source: 'the book''s goal for a self-model: a 2-degree image (as om_mse_exact)'
  book_floor: 0.0042
  book_floor_note: 'the one book run recorded at this scale with this claim (2,000 steps, 2026-12-21: 0.00382), 10% further,
    rounded outward; no ci floor: a ci run of a few hundred steps is held to ch3_om_over_black instead'

- id: ch3_collapses
  text: short runs that collapse to all black without the restart trick
  better: lower
  how: runs whose peak validation pixel stays below the black threshold (03_self_model)
  paper: restart when only black is predicted
  paper_source: Methods, Resolving Initial Training Challenges
