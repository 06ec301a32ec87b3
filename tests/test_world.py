"""Worlds with obstacles: the filter against the float64 NumPy reference (tests/numpy_reference.py),
the specs of every variant, the invariants of a rollout, refusals of bad input, and the world's
functions against cases worked by hand.

The reference gets what an env produced (robot positions, headings, discs, detections,
measurements) and redoes the occupancy, the visibility and detection probability of every cell,
the detection / miss update and the estimate in float64. float32 may decide a cell on a boundary
(a rim, max_range, the edge of the field of view, a grazing line of sight) the other way; the
reference says which cells are within ``EDGE`` of one, and those are left out of the comparison
(the rest is compared up to the shift of the max-normalization, which such a cell can move).
"""

from __future__ import annotations

import math

import numpy as np
import numpy_reference as R
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from activeloc import ActiveLocalizationEnv
from activeloc import world as W

L, G, M, T = 20.0, 32, 3, 20
REL_TOL = 2e-4  # as tests/test_filter_reference.py: |env - ref| <= REL_TOL (1 + |ref|)
# A cell this close to a boundary (distance, or radians of the field of view) may be decided
# either way. float32 rounds positions in [0, 20] to 2e-6 and the tests of the line of sight
# err by about 1e-5 at worst; the robot's own gap to a rim is up to 1e-4 (it stops that short),
# which must not count as a boundary (from there half the grid's lines of sight would).
EDGE = 2e-5


def random_headings(batch_size, seed):
    g = torch.Generator().manual_seed(seed)

    def policy(td):
        return td.set("action", (torch.rand((*batch_size, 1), generator=g) * 2 - 1) * math.pi)

    return policy


def per_env(td):
    """A rollout (*B, T) as single-env rollouts (T,)."""
    return list(td.reshape(-1, td.shape[-1]).unbind(0)) if td.dim() > 1 else [td]


def trajectory(td, key):
    """``key`` at reset, then after each step -> (T + 1, ...) float64 (or bool) NumPy."""
    x = torch.cat((td[key][:1], td["next", key]))
    return x.numpy() if x.dtype == torch.bool else x.double().numpy()


def sensing_of(env) -> dict:
    p = env.params
    return dict(
        max_range=p.max_range,
        fov=p.fov,
        line_of_sight=p.line_of_sight,
        detection_prob=p.detection_prob,
        detection_decay=p.detection_decay,
    )


def world_rollout(kernel, request, batch_size=(3,), seed=0, steps=T, **kw):
    if kernel == "auto":
        request.getfixturevalue("cpp_kernel")
    env = ActiveLocalizationEnv(
        num_targets=M, grid_size=G, area_size=L, batch_size=batch_size, seed=seed,
        belief_kernel=kernel, **kw,
    )  # fmt: skip
    assert env.world
    if kernel == "auto":  # the default kernel on the CPU is the C++ one
        assert env.belief_kernel == "cpp"
    td = env.rollout(steps, random_headings(batch_size, seed + 100), break_when_any_done=False)
    return env, td


def clean_compare(actual, ref, clean):
    """Log beliefs (m, G, G) equal on the ``clean`` cells (G, G) up to each target's shift."""
    for i in range(actual.shape[0]):
        a, r = actual[i][clean], ref[i][clean]
        a, r = a - a.max(), r - r.max()
        err, bound = np.abs(a - r), REL_TOL * (1.0 + np.abs(r))
        k = int(np.argmax(err / bound))
        assert (err <= bound).all(), f"target {i}: off by {err[k]:.3g}, ref {r[k]:.4g}"


def check_estimate(est, env_belief, ref_belief, clean_all):
    """The env's estimate is the argmax of its own belief (the mean centre of its maximal cells
    where several tie); with no cell left out and a unique maximum it is also a maximal cell of
    the reference (the same cell unless the top two nearly tie)."""
    np.testing.assert_allclose(est, R.estimate_argmax(env_belief, L), atol=1e-5)
    if not clean_all:
        return
    cell = L / G
    ref_est = R.estimate_argmax(ref_belief, L)
    for i in range(est.shape[0]):
        if (env_belief[i] == env_belief[i].max()).sum() > 1:
            continue  # a centroid of tied cells need not be one of them
        col, row = (est[i] / cell).astype(int)
        top = ref_belief[i].max()
        assert ref_belief[i, row, col] >= top - 2 * REL_TOL * (1 + abs(top))
        runner_up = np.sort(ref_belief[i].ravel())[-2]
        if top - runner_up > 4 * REL_TOL * (1 + abs(top)):
            np.testing.assert_allclose(est[i], ref_est[i], atol=1e-5)


