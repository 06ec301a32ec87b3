# @package _global_
# The dense-forest cell (bearing, m = 4) with the multimodal actor instead of the image one: the
# vector (position, measurements, estimates, belief statistics, detections, steps since each
# detection, 8 range-finder readings, time) into an MLP, DAgger on Greedy-Local, 64 x 64 grid,
# 24k frames (30 iterations: Greedy-Local's labels at m = 4 cost twice those at m = 2).
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill distill_forest_vector_bearing_m4 0
env:
  sensor: bearing
  num_targets: 4
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
model:
  activation: tanh
dagger:
  expert: greedy-local
collector:
  total_frames: 24_000
