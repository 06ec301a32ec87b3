"""The learned rows of the results page, from the evaluation JSONs of ``learned_rows.sh``.

    python benchmarks/learned_table.py                      # every docs/data/learned/*.json
    python benchmarks/learned_table.py --data docs/data/learned --markdown table.md

Each ``EXPERIMENT_sSEED.json`` is one ``python -m activeloc.evaluate --compare ... --json``
output: the trained actor (policy ``checkpoint``) and, for seed 0, the planners on the same 100
episodes (planners scored on the same problem in any file serve every experiment there). One row
per experiment and number of targets: the actor's mean / median / p95 (mean and spread over
seeds when there are several), the planners' means (fisher-estimate where it was scored), the
actor's mean over the reference planner's (``lookahead`` on moving bearing targets, else
``greedy-local``) and the reference's decision time over the actor's, taken from the files that
timed both in one evaluation (the machines differ between sessions; ``~`` marks a ratio against
the median of the planner's timings in other files). Reads files only; nothing is run.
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
    cells = defaultdict(lambda: {"seeds": {}, "same_run": {}, "planners": {}})
    planners = defaultdict(dict)
    timings = defaultdict(lambda: defaultdict(list))  # problem -> planner -> ms in each file
    for path in sorted(data.glob("*_s*.json")):
        match = re.fullmatch(r"(.+)_s(\d+)", path.stem)
        if match is None:
            continue
        exp, seed = match.group(1), int(match.group(2))
        text = path.read_text()
        if not text.strip():  # an evaluation still running writes its JSON at the end
            print(f"skipped (empty): {path}", file=sys.stderr)
            continue
        results = json.loads(text)
        for res in results:
            name = res["config"]["policy"]
            if name in ("checkpoint", "td3"):
                cell = cells[(exp, res["config"]["num_targets"])]
                cell["seeds"][seed] = res
                cell["problem"] = problem(res["config"])
                cell["same_run"][seed] = {  # the planners this file timed beside the actor
                    r["config"]["policy"]: r
                    for r in results
                    if r["config"]["policy"] in PLANNERS
                    and problem(r["config"]) == problem(res["config"])
                }
            elif name in PLANNERS:
                planners[problem(res["config"])][name] = res
                timings[problem(res["config"])][name].append(res["decision_ms_per_step"])
    for cell in cells.values():
        cell["planners"] = planners.get(cell.get("problem"), {})
        cell["planner_ms"] = timings.get(cell.get("problem"), {})
    return cells


def speed_ratio(cell: dict, ref_name: str) -> str:
    """The reference planner's decision time over the actor's, from the evaluations that timed
    both (same run, same machine), averaged over seeds. Where no file of this experiment timed
    the reference, the median of its timings in the other files on the problem (marked ~: other
    runs, other loads, sometimes another machine)."""
    seeds = sorted(cell["seeds"])
    ratios = [
        cell["same_run"][s][ref_name]["decision_ms_per_step"]
        / cell["seeds"][s]["decision_ms_per_step"]
        for s in seeds
        if ref_name in cell["same_run"].get(s, {})
    ]
    if ratios:
        return f"{statistics.fmean(ratios):.0f}x"
    ref_ms = cell["planner_ms"].get(ref_name)
    if not ref_ms:
        return "—"
    ms = statistics.fmean(cell["seeds"][s]["decision_ms_per_step"] for s in seeds)
    return f"~{statistics.median(ref_ms) / ms:.0f}x"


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
        ratio = "—"
        if ref is not None:
            ratio = f"{statistics.fmean(mean) / ref['final_error_mean']:.2f} ({ref_name})"
        speed = speed_ratio(cell, ref_name)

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
