"""Paper-sized checks (200 x 200 grids), marked ``integration``: ``pytest -m integration``.

The unit tiers run on 16-32 cell grids; these run the paper's grid once each: the filter
against the NumPy reference, a full planner episode, and one TD3 update of each paper config.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import numpy_reference as R
import pytest
import torch
from test_filter_reference import (
    assert_close_to_reference,
    assert_estimates_consistent,
    per_env,
    random_headings,
    trajectory,
)
from test_recipes import RECIPES

from activeloc import ActiveLocalizationEnv
from activeloc import training as T
from activeloc.planners import make_planner

pytestmark = pytest.mark.integration
G, L = 200, 20.0  # the paper's grid


@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_the_paper_sized_filter_matches_the_numpy_reference(sensor):
    steps = 8
    env = ActiveLocalizationEnv(2, sensor, grid_size=G, area_size=L, batch_size=(2,), seed=11)
    td = env.rollout(steps, random_headings((2,), 12), break_when_any_done=False)
    for one in per_env(td, (2,)):
        robots, z = trajectory(one, "robot_position"), trajectory(one, "measurement")
        beliefs = trajectory(one, "log_belief")  # (steps + 1, m, 200, 200)
        ref = R.run_filter(sensor, robots, z, env.params.sigma, G, L)
        assert_close_to_reference(beliefs, ref)
        estimates = trajectory(one, "target_estimate")
        for t in range(steps + 1):
            assert_estimates_consistent(estimates[t], beliefs[t], ref[t])


def test_a_paper_sized_greedy_local_episode_localizes_both_targets():
    env = ActiveLocalizationEnv(2, "bearing", grid_size=G, batch_size=(1,), seed=0)
    policy = make_planner("greedy-local", env)
    td = env.rollout(env.params.max_steps, policy, break_when_any_done=False)
    assert td.shape == (1, 50) and bool(td["next", "truncated"][0, -1])
    final = td["next", "localization_error"][0, -1]  # (m,)
    # Greedy-Local's mean final error over 100 paper-sized episodes is 0.06 (docs/results.md)
    # and random headings' 2.5; one bad episode would be well above 1.
    assert torch.isfinite(final).all() and final.max() < 1.0
    start = td["localization_error"][0, 0]
    assert final.mean() < start.mean()


@pytest.mark.parametrize(
    "name, obs", [("config_image_paper", "image"), ("config_multimodal_paper", "multimodal")]
)
def test_one_td3_update_of_each_paper_config(name, obs):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        # Two envs instead of 32 keep the 200 x 200 beliefs of the rollout small; 8 samples
        # instead of 100 keep ResNet-34's update to seconds on a CPU (100 took over a minute).
        overrides = ["env.num_envs=2", "num_threads=1", "optim.batch_size=8"]
        cfg = compose(config_name=name, overrides=[*overrides, "replay_buffer.size=1000"])
    T.validate_config(cfg, obs=obs)
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    assert env.base_env.params.grid_size == G
    actor, encoder, policy, critic = T.td3.make_networks(spec)
    loss, target_updater = T.td3.make_loss(cfg, spec, policy, critic)
    optim = T.td3.make_optimizers(cfg, loss, encoder)
    with torch.no_grad():  # as in a collector
        exploration = T.td3.make_exploration(cfg, spec, actor)
        batch = env.rollout(10, exploration, break_when_any_done=False)  # 20 transitions
    buffer = T.make_replay_buffer(cfg, "cpu")
    buffer.extend(T.to_transitions(batch, spec.obs_keys))
    sample = buffer.sample()
    assert sample.shape == (cfg.optim.batch_size,)
    before = [p.detach().clone() for p in optim["actor"].param_groups[0]["params"]]
    sys.path.insert(0, str(RECIPES))
    from td3_image import make_update  # the recipes' update

    out = make_update(cfg, loss, target_updater, optim, encoder, policy)(sample, True)
    assert math.isfinite(out["train/q_loss"].item())
    assert math.isfinite(out["train/actor_loss"].item())
    after = optim["actor"].param_groups[0]["params"]
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))
    action = actor(sample.select(*spec.obs_keys))["action"]
    assert np.all(np.abs(action.detach().numpy()) <= math.pi + 1e-6)
