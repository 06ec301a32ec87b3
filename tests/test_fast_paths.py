"""The CPU fast paths: the polynomial atan2, the output-buffer pool, the C++ and the compiled
belief kernels.

Each is checked against the plain path it replaces: ``torch.atan2``, fresh tensors, the torch
step (whole rollouts per ``belief_kernel``: ``tests/test_belief_kernel.py``). Speed is measured
in ``benchmarks/env_throughput.py``, not here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torchrl.collectors import Collector

from activeloc import ActiveLocalizationEnv
from activeloc.buffers import BufferPool
from activeloc.sensors import BearingSensor, poly_atan2


def test_poly_atan2_matches_torch_on_every_quadrant_axis_and_origin():
    g = torch.Generator().manual_seed(0)
    y = torch.randn(200_000, generator=g) * torch.logspace(-4, 3, 200_000)
    x = torch.randn(200_000, generator=g) * torch.logspace(3, -4, 200_000)
    special = torch.tensor([0.0, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0, 1e-30])
    ys = torch.cat([y, special, torch.tensor([1.0, 1.0, -1.0, -1.0])])
    xs = torch.cat([x, special.flip(0), torch.tensor([1.0, -1.0, 1.0, -1.0])])
    got, want = poly_atan2(ys, xs), torch.atan2(ys, xs)
    diff = (got - want).abs()
    diff = torch.minimum(diff, 2 * math.pi - diff)  # +pi and -pi are the same bearing
    assert diff.max() < 6e-7
    assert got.abs().max() <= math.pi
    assert poly_atan2(torch.zeros(1), torch.zeros(1)).item() == 0.0  # like torch.atan2(0, 0)
    # Exact diagonals and axes.
    for yy, xx, want_angle in [(1, 1, math.pi / 4), (1, 0, math.pi / 2), (0, -1, math.pi)]:
        got_angle = poly_atan2(torch.tensor([float(yy)]), torch.tensor([float(xx)])).item()
        assert got_angle == pytest.approx(want_angle, abs=3e-7)


def test_bearing_fused_field_is_the_field_within_rounding():
    s = BearingSensor()
    xs = (torch.arange(64) + 0.5) * (20.0 / 64)
    robot = torch.tensor([[0.0, 0.0], [10.0, 10.0], [xs[3].item(), xs[5].item()], [20.0, 3.3]])
    diff = (s.fused_field(robot, xs, xs) - s.field(robot, xs, xs)).abs()
    assert torch.minimum(diff, 2 * math.pi - diff).max() < 6e-7


def test_pool_reuses_a_buffer_only_once_nothing_else_holds_it():
    pool = BufferPool(size=2)
    a = pool.get((3, 4))
    b = pool.get((3, 4))
    assert a.data_ptr() != b.data_ptr() and pool.reused == 0
    a_ptr = a.data_ptr()
    del a
    c = pool.get((3, 4))
    assert c.data_ptr() == a_ptr and pool.reused == 1
    # Any other holder of the memory blocks reuse: a view, a NumPy array, a clone's source is not.
    view = c[1:]
    del c
    d = pool.get((3, 4))
    assert d.data_ptr() not in (a_ptr, b.data_ptr())
    del view, d
    arr = pool.get((3, 4)).numpy()
    e = pool.get((3, 4))
    assert e.data_ptr() != arr.__array_interface__["data"][0]
    assert isinstance(arr, np.ndarray)
    # Another shape or dtype never gets an old buffer.
    del e, arr, b
    assert pool.get((4, 3)).shape == (4, 3)
    assert pool.get((4, 3), torch.float64).dtype == torch.float64
    with pytest.raises(ValueError, match="size"):
        BufferPool(size=0)


def _no_pool(env):
    env._belief_pool.get = lambda shape, dtype=torch.float32: torch.empty(shape, dtype=dtype)
    return env


def test_rollouts_and_kept_steps_are_the_same_with_and_without_the_pool():
    def make(pool):
        env = ActiveLocalizationEnv(
            num_targets=2, grid_size=16, batch_size=(3,), max_steps=8, seed=0
        )
        return env if pool else _no_pool(env)

    torch.manual_seed(0)
    pooled = make(True).rollout(8, break_when_any_done=False)
    torch.manual_seed(0)
    fresh = make(False).rollout(8, break_when_any_done=False)
    assert torch.equal(pooled["next", "log_belief"], fresh["next", "log_belief"])
    assert torch.equal(pooled["log_belief"], fresh["log_belief"])

    def hand_loop(env):  # keeps every step's tensordict, sharing (not copying) its tensors
        torch.manual_seed(1)
        td = env.reset()
        kept = [td]
        for _ in range(6):
            td = env.step(td.set("action", env.action_spec.rand()))["next"].clone(False)
            kept.append(td)
        return kept

    env = make(True)
    kept, ref = hand_loop(env), hand_loop(make(False))
    assert env._belief_pool.reused == 0  # every old belief is still held
    assert len({k["log_belief"].data_ptr() for k in kept}) == 7
    for k, r in zip(kept, ref, strict=True):
        assert torch.equal(k["log_belief"], r["log_belief"])


def test_collector_reuses_buffers_and_matches_a_pool_free_run(tiny_env):
    def run(pool_size):
        env = tiny_env(max_steps=50, seed=3)
        if pool_size is None:
            env._belief_pool.get = lambda shape, dtype=torch.float32: torch.empty(
                shape, dtype=dtype
            )
        torch.manual_seed(0)
        collector = Collector(env, None, frames_per_batch=40, total_frames=120)
        batches = [b["next", "log_belief"].clone() for b in collector]
        collector.shutdown()
        return torch.cat(batches), env._belief_pool.reused

    pooled, reused = run(3)
    fresh, _ = run(None)
    assert reused > 0  # the collector drops old beliefs, so they were recycled
    assert torch.equal(pooled, fresh)


@pytest.mark.slow
def test_evaluate_belief_kernel_flag_gives_the_torch_numbers():
    import json
    import subprocess
    import sys

    args = [sys.executable, "-m", "activeloc.evaluate", "--policy", "random", "--grid-size", "16"]
    args += [
        "--max-steps",
        "5",
        "--num-targets",
        "2",
        "--episodes",
        "4",
        "--json",
        "--threads",
        "1",
    ]
    runs = {
        kernel: subprocess.run(
            [*args, "--belief-kernel", kernel], capture_output=True, text=True, timeout=600
        )
        for kernel in ("torch", "compile")
    }
    for run in runs.values():
        assert run.returncode == 0, run.stderr[-2000:]
    e, c = (json.loads(runs[k].stdout) for k in ("torch", "compile"))
    assert c["config"]["belief_kernel"] == "compile" and e["config"]["belief_kernel"] == "torch"
    assert c["error_curve"] == pytest.approx(e["error_curve"], abs=1e-4)


def _mid_episode(sensor, batch, grid, steps=5):
    env = ActiveLocalizationEnv(
        num_targets=3, sensor=sensor, grid_size=grid, batch_size=(batch,), seed=4
    )
    torch.manual_seed(2)
    td = env.reset()
    for _ in range(steps):
        td = env.step(td.set("action", env.action_spec.rand()))["next"]
    return env, td["log_belief"], td["robot_position"], td["measurement"]


def _fused_reference(cfg, lb, robot, z, need_image):
    """The eager torch step on the compiled kernels' field (the polynomial atan2)."""
    from activeloc import belief as B

    lb_flat, robots, zs, _ = B._flat_inputs(lb, robot, z)
    new, est, img = B._measure_field(cfg, lb_flat, cfg.field(robots, fused=True), zs, need_image)
    return new.view(lb.shape), est, img


