"""How much Greedy-Local's error moves when its choice among near-equal headings is perturbed.

    python benchmarks/planner_sensitivity.py --sensor range --num-targets 2 \
        --target-motion brownian static --noise 0 0.02 0.05 0.1
    python benchmarks/planner_sensitivity.py --perturb heading --noise 0 3 10 30 \
        --target-motion brownian

Greedy-Local moves along the candidate heading with the largest score (the expected
information of the next measurement, summed over the targets). Here every score is multiplied
by ``1 + eps z`` before the argmax, ``z ~ N(0, 1)`` drawn per env, candidate and step from a
seeded generator, so the planner picks another heading only where a candidate scores within a
few ``eps`` of the best: a stand-in for an imitator that is nearly, not exactly, the planner.
Every ``eps`` runs the same evaluation episodes (``--episodes``, ``--seed``: the env's targets,
motion and noise draws), so the error's change from ``eps = 0`` is paired episode by episode.

``--perturb heading`` instead adds Gaussian noise of ``eps`` degrees to the heading it chose
(wrapped to (-pi, pi], as the env wraps headings): aiming a little off, where ``scores``
switches to another candidate, however far away, that scores nearly as well.

Prints, per target motion and ``eps``: the mean final error, its standard error, the paired
change from ``eps = 0`` with its standard error, and the ratio. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import math

import torch

from activeloc.env import ActiveLocalizationEnv
from activeloc.evaluate import run_episodes
from activeloc.planners import GreedyLocalPlanner
from activeloc.sensors import wrap_angle

PERTURBATIONS = ("scores", "heading")


class NoisyGreedyLocal(GreedyLocalPlanner):
    """Greedy-Local with each candidate's score multiplied by ``1 + eps z`` before the argmax
    (``perturb="scores"``), or with ``eps`` degrees of Gaussian noise added to its heading
    (``"heading"``)."""

    def __init__(self, env, eps: float, seed: int = 0, perturb: str = "scores", **kwargs):
        super().__init__(env, **kwargs)
        if not eps >= 0:
            raise ValueError(f"eps must be a number >= 0, got {eps!r}")
        if perturb not in PERTURBATIONS:
            raise ValueError(f"perturb must be one of {list(PERTURBATIONS)}, got {perturb!r}")
        self.eps, self.perturb = float(eps), perturb
        self.generator = torch.Generator().manual_seed(seed)

    def _normal(self, like: torch.Tensor) -> torch.Tensor:
        return torch.randn(like.shape, generator=self.generator).to(like.device, like.dtype)

    def choose(self, headings, score):
        if self.eps > 0 and self.perturb == "scores":
            score = score * (1.0 + self.eps * self._normal(score))
        heading = headings[score.argmax(-1)]
        if self.eps > 0 and self.perturb == "heading":
            heading = wrap_angle(heading + math.radians(self.eps) * self._normal(heading))
        return heading


def final_errors(
    env_kwargs: dict, eps: float, episodes: int, seed: int, perturb: str = "scores"
) -> torch.Tensor:
    """(episodes,) final errors (mean over the targets) of the perturbed planner."""
    env = ActiveLocalizationEnv(**env_kwargs, batch_size=(episodes,), seed=seed)
    stats = run_episodes(env, NoisyGreedyLocal(env, eps, seed=seed, perturb=perturb))
    return stats.errors[:, -1].mean(-1)


def sweep(env_kwargs: dict, noise, episodes: int, seed: int, perturb: str = "scores"):
    """One row per ``eps``; the first ``eps`` is the reference of the paired changes."""
    rows, ref = [], None
    for eps in noise:
        e = final_errors(env_kwargs, eps, episodes, seed, perturb)
        ref = e if ref is None else ref
        d = e - ref
        n = math.sqrt(e.numel())
        rows.append(
            {
                "eps": eps,
                "mean": e.mean().item(),
                "stderr": (e.std() / n).item(),
                "change": d.mean().item(),
                "change_stderr": (d.std() / n).item(),
                "ratio": (e.mean() / ref.mean()).item(),
            }
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sensor", default="range", choices=["bearing", "range"])
    ap.add_argument("--num-targets", type=int, default=2)
    ap.add_argument("--grid-size", type=int, default=64)
    ap.add_argument(
        "--target-motion", nargs="+", default=["brownian", "static"], choices=["static", "brownian"]
    )
    ap.add_argument(
        "--noise",
        type=float,
        nargs="+",
        default=[0.0, 0.02, 0.05, 0.1],
        help="eps values: relative score noise (scores), degrees (heading)",
    )
    ap.add_argument("--perturb", default="scores", choices=list(PERTURBATIONS))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    out = {}
    for motion in args.target_motion:
        kw = dict(
            num_targets=args.num_targets,
            sensor=args.sensor,
            grid_size=args.grid_size,
            target_motion=motion,
        )
        rows = sweep(kw, args.noise, args.episodes, args.seed, args.perturb)
        out[motion] = rows
        print(
            f"greedy-local, {args.perturb} perturbed, {args.sensor}, m = {args.num_targets}, "
            f"{motion}, {args.grid_size} x {args.grid_size}, {args.episodes} episodes, "
            f"seed {args.seed}"
        )
        print("| eps | final error (se) | change from eps = 0 (se) | ratio |")
        print("|---|---|---|---|")
        for r in rows:
            print(
                f"| {r['eps']:g} | {r['mean']:.3f} ({r['stderr']:.3f}) | "
                f"{r['change']:+.3f} ({r['change_stderr']:.3f}) | {r['ratio']:.3f} |",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
