# @package _global_
# TD3 image as the authors' code runs it (bearing m = 2, 64 x 64): the image encoded by one
# random, never-trained encoder (model.shared_encoder + model.frozen_encoder), the state
# extended beyond the image (their default appends the target estimates; here each target's
# belief statistics, whose first two numbers are its mean).
#   bash benchmarks/learned_rows.sh td3_image td3_image_frozen_stats 0 checkpoint,random,greedy-local
model:
  shared_encoder: true
  frozen_encoder: true
  belief_stats: true
