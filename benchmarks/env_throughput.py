"""Env throughput: env-steps/s of ActiveLocalizationEnv next to three references from the same run.

Every row times the full ``env.step`` through TorchRL (move, measure, belief update, estimate,
error, reward, tensordict bookkeeping) on a random heading per env, after a reset and a warm-up,
for ``B`` batched envs. The references, measured interleaved with our rows:

* ``authors`` (the headline reference): the authors' per-step work for one env written in torch
  (:class:`AuthorsStep`): one atan2 / hypot field of the grid per step, then per target the exp
  likelihood, the multiply into a linear histogram, the max-normalize and the argmax.
* ``numpy``: one env in plain NumPy with a field per target (:class:`NumpyEnv`), slower.
* ``floor``: ``x.add_(1)`` over a tensor of the belief's size (B, m, G, G) on the same device:
  one read and one write of the belief, the least memory traffic an env step can have.

``x authors`` / ``x numpy`` are this row's env-steps/s over the reference's, ``/ floor`` over the
floor's. Medians over ``--repeats`` rounds that interleave every variant of a configuration, so
that the ratios come from the same moments of a noisy, shared machine. ``first call`` is the
wall time of the first step after reset.

    python benchmarks/env_throughput.py --quick            # the headline case only
    python benchmarks/env_throughput.py                    # the full grid (tens of minutes)
    python benchmarks/env_throughput.py --batch 256 --targets 4 --sensor bearing --impl eager
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np
import torch

from activeloc import ActiveLocalizationEnv

HEADLINE = {"device": "cpu", "sensor": "bearing", "m": 4, "B": 256}
AREA, STEP, SIGMA = 20.0, 0.5, {"bearing": 0.2, "range": 1.0}


class NumpyEnv:
    """The same step for one env in plain NumPy: what a user would otherwise write."""

    def __init__(self, num_targets: int, sensor: str, grid_size: int, seed: int = 0):
        self.sensor, self.G, self.sigma = sensor, grid_size, SIGMA[sensor]
        self.rng = np.random.default_rng(seed)
        centres = ((np.arange(grid_size) + 0.5) * (AREA / grid_size)).astype(np.float32)
        self.X, self.Y = np.meshgrid(centres, centres)  # (G, G): X = column x, Y = row y
        self.targets = self.rng.uniform(AREA / 4, 3 * AREA / 4, (num_targets, 2)).astype(np.float32)
        self.robot = np.array([1.0, 1.0], np.float32)
        self.log_belief = np.zeros((num_targets, grid_size, grid_size), np.float32)

    def step(self, heading: float) -> float:
        move = STEP * np.array([math.cos(heading), math.sin(heading)], np.float32)
        p = np.clip(self.robot + move, 0.0, AREA)
        d = self.targets - p
        noise = self.sigma * self.rng.standard_normal(len(d)).astype(np.float32)
        if self.sensor == "bearing":
            z = (np.arctan2(d[:, 1], d[:, 0]) + noise + np.pi) % (2 * np.pi) - np.pi
        else:
            z = np.hypot(d[:, 0], d[:, 1]) + noise
        new = np.empty_like(self.log_belief)
        for i in range(len(z)):
            if self.sensor == "bearing":
                phi = np.arctan2(self.Y - p[1], self.X - p[0])
                r = (phi - z[i] + np.pi) % (2 * np.pi) - np.pi
            else:
                r = np.hypot(self.X - p[0], self.Y - p[1]) - z[i]
            lb = self.log_belief[i] - r * r / (2 * self.sigma**2)
            new[i] = lb - lb.max()
        est = np.empty_like(self.targets)
        for i in range(len(z)):
            row, col = divmod(int(np.argmax(new[i])), self.G)
            est[i] = ((col + 0.5) * AREA / self.G, (row + 0.5) * AREA / self.G)
        self.error = np.linalg.norm(est - self.targets, axis=1)
        img = np.exp(new).sum(axis=0)
        img /= img.max()
        self.robot, self.log_belief = p, new
        return -float(img.mean())


class AuthorsStep:
    """The authors' per-step work for one env, written in torch: the headline reference.

    Like their env: a linear-space histogram per target; per step one atan2 (bearing) or hypot
    (range) field of the grid relative to the robot, shared by the targets, then per target the
    exp likelihood of the (wrapped) residual, the multiply into the histogram, the
    max-normalize and the argmax estimate. A new episode (flat histograms) every ``max_steps``.
    """

    def __init__(self, num_targets: int, sensor: str, grid_size: int, max_steps: int = 50):
        self.sensor, self.G, self.sigma, self.max_steps = (
            sensor,
            grid_size,
            SIGMA[sensor],
            max_steps,
        )
        self.gen = torch.Generator().manual_seed(0)
        centres = (torch.arange(grid_size, dtype=torch.float32) + 0.5) * (AREA / grid_size)
        self.Y, self.X = torch.meshgrid(centres, centres, indexing="ij")  # row y, column x
        self.m = num_targets
        self._new_episode()

    def _new_episode(self):
        self.targets = torch.rand(self.m, 2, generator=self.gen) * (AREA / 2) + AREA / 4
        self.robot = torch.tensor([1.0, 1.0])
        self.hist = torch.ones(self.m, self.G, self.G)
        self.t = 0

    def step(self, heading: float):
        if self.t >= self.max_steps:
            self._new_episode()
        move = STEP * torch.tensor([math.cos(heading), math.sin(heading)])
        p = (self.robot + move).clamp(0.0, AREA)
        d = self.targets - p
        noise = self.sigma * torch.randn(self.m, generator=self.gen)
        dx, dy = self.X - p[0], self.Y - p[1]
        if self.sensor == "bearing":
            z = torch.remainder(torch.atan2(d[:, 1], d[:, 0]) + noise + math.pi, 2 * math.pi)
            z = z - math.pi
            field = torch.atan2(dy, dx)
        else:
            z = d.norm(dim=1) + noise
            field = torch.hypot(dx, dy)
        est = torch.empty(self.m, 2)
        for i in range(self.m):
            r = field - z[i]
            if self.sensor == "bearing":
                r = torch.remainder(r + math.pi, 2 * math.pi) - math.pi
            h = self.hist[i] * torch.exp(-(r * r) / (2 * self.sigma**2))
            h = h / h.max()
            self.hist[i] = h
            row, col = divmod(int(h.argmax()), self.G)
            est[i, 0], est[i, 1] = (col + 0.5) * AREA / self.G, (row + 0.5) * AREA / self.G
        self.error = (est - self.targets).norm(dim=1)
        self.robot = p
        self.t += 1


def _sync(device: str):
    if device.startswith("cuda"):
        torch.cuda.synchronize()


class Ours:
    """One ActiveLocalizationEnv stepped in a loop; each :meth:`measure` returns env-steps/s."""

    def __init__(self, device, sensor, m, B, G, reward, impl, steps, seed=0):
        self.env = ActiveLocalizationEnv(
            m,
            sensor,
            batch_size=(B,),
            device=device,
            grid_size=G,
            reward=reward,
            seed=seed,
            belief_kernel=impl,
        )
        self.device, self.B, self.steps = device, B, steps
        self.gen = torch.Generator(device=device).manual_seed(seed)
        self.td = self.env.reset()
        self.t = 0
        start = time.perf_counter()
        self._advance(1)
        _sync(device)
        self.first_call = time.perf_counter() - start
        self._advance(2)  # warm-up

    def _advance(self, n: int):
        for _ in range(n):
            if self.t >= self.env.params.max_steps:  # a fresh episode, outside the timed loop
                self.td, self.t = self.env.reset(), 0
            a = torch.rand((self.B, 1), generator=self.gen, device=self.device) * 6.2832 - 3.1416
            self.td = self.env.step(self.td.set("action", a))["next"]
            self.t += 1

    def measure(self) -> float:
        if self.t + self.steps > self.env.params.max_steps:
            self.td, self.t = self.env.reset(), 0
            self._advance(2)
        _sync(self.device)
        start = time.perf_counter()
        self._advance(self.steps)
        _sync(self.device)
        return self.B * self.steps / (time.perf_counter() - start)


class Reference:
    """A single-env reference (:class:`AuthorsStep` or :class:`NumpyEnv`) stepped in a loop."""

    def __init__(self, env, steps: int, flush_denormal: bool = False):
        self.env, self.steps, self.flush = env, steps, flush_denormal
        self.headings = np.random.default_rng(1).uniform(-math.pi, math.pi, 1000)
        self.k, self.first_call = 0, None
        self._advance(3)

    def _advance(self, n: int):
        for _ in range(n):
            self.env.step(float(self.headings[self.k % len(self.headings)]))
            self.k += 1

    def measure(self) -> float:
        # Denormals: x86 cores slow down on them, and a linear histogram is full of them; the
        # reference is timed with them flushed to zero, the faster of the two (then torch's
        # default, no flushing, is restored for the other rows).
        torch.set_flush_denormal(self.flush)
        start = time.perf_counter()
        self._advance(self.steps)
        rate = self.steps / (time.perf_counter() - start)
        torch.set_flush_denormal(False)
        return rate


class Floor:
    """In-place add over a tensor of the batched belief's size: the memory floor."""

    def __init__(self, device, m, B, G, steps):
        self.x = torch.zeros((B, m, G, G), device=device)
        self.device, self.B, self.steps = device, B, steps
        self.x.add_(1.0)
        self.first_call = None

    def measure(self) -> float:
        _sync(self.device)
        start = time.perf_counter()
        for _ in range(self.steps):
            self.x.add_(1.0)
        _sync(self.device)
        return self.B * self.steps / (time.perf_counter() - start)


