# @package _global_
# The TD3 image default run (ReLU hidden layers in the actor and critic heads, the authors' TD3
# networks; the default since these runs). td3_image_vector_long is the same run with the tanh
# heads of every network before.
#   bash benchmarks/learned_rows.sh td3_image td3_image_relu 0 checkpoint,random,greedy-local
model:
  activation: relu
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
