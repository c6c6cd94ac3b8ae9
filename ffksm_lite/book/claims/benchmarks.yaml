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
