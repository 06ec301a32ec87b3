# @package _global_
# TD3 fine-tuning in the dense-forest cell (bearing, m = 2): the multimodal recipe started from
# the DAgger actor of distill_forest_vector_bearing_m2 (seed 0), information-gain reward (each
# miss that clears cells counts), 48k frames. Train that run first:
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill distill_forest_vector_bearing_m2 0
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh td3_multimodal td3_forest_bearing_m2 0
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
model:
  activation: tanh  # the distilled actor's
init_from: runs/learned/distill_forest_vector_bearing_m2_s0/checkpoints/last.pt
collector:
  init_random_frames: 0  # the buffer is seeded by the distilled actor, not random headings
optim:
  actor_frozen_frames: 8_000  # the fresh critics learn the distilled actor's values first
