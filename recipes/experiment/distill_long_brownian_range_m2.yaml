# @package _global_
# Table II, range m = 2, Brownian targets: distill_brownian_range_m2 (DAgger on Greedy-Local,
# multimodal actor with the belief statistics and the time feature, 64 x 64) on twice the
# DAgger iterations (40 of 800 frames) and twice the Adam steps per frame.
#   bash benchmarks/learned_rows.sh distill distill_long_brownian_range_m2 0 checkpoint,random,greedy-local
env:
  sensor: range
  num_targets: 2
  grid_size: 64
  target_motion: brownian
dagger:
  expert: greedy-local
collector:
  total_frames: 32_000
optim:
  utd_ratio: 1.0
eval:
  every_frames: 3_200
checkpoint:
  every_frames: 3_200
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
