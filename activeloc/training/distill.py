"""Planner-guided learning (DAgger): a planner labels the states the actor visits, and the actor
learns the planner's headings on everything labelled so far.

Iteration ``i`` collects one batch with the mixture policy of Ross et al. (2011): at every env
step the expert's heading is executed with probability ``beta_i = dagger.beta_decay ** i``, the
actor's otherwise, so the first batch (``beta_0 = 1``) is the expert's own rollout and later ones
drift to the actor's own state distribution. Every visited state is labelled with the expert's
heading (the planner runs on the same tensordict, whichever policy acted), the (observation,
expert heading) pairs join an aggregated dataset that keeps every iteration's data, and the
deterministic actor (:func:`~activeloc.models.make_actor`, the network TD3 trains) is fitted to
it with the periodic :func:`heading_loss`.

The update is written in ``recipes/distill.py``; this module holds its parts: the loss, the
optimizer, the collection policy, the dataset (observations and labels only, never the
``m x G x G`` beliefs), the dataset's checkpoint entry, the config fields, and
:func:`init_actor_from`, which loads a distilled actor into another recipe's fresh actor.
"""

from __future__ import annotations

import time

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from activeloc.env import EnvParams
from activeloc.models import OBS_KINDS, ModelSpec
from activeloc.training.config import ConfigError, check, problem_kwargs

__all__ = [
    "EXPERT_KEY",
    "LEARNER_KEY",
    "validate",
    "recipe_obs",
    "heading_loss",
    "heading_error",
    "HeadingLoss",
    "make_optimizers",
    "make_expert",
    "DAggerPolicy",
    "beta_at",
    "make_dataset",
    "to_labels",
    "dataset_state",
    "restore_dataset",
    "init_actor_from",
]

EXPERT_KEY = "expert_action"  # the expert's heading at a visited state: the label
LEARNER_KEY = "learner_action"  # the actor's heading at the same state (logged, not stored)


def validate(cfg: DictConfig) -> None:
    """The expert, the mixture schedule, the aggregated dataset and the supervised updates."""
    from activeloc.planners import PLANNERS

    expert = OmegaConf.select(cfg, "dagger.expert")
    if expert not in PLANNERS:
        raise ConfigError(f"dagger.expert must be one of {sorted(PLANNERS)}, got {expert!r}")
    kwargs = cfg.dagger.expert_kwargs
    if not isinstance(kwargs, (dict, DictConfig)):
        raise ConfigError(f"dagger.expert_kwargs must be a mapping, got {kwargs!r}")
    make_expert(cfg, EnvParams(**problem_kwargs(cfg)))  # bad keywords fail before the run starts
    check(cfg, "dagger.beta_decay", float, 0, 1)
    random_frames = cfg.collector.init_random_frames
    if random_frames:
        raise ConfigError(
            "collector.init_random_frames must be 0 for distillation (the first batch is the "
            f"expert's own rollout, and random steps would carry no expert label), got "
            f"{random_frames}"
        )
    kind = cfg.collector.kind
    if kind != "single":
        raise ConfigError(
            "collector.kind must be 'single' for distillation (the mixture probability is set "
            f"in this process before each batch), got {kind!r}"
        )
    batch = check(cfg, "optim.batch_size", int, 1)
    size = check(cfg, "replay_buffer.size", int, 1)
    if size < batch:
        raise ConfigError(f"replay_buffer.size ({size}) must be >= optim.batch_size ({batch})")
    check(cfg, "optim.lr", float, 0, low_open=True)
    check(cfg, "optim.utd_ratio", float, 0, low_open=True)
    check(cfg, "optim.weight_decay", float, 0)


def recipe_obs(cfg: DictConfig) -> str:
    """The observation the distill recipe trains on: ``model.obs``, or the resumed run's."""
    if cfg.resume:
        from activeloc.checkpoint import load_checkpoint

        return load_checkpoint(cfg.resume)["model"]["obs"]
    obs = OmegaConf.select(cfg, "model.obs")
    if obs not in OBS_KINDS:
        raise ConfigError(f"model.obs must be one of {list(OBS_KINDS)}, got {obs!r}")
    return obs


