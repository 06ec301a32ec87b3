"""The evaluation harness and its CLI, end to end on a small grid."""

import json

import pytest
import torch

from activeloc import evaluate as ev
from activeloc.env import EnvParams

SMALL = ["--grid-size", "24", "--episodes", "6", "--max-steps", "8", "--num-targets", "2"]


def _run_json(capsys, *args):
    assert ev.main([*SMALL, "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_json_has_the_documented_keys(capsys):
    res = _run_json(capsys, "--policy", "random", "--seed", "3")
    for key in (
        "final_error_mean",
        "final_error_std",
        "final_error_median",
        "final_error_p95",
        "final_error_stderr",
        "error_curve",
        "decision_ms_per_step",
        "first_step_below_0.5",
        "crlb_curve",
    ):
        assert key in res
    assert len(res["error_curve"]) == 8 + 1  # reset + every step
    assert len(res["crlb_curve"]) == 9
    assert res["final_error_mean"] == pytest.approx(res["error_curve"][-1], abs=1e-4)
    assert res["final_error_median"] <= res["final_error_p95"] + 1e-9
    assert len(res["final_errors"]) == 6
    assert sum(res["final_errors"]) / 6 == pytest.approx(res["final_error_mean"], abs=1e-4)


def test_policies_with_one_seed_meet_the_same_moving_targets():
    """What makes ``final_errors`` of two policies comparable episode by episode."""
    runs = []
    for name in ("random", "greedy-local"):
        cfg = ev.EvalConfig(
            policy=name,
            episodes=4,
            seed=3,
            env=EnvParams(
                num_targets=2, grid_size=24, max_steps=6, sensor="range", target_motion="brownian"
            ),
        )
        env = ev.make_eval_env(cfg)
        torch.manual_seed(cfg.seed)
        runs.append(ev.run_episodes(env, ev.load_policy(name, env, seed=cfg.seed)))
    assert not torch.equal(runs[0].robot, runs[1].robot)  # different paths ...
    assert torch.equal(runs[0].targets, runs[1].targets)  # ... among the same moving targets


def test_same_seed_same_numbers_other_seed_differs(capsys):
    a = _run_json(capsys, "--policy", "random", "--seed", "1")
    b = _run_json(capsys, "--policy", "random", "--seed", "1")
    c = _run_json(capsys, "--policy", "random", "--seed", "2")
    assert a["error_curve"] == b["error_curve"]
    assert a["final_error_mean"] == b["final_error_mean"]
    assert a["error_curve"] != c["error_curve"]


def test_table_output_and_plot(tmp_path, capsys):
    plot = tmp_path / "curves.png"
    assert ev.main([*SMALL, "--policy", "offline-fisher", "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "final error mean" in out and "offline-fisher" in out
    assert plot.stat().st_size > 1000


def test_compare_writes_markdown(tmp_path, capsys):
    md = tmp_path / "table.md"
    args = [*SMALL[:6], "--num-targets", "1,2", "--sensor", "bearing,range"]
    assert ev.main([*args, "--compare", "random,offline-fisher", "--markdown", str(md)]) == 0
    text = md.read_text()
    assert text.startswith("| sensor | policy | m=1 | m=2 |")
    assert text.count("\n") == 2 + 4  # header, rule, 2 sensors x 2 policies


def test_authors_conventions_run(capsys):
    res = _run_json(capsys, "--policy", "random", "--conventions", "authors")
    assert res["config"]["conventions"] == "authors"
    assert all(x == x for x in res["crlb_curve"])  # finite: reset step masked, no NaN


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "nonsense"], "unknown policy 'nonsense'"),
        (["--policy", "td3"], "needs --checkpoint"),
        (["--policy", "random", "--checkpoint", "x.pt"], "only used with --policy checkpoint"),
        (["--policy", "random", "--episodes", "0"], "episodes must be >= 1"),
        (["--policy", "random", "--num-targets", "1,2"], "need --compare"),
    ],
)
def test_bad_arguments_give_clear_errors(capsys, args, message):
    argv = [a for a in SMALL if a not in ("--episodes", "6", "--num-targets", "2")] + args
    assert ev.main(argv) == 2
    assert message in capsys.readouterr().err


