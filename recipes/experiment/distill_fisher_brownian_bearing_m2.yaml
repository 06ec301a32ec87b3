# @package _global_
# Learned row of Table II (Brownian targets, per-step variance 0.1), bearing m = 2: DAgger on
# fisher-estimate (the paper's Fisher-determinant rule at the current estimates) with the target-sum actor (model.actor_net=target_sum), belief statistics and time
# feature, 64 x 64, 16k frames.
#   python recipes/distill.py +experiment=distill_fisher_brownian_bearing_m2 seed=0
#   python -m activeloc.evaluate --compare checkpoint --checkpoint <run>/checkpoints/last.pt \
#       --sensor bearing --num-targets 2 --grid-size 64 --target-motion brownian --episodes 100 \
#       --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: brownian
model:
  activation: tanh  # this row's actors have tanh heads
  actor_net: target_sum
dagger:
  expert: fisher-estimate
