# @package _global_
# Pure TD3 (no expert) on moving bearing targets (Brownian, m = 2) with the default's ReLU
# heads: td3_brownian_bearing_m2 with the current default (that file pins the tanh heads).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_relu_brownian_bearing_m2 0 checkpoint,random,lookahead
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: brownian
model:
  activation: relu
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
