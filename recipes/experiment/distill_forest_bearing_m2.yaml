# @package _global_
# Learned row of the dense-forest table (bearing, m = 2): the belief-image actor with the obstacle
# map channel and the multimodal vector (range finder, detection flags) beside it, DAgger on
# Greedy-Local in a dense forest (24 discs) with max_range 8 and line of sight, 64 x 64 grid.
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill distill_forest_bearing_m2 0
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
defaults:
  - override /model: image
model:
  activation: tanh
dagger:
  expert: greedy-local
