"""Distillation (DAgger with a planner as the expert): the periodic loss, the mixture policy, the
aggregated dataset, the recipe end to end with its CLI evaluation and resume, and warm starts."""

from __future__ import annotations

import json
import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from test_recipes import RECIPES, ROOT, recipe, run
from test_recipes import TINY as TD3_TINY

from activeloc import training as T
from activeloc.checkpoint import CheckpointError, load_actor, load_checkpoint
from activeloc.models import ModelSpec, make_actor
from activeloc.training import distill as D
from activeloc.transforms import make_env

# A 16 x 16 grid, 4 envs, 10-step episodes: one DAgger iteration is one 40-frame batch.
TINY = (
    "env.grid_size=16 env.num_envs=4 env.max_steps=10 "
    "collector.total_frames=160 collector.frames_per_batch=40 "
    "optim.batch_size=16 optim.utd_ratio=0.1 replay_buffer.size=1000 "
    "eval.every_frames=80 eval.episodes=3 eval.final_episodes=3 eval.baselines=[random] "
    "checkpoint.every_frames=80 logger.backends=[csv] logger.progress_bar=false "
    "logger.episode_figures=false"
).split()
# The image actor: the model group's image networks, on a 16 x 16 image.
IMAGE = ["model=image", "model.image_size=16"]
# The recipe runs as a script in a subprocess: it must import this checkout's activeloc.
HERE = {"PYTHONPATH": str(ROOT)}


def config(overrides=()):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(config_name="config_distill", overrides=[*TINY, *overrides])


# ------------------------------------------------------------------------ the periodic loss
def test_heading_loss_is_periodic_and_zero_only_at_the_target():
    a = torch.linspace(-math.pi, math.pi, 13)
    zero = torch.zeros_like(a)
    torch.testing.assert_close(D.heading_loss(a, a), zero)
    torch.testing.assert_close(D.heading_loss(a + 2 * math.pi, a), zero, atol=1e-6, rtol=0)
    torch.testing.assert_close(D.heading_loss(a - 4 * math.pi, a), zero, atol=1e-6, rtol=0)
    # Half the squared chord between the two unit vectors, so the antipode costs the most (2).
    b = torch.rand(13) * 2 * math.pi - math.pi
    chord = (torch.cos(a) - torch.cos(b)) ** 2 + (torch.sin(a) - torch.sin(b)) ** 2
    torch.testing.assert_close(D.heading_loss(a, b), chord / 2)
    assert D.heading_loss(torch.tensor(0.0), torch.tensor(math.pi)) == pytest.approx(2.0)
    # The angle between headings is measured the short way round.
    err = D.heading_error(torch.tensor([math.pi - 0.1]), torch.tensor([-math.pi + 0.1]))
    assert err.item() == pytest.approx(0.2, abs=1e-5)


@pytest.mark.parametrize("start, target", [(math.pi - 0.1, -math.pi + 0.1), (-3.0, 3.0)])
def test_the_gradient_turns_the_heading_across_the_seam(start, target):
    heading = torch.tensor([start], requires_grad=True)
    D.heading_loss(heading, torch.tensor([target])).sum().backward()
    # The short way from just below pi to just above -pi is up (and from -3 to 3 it is down):
    # gradient descent moves the heading that way, not back round the circle.
    short = math.remainder(target - start, 2 * math.pi)
    assert heading.grad.item() * short < 0
    with torch.no_grad():
        stepped = heading - 0.5 * heading.grad
    before = D.heading_error(heading.detach(), torch.tensor([target]))
    after = D.heading_error(stepped, torch.tensor([target]))
    assert after < before


def test_the_loss_trains_the_actor_toward_a_heading_at_the_seam():
    cfg = config()
    spec = T.make_model_spec(cfg)
    actor = make_actor(spec)
    loss = D.HeadingLoss(actor, spec.obs_keys)
    optim = D.make_optimizers(cfg, loss)["actor"]
    sample = TensorDict(
        {
            "observation": torch.rand(32, spec.observation_size()),
            D.EXPERT_KEY: torch.full((32, 1), math.pi - 0.05),  # next to the seam
        },
        [32],
    )
    first = loss(sample)
    for _ in range(150):
        out = loss(sample)
        optim.zero_grad()
        out["loss_actor"].backward()
        optim.step()
    assert set(first.keys()) == {"loss_actor", "heading_error"}
    assert loss(sample)["heading_error"] < 0.05 < first["heading_error"]
    assert set(loss.state_dict()) == {f"actor.{k}" for k in actor.state_dict()}


