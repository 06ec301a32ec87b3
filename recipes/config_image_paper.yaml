# The paper's "TD3 image" setting, for a GPU machine:
#   python recipes/td3_image.py --config-name config_image_paper [key=value ...]
# config_image.yaml with paper.yaml's grid, budget and TD3 settings, and the paper's encoder:
# ResNet-34 (random init, one channel, group norm) + three FC layers to a 128-d latent, on a
# 64 x 64 image, beside the robot position. One encoder serves the actor and both critics,
# trained by the critic loss, as on the CPU.
defaults:
  - config_image
  - paper
  - _self_

model:
  encoder: resnet34  # paper
  image_size: 64  # the design's default S
  latent_dim: 128  # c, the paper's latent size (the CPU default: 16)
  vector: false  # the paper's state: the position and the latent (the authors' code also
                 # appends the estimates: model.estimates=true)
