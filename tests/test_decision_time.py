"""benchmarks/decision_time.py: an actor and its planner timed on the same states."""

from __future__ import annotations

import importlib.util
import json

import torch
from test_recipes import ROOT


def test_decision_time_times_the_actor_and_its_planner(tmp_path, capsys):
    from activeloc.checkpoint import FORMAT, VERSION, save_checkpoint
    from activeloc.models import ModelSpec, make_actor

    spec = ModelSpec(
        obs="multimodal", sensor="bearing", num_targets=2, hidden=(16, 16), belief_stats=True
    )
    torch.manual_seed(0)
    state = {"format": FORMAT, "version": VERSION, "model": spec.to_dict()}
    state["actor"] = make_actor(spec).state_dict()
    ckpt = save_checkpoint(state, tmp_path / "last.pt")
    config = {"policy": "checkpoint", "checkpoint": str(ckpt), "num_targets": 2}
    config.update(sensor="bearing", grid_size=16, max_steps=50, target_motion="static")
    config["target_motion_variance"] = 0.1
    (tmp_path / "cell_s0.json").write_text(json.dumps([{"config": config}]))
    path = ROOT / "benchmarks" / "decision_time.py"
    module_spec = importlib.util.spec_from_file_location("decision_time", path)
    dt = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(dt)
    out = tmp_path / "rows.json"
    args = ["--data", str(tmp_path), "--episodes", "4", "--warmup", "2", "--steps", "1"]
    assert dt.main([*args, "--repeats", "1", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    assert row["planner"] == "greedy-local" and row["experiment"] == "cell"
    assert row["actor_ms"] > 0 and row["planner_ms"] > 0
    assert "| cell | 2 |" in capsys.readouterr().out
