# @package _global_
# Pure TD3 (no expert): 128 x 128 heads (an update ~1.8x cheaper than 256 x 256) on three times
# the default's frames (144k; no belief statistics, as the default of its time, noise annealed over 120k), with checkpoint.keep_best=true.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_small_long 0
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  belief_stats: false  # the TD3 default's observation when this row was trained
  hidden: [128, 128]
collector:
  total_frames: 144_000
exploration:
  annealing_frames: 120_000
checkpoint:
  keep_best: true
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
