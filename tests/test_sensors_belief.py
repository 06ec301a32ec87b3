"""Tier 1: tiny hand-computed cases for the sensor models and the pure belief functions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import ndimage

from activeloc import belief as B
from activeloc.sensors import BearingSensor, RangeSensor, make_sensor, wrap_angle

F32_PI = float(torch.tensor(math.pi, dtype=torch.float32))  # float32(pi) is slightly above pi


def grid3():
    xs = B.cell_centers(3, 3.0)  # centres 0.5, 1.5, 2.5
    return xs, xs


def one_update(sensor, robot, z, sigma, xs, ys, m_prior=None):
    """A single measurement fused into a uniform prior with the env's fused kernel."""
    robot = torch.tensor(robot, dtype=torch.float32)
    z = torch.tensor(z, dtype=torch.float32)
    G = xs.numel()
    prior = B.uniform_log_belief((), z.numel(), G) if m_prior is None else m_prior
    return B.filter_update(prior, sensor.field(robot, xs, ys), z, sensor, sigma)


# ------------------------------------------------------------------------------------ wrap_angle
def test_wrap_angle_lands_in_half_open_interval():
    x = torch.tensor([-math.pi, math.pi, 0.0, 2 * math.pi, -2 * math.pi, 1e3, -7.5, 3.2, -3.2])
    y = wrap_angle(x)
    assert (y > -F32_PI).all() and (y <= F32_PI).all()
    assert y[0].item() == F32_PI and y[1].item() == F32_PI  # -pi comes out as +pi, never -pi
    assert torch.allclose(y[2:5], torch.zeros(3), atol=1e-6)
    assert torch.allclose(y[7:], torch.tensor([3.2 - 2 * math.pi, 2 * math.pi - 3.2]), atol=1e-6)
    # in float64 every odd multiple of pi lands on +pi (float32 rounding moves 3 pi off the seam)
    odd = torch.tensor([-math.pi, 3 * math.pi, -3 * math.pi, -5 * math.pi], dtype=torch.float64)
    assert torch.allclose(wrap_angle(odd), torch.full((4,), math.pi, dtype=torch.float64))


def test_wrap_angle_is_periodic_and_identity_inside():
    g = torch.Generator().manual_seed(0)
    x = (torch.rand(1000, generator=g, dtype=torch.float64) - 0.5) * 40.0
    y = wrap_angle(x)
    assert (y > -math.pi).all() and (y <= math.pi).all()
    k = (x - y) / (2 * math.pi)
    assert torch.allclose(k, k.round(), atol=1e-9)  # shifted by a whole number of turns
    inside = torch.linspace(-3.1, 3.1, 101, dtype=torch.float64)
    assert torch.allclose(wrap_angle(inside), inside, rtol=0, atol=1e-12)
    assert wrap_angle(torch.tensor(-math.pi, dtype=torch.float64)).item() == math.pi


# --------------------------------------------------------------------------------------- bearing
def test_bearing_three_by_three_exact_log_likelihood():
    # Robot below the grid at (1.5, -1.5), measured bearing due north (pi/2). Cell (r, c) is at
    # dx = c - 1, dy = r + 2, so the residual is -atan(dx / dy): zero in the middle column and
    # -2 atan(1/dy)^2 (sigma = 0.5) on the side columns.
    xs, ys = grid3()
    sensor = BearingSensor()
    ll = sensor.log_likelihood(torch.tensor([1.5, -1.5]), torch.tensor([math.pi / 2]), xs, ys, 0.5)
    a, b, c = -0.42993821066, -0.20704683851, -0.12002909077  # -2 atan(1/2)^2, 1/3, 1/4
    expected = torch.tensor([[[a, 0.0, a], [b, 0.0, b], [c, 0.0, c]]])
    assert ll.shape == (1, 3, 3)
    assert torch.allclose(ll, expected, atol=1e-6)
    post = one_update(sensor, [1.5, -1.5], [math.pi / 2], 0.5, xs, ys)
    assert torch.allclose(post, expected, atol=1e-6)  # the prior is flat and the max is already 0
    # three tied cells in the middle column: the estimate is their centroid, the middle cell
    est = B.estimate(post, 3.0)
    assert torch.allclose(est, torch.tensor([[1.5, 1.5]]))
    # the corner estimate averages the lower-left corners (1, 0), (1, 1), (1, 2) of the ties
    assert torch.allclose(B.estimate(post, 3.0, "corner"), torch.tensor([[1.0, 1.0]]))


