"""Env throughput: env-steps/s of ActiveLocalizationEnv next to four references from the same run.

Every row of ours times the full ``env.step`` through TorchRL (move, measure, belief update,
estimate, error, reward, tensordict bookkeeping) on a random heading per env, after a reset and a
warm-up, for ``B`` batched envs, with the belief step chosen by ``--impl`` (the env's
``belief_kernel``): ``auto`` (the env's default), ``cpp`` (the C++ kernel, CPU only), ``torch``
(the torch step) or ``compile`` (``torch.compile``d kernels). The ``impl`` cell names the kernel
that ran (``env.belief_kernel``) after an arrow where it differs: ``auto->cpp``, or
``compile->torch`` where compiling failed and the env fell back to the torch step.

The references, measured interleaved with our rows:

* ``authors`` (the headline reference): the authors' per-step work for one env written in torch
  (:class:`AuthorsStep`): one atan2 / hypot field of the grid per step, then per target the exp
  likelihood, the multiply into a linear histogram, the max-normalize and the argmax.
* ``numpy``: one env in plain NumPy with a field per target (:class:`NumpyEnv`), slower.
* ``floor``: ``x.add_(1)`` in place over a tensor of the belief's size (B, m, G, G) on the same
  device: one read and one write of the belief, the least memory traffic an env step can have.
* ``copy``: ``torch.add(x, 1.0, out=y)`` into a preallocated ``y`` of the same size: the least an
  out-of-place step (a new belief from the old one, as the env's step) can do. On the CPU a
  normal store into ``y`` first reads its cache lines, so ``copy`` is slower than ``floor``
  (about 1.6x the time at B = 256, m = 4, G = 200); a kernel with streaming stores can in
  principle beat it. Of ``torch.add(..., out=y)`` and ``y.copy_(x)``, measured once at that size
  on one core of a 2-core AMD EPYC, the add was the faster (18-20 ms against 19-22 ms a pass;
  ``copy_`` is the faster one on small, cache-resident tensors).

Columns: ``steps/s`` is env-steps per second (B x steps / wall time; one env for ``authors`` and
``numpy``), ``x authors`` / ``x numpy`` are a row's steps/s over the reference's, ``/ floor`` and
``/ copy`` over the floor's and the copy's (rows on the same device, same B), ``first (s)`` the
wall time of the first step after reset, ``spread`` (max - min) / median over the repeats. Medians
over ``--repeats`` rounds, each of which runs every variant of a configuration once, so that the
ratios come from the same moments of a noisy, shared machine.

The 1-minute load average and the core count are printed at the start and at the end of the run.
After the table, the headline: for the headline case (:data:`HEADLINE`: cpu, bearing, m = 4,
B = 256, G = 200) one line per reward with the ``auto`` row's ``x authors``, ``/ floor`` and
``/ copy``. It is not printed when the load at the start or at the end exceeds the core count (a
line says so instead): under load the reference's many small ops slow down more than the env's
streaming passes, and a ratio measured at load 10 on 2 cores read 3x too high.

``--threads-list 1 2`` runs the whole table once per torch thread count, in one process.
``--kernel-sizes`` instead times ``belief_kernel="cpp"`` against ``"torch"`` on the CPU (bearing
and range, m in {2, 4}, G in {32, 64, 200}, B in {1, 8, 32, 256}), interleaved, and prints the
belief cells (B m G^2), both rates, their ratio and the smallest number of cells from which the
C++ kernel was faster at every larger size tried: where ``auto`` should switch to it.

    python benchmarks/env_throughput.py --quick                # the headline case only
    python benchmarks/env_throughput.py --quick --threads-list 1 2
    python benchmarks/env_throughput.py                        # the full grid (tens of minutes)
    python benchmarks/env_throughput.py --batch 256 --targets 4 --sensor bearing --impl cpp torch
    python benchmarks/env_throughput.py --kernel-sizes --threads 1   # about half a minute
    python benchmarks/env_throughput.py --quick --env belief_statistics=True  # an env option's cost
"""

