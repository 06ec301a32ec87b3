# What every recipe shares: the run, the problem, collection, evaluation, checkpoints and logs.
# A recipe's config (config_<recipe>.yaml) picks a model and an algorithm group on top of this
# and changes only the values that differ; `--cfg job` on a recipe's command line prints the
# composed config.

seed: 0  # seeds torch and the training env (the evaluation episodes have their own seed)
device: null  # null or auto: cuda when available, else cpu; or cpu, cuda, cuda:1, ...
resume: null  # path to a checkpoint (<run>/checkpoints/last.pt) to continue a killed run
run_dir: null  # output folder; null: runs/<recipe>-<date>-<time>
overwrite: false  # true: reuse a non-empty run_dir, replacing its files (false refuses it)
num_threads: 1  # torch CPU threads (1 is robust on a busy 2-core machine); null: torch's default

env:  # the problem (activeloc.env.EnvParams); the evaluation env uses the same settings
  num_targets: 2  # m, targets to localize
  sensor: bearing  # bearing (sigma 0.2 rad) or range (sigma 1)
  grid_size: 64  # G: histogram cells per side of each belief (paper: 200)
  max_steps: 50  # episode length (paper: 50)
  target_motion: static  # static or brownian (per-step covariance 0.1 I)
  reward: info_gain  # info_gain: decrease of the beliefs' total entropy (nats, no truth); error:
                     # -mean localization error (authors' code); belief: -mean image intensity
  num_envs: 32  # envs stepped as one batch by the collector
  belief_kernel: auto  # auto | cpp | torch | compile: how the belief step runs (same results
                       # within float rounding); auto: the C++ kernel on the CPU for bearing and
                       # range (built once per machine), else torch; compile: torch.compile'd
                       # kernels (compiled at the first step)
  extra: {}  # any other EnvParams field, e.g. {start_init: center, noise_std: 0.1}

collector:
  total_frames: 48_000  # env steps over all envs (a frame = one env step)
  frames_per_batch: 160  # per collector iteration: num_envs x 5 steps
  init_random_frames: 2_400  # uniformly random headings first, to seed the buffer
  kind: single  # single: one process; multi_sync: MultiSyncCollector; multi_async:
                # MultiAsyncCollector (off-policy only: collects while this process trains);
                # ray: RayCollector
  num_workers: 1  # multi_sync / multi_async / ray: workers, each with its own env.num_envs envs
                  # (multi_sync, ray: frames_per_batch a multiple of num_workers x num_envs)
  ray_address: null  # ray: null starts a local cluster; auto or ray://head:10001 joins one
  cpus_per_worker: 1  # ray: CPUs each collector actor reserves
  gpus_per_worker: 0  # ray: GPUs (fractions allowed) each actor reserves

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

hydra:
  run:
    dir: .  # the recipes write into run_dir themselves
  output_subdir: null
