"""benchmarks/wall_tail.py runs end to end (a planner and a checkpoint on a few episodes)."""

from __future__ import annotations

import importlib.util

import torch
from test_recipes import ROOT


def test_wall_tail_reports_every_start_group(tmp_path, capsys):
    from activeloc.checkpoint import FORMAT, VERSION, save_checkpoint
    from activeloc.models import ModelSpec, make_actor

    spec = ModelSpec(obs="multimodal", sensor="bearing", num_targets=2, hidden=(16, 16))
    torch.manual_seed(0)
    state = {"format": FORMAT, "version": VERSION, "model": spec.to_dict()}
    state["actor"] = make_actor(spec).state_dict()
    ckpt = save_checkpoint(state, tmp_path / "last.pt")
    path = ROOT / "benchmarks" / "wall_tail.py"
    module_spec = importlib.util.spec_from_file_location("wall_tail", path)
    wall_tail = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(wall_tail)
    args = ["--policies", "checkpoint,random", "--checkpoint", str(ckpt)]
    wall_tail.main([*args, "--episodes", "6", "--grid-size", "16"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["policy", "start", "n"]
    groups = [(line.split()[0], line.split()[1]) for line in lines[1:]]
    assert ("checkpoint", "all") in groups and ("random", "all") in groups
