# @package _global_
# The TD3 image default (td3_image_vector_long's settings) with collector.kind=multi_async: one
# worker process steps the env while this one updates (the second core of a 2-core machine), so
# the frames come from weights up to one batch old. Does the overlap change what it learns?
#   bash benchmarks/learned_rows.sh td3_image td3_image_async 0 checkpoint,random,greedy-local
collector:
  kind: multi_async
  num_workers: 1
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
