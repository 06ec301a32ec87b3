"""Observation transforms and make_env: specs, values, resets, parallel envs, pixels."""

import math
from functools import partial
from pathlib import Path

import matplotlib
import pytest
import torch
import torch.nn.functional as F
from record_transforms_empty_world import OUT_KEYS, frames, make
from tensordict import TensorDict
from torchrl.data import Bounded, Unbounded
from torchrl.envs import ParallelEnv, SerialEnv
from torchrl.envs.utils import check_env_specs
from torchrl.record import VideoRecorder

from activeloc import belief as B
from activeloc import world as W
from activeloc.transforms import (
    BeliefImage,
    MultimodalObservation,
    RenderPixels,
    colormap_lut,
    drop_log_belief,
    make_env,
)

TINY = dict(num_targets=2, grid_size=16, max_steps=4)


def _env(obs="multimodal", batch_size=(), seed=0, **kw):
    return make_env(obs, **{**TINY, "batch_size": batch_size, "seed": seed, **kw})


def _expected_obs(td, area, sensor="bearing", normalize=True, cossin=True):
    """The observation vector written out by hand from the raw keys."""
    pos, z, est = td["robot_position"], td["measurement"], td["target_estimate"]
    s = area if normalize else 1.0
    parts = [pos[..., 0:1] / s, pos[..., 1:2] / s]
    m = z.shape[-1]
    for i in range(m):
        if sensor == "bearing" and cossin:
            parts += [z[..., i : i + 1].cos(), z[..., i : i + 1].sin()]
        elif sensor == "bearing":
            parts.append(z[..., i : i + 1] / (math.pi if normalize else 1.0))
        else:
            parts.append(z[..., i : i + 1] / (area * math.sqrt(2) if normalize else 1.0))
    for i in range(m):
        parts += [est[..., i, 0:1] / s, est[..., i, 1:2] / s]
    return torch.cat(parts, -1)


# ------------------------------------------------------------------------------------ specs
@pytest.mark.parametrize("batch_size", [(), (3,)])
@pytest.mark.parametrize(
    "obs,kw",
    [
        ("multimodal", {}),
        ("multimodal", {"normalize": False, "bearing_encoding": "angle"}),
        ("multimodal", {"sensor": "range"}),
        ("image", {"image_size": 8}),
        ("image", {"image_size": 24, "image_dtype": "uint8"}),
        (
            "image",
            {"image_size": 8, "image_dtype": torch.float32, "pixels": True, "pixels_size": 32},
        ),
    ],
)
def test_check_env_specs(obs, kw, batch_size):
    env = _env(obs, batch_size, **kw)
    check_env_specs(env, seed=1)
    key = "observation" if obs == "multimodal" else "belief_image"
    assert env.reset()[key].shape == env.observation_spec[key].shape


def test_observation_spec_sizes_and_bounds():
    m = 3
    spec = _env(num_targets=m).observation_spec["observation"]
    assert spec.shape == (2 + 4 * m,) and isinstance(spec, Bounded)
    assert spec.space.low.min() == -1 and spec.space.high.max() == 1
    raw = _env(num_targets=m, normalize=False, bearing_encoding="angle").observation_spec
    assert raw["observation"].shape == (2 + 3 * m,)
    assert raw["observation"].space.high.max() == 20.0
    rng = _env(num_targets=m, sensor="range").observation_spec["observation"]
    assert rng.shape == (2 + 3 * m,) and isinstance(rng, Unbounded)  # noisy ranges: no bound
    free = _env(clamp_robot=False).observation_spec["observation"]
    assert isinstance(free, Unbounded)
    img = _env("image", image_dtype="uint8", batch_size=(3,)).observation_spec["belief_image"]
    assert img.shape == (3, 1, 64, 64) and img.dtype == torch.uint8
    assert img.space.high.max() == 255


def test_serial_env_of_unbatched_envs():
    env = SerialEnv(2, partial(make_env, "image", 8, **TINY))
    check_env_specs(env, seed=0)
    env.close()


@pytest.mark.slow
def test_parallel_env_of_unbatched_envs():
    # functools.partial of a module-level function pickles for the spawn start method.
    env = ParallelEnv(2, partial(make_env, "multimodal", pixels=True, pixels_size=32, **TINY))
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(3)
        assert td["next", "observation"].shape == (2, 3, 2 + 4 * TINY["num_targets"])
        assert td["next", "pixels"].shape == (2, 3, 32, 32, 3)
    finally:
        env.close()