from __future__ import annotations

import argparse
import ast
import math
import os
import platform
import statistics
import sys
import time

import numpy as np
import torch

from activeloc import ActiveLocalizationEnv

HEADLINE = {"device": "cpu", "sensor": "bearing", "m": 4, "B": 256, "G": 200}
IMPLS = ("auto", "cpp", "torch", "compile")
AREA, STEP, SIGMA = 20.0, 0.5, {"bearing": 0.2, "range": 1.0}
# --kernel-sizes: the sizes tried (every combination up to KERNEL_MAX_CELLS belief cells).
KERNEL_SIZES = {
    "sensor": ("bearing", "range"),
    "m": (2, 4),
    "G": (32, 64, 200),
    "B": (1, 8, 32, 256),
}
KERNEL_MAX_CELLS = 2**26
KERNEL_REPEATS = 3


def _load() -> float:
    """The 1-minute load average of the machine (``os.getloadavg``)."""
    return os.getloadavg()[0]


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

    def __init__(self, device, sensor, m, B, G, reward, impl, steps, seed=0, extra=None):
        self.env = ActiveLocalizationEnv(
            m,
            sensor,
            batch_size=(B,),
            device=device,
            grid_size=G,
            reward=reward,
            seed=seed,
            belief_kernel=impl,
            **(extra or {}),
        )
        self.device, self.B, self.steps = device, B, steps
        self.gen = torch.Generator(device=device).manual_seed(seed)
        start = time.perf_counter()
        self.td = self.env.reset()
        _sync(device)
        self.reset_s = time.perf_counter() - start  # one reset of the batch (not in the rates)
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

    def _pass(self):
        self.x.add_(1.0)

    def measure(self) -> float:
        _sync(self.device)
        start = time.perf_counter()
        for _ in range(self.steps):
            self._pass()
        _sync(self.device)
        return self.B * self.steps / (time.perf_counter() - start)


class Copy(Floor):
    """Out-of-place add of the belief-sized tensor into a preallocated one: one read, one write
    of a second tensor, the least an out-of-place step can do."""

    def __init__(self, device, m, B, G, steps):
        self.y = torch.zeros((B, m, G, G), device=device)
        super().__init__(device, m, B, G, steps)
        self._pass()

    def _pass(self):
        torch.add(self.x, 1.0, out=self.y)


def _impl_label(impl: str, ran: str) -> str:
    return impl if ran == impl else f"{impl}->{ran}"


