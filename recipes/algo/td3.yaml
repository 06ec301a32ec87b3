# @package _global_
# TD3 (TorchRL's TD3Loss and SoftUpdate) on top of the off-policy fields.
defaults:
  - off_policy
  - _self_

init_from: null  # a checkpoint whose actor (same model fields; e.g. recipes/distill.py's) this
                 # run starts from

optim:
  policy_update_delay: 2  # TD3's delayed actor and target updates (every 2 critic steps)
  policy_noise: 0.4  # target policy smoothing noise std (radians)
  noise_clip: 1.0  # clip of that noise (radians)
  actor_frozen_frames: 0  # with init_from: the actor keeps its weights (critic and targets
                          # train) until this many frames
  bc_coef: 0.0  # > 0 (with init_from): TD3+BC's pull of the actor's headings toward the
                # init_from actor's (0.8 ~ TD3+BC's alpha 2.5)

exploration:  # AdditiveGaussianModule on the heading
  std: 0.6  # noise std (radians) at the start
  final_scale: 0.3  # the std is annealed linearly to final_scale * std ...
  annealing_frames: 40_000  # ... over this many frames
