"""Tier 3: contract tests of ActiveLocalizationEnv (specs, resets, seeds, bounds, validation)."""

from __future__ import annotations

import itertools
import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs, step_mdp

from activeloc import ActiveLocalizationEnv
from activeloc import belief as B
from activeloc.sensors import wrap_angle

L = 20.0
STATE_KEYS = (
    "robot_position",
    "measurement",
    "target_estimate",
    "log_belief",
    "target_position",
    "localization_error",
    "episode_step",
    "done",
    "terminated",
    "truncated",
)


def make(batch_size=(), seed=0, num_targets=2, sensor="bearing", grid_size=16, **kwargs):
    return ActiveLocalizationEnv(
        num_targets, sensor, batch_size=batch_size, seed=seed, grid_size=grid_size, **kwargs
    )


def random_headings(batch_size, seed=123, scale=math.pi):
    g = torch.Generator().manual_seed(seed)

    def policy(td):
        return td.set("action", (torch.rand((*batch_size, 1), generator=g) * 2 - 1) * scale)

    return policy


def fixed_headings(actions):
    """A policy replaying ``actions`` (T, *B, 1) in order, restarting with every rollout."""
    it = iter(())

    def policy(td):
        nonlocal it
        if td["episode_step"].eq(0).all():
            it = iter(actions)
        return td.set("action", next(it).clone())

    return policy


# ------------------------------------------------------------------------------------ specs
@pytest.mark.parametrize("batch_size", [(), (3,)], ids=["B=()", "B=(3,)"])
@pytest.mark.parametrize(
    "sensor,motion,reward",
    list(itertools.product(["bearing", "range"], ["static", "brownian"], ["error", "belief"])),
)
def test_check_env_specs(sensor, motion, reward, batch_size):
    env = make(batch_size, sensor=sensor, target_motion=motion, reward=reward)
    check_env_specs(env, seed=0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"target_motion": "brownian", "predict": True},
        {"estimator": "mean"},
        {"estimator": "corner", "start_init": "center"},
        {"start_init": "uniform", "target_init": "uniform", "num_targets": 1},
        {"clamp_robot": False, "measure_at_reset": False},
        {"terminate_error": 1.0, "sensor": "range"},
        {"target_motion": "brownian", "error_reference": "initial"},
        {"error_reference": "initial", "sensor": "range"},
    ],
    ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()),
)
def test_check_env_specs_options(kwargs):
    check_env_specs(make((2, 3), **kwargs), seed=0)


def test_rollout_shapes_follow_the_contract():
    env = make((4,), num_targets=3, grid_size=8)
    td = env.rollout(5, random_headings((4,)))
    shapes = {
        "robot_position": (2,),
        "measurement": (3,),
        "target_estimate": (3, 2),
        "log_belief": (3, 8, 8),
        "target_position": (3, 2),
        "localization_error": (3,),
        "episode_step": (1,),
        "action": (1,),
    }
    for key, tail in shapes.items():
        assert td[key].shape == (4, 5, *tail), key
    for key in ("reward", "done", "terminated", "truncated"):
        assert td["next", key].shape == (4, 5, 1), key
    assert td["log_belief"].dtype == torch.float32
    assert "step_count" not in td.keys(True)  # left free for TorchRL's StepCounter


# ----------------------------------------------------------------------------- partial reset
def advance(env, steps, seed=7):
    td = env.reset()
    policy = random_headings(env.batch_size, seed)
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(policy(td))
    return td


@pytest.mark.parametrize("batch_size", [(4,), (2, 2)])
def test_partial_reset_leaves_unmasked_envs_bitwise_equal(batch_size):
    env = make(batch_size, max_steps=100)
    td = advance(env, 3)
    before = td.clone()
    mask = torch.tensor([True, False, True, False]).reshape(*batch_size, 1)
    td.set("_reset", mask)
    out = env.reset(td)
    keep, reset = ~mask[..., 0], mask[..., 0]
    for key in STATE_KEYS:
        assert torch.equal(out[key][keep], before[key][keep]), key
    assert (out["episode_step"][reset] == 0).all()
    assert not out["done"].any()
    assert not torch.equal(out["target_position"][reset], before["target_position"][reset])
    # a reset env holds exactly one fused measurement, taken from its new start
    p = env.params
    xs = B.cell_centers(p.grid_size, p.area_size)
    field = env.sensor.field(out["robot_position"][reset], xs, xs)
    fresh = B.filter_update(
        torch.zeros_like(out["log_belief"][reset]),
        field,
        out["measurement"][reset],
        env.sensor,
        p.sigma,
    )
    assert torch.allclose(out["log_belief"][reset], fresh, atol=1e-5)


