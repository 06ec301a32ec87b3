"""SAC's parts: the loss (twin critics, learned temperature) with its target updater, the
optimizers (actor, critics, temperature), and the config fields SAC reads.

The update (one joint step of the three losses, then the target critics) is written in the
recipe, ``recipes/sac_multimodal.py``.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.objectives import SACLoss, SoftUpdate

from activeloc.models import ModelSpec, tanh_spec
from activeloc.training import td3
from activeloc.training.config import check, validate_off_policy

__all__ = ["validate", "make_loss", "make_optimizers"]


def validate(cfg: DictConfig) -> None:
    """The off-policy fields plus the temperature's learning rate, start and target entropy."""
    validate_off_policy(cfg)
    check(cfg, "optim.lr_alpha", float, 0, low_open=True)
    check(cfg, "optim.alpha_init", float, 0, low_open=True)
    if cfg.optim.target_entropy != "auto":
        check(cfg, "optim.target_entropy", float)


def make_loss(cfg: DictConfig, spec: ModelSpec, actor, critic) -> tuple[SACLoss, SoftUpdate]:
    """SAC (v2: no state-value net) with twin critics, learned temperature, and its SoftUpdate.

    ``target_entropy: auto`` is TorchRL's -dim(action) = -1 nat for the one heading.
    """
    o = cfg.optim
    target = o.target_entropy if o.target_entropy == "auto" else float(o.target_entropy)
    loss = SACLoss(
        actor_network=actor,
        qvalue_network=critic,
        num_qvalue_nets=2,
        loss_function=o.loss_function,
        alpha_init=o.alpha_init,
        action_spec=tanh_spec(spec, next(actor.parameters()).device),
        target_entropy=target,
        delay_qvalue=True,
    )
    loss.make_value_estimator(gamma=o.gamma)
    return loss, SoftUpdate(loss, eps=o.target_update_polyak)


def make_optimizers(cfg: DictConfig, loss: SACLoss) -> dict[str, torch.optim.Optimizer]:
    """``{"actor", "critic", "alpha"}``: TD3's two Adams (the loss has the same actor and
    twin-critic parameter groups) plus one over ``log_alpha``."""
    optimizers = td3.make_optimizers(cfg, loss)
    optimizers["alpha"] = torch.optim.Adam([loss.log_alpha], lr=cfg.optim.lr_alpha)
    return optimizers
