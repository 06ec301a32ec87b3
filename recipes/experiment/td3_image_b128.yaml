# @package _global_
# The image default (16-d shared latent, 48,000 frames) with batch 128 (the default: 64) at the
# default 0.25 updates per frame: twice the samples per update, the same number of updates.
#   bash benchmarks/learned_rows.sh td3_image td3_image_b128 0 checkpoint,random,greedy-local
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
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
