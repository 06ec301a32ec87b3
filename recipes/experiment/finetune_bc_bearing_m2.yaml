# @package _global_
# TD3+BC-style fine-tuning of the distilled bearing m = 2 actor (Table I, static, 64 x 64): as
# finetune_bearing_m2, but with the error reward (the metric itself) and optim.bc_coef = 0.8
# (TD3+BC's alpha 2.5), which keeps the actor's headings near the distilled actor's while the
# critic pulls it toward a lower error.
#   bash benchmarks/learned_rows.sh distill distill_bearing_m2 0     # the actor to start from
#   bash benchmarks/learned_rows.sh td3_multimodal finetune_bc_bearing_m2 0
# Seed k of the results table starts from distill seed k (append
# `-- init_from=runs/learned/distill_bearing_m2_sK/checkpoints/last.pt` to the command).
init_from: runs/learned/distill_bearing_m2_s0/checkpoints/last.pt
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  reward: error
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: static
model:  # the distilled actor's fields
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  heading: atan2
  belief_stats: true
  time_feature: true
collector:
  total_frames: 24_000
  init_random_frames: 0  # the distilled actor (with noise) collects from the first frame
optim:
  actor_frozen_frames: 4_000
  lr_actor: 1.0e-4
  bc_coef: 0.8
exploration:
  std: 0.3
  final_scale: 0.5
  annealing_frames: 20_000
