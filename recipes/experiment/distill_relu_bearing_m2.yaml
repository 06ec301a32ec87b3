# @package _global_
# distill_bearing_m2 (DAgger on Greedy-Local, bearing m = 2, static, 64 x 64) with ReLU hidden
# layers in the actor head (model.activation=relu, the authors' TD3 networks) instead of tanh.
#   bash benchmarks/learned_rows.sh distill distill_relu_bearing_m2 0 checkpoint,random,greedy-local
env:
  sensor: bearing
  num_targets: 2
  grid_size: 64
  target_motion: static
dagger:
  expert: greedy-local
model:
  activation: relu
