"""TD3's parts: the loss with its target updater, the exploration noise, the optimizers, the
update step (:class:`TD3Update`) and the config fields TD3 reads.

The recipe, ``recipes/td3_image.py``, runs the loop and calls :class:`TD3Update` once per
gradient step; ``TD3Loss`` stays the owner of every parameter (checkpoints store its
``state_dict``) and the reference the update is tested against.
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss

from activeloc.checkpoint import CheckpointError
from activeloc.models import (
    ModelSpec,
    VectorActorNet,
    VectorCriticNet,
    WrapHeading,
    _action_features,
    tanh_spec,
    wraps_heading,
)
from activeloc.sensors import wrap_angle
from activeloc.training.config import ConfigError, check, check_bool, validate_off_policy
from activeloc.training.distill import heading_loss
from activeloc.training.mlp_grad import mlp_backward, mlp_forward, mlp_layers

BACKWARDS = ("autograd", "analytic")  # optim.backward

__all__ = [
    "validate",
    "warm_start",
    "actor_frozen",
    "make_anchor",
    "ActorAverage",
    "make_actor_average",
    "make_loss",
    "make_exploration",
    "make_optimizers",
    "TD3Update",
    "torchrl_update",
]


def validate(cfg: DictConfig) -> None:
    """The off-policy fields plus TD3's delays, target smoothing and exploration noise."""
    validate_off_policy(cfg)
    check(cfg, "optim.policy_update_delay", int, 1)
    check(cfg, "optim.policy_noise", float, 0)
    check(cfg, "optim.noise_clip", float, 0)
    check(cfg, "exploration.std", float, 0)
    check(cfg, "exploration.final_scale", float, 0, 1)
    check(cfg, "exploration.annealing_frames", int, 1)
    for key in ("optim.compile", "optim.fused"):
        check_bool(cfg, key)
    backward = check(cfg, "optim.backward", choices=BACKWARDS, default="autograd")
    if backward == "analytic":
        if cfg.optim.compile:
            raise ConfigError(
                "optim.backward=analytic runs no autograd graph for torch.compile to capture: "
                "set optim.compile=false with it (or optim.backward=autograd to compile)"
            )
        vector = OmegaConf.select(cfg, "model.obs", default=None) != "image"
        mlp = OmegaConf.select(cfg, "model.actor_net", default="mlp") == "mlp"
        shared = OmegaConf.select(cfg, "model.shared_encoder", default=False)
        if not ((vector and mlp) or (not vector and shared)):
            raise ConfigError(
                "optim.backward=analytic covers the vector networks' MLPs (model.obs="
                "multimodal, model.actor_net=mlp) and the image networks' heads on one shared "
                "encoder (model.obs=image, model.shared_encoder=true); use "
                f"optim.backward=autograd for model.obs={OmegaConf.select(cfg, 'model.obs')}, "
                f"model.actor_net={OmegaConf.select(cfg, 'model.actor_net', default='mlp')}, "
                f"model.shared_encoder={shared}"
            )
    check(cfg, "optim.actor_frozen_frames", int, 0, default=0)
    check(cfg, "optim.actor_ema", float, 0, 1, high_open=True, default=0.0)  # 1: never moves
    check(cfg, "optim.bc_coef", float, 0, default=0.0)
    init_from = OmegaConf.select(cfg, "init_from", default=None)
    if OmegaConf.select(cfg, "optim.bc_coef", default=0.0) > 0 and init_from is None:
        raise ConfigError(
            "optim.bc_coef > 0 keeps the actor near the actor it started from, so it needs "
            "init_from=<checkpoint> (a run from scratch has no actor to stay near)"
        )
    if init_from is not None:
        if not isinstance(init_from, str) or not init_from:
            raise ConfigError(f"init_from must be null or a checkpoint path, got {init_from!r}")
        # A resumed run already holds its actor; only a fresh run reads the file.
        if not cfg.resume and not Path(init_from).is_file():
            raise ConfigError(
                f"init_from: checkpoint {init_from!r} does not exist (or is not a file)"
            )


def warm_start(cfg: DictConfig, spec: ModelSpec, actor) -> dict | None:
    """``init_from=<checkpoint>``: load that run's actor (e.g. a distilled one) into ``actor``.

    Call it on a fresh run before :func:`make_loss`, so the target actor starts as the loaded
    one too. Returns :func:`~activeloc.training.distill.init_actor_from`'s ``{"algorithm",
    "progress"}`` of the source, or None without ``init_from``; a checkpoint for other networks
    raises :class:`~activeloc.checkpoint.CheckpointError` naming the fields that differ.
    """
    path = OmegaConf.select(cfg, "init_from", default=None)
    if path is None:
        return None
    from activeloc.training.distill import init_actor_from

    return init_actor_from(actor, spec, path)


