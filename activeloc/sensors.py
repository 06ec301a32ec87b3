"""Sensor models: noisy measurements and their log-likelihood on the belief grid.

Every function takes tensors with any leading batch shape ``*B`` and never mutates its inputs.
A sensor model is a small object with a name, a default noise and four methods; adding a new
modality (say bearing+range) means writing one more class and registering it in ``SENSORS``.

Conventions (design card): bearing ``z = atan2(qy - py, qx - px) + e`` reported wrapped to
``(-pi, pi]``; range ``z = ||q - p|| + e``; ``e ~ N(0, sigma^2)``.
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "SensorModel",
    "BearingSensor",
    "RangeSensor",
    "SENSORS",
    "make_sensor",
    "wrap_angle",
    "poly_atan2",
]


def wrap_angle(x: torch.Tensor) -> torch.Tensor:
    """Wrap angles to ``(-pi, pi]``."""
    # remainder maps to [0, 2 pi); -pi itself folds to +pi so the interval is half-open on the left.
    y = torch.remainder(x + math.pi, 2 * math.pi) - math.pi
    return torch.where(y <= -math.pi, y + 2 * math.pi, y)


# atan(t) ~ t * P(t^2) on [0, 1]: a degree-7 polynomial in t^2 fitted by least squares to the
# float64 arctan on 20,001 points (max abs error 1.2e-7 there; 4.8e-7 rad, 2 float32 ulps of pi,
# after float32 evaluation and the quadrant folds, measured against torch.atan2 on the 200 x 200
# field of 256 robot positions).
_ATAN_COEFFS = (
    0.9999994160035325,
    -0.3333022235532035,
    0.19951110891900367,
    -0.13933229393279406,
    0.0970935073714705,
    -0.05688089274197415,
    0.02256682612662815,
    -0.004257409078050146,
)


def poly_atan2(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``atan2(y, x)`` in [-pi, pi] from a polynomial, within 5e-7 rad of ``torch.atan2``.

    Only elementwise arithmetic and selects, so ``torch.compile`` fuses it into one vectorized
    loop: on the project's CPU it is twice as fast as the compiled ``torch.atan2`` (SLEEF's
    1-ulp kernel), which is the largest single cost of a bearing update's field. In eager mode
    it is a dozen passes and slower than ``torch.atan2``: only the compiled kernel uses it
    (:meth:`SensorModel.fused_field`). ``atan2(0, 0) = 0`` like torch.
    """
    ax, ay = x.abs(), y.abs()
    big = torch.maximum(ax, ay)
    t = torch.minimum(ax, ay) / torch.where(big > 0, big, 1.0)
    s = t * t
    p = _ATAN_COEFFS[-1]
    for c in reversed(_ATAN_COEFFS[:-1]):
        p = p * s + c
    p = p * t  # atan(min / max) in [0, pi / 4]
    p = torch.where(ay > ax, 0.5 * math.pi - p, p)  # first octant -> first quadrant
    p = torch.where(x < 0, math.pi - p, p)  # -> upper half plane
    return torch.where(y < 0, -p, p)


