"""Planners in worlds with obstacles and limited sensing (activeloc.world)."""

import math

import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.transforms import StepCounter

from activeloc import ActiveLocalizationEnv, EnvParams, fisher
from activeloc import world as W
from activeloc.dynamics import move_robot
from activeloc.planners import PLANNERS, PlannerSettings, candidate_headings, make_planner
from activeloc.planners.base import PathMemory
from activeloc.planners.greedy_local import binary_entropy
from activeloc.sensors import make_sensor

G, L = 32, 20.0
CELL = L / G
SENSING = dict(max_range=7.0, fov=2 * math.pi / 3, line_of_sight=True, detection_prob=0.9)
# A disc too small to matter where nothing is in the way (a world of limited sensing with no
# discs at all fails to build its detection plane in activeloc.world for now).
SPECK = torch.tensor([[0.0, 0.0, 1e-3]])
WORLD_KEYS = ["obstacles", "occupancy", "robot_heading", "detected", "steps_since_detection"]


def _kw(name, seed=0):
    return {"seed": seed} if name == "random" else {}


def _centre(col, row):
    return [(col + 0.5) * CELL, (row + 0.5) * CELL]


def _belief(cells, weights):
    """A log belief (m, G, G) with all its mass on the given (column, row) cells."""
    lb = torch.full((len(cells), G, G), -100.0)
    for i, (cs, ws) in enumerate(zip(cells, weights, strict=True)):
        for (col, row), w in zip(cs, ws, strict=True):
            lb[i, row, col] = math.log(w)
    return lb


def _shortfall(robot, heading, discs, step=0.5):
    """How much shorter the env's step is than the walls alone allow (robot (*B, 2), heading
    (*B,) and discs (*B, K, 3)) -> (*B,)."""
    blocked = W.move_robot_blocked(robot, heading, step, discs, L)
    free = move_robot(robot, heading, step, L)
    return (free - robot).norm(dim=-1) - (blocked - robot).norm(dim=-1)


def _grid_shortfall(robot, discs, k=36):
    """The shortfall of each of ``k`` grid headings: robot (*B, 2), discs (*B, D, 3) -> (*B, k)."""
    h = candidate_headings(k)
    r = robot.unsqueeze(-2).expand(*robot.shape[:-1], k, 2)
    return _shortfall(r, h.expand(r.shape[:-1]), discs.unsqueeze(-3))


# ------------------------------------------------------------------------------- settings
def test_settings_know_the_world_and_its_sensing():
    plain = PlannerSettings.from_env(ActiveLocalizationEnv(1, grid_size=G))
    assert not plain.world and not plain.limited_sensing
    env = ActiveLocalizationEnv(1, grid_size=G, num_obstacles=3, detection_decay=4.0, **SENSING)
    s = PlannerSettings.from_env(TransformedEnv(env, StepCounter()))
    assert s.world and s.limited_sensing
    assert s.sensing == env.sensing
    fixed = ActiveLocalizationEnv(1, grid_size=G, obstacles=torch.tensor([[5.0, 5.0, 1.0]]))
    assert PlannerSettings.from_env(fixed).world  # fixed discs: only the env knows
    assert not PlannerSettings.from_env(fixed.params).world
    assert PlannerSettings.from_env(EnvParams(num_targets=1, fov=1.0)).world


def test_path_memory_keeps_the_detections_per_target():
    mem = PathMemory(max_steps=4, measure_at_reset=True)
    pos = torch.tensor([[1.0, 1.0], [2.0, 2.0]])
    mem.record(pos, torch.tensor([[0], [0]]), torch.tensor([[True, False], [False, False]]))
    path, mask = mem.record(
        pos + 1, torch.tensor([[1], [1]]), torch.tensor([[False, True], [True, True]])
    )
    assert mask.shape == (2, 5, 2)
    assert mask[0, :3].tolist() == [[True, False], [False, True], [False, False]]
    assert mask[1, :3].tolist() == [[False, False], [True, True], [False, False]]
    # env 0 starts over: its old flags are masked out by the step index
    _, mask = mem.record(pos, torch.tensor([[0], [2]]), torch.tensor([[True, True], [True, False]]))
    assert mask[0].tolist() == [[True, True]] + [[False, False]] * 4
    assert mask[1, :3].tolist() == [[False, False], [True, True], [True, False]]