def test_partial_reset_with_scalar_batch():
    env = make(())
    td = advance(env, 2)
    before = td.clone()
    out = env.reset(td.set("_reset", torch.tensor([False])))
    for key in STATE_KEYS:
        assert torch.equal(out[key], before[key]), key
    out = env.reset(td.set("_reset", torch.tensor([True])))
    assert out["episode_step"].item() == 0


def test_step_and_maybe_reset_resets_only_finished_envs():
    env = make((4,), max_steps=5)
    td = env.reset()
    # All state lives in the tensordict, so staggered horizons are just staggered step counters.
    td["episode_step"] = torch.tensor([[4], [0], [2], [4]])
    td_step, td_next = env.step_and_maybe_reset(random_headings((4,))(td))
    finished = torch.tensor([True, False, False, True])
    assert torch.equal(td_step["next", "truncated"][:, 0], finished)
    assert torch.equal(td_step["next", "done"][:, 0], finished)
    for key in STATE_KEYS:
        assert torch.equal(td_next[key][~finished], td_step["next", key][~finished]), key
    assert td_next["episode_step"][:, 0].tolist() == [0, 1, 3, 0]
    assert not td_next["done"].any()
    fresh, stale = td_next["log_belief"][finished], td_step["next", "log_belief"][finished]
    assert not torch.equal(fresh, stale)


def test_rollout_without_break_resets_each_env_at_its_own_horizon():
    env = make((3,), max_steps=5)
    td0 = env.reset()
    start = torch.tensor([0, 2, 4])
    td0["episode_step"] = start.unsqueeze(-1)
    T = 12
    td = env.rollout(
        T, random_headings((3,)), tensordict=td0, auto_reset=False, break_when_any_done=False
    )
    assert td.shape == (3, T)
    t = torch.arange(T)
    expected = (start[:, None] + t[None, :]) % 5  # (3, T): root step counter of every env
    assert torch.equal(td["episode_step"][..., 0], expected)
    assert torch.equal(td["next", "truncated"][..., 0], expected == 4)
    for i in range(3):
        for k in range(T - 1):
            carried = torch.equal(td["log_belief"][i, k + 1], td["next", "log_belief"][i, k])
            assert carried == (expected[i, k] != 4).item(), (i, k)


def test_rollout_from_reset_with_short_horizon():
    td = make((2,), max_steps=4).rollout(10, random_headings((2,)), break_when_any_done=False)
    assert torch.equal(td["episode_step"][..., 0], (torch.arange(10) % 4).expand(2, 10))


# ------------------------------------------------------------------------------------ seeding
def seeded_rollout(seed, **kwargs):
    g = torch.Generator().manual_seed(99)
    actions = (torch.rand(15, 3, 1, generator=g) * 2 - 1) * math.pi  # the same for every run
    env = make((3,), seed=seed, target_motion="brownian", **kwargs)
    return env, env.rollout(15, fixed_headings(actions))


def test_same_seed_same_rollout_other_seed_different():
    _, a = seeded_rollout(0)
    _, b = seeded_rollout(0)
    _, c = seeded_rollout(1)
    assert (a == b).all()
    for key in ("target_position", "robot_position", "measurement"):
        assert not torch.equal(a[key], c[key]), key
    env, _ = seeded_rollout(5)
    env.set_seed(0)
    g = torch.Generator().manual_seed(99)
    actions = (torch.rand(15, 3, 1, generator=g) * 2 - 1) * math.pi
    assert (env.rollout(15, fixed_headings(actions)) == a).all()


# ------------------------------------------------------------------------------------- bounds
def test_robot_and_targets_stay_in_area_over_long_brownian_rollout():
    env = make(
        (8,), grid_size=8, max_steps=10_000, target_motion="brownian", target_motion_variance=2.0
    )
    td = env.rollout(300, random_headings((8,)), break_when_any_done=False)
    for key in ("robot_position", "target_position", "target_estimate"):
        for x in (td[key], td["next", key]):
            assert (x >= 0).all() and (x <= L).all(), key
    # the walls are hit: a target that never reached them would not test the reflection
    q = td["next", "target_position"]
    assert (q < 1.0).any() and (q > L - 1.0).any()


