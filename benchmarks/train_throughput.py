"""Where a TD3 recipe's time goes: collection, buffer writes, sampling, updates, per batch.

    python benchmarks/train_throughput.py                          # both recipes, eager vs novmap
    python benchmarks/train_throughput.py --obs multimodal --batches 10 --impl eager novmap
    python benchmarks/train_throughput.py --obs image model.image_size=48   # config overrides
    python benchmarks/train_throughput.py --obs multimodal --impl eager eager@env.num_envs=16

Builds the recipe's own pieces from its config (``recipes/config_<obs>.yaml`` with the
overrides: training env, noisy actor, single collector, replay buffer, TorchRL's TD3Loss and
SoftUpdate, the optimizers and ``recipes/td3_image.py``'s ``make_update``), fills the buffer
with ``--warmup`` untimed batches, then times ``--batches`` batches of the recipe's loop, phase
by phase. ``--impl`` picks the update's levers: ``eager`` (the recipe's), ``compile``
(``torch.compile`` of the recipe's update function, compiled during the warm-up; on the CPU
with torch 2.14 / TorchRL 0.14 it recompiles at every call) or ``novmap``
(``TD3Loss(deactivate_vmap=True)``: the twin critics in a loop);
``IMPL@key=value,...`` adds config overrides to one impl alone
(``eager@optim.batch_size=256``; ``eager@num_threads=2`` runs that impl's batches on 2 torch
threads, the others on ``--threads``). Several impls are interleaved: each is built and
warmed, then their timed batches go in turn (A B A B ...) in this process, so their ratios
compare the same moments of the machine.

Prints the load average at the start and the end, and per impl its frames/s, the ratio to the
first impl and the mean milliseconds per batch of each phase with its share. Nothing is
asserted: speed is a property of the machine; run it on an idle one (``uptime``).
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from activeloc import training as T

RECIPES = Path(__file__).resolve().parent.parent / "recipes"
sys.path.insert(0, str(RECIPES))
from td3_image import make_update  # noqa: E402  (the recipe's own update)

CONFIGS = {"multimodal": "config_multimodal", "image": "config_image"}
PHASES = ("collect", "extend", "sample", "update", "other")
IMPLS = ("eager", "compile", "novmap")
# TD3Loss keywords per impl: novmap evaluates the twin critics in a loop instead of torch.vmap.
LOSS_KWARGS = {"novmap": {"deactivate_vmap": True}}


def load_cfg(obs: str, overrides=()):
    """The recipe's composed config with ``overrides`` (Hydra's command-line syntax)."""
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(CONFIGS[obs], overrides=list(overrides))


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
    over = [*overrides, f"collector.kind={kind}", *extra]
    cfg = load_cfg(obs, over)
    T.validate_config(cfg, obs=obs, algorithm="td3")
    threads = int(cfg.num_threads) if own_threads and cfg.num_threads else default_threads
    torch.set_num_threads(threads)
    torch.manual_seed(cfg.seed)
    device = torch.device("cpu")
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor, encoder, policy, critic = T.td3.make_networks(spec, device)
    loss, target_updater = T.td3.make_loss(cfg, spec, policy, critic, **LOSS_KWARGS.get(impl, {}))
    exploration = T.td3.make_exploration(cfg, spec, actor)
    optim = T.td3.make_optimizers(cfg, loss, encoder)
    update = make_update(cfg, loss, target_updater, optim, encoder, policy)
    if impl == "compile":  # torch.compile of the whole update, as TorchRL's sota scripts offer
        update = torch.compile(update)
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
                samples = T.replay_samples(buffer, n_per_batch)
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
        default=["eager", "novmap"],
        type=impl_name,
        help=f"any of {IMPLS}, each optionally with its own config overrides after '@', "
        "comma-separated: eager@env.num_envs=16 (eager@num_threads=2: that impl on 2 threads)",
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
        impls, results = args.impl, {}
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
    print(f"load at the end {os.getloadavg()[0]:.2f}")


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