# ----------------------------------------------------------------------------------- values
@pytest.mark.parametrize(
    "sensor,normalize,encoding",
    [
        ("bearing", True, "cossin"),
        ("bearing", True, "angle"),
        ("bearing", False, "angle"),
        ("range", True, "cossin"),  # the encoding only applies to bearings
        ("range", False, "angle"),
    ],
)
def test_observation_matches_raw_keys(sensor, normalize, encoding):
    env = _env(
        batch_size=(3,),
        sensor=sensor,
        normalize=normalize,
        bearing_encoding=encoding,
        area_size=10.0,
    )
    td = env.rollout(4)
    for sub in (td, td["next"]):
        want = _expected_obs(sub, 10.0, sensor, normalize, encoding == "cossin")
        torch.testing.assert_close(sub["observation"], want)


def test_multimodal_does_not_read_the_truth():
    env = _env()
    td = env.reset().exclude("target_position", "observation")
    out = MultimodalObservation("bearing", 20.0)(td)
    torch.testing.assert_close(out["observation"], _expected_obs(td, 20.0))


@pytest.mark.parametrize("size", [8, 16, 24])
def test_belief_image_matches_resized_belief(size):
    env = _env("image", batch_size=(3,), image_size=size)
    td = env.rollout(3)
    lb = td["next", "log_belief"]  # (3, T, m, G, G)
    h = lb.exp().sum(-3)
    h = h / h.amax(dim=(-2, -1), keepdim=True)
    ref = F.interpolate(
        h.reshape(-1, 1, 16, 16), size=(size, size), mode="bilinear", antialias=True
    ).reshape(3, 3, 1, size, size)
    torch.testing.assert_close(td["next", "belief_image"], ref.clamp(0, 1))
    if size == 16:  # no resize: the paper's image exactly, with its max at 1
        torch.testing.assert_close(td["next", "belief_image"][..., 0, :, :], B.belief_image(lb))
        assert torch.all(td["next", "belief_image"].amax(dim=(-2, -1)) == 1)


def test_antialias_keeps_a_sharp_peak():
    # One hot cell in the corner of a 32-grid: plain bilinear down to 8 samples cells 1..2 and
    # 5..6 of each axis and misses cell 0 altogether; the antialiased filter keeps its mass.
    lb = torch.full((1, 32, 32), -1e4)
    lb[0, 0, 0] = 0.0
    td = TensorDict(log_belief=lb)
    plain = BeliefImage(8, antialias=False)(td.clone())["belief_image"]
    smooth = BeliefImage(8, antialias=True)(td.clone())["belief_image"]
    assert plain.max() == 0
    assert smooth[0, 0, 0] > 0


def test_uint8_image_is_rounded_float_image():
    actions = torch.rand(4, 3, 1) * 2 * math.pi - math.pi
    imgs = {}
    for dtype in ("float32", "uint8"):
        env = _env("image", batch_size=(3,), seed=7, image_size=12, image_dtype=dtype)
        td = env.reset()
        frames = [td["belief_image"]]
        for a in actions:
            td["action"] = a
            td = env.step(td)["next"].clone()
            frames.append(td["belief_image"])
        imgs[dtype] = torch.stack(frames)
    assert imgs["uint8"].dtype == torch.uint8
    diff = imgs["uint8"].float() - (255 * imgs["float32"]).round()
    assert diff.abs().max() <= 1
    assert imgs["uint8"].float().std() > 0  # a real image, not a constant


def test_values_after_reset_and_partial_reset():
    env = _env("multimodal", batch_size=(3,), pixels=True, pixels_size=16)
    td = env.rollout(3)
    fresh = env.reset()
    torch.testing.assert_close(fresh["observation"], _expected_obs(fresh, 20.0))
    # Partial reset: only env 1 restarts; every env's observation must match its raw keys.
    state = td[:, -1]["next"].clone()
    state["_reset"] = torch.tensor([[False], [True], [False]])
    out = env.reset(state)
    assert out["episode_step"].view(-1).tolist() == [3, 0, 3]
    torch.testing.assert_close(out["observation"], _expected_obs(out, 20.0))
    torch.testing.assert_close(out["observation"][0], state["observation"][0])
    again = RenderPixels(20.0, 16)(out.clone())["pixels"]
    assert torch.equal(out["pixels"], again)


