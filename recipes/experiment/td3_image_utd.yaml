# @package _global_
# The image default (16-d shared latent, 48,000 frames) with the multimodal recipe's learning
# budget: batch 128 and 0.5 updates per frame (the default: 64 and 0.25), 4x the samples trained.
#   bash benchmarks/learned_rows.sh td3_image td3_image_utd 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  belief_stats: false
  shared_encoder: true
  latent_dim: 16
collector:
  total_frames: 48_000
exploration:
  annealing_frames: 40_000
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
  batch_size: 128
  utd_ratio: 0.5
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
