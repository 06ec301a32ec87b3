# @package _global_
# Diagnostic: the default td3_multimodal.py run with the image recipe's learning budget (batch
# 64, 0.25 updates per frame, a quarter of the samples trained): is the gap between the two
# TD3 recipes the budget or what the actor sees?
#   bash benchmarks/learned_rows.sh td3_multimodal diag_multimodal_b64_utd025 0 checkpoint,random,greedy-local
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
  batch_size: 64
  utd_ratio: 0.25
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