def test_robot_clamped_at_the_corner_and_free_without_clamp():
    def toward_corner(td):
        return td.set("action", torch.full((2, 1), math.pi / 4))

    td = make((2,), max_steps=200).rollout(100, toward_corner)
    assert torch.equal(td["next", "robot_position"][:, -1], torch.full((2, 2), L))
    td = make((2,), max_steps=200, clamp_robot=False).rollout(100, toward_corner)
    assert (td["next", "robot_position"][:, -1] > L).all()


@pytest.mark.slow
@pytest.mark.parametrize("noise_std", [0.01, 100.0])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_beliefs_stay_finite_over_1000_steps(sensor, noise_std):
    env = make((2,), sensor=sensor, grid_size=8, max_steps=1000, noise_std=noise_std)
    td = env.rollout(1000, random_headings((2,)), break_when_any_done=False)
    lb = td["next", "log_belief"]
    assert torch.isfinite(lb).all()
    assert torch.equal(lb.amax(dim=(-2, -1)), torch.zeros(lb.shape[:-2]))
    assert torch.isfinite(td["next", "localization_error"]).all()
    assert torch.isfinite(td["next", "reward"]).all()
    assert td["next", "truncated"][:, -1].all() and not td["next", "truncated"][:, :-1].any()


def test_predict_with_tiny_noise_stays_finite():
    env = make(
        (2,), grid_size=8, max_steps=300, noise_std=0.01, target_motion="brownian", predict=True
    )
    td = env.rollout(300, random_headings((2,)))
    assert torch.isfinite(td["next", "log_belief"]).all()


# -------------------------------------------------------------------------- horizon and done
def test_truncated_exactly_at_max_steps():
    env = make((2,), max_steps=5)
    td = env.rollout(5, random_headings((2,)), break_when_any_done=False)
    expected = torch.tensor([False, False, False, False, True]).expand(2, 5)
    assert torch.equal(td["next", "truncated"][..., 0], expected)
    assert torch.equal(td["next", "done"][..., 0], expected)
    assert not td["next", "terminated"].any()
    assert torch.equal(td["next", "episode_step"][..., 0], torch.arange(1, 6).expand(2, 5))
    assert env.rollout(20, random_headings((2,))).shape == (2, 5)


def test_terminate_error_gives_terminated():
    env = make((2,), terminate_error=1e3)  # every error is below: ends after one step
    td = env.rollout(10, random_headings((2,)))
    assert td.shape == (2, 1)
    assert td["next", "terminated"].all() and td["next", "done"].all()
    assert not td["next", "truncated"].any()
    env = make((16,), terminate_error=3.0, sensor="range")
    td = env.step(random_headings((16,))(env.reset()))
    below = td["next", "localization_error"].mean(-1, keepdim=True) < 3.0
    assert torch.equal(td["next", "terminated"], below)
    assert torch.equal(td["next", "done"], below | td["next", "truncated"])
    assert not make((2,)).rollout(10, random_headings((2,)))["next", "terminated"].any()


# ------------------------------------------------------------------------------------ actions
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_action_raises(bad):
    env = make((3,))
    td = env.reset()
    td["action"] = torch.tensor([[0.1], [bad], [0.2]])
    with pytest.raises(ValueError, match="action"):
        env.step(td)


@pytest.mark.parametrize("turns", [1, -2, 10])
def test_heading_is_periodic(turns):
    a = torch.tensor([[0.3], [-2.9], [3.1]])
    out = []
    for action in (a, a + 2 * math.pi * turns):
        env = make((3,), seed=11, start_init="center")  # away from the walls: no clamping
        start = env.reset()
        out.append(env.step(start.set("action", action))["next"])
    assert torch.allclose(out[0]["robot_position"], out[1]["robot_position"], atol=1e-5)
    assert torch.allclose(out[0]["measurement"], out[1]["measurement"], atol=1e-4)
    step = out[1]["robot_position"] - start["robot_position"]
    assert torch.allclose(step, 0.5 * torch.cat((a.cos(), a.sin()), -1), atol=1e-5)