def actor_frozen(cfg: DictConfig, frames: int) -> bool:
    """Whether the actor still waits for the critic at ``frames`` collected frames.

    ``optim.actor_frozen_frames`` (default 0) warms the critic up on a warm-started actor: until
    then (frames collected so far < that number) the updates train the critics and move the
    targets, and the actor keeps its weights.
    """
    return frames < OmegaConf.select(cfg, "optim.actor_frozen_frames", default=0)


def make_anchor(cfg: DictConfig, actor, resumed: dict | None) -> dict | None:
    """The frozen copy of the starting actor that ``optim.bc_coef`` keeps the policy near.

    None while ``optim.bc_coef`` is 0. A fresh run copies ``actor``'s network (call it after
    :func:`warm_start`, so the copy is the ``init_from`` actor); a resumed run reads the copy
    its checkpoint saved (``state["anchor"]``), so resuming never changes the anchor.
    """
    if OmegaConf.select(cfg, "optim.bc_coef", default=0.0) == 0:
        return None
    if resumed is not None:
        if "anchor" not in resumed:
            raise CheckpointError(
                "optim.bc_coef > 0, but the checkpoint holds no anchor actor ('anchor') to resume"
            )
        device = next(actor.parameters()).device
        return {k: v.to(device) for k, v in resumed["anchor"].items()}
    net = actor[0].module
    named = [*net.named_parameters(), *net.named_buffers()]
    return {k: v.detach().clone() for k, v in named}


class ActorAverage:
    """An exponential moving average of the actor's weights: the actor that is deployed.

    ``module`` is a copy of the actor (same class, same spec) whose parameters are the average;
    :meth:`step` moves them toward the live actor's, ``avg <- decay avg + (1 - decay) actor``,
    after every actor step. The live actor keeps training (and exploring) as before; the
    evaluations, ``best.pt`` and the checkpoint's ``"actor"`` entry, which ``--policy
    checkpoint`` loads, are the average. Resuming restores the live actor from the loss state
    and the average from ``"actor"``. ``decay`` d averages over about ``1 / (1 - d)`` actor
    steps (0.999: ~1,000, i.e. ~4,000 frames at the default update ratio and delay).
    """

    def __init__(self, actor, decay: float):
        if not 0 < decay < 1:
            raise ValueError(f"ActorAverage: decay must be in (0, 1), got {decay!r}")
        self.module = copy.deepcopy(actor).requires_grad_(False)
        self.weight = 1.0 - float(decay)
        self._avg = [p.data for p in self.module.parameters()]
        self._live = [p.data for p in actor.parameters()]
        self._avg_buffers = [b.data for b in self.module.buffers()]
        self._live_buffers = [b.data for b in actor.buffers()]

    @torch.no_grad()
    def step(self) -> None:
        torch._foreach_lerp_(self._avg, self._live, self.weight)
        if self._avg_buffers:
            torch._foreach_copy_(self._avg_buffers, self._live_buffers)


def make_actor_average(cfg: DictConfig, actor, resumed: dict | None) -> ActorAverage | None:
    """``optim.actor_ema`` = d > 0: the :class:`ActorAverage` of ``actor``; None when 0.

    Call it after :func:`warm_start` (the average starts at the ``init_from`` actor). A resumed
    run loads the average it saved as its ``"actor"``.
    """
    decay = float(OmegaConf.select(cfg, "optim.actor_ema", default=0.0))
    if decay == 0:
        return None
    average = ActorAverage(actor, decay)
    if resumed is not None:
        average.module.load_state_dict(resumed["actor"])
    return average


