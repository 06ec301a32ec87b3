"""Tier 2: the batched env filter against the slow float64 NumPy reference in numpy_reference.py.

The env's own robot positions and measurements (at reset and under "next") are fed to the
reference, so the comparison isolates the filter, estimate, error and reward arithmetic from
the randomness. The env works in float32: its log beliefs reach ~ -3e3 after 20 steps and agree
with float64 to ~1e-5 relative, so the tolerance is relative to the magnitude of each cell.
"""

from __future__ import annotations

import math

import numpy as np
import numpy_reference as R
import pytest
import torch

from activeloc import ActiveLocalizationEnv
from activeloc import belief as B

L, G, M, T = 20.0, 32, 3, 20
REL_TOL = 2e-4  # |env - ref| <= REL_TOL (1 + |ref|): ~15x the float32 error measured here


def random_headings(batch_size, seed):
    g = torch.Generator().manual_seed(seed)

    def policy(td):
        return td.set("action", (torch.rand((*batch_size, 1), generator=g) * 2 - 1) * math.pi)

    return policy


def per_env(td, batch_size):
    """Split a rollout of batch (*B, T) into single-env rollouts of batch (T,)."""
    return list(td.reshape(-1, td.shape[-1]).unbind(0)) if batch_size else [td]


def trajectory(td, key):
    """The value of ``key`` at reset followed by its value after each step -> (T + 1, ...)."""
    return torch.cat((td[key][:1], td["next", key])).double().numpy()


def rollout(batch_size, seed=0, **kwargs):
    env = ActiveLocalizationEnv(batch_size=batch_size, seed=seed, **kwargs)
    td = env.rollout(T, random_headings(batch_size, seed + 100), break_when_any_done=False)
    return env, td


def assert_close_to_reference(actual, ref):
    err = np.abs(actual - ref)
    bound = REL_TOL * (1.0 + np.abs(ref))
    worst = np.unravel_index(np.argmax(err / bound), err.shape)
    assert (err <= bound).all(), f"log belief off by {err[worst]:.3g} at {worst}, ref {ref[worst]}"


def assert_estimates_consistent(est, env_belief, ref_belief):
    """est (m, 2) picked by the env is the reference argmax of the env's own belief, and a cell
    the float64 reference also rates maximal up to the tolerance (near-ties may flip)."""
    m = est.shape[0]
    cell = L / env_belief.shape[-1]  # the grid of the belief given, not only this module's G
    np.testing.assert_allclose(est, R.estimate_argmax(env_belief, L), atol=1e-5)
    ref_est = R.estimate_argmax(ref_belief, L)
    for i in range(m):
        col, row = (est[i] / cell).astype(int)
        top = ref_belief[i].max()
        assert ref_belief[i, row, col] >= top - 2 * REL_TOL * (1 + abs(top))
        runner_up = np.sort(ref_belief[i].ravel())[-2]
        if top - runner_up > 4 * REL_TOL * (1 + abs(top)):  # no near-tie: the same cell
            np.testing.assert_allclose(est[i], ref_est[i], atol=1e-5)


