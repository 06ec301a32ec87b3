# @package _global_
# The default td3_image.py (bearing, m = 2, 64 x 64, shared encoder, 72k frames) with 32 envs
# per collected batch instead of 16: the same 160 frames per batch (5 steps of 32 envs), the
# same 40 updates per batch, collection ~30% cheaper per frame.
#   bash benchmarks/learned_rows.sh td3_image td3_image_envs32 0 checkpoint
env:
  num_envs: 32
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
