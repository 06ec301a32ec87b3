"""Fisher information: closed form against direct 2x2 sums, O(1) updates, Cramer-Rao bounds."""

import math

import numpy as np
import pytest
import torch

from activeloc import fisher
from activeloc.sensors import BearingSensor, RangeSensor

SENSORS = {"bearing": (BearingSensor(), 0.2), "range": (RangeSensor(), 1.0)}


def _direct_matrix(sensor_name, robots, target, sigma, prior):
    """eps I + sum_k w_k g_k g_k^T built in NumPy straight from the geometry."""
    J = prior * np.eye(2)
    for p in robots:
        d = target - p
        r = np.hypot(*d)
        if sensor_name == "bearing":  # d atan2 / dq = (-dy, dx) / r^2
            grad = np.array([-d[1], d[0]]) / r**2
        else:  # d ||q - p|| / dq = (dx, dy) / r
            grad = d / r
        J += np.outer(grad, grad) / sigma**2
    return J


@pytest.mark.parametrize("sensor_name", ["bearing", "range"])
@pytest.mark.parametrize("prior", [0.0, 1e-6, 0.3])
def test_det_and_matrix_match_direct_sum(sensor_name, prior):
    sensor, sigma = SENSORS[sensor_name]
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 17):
        robots = rng.uniform(0, 20, (n, 2))
        target = rng.uniform(5, 15, 2)
        info = fisher.path_info(
            sensor,
            torch.tensor(robots),
            torch.tensor(target).view(1, 2),
            sigma,
        )[0]  # (3,)
        J = _direct_matrix(sensor_name, robots, target, sigma, prior)
        np.testing.assert_allclose(fisher.info_matrix(info, prior).numpy(), J, rtol=1e-10)
        np.testing.assert_allclose(
            fisher.det(info, prior).item(), np.linalg.det(J), rtol=1e-9, atol=1e-15
        )
        if n > 1 or prior > 0:  # one measurement and no prior: J is singular
            bound = math.sqrt(np.trace(np.linalg.inv(J)))
            np.testing.assert_allclose(fisher.crlb(info, prior).item(), bound, rtol=1e-8)


@pytest.mark.parametrize("sensor_name", ["bearing", "range"])
def test_det_equals_pair_sum(sensor_name):
    """(W^2 - |Z|^2)/4 = sum_{k<l} w_k w_l sin^2(phi_k - phi_l) (Bishop et al.)."""
    sensor, sigma = SENSORS[sensor_name]
    g = torch.Generator().manual_seed(1)
    robots = torch.rand(9, 2, generator=g, dtype=torch.float64) * 20
    targets = torch.rand(3, 2, generator=g, dtype=torch.float64) * 10 + 5
    w, phi = sensor.fisher_terms(robots, targets.expand(9, 3, 2), sigma)  # (9, 3)
    pair = torch.zeros(3, dtype=torch.float64)
    for k in range(9):
        for m in range(k + 1, 9):
            pair += w[k] * w[m] * torch.sin(phi[k] - phi[m]) ** 2
    info = fisher.path_info(sensor, robots, targets, sigma)  # (3, 3)
    torch.testing.assert_close(fisher.det(info, prior=0.0), pair, rtol=1e-10, atol=0)


def test_one_bearing_or_two_collinear_give_only_the_prior():
    sensor, sigma = SENSORS["bearing"]
    robots = torch.tensor([[0.0, 0.0], [2.0, 2.0], [4.0, 4.0]], dtype=torch.float64)
    target = torch.tensor([[10.0, 10.0]], dtype=torch.float64)
    info = fisher.path_info(sensor, robots, target, sigma)
    eps = 1e-3
    # Collinear bearings are all along one line of sight: only eps^2 + eps W survives.
    expected = eps**2 + eps * info[0, 0]
    torch.testing.assert_close(fisher.det(info, eps)[0], expected, rtol=1e-9, atol=0)


