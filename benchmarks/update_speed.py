"""Milliseconds per TD3 update: TorchRL's TD3Loss, a plain-torch reference, and ours.

    python benchmarks/update_speed.py                       # both nets, 1 and 2 threads
    python benchmarks/update_speed.py --obs multimodal --threads 1 --repeats 7 --updates 100

One update = a twin-critic step and, every ``policy_update_delay`` (2) updates, an actor step
and a soft target update, on a fixed random batch of ``--batch`` transitions, for the default
networks of ``recipes/config_multimodal.yaml`` and ``recipes/config_image.yaml`` (256 x 256
heads; the image net's small CNN at that config's ``image_size``). Variants, timed in
interleaved repeats so that the ratios compare the same moments of a shared machine:

``torchrl``   the base recipe's update: ``TD3Loss.value_loss`` / ``actor_loss``, Adam (torch's
              default foreach), ``SoftUpdate.step``.
``plain``     the reference: the same networks written as plain modules (two critic copies, no
              vmap, no tensordict), Adam, ``torch._foreach_lerp_`` targets. Written here.
``ours``      :class:`activeloc.training.td3.TD3Update` (the recipe's update), Adam as the
              recipe builds it (``optim.fused``), the gradients as ``optim.backward`` says
              (multimodal: ``analytic``, written-out matmuls; image: ``autograd``).
``ours+autograd``  multimodal only: ``ours`` with ``optim.backward=autograd`` (the update of
              every earlier run).
``ours+compile``  ``ours+autograd`` with ``optim.compile=true`` (first-call compile time printed
              apart).
``ours+shared``   image only: ``ours`` with ``model.shared_encoder=true`` (one encoder for the
              actor and the twin critics, 2 encoder passes forward and 1 backward per update)
              and the image config's ``optim.backward`` (analytic: the heads written out).
              The other image variants have an encoder per network, so autograd's update.
``ours+tanh``     with ``--tanh``: ``ours`` (image: ``ours+shared``) with ``model.activation=tanh``,
              the heads' hidden layers of every run before 2026-12-17 (TorchRL's MLP default)
              instead of the default ReLU (other networks, so its "x plain" compares it with
              the ReLU reference).

Each table ends with the update's arithmetic: its GFLOP (counted on ``plain``) and the
milliseconds they take at the rate this core reaches on a matmul of the heads' shape.

Nothing is asserted: speed is a property of the machine, and the machine is shared.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import statistics
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from omegaconf import OmegaConf
from tensordict import TensorDict

from activeloc import training as T
from activeloc.models import make_actor, make_critic
from activeloc.sensors import wrap_angle

RECIPES = Path(__file__).resolve().parent.parent / "recipes"
CONFIGS = {"multimodal": "config_multimodal.yaml", "image": "config_image.yaml"}
# Every variant but ours+shared times an encoder per network (TorchRL's path and the plain
# reference have no shared-encoder update), whatever the image config's default.
# The image nets with an encoder per network have autograd's update only (optim.backward=analytic
# covers the heads on one shared encoder, the image config's default).
SEPARATE = {"multimodal": [], "image": ["model.shared_encoder=false", "optim.backward=autograd"]}
# ours+shared: the image config's own update, one encoder for the actor and the twin critics.
SHARED = [
    "model.shared_encoder=true",
    f"optim.backward={OmegaConf.load(RECIPES / CONFIGS['image']).optim.backward}",
]


def load_cfg(obs: str, batch: int, overrides=()) -> OmegaConf:
    """The recipe's config with the batch, an encoder per network, then ``overrides``."""
    cfg = OmegaConf.load(RECIPES / CONFIGS[obs])
    over = [f"optim.batch_size={batch}", *SEPARATE[obs], *overrides]
    cfg.merge_with(OmegaConf.from_dotlist(over))
    return cfg


