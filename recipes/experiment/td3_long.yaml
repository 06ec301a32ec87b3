# @package _global_
# Pure TD3 (no expert): the td3_multimodal.py default of its time (no belief statistics) on twice the frames (96k, noise
# annealed over 80k), with checkpoint.keep_best=true.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_long 0
collector:
  total_frames: 96_000
exploration:
  annealing_frames: 80_000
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
