"""Uniformly random headings: the floor every other planner must clear."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from activeloc.planners.base import Planner

__all__ = ["RandomPlanner"]


class RandomPlanner(Planner):
    """Heading ~ U[-pi, pi) per env and step, from the planner's own seeded generator.

    The draws are made on the CPU and moved to the tensordict's device, so a seed gives the same
    headings on every device.
    """

    def __init__(self, env, seed: int | None = None):
        super().__init__(env, num_headings=1)
        self.generator = torch.Generator()
        if seed is None:
            self.generator.seed()
        elif isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"seed must be None or an integer, got {seed!r}")
        else:
            self.generator.manual_seed(seed)

    def plan(self, td: TensorDictBase) -> torch.Tensor:
        robot = td.get("robot_position")
        u = torch.rand(robot.shape[:-1], generator=self.generator, dtype=torch.float64)
        return (2.0 * math.pi * u - math.pi).to(device=robot.device, dtype=torch.float32)
