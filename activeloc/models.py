"""Actor, twin-critic and state-value networks on the belief image or the multimodal vector.

TD3 uses :func:`make_actor` and :func:`make_critic` (on the image, also :class:`StateEncoder`
and :func:`make_actor_head`); SAC :func:`make_sac_actor` (TanhNormal) and :func:`make_critic`;
PPO :func:`make_ppo_actor` (the SAC actor writing its log-probability) and :func:`make_value`
(V(s), no action input).

=============  ==========================================  ===================================
obs            actor reads                                 critic reads
=============  ==========================================  ===================================
``image``      ``belief_image`` (*B, 1, S, S), uint8 or     ``state`` (the actor encoder's
               float, and ``robot_position`` (*B, 2)        features) and ``action`` (*B, 1)
``multimodal`` ``observation`` (*B, D)                     ``observation`` and ``action``
=============  ==========================================  ===================================

The image path follows the paper: an encoder (ResNet-34, random init, one input channel, or a
small CNN, the CPU default) and three fully connected layers give a 128-d latent ``l_t``, which is
concatenated with the robot position ``p_t`` (scaled by 1 / L) into the state ``s_t = (p_t, l_t)``;
an MLP (256, 256) head follows. The actor's head ends in a tanh (TorchRL's ``TanhModule``):
``heading = wrap(k pi tanh(u))`` with ``k = heading_scale``. ``k = 1`` is the paper's
``pi tanh(u)``. Headings are periodic but a tanh is not: with ``k = 1`` the seam at +-pi sits
where the tanh saturates, and an actor whose critic prefers "west" is pushed into saturation
and stays there (a CPU run's image actor ended at a constant -pi). With ``k = 2`` every heading
is reached with ``|tanh(u)| <= 1/2`` and the seam is crossed smoothly; the output is wrapped
back to (-pi, pi]. ``heading="atan2"`` (the TD3 configs' default) removes the seam
altogether: the actor emits two numbers (x, y) and the heading is atan2(y, x), so no heading
sits in a saturated region (the experiment log measures the difference).

Example::

    spec = ModelSpec(obs="image", image_size=32, num_targets=2)
    actor = make_actor(spec)     # td -> td with "action"
    critic = make_critic(spec)   # td with "state" (StateEncoder) -> "state_action_value"
    value = make_value(spec)     # td -> td with "state_value"
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    NormalParamExtractor,
    TensorDictModule,
    TensorDictModuleBase,
    TensorDictSequential,
)
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, ProbabilisticActor, TanhModule, TanhNormal, ValueOperator

from activeloc.sensors import make_sensor

__all__ = [
    "OBS_KINDS",
    "ENCODERS",
    "ModelSpec",
    "SmallCNN",
    "ResNet34Trunk",
    "ImageStateEncoder",
    "robot_image",
    "make_actor",
    "make_actor_head",
    "make_critic",
    "StateEncoder",
    "state_size",
    "make_sac_actor",
    "make_ppo_actor",
    "make_value",
    "export_deterministic_actor",
    "heading_spec",
    "tanh_spec",
    "WrapHeading",
    "Atan2Heading",
    "wraps_heading",
    "HEADINGS",
    "ACTOR_NETS",
    "TargetSumActorNet",
]

OBS_KINDS = ("image", "multimodal")
ENCODERS = ("small_cnn", "resnet34")
IMAGE_DTYPES = ("uint8", "float32")
HEADINGS = ("tanh", "atan2")
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}  # ModelSpec.activation -> the heads' class
ACTOR_NETS = ("mlp", "target_sum")
RETIRED_FIELDS = ("shared_encoder", "frozen_encoder")  # ModelSpec.from_dict drops them
# What a saved spec without a field means: the 0.1 defaults (every file written since holds
# every field); ModelSpec.from_dict reads a missing field as this.
LEGACY_DEFAULTS = {
    "latent_dim": 128,
    "activation": "tanh",
    "heading_scale": 1.0,
    "heading": "tanh",
    "belief_stats": False,
    "time_feature": False,
    "vector": False,
}


@dataclass(frozen=True)
class ModelSpec:
    """Everything needed to rebuild the networks and their observation (saved in checkpoints).

    The defaults are the recipes' (``recipes/model/*.yaml``; a test holds them equal). A file
    written before a field existed, or by 0.1, whose defaults differed, is read with
    :data:`LEGACY_DEFAULTS` for the fields it lacks (:meth:`from_dict`).
    """

    obs: str = "image"
    encoder: str = "small_cnn"  # image only: "small_cnn" (CPU) or "resnet34" (paper)
    image_size: int = 32  # S of the S x S belief image
    image_dtype: str = "uint8"  # how the env writes the image (uint8 is 4x smaller in replay)
    antialias: bool = True  # antialiased resize of the G x G image (see BeliefImage)
    latent_dim: int = 16  # c of the image encoder's latent l_t (the paper's: 128)
    encoder_hidden: tuple = (256, 256)  # the two hidden layers of the three FC layers
    hidden: tuple = (256, 256)  # actor / critic MLP heads
    activation: str = "relu"  # the heads' hidden activation: "relu" or "tanh"
    heading_scale: float = 2.0  # k of heading = wrap(k pi tanh(u)); 1: the paper's pi tanh(u)
    # TD3 actor's output: "atan2" (two outputs (x, y), heading = atan2(y, x): no seam and no
    # saturation) or "tanh" (wrap(k pi tanh(u)), the paper's with k = 1)
    heading: str = "atan2"
    area_size: float = 20.0  # L: positions are fed as p / L
    sensor: str = "bearing"
    num_targets: int = 2  # the multimodal vector's size depends on it; the image does not
    normalize: bool = True  # multimodal: scale positions and measurements (MultimodalObservation)
    bearing_encoding: str = "cossin"  # multimodal: bearings as (cos, sin) or raw angles
    # + per-target belief mean, std, corr, entropy (6m): in the multimodal vector, or (image)
    # as a ``belief_stats`` input next to the position; an image actor then has a fixed m
    belief_stats: bool = True
    time_feature: bool = True  # + remaining episode time (vector entry, or time_left by p_t)
    # image: a second input channel marking the robot's position (a one-pixel Gaussian drawn
    # by the encoder from robot_position), so the convolutions see it beside the beliefs
    robot_channel: bool = False
    max_steps: int = 50  # the env's episode length: scales the time feature
    # multimodal actor's network: "mlp" (the whole vector into one MLP) or "target_sum" (one MLP
    # shared by the targets scores heading_bins headings per target, the scores are summed over
    # the targets, as greedy-local sums their informations: TargetSumActorNet)
    actor_net: str = "mlp"
    heading_bins: int = 36  # target_sum: K candidate headings 2 pi k / K scored per target
    # image: + the filter's target estimates (``target_estimate``, the argmax cells, m x 2, / L)
    # next to the position, as the authors' image state has them (their ``augment_state``); an
    # image actor then has a fixed m
    estimates: bool = False
    # image: the networks read the multimodal vector (``observation``: position, measurements,
    # estimates, and with belief_stats / time_feature their parts, scaled by ``normalize``)
    # beside the image latent, in place of robot_position / time_left / belief_stats; an image
    # actor then has a fixed m. None: true for the image, false for the multimodal vector
    vector: bool | None = None
    # A world with obstacles or limited sensing (the env's, not a choice): the image gains the
    # obstacle channel and the multimodal vector the detections (2 m) and ``num_rays``
    # range-finder readings, capped at the env's ``max_range``
    world_obs: bool = False
    num_rays: int = 8
    max_range: float | None = None

    def __post_init__(self):
        if self.vector is None:
            object.__setattr__(self, "vector", self.obs == "image")
        object.__setattr__(self, "encoder_hidden", tuple(int(h) for h in self.encoder_hidden))
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

        def fail(name, allowed):
            raise ValueError(f"model.{name} must be {allowed}, got {getattr(self, name)!r}")

        if self.obs not in OBS_KINDS:
            fail("obs", f"one of {list(OBS_KINDS)}")
        if self.encoder not in ENCODERS:
            fail("encoder", f"one of {list(ENCODERS)}")
        if self.image_dtype not in IMAGE_DTYPES:
            fail("image_dtype", f"one of {list(IMAGE_DTYPES)}")
        if self.activation not in ACTIVATIONS:
            fail("activation", f"one of {list(ACTIVATIONS)}")
        for name, low in (("image_size", 8), ("latent_dim", 1), ("num_targets", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                fail(name, f"an integer >= {low}")
        if self.encoder == "resnet34" and self.image_size < 32:
            fail("image_size", "an integer >= 32 for the resnet34 encoder (it downsamples 32x)")
        for name in ("encoder_hidden", "hidden"):
            if not getattr(self, name) or min(getattr(self, name)) < 1:
                fail(name, "a non-empty list of positive layer widths")
        if not math.isfinite(self.area_size) or self.area_size <= 0:
            fail("area_size", "a finite number > 0")
        if not isinstance(self.heading_scale, (int, float)) or not 1 <= self.heading_scale <= 4:
            fail("heading_scale", "a number in [1, 4]")
        for name in (
            "belief_stats",
            "time_feature",
            "robot_channel",
            "estimates",
            "vector",
            "world_obs",
        ):
            if not isinstance(getattr(self, name), bool):
                fail(name, "true or false")
        if self.robot_channel and self.obs != "image":
            fail("robot_channel", "false for obs='multimodal' (it is a channel of the image)")
        if self.estimates and self.obs != "image":
            fail("estimates", "false for obs='multimodal' (its vector holds the estimates)")
        if self.vector and self.obs != "image":
            fail("vector", "false for obs='multimodal' (it is the image networks' option)")
        if self.vector and (self.estimates or self.robot_channel):
            fail("vector", "false with model.estimates or model.robot_channel (the vector holds "
                 "the estimates, and the robot channel reads the raw position)")  # fmt: skip
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int):
            fail("max_steps", "an integer >= 1")
        if self.max_steps < 1:
            fail("max_steps", "an integer >= 1")
        if self.heading not in HEADINGS:
            fail("heading", f"one of {list(HEADINGS)}")
        if self.actor_net not in ACTOR_NETS:
            fail("actor_net", f"one of {list(ACTOR_NETS)}")
        if self.actor_net == "target_sum":
            if self.obs != "multimodal":
                fail("actor_net", "'mlp' for obs='image' (target_sum splits the multimodal vector)")
            if self.heading != "atan2":
                fail("actor_net", "'mlp' with heading='tanh' (target_sum gives an (x, y) heading)")
        if self.world_obs and self.actor_net == "target_sum":
            fail("actor_net", "'mlp' in a world (target_sum has no slot for the range finder)")
        nr = self.num_rays
        if isinstance(nr, bool) or not isinstance(nr, int) or nr < 1:
            fail("num_rays", "an integer >= 1")
        hb = self.heading_bins
        if isinstance(hb, bool) or not isinstance(hb, int) or hb < 4:
            fail("heading_bins", "an integer >= 4")

    @property
    def obs_keys(self) -> list[str]:
        """The tensordict keys the actor reads (the critic reads these plus ``action``)."""
        if self.obs == "multimodal":
            return ["observation"]
        if self.vector:
            return ["belief_image", "observation"]
        return [
            "belief_image",
            "robot_position",
            *(["time_left"] if self.time_feature else []),
            *(["belief_stats"] if self.belief_stats else []),
            *(["target_estimate"] if self.estimates else []),
        ]

    def observation_kwargs(self) -> dict:
        """The observation options of :func:`~activeloc.transforms.make_env` (and
        :func:`~activeloc.transforms.observation_transforms`) this model was built for."""
        return dict(
            image_size=self.image_size,
            image_dtype=self.image_dtype,
            antialias=self.antialias,
            normalize=self.normalize,
            bearing_encoding=self.bearing_encoding,
            belief_stats=self.belief_stats,
            time_feature=self.time_feature,
            vector=self.vector,
            world_obs=self.world_obs,
            num_rays=self.num_rays,
        )

    @property
    def any_num_targets(self) -> bool:
        """Whether the actor runs for any ``num_targets``: the image actor without
        ``belief_stats``, ``estimates`` and ``vector`` (its input has one size for any m) and
        the target-sum one (it reads m from the vector's width)."""
        fixed_image = self.belief_stats or self.estimates or self.vector
        return (self.obs == "image" and not fixed_image) or self.actor_net == "target_sum"

    def target_blocks(self) -> tuple[int, ...]:
        """Widths of the multimodal vector's per-target blocks, in order, each block holding
        every target's values one target after another: measurement (2 with (cos, sin)
        bearings, else 1), estimate (2), and with ``belief_stats`` the 6 statistics
        (:class:`~activeloc.transforms.MultimodalObservation`)."""
        # A periodic measurement (an angle) is fed as (cos, sin) with the cossin encoding.
        periodic = make_sensor(self.sensor).periodic
        meas = 2 if (periodic and self.bearing_encoding == "cossin") else 1
        return (meas, 2, 6) if self.belief_stats else (meas, 2)

    def observation_size(self) -> int:
        """Width D of the multimodal vector: the robot position (2), the per-target blocks
        (:meth:`target_blocks`, m values each), in a world (``world_obs``) the detections
        (2 m) and range finder (``num_rays``), and 1 with ``time_feature``."""
        world = 2 * self.num_targets + self.num_rays if self.world_obs else 0
        return 2 + sum(self.target_blocks()) * self.num_targets + world + int(self.time_feature)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["encoder_hidden"], d["hidden"] = list(self.encoder_hidden), list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelSpec:
        known = {f.name for f in fields(cls)}
        # Fields of 0.1 files that no longer shape the actor: how TD3 trained the image encoder
        # (each network its own, or one shared; kept frozen). The actor is built the same.
        d = {k: v for k, v in d.items() if k not in RETIRED_FIELDS}
        d = {**{k: v for k, v in LEGACY_DEFAULTS.items() if k in known}, **d}
        unknown = set(d) - known
        if unknown:
            raise ValueError(
                f"unknown model spec field(s) {sorted(unknown)}; known: {sorted(known)}"
            )
        return cls(**d)


def heading_spec(device=None) -> Bounded:
    """The env's action spec, unbatched: one heading in [-pi, pi]."""
    return Bounded(-math.pi, math.pi, shape=(1,), device=device)


def tanh_spec(spec: ModelSpec, device=None) -> Bounded:
    """Range of the actor's tanh before wrapping, [-k pi, k pi]; also the noise clamp range.

    With ``heading="atan2"`` the heading is in (-pi, pi] and only the noise clamp is left:
    [-2 pi, 2 pi], wide enough never to bind for the noise scales used, then wrapped.
    """
    k = float(spec.heading_scale) if spec.heading == "tanh" else 2.0
    return Bounded(-k * math.pi, k * math.pi, shape=(1,), device=device)


class WrapHeading(nn.Module):
    """``action`` -> wrapped to (-pi, pi]; the gradient passes through unchanged."""

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        from activeloc.sensors import wrap_angle

        return wrap_angle(action)


class Atan2Heading(nn.Module):
    """(*B, 2) unnormalized (x, y) -> heading atan2(y, x) (*B, 1) in [-pi, pi]."""

    def forward(self, xy: torch.Tensor) -> torch.Tensor:
        return torch.atan2(xy[..., 1:], xy[..., :1])


def wraps_heading(spec: ModelSpec) -> bool:
    """Whether actions past +-pi are wrapped back: k > 1, or noise on an atan2 heading."""
    return spec.heading == "atan2" or spec.heading_scale > 1


def _flat_images(image: torch.Tensor) -> tuple[torch.Tensor, torch.Size]:
    """(*B, 1, S, S) uint8 or float -> (N, 1, S, S) float in [0, 1], plus *B."""
    lead = image.shape[:-3]
    x = image.reshape(-1, *image.shape[-3:])
    if not x.dtype.is_floating_point:
        x = x.float().div_(255.0)
    return x, lead


def robot_image(position: torch.Tensor, area_size: float, size: int) -> torch.Tensor:
    """(N, 2) world positions -> (N, 1, S, S): a Gaussian of one pixel's standard deviation
    around each position, 1 at its centre, laid out as the belief image (row = y, column = x,
    row 0 at y = 0; pixel centres at ``(i + 0.5) L / S``)."""
    centres = (torch.arange(size, device=position.device, dtype=position.dtype) + 0.5) / size
    offset = (centres - (position / area_size).unsqueeze(-1)) * size  # (N, 2, S), in pixels
    g = torch.exp(-0.5 * offset.square())
    return (g[:, 1, :, None] * g[:, 0, None, :]).unsqueeze(-3)  # (N, 1, S(y), S(x))


class SmallCNN(nn.Module):
    """Three stride-2 3x3 convolutions: (N, C, S, S) -> (N, 32 * ceil(S / 8)^2) features.

    Cheap enough for a 2-core CPU at S = 32..64, where ResNet-34 is not. (Channels-last weights
    made these convolutions ~15% faster on a CPU, but TorchRL's Ray weight synchronization
    needs contiguous tensors, so the weights keep the usual layout.)
    """

    def __init__(self, image_size: int, channels=(16, 32, 32), in_channels: int = 1):
        super().__init__()
        layers, c_in, s = [], in_channels, image_size
        for c in channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.ReLU()]
            c_in, s = c, (s + 1) // 2
        self.net = nn.Sequential(*layers, nn.Flatten())
        self.out_features = c_in * s * s

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ResNet34Trunk(nn.Module):
    """torchvision ResNet-34, random init, ``in_channels`` inputs, classifier removed -> (N, 512).

    Batch norm is replaced by group norm: TorchRL's TD3 loss evaluates the twin critics with
    ``vmap`` over stacked parameters, where batch norm's in-place running statistics cannot be
    updated, and batch statistics of replay samples drift as the buffer fills anyway.
    """

    def __init__(self, groups: int = 32, in_channels: int = 1):
        super().__init__()
        from torchvision.models import resnet34

        net = resnet34(weights=None, norm_layer=lambda c: nn.GroupNorm(min(groups, c), c))
        net.conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        net.fc = nn.Identity()
        self.net = net
        self.out_features = 512

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ImageStateEncoder(nn.Module):
    """(image (*B, 1, S, S), position (*B, 2)) -> state (*B, 2 + c): the paper's (p_t, l_t).

    With ``spec.time_feature`` a third input, ``time_left`` (*B, 1), sits next to the position:
    (*B, 3 + c); with ``spec.belief_stats`` the next, ``belief_stats`` (*B, 6m), too; with
    ``spec.estimates`` the last, ``target_estimate`` (*B, m, 2), fed flattened as q / L. With
    ``spec.vector`` the second input is the multimodal vector ``observation`` (*B, D) instead,
    and the state is (vector, latent): (*B, D + c). With
    ``spec.robot_channel`` the trunk reads (image, :func:`robot_image`) as two channels: the
    position then also reaches the convolutions, in the beliefs' own frame.
    """

    def __init__(self, spec: ModelSpec):
        super().__init__()
        c = 1 + int(spec.robot_channel) + int(spec.world_obs)  # + the obstacle channel
        if spec.encoder == "resnet34":
            self.trunk = ResNet34Trunk(in_channels=c)
        else:
            self.trunk = SmallCNN(spec.image_size, in_channels=c)
        self.robot_channel = spec.robot_channel
        # The paper's three fully connected layers to the latent; the final LayerNorm + tanh
        # keeps the latent on a fixed scale next to p / L in [0, 1] (as in DrQ / SAC-AE).
        self.fc = nn.Sequential(
            MLP(
                in_features=self.trunk.out_features,
                out_features=spec.latent_dim,
                num_cells=list(spec.encoder_hidden),
                activation_class=nn.ReLU,
            ),
            nn.LayerNorm(spec.latent_dim),
            nn.Tanh(),
        )
        self.area_size = spec.area_size
        self.estimates, self.vector = spec.estimates, spec.vector
        self.out_features = state_size(spec)

    def forward(self, image: torch.Tensor, position: torch.Tensor, *extra) -> torch.Tensor:
        """``extra``: ``time_left``, ``belief_stats`` and / or ``target_estimate``, as
        ``spec.obs_keys`` lists them."""
        if self.estimates:
            *extra, est = extra
            extra = (*extra, est.flatten(-2) / self.area_size)
        x, lead = _flat_images(image)
        if self.robot_channel:
            spot = robot_image(position.reshape(-1, 2), self.area_size, x.shape[-1])
            x = torch.cat((x, spot), -3)
        latent = self.fc(self.trunk(x)).reshape(*lead, -1)  # (*B, c)
        if self.vector:  # ``position`` is the multimodal vector, already scaled
            return torch.cat((position, latent), -1)
        return torch.cat((position / self.area_size, *extra, latent), -1)


