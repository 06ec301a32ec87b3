"""Building blocks of the recipes (``recipes/*.py``): ``make_*`` factories and helpers.

The recipes read top to bottom (config -> logger -> env -> model -> loss -> collector -> buffer ->
optimizer -> loop); everything reusable lives here, assembled from TorchRL parts: ``TD3Loss``,
``SACLoss``, ``ClipPPOLoss`` with ``GAE``, ``SoftUpdate``, ``AdditiveGaussianModule``,
``Collector`` / ``MultiSyncCollector`` / ``RayCollector``, ``TensorDictReplayBuffer`` over a
``LazyTensorStorage``, and TorchRL's ``WandbLogger`` / ``CSVLogger``.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import os
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import ClipPPOLoss, SACLoss, SoftUpdate, TD3Loss
from torchrl.objectives.value import GAE

from activeloc.checkpoint import resume_config
from activeloc.env import EnvParams
from activeloc.models import ModelSpec, WrapHeading, tanh_spec
from activeloc.transforms import make_env

__all__ = [
    "ConfigError",
    "validate_config",
    "start_run",
    "crossed",
    "resolve_device",
    "make_run_dir",
    "RunLogger",
    "make_logger",
    "env_kwargs",
    "make_train_env",
    "make_model_spec",
    "make_td3_loss",
    "make_sac_loss",
    "make_ppo_loss",
    "make_exploration",
    "make_collector",
    "make_replay_buffer",
    "make_optimizers",
    "make_sac_optimizers",
    "make_ppo_optimizers",
    "to_rollout",
    "to_transitions",
    "minibatches",
    "td3_update",
    "sac_update",
    "ppo_update",
    "Evaluator",
    "final_evaluation",
    "plot_history",
    "finish_run",
    "run_or_exit",
]

LOGGER_BACKENDS = ("wandb", "csv")
WANDB_MODES = ("offline", "online", "disabled")
LOSS_FUNCTIONS = ("l1", "l2", "smooth_l1")
COLLECTOR_KINDS = ("single", "multi_sync", "ray")
ALGORITHMS = ("td3", "sac", "ppo")
# collector.kind=ray fields that older configs lack: their defaults (see make_collector).
RAY_DEFAULTS = {"ray_address": None, "cpus_per_worker": 1, "gpus_per_worker": 0}
# ClipPPOLoss outputs logged by the PPO recipe, as (our name, TorchRL's key).
PPO_METRICS = (
    ("actor_loss", "loss_objective"),
    ("value_loss", "loss_critic"),
    ("entropy_loss", "loss_entropy"),
    ("entropy", "entropy"),
    ("kl_approx", "kl_approx"),
    ("clip_fraction", "clip_fraction"),
    ("explained_variance", "explained_variance"),
)
TRAIN_EVAL_SEED_OFFSET = 10_000  # periodic evaluation episodes differ from the final ones


class ConfigError(ValueError):
    """A config value outside its allowed range; the message names the field."""


# ------------------------------------------------------------------------------ configuration
def _check(
    cfg, key: str, kind=float, low=None, high=None, low_open=False, choices=None, default=None
):
    """Return ``cfg.<key>`` (``default`` if absent) if of ``kind`` in [low, high] or ``choices``."""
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
    ok = ok and (high is None or value <= high)
    if not ok:
        bounds = []
        if low is not None:
            bounds.append(f"{'>' if low_open else '>='} {low}")
        if high is not None:
            bounds.append(f"<= {high}")
        limits = " and ".join(bounds)
        raise ConfigError(f"{key} must be {what}{' ' + limits if limits else ''}, got {value!r}")
    return value


def validate_config(cfg: DictConfig, obs: str, algorithm: str = "td3") -> None:
    """Reject out-of-range values with a message naming the field and what is allowed."""
    from activeloc.planners import PLANNERS

    if algorithm not in ALGORITHMS:
        raise ConfigError(f"algorithm must be one of {list(ALGORITHMS)}, got {algorithm!r}")
    if cfg.model.obs != obs:
        raise ConfigError(f"model.obs must be {obs!r} for this recipe, got {cfg.model.obs!r}")
    _check(cfg, "seed", int, 0)
    if cfg.num_threads is not None:
        _check(cfg, "num_threads", int, 1)
    compile_ = OmegaConf.select(cfg, "env.compile", default=False)
    if not isinstance(compile_, bool):
        raise ConfigError(f"env.compile must be true or false, got {compile_!r}")
    try:
        EnvParams(**_problem_kwargs(cfg))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"env: {err}") from err
    try:
        make_model_spec(cfg)
    except (TypeError, ValueError) as err:
        raise ConfigError(str(err)) from err
    n_envs = _check(cfg, "env.num_envs", int, 1)
    fpb = _check(cfg, "collector.frames_per_batch", int, n_envs)
    if fpb % n_envs:
        raise ConfigError(
            f"collector.frames_per_batch ({fpb}) must be a multiple of env.num_envs ({n_envs})"
        )
    total = _check(cfg, "collector.total_frames", int, 1)
    if total < fpb:
        raise ConfigError(
            f"collector.total_frames ({total}) must be >= collector.frames_per_batch ({fpb})"
        )
    random_frames = _check(cfg, "collector.init_random_frames", int, 0)
    if algorithm == "ppo" and random_frames:
        raise ConfigError(
            "collector.init_random_frames must be 0 for PPO (uniformly random headings have no "
            f"log-probability under the actor for its ratio), got {random_frames}"
        )
    _validate_collector(cfg, fpb, n_envs)
    if algorithm == "ppo":
        _validate_ppo(cfg, fpb)
    else:
        _validate_off_policy(cfg, algorithm)
    _check(cfg, "eval.every_frames", int, 1)
    _check(cfg, "eval.episodes", int, 1)
    _check(cfg, "eval.final_episodes", int, 0)
    _check(cfg, "eval.seed", int, 0)
    for name in cfg.eval.baselines:
        if name not in PLANNERS:
            raise ConfigError(f"eval.baselines entries must be in {sorted(PLANNERS)}, got {name!r}")
    _check(cfg, "checkpoint.every_frames", int, 1)
    for name in cfg.logger.backends:
        if name not in LOGGER_BACKENDS:
            raise ConfigError(
                f"logger.backends entries must be in {list(LOGGER_BACKENDS)}, got {name!r}"
            )
    _check(cfg, "logger.wandb_mode", choices=WANDB_MODES)


def _validate_collector(cfg, fpb: int, n_envs: int) -> None:
    # Older configs have no collector.kind: they mean the single in-process collector.
    kind = OmegaConf.select(cfg, "collector.kind", default="single")
    if kind not in COLLECTOR_KINDS:
        raise ConfigError(f"collector.kind must be one of {list(COLLECTOR_KINDS)}, got {kind!r}")
    if kind == "single":
        return
    workers = _check(cfg, "collector.num_workers", int, 1)
    if fpb % (workers * n_envs):
        raise ConfigError(
            f"collector.frames_per_batch ({fpb}) must be a multiple of collector.num_workers"
            f" x env.num_envs ({workers} x {n_envs}) for collector.kind={kind}"
        )
    if kind != "ray":
        return
    address = _ray_settings(cfg)["ray_address"]
    if address is not None and (not isinstance(address, str) or not address.strip()):
        raise ConfigError(
            "collector.ray_address must be null (start a local Ray cluster), 'auto' (the cluster "
            f"this node belongs to) or an address such as ray://head:10001, got {address!r}"
        )
    for key, low_open in (("cpus_per_worker", True), ("gpus_per_worker", False)):
        default = RAY_DEFAULTS[key]
        _check(cfg, f"collector.{key}", float, 0, low_open=low_open, default=default)
    if importlib.util.find_spec("ray") is None:
        raise ConfigError(
            "collector.kind=ray needs the ray package: pip install -e '.[ray]' or pip install ray"
        )


def _validate_off_policy(cfg, algorithm: str) -> None:
    """TD3 and SAC: replay buffer, update ratio, target networks, exploration / temperature."""
    batch = _check(cfg, "optim.batch_size", int, 1)
    size = _check(cfg, "replay_buffer.size", int, 1)
    if size < batch:
        raise ConfigError(f"replay_buffer.size ({size}) must be >= optim.batch_size ({batch})")
    _check(cfg, "optim.learning_starts", int, 0)
    for key in ("optim.lr_actor", "optim.lr_critic", "optim.utd_ratio"):
        _check(cfg, key, float, 0, low_open=True)
    _check(cfg, "optim.gamma", float, 0, 1, low_open=True)
    _check(cfg, "optim.weight_decay", float, 0)
    _check(cfg, "optim.target_update_polyak", float, 0, 1)
    _check(cfg, "optim.loss_function", choices=LOSS_FUNCTIONS)
    if algorithm == "td3":
        _check(cfg, "optim.policy_update_delay", int, 1)
        _check(cfg, "optim.policy_noise", float, 0)
        _check(cfg, "optim.noise_clip", float, 0)
        _check(cfg, "exploration.std", float, 0)
        _check(cfg, "exploration.final_scale", float, 0, 1)
        _check(cfg, "exploration.annealing_frames", int, 1)
    else:
        _check(cfg, "optim.lr_alpha", float, 0, low_open=True)
        _check(cfg, "optim.alpha_init", float, 0, low_open=True)
        if cfg.optim.target_entropy != "auto":
            _check(cfg, "optim.target_entropy", float)


def _validate_ppo(cfg, fpb: int) -> None:
    """PPO: on-policy epochs over the collected batch, GAE, the clipped objective."""
    for key in ("lr_actor", "lr_critic", "clip_epsilon", "critic_coeff", "reward_scale"):
        _check(cfg, f"optim.{key}", float, 0, low_open=True)
    _check(cfg, "optim.gamma", float, 0, 1, low_open=True)
    _check(cfg, "optim.gae_lambda", float, 0, 1)
    _check(cfg, "optim.weight_decay", float, 0)
    _check(cfg, "optim.entropy_coeff", float, 0)
    _check(cfg, "optim.loss_function", choices=LOSS_FUNCTIONS)
    _check(cfg, "optim.ppo_epochs", int, 1)
    _check(cfg, "optim.normalize_advantage", choices=(True, False))
    if cfg.optim.max_grad_norm is not None:
        _check(cfg, "optim.max_grad_norm", float, 0, low_open=True)
    mb = _check(cfg, "optim.minibatch_size", int, 1)
    if fpb % mb:
        raise ConfigError(
            f"optim.minibatch_size ({mb}) must divide collector.frames_per_batch ({fpb}): "
            "each epoch splits the collected batch into equal minibatches"
        )


def _ray_settings(cfg) -> dict:
    """``collector.ray_address`` / ``cpus_per_worker`` / ``gpus_per_worker``, defaults filled."""
    return {k: OmegaConf.select(cfg, f"collector.{k}", default=v) for k, v in RAY_DEFAULTS.items()}


def start_run(cfg: DictConfig, recipe: str, obs: str, algorithm: str = "td3"):
    """A recipe's first steps: resume, validate, device, threads, seed, run folder and logger.

    Returns ``(cfg, resumed, device, run_dir, logger)``; ``cfg`` is the resumed run's config
    when ``cfg.resume`` names a checkpoint (``resumed`` its state, else None).
    """
    cfg, resumed = resume_config(cfg)
    validate_config(cfg, obs=obs, algorithm=algorithm)
    device = resolve_device(cfg.device)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    run_dir = make_run_dir(cfg, recipe)
    return cfg, resumed, device, run_dir, make_logger(cfg, run_dir, resumed)


def crossed(every: int, before: int, now: int) -> bool:
    """Whether a multiple of ``every`` frames lies in (before, now]: time to evaluate / save."""
    return now // every > before // every


def resolve_device(name) -> torch.device:
    """``None`` / ``"auto"``: CUDA when available, else CPU; otherwise the named device."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as err:
        raise ConfigError(f"device must be null, auto, cpu or cuda[:N], got {name!r}") from err
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={name!r} was requested but CUDA is not available")
    return device


