"""benchmarks/wall_tail.py runs end to end (a planner and a checkpoint on a few episodes)."""

from __future__ import annotations

from test_checkpoint import actor_checkpoint
from test_recipes import benchmark

from activeloc.checkpoint import save_checkpoint
from activeloc.models import ModelSpec


def test_wall_tail_reports_every_start_group(tmp_path, capsys):
    spec = ModelSpec(obs="multimodal", sensor="bearing", num_targets=2, hidden=(16, 16))
    ckpt = save_checkpoint(actor_checkpoint(spec)[0], tmp_path / "last.pt")
    args = ["--policies", "checkpoint,random", "--checkpoint", str(ckpt)]
    benchmark("wall_tail").main([*args, "--episodes", "6", "--grid-size", "16"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["policy", "start", "n"]
    groups = [(line.split()[0], line.split()[1]) for line in lines[1:]]
    assert ("checkpoint", "all") in groups and ("random", "all") in groups
