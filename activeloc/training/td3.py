"""TD3's parts: the networks as TorchRL's ``TD3Loss`` reads them, the loss with its target
updater, the exploration noise, the optimizers, TD3+BC's anchor term and the config fields TD3
reads.

The update itself (critic loss, backward, step; every ``policy_update_delay`` the actor loss,
backward, step and the ``SoftUpdate`` target step) is written in the recipe,
``recipes/td3_image.py``, as TorchRL's own ``sota-implementations/td3`` writes it.
"""

from __future__ import annotations

import copy

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators

from activeloc.checkpoint import CheckpointError
from activeloc.models import (
    ModelSpec,
    StateEncoder,
    WrapHeading,
    make_actor,
    make_actor_head,
    make_critic,
    tanh_spec,
    wraps_heading,
)
from activeloc.pretrained import resolve as resolve_pretrained
from activeloc.training.config import ConfigError, check, validate_off_policy
from activeloc.training.distill import heading_loss

__all__ = [
    "validate",
    "make_networks",
    "warm_start",
    "actor_frozen",
    "make_anchor",
    "anchor_loss",
    "make_loss",
    "make_exploration",
    "make_optimizers",
]


def validate(cfg: DictConfig) -> None:
    """The off-policy fields plus TD3's delays, target smoothing, exploration noise and the
    fine-tuning fields (``init_from``, ``optim.bc_coef``)."""
    validate_off_policy(cfg)
    check(cfg, "optim.policy_update_delay", int, 1)
    check(cfg, "optim.policy_noise", float, 0)
    check(cfg, "optim.noise_clip", float, 0)
    check(cfg, "exploration.std", float, 0)
    check(cfg, "exploration.final_scale", float, 0, 1)
    check(cfg, "exploration.annealing_frames", int, 1)
    check(cfg, "optim.actor_frozen_frames", int, 0)
    check(cfg, "optim.bc_coef", float, 0)
    init_from = cfg.init_from
    if cfg.optim.bc_coef > 0 and init_from is None:
        raise ConfigError(
            "optim.bc_coef > 0 keeps the actor near the actor it started from, so it needs "
            "init_from=<checkpoint> (a run from scratch has no actor to stay near)"
        )
    if init_from is not None:
        if not isinstance(init_from, str) or not init_from:
            raise ConfigError(f"init_from must be null or a checkpoint path, got {init_from!r}")
        # A resumed run already holds its actor; only a fresh run reads the file.
        try:
            source = resolve_pretrained(init_from)  # pretrained:<name>: a shipped actor
        except ValueError as err:
            raise ConfigError(f"init_from: {err}") from err
        if not cfg.resume and not source.is_file():
            raise ConfigError(
                f"init_from: checkpoint {init_from!r} does not exist (or is not a file)"
            )


def make_networks(spec: ModelSpec, device=None):
    """``(actor, encoder, policy, critic)``: the deployed actor and what ``TD3Loss`` trains.

    ``actor`` (:func:`~activeloc.models.make_actor`) reads the observation and is what
    explores, is evaluated and is saved. On the multimodal vector ``policy`` is that actor,
    ``encoder`` is None and the critic reads the vector. On the belief image one encoder serves
    the actor and both critics (DrQ-v2's scheme): ``encoder``
    (:class:`~activeloc.models.StateEncoder`) writes its features ``state`` into each sample,
    ``policy`` is the actor's head on them and the critic reads them too. The loss's actor is
    then the head alone (the actor loss never reaches the encoder) while the critic loss's
    gradient reaches the encoder through ``state``; head and encoder are the deployed actor's
    own modules.
    """
    actor = make_actor(spec, device)
    if spec.obs != "image":
        return actor, None, actor, make_critic(spec, device)
    return actor, StateEncoder(actor, spec), make_actor_head(spec, actor), make_critic(spec, device)


def warm_start(cfg: DictConfig, spec: ModelSpec, actor) -> dict | None:
    """``init_from=<checkpoint>``: load that run's actor (e.g. a distilled one, or a shipped
    ``pretrained:<name>``) into ``actor``.

    Call it on a fresh run before :func:`make_loss`, so the target actor starts as the loaded
    one too. Returns :func:`~activeloc.training.distill.init_actor_from`'s ``{"algorithm",
    "progress"}`` of the source, or None without ``init_from``; a checkpoint for other networks
    raises :class:`~activeloc.checkpoint.CheckpointError` naming the fields that differ.
    """
    if cfg.init_from is None:
        return None
    from activeloc.training.distill import init_actor_from

    return init_actor_from(actor, spec, cfg.init_from)


def actor_frozen(cfg: DictConfig, frames: int) -> bool:
    """Whether the actor still waits for the critic at ``frames`` collected frames.

    ``optim.actor_frozen_frames`` warms the critic up on a warm-started actor: until then the
    updates train the critics and move the targets, and the actor keeps its weights.
    """
    return frames < cfg.optim.actor_frozen_frames


