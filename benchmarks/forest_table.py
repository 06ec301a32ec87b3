"""The obstacle-world table of the results page, from evaluation JSONs (nothing is run here).

The planners, one file per forest density (``none``, ``sparse``, ``dense``), on the same 100
episodes of every cell (64 x 64 grids, max_range 8, line of sight), plus any other file of
planner results (e.g. one ``--policy lookahead --json``)::

    python -m activeloc.evaluate --compare random,fisher-estimate,greedy-local \\
        --sensor bearing,range --num-targets 2,4 --grid-size 64 --episodes 100 --seed 0 \\
        --threads 1 --forest DENSITY --env max_range=8 --env line_of_sight=true \\
        --json > docs/data/forest/planners_DENSITY.json

and the learned rows, ``OUT=docs/data/forest bash benchmarks/learned_rows.sh RECIPE EXPERIMENT
SEED`` (``EXPERIMENT_sSEED.json``, the actor scored on the same episodes). One row per density,
sensor, m and policy: mean / median / p95 of the final error, the decision time per env-step,
and the mean over Greedy-Local's and over the best planner's of the same cell (the planner with
the lowest mean there), the decision time over the best planner's.

    python benchmarks/forest_table.py [--data docs/data/forest] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

DENSITIES = {0: "none", 8: "sparse", 24: "dense"}
PLANNERS = ("random", "fisher-estimate", "greedy-local", "lookahead")


def cell(config: dict) -> tuple:
    return (config.get("num_obstacles", 0), config["sensor"], config["num_targets"])


def load(data: Path) -> dict:
    """(num_obstacles, sensor, m) -> {row name: result}."""
    cells: dict = {}
    for path in sorted(data.glob("*.json")):
        text = path.read_text()
        if not text.strip():
            print(f"skipped (empty): {path}", file=sys.stderr)
            continue
        learned = re.fullmatch(r"(.+)_s(\d+)", path.stem)
        results = json.loads(text)
        for res in results if isinstance(results, list) else [results]:
            name = res["config"]["policy"]
            if name in ("checkpoint", "td3"):
                if learned is None:
                    continue
                name = f"{learned.group(1)} (seed {learned.group(2)})"
            elif learned is not None:
                continue  # a learned file's planners repeat the planner files' cells
            cells.setdefault(cell(res["config"]), {})[name] = res
    return cells


def best_planner(rows: dict) -> str | None:
    """The name of the cell's planner with the lowest mean final error (None if it has none)."""
    planners = [p for p in PLANNERS if p in rows]
    return min(planners, key=lambda p: rows[p]["final_error_mean"]) if planners else None


def _ratio(res: dict, ref: dict | None) -> str:
    if ref is None or ref["final_error_mean"] <= 0:
        return "—"
    return f"{res['final_error_mean'] / ref['final_error_mean']:.2f}x"


def table(cells: dict) -> str:
    """One row per cell and policy; every row's mean over Greedy-Local's and over the best
    planner's of its cell (named in the column), and its decision time over the best
    planner's."""
    lines = [
        "| forest | sensor | m | policy | mean / median / p95 | x Greedy-Local | x best planner "
        "| ms / env-step | x best planner's time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(cells):
        rows = cells[key]
        best = best_planner(rows)
        ref, top = rows.get("greedy-local"), rows.get(best)
        order = [p for p in PLANNERS if p in rows] + sorted(n for n in rows if n not in PLANNERS)
        for name in order:
            res = rows[name]
            t, t_top = res["decision_ms_per_env_step"], top and top["decision_ms_per_env_step"]
            time_ratio = f"{t / t_top:.3f}x" if t_top else "—"
            vs_best = f"{_ratio(res, top)} ({best})" if top is not None else "—"
            lines.append(
                f"| {DENSITIES.get(key[0], key[0])} | {key[1]} | {key[2]} | {name} | "
                f"{res['final_error_mean']:.3f} / {res['final_error_median']:.3f} / "
                f"{res['final_error_p95']:.3f} | {_ratio(res, ref)} | {vs_best} | {t:.3f} | "
                f"{time_ratio} |"
            )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="docs/data/forest", type=Path)
    ap.add_argument("--markdown", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    out = table(load(args.data))
    if args.markdown:
        Path(args.markdown).write_text(out)
    print(out, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
