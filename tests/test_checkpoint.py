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
    with pytest.raises(CheckpointError, match="not an activeloc TD3 checkpoint"):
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
    # The transformed env computes the observation the actor was trained on ...
    tenv = make_env(
        obs,
        image_size=16,
        image_dtype="uint8",
        num_targets=2,
        grid_size=24,
        batch_size=(3,),
        seed=5,
    )
    expected = actor(tenv.reset())["action"]
    # ... and the loaded policy computes it itself from the plain env's keys, truth removed.
    env = ActiveLocalizationEnv(num_targets=2, grid_size=24, batch_size=(3,), seed=5)
    policy = load_actor(tmp_path / "a.pt", env)
    got = policy(env.reset().exclude("target_position"))["action"]
    torch.testing.assert_close(got, expected)


def test_image_actor_runs_with_other_target_counts_and_grids(tmp_path):
    state, _ = actor_checkpoint(ModelSpec(obs="image", image_size=16, num_targets=2))
    save_checkpoint(state, tmp_path / "a.pt")
    env = ActiveLocalizationEnv(num_targets=5, grid_size=20, max_steps=3, batch_size=(2,), seed=0)
    stats = run_episodes(env, load_actor(tmp_path / "a.pt", env))
    assert stats.errors.shape == (2, 4, 5)


def test_multimodal_actor_refuses_a_different_target_count_or_sensor(tmp_path):
    state, _ = actor_checkpoint(ModelSpec(obs="multimodal", num_targets=2))
    save_checkpoint(state, tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="num_targets=2"):
        load_actor(tmp_path / "a.pt", ActiveLocalizationEnv(num_targets=3, grid_size=16))
    with pytest.raises(CheckpointError, match="sensor='bearing'"):
        load_actor(tmp_path / "a.pt", ActiveLocalizationEnv(2, "range", grid_size=16))


def test_weights_that_do_not_fit_the_spec_are_refused(tmp_path):
    state, _ = actor_checkpoint(ModelSpec(obs="multimodal", num_targets=2))
    state["model"] = ModelSpec(obs="multimodal", num_targets=2, hidden=(32, 32)).to_dict()
    save_checkpoint(state, tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="do not match"):
        load_actor(tmp_path / "a.pt", ActiveLocalizationEnv(num_targets=2, grid_size=16))