def check_against_reference(env, td, motion_std=None):
    """Every env of the rollout against the reference; returns (cells compared, left out)."""
    p = env.params
    sensing = sensing_of(env)
    compared = left_out = 0
    for one in per_env(td):
        robots = trajectory(one, "robot_position")
        headings = trajectory(one, "robot_heading")[:, 0]
        z = trajectory(one, "measurement")
        detected = trajectory(one, "detected")
        targets = trajectory(one, "target_position")
        beliefs = trajectory(one, "log_belief")
        estimates = trajectory(one, "target_estimate")
        errors = trajectory(one, "localization_error")
        discs = one["obstacles"][0].double().numpy()
        assert (one["next", "obstacles"] == one["obstacles"][:1]).all()  # fixed in an episode
        occupied, occ_margin = R.disc_occupancy(discs, G, L)
        env_occ = one["occupancy"][0].numpy()
        assert ((env_occ == occupied) | (occ_margin < EDGE)).all()

        # the robot's heading: the area's centre at reset, then each step's wrapped action
        actions = one["action"][:, 0].double().numpy()
        c = 0.5 * L - robots[0]
        assert abs(R.wrap(headings[0] - math.atan2(c[1], c[0]))) < 1e-5
        np.testing.assert_allclose(R.wrap(headings[1:] - actions), 0.0, atol=1e-5)
        for t in range(T):  # the blocked move, from the same start
            want = R.move_blocked(robots[t], actions[t], p.step_size, discs, L)
            np.testing.assert_allclose(robots[t + 1], want, atol=2e-4)

        # a missed target reads 0; a target surely seen (q = 1) is detected, one surely not
        # (q = 0) is missed
        assert (z[~detected] == 0).all()
        for t in range(T + 1):
            q, amb = R.detection_probability(
                robots[t], headings[t], discs, targets[t], sensing, EDGE
            )
            assert not (detected[t] & (q == 0) & ~amb).any(), f"step {t}: detected, unseen"
            assert (detected[t] | (q < 1) | amb).all(), f"step {t}: seen surely, missed"

        ref, amb = R.run_sensing_filter(
            p.sensor, robots, headings, discs, z, detected, p.sigma, G, L, sensing, motion_std,
            EDGE,
        )  # fmt: skip
        unclear = occ_margin < EDGE
        for t in range(T + 1):
            unclear = unclear | amb[t]
            if motion_std is not None and unclear.any():
                break  # the blur spreads a cell decided the other way: stop comparing here
            clean_compare(beliefs[t], ref[t], ~unclear)
            check_estimate(estimates[t], beliefs[t], ref[t], not unclear.any())
            np.testing.assert_allclose(
                errors[t], np.linalg.norm(estimates[t] - targets[t], axis=-1), atol=1e-5
            )
            compared += int((~unclear).sum())
            left_out += int(unclear.sum())
    return compared, left_out


# Each case meets both sensors through the two kernels; the grid is small (32 x 32 over 20 x 20).
CASES = {
    "forest_range_los": dict(num_obstacles=12, max_range=8.0, line_of_sight=True),
    "forest_fov": dict(num_obstacles=6, fov=math.pi / 2, line_of_sight=True),
    "decay": dict(num_obstacles=4, detection_prob=0.8, detection_decay=10.0, max_range=12.0),
    "p_d": dict(num_obstacles=2, detection_prob=0.6),
    "obstacles_only": dict(num_obstacles=10),
}


@pytest.mark.parametrize("kernel", ["torch", "auto"])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
@pytest.mark.parametrize("case", list(CASES))
def test_world_filter_matches_numpy_reference(case, sensor, kernel, request):
    env, td = world_rollout(kernel, request, sensor=sensor, **CASES[case])
    detected = td["next", "detected"]
    if env.params.limited_sensing:  # the case is about detections and misses: it had both
        assert detected.any() and not detected.all()
    else:
        assert detected.all()
    compared, left_out = check_against_reference(env, td)
    assert left_out <= 0.05 * compared


@pytest.mark.parametrize("kernel", ["torch", "auto"])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_world_filter_without_obstacles_matches_numpy_reference(sensor, kernel, request):
    # p_d < 1 with a decay and a field of view in the empty square
    env, td = world_rollout(
        kernel, request, sensor=sensor, detection_prob=0.9, detection_decay=12.0, fov=2.0
    )
    compared, left_out = check_against_reference(env, td)
    assert left_out <= 0.05 * compared


@pytest.mark.parametrize("kernel", ["torch", "auto"])
def test_world_filter_with_given_discs_and_batch_dims(kernel, request):
    # Discs per env (*B, K, 3), some padded with radius 0, and a grid of batch (2, 2).
    g = torch.Generator().manual_seed(3)
    discs = W.sample_discs((2, 2), 5, (0.5, 1.5), L, g, "cpu")
    discs[0, 1, 3:] = 0.0  # env (0, 1) has three discs
    env, td = world_rollout(
        kernel, request, batch_size=(2, 2), seed=2, sensor="range", obstacles=discs,
        max_range=9.0, line_of_sight=True,
    )  # fmt: skip
    assert torch.equal(td["obstacles"][:, :, 0], discs)
    compared, left_out = check_against_reference(env, td)
    assert left_out <= 0.05 * compared