def _action_features(action: torch.Tensor) -> torch.Tensor:
    """Heading (*B, 1) -> (cos, sin) (*B, 2): headings pi and -pi are the same move."""
    return torch.cat((torch.cos(action), torch.sin(action)), -1)


class ImageActorNet(nn.Module):
    def __init__(self, spec: ModelSpec, out_features: int = 1):
        super().__init__()
        self.encoder = ImageStateEncoder(spec)
        self.head = MLP(
            in_features=self.encoder.out_features,
            out_features=out_features,
            num_cells=list(spec.hidden),
            activation_class=ACTIVATIONS[spec.activation],
        )

    def forward(self, image, position, *extra):
        return self.head(self.encoder(image, position, *extra))  # (*B, 1), pre-tanh


class VectorActorNet(nn.Module):
    def __init__(self, spec: ModelSpec, out_features: int = 1):
        super().__init__()
        self.head = MLP(
            in_features=spec.observation_size(),
            out_features=out_features,
            num_cells=list(spec.hidden),
            activation_class=ACTIVATIONS[spec.activation],
        )

    def forward(self, observation):
        return self.head(observation)


class TargetSumActorNet(nn.Module):
    """Multimodal actor in greedy-local's form: per-target heading scores, summed over targets.

    Greedy-local moves along the candidate heading with the largest sum over the targets of
    each target's expected information. This net keeps that structure and learns the terms: one
    MLP (widths ``spec.hidden``), shared by every target, reads a target's part of the vector
    (its measurement, estimate and, with ``belief_stats``, belief statistics, plus the estimate
    and belief mean relative to the robot) next to the robot's position (and the remaining time)
    and scores ``K = spec.heading_bins`` headings ``theta_k = 2 pi k / K``. The scores are summed
    over the targets and the output is the softmax-weighted mean of ``(cos theta_k, sin
    theta_k)``: the (x, y) pair whose atan2 is the heading (:class:`Atan2Heading`), so the
    heading moves smoothly between bins.

    The sum does not depend on the targets' order, and the number of targets is read from the
    vector's width, so the same weights run for any ``num_targets``.
    """

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.blocks = spec.target_blocks()  # measurement, estimate, [stats]
        self.belief_stats = spec.belief_stats
        self.time_width = int(spec.time_feature)
        self.per_target = sum(self.blocks)
        # target features: measurement, estimate, estimate - robot, [stats, mean - robot];
        # context: robot position, [time]
        width = self.per_target + 2 + (2 if spec.belief_stats else 0) + 2 + self.time_width
        self.score = MLP(
            in_features=width,
            out_features=spec.heading_bins,
            num_cells=list(spec.hidden),
            activation_class=ACTIVATIONS[spec.activation],
        )
        angles = 2 * math.pi * torch.arange(spec.heading_bins) / spec.heading_bins
        self.register_buffer("directions", torch.stack((angles.cos(), angles.sin()), -1))

    def num_targets(self, width: int) -> int:
        """m from the vector's width D = 2 + per_target m + time (ValueError if it does not fit)."""
        m, rest = divmod(width - 2 - self.time_width, self.per_target)
        if m < 1 or rest:
            raise ValueError(
                f"observation width {width} is not 2 + {self.per_target} m"
                f"{' + 1' if self.time_width else ''} for any number of targets m >= 1"
            )
        return m

    def forward(self, observation):
        m = self.num_targets(observation.shape[-1])
        pos = observation[..., :2]
        at = 2
        parts = []
        for width in self.blocks:
            parts.append(observation[..., at : at + width * m].unflatten(-1, (m, width)))
            at += width * m
        robot = pos.unsqueeze(-2)  # (*B, 1, 2)
        parts.insert(2, parts[1] - robot)  # estimate - robot
        if self.belief_stats:
            parts.append(parts[-1][..., :2] - robot)  # belief mean - robot
        context = [pos, observation[..., at:]] if self.time_width else [pos]
        context = torch.cat(context, -1).unsqueeze(-2).expand(*pos.shape[:-1], m, -1)
        scores = self.score(torch.cat((*parts, context), -1)).sum(-2)  # (*B, K)
        return torch.softmax(scores, -1) @ self.directions  # (*B, 2)


