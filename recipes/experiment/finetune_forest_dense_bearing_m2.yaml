# @package _global_
# recipe: td3_multimodal
# RL on top of the distilled forest actor (dense forest, bearing, m = 2): TD3 from
# forest_dense_bearing_m2's actor (DAgger from Lookahead), with the information-gain reward
# (finding a target is a large drop of its belief's entropy), the critic alone for the first 8k
# frames, then the actor at a tenth of the learning rate and TD3+BC's pull toward the
# distilled actor's headings (optim.bc_coef = 0.8).
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh distill forest_dense_bearing_m2 0
#   OUT=docs/data/forest bash benchmarks/learned_rows.sh td3_multimodal finetune_forest_dense_bearing_m2 0
init_from: runs/learned/forest_dense_bearing_m2_s0/checkpoints/last.pt
env:
  reward: info_gain
  sensor: bearing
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