@pytest.mark.parametrize("sensor_name", ["bearing", "range"])
def test_incremental_update_equals_batch_sum(sensor_name):
    sensor, sigma = SENSORS[sensor_name]
    g = torch.Generator().manual_seed(2)
    path = torch.rand(4, 6, 2, generator=g, dtype=torch.float64) * 20  # (B, T, 2)
    targets = torch.rand(4, 3, 2, generator=g, dtype=torch.float64) * 20  # (B, m, 2)
    info = torch.zeros(4, 3, 3, dtype=torch.float64)
    steps = []
    for t in range(6):
        info = fisher.add_position(info, sensor, path[:, t], targets, sigma)
        steps.append(info)
    cumulative = fisher.path_info(sensor, path, targets, sigma, cumulative=True)  # (B, T, m, 3)
    torch.testing.assert_close(cumulative, torch.stack(steps, 1))
    torch.testing.assert_close(fisher.path_info(sensor, path, targets, sigma), info)


def test_mask_drops_measurements():
    sensor, sigma = SENSORS["range"]
    g = torch.Generator().manual_seed(3)
    path = torch.rand(2, 5, 2, generator=g) * 20
    targets = torch.rand(2, 2, 2, generator=g) * 20
    mask = torch.tensor([[True, True, False, True, False], [False] * 4 + [True]])
    masked = fisher.path_info(sensor, path, targets, sigma, mask=mask)
    torch.testing.assert_close(
        masked[0], fisher.path_info(sensor, path[0, [0, 1, 3]], targets[0], sigma)
    )
    torch.testing.assert_close(masked[1], fisher.path_info(sensor, path[1, [4]], targets[1], sigma))


def test_crlb_along_path_static_and_moving():
    sensor, sigma = SENSORS["bearing"]
    g = torch.Generator().manual_seed(4)
    path = torch.rand(3, 8, 2, generator=g) * 20  # (B, T, 2)
    targets = torch.rand(3, 2, 2, generator=g) * 10 + 5  # (B, m, 2)
    bound = fisher.crlb_along_path(sensor, path, targets, sigma)
    assert bound.shape == (3, 8, 2) and bound.dtype == torch.float32
    assert (bound[:, 1:] <= bound[:, :-1] * (1 + 1e-6)).all(), "information only grows"
    # Per-step target positions that happen to be constant reproduce the static bound.
    moving = targets.unsqueeze(1).expand(3, 8, 2, 2)
    torch.testing.assert_close(fisher.crlb_along_path(sensor, path, moving, sigma), bound)
    # Moving targets: each measurement counts at the target's position at that step.
    moving = moving + torch.randn(3, 8, 2, 2, generator=g)
    b = fisher.crlb_along_path(sensor, path, moving, sigma)
    info = fisher.measurement_info(sensor, path.double(), moving.double(), sigma).sum(1)
    torch.testing.assert_close(b[:, -1], fisher.crlb(info).float())
    with pytest.raises(ValueError, match="targets must be"):
        fisher.crlb_along_path(sensor, path, targets[0, 0], sigma)


def test_min_distance_floors_the_weight_and_keeps_the_direction():
    sensor, sigma = SENSORS["bearing"]
    robot = torch.tensor([10.0, 10.0], dtype=torch.float64)
    targets = torch.tensor([[10.0, 10.0], [10.05, 10.0], [10.0, 13.0]], dtype=torch.float64)
    info = fisher.measurement_info(sensor, robot, targets, sigma, min_distance=0.1)
    assert torch.isfinite(info).all()
    w_floor = 1 / (sigma**2 * 0.1**2)
    torch.testing.assert_close(info[:2, 0], torch.full((2,), w_floor, dtype=torch.float64))
    # The close target due east keeps its direction: gradient along y, so Z = -W (cos 2 psi = -1).
    torch.testing.assert_close(info[1, 1], torch.tensor(-w_floor, dtype=torch.float64))
    far = fisher.measurement_info(sensor, robot, targets[2:], sigma)
    torch.testing.assert_close(info[2:], far)


def test_unbatched_shapes_and_unknown_sensor():
    sensor, sigma = SENSORS["range"]
    info = fisher.measurement_info(sensor, torch.zeros(2), torch.ones(4, 2), sigma)
    assert info.shape == (4, 3)
    assert fisher.det(info).shape == (4,)

    class Renamed(RangeSensor):  # a subclass keeps its parent's gradient geometry
        name = "renamed"

    same = fisher.measurement_info(Renamed(), torch.zeros(2), torch.ones(4, 2), sigma)
    assert torch.equal(same, info)

    class Unknown(RangeSensor):
        name = "unknown"
        fisher_gradient_offset = None

    with pytest.raises(ValueError, match="fisher_gradient_offset"):
        fisher.measurement_info(Unknown(), torch.zeros(2), torch.ones(4, 2), sigma)
