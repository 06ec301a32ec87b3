"""Fisher information of 2-D target positions from bearing or range measurements, batched.

One measurement of a target at ``q`` taken from ``p`` adds ``w g g^T`` to the target's Fisher
information, with ``g`` the unit gradient direction of the noiseless measurement at angle ``psi``
(bearing: ``psi = phi + pi/2``, perpendicular to the line of sight, ``w = 1/(sigma^2 d^2)``; range:
``psi = phi``, ``w = 1/sigma^2``; ``w`` and ``phi`` come from ``SensorModel.fisher_terms``).

With ``g g^T = (I + R(2 psi)) / 2``, ``R(a) = [[cos a, sin a], [sin a, -cos a]]``, a sum of
measurements is fully described per target by three numbers, the **info vector**
``(W, Zr, Zi)`` with ``W = sum w`` and ``Zr + i Zi = Z = sum w e^{2 i psi}``, stored in a last
dimension of size 3. Adding a measurement is an O(1) addition. With the prior ``eps I``::

    J = eps I + sum_k w_k g_k g_k^T = (eps + W/2) I + (1/2) [[Zr, Zi], [Zi, -Zr]]
    det J   = (eps + W/2)^2 - |Z|^2/4 = eps^2 + eps W + (W^2 - |Z|^2)/4
    tr J    = 2 eps + W,        tr J^-1 = tr J / det J
    (W^2 - |Z|^2)/4 = sum_{k<l} w_k w_l sin^2(psi_k - psi_l)      (Bishop et al. 2010)

The pair form shows that ``det`` only depends on angle differences, so the rotation by pi/2 of
bearing gradients does not change it; the matrix itself does depend on it. ``sqrt(tr J^-1)`` is
the Cramer-Rao bound on the position RMSE of any unbiased estimator.

Work in float64 where ``W`` can get large (bearings close to a target): ``W^2 - |Z|^2`` cancels.
Every function accepts any leading batch shape and never mutates its inputs.
"""

from __future__ import annotations

import torch

from activeloc.sensors import SensorModel

__all__ = [
    "DEFAULT_PRIOR",
    "gradient_offset",
    "measurement_info",
    "add_position",
    "path_info",
    "info_matrix",
    "det",
    "trace_inverse",
    "crlb",
    "crlb_along_path",
]

# Prior information eps (1 / area units^2): a prior std of 1000 units, negligible against any real
# measurement yet enough to keep det J > 0 (and 1/det finite) before two distinct bearings exist.
DEFAULT_PRIOR = 1e-6


def gradient_offset(sensor: SensorModel) -> float:
    """Angle between the line of sight and the measurement gradient (bearing pi/2, range 0).

    Read from the sensor's ``fisher_gradient_offset``, so a new sensor model brings its own.
    """
    offset = getattr(sensor, "fisher_gradient_offset", None)
    if offset is None:
        raise ValueError(
            f"sensor {sensor!r} defines no fisher_gradient_offset, so its Fisher information is "
            f"unknown; set it on the SensorModel subclass (bearing: pi/2, range: 0)"
        )
    return float(offset)


def measurement_info(
    sensor: SensorModel,
    robot: torch.Tensor,
    targets: torch.Tensor,
    noise_std: float,
    min_distance: float = 0.0,
) -> torch.Tensor:
    """Info vector of one measurement: robot (*B, 2), targets (*B, m, 2) -> (*B, m, 3).

    ``min_distance`` > 0 pushes targets closer than that out along the line of sight before the
    information is computed, so a bearing taken on top of a target adds a large but finite weight
    (planners use about a grid cell: the filter cannot resolve finer geometry anyway).
    """
    if min_distance > 0:
        d = targets - robot.unsqueeze(-2)  # (*B, m, 2)
        n2 = d.square().sum(-1, keepdim=True)
        # A target exactly on the robot has no direction; any one will do, take +x.
        on_top = n2 == 0
        d = torch.where(on_top, d.new_tensor([min_distance, 0.0]), d)
        n2 = torch.where(on_top, n2.new_tensor(min_distance**2), n2)
        targets = robot.unsqueeze(-2) + d * (n2.clamp_min(min_distance**2) / n2).sqrt()
    w, phi = sensor.fisher_terms(robot, targets, noise_std)  # (*B, m) each
    psi2 = 2.0 * (phi + gradient_offset(sensor))
    return torch.stack((w, w * torch.cos(psi2), w * torch.sin(psi2)), -1)