def test_bearing_diagonal_ties_and_angle_identities():
    # Robot at the origin, bearing pi/4: the diagonal cells tie at 0, and the residuals of the
    # off-diagonal cells are atan identities (atan(1/3) - pi/4 = -atan(1/2), ...).
    xs, ys = grid3()
    post = one_update(BearingSensor(), [0.0, 0.0], [math.pi / 4], 1.0, xs, ys)[0]
    h, q, t = math.atan(0.5) ** 2 / 2, math.atan(0.25) ** 2 / 2, math.atan(2 / 3) ** 2 / 2
    expected = torch.tensor([[0.0, -h, -t], [-h, 0.0, -q], [-t, -q, 0.0]])
    assert torch.allclose(post, expected, atol=1e-6)
    # the three diagonal cells tie: their centroid is the middle one
    assert torch.allclose(B.estimate(post[None], 3.0), torch.tensor([[1.5, 1.5]]))


def wrap_case(z):
    """Robot at (8.9, 4.5) on a 9 x 9 grid of unit cells: row 4 lies due west (bearing pi)."""
    xs = B.cell_centers(9, 9.0)
    return one_update(BearingSensor(), [8.9, 4.5], [z], 0.2, xs, xs)[0]


@pytest.mark.parametrize("z", [-math.pi + 0.01, math.pi - 0.01, math.pi])
def test_bearing_wrap_at_pi_gives_one_contiguous_region(z):
    post = wrap_case(z)
    assert torch.isfinite(post).all()
    high = (post > -2.0).numpy()
    _, n_regions = ndimage.label(high)
    assert n_regions == 1
    assert high[3, 0] and high[4, 0] and high[5, 0]  # the band straddles the seam at row 4
    # every cell of row 4 (x < 8.9) has bearing exactly pi: all tie, the estimate is their centroid
    assert torch.allclose(B.estimate(post[None, None], 9.0)[0, 0], torch.tensor([4.5, 4.5]))


def test_bearing_wrap_exact_values_across_the_seam():
    # z = -pi + 0.01 lies across the seam from the true bearing pi. Cell (3, 0) has bearing
    # -pi + atan(1/8.4), cell (5, 0) has pi - atan(1/8.4): the wrapped residuals are
    # atan(1/8.4) - 0.01 and -(atan(1/8.4) + 0.01); unwrapped, (5, 0) would be ~ -462.
    xs = B.cell_centers(9, 9.0)
    z = torch.tensor([-math.pi + 0.01])
    ll = BearingSensor().log_likelihood(torch.tensor([8.9, 4.5]), z, xs, xs, 0.2)[0]
    assert ll[4, 0].item() == pytest.approx(-(0.01**2) / 0.08, abs=1e-5)
    assert ll[3, 0].item() == pytest.approx(-0.14712589048, abs=1e-5)
    assert ll[5, 0].item() == pytest.approx(-0.20637087006, abs=1e-5)
    # row 4 is the maximum, so the fused, normalized update is ll shifted by 0.01^2 / 0.08
    assert torch.allclose(wrap_case(z.item()), ll + 0.01**2 / 0.08, atol=1e-5)


def test_bearing_measure_is_wrapped_near_the_seam():
    g = torch.Generator().manual_seed(1)
    robot = torch.tensor([8.9, 4.5]).expand(2000, 2)
    target = torch.tensor([[0.5, 4.5]]).expand(2000, 1, 2)
    z = BearingSensor().measure(robot, target, 0.2, g)
    assert z.shape == (2000, 1)
    assert (z > -F32_PI).all() and (z <= F32_PI).all()
    assert (z.abs() > math.pi - 1.0).all()  # all near the seam, on both of its sides
    assert 0.3 < (z < 0).float().mean().item() < 0.7