# ------------------------------------------------------------------------- rollouts in worlds
@pytest.mark.parametrize("name", sorted(PLANNERS))
@pytest.mark.parametrize("sensing", [False, True])
def test_planners_roll_out_in_worlds_and_never_plan_into_an_obstacle(name, sensing):
    # A forest dense enough that about a fifth of the headings are blocked somewhere on the way.
    extra = SENSING if sensing else {}
    env = ActiveLocalizationEnv(
        2, "bearing", batch_size=(3,), grid_size=24, seed=1, num_obstacles=60, **extra
    )
    steps = 4 if name == "lookahead" else 12
    planner = make_planner(name, env, **_kw(name))
    td = env.rollout(steps, planner, break_when_any_done=False)
    assert torch.isfinite(td["action"]).all() and td["action"].shape == (3, steps, 1)
    discs = td["obstacles"]
    assert not W.inside_any(td["next", "robot_position"].unsqueeze(-2), discs).any()
    robot, heading = td["robot_position"], td["action"][..., 0]
    taken = _shortfall(robot, heading, discs)
    grid = _grid_shortfall(robot, discs)
    free_exists = (grid <= 5e-4).any(-1)
    assert (grid > 5e-4).any(), "no blocked heading anywhere: the test checks nothing"
    assert not ((taken > 5e-4) & free_exists).any(), "a blocked heading with a free one left"


def test_random_planner_finds_the_gap_and_stays_seeded():
    # Discs all around but for a narrow gap about 30 degrees wide: still never a blocked heading.
    angles = [2 * math.pi * k / 12 for k in range(12) if k != 1]  # none at 30 degrees
    discs = torch.tensor([[10 + 0.6 * math.cos(a), 10 + 0.6 * math.sin(a), 0.25] for a in angles])
    env = ActiveLocalizationEnv(1, grid_size=G, batch_size=(64,), obstacles=discs, seed=0)
    td = env.reset()
    td["robot_position"] = torch.full((64, 2), 10.0)
    grid = _grid_shortfall(td["robot_position"], td["obstacles"], k=360)
    assert (grid <= 5e-4).float().mean() < 0.1  # under a tenth of the headings are free
    a = make_planner("random", env, seed=3)(td.clone())["action"][..., 0]
    assert (_shortfall(td["robot_position"], a, td["obstacles"]) <= 5e-4).all()
    assert a.unique().numel() > 10  # still random within the free headings
    b = make_planner("random", env, seed=3)(td.clone())["action"][..., 0]
    c = make_planner("random", env, seed=4)(td.clone())["action"][..., 0]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_every_heading_blocked_takes_the_least_blocked():
    # Ringed in: every step is cut short, the discs to the east are farther away.
    angles = torch.linspace(0, 2 * math.pi, 25)[:-1]
    gap = torch.where(angles.cos() > 0.9, 0.7, 0.45)
    discs = torch.stack((10 + gap * angles.cos(), 10 + gap * angles.sin(), 0.25 + 0 * gap), -1)
    env = ActiveLocalizationEnv(1, grid_size=G, obstacles=discs, seed=0)
    td = env.reset()
    td["robot_position"] = torch.tensor([10.0, 10.0])
    grid = _grid_shortfall(td["robot_position"], td["obstacles"])
    assert (grid > 5e-4).all()
    least = grid <= grid.min() + 5e-4
    for name in ("greedy-local", "fisher-estimate", "random"):
        a = make_planner(name, env, **_kw(name))(td.clone())["action"][0]
        assert _shortfall(td["robot_position"], a, td["obstacles"]) <= grid.min() + 5e-4, name
    headings, gain = make_planner("greedy-local", env).information(td)
    assert torch.equal(torch.isfinite(gain), least)


def test_greedy_local_scores_blocked_headings_minus_infinity():
    # A disc just east of the robot, the belief beyond it: the blocked headings are excluded.
    disc = torch.tensor([[11.5, 10.0, 1.0]])
    env = ActiveLocalizationEnv(1, grid_size=G, obstacles=disc, seed=0)
    td = env.reset()
    td["robot_position"] = torch.tensor([10.2, 10.0])
    td["log_belief"] = _belief([[(22, 14), (22, 17), (24, 15)]], [[0.4, 0.3, 0.3]])
    planner = make_planner("greedy-local", env)
    headings, gain = planner.information(td)
    blocked = _grid_shortfall(td["robot_position"], td["obstacles"]) > 5e-4
    assert blocked.any() and not blocked.all()
    assert torch.equal(torch.isinf(gain), blocked)
    assert not blocked[headings == planner(td)["action"][0]].any()


