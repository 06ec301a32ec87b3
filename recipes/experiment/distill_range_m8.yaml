# @package _global_
# Learned row of Table I (static targets), range m = 8: DAgger on Greedy-Local, multimodal
# actor with the belief statistics and the time feature, 64 x 64 grid, 16k frames.
#   python recipes/distill.py +experiment=distill_range_m8 seed=0
#   python -m activeloc.evaluate --compare checkpoint,random,greedy-local --checkpoint <run>/checkpoints/last.pt \
#       --sensor range --num-targets 8 --grid-size 64 --episodes 100 --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
env:
  sensor: range
  num_targets: 8
  grid_size: 64
  target_motion: static
dagger:
  expert: greedy-local
model:
  activation: tanh  # this row's actors have tanh heads