def make_anchor(cfg: DictConfig, actor, resumed: dict | None):
    """The frozen copy of the starting actor that ``optim.bc_coef`` keeps the policy near.

    None while ``optim.bc_coef`` is 0. A fresh run copies ``actor`` (call it after
    :func:`warm_start`, so the copy is the ``init_from`` actor); a resumed run loads the weights
    its checkpoint saved (``state["anchor"]``), so resuming never changes the anchor.
    """
    if cfg.optim.bc_coef == 0:
        return None
    anchor = copy.deepcopy(actor).requires_grad_(False)
    if resumed is not None:
        if "anchor" not in resumed:
            raise CheckpointError(
                "optim.bc_coef > 0, but the checkpoint holds no anchor actor ('anchor') to resume"
            )
        anchor[0].module.load_state_dict(resumed["anchor"])
    return anchor


def anchor_loss(policy, anchor, sample, q: torch.Tensor) -> torch.Tensor:
    """TD3+BC's behaviour term with the anchor actor's headings as the data's actions.

    ``mean|Q| * mean(1 - cos(heading - anchor heading))``, with ``q`` the actor loss's values
    (TD3Loss's ``state_action_value_actor``, detached): the ``mean|Q|`` factor makes
    ``optim.bc_coef`` independent of the reward's scale, so c = 2 / alpha of TD3+BC (0.8 for its
    2.5). ``policy`` is the loss's actor (the head on ``state`` for the image), ``anchor`` the
    frozen full actor on the observations.
    """
    heading = policy(sample.select(*policy.in_keys).detach())["action"]
    with torch.no_grad():
        target = anchor(sample.select(*anchor.in_keys))["action"]
    return q.abs().mean() * heading_loss(heading, target).mean()


def make_loss(
    cfg: DictConfig, spec: ModelSpec, policy, critic, **loss_kwargs
) -> tuple[TD3Loss, SoftUpdate]:
    """TorchRL's TD3 loss (twin critics, target policy smoothing, delayed targets) and its
    SoftUpdate, with the TD(0) value estimator (``gamma ** steps_to_next_obs`` on n-step
    transitions). ``loss_kwargs`` go to ``TD3Loss`` (``benchmarks/train_throughput.py`` times
    ``deactivate_vmap=True`` with them).

    The smoothed target action is clamped to the tanh range [-k pi, k pi], not to [-pi, pi]: the
    critic reads (cos a, sin a), so a heading pushed past pi by the noise just goes round.
    """
    o = cfg.optim
    loss = TD3Loss(
        actor_network=policy,
        qvalue_network=critic,
        action_spec=tanh_spec(spec, next(policy.parameters()).device),
        num_qvalue_nets=2,
        policy_noise=o.policy_noise,
        noise_clip=o.noise_clip,
        loss_function=o.loss_function,
        delay_actor=True,
        delay_qvalue=True,
        **loss_kwargs,
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=o.gamma)
    return loss, SoftUpdate(loss, eps=o.target_update_polyak)


def make_exploration(cfg: DictConfig, spec: ModelSpec, actor) -> TensorDictSequential:
    """The actor followed by Gaussian heading noise, annealed to ``final_scale`` of ``std``.

    The noise is clamped to the tanh range and then wrapped, so with ``heading_scale > 1`` (or
    the atan2 heading) a noisy heading near +-pi goes round instead of sticking to the bound.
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
    if wraps_heading(spec):
        parts.append(TensorDictModule(WrapHeading(), in_keys=["action"], out_keys=["action"]))
    return TensorDictSequential(*parts)


def make_optimizers(cfg: DictConfig, loss, encoder=None) -> dict[str, torch.optim.Optimizer]:
    """``{"actor": Adam, "critic": Adam}`` over the loss's actor and twin-critic parameters;
    the shared image ``encoder`` (:func:`make_networks`) is trained by the critic's.

    Adam's fused kernel (one pass over all parameters) where the device has it: the same
    update to float rounding, fewer kernel launches.
    """
    o = cfg.optim

    def trainable(params):
        return [p for p in params.flatten_keys().values() if p.requires_grad]

    critic = trainable(loss.qvalue_network_params)
    if encoder is not None:
        critic = [*encoder.parameters(), *critic]
    device = critic[0].device
    fused = {"fused": True} if device.type in ("cpu", "cuda") else {}
    kw = dict(weight_decay=o.weight_decay, **fused)
    return {
        "actor": torch.optim.Adam(trainable(loss.actor_network_params), lr=o.lr_actor, **kw),
        "critic": torch.optim.Adam(critic, lr=o.lr_critic, **kw),
    }
