# @package _global_
# recipe: td3_multimodal
# RL on top of the distilled forest actor (dense forest, range, m = 2): finetune_forest_dense_bearing_m2's
# TD3 (information gain, the critic alone for 8k frames, then TD3+BC's pull toward the distilled
# headings) from forest_dense_range_m2's actor.
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill forest_dense_range_m2 0
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh td3_multimodal finetune_forest_dense_range_m2 0
init_from: runs/learned/forest_dense_range_m2_s0/checkpoints/last.pt
env:
  reward: info_gain
  sensor: range
  num_targets: 2
  grid_size: 64
  target_motion: static
  extra: {num_obstacles: 24, max_range: 8.0, line_of_sight: true}
model:  # the distilled actor's fields
  activation: tanh
  heading: atan2
collector:
  total_frames: 48_000
  init_random_frames: 0  # the distilled actor (with noise) collects from the first frame
optim:
  actor_frozen_frames: 8_000
  lr_actor: 1.0e-4
  bc_coef: 0.8
exploration:
  std: 0.3