def heading_loss(heading: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``1 - cos(heading - target)``, elementwise: 0 at the target and at ``target + 2 pi k``.

    Half the squared chord ``|(cos, sin)(heading) - (cos, sin)(target)|^2``. Its gradient
    ``sin(heading - target)`` turns the heading toward the target along the shorter arc, so a
    heading just below pi whose target is just above -pi is pushed up, across the seam, not
    back round the circle; it vanishes only at the antipode, an unstable point.
    """
    return 1.0 - torch.cos(heading - target)


def heading_error(heading: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The angle between two headings, in [0, pi] (radians), elementwise."""
    d = heading - target
    return torch.atan2(torch.sin(d), torch.cos(d)).abs()


class HeadingLoss(nn.Module):
    """The actor's imitation loss on a batch of (observation, expert heading) pairs.

    ``forward(sample)`` returns a TensorDict with ``loss_actor`` (the mean :func:`heading_loss`)
    and ``heading_error`` (the mean angle to the label, radians, detached). The actor is its only
    module, so ``state_dict()`` is the actor's, under ``actor.``, as checkpoints keep losses.
    """

    def __init__(self, actor, obs_keys):
        super().__init__()
        self.actor = actor
        self.obs_keys = list(obs_keys)

    def forward(self, sample: TensorDictBase) -> TensorDict:
        heading = self.actor(sample.select(*self.obs_keys))["action"]
        target = sample[EXPERT_KEY]
        return TensorDict(
            {
                "loss_actor": heading_loss(heading, target).mean(),
                "heading_error": heading_error(heading, target).mean().detach(),
            },
            [],
        )


def make_optimizers(cfg: DictConfig, loss: HeadingLoss) -> dict[str, torch.optim.Optimizer]:
    """``{"actor": Adam}`` over the actor's parameters (the only network)."""
    o = cfg.optim
    return {
        "actor": torch.optim.Adam(loss.actor.parameters(), lr=o.lr, weight_decay=o.weight_decay)
    }


# ------------------------------------------------------------------------ collection
def make_expert(cfg: DictConfig, env):
    """The planner ``dagger.expert`` for ``env``, built with ``dagger.expert_kwargs``."""
    from activeloc.planners import make_planner

    kwargs = OmegaConf.to_container(cfg.dagger.expert_kwargs, resolve=True) or {}
    try:
        return make_planner(cfg.dagger.expert, env, **kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"dagger.expert_kwargs: {err}") from err


class DAggerPolicy(TensorDictModuleBase):
    """Collection policy: label every state with the expert, act with the ``beta`` mixture.

    Writes ``expert_action`` (the label), ``learner_action`` (the actor's heading) and
    ``action``: per env and step, the expert's heading with probability ``beta``, else the
    actor's. The expert reads the base env's keys (beliefs, robot position) and the actor its
    observation keys, both present in the training env's tensordict. ``expert_seconds`` adds up
    the time spent in the expert, the labelling cost.
    """

    def __init__(self, actor, expert, obs_keys, beta: float = 1.0):
        super().__init__()
        self.actor = actor
        self.expert = expert
        self.in_keys = sorted({*obs_keys, *expert.in_keys}, key=str)
        self.out_keys = ["action", EXPERT_KEY, LEARNER_KEY]
        self.beta = beta
        self.expert_seconds = 0.0

    @torch.no_grad()
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        tic = time.perf_counter()
        expert = self.expert(td)["action"].clone()  # the planner writes td["action"]
        self.expert_seconds += time.perf_counter() - tic
        learner = self.actor(td)["action"].clone()
        if self.beta >= 1:
            action = expert
        elif self.beta <= 0:
            action = learner
        else:
            pick = torch.rand(expert.shape, device=expert.device) < self.beta
            action = torch.where(pick, expert, learner)
        td.set(EXPERT_KEY, expert)
        td.set(LEARNER_KEY, learner)
        return td.set("action", action)


def beta_at(cfg: DictConfig, iteration: int) -> float:
    """The expert's share of the actions in DAgger iteration ``iteration`` (0: all of them)."""
    return float(cfg.dagger.beta_decay) ** iteration if iteration > 0 else 1.0


# ------------------------------------------------------------------------ the dataset
def make_dataset(cfg: DictConfig, device) -> TensorDictReplayBuffer:
    """The aggregated dataset: uniform sampling over a LazyTensorStorage of ``replay_buffer.size``
    pairs (DAgger keeps every iteration's data; past the size the oldest pairs are replaced)."""
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.replay_buffer.size, device=device),
        batch_size=cfg.optim.batch_size,
    )