def env_kwargs(cfg: DictConfig) -> dict:
    """The :class:`EnvParams` keywords of ``cfg.env`` (its named fields plus ``env.extra``)."""
    env = OmegaConf.to_container(cfg.env, resolve=True)
    extra = env.pop("extra", None) or {}
    env.pop("num_envs", None)
    clash = set(extra) & set(env)
    if clash:
        raise ConfigError(f"env.extra repeats named env fields {sorted(clash)}; set them directly")
    return {**env, **extra}


def _problem_kwargs(cfg: DictConfig) -> dict:
    """:func:`env_kwargs` without the env's ``compile`` switch: the EnvParams fields only."""
    kw = env_kwargs(cfg)
    kw.pop("compile", None)
    return kw


def make_run_dir(cfg: DictConfig, recipe: str) -> Path:
    """``cfg.run_dir`` or ``runs/<recipe>-<YYYYmmdd-HHMMSS>``, created with its sub-folders."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(cfg.run_dir) if cfg.run_dir else Path("runs") / f"{recipe}-{stamp}"
    for sub in ("checkpoints", "plots"):
        (run_dir / sub).mkdir(parents=True, exist_ok=True)
    return run_dir


# ----------------------------------------------------------------------------------- logging
class RunLogger:
    """Fans scalars out to TorchRL loggers and keeps a history for checkpoints and plots."""

    def __init__(self, loggers: dict, history: dict | None = None):
        self.loggers = loggers  # backend name -> torchrl Logger
        self.history = history if history is not None else {}  # name -> [[step, value], ...]

    def log(self, metrics: dict, step: int) -> None:
        for name, value in metrics.items():
            value = float(value)
            self.history.setdefault(name, []).append([int(step), value])
            for logger in self.loggers.values():
                logger.log_scalar(name, value, step=step)

    def log_image(self, name: str, path: Path, step: int) -> None:
        """Images go to wandb; the PNG file on disk is the CSV backend's copy."""
        if "wandb" in self.loggers:
            import wandb

            self.loggers["wandb"].experiment.log({name: wandb.Image(str(path))}, step=step)

    def wandb_id(self) -> str | None:
        w = self.loggers.get("wandb")
        return getattr(w.experiment, "id", None) if w is not None else None

    def close(self) -> None:
        if "wandb" in self.loggers:
            self.loggers["wandb"].experiment.finish()


