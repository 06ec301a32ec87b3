# @package _global_
# The paper's TD3 setting, shared by config_image_paper.yaml and config_multimodal_paper.yaml
# (for a GPU machine): the full 200 x 200 grid and the authors' budget and TD3 settings (their
# code: 4000 episodes of 60 steps, one update per step, batch 100, lr 1e-4, gamma 0.99,
# exploration std 0.1, policy noise 0.2, delay 2) and their actor's pi tanh(u) heading.

num_threads: null  # torch's default thread count

env:
  grid_size: 200  # paper
  reward: error  # the authors' code (the CPU default is info_gain)

model:  # the paper's actor and observation (the CPU default adds the atan2 heading, the belief
        # statistics and the time feature)
  heading: tanh
  heading_scale: 1.0  # pi tanh(u)
  belief_stats: false
  time_feature: false

collector:
  total_frames: 250_000  # ~5000 episodes of 50 steps (the authors trained 4000 x 60)
  frames_per_batch: 320  # num_envs x 10 steps: 320 x 2 x m x 200^2 float beliefs held per batch
  init_random_frames: 10_000

replay_buffer:
  size: 1_000_000  # ~100 bytes per transition on the vector, 8 KiB with 64 px images (~8 GiB)

optim:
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
