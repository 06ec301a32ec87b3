"""The belief statistics made in the belief step (``belief_statistics=True``).

The C++ kernel makes them in its pass over the belief; every kernel must give what
:func:`activeloc.belief.statistics` gives on the belief it returns, and the observation
transforms must read the same numbers whether the env made them or not.
"""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from activeloc import ActiveLocalizationEnv
from activeloc import belief as B
from activeloc.sensors import BearingSensor
from activeloc.transforms import make_env

KERNELS = ["cpp", "torch"]


def _mid_episode(sensor, grid, kernel, batch_size=(4,), steps=6, **kw):
    env = ActiveLocalizationEnv(
        num_targets=3,
        sensor=sensor,
        grid_size=grid,
        batch_size=batch_size,
        seed=3,
        belief_kernel=kernel,
        belief_statistics=True,
        **kw,
    )
    torch.manual_seed(0)
    return env, env.rollout(steps)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("grid", [32, 50])  # 50: rows that are not a whole number of groups
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_step_statistics_are_those_of_the_new_belief(sensor, grid, kernel):
    env, td = _mid_episode(sensor, grid, kernel)
    assert env.belief_kernel == kernel
    for part in (td, td["next"]):
        want = B.statistics_tensor(part["log_belief"], env.params.area_size)
        got = part["belief_statistics"]
        torch.testing.assert_close(got[..., :2], want[..., :2], rtol=0, atol=2e-5)  # means
        torch.testing.assert_close(got[..., 2:], want[..., 2:], rtol=1e-4, atol=2e-5)


def test_kernel_statistics_of_a_one_cell_and_a_flat_belief():
    # One cell far above the rest: no spread, no correlation, no entropy. A flat belief and a
    # huge noise: the uniform histogram's moments (L / sqrt(12) spread, log G^2 nats).
    one = torch.full((1, 2, 24, 24), -500.0)
    one[0, 0, 5, 7] = 0.0
    one[0, 1, 20, 3] = 0.0
    flat = torch.zeros(1, 1, 24, 24)
    for lb, noise in ((one, 0.2), (flat, 1e6)):
        cfg = B.KernelConfig(BearingSensor(), noise, 20.0, 24)
        m = lb.shape[1]
        stats = torch.empty(1, m, 6)
        new, *_ = B.make_measurement_step(cfg, "cpp")(
            lb, torch.tensor([[1.0, 1.0]]), torch.zeros(1, m), stats_out=stats
        )
        torch.testing.assert_close(stats, B.statistics_tensor(new, 20.0), rtol=1e-4, atol=1e-5)
    assert (stats[0, 0, 2:4] - 20.0 / 24 * (24**2 - 1) ** 0.5 / 12**0.5).abs().max() < 1e-3


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("batch_size", [(), (3,), (2, 3)])
def test_env_with_statistics_passes_torchrl_checks(kernel, batch_size):
    env = ActiveLocalizationEnv(
        num_targets=2,
        grid_size=16,
        batch_size=batch_size,
        seed=0,
        belief_kernel=kernel,
        belief_statistics=True,
    )
    check_env_specs(env)
    assert env.observation_spec["belief_statistics"].shape == (*batch_size, 2, 6)
    plain = ActiveLocalizationEnv(num_targets=2, grid_size=16, batch_size=batch_size)
    assert "belief_statistics" not in plain.observation_spec.keys()


def test_statistics_without_a_measurement_at_reset_are_the_uniform_priors():
    env, td = _mid_episode("bearing", 16, "cpp", measure_at_reset=False, steps=2)
    want = B.statistics_tensor(td["log_belief"][..., 0, :, :, :], env.params.area_size)
    torch.testing.assert_close(td["belief_statistics"][..., 0, :, :], want)


