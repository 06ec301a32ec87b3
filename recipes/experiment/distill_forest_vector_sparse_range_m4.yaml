# @package _global_
# The sparse-forest cell (range, m = 4, 8 discs, max_range 8, line of sight) of the obstacle-world
# table: the multimodal actor (range finder, detections) distilled by DAgger from Greedy-Local,
# 64 x 64 grid, 16k frames (20 iterations).
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill distill_forest_vector_sparse_range_m4 0
env:
  sensor: range
  num_targets: 4
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 8, max_range: 8.0, line_of_sight: true}
model:
  activation: tanh
dagger:
  expert: greedy-local
