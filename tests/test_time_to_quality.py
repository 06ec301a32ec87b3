"""benchmarks/time_to_quality.py on run folders made here: curves, minutes, baselines, budgets."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from test_recipes import TINY, benchmark, config, recipe

from activeloc.checkpoint import load_checkpoint

TTQ = benchmark("time_to_quality")


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    """Two tiny TD3 multimodal runs (seeds 0 and 1), evaluated at 80 and 160 frames."""
    train = recipe("td3_multimodal").train
    dirs = []
    for seed in (0, 1):
        run_dir = tmp_path_factory.mktemp(f"seed{seed}")
        train(
            config(
                "config_multimodal", [f"run_dir={run_dir}", f"seed={seed}", "eval.final_episodes=0"]
            )
        )
        dirs.append(run_dir)
    return dirs


def test_training_minutes_add_up_each_batch_frames_over_its_rate():
    fps = [(40, 20.0), (80, 10.0), (120, 40.0), (160, 40.0)]  # 2 s, 4 s, 1 s, 1 s
    assert TTQ.training_minutes(fps, [80, 160]) == pytest.approx([6 / 60, 8 / 60])
    assert TTQ.training_minutes(fps, [20]) == [0.0]  # before the first logged batch


@pytest.mark.slow
def test_reading_two_seeds_with_baselines_on_the_same_episodes(two_seeds, tmp_path):
    out = tmp_path / "ttq"
    args = ["--runs", *map(str, two_seeds), "--labels", "td3", "--out", str(out)]
    assert TTQ.main([*args, "--baselines", "random,greedy-local,offline-fisher"]) == 0
    record = json.loads(out.with_suffix(".json").read_text())
    assert out.with_suffix(".png").stat().st_size > 0
    group = record["groups"]["td3"]
    runs = group["runs"]
    assert [r["frames"] for r in runs] == [[80, 160], [80, 160]]
    history = [load_checkpoint(d / "checkpoints" / "last.pt")["history"] for d in two_seeds]
    for run, hist in zip(runs, history, strict=True):
        assert run["source"] == "csv"
        assert run["error"] == pytest.approx([v for _, v in hist["eval/final_error_mean"]])
        fps = [(s, v) for s, v in hist["train/fps"]]
        assert run["minutes"] == pytest.approx(TTQ.training_minutes(fps, [80, 160]))
        assert 0 < run["minutes"][0] < run["minutes"][1]
    curve = group["curve"]
    errors = [[r["error"][i] for r in runs] for i in range(2)]
    assert curve["mean"] == pytest.approx([sum(e) / 2 for e in errors])
    assert curve["min"] == pytest.approx([min(e) for e in errors])
    assert curve["max"] == pytest.approx([max(e) for e in errors])
    # The random line is the one each run's own Evaluator scored: the very same episodes.
    logged = history[0]["eval/random_final_error_mean"][0][1]
    assert record["baselines"]["random"]["final_error_mean"] == pytest.approx(logged, rel=1e-6)
    assert set(record["baselines"]) == {"random", "greedy-local", "offline-fisher"}
    assert set(group["milestones"]) == {"1.5x", "1.2x"}


@pytest.mark.slow
def test_runs_on_other_episodes_are_refused(two_seeds, tmp_path, capsys):
    other = tmp_path / "other"
    recipe("td3_multimodal").train(
        config(
            "config_multimodal", [f"run_dir={other}", "eval.episodes=2", "eval.final_episodes=0"]
        )
    )
    args = ["--runs", str(two_seeds[0]), "--runs", str(other), "--out", str(tmp_path / "x")]
    code = TTQ.main([*args, "--baselines", ""])
    assert code == 2
    assert "evaluate on different episodes (eval.episodes: 2 vs 3)" in capsys.readouterr().err


@pytest.mark.slow
def test_running_a_recipe_on_a_frame_budget(tmp_path):
    out = tmp_path / "ttq"
    args = ["--recipe", "td3_multimodal", "--seeds", "3", "--frames", "80", "--out", str(out)]
    args += ["--runs-root", str(tmp_path / "runs"), "--baselines", "random", "--"]
    tiny = [o for o in TINY if not o.startswith("eval.every_frames=")]
    args += [*tiny, "eval.final_episodes=0", "eval.every_frames=40"]
    assert TTQ.main(args) == 0
    record = json.loads(out.with_suffix(".json").read_text())
    (run,) = record["groups"]["td3_multimodal"]["runs"]
    assert run["frames"] == [40, 80] and run["run_dir"].endswith("-seed3")
    assert load_checkpoint(f"{run['run_dir']}/checkpoints/last.pt")["config"]["seed"] == 3


@pytest.mark.slow
def test_a_wall_clock_budget_stops_the_process(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    assert TTQ._wait(proc, 0.005, tmp_path / "log") == "stopped"
    assert proc.returncode is not None
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    assert TTQ._wait(done, None, tmp_path / "log") == "finished"
    failed = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    with pytest.raises(RuntimeError, match="exit 3"):
        TTQ._wait(failed, None, tmp_path / "log")


def test_bad_arguments_are_reported(tmp_path, capsys):
    assert TTQ.main(["--recipe", "td3_multimodal", "--out", str(tmp_path / "x")]) == 2
    assert "--recipe needs a budget" in capsys.readouterr().err
    assert TTQ.main(["--recipe", "nope", "--frames", "10", "--out", str(tmp_path / "x")]) == 2
    assert "--recipe must be one of" in capsys.readouterr().err
    assert TTQ.main(["--runs", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert "no checkpoints/last.pt" in capsys.readouterr().err


def test_the_reward_the_training_batch_and_the_belief_kernel_leave_the_episodes_the_same():
    env = {"num_targets": 2, "grid_size": 16, "reward": "error", "num_envs": 4}
    run = {
        "run_dir": "a",
        "config": {"env": {**env, "belief_kernel": "cpp"}, "eval": {"episodes": 3, "seed": 0}},
    }
    other = {**env, "reward": "info_gain", "num_envs": 16, "belief_kernel": "torch"}
    older = {**env, "compile": True}  # a run of an older version
    for env_b in (other, older):
        TTQ.check_same_episodes(
            [run, {**run, "run_dir": "b", "config": {**run["config"], "env": env_b}}]
        )
    bigger = {**env, "grid_size": 32}
    with pytest.raises(ValueError, match="evaluate on different episodes"):
        TTQ.check_same_episodes(
            [run, {**run, "run_dir": "c", "config": {**run["config"], "env": bigger}}]
        )
