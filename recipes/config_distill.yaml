# Planner-guided learning (DAgger, a planner as the expert): python recipes/distill.py [key=value ...]
#
# One config for both observations: model.obs=multimodal (default, the paper's vector) or
# model.obs=image (the belief image and the small CNN); the model fields of the other observation
# are ignored. The actor, the env, the logs, the evaluation and the checkpoint format are the TD3
# recipes'; the optim block is a supervised one and the dagger block names the expert.
# CPU default, sized for a 2-core machine: 2 targets, bearing, a 64 x 64 grid. The expert's
# labels cost most of the time (greedy-local runs on every visited state).

seed: 0  # seeds torch and the training env (the evaluation episodes have their own seed)
device: null  # null or auto: cuda when available, else cpu; or cpu, cuda, cuda:1, ...
resume: null  # path to a checkpoint (<run>/checkpoints/last.pt) to continue a killed run
run_dir: null  # output folder; null: runs/distill_<obs>-<date>-<time>
overwrite: false  # true: reuse a non-empty run_dir, replacing its files
num_threads: 1  # torch CPU threads; 1 is robust on a busy 2-core machine; null: torch's default

env:  # the problem (activeloc.env.EnvParams); the evaluation env uses the same settings
  num_targets: 2  # m, targets to localize
  sensor: bearing  # bearing (sigma 0.2 rad) or range (sigma 1)
  grid_size: 64  # G: histogram cells per side of each belief (paper: 200)
  max_steps: 50  # episode length (paper: 50)
  target_motion: static  # static or brownian (per-step covariance 0.1 I)
  reward: error  # logged only (train/episode_reward): distillation learns from the labels
  num_envs: 16  # envs stepped as one batch by the collector
  compile: false  # true: torch.compile the belief kernels (CPU steps 1.5-2.5x faster at G = 200; compiling takes 10-60 s at start)
  extra: {}  # any other EnvParams field, e.g. {start_init: center, noise_std: 0.1}

model:  # networks (activeloc.models.ModelSpec): the same fields, and so weights, as the TD3 recipes'
  obs: multimodal  # multimodal (observation vector) or image (belief_image + robot_position)
  hidden: [256, 256]  # actor MLP head
  activation: relu  # heads' hidden layers: relu (the TD3 recipes' default, so that init_from
                    # takes a distilled actor as it is) or tanh (runs before 2026-12-17)
  heading: atan2  # actor output: atan2 (two outputs (x, y), as the TD3 configs, so init_from can
                  # fine-tune it) or tanh (wrap(k pi tanh u))
  heading_scale: 2.0  # heading: tanh only: wrap(k pi tanh(u)) (k = 2 has no seam at +-pi)
  belief_stats: true  # multimodal: + per target the belief's mean, std (x, y), correlation and
                      # entropy: the uncertainty the expert plans on (16k frames, bearing m = 2:
                      # 0.165 mean with these three defaults, 0.355 with the paper's vector + tanh)
  time_feature: true  # + the remaining episode time (max_steps - step) / max_steps
  actor_net: mlp  # multimodal: mlp, or target_sum (heading atan2): one MLP shared by the targets
                  # scores heading_bins headings per target and the scores are summed over the
                  # targets, as greedy-local sums their informations; runs for any num_targets
  heading_bins: 36  # target_sum: candidate headings 2 pi k / K scored per target
  normalize: true  # multimodal: positions / L, ranges / (L sqrt 2), angle-encoded bearings / pi
  bearing_encoding: cossin  # multimodal: each bearing as (cos z, sin z); angle: raw radians
  encoder: small_cnn  # image: small_cnn (three stride-2 convs, CPU) or resnet34 (paper, GPU)
  image_size: 32  # image: S of the S x S belief image fed to the encoder
  image_dtype: uint8  # image: uint8 (4x smaller dataset) or float32
  antialias: true  # image: antialiased resize, so a sharp peak never vanishes when G > S
  latent_dim: 128  # image: c, the paper's latent size
  encoder_hidden: [256, 256]  # image: hidden widths of the three FC layers from encoder to latent
  robot_channel: false  # image: + a channel marking the robot's position beside the belief image

dagger:
  expert: greedy-local  # any planner of activeloc.planners.PLANNERS; oracles (offline-fisher) read the truth
  expert_kwargs: {}  # keywords of the planner, e.g. +dagger.expert_kwargs.max_cells=256 on the command line
  beta_decay: 0.5  # iteration i executes the expert's heading with probability 0.5^i (i = 0: the expert's own rollout)

collector:
  total_frames: 16_000  # env steps over all envs (a frame = one env step): 20 DAgger iterations
  frames_per_batch: 800  # one DAgger iteration: num_envs x max_steps, one episode of every env
  init_random_frames: 0  # must be 0: every visited state needs the expert's label
  kind: single  # single only: the mixture is set in this process before each batch

replay_buffer:
  size: 200_000  # (observation, expert heading) pairs kept; DAgger keeps all of a default run

optim:
  batch_size: 256  # pairs per Adam step
  utd_ratio: 0.5  # Adam steps per collected frame (400 per iteration of 800 frames)
  lr: 1.0e-3  # Adam
  weight_decay: 0.0  # Adam L2 penalty

eval:  # the evaluation harness (activeloc.evaluate) on separate, fixed episodes
  every_frames: 1_600  # evaluate the deterministic actor every this many frames (2 iterations)
  episodes: 32  # episodes per periodic evaluation
  final_episodes: 100  # episodes of the final evaluation (results.json / results.md); 0: skip
  seed: 0  # seed of the final evaluation (same as python -m activeloc.evaluate --seed 0)
  baselines: [random, greedy-local]  # planners scored next to the actor in the final evaluation

checkpoint:
  every_frames: 1_600  # write <run>/checkpoints/last.pt (atomically, with the dataset) every this many frames
  keep_best: false  # true: also write <run>/checkpoints/best.pt at every periodic evaluation
                   # that is the best so far (its episodes are not the final evaluation's)

logger:
  backends: [wandb, csv]  # any of wandb, csv
  wandb_mode: offline  # offline (default: no account, no network), online, or disabled
  project: activeloc  # wandb project
  exp_name: null  # wandb run name; null: the run folder's name
  progress_bar: true  # tqdm bar with frames, the actor-expert disagreement and the latest evaluation error
  episode_figures: true  # save (and log to wandb) a figure of one evaluation episode per eval

defaults:
  - _self_
  - override hydra/job_logging: none  # our own logging; hydra writes nothing to disk

hydra:
  run:
    dir: .
  output_subdir: null
