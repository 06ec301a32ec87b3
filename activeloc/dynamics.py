"""Robot kinematics, target motion models and episode initial-state samplers.

Pure tensor functions plus small swappable motion objects; all randomness comes from the
``torch.Generator`` passed in, so a seeded env reproduces its episodes exactly.
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "move_robot",
    "reflect_into",
    "TargetMotion",
    "StaticTargets",
    "BrownianTargets",
    "TARGET_MOTIONS",
    "sample_targets",
    "sample_start",
    "TARGET_INITS",
    "START_INITS",
]


def move_robot(
    robot: torch.Tensor, heading: torch.Tensor, step_size: float, area_size: float | None
) -> torch.Tensor:
    """Holonomic step ``p + step (cos a, sin a)``: robot (*B, 2), heading (*B,) -> (*B, 2).

    With ``area_size`` the result is clamped to the square [0, L]^2 (the robot cannot leave the
    area); ``None`` leaves it free, as the authors' code does.
    """
    p = robot + step_size * torch.stack((torch.cos(heading), torch.sin(heading)), -1)
    return p if area_size is None else p.clamp(0.0, area_size)


def reflect_into(x: torch.Tensor, area_size: float) -> torch.Tensor:
    """Fold coordinates back into [0, L] by mirror reflection at the walls (any distance out)."""
    r = torch.remainder(x, 2.0 * area_size)
    return area_size - (area_size - r).abs()


class TargetMotion:
    """How targets move between two measurements."""

    name = "base"
    moving = False
    step_std = 0.0

    def step(self, targets: torch.Tensor, area_size: float, generator=None) -> torch.Tensor:
        raise NotImplementedError


class StaticTargets(TargetMotion):
    name = "static"

    def step(self, targets, area_size, generator=None):
        return targets


class BrownianTargets(TargetMotion):
    """2-D Brownian motion, per-step covariance ``variance * I``, reflected at the walls."""

    name = "brownian"
    moving = True

    def __init__(self, variance: float = 0.1):
        if not (math.isfinite(variance) and variance > 0):
            raise ValueError(f"target_motion_variance must be a finite number > 0, got {variance}")
        self.variance = variance
        self.step_std = math.sqrt(variance)

    def step(self, targets, area_size, generator=None):
        noise = torch.randn(
            targets.shape, generator=generator, device=targets.device, dtype=targets.dtype
        )
        return reflect_into(targets + self.step_std * noise, area_size)


TARGET_MOTIONS = {"static": StaticTargets, "brownian": BrownianTargets}


def _uniform(shape, low, high, generator, device):
    return torch.rand(shape, generator=generator, device=device) * (high - low) + low


def sample_targets(batch_shape, num_targets, area_size, how, generator=None, device=None):
    """Initial target positions (*B, m, 2).

    ``central``: uniform in [L/4, 3L/4]^2 (the authors' [5, 15]^2 for L = 20);
    ``uniform``: uniform in the whole area.
    """
    shape = (*batch_shape, num_targets, 2)
    if how == "central":
        return _uniform(shape, 0.25 * area_size, 0.75 * area_size, generator, device)
    if how == "uniform":
        return _uniform(shape, 0.0, area_size, generator, device)
    raise ValueError(f"target_init must be one of {TARGET_INITS}, got {how!r}")


def sample_start(targets, area_size, how, generator=None):
    """Initial robot position (*B, 2) given the targets (*B, m, 2).

    ``ring``: target centroid + rho (cos u, sin u), rho = (L/2) sqrt(U + 0.5), clamped to the area
    (the authors' code, scaled with L); ``center``: the area centre; ``uniform``: anywhere.
    """
    batch_shape, device = targets.shape[:-2], targets.device
    if how == "ring":
        u = torch.rand((*batch_shape, 2), generator=generator, device=device)
        rho = 0.5 * area_size * torch.sqrt(u[..., 0] + 0.5)
        ang = 2 * math.pi * u[..., 1]
        offset = rho.unsqueeze(-1) * torch.stack((torch.cos(ang), torch.sin(ang)), -1)
        return (targets.mean(-2) + offset).clamp(0.0, area_size)
    if how == "center":
        return torch.full((*batch_shape, 2), 0.5 * area_size, device=device)
    if how == "uniform":
        return _uniform((*batch_shape, 2), 0.0, area_size, generator, device)
    raise ValueError(f"start_init must be one of {START_INITS}, got {how!r}")


TARGET_INITS = ("central", "uniform")
START_INITS = ("ring", "center", "uniform")
