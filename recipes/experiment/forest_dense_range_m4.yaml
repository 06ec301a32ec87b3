# @package _global_
# recipe: distill
# The dense-forest cell (range, m = 4): the multimodal actor distilled by DAgger from Lookahead,
# the cell's best planner, 64 x 64 grid, 48k frames (60 iterations); the vector of
# forest_dense_bearing_m2.
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill forest_dense_range_m4 0
env:
  sensor: range
  num_targets: 4
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
model:
  activation: tanh
dagger:
  expert: lookahead
collector:
  total_frames: 48_000
