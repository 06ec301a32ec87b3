# @package _global_
# td3_image_shared on twice the frames (48,000, the multimodal recipe's budget; the exploration
# noise annealed over 40,000), at the default update ratio and batch: about the default's old
# wall-clock with the cheaper shared-encoder update.
#   bash benchmarks/learned_rows.sh td3_image td3_image_shared_long 0 checkpoint,random,greedy-local
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  vector: false  # pinned: the image-only state it ran with (the default has the vector since)
  belief_stats: false
  latent_dim: 128  # the image default when this ran (now 16)
  shared_encoder: true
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
