"""benchmarks/decision_time.py: an actor and its planner timed on the same states."""

from __future__ import annotations

import json

from test_checkpoint import actor_checkpoint
from test_recipes import benchmark

from activeloc.checkpoint import save_checkpoint
from activeloc.models import ModelSpec


def test_decision_time_times_the_actor_and_its_planner(tmp_path, capsys):
    spec = ModelSpec(
        obs="multimodal", sensor="bearing", num_targets=2, hidden=(16, 16), belief_stats=True
    )
    ckpt = save_checkpoint(actor_checkpoint(spec)[0], tmp_path / "last.pt")
    config = {"policy": "checkpoint", "checkpoint": str(ckpt), "num_targets": 2}
    config.update(sensor="bearing", grid_size=16, max_steps=50, target_motion="static")
    config["target_motion_variance"] = 0.1
    (tmp_path / "cell_s0.json").write_text(json.dumps([{"config": config}]))
    dt = benchmark("decision_time")
    out = tmp_path / "rows.json"
    args = ["--data", str(tmp_path), "--episodes", "4", "--warmup", "2", "--steps", "1"]
    assert dt.main([*args, "--repeats", "1", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    assert row["planner"] == "greedy-local" and row["experiment"] == "cell"
    assert row["actor_ms"] > 0 and row["planner_ms"] > 0
    assert "| cell | 2 |" in capsys.readouterr().out
    # --only: the named experiments alone (here none of the files' cells)
    assert dt.main([*args, "--repeats", "1", "--json", str(out), "--only", "other"]) == 0
    assert json.loads(out.read_text()) == []