# ----------------------------------------------------------------------------------------- range
def test_range_three_by_three_exact_log_likelihood():
    # Robot at the centre of cell (0, 0), measured range 1, sigma 1: ll = -(d - 1)^2 / 2 with
    # d in {0, 1, sqrt 2, 2, sqrt 5, sqrt 8}.
    xs, ys = grid3()
    post = one_update(RangeSensor(), [0.5, 0.5], [1.0], 1.0, xs, ys)[0]
    s2, s5, s8 = -0.0857864376, -0.7639320225, -1.6715728753
    expected = torch.tensor([[-0.5, 0.0, -0.5], [0.0, s2, s5], [-0.5, s5, s8]])
    assert torch.allclose(post, expected, atol=1e-6)
    # ties at (0, 1) and (1, 0): the estimate is the mean of their centres, (1, 1)
    assert torch.allclose(B.estimate(post[None], 3.0), torch.tensor([[1.0, 1.0]]))
    assert torch.allclose(B.estimate(post[None], 3.0, "corner"), torch.tensor([[0.5, 0.5]]))


def test_two_measurements_add_in_log_space_and_renormalize():
    xs, ys = grid3()
    sensor = RangeSensor()
    first = one_update(sensor, [0.5, 0.5], [1.0], 1.0, xs, ys)
    both = one_update(sensor, [2.5, 2.5], [1.0], 1.0, xs, ys, m_prior=first)
    mirror = torch.flip(first, dims=(-2, -1))  # the second robot sees the mirrored picture
    expected = first + mirror
    expected = expected - expected.max()
    assert torch.allclose(both, expected, atol=1e-6)
    assert both.max().item() == 0.0
    # filter_update agrees with the reference form update(l, log f) and leaves its input alone
    before = first.clone()
    ll = sensor.log_likelihood(torch.tensor([2.5, 2.5]), torch.tensor([1.0]), xs, ys, 1.0)
    assert torch.allclose(B.update(first, ll), both, atol=1e-6)
    assert torch.equal(first, before)


def test_fused_update_matches_log_likelihood_over_batches():
    g = torch.Generator().manual_seed(2)
    xs = B.cell_centers(12, 6.0)
    for sensor in (BearingSensor(), RangeSensor()):
        robot = torch.rand(2, 3, 2, generator=g) * 6.0  # (*B, 2) with B = (2, 3)
        z = torch.rand(2, 3, 4, generator=g) * 3.0  # (*B, m)
        prior = B.normalize(-torch.rand(2, 3, 4, 12, 12, generator=g) * 5.0)
        fused = B.filter_update(prior, sensor.field(robot, xs, xs), z, sensor, 0.3)
        ref = B.update(prior, sensor.log_likelihood(robot, z, xs, xs, 0.3))
        assert fused.shape == (2, 3, 4, 12, 12)
        assert torch.allclose(fused, ref, atol=1e-5)
        assert torch.equal(fused.amax(dim=(-2, -1)), torch.zeros(2, 3, 4))


def test_fisher_terms_hand_values():
    robot, target = torch.tensor([0.0, 0.0]), torch.tensor([[3.0, 4.0]])
    w, phi = BearingSensor().fisher_terms(robot, target, 0.5)
    assert w.item() == pytest.approx(1.0 / (0.25 * 25.0))
    assert phi.item() == pytest.approx(math.atan2(4.0, 3.0))
    w, phi = RangeSensor().fisher_terms(robot, target, 0.5)
    assert w.item() == pytest.approx(4.0)
    assert phi.item() == pytest.approx(math.atan2(4.0, 3.0))


def test_make_sensor_rejects_unknown_names():
    assert isinstance(make_sensor("range"), RangeSensor)
    with pytest.raises(ValueError, match="sensor.*bearing"):
        make_sensor("sonar")


# -------------------------------------------------------------------------------------- estimate
def constructed(cells, G=4, fill=-50.0):
    """A (1, G, G) log belief with value ``fill`` everywhere except ``{(r, c): value}``."""
    lb = torch.full((1, G, G), fill)
    for (r, c), v in cells.items():
        lb[0, r, c] = v
    return lb


def test_cell_centers():
    assert torch.allclose(B.cell_centers(3, 3.0), torch.tensor([0.5, 1.5, 2.5]))
    assert torch.allclose(B.cell_centers(4, 8.0), torch.tensor([1.0, 3.0, 5.0, 7.0]))


