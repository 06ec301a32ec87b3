"""Uniformly random headings: the floor every other planner must clear."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from activeloc.planners.base import Planner, candidate_headings

__all__ = ["RandomPlanner"]

# In a world: uniform headings drawn per env and step, the first one no disc blocks is taken ...
_DRAWS = 16
# ... and where all of them are blocked, a uniform choice among the unblocked headings of this
# fine grid (the least blocked ones where every heading is blocked).
_GRID = 360


class RandomPlanner(Planner):
    """Heading ~ U[-pi, pi) per env and step, from the planner's own seeded generator.

    The draws are made on the CPU and moved to the tensordict's device, so a seed gives the same
    headings on every device.

    In a world with obstacles the heading is uniform over the headings whose step no disc cuts
    short: each step draws 16 uniform headings per env and takes the first unblocked one; where
    all 16 are blocked (a robot in a narrow gap), one more draw picks uniformly among the
    unblocked headings of a grid of 360 (:meth:`Planner.allowed`: the least blocked ones where
    none is free). Seeded as without obstacles, but with other draws, so the headings differ.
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
        self.in_keys = ["robot_position", *self.world_keys()]

    def plan(self, td: TensorDictBase) -> torch.Tensor:
        robot = td.get("robot_position")
        discs = self.discs(td)
        if discs is None:
            u = torch.rand(robot.shape[:-1], generator=self.generator, dtype=torch.float64)
            return (2.0 * math.pi * u - math.pi).to(device=robot.device, dtype=torch.float32)
        u = torch.rand((*robot.shape[:-1], _DRAWS + 1), generator=self.generator)
        u = u.to(device=robot.device, dtype=torch.float64)
        draws = (2.0 * math.pi * u[..., :_DRAWS] - math.pi).to(robot.dtype)  # (*B, R)
        cand = self.candidates(robot, draws, discs)
        unblocked = ~self.blocked(self.shortfall(robot, draws, cand))  # (*B, R)
        first = torch.where(unblocked, 0, 1).argmin(-1, keepdim=True)  # first unblocked draw
        heading = draws.gather(-1, first).squeeze(-1)
        grid = candidate_headings(_GRID, device=robot.device, dtype=robot.dtype)  # (G,)
        ok = self.allowed(self.shortfall(robot, grid, self.candidates(robot, grid, discs)))
        # The (floor(u n) + 1)-th allowed grid heading, n the number allowed.
        n = ok.sum(-1, keepdim=True)
        rank = (u[..., _DRAWS:] * n).floor().long().clamp_max(n - 1)  # (*B, 1)
        pick = (ok.cumsum(-1) > rank).long().argmax(-1, keepdim=True)
        fallback = grid.expand(ok.shape).gather(-1, pick).squeeze(-1)
        return torch.where(unblocked.any(-1), heading, fallback).to(torch.float32)
