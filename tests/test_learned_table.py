"""benchmarks/learned_table.py: the learned rows from evaluation JSONs (synthetic files here)."""

from __future__ import annotations

import json

import pytest
from test_recipes import benchmark


def _module():
    return benchmark("learned_table")


def _result(policy, mean, ms, m=2, motion="static", sensor="bearing"):
    config = {"policy": policy, "num_targets": m, "target_motion": motion, "sensor": sensor}
    config["grid_size"] = 64
    return {
        "config": config,
        "final_error_mean": mean,
        "final_error_median": mean / 2,
        "final_error_p95": mean * 3,
        "decision_ms_per_step": ms,
    }


def test_rows_average_the_seeds_and_compare_with_the_cell_reference(tmp_path):
    lt = _module()
    seed0 = [_result("checkpoint", 0.2, 10.0), _result("greedy-local", 0.1, 1000.0)]
    seed0.append(_result("random", 2.5, 0.1))
    (tmp_path / "distill_bearing_m2_s0.json").write_text(json.dumps(seed0))
    (tmp_path / "distill_bearing_m2_s1.json").write_text(
        json.dumps([_result("checkpoint", 0.4, 30)])
    )
    moving = [
        _result("checkpoint", 0.9, 5.0, motion="brownian"),
        _result("greedy-local", 1.2, 400.0, motion="brownian"),
        _result("lookahead", 1.0, 500.0, motion="brownian"),
        _result("fisher-estimate", 0.8, 1.0, motion="brownian"),
    ]
    (tmp_path / "distill_brownian_bearing_m2_s0.json").write_text(json.dumps(moving))
    (tmp_path / "notes.json").write_text("[]")  # not EXPERIMENT_sSEED: ignored
    # another experiment on the same problem: held against the planners of the first file
    (tmp_path / "finetune_bearing_m2_s0.json").write_text(
        json.dumps([_result("checkpoint", 0.05, 10)])
    )
    text = lt.table(lt.load(tmp_path))
    rows = {line.split(" | ")[0][2:]: line for line in text.splitlines()[2:]}
    static = rows["distill_bearing_m2"].split(" | ")
    assert static[2] == "2" and static[3].startswith("0.300 ± 0.141")
    assert static[9] == "—"  # fisher-estimate not scored on this problem
    # the speed ratio comes from the file that timed both: seed 0's 1000 ms / 10 ms
    assert static[10] == "3.00 (greedy-local)" and static[11] == "100x |"
    finetune = rows["finetune_bearing_m2"].split(" | ")
    assert finetune[10] == "0.50 (greedy-local)"
    assert finetune[11] == "~100x |"  # no planner in its file: the others' median, marked ~
    brownian = rows["distill_brownian_bearing_m2"].split(" | ")
    assert brownian[9] == "0.800"  # its column, not the reference
    assert brownian[10] == "0.90 (lookahead)"  # moving bearing targets: held against lookahead
    assert lt.main(["--data", str(tmp_path)]) == 0


def test_a_cell_without_planner_rows_has_no_ratio(tmp_path):
    lt = _module()
    (tmp_path / "x_s0.json").write_text(json.dumps([_result("checkpoint", 0.2, 10.0)]))
    line = lt.table(lt.load(tmp_path)).splitlines()[2]
    assert line.endswith("| — | — |")


@pytest.mark.parametrize(
    "motion, sensor, want",
    [
        ("static", "bearing", "greedy-local"),
        ("brownian", "range", "greedy-local"),
        ("brownian", "bearing", "lookahead"),
    ],
)
def test_reference_planner(motion, sensor, want):
    assert _module().reference({"target_motion": motion, "sensor": sensor}) == want


def test_the_speed_ratio_stays_with_the_run_that_timed_it(tmp_path):
    """A later evaluation on a faster machine times the same planner lower: each experiment's
    ratio stays the one measured beside its own actor."""
    lt = _module()
    old = [_result("checkpoint", 0.2, 10.0), _result("greedy-local", 0.1, 1000.0)]
    new = [_result("checkpoint", 0.2, 1.0), _result("greedy-local", 0.1, 50.0)]
    (tmp_path / "a_s0.json").write_text(json.dumps(old))
    (tmp_path / "b_s0.json").write_text(json.dumps(new))
    (tmp_path / "b_s1.json").write_text(json.dumps([_result("checkpoint", 0.2, 2.0), new[1]]))
    rows = {line.split(" | ")[0][2:]: line for line in lt.table(lt.load(tmp_path)).splitlines()[2:]}
    assert rows["a"].endswith("| 100x |")
    assert rows["b"].endswith("| 38x |")  # mean of 50 / 1 and 50 / 2
    (tmp_path / "c_s0.json").write_text(json.dumps([_result("checkpoint", 0.2, 5.0)]))
    rows = {line.split(" | ")[0][2:]: line for line in lt.table(lt.load(tmp_path)).splitlines()[2:]}
    assert rows["c"].endswith("| ~10x |")  # median of 1000, 50, 50 over its 5 ms
