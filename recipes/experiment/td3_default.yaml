# @package _global_
# Pure TD3 (no expert): the default td3_multimodal.py run, nothing changed (bearing, m = 2,
# 64 x 64, 48k frames, the information-gain reward, the belief statistics, the time feature,
# atan2 heading). The row's seed 3 was trained by the plain command
# `python recipes/td3_multimodal.py seed=3 run_dir=runs/learned/td3_default_s3` (with its own
# final evaluation) and then scored with SKIP_TRAIN=1:
#   bash benchmarks/learned_rows.sh td3_multimodal td3_default 3
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
