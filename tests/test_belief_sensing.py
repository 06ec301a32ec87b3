"""The C++ belief kernel in worlds with obstacles and limited sensing.

The measurement step with detections and misses must give the torch step's belief, estimates,
image mean and statistics within rounding, and the C++ detection plane the torch form's
(:func:`activeloc.world.detection_plane`), except at cells within rounding of an edge of the
range, the field of view or a disc's shadow.
"""

import math
import pickle

import pytest
import torch

from activeloc import ActiveLocalizationEnv
from activeloc import belief as B
from activeloc import world as W
from activeloc.sensors import RangeSensor

L = 20.0
WORLD = dict(num_obstacles=8, max_range=9.0, line_of_sight=True, detection_prob=0.9)


def _mid_episode(sensor, batch_size, grid=40, steps=5, seed=2):
    """An obstacle world's state after a few random steps (torch step), and its env."""
    env = ActiveLocalizationEnv(
        num_targets=3,
        sensor=sensor,
        grid_size=grid,
        batch_size=batch_size,
        seed=seed,
        belief_kernel="torch",
        **WORLD,
    )
    torch.manual_seed(seed)
    td = env.reset()
    for _ in range(steps):
        td = env.step(td.set("action", env.action_spec.rand()))["next"]
    q = W.detection_plane(
        env.sensing, td["robot_position"], td["robot_heading"][..., 0], td["obstacles"], grid, L
    )
    return env, td, q


def _fused_reference(cfg, lb, robot, z, detected, q, need_image):
    """The torch sensing step on the C++ kernel's field (the bearing's polynomial atan2)."""
    flat, robots, zs, batch = B._flat_inputs(lb, robot, z)
    n, m, G = flat.shape[0], flat.shape[1], flat.shape[-1]
    det = detected.expand(*batch, m).reshape(n, m)
    planes = q.expand(*batch, G, G).reshape(n, G, G)
    new, est, img = B._sense_chunk(cfg, flat, robots, zs, det, planes, need_image, fused=True)
    return B._batch_shaped(new, est, img, lb.shape, batch)


@pytest.mark.parametrize("batch_size", [(), (3,), (2, 3)])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_cpp_sensing_step_matches_the_torch_step(sensor, batch_size, cpp_kernel):
    env, td, q = _mid_episode(sensor, batch_size)
    cfg, m = env._kernel, env.params.num_targets
    lb, robot, z = td["log_belief"], td["robot_position"], td["measurement"]
    detected = td["detected"]
    assert detected.any() and not detected.all()  # both kinds of update in one call
    cases = [detected, torch.ones_like(detected), torch.zeros_like(detected)]
    for det in cases:
        want = _fused_reference(cfg, lb, robot, z, det, q, True)
        stats = torch.empty((*batch_size, m, 6))
        got = B._run_cpu_kernel(cfg, lb, robot, z, True, stats_out=stats, sensing=(det, q))
        torch.testing.assert_close(got[0], want[0], rtol=0, atol=2e-4)
        assert (got[0] == 0).sum() == (want[0] == 0).sum()  # one peak per target
        # The argmax cells: the same, or a near tie of the reference's belief.
        G = cfg.grid_size
        cells = (got[1] / (L / G) - 0.5).round().long()  # (col, row)
        at = want[0].gather(-1, cells[..., 0, None, None].expand(*cells.shape[:-1], G, 1))
        at = at.squeeze(-1).gather(-1, cells[..., 1, None]).squeeze(-1)
        same = (got[1] == want[1]).all(-1)
        assert (same | (at > -1e-4)).all()
        assert same.float().mean() > 0.9
        torch.testing.assert_close(got[2], want[2], rtol=2e-5, atol=0)
        mine = B.statistics_tensor(got[0], L)
        torch.testing.assert_close(stats[..., :2], mine[..., :2], rtol=0, atol=2e-5)
        torch.testing.assert_close(stats[..., 2:], mine[..., 2:], rtol=1e-4, atol=2e-5)
        # and the eager torch step (torch.atan2 for the bearing's field)
        eager = B.sensing_measurement_step(cfg, lb, robot, z, det, q, True)
        torch.testing.assert_close(got[0], eager[0], rtol=0, atol=2e-3)
    # Without the image mean; a recycled output buffer is filled in place, the input untouched.
    before, out = lb.clone(), torch.empty_like(lb)
    got = B._run_cpu_kernel(cfg, lb, robot, z, False, out, sensing=(detected, q))
    assert got[2] is None and got[0].data_ptr() == out.data_ptr() and torch.equal(lb, before)


