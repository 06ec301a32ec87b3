# Planner-guided learning (DAgger, a planner as the expert): python recipes/distill.py
#   python recipes/distill.py model=image   # the image actor (the TD3 image recipe's networks)
# The actor, the env, the logs, the evaluation and the checkpoint format are the TD3 recipes'
# (init_from takes a distilled actor as it is); the optim block is a supervised one and the
# dagger block names the expert. The expert's labels cost most of the time. Only the values
# below differ from base.yaml, model/multimodal.yaml and algo/distill.yaml.
defaults:
  - base
  - model: multimodal
  - algo: distill
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

env:
  reward: error  # logged only (train/episode_reward): distillation learns from the labels
  num_envs: 16

collector:
  total_frames: 16_000  # 20 DAgger iterations
  frames_per_batch: 800  # one DAgger iteration: num_envs x max_steps, one episode of every env
  init_random_frames: 0  # must be 0: every visited state needs the expert's label

eval:
  every_frames: 1_600  # 2 iterations

checkpoint:
  every_frames: 1_600  # with the dataset
