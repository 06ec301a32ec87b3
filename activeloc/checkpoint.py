"""Checkpoints: atomic writes, safe loading, and the trained actor as an evaluation policy.

A checkpoint is one ``torch.save`` file holding only tensors and plain Python containers, so it
is read back with ``torch.load(weights_only=True)`` (no pickled code runs). Every recipe (TD3,
SAC, PPO, distillation) writes the same layout, so one loader serves them all:

===============  ===============================================================================
key              content
===============  ===============================================================================
``format``       ``"activeloc.checkpoint"`` (and ``version``); ``"activeloc.td3"`` files of
                 version 1 still load
``algorithm``    the recipe's algorithm (``"td3"``, ``"sac"``, ``"ppo"``, ...)
``model``        :class:`~activeloc.models.ModelSpec` as a dict: rebuilds networks and observation
``actor``        the deterministic actor's ``state_dict`` (:func:`~activeloc.models.make_actor`)
``loss``         the TorchRL loss's ``state_dict``: its networks and their target copies
``optim``        optimizer states by name (``actor``, ``critic``, and SAC's ``alpha``)
``exploration``  TD3's exploration module state (its annealed noise scale); absent otherwise
``progress``     ``{"frames": int, "updates": int, ...}``
``rng``          torch (CPU, CUDA) and training-env generator states
``config``       the run's resolved config as a plain dict
===============  ===============================================================================

Example::

    policy = load_actor("runs/td3_image-.../checkpoints/last.pt", env)  # td -> td with "action"
    policy = load_actor("pretrained:distill-bearing-m2", env)  # an actor shipped with the package
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from activeloc.models import ModelSpec, make_actor
from activeloc.pretrained import resolve as resolve_pretrained

__all__ = [
    "FORMAT",
    "LEGACY_FORMATS",
    "VERSION",
    "CheckpointError",
    "save_checkpoint",
    "load_checkpoint",
    "DeployedActor",
    "load_actor",
    "training_state",
    "load_loss_state",
    "restore_training_state",
    "resume_config",
]

FORMAT = "activeloc.checkpoint"
VERSION = 2
# Version 1 files, written before the format was named for what it holds rather than for TD3.
LEGACY_FORMATS = {"activeloc.td3": 1}
REQUIRED_KEYS = ("format", "version", "model", "actor")
TRAINING_KEYS = ("loss", "optim", "progress", "rng", "config")
# Run-control fields a resumed run takes from the command line; the rest comes from the checkpoint.
RESUME_OVERRIDABLE = (
    "device",
    "resume",
    "run_dir",
    "overwrite",
    "env.belief_kernel",  # how the belief step runs (same results): the device may change
    "collector.total_frames",
    "logger",
    "eval",
)


class CheckpointError(ValueError):
    """A checkpoint that exists but cannot be used: corrupt, truncated, foreign or mismatched."""


def save_checkpoint(state: dict, path) -> Path:
    """Write ``state`` to ``path`` atomically: a kill mid-write leaves the previous file intact.

    The bytes go to a temporary file in the same directory, are flushed to disk, and the file is
    then renamed over ``path`` (``os.replace`` is atomic on POSIX and Windows).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a checkpoint safely (``weights_only=True``) and check that it is one of ours.

    ``path`` may be ``"pretrained:<name>"``, an actor shipped with the package
    (:mod:`activeloc.pretrained`). Raises ``FileNotFoundError`` if ``path`` does not exist and
    :class:`CheckpointError` if it cannot be read or lacks the expected keys.
    """
    path = resolve_pretrained(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist (or is not a file)")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # truncated zip, random bytes, pickled code: all unusable
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupt or not a torch checkpoint: "
            f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
        ) from err
    fmt = state.get("format") if isinstance(state, dict) else None
    if fmt != FORMAT and fmt not in LEGACY_FORMATS:
        raise CheckpointError(
            f"{str(path)!r} is not an activeloc checkpoint (expected format={FORMAT!r})"
        )
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {str(path)!r} lacks the key(s) {missing}")
    if fmt in LEGACY_FORMATS and state["version"] > LEGACY_FORMATS[fmt]:
        raise CheckpointError(
            f"checkpoint {str(path)!r} claims format {fmt!r} version {state['version']}, which "
            "was never written"
        )
    if state["version"] > VERSION:
        raise CheckpointError(
            f"checkpoint {str(path)!r} has version {state['version']}; this code reads <= {VERSION}"
        )
    return state


class DeployedActor(TensorDictModuleBase):
    """A trained actor that computes its own observation from the base env's keys.

    Reads the base env's keys the observation needs (``robot_position``, ``measurement``,
    ``target_estimate`` (also the image actor's with ``spec.estimates``), ``log_belief``, and
    ``episode_step`` for the time feature; never
    ``target_position``), applies the observation transforms the actor was trained with
    (:class:`~activeloc.transforms.BeliefImage` and, with ``spec.time_feature``,
    :class:`~activeloc.transforms.TimeLeft`, or
    :class:`~activeloc.transforms.MultimodalObservation` with the spec's options), and writes
    ``action`` (*B, 1). So it runs on a plain :class:`~activeloc.env.ActiveLocalizationEnv`, as
    planners do.
    """

    def __init__(self, spec: ModelSpec, actor):
        super().__init__()
        from torchrl.envs import Compose

        from activeloc.transforms import observation_transforms

        self.spec = spec
        parts = observation_transforms(
            spec.obs,
            spec.sensor,
            spec.area_size,
            spec.max_steps,
            **spec.observation_kwargs(),
            max_range=spec.max_range,
        )
        self.observe = Compose(*parts)
        made = {k for t in parts for k in t.out_keys}
        raw = [k for k in spec.obs_keys if k not in made]  # read as the env writes them
        self.in_keys = list(dict.fromkeys([*(k for t in parts for k in t.in_keys), *raw]))
        self.out_keys = ["action"]
        self.actor = actor

    @torch.no_grad()
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        return self.actor(self.observe(td))


def _check_env(spec: ModelSpec, env, path) -> None:
    from activeloc.planners.base import env_is_world, env_params

    p = env_params(env)
    where = f"checkpoint {str(path)!r}"
    if abs(p.area_size - spec.area_size) > 1e-9:
        raise CheckpointError(
            f"{where} was trained with area_size={spec.area_size}, the env has {p.area_size}"
        )
    if p.num_targets != spec.num_targets and not spec.any_num_targets:
        if spec.obs == "multimodal":
            raise CheckpointError(
                f"{where} is a multimodal actor for num_targets={spec.num_targets}; its input "
                f"size is fixed, so it cannot run with num_targets={p.num_targets} (an image "
                "actor or a model.actor_net='target_sum' one can)"
            )
        raise CheckpointError(
            f"{where} is an image actor for num_targets={spec.num_targets} that reads "
            "per-target inputs beside the image (model.belief_stats, estimates or vector); it "
            f"cannot run with num_targets={p.num_targets} (an image actor without them can)"
        )
    if p.sensor != spec.sensor:
        if spec.obs == "multimodal" or spec.vector:  # the vector holds measurements
            raise CheckpointError(
                f"{where} was trained with sensor={spec.sensor!r}, the env has {p.sensor!r}"
            )
        warnings.warn(
            f"{where} was trained with sensor={spec.sensor!r}; running it with {p.sensor!r}",
            stacklevel=3,
        )
    if spec.world_obs != env_is_world(env):
        trained = "a world (obstacles or limited sensing)" if spec.world_obs else "the empty world"
        raise CheckpointError(
            f"{where} was trained in {trained}; its observation has no counterpart in this env"
        )
    if spec.world_obs and spec.max_range != p.max_range:
        raise CheckpointError(
            f"{where} reads a range finder capped at max_range={spec.max_range}; the env has "
            f"max_range={p.max_range}"
        )
    if spec.time_feature and p.max_steps != spec.max_steps:
        raise CheckpointError(
            f"{where} reads the remaining episode time of a {spec.max_steps}-step episode; the "
            f"env has max_steps={p.max_steps}"
        )


def load_actor(path, env, device=None) -> DeployedActor:
    """The trained actor of a checkpoint (any recipe) as a policy for ``env`` (base or transformed).

    The image actor runs for any grid size (the image is always resized to the trained S x S) and,
    without per-target inputs beside the image (``belief_stats``, ``estimates``, ``vector``), for
    any number of targets; the multimodal actor (and the image one with ``vector``) needs the
    trained sensor, and the trained ``num_targets`` unless its ``actor_net`` is
    ``"target_sum"`` (which reads m from the vector). ``path`` may be ``"pretrained:<name>"``
    (:func:`activeloc.pretrained.names` lists them).
    """
    device = torch.device(device) if device is not None else getattr(env, "device", None)
    state = load_checkpoint(path, map_location=device or "cpu")
    try:
        spec = ModelSpec.from_dict(dict(state["model"]))
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} has an invalid model spec: {err}") from err
    _check_env(spec, env, path)
    actor = make_actor(spec, device=device)
    try:
        actor.load_state_dict(state["actor"])
    except RuntimeError as err:
        raise CheckpointError(
            f"checkpoint {str(path)!r}: actor weights do not match its model spec: {err}"
        ) from err
    return DeployedActor(spec, actor.eval()).to(device)


# ------------------------------------------------------------------------ training state
def _rng_state(env) -> dict:
    state = {"torch": torch.get_rng_state(), "env": env.base_env.rng.get_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def training_state(
    cfg,
    spec,
    actor,
    loss,
    optimizers: dict,
    env,
    progress: dict,
    logger,
    *,
    algorithm: str,
    exploration=None,
    anchor=None,
) -> dict:
    """Everything a resumed run needs, as tensors and plain containers (``weights_only`` safe).

    ``actor`` is the deterministic actor that evaluation loads; ``optimizers`` maps names to
    optimizers; ``exploration`` is TD3's noise module (None for algorithms without one);
    ``anchor`` the frozen actor of TD3's ``optim.bc_coef`` (its network's weights are saved as
    ``"anchor"``).
    """
    state = {
        "format": FORMAT,
        "version": VERSION,
        "algorithm": algorithm,
        "model": spec.to_dict(),
        "actor": actor.state_dict(),
        "loss": loss.state_dict(),
        "optim": {name: opt.state_dict() for name, opt in optimizers.items()},
        "progress": dict(progress),
        "rng": _rng_state(env),
        "config": OmegaConf.to_container(cfg, resolve=True),
        "history": logger.history,
        "logger": {"wandb_id": logger.wandb_id()},
    }
    if exploration is not None:
        state["exploration"] = exploration.state_dict()
    if anchor is not None:
        state["anchor"] = {k: v.detach() for k, v in anchor[0].module.state_dict().items()}
    return state


def _legacy_optim(state: dict) -> dict:
    """Version-1 SAC files kept ``log_alpha`` as a second param group of the critic optimizer;
    split it into its own ``alpha`` optimizer state."""
    optim = dict(state["optim"])
    critic = optim.get("critic")
    if "alpha" in optim or critic is None or len(critic["param_groups"]) != 2:
        return optim
    groups = critic["param_groups"]
    (alpha_idx,) = groups[1]["params"]
    optim["critic"] = {
        "state": {i: s for i, s in critic["state"].items() if i in groups[0]["params"]},
        "param_groups": [groups[0]],
    }
    alpha_state = {0: critic["state"][alpha_idx]} if alpha_idx in critic["state"] else {}
    optim["alpha"] = {"state": alpha_state, "param_groups": [{**groups[1], "params": [0]}]}
    return optim


def load_loss_state(loss, saved: dict) -> None:
    """``loss.load_state_dict(saved)``; a state for other networks is a :class:`CheckpointError`
    (e.g. a 0.1 TD3 image run, whose loss also held the encoder: evaluate it, or start a new
    run from its actor with ``init_from``)."""
    current = loss.state_dict()
    missing, unexpected = sorted(set(current) - set(saved)), sorted(set(saved) - set(current))
    if missing or unexpected:
        raise CheckpointError(
            "checkpoint's loss state does not fit these networks: missing "
            f"{missing[:5]}, unexpected {unexpected[:5]}"
        )
    loss.load_state_dict(saved)


def restore_training_state(
    state, loss, optimizers: dict, env, exploration=None, actor=None
) -> dict:
    """Load a :func:`training_state` into freshly built objects; returns the progress dict.

    ``actor``: the deployed actor, when it holds weights the loss does not (TD3's image
    encoder, which the loss's networks read as features).
    """
    if actor is not None:
        actor.load_state_dict(state["actor"])
    load_loss_state(loss, state["loss"])
    saved = _legacy_optim(state)
    missing = sorted(set(optimizers) - set(saved))
    if missing:
        raise CheckpointError(f"checkpoint holds no optimizer state for {missing}")
    for name, opt in optimizers.items():
        opt.load_state_dict(saved[name])
    if exploration is not None:
        if "exploration" not in state:
            raise CheckpointError("checkpoint holds no exploration state to resume TD3 with")
        exploration.load_state_dict(state["exploration"])
    rng = state["rng"]
    torch.set_rng_state(rng["torch"].cpu())
    env.base_env.rng.set_state(rng["env"].cpu())
    if "cuda" in rng and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in rng["cuda"]])
    return dict(state["progress"])


def resume_config(cfg: DictConfig) -> tuple[DictConfig, dict | None]:
    """With ``resume=PATH``: the checkpoint and its config, with run-control fields from ``cfg``.

    Fields outside :data:`RESUME_OVERRIDABLE` that differ from the checkpoint's are ignored with
    a warning (the networks and the env must match the saved weights); fields of an older
    version that are no longer options (such as ``env.compile``) are dropped with a warning.
    """
    if not cfg.resume:
        return cfg, None
    path = Path(cfg.resume)
    state = load_checkpoint(path, map_location="cpu")
    for key in TRAINING_KEYS:
        if key not in state:
            raise CheckpointError(f"{str(path)!r} holds no training state (no {key!r}) to resume")
    saved = OmegaConf.create(state["config"])
    known, stored = _flat_keys(cfg), _flat_keys(saved)

    def overridable(key):
        return any(key == o or key.startswith(o + ".") for o in RESUME_OVERRIDABLE)

    ignored = [
        k
        for k in known & stored
        if not overridable(k) and OmegaConf.select(saved, k) != OmegaConf.select(cfg, k)
    ]
    if ignored:
        warnings.warn(
            f"resume: keeping the checkpoint's values of {sorted(ignored)}, not the command line's",
            stacklevel=2,
        )
    retired = sorted(k for k in stored - known if not overridable(k))
    if retired:
        from activeloc.training.config import RETIRED_ENV_KEYS

        hints = [f"env.{k}: {v}" for k, v in RETIRED_ENV_KEYS.items() if f"env.{k}" in retired]
        warnings.warn(
            f"resume: the checkpoint's {retired} are no longer options and are dropped"
            + "".join(f"; {h}" for h in hints),
            stacklevel=2,
        )
    # The current config with the checkpoint's values: a field the run's version did not have
    # takes today's default.
    merged = cfg.copy()
    OmegaConf.set_struct(merged, False)
    for key in sorted(known & stored):
        if not overridable(key):
            OmegaConf.update(merged, key, OmegaConf.select(saved, key), merge=False)
    if path.parent.name == "checkpoints" and not cfg.run_dir:
        merged.run_dir = str(path.parent.parent)
    OmegaConf.set_struct(merged, True)
    return merged, state


# Config mappings whose keys are the user's (any EnvParams field, a planner's keywords): one value.
OPEN_MAPPINGS = ("env.extra", "dagger.expert_kwargs")


def _flat_keys(cfg, prefix="") -> set:
    """The dotted leaf keys of a config (an :data:`OPEN_MAPPINGS` entry is one leaf)."""
    out = set()
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        nested = isinstance(v, DictConfig) and key not in OPEN_MAPPINGS
        out |= _flat_keys(v, key + ".") if nested else {key}
    return out