@pytest.mark.parametrize("kernel", ["torch", "auto"])
def test_world_filter_with_an_occupancy_grid(kernel, request):
    grid = torch.zeros(8, 8, dtype=torch.bool)
    grid[2:4, 3] = grid[5, 1:6] = True
    env, td = world_rollout(
        kernel, request, seed=4, sensor="bearing", occupancy_grid=grid, line_of_sight=True,
        fov=2.5,
    )  # fmt: skip
    # the grid's cells are obstacle cells on the env's finer grid too (4 x 4 cells each)
    occ = td["occupancy"][0, 0]
    assert occ.reshape(8, 4, 8, 4).all(-1).all(1).equal(grid)
    compared, left_out = check_against_reference(env, td)
    assert left_out <= 0.05 * compared


@pytest.mark.parametrize("kernel", ["torch", "auto"])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
def test_brownian_targets_with_prediction_match_the_reference(sensor, kernel, request):
    env, td = world_rollout(
        kernel, request, seed=5, steps=T, sensor=sensor, num_obstacles=8, max_range=9.0,
        line_of_sight=True, target_motion="brownian", target_motion_variance=0.5, predict=True,
    )  # fmt: skip
    moved = td["next", "target_position"] != td["target_position"]
    assert moved.any()
    # The reference blurs between reflecting walls and takes the obstacle prior again; the
    # env's blur is the same up to its own rounding (tests/test_filter_reference.py: 1e-2).
    p = env.params
    sensing = sensing_of(env)
    checked = 0
    for one in per_env(td):
        robots = trajectory(one, "robot_position")
        headings = trajectory(one, "robot_heading")[:, 0]
        z, detected = trajectory(one, "measurement"), trajectory(one, "detected")
        beliefs = trajectory(one, "log_belief")
        discs = one["obstacles"][0].double().numpy()
        ref, amb = R.run_sensing_filter(
            p.sensor, robots, headings, discs, z, detected, p.sigma, G, L, sensing,
            motion_std=math.sqrt(0.5), edge=EDGE,
        )  # fmt: skip
        _, occ_margin = R.disc_occupancy(discs, G, L)
        for t in range(T + 1):
            if (occ_margin < EDGE).any() or amb[: t + 1].any():
                break
            np.testing.assert_allclose(np.exp(beliefs[t]), np.exp(ref[t]), atol=1e-2)
            checked += 1
    assert checked >= T  # at least one env's whole episode, or most of the three


# ------------------------------------------------------------------------------------- specs
def _grid():
    g = torch.zeros(6, 6, dtype=torch.bool)
    g[1, 1:4] = True
    return g


VARIANTS = {
    "forest": dict(num_obstacles=W.FORESTS["dense"]),
    "occupancy_grid": dict(occupancy_grid=_grid()),
    "obstacles": dict(obstacles=torch.tensor([[5.0, 5.0, 1.0], [12.0, 9.0, 0.5]])),
    # limited sensing in the empty square (obstacles of shape (*B, 0, 3))
    "max_range": dict(max_range=6.0),
    "fov": dict(fov=1.5),
    "line_of_sight": dict(line_of_sight=True),
    "p_d": dict(detection_prob=0.7, detection_decay=15.0),
    "forest_max_range": dict(num_obstacles=5, max_range=6.0),
    "forest_fov": dict(num_obstacles=5, fov=1.5),
    "forest_line_of_sight": dict(num_obstacles=5, line_of_sight=True),
    "forest_p_d": dict(num_obstacles=5, detection_prob=0.7, detection_decay=15.0),
    "brownian_predict": dict(
        num_obstacles=8, target_motion="brownian", predict=True, max_range=8.0
    ),
}


@pytest.mark.parametrize("batch_size", [(), (3,), (2, 3)], ids=str)
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_check_env_specs_for_every_variant(variant, batch_size):
    env = ActiveLocalizationEnv(
        2, grid_size=16, batch_size=batch_size, max_steps=6, seed=0, **VARIANTS[variant]
    )
    assert env.world
    check_env_specs(env, seed=0)
    td = env.rollout(6, break_when_any_done=False)
    assert td["next", "detected"].shape == (*batch_size, 6, 2)
    assert td["next", "occupancy"].shape == (*batch_size, 6, 16, 16)
    assert td["obstacles"].shape == (*batch_size, 6, env.num_discs, 3)


# --------------------------------------------------------------------------------- invariants
def _segment_distance(a, b, c):
    """Distance from centres c (K, 2) to the segment a -> b (float64)."""
    u, w = b - a, c - a
    uu = float(u @ u)
    t = np.clip(w @ u / uu, 0.0, 1.0) if uu > 0 else np.zeros(len(c))
    return np.linalg.norm(a + t[:, None] * u - c, axis=-1)


