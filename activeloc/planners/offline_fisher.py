"""Fisher-determinant planners: the paper's Offline-Fisher oracle and its certainty-equivalent twin.

Algorithm 1 of the paper: from the current position try ``K`` headings and take the one whose next
position minimizes ``sum_i 1 / det J_i``, where ``J_i`` is the Fisher information about target
``i`` of every measurement taken so far plus the candidate one (closed form of
:mod:`activeloc.fisher`, prior ``eps I``).

The Fisher state is not in the env tensordict, so the planner keeps the visited positions itself
(:class:`~activeloc.planners.base.PathMemory`, indexed by ``episode_step``: partial resets and
repeated calls are handled) and recomputes the path's information against the current target
points at every step, O(T m) per env, then adds each candidate in O(1). For static truth this
equals the incremental ``W, Z`` update; it is also what the other two cases need: with moving
targets the oracle scores the path against where the targets are now, and ``fisher-estimate``
scores it against the current estimates, which change from step to step.

In a world (:mod:`activeloc.world`) the candidates move as the env moves the robot, blocked
headings are never taken (:meth:`~activeloc.planners.base.Planner.allowed`), and the path's
information counts only the measurements that detected their target (the ``detected`` flags,
kept beside the positions). With limited sensing a candidate's measurement of target ``i``
counts with its detection probability ``q_i = p_d(|x_i - p'|) visible(x_i | p', heading)`` at the
target point ``x_i`` (the truth for the oracle, the estimate otherwise), its expected Fisher
information ``q_i J(p', x_i)``. Where no allowed candidate can detect any target (every ``q_i``
is 0, so every heading would score the same), the candidates are scored as if every target
were detected, so that the robot still moves to where the geometry is best.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from activeloc import fisher
from activeloc.planners.base import PathMemory, Planner

__all__ = ["FisherPlanner", "OfflineFisherPlanner", "FisherEstimatePlanner"]


class FisherPlanner(Planner):
    """Pick the heading minimizing ``sum_i 1/det J_i`` w.r.t. the points under ``target_key``.

    Args:
        env: the env (or its ``EnvParams``) to plan for.
        target_key: ``"target_position"`` (the oracle) or ``"target_estimate"``.
        num_headings: ``K`` candidate headings (paper: 36).
        prior: ``eps`` of the prior information ``eps I`` (1 / area units^2).
        min_distance: targets closer than this count as this far (default: one grid cell), so a
            bearing on top of a target point adds a large but finite weight.
    """

    def __init__(
        self,
        env,
        target_key: str = "target_position",
        num_headings: int = 36,
        prior: float = fisher.DEFAULT_PRIOR,
        min_distance: float | None = None,
    ):
        super().__init__(env, num_headings)
        if target_key not in ("target_position", "target_estimate"):
            raise ValueError(
                f"target_key must be 'target_position' or 'target_estimate', got {target_key!r}"
            )
        if not prior > 0:
            raise ValueError(f"prior must be a number > 0, got {prior!r}")
        s = self.settings
        self.min_distance = s.area_size / s.grid_size if min_distance is None else min_distance
        if not self.min_distance >= 0:
            raise ValueError(f"min_distance must be a number >= 0, got {min_distance!r}")
        self.target_key = target_key
        self.prior = prior
        self.in_keys = ["robot_position", "episode_step", target_key]
        if s.world:
            self.in_keys += [*self.world_keys(), "detected"]
        self.memory = PathMemory(s.max_steps, s.measure_at_reset)

    def plan(self, td: TensorDictBase) -> torch.Tensor:
        discs = self.discs(td)
        if discs is not None:
            return self._plan_world(td, discs)
        s = self.settings
        robot = td.get("robot_position")  # (*B, 2)
        path, mask = self.memory.record(robot, td.get("episode_step"))  # (*B, T+1, 2), (*B, T+1)
        # float64: bearings near a target give large W, and det cancels W^2 against |Z|^2.
        targets = td.get(self.target_key).double()  # (*B, m, 2)
        info = fisher.path_info(
            s.sensor, path.double(), targets, s.noise_std, mask, min_distance=self.min_distance
        )  # (*B, m, 3)
        headings = self.headings(robot.device)  # (K,)
        cand = self.candidates(robot, headings).double()  # (*B, K, 2)
        new = fisher.add_position(
            info.unsqueeze(-3),
            s.sensor,
            cand,
            targets.unsqueeze(-3),
            s.noise_std,
            self.min_distance,
        )  # (*B, K, m, 3)
        cost = fisher.det(new, self.prior).reciprocal().sum(-1)  # (*B, K)
        return headings[cost.argmin(-1)]

    def _plan_world(self, td: TensorDictBase, discs: torch.Tensor) -> torch.Tensor:
        s = self.settings
        robot = td.get("robot_position")  # (*B, 2)
        targets32 = td.get(self.target_key)  # (*B, m, 2)
        detected = td.get("detected", None)
        if detected is None:
            detected = torch.ones(targets32.shape[:-1], dtype=torch.bool, device=robot.device)
        path, mask = self.memory.record(robot, td.get("episode_step"), detected)  # mask per target
        targets = targets32.double()
        info = fisher.path_info(
            s.sensor, path.double(), targets, s.noise_std, mask, min_distance=self.min_distance
        )  # (*B, m, 3)
        headings = self.headings(robot.device)  # (K,)
        cand32 = self.candidates(robot, headings, discs)  # (*B, K, 2)
        allowed = self.allowed(self.shortfall(robot, headings, cand32))  # (*B, K)
        new = fisher.measurement_info(
            s.sensor, cand32.double(), targets.unsqueeze(-3), s.noise_std, self.min_distance
        )  # (*B, K, m, 3)
        cost = fisher.det(info.unsqueeze(-3) + new, self.prior).reciprocal().sum(-1)  # (*B, K)
        if s.limited_sensing:
            q = s.sensing.probability(
                cand32, targets32.unsqueeze(-3), headings.expand(allowed.shape), discs.unsqueeze(-3)
            )  # (*B, K, m)
            expected = info.unsqueeze(-3) + q.unsqueeze(-1).double() * new
            cost_q = fisher.det(expected, self.prior).reciprocal().sum(-1)
            seen = ((q > 0) & allowed.unsqueeze(-1)).flatten(-2).any(-1, keepdim=True)  # (*B, 1)
            cost = torch.where(seen, cost_q, cost)
        cost = torch.where(allowed, cost, torch.inf)
        return headings[cost.argmin(-1)]


class OfflineFisherPlanner(FisherPlanner):
    """The paper's Offline-Fisher oracle: Fisher information at the true target positions."""

    def __init__(self, env, **kwargs):
        super().__init__(env, target_key="target_position", **kwargs)


class FisherEstimatePlanner(FisherPlanner):
    """Certainty-equivalent Offline-Fisher: the same rule at the current estimates (no truth)."""

    def __init__(self, env, **kwargs):
        super().__init__(env, target_key="target_estimate", **kwargs)
