"""Observation transforms for :class:`~activeloc.env.ActiveLocalizationEnv`, and ``make_env``.

==================  ==================  =================================================
key (added)         shape               meaning / range
==================  ==================  =================================================
``observation``     (*B, 2 + 3m)        :class:`MultimodalObservation`: robot position,
                    (*B, 2 + 4m)        measurements, estimates; 2 + 4m with bearings as
                                        (cos, sin) pairs (the default); + 6m with belief
                                        statistics, + 1 with the time feature
``time_left``       (*B, 1)             :class:`TimeLeft`: share of the episode to come
``belief_image``    (*B, 1, S, S)       :class:`BeliefImage`: sum of the targets'
                                        histograms, max 1, resized; float32 in [0, 1] or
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

    Args:
        sensor: the env's sensor name (``"bearing"`` or ``"range"``).
        area_size: the env's L.
        normalize: scale positions and estimates by 1 / L (to [0, 1]), ranges by 1 / (L sqrt 2)
            (the area diagonal) and angle-encoded bearings by 1 / pi (to [-1, 1]).
        bearing_encoding: ``"cossin"`` (default) or ``"angle"``; ignored for range.
        belief_stats: append the per-target belief statistics (reads ``log_belief``).
        time_feature: append the remaining episode time (reads ``episode_step``).
        max_steps: the env's episode length; required with ``time_feature``.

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
        if time_feature:
            _check_max_steps(max_steps)
        in_keys = ["robot_position", "measurement", "target_estimate"]
        if belief_stats:
            in_keys.append("log_belief")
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

    def observation_size(self, num_targets: int) -> int:
        """Length of the vector for ``num_targets`` targets (see the class docstring)."""
        per_target = (4 if self.cossin else 3) + (len(BELIEF_STATS) if self.belief_stats else 0)
        return 2 + per_target * num_targets + int(self.time_feature)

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
            meas = torch.stack((torch.cos(z), torch.sin(z)), -1).flatten(-2)  # (*B, 2m)
        else:
            meas = z / meas_scale
        # Division, not multiplication by 1 / L: x <= L then gives x / L <= 1 exactly (spec).
        parts = [pos / pos_scale, meas, est.flatten(-2) / pos_scale]
        if self.belief_stats:
            parts.append(_belief_stats(next_tensordict, self.area_size, self.normalize))
        if self.time_feature:
            parts.append(_time_left(next_tensordict["episode_step"], self.max_steps))
        next_tensordict.set(self.out_keys[0], torch.cat(parts, -1))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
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
    """

    def __init__(
        self,
        image_size=64,
        *,
        dtype="float32",
        antialias: bool = True,
        out_key: str = "belief_image",
    ):
        super().__init__(in_keys=["log_belief"], out_keys=[out_key])
        self.image_size = _size2(image_size, "image_size")
        self.dtype = _image_dtype(dtype)
        self.antialias = bool(antialias)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        img = B.belief_image(next_tensordict["log_belief"])  # (*B, G, G)
        img = _resize(img, self.image_size, self.antialias).unsqueeze(-3)  # (*B, 1, S, S)
        if self.dtype == torch.uint8:
            img = img.mul(255.0).round_().to(torch.uint8)
        next_tensordict.set(self.out_keys[0], img)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, 1, *self.image_size)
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
) -> list:
    """The transforms that turn the env's beliefs into the policy's observation, in order:
    :class:`MultimodalObservation`, or :class:`BeliefImage` (and :class:`TimeLeft` with
    ``time_feature``, :class:`BeliefStats` with ``belief_stats``; with ``vector``,
    :class:`MultimodalObservation` with those options instead of both). :func:`make_env` appends
    them to the env; a deployed actor (:func:`activeloc.checkpoint.load_actor`) applies them to
    a tensordict of beliefs. Every option is required: the defaults are :func:`make_env`'s (a
    model's own are :meth:`~activeloc.models.ModelSpec.observation_kwargs`)."""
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
        )
        if obs == "multimodal":
            return [vec]
    parts = [BeliefImage(image_size, dtype=image_dtype, antialias=antialias)]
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
    """
    if obs not in OBS_KINDS:
        raise ValueError(f"obs must be one of {list(OBS_KINDS)}, got {obs!r}")
    # The env makes the statistics in its belief step when the observation needs them.
    base = ActiveLocalizationEnv(**{"belief_statistics": belief_stats, **env_kwargs})
    p = base.params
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
    )
    if pixels:
        parts.append(RenderPixels(p.area_size, pixels_size, show_truth=pixels_show_truth))
    return TransformedEnv(base, Compose(*parts))