@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_cpp_world_rollout_matches_the_torch_rollout(sensor, cpp_kernel):
    def roll(kernel):
        env = ActiveLocalizationEnv(
            num_targets=2,
            sensor=sensor,
            grid_size=24,
            batch_size=(3,),
            seed=4,
            reward="belief",
            belief_kernel=kernel,
            belief_statistics=True,
            **WORLD,
        )
        torch.manual_seed(0)
        return env, env.rollout(8)

    env, got = roll("auto")
    assert env.belief_kernel == "cpp" and env._detection_fn.kernel == "cpp"
    _, want = roll("torch")
    for key in ["robot_position", "target_position", "measurement", "detected"]:
        assert torch.equal(got["next", key], want["next", key])
    assert got["next", "detected"].any() and not got["next", "detected"].all()
    torch.testing.assert_close(
        got["next", "log_belief"], want["next", "log_belief"], rtol=1e-4, atol=1e-3
    )
    torch.testing.assert_close(got["next", "reward"], want["next", "reward"], rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(
        got["next", "belief_statistics"], want["next", "belief_statistics"], rtol=1e-3, atol=1e-4
    )
    # An env with the C++ detection plane pickles (its buffer pool is left out) and runs.
    copy = pickle.loads(pickle.dumps(env))
    assert copy._detection_fn.kernel == "cpp"
    assert copy.rollout(2)["next", "log_belief"].shape == (3, 2, 2, 24, 24)


# ----------------------------------------------------------------------- the detection plane
SENSINGS = {
    "range_los": W.SensingParams(max_range=8.0, line_of_sight=True),
    "los": W.SensingParams(line_of_sight=True),
    "all": W.SensingParams(
        max_range=6.0, fov=1.5, line_of_sight=True, detection_prob=0.8, detection_decay=5.0
    ),
    "wide_fov": W.SensingParams(fov=5.0, detection_prob=0.7),
    "narrow_fov_los": W.SensingParams(fov=0.05, max_range=15.0, line_of_sight=True),
    "half_fov_los": W.SensingParams(fov=math.pi, line_of_sight=True, detection_decay=3.0),
    "full_fov": W.SensingParams(fov=2 * math.pi, max_range=3.0, line_of_sight=True),
    "nearly_full_fov": W.SensingParams(fov=2 * math.pi - 0.05),
    "range": W.SensingParams(max_range=5.0),
}


def _random_world(batch_size, K, G, seed):
    """Random discs, robots and headings, with hard cases: robots just off a disc's edge (the
    motion's 1e-4 margin and less), on it and inside it, on a row or column of cell centres,
    at the corners and outside the area; headings at +-pi and on the axes."""
    g = torch.Generator().manual_seed(seed)
    n = math.prod(batch_size)
    discs = W.sample_discs((n,), K, (0.4, 1.0), L, g, "cpu")
    discs[0, -1, 2] = 0.0  # a padding slot
    robot = torch.rand(n, 2, generator=g) * L
    heading = (torch.rand(n, generator=g) * 2 - 1) * math.pi
    centres = B.cell_centers(G, L)
    # env 0 keeps its random robot, facing the area's centre (a single env's plane then has
    # cells in sight)
    heading[0] = torch.atan2(L / 2 - robot[0, 1], L / 2 - robot[0, 0])
    for i, gap in enumerate([1e-4, 3e-5, 1e-6, 0.0, -0.2], start=1):
        if i < n:
            c, r = discs[i, 0, :2], discs[i, 0, 2]
            a = torch.tensor(0.7 + 1.3 * i)
            robot[i] = c + (r + gap) * torch.stack((a.cos(), a.sin()))
    others = [
        lambda i: robot[i].__setitem__(1, centres[G // 3]),
        lambda i: robot[i].__setitem__(0, centres[G // 2]),
        lambda i: robot[i].copy_(centres[[G // 4, G // 5]]),
        lambda i: robot[i].copy_(torch.tensor([0.0, 0.0])),
        lambda i: robot[i].copy_(torch.tensor([L, L])),
        lambda i: robot[i].copy_(torch.tensor([-3.0, L + 5.0])),
    ]
    for i, set_robot in enumerate(others, start=6):
        if i < n:
            set_robot(i)
    for i, h in enumerate([math.pi, -math.pi, 0.0, math.pi / 2]):
        if n - 1 - i >= 1:
            heading[n - 1 - i] = h
    return (
        robot.reshape(*batch_size, 2),
        heading.reshape(batch_size),
        discs.reshape(*batch_size, K, 3),
    )


def _near_an_edge(sensing, robot, heading, discs, G, delta=1e-4):
    """Cells (*B, G, G) whose float64 visibility changes when the range, the fov and the discs'
    radii move by ``delta`` (radians for the fov) towards less or more sight: those within
    ``delta`` of an edge."""
    f64 = torch.float64
    points = W.cell_points(G, L).to(f64)
    b = robot.shape[:-1]
    r, h = robot.reshape(-1, 2).to(f64), heading.reshape(-1).to(f64)
    d = discs.reshape(-1, *discs.shape[-2:]).to(f64)
    pts = points.expand(r.shape[0], *points.shape)

    def seen(sign):
        grown = d.clone()
        grown[..., 2] = (grown[..., 2] - sign * delta).clamp_min(0.0) * (d[..., 2] > 0)
        rng = None if sensing.max_range is None else sensing.max_range + sign * delta
        fov = None if sensing.fov is None else sensing.fov + 2 * sign * delta
        return W.visible(r, pts, h, grown, rng, fov, sensing.line_of_sight)

    return (seen(-1) != seen(1)).reshape(*b, G, G)


@pytest.mark.parametrize("batch_size", [(), (3,), (4, 3)])
@pytest.mark.parametrize("name", list(SENSINGS))
def test_cpp_detection_plane_is_the_torch_form(name, batch_size, cpp_kernel):
    sensing, G = SENSINGS[name], 48
    robot, heading, discs = _random_world(batch_size, 12, G, seed=len(name))
    fn = B.make_detection(sensing, G, L, "cpp")
    assert fn.kernel == "cpp"
    got = fn(robot, heading, discs)
    want = W.detection_plane(sensing, robot, heading, discs, G, L)
    assert got.shape == want.shape == (*batch_size, G, G) and got.dtype == torch.float32
    assert (want > 0).any() and ((want == 0).any() or len(batch_size) < 2)
    differ = (got > 0) != (want > 0)
    near = _near_an_edge(sensing, robot, heading, discs, G)
    assert not (differ & ~near).any()  # a decision differs only within rounding of an edge
    assert differ.sum() <= max(2, differ.numel() // 10_000)  # and there are few of them
    both = (got > 0) & (want > 0)
    torch.testing.assert_close(got[both], want[both], rtol=2e-6, atol=0)


def test_cpp_detection_plane_on_larger_grids_and_many_discs(cpp_kernel):
    sensing = W.SensingParams(max_range=8.0, line_of_sight=True, fov=2.5)
    for G, K, seed in [(200, 24, 0), (131, 40, 1), (7, 3, 2), (1, 2, 3)]:
        robot, heading, discs = _random_world((6,), K, G, seed)
        got = B.make_detection(sensing, G, L, "cpp")(robot, heading, discs)
        want = W.detection_plane(sensing, robot, heading, discs, G, L)
        differ = (got > 0) != (want > 0)
        assert not (differ & ~_near_an_edge(sensing, robot, heading, discs, G)).any()
        assert differ.sum() <= max(2, differ.numel() // 10_000)
        old = torch.get_num_threads()
        torch.set_num_threads(2)  # the envs split over threads: the same planes
        try:
            assert torch.equal(B.make_detection(sensing, G, L, "cpp")(robot, heading, discs), got)
        finally:
            torch.set_num_threads(old)
    # no discs at all, and only padding
    for discs in (torch.zeros(6, 0, 3), torch.zeros(6, 3, 3)):
        got = B.make_detection(sensing, 32, L, "cpp")(robot, heading, discs)
        torch.testing.assert_close(got, W.detection_plane(sensing, robot, heading, discs, 32, L))


def test_make_detection_picks_the_kernel_and_pickles(cpp_kernel):
    sensing = SENSINGS["all"]
    robot, heading, discs = _random_world((3,), 5, 16, seed=9)
    assert B.make_detection(sensing, 16, L, "auto").kernel == "cpp"
    for kernel in ("torch", "compile"):
        fn = B.make_detection(sensing, 16, L, kernel)
        assert fn.kernel == "torch"
        assert torch.equal(fn(robot, heading, discs), W.detection_plane(
            sensing, robot, heading, discs, 16, L))  # fmt: skip
    with pytest.raises(ValueError, match="belief_kernel must be one of"):
        B.make_detection(sensing, 16, L, "fast")
    fn = B.make_detection(sensing, 16, L, "cpp")
    first = fn(robot, heading, discs).clone()
    copy = pickle.loads(pickle.dumps(fn))
    assert copy.kernel == "cpp" and torch.equal(copy(robot, heading, discs), first)
    # planes of earlier calls that are still held are never overwritten
    held = [fn(robot, heading, discs) for _ in range(4)]
    assert len({p.data_ptr() for p in held}) == 4
    assert all(torch.equal(p, first) for p in held)
    # tensors on another device get the torch form
    meta = fn(robot.to("meta"), heading.to("meta"), discs.to("meta"))
    assert meta.device.type == "meta" and meta.shape == (3, 16, 16)


# ------------------------------------------------------------------------- the ops' checks
def test_the_detection_op_refuses_bad_tensors_and_parameters(cpp_kernel):
    n, K, G = 2, 3, 8
    args = dict(
        robot=torch.ones(n, 2),
        heading=torch.zeros(n),
        discs=torch.ones(n, K, 3),
        centres=B.cell_centers(G, 4.0),
        max_range=3.0,
        fov=1.0,
        line_of_sight=True,
        prob=0.5,
        decay=2.0,
        out=torch.empty(n, G, G),
    )

    def call(**over):
        torch.ops.activeloc.detection(*{**args, **over}.values())

    call()  # the good call runs
    call(max_range=None, fov=None, decay=None, discs=torch.zeros(n, 0, 3))
    buf = torch.zeros(n * G * G)
    bad = [
        (dict(robot=torch.ones(n, 2).double()), "robot must be float32"),
        (dict(robot=torch.ones(n, 3)), "robot must have shape"),
        (dict(heading=torch.zeros(n, 1)), "heading must have shape"),
        (dict(discs=torch.ones(n, K, 2)), "discs must have shape"),
        (dict(discs=torch.ones(n, 3, K).transpose(1, 2)), "discs must be contiguous"),
        (dict(centres=torch.ones(G, 1)), "centres must be"),
        (dict(out=torch.empty(n, G, G + 1)), "out must have shape"),
        (dict(out=torch.empty(n, G, G, dtype=torch.int64)), "out must be float32"),
        (dict(max_range=0.0), "max_range must be finite and > 0"),
        (dict(fov=7.0), "fov must be in"),
        (dict(prob=1.5), "prob must be in"),
        (dict(decay=-1.0), "decay must be finite and > 0"),
        (dict(out=buf.view(n, G, G), robot=buf[:4].view(n, 2)), "out must not overlap"),
    ]
    for over, message in bad:
        with pytest.raises(RuntimeError, match=message):
            call(**over)


def test_the_measure_op_refuses_bad_detections(cpp_kernel):
    n, m, G = 1, 2, 8
    lb = torch.zeros(n, m, G, G)
    out = torch.empty(n, m, G, G)
    args = [
        torch.zeros(n, 2), B.cell_centers(G, 4.0), torch.zeros(n, m), -12.5, 1, True, out,
        torch.empty(n, m, 2, dtype=torch.int64), torch.empty(0), torch.empty(0),
    ]  # fmt: skip
    detected, q = torch.ones(n, m, dtype=torch.bool), torch.full((n, G, G), 0.5)
    torch.ops.activeloc.measure(lb, *args, detected, q)  # the good call runs
    bad = [
        ((detected, None), "detected and detection come together"),
        ((None, q), "detected and detection come together"),
        ((detected.float(), q), "detected must be bool"),
        ((torch.ones(n, m + 1, dtype=torch.bool), q), "detected must have shape"),
        ((detected, q.double()), "detection must be float32"),
        ((detected, torch.full((n, G, G + 1), 0.5)), "detection must have shape"),
        ((detected, out[0, :1]), "out must not overlap detection"),
    ]
    for (det, plane), message in bad:
        with pytest.raises(RuntimeError, match=message):
            torch.ops.activeloc.measure(lb, *args, det, plane)


@pytest.mark.parametrize("kernel", ["torch", "cpp"])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_a_target_never_detected_is_estimated_at_the_centroid_of_its_maximal_cells(
    sensor, kernel, request
):
    # A short range: most targets are never detected, so their beliefs stay flat on every cell
    # no miss has ruled out (exact ties at the maximum 0). Their estimate is the mean centre of
    # those cells; a belief with a unique maximum keeps its argmax cell's centre.
    if kernel == "cpp":
        request.getfixturevalue("cpp_kernel")
    G = 24
    env = ActiveLocalizationEnv(
        num_targets=3,
        sensor=sensor,
        grid_size=G,
        batch_size=(6,),
        seed=4,
        belief_kernel=kernel,
        num_obstacles=8,
        max_range=7.0,
        line_of_sight=True,
    )
    torch.manual_seed(4)
    td = env.reset()
    centres = B.cell_centers(G, L)
    seen_flat = seen_peak = 0
    for _ in range(8):
        td = env.step(td.set("action", env.action_spec.rand()))["next"]
        lb, est = td["log_belief"], td["target_estimate"]
        for b in range(lb.shape[0]):
            for i in range(lb.shape[1]):
                rows, cols = torch.nonzero(lb[b, i] == lb[b, i].max(), as_tuple=True)
                if rows.numel() > 1:
                    seen_flat += 1
                    want = torch.stack((centres[cols].mean(), centres[rows].mean()))
                    torch.testing.assert_close(est[b, i], want, atol=1e-5, rtol=0)
                else:
                    seen_peak += 1
                    want = torch.stack((centres[cols[0]], centres[rows[0]]))
                    assert torch.equal(est[b, i], want)
    assert seen_flat > 0 and seen_peak > 0  # the case had both kinds of belief


def test_the_cpp_centroid_is_the_torch_centroid_on_tied_planes(cpp_kernel):
    # Planes with a unique maximum, two distant tied cells, a tied block and a flat plane, through
    # the op and through the torch step's rule, on the same belief and reading.
    G, m = 16, 4
    lb = torch.full((2, m, G, G), -30.0)
    lb[:, 0, 5, 7] = 0.0
    lb[:, 1, 2, 3] = lb[:, 1, 12, 14] = 0.0
    lb[:, 2, 4:9, 1:6] = 0.0
    lb[:, 3] = 0.0
    robot = torch.tensor([[3.0, 4.0], [15.0, 2.0]])
    cfg = B.KernelConfig(RangeSensor(), 1.0, L, G)
    # A miss everywhere (q = 0): the likelihood is flat, the ties survive the update exactly.
    detected = torch.zeros(2, m, dtype=torch.bool)
    q = torch.zeros(2, G, G)
    z = torch.zeros(2, m)
    _, est_cpp, _ = B._run_cpu_kernel(cfg, lb, robot, z, sensing=(detected, q))
    _, est_torch, _ = B.sensing_measurement_step(cfg, lb, robot, z, detected, q)
    assert torch.equal(est_cpp, est_torch)
    xs = B.cell_centers(G, L)
    torch.testing.assert_close(est_torch[:, 0], torch.stack((xs[7], xs[5])).expand(2, 2))
    mid = torch.stack(((xs[3] + xs[14]) / 2, (xs[2] + xs[12]) / 2))
    torch.testing.assert_close(est_torch[:, 1], mid.expand(2, 2))
    torch.testing.assert_close(est_torch[:, 2], torch.stack((xs[3], xs[6])).expand(2, 2))
    torch.testing.assert_close(est_torch[:, 3], torch.tensor([L / 2, L / 2]).expand(2, 2))