def make_logger(cfg: DictConfig, run_dir: Path, resume_state: dict | None = None) -> RunLogger:
    """TorchRL loggers named in ``logger.backends``; wandb offline unless ``wandb_mode=online``."""
    loggers = {}
    name = cfg.logger.exp_name or run_dir.name
    if "csv" in cfg.logger.backends:
        from torchrl.record.loggers import CSVLogger

        loggers["csv"] = CSVLogger(exp_name="csv", log_dir=str(run_dir), video_format="pt")
    if "wandb" in cfg.logger.backends and cfg.logger.wandb_mode != "disabled":
        from torchrl.record.loggers import WandbLogger

        mode = cfg.logger.wandb_mode
        if mode == "offline":  # no account, no network, never a login prompt
            os.environ["WANDB_MODE"] = "offline"
        os.environ.setdefault("WANDB_SILENT", "true")
        saved_id = (resume_state or {}).get("logger", {}).get("wandb_id")
        loggers["wandb"] = WandbLogger(
            exp_name=name,
            offline=mode == "offline",
            save_dir=str(run_dir),
            id=saved_id,
            project=cfg.logger.project,
            mode=mode,
            config=OmegaConf.to_container(cfg, resolve=True),
            log_env_packages=False,
        )
    history = (resume_state or {}).get("history")
    return RunLogger(loggers, history=dict(history) if history else None)


