# @package _global_
# TD3 image (bearing m = 2, 64 x 64) with an encoder per network (actor, two critics), the
# default before model.shared_encoder: td3_image_default's setting, for more seeds beside
# td3_image_shared.
#   bash benchmarks/learned_rows.sh td3_image td3_image_separate 1
model:
  shared_encoder: false
