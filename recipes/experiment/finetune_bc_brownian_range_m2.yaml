# @package _global_
# TD3+BC-style fine-tuning of the long-distilled Brownian range m = 2 actor (Table II, 64 x 64):
# finetune_bc_bearing_m2's recipe (error reward, optim.bc_coef = 0.8, the critic warmed up for
# 4,000 frames before the actor moves) on distill_long_brownian_range_m2's actor, to close its
# gap to Greedy-Local (1.933 against 1.820 on the tables' episodes).
#   bash benchmarks/learned_rows.sh distill distill_long_brownian_range_m2 0   # the actor to start from
#   bash benchmarks/learned_rows.sh td3_multimodal finetune_bc_brownian_range_m2 0 checkpoint,random,greedy-local
init_from: runs/learned/distill_long_brownian_range_m2_s0/checkpoints/last.pt
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  reward: error
  sensor: range
  num_targets: 2
  grid_size: 64
  target_motion: brownian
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