# ------------------------------------------------------------------------------- env and model
def make_train_env(cfg: DictConfig, spec: ModelSpec, device) -> TransformedEnv:
    """The batched training env (``env.num_envs`` envs) with the observation the model reads."""
    env = make_env(
        spec.obs,
        image_size=spec.image_size,
        image_dtype=spec.image_dtype,
        antialias=spec.antialias,
        normalize=spec.normalize,
        bearing_encoding=spec.bearing_encoding,
        batch_size=(cfg.env.num_envs,),
        device=device,
        seed=cfg.seed,
        **env_kwargs(cfg),
    )
    env.append_transform(RewardSum())  # ("next", "episode_reward") for the logs
    return env


def make_model_spec(cfg: DictConfig) -> ModelSpec:
    """The networks' spec: ``cfg.model`` (unset fields: ModelSpec defaults) plus env facts."""
    m = OmegaConf.to_container(cfg.model, resolve=True)
    p = EnvParams(**_problem_kwargs(cfg))
    return ModelSpec(**m, area_size=float(p.area_size), sensor=p.sensor, num_targets=p.num_targets)


def make_td3_loss(cfg: DictConfig, spec: ModelSpec, actor, critic) -> tuple[TD3Loss, SoftUpdate]:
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


def make_sac_loss(cfg: DictConfig, spec: ModelSpec, actor, critic) -> tuple[SACLoss, SoftUpdate]:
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


def make_ppo_loss(cfg: DictConfig, actor, value) -> tuple[ClipPPOLoss, GAE]:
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