class CriticNet(nn.Module):
    """Q(state, heading) (*B, 1): an MLP on the state and the heading as (cos a, sin a).

    The state is the multimodal ``observation`` (*B, D) or, for the image networks, the shared
    encoder's output ``state`` (*B, ``state_size(spec)``), which :class:`StateEncoder` writes.
    """

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.head = MLP(
            in_features=state_size(spec) + 2,
            out_features=1,
            num_cells=list(spec.hidden),
            activation_class=ACTIVATIONS[spec.activation],
        )

    def forward(self, state, action):
        return self.head(torch.cat((state, _action_features(action)), -1))


def _heading_modules(spec: ModelSpec, device=None) -> list:
    """The actor's last steps, ``param`` -> ``action``: atan2, or the tanh (and its wrap)."""
    if spec.heading == "atan2":
        return [TensorDictModule(Atan2Heading(), in_keys=["param"], out_keys=["action"])]
    parts = [TanhModule(in_keys=["param"], out_keys=["action"], spec=tanh_spec(spec, device))]
    if spec.heading_scale > 1:
        parts.append(TensorDictModule(WrapHeading(), in_keys=["action"], out_keys=["action"]))
    return parts


def make_actor(spec: ModelSpec, device=None) -> TensorDictSequential:
    """Deterministic actor ``td -> td`` writing ``action`` (*B, 1) in [-pi, pi].

    ``spec.heading="tanh"``: wrap(k pi tanh(net(obs))); ``"atan2"``: the net has two outputs
    (x, y) and the heading is atan2(y, x).
    """
    n_out = 2 if spec.heading == "atan2" else 1
    if spec.actor_net == "target_sum":
        net = TargetSumActorNet(spec)
    elif spec.obs == "image":
        net = ImageActorNet(spec, n_out)
    else:
        net = VectorActorNet(spec, n_out)
    module = TensorDictModule(net.to(device), in_keys=spec.obs_keys, out_keys=["param"])
    return TensorDictSequential(module, *_heading_modules(spec, device))