@pytest.mark.parametrize(
    "kw",
    [
        dict(num_obstacles=W.FORESTS["dense"], sensor="range", max_range=8.0, line_of_sight=True),
        dict(num_obstacles=30, obstacle_radius=(0.6, 1.4), target_motion="brownian",
             target_motion_variance=0.5, predict=True, fov=2.0),
        dict(num_obstacles=W.FORESTS["dense"], target_init="uniform", start_init="uniform",
             detection_prob=0.5, measure_at_reset=False),
    ],
    ids=["forest", "brownian", "uniform_p_d"],
)  # fmt: skip
def test_rollout_invariants(kw):
    steps = 30
    env = ActiveLocalizationEnv(2, grid_size=16, batch_size=(8,), max_steps=steps, seed=1, **kw)
    # Headings that keep pushing into whatever is ahead: runs along walls and into discs.
    g = torch.Generator().manual_seed(2)
    turns = (torch.rand(8, generator=g) * 2 - 1) * math.pi

    def policy(td):
        k = td["episode_step"][..., 0].float()
        return td.set("action", (turns + 0.05 * k).unsqueeze(-1))

    td = env.rollout(steps, policy, break_when_any_done=False)
    discs = td["obstacles"]
    robots = torch.cat((td["robot_position"][:, :1], td["next", "robot_position"]), 1)
    targets = torch.cat((td["target_position"][:, :1], td["next", "target_position"]), 1)
    d = discs[:, :1].expand(-1, steps + 1, -1, -1)
    assert not W.inside_any(robots.unsqueeze(-2), d).any(), "robot inside a disc"
    assert not W.inside_any(targets, d).any(), "target inside a disc"
    if env.motion.moving:
        assert (td["next", "target_position"] != td["target_position"]).any()
    # The robot's path never enters a disc (segments between consecutive positions), checked in
    # float64 against each disc's radius less float32's rounding of the positions.
    rob, dd = robots.double().numpy(), discs[:, 0].double().numpy()
    for b in range(8):
        real = dd[b][dd[b][:, 2] > 0]
        for t in range(steps):
            gap = _segment_distance(rob[b, t], rob[b, t + 1], real[:, :2]) - real[:, 2]
            assert gap.min() > -1e-5, f"env {b} step {t}: the move passes {-gap.min():.3g} deep"
    # Measurements of missed targets are 0; steps_since_detection counts from the last detection.
    for key in ("measurement", ("next", "measurement")):
        det = td["detected" if key == "measurement" else ("next", "detected")]
        assert (td[key][~det] == 0).all()
    det0 = td["detected"][:, 0]
    since0 = td["steps_since_detection"][:, 0]
    if not env.params.measure_at_reset:
        assert not det0.any()
    assert torch.equal(since0, (~det0).long())
    since = torch.cat((since0.unsqueeze(1), td["next", "steps_since_detection"]), 1)
    det = torch.cat((det0.unsqueeze(1), td["next", "detected"]), 1)
    want = torch.where(det[:, 1:], 0, since[:, :-1] + 1).clamp_max(steps + 1)
    assert torch.equal(since[:, 1:], want)
    assert torch.equal(
        td["next", "steps_since_detection"][:, :-1], td["steps_since_detection"][:, 1:]
    )
    # q(target) = 0 never detects: far targets (range), targets behind the robot (fov)
    p = env.params
    if p.max_range is not None:
        far = (td["next", "target_position"] - td["next", "robot_position"].unsqueeze(-2)).norm(
            dim=-1
        ) > p.max_range + 1e-4
        assert far.any() and not td["next", "detected"][far].any()
    if p.detection_prob < 1 and p.max_range is None and p.fov is None:
        rate = td["next", "detected"].float().mean().item()
        assert 0.35 < rate < 0.65  # p_d = 0.5 of 8 x 30 x 2 draws (nothing else hides them)


def test_the_wall_clamp_never_slides_the_robot_through_a_disc():
    robot = torch.tensor([[19.9, 10.0]])
    heading = torch.tensor([math.atan2(1.0, 0.6)])  # up and into the right wall
    discs = torch.tensor([[[19.61, 10.3, 0.4]]])  # overlaps the wall x = 20 (0.39 away)
    p = W.move_robot_blocked(robot, heading, 0.5, discs, L)
    assert not W.inside_any(p.unsqueeze(-2), discs).any()  # holds: the end is outside
    a, b = robot[0].double().numpy(), p[0].double().numpy()
    gap = _segment_distance(a, b, discs[0, :, :2].double().numpy()) - 0.4
    assert gap.min() > -1e-5, f"end {b}: the move passes {-gap.min():.3g} deep"


