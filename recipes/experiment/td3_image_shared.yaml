# @package _global_
# TD3 image (bearing m = 2, 64 x 64, the default config_image.yaml) with one encoder for the
# actor and both critics (model.shared_encoder, trained by the critic loss as in DrQ-v2): the
# same update ratio and batch as the default, each update ~2x cheaper.
#   bash benchmarks/learned_rows.sh td3_image td3_image_shared 0 checkpoint,random,greedy-local
model:
  shared_encoder: true
