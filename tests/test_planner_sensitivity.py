"""benchmarks/planner_sensitivity.py: Greedy-Local with its scores perturbed before the argmax."""

from __future__ import annotations

import pytest
import torch
from test_recipes import benchmark

from activeloc.env import ActiveLocalizationEnv
from activeloc.evaluate import run_episodes
from activeloc.planners import make_planner

KW = dict(num_targets=2, sensor="range", grid_size=16, max_steps=6, target_motion="brownian")


def test_no_noise_is_greedy_local_and_noise_moves_the_robot():
    ps = benchmark("planner_sensitivity")
    env = ActiveLocalizationEnv(**KW, batch_size=(4,), seed=3)
    plain = run_episodes(env, make_planner("greedy-local", env))
    torch.testing.assert_close(ps.final_errors(KW, 0.0, 4, 3), plain.errors[:, -1].mean(-1))
    env = ActiveLocalizationEnv(**KW, batch_size=(4,), seed=3)
    noisy = run_episodes(env, ps.NoisyGreedyLocal(env, 0.5, seed=3))
    torch.testing.assert_close(noisy.targets, plain.targets)  # the same episodes
    assert not torch.allclose(noisy.robot, plain.robot)  # other headings
    with pytest.raises(ValueError, match="eps must be a number >= 0"):
        ps.NoisyGreedyLocal(env, -0.1)


def test_the_sweep_pairs_every_eps_with_the_first(tmp_path):
    ps = benchmark("planner_sensitivity")
    rows = ps.sweep(KW, [0.0, 0.5], episodes=3, seed=0)
    assert [r["eps"] for r in rows] == [0.0, 0.5]
    assert rows[0]["change"] == 0.0 and rows[0]["ratio"] == pytest.approx(1.0)
    assert rows[1]["change"] == pytest.approx(rows[1]["mean"] - rows[0]["mean"], abs=1e-6)


def test_the_heading_perturbation_aims_off_within_the_action_range():
    ps = benchmark("planner_sensitivity")
    env = ActiveLocalizationEnv(**KW, batch_size=(4,), seed=3)
    plain = run_episodes(env, make_planner("greedy-local", env))
    torch.testing.assert_close(
        ps.final_errors(KW, 0.0, 4, 3, perturb="heading"), plain.errors[:, -1].mean(-1)
    )
    env = ActiveLocalizationEnv(**KW, batch_size=(4,), seed=3)
    planner = ps.NoisyGreedyLocal(env, 30.0, seed=3, perturb="heading")
    td = env.reset()
    heading = planner(td)["action"]
    assert ((heading > -torch.pi) & (heading <= torch.pi)).all()  # wrap_angle's interval
    assert not torch.allclose(heading, make_planner("greedy-local", env)(td)["action"])
    with pytest.raises(ValueError, match="perturb must be one of"):
        ps.NoisyGreedyLocal(env, 1.0, perturb="bins")
