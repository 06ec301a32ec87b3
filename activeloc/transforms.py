"""Observation transforms for :class:`~activeloc.env.ActiveLocalizationEnv`, and ``make_env``.

==================  ==================  =================================================
key (added)         shape               meaning / range
==================  ==================  =================================================
``observation``     (*B, 2 + 3m)        :class:`MultimodalObservation`: robot position,
                    (*B, 2 + 4m)        measurements, estimates; 2 + 4m with bearings as
                                        (cos, sin) pairs (the default); + 6m with belief
                                        statistics, + 2m + D in a world (detections and
                                        D range-finder readings), + 1 with the time feature
``time_left``       (*B, 1)             :class:`TimeLeft`: share of the episode to come
``belief_image``    (*B, 1, S, S)       :class:`BeliefImage`: sum of the targets'
                    (*B, 2, S, S)       histograms, max 1, resized; in a world a second
                                        channel, the obstacle cells; float32 in [0, 1] or
                                        uint8 in [0, 255]
``pixels``          (*B, H, W, 3)       :class:`RenderPixels`: uint8 RGB frame for
                                        TorchRL's ``VideoRecorder``
==================  ==================  =================================================

None of these transforms reads ``target_position`` (privileged), except :class:`RenderPixels`
when asked to draw the truth with ``show_truth=True``.

**The raw belief stays in the tensordict.** ``log_belief`` (*B, m, G, G) is the filter's state:
the env's ``_step`` reads it from the input tensordict, so excluding it (``ExcludeTransform``)
would break stepping. It is large (m x 200 x 200 floats = 640 kB per env-step at m = 4), so
recipes should drop it before writing transitions to a replay buffer: :func:`drop_log_belief`
does that, at the root and under ``"next"``.

Example::

    env = make_env("image", image_size=64, image_dtype="uint8", num_targets=2, batch_size=(8,))
    td = env.rollout(50)
    td["next", "belief_image"].shape  # (8, 50, 1, 64, 64)
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import Compose, Transform, TransformedEnv

from activeloc import belief as B
from activeloc import world as W
from activeloc.env import ActiveLocalizationEnv
from activeloc.sensors import SENSORS

__all__ = [
    "MultimodalObservation",
    "BeliefImage",
    "TimeLeft",
    "BeliefStats",
    "RenderPixels",
    "make_env",
    "observation_transforms",
    "drop_log_belief",
    "OBS_KINDS",
    "BEARING_ENCODINGS",
    "BELIEF_STATS",
    "IMAGE_DTYPES",
    "colormap_lut",
]

OBS_KINDS = ("multimodal", "image")
BEARING_ENCODINGS = ("angle", "cossin")
IMAGE_DTYPES = {"float32": torch.float32, "uint8": torch.uint8}


def _image_dtype(dtype) -> torch.dtype:
    if isinstance(dtype, torch.dtype) and dtype in IMAGE_DTYPES.values():
        return dtype
    if isinstance(dtype, str) and dtype in IMAGE_DTYPES:
        return IMAGE_DTYPES[dtype]
    raise ValueError(
        f"image_dtype must be one of {sorted(IMAGE_DTYPES)} (or the torch dtypes), got {dtype!r}"
    )


def _size2(size, name: str) -> tuple[int, int]:
    pair = (size, size) if isinstance(size, int) else tuple(size)
    if len(pair) != 2 or any(isinstance(s, bool) or not isinstance(s, int) or s < 1 for s in pair):
        raise ValueError(f"{name} must be an integer >= 1 or a pair (H, W) of them, got {size!r}")
    return pair


def _check_area(area_size):
    if isinstance(area_size, bool) or not isinstance(area_size, (int, float)):
        raise ValueError(f"area_size must be a finite number > 0, got {area_size!r}")
    if not math.isfinite(area_size) or area_size <= 0:
        raise ValueError(f"area_size must be a finite number > 0, got {area_size!r}")


def _resize(img: torch.Tensor, size: tuple[int, int], antialias: bool) -> torch.Tensor:
    """Bilinear resize of (*B, G, G) to (*B, H, W), pixel-centre aligned (align_corners=False)."""
    if tuple(img.shape[-2:]) == size:
        return img
    flat = img.reshape(-1, 1, *img.shape[-2:])
    out = F.interpolate(flat, size=size, mode="bilinear", align_corners=False, antialias=antialias)
    # Bilinear weights are convex, so only float round-off can leave [0, 1].
    return out.clamp_(0.0, 1.0).reshape(*img.shape[:-2], *size)


def _resize_occupancy(occupied: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Max-pool of a (*B, G, G) bool grid to (*B, H, W) float in {0, 1}: a pixel is 1 when any
    cell it overlaps is an obstacle (adaptive max pooling), so that thin obstacles never vanish
    when shrinking; enlarging by a whole factor repeats each cell."""
    img = occupied.to(torch.float32)
    if tuple(img.shape[-2:]) == size:
        return img
    flat = img.reshape(-1, 1, *img.shape[-2:])
    return F.adaptive_max_pool2d(flat, size).reshape(*img.shape[:-2], *size)