def random_batch(spec, batch: int) -> TensorDict:
    """A replay sample with the keys and dtypes the recipe stores (uint8 images)."""
    g = torch.Generator().manual_seed(0)

    s, m = spec.image_size, spec.num_targets
    shapes = {  # every key an actor can read (spec.obs_keys picks its own)
        "observation": (spec.observation_size(),),
        "robot_position": (2,),
        "time_left": (1,),
        "belief_stats": (6 * m,),
        "target_estimate": (m, 2),
    }
    scale = {"robot_position": spec.area_size, "target_estimate": spec.area_size}  # world units

    def obs():
        out = {}
        for key in spec.obs_keys:
            if key == "belief_image":
                shape = (batch, 1, s, s)
                out[key] = torch.randint(0, 256, shape, generator=g, dtype=torch.uint8)
            else:
                out[key] = torch.rand(batch, *shapes[key], generator=g) * scale.get(key, 1.0)
        return out

    nxt = obs()
    nxt.update(
        reward=-torch.rand(batch, 1, generator=g),
        done=torch.zeros(batch, 1, dtype=torch.bool),
        terminated=torch.zeros(batch, 1, dtype=torch.bool),
        truncated=torch.zeros(batch, 1, dtype=torch.bool),
    )
    action = (torch.rand(batch, 1, generator=g) * 2 - 1) * math.pi
    return TensorDict({**obs(), "action": action, "next": nxt}, batch_size=[batch])


def build(cfg):
    spec = T.make_model_spec(cfg)
    torch.manual_seed(0)
    actor = make_actor(spec)
    critic = make_critic(spec, actor=actor)
    loss, target_updater = T.td3.make_loss(cfg, spec, actor, critic)
    return spec, actor, critic, loss, target_updater, T.td3.make_optimizers(cfg, loss)


def torchrl_update(cfg):
    """The base commit's recipe update: TorchRL's own path (``T.td3.torchrl_update``)."""
    spec, _, _, loss, target_updater, optim = build(cfg)
    return spec, T.td3.torchrl_update(loss, target_updater, optim)


def plain_update(cfg):
    """The reference: the recipe's networks as plain modules, the TD3 update written out."""
    spec, actor, critic, *_ = build(cfg)
    o, k_pi = cfg.optim, spec.heading_scale * math.pi
    actor_net = copy.deepcopy(actor[0].module)
    critics = [copy.deepcopy(critic.module), copy.deepcopy(critic.module)]
    targets = [copy.deepcopy(m) for m in (actor_net, *critics)]
    online = [actor_net, *critics]
    critic_params = [p for c in critics for p in c.parameters()]
    opt_a = torch.optim.Adam(actor_net.parameters(), lr=o.lr_actor)
    opt_c = torch.optim.Adam(critic_params, lr=o.lr_critic)
    src = [p.data for m in online for p in m.parameters()]
    dst = [p.data for m in targets for p in m.parameters()]
    keys = spec.obs_keys

    def policy(net, obs):
        out = net(*obs)
        if spec.heading == "atan2":
            return torch.atan2(out[..., 1:], out[..., :1])
        a = k_pi * torch.tanh(out)
        return wrap_angle(a) if spec.heading_scale > 1 else a

    def update(sample, update_actor):
        obs = [sample[k] for k in keys]
        nxt = [sample["next", k] for k in keys]
        a = sample["action"]
        noise = (torch.randn_like(a) * o.policy_noise).clamp(-o.noise_clip, o.noise_clip)
        with torch.no_grad():
            na = (policy(targets[0], nxt) + noise).clamp(-k_pi, k_pi)
            nq = torch.min(targets[1](*nxt, na), targets[2](*nxt, na))
            y = sample["next", "reward"] + o.gamma * (~sample["next", "terminated"]) * nq
        q_loss = sum(F.mse_loss(c(*obs, a), y) for c in critics)
        opt_c.zero_grad(set_to_none=True)
        q_loss.backward()
        opt_c.step()
        if update_actor:
            for p in critic_params:
                p.requires_grad_(False)
            a_loss = -critics[0](*obs, policy(actor_net, obs)).mean()
            opt_a.zero_grad(set_to_none=True)
            a_loss.backward()
            opt_a.step()
            for p in critic_params:
                p.requires_grad_(True)
            with torch.no_grad():
                torch._foreach_lerp_(dst, src, 1 - o.target_update_polyak)

    return spec, update


def ours_update(cfg):
    spec, _, _, loss, _, optim = build(cfg)
    return spec, T.td3.TD3Update(cfg, spec, loss, optim)


