"""A slow, obvious, single-env NumPy histogram filter (float64), written from the design card.

It shares no code with :mod:`activeloc`: the tests feed it the robot positions and measurements an
env produced and compare beliefs, estimates, errors and rewards. Every function handles one env
(no batch dimension); loops over targets and cells are kept where they make the math plain.

Conventions (design card): cell (r, c) of a G x G grid over [0, L]^2 has centre
x = (c + 0.5) L / G, y = (r + 0.5) L / G (row = y, column = x); beliefs are log histograms
normalized so that each target's maximum is 0.
"""

from __future__ import annotations

import math

import numpy as np


def wrap(a):
    """Angles to (-pi, pi]: pi - ((pi - a) mod 2 pi), since numpy's mod lands in [0, 2 pi)."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=np.float64), 2 * math.pi)


def centres(grid_size: int, area_size: float) -> np.ndarray:
    """Cell-centre coordinates (G,) along one axis."""
    return (np.arange(grid_size, dtype=np.float64) + 0.5) * (area_size / grid_size)


def log_likelihood(sensor, robot, z, sigma, grid_size, area_size) -> np.ndarray:
    """log f(z_i | cell) up to a constant for every target i and cell -> (m, G, G).

    robot (2,), z (m,). Bearing: -(wrap(atan2(y - py, x - px) - z))^2 / (2 sigma^2);
    range: -(hypot(x - px, y - py) - z)^2 / (2 sigma^2).
    """
    robot = np.asarray(robot, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    c = centres(grid_size, area_size)
    x = c[None, :]  # (1, G): columns are x
    y = c[:, None]  # (G, 1): rows are y
    if sensor == "bearing":
        field = np.arctan2(y - robot[1], x - robot[0])  # (G, G)
        resid = wrap(field[None] - z[:, None, None])
    elif sensor == "range":
        field = np.hypot(x - robot[0], y - robot[1])
        resid = field[None] - z[:, None, None]
    else:
        raise ValueError(sensor)
    return -(resid**2) / (2.0 * sigma**2)


def normalize(log_belief: np.ndarray) -> np.ndarray:
    """Shift every target's log histogram (m, G, G) so that its maximum is 0."""
    out = np.empty_like(log_belief)
    for i in range(log_belief.shape[0]):
        out[i] = log_belief[i] - log_belief[i].max()
    return out


def run_filter(sensor, robots, measurements, sigma, grid_size, area_size) -> np.ndarray:
    """Bayes filter from a uniform prior over a trajectory -> log beliefs (T, m, G, G).

    robots (T, 2) and measurements (T, m): entry k is the k-th measurement and where it was
    taken; the returned entry k is the belief after fusing measurements 0..k.
    """
    robots = np.asarray(robots, dtype=np.float64)
    measurements = np.asarray(measurements, dtype=np.float64)
    m = measurements.shape[1]
    belief = np.zeros((m, grid_size, grid_size))
    out = []
    for p, z in zip(robots, measurements, strict=True):
        belief = normalize(belief + log_likelihood(sensor, p, z, sigma, grid_size, area_size))
        out.append(belief)
    return np.stack(out)


def estimate_argmax(log_belief: np.ndarray, area_size: float) -> np.ndarray:
    """Centre of the maximal cell per target -> (m, 2) as (x, y); where several cells share the
    maximum, the mean of their centres."""
    m, G, _ = log_belief.shape
    cell = area_size / G
    out = np.zeros((m, 2))
    for i in range(m):
        best, tied = -np.inf, []
        for r in range(G):
            for c in range(G):
                if log_belief[i, r, c] > best:
                    best, tied = log_belief[i, r, c], [(r, c)]
                elif log_belief[i, r, c] == best:
                    tied.append((r, c))
        r, c = np.mean(tied, axis=0)
        out[i] = ((c + 0.5) * cell, (r + 0.5) * cell)
    return out


def estimate_mean(log_belief: np.ndarray, area_size: float) -> np.ndarray:
    """Posterior mean of exp(log_belief) per target -> (m, 2)."""
    m, G, _ = log_belief.shape
    c = centres(G, area_size)
    out = np.zeros((m, 2))
    for i in range(m):
        w = np.exp(log_belief[i] - log_belief[i].max())
        out[i] = ((w * c[None, :]).sum() / w.sum(), (w * c[:, None]).sum() / w.sum())
    return out