def _check_world_spec(observation_spec: Composite, keys, who: str) -> None:
    missing = [k for k in keys if k not in observation_spec.keys()]
    if missing:
        raise ValueError(
            f"{who} with world=True reads {missing}, which the env does not have: only an env "
            f"with obstacles or limited sensing (env.world) writes them; use world=False"
        )


def _check_num_rays(num_rays) -> int:
    if isinstance(num_rays, bool) or not isinstance(num_rays, int) or num_rays < 0:
        raise ValueError(f"num_rays must be an integer >= 0, got {num_rays!r}")
    return num_rays


class _TdTransform(Transform):
    """A transform computed from several keys of one tensordict (step, reset and offline)."""

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        # Offline use (e.g. a replay buffer's transform) computes the same keys as inside an env.
        return self._call(tensordict)


# Per-target belief statistics appended by ``belief_stats=True``, in this order.
BELIEF_STATS = ("mean_x", "mean_y", "std_x", "std_y", "corr", "entropy")


def _belief_stats(td: TensorDictBase, area_size: float, normalize: bool) -> torch.Tensor:
    """The statistics of ``td``'s ``log_belief`` (*B, m, G, G) -> (*B, 6m) in the order of
    :data:`BELIEF_STATS`, target by target: ``belief_statistics`` when the env made them
    (``belief_statistics=True``), else computed here; with ``normalize`` the mean and standard
    deviations are divided by L and the entropy by ``log G^2``."""
    log_belief = td["log_belief"]
    st = td.get("belief_statistics", None)
    if st is None:
        st = B.statistics_tensor(log_belief, area_size)
    if normalize:
        scale = st.new_tensor([area_size] * 4 + [1.0, 2.0 * math.log(log_belief.shape[-1])])
        st = st / scale
    return st.flatten(-2)


def _belief_stats_bounds(m: int, grid: int, area_size: float, normalize: bool):
    """(low, high) lists of the 6m statistics of :func:`_belief_stats`."""
    side = 1.0 if normalize else area_size
    max_ent = 1.0 if normalize else 2.0 * math.log(grid)
    # A distribution on [0, L] has std <= L / 2 (half its mass at each end).
    low = [0.0, 0.0, 0.0, 0.0, -1.0, 0.0] * m
    high = [side, side, side / 2, side / 2, 1.0, max_ent] * m
    return low, high


def _time_left(episode_step: torch.Tensor, max_steps: int) -> torch.Tensor:
    """(*B, 1) int steps since reset -> (*B, 1) float share of the episode still to come."""
    return (max_steps - episode_step).to(torch.float32) / max_steps


def _check_max_steps(max_steps) -> int:
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(
            f"max_steps must be the env's episode length (an integer >= 1) when time_feature "
            f"is on, got {max_steps!r}"
        )
    return max_steps


