"""The recipes' parts, one concern per module, assembled from TorchRL pieces.

=========================================  ===================================================
module                                     holds
=========================================  ===================================================
:mod:`~activeloc.training.config`          config validation, env / model parameters
:mod:`~activeloc.training.run`             run start, loggers, per-batch bookkeeping, run end
:mod:`~activeloc.training.collect`         training env, collectors (single / multi_sync /
                                           Ray), replay buffer (n-step, prioritized)
:mod:`~activeloc.training.evaluation`      periodic and final evaluation, training curves
:mod:`~activeloc.training.td3`             TD3: loss, exploration noise, optimizers, its fields
:mod:`~activeloc.training.sac`             SAC: loss, optimizers, its fields
:mod:`~activeloc.training.ppo`             PPO: loss with GAE, optimizers, minibatches, fields
:mod:`~activeloc.training.distill`         DAgger: the expert mixture, periodic heading loss,
                                           the labelled dataset, warm starts
=========================================  ===================================================

Each algorithm's update step is written in its recipe (``recipes/*.py``). The names below are
re-exported here, so a recipe reads ``from activeloc import training as T`` and then
``T.make_collector(...)``, ``T.td3.make_loss(...)``.
"""

from activeloc.training import distill, ppo, sac, td3
from activeloc.training.collect import (
    make_collector,
    make_replay_buffer,
    make_train_env,
    replay_samples,
    to_rollout,
    to_transitions,
    update_priorities,
)
from activeloc.training.config import (
    ConfigError,
    env_kwargs,
    make_model_spec,
    validate_config,
)
from activeloc.training.evaluation import Evaluator, eval_config, final_evaluation, plot_history
from activeloc.training.run import (
    Bookkeeper,
    RunLogger,
    crossed,
    finish_run,
    make_logger,
    make_run_dir,
    mean_losses,
    resolve_device,
    run_or_exit,
    start_run,
)

__all__ = [
    "td3",
    "sac",
    "ppo",
    "distill",
    "ConfigError",
    "validate_config",
    "env_kwargs",
    "make_model_spec",
    "start_run",
    "crossed",
    "resolve_device",
    "make_run_dir",
    "RunLogger",
    "make_logger",
    "mean_losses",
    "Bookkeeper",
    "finish_run",
    "run_or_exit",
    "make_train_env",
    "make_collector",
    "make_replay_buffer",
    "to_rollout",
    "to_transitions",
    "replay_samples",
    "update_priorities",
    "Evaluator",
    "eval_config",
    "final_evaluation",
    "plot_history",
]
