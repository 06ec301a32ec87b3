# @package _global_
# Table III with the robot channel: distill_image_bearing_m2 (one belief-image actor trained on
# m = 2, bearing, static, 64 x 64, 16k frames of DAgger on Greedy-Local, with the time feature),
# plus model.robot_channel (a second image channel marking the robot's position), evaluated on
# m = 2, 6 and 12.
#   python recipes/distill.py +experiment=distill_image_robot_bearing_m2 seed=0
#   NUM_TARGETS=2,6,12 bash benchmarks/learned_rows.sh distill distill_image_robot_bearing_m2 0 \
#       checkpoint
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
  robot_channel: true
dagger:
  expert: greedy-local