# ----------------------------------------------------------------------- Greedy-Local's score
def _brute_force_information(env, robot, heading, cells, weights, disc):
    """``I(X; (D, Z))`` summed over targets by numerical integration on a fine bearing grid:
    ``I(X; D) + P max(0, I(X; Z | D = 1) - spread)`` with the spread correction of the planner's
    docs, each term from its definition."""
    sensor, sigma = make_sensor("bearing"), env.params.sigma
    z = torch.linspace(-math.pi, math.pi, 20001, dtype=torch.float64)[:-1]
    dz = float(z[1] - z[0])
    p = W.move_robot_blocked(robot, heading, env.params.step_size, disc, L)
    total = 0.0
    for cs, ws in zip(cells, weights, strict=True):
        pts = torch.tensor([_centre(*c) for c in cs])
        w = torch.tensor(ws, dtype=torch.float64)
        q = env.sensing.probability(p, pts, heading, disc).double()
        P = float((w * q).sum())
        info_d = 0.0  # I(X; D) = sum_v w_v sum_d p(d | v) log p(d | v) / p(d)
        for v in range(len(ws)):
            for pd, marginal in ((q[v], P), (1 - q[v], 1 - P)):
                if pd > 0:
                    info_d += float(w[v] * pd * math.log(pd / marginal))
        a = w * q / P if P > 0 else w
        mu = sensor.true_measurement(p, pts).double()
        off = torch.remainder(z[None] - mu[:, None] + math.pi, 2 * math.pi) - math.pi
        dens = torch.exp(-0.5 * (off / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
        mix = (a[:, None] * dens).sum(0)
        h_z = float(-(mix * mix.clamp_min(1e-300).log()).sum() * dz)
        info_z = h_z - 0.5 * math.log(2 * math.pi * math.e * sigma**2)
        fw, _ = sensor.fisher_terms(p, pts, sigma)
        info_z -= float(0.5 * (a * torch.log1p(fw.double() * CELL**2 / 12)).sum())
        total += info_d + P * max(info_z, 0.0)
    return total


def test_greedy_local_world_score_matches_a_brute_force_computation():
    disc = torch.tensor([[12.0, 10.0, 0.8]])
    env = ActiveLocalizationEnv(
        2, "bearing", grid_size=G, seed=0, obstacles=disc, detection_decay=10.0, **SENSING
    )
    td = env.reset()
    td["robot_position"] = torch.tensor([10.8, 10.2])  # some eastward steps hit the disc
    cells = [[(22, 16), (16, 23), (10, 17), (13, 10)], [(18, 12), (19, 12)]]
    weights = [[0.4, 0.25, 0.2, 0.15], [0.7, 0.3]]
    td["log_belief"] = _belief(cells, weights)
    headings, gain = make_planner("greedy-local", env).information(td)
    ok = torch.isfinite(gain)
    assert 0 < int((~ok).sum()) < 36
    brute = torch.tensor(
        dtype=torch.float64,
        data=[
            _brute_force_information(env, td["robot_position"], h, cells, weights, disc)
            for h in headings[ok]
        ],
    )
    # The headings differ by more than the tolerance: the score is not flat.
    assert brute.max() - brute.min() > 0.2 and (brute == 0).any()
    torch.testing.assert_close(gain[ok].double(), brute, atol=2e-5, rtol=0)


def test_greedy_local_reduces_to_the_plain_score_with_unlimited_sensing():
    # fov = 2 pi and p_d = 1 make a world in which every target is always detected.
    for sensor in ("bearing", "range"):
        world = ActiveLocalizationEnv(
            2, sensor, batch_size=(3,), grid_size=G, seed=0, fov=2 * math.pi, obstacles=SPECK
        )
        assert world.world
        td = world.rollout(5, make_planner("random", world, seed=0), break_when_any_done=False)
        state = td[:, -1]["next"].exclude("reward", "done", "terminated", "truncated")
        h_w, g_w = make_planner("greedy-local", world).information(state)
        plain_params = EnvParams(num_targets=2, sensor=sensor, grid_size=G)
        plain = make_planner("greedy-local", plain_params)
        h_p, g_p = plain.information(state.exclude(*WORLD_KEYS))
        assert torch.equal(h_w, h_p)
        torch.testing.assert_close(g_w, g_p, atol=2e-5, rtol=1e-5)
        assert torch.equal(g_w.argmax(-1), g_p.argmax(-1))


def test_a_miss_is_informative():
    # Two equally likely cells, east and west; a 90 degree field of view. Heading east sees only
    # the eastern cell: a detection or a miss tells them apart (the detection's bearing adds
    # nothing, one cell is left). Heading north sees neither: nothing to learn.
    env = ActiveLocalizationEnv(
        1, "bearing", grid_size=G, seed=0, fov=math.pi / 2, detection_prob=0.9, obstacles=SPECK
    )
    td = env.reset()
    td["robot_position"] = torch.tensor([10.0, 10.0])
    td["log_belief"] = _belief([[(22, 16), (9, 16)]], [[0.5, 0.5]])
    headings, gain = make_planner("greedy-local", env).information(td)
    east = gain[headings.abs().argmin()]
    north = gain[(headings - math.pi / 2).abs().argmin()]
    p = torch.tensor(0.45, dtype=torch.float64)
    expected = binary_entropy(p) - 0.5 * binary_entropy(torch.tensor(0.9, dtype=torch.float64))
    assert float(north) == 0.0
    assert float(east) == pytest.approx(float(expected), abs=1e-6)
    assert float(east) > 0.2


# ------------------------------------------------------------------------- Fisher planners
def test_fisher_planner_in_a_world_weights_by_detection_and_counts_only_detections():
    disc = torch.tensor([[8.0, 12.0, 1.0], [13.0, 9.0, 0.7]])
    env = ActiveLocalizationEnv(
        2, "bearing", batch_size=(4,), grid_size=G, seed=2, obstacles=disc, max_steps=30,
        max_range=8.0, fov=math.pi, line_of_sight=True, detection_prob=0.8,
    )  # fmt: skip
    planner = make_planner("offline-fisher", env)
    td = env.rollout(10, planner, break_when_any_done=False)
    assert (~td["detected"]).any() and td["detected"].any()
    s = planner.settings
    heads = candidate_headings(36)
    for t in range(10):
        robot, targets = td["robot_position"][:, t], td["target_position"][:, t].double()
        info = fisher.path_info(
            s.sensor,
            td["robot_position"][:, : t + 1].double(),
            targets,
            s.noise_std,
            td["detected"][:, : t + 1],
            min_distance=planner.min_distance,
        )
        r = robot.unsqueeze(1).expand(4, 36, 2)
        cand = W.move_robot_blocked(r, heads.expand(4, 36), 0.5, disc, L)
        q = env.sensing.probability(cand, targets.float().unsqueeze(1), heads.expand(4, 36), disc)
        new = fisher.measurement_info(
            s.sensor, cand.double(), targets.unsqueeze(1), s.noise_std, planner.min_distance
        )
        cost = fisher.det(info.unsqueeze(1) + q.unsqueeze(-1).double() * new).reciprocal().sum(-1)
        plain = fisher.det(info.unsqueeze(1) + new).reciprocal().sum(-1)
        cost = torch.where((q > 0).flatten(1).any(-1, keepdim=True), cost, plain)
        blocked = _grid_shortfall(robot, disc.expand(4, 2, 3)) > 5e-4
        cost = torch.where(blocked, torch.inf, cost)
        torch.testing.assert_close(td["action"][:, t, 0], heads[cost.argmin(-1)])


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_planners_handle_moving_targets_in_a_world(name):
    env = ActiveLocalizationEnv(
        2, "bearing", batch_size=(2,), grid_size=24, seed=0, num_obstacles=8,
        target_motion="brownian", predict=True, **SENSING,
    )  # fmt: skip
    planner = make_planner(name, env, **_kw(name))
    if name == "greedy-local":
        assert "occupancy" in planner.in_keys
    td = env.rollout(3, planner)
    assert torch.isfinite(td["action"]).all() and td["action"].shape == (2, 3, 1)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_planners_run_in_worlds_on_cuda(name):
    kw = dict(batch_size=(3,), grid_size=24, seed=0, num_obstacles=24, **SENSING)
    cpu = ActiveLocalizationEnv(2, **kw)
    cuda = ActiveLocalizationEnv(2, device="cuda", **kw)
    td = cpu.reset()
    a = make_planner(name, cpu, **_kw(name))(td.clone())["action"]
    b = make_planner(name, cuda, **_kw(name))(td.to("cuda"))["action"]
    assert b.device.type == "cuda"
    # The same decision up to near-ties broken by float rounding.
    assert (a - b.cpu()).abs().lt(1e-4).float().mean() >= 2 / 3


@pytest.mark.parametrize(
    "name", ["random", "fisher-estimate", "offline-fisher", "greedy-local", "lookahead"]
)
def test_planners_run_with_limited_sensing_and_no_obstacles(name):
    env = ActiveLocalizationEnv(
        2, grid_size=24, batch_size=(3,), seed=0, max_range=8.0, line_of_sight=True
    )
    assert env.world and env.num_discs == 0
    planner = make_planner(name, env, **({"seed": 0} if name == "random" else {}))
    td = env.rollout(3, planner)
    assert torch.isfinite(td["action"]).all()