# ------------------------------------------------------------------------ collection and data
@pytest.mark.slow
def test_the_collector_acts_with_the_beta_mixture_and_labels_every_state():
    cfg = config(["env.num_envs=8", "collector.frames_per_batch=80", "collector.total_frames=800"])
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    actor = make_actor(spec)
    policy = D.DAggerPolicy(actor, D.make_expert(cfg, env), spec.obs_keys)
    collector = T.make_collector(cfg, env, policy)
    seen = {}
    try:
        for i, batch in enumerate(collector):
            beta = policy.beta
            seen[beta] = batch
            policy.beta = {0: 0.0, 1: 0.5}.get(i, 1.0)  # the next batch must already use it
            if i == 2:
                break
    finally:
        collector.shutdown()
    expert, learner = (seen[1.0][k] for k in (D.EXPERT_KEY, D.LEARNER_KEY))
    assert torch.equal(seen[1.0]["action"], expert)
    assert not torch.equal(expert, learner)  # an untrained actor disagrees with the planner
    assert torch.equal(seen[0.0]["action"], seen[0.0][D.LEARNER_KEY])
    mixed = seen[0.5]
    by_expert = mixed["action"] == mixed[D.EXPERT_KEY]
    by_learner = mixed["action"] == mixed[D.LEARNER_KEY]
    assert bool((by_expert | by_learner).all()) and 0 < by_expert.float().mean() < 1
    # The expert labels the state it is given: greedy-local on the collected beliefs.
    planner = D.make_expert(cfg, env)
    again = planner(mixed[:, 3].select("robot_position", "log_belief"))["action"]
    torch.testing.assert_close(again, mixed[:, 3][D.EXPERT_KEY])

    pairs = D.to_labels(mixed, spec.obs_keys)
    assert set(pairs.keys(True, True)) == {"observation", D.EXPERT_KEY}  # no belief, no truth
    assert pairs.shape == (80,)


def test_beta_schedule_starts_with_the_expert_alone():
    cfg = config(["dagger.beta_decay=0.5"])
    assert [D.beta_at(cfg, i) for i in range(4)] == [1.0, 0.5, 0.25, 0.125]
    assert [D.beta_at(config(["dagger.beta_decay=0"]), i) for i in range(3)] == [1.0, 0.0, 0.0]


def test_dataset_state_round_trips_oldest_first_after_wrapping():
    cfg = config(["replay_buffer.size=5", "optim.batch_size=2"])
    data = D.make_dataset(cfg, "cpu")
    pairs = TensorDict(
        {"observation": torch.arange(7.0)[:, None].expand(7, 3), D.EXPERT_KEY: torch.rand(7, 1)},
        [7],
    )
    data.extend(pairs)  # 7 pairs into 5 slots: 0 and 1 were replaced by 5 and 6
    state = D.dataset_state(data)
    assert set(state) == {"observation", D.EXPERT_KEY}
    assert state["observation"][:, 0].tolist() == [2, 3, 4, 5, 6]
    fresh = D.make_dataset(cfg, "cpu")
    D.restore_dataset(fresh, {"dataset": state})
    assert len(fresh) == 5
    fresh.extend(pairs[:1])  # the next write replaces the oldest pair (2), as in the original
    data.extend(pairs[:1])
    assert sorted(D.dataset_state(fresh)["observation"][:, 0].tolist()) == [0, 3, 4, 5, 6]
    assert D.dataset_state(fresh)["observation"].tolist() == (
        D.dataset_state(data)["observation"].tolist()
    )


# ------------------------------------------------------------------------ the recipe
@pytest.mark.slow
@pytest.mark.parametrize("obs", ["multimodal", "image"])
def test_distill_recipe_end_to_end_then_the_evaluation_cli(tmp_path, obs):
    run_dir = tmp_path / "run"
    model = IMAGE if obs == "image" else ["model=multimodal"]
    args = [str(RECIPES / "distill.py"), *TINY, *model, f"run_dir={run_dir}"]
    out = run(args, tmp_path, HERE)
    assert out.returncode == 0, out.stderr[-3000:]
    ckpt = run_dir / "checkpoints" / "last.pt"
    state = load_checkpoint(ckpt)
    assert state["algorithm"] == "distill" and state["model"]["obs"] == obs
    assert state["progress"] == {"frames": 160, "updates": 16}  # 4 iterations of 0.1 x 40
    assert set(state["optim"]) == {"actor"} and "exploration" not in state
    assert state["dataset"][D.EXPERT_KEY].shape == (160, 1)  # every visited state, labelled
    assert "log_belief" not in state["dataset"]
    beta = [v for _, v in state["history"]["train/beta"]]
    assert beta == [1.0, 0.5, 0.25, 0.125]
    results = json.loads((run_dir / "results.json").read_text())
    assert set(results) == {"distill", "random"}
    assert (run_dir / "csv" / "scalars" / "eval" / "final_error_mean.csv").read_text().count(
        "\n"
    ) == 2  # evaluated at 80 and 160 frames
    assert (run_dir / "plots" / "training_curves.png").stat().st_size > 0
    cli = "-m activeloc.evaluate --policy checkpoint --grid-size 16 --max-steps 10 --num-targets 2"
    ev = run([*cli.split(), "--episodes", "3", "--json", "--checkpoint", str(ckpt)], tmp_path, HERE)
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert json.loads(ev.stdout)["final_error_mean"] == pytest.approx(
        results["distill"]["final_error_mean"], rel=1e-5
    )  # the recipe's final evaluation is the CLI's, same seed and settings