def arithmetic_floor(update, sample, delay: int, batch: int, width: int) -> str:
    """The update's floating-point work (torch's FlopCounterMode over ``delay`` updates, so one
    actor step among them) and what it costs at this core's rate for a matmul of the heads'
    shape (batch x width x width): roughly the least time these networks' matmuls take (other
    shapes run at other rates, and only matmuls and convolutions are counted)."""
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter:
        time_updates(update, sample, delay, delay)
    flops = counter.get_total_flops() / delay
    a, b = torch.randn(batch, width), torch.randn(width, width)
    for _ in range(50):
        a @ b
    n = 400
    tic = time.perf_counter()
    for _ in range(n):
        a @ b
    rate = 2 * batch * width * width * n / (time.perf_counter() - tic)
    return (
        f"arithmetic: {flops / 1e9:.3f} GFLOP per update, {flops / rate * 1e3:.2f} ms at this "
        f"core's {rate / 1e9:.1f} GFLOP/s ({batch} x {width} x {width} matmul)"
    )


def time_updates(update, sample, n: int, delay: int) -> float:
    tic = time.perf_counter()
    for i in range(n):
        update(sample, (i + 1) % delay == 0)
    return (time.perf_counter() - tic) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--obs", nargs="+", default=["multimodal", "image"], choices=list(CONFIGS))
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--updates", type=int, default=60, help="timed updates per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-compile", action="store_true", help="skip the compiled variant")
    ap.add_argument("--tanh", action="store_true", help="add ours+tanh (model.activation=tanh)")
    args = ap.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} (1 min), torch {torch.__version__}, batch {args.batch}")

    for obs in args.obs:
        base = load_cfg(obs, args.batch, ["optim.fused=false", "optim.compile=false"])
        variants = {
            "torchrl": torchrl_update(base),
            "plain": plain_update(base),
            "ours": ours_update(load_cfg(obs, args.batch, ["optim.compile=false"])),
        }
        if obs == "multimodal":  # autograd's backward instead of the written-out one
            variants["ours+autograd"] = ours_update(
                load_cfg(obs, args.batch, ["optim.compile=false", "optim.backward=autograd"])
            )
        if obs == "image":  # one encoder for the actor and the twin critics
            variants["ours+shared"] = ours_update(
                load_cfg(obs, args.batch, ["optim.compile=false", *SHARED])
            )
        if args.tanh:
            over = ["optim.compile=false", "model.activation=tanh"]
            over += SHARED if obs == "image" else []
            variants["ours+tanh"] = ours_update(load_cfg(obs, args.batch, over))
        if not args.no_compile:
            over = ["optim.compile=true", "optim.backward=autograd"]  # compiles autograd's
            variants["ours+compile"] = ours_update(load_cfg(obs, args.batch, over))
        delay = base.optim.policy_update_delay
        sample = random_batch(variants["torchrl"][0], args.batch)
        for threads in args.threads:
            torch.set_num_threads(threads)
            first = {}
            for name, (_, update) in variants.items():  # warm-up (and compile) outside the timing
                tic = time.perf_counter()
                time_updates(update, sample, 2 * delay, delay)
                first[name] = time.perf_counter() - tic
            times = {name: [] for name in variants}
            for _ in range(args.repeats):
                for name, (_, update) in variants.items():
                    times[name].append(time_updates(update, sample, args.updates, delay))
            med = {name: statistics.median(t) for name, t in times.items()}
            print(f"\n{obs}, {threads} thread(s), load {os.getloadavg()[0]:.2f}")
            print(f"{'variant':<14}{'ms/update':>10}{'x plain':>9}{'spread':>8}{'warm-up s':>11}")
            for name, t in times.items():
                spread = (max(t) - min(t)) / med[name]
                print(
                    f"{name:<14}{med[name]:>10.2f}{med[name] / med['plain']:>9.2f}"
                    f"{spread:>8.0%}{first[name]:>11.2f}"
                )
            print(f"torchrl / ours: {med['torchrl'] / med['ours']:.2f}x")
            if "ours+autograd" in med:
                print(f"ours+autograd / ours: {med['ours+autograd'] / med['ours']:.2f}x")
            width = base.model.hidden[0]
            print(arithmetic_floor(variants["plain"][1], sample, delay, args.batch, width))
            if "ours+tanh" in med:
                relu = "ours+shared" if obs == "image" else "ours"
                print(f"ours+tanh / {relu}: {med['ours+tanh'] / med[relu]:.2f}x")
            if "ours+shared" in med:
                print(
                    f"torchrl / ours+shared: {med['torchrl'] / med['ours+shared']:.2f}x, "
                    f"ours / ours+shared: {med['ours'] / med['ours+shared']:.2f}x"
                )


if __name__ == "__main__":
    main()
