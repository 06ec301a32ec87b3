"""How an actor's headings differ from a planner's on the states the planner visits.

    python benchmarks/imitation_gap.py --checkpoint runs/learned/<run>/checkpoints/last.pt
    python benchmarks/imitation_gap.py --checkpoint ... --num-targets 4 --episodes 200

The env is the one the checkpoint was trained on (its config's env fields: sensor, number of
targets, grid, motion, ``env.extra``), ``--num-targets`` aside. The planner (default
greedy-local, a distilled actor's usual teacher) drives ``--episodes`` episodes (``--drive
actor``: the actor drives, on the states it visits itself); at every step the actor and the
planner both choose a heading for the same state.
Printed for each phase of the episode (``--phases 5 15``: steps 1-5, 6-15 and 16 to the end):

- the mean absolute difference of the two headings (degrees) and the share of states where
  they differ by more than 45 and 90 degrees;
- for a planner that scores its candidate headings (greedy-local's ``information``: the
  expected information of the next measurement, summed over the targets), the actor's
  relative regret: (best score - the score of the candidate nearest the actor's heading) /
  best score, mean and median. A large heading difference with a small regret means the
  planner's choice was one of several near-equal ones.

This is what the distillation loss sees (the planner's heading as the label) next to what the
planner itself optimizes. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import math

import torch
from omegaconf import OmegaConf

from activeloc.checkpoint import load_actor, load_checkpoint
from activeloc.env import ActiveLocalizationEnv
from activeloc.planners import PLANNERS, make_planner
from activeloc.training.config import problem_kwargs
from activeloc.training.distill import heading_error


def measure(env: ActiveLocalizationEnv, actor, planner, phases=(5, 15), drive="planner"):
    """Drive ``env`` with ``planner`` (``drive="actor"``: with the actor) for one episode per
    env -> one row per phase: the heading gap and (planners with ``information``) the actor's
    relative regret."""
    scored = hasattr(planner, "information")
    steps = env.params.max_steps
    bounds = [0, *phases, steps]
    if any(not isinstance(b, int) or b <= a for a, b in zip(bounds[:-1], bounds[1:], strict=True)):
        raise ValueError(
            f"phases must be increasing integers in [1, max_steps - 1 = {steps - 1}], "
            f"got {list(phases)}"
        )
    if drive not in ("planner", "actor"):
        raise ValueError(f"drive must be 'planner' or 'actor', got {drive!r}")
    gaps, regrets = [], []
    td = env.reset()
    with torch.no_grad():
        for _ in range(steps):
            ours = actor(td.clone())["action"][..., 0]
            if scored:  # the scores once: the planner's heading is its choice among them
                headings, score = planner.information(td)  # (K,), (B, K)
                theirs = planner.choose(headings, score)
                step = 2 * math.pi / headings.numel()
                nearest = torch.remainder(
                    torch.round((ours - headings[0]) / step), headings.numel()
                ).long()
                best = score.amax(-1)
                mine = score.gather(-1, nearest.unsqueeze(-1)).squeeze(-1)
                regrets.append((best - mine) / best.clamp_min(1e-12))
            else:
                theirs = planner(td.clone())["action"][..., 0]
            gaps.append(heading_error(ours, theirs))  # the distillation's own measure
            td["action"] = (theirs if drive == "planner" else ours).unsqueeze(-1)
            td = env.step(td)["next"]
    deg = torch.stack(gaps) * (180 / math.pi)  # (T, B)
    reg = torch.stack(regrets) if scored else None
    rows = []
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        d = deg[lo:hi].flatten()
        row = {
            "steps": f"{lo + 1}-{hi}",
            "mean_deg": d.mean().item(),
            "over_45": (d > 45).float().mean().item(),
            "over_90": (d > 90).float().mean().item(),
        }
        if reg is not None:
            r = reg[lo:hi].flatten()
            row.update(regret_mean=r.mean().item(), regret_median=r.median().item())
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    scored = "regret_mean" in rows[0]
    head = "| steps | mean gap (deg) | > 45 deg | > 90 deg |" + (
        " regret mean | regret median |" if scored else ""
    )
    lines = [head, "|" + "---|" * (4 + 2 * scored)]
    for r in rows:
        cells = [r["steps"], f"{r['mean_deg']:.1f}", f"{r['over_45']:.2f}", f"{r['over_90']:.2f}"]
        if scored:
            cells += [f"{r['regret_mean']:.3f}", f"{r['regret_median']:.4f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a recipe's checkpoint (its actor)")
    ap.add_argument("--planner", default="greedy-local", choices=sorted(PLANNERS))
    ap.add_argument("--num-targets", type=int, help="default: the checkpoint's")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--phases", type=int, nargs="*", default=[5, 15], help="phase ends (steps)")
    ap.add_argument(
        "--drive",
        default="planner",
        choices=["planner", "actor"],
        help="whose headings move the robot (actor: the states the actor itself visits)",
    )
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    kw = problem_kwargs(OmegaConf.create(load_checkpoint(args.checkpoint)["config"]))
    kw.pop("reward", None)  # the planner drives: the reward plays no part
    if args.num_targets is not None:
        kw["num_targets"] = args.num_targets
    env = ActiveLocalizationEnv(**kw, batch_size=(args.episodes,), seed=args.seed)
    actor = load_actor(args.checkpoint, env)
    rows = measure(env, actor, make_planner(args.planner, env), tuple(args.phases), args.drive)
    p = env.params
    print(
        f"{args.checkpoint} against {args.planner}: {p.sensor}, m = {p.num_targets}, "
        f"{p.target_motion}, {p.grid_size} x {p.grid_size}, {args.episodes} episodes, "
        f"seed {args.seed}, the {args.drive} driving"
    )
    print(table(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
