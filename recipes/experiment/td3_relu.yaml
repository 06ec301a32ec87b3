# @package _global_
# The TD3 multimodal default run (ReLU hidden layers in the actor and critic heads, the authors'
# TD3 networks, as Fujimoto's; the default since these runs). td3_stats is the same run with
# the tanh heads of every network before (and keep_best).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_relu 0 checkpoint,random,greedy-local
model:
  activation: relu
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
