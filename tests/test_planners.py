"""Planners: geometry of the chosen headings, path memory, batch contract, a quick benchmark."""

import math

import pytest
import torch

from activeloc import ActiveLocalizationEnv, EnvParams, fisher
from activeloc.belief import cell_centers
from activeloc.planners import PLANNERS, make_planner
from activeloc.planners.base import PathMemory
from activeloc.planners.greedy_local import _Bins, belief_support, measurement_information

G = 32
TRUTH_FREE = ["random", "fisher-estimate", "greedy-local", "lookahead"]


def _env(m=1, sensor="bearing", batch=(), **kw):
    return ActiveLocalizationEnv(m, sensor, batch_size=batch, grid_size=G, seed=0, **kw)


def _state(env, robot, targets, step=0):
    """A reset tensordict with the robot and targets placed by hand."""
    td = env.reset()
    td["robot_position"] = torch.tensor(robot, dtype=torch.float32)
    td["target_position"] = torch.tensor(targets, dtype=torch.float32)
    td["episode_step"] = torch.full_like(td["episode_step"], step)
    return td


def _strip_belief(m, x_range, y_range, L=20.0):
    """Log belief that is flat inside a box and very unlikely outside -> (m, G, G)."""
    c = cell_centers(G, L)
    inside_x = (c >= x_range[0]) & (c <= x_range[1])
    inside_y = (c >= y_range[0]) & (c <= y_range[1])
    box = inside_y[:, None] & inside_x[None, :]  # row = y, column = x
    return torch.where(box, 0.0, -30.0).expand(m, G, G).clone()


# ------------------------------------------------------------------------ Offline-Fisher geometry
def test_offline_fisher_bearing_moves_across_the_line_of_sight():
    env = _env(1, "bearing")
    td = _state(env, [4.0, 10.0], [[16.0, 10.0]])  # target straight ahead, due east
    action = make_planner("offline-fisher", env)(td)["action"]
    # Moving along the line of sight adds no bearing diversity; across it adds the most.
    assert abs(math.sin(action.item())) > 0.95


def test_offline_fisher_range_two_targets_known_optimum():
    # Targets due east and due north at distance 5: the first range constrains each along its
    # line of sight, the next one should rotate both lines of sight at once and come closer
    # (range information is distance-free, but the angle swept per step grows as 1/d).
    env = _env(2, "range")
    td = _state(env, [10.0, 10.0], [[15.0, 10.0], [10.0, 15.0]])
    assert make_planner("offline-fisher", env, num_headings=8)(td)["action"].item() == (
        pytest.approx(math.pi / 4, abs=1e-6)
    )
    a = make_planner("offline-fisher", env)(td)["action"].item()
    assert min(abs(a - math.radians(40)), abs(a - math.radians(50))) < 1e-5


def test_fisher_planner_memory_matches_recomputation_from_the_rollout():
    env = _env(2, "bearing", batch=(4,), max_steps=6)
    planner = make_planner("offline-fisher", env)
    td = env.rollout(14, planner, break_when_any_done=False)  # two resets of every env
    s = planner.settings
    path, steps = td["robot_position"], td["episode_step"][..., 0]
    for t in range(14):
        start = t - int(steps[0, t])
        info = fisher.path_info(
            s.sensor,
            path[:, start : t + 1].double(),
            td["target_position"][:, t].double(),
            s.noise_std,
            min_distance=planner.min_distance,
        )
        heads = planner.headings("cpu")
        cand = planner.candidates(path[:, t], heads).double()
        new = fisher.add_position(
            info.unsqueeze(1),
            s.sensor,
            cand,
            td["target_position"][:, t, None].double(),
            s.noise_std,
            planner.min_distance,
        )
        best = heads[fisher.det(new).reciprocal().sum(-1).argmin(-1)]
        torch.testing.assert_close(td["action"][:, t, 0], best)


def test_path_memory_partial_reset_and_repeated_calls():
    mem = PathMemory(max_steps=5, measure_at_reset=True)
    pos = lambda v: torch.tensor(v, dtype=torch.float32)  # noqa: E731
    mem.record(pos([[0.0, 0.0], [1.0, 1.0]]), torch.tensor([[0], [0]]))
    mem.record(pos([[0.5, 0.0], [1.5, 1.0]]), torch.tensor([[1], [1]]))
    path, mask = mem.record(pos([[0.5, 0.0], [1.5, 1.0]]), torch.tensor([[1], [1]]))  # again
    assert mask.sum(-1).tolist() == [2, 2]
    # Env 0 resets, env 1 goes on: env 0's old entries are masked, env 1 keeps its path.
    path, mask = mem.record(pos([[9.0, 9.0], [2.0, 1.0]]), torch.tensor([[0], [2]]))
    assert mask.tolist() == [[True] + [False] * 5, [True] * 3 + [False] * 3]
    assert path[0, 0].tolist() == [9.0, 9.0]
    assert path[1, :3].tolist() == [[1.0, 1.0], [1.5, 1.0], [2.0, 1.0]]
    no_reset_measurement = PathMemory(max_steps=5, measure_at_reset=False)
    _, mask = no_reset_measurement.record(pos([[0.0, 0.0]]), torch.tensor([[2]]))
    assert mask.tolist() == [[False, True, True, False, False, False]]


