"""Recipe config checks: every field validated once, before anything is built.

:func:`validate_config` checks the fields every recipe shares (seed, threads, env, model,
collector, evaluation, checkpoints, logger) and hands the algorithm's own fields to its module
(:mod:`~activeloc.training.td3`, :mod:`~activeloc.training.sac`, :mod:`~activeloc.training.ppo`).
:func:`check` is the one range test they all use; :func:`env_kwargs` and :func:`make_model_spec`
turn a config into the env's and the networks' parameters.
"""

from __future__ import annotations

import importlib.util
import math

from omegaconf import DictConfig, OmegaConf

from activeloc.belief import BELIEF_KERNELS
from activeloc.env import EnvParams
from activeloc.models import ModelSpec

__all__ = [
    "ConfigError",
    "check",
    "validate_config",
    "env_kwargs",
    "problem_kwargs",
    "make_model_spec",
]

LOGGER_BACKENDS = ("wandb", "csv", "tensorboard", "mlflow")
# Backends outside the core install: name (= the module TorchRL's logger imports = our pip extra
# in pyproject.toml) -> the lightest PyPI package that provides that module.
OPTIONAL_BACKENDS = {"tensorboard": "tensorboard", "mlflow": "mlflow-skinny"}
WANDB_MODES = ("offline", "online", "disabled")
LOSS_FUNCTIONS = ("l1", "l2", "smooth_l1")
COLLECTOR_KINDS = ("single", "multi_sync", "multi_async", "ray")
# Kinds whose batches come from weights up to one batch older than the learner's: off-policy only.
ASYNC_KINDS = ("multi_async",)
# env keys of older versions' configs -> what replaced them. A config that sets one is refused;
# a saved run's config keeps it, and resume and env_kwargs leave it out.
RETIRED_ENV_KEYS = {"compile": "env.belief_kernel (auto | cpp | torch | compile) replaced it"}


class ConfigError(ValueError):
    """A config value outside its allowed range; the message names the field."""


def check_bool(cfg, key: str, default=False) -> bool:
    """Return ``cfg.<key>`` (``default`` if absent) if it is true or false."""
    value = OmegaConf.select(cfg, key, default=default)
    if not isinstance(value, bool):
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    return value


def check(
    cfg,
    key: str,
    kind=float,
    low=None,
    high=None,
    low_open=False,
    high_open=False,
    choices=None,
    default=None,
):
    """Return ``cfg.<key>`` (``default`` if absent) if of ``kind`` in [low, high] or ``choices``
    (``low_open`` / ``high_open``: that bound excluded)."""
    value = OmegaConf.select(cfg, key, default=default)
    if choices is not None:
        if value not in choices:
            raise ConfigError(f"{key} must be one of {list(choices)}, got {value!r}")
        return value
    is_num = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        ok, what = is_num and isinstance(value, int), "an integer"
    else:
        ok, what = is_num and math.isfinite(value), "a finite number"
    ok = ok and (low is None or (value > low if low_open else value >= low))
    ok = ok and (high is None or (value < high if high_open else value <= high))
    if not ok:
        bounds = []
        if low is not None:
            bounds.append(f"{'>' if low_open else '>='} {low}")
        if high is not None:
            bounds.append(f"{'<' if high_open else '<='} {high}")
        limits = " and ".join(bounds)
        raise ConfigError(f"{key} must be {what}{' ' + limits if limits else ''}, got {value!r}")
    return value


def _algorithms() -> dict:
    """Algorithm name -> its module (each has ``validate(cfg)``); imported here, not at the top,
    because the algorithm modules import this one for :func:`check`."""
    from activeloc.training import distill, ppo, sac, td3

    return {"td3": td3, "sac": sac, "ppo": ppo, "distill": distill}


