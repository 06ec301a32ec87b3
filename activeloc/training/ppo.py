"""PPO's parts: the clipped loss with its GAE, the optimizers, minibatches of a collected
batch, the logged loss terms, and the config fields PPO reads.

The update (advantages once per batch, then epochs of minibatch steps) is written in the
recipe, ``recipes/ppo_image.py``.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from activeloc.training.config import LOSS_FUNCTIONS, ConfigError, check

__all__ = ["METRICS", "validate", "make_loss", "make_optimizers", "minibatches"]

# ClipPPOLoss outputs the PPO recipe logs, as (our name, TorchRL's key).
METRICS = (
    ("actor_loss", "loss_objective"),
    ("value_loss", "loss_critic"),
    ("entropy_loss", "loss_entropy"),
    ("entropy", "entropy"),
    ("kl_approx", "kl_approx"),
    ("clip_fraction", "clip_fraction"),
    ("explained_variance", "explained_variance"),
)


def validate(cfg: DictConfig) -> None:
    """On-policy epochs over the collected batch, GAE, the clipped objective, no random warm-up."""
    random_frames = cfg.collector.init_random_frames
    if random_frames:
        raise ConfigError(
            "collector.init_random_frames must be 0 for PPO (uniformly random headings have no "
            f"log-probability under the actor for its ratio), got {random_frames}"
        )
    for key in ("lr_actor", "lr_critic", "clip_epsilon", "critic_coeff", "reward_scale"):
        check(cfg, f"optim.{key}", float, 0, low_open=True)
    check(cfg, "optim.gamma", float, 0, 1, low_open=True)
    check(cfg, "optim.gae_lambda", float, 0, 1)
    check(cfg, "optim.weight_decay", float, 0)
    check(cfg, "optim.entropy_coeff", float, 0)
    check(cfg, "optim.loss_function", choices=LOSS_FUNCTIONS)
    check(cfg, "optim.ppo_epochs", int, 1)
    check(cfg, "optim.normalize_advantage", choices=(True, False))
    if cfg.optim.max_grad_norm is not None:
        check(cfg, "optim.max_grad_norm", float, 0, low_open=True)
    mb = check(cfg, "optim.minibatch_size", int, 1)
    fpb = cfg.collector.frames_per_batch
    if fpb % mb:
        raise ConfigError(
            f"optim.minibatch_size ({mb}) must divide collector.frames_per_batch ({fpb}): "
            "each epoch splits the collected batch into equal minibatches"
        )


def make_loss(cfg: DictConfig, actor, value) -> tuple[ClipPPOLoss, GAE]:
    """PPO's clipped surrogate, value and entropy terms, and the GAE that feeds it advantages.

    ``GAE`` writes ``advantage`` and ``value_target`` into a collected (N, T) batch (run it under
    ``no_grad`` once per batch); ``ClipPPOLoss`` then reads them from each minibatch and
    recomputes the actor's log-probability of the collected ``action`` for the ratio.
    """
    o = cfg.optim
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=value,
        clip_epsilon=o.clip_epsilon,
        entropy_bonus=o.entropy_coeff > 0,
        entropy_coeff=o.entropy_coeff,
        critic_coeff=o.critic_coeff,
        loss_critic_type=o.loss_function,
        normalize_advantage=o.normalize_advantage,
    )
    gae = GAE(gamma=o.gamma, lmbda=o.gae_lambda, value_network=value, average_gae=False)
    return loss, gae


def make_optimizers(cfg: DictConfig, loss: ClipPPOLoss) -> dict[str, torch.optim.Optimizer]:
    """``{"actor": Adam, "critic": Adam}``: the actor and the state-value net."""
    o = cfg.optim
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    value_params = list(loss.critic_network_params.flatten_keys().values())
    return {
        "actor": torch.optim.Adam(actor_params, lr=o.lr_actor, weight_decay=o.weight_decay),
        "critic": torch.optim.Adam(value_params, lr=o.lr_critic, weight_decay=o.weight_decay),
    }


def minibatches(data: TensorDictBase, size: int):
    """``data`` (flat) in a fresh random order, as consecutive minibatches of ``size``."""
    order = torch.randperm(data.shape[0], device=data.device)
    for idx in order.split(size):
        yield data[idx]
