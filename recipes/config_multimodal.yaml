# TD3 on the paper's multimodal vector ("TD3 multimodal" of Engin & Isler), with each target's
# belief statistics and the remaining time added:
#   python recipes/td3_multimodal.py [key=value ...]
# CPU default, sized for a 2-core machine: 2 targets, bearing, a 64 x 64 grid, 48k frames.
# The values are base.yaml's, model/multimodal.yaml's and algo/td3.yaml's; docs/results.md has
# what this default scores.
defaults:
  - base
  - model: multimodal
  - algo: td3
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk
