# TD3 on the belief image ("TD3 image" of Engin & Isler): python recipes/td3_image.py [key=value ...]
#
# CPU default, sized for a 2-core machine in about 15 minutes: 2 targets, bearing, a 64 x 64
# grid (cell 0.31; the env runs ~3x faster than at 200 x 200 and the image loses nothing at
# 32 px), a 32 x 32 uint8 image, the small CNN (ResNet-34 costs ~40x more per update on a CPU),
# one encoder for the actor and both critics (model.shared_encoder: 2x the frames/s of an
# encoder per network), a 16-d latent (the paper's 128 kept TD3 at 1.0-1.5 here), beside it
# the multimodal recipe's vector (model.vector: position, measurements, estimates, belief
# statistics, time; the authors' image state, too, appends the estimates to the latent), and
# 72k frames. Measured here (100 episodes, seed 0; docs/results.md, "Reading"): final error
# 0.180 / 0.196 / 0.162 / 0.218 over seeds 0-3 (td3_image_vector_long; seed 3 the plain command,
# 14 min with its final evaluation beside one other job), mean 0.189, 1.32x greedy-local's
# 0.143 (random 2.47); on 48k frames 0.265; the image-only actor (model.vector=false
# model.belief_stats=false, 48k frames, the default before) 0.36 over four seeds, with the
# 128-d latent 1.29 (shared encoder) and 1.31 (an encoder per network, 24k frames each).
# The ReLU heads since (td3_image_relu): 0.163 +- 0.009 over five seeds; with 32 envs per batch
# (td3_image_envs32, the default since 2026-12-17): 0.163 +- 0.008 over three.
# The paper's setting (ResNet-34, 200 x 200 grid, long budget) is config_image_paper.yaml:
#   python recipes/td3_image.py --config-name config_image_paper

seed: 0  # seeds torch and the training env (the evaluation episodes have their own seed)
device: null  # null or auto: cuda when available, else cpu; or cpu, cuda, cuda:1, ...
resume: null  # path to a checkpoint (<run>/checkpoints/last.pt) to continue a killed run
init_from: null  # path to a checkpoint whose actor (same model fields; e.g. recipes/distill.py's) this run starts from
run_dir: null  # output folder; null: runs/td3_image-<date>-<time>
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
  obs: image  # fixed by the recipe: the actor sees belief_image (+ the vector, below)
  encoder: small_cnn  # small_cnn (three stride-2 convs, CPU) or resnet34 (paper, GPU)
  image_size: 32  # S of the S x S belief image fed to the encoder
  image_dtype: uint8  # uint8 (4x smaller replay) or float32
  antialias: true  # antialiased resize, so a sharp peak never vanishes when G > S
  latent_dim: 16  # c; the paper's 128 (config_image_paper.yaml) kept TD3 at 1.0-1.5 mean error
                  # here, 16 learned to 0.30-0.41 (3 seeds, 48k frames; docs/results.md)
  encoder_hidden: [256, 256]  # hidden widths of the three FC layers from encoder to latent
  hidden: [256, 256]  # actor and critic MLP heads
  activation: relu  # heads' hidden layers: relu (the authors' TD3; lower error over 4-5 seeds
                    # on one machine, docs/learning.md) or tanh (runs before 2026-12-17)
  heading_scale: 2.0  # heading: tanh only: wrap(k pi tanh(u)); 1 is the paper's, whose seam at
                      # +-pi saturates the tanh (a k = 1 image actor got stuck at -pi); 2 does not
  time_feature: true  # the remaining episode time (time_left) next to the robot position
  robot_channel: false  # + a second image channel marking the robot's position (drawn by the encoder)
  shared_encoder: true  # one encoder (CNN + FC) for the actor and both critics, trained by the
                        # critic loss (DrQ-v2's scheme): each update ~2.3x cheaper; false: an
                        # encoder per network (the default before; as good, half as fast)
  frozen_encoder: false  # true (with shared_encoder): the encoder keeps its random initial
                         # weights, as the authors' code (a random, never-trained network)
  belief_stats: true  # + each target's belief mean, std (x, y), correlation and entropy (6m
                      # numbers): inside the vector with vector: true, else next to the
                      # position; the actor then runs for this num_targets only
  estimates: false  # true: + the filter's target estimates (m x 2, / L) next to the position, as
                    # the authors' image state has them; the actor then runs for this m only
  vector: true  # the networks read the multimodal vector (position, measurements, estimates,
                # statistics, time) beside the latent, for this m only; 48k frames: 0.265
                # mean over 3 seeds, against 0.359 with false (image, position, time)
  heading: atan2  # TD3 actor output: atan2 (two outputs (x, y), heading atan2(y, x): no seam, no
                  # saturation; heading_scale unused) or tanh (wrap(k pi tanh u); paper: k = 1).
                  # 12k frames, multimodal: atan2 0.64 mean, tanh 1.02 (docs/learning.md)

collector:
  total_frames: 72_000  # env steps over all envs (a frame = one env step); 48k: 0.24-0.29 mean error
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
  size: 200_000  # transitions (2 KiB each with 32 px uint8 images: 0.4 GiB)
  n_steps: 1  # n-step returns (TorchRL MultiStepTransform); 1: one-step TD (the paper)
  prioritized: false  # true: TorchRL's prioritized replay (proportional): the critic loss is
                      # weighted by priority_weight and |Q - target| is written back as priority
  alpha: 0.6  # prioritized: priority exponent (0: uniform)
  beta: 0.4  # prioritized: importance-weight exponent (1: full correction)
  sample_per_batch: true  # uniform replay: a collected batch's updates draw their samples in one
                          # call (same distribution, a quarter of the time); false: one draw per
                          # update (all earlier runs); prioritized replay: always one

optim:
  batch_size: 64  # transitions per update (the CNN updates dominate the CPU time)
  utd_ratio: 0.25  # gradient updates per collected frame (40 per batch of 160)
  learning_starts: 1_000  # no update before the buffer holds this many transitions
  lr_actor: 1.0e-3  # Adam (see the header: 3e-4 with batch 128 learned less in the same time)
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
  backward: analytic  # the heads' gradients written out, the shared encoder's through autograd
                      # (0.87-0.92x the update; needs model.shared_encoder=true; docs/learning.md);
                      # autograd: torch's backward (every image run before 2026-12-17, evening)

exploration:  # AdditiveGaussianModule on the heading
  std: 0.6  # noise std (radians) at the start
  final_scale: 0.3  # the std is annealed linearly to final_scale * std ...
  annealing_frames: 60_000  # ... over this many frames

eval:  # the evaluation harness (activeloc.evaluate) on separate, fixed episodes
  every_frames: 4_000  # evaluate the deterministic actor every this many frames
  episodes: 32  # episodes per periodic evaluation
  final_episodes: 100  # episodes of the final evaluation (results.json / results.md); 0: skip
  seed: 0  # seed of the final evaluation (same as python -m activeloc.evaluate --seed 0)
  baselines: [random, greedy-local]  # planners scored next to the actor in the final evaluation

checkpoint:
  every_frames: 4_000  # write <run>/checkpoints/last.pt (atomically) every this many frames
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
