# @package _global_
# Learned row of Table II (Brownian targets, per-step variance 0.1), bearing, trained at m = 2:
# DAgger on Lookahead with the target-sum actor (model.actor_net=target_sum), belief statistics
# and time feature, 64 x 64, 16k frames. The actor runs for any m, so NUM_TARGETS=2,4,8 scores
# it in every bearing cell, m = 8 included (where Lookahead's labels cost too much to train on).
#   python recipes/distill.py +experiment=distill_sum_brownian_bearing_m2 seed=0
#   python -m activeloc.evaluate --compare checkpoint --checkpoint <run>/checkpoints/last.pt \
#       --sensor bearing --num-targets 2,4,8 --grid-size 64 --target-motion brownian \
#       --episodes 100 --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: brownian
model:
  actor_net: target_sum
dagger:
  expert: lookahead
