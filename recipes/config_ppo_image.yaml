# PPO on the belief image (the TD3 image recipe with TorchRL's ClipPPOLoss and GAE):
#   python recipes/ppo_image.py [key=value ...]
#
# Same env, observation, image encoder, logging, evaluation and checkpoints as config_image.yaml;
# the actor is a TanhNormal heading (the SAC actor's network) and a value net replaces the twin
# critics. On-policy: no replay buffer and no random warm-up; each batch is used for ppo_epochs
# epochs of minibatches and then dropped. CPU default, the TD3 image recipe's problem and model (2
# targets, bearing, a 64 x 64 grid, a 32 x 32 uint8 image, the small CNN); not tuned. Far fewer
# gradient samples per frame than TD3, so ~310 frames/s while training here (2 shared cores) and
# 5x the TD3 image budget. Measured here with collector.total_frames=24000 (~4.5 min with the
# evaluations, TD3 image: ~15 min; 32 final episodes, seed 0): final error 1.15 mean / 0.87
# median against random 2.63 (the periodic evaluations swung between 1.4 and 2.3); the default
# 120_000-frame run has not been measured yet.

seed: 0  # seeds torch and the training env (the evaluation episodes have their own seed)
device: null  # null or auto: cuda when available, else cpu; or cpu, cuda, cuda:1, ...
resume: null  # path to a checkpoint (<run>/checkpoints/last.pt) to continue a killed run
run_dir: null  # output folder; null: runs/ppo_image-<date>-<time>
overwrite: false  # true: reuse a non-empty run_dir, replacing its files
num_threads: 1  # torch CPU threads; 1 is robust on a busy 2-core machine; null: torch's default

env:  # the problem (activeloc.env.EnvParams); the evaluation env uses the same settings
  num_targets: 2  # m, targets to localize
  sensor: bearing  # bearing (sigma 0.2 rad) or range (sigma 1)
  grid_size: 64  # G: histogram cells per side of each belief (paper: 200)
  max_steps: 50  # episode length (paper: 50)
  target_motion: static  # static or brownian (per-step covariance 0.1 I)
  reward: error  # error: -mean localization error (authors' code); belief: -mean image intensity;
                 # info_gain: decrease of the beliefs' total entropy (nats, no truth)
  num_envs: 16  # envs stepped as one batch by the collector
  compile: false  # true: torch.compile the belief kernels (CPU steps 1.5-2.5x faster at G = 200; compiling takes 10-60 s at start)
  extra: {}  # any other EnvParams field, e.g. {start_init: center, noise_std: 0.1}

model:  # networks (activeloc.models.ModelSpec)
  obs: image  # fixed by the recipe: the actor sees belief_image + robot_position
  encoder: small_cnn  # small_cnn (three stride-2 convs, CPU) or resnet34 (paper, GPU)
  image_size: 32  # S of the S x S belief image fed to the encoder
  image_dtype: uint8  # uint8 or float32 (how the env writes the image)
  antialias: true  # antialiased resize, so a sharp peak never vanishes when G > S
  latent_dim: 128  # c, the paper's latent size
  encoder_hidden: [256, 256]  # hidden widths of the three FC layers from encoder to latent
  hidden: [256, 256]  # actor and value MLP heads
  activation: tanh  # heads' hidden layers: tanh (all runs so far) or relu (the authors' TD3)
  heading_scale: 2.0  # heading = k pi tanh(u) sampled from a TanhNormal on [-k pi, k pi]; the env
                      # wraps it; k = 2 keeps every heading away from the tanh's saturation
  time_feature: false  # true: the remaining episode time (time_left) next to the robot position

collector:
  total_frames: 120_000  # env steps over all envs (a frame = one env step)
  frames_per_batch: 800  # per PPO iteration: num_envs x 50 steps (one episode's length per env)
  init_random_frames: 0  # must be 0: PPO's ratio needs the actor's log-probability of each action
  kind: single  # single: one process; multi_sync: MultiSyncCollector; ray: RayCollector
  num_workers: 2  # multi_sync / ray: workers, each with its own env.num_envs envs
  ray_address: null  # ray: null starts a local cluster; auto or ray://head:10001 joins one
  cpus_per_worker: 1  # ray: CPUs each collector actor reserves
  gpus_per_worker: 0  # ray: GPUs (fractions allowed) each actor reserves; > 0 puts its env on
                      # the training device

optim:
  ppo_epochs: 4  # passes over each collected batch
  minibatch_size: 200  # frames per gradient step; must divide frames_per_batch (4 per epoch)
  lr_actor: 3.0e-4  # Adam
  lr_critic: 1.0e-3  # Adam, the value net
  weight_decay: 0.0  # Adam L2 penalty
  gamma: 0.95  # discount; the 50-step error reward pays off within ~20 steps
  reward_scale: 0.1  # rewards are multiplied by this for GAE and the value net only (returns of
                     # -50..-100 at scale 1 take the value net hundreds of steps to reach)
  gae_lambda: 0.95  # GAE's lambda (0: one-step TD advantages, 1: Monte Carlo returns)
  clip_epsilon: 0.2  # the ratio's clip range [1 - eps, 1 + eps]
  entropy_coeff: 1.0e-3  # weight of the entropy bonus (a Monte Carlo estimate for TanhNormal)
  critic_coeff: 1.0  # weight of the value loss (separate networks: it only scales its gradient)
  loss_function: l2  # value loss: l2, l1 or smooth_l1
  normalize_advantage: true  # advantages standardized per minibatch
  max_grad_norm: 1.0  # clip each network's gradient norm; null: no clipping

eval:  # the evaluation harness (activeloc.evaluate) on separate, fixed episodes
  every_frames: 8_000  # evaluate the deterministic actor every this many frames
  episodes: 32  # episodes per periodic evaluation
  final_episodes: 100  # episodes of the final evaluation (results.json / results.md); 0: skip
  seed: 0  # seed of the final evaluation (same as python -m activeloc.evaluate --seed 0)
  baselines: [random, greedy-local]  # planners scored next to the actor in the final evaluation

checkpoint:
  every_frames: 8_000  # write <run>/checkpoints/last.pt (atomically) every this many frames
  keep_best: false  # true: also write <run>/checkpoints/best.pt at every periodic evaluation
                   # that is the best so far (its episodes are not the final evaluation's)

logger:
  backends: [wandb, csv]  # any of wandb, csv, tensorboard, mlflow (the last two: pip extras)
  wandb_mode: offline  # offline (default: no account, no network), online, or disabled
  project: activeloc  # wandb project, mlflow experiment
  exp_name: null  # wandb and mlflow run name; null: the run folder's name
  mlflow_tracking_uri: null  # null: a local file store <run_dir>/mlruns; else e.g. http://host:5000
  progress_bar: true  # tqdm bar with frames, episode reward and the latest evaluation error
  episode_figures: true  # save (and log as an image) a figure of one evaluation episode per eval

defaults:
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

hydra:
  run:
    dir: .
  output_subdir: null
