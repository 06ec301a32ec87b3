# @package _global_
# td3_image_stats (shared encoder, belief statistics) with a 16-d latent (model.latent_dim).
#   bash benchmarks/learned_rows.sh td3_image td3_image_stats_latent16 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  shared_encoder: true
  belief_stats: true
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