def _worker_env(config: dict, seed: int, device: str) -> TransformedEnv:
    """A training env built in a collector worker process from a plain config dict."""
    cfg = OmegaConf.create(config)
    cfg.seed = seed
    if cfg.num_threads:  # a Ray worker starts with torch's default thread count
        torch.set_num_threads(cfg.num_threads)
    return make_train_env(cfg, make_model_spec(cfg), device)


def make_collector(cfg: DictConfig, env, policy, frames_done: int = 0):
    """Collects ``frames_per_batch`` frames per iteration until ``total_frames`` (minus done).

    ``collector.kind``: ``single`` steps ``env`` in this process (TorchRL ``Collector``);
    ``multi_sync`` runs ``collector.num_workers`` processes, each with its own batched env of
    ``env.num_envs`` envs seeded ``seed + worker``, and returns their frames together
    (``MultiSyncCollector``, the policy's weights pushed to the workers before each batch);
    ``ray`` does the same with ``num_workers`` Ray actors (TorchRL's ``RayCollector``, synchronous,
    one in-process ``Collector`` per actor, weights sent before each batch), on a local Ray
    cluster started here (``collector.ray_address: null``) or on an existing one (``auto``,
    ``ray://head:10001``), each actor reserving ``cpus_per_worker`` CPUs and
    ``gpus_per_worker`` GPUs (its env on the training device only when that is > 0, else on
    the CPU). For both, ``env`` only gives the device, and its generator does not drive
    collection; batches are (num_workers, num_envs, T).
    """
    c = cfg.collector
    kw = dict(
        frames_per_batch=c.frames_per_batch,
        total_frames=max(c.total_frames - frames_done, c.frames_per_batch),
        # A resumed run already has a trained actor: no more uniformly random warm-up.
        init_random_frames=c.init_random_frames if frames_done == 0 else 0,
        # Nothing recurrent in the policy: the env needs no InitTracker / primers.
        auto_register_policy_transforms=False,
    )
    kind = OmegaConf.select(cfg, "collector.kind", default="single")
    if kind == "single":
        return Collector(env, policy, device=env.device, **kw)
    config = OmegaConf.to_container(cfg, resolve=True)
    if kind == "ray":
        return _ray_collector(cfg, config, env.device, policy, kw)
    # Worker processes unpickle the factories: partials of a module-level function pickle.
    factories = [
        functools.partial(_worker_env, config, cfg.seed + i, str(env.device))
        for i in range(c.num_workers)
    ]
    return MultiSyncCollector(
        factories,
        policy,
        device=env.device,
        num_threads=cfg.num_threads,
        # Push the trained weights to the workers before every batch (a CPU policy's weights
        # are shared memory already; a copy on another device is not).
        update_at_each_batch=True,
        **kw,
    )


def _ray_collector(cfg: DictConfig, config: dict, device, policy, kw: dict):
    """``RayCollector`` over ``collector.num_workers`` actors; see :func:`make_collector`."""
    from torchrl.collectors.distributed import RayCollector

    c, ray = cfg.collector, _ray_settings(cfg)
    worker_device = str(device) if ray["gpus_per_worker"] > 0 else "cpu"
    factories = [
        functools.partial(_worker_env, config, cfg.seed + i, worker_device)
        for i in range(c.num_workers)
    ]
    if ray["ray_address"] is None:  # a fresh local cluster, sized so that every actor fits
        cpus = max(os.cpu_count() or 1, math.ceil(c.num_workers * ray["cpus_per_worker"]))
        init = {"address": "local", "num_cpus": cpus, "include_dashboard": False}
    else:
        init = {"address": ray["ray_address"]}
    collector = RayCollector(
        factories,
        policy,
        collector_class=Collector,
        # The single collector's keyword, for the collector inside each actor.
        collector_kwargs={"auto_register_policy_transforms": kw["auto_register_policy_transforms"]},
        ray_init_config={**init, "ignore_reinit_error": True, "log_to_driver": False},
        remote_configs={"num_cpus": ray["cpus_per_worker"], "num_gpus": ray["gpus_per_worker"]},
        sync=True,  # one batch = every actor's frames, all from the same weights
        update_after_each_batch=True,
        device=worker_device,
        storing_device=worker_device,
        frames_per_batch=kw["frames_per_batch"],
        total_frames=kw["total_frames"],
        init_random_frames=kw["init_random_frames"],
    )
    # TorchRL 0.14.1's RayCollector lacks the attribute BaseCollector.__len__ reads, so
    # bool(collector) (the recipes' ``collector or ()``) would raise AttributeError.
    if not hasattr(collector, "requested_frames_per_batch"):
        collector.requested_frames_per_batch = kw["frames_per_batch"]
    try:
        collector.update_policy_weights_()  # the actors start from the driver's weights
    except Exception as err:
        # Release the actors, the weight-sync actor and a cluster started here *now*: left to the
        # garbage collector, TorchRL's weight-sync scheme calls Ray after Ray is shut down, which
        # starts a new Ray instance and can block the process.
        collector.shutdown()
        raise RuntimeError(
            "collector.kind=ray: the Ray workers did not join the weight synchronization "
            f"({type(err).__name__}: {err}). TorchRL waits 60 s for them; on an overloaded "
            "machine start fewer workers (collector.num_workers) or leave free CPUs"
        ) from err
    return collector


