"""Roll out the env with uniformly random headings and print the final localization error.

python -m activeloc.demo --num-targets 4 --sensor bearing --episodes 8
"""

from __future__ import annotations

import argparse
import time

import torch

from activeloc.env import ActiveLocalizationEnv


def run(argv=None) -> torch.Tensor:
    """Run the demo with command-line arguments ``argv``; returns the final errors (episodes,)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-targets", type=int, default=4)
    parser.add_argument("--sensor", choices=("bearing", "range"), default="bearing")
    parser.add_argument("--grid-size", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=8, help="episodes, run as one batch")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args(argv)

    env = ActiveLocalizationEnv(
        num_targets=args.num_targets,
        sensor=args.sensor,
        grid_size=args.grid_size,
        batch_size=(args.episodes,),
        device=args.device,
        seed=args.seed,
    )
    torch.manual_seed(args.seed)
    start = time.perf_counter()
    td = env.rollout(env.params.max_steps, break_when_any_done=False)
    elapsed = time.perf_counter() - start
    final = td["next", "localization_error"][:, -1].mean(-1)  # (episodes,)
    steps = args.episodes * env.params.max_steps
    print(
        f"random headings, {args.sensor}, m={args.num_targets}, G={args.grid_size}, "
        f"{args.episodes} episodes on {env.device}"
    )
    print(f"final mean localization error: {final.mean():.3f} +- {final.std():.3f} (std)")
    print(f"{steps} env-steps in {elapsed:.2f} s ({steps / elapsed:.0f} env-steps/s)")
    return final


def main(argv=None) -> int:
    """The ``activeloc-demo`` / ``python -m activeloc.demo`` entry point: exit status 0."""
    run(argv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
