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
    """Centre of the first maximal cell in row-major order, per target -> (m, 2) as (x, y)."""
    m, G, _ = log_belief.shape
    cell = area_size / G
    out = np.zeros((m, 2))
    for i in range(m):
        best, best_rc = -np.inf, None
        for r in range(G):
            for c in range(G):
                if log_belief[i, r, c] > best:  # strict: ties keep the earlier cell
                    best, best_rc = log_belief[i, r, c], (r, c)
        r, c = best_rc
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
