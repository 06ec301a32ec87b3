"""Shared parts of the planners: env settings, candidate headings, the visited-path memory.

A planner is a TorchRL policy: ``planner(td)`` reads its ``in_keys`` from the env tensordict of
batch shape ``*B`` and writes ``action`` (*B, 1), a heading in [-pi, pi). It only adds that key;
the input tensors are never modified. Everything runs on the tensordict's device.

Worlds with obstacles (:mod:`activeloc.world`): the planners read each env's discs from the
tensordict's ``obstacles`` and move their candidates as the env moves the robot
(:func:`activeloc.world.move_robot_blocked`). A heading whose step a disc cuts short (the robot
would stop more than ``1e-3 step_size`` short of where the walls alone let it go) is *blocked*
and never taken, unless every candidate heading is blocked; then the least blocked ones (the
smallest shortfall) are the only ones allowed (:meth:`Planner.allowed`). Without a world (no
``obstacles`` key, ``PlannerSettings.world`` False) every planner runs as it always did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from activeloc import world as W
from activeloc.dynamics import TARGET_MOTIONS, move_robot
from activeloc.env import EnvParams
from activeloc.sensors import SensorModel, make_sensor

__all__ = [
    "PlannerSettings",
    "Planner",
    "PathMemory",
    "env_params",
    "env_is_world",
    "candidate_headings",
    "BLOCKED_TOLERANCE",
]


def env_params(env) -> EnvParams:
    """The :class:`EnvParams` of an env, of a ``TransformedEnv`` around one, or passed through."""
    while not isinstance(env, EnvParams):
        if hasattr(env, "params") and isinstance(env.params, EnvParams):
            env = env.params
        elif hasattr(env, "base_env"):
            env = env.base_env
        else:
            raise TypeError(
                "env must be an ActiveLocalizationEnv, a TransformedEnv around one, or an "
                f"EnvParams; got {type(env).__name__}"
            )
    return env


# A candidate step that ends more than this fraction of a step short of where the walls alone
# would let it go was cut short by a disc (the env stops 1e-4 before a disc's boundary).
BLOCKED_TOLERANCE = 1e-3


def env_is_world(env) -> bool:
    """Whether an env (or a ``TransformedEnv`` around one) is a world with obstacles or limited
    sensing; for an :class:`EnvParams`, whether its fields make one (fixed obstacles given to the
    env are not in its params; their tensordicts still carry ``obstacles``)."""
    while not isinstance(env, EnvParams):
        if isinstance(getattr(env, "world", None), bool):
            return env.world
        if hasattr(env, "base_env"):
            env = env.base_env
        elif hasattr(env, "params") and isinstance(env.params, EnvParams):
            env = env.params
        else:
            return False
    return env.world


def candidate_headings(num_headings: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """``K`` evenly spaced headings ``-pi + 2 pi k / K`` in [-pi, pi) -> (K,)."""
    if isinstance(num_headings, bool) or not isinstance(num_headings, int) or num_headings < 1:
        raise ValueError(f"num_headings must be an integer >= 1, got {num_headings!r}")
    k = torch.arange(num_headings, device=device, dtype=torch.float64)
    return (-math.pi + 2.0 * math.pi * k / num_headings).to(dtype)


@dataclass(frozen=True)
class PlannerSettings:
    """What a planner needs to know about the env it plans for."""

    sensor: SensorModel
    noise_std: float
    area_size: float
    grid_size: int
    step_size: float
    max_steps: int
    clamp_robot: bool
    measure_at_reset: bool
    motion_std: float  # per-step std of each target coordinate (0 for static targets)
    # Worlds (activeloc.world): the env's sensing fields, and whether it is a world at all.
    world: bool = False
    max_range: float | None = None
    fov: float | None = None
    line_of_sight: bool = False
    detection_prob: float = 1.0
    detection_decay: float | None = None

    @property
    def sensing(self) -> W.SensingParams:
        """The env's sensing model (:class:`activeloc.world.SensingParams`)."""
        return W.SensingParams(
            self.max_range, self.fov, self.line_of_sight, self.detection_prob, self.detection_decay
        )

    @property
    def limited_sensing(self) -> bool:
        """Whether a target can go unseen (see :attr:`activeloc.env.EnvParams.limited_sensing`)."""
        return self.sensing.limited

    @classmethod
    def from_env(cls, env) -> PlannerSettings:
        p = env_params(env)
        motion = TARGET_MOTIONS[p.target_motion]
        motion = motion(p.target_motion_variance) if p.target_motion == "brownian" else motion()
        return cls(
            sensor=make_sensor(p.sensor),
            noise_std=p.sigma,
            area_size=p.area_size,
            grid_size=p.grid_size,
            step_size=p.step_size,
            max_steps=p.max_steps,
            clamp_robot=p.clamp_robot,
            measure_at_reset=p.measure_at_reset,
            motion_std=motion.step_std,
            world=env_is_world(env),
            max_range=p.max_range,
            fov=p.fov,
            line_of_sight=p.line_of_sight,
            detection_prob=p.detection_prob,
            detection_decay=p.detection_decay,
        )

    def move(
        self, robot: torch.Tensor, heading: torch.Tensor, discs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The env's robot step: robot (*B, 2), heading (*B,) -> (*B, 2); with ``discs``
        (broadcastable to (*B, K, 3)) the step stops at the first disc, as in a world."""
        walls = self.area_size if self.clamp_robot else None
        if discs is None:
            return move_robot(robot, heading, self.step_size, walls)
        return W.move_robot_blocked(robot, heading, self.step_size, discs, walls)


class Planner(TensorDictModuleBase):
    """Base policy: subclasses implement ``plan(td) -> heading (*B,)``; ``forward`` writes it."""

    in_keys = ["robot_position"]
    out_keys = ["action"]

    def __init__(self, env, num_headings: int = 36):
        super().__init__()
        self.settings = PlannerSettings.from_env(env)
        self.num_headings = num_headings
        candidate_headings(num_headings)  # validates

    def headings(self, device) -> torch.Tensor:
        return candidate_headings(self.num_headings, device=device)  # (K,)

    def world_keys(self) -> list[str]:
        """The extra keys read in a world (subclasses add theirs)."""
        return ["obstacles"] if self.settings.world else []

    def discs(self, td: TensorDictBase) -> torch.Tensor | None:
        """The obstacles (*B, K, 3) of the tensordict's envs; None outside a world (the planner
        then plans as it always did). A world env's planner handed a tensordict without
        ``obstacles`` plans with no discs but with the env's sensing."""
        discs = td.get("obstacles", None)
        if discs is None and self.settings.world:
            robot = td.get("robot_position")
            discs = robot.new_zeros(*robot.shape[:-1], 0, 3)
        return discs

    def candidates(
        self, robot: torch.Tensor, headings: torch.Tensor, discs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Next positions for every heading: robot (*B, 2), headings (K,) or (*B, K) -> (*B, K,
        2); ``discs`` (*B, D, 3) stop the steps as the env does."""
        r = robot.unsqueeze(-2).expand(*robot.shape[:-1], headings.shape[-1], 2)
        d = None if discs is None else discs.unsqueeze(-3)
        return self.settings.move(r, headings.expand(r.shape[:-1]), d)

    def shortfall(
        self, robot: torch.Tensor, headings: torch.Tensor, cand: torch.Tensor
    ) -> torch.Tensor:
        """How much shorter each candidate step ``cand`` (*B, K, 2) is than the step the walls
        alone allow from ``robot`` (*B, 2) along ``headings`` (K,) or (*B, K) -> (*B, K)."""
        free = self.candidates(robot, headings)
        r = robot.unsqueeze(-2)
        return (free - r).norm(dim=-1) - (cand - r).norm(dim=-1)

    def blocked(self, shortfall: torch.Tensor) -> torch.Tensor:
        """Whether a disc cuts each step short, given :meth:`shortfall` -> bool, same shape."""
        return shortfall > BLOCKED_TOLERANCE * self.settings.step_size

    def allowed(self, shortfall: torch.Tensor) -> torch.Tensor:
        """The headings that may be taken given :meth:`shortfall` (*B, K) -> (*B, K) bool: the
        unblocked ones, or where every heading is blocked, the least blocked ones."""
        free = ~self.blocked(shortfall)
        least = shortfall <= shortfall.amin(-1, keepdim=True) + (
            BLOCKED_TOLERANCE * self.settings.step_size
        )
        return torch.where(free.any(-1, keepdim=True), free, least)

    def plan(self, td: TensorDictBase) -> torch.Tensor:
        raise NotImplementedError

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        heading = self.plan(td)  # (*B,)
        return td.set("action", heading.to(torch.float32).unsqueeze(-1))

    def extra_repr(self) -> str:
        s = self.settings
        return f"sensor={s.sensor.name}, num_headings={self.num_headings}"


class PathMemory:
    """The measurement positions of the running episode of every env, kept by the planner.

    The env tensordict holds only the current position, so a planner that needs the whole path
    writes ``robot_position`` into row ``episode_step`` of a (N, T + 1, 2) buffer (N = prod(*B)).
    Writing by step index makes the memory correct under partial resets (rows whose
    ``episode_step`` is 0 start over, the others are untouched) and idempotent when the planner is
    called twice on the same tensordict; entries above the current step are masked out, so they
    never need clearing. A change of batch shape or device starts a fresh buffer.
    """

    def __init__(self, max_steps: int, measure_at_reset: bool):
        self.length = max_steps + 1
        self.measure_at_reset = measure_at_reset
        self.buffer: torch.Tensor | None = None  # (N, T + 1, 2)
        self.detections: torch.Tensor | None = None  # (N, T + 1, m) bool, in worlds

    def record(self, robot: torch.Tensor, step: torch.Tensor, detected: torch.Tensor | None = None):
        """Store robot (*B, 2) at step (*B, 1); return the path (*B, T+1, 2) and mask (*B, T+1).

        With ``detected`` (*B, m) (a world's ``detected``: which targets the measurement at this
        position saw) the flags are stored beside the position, and the mask is per target,
        (*B, T+1, m): a measurement counts for the targets it detected.
        """
        batch = robot.shape[:-1]
        flat = robot.reshape(-1, 2)
        n = flat.shape[0]
        if (
            self.buffer is None
            or self.buffer.shape[0] != n
            or self.buffer.device != robot.device
            or self.buffer.dtype != robot.dtype
        ):
            self.buffer = torch.zeros(n, self.length, 2, device=robot.device, dtype=robot.dtype)
            self.detections = None
        # The env truncates at max_steps, so the clamp only guards against foreign step counters.
        idx = step.reshape(n).long().clamp(0, self.length - 1)
        rows = torch.arange(n, device=robot.device)
        self.buffer[rows, idx] = flat
        t = torch.arange(self.length, device=robot.device)
        mask = t <= idx.unsqueeze(-1)  # (N, T + 1)
        if not self.measure_at_reset:
            mask = mask & (t > 0)
        path = self.buffer.reshape(*batch, self.length, 2)
        if detected is None:
            return path, mask.reshape(*batch, self.length)
        det = detected.reshape(n, -1)
        if self.detections is None or self.detections.shape[-1] != det.shape[-1]:
            self.detections = torch.zeros(
                n, self.length, det.shape[-1], dtype=torch.bool, device=robot.device
            )
        self.detections[rows, idx] = det.bool()
        mask = mask.unsqueeze(-1) & self.detections  # (N, T + 1, m)
        return path, mask.reshape(*batch, self.length, det.shape[-1])
