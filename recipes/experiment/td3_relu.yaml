# @package _global_
# The TD3 multimodal default with ReLU hidden layers in the actor and critic heads (the authors'
# TD3 networks, as Fujimoto's) instead of TorchRL's MLP default tanh; compare td3_stats /
# td3_default (the same default with tanh).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_relu 0 checkpoint,random,greedy-local
model:
  activation: relu
