# @package _global_
# SAC (TorchRL's SACLoss, learned temperature) on top of the off-policy fields; no exploration
# block: the stochastic actor explores by itself.
defaults:
  - off_policy
  - _self_

optim:
  lr_alpha: 3.0e-4  # Adam on log(alpha), the entropy temperature
  alpha_init: 1.0  # initial temperature
  target_entropy: auto  # auto: -1 nat (minus the action dimension); or a number