def state_size(spec: ModelSpec) -> int:
    """Width of the state the actor's and critic's heads read: the multimodal vector, or the
    image encoder's (position or vector, extras, latent)."""
    if spec.obs == "multimodal":
        return spec.observation_size()
    if spec.vector:
        beside = spec.observation_size()
    else:
        stats = 6 * spec.num_targets if spec.belief_stats else 0
        est = 2 * spec.num_targets if spec.estimates else 0
        beside = 2 + int(spec.time_feature) + stats + est
    return beside + spec.latent_dim


class StateEncoder(TensorDictModuleBase):
    """The image actor's encoder as a step of the TD3 update (DrQ-v2's scheme): one encoder
    for the actor and both critics, trained by the critic loss.

    Writes ``state`` (the observations' features, with their graph, so the critic loss's
    gradient reaches the encoder) and ``("next", "state")`` (the next observations', without
    gradient: the target is computed from the online encoder, as in DrQ-v2). The TD3 loss's
    networks then read ``state``: :func:`make_actor_head` and :func:`make_critic`. The encoder
    is the deployed actor's own module (:func:`make_actor`), so training it trains that actor.
    """

    def __init__(self, actor: TensorDictSequential, spec: ModelSpec):
        super().__init__()
        self.encoder = actor[0].module.encoder
        self.obs_keys = list(spec.obs_keys)
        self.in_keys = [*self.obs_keys, *(("next", k) for k in self.obs_keys)]
        self.out_keys = ["state", ("next", "state")]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("state", self.encoder(*(td.get(k) for k in self.obs_keys)))
        with torch.no_grad():
            td.set(("next", "state"), self.encoder(*(td.get(("next", k)) for k in self.obs_keys)))
        return td