def test_oracle_beats_random_on_the_harness():
    env = EnvParams(sensor="bearing", num_targets=2, grid_size=48, max_steps=30)
    rand = ev.evaluate(ev.EvalConfig(policy="random", env=env, episodes=16, seed=0))
    oracle = ev.evaluate(ev.EvalConfig(policy="offline-fisher", env=env, episodes=16, seed=0))
    assert oracle["final_error_mean"] < rand["final_error_mean"]
    # The bound along the oracle's own path is below its realised error on average.
    assert oracle["crlb_curve"][-1] < oracle["final_error_mean"] + 0.2
    assert torch.isfinite(torch.tensor(oracle["error_curve"])).all()


# ------------------------------------------------------------------------- env options (--env)
def test_env_options_are_typed_by_their_field():
    kw = ev.parse_env_options(
        [
            "noise_std=0.3",
            "estimator=mean",
            "terminate_error=none",
            "clamp_robot=false",
            "area_size=10",
            "measure_at_reset=True",
        ]
    )
    assert kw == {
        "noise_std": 0.3,
        "estimator": "mean",
        "terminate_error": None,
        "clamp_robot": False,
        "area_size": 10.0,
        "measure_at_reset": True,
    }
    assert type(kw["area_size"]) is float and ev.parse_env_options([]) == {}


def test_env_option_reaches_the_env_and_the_json(capsys):
    res = _run_json(capsys, "--policy", "random", "--env", "noise_std=0.3", "--env", "step_size=1")
    assert res["config"]["noise_std"] == 0.3 and res["config"]["step_size"] == 1.0
    default = _run_json(capsys, "--policy", "random")
    assert default["config"]["noise_std"] is None
    assert default["final_error_mean"] != res["final_error_mean"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env", "grid_sise=3"], "unknown env parameter 'grid_sise'; allowed: ["),
        (["--env", "noise_std"], "--env takes KEY=VALUE, got 'noise_std'"),
        (["--env", "noise_std=loud"], "--env noise_std: must be a number or none, got 'loud'"),
        (["--env", "clamp_robot=maybe"], "--env clamp_robot: must be true or false"),
        (["--env", "noise_std=-1"], "noise_std must be None (the sensor's default) or a finite"),
        (["--env", "estimator=median"], "estimator must be one of ['argmax', 'corner', 'mean']"),
        (["--env", "sensor=range"], "--env sensor: set it with --sensor"),
        (["--env", "target_motion_variance=0.01"], "set it with --target-motion-variance"),
        (["--env", "noise_std=1", "--env", "noise_std=2"], "--env noise_std given twice"),
        (["--target-motion-variance", "0"], "target_motion_variance must be a finite number > 0"),
        (["--error-reference", "start"], "invalid choice: 'start'"),
        (
            ["--conventions", "authors", "--env", "estimator=mean"],
            "--conventions authors sets ['estimator'] itself",
        ),
        (
            [
                "--conventions",
                "authors",
                "--target-motion",
                "brownian",
                "--error-reference",
                "current",
            ],
            "--conventions authors sets ['error_reference'] itself",
        ),
    ],
)
def test_bad_env_options_give_clear_errors(capsys, args, message):
    if "invalid choice" in message:  # argparse's own refusal exits
        with pytest.raises(SystemExit):
            ev.main([*SMALL, "--policy", "random", *args])
    else:
        assert ev.main([*SMALL, "--policy", "random", "--target-motion", "brownian", *args]) == 2
    assert message in capsys.readouterr().err


def test_eval_config_holds_env_params_validated_once():
    cfg = ev.EvalConfig(env={"num_targets": 2, "grid_size": 24})
    assert cfg.env == EnvParams(num_targets=2, grid_size=24)
    with pytest.raises(ValueError, match=r"unknown EnvParams field\(s\) \['grid_sise'\]"):
        ev.EvalConfig(env={"grid_sise": 24})
    with pytest.raises(ValueError, match="estimator must be one of"):
        ev.EvalConfig(env={"estimator": "median"})
    with pytest.raises(TypeError, match="env must be an EnvParams"):
        ev.EvalConfig(env=3)
    with pytest.raises(ValueError, match="conventions must be 'ours' or 'authors'"):
        ev.EvalConfig(conventions="theirs")


