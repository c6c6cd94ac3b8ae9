# benchmarks

- id: volume_query_s
  text: 100x100x64 volume query time
  better: lower
  how: benchmarks/volume_query.py, median over random poses
  paper: 0.3 s (one RTX 3090)
  paper_source: Methods, Data Collection
  target: 0.1
  target_source: 'the book''s goal: three times the paper''s GPU speed on 2 CPU cores'

- id: volume_query_mismatch
  kind: check
  text: occupied points where a fast query variant differs from the plain query
  better: lower
  how: benchmarks/volume_query.py, summed over its poses
  target: 0.0
  target_source: 'required: identical'

- id: collision_check_rate
  text: self-model collision test speed (configurations/s)
  better: higher
  how: benchmarks/collision_check.py

- id: viewer_update_ms
  text: 'pose viewer: one slider update'
  better: lower
  how: benchmarks/viewer_update.py, median

- id: collect_speed
  text: collection speed at 100x100 (samples/s)
  better: higher
  how: benchmarks/collect_speed.py
  paper: 50-75 images/s (the authors' loop)
  paper_source: the authors' released code and weights on their own simulated robot, measured on this kind of 2-core
    machine, 2026-12-13

- id: seeds_om_mse_exact
  text: 'the headline recipe over training seeds: exact-mask MSE, mean'
  better: lower
  how: benchmarks/seed_spread.py, from each seed's own scores on the recipe's 2,000 off-grid poses
  paper: 0.0046 (Arm 2, OM; segmented truth; one run)
  paper_source: Fig. 5
  target: 0.004
  target_source: as om_mse_exact, for the mean over seeds

- id: seeds_om_mse
  text: 'the headline recipe over training seeds: segmented-mask MSE, mean'
  better: lower
  how: benchmarks/seed_spread.py, as seeds_om_mse_exact
  paper: 0.0046 (Arm 2, OM; one run)
  paper_source: Fig. 5

- id: seeds_om_over_nn_exact
  text: 'the headline recipe over training seeds: self-model / Nearest Neighbour MSE (exact masks), mean'
  better: lower
  how: benchmarks/seed_spread.py, as seeds_om_mse_exact
  target: 0.45
  target_source: as om_over_nn, for the mean over seeds

- id: seeds_voxel_iou
  text: 'the headline recipe over training seeds: voxel IoU of the 3D body, mean'
  better: higher
  how: benchmarks/seed_spread.py, on the first 50 of the off-grid poses
  target: 0.7
  target_source: as voxel_iou, for the mean over seeds