def make_actor_head(spec: ModelSpec, actor: TensorDictSequential) -> TensorDictSequential:
    """The image actor minus its encoder, ``state`` -> ``action``: the actor that the TD3 loss
    trains on :class:`StateEncoder`'s features (the same head module and parameters as
    ``actor``'s, so the deployed actor learns with it)."""
    head = actor[0].module.head
    device = next(head.parameters()).device
    module = TensorDictModule(head, in_keys=["state"], out_keys=["param"])
    return TensorDictSequential(module, *_heading_modules(spec, device))


def make_critic(spec: ModelSpec, device=None) -> ValueOperator:
    """One critic ``td -> td`` writing ``state_action_value`` (*B, 1); TD3Loss makes the twin.

    Multimodal: Q(observation, action). Image: Q(state, action) on the shared encoder's
    ``state`` (:class:`StateEncoder`), so the twin critics and the actor read one encoder.
    """
    state_key = "observation" if spec.obs == "multimodal" else "state"
    return ValueOperator(CriticNet(spec).to(device), in_keys=[state_key, "action"])


class _Chain(nn.Sequential):
    """``nn.Sequential`` whose first module takes several inputs (the image net takes two)."""

    def forward(self, *inputs):
        x = self[0](*inputs)
        for module in self[1:]:
            x = module(x)
        return x


