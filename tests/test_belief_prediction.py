"""The Bayes prediction in C++ (``activeloc.predict``) against the torch form of
:func:`activeloc.belief.predict` (the blur matrix with the walls' mirror images)."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from activeloc import ActiveLocalizationEnv
from activeloc import belief as B


@pytest.fixture(autouse=True)
def _built(cpp_kernel):
    pass


@pytest.mark.parametrize(
    ("grid", "std"),
    [(32, 0.316), (50, 0.316), (64, 1.0), (40, 3.0), (24, 4.5)],  # 4.5: radius 17 of 24 cells
)
def test_cpp_prediction_is_the_torch_prediction(grid, std):
    gen = torch.Generator().manual_seed(grid)
    lb = (torch.randn(3, 2, grid, grid, generator=gen) * 40).clamp_max(0)
    lb[0, 0] = -1000.0
    lb[0, 0, 3, 4] = 0.0  # one cell far above the rest, next to a wall
    lb[1, 1] = -5.0  # flat and not max-normalized: the prediction normalizes
    fn = B.make_prediction(std, 20.0, grid, "cpp")
    assert fn.kernel == "cpp"
    out = torch.empty_like(lb)
    got = fn(lb, out)
    want = B.predict(lb, std, 20.0)
    assert got.data_ptr() == out.data_ptr()
    torch.testing.assert_close(got, want, rtol=1e-6, atol=5e-6)
    assert torch.equal(got.amax((-2, -1)), torch.zeros(3, 2))  # max-normalized exactly


def test_a_blur_wider_than_the_grid_takes_the_torch_form():
    fn = B.make_prediction(8.0, 20.0, 16, "cpp")  # radius 20 cells on a 16-cell grid
    assert fn.kernel == "torch"
    lb = torch.zeros(1, 1, 16, 16)
    lb[0, 0, 2, 2] = 5.0
    torch.testing.assert_close(fn(lb), B.predict(lb, 8.0, 20.0))
    assert B.make_prediction(0.316, 20.0, 32, "torch").kernel == "torch"


def test_the_op_refuses_bad_tensors():
    taps = B.gaussian_kernel1d(1.0)
    lb = torch.zeros(2, 8, 8)
    with pytest.raises(RuntimeError, match="radius"):
        torch.ops.activeloc.predict(lb, B.gaussian_kernel1d(4.0), torch.empty_like(lb))
    with pytest.raises(RuntimeError, match="float32"):
        torch.ops.activeloc.predict(lb.double(), taps, torch.empty_like(lb).double())
    with pytest.raises(RuntimeError, match="overlap"):
        torch.ops.activeloc.predict(lb, taps, lb)
    with pytest.raises(RuntimeError, match="odd"):
        torch.ops.activeloc.predict(lb, torch.ones(4), torch.empty_like(lb))


@pytest.mark.parametrize("batch_size", [(), (3,)])
def test_moving_targets_with_prediction_use_it_and_pass_torchrl_checks(batch_size):
    kw = dict(num_targets=2, grid_size=32, target_motion="brownian", predict=True, seed=2)
    env = ActiveLocalizationEnv(batch_size=batch_size, **kw)
    assert env.belief_kernel == "cpp" and env._predict_fn.kernel == "cpp"
    check_env_specs(env)
    assert ActiveLocalizationEnv(belief_kernel="torch", **kw)._predict_fn.kernel == "torch"
    assert ActiveLocalizationEnv(num_targets=2, grid_size=32)._predict_fn is None
