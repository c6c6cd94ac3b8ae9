# 04: rendering comparison

- id: ch4_om_over_black
  text: 'chapter 4: OM learns (OM test MSE / all-black MSE)'
  better: lower
  how: same budget, data and seed for OM, VR, VR+AT and clipped OM (04_rendering_comparison)
  target: 1.0
  target_source: learns at all
  floor: 1.0
  strict: true
  book_floor: 0.38
  book_floor_note: 'the worst of the book runs recorded at this scale (2 runs at 800 steps, 2026-12-19 and 12-21: 0.343-0.345), 10% further, rounded outward'

- id: ch4_vr_over_black
  text: 'VR and VR+AT give only black images: the better one''s MSE / all-black'
  better: higher
  how: min over VR, VR+AT of test MSE, over the all-black MSE (04_rendering_comparison)
  paper: only black images
  paper_source: Methods, Comparative Study with NeRF Rendering
  target: 0.9
  target_source: paper's finding reproduced when within 10% of black

- id: ch4_om_clip_over_om
  text: 'chapter 4: the book''s clipped OM against the paper''s OM (test MSE ratio)'
  better: lower
  how: same budget, data and seed (04_rendering_comparison); the paper-scale comparison is chapter 3's ablation
    table
