"""benchmarks/filter_lag.py: the equal-weight filter's lag against the closed form."""

from __future__ import annotations

import math

import pytest
import torch
from test_recipes import benchmark


def test_the_path_average_lag_matches_the_closed_form_away_from_the_walls():
    """Far from the walls, X_T - mean_t X_t = sum_k dW_k k / (T + 1): per axis a Gaussian of
    variance v sum_k k^2 / (T + 1)^2, so its norm has mean sigma sqrt(pi / 2)."""
    T, v = 10, 0.1
    errors = benchmark("filter_lag").lag_errors(v, T, area=1000.0, samples=50_000, seed=1)
    sigma = math.sqrt(v * sum(k * k for k in range(1, T + 1)) / (T + 1) ** 2)
    avg = errors["path average (the filter, equal precision)"]
    assert avg.mean().item() == pytest.approx(sigma * math.sqrt(math.pi / 2), rel=0.02)
    assert torch.equal(errors["mean of the last 1 positions"], torch.zeros(50_000))
    assert errors["mean of the last 5 positions"].mean() < avg.mean()  # recent positions lag less
    assert "mean of the last 25 positions" not in errors  # longer than the T + 1 = 11 positions


def test_the_range_noise_row_adds_the_isotropic_error_in_quadrature():
    """With the noise, per axis the variance of the lag plus 2 sigma^2 / (T + 1)."""
    T, v, s = 10, 0.1, 1.0
    mod = benchmark("filter_lag")
    errors = mod.lag_errors(v, T, area=1000.0, samples=50_000, seed=1, range_noise=s)
    lag = v * sum(k * k for k in range(1, T + 1)) / (T + 1) ** 2
    sigma = math.sqrt(lag + 2 * s * s / (T + 1))
    assert errors[mod.NOISE_ROW].mean().item() == pytest.approx(
        sigma * math.sqrt(math.pi / 2), rel=0.02
    )
    assert mod.NOISE_ROW not in mod.lag_errors(v, T, area=1000.0, samples=10, seed=1)


def test_filter_lag_refuses_bad_arguments_by_name(capsys):
    main = benchmark("filter_lag").main
    for argv, name in (
        (["--area", "-1"], "--area"),
        (["--variance", "0"], "--variance"),
        (["--steps", "0"], "--steps"),
        (["--range-noise", "-1"], "--range-noise"),
    ):
        with pytest.raises(SystemExit):
            main(argv)
        assert name in capsys.readouterr().err
