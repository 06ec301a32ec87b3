# @package _global_
# The TD3 image default (td3_image_vector_long's settings) with ReLU hidden layers in the actor
# and critic heads (the authors' TD3 networks) instead of TorchRL's MLP default tanh.
#   bash benchmarks/learned_rows.sh td3_image td3_image_relu 0 checkpoint,random,greedy-local
model:
  activation: relu