def make_replay_buffer(cfg: DictConfig, device) -> TensorDictReplayBuffer:
    """Uniform replay over a LazyTensorStorage on the training device."""
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.replay_buffer.size, device=device),
        batch_size=cfg.optim.batch_size,
    )


def make_optimizers(cfg: DictConfig, loss: TD3Loss):
    o = cfg.optim
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.qvalue_network_params.flatten_keys().values())
    return (
        torch.optim.Adam(actor_params, lr=o.lr_actor, weight_decay=o.weight_decay),
        torch.optim.Adam(critic_params, lr=o.lr_critic, weight_decay=o.weight_decay),
    )


def make_sac_optimizers(cfg: DictConfig, loss: SACLoss):
    """Adam for the actor; Adam for the twin critics with ``log_alpha`` as a second group.

    Keeping the temperature in the critic optimizer lets the checkpoint's two optimizer states
    hold all three (the TD3 checkpoint format has an actor and a critic optimizer).
    """
    o = cfg.optim
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.qvalue_network_params.flatten_keys().values())
    return (
        torch.optim.Adam(actor_params, lr=o.lr_actor, weight_decay=o.weight_decay),
        torch.optim.Adam(
            [
                {"params": critic_params, "lr": o.lr_critic, "weight_decay": o.weight_decay},
                {"params": [loss.log_alpha], "lr": o.lr_alpha, "weight_decay": 0.0},
            ]
        ),
    )


def make_ppo_optimizers(cfg: DictConfig, loss: ClipPPOLoss):
    """Adam for the actor and Adam for the value net (the TD3 checkpoint's two optimizers)."""
    o = cfg.optim
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    value_params = list(loss.critic_network_params.flatten_keys().values())
    return (
        torch.optim.Adam(actor_params, lr=o.lr_actor, weight_decay=o.weight_decay),
        torch.optim.Adam(value_params, lr=o.lr_critic, weight_decay=o.weight_decay),
    )


def to_rollout(batch: TensorDictBase, obs_keys, extra=()) -> TensorDictBase:
    """A collected batch, same shape, holding only the observations, action and ``extra`` keys.

    Selecting keys drops ``log_belief`` (m x G x G floats per state, at the root and under
    ``"next"``), the truth and the env bookkeeping, so a step costs two observations.
    """
    keys = [*obs_keys, "action", *extra]
    keys += [("next", k) for k in (*obs_keys, "reward", "done", "terminated", "truncated")]
    return batch.select(*keys)


def to_transitions(batch: TensorDictBase, obs_keys) -> TensorDictBase:
    """Flatten a collected (N, T) batch to (N * T,) transitions holding only what TD3 reads."""
    return to_rollout(batch.reshape(-1), obs_keys)


def minibatches(data: TensorDictBase, size: int):
    """``data`` (flat) in a fresh random order, as consecutive minibatches of ``size``."""
    order = torch.randperm(data.shape[0], device=data.device)
    for idx in order.split(size):
        yield data[idx]


def td3_update(loss, target_updater, optim_actor, optim_critic, sample, update_actor: bool) -> dict:
    """One critic step and, every ``policy_update_delay`` calls, an actor and target step."""
    q_loss, _ = loss.value_loss(sample)
    optim_critic.zero_grad(set_to_none=True)
    q_loss.backward()
    optim_critic.step()
    out = {"train/q_loss": q_loss.detach()}
    if update_actor:
        a_loss, _ = loss.actor_loss(sample)
        optim_actor.zero_grad(set_to_none=True)
        a_loss.backward()
        optim_actor.step()
        target_updater.step()
        out["train/actor_loss"] = a_loss.detach()
    return out


