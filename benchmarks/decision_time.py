"""Decision time of the learned actors against their reference planner, measured in one run.

    python benchmarks/decision_time.py                   # every docs/data/learned/*_s0.json
    python benchmarks/decision_time.py --json out.json --steps 3 --repeats 3
    python benchmarks/decision_time.py --only distill_range_m8 finetune_bc_bearing_m2

The evaluation JSONs of ``learned_rows.sh`` carry each actor's decision time and, in another
process at another moment of a shared machine, the planners'. Here both decide on the same
states in the same process, interleaved: per cell, the evaluation env (100 envs, seed 0) is
rolled ``--warmup`` steps with the actor, then the actor and the reference planner
(``lookahead`` on moving bearing targets, else ``greedy-local``) each choose the headings of
the same batch ``--steps`` times per repeat, and the median over repeats of their milliseconds
per batched decision is printed with their ratio. The actor's time includes building its
observation from the beliefs (e.g. the belief statistics); the planner's is all of its
planning. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

from activeloc.evaluate import EvalConfig, load_policy, make_eval_env
from activeloc.evaluate import reference_planner as reference


def _ms(policy, td, steps: int) -> float:
    tic = time.perf_counter()
    for _ in range(steps):
        policy(td.clone())
    return 1e3 * (time.perf_counter() - tic) / steps


def measure(result: dict, episodes: int, warmup: int, steps: int, repeats: int) -> dict:
    """One cell: the actor of ``result`` (an evaluation JSON's checkpoint row) vs its planner."""
    c = result["config"]
    names = ("num_targets", "sensor", "grid_size", "max_steps", "target_motion")
    env_kw = {k: c[k] for k in names}
    env_kw["target_motion_variance"] = c["target_motion_variance"]
    cfg = EvalConfig(env=env_kw, episodes=episodes, seed=0)
    env = make_eval_env(cfg)
    actor = load_policy("checkpoint", env, c["checkpoint"])
    planner = load_policy(reference(c), env, None, seed=0)
    with torch.no_grad():
        td = env.reset()
        for _ in range(warmup):  # beliefs of a running episode, not of the reset
            td = env.step(actor(td))["next"]
        times = {"actor": [], "planner": []}
        for _ in range(repeats):  # interleaved: both see the same moments of the machine
            times["actor"].append(_ms(actor, td, steps))
            times["planner"].append(_ms(planner, td, steps))
    actor_ms = statistics.median(times["actor"])
    planner_ms = statistics.median(times["planner"])
    return {
        "checkpoint": c["checkpoint"],
        "sensor": c["sensor"],
        "num_targets": c["num_targets"],
        "target_motion": c["target_motion"],
        "planner": reference(c),
        "actor_ms": actor_ms,
        "planner_ms": planner_ms,
        "planner_over_actor": planner_ms / actor_ms,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("docs/data/learned"))
    ap.add_argument("--episodes", type=int, default=100, help="envs decided for at once")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--steps", type=int, default=3, help="timed decisions per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    ap.add_argument(
        "--only", nargs="+", default=None, metavar="EXPERIMENT", help="just these experiments"
    )
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    rows = []
    print(f"load {open('/proc/loadavg').read().split()[0]}, {args.threads} thread(s)")
    print("| experiment | m | actor ms | planner | planner ms | planner / actor |")
    print("|---|---|---|---|---|---|")
    for path in sorted(args.data.glob("*_s0.json")):
        if args.only is not None and path.stem[: -len("_s0")] not in args.only:
            continue
        text = path.read_text()
        if not text.strip():  # an evaluation still running writes its JSON at the end
            print(f"skipped (empty): {path}", file=sys.stderr)
            continue
        for result in json.loads(text):
            if result["config"]["policy"] not in ("checkpoint", "td3"):
                continue
            row = measure(result, args.episodes, args.warmup, args.steps, args.repeats)
            row["experiment"] = path.stem[: -len("_s0")]
            rows.append(row)
            print(
                f"| {row['experiment']} | {row['num_targets']} | {row['actor_ms']:.1f} "
                f"| {row['planner']} | {row['planner_ms']:.1f} "
                f"| {row['planner_over_actor']:.0f}x |",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
