# @package _global_
# Pure TD3 (no expert): the td3_multimodal.py run with the belief statistics in the observation
# (model.belief_stats=true: per target the belief's mean, standard deviations, correlation and
# entropy, which distillation needs), and checkpoint.keep_best=true. These runs made the
# statistics the default, so this is the default run with keep_best.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_stats 0
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  belief_stats: true
checkpoint:
  keep_best: true
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
