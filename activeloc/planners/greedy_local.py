"""Greedy-Local: the one-step expected-information planner on the histogram beliefs.

For a candidate next position ``p'`` and target ``i`` the planner computes the mutual information
between the target position ``X_i`` (distributed as the current belief) and the next measurement
``Z_i = z(p', X_i) + e``. With additive noise ``I(X; Z) = H(Z) - H(e)`` (Hoffmann & Tomlin 2010),
and the density of ``Z`` is the belief-weighted histogram of the noiseless measurement
``z(p', v)`` over the cells ``v``, convolved with the noise density. The heading maximizing
``sum_i I(X_i; Z_i)`` (equivalently, minimizing the expected posterior entropy) wins.

Discretization (documented choices):

* planning cells, adaptive per target (:func:`belief_support`): the belief is sum-pooled in linear
  space (exact marginalization onto coarser cells) by the smallest factor 1, 2, 4, ... dividing
  ``G`` at which at most ``max_cells`` cells carry mass above ``1e-6``; those cells (their centres
  and masses) are the support. A spread-out belief is planned on coarse cells, a tight one on the
  env's own cells. (A fixed coarse grid makes a target that is already localized look uncertain
  forever, its few remaining cells straddling a coarse border; from close by that phantom
  uncertainty is worth more than anything else and the robot parks on the target.)
* measurement bins of width ``sigma / bins_per_sigma``; each cell's mass is spread over the four
  nearest bin centres with cubic Lagrange weights, which keep the mean, variance and skew of a
  point mass (linear splitting would add up to ``width^2 / 4`` of variance, a bias of up to
  0.008 nats per measurement at 4 bins per sigma: as large as the real gain of a target that is
  already well localized); bearings use circular bins over 2 pi and a wrapped Gaussian kernel,
  ranges linear bins over [0, L sqrt 2] padded so that no mass wraps around;
* the convolution is an FFT product; ``H(e)`` is the discrete entropy of the same kernel, so a
  measurement whose outcome is certain scores exactly 0;
* a target sits anywhere inside its cell, not at the centre: given the cell, the measurement
  spreads by ``s^2 = |grad z|^2 c^2 / 12`` more than the noise (``c`` the cell side; ``|grad z|^2
  = w sigma^2`` with ``w`` the Fisher weight of ``SensorModel.fisher_terms``), so the information
  about *which cell* is ``H(Z) - E_v[H(Z | v)]`` with the Gaussian estimate ``H(Z | v) = H(e) +
  log(1 + w_v c^2 / 12) / 2``, floored at 0. This matters next to the robot: bearings to cells a
  few cells away resolve the cells perfectly in the centre-point model but not in reality, and
  without the term the robot parks on a localized target, collecting phantom information;
* moving targets: the belief is first blurred with the per-step motion covariance (the
  measurement is taken after the targets move).

Worlds (:mod:`activeloc.world`): the candidates move as the env moves the robot and blocked
headings score ``-inf`` (:meth:`~activeloc.planners.base.Planner.allowed`). With limited
sensing the next step's outcome is ``Y = (D, Z)``, a detection or a miss and, if detected, the
measurement; with the support's weights ``w_v`` and each cell's detection probability from the
candidate, ``q_v = p_d(|v - p'|) visible(v | p', heading)`` (the candidate heading is the robot's
new heading; :meth:`activeloc.world.SensingParams.probability` at the cell centres, with the
env's discs), the score is, exactly on the support,

    I(X; Y) = H_b(P) - sum_v w_v H_b(q_v) + P I(X; Z | D = 1),    P = sum_v w_v q_v,

``H_b`` the binary entropy: what a miss or a detection says (a miss is informative: it moves
mass away from the cells that would have been seen), plus the measurement's information under
the detected branch, computed as above (cell-spread correction included) with the weights
``w_v q_v / P``. With every ``q_v = 1`` it is the score above. Moving targets in a world: after
the blur the obstacle cells are weighted down again, as the env does.

Vectorized over envs, headings, targets and cells; the heading dimension is processed in chunks so
that the (envs, headings, targets, cells) block stays below ``max_block`` elements.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase

from activeloc import belief as B
from activeloc import world as W
from activeloc.planners.base import Planner

__all__ = [
    "GreedyLocalPlanner",
    "belief_support",
    "measurement_information",
    "binary_entropy",
]

# Cells more than e^60 below the best one carry no usable mass. exp() of them would give subnormal
# floats, which make the CPU arithmetic that follows tens of times slower (measured: 1.5 s instead
# of 0.08 s per planning step early in an episode), so log beliefs are clamped here first.
_LOG_FLOOR = -60.0


def _levels(grid_size: int, max_cells: int) -> list[int]:
    """Pooling factors, finest first, each at least twice the previous; the last fits max_cells."""
    levels = [1]
    for f in range(2, grid_size + 1):
        if (grid_size // levels[-1]) ** 2 <= max_cells:
            break
        if grid_size % f == 0 and f >= 2 * levels[-1]:
            levels.append(f)
    if (grid_size // levels[-1]) ** 2 > max_cells:  # no divisor fits: one cell for everything
        levels.append(grid_size)
    return levels


def belief_support(
    log_belief: torch.Tensor, area_size: float, max_cells: int, tol: float = 1e-6
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sparse, adaptively pooled support of each belief (see the module docstring).

    (*B, m, G, G) log beliefs -> ``mass`` (*B, m, C) summing to 1 and ``points`` (*B, m, C, 2),
    the (x, y) centres of the chosen cells, and ``cell`` (*B, m) their side. Cells under ``tol``
    are dropped; ``C <= max_cells`` is the largest number of cells any belief kept, and the
    unused slots of the others have mass 0.
    """
    G = log_belief.shape[-1]
    lead = log_belief.shape[:-2]
    # clamp rather than zero the negligible cells: e^-60 is still a normal float32 (no subnormal
    # slowdown), and 40 000 of them weigh nothing next to the best cell's 1.
    h = B.normalize(log_belief).clamp_min_(_LOG_FLOOR).exp_().reshape(-1, 1, G, G)
    n = h.shape[0]  # prod(*B) m
    threshold = tol * h.sum(dim=(-3, -2, -1))  # (n,): tol of each belief's total mass
    mass = h.new_zeros(n, max_cells)
    points = h.new_zeros(n, max_cells, 2)
    cell = h.new_zeros(n)
    chosen = torch.zeros(n, dtype=torch.bool, device=h.device)
    levels = _levels(G, max_cells)
    pyramid = {1: h}
    for level, f in enumerate(levels):
        if f > 1:  # sum-pool the coarsest level f is a multiple of, not the full grid
            base = max(b for b in pyramid if f % b == 0)
            pyramid[f] = F.avg_pool2d(pyramid[base], f // base) * (f // base) ** 2
        pooled = pyramid[f]
        P = G // f
        flat = pooled.flatten(1)  # (n, P^2)
        take = ~chosen
        if level < len(levels) - 1:
            take &= (flat > threshold[:, None]).sum(-1) <= max_cells
        rows = take.nonzero().squeeze(-1)
        if rows.numel() == 0:
            continue
        k = min(max_cells, P * P)
        w, idx = flat[rows].topk(k, dim=-1)  # (r, k)
        row = torch.div(idx, P, rounding_mode="floor")
        mass[rows, :k] = w
        points[rows, :k] = (torch.stack((idx - row * P, row), -1).to(h.dtype) + 0.5) * (
            area_size / P
        )
        cell[rows] = area_size / P
        chosen[rows] = True
        if bool(chosen.all()):
            break
    mass = mass / mass.sum(-1, keepdim=True)
    keep = mass > tol
    keep[:, 0] = True  # the heaviest cell, whatever its mass
    mass = torch.where(keep, mass, 0.0)
    mass = mass / mass.sum(-1, keepdim=True)
    # topk sorts, so every belief's kept cells come first: trim the slots nobody uses.
    C = int(keep.sum(-1).max())
    mass, points = mass[:, :C].reshape(*lead, C), points[:, :C].reshape(*lead, C, 2)
    return mass, points, cell.reshape(lead)


class _Bins:
    """Measurement-axis discretization and the noise kernel's spectrum for one sensor."""

    def __init__(self, periodic: bool, noise_std: float, area_size: float, bins_per_sigma: float):
        width = noise_std / bins_per_sigma
        if periodic:
            self.count = max(8, math.ceil(2 * math.pi / width))
            self.width = 2 * math.pi / self.count
            self.origin = -math.pi
            self.length = self.count
            self.scatter_length = self.count + 4  # two padding bins each side, folded back
            offsets = torch.arange(self.count, dtype=torch.float64) * self.width
            wraps = torch.arange(-3, 4, dtype=torch.float64) * 2 * math.pi
            x = offsets[:, None] + wraps[None, :]
            kernel = torch.exp(-0.5 * (x / noise_std) ** 2).sum(-1)
        else:
            self.count = math.ceil(area_size * math.sqrt(2) / width) + 1
            self.width = width
            self.origin = 0.0
            radius = math.ceil(5 * noise_std / width)
            # Data sits in count + 3 bins; the kernel widens it by 2 radius; a longer circular
            # buffer then equals linear convolution.
            self.length = self.scatter_length = self.count + 3 + 2 * radius
            j = torch.arange(self.length, dtype=torch.float64)
            j = torch.where(j > self.length // 2, j - self.length, j)
            kernel = torch.exp(-0.5 * (j * width / noise_std) ** 2) * (j.abs() <= radius)
        self.periodic = periodic
        kernel = kernel / kernel.sum()
        self.kernel_spectrum = torch.fft.rfft(kernel)
        self.noise_entropy = float(-(kernel * kernel.clamp_min(1e-300).log()).sum())

    def histogram(self, z: torch.Tensor, mass: torch.Tensor) -> torch.Tensor:
        """Histogram of ``z`` (..., C) weighted by ``mass`` (broadcastable) -> (..., length).

        Cubic Lagrange weights over the bins ``lower - 1 .. lower + 2`` around ``z``. Bin
        ``lower >= -1`` (bearings > -pi, ranges >= 0), so the indices are shifted by 2; periodic
        bins spill into two padding bins at each end, folded back onto the circle afterwards.
        """
        u = (z - self.origin) / self.width - 0.5
        lower = u.floor()
        t = u - lower
        base = lower.long() + 1
        tt1, tp_t2 = t * (t - 1), (t + 1) * (t - 2)
        weights = (-tt1 * (t - 2) / 6, tp_t2 * (t - 1) / 2, -tp_t2 * t / 2, tt1 * (t + 1) / 6)
        hist = z.new_zeros(*z.shape[:-1], self.scatter_length)
        for o, w in enumerate(weights):
            hist.scatter_add_(-1, base + o, mass * w)
        if self.periodic:
            n = self.count
            circle = hist[..., 2 : n + 2].clone()
            circle[..., n - 2 :] += hist[..., :2]
            circle[..., :2] += hist[..., n + 2 :]
            hist = circle
        return hist


def binary_entropy(p: torch.Tensor) -> torch.Tensor:
    """``H_b(p) = -p log p - (1 - p) log(1 - p)`` in nats (0 at p = 0 and p = 1)."""
    return -(torch.special.xlogy(p, p) + torch.special.xlogy(1.0 - p, 1.0 - p))


def measurement_information(mass: torch.Tensor, field: torch.Tensor, bins: _Bins) -> torch.Tensor:
    """``I(X; Z)`` per candidate and target.

    ``mass`` (N, m, C) belief mass over C cells (or (N, K, m, C), one per candidate), ``field``
    (N, K, m, C) noiseless measurement of each target's cells from each candidate; returns
    (N, K, m) in nats.
    """
    hist = bins.histogram(field, mass if mass.dim() == field.dim() else mass.unsqueeze(1))
    spectrum = bins.kernel_spectrum.to(device=mass.device)
    density = torch.fft.irfft(torch.fft.rfft(hist.double()) * spectrum, n=bins.length)
    density = density.clamp_min(0.0)
    density = density / density.sum(-1, keepdim=True)
    entropy = -(density * density.clamp_min(1e-300).log()).sum(-1)
    return (entropy - bins.noise_entropy).to(mass.dtype)


class GreedyLocalPlanner(Planner):
    """One-step expected-information greedy planner on the beliefs (no truth used).

    Args:
        env: the env (or its ``EnvParams``) to plan for.
        num_headings: ``K`` candidate headings.
        max_cells: most planning cells per target (see :func:`belief_support`).
        bins_per_sigma: measurement bins per noise standard deviation.
        max_block: largest (envs x headings x targets x cells) block built at once.
    """

    in_keys = ["robot_position", "log_belief"]

    def __init__(
        self,
        env,
        num_headings: int = 36,
        max_cells: int = 512,
        bins_per_sigma: float = 4.0,
        max_block: int = 2**24,
    ):
        super().__init__(env, num_headings)
        s = self.settings
        if isinstance(max_cells, bool) or not isinstance(max_cells, int) or max_cells < 1:
            raise ValueError(f"max_cells must be an integer >= 1, got {max_cells!r}")
        if not bins_per_sigma > 0:
            raise ValueError(f"bins_per_sigma must be a number > 0, got {bins_per_sigma!r}")
        self.max_cells = max_cells
        self.max_block = max_block
        self.bins = _Bins(s.sensor.periodic, s.noise_std, s.area_size, bins_per_sigma)
        extra = self.world_keys() + (["occupancy"] if s.world and s.motion_std > 0 else [])
        self.in_keys = ["robot_position", "log_belief", *extra]

    def information(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Headings (K,) and the summed expected information of each -> (*B, K); in a world a
        blocked heading's is ``-inf``."""
        s = self.settings
        log_belief = td.get("log_belief")  # (*B, m, G, G)
        robot = td.get("robot_position")  # (*B, 2)
        discs = self.discs(td)
        batch, m = robot.shape[:-1], log_belief.shape[-3]
        if s.motion_std > 0:
            log_belief = B.predict(log_belief, s.motion_std, s.area_size)
            occupied = td.get("occupancy", None) if discs is not None else None
            if occupied is not None:  # the blurred mass that entered an obstacle goes back out
                log_belief = log_belief + W.free_log_prior(occupied).unsqueeze(-3)
        mass, points, cell = belief_support(log_belief, s.area_size, self.max_cells)
        C = mass.shape[-1]
        mass = mass.reshape(-1, m, C)  # (N, m, C)
        cell_var = cell.reshape(-1, 1, m, 1) ** 2 / 12.0  # (N, 1, m, 1)
        points = points.reshape(-1, 1, m * C, 2)  # (N, 1, m C, 2)
        headings = self.headings(robot.device)  # (K,)
        # (N, D, 3)
        flat_discs = None if discs is None else discs.reshape(mass.shape[0], *discs.shape[-2:])
        cand = self.candidates(robot.reshape(-1, 2), headings, flat_discs)  # (N, K, 2)
        N, K = cand.shape[:2]
        sensing = discs is not None and s.limited_sensing
        chunk = max(1, self.max_block // max(1, N * m * C))
        parts = []
        for k in range(0, K, chunk):
            c = cand[:, k : k + chunk]  # (N, k', 2)
            field = s.sensor.true_measurement(c, points).unflatten(-1, (m, C))  # (N, k', m, C)
            w, _ = s.sensor.fisher_terms(c, points, s.noise_std)
            spread = torch.log1p(w.unflatten(-1, (m, C)) * cell_var)  # (N, k', m, C)
            if not sensing:
                gain = measurement_information(mass, field, self.bins)  # (N, k', m)
                gain = gain - 0.5 * (mass.unsqueeze(1) * spread).sum(-1)
                parts.append(gain.clamp_min(0.0).sum(-1))
                continue
            h = headings[k : k + chunk].expand(c.shape[:-1])  # (N, k')
            q = s.sensing.probability(c, points, h, flat_discs.unsqueeze(1))  # (N, k', m C)
            parts.append(self._sensing_gain(mass, q.unflatten(-1, (m, C)), field, spread))
        gain = torch.cat(parts, -1)  # (N, K)
        if discs is not None:
            allowed = self.allowed(self.shortfall(robot.reshape(-1, 2), headings, cand))
            gain = torch.where(allowed, gain, -torch.inf)
        return headings, gain.reshape(*batch, K)

    def _sensing_gain(self, mass, q, field, spread) -> torch.Tensor:
        """``I(X; (D, Z))`` summed over targets: mass (N, m, C), detection probabilities ``q``,
        ``field`` and cell-spread terms (N, k', m, C) -> (N, k')."""
        w = mass.unsqueeze(1).double()  # (N, 1, m, C)
        q = q.double()
        wq = w * q
        P = wq.sum(-1)  # (N, k', m): probability of a detection
        miss = binary_entropy(P.clamp(0.0, 1.0)) - (w * binary_entropy(q)).sum(-1)
        # The measurement's information under the detected branch, with weights w q / P (any
        # weights where P = 0: they are multiplied by P).
        detected = torch.where(P.unsqueeze(-1) > 0, wq / P.unsqueeze(-1).clamp_min(1e-300), w)
        detected = detected.to(mass.dtype)
        gain = measurement_information(detected, field, self.bins)  # (N, k', m)
        gain = (gain - 0.5 * (detected * spread).sum(-1)).clamp_min(0.0)
        total = miss.clamp_min(0.0) + P * gain.double()
        return total.sum(-1).to(mass.dtype)

    def choose(self, headings: torch.Tensor, gain: torch.Tensor) -> torch.Tensor:
        """The heading taken given :meth:`information`'s headings (K,) and gains (*B, K): the
        best one (a subclass may choose otherwise) -> (*B,)."""
        return headings[gain.argmax(-1)]

    def plan(self, td: TensorDictBase) -> torch.Tensor:
        return self.choose(*self.information(td))