def make_sac_actor(spec: ModelSpec, device=None, return_log_prob=False) -> ProbabilisticActor:
    """Stochastic SAC actor: heading ~ TanhNormal(loc, scale) on [-k pi, k pi], ``action`` (*B, 1).

    The network is :func:`make_actor`'s with a second output (the scale), so its deterministic
    action ``k pi tanh(loc)`` is exactly such an actor's and :func:`export_deterministic_actor`
    exports it.
    The heading is not wrapped here (SACLoss needs the distribution's own support); the env and
    the critic's (cos, sin) features treat a heading past pi as the same move.
    ``return_log_prob=True`` also writes ``action_log_prob`` (what PPO's ratio needs).
    """
    if spec.heading != "tanh":
        raise ValueError(
            f"model.heading must be 'tanh' for the TanhNormal actor, got {spec.heading!r}"
        )
    net = ImageActorNet(spec, 2) if spec.obs == "image" else VectorActorNet(spec, 2)
    module = TensorDictModule(
        _Chain(net, NormalParamExtractor()).to(device),
        in_keys=spec.obs_keys,
        out_keys=["loc", "scale"],
    )
    bounds = tanh_spec(spec, device)
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        out_keys=["action"],
        spec=bounds,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": bounds.space.low, "high": bounds.space.high},
        return_log_prob=return_log_prob,
    )


