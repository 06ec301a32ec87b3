"""The SAC recipe end to end, its exported actor, and the multi-process collector switches."""

from __future__ import annotations

import json
import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from test_recipes import RECIPES, TINY, config, recipe, run

from activeloc import training as T
from activeloc.checkpoint import load_actor, load_checkpoint
from activeloc.models import export_deterministic_actor, make_actor, make_sac_actor
from activeloc.transforms import make_env

pytestmark = pytest.mark.slow  # recipes end to end


def test_sac_recipe_end_to_end_the_cli_and_resume(tmp_path):
    run_dir = tmp_path / "run"
    out = run([str(RECIPES / "sac_multimodal.py"), *TINY, f"run_dir={run_dir}"], tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    ckpt = run_dir / "checkpoints" / "last.pt"
    state = load_checkpoint(ckpt)
    assert state["algorithm"] == "sac"
    assert state["progress"] == {"frames": 160, "updates": 16}  # 0.1 x 40 per batch, 4 batches
    # The critics and log_alpha have an optimizer each (no parameter group shares a slot).
    assert set(state["optim"]) == {"actor", "critic", "alpha"}
    assert len(state["optim"]["critic"]["param_groups"]) == 1
    assert state["optim"]["alpha"]["param_groups"][0]["params"] == [0]
    assert "exploration" not in state  # SAC has no noise module
    # Temperature auto-tuning moved alpha away from alpha_init = 1.
    alphas = [v for _, v in state["history"]["train/alpha"]]
    assert alphas and all(a != 1.0 for a in alphas)
    results = json.loads((run_dir / "results.json").read_text())
    assert set(results) == {"sac", "random"}
    assert (run_dir / "csv" / "scalars" / "eval" / "final_error_mean.csv").read_text().count(
        "\n"
    ) == 2  # evaluated at 80 and 160 frames
    args = "-m activeloc.evaluate --policy td3 --grid-size 16 --max-steps 10 --num-targets 2"
    cli = run([*args.split(), "--episodes", "3", "--json", "--checkpoint", str(ckpt)], tmp_path)
    assert cli.returncode == 0, cli.stderr[-3000:]
    assert json.loads(cli.stdout)["final_error_mean"] == pytest.approx(
        results["sac"]["final_error_mean"], rel=1e-5
    )

    # Resume: weights, optimizers (temperature included) and counters go on to the new total.
    train = recipe("sac_multimodal").train
    second = train(
        config("config_sac_multimodal", [f"resume={ckpt}", "collector.total_frames=240"])
    )
    assert second["run_dir"] == str(run_dir)
    after = load_checkpoint(ckpt)
    assert after["progress"] == {"frames": 240, "updates": 24}
    assert [s for s, _ in after["history"]["eval/final_error_mean"]] == [80, 160, 240]
    step = after["optim"]["alpha"]["state"][0]["step"]
    assert int(step) == 24  # log_alpha's Adam state was restored, not restarted


def test_the_exported_actor_is_the_sac_actors_deterministic_policy():
    cfg = config("config_sac_multimodal", ["model.heading_scale=2.0"])
    spec = T.make_model_spec(cfg)
    sac = make_sac_actor(spec)
    obs = TensorDict({"observation": torch.randn(64, spec.observation_size()) * 3}, [64])
    det = export_deterministic_actor(spec, sac)
    with torch.no_grad():
        mean = sac(obs.clone())["action"]  # deterministic outside a collector
        exported = det(obs.clone())["action"]
        sampled = torch.stack([sac.get_dist(obs.clone()).sample() for _ in range(4)])
    assert mean.abs().max() <= 2 * math.pi
    wrapped = torch.atan2(torch.sin(mean), torch.cos(mean))
    torch.testing.assert_close(exported, wrapped, atol=1e-5, rtol=0)
    assert (sampled - mean).abs().max() > 1e-3  # the stochastic actor does explore


@pytest.mark.parametrize("kind, workers", [("multi_sync", 2), ("multi_async", 1)])
def test_td3_multimodal_with_collector_processes(tmp_path, kind, workers):
    train = recipe("td3_multimodal").train
    cfg = config(
        "config_multimodal",
        [f"run_dir={tmp_path}", f"collector.kind={kind}", f"collector.num_workers={workers}"],
    )
    out = train(cfg)
    state = load_checkpoint(out["checkpoint"])
    assert state["progress"]["frames"] == 160 and state["progress"]["updates"] > 0
    assert set(out["results"]) == {"td3", "random"}
    # Its exploration noise was annealed in this process (the workers read the same module).
    assert float(state["exploration"]["module.1.sigma"]) < 1.0
    env = make_env("multimodal", grid_size=16, num_targets=2, max_steps=10)  # the time feature's
    policy = load_actor(out["checkpoint"], env)
    assert policy.spec.obs == "multimodal"


def _constant_heading_collector(kind: str, workers: int):
    """A tanh-heading actor whose action is a function of its last bias only (zero weights,
    bias 0.1), and a collector of ``kind`` with ``workers`` workers around it."""
    overrides = [f"collector.kind={kind}", f"collector.num_workers={workers}"]
    overrides += ["collector.init_random_frames=0", "model.heading=tanh"]  # the tanh formula
    cfg = config("config_multimodal", overrides)
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    actor = make_actor(spec)
    last = actor[0].module.head[-1]  # the final Linear
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(0.1)
    return spec.heading_scale * math.pi, last, T.make_collector(cfg, env, actor)


def test_multi_sync_workers_get_the_trained_weights_and_their_own_seeds():
    k, last, collector = _constant_heading_collector("multi_sync", 2)
    headings = []
    try:
        for i, batch in enumerate(collector):
            assert batch.numel() == 40
            headings.append(batch["action"].unique())
            starts = batch["robot_position"].reshape(-1, 2)
            assert starts.unique(dim=0).shape[0] > 4  # 2 workers x 4 envs, not one env twice
            with torch.no_grad():
                last.bias.fill_(-0.3)  # the next batch must already use it
            if i == 1:
                break
    finally:
        collector.shutdown()
    assert headings[0].tolist() == pytest.approx([k * math.tanh(0.1)], abs=1e-5)
    expect = math.remainder(k * math.tanh(-0.3), 2 * math.pi)
    assert headings[1].tolist() == pytest.approx([expect], abs=1e-5)


def test_multi_async_batches_are_one_workers_and_follow_the_trained_weights():
    k, last, collector = _constant_heading_collector("multi_async", 1)
    headings = []
    try:
        for i, batch in enumerate(collector):
            assert batch.shape == (4, 10)  # one worker's env.num_envs x (frames_per_batch / 4)
            headings.append(batch["action"].unique())
            if i == 0:
                with torch.no_grad():
                    last.bias.fill_(-0.3)
            if i == 2:
                break
    finally:
        collector.shutdown()
    assert headings[0].tolist() == pytest.approx([k * math.tanh(0.1)], abs=1e-5)
    # Batch 1 was under way when the weights changed (either heading); batch 2 started after.
    expect = math.remainder(k * math.tanh(-0.3), 2 * math.pi)
    assert headings[2].tolist() == pytest.approx([expect], abs=1e-5)


@pytest.mark.parametrize(
    "name, override, message",
    [
        ("config_multimodal", "collector.kind=dask", "collector.kind must be one of"),
        (
            "config_multimodal",
            "collector.kind=multi_sync collector.num_workers=3",
            r"must be a multiple of collector.num_workers x env.num_envs \(3 x 4\)",
        ),
        ("config_multimodal", "collector.kind=multi_sync collector.num_workers=0", "num_workers"),
        ("config_sac_multimodal", "optim.lr_alpha=0", "optim.lr_alpha must be a finite number"),
        ("config_sac_multimodal", "optim.target_entropy=high", "optim.target_entropy must be"),
    ],
)
def test_collector_and_sac_config_errors_name_the_field(name, override, message):
    algorithm = "sac" if "sac" in name else "td3"
    with pytest.raises(T.ConfigError, match=message):
        T.validate_config(config(name, override.split()), obs="multimodal", algorithm=algorithm)


def test_default_sac_config_is_valid_and_the_cli_reports_bad_values(tmp_path):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        T.validate_config(compose(config_name="config_sac_multimodal"), "multimodal", "sac")
    out = run(
        [str(RECIPES / "sac_multimodal.py"), "optim.alpha_init=-1", f"run_dir={tmp_path}"],
        tmp_path,
    )
    assert out.returncode == 2
    assert "optim.alpha_init must be a finite number > 0, got -1" in out.stderr
