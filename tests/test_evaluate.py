"""The evaluation harness and its CLI, end to end on a small grid."""

import json

import pytest
import torch

from activeloc import evaluate as ev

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
    base = dict(sensor="bearing", num_targets=2, episodes=16, grid_size=48, max_steps=30, seed=0)
    rand = ev.evaluate(ev.EvalConfig(policy="random", **base))
    oracle = ev.evaluate(ev.EvalConfig(policy="offline-fisher", **base))
    assert oracle["final_error_mean"] < rand["final_error_mean"]
    # The bound along the oracle's own path is below its realised error on average.
    assert oracle["crlb_curve"][-1] < oracle["final_error_mean"] + 0.2
    assert torch.isfinite(torch.tensor(oracle["error_curve"])).all()
