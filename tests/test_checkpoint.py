"""Checkpoint files: atomic writes, safe and strict loading, the trained actor as a policy."""

from __future__ import annotations

import pickle

import pytest
import torch

from activeloc.checkpoint import (
    FORMAT,
    VERSION,
    CheckpointError,
    load_actor,
    load_checkpoint,
    save_checkpoint,
)
from activeloc.env import ActiveLocalizationEnv
from activeloc.evaluate import run_episodes
from activeloc.models import ModelSpec, make_actor
from activeloc.transforms import make_env


def actor_checkpoint(spec: ModelSpec, seed=0) -> tuple[dict, torch.nn.Module]:
    torch.manual_seed(seed)
    actor = make_actor(spec)
    state = {
        "format": FORMAT,
        "version": VERSION,
        "model": spec.to_dict(),
        "actor": actor.state_dict(),
    }
    return state, actor


def test_save_then_load_round_trips_tensors_and_plain_values(tmp_path):
    state = {
        "format": FORMAT,
        "version": VERSION,
        "model": {},
        "actor": {"w": torch.arange(3.0)},
        "progress": {"frames": 1200, "updates": 7},
        "config": {"lr": 3e-4, "keys": ["a"]},
    }
    path = save_checkpoint(state, tmp_path / "ckpt" / "last.pt")
    back = load_checkpoint(path)
    assert back["progress"] == {"frames": 1200, "updates": 7}
    assert back["config"] == {"lr": 3e-4, "keys": ["a"]}
    torch.testing.assert_close(back["actor"]["w"], torch.arange(3.0))
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temporary left behind