class MultimodalObservation(_TdTransform):
    """Writes ``observation``: robot position, measurements, estimates (the paper's vector).

    Layout ``[px, py, z_1 .. z_m, qx_1, qy_1, .., qx_m, qy_m]``, of size 2 + 3m; with
    ``bearing_encoding="cossin"`` (bearing sensor only) each bearing becomes the pair
    ``cos z_i, sin z_i`` and the size is 2 + 4m: an angle jumps from pi to -pi across the seam,
    its (cos, sin) pair does not.

    Two options go beyond the paper's vector (both off by default) and are appended in this
    order:

    - ``belief_stats=True``: per target, six numbers from the normalized histogram
      (:func:`activeloc.belief.statistics`): posterior mean (x, y), standard deviations (x, y),
      x-y correlation and entropy, ``[mean_x, mean_y, std_x, std_y, corr, entropy]`` for target
      1, then target 2, ...: +6m. The estimate says where a target probably is; these say how
      sure the filter is and in which direction the uncertainty is long (a bearing belief is a
      thin wedge along the bearing), which every planner reads from the whole belief. With
      ``normalize`` the mean and standard deviations are divided by L and the entropy by its
      maximum ``log G^2`` (1 = uniform, 0 = one cell); otherwise world units and nats.
    - ``time_feature=True``: the share of the episode still to come,
      ``(max_steps - episode_step) / max_steps`` in [0, 1]: +1. The episode is truncated at
      ``max_steps``, so how much the next moves are worth depends on it.

    In a world with obstacles or limited sensing (``world=True``; :func:`make_env` sets it from
    ``env.world``) three more parts come after the belief statistics and before the time
    feature: per target the ``detected`` flag (0 or 1), then per target
    ``steps_since_detection``, then the range finder's ``num_rays`` readings: +2m + D in all.
    A missed target's measurement entries are 0 (its (cos, sin) pair too, which no bearing
    gives). With ``normalize`` the steps are divided by ``max_steps + 1`` (their cap, so 1 =
    not detected for the whole episode); the range finder reads the distance from the robot to
    the first obstacle or wall along ``D`` fixed world-frame directions ``2 pi k / D`` (k = 0
    .. D - 1, counter-clockwise from +x; :func:`activeloc.world.ray_distances`), capped at
    ``R = min(max_range, L sqrt 2)`` (the area's diagonal without a ``max_range``) and divided
    by ``R``: 1 = nothing within reach. Without ``normalize``: step counts and world units.

    Args:
        sensor: the env's sensor name (``"bearing"`` or ``"range"``).
        area_size: the env's L.
        normalize: scale positions and estimates by 1 / L (to [0, 1]), ranges by 1 / (L sqrt 2)
            (the area diagonal) and angle-encoded bearings by 1 / pi (to [-1, 1]).
        bearing_encoding: ``"cossin"`` (default) or ``"angle"``; ignored for range.
        belief_stats: append the per-target belief statistics (reads ``log_belief``).
        time_feature: append the remaining episode time (reads ``episode_step``).
        max_steps: the env's episode length; required with ``time_feature`` and ``world``.
        world: append the world's parts (reads ``obstacles``, ``detected`` and
            ``steps_since_detection``); the env must be a world (its observation spec is
            checked). ``world=False`` on a world env gives the vector without them.
        num_rays: D, the range finder's number of directions (0: no range finder).
        max_range: the env's ``max_range`` (None: the range finder reaches the walls).

    ``normalize=False, bearing_encoding="angle"`` gives the paper's raw vector. The spec is
    ``Bounded`` when every part is (bearings, a clamped robot), else ``Unbounded`` (ranges are
    noisy, so they can fall below 0 or beyond the diagonal).
    """

    def __init__(
        self,
        sensor: str = "bearing",
        area_size: float = 20.0,
        *,
        normalize: bool = True,
        bearing_encoding: str = "cossin",
        belief_stats: bool = False,
        time_feature: bool = False,
        max_steps: int | None = None,
        world: bool = False,
        num_rays: int = 8,
        max_range: float | None = None,
        out_key: str = "observation",
    ):
        if sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {sorted(SENSORS)}, got {sensor!r}")
        if bearing_encoding not in BEARING_ENCODINGS:
            raise ValueError(
                f"bearing_encoding must be one of {list(BEARING_ENCODINGS)}, "
                f"got {bearing_encoding!r}"
            )
        _check_area(area_size)
        if time_feature or world:
            _check_max_steps(max_steps)
        _check_num_rays(num_rays)
        bad_range = not isinstance(max_range, (int, float)) or isinstance(max_range, bool)
        if max_range is not None and (bad_range or not math.isfinite(max_range) or max_range <= 0):
            raise ValueError(f"max_range must be None or a finite number > 0, got {max_range!r}")
        in_keys = ["robot_position", "measurement", "target_estimate"]
        if belief_stats:
            in_keys.append("log_belief")
        if world:
            in_keys += ["obstacles", "detected", "steps_since_detection"]
        if time_feature:
            in_keys.append("episode_step")
        super().__init__(in_keys=in_keys, out_keys=[out_key])
        self.sensor = sensor
        self.area_size = float(area_size)
        self.normalize = bool(normalize)
        self.periodic = SENSORS[sensor].periodic
        self.cossin = self.periodic and bearing_encoding == "cossin"
        self.bearing_encoding = bearing_encoding
        self.belief_stats = bool(belief_stats)
        self.time_feature = bool(time_feature)
        self.max_steps = max_steps
        self.world = bool(world)
        self.num_rays = num_rays if self.world else 0
        self.max_range = None if max_range is None else float(max_range)
        angles = torch.arange(self.num_rays, dtype=torch.float32) * (2 * math.pi / max(num_rays, 1))
        self.register_buffer("ray_directions", angles, persistent=False)

    def observation_size(self, num_targets: int) -> int:
        """Length of the vector for ``num_targets`` targets (see the class docstring)."""
        per_target = (4 if self.cossin else 3) + (len(BELIEF_STATS) if self.belief_stats else 0)
        per_target += 2 if self.world else 0
        return 2 + per_target * num_targets + self.num_rays + int(self.time_feature)

    def ray_cap(self) -> float:
        """R: the range finder's readings are capped at it (and divided by it with
        ``normalize``), ``min(max_range, L sqrt 2)``."""
        diagonal = self.area_size * math.sqrt(2.0)
        return diagonal if self.max_range is None else min(self.max_range, diagonal)

    def _world_parts(self, td: TensorDictBase, pos: torch.Tensor) -> list[torch.Tensor]:
        """[detected (*B, m), steps since detection (*B, m), readings (*B, D)], scaled."""
        since = td["steps_since_detection"].to(torch.float32)
        cap = self.ray_cap()
        dirs = self.ray_directions.to(pos.device)
        rays = W.ray_distances(pos, dirs, td["obstacles"], self.area_size, cap)
        if self.normalize:
            since = since / (self.max_steps + 1)
            rays = rays.div(cap).clamp_(0.0, 1.0)  # <= cap already; the clamp is for round-off
        return [td["detected"].to(torch.float32), since, rays]

    def _scales(self) -> tuple[float, float]:
        """(position scale, measurement scale) applied by ``normalize``."""
        if not self.normalize:
            return 1.0, 1.0
        meas = math.pi if self.periodic else self.area_size * math.sqrt(2.0)
        return self.area_size, meas

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        pos = next_tensordict["robot_position"]  # (*B, 2)
        z = next_tensordict["measurement"]  # (*B, m)
        est = next_tensordict["target_estimate"]  # (*B, m, 2)
        pos_scale, meas_scale = self._scales()
        if self.cossin:
            pair = torch.stack((torch.cos(z), torch.sin(z)), -1)  # (*B, m, 2)
            if self.world:  # a missed target's measurement is 0, its pair (0, 0)
                pair = pair * next_tensordict["detected"].unsqueeze(-1)
            meas = pair.flatten(-2)  # (*B, 2m)
        else:
            meas = z / meas_scale
        # Division, not multiplication by 1 / L: x <= L then gives x / L <= 1 exactly (spec).
        parts = [pos / pos_scale, meas, est.flatten(-2) / pos_scale]
        if self.belief_stats:
            parts.append(_belief_stats(next_tensordict, self.area_size, self.normalize))
        if self.world:
            parts += self._world_parts(next_tensordict, pos)
        if self.time_feature:
            parts.append(_time_left(next_tensordict["episode_step"], self.max_steps))
        next_tensordict.set(self.out_keys[0], torch.cat(parts, -1))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        if self.world:
            keys = ["obstacles", "detected", "steps_since_detection"]
            _check_world_spec(observation_spec, keys, "MultimodalObservation")
        m = observation_spec["measurement"].shape[-1]
        shape = (*observation_spec.shape, self.observation_size(m))
        dev = observation_spec.device
        pos_scale, meas_scale = self._scales()
        inf = math.inf
        bounded = isinstance(observation_spec["robot_position"], Bounded)
        lo_pos, hi_pos = (0.0, self.area_size / pos_scale) if bounded else (-inf, inf)
        if self.cossin:
            lo_z, hi_z, width = -1.0, 1.0, 2 * m
        elif self.periodic:
            lo_z, hi_z, width = -math.pi / meas_scale, math.pi / meas_scale, m
        else:
            lo_z, hi_z, width = -inf, inf, m
        side = self.area_size / pos_scale
        low = [lo_pos] * 2 + [lo_z] * width + [0.0] * (2 * m)
        high = [hi_pos] * 2 + [hi_z] * width + [side] * (2 * m)
        if self.belief_stats:
            G = observation_spec["log_belief"].shape[-1]
            stats_low, stats_high = _belief_stats_bounds(m, G, self.area_size, self.normalize)
            low, high = low + stats_low, high + stats_high
        if self.world:
            top_steps = 1.0 if self.normalize else float(self.max_steps + 1)
            top_rays = 1.0 if self.normalize else self.ray_cap()
            low += [0.0] * (2 * m + self.num_rays)
            high += [1.0] * m + [top_steps] * m + [top_rays] * self.num_rays
        if self.time_feature:
            low, high = low + [0.0], high + [1.0]
        low, high = torch.tensor(low), torch.tensor(high)
        if torch.isfinite(low).all() and torch.isfinite(high).all():
            spec = Bounded(low.expand(shape), high.expand(shape), shape=shape, device=dev)
        else:
            spec = Unbounded(shape=shape, device=dev)
        observation_spec[self.out_keys[0]] = spec
        return observation_spec


