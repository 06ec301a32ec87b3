# TD3 on the paper's multimodal vector ("TD3 multimodal" of Engin & Isler), with each target's
# belief statistics and the remaining time added:
#   python recipes/td3_multimodal.py [key=value ...]
# CPU default, sized for a 2-core machine: 2 targets, bearing, a 64 x 64 grid, 48k frames.
# Only the values below differ from base.yaml, model/multimodal.yaml and algo/td3.yaml;
# docs/results.md has what this default scores.
defaults:
  - base
  - model: multimodal
  - algo: td3
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

optim:
  batch_size: 256  # transitions per update (0.1: 128 at UTD 0.5, the same samples per frame)
  utd_ratio: 0.25  # updates per collected frame (40 per batch of 160): half the TD3Loss calls
