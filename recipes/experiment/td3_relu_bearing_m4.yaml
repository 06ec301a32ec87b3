# @package _global_
# Pure TD3 (no expert) on the bearing m = 4 static cell with the default's ReLU heads: td3_bearing_m4 with
# the current default (td3_bearing_m4 pins the tanh heads it was trained with).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_relu_bearing_m4 0 checkpoint,random,greedy-local
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  sensor: bearing
  num_targets: 4
  grid_size: 64
  target_motion: static
model:
  activation: relu
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
