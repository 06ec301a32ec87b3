"""Bayesian histogram filters as pure tensor functions.

A belief is a stack of log histograms ``log_belief`` of shape (*B, m, G, G): one G x G grid per
target, **row = y, column = x**, cell (r, c) centred at ((c + 0.5) L / G, (r + 0.5) L / G). It is
kept max-normalized (max over the cells of each target = 0), the log-space form of the paper's
"normalize so that the max is 1"; ``exp(log_belief)`` is the paper's histogram H.

None of these functions mutates its inputs.
"""

from __future__ import annotations

import math

import torch

from activeloc.sensors import SensorModel

__all__ = [
    "cell_centers",
    "uniform_log_belief",
    "normalize",
    "update",
    "filter_update",
    "estimate",
    "belief_image",
    "image_mean",
    "predict",
    "gaussian_kernel1d",
    "measurement_step",
]

# Beliefs that exp() underflows to zero come back from the linear-space blur as zeros; log(0) is
# -inf, so the prediction step floors the blurred histogram at the smallest normal float32.
_TINY = torch.finfo(torch.float32).tiny


def cell_centers(grid_size: int, area_size: float, device=None, dtype=torch.float32):
    """Cell-centre coordinates (G,) along one axis: ``(i + 0.5) L / G``."""
    cell = area_size / grid_size
    return (torch.arange(grid_size, device=device, dtype=dtype) + 0.5) * cell


def uniform_log_belief(batch_shape, num_targets: int, grid_size: int, device=None):
    """The uninformed prior: every cell equally likely (log 1 = 0) -> (*B, m, G, G)."""
    return torch.zeros(
        (*batch_shape, num_targets, grid_size, grid_size), device=device, dtype=torch.float32
    )


def normalize(log_belief: torch.Tensor) -> torch.Tensor:
    """Shift each target's log histogram so that its maximum is 0."""
    return log_belief - log_belief.amax(dim=(-2, -1), keepdim=True)


def update(log_belief: torch.Tensor, log_likelihood: torch.Tensor) -> torch.Tensor:
    """One Bayes update in log space: ``normalize(l + log f)`` (reference form)."""
    return normalize(log_belief + log_likelihood)


def filter_update(
    log_belief: torch.Tensor,
    field: torch.Tensor,
    z: torch.Tensor,
    sensor: SensorModel,
    noise_std: float,
) -> torch.Tensor:
    """Fused measurement update: ``normalize(log_belief + log f(z | v))`` -> (*B, m, G, G).

    ``field`` (*B, G, G) is the sensor's noiseless measurement from the robot to every cell (one
    per env, shared by the targets), ``z`` (*B, m) the noisy measurements. Per target only the
    residual is formed, so the largest temporary is one (*B, G, G) plane instead of a
    (*B, m, G, G) block, and the input is left untouched (rollouts keep every step's belief).
    """
    scale = -0.5 / noise_std**2
    out = torch.empty_like(log_belief)
    for i in range(log_belief.shape[-3]):
        r = sensor.residual(field, z[..., i, None, None]).square_()
        torch.add(log_belief[..., i, :, :], r, alpha=scale, out=out[..., i, :, :])
    return out.sub_(out.amax(dim=(-2, -1), keepdim=True))


def estimate(
    log_belief: torch.Tensor, area_size: float, method: str = "argmax"
) -> torch.Tensor:
    """Point estimate of every target -> (*B, m, 2) as (x, y).

    ``argmax``: centre of the most likely cell, first one in row-major order on ties (the paper).
    ``mean``: posterior mean of the histogram. ``corner``: the authors' code, lower-left corner of
    the most likely cells, averaged over ties.
    """
    G = log_belief.shape[-1]
    cell = area_size / G
    if method == "argmax":
        idx = log_belief.flatten(-2).argmax(-1)
        row = torch.div(idx, G, rounding_mode="floor")
        col = idx - row * G
        return torch.stack((col, row), -1).to(log_belief.dtype).add_(0.5).mul_(cell)
    coords = torch.arange(G, device=log_belief.device, dtype=log_belief.dtype)
    if method == "mean":
        w = (log_belief - log_belief.amax(dim=(-2, -1), keepdim=True)).exp()
        offset = 0.5
    elif method == "corner":
        w = (log_belief == log_belief.amax(dim=(-2, -1), keepdim=True)).to(log_belief.dtype)
        offset = 0.0
    else:
        raise ValueError(f"estimator must be 'argmax', 'mean' or 'corner', got {method!r}")
    total = w.sum(dim=(-2, -1))
    x = (w.sum(-2) * coords).sum(-1) / total
    y = (w.sum(-1) * coords).sum(-1) / total
    return torch.stack((x, y), -1).add_(offset).mul_(cell)


