# @package _global_
# What TD3 and SAC share: the replay buffer and the off-policy update's schedule and optimizers.

replay_buffer:
  size: 1_000_000  # transitions (~200 bytes each on the vector, 2 KiB with 32 px uint8 images)
  n_steps: 1  # n-step returns (TorchRL's MultiStepTransform; the bootstrap is discounted by
              # gamma ** steps_to_next_obs); 1: one-step TD (the paper)
  prioritized: false  # true: TorchRL's prioritized replay (proportional): the critic loss is
                      # weighted by priority_weight and |Q - target| is written back as priority
  alpha: 0.6  # prioritized: priority exponent (0: uniform)
  beta: 0.4  # prioritized: importance-weight exponent (1: full correction)

optim:
  batch_size: 128  # transitions per update
  utd_ratio: 0.5  # gradient updates per collected frame (80 per batch of 160)
  learning_starts: 1_000  # no update before the buffer holds this many transitions
  lr_actor: 1.0e-3  # Adam
  lr_critic: 1.0e-3  # Adam
  weight_decay: 0.0  # Adam L2 penalty
  gamma: 0.95  # discount; the 50-step episode's information pays off within ~20 steps
  loss_function: l2  # critic loss: l2, l1 or smooth_l1
  target_update_polyak: 0.995  # SoftUpdate: target <- 0.995 target + 0.005 online