def run_config(args, device, sensor, m, B, rewards, refs):
    """All variants of one (device, sensor, m, B) and the references, interleaved -> rows."""
    variants = dict(refs)
    variants[("floor", "-")] = Floor(device, m, B, args.grid, args.steps)
    variants[("copy", "-")] = Copy(device, m, B, args.grid, args.steps)
    for reward in rewards:
        for impl in args.impls:
            if impl == "cpp" and device != "cpu":
                continue  # the C++ kernel serves CPU envs only
            torch._dynamo.reset()  # compile time and recompile limits per configuration
            variants[(impl, reward)] = Ours(
                device, sensor, m, B, args.grid, reward, impl, args.steps, extra=args.env
            )
        if args.env:  # the same env without the --env options, in the same interleaved run
            variants[("empty", reward)] = Ours(
                device, sensor, m, B, args.grid, reward, "auto", args.steps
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
                G=args.grid,
                reward=reward,
                impl=(
                    _impl_label(impl, v.env.belief_kernel)
                    if isinstance(v, Ours) and impl != "empty"
                    else impl
                ),
                variant=impl,
                rate=rate,
                x_authors=rate / med[("authors", "-")],
                x_numpy=rate / med[("numpy", "belief")],
                x_floor=None if ref else rate / med[("floor", "-")],
                x_copy=None if ref else rate / med[("copy", "-")],
                first=v.first_call,
                reset=getattr(v, "reset_s", None),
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
    ("impl", 14, "{}"),
    ("rate", 9, "{:,.0f}"),
    ("x_authors", 9, "{:.1f}"),
    ("x_numpy", 8, "{:.1f}"),
    ("x_floor", 8, "{:.3f}"),
    ("x_copy", 7, "{:.3f}"),
    ("first", 9, "{:.2f}"),
    ("spread", 6, "{:.0%}"),
)
HEADER = dict(
    rate="steps/s",
    x_authors="x authors",
    x_numpy="x numpy",
    x_floor="/ floor",
    x_copy="/ copy",
    first="first (s)",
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


def _print_load(when: str, load: float):
    print(f"load at {when}: {load:.2f} (1-minute average), {os.cpu_count()} cores", flush=True)


def _is_headline(row: dict) -> bool:
    return all(row[k] == v for k, v in HEADLINE.items())


def _env_text(extra: dict) -> str:
    return " ".join(f"{k}={v!r}" for k, v in extra.items())


def _env_option(text: str) -> tuple:
    """``KEY=VALUE`` of ``--env``, the value read as a Python literal when it is one."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--env takes KEY=VALUE, got {text!r}")
    try:
        value = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        pass  # a plain string, e.g. target_motion=brownian
    return key, value


def print_env_ratios(rows: list[dict], extra: dict):
    """With ``--env``: each ``auto`` row's rate over the same case's ``empty`` row (the env
    without the options, measured interleaved in the same run), and one reset of each."""
    for r in rows:
        if r["variant"] != "auto":
            continue
        same = [
            e
            for e in rows
            if e["variant"] == "empty"
            and all(e[k] == r[k] for k in ("device", "sensor", "m", "B", "G", "reward"))
        ]
        if not same:
            continue
        e = same[0]
        print(
            f"env {_env_text(extra)} ({r['device']}, {r['sensor']}, m = {r['m']}, B = {r['B']}, "
            f"G = {r['G']}, {r['reward']} reward, {r['impl']}): {r['rate']:,.0f} env-steps/s, "
            f"{r['rate'] / e['rate']:.2f}x the empty world's {e['rate']:,.0f} in this run; "
            f"one reset of the batch {r['reset']:.3f} s against {e['reset']:.3f} s"
        )


def print_headline(rows: list[dict], loads: tuple[float, float], extra: dict | None = None):
    """The headline lines (or why there are none) from every table's rows."""
    case = ", ".join(f"{k} = {v}" if k in ("m", "B", "G") else str(v) for k, v in HEADLINE.items())
    cores = os.cpu_count() or 1
    ours = [r for r in rows if _is_headline(r) and r["variant"] == "auto"]
    if not ours:
        print(f"headline ({case}): not run (it needs that case and --impl auto)")
        return
    if extra:
        print(f"headline ({case}): not reported for an env with --env {_env_text(extra)}")
        return
    if max(loads) > cores:
        print(
            f"headline ({case}) not reported: the load was {loads[0]:.2f} at the start and "
            f"{loads[1]:.2f} at the end, above the {cores} cores; ratios measured under load "
            f"are not reported (at load 10 on 2 cores x authors read 3x too high)"
        )
        return
    for r in ours:
        print(
            f"headline ({case}, torch threads {r['threads']}), {r['reward']} reward: "
            f"{r['impl']} {r['rate']:,.0f} env-steps/s = {r['x_authors']:.1f}x authors, "
            f"{r['x_floor']:.3f} / floor, {r['x_copy']:.3f} / copy",
            flush=True,
        )


def run_tables(args) -> list[dict]:
    """The table, once per thread count; every row (with its ``threads``) in a list."""
    rows = []
    for threads in args.threads_list or [args.threads]:
        if threads:
            torch.set_num_threads(threads)
        print(f"torch threads {torch.get_num_threads()}:", flush=True)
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
                            ("numpy", "belief"): Reference(
                                NumpyEnv(m, sensor, args.grid), args.steps
                            ),
                        }
                        case = dict(device=device, sensor=sensor, m=m, B=B, G=args.grid)
                        rewards = list(args.reward)
                        if case == HEADLINE and "error" not in rewards:
                            rewards.append("error")
                        for row in run_config(args, device, sensor, m, B, rewards, refs):
                            row["threads"] = torch.get_num_threads()
                            print_row(row)
                            rows.append(row)
    return rows


