# @package _global_
# The default td3_multimodal.py (bearing, m = 2, 64 x 64) as of 2026-12-17: the ReLU heads, the
# written-out gradients (optim.backward=analytic) and one replay draw per collected batch
# (replay_buffer.sample_per_batch=true), 16 envs per batch (32 since td3_envs32_multimodal).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_analytic_multimodal 0 checkpoint,random,greedy-local
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