def make_ppo_actor(spec: ModelSpec, device=None) -> ProbabilisticActor:
    """The PPO actor: :func:`make_sac_actor`'s TanhNormal heading, writing ``action_log_prob``.

    Same network and layout as the SAC actor, so :func:`export_deterministic_actor` exports its
    deterministic policy ``k pi tanh(loc)`` as a :func:`make_actor` network for checkpoints and
    evaluation.
    """
    return make_sac_actor(spec, device, return_log_prob=True)


class ImageValueNet(nn.Module):
    """(image, position) -> V(s) (*B, 1): its own :class:`ImageStateEncoder` and an MLP head."""

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.encoder = ImageStateEncoder(spec)
        self.head = MLP(
            in_features=self.encoder.out_features,
            out_features=1,
            num_cells=list(spec.hidden),
            activation_class=ACTIVATIONS[spec.activation],
        )

    def forward(self, image, position, *extra):
        return self.head(self.encoder(image, position, *extra))


class VectorValueNet(nn.Module):
    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.head = MLP(
            in_features=spec.observation_size(),
            out_features=1,
            num_cells=list(spec.hidden),
            activation_class=ACTIVATIONS[spec.activation],
        )

    def forward(self, observation):
        return self.head(observation)


def make_value(spec: ModelSpec, device=None) -> ValueOperator:
    """State-value net ``td -> td`` writing ``state_value`` (*B, 1), for PPO's critic and GAE.

    It reads what the actor reads (no action) and has its own encoder: the actor's and the value's
    gradients never mix, and the actor exports alone.
    """
    net = ImageValueNet(spec) if spec.obs == "image" else VectorValueNet(spec)
    return ValueOperator(net.to(device), in_keys=list(spec.obs_keys))


def export_deterministic_actor(spec: ModelSpec, stochastic_actor: ProbabilisticActor):
    """A TanhNormal actor's deterministic policy as a :func:`make_actor` network (a copy).

    Works for the SAC and PPO actors (:func:`make_sac_actor`, :func:`make_ppo_actor`).

    ``TanhNormal``'s deterministic sample is ``k pi tanh(loc)``; ``loc`` is the first of the two
    outputs, so the last layer's first row gives the deterministic actor that checkpoints,
    :func:`~activeloc.checkpoint.load_actor` and ``activeloc.evaluate`` read unchanged.
    """
    src = next(
        m for m in stochastic_actor.modules() if isinstance(m, (ImageActorNet, VectorActorNet))
    )
    device = next(src.parameters()).device
    det = make_actor(spec, device)
    dst = next(m for m in det.modules() if isinstance(m, (ImageActorNet, VectorActorNet)))
    target = dst.state_dict()
    state = {
        k: v[:1].clone() if v.shape != target[k].shape else v.detach().clone()
        for k, v in src.state_dict().items()
    }
    dst.load_state_dict(state)
    return det