def run_config(args, device, sensor, m, B, rewards, refs):
    """All variants of one (device, sensor, m, B) and the references, interleaved -> rows."""
    variants = dict(refs)
    variants[("floor", "-")] = Floor(device, m, B, args.grid, args.steps)
    for reward in rewards:
        for impl in args.impls:
            torch._dynamo.reset()  # compile time and recompile limits per configuration
            variants[(impl, reward)] = Ours(
                device, sensor, m, B, args.grid, reward, impl, args.steps
            )
    rates = {key: [] for key in variants}
    for _ in range(args.repeats):
        for key, v in variants.items():
            rates[key].append(v.measure())
    med = {key: statistics.median(r) for key, r in rates.items()}
    rows = []
    for (impl, reward), v in variants.items():
        rate = med[(impl, reward)]
        ref = impl in ("authors", "numpy")
        rows.append(
            dict(
                device="cpu" if ref else device,
                sensor=sensor,
                m=m,
                B=1 if ref else B,
                reward=reward,
                impl=impl,
                rate=rate,
                x_authors=rate / med[("authors", "-")],
                x_numpy=rate / med[("numpy", "belief")],
                x_floor=None if ref else rate / med[("floor", "-")],
                first=v.first_call,
                spread=(max(rates[(impl, reward)]) - min(rates[(impl, reward)])) / rate,
            )
        )
    return rows