def test_image_after_reset():
    env = _env("image", image_size=16, measure_at_reset=False)
    env.rollout(3)
    td = env.reset()
    assert torch.all(td["belief_image"] == 1)  # no measurement yet: the uniform prior
    td = _env("image", image_size=16).reset()
    torch.testing.assert_close(td["belief_image"][0], B.belief_image(td["log_belief"]))


# ----------------------------------------------------------------------------------- pixels
def test_pixels_markers_and_privacy():
    t = RenderPixels(area_size=10.0, size=(20, 40), show_truth=False)
    lb = torch.full((2, 8, 8), -50.0)
    td = TensorDict(
        log_belief=lb,
        robot_position=torch.tensor([1.0, 1.0]),  # bottom left: row 17, col 4
        target_estimate=torch.tensor([[9.0, 9.0], [5.0, 5.0]]),
    )
    px = t(td.clone())["pixels"]  # no target_position in td: the truth is not read
    assert px.shape == (20, 40, 3) and px.dtype == torch.uint8
    assert px[17, 4].tolist() == [230, 25, 25]  # red robot
    assert px[1, 36].tolist() == [255, 230, 0]  # yellow estimate at (9, 9)
    assert px[9, 20].tolist() == [255, 230, 0]  # (5, 5): row 19 - 10, col 20
    assert px[9, 21].tolist() == [0, 0, 0]  # its dark outline, over the bright uniform belief
    assert px[0, 0].tolist() == colormap_lut()[-1].tolist()  # uniform belief: brightest colour
    truth = RenderPixels(10.0, (20, 40), show_truth=True)
    td["target_position"] = torch.tensor([[2.0, 8.0], [8.0, 2.0]])
    px2 = truth(td.clone())["pixels"]
    assert px2[3, 8].tolist() == [40, 90, 255]  # blue truth at (2, 8)
    with pytest.raises(KeyError):
        truth(td.exclude("target_position"))


def test_colormap_close_to_viridis():
    lut = colormap_lut().float() / 255
    ref = torch.tensor(matplotlib.colormaps["viridis"](torch.linspace(0, 1, 256).numpy())[:, :3])
    assert (lut - ref.float()).abs().max() < 0.08  # 9 linear pieces of a curved map
    assert lut.sum(-1)[-1] > lut.sum(-1)[0]  # bright means likely


def test_video_recorder_records_pixels():
    env = _env("image", image_size=8, pixels=True, pixels_size=24)
    rec = VideoRecorder(logger=None, tag="episode", skip=1)
    env.append_transform(rec)
    env.rollout(3)
    assert len(rec.obs) >= 3 and rec.obs[0].shape == (3, 24, 24)
    assert rec.obs[0].dtype == torch.uint8


# ------------------------------------------------------------------------------ make_env etc.
def test_bad_arguments_name_the_parameter():
    with pytest.raises(ValueError, match="obs must be one of"):
        make_env("pixels", **TINY)
    with pytest.raises(ValueError, match="image_dtype"):
        make_env("image", image_dtype="float16", **TINY)
    with pytest.raises(ValueError, match="image_size"):
        make_env("image", image_size=0, **TINY)
    with pytest.raises(ValueError, match="bearing_encoding"):
        make_env("multimodal", bearing_encoding="complex", **TINY)
    with pytest.raises(ValueError, match="pixels_size"):
        make_env("multimodal", pixels=True, pixels_size=(4, 4, 3), **TINY)
    with pytest.raises(ValueError, match="sensor"):
        MultimodalObservation("sonar")


def test_drop_log_belief_keeps_everything_else():
    td = _env(batch_size=(2,)).rollout(2)
    slim = drop_log_belief(td)
    assert "log_belief" not in slim.keys() and ("next", "log_belief") not in slim.keys(True)
    assert set(td.keys(True)) - set(slim.keys(True)) == {"log_belief", ("next", "log_belief")}


# ------------------------------------------------------------------------ worlds: observations
RECORDED = Path(__file__).parent / "data" / "transforms_empty_world.pt"
FOREST = dict(num_obstacles=6, obstacle_radius=(0.5, 1.5))
SENSING = dict(num_obstacles=4, max_range=7.0, fov=2.5, line_of_sight=True, detection_prob=0.7)