class TimeLeft(_TdTransform):
    """Writes ``time_left`` (*B, 1): ``(max_steps - episode_step) / max_steps`` in [0, 1].

    The image actor's time feature (``make_env("image", time_feature=True)``); the multimodal
    vector carries the same number itself (:class:`MultimodalObservation`).
    """

    def __init__(self, max_steps: int, out_key: str = "time_left"):
        super().__init__(in_keys=["episode_step"], out_keys=[out_key])
        self.max_steps = _check_max_steps(max_steps)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(
            self.out_keys[0], _time_left(next_tensordict["episode_step"], self.max_steps)
        )
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, 1)
        observation_spec[self.out_keys[0]] = Bounded(
            0.0, 1.0, shape=shape, device=observation_spec.device
        )
        return observation_spec


class BeliefStats(_TdTransform):
    """Writes ``belief_stats`` (*B, 6m): each target's belief statistics, the multimodal
    vector's ``belief_stats`` block (:class:`MultimodalObservation`), beside the image.

    The image actor's option (``make_env("image", belief_stats=True)``): the summed image
    shows the beliefs but not which target is which, nor each one's spread as a number. With
    ``normalize`` (default) the mean and standard deviations are divided by L and the entropy by
    ``log G^2``.
    """

    def __init__(self, area_size: float = 20.0, *, normalize: bool = True,
                 out_key: str = "belief_stats"):  # fmt: skip
        _check_area(area_size)
        super().__init__(in_keys=["log_belief"], out_keys=[out_key])
        self.area_size = float(area_size)
        self.normalize = bool(normalize)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        stats = _belief_stats(next_tensordict, self.area_size, self.normalize)
        next_tensordict.set(self.out_keys[0], stats)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        m, G = observation_spec["log_belief"].shape[-3], observation_spec["log_belief"].shape[-1]
        low, high = _belief_stats_bounds(m, G, self.area_size, self.normalize)
        shape = (*observation_spec.shape, 6 * m)
        low, high = torch.tensor(low).expand(shape), torch.tensor(high).expand(shape)
        observation_spec[self.out_keys[0]] = Bounded(
            low, high, shape=shape, device=observation_spec.device
        )
        return observation_spec


