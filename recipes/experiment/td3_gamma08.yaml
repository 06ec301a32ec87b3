# @package _global_
# Pure TD3 (no expert): the td3_multimodal.py default of its time (no belief statistics) with the discount gamma = 0.8 (default
# 0.95) and checkpoint.keep_best=true.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_gamma08 0
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
  gamma: 0.8
checkpoint:
  keep_best: true
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  belief_stats: false  # the TD3 default's observation when this row was trained
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