def add_position(
    info: torch.Tensor,
    sensor: SensorModel,
    robot: torch.Tensor,
    targets: torch.Tensor,
    noise_std: float,
    min_distance: float = 0.0,
) -> torch.Tensor:
    """O(1) update: ``info`` (*B, m, 3) plus a measurement from ``robot`` (*B, 2) -> (*B, m, 3)."""
    new = measurement_info(sensor, robot, targets, noise_std, min_distance)
    return info + new.to(info.dtype)


def path_info(
    sensor: SensorModel,
    path: torch.Tensor,
    targets: torch.Tensor,
    noise_std: float,
    mask: torch.Tensor | None = None,
    cumulative: bool = False,
    min_distance: float = 0.0,
) -> torch.Tensor:
    """Information of measurements taken along ``path`` (*B, T, 2).

    ``targets`` is (*B, m, 2) for static targets, or (*B, T, m, 2) for the target positions at each
    measurement (moving targets: every measurement then counts w.r.t. where the target was, and
    the process noise between them is ignored). ``mask`` (*B, T) bool drops measurements that were
    not taken, (*B, T, m) those of single targets (one that was not detected). Returns
    (*B, m, 3), or (*B, T, m, 3) with ``cumulative`` (the info after each step).
    """
    if targets.dim() == path.dim():  # static: one position per target, shared by every step
        targets = targets.unsqueeze(-3).expand(*path.shape[:-1], *targets.shape[-2:])
    elif targets.dim() != path.dim() + 1:
        raise ValueError(
            f"targets must be (*B, m, 2) or (*B, T, m, 2) for a path (*B, T, 2); got path "
            f"{tuple(path.shape)} and targets {tuple(targets.shape)}"
        )
    info = measurement_info(sensor, path, targets, noise_std, min_distance)  # (*B, T, m, 3)
    if mask is not None:
        per_target = mask.dim() == path.dim()  # (*B, T, m)
        info = info * (mask[..., None] if per_target else mask[..., None, None]).to(info.dtype)
    return info.cumsum(-3) if cumulative else info.sum(-3)


def info_matrix(info: torch.Tensor, prior: float = DEFAULT_PRIOR) -> torch.Tensor:
    """The 2x2 Fisher information ``J = eps I + sum w g g^T``: (*B, 3) -> (*B, 2, 2)."""
    W, zr, zi = info.unbind(-1)
    a = prior + 0.5 * W
    row0 = torch.stack((a + 0.5 * zr, 0.5 * zi), -1)
    row1 = torch.stack((0.5 * zi, a - 0.5 * zr), -1)
    return torch.stack((row0, row1), -2)


def det(info: torch.Tensor, prior: float = DEFAULT_PRIOR) -> torch.Tensor:
    """``det J`` from the info vector: (*B, 3) -> (*B,).

    Written as ``eps^2 + eps W + (W - |Z|)(W + |Z|)/4`` to keep the cancellation in one factor;
    ``W >= |Z|`` holds exactly, so that factor is clamped at zero against rounding.
    """
    W = info[..., 0]
    z = torch.hypot(info[..., 1], info[..., 2])
    return prior * prior + prior * W + 0.25 * (W - z).clamp_min(0.0) * (W + z)


def trace_inverse(info: torch.Tensor, prior: float = DEFAULT_PRIOR) -> torch.Tensor:
    """``tr J^-1 = tr J / det J``: (*B, 3) -> (*B,), the summed variance bound of (x, y)."""
    return (2.0 * prior + info[..., 0]) / det(info, prior)


def crlb(info: torch.Tensor, prior: float = DEFAULT_PRIOR) -> torch.Tensor:
    """Cramer-Rao bound on the position RMSE, ``sqrt(tr J^-1)``: (*B, 3) -> (*B,)."""
    return trace_inverse(info, prior).sqrt()


def crlb_along_path(
    sensor: SensorModel,
    path: torch.Tensor,
    targets: torch.Tensor,
    noise_std: float,
    prior: float = DEFAULT_PRIOR,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """Position-RMSE bound of every target after each measurement of a path -> (*B, T, m).

    ``path`` (*B, T, 2) holds the measurement positions (the reset position first), ``targets``
    (*B, m, 2) or (*B, T, m, 2) as in :func:`path_info`. Computed in float64; returned in the
    path's dtype.
    """
    info = path_info(sensor, path.double(), targets.double(), noise_std, mask=mask, cumulative=True)
    return crlb(info, prior).to(path.dtype)
