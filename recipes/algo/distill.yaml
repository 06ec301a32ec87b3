# @package _global_
# DAgger with a planner as the expert: the actor regresses the expert's headings on the states
# it visits, under a mixture that hands the wheel from the expert to the actor.

dagger:
  expert: greedy-local  # any planner of activeloc.planners.PLANNERS; oracles (offline-fisher) read the truth
  expert_kwargs: {}  # keywords of the planner, e.g. +dagger.expert_kwargs.max_cells=256 on the command line
  beta_decay: 0.5  # iteration i executes the expert's heading with probability 0.5^i (i = 0: the expert's own rollout)

replay_buffer:
  size: 200_000  # (observation, expert heading) pairs kept; DAgger keeps all of a default run

optim:
  batch_size: 256  # pairs per Adam step
  utd_ratio: 0.5  # Adam steps per collected frame (400 per iteration of 800 frames)
  lr: 1.0e-3  # Adam
  weight_decay: 0.0  # Adam L2 penalty