def _assert_kernel_matches(got, want, need_image):
    # Same formulas in the same order; the field may differ by an ulp (hypot vs sqrt, FMA).
    torch.testing.assert_close(got[0], want[0], rtol=0, atol=2e-4)
    assert (got[0] == 0).sum() == (want[0] == 0).sum()  # one peak per target, normalized to 0
    gap = (got[1] - want[1]).abs()
    assert (gap > 1e-5).float().mean() < 0.05  # a near tie may flip to a neighbouring cell
    if need_image:
        torch.testing.assert_close(got[2], want[2], rtol=2e-5, atol=0)
    else:
        assert got[2] is None


@pytest.mark.parametrize("sensor", ["bearing", "range"])
@pytest.mark.parametrize("threads", [1, 2])
def test_cpu_kernel_matches_the_torch_step(sensor, threads, cpp_kernel):
    from activeloc import belief as B

    env, lb, robot, z = _mid_episode(sensor, batch=7, grid=40)
    cfg = env._kernel
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        for need_image in (True, False):
            want = _fused_reference(cfg, lb, robot, z, need_image)
            got = B._run_cpu_kernel(cfg, lb, robot, z, need_image)
            _assert_kernel_matches(got, want, need_image)
            eager = B.measurement_step(cfg, lb, robot, z, need_image)
            torch.testing.assert_close(got[0], eager[0], rtol=0, atol=2e-3)
    finally:
        torch.set_num_threads(old)
    # The input is left alone and a recycled output buffer is filled in place.
    before = lb.clone()
    out = torch.empty_like(lb)
    got = B._run_cpu_kernel(cfg, lb, robot, z, True, out)
    assert got[0].data_ptr() == out.data_ptr() and torch.equal(lb, before)


def test_cpu_kernel_image_mean_skips_only_cells_below_the_float_range(cpp_kernel):
    from activeloc import belief as B

    # A belief with whole rows far below log(tiny) next to rows near the peak, and one with
    # every cell at the peak: the image mean must follow the eager image in both.
    env, lb, robot, z = _mid_episode("bearing", batch=2, grid=32, steps=1)
    lb = lb.clone()
    lb[0, :, :20] = -500.0
    lb[1] = 0.0
    far = torch.full_like(z, 3.0)
    for zz in (z, far):
        want = _fused_reference(env._kernel, lb, robot, zz, True)
        got = B._run_cpu_kernel(env._kernel, lb, robot, zz, True)
        _assert_kernel_matches(got, want, True)


@pytest.mark.slow
def test_cpu_kernel_serves_only_the_fields_and_residuals_it_implements():
    from activeloc import belief as B
    from activeloc.sensors import RangeSensor

    class Squashed(RangeSensor):  # a residual the C++ kernel does not implement
        def squared_residual(self, field, z):
            return (field - z).tanh().square()

    assert B._kernel_kinds(BearingSensor()) == (1, True)
    assert B._kernel_kinds(RangeSensor()) == (2, False)
    assert B._kernel_kinds(Squashed()) is None
    cfg = B.KernelConfig(Squashed(), noise_std=1.0, area_size=4.0, grid_size=8)
    prior = B.uniform_log_belief((2,), 1, 8)
    with pytest.raises(ValueError, match="CPU kernel"):
        B._run_cpu_kernel(cfg, prior, torch.zeros(2, 2), torch.ones(2, 1), False)
    # The compiled step falls back to the torch kernels for it, with the same results.
    step = B.make_measurement_step(cfg, kernel="compile")
    got, want = (
        step(prior, torch.zeros(2, 2), torch.ones(2, 1)),
        B.measurement_step(cfg, prior, torch.zeros(2, 2), torch.ones(2, 1)),
    )
    torch.testing.assert_close(got[0], want[0])
