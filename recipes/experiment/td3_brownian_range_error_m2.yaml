# @package _global_
# td3_brownian_range_m2 (pure TD3, the default td3_multimodal.py run on range, m = 2, Brownian
# targets, 64 x 64) with the truth-based error reward instead of the information gain: the
# filter has no prediction step (the paper's), so its entropy says little about moving targets,
# while the error reward scores what the tables score.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_brownian_range_error_m2 0 checkpoint,random,greedy-local
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  sensor: range
  num_targets: 2
  grid_size: 64
  target_motion: brownian
  reward: error
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