class SensorModel:
    """Base class of a relative-measurement sensor.

    Subclasses define :meth:`true_measurement` (the noiseless ``z(p, q)``), :meth:`residual`
    (``z_v - z_hat`` with whatever periodicity the quantity has) and the Fisher information
    geometry in :meth:`fisher_terms`.
    """

    name: str = "base"
    default_noise_std: float = 1.0
    periodic: bool = False
    # Angle from the line of sight to the gradient of the noiseless measurement w.r.t. the target
    # position (used with ``fisher_terms`` by :mod:`activeloc.fisher`); None: unknown.
    fisher_gradient_offset: float | None = None

    def true_measurement(self, robot: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """Noiseless measurement from ``robot`` (*B, 2) to ``points`` (*B, n, 2) -> (*B, n)."""
        raise NotImplementedError

    def field(self, robot: torch.Tensor, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
        """Noiseless measurement from ``robot`` (*B, 2) to every cell centre -> (*B, G, G).

        ``xs`` / ``ys`` (G,) are the cell-centre coordinates of the columns / rows. The field does
        not depend on the target, so one field serves all ``m`` targets' updates.
        """
        raise NotImplementedError

    def fused_field(self, robot: torch.Tensor, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
        """:meth:`field` as the compiled belief kernel computes it (default: the same).

        A sensor may override it with a form that compiles to faster code, equal to
        :meth:`field` within a documented rounding tolerance.
        """
        return self.field(robot, xs, ys)

    def residual(self, field: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """``z_v - z_hat`` on the grid: field (*B, 1, G, G), z (*B, m, 1, 1) -> (*B, m, G, G)."""
        return field - z

    def squared_residual(self, field: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """``residual(field, z) ** 2``, what the filter needs; shapes as :meth:`residual`."""
        return self.residual(field, z).square_()

    def finalize(self, z: torch.Tensor) -> torch.Tensor:
        """Map a raw noisy measurement to its reported range (e.g. wrap a bearing)."""
        return z

    def measure(
        self,
        robot: torch.Tensor,
        targets: torch.Tensor,
        noise_std: float,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Noisy measurements of ``targets`` (*B, m, 2) from ``robot`` (*B, 2) -> (*B, m)."""
        z = self.true_measurement(robot, targets)
        noise = torch.randn(z.shape, generator=generator, device=z.device, dtype=z.dtype)
        return self.finalize(z + noise_std * noise)

    def log_likelihood(
        self,
        robot: torch.Tensor,
        z: torch.Tensor,
        xs: torch.Tensor,
        ys: torch.Tensor,
        noise_std: float,
    ) -> torch.Tensor:
        """Gaussian log-likelihood (up to a constant) of every cell: -> (*B, m, G, G).

        ``log f(z_hat | v) = -(r(v))^2 / (2 sigma^2)`` with ``r`` the residual (paper eq. for the
        histogram update). Reference implementation; the env uses the fused kernel in
        :mod:`activeloc.belief`.
        """
        f = self.field(robot, xs, ys).unsqueeze(-3)
        r = self.residual(f, z[..., None, None])
        return r.square().mul_(-0.5 / noise_std**2)

    def fisher_terms(
        self, robot: torch.Tensor, targets: torch.Tensor, noise_std: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-measurement Fisher weight ``w`` and direction angle ``phi`` -> two (*B, m).

        One measurement adds ``w g g^T`` to a target's Fisher information, where ``g`` is the
        unit gradient direction; for bearing ``g = (-sin phi, cos phi)`` and ``w = 1/(s^2 d^2)``,
        for range ``g = (cos phi, sin phi)`` and ``w = 1/s^2`` (design card, Baselines).
        Only ``phi`` modulo pi matters for ``g g^T``, so the same angle serves both.
        """
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def _bearing(robot: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    d = points - robot.unsqueeze(-2)
    return torch.atan2(d[..., 1], d[..., 0])


class BearingSensor(SensorModel):
    """Bearing-only sensor (e.g. a directional antenna); radians."""

    name = "bearing"
    default_noise_std = 0.2
    periodic = True
    fisher_gradient_offset = 0.5 * math.pi  # perpendicular to the line of sight

    def true_measurement(self, robot, points):
        return _bearing(robot, points)

    def field(self, robot, xs, ys):
        dx = xs - robot[..., 0:1]  # (*B, G): column offsets
        dy = ys - robot[..., 1:2]  # (*B, G): row offsets
        return torch.atan2(dy.unsqueeze(-1), dx.unsqueeze(-2))

    def fused_field(self, robot, xs, ys):
        # Within 5e-7 rad of field(): 1/400,000 of the default noise (0.2 rad).
        dx = xs - robot[..., 0:1]
        dy = ys - robot[..., 1:2]
        return poly_atan2(dy.unsqueeze(-1), dx.unsqueeze(-2))

    def residual(self, field, z):
        # The residual of a bearing is an angle: without the wrap, a target due west of the robot
        # (phi near +-pi) would get two half-beliefs on opposite sides of the seam.
        return wrap_angle(field - z)

    def squared_residual(self, field, z):
        # Both the field (atan2) and z (reported wrapped) lie in [-pi, pi], so d = field - z lies in
        # [-2 pi, 2 pi] and the wrapped |residual| is min(|d|, 2 pi - |d|): four cheap elementwise
        # ops instead of a remainder and a select (the filter's hottest line, see benchmarks/).
        d = (field - z).abs_()
        return torch.minimum(d, 2 * math.pi - d).square_()

    def finalize(self, z):
        return wrap_angle(z)

    def fisher_terms(self, robot, targets, noise_std):
        d = targets - robot.unsqueeze(-2)
        dist2 = d.square().sum(-1)
        phi = torch.atan2(d[..., 1], d[..., 0])
        # The bearing gradient is perpendicular to the line of sight: rotating by 90 degrees
        # does not change the pair products sin^2(phi_k - phi_l) used by the closed form.
        return 1.0 / (noise_std**2 * dist2), phi


class RangeSensor(SensorModel):
    """Range-only sensor (e.g. signal strength or time of flight); area units."""

    name = "range"
    default_noise_std = 1.0
    fisher_gradient_offset = 0.0  # along the line of sight

    def true_measurement(self, robot, points):
        return (points - robot.unsqueeze(-2)).norm(dim=-1)

    def field(self, robot, xs, ys):
        dx = xs - robot[..., 0:1]
        dy = ys - robot[..., 1:2]
        return torch.hypot(dy.unsqueeze(-1), dx.unsqueeze(-2))

    def fisher_terms(self, robot, targets, noise_std):
        d = targets - robot.unsqueeze(-2)
        phi = torch.atan2(d[..., 1], d[..., 0])
        return torch.full_like(phi, 1.0 / noise_std**2), phi


SENSORS: dict[str, type[SensorModel]] = {"bearing": BearingSensor, "range": RangeSensor}


def make_sensor(sensor: str | SensorModel) -> SensorModel:
    """Return a sensor model from its name (``"bearing"`` / ``"range"``) or pass one through."""
    if isinstance(sensor, SensorModel):
        return sensor
    try:
        return SENSORS[sensor]()
    except (KeyError, TypeError):
        raise ValueError(
            f"sensor must be one of {sorted(SENSORS)} or a SensorModel instance, got {sensor!r}"
        ) from None
