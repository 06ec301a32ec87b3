# @package _global_
# Pure TD3 (no expert), the td3_multimodal.py default of its time (no belief statistics) (bearing, m = 2, 64 x 64, 48k frames,
# the information-gain reward, the time feature, atan2 heading) with checkpoint.keep_best=true:
# best.pt is the actor of the best periodic evaluation (32 episodes, seed 10,000), last.pt the
# actor at the end; both are scored on the tables' 100 episodes (seed 0).
#   python recipes/td3_multimodal.py +experiment=td3_keep_best seed=0
#   bash benchmarks/learned_rows.sh td3_multimodal td3_keep_best 0          # last.pt
#   CHECKPOINT=best SKIP_TRAIN=1 bash benchmarks/learned_rows.sh td3_multimodal td3_keep_best 0
checkpoint:
  keep_best: true
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  belief_stats: false  # the TD3 default's observation when this row was trained
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