def validate_config(cfg: DictConfig, obs: str, algorithm: str = "td3") -> None:
    """Reject out-of-range values with a message naming the field and what is allowed."""
    from activeloc.planners import PLANNERS

    algorithms = _algorithms()
    if algorithm not in algorithms:
        raise ConfigError(f"algorithm must be one of {list(algorithms)}, got {algorithm!r}")
    if cfg.model.obs != obs:
        raise ConfigError(f"model.obs must be {obs!r} for this recipe, got {cfg.model.obs!r}")
    check(cfg, "seed", int, 0)
    if cfg.num_threads is not None:
        check(cfg, "num_threads", int, 1)
    for key, instead in RETIRED_ENV_KEYS.items():
        if key in cfg.env:
            raise ConfigError(f"env.{key} is no longer an option: {instead}")
    check(cfg, "env.belief_kernel", choices=BELIEF_KERNELS, default="auto")
    try:
        EnvParams(**problem_kwargs(cfg))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"env: {err}") from err
    try:
        spec = make_model_spec(cfg)
    except (TypeError, ValueError) as err:
        raise ConfigError(str(err)) from err
    if spec.obs == "image" and algorithm == "sac":
        raise ConfigError("model.obs must be 'multimodal' for sac (its critic reads the vector)")
    n_envs = check(cfg, "env.num_envs", int, 1)
    fpb = check(cfg, "collector.frames_per_batch", int, n_envs)
    if fpb % n_envs:
        raise ConfigError(
            f"collector.frames_per_batch ({fpb}) must be a multiple of env.num_envs ({n_envs})"
        )
    total = check(cfg, "collector.total_frames", int, 1)
    if total < fpb:
        raise ConfigError(
            f"collector.total_frames ({total}) must be >= collector.frames_per_batch ({fpb})"
        )
    check(cfg, "collector.init_random_frames", int, 0)
    _validate_collector(cfg, fpb, n_envs, algorithm)
    algorithms[algorithm].validate(cfg)
    check(cfg, "eval.every_frames", int, 1)
    check(cfg, "eval.episodes", int, 1)
    check(cfg, "eval.final_episodes", int, 0)
    check(cfg, "eval.seed", int, 0)
    for name in cfg.eval.baselines:
        if name not in PLANNERS:
            raise ConfigError(f"eval.baselines entries must be in {sorted(PLANNERS)}, got {name!r}")
    check(cfg, "checkpoint.every_frames", int, 1)
    check_bool(cfg, "checkpoint.keep_best")
    _validate_logger(cfg)


def _validate_logger(cfg) -> None:
    for name in cfg.logger.backends:
        if name not in LOGGER_BACKENDS:
            raise ConfigError(
                f"logger.backends entries must be in {list(LOGGER_BACKENDS)}, got {name!r}"
            )
        if name in OPTIONAL_BACKENDS and importlib.util.find_spec(name) is None:
            raise ConfigError(
                f"logger.backends={name} needs the {name} module, which is not installed:"
                f" pip install -e '.[{name}]' or pip install {OPTIONAL_BACKENDS[name]}"
            )
    check(cfg, "logger.wandb_mode", choices=WANDB_MODES)
    uri = cfg.logger.mlflow_tracking_uri
    if uri is not None and (not isinstance(uri, str) or not uri.strip()):
        raise ConfigError(
            "logger.mlflow_tracking_uri must be null (a file store in <run_dir>/mlruns) or a"
            f" tracking URI such as sqlite:///mlflow.db or http://host:5000, got {uri!r}"
        )


