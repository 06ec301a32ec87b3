"""The trained actors shipped in activeloc/pretrained: each loads by name into the env it names,
acts in range, and carries its row; unknown names fail clearly; the CLI takes pretrained:NAME."""

import json
import math

import pytest
import torch

from activeloc import evaluate as ev
from activeloc import pretrained
from activeloc.checkpoint import CheckpointError, load_actor, load_checkpoint
from activeloc.env import ActiveLocalizationEnv
from activeloc.evaluate import EvalConfig, evaluate

NAMES = pretrained.names()
# The static Table I cells whose distilled and TD3 multimodal actors ship (sensor x m).
CELLS = [f"{s}-m{m}" for s in ("bearing", "range") for m in (2, 4, 8)]
DISTILLED = [f"{kind}-{cell}" for kind in ("distill", "td3-multimodal") for cell in CELLS]
TRAINING_STATE = ("loss", "optim", "rng", "dataset", "history", "exploration", "anchor")


def _env(record: dict, batch: int = 3, **over) -> ActiveLocalizationEnv:
    env = record["env"]
    kw = {k: env[k] for k in ("sensor", "num_targets", "grid_size", "max_steps", "target_motion")}
    return ActiveLocalizationEnv(
        **{**kw, **(env.get("extra") or {}), **over}, batch_size=(batch,), seed=0
    )


def test_the_distilled_and_td3_static_cells_ship():
    assert set(DISTILLED) <= set(NAMES), f"missing: {sorted(set(DISTILLED) - set(NAMES))}"
    assert all(pretrained.path(n).stat().st_size < 1_000_000 for n in NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_each_actor_loads_into_the_env_it_names_and_acts_in_range(name):
    rec = pretrained.info(name)
    env_cfg = rec["env"]
    # the name says the sensor and m its recorded training env has
    assert f"-{env_cfg['sensor']}-" in name and name.endswith(f"-m{env_cfg['num_targets']}")
    state = load_checkpoint(f"pretrained:{name}")
    assert not set(TRAINING_STATE) & set(state), "a shipped actor keeps no training state"
    assert state["model"]["sensor"] == env_cfg["sensor"]
    assert state["model"]["num_targets"] == env_cfg["num_targets"]
    assert state["model"]["max_steps"] == env_cfg["max_steps"]
    env = _env(rec)
    policy = load_actor(f"pretrained:{name}", env)
    td = env.reset()
    for _ in range(3):
        td = policy(td)
        action = td["action"]
        assert action.shape == (3, 1) and torch.isfinite(action).all()
        assert (action.abs() <= math.pi + 1e-6).all()
        td = env.step(td)["next"]
    # its row, as the listing shows it
    assert rec["episodes"] == 100 and rec["seed"] == 0 and 0 < rec["final_error_mean"] < 5
    assert "greedy-local" in rec["planners"] and rec["train"].startswith("python ")
    assert f"--num-targets {env_cfg['num_targets']}" in rec["evaluate"]
    assert name in pretrained.listing()


@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith("distill-")])
def test_a_multimodal_actor_refuses_another_number_of_targets(name):
    rec = pretrained.info(name)
    other = 3 if rec["env"]["num_targets"] != 3 else 5
    with pytest.raises(CheckpointError, match=f"pretrained:{name}.*num_targets={other}"):
        load_actor(f"pretrained:{name}", _env(rec, num_targets=other))


def test_an_unknown_name_errors_listing_the_available_ones():
    with pytest.raises(ValueError, match=r"unknown pretrained actor 'nope'; available: \[") as e:
        load_actor("pretrained:nope", ActiveLocalizationEnv(grid_size=16, batch_size=(1,)))
    assert all(n in str(e.value) for n in NAMES)
    with pytest.raises(ValueError, match="unknown pretrained actor"):
        pretrained.path("distill-bearing-m3")


def test_the_cli_evaluates_a_pretrained_actor(capsys):
    name = NAMES[0]
    env = pretrained.info(name)["env"]
    args = ["--policy", "checkpoint", "--checkpoint", f"pretrained:{name}", "--json"]
    args += ["--sensor", env["sensor"], "--num-targets", str(env["num_targets"])]
    args += ["--grid-size", "16", "--max-steps", str(env["max_steps"]), "--episodes", "2"]
    assert ev.main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["config"]["checkpoint"] == f"pretrained:{name}" and res["episodes"] == 2
    assert ev.main(["--list-pretrained"]) == 0
    listed = capsys.readouterr().out
    assert all(f"{n}: final error" in listed for n in NAMES)
    assert ev.main([*args[:3], "pretrained:nope", "--grid-size", "16", "--episodes", "2"]) == 2
    assert "unknown pretrained actor 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ev.main(["--help"])
    assert "pretrained:NAME" in capsys.readouterr().out


def _evaluation(record, **over) -> list[dict]:
    env = record["env"]
    run = {k: env[k] for k in pretrained.CLI_FIELDS}
    run.update(seed=0, episodes=100, conventions="ours")
    actor = {"final_error_mean": 0.25, "final_error_std": 0.1, "episodes": 100}
    return [
        {**actor, "config": {**run, "policy": "checkpoint", **over}},
        {**actor, "final_error_mean": 0.2, "config": {**run, "policy": "greedy-local"}},
    ]


def test_export_writes_a_loadable_file_with_its_row_and_checks_the_evaluation(tmp_path):
    name = NAMES[0]
    rec = pretrained.info(name)
    out = pretrained.export(
        pretrained.path(name),
        "copy-of-it",
        evaluation=_evaluation(rec),
        train="python recipes/x.py",
        folder=tmp_path,
    )
    assert pretrained.names(tmp_path) == ["copy-of-it"]
    state = load_checkpoint(out)
    assert state["pretrained"]["planners"] == {"greedy-local": 0.2}
    assert state["pretrained"]["final_error_mean"] == 0.25
    assert torch.equal(
        next(iter(state["actor"].values())),
        next(iter(load_checkpoint(pretrained.path(name))["actor"].values())),
    )
    other = "range" if rec["env"]["sensor"] == "bearing" else "bearing"
    with pytest.raises(ValueError, match="not run on the checkpoint's env"):
        pretrained.export(
            out, "x", evaluation=_evaluation(rec, sensor=other), train="t", folder=tmp_path
        )
    with pytest.raises(ValueError, match="name must be"):
        pretrained.export(out, "Bad_Name", evaluation=_evaluation(rec), train="t", folder=tmp_path)


@pytest.mark.slow
def test_the_first_distilled_actor_reproduces_its_recorded_row():
    name = DISTILLED[0]
    rec = pretrained.info(name)
    env = {k: rec["env"][k] for k in pretrained.CLI_FIELDS}
    # Recorded with the torch belief step (the C++ one agrees within rounding, and a near-tie
    # between cells may break differently, so only the same kernel reproduces it bit for bit).
    kernel = rec.get("belief_kernel", "torch")
    res = evaluate(
        EvalConfig(
            policy="checkpoint",
            checkpoint=f"pretrained:{name}",
            env=env,
            episodes=100,
            belief_kernel=kernel,
        )
    )
    assert res["final_error_mean"] == pytest.approx(rec["final_error_mean"], abs=1e-4)
