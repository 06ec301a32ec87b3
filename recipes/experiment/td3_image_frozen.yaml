# @package _global_
# TD3 image (bearing m = 2, 64 x 64) on the image alone through one random, never-trained
# encoder (model.shared_encoder + model.frozen_encoder; the authors' code keeps its encoder
# random too).
#   bash benchmarks/learned_rows.sh td3_image td3_image_frozen 0 checkpoint,random,greedy-local
model:
  shared_encoder: true
  frozen_encoder: true
