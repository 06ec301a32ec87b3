# @package _global_
# TD3 image (bearing m = 2, 64 x 64) on the image alone through one random, never-trained
# encoder (model.shared_encoder + model.frozen_encoder; the authors' code keeps its encoder
# random too).
#   bash benchmarks/learned_rows.sh td3_image td3_image_frozen 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  belief_stats: false
  latent_dim: 128  # the image default when this ran (now 16)
  shared_encoder: true
  frozen_encoder: true
collector:  # the image default's budget when this ran (now 48k frames)
  total_frames: 24_000
exploration:
  annealing_frames: 20_000
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
