# @package _global_
# TD3 image as the authors' code runs it (bearing m = 2, 64 x 64): the image encoded by one
# random, never-trained encoder (model.shared_encoder + model.frozen_encoder), the state
# extended beyond the image (their default appends the target estimates; here each target's
# belief statistics, whose first two numbers are its mean).
#   bash benchmarks/learned_rows.sh td3_image td3_image_frozen_stats 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  latent_dim: 128  # the image default when this ran (now 16)
  shared_encoder: true
  frozen_encoder: true
  belief_stats: true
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
