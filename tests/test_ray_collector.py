"""collector.kind=ray: a local 2-worker Ray cluster through make_collector and through a recipe.

Skipped without ``ray`` (``pip install -e ".[ray]"``). Each test starts its own local cluster
(about 20 s on a 2-core machine: the head node and two actors that import torch) and stops it.
"""

from __future__ import annotations

import math

import pytest
import torch
from test_ppo_recipe import ppo_config
from test_recipes import config, recipe

from activeloc import training as T
from activeloc.checkpoint import load_checkpoint
from activeloc.models import make_actor

pytestmark = pytest.mark.slow  # recipes end to end

ray = pytest.importorskip("ray")

RAY = ["collector.kind=ray", "collector.num_workers=2"]


def test_ray_workers_get_the_drivers_weights_frames_and_their_own_seeds():
    # TINY: 4 envs, batches of 40 frames = 2 actors x 4 envs x 5 steps, 160 frames in all; the
    # first 40 frames are uniformly random headings (20 per actor).
    # The tanh heading: one bias gives one known heading, wrap(k pi tanh(bias)).
    cfg = config("config_multimodal", [*RAY, "model.heading=tanh"])
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    actor = make_actor(spec)
    last = actor[0].module.head[-1]  # the final Linear: zero weights, so action = f(bias)
    biases = [0.1, -0.3, 0.5, -0.7]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(biases[0])
    collector = T.make_collector(cfg, env, actor)
    assert ray.is_initialized()  # collector.ray_address=null started a local cluster
    headings, frames = [], 0
    try:
        for i, batch in enumerate(collector):
            assert batch.shape == (2, 4, 5)  # (actors, envs, steps)
            frames += batch.numel()
            headings.append(batch["action"].unique())
            starts = batch["robot_position"][..., 0, :].reshape(-1, 2)
            assert starts.unique(dim=0).shape[0] == 8  # 2 actors x 4 envs, seeded differently
            with torch.no_grad():
                last.bias.fill_(biases[(i + 1) % len(biases)])  # the next batch must use it
    finally:
        collector.shutdown()
    assert frames == 160 and len(headings) == 4
    assert not ray.is_initialized()  # the cluster make_collector started is stopped again
    assert headings[0].numel() > 30  # init_random_frames: random headings, not the actor's
    k = spec.heading_scale * math.pi
    for got, bias in zip(headings[1:], biases[1:], strict=True):
        expect = math.remainder(k * math.tanh(bias), 2 * math.pi)  # the wrapped heading
        assert got.tolist() == pytest.approx([expect], abs=1e-5), bias


def test_ppo_recipe_on_two_ray_workers(tmp_path):
    cfg = ppo_config([*RAY, f"run_dir={tmp_path}", "optim.ppo_epochs=1"])
    out = recipe("ppo_image").train(cfg)
    state = load_checkpoint(out["checkpoint"])
    assert state["progress"] == {"frames": 160, "updates": 8}  # 4 batches x 1 epoch x 2
    assert set(out["results"]) == {"ppo", "random"}
    rewards = [v for _, v in state["history"]["train/episode_reward"]]
    assert rewards and all(math.isfinite(v) for v in rewards)
    assert not ray.is_initialized()
