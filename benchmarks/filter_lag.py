"""The lag floor of the paper's filter on moving targets (equally informative measurements).

    python benchmarks/filter_lag.py            # the tables' setting: variance 0.1, 50 steps
    python benchmarks/filter_lag.py --variance 0.0625 --steps 50 --samples 200000

The paper's filter has no prediction step: every measurement of an episode multiplies into the
histogram with the same weight, as if the targets stood still. Suppose each of the T + 1
measurements (the one at reset and one per step) located the target's position *at that time*
with the same isotropic Gaussian precision. The histogram's peak is then the average of the
positions the target passed through, whatever the precision, and the final error is the
distance from that average to where the target ends. This script draws the targets' paths with
the env's own motion model (:class:`activeloc.dynamics.BrownianTargets`, reflected at the
walls, started uniformly in the central square as the env starts them) and prints that
distance: a floor for the equally weighted filter that real, noisy measurements only raise. A
policy gets closer to the truth only by making its early measurements less informative than its
late ones (the rows "mean of the last k" show what weighting the end more would give).

``--range-noise SIGMA`` (default 1, the range sensor's) adds the noise of real range
measurements at their best. A range measurement has Fisher information 1 / sigma^2 along the
robot-target direction and none across it, so whatever the robot does, the T + 1 measurements'
information about one target has trace (T + 1) / sigma^2; the error covariance (its inverse) has
the least trace when that information is isotropic, 2 sigma^2 / (T + 1) I. The row "path average
+ range noise" adds that Gaussian error to the path average: the floor of the linearized
problem (Cramer-Rao, for an unbiased estimate; the first, nonlinear steps and the grid only
raise it) for any policy on this filter, per target and so for every m. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import math

import torch

from activeloc.dynamics import BrownianTargets, sample_targets

LAST_K = (1, 5, 10, 25)


NOISE_ROW = "path average + range noise (isotropic, the least)"


def lag_errors(
    variance: float,
    steps: int,
    area: float,
    samples: int,
    seed: int = 0,
    range_noise: float = 0.0,
) -> dict:
    """{estimate name: (samples,) distances to the path's end}: the path average (the
    equal-weight filter with equally precise measurements) and the means of the last k
    positions (k in :data:`LAST_K`, k <= steps + 1), over ``samples`` paths of the env's
    Brownian motion started as the env starts its targets (``target_init="central"``); with
    ``range_noise`` = sigma > 0 also :data:`NOISE_ROW`, the path average plus a Gaussian error
    of covariance ``2 sigma^2 / (steps + 1) I`` (see the module docstring)."""
    g = torch.Generator().manual_seed(seed)
    motion = BrownianTargets(variance)
    x = sample_targets((samples,), 1, area, "central", g)[:, 0]  # (N, 2)
    path = [x]
    for _ in range(steps):
        x = motion.step(x, area, generator=g)
        path.append(x)
    P = torch.stack(path)  # (T + 1, N, 2)
    rows = {"path average (the filter, equal precision)": P.mean(0)}
    if range_noise > 0:
        noise = torch.randn(P.shape[1:], generator=g) * range_noise * math.sqrt(2 / (steps + 1))
        rows[NOISE_ROW] = P.mean(0) + noise
    for k in LAST_K:
        if k <= steps + 1:
            rows[f"mean of the last {k} positions"] = P[-k:].mean(0)
    return {name: (est - P[-1]).norm(dim=-1) for name, est in rows.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variance", type=float, default=0.1, help="per-step covariance variance * I")
    ap.add_argument("--steps", type=int, default=50, help="episode length T")
    ap.add_argument("--area", type=float, default=20.0, help="side L of the area")
    ap.add_argument("--samples", type=int, default=200_000, help="target paths drawn")
    ap.add_argument(
        "--range-noise", type=float, default=1.0, help="range sigma for the noise row; 0: none"
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps < 1 or args.samples < 1:
        ap.error("--steps and --samples must be integers >= 1")
    if not (math.isfinite(args.variance) and args.variance > 0):
        ap.error(f"--variance must be a finite number > 0, got {args.variance}")
    if not (math.isfinite(args.area) and args.area > 0):
        ap.error(f"--area must be a finite number > 0, got {args.area}")
    if not (math.isfinite(args.range_noise) and args.range_noise >= 0):
        ap.error(f"--range-noise must be a finite number >= 0, got {args.range_noise}")
    errors = lag_errors(
        args.variance, args.steps, args.area, args.samples, args.seed, args.range_noise
    )
    print(f"variance {args.variance}, {args.steps} steps, L = {args.area}, {args.samples} paths")
    print(f"{'estimate':<50} {'mean':>7} {'median':>7} {'p95':>7}")
    for name, e in errors.items():
        print(f"{name:<50} {e.mean():7.3f} {e.median():7.3f} {e.quantile(0.95):7.3f}")


if __name__ == "__main__":
    main()