# ------------------------------------------------------------------------------ --kernel-sizes
def kernel_sizes() -> list[dict]:
    """The (sensor, m, G, B) that ``--kernel-sizes`` tries, with their belief cells."""
    sizes = []
    for sensor in KERNEL_SIZES["sensor"]:
        for m in KERNEL_SIZES["m"]:
            for G in KERNEL_SIZES["G"]:
                for B in KERNEL_SIZES["B"]:
                    cells = B * m * G * G
                    if cells <= KERNEL_MAX_CELLS:
                        sizes.append(dict(sensor=sensor, m=m, G=G, B=B, cells=cells))
    return sizes


def switch_point(results: list[dict]) -> int | None:
    """The smallest ``cells`` from which ``ratio`` (cpp over torch) is > 1 at every size with at
    least as many cells; None where the C++ kernel lost at the largest size."""
    best = None
    for cells in sorted({r["cells"] for r in results}, reverse=True):
        if all(r["ratio"] > 1 for r in results if r["cells"] >= cells):
            best = cells
        else:
            break
    return best


def _kernel_steps(cells: int) -> int:
    # A few steps per repeat: more where a step is short, so that a repeat is not all jitter.
    return max(3, min(20, 2**22 // cells))


KERNEL_COLUMNS = (
    ("sensor", 7, "{}"),
    ("m", 2, "{}"),
    ("G", 4, "{}"),
    ("B", 4, "{}"),
    ("cells", 11, "{:,}"),
    ("cpp", 10, "{:,.0f}"),
    ("torch", 10, "{:,.0f}"),
    ("ratio", 9, "{:.2f}"),
)


def _kernel_line(row: dict, header: bool = False) -> str:
    cells = []
    for name, width, fmt in KERNEL_COLUMNS:
        text = ("cpp/torch" if name == "ratio" else name) if header else fmt.format(row[name])
        cells.append(text.rjust(width))
    return "  ".join(cells)


def run_kernel_sizes(args) -> list[dict]:
    """``--kernel-sizes``: the C++ kernel against the torch step per size, per thread count."""
    results = []
    for threads in args.threads_list or [args.threads]:
        if threads:
            torch.set_num_threads(threads)
        print(
            f"torch threads {torch.get_num_threads()}: env-steps/s with belief_kernel cpp and "
            f"torch, medians of {KERNEL_REPEATS} interleaved repeats, belief reward",
            flush=True,
        )
        print(_kernel_line({}, header=True), flush=True)
        table = []
        for size in kernel_sizes():
            steps = _kernel_steps(size["cells"])
            s, m, G, B = size["sensor"], size["m"], size["G"], size["B"]
            envs = {k: Ours("cpu", s, m, B, G, "belief", k, steps) for k in ("cpp", "torch")}
            rates = {k: [] for k in envs}
            for _ in range(KERNEL_REPEATS):
                for k, env in envs.items():
                    rates[k].append(env.measure())
            del envs
            row = {**size, **{k: statistics.median(v) for k, v in rates.items()}}
            row["ratio"] = row["cpp"] / row["torch"]
            row["threads"] = torch.get_num_threads()
            print(_kernel_line(row), flush=True)
            table.append(row)
        groups = [(s, [r for r in table if r["sensor"] == s]) for s in KERNEL_SIZES["sensor"]]
        for label, subset in [*groups, ("both sensors", table)]:
            point = switch_point(subset)
            where = "nowhere (slower at the largest)" if point is None else f"from {point:,} cells"
            print(f"cpp faster at every larger size tried, {label}: {where}", flush=True)
        results += table
    print("auto picks cpp at every size, wherever it serves the sensor on the CPU", flush=True)
    return results


# ---------------------------------------------------------------------------------------- CLI
def parse_args(argv=None):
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
        choices=IMPLS,
        default=["auto", "torch"],
        help="the env's belief_kernel per row: auto (its default), cpp (the C++ kernel, CPU "
        "rows only), torch (the torch step), compile (torch.compile'd kernels); default: auto "
        "torch",
    )
    ap.add_argument("--steps", type=int, help="timed env steps per repeat (default 10; --quick: 5)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds; medians reported")
    ap.add_argument("--threads", type=int, help="torch.set_num_threads (default: torch's choice)")
    ap.add_argument(
        "--threads-list",
        type=int,
        nargs="+",
        help="run everything once per torch thread count, in this process (e.g. 1 2)",
    )
    ap.add_argument("--grid", type=int, default=200, help="G (the paper's 200)")
    ap.add_argument(
        "--env",
        nargs="+",
        type=_env_option,
        default=[],
        metavar="KEY=VALUE",
        help="more keywords for every env row, e.g. belief_statistics=True, or "
        "target_motion=brownian predict=True (the headline is then not reported)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="headline only: cpu, bearing, m=4, B=256, G=200, belief and error, 5 steps "
        "unless --steps",
    )
    ap.add_argument(
        "--kernel-sizes",
        action="store_true",
        help="time belief_kernel cpp against torch over sizes instead (CPU; the other size "
        "flags do not apply)",
    )
    args = ap.parse_args(argv)
    args.env = dict(args.env)
    if args.quick:
        args.batch, args.targets, args.sensor = [256], [4], ["bearing"]
        args.device, args.reward = args.device or ["cpu"], ["belief", "error"]
        args.steps = args.steps or 5
        args.grid = HEADLINE["G"]
    args.steps = args.steps or 10
    if args.device is None:
        args.device = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    if args.batch is None:
        args.batch = [1, 16, 64, 256]
    for name in ("steps", "repeats"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be >= 1")
    if any(t < 1 for t in [args.threads or 1, *(args.threads_list or [])]):
        ap.error("thread counts must be >= 1")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    threads_before = torch.get_num_threads()
    try:
        if args.threads:
            torch.set_num_threads(args.threads)
        threads = args.threads_list or [torch.get_num_threads()]
        plan = (
            ""
            if args.kernel_sizes
            else f"G = {args.grid}, {args.steps} steps x {args.repeats} repeats, "
        )
        print(
            f"torch {torch.__version__}, numpy {np.__version__}, {platform.processor() or 'cpu'} x "
            f"{os.cpu_count()}, torch threads {', '.join(map(str, threads))}, {plan}"
            f"THP_MEM_ALLOC_ENABLE={os.environ.get('THP_MEM_ALLOC_ENABLE', 'unset')}"
            + (f", env {_env_text(args.env)}" if args.env else ""),
            flush=True,
        )
        if torch.cuda.is_available():
            print(f"cuda: {torch.cuda.get_device_name()}")
        start_load = _load()
        _print_load("start", start_load)
        if args.kernel_sizes:
            t0 = time.perf_counter()
            run_kernel_sizes(args)
            end_load = _load()
            _print_load("end", end_load)
            if max(start_load, end_load) > (os.cpu_count() or 1):
                print("the load exceeded the core count: these ratios are not to be relied on")
            print(f"wall time {time.perf_counter() - t0:.0f} s")
            return 0
        rows = run_tables(args)
        end_load = _load()
        _print_load("end", end_load)
        print_headline(rows, (start_load, end_load), args.env)
        if args.env:
            print_env_ratios(rows, args.env)
    finally:
        torch.set_num_threads(threads_before)
    return 0


if __name__ == "__main__":
    sys.exit(main())
