"""benchmarks/forest_table.py builds the obstacle-world table from evaluation JSONs."""

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "forest_table.py"
spec = importlib.util.spec_from_file_location("forest_table", SCRIPT)
forest_table = importlib.util.module_from_spec(spec)
spec.loader.exec_module(forest_table)


def _res(policy, mean, obstacles=24, sensor="bearing", m=2):
    return {
        "config": {"policy": policy, "num_obstacles": obstacles, "sensor": sensor,
                   "num_targets": m},
        "final_error_mean": mean,
        "final_error_median": mean / 2,
        "final_error_p95": mean * 3,
        "decision_ms_per_env_step": 1.0,
    }  # fmt: skip


def test_rows_ratios_and_learned_names(tmp_path, capsys):
    planners = [_res("random", 8.0), _res("greedy-local", 1.0), _res("greedy-local", 0.5, 0)]
    (tmp_path / "planners_dense.json").write_text(json.dumps(planners))
    (tmp_path / "lookahead.json").write_text(json.dumps(_res("lookahead", 0.2)))
    learned = [_res("checkpoint", 0.4), _res("greedy-local", 9.9)]  # its planner row is ignored
    (tmp_path / "distill_x_s3.json").write_text(json.dumps(learned))
    (tmp_path / "running_s1.json").write_text("")
    assert forest_table.main(["--data", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.startswith("| dense")]
    assert [r.split(" | ")[3] for r in rows] == [
        "random", "greedy-local", "lookahead", "distill_x (seed 3)"
    ]  # fmt: skip
    assert "| 8.00x |" in rows[0] and "| 0.40x |" in rows[3]
    assert "| 1.000 / 0.500 / 3.000 |" in rows[1]
    assert any(line.startswith("| none | bearing | 2 | greedy-local") for line in out)


def test_every_row_is_also_set_against_the_best_planner_of_its_cell(tmp_path, capsys):
    # fisher-estimate is the best planner of the sparse cell, lookahead of the dense one
    rows = [_res("greedy-local", 1.0), _res("lookahead", 0.25), _res("fisher-estimate", 0.5)]
    rows += [_res("greedy-local", 0.8, 8), _res("fisher-estimate", 0.4, 8)]
    (tmp_path / "planners.json").write_text(json.dumps(rows))
    slow = {**_res("checkpoint", 0.5), "decision_ms_per_env_step": 0.01}
    (tmp_path / "forest_dense_bearing_m2_s0.json").write_text(json.dumps([slow]))
    assert forest_table.main(["--data", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    dense = {r.split(" | ")[3]: r for r in out if r.startswith("| dense")}
    sparse = {r.split(" | ")[3]: r for r in out if r.startswith("| sparse")}
    assert "| 2.00x (lookahead) |" in dense["forest_dense_bearing_m2 (seed 0)"]
    assert "| 0.010x |" in dense["forest_dense_bearing_m2 (seed 0)"]  # a hundredth of the time
    assert "| 1.00x (lookahead) |" in dense["lookahead"]
    assert "| 2.00x (fisher-estimate) |" in sparse["greedy-local"]
    assert forest_table.best_planner({"checkpoint": slow}) is None
