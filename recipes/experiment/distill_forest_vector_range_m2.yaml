# @package _global_
# The dense-forest cell (range, m = 2) with the multimodal actor instead of the image one: the
# vector (position, measurements, estimates, belief statistics, detections, steps since each
# detection, 8 range-finder readings, time) into an MLP, DAgger on Greedy-Local, 64 x 64 grid,
# 48k frames (60 iterations).
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill distill_forest_vector_range_m2 0
env:
  sensor: range
  num_targets: 2
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
model:
  activation: tanh
dagger:
  expert: greedy-local
collector:
  total_frames: 48_000
