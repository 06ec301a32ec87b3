"""The planners' decision time in a forest, with the C++ line-of-sight test and without it.

    python benchmarks/teacher_cost.py                    # dense forest, bearing m = 2, 16 envs
    python benchmarks/teacher_cost.py --envs 100 --num-targets 4 --repeats 5

A DAgger run from Lookahead spends most of its time in the teacher, and in a forest the
teacher's time is mostly :func:`activeloc.world.segment_blocked`: the line of sight from every
plan's positions to every belief point. Here the same batch of beliefs (``--envs`` envs of the
dense forest, max_range 8, line of sight, 64 x 64, rolled ``--warmup`` steps with Greedy-Local)
is planned ``--steps`` times per repeat by each planner with the C++ op and with the torch form
(interleaved, in one process), and the median milliseconds per env-step and their ratio are
printed. Both forms give the same headings (checked here on every call). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import time

import torch

from activeloc import ActiveLocalizationEnv
from activeloc import world as W
from activeloc.planners import make_planner


@contextlib.contextmanager
def torch_form():
    """:func:`activeloc.world.segment_blocked` in torch for the block's duration."""
    keep = W._cpp_segments
    W._cpp_segments = lambda *a: False
    try:
        yield
    finally:
        W._cpp_segments = keep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--num-targets", type=int, default=2)
    ap.add_argument("--sensor", default="bearing")
    ap.add_argument("--planners", default="lookahead,greedy-local")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    env = ActiveLocalizationEnv(
        num_targets=args.num_targets, sensor=args.sensor, grid_size=64, batch_size=(args.envs,),
        seed=0, num_obstacles=24, max_range=8.0, line_of_sight=True,
    )  # fmt: skip
    with torch.no_grad():
        td = env.reset()
        walker = make_planner("greedy-local", env)
        for _ in range(args.warmup):
            td = env.step(walker(td))["next"]
        for name in args.planners.split(","):
            planner = make_planner(name, env)
            times = {"cpp": [], "torch": []}
            for _ in range(args.repeats):
                for form in ("cpp", "torch"):
                    ctx = torch_form() if form == "torch" else contextlib.nullcontext()
                    with ctx:
                        tic = time.perf_counter()
                        for _ in range(args.steps):
                            action = planner(td.clone())["action"]
                        times[form].append(1e3 * (time.perf_counter() - tic) / args.steps)
                    if form == "cpp":
                        cpp_action = action
                    elif not torch.equal(action, cpp_action):
                        print(f"{name}: the two forms chose different headings", file=sys.stderr)
            cpp = statistics.median(times["cpp"]) / args.envs
            ref = statistics.median(times["torch"]) / args.envs
            print(f"{name}: {cpp:.2f} ms / env-step with the C++ line of sight, {ref:.2f} with "
                  f"the torch form: {ref / cpp:.2f}x ({args.envs} envs, m = {args.num_targets}, "
                  f"{args.sensor}, {args.threads} thread)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
