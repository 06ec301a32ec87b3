# SAC on the paper's multimodal vector (TorchRL's SACLoss): python recipes/sac_multimodal.py
# Same env, observation, logging, evaluation and checkpoints as config_multimodal.yaml; the
# actor is a TanhNormal on wrap(k pi tanh u). Only the values below differ from base.yaml,
# model/multimodal.yaml and algo/sac.yaml.
defaults:
  - base
  - model: multimodal
  - algo: sac
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

env:
  reward: error
  num_envs: 16

collector:
  num_workers: 2  # multi_sync / ray workers

model:
  activation: tanh
  heading: tanh  # the TanhNormal actor's deterministic heading
  belief_stats: false
  time_feature: false