# ------------------------------------------------------------------------------------ refusals
@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(obstacle_radius=(-0.5, 1.0)), "obstacle_radius"),
        (dict(obstacle_radius=(1.2, 0.8)), "obstacle_radius"),
        (dict(obstacle_radius=(0.5,)), "obstacle_radius"),
        (dict(fov=0.0), "fov"),
        (dict(fov=2 * math.pi + 1e-3), "fov"),
        (dict(fov=-1.0), "fov"),
        (dict(detection_prob=1.5), "detection_prob"),
        (dict(detection_prob=-0.1), "detection_prob"),
        (dict(detection_prob=float("nan")), "detection_prob"),
        (dict(num_obstacles=-1), "num_obstacles"),
        (dict(num_obstacles=2.5), "num_obstacles"),
        (dict(max_range=0.0), "max_range"),
        (dict(max_range=float("inf")), "max_range"),
        (dict(detection_decay=-2.0), "detection_decay"),
        (dict(line_of_sight=1), "line_of_sight"),
        (dict(obstacles=torch.tensor([[5.0, 5.0, -1.0]])), "radius"),
        (dict(obstacles=torch.tensor([[5.0, float("nan"), 1.0]])), "finite"),
        (dict(obstacles=torch.zeros(4, 2)), "obstacles must be discs"),
        (dict(obstacles=torch.zeros(3)), "obstacles must be discs"),
        (dict(obstacles=torch.zeros(5, 2, 3)), "obstacles must be discs"),  # batch (4,)
        (dict(num_obstacles=3, obstacles=torch.zeros(2, 3)), "not both"),
        (dict(num_obstacles=3, occupancy_grid=torch.zeros(4, 4, dtype=torch.bool)), "not both"),
        (
            dict(obstacles=torch.zeros(2, 3), occupancy_grid=torch.zeros(4, 4, dtype=torch.bool)),
            "not both",
        ),
        (dict(occupancy_grid=torch.ones(4, 4, dtype=torch.bool)), "covers the whole area"),
        (dict(occupancy_grid=torch.zeros(4, 4)), "occupancy_grid must be a bool"),
        (dict(occupancy_grid=torch.zeros(4, 5, dtype=torch.bool)), "occupancy_grid must be"),
        (dict(occupancy_grid=torch.zeros(3, 4, 4, dtype=torch.bool)), "batch shape"),
    ],
)
def test_bad_world_input_is_refused_naming_the_parameter(kw, match):
    with pytest.raises(ValueError, match=match):
        ActiveLocalizationEnv(2, grid_size=16, batch_size=(4,), **kw)


def test_occupancy_grid_all_true_in_one_env_of_the_batch_is_refused():
    grid = torch.zeros(2, 4, 4, dtype=torch.bool)
    grid[1] = True
    with pytest.raises(ValueError, match="covers the whole area"):
        ActiveLocalizationEnv(2, grid_size=16, batch_size=(2,), occupancy_grid=grid)


def test_a_forest_with_no_free_space_is_refused_at_reset():
    env = ActiveLocalizationEnv(
        2, grid_size=16, batch_size=(2,), num_obstacles=40, obstacle_radius=(6.0, 8.0), seed=0
    )
    with pytest.raises(ValueError, match=r"no free space.*num_obstacles=40"):
        env.reset()