class BeliefImage(_TdTransform):
    """Writes ``belief_image`` (*B, 1, S, S): the paper's image ``I = sum_i H_i / max``, resized.

    The G x G image of :func:`activeloc.belief.belief_image` (max exactly 1) is resized bilinearly
    to S x S. ``antialias=True`` (default) matters only when shrinking (G > S): plain bilinear
    then reads just the 4 nearest cells of each output pixel and can miss a peak a few cells wide
    (a well-localized target) altogether, while the antialiased filter averages every cell under
    the pixel, so no target's mass vanishes; the peak may then fall below 1 (it is not
    re-normalized: the design's order is normalize, then resize).

    ``dtype="uint8"`` stores ``round(255 I)`` (spec [0, 255]), 4x smaller in a replay buffer;
    ``"float32"`` (default) stores I in [0, 1].

    With ``world=True`` (:func:`make_env` sets it from ``env.world``) the image has a second
    channel (*B, 2, S, S), the env's ``occupancy`` (1 on obstacle cells, 0 in free space)
    max-pooled to S x S: a pixel is 1 when any cell it overlaps is an obstacle, so that a thin
    obstacle never vanishes when shrinking (it may grow by up to a pixel). The belief channel
    is the same as without obstacles.
    """

    def __init__(
        self,
        image_size=64,
        *,
        dtype="float32",
        antialias: bool = True,
        world: bool = False,
        out_key: str = "belief_image",
    ):
        in_keys = ["log_belief", "occupancy"] if world else ["log_belief"]
        super().__init__(in_keys=in_keys, out_keys=[out_key])
        self.image_size = _size2(image_size, "image_size")
        self.dtype = _image_dtype(dtype)
        self.antialias = bool(antialias)
        self.world = bool(world)

    @property
    def channels(self) -> int:
        """The image's channels: 1, or 2 with ``world`` (belief, obstacles)."""
        return 2 if self.world else 1

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        img = B.belief_image(next_tensordict["log_belief"])  # (*B, G, G)
        img = _resize(img, self.image_size, self.antialias).unsqueeze(-3)  # (*B, 1, S, S)
        if self.world:
            occ = _resize_occupancy(next_tensordict["occupancy"], self.image_size)
            img = torch.cat((img, occ.unsqueeze(-3)), -3)  # (*B, 2, S, S)
        if self.dtype == torch.uint8:
            img = img.mul(255.0).round_().to(torch.uint8)
        next_tensordict.set(self.out_keys[0], img)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        if self.world:
            _check_world_spec(observation_spec, ["occupancy"], "BeliefImage")
        shape = (*observation_spec.shape, self.channels, *self.image_size)
        hi = 255 if self.dtype == torch.uint8 else 1.0
        observation_spec[self.out_keys[0]] = Bounded(
            0, hi, shape=shape, dtype=self.dtype, device=observation_spec.device
        )
        return observation_spec


