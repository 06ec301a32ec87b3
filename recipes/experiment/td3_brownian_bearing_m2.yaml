# @package _global_
# Pure TD3 (no expert), the default td3_multimodal.py run (48k frames, the information-gain
# reward, the belief statistics and the time feature, atan2 heading) on bearing, m = 2, Brownian
# targets (per-step variance 0.1), 64 x 64.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_brownian_bearing_m2 0 checkpoint,random,greedy-local
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: brownian
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