def _thin_wall(G=16):
    """An occupancy grid with a one-cell-wide wall (column 5, rows 2..12) and one lone cell."""
    grid = torch.zeros(G, G, dtype=torch.bool)
    grid[2:13, 5] = True
    grid[14, 14] = True
    return grid


def _expected_world_obs(td, env, num_rays=8):
    """The world's vector written out by hand from the raw keys: the empty square's vector with
    missed targets' (cos, sin) pairs zeroed, then detected, steps / (T + 1), readings / R."""
    p = env.base_env.params
    base = _expected_obs(td, p.area_size)
    m = p.num_targets
    det = td["detected"].float()
    meas = base[..., 2 : 2 + 2 * m] * det.repeat_interleave(2, -1)
    cap = min(p.max_range or math.inf, p.area_size * math.sqrt(2))
    dirs = torch.tensor([2 * math.pi * k / num_rays for k in range(num_rays)])
    rays = W.ray_distances(td["robot_position"], dirs, td["obstacles"], p.area_size, p.max_range)
    since = td["steps_since_detection"].float() / (p.max_steps + 1)
    return torch.cat((base[..., :2], meas, base[..., 2 + 2 * m :], det, since, rays / cap), -1)


@pytest.mark.parametrize("name", list(torch.load(RECORDED)))
def test_empty_world_observations_are_the_recorded_ones(name):
    """Without a world every observation (and its spec) is what it was before worlds existed:
    offline on the recorded raw keys, and from a fresh env with the same seed and actions."""
    case = torch.load(RECORDED)[name]
    env = make(dict(case["kwargs"]))
    assert not env.base_env.world
    want = TensorDict.from_dict(case["td"], batch_size=[2, 5])
    outs = [k for k in OUT_KEYS if k in want.keys()]
    offline = env.transform(want.exclude(*outs).clone())
    for k in outs:
        assert torch.equal(offline[k], want[k]), k
    online = frames(env).select(*outs)
    for k in outs:
        assert torch.equal(online[k], want[k]), k
    for k, s in case["spec"].items():
        spec = env.observation_spec[k]
        assert tuple(spec.shape) == s["shape"] and spec.dtype == s["dtype"], k
        assert torch.equal(spec.space.low, s["low"]) and torch.equal(spec.space.high, s["high"])
    assert not set(OUT_KEYS) - set(outs) & set(env.observation_spec.keys())


@pytest.mark.parametrize("batch_size", [(), (3,)])
@pytest.mark.parametrize(
    "world",
    [FOREST, SENSING, {"occupancy_grid": _thin_wall()}],
    ids=["forest", "sensing", "grid"],
)
@pytest.mark.parametrize(
    "obs,kw",
    [
        ("multimodal", {}),
        ("multimodal", {"normalize": False, "belief_stats": True, "time_feature": True}),
        ("image", {"image_size": 8}),
        ("image", {"image_size": 24, "image_dtype": "uint8", "vector": True}),
    ],
    ids=["vec", "vec_raw", "img", "img_vec"],
)
def test_world_check_env_specs(obs, kw, world, batch_size):
    env = _env(obs, batch_size, **kw, **world)
    assert env.base_env.world
    check_env_specs(env, seed=1)
    td = env.rollout(3)
    m = TINY["num_targets"]
    if obs == "image":
        spec = env.observation_spec["belief_image"]
        assert spec.shape == (*batch_size, 2, *(kw["image_size"],) * 2)
        assert td["next", "belief_image"].shape[-3] == 2
    if obs == "multimodal" or kw.get("vector"):
        vec = env.transform[-1]
        per = 4 + (6 if kw.get("belief_stats") else 0) + 2
        size = 2 + per * m + 8 + int(bool(kw.get("time_feature")))
        assert vec.observation_size(m) == size
        assert env.observation_spec["observation"].shape == (*batch_size, size)
        assert isinstance(env.observation_spec["observation"], Bounded)