# ------------------------------------------------------------------- the world's functions
def test_ray_distances_against_walls_and_a_disc():
    robot = torch.tensor([[5.0, 5.0]])
    dirs = torch.tensor([0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4, 3 * math.pi / 4])
    none = torch.zeros(1, 0, 3)
    got = W.ray_distances(robot, dirs, none, 20.0)
    want = [15.0, 15.0, 5.0, 5.0, 15.0 * math.sqrt(2), 5.0 * math.sqrt(2)]
    torch.testing.assert_close(got[0], torch.tensor(want), atol=1e-5, rtol=0)
    # a disc at (10, 5) of radius 1 on the +x ray: its near rim at x = 9
    disc = torch.tensor([[[10.0, 5.0, 1.0]]])
    got = W.ray_distances(robot, dirs, disc, 20.0)
    torch.testing.assert_close(got[0, 0], torch.tensor(4.0), atol=1e-5, rtol=0)
    torch.testing.assert_close(got[0, 1:], torch.tensor(want[1:]), atol=1e-5, rtol=0)
    # a ray grazing the disc at 0.8 from its centre: chord half-length 0.6 -> 5 - 0.6
    graze = torch.tensor([math.atan2(0.8, 5.0)])
    got = W.ray_distances(robot, graze, disc, 20.0)
    # w = (5, 0), along-ray b = 5 cos a, offset 5 sin a; entry at b - sqrt(1 - (5 sin a)^2)
    a = math.atan2(0.8, 5.0)
    expect = 5 * math.cos(a) - math.sqrt(1 - (5 * math.sin(a)) ** 2)
    torch.testing.assert_close(got[0, 0], torch.tensor(expect), atol=1e-5, rtol=0)
    # max_range caps, a disc behind the robot is not seen, a robot in a corner reads 0 outward
    got = W.ray_distances(robot, dirs[:1], disc, 20.0, max_range=3.0)
    assert got.item() == pytest.approx(3.0)
    behind = torch.tensor([[[2.0, 5.0, 1.0]]])
    assert W.ray_distances(robot, dirs[:1], behind, 20.0).item() == pytest.approx(15.0)
    assert W.ray_distances(robot, dirs[2:3], behind, 20.0).item() == pytest.approx(2.0)
    corner = torch.tensor([[0.0, 0.0]])
    assert W.ray_distances(corner, dirs[2:3], none, 20.0).item() == 0.0
    # batch dims, against the reference on random cases
    g = torch.Generator().manual_seed(0)
    robots = torch.rand(2, 3, 2, generator=g) * 20
    discs = W.sample_discs((2, 3), 6, (0.4, 1.5), 20.0, g, "cpu")
    dirs = torch.linspace(-math.pi, math.pi, 17)[:-1]
    got = W.ray_distances(robots, dirs, discs, 20.0, max_range=12.0)
    assert got.shape == (2, 3, 16)
    for i in range(2):
        for j in range(3):
            if R.inside(robots[i, j].double().numpy(), discs[i, j].double().numpy()):
                continue
            for k, a in enumerate(dirs.tolist()):
                want = R.ray_distance(
                    robots[i, j].double().numpy(), a, discs[i, j].numpy(), 20.0, 12.0
                )
                assert got[i, j, k].item() == pytest.approx(want, abs=1e-4)


def test_move_robot_blocked_stops_short_of_the_rim():
    robot = torch.tensor([[5.0, 5.0]])
    east = torch.tensor([0.0])
    disc = torch.tensor([[[6.0, 5.0, 0.7]]])  # near rim at x = 5.3, inside a step of 0.5
    p = W.move_robot_blocked(robot, east, 0.5, disc, 20.0)
    torch.testing.assert_close(p, torch.tensor([[5.3 - 1e-4, 5.0]]), atol=2e-6, rtol=0)
    assert not W.inside_any(p.unsqueeze(-2), disc).any()
    # already at the stop: no further
    q = W.move_robot_blocked(p, east, 0.5, disc, 20.0)
    assert q[0, 0].item() <= p[0, 0].item() + 1e-6 and not W.inside_any(q.unsqueeze(-2), disc).any()
    # a rim beyond the step does not stop it; nor does a disc behind or beside the path
    far = torch.tensor([[[7.0, 5.0, 0.7]]])
    torch.testing.assert_close(
        W.move_robot_blocked(robot, east, 0.5, far, 20.0), torch.tensor([[5.5, 5.0]])
    )
    beside = torch.tensor([[[5.25, 5.8, 0.7]]])  # 0.8 off the path, radius 0.7
    torch.testing.assert_close(
        W.move_robot_blocked(robot, east, 0.5, beside, 20.0), torch.tensor([[5.5, 5.0]])
    )
    behind = torch.tensor([[[4.0, 5.0, 0.7]]])
    torch.testing.assert_close(
        W.move_robot_blocked(robot, east, 0.5, behind, 20.0), torch.tensor([[5.5, 5.0]])
    )
    # the nearest of two discs stops it; a diagonal heading stops at the rim along the diagonal
    two = torch.tensor([[[6.0, 5.0, 0.7], [5.5, 5.0, 0.3]]])  # rims at x = 5.3 and 5.2
    p = W.move_robot_blocked(robot, east, 0.5, two, 20.0)
    torch.testing.assert_close(p, torch.tensor([[5.2 - 1e-4, 5.0]]), atol=2e-6, rtol=0)
    ne = torch.tensor([math.pi / 4])
    diag = torch.tensor([[[5.5, 5.5, 0.3]]])  # rim at distance 0.5 sqrt 2 - 0.3 = 0.4071
    t = 0.5 * math.sqrt(2) - 0.3 - 1e-4
    p = W.move_robot_blocked(robot, ne, 0.5, diag, 20.0)
    torch.testing.assert_close(
        p, robot + t * torch.tensor([[1.0, 1.0]]) / math.sqrt(2), atol=2e-6, rtol=0
    )
    # no discs at all: the empty square's step
    from activeloc.dynamics import move_robot

    none = torch.zeros(1, 0, 3)
    for h in (0.0, 2.0, -2.5):
        for start in (robot, torch.tensor([[19.9, 0.1]])):
            heading = torch.tensor([h])
            want = move_robot(start, heading, 0.5, 20.0)
            torch.testing.assert_close(W.move_robot_blocked(start, heading, 0.5, none, 20.0), want)
    # the walls clamp as without obstacles; padding (radius 0) never blocks
    pad = torch.zeros(1, 2, 3)
    edge = torch.tensor([[19.8, 5.0]])
    torch.testing.assert_close(
        W.move_robot_blocked(edge, east, 0.5, pad, 20.0), torch.tensor([[20.0, 5.0]])
    )
    # a clamp that lands inside a disc over the wall: no move at all (the ray itself passes
    # right of the disc, outside the area: it meets no rim)
    over = torch.tensor([[[20.0, 5.5, 0.15]]])
    start, up_right = torch.tensor([[19.9, 5.0]]), torch.tensor([math.atan2(1.0, 0.6)])
    ray = R.move_blocked(start[0].numpy(), up_right.item(), 0.5, np.zeros((0, 3)), None)
    assert R.inside(np.clip(ray, 0, 20.0), over[0].numpy()) and not R.inside(ray, over[0].numpy())
    p = W.move_robot_blocked(start, up_right, 0.5, over, 20.0)
    torch.testing.assert_close(p, start, atol=0, rtol=0)