COLUMNS = (
    ("device", 6, "{}"),
    ("sensor", 7, "{}"),
    ("m", 2, "{}"),
    ("B", 5, "{}"),
    ("reward", 6, "{}"),
    ("impl", 8, "{}"),
    ("rate", 9, "{:,.0f}"),
    ("x_authors", 9, "{:.1f}"),
    ("x_numpy", 8, "{:.1f}"),
    ("x_floor", 8, "{:.3f}"),
    ("first", 9, "{:.2f}"),
    ("spread", 6, "{:.0%}"),
)
HEADER = dict(
    rate="steps/s", x_authors="x authors", x_numpy="x numpy", x_floor="/ floor", first="first (s)"
)


def print_row(row: dict, header: bool = False):
    cells = []
    for name, width, fmt in COLUMNS:
        value = row.get(name)
        text = "" if value is None else (str(value) if header else fmt.format(value))
        cells.append(text.rjust(width))
    print("  ".join(cells), flush=True)


def print_header():
    print_row({name: HEADER.get(name, name) for name, _, _ in COLUMNS}, header=True)


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--batch", type=int, nargs="+", help="B values (default 1 16 64 256, +4096 cuda)"
    )
    ap.add_argument("--targets", type=int, nargs="+", default=[2, 4, 8], help="m values")
    ap.add_argument(
        "--sensor", nargs="+", default=["bearing", "range"], choices=["bearing", "range"]
    )
    ap.add_argument(
        "--reward",
        nargs="+",
        default=["belief"],
        choices=["belief", "error"],
        help="rewards for every row; the headline case always adds 'error'",
    )
    ap.add_argument(
        "--device", nargs="+", help="cpu and/or cuda (default: cpu, plus cuda if present)"
    )
    ap.add_argument(
        "--impl",
        dest="impls",
        nargs="+",
        choices=["default", "eager", "compiled"],
        help="default: the env as constructed; eager: env.eager() (the torch step); compiled: "
        "compile=True (default: all three; --quick: default and eager)",
    )
    ap.add_argument("--steps", type=int, default=10, help="timed env steps per repeat")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds; medians reported")
    ap.add_argument("--threads", type=int, help="torch.set_num_threads (default: torch's choice)")
    ap.add_argument("--grid", type=int, default=200, help="G (the paper's 200)")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="headline only: cpu, bearing, m=4, B=256, belief and error, 5 steps",
    )
    args = ap.parse_args()
    if args.quick:
        args.impls = args.impls or ["default", "eager"]
        args.batch, args.targets, args.sensor = [256], [4], ["bearing"]
        args.device, args.reward, args.steps = args.device or ["cpu"], ["belief", "error"], 5
    args.impls = args.impls or ["default", "eager", "compiled"]
    if args.device is None:
        args.device = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    if args.batch is None:
        args.batch = [1, 16, 64, 256]
    return args


def main():
    args = parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(
        f"torch {torch.__version__}, numpy {np.__version__}, {platform.processor() or 'cpu'} x "
        f"{os.cpu_count()}, torch threads {torch.get_num_threads()}, G = {args.grid}, "
        f"{args.steps} steps x {args.repeats} repeats, "
        f"THP_MEM_ALLOC_ENABLE={os.environ.get('THP_MEM_ALLOC_ENABLE', 'unset')}"
    )
    if torch.cuda.is_available():
        print(f"cuda: {torch.cuda.get_device_name()}")
    print_header()
    for device in args.device:
        batches = args.batch + ([4096] if device == "cuda" and 4096 not in args.batch else [])
        for sensor in args.sensor:
            for m in args.targets:
                for B in batches:
                    refs = {
                        ("authors", "-"): Reference(
                            AuthorsStep(m, sensor, args.grid), args.steps, True
                        ),
                        ("numpy", "belief"): Reference(NumpyEnv(m, sensor, args.grid), args.steps),
                    }
                    case = dict(device=device, sensor=sensor, m=m, B=B)
                    rewards = list(args.reward)
                    if case == HEADLINE and "error" not in rewards:
                        rewards.append("error")
                    for row in run_config(args, device, sensor, m, B, rewards, refs):
                        print_row(row)


if __name__ == "__main__":
    main()
