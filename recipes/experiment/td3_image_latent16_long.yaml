# @package _global_
# td3_image_latent16 on twice the frames (48,000, the multimodal recipe's budget; exploration
# annealed over 40,000): the image default before td3_image_vector (its seed 3 was the plain
# python recipes/td3_image.py of then).
#   bash benchmarks/learned_rows.sh td3_image td3_image_latent16_long 0 checkpoint,random,greedy-local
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
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