def belief_image(log_belief: torch.Tensor) -> torch.Tensor:
    """Paper's image ``I = sum_i H_i`` scaled to [0, 1]: (*B, m, G, G) -> (*B, G, G)."""
    img = log_belief.exp().sum(-3)
    return img / img.amax(dim=(-2, -1), keepdim=True)


def image_mean(log_belief: torch.Tensor) -> torch.Tensor:
    """Mean pixel intensity of :func:`belief_image` -> (*B,), without storing the image."""
    img = log_belief.exp().sum(-3)
    return img.mean(dim=(-2, -1)) / img.amax(dim=(-2, -1))


def gaussian_kernel1d(std_cells: float, device=None) -> torch.Tensor:
    """Normalized 1-D Gaussian kernel with radius ceil(3 std), at least 1 cell."""
    radius = max(1, math.ceil(3.0 * std_cells))
    x = torch.arange(-radius, radius + 1, device=device, dtype=torch.float32)
    k = torch.exp(-0.5 * (x / std_cells) ** 2)
    return k / k.sum()


def predict(log_belief: torch.Tensor, motion_std: float, area_size: float) -> torch.Tensor:
    """Bayes prediction for Brownian targets: blur each histogram with N(0, motion_std^2 I).

    The blur is separable (rows then columns) and reflects at the border, matching targets that
    reflect off the area's walls. Returns a max-normalized log belief of the same shape.
    """
    G = log_belief.shape[-1]
    std_cells = motion_std * G / area_size
    k = gaussian_kernel1d(std_cells, device=log_belief.device)
    radius = k.numel() // 2
    shape = log_belief.shape
    h = normalize(log_belief).exp().reshape(-1, 1, G, G)
    kx = k.view(1, 1, 1, -1)
    h = torch.nn.functional.conv2d(_pad_mirror(h, radius, -1), kx)
    h = torch.nn.functional.conv2d(_pad_mirror(h, radius, -2), kx.transpose(-1, -2))
    return normalize(h.clamp_min_(_TINY).log_().reshape(shape))


def _pad_mirror(h: torch.Tensor, radius: int, dim: int) -> torch.Tensor:
    """Pad ``radius`` cells on both sides of ``dim`` with mirror images about the outer edges.

    The walls lie on the outer cell edges, so cell i has images at -1 - i, 2G - 1 - i, ...
    (the grid extended with period 2G, any radius). torch's "reflect" mirrors about the edge
    cells' centres instead and drops the edge cells' images: a belief at a wall loses mass there,
    and a blur wider than the grid drifts it to the far wall.
    """
    n = h.shape[dim]
    pos = torch.arange(-radius, n + radius, device=h.device).remainder(2 * n)
    return h.index_select(dim, torch.where(pos < n, pos, 2 * n - 1 - pos))


def measurement_step(
    log_belief: torch.Tensor,
    robot: torch.Tensor,
    z: torch.Tensor,
    xs: torch.Tensor,
    ys: torch.Tensor,
    sensor: SensorModel,
    noise_std: float,
    area_size: float,
    estimator: str = "argmax",
    need_image_mean: bool = False,
):
    """The env's hot path: update with ``z`` (*B, m) taken at ``robot`` (*B, 2), then estimate.

    Returns ``(log_belief (*B, m, G, G), estimate (*B, m, 2), image_mean (*B,) or None)``. A pure
    function of tensors and static settings, so ``torch.compile`` can fuse it into a few passes.
    """
    field = sensor.field(robot, xs, ys)  # (*B, G, G), once per env
    new = filter_update(log_belief, field, z, sensor, noise_std)
    est = estimate(new, area_size, estimator)
    return new, est, (image_mean(new) if need_image_mean else None)
