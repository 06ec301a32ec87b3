# SAC on the paper's multimodal vector (the TD3 multimodal recipe with TorchRL's SACLoss):
#   python recipes/sac_multimodal.py [key=value ...]
#
# Same env, observation, networks (the actor's head has a second output, the TanhNormal scale),
# logging, evaluation and checkpoints as config_multimodal.yaml; the optim block differs
# (temperature instead of TD3's target smoothing and delay) and there is no exploration block:
# the stochastic actor explores by itself. CPU default, the TD3 multimodal budget.

seed: 0  # seeds torch and the training env (the evaluation episodes have their own seed)
device: null  # null or auto: cuda when available, else cpu; or cpu, cuda, cuda:1, ...
resume: null  # path to a checkpoint (<run>/checkpoints/last.pt) to continue a killed run
run_dir: null  # output folder; null: runs/sac_multimodal-<date>-<time>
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
  obs: multimodal  # fixed by the recipe: the actor sees the observation vector
  hidden: [256, 256]  # actor and critic MLP heads
  activation: tanh  # heads' hidden layers: tanh (all runs so far) or relu (the authors' TD3)
  heading_scale: 2.0  # heading = wrap(k pi tanh(u)); 1 is the paper's pi tanh(u), whose seam at
                      # +-pi saturates the tanh (a k = 1 image actor got stuck at -pi); 2 does not
  normalize: true  # positions / L, ranges / (L sqrt 2), angle-encoded bearings / pi
  bearing_encoding: cossin  # cossin: each bearing as (cos z, sin z); angle: raw radians
  belief_stats: false  # true: + per target the belief's mean, std (x, y), correlation, entropy
  time_feature: false  # true: + the remaining episode time (max_steps - step) / max_steps

collector:
  total_frames: 48_000  # env steps over all envs (a frame = one env step)
  frames_per_batch: 160  # per collector iteration: num_envs x 10 steps
  init_random_frames: 2_400  # uniformly random headings first, to seed the buffer
  kind: single  # single: one process; multi_sync: MultiSyncCollector; multi_async: MultiAsyncCollector
                # (collects while this process trains; num_workers=1 uses a second core); ray: RayCollector
  num_workers: 2  # multi_sync / multi_async / ray: workers, each with its own env.num_envs envs
  ray_address: null  # ray: null starts a local cluster; auto or ray://head:10001 joins one
  cpus_per_worker: 1  # ray: CPUs each collector actor reserves
  gpus_per_worker: 0  # ray: GPUs (fractions allowed) each actor reserves

replay_buffer:
  size: 1_000_000  # transitions (~100 bytes each: 0.1 GiB)
  n_steps: 1  # n-step returns (TorchRL MultiStepTransform); 1: one-step TD (the paper)
  prioritized: false  # true: TorchRL's prioritized replay (proportional): the critic loss is
                      # weighted by priority_weight and |Q - target| is written back as priority
  alpha: 0.6  # prioritized: priority exponent (0: uniform)
  beta: 0.4  # prioritized: importance-weight exponent (1: full correction)
  sample_per_batch: true  # uniform replay: a collected batch's updates draw their samples in one
                          # call (same distribution, a quarter of the time); false: one draw per
                          # update (all earlier runs); prioritized replay: always one

optim:
  batch_size: 128  # transitions per update (half the cost of 256: twice the updates per minute)
  utd_ratio: 0.5  # gradient updates per collected frame (80 per batch of 160)
  learning_starts: 1_000  # no update before the buffer holds this many transitions
  lr_actor: 1.0e-3  # Adam
  lr_critic: 1.0e-3  # Adam
  weight_decay: 0.0  # Adam L2 penalty
  gamma: 0.95  # discount; the 50-step error reward pays off within ~20 steps
  loss_function: l2  # critic loss: l2, l1 or smooth_l1
  target_update_polyak: 0.995  # SoftUpdate: target <- 0.995 target + 0.005 online
  lr_alpha: 3.0e-4  # Adam on log(alpha), the entropy temperature
  alpha_init: 1.0  # initial temperature
  target_entropy: auto  # auto: -1 nat (minus the action dimension); or a number

eval:  # the evaluation harness (activeloc.evaluate) on separate, fixed episodes
  every_frames: 6_000  # evaluate the deterministic actor every this many frames
  episodes: 32  # episodes per periodic evaluation
  final_episodes: 100  # episodes of the final evaluation (results.json / results.md); 0: skip
  seed: 0  # seed of the final evaluation (same as python -m activeloc.evaluate --seed 0)
  baselines: [random, greedy-local]  # planners scored next to the actor in the final evaluation

checkpoint:
  every_frames: 6_000  # write <run>/checkpoints/last.pt (atomically) every this many frames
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