def test_move_robot_blocked_matches_the_reference_on_random_cases():
    g = torch.Generator().manual_seed(1)
    n = 200
    discs = W.sample_discs((n,), 8, (0.4, 1.2), 20.0, g, "cpu")
    robots = torch.rand(n, 2, generator=g) * 20
    free = ~W.inside_any(robots.unsqueeze(-2), discs).squeeze(-1)
    headings = (torch.rand(n, generator=g) * 2 - 1) * math.pi
    p = W.move_robot_blocked(robots, headings, 1.5, discs, 20.0)
    stopped = 0
    for i in free.nonzero()[:, 0].tolist():
        want = R.move_blocked(robots[i].numpy(), headings[i].item(), 1.5, discs[i].numpy(), 20.0)
        np.testing.assert_allclose(p[i].double().numpy(), want, atol=1e-4)
        stopped += int(np.linalg.norm(want - robots[i].numpy()) < 1.5 - 1e-3)
    assert stopped > 20  # discs and walls did stop many of them


def test_segment_blocked_and_visible_by_hand():
    robot = torch.tensor([[0.0, 0.0]])
    disc = torch.tensor([[[5.0, 0.0, 1.0]]])
    pts = torch.tensor(
        [[[10.0, 0.0], [3.0, 0.0], [10.0, 1.9], [10.0, 2.1], [5.0, 0.5], [-3.0, 0.0], [0.0, 5.0]]]
    )
    # behind the disc: blocked; in front: not; the line to (10, 1.9) passes 0.95 from the
    # centre (blocked), to (10, 2.1) 1.05 (not); a point inside the disc is blocked; behind the
    # robot or off to the side: not
    want = [True, False, True, False, True, False, False]
    assert W.segment_blocked(robot, pts, disc)[0].tolist() == want
    seen = W.visible(robot, pts, torch.tensor([0.0]), disc, line_of_sight=True)
    assert seen[0].tolist() == [not w for w in want]
    # range: 10 is out of 8, 3 is in; fov of 90 degrees facing +x: (0, 5) at 90 degrees is out
    seen = W.visible(robot, pts, torch.tensor([0.0]), disc, max_range=8.0)
    assert seen[0].tolist() == [False, True, False, False, True, True, True]
    seen = W.visible(robot, pts, torch.tensor([0.0]), disc, fov=math.pi / 2)
    assert seen[0].tolist() == [True, True, True, True, True, False, False]
    seen = W.visible(robot, pts, torch.tensor([math.pi / 2]), disc, fov=math.pi / 2 + 1e-3)
    assert seen[0].tolist() == [False, False, False, False, False, False, True]
    # a heading of pi and a field of view across the seam at +-pi
    seen = W.visible(robot, pts, torch.tensor([math.pi]), disc, fov=1.0)
    assert seen[0].tolist() == [False, False, False, False, False, True, False]
    # p_d with a decay: 0.9 exp(-d / 5)
    q = W.SensingParams(detection_prob=0.9, detection_decay=5.0).probability(
        robot, pts, torch.tensor([0.0]), disc
    )
    d = pts[0].norm(dim=-1)
    torch.testing.assert_close(q[0], 0.9 * torch.exp(-d / 5.0))


