# @package _global_
# Table III: one belief-image actor trained on m = 2 (bearing, static, 64 x 64, 16k frames of
# DAgger on Greedy-Local, with the time feature), evaluated on m = 6 and 12: the image has the
# same size for any number of targets.
#   python recipes/distill.py +experiment=distill_image_bearing_m2 seed=0
#   python -m activeloc.evaluate --compare checkpoint,random,greedy-local \
#       --checkpoint <run>/checkpoints/last.pt --sensor bearing --num-targets 2,6,12 --grid-size 64 \
#       --episodes 100 --seed 0 --threads 1
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: static
defaults:
  - override /model: image
model:  # the distilled image actor of this row: the paper's 128-d latent, no vector
  activation: tanh  # this row's actors have tanh heads
  latent_dim: 128
  vector: false
  belief_stats: false  # the image already is the whole belief
dagger:
  expert: greedy-local