# Anchor colours of a perceptually uniform dark-to-bright map (close to matplotlib's viridis),
# evenly spaced in [0, 1]; interpolated to a 256-entry table so frames need no matplotlib.
_ANCHORS = (
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 145, 140),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
)
_RED, _BLUE, _YELLOW = (230, 25, 25), (40, 90, 255), (255, 230, 0)


def colormap_lut(n: int = 256) -> torch.Tensor:
    """(n, 3) uint8 colour table, dark (0) to bright (n - 1)."""
    anchors = torch.tensor(_ANCHORS, dtype=torch.float32)  # (k, 3)
    t = torch.linspace(0, len(_ANCHORS) - 1, n)
    i = t.floor().long().clamp_(max=len(_ANCHORS) - 2)
    w = (t - i).unsqueeze(-1)
    return ((1 - w) * anchors[i] + w * anchors[i + 1]).round_().to(torch.uint8)


class RenderPixels(_TdTransform):
    """Writes ``pixels`` (*B, H, W, 3) uint8: the belief heatmap with markers, y pointing up.

    The summed belief image is resized to H x W and coloured dark (unlikely) to bright (likely);
    the robot is a red square, the estimates yellow crosses and, with ``show_truth=True``, the
    true targets blue squares, each with a thin black outline. The trajectory is not part of the
    state, so frames show positions only (a ``VideoRecorder`` episode shows the path as motion;
    :mod:`activeloc.render` draws it).
    ``show_truth`` defaults to False because ``target_position`` is privileged: frames are then
    safe to feed to a policy. Pass True for videos meant for people.
    """

    def __init__(
        self,
        area_size: float = 20.0,
        size=128,
        *,
        show_truth: bool = False,
        out_key: str = "pixels",
    ):
        in_keys = ["log_belief", "robot_position", "target_estimate"]
        if show_truth:
            in_keys.append("target_position")
        super().__init__(in_keys=in_keys, out_keys=[out_key])
        _check_area(area_size)
        self.area_size = float(area_size)
        self.size = _size2(size, "pixels_size")
        self.show_truth = bool(show_truth)
        self.radius = max(1, round(min(self.size) / 64))
        self.register_buffer("lut", colormap_lut(), persistent=False)

    def _pixel_coords(self, points: torch.Tensor):
        """World (x, y) (*B, k, 2) -> (row, col) (*B, k) of the frame, row 0 at the top."""
        H, W = self.size
        col = (points[..., 0] / self.area_size * W).floor().long().clamp(0, W - 1)
        row = (H - 1) - (points[..., 1] / self.area_size * H).floor().long().clamp(0, H - 1)
        return row, col

    def _marker_masks(self, points: torch.Tensor, shape: str):
        """(fill, outline) masks, unions over k points: (*B, k, 2) -> two (*B, H, W) bool.

        The outline is a one-pixel dark border: estimates sit on the brightest cells of the
        heatmap, where a bare yellow cross would vanish.
        """
        H, W = self.size
        row, col = self._pixel_coords(points)
        rr = torch.arange(H, device=points.device).view(H, 1)
        cc = torch.arange(W, device=points.device).view(1, W)
        dr = (rr - row[..., None, None]).abs()  # (*B, k, H, 1)
        dc = (cc - col[..., None, None]).abs()  # (*B, k, 1, W)
        r = self.radius
        if shape == "square":
            fill = (dr <= r) & (dc <= r)
            outline = (dr <= r + 1) & (dc <= r + 1)
        else:  # an "x" one pixel longer than the squares, so it stays visible over them
            fill = (dr == dc) & (dr <= r + 1)
            outline = ((dr - dc).abs() <= 1) & (torch.maximum(dr, dc) <= r + 2)
        return fill.any(-3), outline.any(-3)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        img = B.belief_image(next_tensordict["log_belief"])  # (*B, G, G), row 0 = low y
        img = _resize(img, self.size, True).flip(-2)  # (*B, H, W), row 0 = top of the area
        lut = self.lut.to(img.device)
        frame = lut[img.mul(255.0).round_().long()]  # (*B, H, W, 3)
        layers = []
        if self.show_truth:
            layers.append((next_tensordict["target_position"], "square", _BLUE))
        layers.append((next_tensordict["target_estimate"], "cross", _YELLOW))
        layers.append((next_tensordict["robot_position"].unsqueeze(-2), "square", _RED))
        black = torch.zeros(3, dtype=torch.uint8, device=img.device)
        for points, shape, rgb in layers:
            color = torch.tensor(rgb, dtype=torch.uint8, device=img.device)
            fill, outline = self._marker_masks(points, shape)
            frame = torch.where(outline.unsqueeze(-1), black, frame)
            frame = torch.where(fill.unsqueeze(-1), color, frame)
        next_tensordict.set(self.out_keys[0], frame)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, *self.size, 3)
        observation_spec[self.out_keys[0]] = Bounded(
            0, 255, shape=shape, dtype=torch.uint8, device=observation_spec.device
        )
        return observation_spec


