# @package _global_
# PPO (TorchRL's ClipPPOLoss with GAE): epochs of minibatches over each collected batch.

optim:
  ppo_epochs: 4  # passes over each collected batch
  minibatch_size: 200  # frames per gradient step; must divide frames_per_batch (4 per epoch)
  lr_actor: 3.0e-4  # Adam
  lr_critic: 1.0e-3  # Adam, the value net
  weight_decay: 0.0  # Adam L2 penalty
  gamma: 0.95  # discount
  reward_scale: 0.1  # rewards are multiplied by this for GAE and the value net only (returns of
                     # -50..-100 at scale 1 take the value net hundreds of steps to reach)
  gae_lambda: 0.95  # GAE's lambda (0: one-step TD advantages, 1: Monte Carlo returns)
  clip_epsilon: 0.2  # the ratio's clip range [1 - eps, 1 + eps]
  entropy_coeff: 1.0e-3  # weight of the entropy bonus (a Monte Carlo estimate for TanhNormal)
  critic_coeff: 1.0  # weight of the value loss (separate networks: it only scales its gradient)
  loss_function: l2  # value loss: l2, l1 or smooth_l1
  normalize_advantage: true  # advantages standardized per minibatch
  max_grad_norm: 1.0  # clip each network's gradient norm; null: no clipping