def test_a_failed_write_leaves_the_previous_checkpoint_intact(tmp_path):
    path = tmp_path / "last.pt"
    good = {"format": FORMAT, "version": VERSION, "model": {}, "actor": {}, "progress": 1}
    save_checkpoint(good, path)
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):  # fails mid-write
        save_checkpoint({**good, "progress": 2, "bad": lambda: 0}, path)
    assert load_checkpoint(path)["progress"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_a_corrupt_checkpoint_gives_a_clear_error(tmp_path, damage):
    path = tmp_path / "last.pt"
    state, _ = actor_checkpoint(ModelSpec(obs="multimodal"))
    save_checkpoint(state, path)
    data = path.read_bytes()
    path.write_bytes(
        {"truncate": data[: len(data) // 2], "garbage": b"\x00\x13" * 500, "empty": b""}[damage]
    )
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)


def test_missing_foreign_and_unsafe_files_are_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not an activeloc checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    with open(tmp_path / "code.pt", "wb") as f:  # a pickle that would import code
        pickle.dump({"format": FORMAT, "obj": ModelSpec()}, f, protocol=2)
    with pytest.raises(CheckpointError, match="corrupt or not a torch checkpoint"):
        load_checkpoint(tmp_path / "code.pt")
    save_checkpoint({"format": FORMAT, "version": VERSION, "model": {}}, tmp_path / "part.pt")
    with pytest.raises(CheckpointError, match="lacks the key"):
        load_checkpoint(tmp_path / "part.pt")


@pytest.mark.parametrize("obs", ["image", "multimodal"])
def test_loaded_actor_acts_like_the_trained_one_on_the_base_env(tmp_path, obs):
    spec = ModelSpec(obs=obs, image_size=16, num_targets=2)
    state, actor = actor_checkpoint(spec)
    save_checkpoint(state, tmp_path / "a.pt")
    # The transformed env computes the observation the actor was trained on (the defaults':
    # with the belief statistics and the time, and for the image the vector beside it) ...
    tenv = make_env(
        obs, **spec.observation_kwargs(), num_targets=2, grid_size=24, batch_size=(3,), seed=5
    )
    expected = actor(tenv.reset())["action"]
    # ... and the loaded policy computes it itself from the plain env's keys, truth removed.
    env = ActiveLocalizationEnv(num_targets=2, grid_size=24, batch_size=(3,), seed=5)
    policy = load_actor(tmp_path / "a.pt", env)
    got = policy(env.reset().exclude("target_position"))["action"]
    torch.testing.assert_close(got, expected)


def test_image_actor_runs_with_other_target_counts_and_grids(tmp_path):
    # no per-target input beside the image (no vector, no statistics): any m
    spec = ModelSpec(
        obs="image", image_size=16, num_targets=2, vector=False, belief_stats=False, max_steps=3
    )
    state, _ = actor_checkpoint(spec)
    save_checkpoint(state, tmp_path / "a.pt")
    env = ActiveLocalizationEnv(num_targets=5, grid_size=20, max_steps=3, batch_size=(2,), seed=0)
    stats = run_episodes(env, load_actor(tmp_path / "a.pt", env))
    assert stats.errors.shape == (2, 4, 5)


def test_multimodal_actor_refuses_a_different_target_count_or_sensor(tmp_path, tiny_env):
    state, _ = actor_checkpoint(ModelSpec(obs="multimodal", num_targets=2))
    save_checkpoint(state, tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="num_targets=2"):
        load_actor(tmp_path / "a.pt", tiny_env(num_targets=3))
    with pytest.raises(CheckpointError, match="sensor='bearing'"):
        load_actor(tmp_path / "a.pt", tiny_env(sensor="range"))


def test_a_target_sum_actor_runs_with_other_target_counts(tmp_path):
    spec = ModelSpec(
        obs="multimodal",
        heading="atan2",
        actor_net="target_sum",
        belief_stats=True,
        time_feature=True,
        max_steps=4,
        num_targets=2,
    )
    state, actor = actor_checkpoint(spec)
    save_checkpoint(state, tmp_path / "a.pt")
    kw = dict(grid_size=16, max_steps=4, batch_size=(3,), seed=2)
    kw.update(belief_stats=True, time_feature=True)
    tenv = make_env("multimodal", num_targets=5, **kw)
    expected = actor(tenv.reset())["action"]
    env = ActiveLocalizationEnv(num_targets=5, grid_size=16, max_steps=4, batch_size=(3,), seed=2)
    policy = load_actor(tmp_path / "a.pt", env)
    torch.testing.assert_close(policy(env.reset())["action"], expected)
    assert run_episodes(env, policy).errors.shape == (3, 5, 5)


def test_weights_that_do_not_fit_the_spec_are_refused(tmp_path, tiny_env):
    spec = ModelSpec(obs="multimodal", num_targets=2, max_steps=10)  # tiny_env's episode
    state, _ = actor_checkpoint(spec)
    state["model"] = ModelSpec(**{**spec.to_dict(), "hidden": (32, 32)}).to_dict()
    save_checkpoint(state, tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="do not match"):
        load_actor(tmp_path / "a.pt", tiny_env())


def test_version_1_td3_format_files_still_load_and_evaluate(tmp_path, tiny_env):
    state, actor = actor_checkpoint(ModelSpec(obs="multimodal", num_targets=2, max_steps=10))
    state.update(format="activeloc.td3", version=1)  # as written before the neutral name
    save_checkpoint(state, tmp_path / "old.pt")
    policy = load_actor(tmp_path / "old.pt", tiny_env())
    for key, value in actor.state_dict().items():
        torch.testing.assert_close(policy.actor.state_dict()[key], value)
    state["version"] = 2  # the old name never had a version 2
    save_checkpoint(state, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="never written"):
        load_checkpoint(tmp_path / "bad.pt")


def test_a_version_1_sac_optimizer_with_log_alpha_in_the_critic_group_resumes_split():
    from activeloc.checkpoint import _legacy_optim

    critic_params = [torch.nn.Parameter(torch.randn(3)), torch.nn.Parameter(torch.randn(2))]
    log_alpha = torch.nn.Parameter(torch.zeros(()))
    legacy = torch.optim.Adam(
        [{"params": critic_params, "lr": 1e-3}, {"params": [log_alpha], "lr": 3e-4}]
    )
    for _ in range(3):  # give every parameter an Adam state
        legacy.zero_grad()
        (sum(p.sum() for p in critic_params) + 2 * log_alpha).backward()
        legacy.step()
    old = {"optim": {"actor": {}, "critic": legacy.state_dict()}}
    split = _legacy_optim(old)
    critic = torch.optim.Adam([torch.nn.Parameter(p.detach().clone()) for p in critic_params])
    alpha = torch.optim.Adam([torch.nn.Parameter(log_alpha.detach().clone())])
    critic.load_state_dict(split["critic"])
    alpha.load_state_dict(split["alpha"])
    ref = legacy.state_dict()["state"]
    torch.testing.assert_close(alpha.state_dict()["state"][0]["exp_avg"], ref[2]["exp_avg"])
    torch.testing.assert_close(critic.state_dict()["state"][1]["exp_avg_sq"], ref[1]["exp_avg_sq"])
    assert alpha.param_groups[0]["lr"] == 3e-4 and critic.param_groups[0]["lr"] == 1e-3
    assert _legacy_optim({"optim": split}) == split  # a current file is left as it is


def test_an_image_actor_with_per_target_inputs_refuses_another_m_or_sensor(tmp_path):
    """An image actor reading the vector (or statistics, estimates) beside the image has a fixed
    m, and with the vector the trained sensor too: clear errors, not a shape failure; a plain
    image actor still runs at any m."""
    kw = dict(obs="image", image_size=8, latent_dim=4, max_steps=5)  # the envs' 5 steps
    spec = ModelSpec(**kw, vector=True, belief_stats=True)
    state, _ = actor_checkpoint(spec)
    path = save_checkpoint(state, tmp_path / "vector.pt")
    env = ActiveLocalizationEnv(num_targets=2, grid_size=16, max_steps=5)
    actor = load_actor(path, env)
    assert actor(env.reset())["action"].shape == (1,)
    with pytest.raises(CheckpointError, match="image actor for num_targets=2 that reads"):
        load_actor(path, ActiveLocalizationEnv(num_targets=3, grid_size=16, max_steps=5))
    with pytest.raises(CheckpointError, match="trained with sensor='bearing', the env has 'range'"):
        load_actor(
            path, ActiveLocalizationEnv(sensor="range", num_targets=2, grid_size=16, max_steps=5)
        )
    stats = ModelSpec(**kw, vector=False, belief_stats=False, estimates=True)
    path = save_checkpoint(actor_checkpoint(stats)[0], tmp_path / "estimates.pt")
    with pytest.raises(CheckpointError, match="image actor for num_targets=2"):
        load_actor(path, ActiveLocalizationEnv(num_targets=4, grid_size=16, max_steps=5))
    plain = ModelSpec(**kw, vector=False, belief_stats=False)
    path = save_checkpoint(actor_checkpoint(plain)[0], tmp_path / "plain.pt")
    four = ActiveLocalizationEnv(num_targets=4, grid_size=16, max_steps=5)
    assert load_actor(path, four)(four.reset())["action"].shape == (1,)
