# @package _global_
# recipe: distill
# The dense-forest cell (bearing, m = 2): forest_dense_bearing_m2 (the multimodal actor distilled
# by DAgger from Lookahead, 48k frames) with each target's belief mass on 8 x 8 blocks of the
# area in the vector (model.belief_grid: +128 inputs), the shape of the part of the forest the
# misses have not ruled out, which Lookahead plans over and the belief statistics summarize as
# one mean and spread.
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill distill_forest_grid_lookahead_bearing_m2 0
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
model:
  activation: tanh
  belief_grid: 8
dagger:
  expert: lookahead
collector:
  total_frames: 48_000
checkpoint:
  keep_best: true
