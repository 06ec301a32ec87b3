"""Worlds with obstacles and limited sensors, as pure tensor functions.

An obstacle is a disc ``(x, y, radius)``; a world holds ``K`` of them per env, ``discs`` of shape
(*B, K, 3) (a disc of radius 0 is no obstacle). A random forest draws them per episode
(:func:`sample_discs`); a user-given occupancy grid becomes one disc per occupied cell, the disc
through the cell's corners (:func:`discs_from_occupancy`), so that the grid's cells are exactly
the obstacle cells of :func:`occupancy` on that grid.

Sensing (:func:`visible`): a point is seen from the robot when it lies within ``max_range``,
within ``fov`` around the robot's heading and, with ``line_of_sight``, when the segment from the
robot to it crosses no disc. A target that is seen is detected with probability ``p_d(d)``
(:func:`detection_probability`); the filter multiplies a cell's belief by ``q(v) = p_d(|v - p|)
visible(v)`` on a detection (with the measurement's likelihood) and by ``1 - q(v)`` on a miss
(:func:`sensing_log_factors`). Both factors are floored at :data:`SENSING_FLOOR` so that no cell
is ruled out for good: a target is a point and its cell's centre may be seen where the target is
not (or the reverse), and a belief whose every cell reached zero would have no estimate.

Every function takes any leading batch shape and never mutates its inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = [
    "SENSING_FLOOR",
    "sample_discs",
    "discs_from_occupancy",
    "inside_any",
    "occupancy",
    "segment_blocked",
    "visible",
    "detection_probability",
    "sensing_log_factors",
    "SensingParams",
    "detection_plane",
    "FORESTS",
    "free_log_prior",
    "move_robot_blocked",
    "ray_distances",
]

# The smallest factor a detection or a miss multiplies a cell's belief by (and the prior weight
# of an obstacle cell): e^-13.8 per step, so a cell seen empty by a certain detector is down by
# e^-69 after five misses, yet never -inf.
SENSING_FLOOR = 1e-6
_LOG_FLOOR = math.log(SENSING_FLOOR)

# Named random forests (20 x 20 area, radii 0.4-1.0): obstacles cover about 3% / 9% of it.
FORESTS = {"none": 0, "sparse": 8, "dense": 24}


@dataclass(frozen=True)
class SensingParams:
    """What decides whether a target is seen and detected (the env's fields of the same names)."""

    max_range: float | None = None
    fov: float | None = None
    line_of_sight: bool = False
    detection_prob: float = 1.0
    detection_decay: float | None = None

    @property
    def limited(self) -> bool:
        """Whether a target can go unseen (range, field of view, line of sight or p_d < 1)."""
        return (
            self.max_range is not None
            or self.fov is not None
            or self.line_of_sight
            or self.detection_prob < 1
            or self.detection_decay is not None
        )

    def probability(self, robot, points, heading, discs) -> torch.Tensor:
        """``p_d(|v - p|) visible(v)`` of points (*B, n, 2) seen from robot (*B, 2) -> (*B, n)."""
        seen = visible(robot, points, heading, discs, self.max_range, self.fov, self.line_of_sight)
        dist = (points - robot.unsqueeze(-2)).norm(dim=-1)
        return detection_probability(dist, self.detection_prob, self.detection_decay) * seen


def sample_discs(batch_shape, count: int, radius_range, area_size: float, generator, device):
    """``count`` discs per env, centres uniform in [0, L]^2, radii uniform in ``radius_range``
    -> (*B, count, 3)."""
    lo, hi = radius_range
    u = torch.rand((*batch_shape, count, 3), generator=generator, device=device)
    centres = u[..., :2] * area_size
    radii = lo + (hi - lo) * u[..., 2:]
    return torch.cat((centres, radii), -1)


def discs_from_occupancy(grid: torch.Tensor, area_size: float) -> torch.Tensor:
    """One disc per occupied cell of a (G, G) bool grid (row = y, column = x) -> (K, 3), the
    disc through the cell's four corners (radius = half the cell's diagonal)."""
    G = grid.shape[-1]
    cell = area_size / G
    rows, cols = grid.nonzero(as_tuple=True)
    centres = torch.stack((cols, rows), -1).to(torch.float32).add_(0.5).mul_(cell)
    radius = torch.full((rows.numel(), 1), cell * math.sqrt(0.5), device=grid.device)
    return torch.cat((centres, radius), -1)


def inside_any(points: torch.Tensor, discs: torch.Tensor) -> torch.Tensor:
    """Whether each point (*B, n, 2) lies strictly inside one of the discs (*B, K, 3) -> (*B, n)."""
    d2 = (points.unsqueeze(-2) - discs[..., None, :, :2]).square().sum(-1)  # (*B, n, K)
    return (d2 < discs[..., None, :, 2].square()).any(-1)


def occupancy(discs: torch.Tensor, grid_size: int, area_size: float) -> torch.Tensor:
    """The obstacle cells, those whose centre lies inside a disc: (*B, K, 3) -> (*B, G, G).

    A cell (r, c) is inside disc k when ``(x_c - x_k)^2 + (y_r - y_k)^2 < r_k^2``. Each disc
    covers one interval of columns per row: its ends are found from the square root and then
    settled by that very comparison on the cells next to them, and the intervals are painted
    with a difference array (O(K G) work per env instead of O(K G^2)).
    """
    G = grid_size
    cell = area_size / G
    c = (torch.arange(G, device=discs.device, dtype=discs.dtype) + 0.5) * cell
    lead = discs.shape[:-2]
    if discs.shape[-2] == 0:
        return torch.zeros((*lead, G, G), dtype=torch.bool, device=discs.device)
    d = discs.reshape(-1, discs.shape[-2], 3)  # (N, K, 3)
    n, k = d.shape[:2]
    x, y, r2 = d[..., 0, None], d[..., 1, None], d[..., 2, None].square()  # (N, K, 1)
    dy2 = (c - y).square()  # (N, K, G): each row's offset
    half = (r2 - dy2).clamp_min(0.0).sqrt()

    def inside(col):  # the exact test at integer columns col (N, K, G), clamped to the grid
        cc = c[col.clamp(0, G - 1)]
        return ((cc - x).square() + dy2 < r2) & (col >= 0) & (col < G)

    lo = torch.ceil((x - half) / cell - 0.5).long()
    hi = torch.floor((x + half) / cell - 0.5).long()
    # settle each end on the exact comparison (the square root's rounding moves it <= 1 cell)
    lo = torch.where(inside(lo - 1), lo - 1, torch.where(inside(lo), lo, lo + 1))
    hi = torch.where(inside(hi + 1), hi + 1, torch.where(inside(hi), hi, hi - 1))
    lo, hi = lo.clamp(0, G), (hi + 1).clamp(0, G)
    empty = lo >= hi
    lo, hi = torch.where(empty, G, lo), torch.where(empty, G, hi)
    marks = torch.zeros((n, G, G + 1), dtype=torch.int32, device=discs.device)
    ones = torch.ones((n, k, G), dtype=torch.int32, device=discs.device)
    marks.scatter_add_(2, lo.transpose(1, 2), ones.transpose(1, 2))  # (N, G, K) indices
    marks.scatter_add_(2, hi.transpose(1, 2), -ones.transpose(1, 2))
    out = marks[..., :G].cumsum(-1) > 0
    return out.reshape(*lead, G, G)


def _occupancy_reference(discs: torch.Tensor, grid_size: int, area_size: float) -> torch.Tensor:
    """:func:`occupancy` cell by cell (O(K G^2)): the definition, for the tests."""
    c = (torch.arange(grid_size, device=discs.device, dtype=discs.dtype) + 0.5) * (
        area_size / grid_size
    )
    out = torch.zeros((*discs.shape[:-2], grid_size, grid_size), dtype=torch.bool, device=c.device)
    for k in range(discs.shape[-2]):
        x, y, r = (discs[..., k, j, None, None] for j in range(3))
        out |= (c.view(1, -1) - x).square() + (c.view(-1, 1) - y).square() < r.square()
    return out


def segment_blocked(robot: torch.Tensor, points: torch.Tensor, discs: torch.Tensor) -> torch.Tensor:
    """Whether the segment from ``robot`` (*B, 2) to each point (*B, n, 2) crosses a disc
    (*B, K, 3) -> (*B, n).

    With ``u = v - p`` and ``w = c - p``, the point of the segment nearest the centre is at
    ``t = u.w / u.u``: for ``0 < t < 1`` its squared distance is ``(u x w)^2 / u.u``, for
    ``t >= 1`` it is the point itself. The robot is never inside a disc, so ``t <= 0`` never
    blocks. A point inside a disc counts as blocked.

    On float32 CPU tensors this runs as the C++ op of :mod:`activeloc.belief_cpu` where it
    builds (the same float32 formula, product by product, so the same answers; the planners'
    visibility of their belief points is most of their time in a forest), else in torch.
    """
    if _cpp_segments(robot, points, discs):
        return _segment_blocked_cpp(robot, points, discs)
    return _segment_blocked_torch(robot, points, discs)


def _segment_blocked_torch(robot, points, discs) -> torch.Tensor:
    ux = points[..., 0] - robot[..., 0:1]  # (*B, n)
    uy = points[..., 1] - robot[..., 1:2]
    uu = ux * ux + uy * uy
    out = torch.zeros(ux.shape, dtype=torch.bool, device=ux.device)
    for k in range(discs.shape[-2]):
        wx = discs[..., k, 0:1] - robot[..., 0:1]  # (*B, 1)
        wy = discs[..., k, 1:2] - robot[..., 1:2]
        r2 = discs[..., k, 2:3].square()
        dot = ux * wx + uy * wy
        cross = ux * wy - uy * wx
        near = (dot < uu) | ((ux - wx).square() + (uy - wy).square() < r2)
        out |= (cross * cross < r2 * uu) & (dot > 0) & near
    return out


def _cpp_segments(robot, points, discs) -> bool:
    tensors = (robot, points, discs)
    if any(t.device.type != "cpu" or t.dtype != torch.float32 or t.requires_grad for t in tensors):
        return False
    if torch.compiler.is_compiling():
        return False
    from activeloc import belief_cpu

    return belief_cpu.available()


def _segment_blocked_cpp(robot, points, discs) -> torch.Tensor:
    from activeloc import belief_cpu

    batch = torch.broadcast_shapes(robot.shape[:-1], points.shape[:-2], discs.shape[:-2])
    n, k, items = points.shape[-2], discs.shape[-2], math.prod(batch)
    r = robot.expand(*batch, 2).reshape(items, 2).contiguous()
    p = points.expand(*batch, n, 2).reshape(items, n, 2).contiguous()
    d = discs.expand(*batch, k, 3).reshape(items, k, 3).contiguous()
    out = torch.empty(items, n, dtype=torch.bool)
    belief_cpu.segment_blocked(r, p, d, out)
    return out.view(*batch, n)


def visible(
    robot: torch.Tensor,
    points: torch.Tensor,
    heading: torch.Tensor | None,
    discs: torch.Tensor | None,
    max_range: float | None = None,
    fov: float | None = None,
    line_of_sight: bool = False,
) -> torch.Tensor:
    """Whether each point (*B, n, 2) is seen from ``robot`` (*B, 2) -> (*B, n) bool.

    ``heading`` (*B,) is needed with ``fov``, ``discs`` (*B, K, 3) with ``line_of_sight``.
    """
    ux = points[..., 0] - robot[..., 0:1]
    uy = points[..., 1] - robot[..., 1:2]
    out = torch.ones(ux.shape, dtype=torch.bool, device=ux.device)
    if max_range is not None:
        out &= ux * ux + uy * uy <= max_range * max_range
    if fov is not None and fov < 2 * math.pi:
        off = torch.atan2(uy, ux) - heading.unsqueeze(-1)
        off = torch.remainder(off + math.pi, 2 * math.pi) - math.pi  # [-pi, pi)
        out &= off.abs() <= 0.5 * fov
    if line_of_sight and discs is not None and discs.shape[-2] > 0:
        out &= ~segment_blocked(robot, points, discs)
    return out


def detection_probability(distance: torch.Tensor, prob: float, decay: float | None) -> torch.Tensor:
    """``p_d(d) = prob`` (``decay`` None) or ``prob * exp(-d / decay)``."""
    if decay is None:
        return torch.full_like(distance, prob)
    return prob * torch.exp(-distance / decay)


def cell_points(grid_size: int, area_size: float, device=None) -> torch.Tensor:
    """The cell centres as points (G^2, 2), row-major (row = y, column = x)."""
    c = (torch.arange(grid_size, device=device, dtype=torch.float32) + 0.5) * (
        area_size / grid_size
    )
    ys, xs = torch.meshgrid(c, c, indexing="ij")
    return torch.stack((xs, ys), -1).reshape(-1, 2)


def detection_plane(
    sensing: SensingParams,
    robot: torch.Tensor,
    heading: torch.Tensor,
    discs: torch.Tensor,
    grid_size: int,
    area_size: float,
) -> torch.Tensor:
    """``q(v)`` of every cell centre (*B, G, G), a few envs at a time (the torch form)."""
    G = grid_size
    cells = cell_points(G, area_size, robot.device)
    b = robot.shape[:-1]
    r, h = robot.reshape(-1, 2), heading.reshape(-1)
    d = discs.reshape(r.shape[0], *discs.shape[-2:])
    out = torch.empty((r.shape[0], G * G), device=robot.device)
    step = max(1, (1 << 18) // (G * G))
    for s in range(0, r.shape[0], step):
        sl = slice(s, s + step)
        out[sl] = sensing.probability(r[sl], cells.expand(r[sl].shape[0], G * G, 2), h[sl], d[sl])
    return out.reshape(*b, G, G)


def sensing_log_factors(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``log max(q, floor)`` and ``log max(1 - q, floor)`` of detection probabilities ``q``."""
    det = q.clamp_min(SENSING_FLOOR).log()
    miss = (1.0 - q).clamp_min(SENSING_FLOOR).log()
    return det, miss


def free_log_prior(occupied: torch.Tensor) -> torch.Tensor:
    """Log prior weight of each cell: 0 in free space, ``log SENSING_FLOOR`` on obstacle cells."""
    return torch.where(occupied, _LOG_FLOOR, 0.0)


def move_robot_blocked(
    robot: torch.Tensor,
    heading: torch.Tensor,
    step_size: float,
    discs: torch.Tensor,
    area_size: float | None,
) -> torch.Tensor:
    """The robot's step with obstacles: robot (*B, 2), heading (*B,), discs (*B, K, 3).

    The robot moves along the heading until the step's end or the first disc boundary it meets,
    whichever comes first, stopping a margin of 1e-4 short of the boundary (so it stays in free
    space); then the walls' clamp applies as without obstacles. Should the clamp slide it into or
    across a disc that overlaps the wall (the straight path to the clamped end crossing it), the
    robot does not move at all this step.
    """
    d = torch.stack((torch.cos(heading), torch.sin(heading)), -1)  # (*B, 2)
    if discs.shape[-2] == 0:
        p = robot + step_size * d
        return p if area_size is None else p.clamp(0.0, area_size)
    w = discs[..., :2] - robot.unsqueeze(-2)  # (*B, K, 2)
    b = (w * d.unsqueeze(-2)).sum(-1)  # along-heading distance of each centre
    c = w.square().sum(-1) - discs[..., 2].square()  # > 0: the robot is outside
    disc = b * b - c
    t_hit = b - disc.clamp_min(0.0).sqrt()  # first crossing of each circle
    hit = (disc > 0) & (t_hit >= 0) & (t_hit < step_size)
    t = torch.where(hit, (t_hit - 1e-4).clamp_min(0.0), step_size).amin(-1, keepdim=True)
    p = robot + t * d
    if area_size is not None:
        q = p.clamp(0.0, area_size)
        # The clamp slides the end along a wall: where the straight path to the slid end then
        # crosses a disc (one that overlaps the wall), the robot does not move.
        slid = (q != p).any(-1)
        crosses = segment_blocked(robot, q.unsqueeze(-2), discs).squeeze(-1)
        bad = inside_any(q.unsqueeze(-2), discs).squeeze(-1) | (slid & crosses)
        p = torch.where(bad.unsqueeze(-1), robot, q)
    return p


def ray_distances(
    robot: torch.Tensor,
    directions: torch.Tensor,
    discs: torch.Tensor,
    area_size: float,
    max_range: float | None = None,
) -> torch.Tensor:
    """Distance from ``robot`` (*B, 2) along each direction (D,) (radians, world frame) to the
    first disc or wall, capped at ``max_range`` -> (*B, D): a range finder's reading."""
    d = torch.stack((torch.cos(directions), torch.sin(directions)), -1)  # (D, 2)
    # walls: the exit distance of the square along each ray
    big = torch.finfo(robot.dtype).max
    tx = torch.where(
        d[:, 0] > 0,
        (area_size - robot[..., 0:1]) / d[:, 0].clamp_min(1e-12),
        torch.where(d[:, 0] < 0, -robot[..., 0:1] / d[:, 0].clamp_max(-1e-12), big),
    )
    ty = torch.where(
        d[:, 1] > 0,
        (area_size - robot[..., 1:2]) / d[:, 1].clamp_min(1e-12),
        torch.where(d[:, 1] < 0, -robot[..., 1:2] / d[:, 1].clamp_max(-1e-12), big),
    )
    t = torch.minimum(tx, ty).clamp_min(0.0)  # (*B, D)
    if discs.shape[-2] > 0:
        w = discs[..., :2] - robot.unsqueeze(-2)  # (*B, K, 2)
        b = w @ d.T  # (*B, K, D)
        c = (w.square().sum(-1) - discs[..., 2].square()).unsqueeze(-1)
        disc = b * b - c
        t_hit = b - disc.clamp_min(0.0).sqrt()
        hit = (disc > 0) & (t_hit >= 0)
        t = torch.minimum(t, torch.where(hit, t_hit, big).amin(-2))
    if max_range is not None:
        t = t.clamp_max(max_range)
    return t
