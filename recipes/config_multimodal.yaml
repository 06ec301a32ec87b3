# TD3 on the paper's multimodal vector ("TD3 multimodal" of Engin & Isler):
#   python recipes/td3_multimodal.py [key=value ...]
#
# The actor sees (robot position, measurements, estimates), scaled to [0, 1] with bearings as
# (cos, sin) pairs, each target's belief statistics (mean, standard deviations, correlation,
# entropy) and the remaining time: 2 + 10m + 1 numbers. CPU default, sized for a 2-core machine
# in about 10 minutes: 2 targets, bearing, a 64 x 64 grid (cell 0.31; the env runs ~3x faster
# than at 200 x 200).
# Measured here (48k frames, 8.9-14 min with a 100-episode evaluation, two to three jobs on the
# 2 cores; 100 episodes, seed 0): final error 0.175 / 0.176 / 0.162 mean for seeds 0 / 1 / 2
# (1.20x greedy-local's 0.143; random 2.47). Without the belief statistics the same run scored
# 0.246 over three seeds. The atan2 heading, the information-gain reward, the time feature and
# the belief statistics are what moved it from the earlier 0.85 (docs/learning.md). Since
# 2026-12-17 (the written-out update, 32 envs): 0.168 +- 0.017 over seeds 0-9, ~3 minutes each.
# The paper's setting (200 x 200 grid, long budget) is config_multimodal_paper.yaml:
#   python recipes/td3_multimodal.py --config-name config_multimodal_paper

seed: 0  # seeds torch and the training env (the evaluation episodes have their own seed)
device: null  # null or auto: cuda when available, else cpu; or cpu, cuda, cuda:1, ...
resume: null  # path to a checkpoint (<run>/checkpoints/last.pt) to continue a killed run
init_from: null  # path to a checkpoint whose actor (same model fields; e.g. recipes/distill.py's) this run starts from
run_dir: null  # output folder; null: runs/td3_multimodal-<date>-<time>
overwrite: false  # true: reuse a non-empty run_dir, replacing its files
num_threads: 1  # torch CPU threads; 1 is robust on a busy 2-core machine (2: 1.2-1.3x the frames/s on an idle one, ~0.35x with a core busy; docs/learning.md); null: torch's default

env:  # the problem (activeloc.env.EnvParams); the evaluation env uses the same settings
  num_targets: 2  # m, targets to localize
  sensor: bearing  # bearing (sigma 0.2 rad) or range (sigma 1)
  grid_size: 64  # G: histogram cells per side of each belief (paper: 200)
  max_steps: 50  # episode length (paper: 50)
  target_motion: static  # static or brownian (per-step covariance 0.1 I)
  reward: info_gain  # info_gain: decrease of the beliefs' total entropy (nats, no truth); error:
                     # -mean localization error (authors' code); belief: -mean image intensity.
                     # 12k-frame multimodal ablation (docs/learning.md): info_gain + time_feature
                     # 0.29 mean, error reward 0.64
  num_envs: 32  # envs stepped as one batch by the collector (16 before 2026-12-17: a larger
                # batch makes each frame ~30% cheaper to collect, the same learning, docs/learning.md)
  compile: false  # true: torch.compile the belief kernels (CPU steps 1.5-2.5x faster at G = 200; compiling takes 10-60 s at start)
  extra: {}  # any other EnvParams field, e.g. {start_init: center, noise_std: 0.1}

model:  # networks (activeloc.models.ModelSpec)
  obs: multimodal  # fixed by the recipe: the actor sees the observation vector
  hidden: [256, 256]  # actor and critic MLP heads
  activation: relu  # heads' hidden layers: relu (the authors' TD3; lower error over 4-5 seeds
                    # on one machine, docs/learning.md) or tanh (runs before 2026-12-17)
  heading_scale: 2.0  # heading: tanh only: wrap(k pi tanh(u)); 1 is the paper's, whose seam at
                      # +-pi saturates the tanh (a k = 1 image actor got stuck at -pi); 2 does not
  heading: atan2  # TD3 actor output: atan2 (two outputs (x, y), heading atan2(y, x): no seam, no
                  # saturation; heading_scale unused) or tanh (wrap(k pi tanh u); paper: k = 1).
                  # 12k frames, multimodal: atan2 0.64 mean, tanh 1.02 (docs/learning.md)
  normalize: true  # positions / L, ranges / (L sqrt 2), angle-encoded bearings / pi
  bearing_encoding: cossin  # cossin: each bearing as (cos z, sin z); angle: raw radians
  belief_stats: true  # + per target the belief's mean, std (x, y), correlation, entropy; 48k frames,
                      # 3 seeds: 0.171 mean with them, 0.246 without (docs/results.md)
  time_feature: true  # + the remaining episode time (max_steps - step) / max_steps
  actor_net: mlp  # mlp, or target_sum (needs heading atan2): one MLP shared by the targets
                  # scores heading_bins headings per target, summed over targets (greedy-local's
                  # form); runs for any number of targets. The critic stays an MLP.
  heading_bins: 36  # target_sum: candidate headings scored per target

collector:
  total_frames: 48_000  # env steps over all envs (a frame = one env step)
  frames_per_batch: 160  # per collector iteration: num_envs x 5 steps
  init_random_frames: 2_400  # uniformly random headings first, to seed the buffer
  kind: single  # single: one process; multi_sync: MultiSyncCollector; multi_async: MultiAsyncCollector
                # (collects while this process trains; num_workers=1 uses a second core); ray: RayCollector
  num_workers: 1  # multi_sync / multi_async / ray: workers, each with its own env.num_envs envs
                  # (frames_per_batch must be a multiple of num_workers x num_envs: 2 workers need 320)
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
  lr_actor: 1.0e-3  # Adam (see the header: 3e-4 with batch 256 learned less in the same time)
  lr_critic: 1.0e-3  # Adam
  weight_decay: 0.0  # Adam L2 penalty
  gamma: 0.95  # discount; the 50-step error reward pays off within ~20 steps
  loss_function: l2  # critic loss: l2, l1 or smooth_l1
  target_update_polyak: 0.995  # SoftUpdate: target <- 0.995 target + 0.005 online
  policy_update_delay: 2  # TD3's delayed actor and target updates (every 2 critic steps)
  actor_frozen_frames: 0  # the actor keeps its weights (critic and targets train) until this many frames: a warm-up for init_from
  bc_coef: 0.0  # > 0 (with init_from): TD3+BC-style pull of the actor's headings toward the init_from actor's (0.8 ~ TD3+BC's alpha 2.5)
  actor_ema: 0.0  # > 0 (e.g. 0.999): evaluate and save a moving average of the actor's weights, avg <- d avg + (1 - d) actor after each actor step; 0: off
  policy_noise: 0.4  # target policy smoothing noise std (radians)
  noise_clip: 1.0  # clip of that noise (radians)
  fused: true  # Adam's fused kernel (equal to float rounding; ~15% faster updates on a CPU)
  compile: false  # true: torch.compile the critic and actor steps (see docs/learning.md)
  backward: analytic  # analytic: the MLPs' gradients as written-out matmuls, both critics in one
                      # batched call (equal to autograd's to float rounding, ~1.5x faster
                      # updates on a CPU); autograd: torch's backward (all earlier runs)

exploration:  # AdditiveGaussianModule on the heading
  std: 0.6  # noise std (radians) at the start
  final_scale: 0.3  # the std is annealed linearly to final_scale * std ...
  annealing_frames: 40_000  # ... over this many frames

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