def test_world_spec_bounds():
    m, T, L = TINY["num_targets"], TINY["max_steps"], 20.0
    spec = _env(**SENSING).observation_spec["observation"]
    low, high = spec.space.low, spec.space.high
    tail = slice(2 + 4 * m, None)  # detected, steps, 8 readings
    assert torch.all(low[tail] == 0) and torch.all(high[tail] == 1)
    raw = _env(normalize=False, bearing_encoding="angle", **SENSING).observation_spec
    high = raw["observation"].space.high
    assert high[2 + 3 * m : 2 + 4 * m].tolist() == [1.0] * m  # detected
    assert high[2 + 4 * m : 2 + 5 * m].tolist() == [T + 1.0] * m  # steps since detection
    assert high[2 + 5 * m :].tolist() == [7.0] * 8  # readings in world units, up to max_range
    far = _env(normalize=False, num_obstacles=2).observation_spec["observation"]
    assert far.space.high[-8:].tolist() == pytest.approx([L * math.sqrt(2)] * 8)  # the diagonal


@pytest.mark.parametrize("world", [FOREST, SENSING], ids=["forest", "sensing"])
def test_world_vector_matches_raw_keys(world):
    env = _env(batch_size=(3,), max_steps=8, **world)
    td = env.rollout(8, break_when_any_done=False)
    for sub in (td, td["next"]):
        torch.testing.assert_close(sub["observation"], _expected_world_obs(sub, env))
    if world is SENSING:  # both cases occur, so the masking and the flags are exercised
        det = td["next", "detected"]
        assert det.any() and (~det).any()
        assert td["next", "steps_since_detection"].max() > 1


def test_range_finder_entries_equal_ray_distances():
    p = dict(area_size=20.0, max_range=6.0)
    env = _env(batch_size=(4,), num_obstacles=10, **p)
    td = env.rollout(4)["next"]
    obs, pos, discs = td["observation"], td["robot_position"], td["obstacles"]
    dirs = torch.arange(8) * (2 * math.pi / 8)
    want = W.ray_distances(pos, dirs, discs, 20.0, 6.0) / 6.0
    torch.testing.assert_close(obs[..., -8:], want)
    assert (want < 1).any() and (want == 1).any()  # some obstacles / walls within reach, some not
    # 4 rays, by hand: a disc of radius 1 at (15, 10) east of the robot at (10, 10).
    t = MultimodalObservation(area_size=20.0, world=True, num_rays=4, max_steps=5, max_range=6.0)
    one = TensorDict(
        robot_position=torch.tensor([10.0, 10.0]),
        measurement=torch.tensor([0.3]),
        target_estimate=torch.tensor([[4.0, 4.0]]),
        obstacles=torch.tensor([[15.0, 10.0, 1.0], [0.0, 0.0, 0.0]]),  # a padding slot
        detected=torch.tensor([False]),
        steps_since_detection=torch.tensor([3]),
    )
    vec = t(one)["observation"]
    assert vec.shape == (t.observation_size(1),) == (2 + 4 + 2 + 4,)
    torch.testing.assert_close(vec[-4:], torch.tensor([4.0, 6.0, 6.0, 6.0]) / 6.0)
    assert vec[2:4].tolist() == [0.0, 0.0]  # the missed target's (cos, sin) pair
    torch.testing.assert_close(vec[6:8], torch.tensor([0.0, 3 / 6]))  # detected, steps / (T+1)
    far = MultimodalObservation(area_size=20.0, world=True, num_rays=4, max_steps=5)
    torch.testing.assert_close(
        far(one.clone())["observation"][-4:], torch.tensor([4.0, 10.0, 10.0, 10.0]) / 20 / 2**0.5
    )


def _overlap_max(grid, size):
    """Each pixel's max over the cells its extent overlaps, by hand."""
    G = grid.shape[-1]
    out = torch.zeros(size, size)
    for i in range(size):
        for j in range(size):
            r0, r1 = math.floor(i * G / size), math.ceil((i + 1) * G / size)
            c0, c1 = math.floor(j * G / size), math.ceil((j + 1) * G / size)
            out[i, j] = grid[r0:r1, c0:c1].float().max()
    return out


