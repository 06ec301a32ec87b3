# PPO on the belief image (TorchRL's ClipPPOLoss and GAE): python recipes/ppo_image.py
# The actor is a TanhNormal on the image (and the position) through its own encoder; the value
# net has another. Only the values below differ from base.yaml, model/image.yaml and algo/ppo.yaml.
defaults:
  - base
  - model: image
  - algo: ppo
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

env:
  reward: error
  num_envs: 16

collector:
  total_frames: 120_000
  frames_per_batch: 800  # per PPO iteration: num_envs x 50 steps (one episode per env)
  init_random_frames: 0  # must be 0: PPO's ratio needs the actor's log-probability of each action
  num_workers: 2  # multi_sync / ray workers

model:
  latent_dim: 128  # the paper's latent
  activation: tanh
  heading: tanh  # the TanhNormal actor's deterministic heading
  vector: false  # the image and the position, the paper's state
  belief_stats: false
  time_feature: false

eval:
  every_frames: 8_000

checkpoint:
  every_frames: 8_000
