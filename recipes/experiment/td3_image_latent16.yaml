# @package _global_
# td3_image_shared with a 16-d latent instead of the paper's 128 (model.latent_dim): fewer image
# features beside the position and time for the critics to fit.
#   bash benchmarks/learned_rows.sh td3_image td3_image_latent16 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  belief_stats: false
  shared_encoder: true
  latent_dim: 16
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
