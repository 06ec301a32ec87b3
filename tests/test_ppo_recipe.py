"""The PPO image recipe end to end (checkpoint, CSV logs, results, the CLI, resume), its exported
actor, its minibatches, and its config errors."""

from __future__ import annotations

import csv
import json
import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from test_recipes import RECIPES, recipe, run

from activeloc import training as T
from activeloc.checkpoint import load_checkpoint
from activeloc.models import make_actor, make_ppo_actor, make_value

pytestmark = pytest.mark.slow  # recipes end to end

# A 16 x 16 grid, 4 envs, 16 px images, 160 frames in 4 batches of 40 (4 envs x 10 steps), each
# used for 2 epochs of 2 minibatches: 16 PPO updates, a few seconds.
PPO_TINY = (
    "env.grid_size=16 env.num_envs=4 env.max_steps=10 model.image_size=16 "
    "collector.total_frames=160 collector.frames_per_batch=40 "
    "optim.ppo_epochs=2 optim.minibatch_size=20 "
    "eval.every_frames=80 eval.episodes=3 eval.final_episodes=3 eval.baselines=[random] "
    "checkpoint.every_frames=80 logger.backends=[csv] logger.progress_bar=false "
    "logger.episode_figures=false"
).split()
LOSS_TERMS = ("actor_loss", "value_loss", "entropy_loss", "entropy", "kl_approx", "clip_fraction")


def ppo_config(overrides=()):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(config_name="config_ppo_image", overrides=[*PPO_TINY, *overrides])


def scalars(run_dir, name):
    path = run_dir / "csv" / "scalars" / f"{name}.csv"
    return [(int(step), float(value)) for step, value in csv.reader(path.open())]