def make_loss(cfg: DictConfig, spec: ModelSpec, actor, critic) -> tuple[TD3Loss, SoftUpdate]:
    """TD3 loss (twin critics, target policy smoothing, delayed targets) and its SoftUpdate.

    The smoothed target action is clamped to the tanh range [-k pi, k pi], not to [-pi, pi]: the
    critic reads (cos a, sin a), so a heading pushed past pi by the noise just goes round.

    With ``spec.shared_encoder`` (the critic built with ``make_critic(spec, actor=actor)``) the
    loss keeps one copy of the encoder: ``separate_losses=True`` makes the twin critics' encoder
    entries views of the actor's parameters (otherwise TD3Loss would re-draw a private copy per
    critic). :class:`TD3Update` then trains that encoder with the critic loss.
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
        separate_losses=spec.shared_encoder,
    )
    loss.make_value_estimator(gamma=o.gamma)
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


def make_optimizers(cfg: DictConfig, loss: TD3Loss) -> dict[str, torch.optim.Optimizer]:
    """``{"actor": Adam, "critic": Adam}`` over the loss's actor and twin-critic parameters.

    ``optim.fused`` (default false) uses Adam's fused kernel (one pass over all parameters)
    instead of torch's default multi-tensor loop; results agree to float rounding. With
    ``model.shared_encoder`` the encoder's parameters (the actor's) belong to the critic's Adam
    (to neither with ``model.frozen_encoder``), and the actor's Adam holds its head alone
    (:class:`TD3Update`).
    """
    o = cfg.optim
    fused = {"fused": True} if OmegaConf.select(cfg, "optim.fused", default=False) else {}
    actor_named = loss.actor_network_params.flatten_keys(".")
    critic_params = [
        p for p in loss.qvalue_network_params.flatten_keys().values() if p.requires_grad
    ]  # with a shared encoder its entries here are views of the actor's (no grad of their own)
    if OmegaConf.select(cfg, "model.shared_encoder", default=False):
        encoder = [v for k, v in actor_named.items() if k.startswith(_ENCODER)]
        actor_params = [v for k, v in actor_named.items() if not k.startswith(_ENCODER)]
        if not OmegaConf.select(cfg, "model.frozen_encoder", default=False):
            critic_params = encoder + critic_params  # a frozen encoder is in neither Adam
    else:
        actor_params = list(actor_named.values())
    return {
        "actor": torch.optim.Adam(
            actor_params, lr=o.lr_actor, weight_decay=o.weight_decay, **fused
        ),
        "critic": torch.optim.Adam(
            critic_params, lr=o.lr_critic, weight_decay=o.weight_decay, **fused
        ),
    }


class FusedAdamStep:
    """``opt.step()`` of a fused ``torch.optim.Adam`` with the gradients passed in, minus the
    ``Optimizer`` wrapper: the same ``torch._fused_adam_`` call on the same state tensors, so
    parameters, moments and step counts are those ``opt.step()`` gives, bit for bit.

    The wrapper's bookkeeping (hooks, grouping the tensors, profiler records, reading every
    ``p.grad``) costs 100-150 us a step on a CPU, as much as the kernel itself for the vector
    nets, which take 1.5 steps per update. Covers one param group of a fused, non-amsgrad,
    non-maximizing Adam; ``params`` are those of its parameters that get a gradient at every
    step (the others get none, so Adam leaves them alone, as ``opt.step()`` does). Anything
    else, the first step (torch creates the state) and the first step after a
    ``load_state_dict`` (a new state) go through ``opt.step()`` with ``p.grad`` set; once the
    state is read, ``p.grad`` is cleared again and stays None. The hyperparameters (``lr``,
    ``betas``, ``eps``, ``weight_decay``) are read from the group at every step, so a
    scheduler's changes apply.
    """

    def __init__(self, opt: torch.optim.Optimizer, params: list[torch.Tensor]):
        self.opt, self.params = opt, list(params)  # the parameters that get the gradients
        d = opt.defaults
        self.covered = (
            type(opt) is torch.optim.Adam
            and len(opt.param_groups) == 1
            and bool(d.get("fused"))
            and not any(d.get(k) for k in ("amsgrad", "maximize", "capturable", "differentiable"))
            and not d.get("decoupled_weight_decay", False)
            and len({(p.device, p.dtype) for p in self.params}) == 1
        )
        self._state = None  # the opt.state the cached lists below were read from

    def __call__(self, grads) -> None:
        opt = self.opt
        if not self.covered or opt.state is not self._state:
            for p, g in zip(self.params, grads, strict=True):
                p.grad = g
            opt.step()
            if self.covered and all(p in opt.state for p in self.params):
                states = [opt.state[p] for p in self.params]
                self._steps = [s["step"] for s in states]
                self._avg = [s["exp_avg"] for s in states]
                self._avg_sq = [s["exp_avg_sq"] for s in states]
                self._state = opt.state
                for p in self.params:
                    p.grad = None
            return
        group = opt.param_groups[0]
        beta1, beta2 = group["betas"]
        torch._foreach_add_(self._steps, 1)
        torch._fused_adam_(
            self.params,
            list(grads),
            self._avg,
            self._avg_sq,
            [],
            self._steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )


# The actor's encoder entries in the loss's actor_network_params (flattened with ".").
_ENCODER = "module.0.module.encoder."


def _sub(params: dict, prefix: str) -> dict[str, torch.Tensor]:
    """The entries of ``params`` under ``prefix``, by their names below it."""
    return {k[len(prefix) :]: v for k, v in params.items() if k.startswith(prefix)}


def _net_params(params, prefix: tuple) -> dict[str, torch.Tensor]:
    """The nn.Module parameters under ``prefix`` of a TD3Loss parameter tensordict, by the
    inner network's own names (the same tensor objects the optimizers and checkpoints hold)."""
    return dict(params.get(prefix).flatten_keys(".").items())