def estimate_corner(log_belief: np.ndarray, area_size: float) -> np.ndarray:
    """Lower-left corner of the maximal cells, averaged over ties (the authors' code) -> (m, 2)."""
    m, G, _ = log_belief.shape
    cell = area_size / G
    out = np.zeros((m, 2))
    for i in range(m):
        rows, cols = np.nonzero(log_belief[i] == log_belief[i].max())
        out[i] = (cols.mean() * cell, rows.mean() * cell)
    return out


def belief_image(log_belief: np.ndarray) -> np.ndarray:
    """I = sum_i exp(l_i), divided by its maximum: (m, G, G) -> (G, G) in [0, 1]."""
    img = np.exp(log_belief).sum(axis=0)
    return img / img.max()


def predict(log_belief: np.ndarray, motion_std: float, area_size: float) -> np.ndarray:
    """Blur each exp(l_i) with N(0, motion_std^2 I) between walls that reflect -> (m, G, G).

    Method of images: on [0, L] with reflecting walls, a point at v spreads like free Gaussians
    centred at 2 n L + v and 2 n L - v for every integer n; sampled at the cell centres and
    weighted by the cell width, that gives a (G, G) transfer matrix per axis.
    """
    m, G, _ = log_belief.shape
    cell = area_size / G
    c = centres(G, area_size)
    n_images = 2 + math.ceil(4 * motion_std / area_size)
    w = np.zeros((G, G))  # w[x, v]: mass moving from centre v to centre x along one axis
    for n in range(-n_images, n_images + 1):
        for image in (2 * n * area_size + c, 2 * n * area_size - c):
            d = c[:, None] - image[None, :]
            w += cell * np.exp(-0.5 * (d / motion_std) ** 2) / (math.sqrt(2 * math.pi) * motion_std)
    out = np.empty_like(log_belief)
    for i in range(m):
        h = np.exp(log_belief[i] - log_belief[i].max())
        # rows (y) mix through the left factor, columns (x) through the right one
        out[i] = np.log(np.maximum(w @ h @ w.T, 1e-300))
    return normalize(out)


def move(robot, heading, step_size, area_size) -> np.ndarray:
    """One clamped holonomic step of the robot -> (2,)."""
    p = np.asarray(robot, dtype=np.float64) + step_size * np.array(
        [math.cos(heading), math.sin(heading)]
    )
    return np.clip(p, 0.0, area_size)


# ------------------------------------------------------------------- worlds with obstacles
# Written from the world's definitions (one env, float64), not from activeloc.world: discs are
# rows (x, y, radius), a disc of radius 0 is padding and never an obstacle. Every decision at a
# boundary (a cell centre on a disc's rim, at max_range, on the edge of the field of view, a
# line of sight that grazes a disc) comes with its margin, so that a test can set apart the few
# cells float32 may decide the other way.

SENSING_FLOOR = 1e-6


def cell_centre_points(grid_size: int, area_size: float) -> np.ndarray:
    """The cell centres as (G, G, 2) points (x, y): entry [r, c] is the centre of cell (r, c)."""
    c = centres(grid_size, area_size)
    pts = np.empty((grid_size, grid_size, 2))
    pts[..., 0] = c[None, :]
    pts[..., 1] = c[:, None]
    return pts


def real_discs(discs) -> np.ndarray:
    """The discs (K, 3) without the radius-0 padding."""
    discs = np.asarray(discs, dtype=np.float64).reshape(-1, 3)
    return discs[discs[:, 2] > 0]


def disc_occupancy(discs, grid_size: int, area_size: float):
    """Obstacle cells (centre strictly inside a disc) and each cell's margin: (G, G) bool, (G, G)
    float, the distance from the centre to the nearest rim (inf without discs)."""
    pts = cell_centre_points(grid_size, area_size)
    occupied = np.zeros((grid_size, grid_size), dtype=bool)
    margin = np.full((grid_size, grid_size), np.inf)
    for x, y, r in real_discs(discs):
        d = np.hypot(pts[..., 0] - x, pts[..., 1] - y)
        occupied |= d < r
        margin = np.minimum(margin, np.abs(d - r))
    return occupied, margin


def inside(point, discs) -> bool:
    """Whether a point (2,) lies strictly inside a disc."""
    return any(math.hypot(point[0] - x, point[1] - y) < r for x, y, r in real_discs(discs))


