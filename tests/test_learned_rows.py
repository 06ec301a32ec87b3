"""benchmarks/learned_rows.sh: one learned row trained and scored, in a scratch copy of recipes/."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "learned_rows.sh"
# The distillation recipe on a 16 x 16 grid, a few hundred frames.
TINY = (
    "env.grid_size=16 env.num_envs=4 env.max_steps=10 collector.total_frames=80 "
    "collector.frames_per_batch=40 optim.batch_size=16 optim.utd_ratio=0.1 replay_buffer.size=1000 "
    "eval.every_frames=80 eval.episodes=2 eval.baselines=[random] checkpoint.every_frames=80 "
    "logger.backends=[csv] logger.episode_figures=false num_threads=1"
).split()


def rows(cwd, *args, **env_extra):
    env = {
        **os.environ,
        **env_extra,
        # `python` in the script is this interpreter, importing this checkout's activeloc
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "PYTHONPATH": str(ROOT),
    }
    cmd = ["bash", str(SCRIPT), *args]
    return subprocess.run(
        cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True
    )


@pytest.mark.slow
def test_a_row_is_trained_scored_refused_again_and_rescored(tmp_path):
    shutil.copytree(ROOT / "recipes", tmp_path / "recipes")
    (tmp_path / "recipes" / "experiment" / "tiny_row.yaml").write_text(
        "# @package _global_\nenv:\n  num_targets: 2\n"
    )
    out = tmp_path / "docs" / "data" / "learned" / "tiny_row_s0.json"

    first = rows(tmp_path, "distill", "tiny_row", "0", "--", *TINY)  # COMPARE left out
    assert first.returncode == 0, first.stderr[-3000:]
    assert (tmp_path / "runs" / "learned" / "tiny_row_s0" / "checkpoints" / "last.pt").exists()
    (actor,) = json.loads(out.read_text())
    assert actor["config"]["policy"] == "checkpoint"
    assert actor["config"]["num_targets"] == 2 and actor["config"]["grid_size"] == 16
    assert actor["config"]["episodes"] == 100

    again = rows(tmp_path, "distill", "tiny_row", "0", "--", *TINY)  # the run folder is taken
    assert again.returncode != 0
    assert "resume=" in again.stderr and "overwrite=true" in again.stderr
    assert [r["config"]["policy"] for r in json.loads(out.read_text())] == ["checkpoint"]

    rescored = rows(tmp_path, "distill", "tiny_row", "0", "checkpoint,random", SKIP_TRAIN="1")
    assert rescored.returncode == 0, rescored.stderr[-3000:]
    policies = [r["config"]["policy"] for r in json.loads(out.read_text())]
    assert policies == ["checkpoint", "random"]
    assert json.loads(out.read_text())[0]["final_error_mean"] == actor["final_error_mean"]


def test_too_few_arguments_print_the_usage():
    out = rows(ROOT, "distill", "tiny_row")
    assert out.returncode == 2 and out.stderr.startswith("usage: bash benchmarks/learned_rows.sh")


@pytest.mark.slow
def test_the_default_row_is_named_after_the_recipe_and_out_moves_it(tmp_path):
    shutil.copytree(ROOT / "recipes", tmp_path / "recipes")
    moved = tmp_path / "elsewhere"
    done = rows(tmp_path, "distill", "default", "3", "--", *TINY, OUT=str(moved))
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "runs" / "learned" / "distill_s3" / "checkpoints" / "last.pt").exists()
    assert (
        json.loads((moved / "distill_s3.json").read_text())[0]["config"]["policy"] == "checkpoint"
    )
    assert (
        (moved / "distill_s3.log").read_text().splitlines()[-1].startswith("training wall-clock: ")
    )
    assert not (tmp_path / "docs" / "data" / "learned").exists()