class TD3Update:
    """One TD3 update on :class:`~torchrl.objectives.TD3Loss`'s own parameters, in plain torch.

    ``update(sample, update_actor, train_actor=True)`` does a twin-critic step and, when
    ``update_actor``, an actor step (skipped when not ``train_actor``) and a soft target update:
    the same losses as ``TD3Loss.value_loss`` / ``actor_loss`` and ``SoftUpdate.step`` (same
    noise draw, same reductions), but the networks
    are called on tensors with ``torch.func.functional_call`` instead of through tensordict
    modules, each critic on its slice of the stacked twin parameters. The
    TorchRL path spends most of its time moving tensordicts around (profiled in
    ``benchmarks/update_speed.py``); this one reads the sample's tensors once.

    The loss object still owns every parameter, so checkpoints (``loss.state_dict()``), the
    optimizers and the exploration actor see the same tensors. ``compile=True`` wraps the critic
    and actor steps in ``torch.compile`` (forward, backward, optimizer step and target update).
    Returns detached losses and ``td_error`` (per sample ``|Q - target|``, for
    :func:`~activeloc.training.update_priorities`; a sample with ``priority_weight`` weights
    the critic loss by it); nothing here synchronizes with the device.

    ``optim.backward=analytic`` (the vector networks, or the image networks' heads on one
    shared encoder) runs :meth:`analytic_critic_step` and :meth:`analytic_actor_step` instead:
    the same steps with no autograd graph for the MLPs, their passes written out in
    :mod:`activeloc.training.mlp_grad` (both critics in one batched matmul per layer; a shared
    encoder keeps autograd, run backward from the critic heads' gradient at its output) and
    the gradients handed to the same optimizers (:class:`FusedAdamStep`: Adam's fused kernel
    called directly with ``optim.fused``, else ``opt.step()``).

    ``anchor`` (:func:`make_anchor`, with ``optim.bc_coef`` = c > 0) adds a TD3+BC-style term
    to the actor loss, ``-mean Q + c mean|Q| mean(1 - cos(heading - anchor heading))``: the
    anchor actor's headings play the dataset actions of TD3+BC, with the periodic heading loss
    of distillation, and the ``mean|Q|`` factor (not back-propagated) makes c independent of
    the reward's scale; TD3+BC's alpha corresponds to c = 2 / alpha (c = 0.8 for its 2.5).

    ``model.shared_encoder`` (image): the actor and both critics read one encoder, as in DrQ-v2.
    Each update encodes the sample's observations once with the online encoder (its gradient
    comes from the twin-critic loss alone) and the next observations once with the target
    encoder (the target actor's, which the target critics' copies equal); the actor step reuses
    the observations' features, detached, so the actor loss trains the actor's head only. That
    is 2 encoder passes forward and 1 backward per update instead of 6.5 and 2.5 (the image
    update's cost). TorchRL's ``TD3Loss`` has no such update (its critic loss leaves shared
    parameters alone), so this mode has no TorchRL reference path. With
    ``model.frozen_encoder`` the encoder keeps its initial weights: it runs without gradient,
    and no loss trains it.
    """

    def __init__(
        self,
        cfg: DictConfig,
        spec: ModelSpec,
        loss: TD3Loss,
        optimizers: dict,
        anchor: dict | None = None,
    ):
        o = cfg.optim
        self.bc_coef = float(OmegaConf.select(cfg, "optim.bc_coef", default=0.0))
        if (self.bc_coef > 0) != (anchor is not None):
            raise ValueError(
                "TD3Update: pass an anchor (make_anchor) exactly when optim.bc_coef > 0"
            )
        self.anchor_params = anchor
        self.obs_keys = list(spec.obs_keys)
        self.actor_net = loss.actor_network[0].module
        self.critic_net = loss.qvalue_network.module
        self.actor_params = _net_params(loss.actor_network_params, ("module", "0", "module"))
        self.target_actor_params = _net_params(
            loss.target_actor_network_params, ("module", "0", "module")
        )
        self.critic_params = _net_params(loss.qvalue_network_params, ("module",))
        self.target_critic_params = _net_params(loss.target_qvalue_network_params, ("module",))
        # SoftUpdate lerps every tensor of the loss's parameter tensordicts (buffers included).
        self._sources, self._targets = [], []
        for src, dst in (
            (loss.actor_network_params, loss.target_actor_network_params),
            (loss.qvalue_network_params, loss.target_qvalue_network_params),
        ):
            s, d = src.flatten_keys(), dst.flatten_keys()
            for key in s.keys():
                self._sources.append(s[key].data)
                self._targets.append(d[key].data)
        self.optim = optimizers
        self.atan2 = spec.heading == "atan2"
        self.wrap = wraps_heading(spec)
        self.max_action = float(tanh_spec(spec).space.high)
        self.policy_noise, self.noise_clip = float(o.policy_noise), float(o.noise_clip)
        self.gamma = float(o.gamma)
        self.loss_function = o.loss_function
        self.tau = 1.0 - float(o.target_update_polyak)
        self.shared, self.frozen = spec.shared_encoder, spec.frozen_encoder
        if self.shared:
            self.encoder_net = self.actor_net.encoder
            self.actor_head, self.critic_head = self.actor_net.head, self.critic_net.head
            self.encoder_params = _sub(self.actor_params, "encoder.")
            self.target_encoder_params = _sub(self.target_actor_params, "encoder.")
            self.actor_head_params = _sub(self.actor_params, "head.")
            self.target_actor_head_params = _sub(self.target_actor_params, "head.")
            self.critic_head_params = _sub(self.critic_params, "head.")
            self.target_critic_head_params = _sub(self.target_critic_params, "head.")
        self._critic_step, self._actor_step = self.critic_step, self.actor_step
        self.analytic = OmegaConf.select(cfg, "optim.backward", default="autograd") == "analytic"
        if self.analytic:
            self._setup_analytic()
            self._critic_step, self._actor_step = (
                self.analytic_critic_step,
                self.analytic_actor_step,
            )
        elif OmegaConf.select(cfg, "optim.compile", default=False):
            self._critic_step = torch.compile(self.critic_step, dynamic=False)
            self._actor_step = torch.compile(self.actor_step, dynamic=False)

    def _setup_analytic(self) -> None:
        """``optim.backward=analytic``: the layers' parameter tensors, by layer, for the written-out
        passes of :mod:`activeloc.training.mlp_grad` (the same tensors the loss owns): the whole
        vector nets, or the image nets' heads on their shared encoder."""
        vector = isinstance(self.actor_net, VectorActorNet) and isinstance(
            self.critic_net, VectorCriticNet
        )
        if not (self.shared or (vector and len(self.obs_keys) == 1)):
            raise ValueError(
                "optim.backward=analytic needs the vector actor and critic (model.obs=multimodal, "
                "model.actor_net=mlp) or the image nets on one encoder (model.shared_encoder); "
                f"got {type(self.actor_net).__name__} and {type(self.critic_net).__name__}: use "
                "optim.backward=autograd"
            )
        actor_layers, self.act = mlp_layers(self.actor_net.head)
        critic_layers, critic_act = mlp_layers(self.critic_net.head)
        if critic_act != self.act:
            raise ValueError("optim.backward=analytic: the actor and critic activations differ")
        prefix = "" if self.shared else "head."  # the shared mode's dicts hold the heads alone

        def layers(params, names):
            return (
                [params[f"{prefix}{n}.weight"] for n in names],
                [params[f"{prefix}{n}.bias"] for n in names],
            )

        if self.shared:
            actor = (self.actor_head_params, self.target_actor_head_params)
            critic = (self.critic_head_params, self.target_critic_head_params)
        else:
            actor = (self.actor_params, self.target_actor_params)
            critic = (self.critic_params, self.target_critic_params)
        self._a, self._ta = (layers(p, actor_layers) for p in actor)
        self._c, self._tc = (layers(p, critic_layers) for p in critic)
        # The shared encoder keeps autograd: the critic heads' gradient at its output goes
        # back through it, and the critic's Adam steps it with the heads (none if frozen).
        self._enc = [] if self.frozen or not self.shared else list(self.encoder_params.values())
        # Adam steps these tensors with their gradients in this order; the optimizer's other
        # entries (the tanh heading's action bounds) get no gradient, as with autograd.
        self._adam = {}
        for name, tensors in (
            ("actor", [*self._a[0], *self._a[1]]),
            ("critic", [*self._enc, *self._c[0], *self._c[1]]),
        ):
            held = {id(p) for g in self.optim[name].param_groups for p in g["params"]}
            if not all(id(t) in held for t in tensors):
                raise ValueError(
                    f"optim.backward=analytic: the {name} optimizer does not hold every layer "
                    f"of the {name} net"
                )
            self._adam[name] = FusedAdamStep(self.optim[name], tensors)

    # -- networks on tensors
    def _action(self, params, obs) -> torch.Tensor:
        return self._heading(torch.func.functional_call(self.actor_net, params, obs))

    def _heading(self, out: torch.Tensor) -> torch.Tensor:
        """The actor network's output -> the heading (as the actor's heading module does)."""
        if self.atan2:
            return torch.atan2(out[..., 1:], out[..., :1])
        action = self.max_action * torch.tanh(out)
        return wrap_angle(action) if self.wrap else action

    @staticmethod
    def _per_critic(params: dict) -> list[dict]:
        """The stacked twin parameters as one dict of views per critic. ``unbind`` and not
        ``v[i]``: its backward stacks the critics' gradients in one op, where each ``select``
        backward fills a zero tensor of the whole stack (12% of a multimodal update)."""
        names, stacks = list(params), [v.unbind(0) for v in params.values()]
        return [dict(zip(names, views, strict=True)) for views in zip(*stacks, strict=True)]

    def _twin_q(self, params, obs, action) -> torch.Tensor:
        """(2, *B) values of both critics, each called on its slice of the stacked parameters.

        A loop, not TD3Loss's vmap: vmap of the image critic's convolutions measured ~25%
        slower on the CPU, and for the MLP the two are even.
        """
        call = torch.func.functional_call
        return torch.stack(
            [call(self.critic_net, p, (*obs, action)) for p in self._per_critic(params)]
        ).squeeze(-1)

    def _twin_q_heads(self, params, state, action) -> torch.Tensor:
        """(2, *B) values of both critic heads on encoder features (shared encoder)."""
        x = torch.cat((state, _action_features(action)), -1)
        call = torch.func.functional_call
        return torch.stack(
            [call(self.critic_head, p, (x,)) for p in self._per_critic(params)]
        ).squeeze(-1)

    def _distance(self, pred, target) -> torch.Tensor:
        fn = {"l2": F.mse_loss, "l1": F.l1_loss, "smooth_l1": F.smooth_l1_loss}[self.loss_function]
        return fn(pred, target, reduction="none")

    def _next_q(self, next_obs, noise) -> torch.Tensor:
        """min over the twin target critics at the target actor's smoothed action (no grad);
        with a shared encoder the next observations are encoded once, by the target encoder."""
        if self.shared:
            call = torch.func.functional_call
            state = call(self.encoder_net, self.target_encoder_params, next_obs)
            out = call(self.actor_head, self.target_actor_head_params, (state,))
            action = (self._heading(out) + noise).clamp(-self.max_action, self.max_action)
            return self._twin_q_heads(self.target_critic_head_params, state, action).min(0)[0]
        action = (self._action(self.target_actor_params, next_obs) + noise).clamp(
            -self.max_action, self.max_action
        )
        return self._twin_q(self.target_critic_params, next_obs, action).min(0)[0]

    def _q(self, obs, action) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(2, *B) values of the online critics and, with a shared encoder, the observations'
        features (encoded once, with the gradient the critic loss gives the encoder unless it is
        frozen), which the actor step then reads detached; None otherwise."""
        if not self.shared:
            return self._twin_q(self.critic_params, obs, action), None
        with torch.set_grad_enabled(not self.frozen):
            state = torch.func.functional_call(self.encoder_net, self.encoder_params, obs)
        return self._twin_q_heads(self.critic_head_params, state, action), state.detach()

    # -- the two steps (compiled as a whole when optim.compile is set)
    def critic_step(self, obs, action, reward, terminated, next_obs, weight=None):
        """The twin-critic step; returns the loss, each sample's ``|Q - target|`` (the larger
        critic's), the priorities of prioritized replay, and the observations' features with a
        shared encoder (else None). ``weight`` (the sample's ``priority_weight``) makes the loss
        TorchRL's weighted mean ``sum(w l) / sum(w)``."""
        noise = (torch.randn_like(action) * self.policy_noise).clamp(
            -self.noise_clip, self.noise_clip
        )
        with torch.no_grad():
            next_q = self._next_q(next_obs, noise)
            target = reward.squeeze(-1) + self.gamma * (~terminated.squeeze(-1)) * next_q
        q, state = self._q(obs, action)
        per_sample = self._distance(q, target.expand_as(q)).sum(0)
        if weight is None:
            q_loss = per_sample.mean()
        else:
            weight = weight.reshape(per_sample.shape)
            q_loss = (per_sample * weight).sum() / weight.sum()
        opt = self.optim["critic"]
        opt.zero_grad(set_to_none=True)
        q_loss.backward()
        opt.step()
        return q_loss.detach(), (q.detach() - target).abs().amax(0), state

    def actor_step(self, obs, state=None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The actor step and the soft target update; returns the actor loss and, with an
        anchor, the mean ``1 - cos`` between the actor's and the anchor's headings. With a
        shared encoder the actor's head reads ``state``, the features of :meth:`critic_step`
        (the encoder before that step's update, as DrQ-v2 encodes once per update)."""
        # The first critic alone scores the actor (TD3), so only it runs here: calling both and
        # keeping [0] would also run the second critic backward, on zero gradients. Its
        # parameters are detached, so no gradient goes back through the slice.
        call = torch.func.functional_call
        if self.shared:
            first = {k: v[0].detach() for k, v in self.critic_head_params.items()}
            out = call(self.actor_head, self.actor_head_params, (state,))
            action = self._heading(out)
            x = torch.cat((state, _action_features(action)), -1)
            q = call(self.critic_head, first, (x,)).squeeze(-1)
        else:
            first = {k: v[0].detach() for k, v in self.critic_params.items()}
            action = self._action(self.actor_params, obs)
            q = call(self.critic_net, first, (*obs, action)).squeeze(-1)
        a_loss = -q.mean()
        away = None
        if self.anchor_params is not None:
            with torch.no_grad():
                anchor_action = self._action(self.anchor_params, obs)
            away = heading_loss(action, anchor_action).mean()
            a_loss = a_loss + self.bc_coef * q.detach().abs().mean() * away
        opt = self.optim["actor"]
        opt.zero_grad(set_to_none=True)
        a_loss.backward()
        opt.step()
        self.target_step()
        return a_loss.detach(), None if away is None else away.detach()

    # -- the same two steps with the gradients written out (optim.backward=analytic)
    def _heading_backward(self, out, grad) -> torch.Tensor:
        """The gradient at the actor net's output ``out`` given the one at its ``action``."""
        if self.atan2:  # d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)
            x, y = out[..., :1], out[..., 1:]
            g = grad / (x.square() + y.square())
            return torch.cat((-y * g, x * g), -1)
        # wrap(k tanh u): the wrap is a shift by 2 pi n, its gradient 1
        return grad * self.max_action * (1.0 - torch.tanh(out).square())

    @torch.no_grad()
    def analytic_critic_step(self, obs, action, reward, terminated, next_obs, weight=None):
        """:meth:`critic_step` without autograd: both critics in one batched matmul per layer,
        the loss's gradient back-propagated by hand (:func:`~activeloc.training.mlp_grad.
        mlp_backward`). Same noise draw, same loss, same gradients to float rounding."""
        noise = (torch.randn_like(action) * self.policy_noise).clamp(
            -self.noise_clip, self.noise_clip
        )
        state = None  # the shared encoder's output, with its autograd graph
        if self.shared:  # the heads read encoder features: the target's, then the online one's
            call = torch.func.functional_call
            nx = call(self.encoder_net, self.target_encoder_params, next_obs)
            with torch.set_grad_enabled(not self.frozen):  # as in _q: a frozen encoder, no graph
                online = call(self.encoder_net, self.encoder_params, obs)
            state, x = (None if self.frozen else online), online.detach()
        else:
            (x,), (nx,) = obs, next_obs
        out, _ = mlp_forward(nx, *self._ta, self.act)
        next_action = (self._heading(out) + noise).clamp(-self.max_action, self.max_action)
        nz = torch.cat((nx, _action_features(next_action)), -1)
        next_q = mlp_forward(nz.expand(2, *nz.shape), *self._tc, self.act)[0].squeeze(-1)
        target = reward.squeeze(-1) + self.gamma * (~terminated.squeeze(-1)) * next_q.amin(0)
        z = torch.cat((x, _action_features(action)), -1)
        z = z.expand(2, *z.shape)  # both critics read the same inputs
        q, hidden = mlp_forward(z, *self._c, self.act)
        q = q.squeeze(-1)  # (2, B)
        diff = q - target
        per_sample = self._distance(q, target.expand_as(q)).sum(0)
        grad = {"l2": 2.0 * diff, "l1": diff.sign(), "smooth_l1": diff.clamp(-1.0, 1.0)}[
            self.loss_function
        ]  # d distance / d q
        if weight is None:
            q_loss = per_sample.mean()
            grad = grad / per_sample.numel()
        else:
            weight = weight.reshape(per_sample.shape)
            q_loss = (per_sample * weight).sum() / weight.sum()
            grad = grad * (weight / weight.sum())
        gw, gb, g_x = mlp_backward(
            grad.unsqueeze(-1),
            z,
            hidden,
            self._c[0],
            self.act,
            input_grad=state is not None,
            first_columns=slice(0, -2),  # the state's columns (the action features are last)
        )
        encoder_grads = []
        if state is not None:  # both critics' gradients at the shared state, through autograd
            for p in self._enc:
                p.grad = None
            with torch.enable_grad():
                state.backward(g_x.sum(0))
            encoder_grads = [p.grad for p in self._enc]
            if any(g is None for g in encoder_grads):
                raise RuntimeError("optim.backward=analytic: an encoder parameter got no gradient")
            for p in self._enc:
                p.grad = None
        self._adam["critic"]((*encoder_grads, *gw, *gb))
        return q_loss, diff.abs().amax(0), x if self.shared else None

    @torch.no_grad()
    def analytic_actor_step(self, obs, state=None):
        """:meth:`actor_step` without autograd: the first critic's gradient at the action
        features, through (cos a, sin a) and the heading, into the actor's layers (with a
        shared encoder, the heads on ``state``, the critic step's features)."""
        x = state if self.shared else obs[0]
        out, hidden = mlp_forward(x, *self._a, self.act)
        action = self._heading(out)
        first = ([w[0] for w in self._c[0]], [b[0] for b in self._c[1]])
        z = torch.cat((x, _action_features(action)), -1)
        q, critic_hidden = mlp_forward(z, *first, self.act)
        a_loss = -q.mean()
        _, _, g_cs = mlp_backward(
            torch.full_like(q, -1.0 / q.numel()),
            z,
            critic_hidden,
            first[0],
            self.act,
            params=False,
            input_grad=True,
            first_columns=slice(-2, None),  # the action features' columns
        )
        cos, sin = torch.cos(action), torch.sin(action)
        grad = g_cs[..., 1:] * cos - g_cs[..., :1] * sin  # d/da of (cos a, sin a)
        away = None
        if self.anchor_params is not None:
            anchor_action = self._action(self.anchor_params, obs)
            away = heading_loss(action, anchor_action).mean()
            k = self.bc_coef * q.abs().mean()
            a_loss = a_loss + k * away
            grad = grad + (k / action.numel()) * torch.sin(action - anchor_action)
        gw, gb, _ = mlp_backward(self._heading_backward(out, grad), x, hidden, self._a[0], self.act)
        self._adam["actor"]((*gw, *gb))
        self.target_step()
        return a_loss, away

    def target_step(self) -> None:
        """The soft target update alone (an actor step's end, while the actor is frozen)."""
        with torch.no_grad():
            torch._foreach_lerp_(self._targets, self._sources, self.tau)

    def __call__(self, sample, update_actor: bool, train_actor: bool = True) -> dict:
        obs = tuple(sample[k] for k in self.obs_keys)
        next_obs = tuple(sample["next", k] for k in self.obs_keys)
        q_loss, td_error, state = self._critic_step(
            obs,
            sample["action"],
            sample["next", "reward"],
            sample["next", "terminated"],
            next_obs,
            sample.get("priority_weight", None),  # prioritized replay's importance weights
        )
        out = {"train/q_loss": q_loss, "td_error": td_error}
        if update_actor and train_actor:
            out["train/actor_loss"], away = self._actor_step(obs, state)
            if away is not None:
                out["train/anchor_heading_loss"] = away
        elif update_actor:  # critic warm-up (optim.actor_frozen_frames): targets move, actor not
            self.target_step()
        return out


def torchrl_update(loss: TD3Loss, target_updater: SoftUpdate, optimizers: dict):
    """The same update through TorchRL's own path, the reference :class:`TD3Update` is tested
    and timed against: ``TD3Loss.value_loss`` / ``actor_loss`` on the sample's tensordict and
    ``SoftUpdate.step``. Returns ``update(sample, update_actor) -> {"train/q_loss", ...}``."""

    def update(sample, update_actor: bool) -> dict:
        q_loss, _ = loss.value_loss(sample)
        optimizers["critic"].zero_grad(set_to_none=True)
        q_loss.backward()
        optimizers["critic"].step()
        out = {"train/q_loss": q_loss.detach()}
        if update_actor:
            a_loss, _ = loss.actor_loss(sample)
            optimizers["actor"].zero_grad(set_to_none=True)
            a_loss.backward()
            optimizers["actor"].step()
            target_updater.step()
            out["train/actor_loss"] = a_loss.detach()
        return out

    return update
