# The paper's "TD3 image" setting, for a GPU machine:
#   python recipes/td3_image.py --config-name config_image_paper [key=value ...]
# ResNet-34 (random init, one channel, group norm) + three FC layers to a 128-d latent, the full
# 200 x 200 grid, a 64 x 64 image, and the authors' budget and TD3 settings (their code: 4000
# episodes of 60 steps, one update per step, batch 100, lr 1e-4, gamma 0.99, exploration std 0.1,
# policy noise 0.2, delay 2). Only the fields below differ from config_image.yaml.
defaults:
  - config_image
  - _self_

num_threads: null  # torch's default thread count

env:
  grid_size: 200  # paper
  reward: error  # the authors' code (the CPU default is info_gain)
  num_envs: 32  # batched on the GPU
  compile: false  # true: torch.compile the belief kernels (CPU steps 1.5-2.5x faster at G = 200; compiling takes 10-60 s at start)

model:
  encoder: resnet34  # paper
  image_size: 64  # the design's default S
  latent_dim: 128  # c, the paper's latent size (the CPU default: 16)
  heading: tanh  # the paper's actor (the CPU default: atan2 heading, time feature)
  heading_scale: 1.0  # pi tanh(u)
  activation: relu  # the authors' actor and critic heads (the CPU default: tanh)
  time_feature: false
  vector: false  # the paper's state: the position and the latent (the CPU default adds the
  belief_stats: false  # multimodal vector; the authors' code appends the estimates:
                       # model.estimates=true)
  shared_encoder: false  # an encoder per network (the CPU default shares one); the authors'
                         # code encodes with a random, never-trained network, which is
                         # shared_encoder=true frozen_encoder=true

collector:
  total_frames: 250_000  # ~5000 episodes of 50 steps (the authors trained 4000 x 60)
  frames_per_batch: 320  # num_envs x 10 steps: 320 x 2 x m x 200^2 float beliefs held per batch
  init_random_frames: 10_000

replay_buffer:
  size: 1_000_000  # 8 KiB per transition with 64 px uint8 images: ~8 GiB, fits a 24 GiB machine

optim:
  backward: autograd  # an encoder per network: analytic covers the heads on a shared one only
  batch_size: 100  # authors
  utd_ratio: 1.0  # authors: one update per env step
  learning_starts: 5_000
  lr_actor: 1.0e-4  # authors
  lr_critic: 1.0e-4  # authors
  gamma: 0.99  # authors
  policy_noise: 0.2  # authors (radians)
  noise_clip: 0.5  # TD3 default (radians)

exploration:
  std: 0.1  # authors (radians), constant
  final_scale: 1.0
  annealing_frames: 1

eval:
  every_frames: 25_000
  episodes: 100

checkpoint:
  every_frames: 25_000
  keep_best: false  # true: also write <run>/checkpoints/best.pt at every periodic evaluation
                   # that is the best so far (its episodes are not the final evaluation's)
