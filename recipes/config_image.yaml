# TD3 on the belief image ("TD3 image" of Engin & Isler): python recipes/td3_image.py [key=value ...]
# CPU default, sized for a 2-core machine: 2 targets, bearing, a 64 x 64 grid, a 32 x 32 uint8
# image, the small CNN with a 16-d latent shared by the actor and both critics, the multimodal
# vector beside it, 72k frames. Only the values below differ from base.yaml, model/image.yaml and
# algo/td3.yaml; docs/results.md has what this default scores.
defaults:
  - base
  - model: image
  - algo: td3
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

collector:
  total_frames: 72_000  # the image actor needs more frames than the vector one

replay_buffer:
  size: 200_000  # 2 KiB per transition with 32 px uint8 images: 0.4 GiB

optim:
  batch_size: 64  # transitions per update (the CNN updates dominate the CPU time)
  utd_ratio: 0.25  # gradient updates per collected frame (40 per batch of 160)

exploration:
  annealing_frames: 60_000

eval:
  every_frames: 4_000

checkpoint:
  every_frames: 4_000
