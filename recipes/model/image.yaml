# The belief image through a CNN encoder, with the multimodal vector beside its latent.
defaults:
  - base
  - _self_

obs: image  # fixed by the recipe: the actor sees belief_image (+ the vector)
encoder: small_cnn  # small_cnn (three stride-2 convs, CPU) or resnet34 (paper, GPU)
image_size: 32  # S of the S x S belief image fed to the encoder
image_dtype: uint8  # uint8 (4x smaller replay) or float32
antialias: true  # antialiased resize, so a sharp peak never vanishes when G > S
latent_dim: 16  # c of the encoder's latent (the paper's 128 learned far less here)
encoder_hidden: [256, 256]  # hidden widths of the three FC layers from encoder to latent
vector: true  # the networks read the multimodal vector (position, measurements, estimates,
              # statistics, time) beside the latent, for this m only; false: the position
              # (and time_left, belief_stats) beside it, the paper's state
estimates: false  # vector false: + the filter's target estimates (m x 2, / L) by the position,
                  # as the authors' image state has them
robot_channel: false  # + a second image channel marking the robot's position
