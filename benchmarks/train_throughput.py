"""Where a TD3 recipe's time goes: collector, transition selection + buffer, sampling, updates.

    python benchmarks/train_throughput.py                          # both recipes, 6 timed batches
    python benchmarks/train_throughput.py --obs multimodal --batches 10 --impl torchrl ours
    python benchmarks/train_throughput.py --obs image model.image_size=48   # config overrides
    python benchmarks/train_throughput.py --obs image --impl torchrl ours+shared \
        --collector single multi_async                  # + collection on a second core
    python benchmarks/train_throughput.py --obs multimodal --impl base ours --batches 8
    python benchmarks/train_throughput.py --obs multimodal --impl ours ours@env.num_envs=32

Builds the recipe's own pieces from ``recipes/config_<obs>.yaml`` (training env, noisy actor,
single collector, replay buffer, TD3 loss and optimizers), fills the buffer with
``--warmup`` untimed batches, then times ``--batches`` batches of the recipe's loop, phase by
phase. ``--impl`` picks the update: ``base`` (``torchrl`` on the networks of the recipes as the
learning issue found them: tanh heads; for the image also the bare belief image and a 128-d
latent), ``torchrl`` (the base commit's ``TD3Loss`` update),
``ours`` (:class:`activeloc.training.td3.TD3Update`, Adam as ``optim.fused`` says, the
gradients as ``optim.backward`` says, the samples drawn as ``replay_buffer.sample_per_batch``
says: the recipe's defaults), ``ours+autograd`` (``optim.backward=autograd`` and one draw
per update, as every earlier run),
``ours+compile`` (``optim.compile=true``), ``ours+shared`` (image:
``model.shared_encoder=true``); ``IMPL@key=value,...`` adds overrides to one impl alone
(``ours@env.num_envs=32``; ``ours@num_threads=2`` runs that impl's batches on 2 torch threads,
every other impl on ``--threads``). ``--collector`` runs each impl with each ``collector.kind``:
``single`` (the default: the env steps in this process, between the updates) or
``multi_async`` (one worker process steps the env while this one updates, so on two cores
the collection overlaps the updates; "collect" is then the wait for the worker's batch).
Single-collector runs of several impls are interleaved: each is built and warmed, then their
timed batches go in turn (A B A B ...) in this process, so their ratios compare the same
moments of a shared machine (``--sequential``: one impl after another, as before). Worker
collectors run one impl after another (a worker keeps stepping while the other impl is
timed), so on a shared machine repeat those and compare the shares.

Prints, per impl, frames/s and its ratio to the first impl, the mean milliseconds per batch of
each phase and its share.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from activeloc import training as T
from activeloc.models import make_actor, make_critic

sys.path.insert(0, str(Path(__file__).resolve().parent))
from update_speed import CONFIGS, RECIPES, SEPARATE, SHARED  # noqa: E402

PHASES = ("collect", "extend", "sample", "update", "other")


# ``base``: the recipes as the learning issue found them, TorchRL's update (``torchrl``) on the
# networks of that time: tanh heads and, for the image, the bare belief image and a 128-d latent.
BASE = {
    "multimodal": ["model.activation=tanh"],
    "image": [
        "model.activation=tanh",
        "model.vector=false",
        "model.belief_stats=false",
        "model.latent_dim=128",
    ],
}


def make_update(impl, cfg, spec, loss, target_updater, optim):
    if impl == "torchrl":
        return T.td3.torchrl_update(loss, target_updater, optim)
    return T.td3.TD3Update(cfg, spec, loss, optim)


def batches(obs: str, impl: str, overrides, warmup: int, kind: str = "single"):
    """The recipe's loop for one impl, as a generator: the first ``next`` builds it and runs
    the ``warmup`` batches (None), every later one runs one more batch and returns its
    milliseconds per phase. Its own collector, buffer and networks, so several can be stepped
    in turn in one process (:func:`run_interleaved`)."""
    impl, _, extra = impl.partition("@")  # IMPL@key=value,key=value: this impl's overrides
    extra = list(filter(None, extra.split(",")))
    # num_threads among an impl's own overrides is its torch thread count, set before each of
    # its batches (an interleaved run switches between impls); the others keep --threads.
    own_threads = any(kv.split("=", 1)[0] == "num_threads" for kv in extra)
    default_threads = torch.get_num_threads()
    cfg = OmegaConf.load(RECIPES / CONFIGS[obs])
    over = [*SEPARATE[obs], *overrides]
    if impl == "base":
        impl, over = "torchrl", [*over, *BASE[obs]]
    over += [f"collector.kind={kind}"] + (["collector.num_workers=1"] if kind != "single" else [])
    if impl == "torchrl":  # the base commit: one buffer draw per update
        over += ["optim.fused=false", "optim.compile=false", "replay_buffer.sample_per_batch=false"]
    elif impl == "ours+autograd":  # the update and sampling of every earlier run
        over += [
            "optim.compile=false",
            "optim.backward=autograd",
            "replay_buffer.sample_per_batch=false",
        ]
    elif impl == "ours+compile":
        over += ["optim.compile=true", "optim.backward=autograd"]
    elif impl == "ours+shared":
        over += ["optim.compile=false", *SHARED]
    else:
        over += ["optim.compile=false"]
    over += extra  # this impl's own overrides go last
    cfg.merge_with(OmegaConf.from_dotlist(over))
    T.validate_config(cfg, obs=obs, algorithm="td3")
    threads = int(cfg.num_threads) if own_threads and cfg.num_threads else default_threads
    torch.set_num_threads(threads)
    torch.manual_seed(cfg.seed)
    device = torch.device("cpu")
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_actor(spec, device)
    critic = make_critic(spec, device, actor=actor)
    loss, target_updater = T.td3.make_loss(cfg, spec, actor, critic)
    exploration = T.td3.make_exploration(cfg, spec, actor)
    optim = T.td3.make_optimizers(cfg, loss)
    update = make_update(impl, cfg, spec, loss, target_updater, optim)
    fpb = cfg.collector.frames_per_batch
    cfg.collector.total_frames = fpb * 10_000  # more than any run asks for
    cfg.collector.init_random_frames = fpb * warmup
    collector = T.make_collector(cfg, env, exploration)
    buffer = T.make_replay_buffer(cfg, device)
    n_updates, n_per_batch = 0, max(1, round(cfg.optim.utd_ratio * fpb))
    it = iter(collector)
    try:
        for i in itertools.count():
            if i == warmup:
                yield None  # built and warm
            torch.set_num_threads(threads)
            tic = time.perf_counter()
            batch = next(it)
            t_collect = time.perf_counter()
            exploration[1].step(batch.numel())
            buffer.extend(T.to_transitions(batch, spec.obs_keys))
            t_extend = time.perf_counter()
            t_sample = t_update = 0.0
            losses = []
            if i >= warmup - 1:  # the last warm-up batch compiles / warms the update, untimed
                samples = T.replay_samples(cfg, buffer, n_per_batch)
                while True:
                    a = time.perf_counter()
                    sample = next(samples, None)
                    b = time.perf_counter()
                    if sample is None:
                        break
                    n_updates += 1
                    losses.append(update(sample, n_updates % cfg.optim.policy_update_delay == 0))
                    t_sample += b - a
                    t_update += time.perf_counter() - b
            a = time.perf_counter()
            if losses:  # the recipe's one sync per batch: the mean loss for the logs
                torch.stack([d["train/q_loss"] for d in losses]).mean().item()
            t_other = time.perf_counter() - a
            if i >= warmup:
                spent = (t_collect - tic, t_extend - t_collect, t_sample, t_update, t_other)
                ms = dict(zip(PHASES, (1e3 * t for t in spent), strict=True))
                yield {
                    "ms": ms,
                    "frames": fpb,
                    "updates_per_batch": n_per_batch,
                    "threads": torch.get_num_threads(),
                }
    finally:
        collector.shutdown()


def summary(timed: list[dict]) -> dict:
    """Mean milliseconds per phase and frames/s over the timed batches of one impl."""
    ms = {k: sum(t["ms"][k] for t in timed) / len(timed) for k in PHASES}
    total = sum(ms.values())
    return {
        "ms": ms,
        "share": {k: v / total for k, v in ms.items()},
        "fps": timed[0]["frames"] / total * 1e3,
        "updates_per_batch": timed[0]["updates_per_batch"],
        "threads": timed[0]["threads"],
    }


def run(obs: str, impl: str, overrides, n_batches: int, warmup: int, kind: str = "single"):
    """``n_batches`` timed batches of one impl alone -> :func:`summary`."""
    gen = batches(obs, impl, overrides, warmup, kind)
    next(gen)
    timed = [next(gen) for _ in range(n_batches)]
    gen.close()
    return summary(timed)


def run_interleaved(obs: str, impls, overrides, n_batches: int, warmup: int) -> dict:
    """Every impl built and warmed, then their timed batches in turn (A B C A B C ...), one
    process, single collectors: the ratios compare the same moments of a shared machine."""
    gens, threads = {}, torch.get_num_threads()  # each impl starts from the caller's count
    for impl in impls:
        torch.set_num_threads(threads)
        gens[impl] = batches(obs, impl, overrides, warmup)
        next(gens[impl])
    timed = {impl: [] for impl in impls}
    for _ in range(n_batches):
        for impl, gen in gens.items():
            timed[impl].append(next(gen))
    for gen in gens.values():
        gen.close()
    torch.set_num_threads(threads)
    return {impl: summary(t) for impl, t in timed.items()}


IMPLS = ("base", "torchrl", "ours", "ours+autograd", "ours+compile", "ours+shared")


def impl_name(text: str) -> str:
    """argparse type of ``--impl``: a known impl, optionally ``@key=value,...``."""
    name, at, extra = text.partition("@")
    if name not in IMPLS or (at and not all("=" in kv for kv in extra.split(","))):
        raise argparse.ArgumentTypeError(f"{text!r}: use one of {IMPLS}, optionally @key=value,...")
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--obs", nargs="+", default=["multimodal", "image"], choices=list(CONFIGS))
    ap.add_argument(
        "--impl",
        nargs="+",
        default=["torchrl", "ours"],
        type=impl_name,
        help=f"any of {IMPLS}, each optionally with its own config overrides after '@', "
        "comma-separated: ours@env.num_envs=32 (ours@num_threads=2: that impl on 2 threads)",
    )
    ap.add_argument(
        "--collector",
        nargs="+",
        default=["single"],
        choices=["single", "multi_async"],
        help="collector.kind for every impl (multi_async: one worker process)",
    )
    ap.add_argument("--batches", type=int, default=6, help="timed batches per impl")
    ap.add_argument("--warmup", type=int, default=8, help="untimed batches that fill the buffer")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(
        "--sequential",
        action="store_true",
        help="single collectors too: each impl's batches in one go (default: in turn)",
    )
    ap.add_argument("overrides", nargs="*", help="config overrides, key=value")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"load {os.getloadavg()[0]:.2f}, {args.threads} thread(s), torch {torch.__version__}")
    for obs in args.obs:
        # ours+shared needs an encoder to share: the image nets only
        impls = [i for i in args.impl if not i.startswith("ours+shared") or obs == "image"]
        results = {}
        if "single" in args.collector and len(impls) > 1 and not args.sequential:
            torch.set_num_threads(args.threads)
            for impl, r in run_interleaved(
                obs, impls, args.overrides, args.batches, args.warmup
            ).items():
                results[impl] = r
                report(obs, impl, r, results)
        for impl, kind in itertools.product(impls, args.collector):
            label = impl if kind == "single" else f"{impl}/{kind}"
            if label in results:
                continue
            # A worker collector's shutdown raises this process's thread count (TorchRL gives
            # the workers' threads back), so every run starts from --threads again.
            torch.set_num_threads(args.threads)
            results[label] = run(obs, impl, args.overrides, args.batches, args.warmup, kind)
            report(obs, label, results[label], results)


def report(obs: str, label: str, r: dict, results: dict) -> None:
    """One line: frames/s, its ratio to the first impl reported, and the phases."""
    first = next(iter(results.values()))
    cells = "  ".join(f"{k} {r['ms'][k]:7.1f} ({r['share'][k]:4.0%})" for k in PHASES)
    width = max(13, *map(len, results))  # the labels seen so far (impl@overrides can be long)
    print(
        f"{obs:<10} {label:<{width}} {r['fps']:7.1f} frames/s ({r['fps'] / first['fps']:4.2f}x)"
        f"  ms/batch: {cells}"
        f"  [{r['updates_per_batch']} updates/batch; {r['threads']} thread(s); "
        f"load {os.getloadavg()[0]:.2f}]",
        flush=True,
    )


if __name__ == "__main__":
    main()