def sac_update(loss, target_updater, optim_actor, optim_critic, sample) -> dict:
    """One SAC step: actor, twin critics and temperature from one sample, then the targets.

    ``optim_critic`` also holds ``log_alpha`` (its own param group): the three losses touch
    disjoint parameters (the actor loss reads detached critics), so one backward serves all.
    """
    out = loss(sample)
    total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
    optim_actor.zero_grad(set_to_none=True)
    optim_critic.zero_grad(set_to_none=True)
    total.backward()
    optim_actor.step()
    optim_critic.step()
    target_updater.step()
    return {
        "train/q_loss": out["loss_qvalue"].detach(),
        "train/actor_loss": out["loss_actor"].detach(),
        "train/alpha_loss": out["loss_alpha"].detach(),
        "train/alpha": out["alpha"].detach(),
        "train/entropy": out["entropy"].detach(),
    }


def ppo_update(loss, optim_actor, optim_critic, minibatch, max_grad_norm=None) -> dict:
    """One PPO step on a minibatch: clipped objective + entropy bonus (actor) and value loss.

    The actor and the value net share no parameter, so one backward serves both; with
    ``max_grad_norm`` each network's gradient is clipped on its own (the value loss, on returns
    of tens, would otherwise dominate a joint norm and shrink the actor's step).
    """
    out = loss(minibatch)
    total = out["loss_objective"] + out["loss_critic"]
    if "loss_entropy" in out.keys():
        total = total + out["loss_entropy"]
    optim_actor.zero_grad(set_to_none=True)
    optim_critic.zero_grad(set_to_none=True)
    total.backward()
    for optim in (optim_actor, optim_critic):
        if max_grad_norm is not None:
            params = [p for group in optim.param_groups for p in group["params"]]
            torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
        optim.step()
    return {f"train/{name}": out[key].detach() for name, key in PPO_METRICS if key in out.keys()}


# ------------------------------------------------------------------------------- evaluation
def _eval_config(cfg: DictConfig, episodes: int, seed: int, device, policy="td3", checkpoint=None):
    from activeloc.evaluate import EvalConfig

    kw = env_kwargs(cfg)
    kw.pop("reward", None)  # the harness scores final errors, whatever the training reward
    compile_ = kw.pop("compile", False)
    return EvalConfig(
        policy=policy,
        checkpoint=checkpoint,
        env=kw,  # EnvParams keywords, validated by EvalConfig
        episodes=episodes,
        seed=seed,
        device=str(device),
        compile=compile_,
    )


class Evaluator:
    """Periodic evaluation of the live actor with the evaluation harness (fixed episodes)."""

    def __init__(self, cfg: DictConfig, spec: ModelSpec, actor, device, run_dir: Path):
        from activeloc.checkpoint import DeployedActor
        from activeloc.evaluate import make_eval_env

        seed = cfg.eval.seed + TRAIN_EVAL_SEED_OFFSET
        self.env = make_eval_env(_eval_config(cfg, cfg.eval.episodes, seed, device))
        one = _eval_config(cfg, 1, seed, device)
        self.figure_env = make_eval_env(one)  # one episode kept whole, for the figure
        self.seed = seed
        self.actor = actor
        self.policy = DeployedActor(spec, actor)
        self.run_dir = run_dir
        self.figures = cfg.logger.episode_figures
        self.random_error = None

    def _run(self, policy) -> dict:
        from activeloc.evaluate import run_episodes, summarize

        self.env.set_seed(self.seed)
        return summarize(run_episodes(self.env, policy))

    @torch.no_grad()
    def __call__(self, frames: int, logger: RunLogger | None = None) -> dict:
        from activeloc.planners import make_planner

        if self.random_error is None:
            self.random_error = self._run(make_planner("random", self.env, seed=self.seed))[
                "final_error_mean"
            ]
        was_training = self.actor.training
        self.actor.eval()
        res = self._run(self.policy)
        out = {
            "eval/final_error_mean": res["final_error_mean"],
            "eval/final_error_median": res["final_error_median"],
            "eval/random_final_error_mean": self.random_error,
        }
        if self.figures:
            path = self.episode_figure(frames)
            if logger is not None and path is not None:
                logger.log_image("eval/episode", path, frames)
        self.actor.train(was_training)
        return out

    def episode_figure(self, frames: int) -> Path | None:
        """First, middle and last step of one evaluation episode (paper Fig. 2 style) as PNG."""
        try:
            from activeloc.render import save_episode_figure
        except ImportError:
            return None
        env = self.figure_env
        env.set_seed(self.seed)
        td = env.rollout(env.params.max_steps, self.policy, break_when_any_done=False)
        path = self.run_dir / "plots" / f"eval_episode_{frames:09d}.png"
        save_episode_figure(td[0], path, area_size=env.params.area_size)
        return path