# Rewards alternate with the motion so that each sensor meets both rewards.
@pytest.mark.parametrize("batch_size", [(), (5,)], ids=["B=()", "B=(5,)"])
@pytest.mark.parametrize("motion", ["static", "brownian"])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_filter_matches_numpy_reference(sensor, motion, batch_size):
    reward = "error" if motion == "static" else "belief"
    env, td = rollout(
        batch_size,
        num_targets=M,
        sensor=sensor,
        grid_size=G,
        area_size=L,
        target_motion=motion,
        reward=reward,
    )
    assert td.shape == (*batch_size, T)
    sigma = env.params.sigma
    for one in per_env(td, batch_size):
        robots, z = trajectory(one, "robot_position"), trajectory(one, "measurement")
        beliefs = trajectory(one, "log_belief")  # (T + 1, m, G, G)
        estimates = trajectory(one, "target_estimate")
        targets = trajectory(one, "target_position")
        errors = trajectory(one, "localization_error")
        ref = R.run_filter(sensor, robots, z, sigma, G, L)
        assert_close_to_reference(beliefs, ref)
        # the root of step t + 1 is the "next" of step t, bit for bit
        assert torch.equal(one["log_belief"][1:], one["next", "log_belief"][:-1])
        actions = one["action"][:, 0].double().numpy()
        for t in range(T):
            np.testing.assert_allclose(
                robots[t + 1], R.move(robots[t], actions[t], 0.5, L), atol=1e-5
            )
        for t in range(T + 1):
            assert_estimates_consistent(estimates[t], beliefs[t], ref[t])
            np.testing.assert_allclose(
                errors[t], np.linalg.norm(estimates[t] - targets[t], axis=-1), atol=1e-5
            )
        rewards = one["next", "reward"][:, 0].double().numpy()
        if reward == "error":
            expected = -errors[1:].mean(-1)
        else:
            expected = np.array([-R.belief_image(beliefs[t]).mean() for t in range(1, T + 1)])
        np.testing.assert_allclose(rewards, expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("estimator", ["mean", "corner"])
def test_other_estimators_match_reference(estimator):
    ref_fn = {"mean": R.estimate_mean, "corner": R.estimate_corner}[estimator]
    _, td = rollout((4,), seed=3, num_targets=2, grid_size=G, area_size=L, estimator=estimator)
    for one in per_env(td, (4,)):
        beliefs = trajectory(one, "log_belief")
        estimates = trajectory(one, "target_estimate")
        for t in range(T + 1):
            np.testing.assert_allclose(estimates[t], ref_fn(beliefs[t], L), atol=1e-4)


def test_no_measurement_at_reset_starts_uniform():
    _, td = rollout((2,), seed=4, num_targets=2, grid_size=G, measure_at_reset=False)
    assert torch.equal(td["log_belief"][:, 0], torch.zeros(2, 2, G, G))
    for one in per_env(td, (2,)):
        robots = one["next", "robot_position"].double().numpy()
        z = one["next", "measurement"].double().numpy()
        ref = R.run_filter("bearing", robots, z, 0.2, G, L)
        assert_close_to_reference(one["next", "log_belief"].double().numpy(), ref)


def test_predict_matches_method_of_images():
    g = torch.Generator().manual_seed(5)
    lb = B.normalize(-torch.rand(2, 3, 20, 20, generator=g) * 8.0)  # (*B, m, G, G)
    lb[0, 0, :, :3] = 0.0  # mass piled against a wall
    for std in (0.5, 1.5, 4.0):
        out = B.predict(lb, std, 20.0).exp().double().numpy()
        for b in range(2):
            ref = np.exp(R.predict(lb[b].double().numpy(), std, 20.0))
            np.testing.assert_allclose(out[b], ref, atol=5e-3)


def test_brownian_with_prediction_matches_reference():
    steps = 10
    env = ActiveLocalizationEnv(
        2,
        "range",
        grid_size=G,
        area_size=L,
        batch_size=(3,),
        seed=6,
        target_motion="brownian",
        target_motion_variance=0.5,
        predict=True,
    )
    td = env.rollout(steps, random_headings((3,), 7))
    std = math.sqrt(0.5)
    for one in per_env(td, (3,)):
        robots, z = trajectory(one, "robot_position"), trajectory(one, "measurement")
        beliefs = trajectory(one, "log_belief")
        ref = R.run_filter("range", robots[:1], z[:1], 1.0, G, L)[0]
        for t in range(1, steps + 1):
            prior = R.predict(ref, std, L)  # blur first, then fuse the new measurement
            ref = R.normalize(prior + R.log_likelihood("range", robots[t], z[t], 1.0, G, L))
            np.testing.assert_allclose(np.exp(beliefs[t]), np.exp(ref), atol=1e-2)