# --------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"num_targets": 0}, "num_targets must be an integer >= 1"),
        ({"num_targets": 1.5}, "num_targets"),
        ({"noise_std": 0.0}, "noise_std.*> 0"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"noise_std": float("nan")}, "noise_std"),
        ({"grid_size": 1}, "grid_size must be an integer >= 2"),
        ({"area_size": 0.0}, "area_size.*> 0"),
        ({"area_size": -5.0}, "area_size"),
        ({"step_size": 0.0}, "step_size.*> 0"),
        ({"max_steps": 0}, "max_steps must be an integer >= 1"),
        ({"sensor": "sonar"}, "sensor.*bearing.*range"),
        ({"target_motion": "jump"}, "target_motion.*brownian.*static"),
        ({"reward": "money"}, "reward.*belief.*error"),
        ({"estimator": "median"}, "estimator.*argmax"),
        ({"start_init": "moon"}, "start_init.*ring"),
        ({"target_init": "moon"}, "target_init.*central"),
        ({"target_motion": "brownian", "target_motion_variance": 0.0}, "target_motion_variance"),
        ({"terminate_error": -1.0}, "terminate_error"),
        ({"error_reference": "start"}, "error_reference.*current.*initial"),
        ({"batch_size": (10**6,), "grid_size": 200}, "grid_size=200.*GiB"),
    ],
)
def test_bad_parameters_are_rejected_by_name(kwargs, match):
    kwargs = {"num_targets": 2, "sensor": "bearing", "grid_size": 8, **kwargs}
    with pytest.raises(ValueError, match=match):
        ActiveLocalizationEnv(**kwargs)


def test_unknown_keyword_is_rejected_by_name():
    with pytest.raises(TypeError, match="unknown keyword.*grid_sise"):
        ActiveLocalizationEnv(2, grid_sise=16)


# ------------------------------------------------------------------------------------ rewards
def test_belief_reward_is_minus_mean_image():
    td = make((3,), reward="belief").rollout(6, random_headings((3,)))
    img = B.belief_image(td["next", "log_belief"])  # (3, 6, G, G)
    expected = -img.mean(dim=(-2, -1)).unsqueeze(-1)
    assert torch.allclose(td["next", "reward"], expected, atol=1e-6)
    assert (td["next", "reward"] < 0).all() and (td["next", "reward"] >= -1).all()


def test_error_reward_is_minus_mean_error():
    td = make((3,), reward="error", sensor="range").rollout(6, random_headings((3,)))
    nxt = td["next"]
    err = (nxt["target_estimate"] - nxt["target_position"]).norm(dim=-1)
    assert torch.allclose(nxt["localization_error"], err, atol=1e-6)
    assert torch.allclose(nxt["reward"], -err.mean(-1, keepdim=True), atol=1e-6)


# ------------------------------------------------------------------------- random draws
@pytest.mark.parametrize("sensor,noise_std", [("bearing", None), ("range", None), ("range", 0.5)])
def test_measurement_noise_has_the_configured_std(sensor, noise_std):
    env = make((4000,), sensor=sensor, grid_size=2, noise_std=noise_std)
    td = env.reset()
    d = td["target_position"] - td["robot_position"].unsqueeze(-2)  # (4000, m, 2)
    if sensor == "bearing":
        e = wrap_angle(td["measurement"] - torch.atan2(d[..., 1], d[..., 0]))
    else:
        e = td["measurement"] - d.norm(dim=-1)
    sigma = env.params.sigma
    assert abs(e.mean().item()) < 0.05 * sigma
    assert e.std().item() == pytest.approx(sigma, rel=0.05)


def test_brownian_step_has_the_configured_variance():
    env = make((4000,), num_targets=1, grid_size=2, target_motion="brownian")
    td = env.step(random_headings((4000,))(env.reset()))
    step = td["next", "target_position"] - td["target_position"]  # far from the walls at first
    assert step.std().item() == pytest.approx(math.sqrt(0.1), rel=0.05)


def test_start_and_target_distributions():
    td = make((2000,), grid_size=2).reset()
    q, p = td["target_position"], td["robot_position"]
    assert (q >= L / 4).all() and (q <= 3 * L / 4).all()
    rho = (p - q.mean(-2)).norm(dim=-1)
    inside = ((p > 0) & (p < L)).all(-1)  # the clamp shortens rho only at the walls
    lo, hi = L / 2 * math.sqrt(0.5), L / 2 * math.sqrt(1.5)
    assert inside.float().mean() > 0.3
    assert (rho[inside] >= lo - 1e-4).all() and (rho[inside] <= hi + 1e-4).all()
    centre = make((5,), grid_size=2, start_init="center").reset()["robot_position"]
    assert torch.equal(centre, torch.full((5, 2), L / 2))
    spread = make((2000,), grid_size=2, target_init="uniform").reset()["target_position"]
    assert (spread < L / 4).any() and (spread > 3 * L / 4).any()