@pytest.mark.parametrize("size", [5, 8, 12, 16, 32])
def test_map_channel_is_the_max_pooled_occupancy(size):
    grid = _thin_wall()
    env = _env("image", batch_size=(2,), image_size=size, occupancy_grid=grid)
    td = env.rollout(3)
    occ = td["next", "occupancy"]
    assert torch.equal(occ[0, 0], grid)
    img = td["next", "belief_image"]
    want = _overlap_max(grid, size)
    assert torch.equal(img[..., 1, :, :], want.expand_as(img[..., 1, :, :]))
    if size == 16:
        assert torch.equal(img[..., 1, :, :], occ.float())
    if size == 32:  # enlarging by a whole factor repeats each cell
        assert torch.equal(want, grid.float().repeat_interleave(2, 0).repeat_interleave(2, 1))
    if size == 8:
        assert torch.equal(want, F.max_pool2d(grid.float()[None], 2)[0])
    # the one-cell wall and the lone cell survive every shrink: every pixel row over the wall
    # has a 1, and so has the pixel over cell (14, 14)
    rows = [i for i in range(size) if i * 16 // size <= 12 and -(-(i + 1) * 16 // size) > 2]
    assert torch.all(img[..., 1, rows, :].amax(-1) == 1)
    assert torch.all(img[..., 1, 14 * size // 16, 14 * size // 16] == 1)
    # the belief channel is the empty square's image of the same beliefs
    plain = BeliefImage(size)(TensorDict(log_belief=td["next", "log_belief"]))["belief_image"]
    assert torch.equal(img[..., :1, :, :], plain)
    u8 = _env("image", batch_size=(2,), image_size=size, image_dtype="uint8", occupancy_grid=grid)
    u8img = u8.rollout(2)["next", "belief_image"]
    assert torch.equal(
        u8img[..., 1, :, :], (255 * want).to(torch.uint8).expand_as(u8img[..., 1, :, :])
    )


def test_map_channel_of_a_random_forest():
    env = _env("image", batch_size=(3,), image_size=8, grid_size=24, **FOREST)
    td = env.reset()
    for b in range(3):
        want = _overlap_max(td["occupancy"][b], 8)
        assert torch.equal(td["belief_image"][b, 1], want)
    assert td["occupancy"].any()


def test_world_flag_mismatch():
    with pytest.raises(ValueError, match="world_obs=True needs a world"):
        _env(world_obs=True)  # the empty square has no detections
    with pytest.raises(ValueError, match="world_obs=True needs a world"):
        _env("image", world_obs=True)
    # transforms of their own on an env without the world's keys: refused at the spec
    plain = make_env("image", 8, **TINY)
    plain.append_transform(BeliefImage(8, world=True, out_key="map"))
    with pytest.raises(ValueError, match="BeliefImage with world=True reads"):
        _ = plain.observation_spec
    plain = make_env(**TINY)
    plain.append_transform(MultimodalObservation(world=True, max_steps=4, out_key="v"))
    with pytest.raises(ValueError, match=r"reads \['obstacles', 'detected'"):
        _ = plain.observation_spec
    # world_obs=False on a world: the empty square's vector and image of the same keys
    env = _env(batch_size=(2,), world_obs=False, **SENSING)
    td = env.rollout(3)
    assert td["next", "observation"].shape[-1] == 2 + 4 * TINY["num_targets"]
    torch.testing.assert_close(td["next", "observation"], _expected_obs(td["next"], 20.0))
    img = _env("image", image_size=8, world_obs=False, **FOREST).observation_spec
    assert img["belief_image"].shape == (1, 8, 8)


def test_world_arguments():
    with pytest.raises(ValueError, match="num_rays"):
        MultimodalObservation(world=True, max_steps=4, num_rays=-1)
    with pytest.raises(ValueError, match="max_steps"):
        MultimodalObservation(world=True)
    with pytest.raises(ValueError, match="max_range"):
        MultimodalObservation(world=True, max_steps=4, max_range=0.0)
    env = _env(num_rays=0, **FOREST)
    m = TINY["num_targets"]
    assert env.reset()["observation"].shape == (2 + 6 * m,)
    env = _env(num_rays=3, **FOREST)
    assert env.observation_spec["observation"].shape == (2 + 6 * m + 3,)
    check_env_specs(env, seed=0)


def test_world_partial_reset():
    env = _env("multimodal", batch_size=(3,), **SENSING)
    td = env.rollout(3)
    state = td[:, -1]["next"].clone()
    state["_reset"] = torch.tensor([[False], [True], [False]])
    out = env.reset(state)
    torch.testing.assert_close(out["observation"], _expected_world_obs(out, env))
    torch.testing.assert_close(out["observation"][0], state["observation"][0])
