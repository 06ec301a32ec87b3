"""The TD3 recipes end to end on tiny budgets, resume, and config validation."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.checkpoint import load_checkpoint
from activeloc.evaluate import evaluate
from activeloc.training.evaluation import TRAIN_EVAL_SEED_OFFSET, eval_config
from activeloc.transforms import make_env

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"
# A 16 x 16 grid, 4 envs, 16 px images, a few hundred frames: seconds, not minutes.
TINY = (
    "env.grid_size=16 env.num_envs=4 env.max_steps=10 "
    "collector.total_frames=160 collector.frames_per_batch=40 collector.init_random_frames=40 "
    "optim.batch_size=16 optim.learning_starts=40 optim.utd_ratio=0.1 replay_buffer.size=1000 "
    "eval.every_frames=80 eval.episodes=3 eval.final_episodes=3 eval.baselines=[random] "
    "checkpoint.every_frames=80 logger.backends=[csv] logger.progress_bar=false "
    "logger.episode_figures=false"
).split()


IMAGE = ["model.image_size=16"]
# the image-only state (the default reads the vector beside the image)
IMAGE_ONLY = ["model.vector=false", "model.belief_stats=false"]


def config(name: str, overrides=()):
    extra = IMAGE if name.startswith("config_image") else []
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(config_name=name, overrides=[*TINY, *extra, *overrides])


def recipe(name: str):
    # As when Python runs a script: its own folder first on sys.path, so td3_multimodal.py
    # finds td3_image.py beside it.
    if str(RECIPES) not in sys.path:
        sys.path.insert(0, str(RECIPES))
    spec = importlib.util.spec_from_file_location(name, RECIPES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def benchmark(name: str):
    """benchmarks/<name>.py as a module (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(args, cwd, env_extra=None):
    env = {**os.environ, **(env_extra or {})}
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        stdin=subprocess.DEVNULL,  # a prompt (e.g. a wandb login) would fail, not hang
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )


@pytest.mark.parametrize(
    "script, cfg_name, extra",
    [
        # wandb offline by default: no account, no prompt (stdin is closed), files on disk.
        (
            "td3_image.py",
            "config_image",
            [*IMAGE, "logger.backends=[wandb,csv]", "logger.episode_figures=true"],
        ),
        # the robot channel and the estimates: the update, the checkpoint and the CLI's deployed
        # actor read them
        (
            "td3_image.py",
            "config_image",
            [*IMAGE, *IMAGE_ONLY, "model.robot_channel=true", "model.estimates=true"],
        ),
        # 3-step returns through TorchRL's MultiStepTransform and the loss's TD(0) estimator
        ("td3_image.py", "config_image", [*IMAGE, "replay_buffer.n_steps=3"]),
        ("td3_multimodal.py", "config_multimodal", []),
    ],
)
@pytest.mark.slow
def test_recipe_end_to_end_then_the_evaluation_cli(tmp_path, script, cfg_name, extra):
    run_dir = tmp_path / "run"
    env_extra = {"WANDB_MODE": "", "WANDB_API_KEY": ""}
    out = run([str(RECIPES / script), *TINY, *extra, f"run_dir={run_dir}"], tmp_path, env_extra)
    assert out.returncode == 0, out.stderr[-3000:]
    ckpt = run_dir / "checkpoints" / "last.pt"
    state = load_checkpoint(ckpt)
    assert state["progress"]["frames"] == 160
    assert state["progress"]["updates"] > 0
    results = json.loads((run_dir / "results.json").read_text())
    assert set(results) == {"td3", "random"}
    assert (run_dir / "plots" / "training_curves.png").stat().st_size > 0
    assert (run_dir / "csv" / "scalars" / "eval" / "final_error_mean.csv").read_text().count(
        "\n"
    ) == 2  # evaluated at 80 and 160 frames
    if "wandb" in " ".join(extra):
        assert list((run_dir / "wandb").glob("offline-run-*"))
        assert list((run_dir / "plots").glob("eval_episode_*.png"))
    args = "-m activeloc.evaluate --policy td3 --grid-size 16 --max-steps 10 --num-targets 2"
    cli = run([*args.split(), "--episodes", "3", "--json", "--checkpoint", str(ckpt)], tmp_path)
    assert cli.returncode == 0, cli.stderr[-3000:]
    assert json.loads(cli.stdout)["final_error_mean"] == pytest.approx(
        results["td3"]["final_error_mean"], rel=1e-5
    )  # the recipe's final evaluation is the CLI's, same seed and settings


