# @package _global_
# The default td3_multimodal.py (bearing, m = 2, 64 x 64) with 32 envs per collected batch
# instead of 16: the same 160 frames per batch (5 steps of 32 envs), the same 80 updates per
# batch, collection ~25% cheaper per frame (a larger env batch amortizes the step's Python).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_envs32_multimodal 0 checkpoint
env:
  num_envs: 32
