# @package _global_
# The default td3_image.py (bearing, m = 2, 64 x 64, one shared encoder, 32 envs, 72k frames)
# with the heads' gradients written out (optim.backward=analytic, the default since; the encoder
# keeps autograd).
#   bash benchmarks/learned_rows.sh td3_image td3_image_analytic 0 checkpoint
optim:
  backward: analytic