def test_estimate_argmax_single_peak_is_row_y_column_x():
    est = B.estimate(constructed({(2, 1): 0.0}), 8.0)  # cells of size 2
    assert torch.allclose(est, torch.tensor([[3.0, 5.0]]))  # x from column 1, y from row 2


def test_estimate_ties_average_the_centres_for_argmax_the_corners_for_corner():
    lb = constructed({(2, 0): 0.0, (1, 3): 0.0})
    # centres (1, 5) and (7, 3) averaged
    assert torch.allclose(B.estimate(lb, 8.0, "argmax"), torch.tensor([[4.0, 4.0]]))
    # lower-left corners (6, 2) and (0, 4) averaged
    assert torch.allclose(B.estimate(lb, 8.0, "corner"), torch.tensor([[3.0, 3.0]]))


def test_estimate_mean_weights_cells_by_their_histogram():
    lb = constructed({(0, 0): 0.0, (0, 1): math.log(3.0)}, fill=-1e4)
    est = B.estimate(lb, 8.0, "mean")
    assert torch.allclose(est, torch.tensor([[(1.0 * 1 + 3.0 * 3) / 4, 1.0]]), atol=1e-6)


def test_estimate_batched_shapes_and_bad_method():
    g = torch.Generator().manual_seed(3)
    lb = B.normalize(torch.randn(2, 3, 5, 6, 6, generator=g))
    for method in ("argmax", "mean", "corner"):
        est = B.estimate(lb, 6.0, method)
        assert est.shape == (2, 3, 5, 2)
        assert (est >= 0).all() and (est <= 6.0).all()
    flat = lb.flatten(-2).argmax(-1)
    assert torch.equal(B.estimate(lb, 6.0)[..., 0], (flat % 6).float() + 0.5)
    with pytest.raises(ValueError, match="estimator"):
        B.estimate(lb, 6.0, "median")


# ---------------------------------------------------------------------------------- belief image
def test_belief_image_hand_values():
    h0 = torch.tensor([[1.0, 0.5], [0.0, 0.5]])
    h1 = torch.tensor([[0.0, 0.5], [0.25, 1.0]])
    lb = torch.stack((h0, h1)).clamp_min(1e-30).log()  # (m=2, 2, 2); log 0 stands in as -69
    img = B.belief_image(lb)
    assert torch.allclose(img, torch.tensor([[2 / 3, 2 / 3], [1 / 6, 1.0]]), atol=1e-6)
    assert B.image_mean(lb).item() == pytest.approx(0.625, abs=1e-6)


def test_belief_image_range_and_batch_shape():
    g = torch.Generator().manual_seed(4)
    lb = B.normalize(torch.randn(3, 2, 4, 8, 8, generator=g) * 20.0)
    img = B.belief_image(lb)
    assert img.shape == (3, 2, 8, 8)
    assert (img >= 0).all() and (img <= 1).all()
    assert torch.allclose(img.amax(dim=(-2, -1)), torch.ones(3, 2))
    assert torch.allclose(B.image_mean(lb), img.mean(dim=(-2, -1)), atol=1e-6)


# --------------------------------------------------------------------------------------- predict
def peak(G=21, r=10, c=10):
    return constructed({(r, c): 0.0}, G=G, fill=-1e4)  # exp underflows to 0 off the peak


def test_predict_blurs_a_delta_into_a_gaussian():
    lb = peak()
    before = lb.clone()
    out = B.predict(lb, motion_std=1.0, area_size=21.0)  # one cell per unit: std = 1 cell
    assert torch.equal(lb, before)
    assert torch.isfinite(out).all() and out.max().item() == 0.0
    assert out[0].flatten().argmax().item() == 10 * 21 + 10
    # a separable Gaussian kernel: log H(10 + i, 10 + j) - log H(10, 10) = -(i^2 + j^2) / 2
    i = torch.arange(-3, 4, dtype=torch.float32)
    expected = -0.5 * (i[:, None] ** 2 + i[None, :] ** 2)
    assert torch.allclose(out[0, 7:14, 7:14], expected, atol=1e-4)
    assert (out.exp() > 0.01).sum() > 20  # the mass spread out from one cell


