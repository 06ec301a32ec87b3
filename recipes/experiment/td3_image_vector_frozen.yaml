# @package _global_
# td3_image_vector with the encoder frozen at its random initial weights (model.frozen_encoder):
# the authors' TD3 image state (a random, never-trained CNN, the position and the estimates),
# with the rest of the multimodal vector beside it. td3_image_vector's periodic evaluations
# reached 0.26 at 12k frames and then drifted up while the critic moved the shared encoder;
# a frozen encoder keeps the latent fixed (and skips its backward pass).
#   bash benchmarks/learned_rows.sh td3_image td3_image_vector_frozen 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  shared_encoder: true
  frozen_encoder: true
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
