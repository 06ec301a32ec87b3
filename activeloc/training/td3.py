"""TD3's parts: the loss with its target updater, the exploration noise, the optimizers, and
the config fields TD3 reads.

The update itself (one critic step, and every ``policy_update_delay`` steps an actor and target
step) is written in the recipe, ``recipes/td3_image.py``, as TorchRL's sota-implementations do.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss

from activeloc.models import ModelSpec, WrapHeading, tanh_spec
from activeloc.training.config import check, validate_off_policy

__all__ = ["validate", "make_loss", "make_exploration", "make_optimizers"]


def validate(cfg: DictConfig) -> None:
    """The off-policy fields plus TD3's delays, target smoothing and exploration noise."""
    validate_off_policy(cfg)
    check(cfg, "optim.policy_update_delay", int, 1)
    check(cfg, "optim.policy_noise", float, 0)
    check(cfg, "optim.noise_clip", float, 0)
    check(cfg, "exploration.std", float, 0)
    check(cfg, "exploration.final_scale", float, 0, 1)
    check(cfg, "exploration.annealing_frames", int, 1)


def make_loss(cfg: DictConfig, spec: ModelSpec, actor, critic) -> tuple[TD3Loss, SoftUpdate]:
    """TD3 loss (twin critics, target policy smoothing, delayed targets) and its SoftUpdate.

    The smoothed target action is clamped to the tanh range [-k pi, k pi], not to [-pi, pi]: the
    critic reads (cos a, sin a), so a heading pushed past pi by the noise just goes round.
    """
    o = cfg.optim
    loss = TD3Loss(
        actor_network=actor,
        qvalue_network=critic,
        action_spec=tanh_spec(spec, next(actor.parameters()).device),
        num_qvalue_nets=2,
        policy_noise=o.policy_noise,
        noise_clip=o.noise_clip,
        loss_function=o.loss_function,
        delay_actor=True,
        delay_qvalue=True,
    )
    loss.make_value_estimator(gamma=o.gamma)
    return loss, SoftUpdate(loss, eps=o.target_update_polyak)


def make_exploration(cfg: DictConfig, spec: ModelSpec, actor) -> TensorDictSequential:
    """The actor followed by Gaussian heading noise, annealed to ``final_scale`` of ``std``.

    The noise is clamped to the tanh range and then wrapped, so with ``heading_scale > 1`` a
    noisy heading near +-pi goes round instead of sticking to the bound.
    """
    e = cfg.exploration
    bounds = tanh_spec(spec, next(actor.parameters()).device)
    noise = AdditiveGaussianModule(
        spec=bounds,
        sigma_init=1.0,
        sigma_end=e.final_scale,
        annealing_num_steps=e.annealing_frames,
        mean=0.0,
        std=e.std,
        device=bounds.device,
    )
    parts = [actor, noise]
    if spec.heading_scale > 1:
        parts.append(TensorDictModule(WrapHeading(), in_keys=["action"], out_keys=["action"]))
    return TensorDictSequential(*parts)


def make_optimizers(cfg: DictConfig, loss: TD3Loss) -> dict[str, torch.optim.Optimizer]:
    """``{"actor": Adam, "critic": Adam}`` over the loss's actor and twin-critic parameters."""
    o = cfg.optim
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.qvalue_network_params.flatten_keys().values())
    return {
        "actor": torch.optim.Adam(actor_params, lr=o.lr_actor, weight_decay=o.weight_decay),
        "critic": torch.optim.Adam(critic_params, lr=o.lr_critic, weight_decay=o.weight_decay),
    }