# ------------------------------------------------------------------------- error reference
def test_json_carries_the_error_against_both_reference_points(capsys):
    moving = ["--target-motion", "brownian", "--target-motion-variance", "0.5", "--seed", "2"]
    cur = _run_json(capsys, "--policy", "offline-fisher", *moving)
    ini = _run_json(capsys, "--policy", "offline-fisher", *moving, "--error-reference", "initial")
    assert (cur["error_reference"], ini["error_reference"]) == ("current", "initial")
    assert cur["config"]["error_reference"] == "current"
    assert ini["config"]["error_reference"] == "initial"
    # Same episodes either way: the headline follows the env's reference, the rest agrees.
    assert cur["final_error_by_reference"] == ini["final_error_by_reference"]
    by = cur["final_error_by_reference"]
    assert cur["final_error_mean"] == pytest.approx(by["current"]["final_error_mean"], abs=1e-6)
    assert ini["final_error_mean"] == pytest.approx(by["initial"]["final_error_mean"], abs=1e-6)
    assert ini["error_curve"] == by["initial"]["error_curve"]
    assert by["current"]["final_error_mean"] != by["initial"]["final_error_mean"]
    for ref in by.values():
        assert set(ref) == {
            "final_error_mean",
            "final_error_std",
            "final_error_stderr",
            "final_error_median",
            "error_curve",
        }


def test_static_targets_give_one_error_for_both_references(capsys):
    res = _run_json(capsys, "--policy", "offline-fisher", "--error-reference", "initial")
    by = res["final_error_by_reference"]
    assert by["current"] == by["initial"]
    assert res["final_error_mean"] == pytest.approx(by["current"]["final_error_mean"], abs=1e-6)


def test_authors_conventions_on_moving_targets_use_std_01_and_the_initial_error(capsys):
    moving = _run_json(capsys, "--policy", "random", "--conventions", "authors",
                       "--target-motion", "brownian")  # fmt: skip
    c = moving["config"]
    assert (c["estimator"], c["measure_at_reset"], c["clamp_robot"]) == ("corner", False, False)
    assert (c["target_motion_variance"], c["error_reference"]) == (0.01, "initial")
    assert moving["error_reference"] == "initial"
    static = _run_json(capsys, "--policy", "random", "--conventions", "authors")["config"]
    assert (static["estimator"], static["error_reference"]) == ("corner", "current")
    assert static["target_motion_variance"] == EnvParams.target_motion_variance


def test_std_01_oracle_reaches_the_papers_range_level():
    """Offline-Fisher, range, m = 2, Brownian targets with per-step std 0.1, no prediction step.

    Pinned value: 0.6372 with standard error 0.0718 over these 16 episodes, computed once
    (2026-12-16, CPU). The run is deterministic for a seed, so on one platform it reproduces to
    float rounding; elsewhere a flipped argmax tie can change a path, and the 16 episodes then act
    as a fresh sample whose mean moves by about one standard error. The tolerance is 3 standard
    errors (0.215): a change of behaviour larger than that fails, and the default variance 0.1
    (final error ~1.5-1.9) is far outside it.
    """
    env = EnvParams(
        sensor="range",
        num_targets=2,
        grid_size=32,
        target_motion="brownian",
        target_motion_variance=0.01,
    )
    res = ev.evaluate(ev.EvalConfig(policy="offline-fisher", env=env, episodes=16, seed=0))
    assert res["final_error_mean"] == pytest.approx(0.6372, abs=3 * 0.0718)


def test_compare_progress_names_the_other_reference_point(capsys):
    args = [*SMALL, "--compare", "random", "--target-motion", "brownian", "--json"]
    assert ev.main(args) == 0
    assert "against the initial positions" in capsys.readouterr().err
    assert ev.main([*args, "--error-reference", "initial"]) == 0
    assert "against the current positions" in capsys.readouterr().err


def test_compare_scores_a_checkpoint_next_to_the_planners(tmp_path, capsys):
    from test_checkpoint import actor_checkpoint

    from activeloc.checkpoint import save_checkpoint
    from activeloc.models import ModelSpec

    # max_steps: SMALL's episode length, which the time feature reads
    spec = ModelSpec(
        obs="multimodal", sensor="bearing", num_targets=2, hidden=(16, 16), max_steps=8
    )
    ckpt = save_checkpoint(actor_checkpoint(spec)[0], tmp_path / "last.pt")
    args = [*SMALL, "--compare", "checkpoint,random", "--checkpoint", str(ckpt), "--json"]
    assert ev.main(args) == 0
    results = json.loads(capsys.readouterr().out)
    assert [r["config"]["policy"] for r in results] == ["checkpoint", "random"]
    assert results[0]["config"]["checkpoint"] == str(ckpt)
    assert results[1]["config"]["checkpoint"] is None  # the planner ran without it
