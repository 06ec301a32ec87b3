"""benchmarks/paired_gap.py: the per-episode gap of two policies over pooled evaluation files."""

import json
import math

import pytest
from test_recipes import benchmark

PG = benchmark("paired_gap")


def _file(tmp_path, name, errors: dict):
    rows = [{"config": {"policy": p}, "final_errors": e} for p, e in errors.items()]
    path = tmp_path / name
    path.write_text(json.dumps(rows))
    return str(path)


def test_gap_pools_files_and_pairs_episodes(tmp_path, capsys):
    f1 = _file(tmp_path, "a.json", {"checkpoint": [1.0, 2.0], "greedy-local": [1.5, 2.0]})
    f2 = _file(tmp_path, "b.json", {"checkpoint": [3.0, 1.0], "greedy-local": [2.0, 2.0]})
    a = PG.policy_errors([f1, f2], "checkpoint")
    b = PG.policy_errors([f1, f2], "greedy-local")
    assert a == [1.0, 2.0, 3.0, 1.0] and b == [1.5, 2.0, 2.0, 2.0]
    g = PG.paired_gap(a, b)
    d = [-0.5, 0.0, 1.0, -1.0]  # per-episode differences
    mean = sum(d) / 4
    se = math.sqrt(sum((x - mean) ** 2 for x in d) / 3 / 4)
    assert g["gap"] == pytest.approx(mean) and g["gap_se"] == pytest.approx(se)
    assert g["ratio"] == pytest.approx(7.0 / 7.5) and g["wins_a"] == 0.5
    assert g["gap_ci95"][0] == pytest.approx(mean - 1.96 * se)
    # the planner from other files of the same episodes
    r1 = _file(tmp_path, "r1.json", {"greedy-local": [1.5, 2.0]})
    r2 = _file(tmp_path, "r2.json", {"greedy-local": [2.0, 2.0]})
    assert PG.main([f1, f2, "--reference", r1, r2]) == 0
    assert "4 episodes" in capsys.readouterr().out


def test_gap_refuses_missing_policies_and_unequal_runs(tmp_path):
    f = _file(tmp_path, "a.json", {"checkpoint": [1.0, 2.0]})
    with pytest.raises(ValueError, match="greedy-local"):
        PG.policy_errors([f], "greedy-local")
    with pytest.raises(ValueError, match="equal"):
        PG.paired_gap([1.0, 2.0], [1.0])
    old = tmp_path / "old.json"
    old.write_text(json.dumps([{"config": {"policy": "checkpoint"}, "final_error_mean": 1.0}]))
    with pytest.raises(ValueError, match="final_errors"):
        PG.policy_errors([str(old)], "checkpoint")
