"""``ActiveLocalizationEnv``: a batched TorchRL env over exact Bayesian histogram filters.

The env is a thin shell: the math lives in :mod:`activeloc.sensors`, :mod:`activeloc.belief` and
:mod:`activeloc.dynamics`; ``self`` holds the frozen parameters, the specs and the RNG, and every
changing quantity lives in the tensordict.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from activeloc import belief as B
from activeloc import world as W
from activeloc.buffers import BufferPool
from activeloc.dynamics import (
    START_INITS,
    TARGET_INITS,
    TARGET_MOTIONS,
    BrownianTargets,
    move_robot,
    sample_start,
    sample_targets,
)
from activeloc.rewards import REWARDS, RewardInputs, make_reward
from activeloc.sensors import SENSORS, make_sensor, wrap_angle

__all__ = [
    "EnvParams",
    "ActiveLocalizationEnv",
    "belief_nbytes",
    "AUTHORS_CONVENTIONS",
    "AUTHORS_MOVING_CONVENTIONS",
]

ESTIMATORS = ("argmax", "mean", "corner")
ERROR_REFERENCES = ("current", "initial")
# The authors' code differs from the design in three places; these keywords reproduce it so the
# paper's rows can be compared like for like.
AUTHORS_CONVENTIONS = {"estimator": "corner", "measure_at_reset": False, "clamp_robot": False}
# With moving targets, two more: their Brownian step has std 0.1 (util/brownian.py's default
# delta, which reproduces the paper's Table II; the released env passes 0.25, likely changed
# later), and their eval.py measures every error against the positions read at reset.
AUTHORS_MOVING_CONVENTIONS = {"target_motion_variance": 0.01, "error_reference": "initial"}
# Draws of a target or start position before the free space counts as too small.
_FREE_SPACE_TRIES = 100
# Bytes one env-step may hold per belief cell: the input and output beliefs plus one plane of
# temporaries; used to refuse grids that cannot fit before anything is allocated.
_WORKING_COPIES = 3


@dataclass(frozen=True)
class EnvParams:
    """Every setting of the problem; validated once, never changed (design card defaults)."""

    num_targets: int = 4
    sensor: str = "bearing"
    area_size: float = 20.0
    grid_size: int = 200
    step_size: float = 0.5
    max_steps: int = 50
    noise_std: float | None = None  # None: the sensor's default (0.2 rad bearing, 1.0 range)
    target_motion: str = "static"
    target_motion_variance: float = 0.1  # per-step covariance variance * I (paper)
    reward: str = "error"
    target_init: str = "central"  # "central": uniform in [L/4, 3L/4]^2; "uniform": whole area
    start_init: str = "ring"  # "ring" (authors' code), "center", "uniform"
    # "argmax" cell centre (mean centre of tied maximal cells), "mean" posterior mean, "corner"
    # (authors')
    estimator: str = "argmax"
    predict: bool = False  # Bayes prediction (Gaussian blur) before each update, moving targets
    measure_at_reset: bool = True  # the authors' code does not use the measurement at reset
    clamp_robot: bool = True  # the authors' code lets the robot leave the area
    terminate_error: float | None = None  # end early when the mean error < this (authors: 0.2)
    # What localization_error (and so the error reward) compares the estimate with: the targets'
    # "current" positions, or their "initial" ones at reset (the authors' eval.py). Equal for
    # static targets.
    error_reference: str = "current"
    # Worlds with obstacles and limited sensing (activeloc.world); every option off by default,
    # and with all of them off the env is the empty square, step for step.
    num_obstacles: int = 0  # discs of a random forest, drawn per episode
    obstacle_radius: tuple[float, float] = (0.4, 1.0)  # the forest's radius range (lo, hi)
    max_range: float | None = None  # targets farther than this are not seen
    fov: float | None = None  # field of view (radians, around the heading) in (0, 2 pi]
    line_of_sight: bool = False  # a disc between the robot and a target hides it
    detection_prob: float = 1.0  # p_d of a seen target in [0, 1] (at distance 0 with a decay)
    detection_decay: float | None = None  # p_d(d) = detection_prob * exp(-d / decay)

    def __post_init__(self):
        def fail(name, allowed):
            raise ValueError(f"{name} must be {allowed}, got {getattr(self, name)!r}")

        if isinstance(self.num_targets, bool) or not isinstance(self.num_targets, int):
            fail("num_targets", "an integer >= 1")
        if self.num_targets < 1:
            fail("num_targets", "an integer >= 1")
        if isinstance(self.grid_size, bool) or not isinstance(self.grid_size, int):
            fail("grid_size", "an integer >= 2")
        if self.grid_size < 2:
            fail("grid_size", "an integer >= 2")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int):
            fail("max_steps", "an integer >= 1")
        if self.max_steps < 1:
            fail("max_steps", "an integer >= 1")
        for name in ("area_size", "step_size"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                fail(name, "a finite number > 0")
        if self.noise_std is not None and (
            not isinstance(self.noise_std, (int, float))
            or not math.isfinite(self.noise_std)
            or self.noise_std <= 0
        ):
            fail("noise_std", "None (the sensor's default) or a finite number > 0")
        if self.terminate_error is not None and (
            not math.isfinite(self.terminate_error) or self.terminate_error <= 0
        ):
            fail("terminate_error", "None (never terminate early) or a finite number > 0")
        choices = {
            "sensor": SENSORS,
            "target_motion": TARGET_MOTIONS,
            "reward": REWARDS,
            "target_init": TARGET_INITS,
            "start_init": START_INITS,
            "estimator": ESTIMATORS,
            "error_reference": ERROR_REFERENCES,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                fail(name, f"one of {sorted(allowed)}")
        if self.target_motion == "brownian":
            BrownianTargets(self.target_motion_variance)  # validates the variance
        if isinstance(self.num_obstacles, bool) or not isinstance(self.num_obstacles, int):
            fail("num_obstacles", "an integer >= 0")
        if self.num_obstacles < 0:
            fail("num_obstacles", "an integer >= 0")
        radius = self.obstacle_radius
        if (
            not isinstance(radius, (tuple, list))
            or len(radius) != 2
            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in radius)
            or not 0 < radius[0] <= radius[1]
        ):
            fail("obstacle_radius", "a pair (lo, hi) of finite numbers with 0 < lo <= hi")
        object.__setattr__(self, "obstacle_radius", (float(radius[0]), float(radius[1])))
        for name in ("max_range", "detection_decay"):
            v = getattr(self, name)
            bad = (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v <= 0
            )
            if v is not None and bad:
                fail(name, "None (off) or a finite number > 0")
        if self.fov is not None and (
            isinstance(self.fov, bool)
            or not isinstance(self.fov, (int, float))
            or not 0 < self.fov <= 2 * math.pi
        ):
            fail("fov", "None (all around) or a number in (0, 2 pi]")
        if not isinstance(self.line_of_sight, bool):
            fail("line_of_sight", "True or False")
        p_d = self.detection_prob
        if isinstance(p_d, bool) or not isinstance(p_d, (int, float)) or not 0 <= p_d <= 1:
            fail("detection_prob", "a number in [0, 1]")

    @property
    def sensing(self) -> W.SensingParams:
        """The sensing fields as an :class:`activeloc.world.SensingParams`."""
        return W.SensingParams(
            self.max_range, self.fov, self.line_of_sight, self.detection_prob, self.detection_decay
        )

    @property
    def limited_sensing(self) -> bool:
        """Whether a target can go unseen (range, field of view, line of sight or p_d < 1)."""
        return self.sensing.limited

    @property
    def world(self) -> bool:
        """Whether these fields make a world (a random forest or limited sensing); an env with
        fixed ``obstacles=`` / ``occupancy_grid=`` is one too (``ActiveLocalizationEnv.world``)."""
        return self.num_obstacles > 0 or self.limited_sensing

    @property
    def sigma(self) -> float:
        if self.noise_std is not None:
            return self.noise_std
        return SENSORS[self.sensor].default_noise_std


def belief_nbytes(batch_size, num_targets: int, grid_size: int) -> int:
    """Bytes of one float32 belief tensor (*B, m, G, G)."""
    return math.prod(batch_size) * num_targets * grid_size * grid_size * 4


def _available_bytes(device: torch.device) -> int | None:
    if device.type == "cuda":
        return torch.cuda.mem_get_info(device)[0]
    if device.type == "cpu" and hasattr(os, "sysconf"):
        try:
            return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError):
            return None
    return None


class ActiveLocalizationEnv(EnvBase):
    """A robot moves in [0, L]^2 and localizes ``m`` targets from noisy relative measurements.

    Each step the robot moves ``step_size`` along the heading ``action``, the targets move (if
    ``target_motion="brownian"``), the belief is optionally blurred (``predict=True``), a new
    measurement of every target is taken from the new position and fused into one log histogram per
    target; estimate, error and reward follow. The first measurement is taken at reset.

    ======================  ==================  ==============================================
    key                     shape               meaning / range
    ======================  ==================  ==============================================
    ``action``              (*B, 1)             heading in radians; any finite value (angles are
                                                periodic, so it is wrapped to (-pi, pi]); NaN or
                                                inf raise ``ValueError``. Spec: [-pi, pi]
    ``robot_position``      (*B, 2)             p_t in [0, L]^2
    ``measurement``         (*B, m)             bearings in (-pi, pi] or ranges (can be < 0)
    ``target_estimate``     (*B, m, 2)          q_hat (argmax cell centre by default)
    ``log_belief``          (*B, m, G, G)       max-normalized log histograms, <= 0, row=y col=x
    ``target_position``     (*B, m, 2)          the truth (privileged: rewards, metrics, oracles)
    ``localization_error``  (*B, m)             ||q_hat_i - q_i||, q_i now (default) or at reset
                                                (``error_reference="initial"``)
    ``episode_step``        (*B, 1)             steps since reset (int64)
    ``reward``              (*B, 1)             ``error``: -mean error; ``belief``: -mean image;
                                                ``info_gain``: entropy decrease (nats)
    ``done`` etc.           (*B, 1)             ``truncated`` after ``max_steps``; ``terminated``
                                                when the mean error < ``terminate_error``
    ======================  ==================  ==============================================

    With ``error_reference="initial"`` the state also carries ``initial_target_position``
    (*B, m, 2), the targets at reset. With ``belief_statistics=True`` the observation has
    ``belief_statistics`` (*B, m, 6): each target's posterior mean x, mean y, std x, std y, x-y
    correlation and entropy (nats) of the new belief (:func:`activeloc.belief.statistics`),
    made in the C++ kernel's pass over the belief (a pass of their own with the other kernels);
    the observation transforms with ``belief_stats`` read them instead of recomputing them.

    In a world (:attr:`world`: obstacles, ``num_obstacles`` / ``obstacles=`` /
    ``occupancy_grid=``, or a sensing limit, ``max_range`` / ``fov`` / ``line_of_sight`` /
    ``detection_prob`` / ``detection_decay``; :mod:`activeloc.world`) the state also carries
    ``obstacles`` (*B, K, 3) discs, ``occupancy`` (*B, G, G) bool obstacle cells,
    ``robot_heading`` (*B, 1), ``detected`` (*B, m) bool and ``steps_since_detection`` (*B, m);
    ``measurement`` is 0 for a target not detected, whose miss the filter fuses instead.

    Example::

        env = ActiveLocalizationEnv(num_targets=2, sensor="range", grid_size=64, batch_size=(8,))
        td = env.rollout(50)  # random headings
        print(td["next", "localization_error"][:, -1].mean())

    Args: the fields of :class:`EnvParams` as keywords, plus ``batch_size`` (default ``()``),
    ``device``, ``seed`` and ``belief_kernel``, how the belief step runs (the same results
    within float rounding): ``"auto"`` (default: the C++ kernel on the CPU for the bearing and
    range sensors, else the torch step), ``"cpp"``, ``"torch"`` or ``"compile"``
    (``torch.compile``d kernels); see :func:`activeloc.belief.make_measurement_step`.
    :attr:`belief_kernel` says which one runs; ``belief_statistics`` (default False, see
    above). TorchRL's own ``compile=`` (which compiles
    ``step_and_maybe_reset``) and :meth:`eager` work as in any TorchRL env.
    """

    _param_names = tuple(f.name for f in fields(EnvParams))

    def __init__(
        self,
        num_targets: int = 4,
        sensor: str = "bearing",
        *,
        batch_size=(),
        device="cpu",
        seed: int | None = None,
        belief_kernel: str = "auto",
        belief_statistics: bool = False,
        obstacles: torch.Tensor | None = None,
        occupancy_grid: torch.Tensor | None = None,
        **kwargs,
    ):
        unknown = set(kwargs) - set(self._param_names)
        if unknown:
            raise TypeError(
                f"unknown keyword(s) {sorted(unknown)}; allowed: {list(self._param_names)}"
            )
        self.params = EnvParams(num_targets=num_targets, sensor=sensor, **kwargs)
        batch_size = torch.Size(batch_size)
        device = torch.device(device)
        super().__init__(device=device, batch_size=batch_size)
        self._check_memory()
        p = self.params
        self._fixed_discs = self._given_discs(obstacles, occupancy_grid)
        self.world = p.world or self._fixed_discs is not None
        if self._fixed_discs is not None:
            self.num_discs = self._fixed_discs.shape[-2]
        else:
            self.num_discs = p.num_obstacles
        self.sensor = make_sensor(p.sensor)
        self.motion = TARGET_MOTIONS[p.target_motion](
            **({"variance": p.target_motion_variance} if p.target_motion == "brownian" else {})
        )
        self.reward_fn = make_reward(p.reward)
        self._kernel = B.KernelConfig(
            self.sensor, p.sigma, p.area_size, p.grid_size, p.estimator, device=self.device
        )
        if not isinstance(belief_statistics, bool):
            raise ValueError(f"belief_statistics must be True or False, got {belief_statistics!r}")
        self.belief_statistics = belief_statistics
        self._measure_fn = B.make_measurement_step(self._kernel, belief_kernel)
        self._predict_fn = None
        if p.predict and self.motion.moving:
            G, L = p.grid_size, p.area_size
            self._predict_fn = B.make_prediction(
                self.motion.step_std, L, G, self._measure_fn.kernel
            )
        # Output beliefs on the CPU come from a small pool of buffers nothing else holds (see
        # activeloc.buffers): a fresh belief-sized tensor (164 MB at B = 256, m = 4, G = 200)
        # costs its page faults at every step.
        # (One more where the C++ prediction writes into one: its output is the update's input.)
        self._predict_into_pool = self._predict_fn is not None and self._predict_fn.kernel == "cpp"
        self._belief_pool = BufferPool(size=4 if self._predict_into_pool else 3)
        self.sensing = p.sensing
        # The measurement step's kernel, resolved for this device: "cpp" only on the CPU.
        self._detection_fn = B.make_detection(
            self.sensing, p.grid_size, p.area_size, self._measure_fn.kernel
        )
        self._make_specs()
        self.rng = torch.Generator(device=self.device)
        self.set_seed(seed)

    @property
    def belief_kernel(self) -> str:
        """The belief step that runs: ``"cpp"``, ``"torch"`` or ``"compile"`` (``"auto"``
        resolved)."""
        return self._measure_fn.kernel

    # ----------------------------------------------------------------------------------- set-up
    def _given_discs(self, obstacles, occupancy_grid):
        """User-given obstacles as discs (*B or nothing, K, 3) on the env's device, or None."""
        p, b = self.params, self.batch_size
        if obstacles is None and occupancy_grid is None:
            return None
        if p.num_obstacles > 0:
            raise ValueError(
                "give either num_obstacles (a random forest per episode) or obstacles / "
                "occupancy_grid (fixed ones), not both"
            )
        if obstacles is not None and occupancy_grid is not None:
            raise ValueError("give obstacles (discs) or occupancy_grid, not both")
        if occupancy_grid is not None:
            grid = torch.as_tensor(occupancy_grid, device=self.device)
            if grid.dtype != torch.bool or grid.dim() < 2 or grid.shape[-1] != grid.shape[-2]:
                raise ValueError(
                    f"occupancy_grid must be a bool tensor (G, G) or (*batch_size, G, G), got "
                    f"{grid.dtype} {tuple(grid.shape)}"
                )
            if grid.dim() > 2 and grid.shape[:-2] != b:
                raise ValueError(
                    f"occupancy_grid of shape {tuple(grid.shape)} has a batch shape other than "
                    f"batch_size={tuple(b)}"
                )
            flat = grid.reshape(-1, *grid.shape[-2:])
            if bool(flat.flatten(1).all(-1).any()):
                raise ValueError("occupancy_grid covers the whole area: no free space is left")
            per_env = [W.discs_from_occupancy(g, p.area_size) for g in flat]
            k = max(d.shape[0] for d in per_env)
            discs = torch.zeros((flat.shape[0], k, 3), device=self.device)
            for i, d in enumerate(per_env):
                discs[i, : d.shape[0]] = d
            return discs.reshape(*grid.shape[:-2], k, 3)
        discs = torch.as_tensor(obstacles, dtype=torch.float32, device=self.device)
        if discs.dim() < 2 or discs.shape[-1] != 3 or (discs.dim() > 2 and discs.shape[:-2] != b):
            raise ValueError(
                f"obstacles must be discs (x, y, radius) of shape (K, 3) or (*batch_size, K, 3), "
                f"got {tuple(discs.shape)}"
            )
        if not bool(torch.isfinite(discs).all()) or bool((discs[..., 2] < 0).any()):
            raise ValueError("obstacles must be finite with radius >= 0 (the third column)")
        return discs

    def _check_memory(self):
        p = self.params
        need = _WORKING_COPIES * belief_nbytes(self.batch_size, p.num_targets, p.grid_size)
        have = _available_bytes(self.device)
        if have is not None and need > have:
            raise ValueError(
                f"grid_size={p.grid_size} with num_targets={p.num_targets} and "
                f"batch_size={tuple(self.batch_size)} needs about {need / 2**30:.2f} GiB for the "
                f"beliefs on {self.device}, but only {have / 2**30:.2f} GiB are free; lower "
                f"grid_size, num_targets or batch_size"
            )

    def _make_specs(self):
        p, b, dev = self.params, self.batch_size, self.device
        m, G, L = p.num_targets, p.grid_size, p.area_size
        if self.sensor.periodic:  # an angle, reported wrapped to (-pi, pi]
            meas = Bounded(-math.pi, math.pi, shape=(*b, m), device=dev)
        else:
            meas = Unbounded(shape=(*b, m), device=dev)
        pos = (
            Bounded(0.0, L, shape=(*b, 2), device=dev)
            if p.clamp_robot
            else Unbounded(shape=(*b, 2), device=dev)
        )
        self.observation_spec = Composite(
            robot_position=pos,
            measurement=meas,
            target_estimate=Bounded(0.0, L, shape=(*b, m, 2), device=dev),
            log_belief=Unbounded(shape=(*b, m, G, G), device=dev),
            target_position=Bounded(0.0, L, shape=(*b, m, 2), device=dev),
            localization_error=Unbounded(shape=(*b, m), device=dev),
            episode_step=Bounded(0, p.max_steps, shape=(*b, 1), dtype=torch.int64, device=dev),
            shape=b,
            device=dev,
        )
        if self.belief_statistics:
            self.observation_spec["belief_statistics"] = Unbounded(shape=(*b, m, 6), device=dev)
        if p.error_reference == "initial":
            # State carried through every step, so a partial reset renews it for the reset envs.
            self.observation_spec["initial_target_position"] = Bounded(
                0.0, L, shape=(*b, m, 2), device=dev
            )
        if self.world:
            flag = dict(dtype=torch.bool, device=dev)
            self.observation_spec.update(
                {
                    "obstacles": Unbounded(shape=(*b, self.num_discs, 3), device=dev),
                    "occupancy": Categorical(2, shape=(*b, G, G), **flag),
                    "robot_heading": Bounded(-math.pi, math.pi, shape=(*b, 1), device=dev),
                    "detected": Categorical(2, shape=(*b, m), **flag),
                    "steps_since_detection": Bounded(
                        0, p.max_steps + 1, shape=(*b, m), dtype=torch.int64, device=dev
                    ),
                }
            )
        self.action_spec = Bounded(-math.pi, math.pi, shape=(*b, 1), device=dev)
        self.reward_spec = Unbounded(shape=(*b, 1), device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=(*b, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=(*b, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=(*b, 1), dtype=torch.bool, device=dev),
            shape=b,
            device=dev,
        )

    def _set_seed(self, seed: int | None):
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_())
        self.rng.manual_seed(int(seed))

    # ------------------------------------------------------------------------------- dynamics
    def _observe(self, log_belief, robot, targets, z, need_image_mean, sensing=None):
        """The measurement step: (belief, estimate, image mean or None, statistics or None).

        ``sensing``: None (every target measured) or (detected (*B, m), detection probability of
        every cell (*B, G, G)), see :func:`activeloc.belief.sensing_measurement_step`."""
        stats = None
        if self.belief_statistics:
            shape = (*log_belief.shape[:-2], 6)
            stats = torch.empty(shape, dtype=log_belief.dtype, device=self.device)
        new, est, img = self._measure_fn(
            log_belief,
            robot,
            z,
            need_image_mean,
            # The CUDA caching allocator recycles blocks already (and knows about streams).
            self._belief_pool.get(log_belief.shape) if self.device.type == "cpu" else None,
            stats_out=stats,
            **({} if sensing is None else {"sensing": sensing}),
        )
        return new, est, img, stats

    # ------------------------------------------------------------------------------ the world
    def _draw_discs(self):
        p, b = self.params, self.batch_size
        if self._fixed_discs is not None:
            return self._fixed_discs.expand(*b, *self._fixed_discs.shape[-2:]).clone()
        return W.sample_discs(
            b, p.num_obstacles, p.obstacle_radius, p.area_size, self.rng, self.device
        )

    def _free(self, draw, discs, what):
        """``draw()`` again where it landed inside an obstacle, until nothing does."""
        x = draw()
        for _ in range(_FREE_SPACE_TRIES):
            bad = W.inside_any(x.reshape(*discs.shape[:-2], -1, 2), discs).reshape(x.shape[:-1])
            if not bool(bad.any()):
                return x
            x = torch.where(bad.unsqueeze(-1), draw(), x)
        p = self.params
        if what == "robot's start" and p.start_init == "center":
            raise ValueError(
                "start_init='center' puts the robot inside an obstacle (a disc covers the area's "
                "centre); use start_init='ring' or 'uniform', or move the obstacle"
            )
        raise ValueError(
            f"no free space found for the {what} in {_FREE_SPACE_TRIES} draws: the obstacles "
            f"(num_obstacles={p.num_obstacles}, obstacle_radius={p.obstacle_radius}, or the "
            f"given ones) cover (nearly) all of it; use fewer or smaller obstacles"
        )

    def _sense(self, robot, heading, targets, discs, z):
        """Which targets are detected (*B, m) and the sensing argument of :meth:`_observe`."""
        p = self.params
        if not p.limited_sensing:
            return torch.ones(z.shape, dtype=torch.bool, device=self.device), None
        q_targets = self.sensing.probability(robot, targets, heading, discs)
        u = torch.rand(q_targets.shape, generator=self.rng, device=self.device)
        detected = u < q_targets
        return detected, (detected, self._detection_fn(robot, heading, discs))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        # TorchRL merges a partial reset ("_reset" mask) into the running state itself, keeping
        # the other envs untouched; a fresh episode is drawn here for the whole batch.
        p, b = self.params, self.batch_size
        if self.world:
            return self._reset_world()
        targets = sample_targets(
            b, p.num_targets, p.area_size, p.target_init, self.rng, self.device
        )
        robot = sample_start(targets, p.area_size, p.start_init, self.rng)
        z = self.sensor.measure(robot, targets, p.sigma, self.rng)
        log_belief = B.uniform_log_belief(b, p.num_targets, p.grid_size, self.device)
        return self._reset_out(log_belief, robot, targets, z)

    def _reset_out(self, log_belief, robot, targets, z, sensing=None, extra=None):
        p, b = self.params, self.batch_size
        stats = None
        if p.measure_at_reset:
            log_belief, est, _, stats = self._observe(log_belief, robot, targets, z, False, sensing)
        else:
            est = B.estimate(log_belief, p.area_size, p.estimator)
            if self.belief_statistics:
                stats = B.statistics_tensor(log_belief, p.area_size)
        false = torch.zeros((*b, 1), dtype=torch.bool, device=self.device)
        out = TensorDict(
            {
                "robot_position": robot,
                "measurement": z,
                "target_estimate": est,
                "log_belief": log_belief,
                "target_position": targets,
                "localization_error": (est - targets).norm(dim=-1),
                "episode_step": torch.zeros((*b, 1), dtype=torch.int64, device=self.device),
                "done": false,
                "terminated": false.clone(),
                "truncated": false.clone(),
            },
            batch_size=b,
            device=self.device,
        )
        if stats is not None:
            out["belief_statistics"] = stats
        if p.error_reference == "initial":
            out["initial_target_position"] = targets.clone()
        if extra is not None:
            out.update(extra)
        return out

    def _reset_world(self):
        p, b = self.params, self.batch_size
        G, L, m = p.grid_size, p.area_size, p.num_targets
        discs = self._draw_discs()
        targets = self._free(
            lambda: sample_targets(b, m, L, p.target_init, self.rng, self.device), discs, "targets"
        )
        robot = self._free(
            lambda: sample_start(targets, L, p.start_init, self.rng), discs, "robot's start"
        )
        # The robot starts facing the area's centre (what a field of view sees at reset).
        to_centre = 0.5 * L - robot
        heading = torch.atan2(to_centre[..., 1], to_centre[..., 0])
        occupied = W.occupancy(discs, G, L)
        prior = W.free_log_prior(occupied).unsqueeze(-3).expand(*b, m, G, G).contiguous()
        z = self.sensor.measure(robot, targets, p.sigma, self.rng)
        detected, sensing = self._sense(robot, heading, targets, discs, z)
        if not p.measure_at_reset:
            detected = torch.zeros_like(detected)
        extra = {
            "obstacles": discs,
            "occupancy": occupied,
            "robot_heading": heading.unsqueeze(-1),
            "detected": detected,
            "steps_since_detection": (~detected).long(),
        }
        z = torch.where(detected, z, 0.0)
        return self._reset_out(prior, robot, targets, z, sensing, extra)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        p = self.params
        # The filter is not differentiable (argmax estimates, recycled out= buffers): a heading
        # from an actor called outside no_grad enters as data, as it would on a robot.
        action = tensordict.get("action").detach()
        finite = torch.isfinite(action).all()
        if action.device.type == "cuda":
            # Checked on the device: a Python `if` would copy the flag to the host and wait for
            # the GPU every step. A bad heading still stops the run, at the next synchronization.
            torch._assert_async(finite, "action (heading, radians) must be finite; got NaN or inf")
        elif not finite:
            raise ValueError("action (heading, radians) must be finite; got NaN or inf")
        heading = wrap_angle(action[..., 0])
        walls = p.area_size if p.clamp_robot else None
        previous = tensordict.get("target_position")
        if self.world:
            discs = tensordict.get("obstacles")
            robot = W.move_robot_blocked(
                tensordict.get("robot_position"), heading, p.step_size, discs, walls
            )
        else:
            robot = move_robot(tensordict.get("robot_position"), heading, p.step_size, walls)
        targets = self.motion.step(previous, p.area_size, self.rng)
        if self.world and self.motion.moving:  # a move into an obstacle is not made
            blocked = W.inside_any(targets, discs).unsqueeze(-1)
            targets = torch.where(blocked, previous, targets)
        log_belief = tensordict.get("log_belief")
        if self._predict_fn is not None:
            # Only the C++ prediction writes into a pooled buffer; the torch form makes its own.
            out = self._belief_pool.get(log_belief.shape) if self._predict_into_pool else None
            log_belief = self._predict_fn(log_belief, out)
            if self.world:  # the blurred mass that entered an obstacle is taken back out
                free = W.free_log_prior(tensordict.get("occupancy")).unsqueeze(-3)
                log_belief = log_belief.add_(free)
        z = self.sensor.measure(robot, targets, p.sigma, self.rng)
        sensing = None
        if self.world:
            detected, sensing = self._sense(robot, heading, targets, discs, z)
            z = torch.where(detected, z, 0.0)
        log_belief, est, img_mean, stats = self._observe(
            log_belief, robot, targets, z, self.reward_fn.needs_image_mean, sensing
        )
        if p.error_reference == "initial":
            initial = tensordict.get("initial_target_position")
            error = (est - initial).norm(dim=-1)
        else:
            error = (est - targets).norm(dim=-1)
        inputs = RewardInputs(error, log_belief, img_mean, tensordict.get("log_belief"))
        reward = self.reward_fn(inputs).unsqueeze(-1)
        t = tensordict.get("episode_step") + 1
        truncated = t >= p.max_steps
        if p.terminate_error is not None:
            terminated = error.mean(-1, keepdim=True) < p.terminate_error
        else:
            terminated = torch.zeros_like(truncated)
        out = TensorDict(
            {
                "robot_position": robot,
                "measurement": z,
                "target_estimate": est,
                "log_belief": log_belief,
                "target_position": targets,
                "localization_error": error,
                "episode_step": t,
                "reward": reward,
                "done": truncated | terminated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=tensordict.batch_size,
            device=self.device,
        )
        if stats is not None:
            out["belief_statistics"] = stats
        if p.error_reference == "initial":
            out["initial_target_position"] = initial
        if self.world:
            since = tensordict.get("steps_since_detection") + 1
            out.update(
                {
                    "obstacles": discs,
                    "occupancy": tensordict.get("occupancy"),
                    "robot_heading": heading.unsqueeze(-1),
                    "detected": detected,
                    "steps_since_detection": torch.where(detected, 0, since).clamp_max(
                        p.max_steps + 1
                    ),
                }
            )
        return out
