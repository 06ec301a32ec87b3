# @package _global_
# td3_image_vector on 1.5x the frames (72,000; exploration annealed over 60,000), the image
# default since (its seed 3 is the plain python recipes/td3_image.py seed=3): its periodic
# evaluations were still falling at 48k (0.26 / 0.25 / 0.23 / 0.22 over the last 16k frames).
#   bash benchmarks/learned_rows.sh td3_image td3_image_vector_long 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  shared_encoder: true
  latent_dim: 16
  vector: true
  belief_stats: true
collector:
  total_frames: 72_000
exploration:
  annealing_frames: 60_000
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
