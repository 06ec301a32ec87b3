"""Observation transforms and make_env: specs, values, resets, parallel envs, pixels."""

import math
from functools import partial

import matplotlib
import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torchrl.data import Bounded, Unbounded
from torchrl.envs import ParallelEnv, SerialEnv
from torchrl.envs.utils import check_env_specs
from torchrl.record import VideoRecorder

from activeloc import belief as B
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