def test_authors_conventions_switch():
    from activeloc.env import AUTHORS_CONVENTIONS

    env = make(batch_size=(3,), grid_size=20, **AUTHORS_CONVENTIONS)
    check_env_specs(env)
    td = env.reset()
    # No measurement at reset: the belief is still the uniform prior, and the corner estimate
    # averages the lower-left corners of all (tied) cells: (L - L/G) / 2 on both axes.
    assert torch.equal(td["log_belief"], torch.zeros_like(td["log_belief"]))
    expected = (L - L / 20) / 2
    assert torch.allclose(td["target_estimate"], torch.full_like(td["target_estimate"], expected))
    # No clamp: a robot driven west for long enough leaves the area.
    td["robot_position"] = torch.full_like(td["robot_position"], 0.2)
    td["action"] = torch.full((3, 1), math.pi)
    out = env.step(td)["next"]
    assert (out["robot_position"][:, 0] < 0).all()


def test_an_action_that_requires_grad_steps_like_plain_data(tiny_env):
    # A policy called outside no_grad hands the env a heading with a graph; the 200 x 200
    # chunked kernels write into recycled buffers with out=, which autograd refuses.
    env, twin = tiny_env(grid_size=200, batch_size=(1,)), tiny_env(grid_size=200, batch_size=(1,))
    heading = torch.full((1, 1), 0.3, requires_grad=True)
    out = env.step(env.reset().set("action", heading * 2))["next"]
    ref = twin.step(twin.reset().set("action", torch.full((1, 1), 0.6)))["next"]  # same seed
    assert torch.equal(out["log_belief"], ref["log_belief"])
    assert not out["robot_position"].requires_grad


# ---------------------------------------------------------------------------- error reference
def test_error_against_initial_positions_on_moving_targets():
    kw = dict(batch_size=(4,), target_motion="brownian", target_motion_variance=0.5)
    cur, ini = make(**kw), make(**kw, error_reference="initial")
    tc, ti = cur.reset(), ini.reset()
    assert "initial_target_position" not in tc.keys()
    start = ti["target_position"].clone()
    assert torch.equal(ti["initial_target_position"], start)
    assert torch.equal(tc["localization_error"], ti["localization_error"])  # equal at reset

    def policy(td):
        return td.set("action", torch.full((4, 1), 0.3))

    for _ in range(6):
        tc, ti = cur.step(policy(tc))["next"], ini.step(policy(ti))["next"]
    # Same seed, same draws: the episodes agree, only the error's reference point differs.
    assert torch.equal(tc["target_estimate"], ti["target_estimate"])
    assert torch.equal(ti["initial_target_position"], start)
    assert not torch.equal(ti["target_position"], start)  # the targets did move
    est = ti["target_estimate"]
    assert torch.allclose(ti["localization_error"], (est - start).norm(dim=-1))
    assert torch.allclose(tc["localization_error"], (est - tc["target_position"]).norm(dim=-1))
    assert not torch.allclose(tc["localization_error"], ti["localization_error"])
    assert torch.allclose(ti["reward"][..., 0], -ti["localization_error"].mean(-1))


def test_error_reference_changes_nothing_for_static_targets():
    cur, ini = make((3,)), make((3,), error_reference="initial")
    headings = [torch.full((3, 1), 1.0)] * 5
    a = cur.rollout(5, fixed_headings(headings))
    b = ini.rollout(5, fixed_headings(headings))
    assert torch.equal(a["next", "localization_error"], b["next", "localization_error"])
    assert torch.equal(a["next", "reward"], b["next", "reward"])


def test_partial_reset_renews_the_initial_positions_of_reset_envs_only():
    env = make((3,), target_motion="brownian", error_reference="initial")
    td = env.reset()
    td = step_mdp(env.step(td.set("action", torch.zeros(3, 1))))
    before = td["initial_target_position"].clone()
    td["_reset"] = torch.tensor([[True], [False], [False]])
    after = env.reset(td)["initial_target_position"]
    assert torch.equal(after[1:], before[1:])
    assert not torch.equal(after[0], before[0])