def drop_log_belief(td: TensorDictBase) -> TensorDictBase:
    """``td`` without ``log_belief`` at the root and under ``"next"`` (for replay buffers)."""
    return td.exclude("log_belief", ("next", "log_belief"))


def observation_transforms(
    obs: str,
    sensor: str,
    area_size: float,
    max_steps: int,
    *,
    image_size,
    image_dtype,
    antialias: bool,
    normalize: bool,
    bearing_encoding: str,
    belief_stats: bool,
    time_feature: bool,
    vector: bool = False,
    world_obs: bool = False,
    num_rays: int = 8,
    max_range: float | None = None,
) -> list:
    """The transforms that turn the env's beliefs into the policy's observation, in order:
    :class:`MultimodalObservation`, or :class:`BeliefImage` (and :class:`TimeLeft` with
    ``time_feature``, :class:`BeliefStats` with ``belief_stats``; with ``vector``,
    :class:`MultimodalObservation` with those options instead of both). :func:`make_env` appends
    them to the env; a deployed actor (:func:`activeloc.checkpoint.load_actor`) applies them to
    a tensordict of beliefs. Every option is required: the defaults are :func:`make_env`'s (a
    model's own are :meth:`~activeloc.models.ModelSpec.observation_kwargs`), except the world's:
    ``world_obs`` (default False) adds the world's parts to the image and the vector, with
    ``num_rays`` range-finder directions and the env's ``max_range``."""
    if vector and obs != "image":
        raise ValueError(f"vector=True adds the multimodal vector to obs='image', got obs={obs!r}")
    if obs == "multimodal" or vector:
        vec = MultimodalObservation(
            sensor,
            area_size,
            normalize=normalize,
            bearing_encoding=bearing_encoding,
            belief_stats=belief_stats,
            time_feature=time_feature,
            max_steps=max_steps,
            world=world_obs,
            num_rays=num_rays,
            max_range=max_range,
        )
        if obs == "multimodal":
            return [vec]
    parts = [BeliefImage(image_size, dtype=image_dtype, antialias=antialias, world=world_obs)]
    if vector:
        return [*parts, vec]
    if time_feature:
        parts.append(TimeLeft(max_steps))
    if belief_stats:
        parts.append(BeliefStats(area_size, normalize=normalize))
    return parts