def _validate_collector(cfg, fpb: int, n_envs: int, algorithm: str = "td3") -> None:
    kind = cfg.collector.kind
    if kind not in COLLECTOR_KINDS:
        raise ConfigError(f"collector.kind must be one of {list(COLLECTOR_KINDS)}, got {kind!r}")
    if kind == "single":
        return
    if kind in ASYNC_KINDS and algorithm not in ("td3", "sac"):
        raise ConfigError(
            f"collector.kind={kind} is for the off-policy recipes (td3, sac): its batches are "
            f"collected while this process trains, with weights up to one batch old, which "
            f"{algorithm} does not allow; "
            f"use {'single' if algorithm == 'distill' else 'single or multi_sync'}"
        )
    workers = check(cfg, "collector.num_workers", int, 1)
    if kind in ASYNC_KINDS:  # each batch is one worker's (frames_per_batch of its own envs)
        return
    if fpb % (workers * n_envs):
        raise ConfigError(
            f"collector.frames_per_batch ({fpb}) must be a multiple of collector.num_workers"
            f" x env.num_envs ({workers} x {n_envs}) for collector.kind={kind}"
        )
    if kind != "ray":
        return
    address = cfg.collector.ray_address
    if address is not None and (not isinstance(address, str) or not address.strip()):
        raise ConfigError(
            "collector.ray_address must be null (start a local Ray cluster), 'auto' (the cluster "
            f"this node belongs to) or an address such as ray://head:10001, got {address!r}"
        )
    for key, low_open in (("cpus_per_worker", True), ("gpus_per_worker", False)):
        check(cfg, f"collector.{key}", float, 0, low_open=low_open)
    if importlib.util.find_spec("ray") is None:
        raise ConfigError(
            "collector.kind=ray needs the ray package: pip install -e '.[ray]' or pip install ray"
        )


def validate_off_policy(cfg) -> None:
    """The fields TD3 and SAC share: replay buffer, update ratio, optimizers, target networks."""
    batch = check(cfg, "optim.batch_size", int, 1)
    size = check(cfg, "replay_buffer.size", int, 1)
    if size < batch:
        raise ConfigError(f"replay_buffer.size ({size}) must be >= optim.batch_size ({batch})")
    check(cfg, "optim.learning_starts", int, 0)
    check(cfg, "replay_buffer.n_steps", int, 1)
    if check_bool(cfg, "replay_buffer.prioritized"):
        check(cfg, "replay_buffer.alpha", float, 0)
        check(cfg, "replay_buffer.beta", float, 0, 1)
    for key in ("optim.lr_actor", "optim.lr_critic", "optim.utd_ratio"):
        check(cfg, key, float, 0, low_open=True)
    check(cfg, "optim.gamma", float, 0, 1, low_open=True)
    check(cfg, "optim.weight_decay", float, 0)
    check(cfg, "optim.target_update_polyak", float, 0, 1)
    check(cfg, "optim.loss_function", choices=LOSS_FUNCTIONS)


def env_kwargs(cfg: DictConfig) -> dict:
    """The env's keywords of ``cfg.env``: the :class:`EnvParams` fields (its named fields plus
    ``env.extra``) and ``belief_kernel``; a :data:`RETIRED_ENV_KEYS` entry of an older run's
    config is left out."""
    env = OmegaConf.to_container(cfg.env, resolve=True)
    extra = env.pop("extra", None) or {}
    env.pop("num_envs", None)
    for key in RETIRED_ENV_KEYS:
        env.pop(key, None)
    clash = set(extra) & set(env)
    if clash:
        raise ConfigError(f"env.extra repeats named env fields {sorted(clash)}; set them directly")
    return {**env, **extra}


def problem_kwargs(cfg: DictConfig) -> dict:
    """:func:`env_kwargs` without ``belief_kernel`` (how the step runs): the EnvParams fields."""
    kw = env_kwargs(cfg)
    kw.pop("belief_kernel", None)
    return kw


def make_model_spec(cfg: DictConfig) -> ModelSpec:
    """The networks' spec: ``cfg.model`` plus the env's facts (area, sensor, m, horizon)."""
    m = OmegaConf.to_container(cfg.model, resolve=True)
    p = EnvParams(**problem_kwargs(cfg))
    return ModelSpec(
        **m,
        area_size=float(p.area_size),
        sensor=p.sensor,
        num_targets=p.num_targets,
        max_steps=p.max_steps,
        world_obs=p.world,
        max_range=p.max_range,
    )