@pytest.mark.slow
def test_resume_keeps_the_dataset_optimizer_and_schedule(tmp_path):
    train = recipe("distill").train
    first = train(config([f"run_dir={tmp_path}"]))
    ckpt = first["checkpoint"]
    saved = load_checkpoint(ckpt)
    second = train(config([f"resume={ckpt}", "collector.total_frames=240"]))
    assert second["run_dir"] == str(tmp_path)
    after = load_checkpoint(ckpt)
    assert after["progress"] == {"frames": 240, "updates": 24}
    # The saved pairs come back first, then the new iteration's 80 frames.
    n = saved["dataset"][D.EXPERT_KEY].shape[0]
    assert after["dataset"][D.EXPERT_KEY].shape[0] == n + 80
    torch.testing.assert_close(after["dataset"]["observation"][:n], saved["dataset"]["observation"])
    assert int(after["optim"]["actor"]["state"][0]["step"]) == 24  # Adam went on, not restarted
    assert [v for _, v in after["history"]["train/beta"]] == [0.5**i for i in range(6)]


@pytest.mark.slow
def test_a_distilled_actor_warm_starts_a_td3_actor(tmp_path):
    # The distill default and the TD3 multimodal default both read the belief statistics; the
    # paper's vector (belief_stats=false) is another network.
    out = recipe("distill").train(config([f"run_dir={tmp_path}", "eval.final_episodes=0"]))
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        overrides = ["env.grid_size=16", "env.max_steps=10"]
        td3_cfg = compose(config_name="config_multimodal", overrides=overrides)
        plain_cfg = compose(
            config_name="config_multimodal", overrides=[*overrides, "model.belief_stats=false"]
        )
    plain = T.make_model_spec(plain_cfg)
    with pytest.raises(CheckpointError, match=r"belief_stats: checkpoint True, this run False"):
        D.init_actor_from(make_actor(plain), plain, out["checkpoint"])
    spec = T.make_model_spec(td3_cfg)  # the TD3 recipe's networks
    fresh = make_actor(spec)
    info = D.init_actor_from(fresh, spec, out["checkpoint"])
    assert info["algorithm"] == "distill" and info["progress"]["frames"] == 160
    env = make_env(
        "multimodal",
        grid_size=16,
        max_steps=10,
        num_targets=2,
        batch_size=(6,),
        belief_stats=True,
        time_feature=True,
    )
    td = env.reset()
    deployed = load_actor(out["checkpoint"], env)
    torch.testing.assert_close(fresh(td.clone())["action"], deployed(td.clone())["action"])

    other = T.make_model_spec(config(["model.hidden=[64,64]"]))
    with pytest.raises(CheckpointError, match=r"hidden: checkpoint \(256, 256\), this run"):
        D.init_actor_from(make_actor(other), other, out["checkpoint"])