@pytest.mark.parametrize("obs", ["multimodal", "image"])
def test_observations_are_the_same_with_the_env_statistics_or_without(obs):
    def roll(with_env_stats):
        env = make_env(
            obs,
            image_size=16,
            belief_stats=True,
            num_targets=2,
            grid_size=32,
            batch_size=(4,),
            seed=5,
            belief_statistics=with_env_stats,
        )
        assert env.base_env.belief_statistics is with_env_stats
        torch.manual_seed(1)
        return env.rollout(6)

    a, b = roll(True), roll(False)
    key = "observation" if obs == "multimodal" else "belief_stats"
    torch.testing.assert_close(a["next", key], b["next", key], rtol=1e-4, atol=1e-5)
    # make_env asks the env for them exactly when the observation needs them
    assert make_env(obs, num_targets=2, grid_size=16).base_env.belief_statistics is False


def test_bad_belief_statistics_value_is_refused():
    with pytest.raises(ValueError, match="belief_statistics"):
        ActiveLocalizationEnv(num_targets=2, grid_size=16, belief_statistics="yes")


@pytest.mark.parametrize("kernel", KERNELS)
def test_an_env_with_statistics_pickles_for_worker_processes(kernel):
    import pickle

    env = ActiveLocalizationEnv(
        num_targets=2, grid_size=16, batch_size=(2,), belief_kernel=kernel, belief_statistics=True
    )
    copy = pickle.loads(pickle.dumps(env))
    assert copy.belief_kernel == kernel
    assert copy.rollout(3)["next", "belief_statistics"].shape == (2, 3, 2, 6)


def test_the_measure_op_refuses_bad_tensors(cpp_kernel):
    n, m, G = 2, 3, 8
    lb = torch.zeros(n, m, G, G)
    args = dict(
        robot=torch.zeros(n, 2),
        centres=B.cell_centers(G, 4.0),
        z=torch.zeros(n, m),
        out=torch.empty(n, m, G, G),
        cells=torch.empty(n, m, 2, dtype=torch.int64),
        image_mean=torch.empty(0),
        stats=torch.empty(0),
    )

    def call(**over):
        a = {**args, **over}
        torch.ops.activeloc.measure(
            over.get("lb", lb), a["robot"], a["centres"], a["z"], -12.5, 1, True, a["out"],
            a["cells"], a["image_mean"], a["stats"],
        )  # fmt: skip

    call()  # the good call runs
    bad = [
        (dict(lb=lb.double()), "log_belief must be float32"),
        (dict(lb=lb.transpose(-1, -2)), "log_belief must be contiguous"),
        (dict(robot=torch.zeros(n, 3)), "robot must have shape"),
        (dict(z=torch.zeros(n, m + 1)), "z must have shape"),
        (dict(cells=torch.empty(n, m, 2)), "cells must be a contiguous int64"),
        (dict(out=lb), "out must not overlap"),
        (dict(stats=torch.empty(n, m, 5)), "stats must have shape"),
    ]
    for over, message in bad:
        with pytest.raises(RuntimeError, match=message):
            call(**over)
    with pytest.raises(RuntimeError, match="field_kind"):
        torch.ops.activeloc.measure(lb, *list(args.values())[:3], -12.5, 3, True,
                                    *list(args.values())[3:])  # fmt: skip


def test_a_compile_that_fails_at_its_first_call_falls_back_and_says_so(monkeypatch):
    def failing(*args):
        raise RuntimeError("no compiler")

    monkeypatch.setattr(B, "_inductor_step", lambda config, cpu: failing)
    cfg = B.KernelConfig(BearingSensor(), 0.2, 20.0, 16)
    step = B.make_measurement_step(cfg, "compile")
    assert step.kernel == "compile"
    lb, robot, z = B.uniform_log_belief((2,), 1, 16), torch.ones(2, 2), torch.zeros(2, 1)
    stats = torch.empty(2, 1, 6)
    with pytest.warns(UserWarning, match="torch.compile failed"):
        got = step(lb, robot, z, True, stats_out=stats)
    assert step.kernel == "torch"
    want = B.measurement_step(cfg, lb, robot, z, True)
    for a, b in zip(got, want, strict=True):
        assert torch.equal(a, b)
    assert torch.equal(stats, B.statistics_tensor(want[0], 20.0))