def segment_disc_distance(a, b, centre) -> np.ndarray:
    """Distance from ``centre`` (2,) to the segments from ``a`` (2,) to each of ``b`` (..., 2):
    the nearest point is a + t (b - a) with t = (c - a).(b - a) / |b - a|^2 clipped to [0, 1]."""
    a = np.asarray(a, dtype=np.float64)
    u = np.asarray(b, dtype=np.float64) - a
    w = np.asarray(centre, dtype=np.float64) - a
    uu = (u * u).sum(-1)
    t = np.clip(np.divide((u * w).sum(-1), uu, out=np.zeros_like(uu), where=uu > 0), 0.0, 1.0)
    nearest = a + t[..., None] * u
    return np.hypot(nearest[..., 0] - centre[0], nearest[..., 1] - centre[1])


def visibility(
    robot,
    heading,
    discs,
    points,
    max_range=None,
    fov=None,
    line_of_sight=False,
    edge: float = 2e-5,
):
    """Whether each point (..., 2) is seen from ``robot`` (2,) facing ``heading`` -> (seen,
    ambiguous), both bool (...,).

    Seen: |v - p| <= max_range; |wrap(atan2(v - p) - heading)| <= fov / 2; with line of sight,
    no disc's rim comes closer than its radius to the segment p -> v. ``ambiguous``: the answer
    hangs on a condition within ``edge`` of its boundary (distance, or radians for the field of
    view) and no other condition is false by more than that.
    """
    robot = np.asarray(robot, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    dx, dy = points[..., 0] - robot[0], points[..., 1] - robot[1]
    dist = np.hypot(dx, dy)
    slack = []  # per condition: how far inside (> 0) or outside (< 0) its boundary
    if max_range is not None:
        slack.append(max_range - dist)
    if fov is not None and fov < 2 * math.pi:
        off = wrap(np.arctan2(dy, dx) - heading)
        slack.append(0.5 * fov - np.abs(off))
    if line_of_sight:
        for x, y, r in real_discs(discs):
            slack.append(segment_disc_distance(robot, points, (x, y)) - r)
    if not slack:
        return np.ones(dist.shape, dtype=bool), np.zeros(dist.shape, dtype=bool)
    slack = np.stack(slack)
    holds = (slack >= 0).all(0)  # a point on a boundary is seen (a rim blocks only inside it)
    clearly_false = (slack < -edge).any(0)
    near = (np.abs(slack) < edge).any(0)
    return holds, near & ~clearly_false


def detection_prob(distance, prob: float, decay=None) -> np.ndarray:
    """p_d(d) = prob, or prob exp(-d / decay) with a decay."""
    distance = np.asarray(distance, dtype=np.float64)
    if decay is None:
        return np.full(distance.shape, float(prob))
    return prob * np.exp(-distance / decay)


def detection_probability(robot, heading, discs, points, sensing: dict, edge: float = 2e-5):
    """q(v) = p_d(|v - p|) seen(v) at points (..., 2) -> (q, ambiguous) (see :func:`visibility`).

    ``sensing``: max_range, fov, line_of_sight, detection_prob, detection_decay (the env's
    fields; missing ones are off)."""
    seen, ambiguous = visibility(
        robot,
        heading,
        discs,
        points,
        sensing.get("max_range"),
        sensing.get("fov"),
        sensing.get("line_of_sight", False),
        edge,
    )
    points = np.asarray(points, dtype=np.float64)
    dist = np.hypot(points[..., 0] - robot[0], points[..., 1] - robot[1])
    p_d = detection_prob(dist, sensing.get("detection_prob", 1.0), sensing.get("detection_decay"))
    return p_d * seen, ambiguous


def sensing_update(
    log_belief, sensor, robot, heading, discs, z, detected, sigma, sensing, L, edge=2e-5
):
    """One detection / miss update of every target's log belief (m, G, G) -> (new, ambiguous).

    A detected target: + log max(q, 1e-6) + log f(z | v); a missed one: + log max(1 - q, 1e-6);
    then each target's maximum is shifted to 0. ``ambiguous`` (G, G): the cells whose q may be
    decided the other way by float32.
    """
    m, G, _ = log_belief.shape
    q, ambiguous = detection_probability(
        robot, heading, discs, cell_centre_points(G, L), sensing, edge
    )
    loglik = log_likelihood(sensor, robot, z, sigma, G, L)
    out = np.empty_like(log_belief)
    for i in range(m):
        if detected[i]:
            out[i] = log_belief[i] + np.log(np.maximum(q, SENSING_FLOOR)) + loglik[i]
        else:
            out[i] = log_belief[i] + np.log(np.maximum(1.0 - q, SENSING_FLOOR))
    return normalize(out), ambiguous


def obstacle_log_prior(occupied) -> np.ndarray:
    """log prior weight of each cell: 0 in free space, log 1e-6 on obstacle cells."""
    return np.where(occupied, math.log(SENSING_FLOOR), 0.0)


def run_sensing_filter(
    sensor,
    robots,
    headings,
    discs,
    measurements,
    detected,
    sigma,
    grid_size,
    area_size,
    sensing,
    motion_std=None,
    edge=2e-5,
):
    """The filter of a world with obstacles over a trajectory -> (log beliefs (T, m, G, G),
    ambiguous (T, G, G)).

    robots (T, 2), headings (T,), measurements and detected (T, m); discs (K, 3) are fixed for
    the episode. The prior is :func:`obstacle_log_prior`; with ``motion_std`` each entry after
    the first is first blurred (:func:`predict`, walls reflecting, obstacles ignored by the
    blur) and the obstacle prior is applied again. ``ambiguous[k]``: cells whose q at step k
    float32 may decide the other way (they, and, through the blur, their neighbours, may differ).
    """
    robots = np.asarray(robots, dtype=np.float64)
    measurements = np.asarray(measurements, dtype=np.float64)
    m = measurements.shape[1]
    occupied, _ = disc_occupancy(discs, grid_size, area_size)
    prior = obstacle_log_prior(occupied)
    belief = np.broadcast_to(prior, (m, grid_size, grid_size)).copy()
    beliefs, ambiguous = [], []
    for k, (p, h, z, det) in enumerate(zip(robots, headings, measurements, detected, strict=True)):
        if k > 0 and motion_std is not None:
            belief = predict(belief, motion_std, area_size) + prior
        belief, amb = sensing_update(
            belief, sensor, p, h, discs, z, det, sigma, sensing, area_size, edge
        )
        beliefs.append(belief)
        ambiguous.append(amb)
    return np.stack(beliefs), np.stack(ambiguous)


def move_blocked(robot, heading, step_size, discs, area_size) -> np.ndarray:
    """One step among discs -> (2,): along the heading until the step's end or 1e-4 before the
    first rim the robot would cross (the smaller root t of |p + t d - c| = r), then clamped to
    the walls [0, area_size]^2 (None: none); a clamped point inside a disc means no move."""
    p = np.asarray(robot, dtype=np.float64)
    d = np.array([math.cos(heading), math.sin(heading)])
    t = step_size
    for x, y, r in real_discs(discs):
        w = np.array([x, y]) - p
        # |w - t d|^2 = r^2  <=>  t^2 - 2 (w.d) t + (|w|^2 - r^2) = 0
        half_b, c = w @ d, w @ w - r * r
        disc = half_b * half_b - c
        if disc <= 0:
            continue
        first = half_b - math.sqrt(disc)
        if 0 <= first < step_size:
            t = min(t, max(first - 1e-4, 0.0))
    q = p + t * d
    if area_size is None:  # no walls (the env's clamp_robot=False)
        return q
    q = np.clip(q, 0.0, area_size)
    return p if inside(q, discs) else q


def ray_distance(robot, direction, discs, area_size, max_range=None) -> float:
    """Distance along one ray (radians) to the first wall or rim, capped at ``max_range``."""
    p = np.asarray(robot, dtype=np.float64)
    d = np.array([math.cos(direction), math.sin(direction)])
    best = math.inf
    for axis in range(2):  # the walls x or y = 0 and = L
        if d[axis] > 0:
            best = min(best, (area_size - p[axis]) / d[axis])
        elif d[axis] < 0:
            best = min(best, -p[axis] / d[axis])
    for x, y, r in real_discs(discs):
        w = np.array([x, y]) - p
        half_b, c = w @ d, w @ w - r * r
        if half_b * half_b - c > 0:
            first = half_b - math.sqrt(half_b * half_b - c)
            if first >= 0:
                best = min(best, first)
    best = max(best, 0.0)
    return best if max_range is None else min(best, max_range)
