"""Where the frames come from and where they are kept: the training env, the collectors
(``collector.kind``: ``single``, ``multi_sync``, ``multi_async``, ``ray``), the replay buffer
(uniform or prioritized, one-step or n-step transitions), and the key selection that keeps the
raw beliefs out of both.
"""

from __future__ import annotations

import functools
import math
import os
import warnings

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector
from torchrl.data import (
    LazyTensorStorage,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)
from torchrl.envs import MultiStepTransform, RewardSum, Transform, TransformedEnv

from activeloc.models import ModelSpec
from activeloc.training.config import (
    env_kwargs,
    make_model_spec,
)
from activeloc.transforms import make_env

__all__ = [
    "make_train_env",
    "make_collector",
    "make_replay_buffer",
    "replay_samples",
    "update_priorities",
    "to_rollout",
    "to_transitions",
    "Transitions",
]


def make_train_env(cfg: DictConfig, spec: ModelSpec, device) -> TransformedEnv:
    """The batched training env (``env.num_envs`` envs) with the observation the model reads."""
    env = make_env(
        spec.obs,
        **spec.observation_kwargs(),
        batch_size=(cfg.env.num_envs,),
        device=device,
        seed=cfg.seed,
        **env_kwargs(cfg),
    )
    env.append_transform(RewardSum())  # ("next", "episode_reward") for the logs
    return env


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
    ``multi_async`` runs the same workers with ``MultiAsyncCollector``: each batch is one
    worker's ``frames_per_batch`` frames, (num_envs, T), and that worker starts its next batch
    before this process trains on the one it got, so collection overlaps the updates. With one
    worker on a 2-core machine the env steps on the second core while the updates run on the
    first. The worker reads the policy's weights as the updates change them (a CPU policy's
    weights are shared memory), so a batch comes from weights up to one batch old and runs are
    not bit-reproducible (off-policy recipes only, which validation enforces);
    ``ray`` does what ``multi_sync`` does with ``num_workers`` Ray actors (TorchRL's
    ``RayCollector``, synchronous, one in-process ``Collector`` per actor, weights sent before
    each batch), on a local Ray
    cluster started here (``collector.ray_address: null``) or on an existing one (``auto``,
    ``ray://head:10001``), each actor reserving ``cpus_per_worker`` CPUs and
    ``gpus_per_worker`` GPUs (its env on the training device only when that is > 0, else on
    the CPU). For the kinds with workers, ``env`` only gives the device, and its generator does
    not drive collection; ``multi_sync`` and ``ray`` batches are (num_workers, num_envs, T).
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
    kind = cfg.collector.kind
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
    cls = MultiAsyncCollector if kind == "multi_async" else MultiSyncCollector
    return cls(
        factories,
        policy,
        device=env.device,
        num_threads=cfg.num_threads,
        # Push the trained weights to the workers before every batch (a CPU policy's weights
        # are shared memory already, so an async worker reads each update as it lands; a copy
        # on another device is not).
        update_at_each_batch=True,
        **kw,
    )


def _ray_collector(cfg: DictConfig, config: dict, device, policy, kw: dict):
    """``RayCollector`` over ``collector.num_workers`` actors; see :func:`make_collector`."""
    from torchrl.collectors.distributed import RayCollector

    c = cfg.collector
    worker_device = str(device) if c.gpus_per_worker > 0 else "cpu"
    factories = [
        functools.partial(_worker_env, config, cfg.seed + i, worker_device)
        for i in range(c.num_workers)
    ]
    if c.ray_address is None:  # a fresh local cluster, sized so that every actor fits
        cpus = max(os.cpu_count() or 1, math.ceil(c.num_workers * c.cpus_per_worker))
        init = {"address": "local", "num_cpus": cpus, "include_dashboard": False}
    else:
        init = {"address": c.ray_address}
    collector = RayCollector(
        factories,
        policy,
        collector_class=Collector,
        # The single collector's keyword, for the collector inside each actor.
        collector_kwargs={"auto_register_policy_transforms": kw["auto_register_policy_transforms"]},
        ray_init_config={**init, "ignore_reinit_error": True, "log_to_driver": False},
        remote_configs={"num_cpus": c.cpus_per_worker, "num_gpus": c.gpus_per_worker},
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


class Transitions(Transform):
    """A replay buffer's write step: collected (..., T) batches in, flat transitions out.

    Each env's row of the batch is a piece of its trajectory (time last, as collectors write it).
    With ``n_steps = 1`` the rows are just flattened. With ``n_steps > 1`` TorchRL's
    :class:`~torchrl.envs.MultiStepTransform` first turns every step into an n-step transition:
    ``("next", "reward")`` becomes ``sum_{i<k} gamma^i r_{t+i}``, the ``"next"`` observation is
    the one ``k`` steps ahead, and ``steps_to_next_obs = k``, where ``k = n`` except where the
    episode ends first (then the window stops at its last step). It keeps the last ``n`` steps of
    each row between batches, so windows run across batch boundaries and each batch's last ``n``
    steps are written with the next batch.

    The bootstrap is then ``gamma^k Q(s_{t+k})``: TorchRL's ``TD0Estimator`` (the TD3 and SAC
    losses' value estimator) raises its gamma to the power ``steps_to_next_obs`` per transition,
    so the losses keep ``optim.gamma``. ``("next", "terminated")`` (and ``done``, ``truncated``)
    are taken at the window's last step (TorchRL's default keeps the first step's), so a window
    that reaches a true termination does not bootstrap, and one cut by the time limit does.
    """

    def __init__(self, n_steps: int = 1, gamma: float = 0.99):
        super().__init__()
        self.n_steps = int(n_steps)
        self.multi_step = None
        if self.n_steps > 1:
            self.multi_step = MultiStepTransform(self.n_steps, gamma, done_keys=[])

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase | None:
        if self.multi_step is None:
            return tensordict.reshape(-1)
        if tensordict.ndim < 2:
            raise ValueError(
                f"replay_buffer.n_steps={self.n_steps} needs the collected batch with its time "
                f"dimension, (envs, T) or (workers, envs, T) (see to_transitions); got a batch "
                f"of shape {tuple(tensordict.shape)}"
            )
        rows = tensordict.reshape(-1, tensordict.shape[-1])
        out = self.multi_step.inv(rows)
        return None if out is None else out.reshape(-1)


def make_replay_buffer(cfg: DictConfig, device) -> TensorDictReplayBuffer:
    """Replay over a LazyTensorStorage on the training device, written through
    :class:`Transitions` (``replay_buffer.n_steps``, default 1).

    ``replay_buffer.prioritized: true`` gives TorchRL's ``TensorDictPrioritizedReplayBuffer``
    (proportional, ``alpha``, importance weights with a fixed ``beta``): new transitions get the
    largest priority so far, samples carry ``priority_weight``, which the TD3 and SAC losses
    apply to their critic loss by themselves, and :func:`update_priorities` writes the sampled
    TD errors back after each update.
    """
    rb = cfg.replay_buffer
    kw = dict(
        storage=LazyTensorStorage(cfg.replay_buffer.size, device=device),
        batch_size=cfg.optim.batch_size,
        transform=Transitions(rb.n_steps, cfg.optim.gamma),
    )
    if rb.prioritized:
        return TensorDictPrioritizedReplayBuffer(
            alpha=rb.alpha, beta=rb.beta, priority_key="td_error", **kw
        )
    return TensorDictReplayBuffer(**kw)


def replay_samples(buffer, num_updates: int):
    """The ``num_updates`` samples of one collected batch's updates, one at a time.

    A uniform buffer draws them all in one ``sample`` of ``num_updates x batch_size``
    transitions and yields its consecutive slices: TorchRL's uniform sampler draws indices with
    replacement and nothing is written between the updates, so the slices are distributed as
    ``num_updates`` separate draws, for one index draw and one gather instead of
    ``num_updates``. A prioritized buffer draws each sample after the previous update's
    priorities are written.
    """
    if isinstance(buffer, TensorDictPrioritizedReplayBuffer):
        for _ in range(num_updates):
            yield buffer.sample()
        return
    size = buffer.batch_size
    with warnings.catch_warnings():  # the constructor's batch_size stays for buffer.sample()
        warnings.filterwarnings("ignore", message="Got conflicting batch_sizes")
        batch = buffer.sample(batch_size=num_updates * size)
    yield from batch.split(size)


def update_priorities(buffer, sample: TensorDictBase, abs_td_error: torch.Tensor) -> None:
    """Set the priorities of a sampled batch to its TD errors ``|Q - target|``; a no-op for a
    uniform buffer, so a recipe calls it unconditionally.

    ``abs_td_error`` is (N,) or (num_critics, N) (the larger critic's error is kept).
    ``TD3Loss.value_loss`` reports the *squared* error per critic as ``metadata["td_error"]``:
    pass its square root. ``SACLoss`` writes ``|Q - target|`` (max over critics) into the
    sample as ``"td_error"``.
    """
    if not isinstance(buffer, TensorDictPrioritizedReplayBuffer):
        return
    err = abs_td_error.detach()
    if err.ndim > 1:
        err = err.amax(0)
    buffer.update_priority(sample.get("index"), err)


def to_rollout(batch: TensorDictBase, obs_keys, extra=()) -> TensorDictBase:
    """A collected batch, same shape, holding only the observations, action and ``extra`` keys.

    Selecting keys drops ``log_belief`` (m x G x G floats per state, at the root and under
    ``"next"``), the truth and the env bookkeeping, so a step costs two observations.
    """
    keys = [*obs_keys, "action", *extra]
    keys += [("next", k) for k in (*obs_keys, "reward", "done", "terminated", "truncated")]
    return batch.select(*keys)


def to_transitions(batch: TensorDictBase, obs_keys) -> TensorDictBase:
    """A collected (..., T) batch with only what the off-policy losses read, for
    ``buffer.extend``: the buffer of :func:`make_replay_buffer` flattens it into transitions
    (n-step ones with ``replay_buffer.n_steps > 1``), so the time dimension is kept here."""
    return to_rollout(batch, obs_keys)