# ---------------------------------------------------------------------- belief-based planners
@pytest.mark.parametrize("name", ["greedy-local", "lookahead"])
def test_bearing_planners_cross_an_elongated_belief(name):
    # A belief stretched along the line of sight (what one bearing leaves): a move along that line
    # keeps every hypothesis on the same bearing; a move across it separates them.
    env = _env(1, "bearing")
    td = _state(env, [10.0, 3.0], [[10.0, 12.0]])
    td["log_belief"] = _strip_belief(1, (9.5, 10.5), (7.0, 17.0))
    action = make_planner(name, env)(td)["action"].item()
    # At least 30 degrees off the line of sight (the lookahead also closes in while crossing).
    assert abs(math.cos(action)) > 0.5


def test_greedy_local_range_separates_two_modes():
    # Two equally likely blobs north and south at the same range: only a move with a north-south
    # component makes their ranges differ.
    env = _env(1, "range")
    td = _state(env, [10.0, 10.0], [[10.0, 14.0]])
    blobs = torch.maximum(
        _strip_belief(1, (9.0, 11.0), (13.0, 15.0)), _strip_belief(1, (9.0, 11.0), (5.0, 7.0))
    )
    td["log_belief"] = blobs
    planner = make_planner("greedy-local", env)
    headings, gain = planner.information(td)
    assert abs(math.sin(planner(td)["action"].item())) > 0.9
    east, north = gain[headings.abs().argmin()], gain[(headings - math.pi / 2).abs().argmin()]
    assert north > east + 0.05


def test_measurement_information_limits():
    bins = _Bins(periodic=True, noise_std=0.2, area_size=20.0, bins_per_sigma=4)
    certain = torch.tensor([[[1.0, 0.0]]])  # (N=1, m=1, C=2): all mass on one cell
    field = torch.tensor([[[[0.3, -2.5]]]])  # (N=1, K=1, m=1, C=2)
    assert measurement_information(certain, field, bins).abs().item() < 1e-6
    coin = torch.tensor([[[0.5, 0.5]]])
    # Two hypotheses 14 sigma apart: the measurement tells them apart, one bit = log 2 nats.
    assert measurement_information(coin, field, bins).item() == pytest.approx(math.log(2), abs=1e-3)
    same = torch.tensor([[[[0.3, 0.3]]]])
    assert measurement_information(coin, same, bins).abs().item() < 1e-6
    # Across the +-pi seam two bearings 0.02 rad apart are nearly the same hypothesis.
    seam = torch.tensor([[[[math.pi - 0.01, -math.pi + 0.01]]]])
    assert measurement_information(coin, seam, bins).item() < 0.01
    # Two hypotheses one sigma apart (a Gaussian-ish mixture): strictly between 0 and log 2.
    near = torch.tensor([[[[0.3, 0.5]]]])
    assert 0.05 < measurement_information(coin, near, bins).item() < math.log(2) - 0.1


def test_belief_support_is_fine_when_tight_and_pooled_when_spread():
    L = 20.0
    tight = torch.full((G, G), -100.0)
    tight[3, 5], tight[4, 5] = 0.0, math.log(0.5)  # two cells, row = y, column = x
    spread = torch.zeros(G, G)  # uniform
    mass, points, side = belief_support(torch.stack((tight, spread)), L, max_cells=64)
    assert mass.shape == (2, 64) and points.shape == (2, 64, 2)
    torch.testing.assert_close(mass.sum(-1), torch.ones(2))
    cell = L / G
    # Tight: the env's own cells, exactly.
    assert mass[0, :2].tolist() == pytest.approx([2 / 3, 1 / 3])
    torch.testing.assert_close(points[0, :2], torch.tensor([[5.5, 3.5], [5.5, 4.5]]) * cell)
    assert side.tolist() == pytest.approx([L / G, L / 8])
    # Uniform over 1024 cells does not fit 64: pooled by 4 onto an 8 x 8 grid of equal masses.
    torch.testing.assert_close(mass[1], torch.full((64,), 1 / 64))
    assert sorted({round(v, 4) for v in points[1, :, 0].tolist()}) == pytest.approx(
        [(i + 0.5) * L / 8 for i in range(8)]
    )


