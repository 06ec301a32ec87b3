"""Lookahead: a receding-horizon planner minimizing the expected Cramer-Rao bound of short plans.

Non-myopic, no truth used. Every step the planner scores a small tree of motion plans and executes
the first heading of the best one:

* plans: ``depth`` segments of ``segment_steps`` steps each, the heading held along a segment;
  the first segment tries the ``K`` headings, every later one ``branch_headings`` headings
  (default 36 x 8 = 288 plans of 2 x 4 = 8 steps);
* belief model per target, from the adaptive sparse support of Greedy-Local
  (:func:`~activeloc.planners.greedy_local.belief_support`: coarse cells for a spread belief, the
  env's cells for a tight one): a Gaussian prior with the support's covariance (plus the
  ``cell^2 / 12`` variance of a uniform cell), whose information is ``Sigma^-1``, and ``C``
  representative points drawn deterministically from the support (the cells at the mass
  quantiles ``(j + 0.5) / C``, as in systematic resampling);
* score: for every point ``v`` (a hypothesis of where the target is) the information after the
  plan, ``J_v = Sigma^-1 + sum_h J(p_h, v)``, propagated like an information filter (for moving
  targets the covariance grows by the motion covariance before each step); the plan minimizing
  ``sum_i mean_v tr J_{i,v}^-1``, the expected Cramer-Rao bound on the summed mean-square error,
  wins.

Averaging the bound over hypotheses, rather than taking the bound of the Fisher at the mean, keeps
the score sane for beliefs a Gaussian describes badly: a range ring (whose mean is near the robot)
or two modes. Averaging the bound rather than the information (the van Trees form ``tr E[J]^-1``)
matters too: ``E[J]`` is dominated by hypotheses next to the robot (bearing information grows as
1/d^2), so it rewards driving into the belief instead of across it. Measured on 200 x 200,
bearing, m = 2, 50 episodes: horizon 1 step 0.152, 4 steps 0.127, 8 steps (the default) 0.100,
9 steps in 3 segments 0.089 at about 3x the cost.

Worlds (:mod:`activeloc.world`): the plans move as the env moves the robot (a disc stops a step
short), a plan whose first heading is blocked is never taken
(:meth:`~activeloc.planners.base.Planner.allowed`), and with limited sensing each step's Fisher
information about a hypothesis ``v`` counts with its detection probability ``q = p_d(|v - p|)
visible(v | p, heading)`` from that step's position and heading: the expected information. Where
no plan of an env detects any hypothesis (all scores would tie), the plans are scored as if every
target were detected.

Vectorized over envs, plans, targets and points; one Python loop runs over the plan's steps.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from activeloc import fisher
from activeloc.planners.base import Planner, candidate_headings
from activeloc.planners.greedy_local import belief_support

__all__ = ["LookaheadPlanner", "support_moments", "belief_points"]


def _positive_int(name, value, low=1):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


def support_moments(mass: torch.Tensor, points: torch.Tensor, cell: torch.Tensor):
    """Covariance entries (xx, xy, yy), each (*B, m), of beliefs given by their support.

    ``mass`` (*B, m, C), ``points`` (*B, m, C, 2) and ``cell`` (*B, m) as returned by
    :func:`~activeloc.planners.greedy_local.belief_support`. The variance ``cell^2 / 12`` of a
    uniform cell is added to the diagonal, so a belief collapsed onto one cell keeps a finite,
    cell-sized covariance.
    """
    mass, points = mass.double(), points.double()
    mean = (mass.unsqueeze(-1) * points).sum(-2)  # (*B, m, 2)
    d = points - mean.unsqueeze(-2)  # (*B, m, C, 2)
    pad = cell.double() ** 2 / 12.0
    xx = (mass * d[..., 0].square()).sum(-1) + pad
    yy = (mass * d[..., 1].square()).sum(-1) + pad
    xy = (mass * d[..., 0] * d[..., 1]).sum(-1)
    return xx, xy, yy


def belief_points(mass: torch.Tensor, points: torch.Tensor, num_points: int) -> torch.Tensor:
    """Deterministic equal-weight samples of each belief: (*B, m, C) support -> (*B, m, S, 2).

    Sample ``j`` is the support cell where the cumulative mass (in support order) crosses
    ``(j + 0.5) / S``: systematic resampling with a fixed offset.
    """
    C = mass.shape[-1]
    cdf = mass.double().cumsum(-1)  # (*B, m, C)
    cdf = cdf / cdf[..., -1:]
    q = (torch.arange(num_points, device=mass.device, dtype=torch.float64) + 0.5) / num_points
    q = q.expand(*cdf.shape[:-1], num_points).contiguous()
    idx = torch.searchsorted(cdf.contiguous(), q).clamp_max(C - 1)  # (*B, m, S)
    return points.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, 2))


def _inverse(xx, xy, yy):
    d = xx * yy - xy.square()
    return yy / d, -xy / d, xx / d


class LookaheadPlanner(Planner):
    """Receding-horizon planner on the expected CRB of short plans (see the module docstring).

    Args:
        env: the env (or its ``EnvParams``) to plan for.
        num_headings: headings of the first segment (the executed action).
        depth: segments per plan.
        branch_headings: headings tried for every later segment.
        segment_steps: steps a segment's heading is held.
        num_points: belief points per target for the expected Fisher information.
        max_cells: most support cells per belief the points are drawn from (see
            :func:`~activeloc.planners.greedy_local.belief_support`).
        min_distance: points closer than this count as this far (default: two env cells).
    """

    in_keys = ["robot_position", "log_belief"]

    def __init__(
        self,
        env,
        num_headings: int = 36,
        depth: int = 2,
        branch_headings: int = 8,
        segment_steps: int = 4,
        num_points: int = 32,
        max_cells: int = 512,
        min_distance: float | None = None,
    ):
        super().__init__(env, num_headings)
        for name, value in (
            ("depth", depth),
            ("branch_headings", branch_headings),
            ("segment_steps", segment_steps),
            ("num_points", num_points),
            ("max_cells", max_cells),
        ):
            _positive_int(name, value)
        s = self.settings
        self.min_distance = 2 * s.area_size / s.grid_size if min_distance is None else min_distance
        if not self.min_distance >= 0:
            raise ValueError(f"min_distance must be a number >= 0, got {min_distance!r}")
        self.depth, self.branch_headings = depth, branch_headings
        self.segment_steps, self.num_points = segment_steps, num_points
        self.max_cells = max_cells
        self.in_keys = ["robot_position", "log_belief", *self.world_keys()]

    def scores(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """First heading (S,) of every plan and its summed posterior-variance bound -> (*B, S).

        The tree is grown segment by segment, so plans sharing a prefix share its computation:
        ``K + K b + ...`` segment evaluations instead of ``depth K b^(depth-1)``.
        """
        s = self.settings
        log_belief = td.get("log_belief")  # (*B, m, G, G)
        robot = td.get("robot_position")  # (*B, 2)
        batch, m, C = robot.shape[:-1], log_belief.shape[-3], self.num_points
        discs = self.discs(td)
        # (N, 1, D, 3): one world per env, shared by its plans
        n = robot.reshape(-1, 2).shape[0]
        d = None if discs is None else discs.reshape(n, 1, *discs.shape[-2:])
        sensing = discs is not None and s.limited_sensing
        mass, cells, side = belief_support(log_belief, s.area_size, self.max_cells)
        cov = support_moments(mass, cells, side)  # 3 x (*B, m)
        j = [t.reshape(-1, 1, m, 1) for t in _inverse(*cov)]  # prior info, 3 x (N, 1, m, 1)
        points = belief_points(mass, cells, C)  # (*B, m, C, 2)
        # float32 is ample for one step's information; the sums stay in float64.
        points = points.reshape(-1, 1, m * C, 2).to(robot.dtype)  # (N, 1, m C, 2)
        pos = robot.reshape(-1, 1, 2)  # (N, S, 2), S = 1 plan (the empty one) to start with
        first = self.headings(robot.device)  # (K,)
        later = candidate_headings(self.branch_headings, device=robot.device)  # (b,)
        q = s.motion_std**2
        # With limited sensing, a second information per plan: the expected one (detections
        # weighted by their probability); ``seen``: whether any plan of an env detects anything.
        jq = list(j) if sensing else None
        seen = torch.zeros(pos.shape[0], 1, dtype=torch.bool, device=pos.device)
        for level in range(self.depth):
            hs = first if level == 0 else later
            n_prev = pos.shape[1]
            # child c of parent p sits at p * len(hs) + c
            pos = pos.repeat_interleave(hs.shape[0], 1)
            j = [t.repeat_interleave(hs.shape[0], 1) for t in j]
            if sensing:
                jq = [t.repeat_interleave(hs.shape[0], 1) for t in jq]
            heading = hs.repeat(n_prev).expand(pos.shape[:-1])  # (N, S)
            for step in range(self.segment_steps):
                pos = s.move(pos, heading, d)
                if level == 0 and step == 0 and d is not None:
                    allowed = self.allowed(self.shortfall(robot.reshape(-1, 2), first, pos))
                if q > 0:  # prediction: the covariance grows by the motion covariance
                    cxx, cxy, cyy = _inverse(*j)
                    j = list(_inverse(cxx + q, cxy, cyy + q))
                    if sensing:
                        cxx, cxy, cyy = _inverse(*jq)
                        jq = list(_inverse(cxx + q, cxy, cyy + q))
                info = fisher.measurement_info(
                    s.sensor, pos, points, s.noise_std, self.min_distance
                )  # (N, S, m C, 3)
                W, zr, zi = info.unflatten(-2, (m, C)).double().unbind(-1)  # (N, S, m, C)
                j = [j[0] + 0.5 * (W + zr), j[1] + 0.5 * zi, j[2] + 0.5 * (W - zr)]
                if sensing:
                    p_d = s.sensing.probability(pos, points, heading, d)  # (N, S, m C)
                    seen |= (p_d > 0).flatten(1).any(-1, keepdim=True)
                    p_d = p_d.unflatten(-1, (m, C)).double()
                    W, zr, zi = p_d * W, p_d * zr, p_d * zi
                    jq = [jq[0] + 0.5 * (W + zr), jq[1] + 0.5 * zi, jq[2] + 0.5 * (W - zr)]
        bound = (j[0] + j[2]) / (j[0] * j[2] - j[1].square())  # (N, S, m, C): tr J^-1
        bound = bound.mean(-1).sum(-1)  # (N, S)
        if sensing:
            bound_q = (jq[0] + jq[2]) / (jq[0] * jq[2] - jq[1].square())
            bound = torch.where(seen, bound_q.mean(-1).sum(-1), bound)
        plans_per_heading = pos.shape[1] // first.shape[0]
        if d is not None:  # the plans whose first heading is blocked
            bound = torch.where(allowed.repeat_interleave(plans_per_heading, -1), bound, torch.inf)
        return first.repeat_interleave(plans_per_heading), bound.reshape(*batch, -1)

    def plan(self, td: TensorDictBase) -> torch.Tensor:
        first, bound = self.scores(td)
        return first[bound.argmin(-1)]
