# @package _global_
# distill_brownian_range_m2 (DAgger on Greedy-Local, range m = 2, Brownian targets, 64 x 64,
# 16k frames) with the TD3 image default's actor: the belief image (16-d latent) beside the
# multimodal vector with the belief statistics. Does the whole belief (the rings' shape, which
# the statistics summarize as a mean and a covariance) bring the student to its teacher?
#   python recipes/distill.py +experiment=distill_image_vector_brownian_range_m2 seed=0
#   bash benchmarks/learned_rows.sh distill distill_image_vector_brownian_range_m2 0 \
#       checkpoint,random,greedy-local
env:
  sensor: range
  num_targets: 2
  grid_size: 64
  target_motion: brownian
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  obs: image
  vector: true
  belief_stats: true
  latent_dim: 16
dagger:
  expert: greedy-local
