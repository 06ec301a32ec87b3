# @package _global_
# The image default (16-d shared latent, 48,000 frames) with the filter's target estimates next
# to the position (model.estimates), as the authors' image state has them (augment_state). The
# multimodal recipe on the image recipe's batch and update ratio learned to 0.21 on 24k frames
# (diag_multimodal_b64_utd025), the image actor with the belief statistics but no estimates to
# 0.36-0.39: the estimates, the cells the error is scored on, are what it lacked.
#   bash benchmarks/learned_rows.sh td3_image td3_image_estimates 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  belief_stats: false
  shared_encoder: true
  latent_dim: 16
  estimates: true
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