@pytest.mark.slow
def test_a_target_sum_actor_distills_and_evaluates_at_other_target_counts(tmp_path):
    """The target-sum actor trains through the recipe, and its checkpoint scores with the CLI
    at m = 2 (as trained) and m = 4; a TD3 run may fine-tune it at another m too."""
    out = recipe("distill").train(
        config([f"run_dir={tmp_path}", "eval.final_episodes=0", "model.actor_net=target_sum"])
    )
    state = load_checkpoint(out["checkpoint"])
    assert state["model"]["actor_net"] == "target_sum"
    cli = "-m activeloc.evaluate --policy checkpoint --grid-size 16 --max-steps 10 --episodes 2"
    for m in (2, 4):
        ev = run([*cli.split(), "--num-targets", str(m), "--json", "--checkpoint",
                  str(out["checkpoint"])], tmp_path, HERE)  # fmt: skip
        assert ev.returncode == 0, ev.stderr[-3000:]
        assert math.isfinite(json.loads(ev.stdout)["final_error_mean"])
    spec = T.make_model_spec(
        _td3_config(["model.belief_stats=true", "model.actor_net=target_sum", "env.num_targets=3"])
    )
    fresh = make_actor(spec)
    D.init_actor_from(fresh, spec, out["checkpoint"])  # m = 3 accepted: the weights fit any m
    torch.testing.assert_close(fresh.state_dict(), state["actor"])
    mlp = T.make_model_spec(_td3_config(["model.belief_stats=true"]))
    with pytest.raises(CheckpointError, match="actor_net: checkpoint 'target_sum'"):
        D.init_actor_from(make_actor(mlp), mlp, out["checkpoint"])


def _td3_config(overrides):
    from test_recipes import config as recipe_config

    return recipe_config("config_multimodal", overrides)


@pytest.mark.slow
def test_init_from_fine_tunes_a_distilled_actor_after_a_critic_warm_up(tmp_path):
    distilled = recipe("distill").train(
        config([f"run_dir={tmp_path / 'distill'}", "eval.final_episodes=0"])
    )
    source = load_checkpoint(distilled["checkpoint"])["actor"]
    td3 = recipe("td3_multimodal")
    init = [f"init_from={distilled['checkpoint']}", "collector.init_random_frames=0"]
    init += ["eval.final_episodes=0", "model.belief_stats=true"]  # the distilled actor's input

    # Frozen for the whole run: the critics and targets learn, the actor is the distilled one.
    frozen = td3.train(
        _td3_config([*init, f"run_dir={tmp_path / 'frozen'}", "optim.actor_frozen_frames=1000"])
    )
    state = load_checkpoint(frozen["checkpoint"])
    assert state["progress"]["updates"] > 0
    for name, value in source.items():
        torch.testing.assert_close(state["actor"][name], value, rtol=0, atol=0)
    assert state["optim"]["actor"]["state"] == {}  # Adam never stepped the actor
    assert state["optim"]["critic"]["state"]  # ... but did step the critics
    assert "train/actor_loss" not in state["history"]

    # Frozen for the first 80 of 160 frames: the actor moves afterwards, from the distilled one.
    tuned = td3.train(
        _td3_config([*init, f"run_dir={tmp_path / 'tuned'}", "optim.actor_frozen_frames=80"])
    )
    state = load_checkpoint(tuned["checkpoint"])
    steps = [step for step, _ in state["history"]["train/actor_loss"]]
    assert steps[0] == 80  # the batch ending at 40 frames left the actor alone
    moved = [n for n, v in source.items() if not torch.equal(state["actor"][n], v)]
    assert moved

    # Anchored (optim.bc_coef, TD3+BC-style): the checkpoint keeps the distilled weights as the
    # anchor, the actor loss logs its distance to them, and a resumed run keeps the same anchor.
    anchored_cfg = [*init, f"run_dir={tmp_path / 'anchored'}", "optim.bc_coef=0.8"]
    anchored = td3.train(_td3_config(anchored_cfg))
    state = load_checkpoint(anchored["checkpoint"])
    net = {k.removeprefix("module.0.module."): v for k, v in source.items()}
    assert state["anchor"].keys() == net.keys()
    for name, value in net.items():
        torch.testing.assert_close(state["anchor"][name], value, rtol=0, atol=0)
    assert state["history"]["train/anchor_loss"]
    resumed = td3.train(
        _td3_config(
            [*anchored_cfg, f"resume={anchored['checkpoint']}", "collector.total_frames=240"]
        )
    )
    again = load_checkpoint(resumed["checkpoint"])
    assert again["progress"]["frames"] > state["progress"]["frames"]
    for name, value in net.items():
        torch.testing.assert_close(again["anchor"][name], value, rtol=0, atol=0)


@pytest.mark.parametrize(
    "overrides, error, message",
    [
        (["init_from=/no/such/file.pt"], T.ConfigError, "init_from: checkpoint '/no/such/file.pt'"),
        (["optim.actor_frozen_frames=-1"], T.ConfigError, "optim.actor_frozen_frames must be"),
        (["optim.bc_coef=-0.5"], T.ConfigError, "optim.bc_coef must be"),
        (["optim.bc_coef=0.8"], T.ConfigError, r"optim.bc_coef > 0 .* needs init_from"),
    ],
)
def test_td3_config_rejects_a_bad_init_from(overrides, error, message):
    with pytest.raises(error, match=message):
        T.validate_config(_td3_config(overrides), obs="multimodal")