def test_transitions_in_the_buffer_never_hold_the_raw_belief():
    cfg = config("config_image")
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    batch = env.rollout(3, break_when_any_done=False)  # (4, 3)
    assert "log_belief" in batch.keys() and ("next", "log_belief") in batch.keys(True)
    buffer = T.make_replay_buffer(cfg, "cpu")
    buffer.extend(T.to_transitions(batch, spec.obs_keys))
    keys = set(buffer.sample(5).keys(True, True))
    assert "log_belief" not in keys and ("next", "log_belief") not in keys
    assert "target_position" not in keys
    assert spec.obs_keys == ["belief_image", "observation"]  # the default: image and vector
    assert {
        *spec.obs_keys,
        "action",
        *(("next", k) for k in spec.obs_keys),
        ("next", "reward"),
        ("next", "terminated"),
    } <= keys
    assert buffer.sample(5)["belief_image"].dtype == torch.uint8


def restore_into_fresh_objects(state):
    cfg = C.resume_config(config("config_multimodal", [f"resume={state}"]))[0]
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    actor, encoder, policy, critic = T.td3.make_networks(spec)
    loss, _ = T.td3.make_loss(cfg, spec, policy, critic)
    exploration = T.td3.make_exploration(cfg, spec, actor)
    optim = T.td3.make_optimizers(cfg, loss, encoder)
    saved = load_checkpoint(state)
    progress = C.restore_training_state(saved, loss, optim, env, exploration, actor=actor)
    return progress, loss, optim["critic"], exploration, env, actor


@pytest.mark.slow
def test_resume_restores_identical_state_and_continues_to_the_new_total(tmp_path):
    train = recipe("td3_multimodal").train
    first = train(config("config_multimodal", [f"run_dir={tmp_path}"]))
    ckpt = Path(first["checkpoint"])
    saved = load_checkpoint(ckpt)

    progress, loss, optim_critic, exploration, env, actor = restore_into_fresh_objects(ckpt)
    assert progress == saved["progress"] == first["progress"]
    for key, value in loss.state_dict().items():  # actor, twin critics, target networks
        torch.testing.assert_close(value, saved["loss"][key], msg=key)
    for key, value in actor.state_dict().items():  # the live actor is the loss's actor
        torch.testing.assert_close(value, saved["actor"][key], msg=key)
    opt = optim_critic.state_dict()
    assert opt["state"].keys() == saved["optim"]["critic"]["state"].keys()
    for i, s in opt["state"].items():
        ref = saved["optim"]["critic"]["state"][i]
        torch.testing.assert_close(s["exp_avg_sq"], ref["exp_avg_sq"])
        assert int(s["step"]) == int(ref["step"])
    torch.testing.assert_close(exploration[1].sigma, saved["exploration"]["module.1.sigma"])
    assert torch.equal(env.base_env.rng.get_state(), saved["rng"]["env"])
    assert torch.equal(torch.get_rng_state(), saved["rng"]["torch"])

    # Continue the same run to a larger budget: counters go on, the history is kept.
    second = train(config("config_multimodal", [f"resume={ckpt}", "collector.total_frames=320"]))
    assert second["run_dir"] == str(tmp_path)
    after = load_checkpoint(ckpt)
    assert after["progress"]["frames"] == 320
    assert after["progress"]["updates"] > saved["progress"]["updates"]
    steps = [s for s, _ in after["history"]["eval/final_error_mean"]]
    assert steps == [80, 160, 240, 320]


def test_keep_best_writes_the_best_periodic_evaluation_and_scores_it(tmp_path):
    train = recipe("td3_multimodal").train
    out = train(config("config_multimodal", [f"run_dir={tmp_path}", "checkpoint.keep_best=true"]))
    best, last = tmp_path / "checkpoints" / "best.pt", tmp_path / "checkpoints" / "last.pt"
    assert out["checkpoint"] == str(best) and last.exists()
    evals = load_checkpoint(last)["history"]["eval/final_error_mean"]  # (frames, error) pairs
    frames, error = min(evals, key=lambda fe: fe[1])
    saved = load_checkpoint(best)
    assert saved["progress"]["best_eval_error"] == pytest.approx(error)
    assert saved["progress"]["best_eval_frames"] == frames == saved["progress"]["frames"]
    # best.pt holds the actor of that moment: it scores that error on the same episodes again
    cfg = config("config_multimodal", [f"run_dir={tmp_path}"])
    seed = cfg.eval.seed + TRAIN_EVAL_SEED_OFFSET  # the periodic evaluation's episodes
    again = evaluate(eval_config(cfg, cfg.eval.episodes, seed, "cpu", "checkpoint", str(best)))
    assert again["final_error_mean"] == pytest.approx(error, rel=1e-5)
    # the final evaluation scored best.pt
    assert json.loads((tmp_path / "results.json").read_text())["td3"]["final_error_mean"] > 0


