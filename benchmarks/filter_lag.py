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
Nothing is asserted.
"""

from __future__ import annotations

import argparse

import torch

from activeloc.dynamics import BrownianTargets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variance", type=float, default=0.1, help="per-step covariance variance * I")
    ap.add_argument("--steps", type=int, default=50, help="episode length T")
    ap.add_argument("--area", type=float, default=20.0, help="side L of the area")
    ap.add_argument("--samples", type=int, default=200_000, help="target paths drawn")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.steps < 1 or args.samples < 1:
        raise SystemExit("--steps and --samples must be >= 1")
    g = torch.Generator().manual_seed(args.seed)
    motion = BrownianTargets(args.variance)  # validates the variance
    L = args.area
    x = L / 4 + torch.rand(args.samples, 2, generator=g) * (L / 2)  # the env's central start
    path = [x]
    for _ in range(args.steps):
        x = motion.step(x, L, generator=g)
        path.append(x)
    P = torch.stack(path)  # (T + 1, N, 2)
    final = P[-1]
    print(f"variance {args.variance}, {args.steps} steps, L = {L}, {args.samples} paths")
    print(f"{'estimate':<46} {'mean':>7} {'median':>7} {'p95':>7}")
    rows = [("path average (the filter, equal precision)", P.mean(0))]
    for k in (1, 5, 10, 25):
        if k <= args.steps + 1:
            rows.append((f"mean of the last {k} positions", P[-k:].mean(0)))
    for name, est in rows:
        e = (est - final).norm(dim=-1)
        print(f"{name:<46} {e.mean():7.3f} {e.median():7.3f} {e.quantile(0.95):7.3f}")


if __name__ == "__main__":
    main()