# ----------------------------------------------------------------------------- the contract
@pytest.mark.parametrize("name", sorted(PLANNERS))
@pytest.mark.parametrize("batch", [(), (4,)])
def test_planner_batch_shapes_bounds_and_purity(name, batch):
    env = _env(2, "range" if name == "lookahead" else "bearing", batch=batch)
    planner = make_planner(name, env, **({"seed": 0} if name == "random" else {}))
    td = env.rollout(3, planner, break_when_any_done=False)
    assert td["action"].shape == (*batch, 3, 1) and td["action"].dtype == torch.float32
    assert (td["action"].abs() <= math.pi + 1e-6).all()
    state = td[..., -1]["next"].exclude("reward", "done", "terminated", "truncated")
    before = state.clone()
    out = planner(state)
    assert out["action"].shape == (*batch, 1)
    assert (before == state.exclude("action")).all(), "planner modified its input tensors"


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_planners_handle_moving_targets(name):
    env = _env(2, "bearing", batch=(2,), target_motion="brownian")
    planner = make_planner(name, env, **({"seed": 0} if name == "random" else {}))
    td = env.rollout(3, planner)
    assert torch.isfinite(td["action"]).all() and td["action"].shape == (2, 3, 1)


@pytest.mark.parametrize("name", TRUTH_FREE)
def test_practical_planners_never_read_the_truth(name):
    env = _env(2, "bearing", batch=(3,))
    td = env.rollout(4, make_planner(name, env, **({"seed": 0} if name == "random" else {})))
    state = td[:, -1]["next"]
    planner = make_planner(name, env, **({"seed": 1} if name == "random" else {}))
    assert "target_position" not in planner.in_keys
    a = planner(state.clone())["action"]
    fake = state.clone()
    fake["target_position"] = torch.zeros_like(fake["target_position"])
    planner = make_planner(name, env, **({"seed": 1} if name == "random" else {}))
    torch.testing.assert_close(planner(fake)["action"], a)


def test_random_planner_is_seeded():
    env = _env(2, batch=(5,))
    td = env.reset()
    a = make_planner("random", env, seed=3)(td.clone())["action"]
    b = make_planner("random", env, seed=3)(td.clone())["action"]
    c = make_planner("random", env, seed=4)(td.clone())["action"]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_make_planner_errors_and_params():
    env = _env(2)
    with pytest.raises(ValueError, match="planner name must be one of"):
        make_planner("oracle", env)
    with pytest.raises(ValueError, match="num_headings"):
        make_planner("offline-fisher", env, num_headings=0)
    with pytest.raises(ValueError, match="max_cells"):
        make_planner("greedy-local", env, max_cells=0)
    with pytest.raises(ValueError, match="depth"):
        make_planner("lookahead", env, depth=0)
    with pytest.raises(ValueError, match="seed"):
        make_planner("random", env, seed="x")
    with pytest.raises(TypeError, match="env must be"):
        make_planner("greedy-local", object())
    planner = make_planner("lookahead", EnvParams(num_targets=2, grid_size=G), segment_steps=2)
    assert planner.segment_steps == 2 and planner.settings.grid_size == G


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_planners_run_on_cuda(name):
    env = ActiveLocalizationEnv(2, batch_size=(3,), grid_size=G, device="cuda", seed=0)
    planner = make_planner(name, env, **({"seed": 0} if name == "random" else {}))
    td = env.rollout(3, planner)
    assert td["action"].device.type == "cuda"


# ------------------------------------------------------------------------ a quick benchmark
@pytest.mark.slow
def test_informed_planners_beat_random_on_a_small_grid():
    env = ActiveLocalizationEnv(2, "bearing", batch_size=(24,), grid_size=64, seed=0)
    final = {}
    for name in ("random", "offline-fisher", "greedy-local"):
        env.set_seed(0)  # the same episodes for every planner
        planner = make_planner(name, env, **({"seed": 0} if name == "random" else {}))
        td = env.rollout(50, planner, break_when_any_done=False)
        final[name] = td["next", "localization_error"][:, -1].mean().item()
    # Random headings end near 2 here; both informed planners end near the grid resolution.
    assert final["offline-fisher"] < 0.5 * final["random"]
    assert final["greedy-local"] < 0.5 * final["random"]