def test_occupancy_and_discs_from_occupancy_by_hand():
    grid = torch.zeros(4, 4, dtype=torch.bool)
    grid[1, 2] = grid[3, 0] = True  # (row, col) = (y, x)
    discs = W.discs_from_occupancy(grid, 8.0)  # cells of 2 x 2
    torch.testing.assert_close(
        discs, torch.tensor([[5.0, 3.0, math.sqrt(2)], [1.0, 7.0, math.sqrt(2)]])
    )
    assert torch.equal(W.occupancy(discs, 4, 8.0), grid)
    # on a finer grid the occupied cells' area is covered
    fine = W.occupancy(discs, 8, 8.0)
    assert fine.reshape(4, 2, 4, 2).all(-1).all(1).equal(grid)
    ref, _ = R.disc_occupancy(discs.numpy(), 8, 8.0)
    assert np.array_equal(fine.numpy(), ref)
    # one disc by hand: centre (2.5, 2.5), radius 1.2 on a 5 x 5 grid of unit cells
    occ = W.occupancy(torch.tensor([[2.5, 2.5, 1.2]]), 5, 5.0)
    want = torch.zeros(5, 5, dtype=torch.bool)
    want[2, 1:4] = want[1:4, 2] = True  # centre and its four neighbours (1 < 1.2 < sqrt 2)
    assert torch.equal(occ, want)


@pytest.mark.parametrize("name", ["detection_prob", "max_range", "fov", "detection_decay"])
def test_a_bool_is_not_a_number_here(name):
    with pytest.raises(ValueError, match=name):
        ActiveLocalizationEnv(2, grid_size=16, **{name: True})


def test_a_centre_start_inside_an_obstacle_says_so():
    env = ActiveLocalizationEnv(
        2, grid_size=16, start_init="center", obstacles=torch.tensor([[10.0, 10.0, 1.0]])
    )
    with pytest.raises(ValueError, match="start_init='center'"):
        env.reset()


@pytest.mark.parametrize("G", [1, 7, 24, 64])
def test_occupancy_intervals_equal_the_cell_by_cell_definition(G):
    g = torch.Generator().manual_seed(G)
    for trial in range(12):
        d = W.sample_discs((3,), 16, (0.05, 3.0), L, g, None)
        if trial % 3 == 0:  # centres off the area, a zero radius
            d[:, :2, :2] = torch.tensor([[-1.0, 10.0], [21.0, 5.0]])
            d[:, 2, 2] = 0.0
        if trial % 2 == 0:  # centres and radii on cell centres and edges: exact ties
            d = (d * 2 * G / L).round() * L / (2 * G)
        assert torch.equal(W.occupancy(d, G, L), W._occupancy_reference(d, G, L))
    assert not W.occupancy(torch.zeros(2, 0, 3), G, L).any()


@pytest.mark.parametrize("K", [0, 1, 24])
def test_the_cpp_segment_test_answers_as_the_torch_form(K, cpp_kernel):
    # Random robots, points and discs, plus points on the discs' rims, on the tangents from the
    # robot, at the robot itself and radius-0 padding: the C++ op must give torch's float32
    # answers bit for bit, with every broadcast of the planners (plans x shared points).
    g = torch.Generator().manual_seed(K)
    N, S, n = 3, 5, 200
    robot = torch.rand(N, S, 2, generator=g) * 20
    discs = torch.cat((torch.rand(N, 1, K, 2, generator=g) * 20,
                       0.3 + torch.rand(N, 1, K, 1, generator=g)), -1)  # fmt: skip
    if K > 1:
        discs[:, :, -1, 2] = 0.0  # padding
    points = torch.rand(N, 1, n, 2, generator=g) * 20
    if K:
        angle = torch.rand(N, 1, 40, generator=g) * 2 * math.pi
        centre, radius = discs[:, :, :1, :2], discs[:, :, :1, 2:]
        rim = centre + radius * torch.stack((angle.cos(), angle.sin()), -1)
        points[:, :, :40] = rim
        w = centre[:, 0, 0] - robot[:, 0]  # (N, 2): the tangents from plan 0's robot to disc 0
        d, rad = w.norm(dim=-1), radius[:, 0, 0, 0]  # (N,)
        ang = torch.asin((rad / d).clamp(max=1.0))
        length = (d**2 - rad**2).clamp_min(0).sqrt()
        for i, sign in enumerate((1.0, -1.0)):
            c, s = torch.cos(sign * ang), torch.sin(sign * ang)
            ux, uy = w[:, 0] / d * length, w[:, 1] / d * length
            t = torch.stack((ux * c - uy * s, ux * s + uy * c), -1)  # the tangent point's offset
            points[:, 0, 40 + i] = robot[:, 0] + 2.0 * t  # beyond the tangent point
    points[:, :, 50] = robot[:, :1]  # the robot's own position
    got = W.segment_blocked(robot, points, discs)
    want = W._segment_blocked_torch(robot, points, discs)
    assert got.shape == want.shape == (N, S, n)
    assert torch.equal(got, want)
    if K:
        assert got.any() and not got.all()
    flat = W.segment_blocked(robot[:, 0], points[:, 0], discs[:, 0])  # (N, n): one robot each
    assert torch.equal(flat, W._segment_blocked_torch(robot[:, 0], points[:, 0], discs[:, 0]))