def make_env(
    obs: str = "multimodal",
    image_size=64,
    *,
    image_dtype="float32",
    antialias: bool = True,
    normalize: bool = True,
    bearing_encoding: str = "cossin",
    belief_stats: bool = False,
    time_feature: bool = False,
    vector: bool = False,
    world_obs: bool | None = None,
    num_rays: int = 8,
    pixels: bool = False,
    pixels_size=128,
    pixels_show_truth: bool = False,
    **env_kwargs,
) -> TransformedEnv:
    """``TransformedEnv(ActiveLocalizationEnv(**env_kwargs), Compose(...))`` with observations.

    ``obs="multimodal"`` adds ``observation`` (:class:`MultimodalObservation`, with
    ``normalize``, ``bearing_encoding``, ``belief_stats`` and ``time_feature``); ``obs="image"``
    adds ``belief_image`` (:class:`BeliefImage`, with ``image_size``, ``image_dtype`` and
    ``antialias``) and the policy reads ``robot_position`` next to it, and with
    ``time_feature=True`` also ``time_left`` (:class:`TimeLeft`), with ``belief_stats=True``
    also ``belief_stats`` (:class:`BeliefStats`); with ``vector=True`` the image comes with the
    multimodal ``observation`` (those options go into it) instead. ``pixels=True`` adds
    ``pixels`` (:class:`RenderPixels`, ``pixels_size``, ``pixels_show_truth``) for
    ``torchrl.record.VideoRecorder``. ``log_belief`` stays in the
    tensordict (it is the filter's state); see :func:`drop_log_belief`.

    In a world (``env.world``: obstacles or limited sensing) the image gains the obstacle
    channel and the vector the detections and ``num_rays`` range-finder readings;
    ``world_obs`` (default None: ``env.world``) says whether to add them (False on a world
    gives the empty square's observation, True without one is an error).
    """
    if obs not in OBS_KINDS:
        raise ValueError(f"obs must be one of {list(OBS_KINDS)}, got {obs!r}")
    # The env makes the statistics in its belief step when the observation needs them.
    base = ActiveLocalizationEnv(**{"belief_statistics": belief_stats, **env_kwargs})
    p = base.params
    if world_obs is None:
        world_obs = base.world
    elif world_obs and not base.world:
        raise ValueError(
            "world_obs=True needs a world: obstacles (num_obstacles, obstacles=, "
            "occupancy_grid=) or limited sensing (max_range, fov, line_of_sight, "
            "detection_prob < 1, detection_decay)"
        )
    parts = observation_transforms(
        obs,
        p.sensor,
        p.area_size,
        p.max_steps,
        image_size=image_size,
        image_dtype=image_dtype,
        antialias=antialias,
        normalize=normalize,
        bearing_encoding=bearing_encoding,
        belief_stats=belief_stats,
        time_feature=time_feature,
        vector=vector,
        world_obs=world_obs,
        num_rays=num_rays,
        max_range=p.max_range,
    )
    if pixels:
        parts.append(RenderPixels(p.area_size, pixels_size, show_truth=pixels_show_truth))
    return TransformedEnv(base, Compose(*parts))