def final_evaluation(
    cfg: DictConfig, checkpoint: Path, device, run_dir: Path, label: str = "td3"
) -> dict:
    """The harness on ``eval.final_episodes`` episodes for the checkpoint and each baseline.

    Identical to ``python -m activeloc.evaluate --policy td3 --checkpoint ... --seed eval.seed``
    with the training env's settings; writes ``results.json`` and ``results.md``, where the
    checkpoint's row is named ``label`` (``sac`` for the SAC recipe).
    """
    import json

    from activeloc.evaluate import evaluate

    results = {}
    for name in [label, *cfg.eval.baselines]:
        ecfg = _eval_config(
            cfg,
            cfg.eval.final_episodes,
            cfg.eval.seed,
            device,
            policy="td3" if name == label else name,  # "td3": the harness's checkpoint actor
            checkpoint=str(checkpoint) if name == label else None,
        )
        res = evaluate(ecfg)
        res.pop("config", None)
        results[name] = {k: v for k, v in res.items() if not k.endswith("_curve")} | {
            "error_curve": res["error_curve"]
        }
    (run_dir / "results.json").write_text(json.dumps(results, indent=1))
    lines = ["| policy | mean | std | median | p95 | decision ms / step |", "|---" * 6 + "|"]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['final_error_mean']:.3f} | {r['final_error_std']:.3f} | "
            f"{r['final_error_median']:.3f} | {r['final_error_p95']:.3f} | "
            f"{r['decision_ms_per_step']:.2f} |"
        )
    (run_dir / "results.md").write_text("\n".join(lines) + "\n")
    return results


def plot_history(history: dict, path: Path) -> None:
    """Training curves (episode reward, eval error vs random, losses, frames/s) as one PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = [
        ("episode reward", ["train/episode_reward"]),
        ("eval final error", ["eval/final_error_mean", "eval/random_final_error_mean"]),
        ("losses", ["train/q_loss", "train/actor_loss", "train/value_loss"]),
        ("frames / s", ["train/fps"]),
    ]
    fig = Figure(figsize=(12, 3.2))
    FigureCanvasAgg(fig)
    for ax, (title, names) in zip(fig.subplots(1, len(panels)), panels, strict=True):
        for name in names:
            pts = history.get(name)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], label=name.split("/")[-1])
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("frames", fontsize=8)
        ax.tick_params(labelsize=7)
        if any(history.get(n) for n in names):
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def finish_run(cfg, run_dir: Path, ckpt_path: Path, logger, device, progress, label="td3") -> dict:
    """A recipe's ending, after its final checkpoint: curves, final evaluation, summary."""
    plot_history(logger.history, run_dir / "plots" / "training_curves.png")
    results = {}
    if cfg.eval.final_episodes > 0:
        results = final_evaluation(cfg, ckpt_path, device, run_dir, label=label)
        print((run_dir / "results.md").read_text())
    logger.close()
    print(
        f"run folder: {run_dir}\nevaluate with: python -m activeloc.evaluate --policy td3 "
        f"--checkpoint {ckpt_path} --grid-size {cfg.env.grid_size} "
        f"--num-targets {cfg.env.num_targets} --sensor {cfg.env.sensor}"
    )
    return {
        "run_dir": str(run_dir),
        "checkpoint": str(ckpt_path),
        "results": results,
        "progress": progress,
    }


def run_or_exit(train, cfg) -> None:
    """Run a recipe's ``train(cfg)``; bad configs and checkpoints exit 2 with a one-line error."""
    import sys

    from activeloc.checkpoint import CheckpointError

    try:
        train(cfg)
    except (ConfigError, CheckpointError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
