# @package _global_
# Learned row of Table II (Brownian targets, per-step variance 0.1), range m = 4: DAgger on
# Greedy-Local (the best range planner on moving targets) with the target-sum actor
# (model.actor_net=target_sum), belief statistics and time feature, 64 x 64, 16k frames.
#   python recipes/distill.py +experiment=distill_sum_brownian_range_m4 seed=0
#   python -m activeloc.evaluate --compare checkpoint --checkpoint <run>/checkpoints/last.pt \
#       --sensor range --num-targets 4 --grid-size 64 --target-motion brownian --episodes 100 \
#       --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
env:
  sensor: range
  num_targets: 4
  grid_size: 64
  target_motion: brownian
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  actor_net: target_sum
dagger:
  expert: greedy-local
