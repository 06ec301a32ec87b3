# @package _global_
# Pure TD3 (no expert): td3_stats (the belief statistics in the observation) with
# optim.actor_ema=0.999 (the evaluated and saved actor is a moving average of the actor's
# weights over ~1,000 actor steps) and checkpoint.keep_best=true.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_stats_ema 0
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  belief_stats: true
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
  actor_ema: 0.999
checkpoint:
  keep_best: true
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