def to_labels(batch: TensorDictBase, obs_keys) -> TensorDictBase:
    """A collected (N, T) batch as (N T,) (observation, expert heading) pairs, nothing else:
    no ``log_belief``, no truth, no reward."""
    return batch.reshape(-1).select(*obs_keys, EXPERT_KEY)


def dataset_state(dataset: TensorDictReplayBuffer) -> dict:
    """The dataset's pairs as a dict of tensors, oldest first, for the checkpoint's ``dataset``."""
    n = len(dataset)
    if n == 0:
        return {}
    # Round-robin writes: once full, the next write (the oldest pair) is write_count mod n.
    oldest = dataset.write_count % n if n == dataset.storage.max_size else 0
    data = dataset.storage.get((torch.arange(n) + oldest) % n)
    data = data.exclude("index")  # the buffer's own bookkeeping, rewritten by extend()
    return {"/".join(k if isinstance(k, tuple) else (k,)): v for k, v in data.items(True, True)}


def restore_dataset(dataset: TensorDictReplayBuffer, state: dict) -> None:
    """Refill a fresh dataset from a checkpoint's ``dataset`` entry (the pairs of the run)."""
    saved = state.get("dataset") or {}
    if not saved:
        return
    data = TensorDict(
        {tuple(k.split("/")): v for k, v in saved.items()},
        batch_size=[next(iter(saved.values())).shape[0]],
    )
    dataset.extend(data)


# ------------------------------------------------------------------------ warm starts
# The ModelSpec fields that shape an actor's weights or the meaning of its inputs, per obs.
_ACTOR_FIELDS = {
    "image": (
        "encoder",
        "image_size",
        "image_dtype",
        "antialias",
        "latent_dim",
        "encoder_hidden",
        "sensor",
        "robot_channel",
        "belief_stats",
        "estimates",
        "vector",
    ),
    "multimodal": (
        "sensor",
        "normalize",
        "bearing_encoding",
        "belief_stats",
        "actor_net",
        "heading_bins",
    ),
}


def init_actor_from(actor, spec: ModelSpec, path) -> dict:
    """Load the actor of checkpoint ``path`` (any recipe's, e.g. a distilled one) into ``actor``.

    ``actor`` is a fresh :func:`~activeloc.models.make_actor` network for ``spec``. The saved
    model must agree with ``spec`` on the observation, ``hidden``, ``activation``, ``heading``,
    ``heading_scale``, ``time_feature``,
    ``area_size`` and that observation's own fields (image: encoder, image size and type,
    latent, sensor, robot channel, ``belief_stats``, ``estimates``, ``vector``; multimodal:
    sensor, ``num_targets``, normalization, bearing encoding, ``belief_stats``, ``actor_net``,
    ``heading_bins``); an image actor without ``belief_stats``, ``estimates`` and ``vector``,
    and a ``target_sum`` one, may change ``num_targets``, as they run for any number.
    Returns the checkpoint's ``{"algorithm", "progress"}`` for the log. Raises
    :class:`~activeloc.checkpoint.CheckpointError` naming the fields that differ.
    """
    from activeloc.checkpoint import CheckpointError, load_checkpoint

    device = next(actor.parameters()).device
    state = load_checkpoint(path, map_location=device)
    try:
        saved = ModelSpec.from_dict(dict(state["model"]))
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} has an invalid model spec: {err}") from err
    names = ("obs", "hidden", "activation", "heading", "heading_scale", "area_size", "time_feature")
    if saved.obs == spec.obs:
        names += _ACTOR_FIELDS[spec.obs]
        if not (saved.any_num_targets and spec.any_num_targets):
            names += ("num_targets",)
    differ = [
        f"{n}: checkpoint {getattr(saved, n)!r}, this run {getattr(spec, n)!r}"
        for n in names
        if getattr(saved, n) != getattr(spec, n)
    ]
    if differ:
        raise CheckpointError(
            f"checkpoint {str(path)!r} holds an actor for another model; set the model fields "
            "to the checkpoint's (" + "; ".join(differ) + ")"
        )
    actor.load_state_dict(state["actor"])
    return {"algorithm": state.get("algorithm"), "progress": dict(state.get("progress", {}))}