def test_resume_from_a_corrupt_checkpoint_fails_clearly(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupt"):
        C.resume_config(config("config_image", [f"resume={bad}"]))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        C.resume_config(config("config_image", [f"resume={tmp_path / 'missing.pt'}"]))


@pytest.mark.parametrize(
    "override, message",
    [
        ("optim.lr_actor=-0.001", "optim.lr_actor must be a finite number > 0"),
        ("optim.gamma=1.5", "optim.gamma must be"),
        ("collector.total_frames=20", r"collector.total_frames \(20\) must be >= "),
        ("collector.frames_per_batch=42", "must be a multiple of env.num_envs"),
        ("model.encoder=vgg", "model.encoder must be one of"),
        ("env.grid_size=1", "env: grid_size must be"),
        ("env.sensor=sonar", "env: sensor must be one of"),
        ("replay_buffer.size=8", r"replay_buffer.size \(8\) must be >= optim.batch_size"),
        ("eval.baselines=[oracle]", "eval.baselines entries must be in"),
        ("logger.wandb_mode=cloud", "logger.wandb_mode must be one of"),
        ("optim.policy_update_delay=0", "optim.policy_update_delay must be an integer >= 1"),
        ("model.obs=multimodal", "model.obs must be 'image' for this recipe"),
        ("checkpoint.keep_best=1", "checkpoint.keep_best must be true or false, got 1"),
        ("optim.bc_coef=-1", "optim.bc_coef must be a finite number >= 0"),
    ],
)
def test_config_rejects_bad_values_with_the_field_name(override, message):
    with pytest.raises(T.ConfigError, match=message):
        T.validate_config(config("config_image", [override]), obs="image")


@pytest.mark.slow
def test_default_configs_are_valid_and_the_cli_reports_bad_values(tmp_path):
    for name, obs in [
        ("config_image", "image"),
        ("config_multimodal", "multimodal"),
        ("config_image_paper", "image"),
        ("config_multimodal_paper", "multimodal"),
    ]:
        with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
            T.validate_config(compose(config_name=name), obs=obs)
    out = run(
        [str(RECIPES / "td3_image.py"), "optim.lr_critic=-1", f"run_dir={tmp_path}"], tmp_path
    )
    assert out.returncode == 2
    assert "optim.lr_critic must be a finite number > 0, got -1" in out.stderr


def test_make_env_keys_match_the_model_spec():
    for extra in ([], ["model.time_feature=false"], ["model.belief_stats=true"]):
        cfg = config("config_multimodal", ["env.num_targets=3", *extra])
        spec = T.make_model_spec(cfg)
        env = T.make_train_env(cfg, spec, "cpu")  # the recipe's env, transforms included
        assert env.reset()["observation"].shape[-1] == spec.observation_size()
    plain = make_env("multimodal", num_targets=3, grid_size=16)  # the paper's vector: 2 + 4m
    assert plain.reset()["observation"].shape[-1] == 2 + 4 * 3


def test_the_paper_multimodal_config_keeps_the_papers_vector_while_the_cpu_default_adds_to_it():
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        paper = compose(config_name="config_multimodal_paper")
        cpu = compose(config_name="config_multimodal")
    m = paper.env.num_targets
    assert T.make_model_spec(paper).observation_size() == 2 + 4 * m  # no statistics, no time
    assert paper.env.reward == "error"
    # the CPU default: + 6 belief statistics per target and the remaining time
    assert T.make_model_spec(cpu).observation_size() == 2 + 10 * cpu.env.num_targets + 1
    # the authors' TD3 networks (models/td3.py): ReLU hidden layers, pi tanh(u) heading
    for name in ("config_multimodal_paper", "config_image_paper"):
        with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
            spec = T.make_model_spec(compose(config_name=name))
        assert (spec.activation, spec.heading, spec.heading_scale) == ("relu", "tanh", 1.0)


def test_the_td3_and_distillation_defaults_share_the_relu_heads_sac_and_ppo_keep_tanh():
    """init_from takes a distilled actor into a TD3 run only with the same heads."""
    want = {"config_image": "relu", "config_multimodal": "relu", "config_distill": "relu"}
    want |= {"config_sac_multimodal": "tanh", "config_ppo_image": "tanh"}
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        got = {name: compose(config_name=name).model.activation for name in want}
    assert got == want


def test_mean_losses_averages_each_key_over_the_updates_that_returned_it():
    losses = [
        {"train/q_loss": torch.tensor(1.0)},
        {"train/q_loss": torch.tensor(3.0), "train/actor_loss": torch.tensor(-2.0)},
    ]
    assert T.mean_losses(losses) == {"train/q_loss": 2.0, "train/actor_loss": -2.0}