def test_ppo_recipe_end_to_end_the_cli_and_resume(tmp_path):
    run_dir = tmp_path / "run"
    out = run([str(RECIPES / "ppo_image.py"), *PPO_TINY, f"run_dir={run_dir}"], tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    ckpt = run_dir / "checkpoints" / "last.pt"
    state = load_checkpoint(ckpt)
    assert state["algorithm"] == "ppo"
    assert state["progress"] == {"frames": 160, "updates": 16}  # 4 batches x 2 epochs x 2
    assert int(state["optim"]["actor"]["state"][0]["step"]) == 16
    assert state["model"]["obs"] == "image"

    # Every loss term is logged once per batch, finite, and the updates moved the policy.
    for name in LOSS_TERMS:
        rows = scalars(run_dir, f"train/{name}")
        assert [s for s, _ in rows] == [40, 80, 120, 160], name
        assert all(math.isfinite(v) for _, v in rows), (name, rows)
    assert all(v > 0 for _, v in scalars(run_dir, "train/value_loss"))
    assert all(v > 0 for _, v in scalars(run_dir, "train/entropy"))  # a stochastic actor
    clip = [v for _, v in scalars(run_dir, "train/clip_fraction")]
    assert all(0 <= v <= 1 for v in clip) and max(clip) > 0  # later minibatches see new ratios
    assert [s for s, _ in scalars(run_dir, "eval/final_error_mean")] == [80, 160]
    assert (run_dir / "plots" / "training_curves.png").stat().st_size > 0

    results = json.loads((run_dir / "results.json").read_text())
    assert set(results) == {"ppo", "random"}
    assert math.isfinite(results["ppo"]["final_error_mean"])
    args = "-m activeloc.evaluate --policy td3 --grid-size 16 --max-steps 10 --num-targets 2"
    cli = run([*args.split(), "--episodes", "3", "--json", "--checkpoint", str(ckpt)], tmp_path)
    assert cli.returncode == 0, cli.stderr[-3000:]
    assert json.loads(cli.stdout)["final_error_mean"] == pytest.approx(
        results["ppo"]["final_error_mean"], rel=1e-5
    )  # the recipe's final evaluation is the CLI's on the exported actor

    # Resume: weights, both Adam states and counters go on to the new total.
    second = recipe("ppo_image").train(ppo_config([f"resume={ckpt}", "collector.total_frames=240"]))
    assert second["run_dir"] == str(run_dir)
    after = load_checkpoint(ckpt)
    assert after["progress"] == {"frames": 240, "updates": 24}
    assert int(after["optim"]["actor"]["state"][0]["step"]) == 24  # restored, not restarted
    assert int(after["optim"]["critic"]["state"][0]["step"]) == 24
    assert [s for s, _ in after["history"]["eval/final_error_mean"]] == [80, 160, 240]
    assert [s for s, _ in after["history"]["train/value_loss"]] == [40, 80, 120, 160, 200, 240]


def test_the_checkpoint_actor_is_the_ppo_actors_deterministic_policy(tmp_path):
    cfg = ppo_config([f"run_dir={tmp_path}", "collector.total_frames=40", "eval.final_episodes=0"])
    out = recipe("ppo_image").train(cfg)
    state = load_checkpoint(out["checkpoint"])
    spec = T.make_model_spec(cfg)
    actor, value = make_ppo_actor(spec), make_value(spec)
    loss, _ = T.ppo.make_loss(cfg, actor, value)
    loss.load_state_dict(state["loss"])  # the trained stochastic actor and value net
    exported = make_actor(spec)
    exported.load_state_dict(state["actor"])
    td = T.make_train_env(cfg, spec, "cpu").reset()
    with torch.no_grad():
        mean = actor(td.clone())["action"]  # deterministic outside a collector
        det = exported(td.clone())["action"]
        value_out = value(td.clone())["state_value"]
    wrapped = torch.atan2(torch.sin(mean), torch.cos(mean))
    torch.testing.assert_close(det, wrapped, atol=1e-5, rtol=0)
    assert value_out.shape == (4, 1) and torch.isfinite(value_out).all()


def test_minibatches_cover_the_batch_once_per_epoch():
    td = TensorDict({"i": torch.arange(40)}, [40])
    seen = [mb["i"] for mb in T.ppo.minibatches(td, 10)]
    assert [len(s) for s in seen] == [10] * 4
    assert sorted(torch.cat(seen).tolist()) == list(range(40))
    assert torch.cat(seen).tolist() != list(range(40))  # shuffled


@pytest.mark.parametrize(
    "override, message",
    [
        ("collector.init_random_frames=40", "collector.init_random_frames must be 0 for PPO"),
        ("optim.minibatch_size=30", r"optim.minibatch_size \(30\) must divide collector.frames"),
        ("optim.ppo_epochs=0", "optim.ppo_epochs must be an integer >= 1"),
        ("optim.clip_epsilon=0", "optim.clip_epsilon must be a finite number > 0"),
        ("optim.gae_lambda=1.5", "optim.gae_lambda must be a finite number >= 0 and <= 1"),
        ("optim.entropy_coeff=-0.1", "optim.entropy_coeff must be a finite number >= 0"),
        ("optim.max_grad_norm=0", "optim.max_grad_norm must be a finite number > 0"),
        ("optim.reward_scale=0", "optim.reward_scale must be a finite number > 0"),
        ("optim.loss_function=huber", "optim.loss_function must be one of"),
        ("model.obs=multimodal", "model.obs must be 'image' for this recipe"),
        ("collector.kind=ray collector.cpus_per_worker=0", "collector.cpus_per_worker must be"),
        ("collector.kind=ray collector.ray_address=''", "collector.ray_address must be null"),
        (
            "collector.kind=ray collector.num_workers=3",
            r"must be a multiple of collector.num_workers x env.num_envs \(3 x 4\)",
        ),
        (
            "collector.kind=multi_async collector.num_workers=1",
            "collector.kind=multi_async is for the off-policy recipes",
        ),
    ],
)
def test_ppo_config_errors_name_the_field(override, message):
    with pytest.raises(T.ConfigError, match=message):
        T.validate_config(ppo_config(override.split()), obs="image", algorithm="ppo")


def test_default_ppo_config_is_valid_and_the_cli_reports_bad_values(tmp_path):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        T.validate_config(compose(config_name="config_ppo_image"), "image", "ppo")
    out = run(
        [str(RECIPES / "ppo_image.py"), "optim.clip_epsilon=-1", f"run_dir={tmp_path}"], tmp_path
    )
    assert out.returncode == 2
    assert "optim.clip_epsilon must be a finite number > 0, got -1" in out.stderr
