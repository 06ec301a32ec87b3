"""The evaluation harness in worlds with obstacles and limited sensing."""

import pytest
import torch

from activeloc import ActiveLocalizationEnv
from activeloc.evaluate import EvalConfig, evaluate, main, parse_env_options, run_episodes
from activeloc.fisher import path_info
from activeloc.planners import make_planner
from activeloc.sensors import make_sensor


def test_per_target_mask_drops_only_that_targets_measurements():
    sensor = make_sensor("bearing")
    g = torch.Generator().manual_seed(0)
    path = torch.rand(3, 6, 2, generator=g) * 20
    targets = torch.rand(3, 2, 2, generator=g) * 20
    mask = torch.rand(3, 6, 2, generator=g) > 0.5
    got = path_info(sensor, path, targets, 0.2, mask=mask)
    for i in range(2):
        want = path_info(sensor, path, targets[:, i : i + 1], 0.2, mask=mask[..., i])
        torch.testing.assert_close(got[:, i], want[:, 0])


def test_run_episodes_records_the_detections_and_the_bound_uses_them():
    env = ActiveLocalizationEnv(
        2, "bearing", grid_size=24, batch_size=(4,), num_obstacles=6, max_range=6.0, seed=0
    )
    stats = run_episodes(env, make_planner("random", env, seed=0))
    assert stats.detected is not None and stats.detected.shape == (4, 51, 2)
    assert not bool(stats.detected.all())  # a 6-unit range misses some targets
    res = evaluate(
        EvalConfig(
            policy="random",
            episodes=3,
            env=dict(num_targets=2, grid_size=24, num_obstacles=6, max_range=6.0),
        )
    )
    assert res["config"]["num_obstacles"] == 6 and res["config"]["max_range"] == 6.0


def test_env_options_read_pairs_and_the_forest_flag_refuses_a_second_count(capsys):
    assert parse_env_options(["obstacle_radius=0.2,0.5"]) == {"obstacle_radius": (0.2, 0.5)}
    with pytest.raises(ValueError, match="obstacle_radius"):
        parse_env_options(["obstacle_radius=a,b"])
    assert main(["--forest", "dense", "--env", "num_obstacles=3", "--episodes", "1"]) == 2
    assert "--forest sets num_obstacles" in capsys.readouterr().err
