# @package _global_
# Learned row of Table II (Brownian targets, per-step variance 0.1), range m = 8: DAgger on
# Greedy-Local, the best range planner on moving targets; multimodal actor with the belief statistics and the time feature, 64 x 64, 16k frames.
#   python recipes/distill.py +experiment=distill_brownian_range_m8 seed=0
#   python -m activeloc.evaluate --compare checkpoint,random,greedy-local,lookahead \
#       --checkpoint <run>/checkpoints/last.pt --sensor range --num-targets 8 --grid-size 64 \
#       --target-motion brownian --episodes 100 --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
env:
  sensor: range
  num_targets: 8
  grid_size: 64
  target_motion: brownian
dagger:
  expert: greedy-local
model:
  activation: tanh  # this row's actors have tanh heads
