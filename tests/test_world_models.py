"""Actors in worlds with obstacles: the spec follows the env, and a deployed actor runs there."""

import pytest
import torch
from hydra import compose, initialize_config_dir

from activeloc import ActiveLocalizationEnv
from activeloc.checkpoint import CheckpointError, DeployedActor, _check_env
from activeloc.models import ModelSpec, make_actor
from activeloc.training import make_model_spec
from tests.test_experiments import RECIPES


def test_a_forest_experiment_builds_a_world_spec():
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        cfg = compose("config_distill", overrides=["+experiment=distill_forest_bearing_m2"])
    spec = make_model_spec(cfg)
    assert spec.world_obs and spec.max_range == 8.0 and spec.obs == "image"


@pytest.mark.parametrize("obs", ["multimodal", "image"])
def test_a_world_actor_runs_on_a_world_env_and_is_refused_elsewhere(obs):
    spec = ModelSpec(obs=obs, num_targets=2, world_obs=True, max_range=6.0)
    actor = DeployedActor(spec, make_actor(spec).eval())
    env = ActiveLocalizationEnv(
        2, grid_size=32, batch_size=(3,), num_obstacles=5, max_range=6.0, seed=0
    )
    _check_env(spec, env, "x.pt")
    td = env.rollout(3, actor)
    assert td["action"].shape == (3, 3, 1) and torch.isfinite(td["action"]).all()
    with pytest.raises(CheckpointError, match="world"):
        _check_env(spec, ActiveLocalizationEnv(2, grid_size=32), "x.pt")
    with pytest.raises(CheckpointError, match="max_range"):
        _check_env(spec, ActiveLocalizationEnv(2, grid_size=32, max_range=5.0), "x.pt")


def test_target_sum_actors_are_refused_in_a_world():
    with pytest.raises(ValueError, match="actor_net"):
        ModelSpec(obs="multimodal", actor_net="target_sum", world_obs=True)