def test_predict_keeps_a_broad_peak_and_spreads_it():
    G = 15
    c = B.cell_centers(G, 15.0)
    lb = -((c[None, :] - 7.5) ** 2 + (c[:, None] - 7.5) ** 2)[None, None] / 2.0  # (1, 1, G, G)
    out = B.predict(lb, motion_std=2.0, area_size=15.0)
    assert out.shape == lb.shape
    assert out[0, 0].flatten().argmax().item() == 7 * G + 7
    assert (out.exp().sum() > lb.exp().sum()).item()  # flatter, with the max still at 1
    assert torch.allclose(out[0, 0], out[0, 0].flip(-1), atol=1e-5)  # symmetry survives
    assert torch.allclose(out[0, 0], out[0, 0].T, atol=1e-5)


def test_predict_uniform_stays_uniform_and_wide_blur_stays_finite():
    flat = B.uniform_log_belief((2,), 3, 8)
    assert torch.allclose(B.predict(flat, 0.5, 8.0), flat, atol=1e-6)
    wide = B.predict(peak(G=8, r=0, c=7), motion_std=100.0, area_size=8.0)  # radius >> G
    assert torch.isfinite(wide).all() and wide.max().item() == 0.0
    assert (wide > -0.01).all()  # flat: the walls reflect the mass back, none drifts across


def test_predict_edge_peak_keeps_its_mirror_image():
    # A target in the edge cell next to a reflecting wall: by the method of images the blurred
    # density at the cell centres x = 0.5, 1.5 (std 1) is phi(0) + phi(1), phi(1) + phi(2).
    out = B.predict(peak(G=20, r=10, c=0), motion_std=1.0, area_size=20.0)[0, 10]
    ratio = (math.exp(-0.5) + math.exp(-2.0)) / (1.0 + math.exp(-0.5))
    assert out[0].item() == 0.0
    assert out[1].item() == pytest.approx(math.log(ratio), abs=1e-4)
    right = B.predict(peak(G=20, r=19, c=19), motion_std=1.0, area_size=20.0)[0]
    assert right[19, 18].item() == pytest.approx(math.log(ratio), abs=1e-4)
    assert right[18, 19].item() == pytest.approx(math.log(ratio), abs=1e-4)


def test_predict_underflow_is_floored_not_minus_inf():
    out = B.predict(peak(G=40, r=0, c=0), motion_std=0.5, area_size=40.0)
    assert torch.isfinite(out).all()
    assert out.min().item() > -100.0  # floored at log(float32 tiny) ~ -87 plus the shift


def test_measurement_step_bundles_update_estimate_and_image():
    xs = B.cell_centers(10, 5.0)
    sensor = BearingSensor()
    robot = torch.tensor([[1.0, 1.0], [4.0, 2.0]])
    z = torch.tensor([[0.3, 1.2], [2.0, -2.5]])
    prior = B.uniform_log_belief((2,), 2, 10)
    config = B.KernelConfig(sensor, noise_std=0.2, area_size=5.0, grid_size=10)
    lb, est, img_mean = B.measurement_step(config, prior, robot, z, need_image_mean=True)
    ref = B.update(prior, sensor.log_likelihood(robot, z, xs, xs, 0.2))
    assert torch.allclose(lb, ref, atol=1e-5)
    assert torch.equal(est, B.estimate(lb, 5.0))
    assert torch.allclose(img_mean, B.image_mean(lb))
    _, _, none = B.measurement_step(config, prior, robot, z)
    assert none is None
    assert np.isfinite(lb.numpy()).all()


@pytest.mark.parametrize("sensor", [BearingSensor(), RangeSensor()], ids=["bearing", "range"])
def test_squared_residual_equals_the_squared_residual(sensor):
    g = torch.Generator().manual_seed(0)
    field = (torch.rand(3, 1, 7, 7, generator=g) * 2 - 1) * math.pi
    z = sensor.finalize((torch.rand(3, 4, 1, 1, generator=g) * 2 - 1) * 4)
    edge = torch.tensor([math.pi, -math.pi, 0.0, 3.0])  # seams of the wrap
    field[0, 0, 0, :4] = edge
    z[0, :, 0, 0] = -edge
    expect = sensor.residual(field, z).square()
    assert torch.allclose(sensor.squared_residual(field, z), expect, atol=1e-5)
