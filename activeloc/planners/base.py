"""Shared parts of the planners: env settings, candidate headings, the visited-path memory.

A planner is a TorchRL policy: ``planner(td)`` reads its ``in_keys`` from the env tensordict of
batch shape ``*B`` and writes ``action`` (*B, 1), a heading in [-pi, pi). It only adds that key;
the input tensors are never modified. Everything runs on the tensordict's device.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from activeloc.dynamics import TARGET_MOTIONS, move_robot
from activeloc.env import EnvParams
from activeloc.sensors import SensorModel, make_sensor

__all__ = ["PlannerSettings", "Planner", "PathMemory", "env_params", "candidate_headings"]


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
        )

    def move(self, robot: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
        """The env's robot step: robot (*B, 2), heading (*B,) -> (*B, 2)."""
        return move_robot(
            robot, heading, self.step_size, self.area_size if self.clamp_robot else None
        )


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

    def candidates(self, robot: torch.Tensor, headings: torch.Tensor) -> torch.Tensor:
        """Next positions for every heading: robot (*B, 2), headings (K,) -> (*B, K, 2)."""
        r = robot.unsqueeze(-2).expand(*robot.shape[:-1], headings.shape[0], 2)
        return self.settings.move(r, headings.expand(r.shape[:-1]))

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

    def record(self, robot: torch.Tensor, step: torch.Tensor):
        """Store robot (*B, 2) at step (*B, 1); return the path (*B, T+1, 2) and mask (*B, T+1)."""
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
        # The env truncates at max_steps, so the clamp only guards against foreign step counters.
        idx = step.reshape(n).long().clamp(0, self.length - 1)
        self.buffer[torch.arange(n, device=robot.device), idx] = flat
        t = torch.arange(self.length, device=robot.device)
        mask = t <= idx.unsqueeze(-1)  # (N, T + 1)
        if not self.measure_at_reset:
            mask = mask & (t > 0)
        return self.buffer.reshape(*batch, self.length, 2), mask.reshape(*batch, self.length)
