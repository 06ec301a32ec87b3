# @package _global_
# Learned row of Table I (static targets), bearing m = 8, with the target-sum actor
# (model.actor_net=target_sum: per-target heading scores summed over the targets, greedy-local's
# form): DAgger on Greedy-Local, belief statistics and time feature, 64 x 64 grid, 16k frames.
#   python recipes/distill.py +experiment=distill_sum_bearing_m8 seed=0
#   python -m activeloc.evaluate --compare checkpoint,random,greedy-local --checkpoint <run>/checkpoints/last.pt \
#       --sensor bearing --num-targets 8 --grid-size 64 --episodes 100 --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
env:
  sensor: bearing
  num_targets: 8
  grid_size: 64
  target_motion: static
model:
  activation: tanh  # this row's actors have tanh heads
  actor_net: target_sum
dagger:
  expert: greedy-local
