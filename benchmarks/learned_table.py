"""The learned rows of the results page, from the evaluation JSONs of ``learned_rows.sh``.

    python benchmarks/learned_table.py                      # every docs/data/learned/*.json
    python benchmarks/learned_table.py --data docs/data/learned --markdown table.md

Each ``EXPERIMENT_sSEED.json`` is one ``python -m activeloc.evaluate --compare ... --json``
output: the trained actor (policy ``checkpoint``) and, for seed 0, the planners on the same 100
episodes (planners scored on the same problem in any file serve every experiment there). One row
per experiment and number of targets: the actor's mean / median / p95 (mean and spread over
seeds when there are several), the planners' means (fisher-estimate where it was scored), the
actor's mean over the reference planner's (``lookahead`` on moving bearing targets, else
``greedy-local``) and the reference's decision time over the actor's. Reads files
only; nothing is run.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections import defaultdict
from pathlib import Path

from activeloc.evaluate import reference_planner as reference  # the cell's bar

PLANNERS = ("random", "offline-fisher", "fisher-estimate", "greedy-local", "lookahead")


def problem(config: dict) -> tuple:
    """The cell a result belongs to: planners scored on it serve every experiment there."""
    return tuple(config.get(k) for k in ("sensor", "num_targets", "target_motion", "grid_size"))


def load(data: Path) -> dict:
    """(experiment, m) -> {"seeds": {seed: actor result}, "planners": {name: result}}; the
    planners are those of any file evaluated on the same problem (sensor, m, motion, grid)."""
    cells = defaultdict(lambda: {"seeds": {}, "planners": {}})
    planners = defaultdict(dict)
    for path in sorted(data.glob("*_s*.json")):
        match = re.fullmatch(r"(.+)_s(\d+)", path.stem)
        if match is None:
            continue
        exp, seed = match.group(1), int(match.group(2))
        text = path.read_text()
        if not text.strip():  # an evaluation still running writes its JSON at the end
            print(f"skipped (empty): {path}", file=sys.stderr)
            continue
        for res in json.loads(text):
            name = res["config"]["policy"]
            if name in ("checkpoint", "td3"):
                cell = cells[(exp, res["config"]["num_targets"])]
                cell["seeds"][seed] = res
                cell["problem"] = problem(res["config"])
            elif name in PLANNERS:
                planners[problem(res["config"])][name] = res
    for cell in cells.values():
        cell["planners"] = planners.get(cell.get("problem"), {})
    return cells


def _spread(values: list[float]) -> str:
    mean = statistics.fmean(values)
    if len(values) == 1:
        return f"{mean:.3f}"
    return f"{mean:.3f} ± {statistics.stdev(values):.3f}"


def _mean(planners: dict, name: str) -> str:
    return f"{planners[name]['final_error_mean']:.3f}" if name in planners else "—"


def table(cells: dict) -> str:
    head = (
        "| experiment | m | seeds | actor mean | median | p95 | random | greedy-local | lookahead"
        " | fisher-estimate | actor / reference | reference ms / actor ms |"
    )
    lines = [head, "|" + "---|" * 12]
    for (exp, m), cell in sorted(cells.items()):
        runs = [cell["seeds"][s] for s in sorted(cell["seeds"])]
        if not runs:
            continue
        mean = [r["final_error_mean"] for r in runs]
        planners = cell["planners"]
        ref_name = reference(runs[0]["config"])
        ref = planners.get(ref_name)
        ratio = speed = "—"
        if ref is not None:
            ratio = f"{statistics.fmean(mean) / ref['final_error_mean']:.2f} ({ref_name})"
            ms = statistics.fmean(r["decision_ms_per_step"] for r in runs)
            speed = f"{ref['decision_ms_per_step'] / ms:.0f}x"

        lines.append(
            f"| {exp} | {m} | {len(runs)} | {_spread(mean)} "
            f"| {_spread([r['final_error_median'] for r in runs])} "
            f"| {_spread([r['final_error_p95'] for r in runs])} "
            f"| {_mean(planners, 'random')} | {_mean(planners, 'greedy-local')} "
            f"| {_mean(planners, 'lookahead')} | {_mean(planners, 'fisher-estimate')} "
            f"| {ratio} | {speed} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("docs/data/learned"))
    ap.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    text = table(load(args.data))
    print(text, end="")
    if args.markdown:
        args.markdown.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
