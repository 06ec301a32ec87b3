# @package _global_
# The image default (16-d shared latent, 48,000 frames) with the multimodal recipe's vector
# beside the latent (model.vector: position, measurements, estimates, belief statistics, time).
# The multimodal recipe on the image recipe's batch and update ratio scored 0.190
# (diag_multimodal_b64_utd025): does the image actor learn as well with the vector beside it?
#   bash benchmarks/learned_rows.sh td3_image td3_image_vector 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  shared_encoder: true
  latent_dim: 16
  vector: true
  belief_stats: true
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
