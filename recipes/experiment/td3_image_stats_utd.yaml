# @package _global_
# td3_image_stats with td3_image_shared_utd's update budget: batch 128 and 0.5 updates per frame
# (the multimodal recipe's ratio; 12,000 updates in the 24,000 frames).
#   bash benchmarks/learned_rows.sh td3_image td3_image_stats_utd 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  latent_dim: 128  # the image default when this ran (now 16)
  shared_encoder: true
  belief_stats: true
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
  batch_size: 128
  utd_ratio: 0.5
collector:  # the image default's budget when this ran (now 48k frames)
  total_frames: 24_000
exploration:
  annealing_frames: 20_000
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
