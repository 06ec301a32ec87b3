# @package _global_
# TD3 fine-tuning of the distilled bearing m = 2 actor (Table I, static, 64 x 64): the critic
# warms up on the distilled policy for 4k frames, then TD3 moves the actor with a smaller
# learning rate and exploration noise than a run from scratch, for 24k frames in all.
#   bash benchmarks/learned_rows.sh distill distill_bearing_m2 0     # the actor to start from
#   python recipes/td3_multimodal.py +experiment=finetune_bearing_m2 seed=0
# (or bash benchmarks/learned_rows.sh td3_multimodal finetune_bearing_m2 0)
init_from: runs/learned/distill_bearing_m2_s0/checkpoints/last.pt
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  reward: info_gain  # the TD3 default (with env.reward=error: 0.228 mean, worse than the start)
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
exploration:
  std: 0.3
  final_scale: 0.5
  annealing_frames: 20_000