@pytest.mark.slow
def test_init_from_an_actor_for_other_networks_exits_with_the_fields(tmp_path):
    distilled = recipe("distill").train(
        config([f"run_dir={tmp_path / 'distill'}", "eval.final_episodes=0", "model.heading=tanh"])
    )
    out = run(
        [
            str(RECIPES / "td3_multimodal.py"),
            *TD3_TINY,
            f"init_from={distilled['checkpoint']}",
            "model.belief_stats=true",
            f"run_dir={tmp_path / 'td3'}",
        ],
        tmp_path,
        HERE,
    )
    assert out.returncode == 2
    assert "heading: checkpoint 'tanh', this run 'atan2'" in out.stderr


@pytest.mark.parametrize(
    "override, message",
    [
        ("collector.init_random_frames=40", "collector.init_random_frames must be 0"),
        (
            "collector.kind=multi_sync collector.num_workers=1",
            "collector.kind must be 'single' for distillation",
        ),
        ("dagger.expert=oracle", "dagger.expert must be one of"),
        ("dagger.beta_decay=1.5", "dagger.beta_decay must be a finite number >= 0 and <= 1"),
        ("optim.lr=0", "optim.lr must be a finite number > 0"),
        ("replay_buffer.size=8", r"replay_buffer.size \(8\) must be >= optim.batch_size"),
    ],
)
def test_config_errors_name_the_field(override, message):
    with pytest.raises(T.ConfigError, match=message):
        T.validate_config(config(override.split()), obs="multimodal", algorithm="distill")


@pytest.mark.slow
def test_default_config_is_valid_and_the_cli_reports_bad_values(tmp_path):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        T.validate_config(compose(config_name="config_distill"), "multimodal", "distill")
        image = compose(config_name="config_distill", overrides=["model=image"])
        T.validate_config(image, "image", "distill")
        assert image.model.obs == "image" and image.model.vector and image.model.belief_stats
        # each group holds its own fields: no image field for the vector actor, no
        # target-sum actor for the image one; added anyway, they are refused by name
        multimodal = compose(config_name="config_distill")
        assert "robot_channel" not in multimodal.model and "actor_net" not in image.model
        vector = compose(config_name="config_distill", overrides=["+model.robot_channel=true"])
        with pytest.raises(T.ConfigError, match="model.robot_channel must be false"):
            T.validate_config(vector, "multimodal", "distill")
        image_sum = compose(
            config_name="config_distill", overrides=["model=image", "+model.actor_net=target_sum"]
        )
        with pytest.raises(T.ConfigError, match="model.actor_net must be 'mlp' for obs='image'"):
            T.validate_config(image_sum, "image", "distill")
    bad = run(
        [str(RECIPES / "distill.py"), "model.obs=video", f"run_dir={tmp_path}"], tmp_path, HERE
    )
    assert bad.returncode == 2
    assert "model.obs must be one of ['image', 'multimodal'], got 'video'" in bad.stderr
    bad = run(
        [str(RECIPES / "distill.py"), "+dagger.expert_kwargs.max_cells=0", f"run_dir={tmp_path}"],
        tmp_path,
        HERE,
    )
    assert bad.returncode == 2
    assert "dagger.expert_kwargs: max_cells must be an integer >= 1" in bad.stderr


def test_init_from_names_the_image_input_fields_that_differ(tmp_path):
    """An image actor saved with the vector (or the estimates) beside its latent does not load
    into one without, and the error names the field."""
    from activeloc.checkpoint import FORMAT, VERSION, save_checkpoint

    base = dict(obs="image", image_size=8, latent_dim=4, hidden=(16, 16), time_feature=True)
    saved = ModelSpec(**base, vector=True, belief_stats=True)
    torch.manual_seed(0)
    path = save_checkpoint(
        {
            "format": FORMAT,
            "version": VERSION,
            "model": saved.to_dict(),
            "actor": make_actor(saved).state_dict(),
        },
        tmp_path / "vector.pt",
    )
    fresh = make_actor(saved)
    D.init_actor_from(fresh, saved, path)  # the same fields load
    for other, field in (
        (ModelSpec(**base, vector=False, belief_stats=True), "vector"),
        (ModelSpec(**base, vector=False, belief_stats=False, estimates=True), "estimates"),
    ):
        with pytest.raises(CheckpointError, match=rf"{field}: checkpoint"):
            D.init_actor_from(make_actor(other), other, path)
