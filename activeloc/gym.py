"""Gymnasium adapter: the batched TorchRL env behind ``gymnasium.Env`` and ``gymnasium.vector``.

Both classes drive :func:`activeloc.transforms.make_env` underneath, so observations are exactly
the TorchRL transforms' values (same seed, same actions, same numbers), and the vector env steps
the whole batch in one call to the batched env, with no Python loop over sub-envs.

=================  ============================  ==============================================
``obs=``           observation space             content
=================  ============================  ==============================================
``"observation"``  Box (2 + 4m,) float32         ``MultimodalObservation`` (normalized; 2 + 3m
                                                 with ``bearing_encoding="angle"``; + 2m + D in
                                                 a world: detections, range finder)
``"image"``        Box (1, S, S) uint8           ``BeliefImage``, channel first (SB3's
                                                 ``CnnPolicy``); float32 in [0, 1] with
                                                 ``image_dtype="float32"``; (2, S, S) in a
                                                 world (the obstacle channel)
``"dict"``         Dict(image, robot_position)   the image plus the raw position in [0, L]^2,
                                                 the paper's CNN input (SB3 ``MultiInputPolicy``)
=================  ============================  ==============================================

The action is a heading ``Box([-pi], [pi], (1,), float32)``. Episodes end with ``truncated`` at
``max_steps``; ``terminated`` only when ``terminate_error`` is set and the mean error drops below
it. ``info`` holds ``localization_error`` (m,), ``mean_localization_error`` and ``episode_step``;
the error uses the truth, which is never part of the observation. ``check_env`` warns that the
action space is not [-1, 1]; that is expected (SB3's TD3/SAC rescale to the bounds themselves).

Registered ids (at ``import activeloc.gym``): ``activeloc/Bearing-v0``, ``activeloc/Range-v0``,
``activeloc/BearingImage-v0``, ``activeloc/RangeImage-v0`` in the empty square, and
``activeloc/BearingForest-v0``, ``activeloc/RangeForest-v0`` with obstacles: a dense random forest
drawn each episode (``num_obstacles=activeloc.world.FORESTS["dense"]``, 24 discs) and a sensor
that reaches ``max_range=8.0`` and sees no target behind a disc (``line_of_sight=True``), the
multimodal observation. Keywords pass through to the env and override the id's own (fixed
obstacles need ``num_obstacles=0`` next to ``obstacles=`` or ``occupancy_grid=``)::

    import gymnasium, activeloc.gym
    env = gymnasium.make("activeloc/Bearing-v0", num_targets=2, grid_size=32)
    envs = gymnasium.make_vec("activeloc/Bearing-v0", num_envs=64, grid_size=32)

``"activeloc.gym:activeloc/Bearing-v0"`` does the import from inside ``gymnasium.make``.
A keyword that is neither one of the adapter's nor one of the env's (:data:`ENV_KEYWORDS`)
raises Python's own ``TypeError: ... got an unexpected keyword argument 'name'``; TorchRL's
``GymEnv`` relies on that wording to drop the ``frameskip`` it passes, so
``torchrl.envs.GymEnv("activeloc/Bearing-v0", num_targets=2)`` works (its ``frame_skip``
then repeats each action in the wrapper).

**Seeding.** ``reset(seed=s)`` re-seeds the env's torch generator exactly like
``ActiveLocalizationEnv(seed=s)``; ``reset()`` continues from it. The batch shares one generator,
so the vector env takes one integer seed, not one per sub-env.

**Autoreset.** The vector env uses ``AutoresetMode.NEXT_STEP`` (Gymnasium's default): the step
that ends an episode returns its last observation with ``terminated``/``truncated`` set; the next
``step`` resets those sub-envs, ignores their actions and returns their first observation with
reward 0 and both flags False.
"""

from __future__ import annotations

import inspect
import math

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDictBase
from torchrl.data import Bounded

from activeloc.env import ActiveLocalizationEnv
from activeloc.render import render_frame
from activeloc.transforms import make_env
from activeloc.world import FORESTS

__all__ = [
    "ActiveLocalizationGymEnv",
    "ActiveLocalizationVectorEnv",
    "OBS_VARIANTS",
    "ENV_IDS",
    "ENV_KEYWORDS",
]

# obs variant -> (make_env kind, {observation key of the Gymnasium env: tensordict key})
OBS_VARIANTS = {
    "observation": ("multimodal", None),
    "image": ("image", None),
    "dict": ("image", {"image": "belief_image", "robot_position": "robot_position"}),
}
_SINGLE_KEY = {"observation": "observation", "image": "belief_image"}
# A dense random forest (drawn anew each episode), a sensor that reaches 8 m and that obstacles
# hide targets from (see activeloc.world).
_FOREST = {"num_obstacles": FORESTS["dense"], "max_range": 8.0, "line_of_sight": True}
ENV_IDS = {
    "activeloc/Bearing-v0": {"sensor": "bearing", "obs": "observation"},
    "activeloc/Range-v0": {"sensor": "range", "obs": "observation"},
    "activeloc/BearingImage-v0": {"sensor": "bearing", "obs": "image"},
    "activeloc/RangeImage-v0": {"sensor": "range", "obs": "image"},
    "activeloc/BearingForest-v0": {"sensor": "bearing", "obs": "observation", **_FOREST},
    "activeloc/RangeForest-v0": {"sensor": "range", "obs": "observation", **_FOREST},
}
_METADATA = {"render_modes": ["rgb_array"], "render_fps": 4}
# What **env_kwargs may hold: the env's own keywords and the EnvParams fields, in that order
# (batch_size is the vector env's num_envs, never a keyword of either adapter).
ENV_KEYWORDS = tuple(
    name
    for name in dict.fromkeys(
        [
            *inspect.signature(ActiveLocalizationEnv.__init__).parameters,
            *ActiveLocalizationEnv._param_names,
        ]
    )
    if name not in ("self", "kwargs", "batch_size")
)


def _check_env_keywords(owner: str, env_kwargs: dict, batch_size_hint: str) -> None:
    """Reject a keyword the env does not take with Python's own wording for it.

    Wrappers recognize that wording: TorchRL's ``GymEnv`` passes ``frameskip`` to every env it
    makes and drops it (stepping ``frame_skip`` times itself) only when the constructor raises
    ``TypeError("... got an unexpected keyword argument 'frameskip'")``.
    """
    for name in env_kwargs:
        if name == "batch_size":
            raise TypeError(batch_size_hint)
        if name not in ENV_KEYWORDS:
            raise TypeError(
                f"{owner}.__init__() got an unexpected keyword argument {name!r}; the env takes "
                f"{list(ENV_KEYWORDS)}"
            )


def _box(spec, batch_dims: int) -> spaces.Box:
    """The Gymnasium Box of one env from a TorchRL spec with ``batch_dims`` leading batch dims."""
    dtype = torch.empty((), dtype=spec.dtype).numpy().dtype
    shape = tuple(spec.shape[batch_dims:])
    if isinstance(spec, Bounded):
        index = (0,) * batch_dims
        low = spec.space.low[index].cpu().numpy().astype(dtype)
        high = spec.space.high[index].cpu().numpy().astype(dtype)
        return spaces.Box(low, high, shape, dtype)
    return spaces.Box(-np.inf, np.inf, shape, dtype)


def _numpy(t: torch.Tensor) -> np.ndarray:
    # Always a copy: Gymnasium callers keep what they are given, and the state tensors live on.
    return t.detach().to("cpu", copy=True).numpy()


class _Core:
    """The TorchRL env, its running state and the conversions the two Gymnasium classes share.

    ``state`` is the tensordict of the current step (what ``reset``/``step_mdp`` would hand the
    next ``step``); all shapes carry the env's batch dims ``(*B,)``: ``()`` or ``(n,)``.
    """

    def __init__(self, obs, batch_size, obs_options: dict, env_kwargs: dict):
        if obs not in OBS_VARIANTS:
            raise ValueError(f"obs must be one of {list(OBS_VARIANTS)}, got {obs!r}")
        kind, keys = OBS_VARIANTS[obs]
        self.env = make_env(kind, **obs_options, batch_size=batch_size, **env_kwargs)
        self.params = self.env.base_env.params
        self.batch_size = torch.Size(batch_size)
        self.keys = keys if keys is not None else _SINGLE_KEY[obs]
        self.state: TensorDictBase | None = None
        spec, nb = self.env.observation_spec, len(self.batch_size)
        if isinstance(self.keys, dict):
            self.observation_space = spaces.Dict(
                {k: _box(spec[v], nb) for k, v in self.keys.items()}
            )
        else:
            self.observation_space = _box(spec[self.keys], nb)
        self.action_space = spaces.Box(-math.pi, math.pi, (1,), np.float32)

    def observe(self, td: TensorDictBase):
        if isinstance(self.keys, dict):
            return {k: _numpy(td.get(v)) for k, v in self.keys.items()}
        return _numpy(td.get(self.keys))

    def info(self, td: TensorDictBase) -> dict:
        error = td.get("localization_error")  # (*B, m)
        return {
            "localization_error": _numpy(error),
            "mean_localization_error": _numpy(error.mean(-1)),
            "episode_step": _numpy(td.get("episode_step")[..., 0]),
        }

    def seed(self, seed):
        if seed is not None:
            self.env.set_seed(int(seed))

    def reset(self, mask: torch.Tensor | None = None) -> TensorDictBase:
        """Reset all envs, or with ``mask`` (*B,) bool only those, keeping the others' state."""
        if mask is None or self.state is None:
            self.state = self.env.reset()
        else:
            td = self.state.clone(False)
            td.set("_reset", mask.reshape(*self.batch_size, 1))
            self.state = self.env.reset(td)
        return self.state

    def step(self, action):
        """Step every env with ``action`` (*B, 1) -> reward, terminated, truncated, each (*B,)."""
        a = np.asarray(action, dtype=np.float32)
        if a.size != max(self.batch_size.numel(), 1):
            raise ValueError(
                f"action must hold one heading (radians) per env, shape {(*self.batch_size, 1)}, "
                f"got shape {a.shape}"
            )
        td = self.state.clone(False)
        td.set("action", torch.as_tensor(a, device=self.env.device).reshape(*self.batch_size, 1))
        nxt = self.env.step(td).get("next")
        self.state = nxt.exclude("reward")
        return (
            _numpy(nxt.get("reward")[..., 0]),
            _numpy(nxt.get("terminated")[..., 0]),
            _numpy(nxt.get("truncated")[..., 0]),
        )

    def render(self, env_index, size: int) -> np.ndarray:
        return render_frame(
            self.state, env_index=env_index, area_size=self.params.area_size, size=size
        )


def _check_render_mode(render_mode):
    if render_mode is not None and render_mode not in _METADATA["render_modes"]:
        raise ValueError(
            f"render_mode must be None or one of {_METADATA['render_modes']}, got {render_mode!r}"
        )
    return render_mode


def _check_options(options, allowed):
    unknown = set(options or {}) - set(allowed)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {list(allowed)}")


class _CoreAccess:
    """What both adapters expose of the shared :class:`_Core`."""

    _core: _Core

    @property
    def params(self):
        """The env's :class:`~activeloc.env.EnvParams`."""
        return self._core.params

    @property
    def torchrl_env(self):
        """The (batched) ``TransformedEnv`` underneath."""
        return self._core.env


class ActiveLocalizationGymEnv(_CoreAccess, gymnasium.Env):
    """One :class:`~activeloc.env.ActiveLocalizationEnv` as a ``gymnasium.Env`` (batch ``()``).

    Args:
        obs: ``"observation"``, ``"image"`` or ``"dict"`` (see the module docstring).
        render_mode: ``None`` or ``"rgb_array"`` (a Figure-2 panel from
            :func:`activeloc.render.render_frame`, ``render_size`` pixels square, truth shown).
        image_size, image_dtype, antialias: of the belief image (``image_dtype``: ``"uint8"``
            default, or ``"float32"``; see :class:`~activeloc.transforms.BeliefImage`).
        normalize, bearing_encoding: of the observation vector.
        world_obs, num_rays: in a world with obstacles or limited sensing, whether the
            observation has the world's parts (default None: in a world it does) and the range
            finder's number of directions D (see :func:`activeloc.transforms.make_env`).
        **env_kwargs: :class:`~activeloc.env.ActiveLocalizationEnv` keywords (``num_targets``,
            ``sensor``, ``grid_size``, ``max_steps``, ``terminate_error``, ``device``, ...).
    """

    metadata = dict(_METADATA)

    def __init__(
        self,
        obs: str = "observation",
        *,
        render_mode: str | None = None,
        image_size=64,
        image_dtype="uint8",
        antialias: bool = True,
        normalize: bool = True,
        bearing_encoding: str = "cossin",
        world_obs: bool | None = None,
        num_rays: int = 8,
        render_size: int = 400,
        **env_kwargs,
    ):
        _check_env_keywords(
            type(self).__name__,
            env_kwargs,
            "batch_size is not a keyword of the single env; use the vector env",
        )
        self.render_mode = _check_render_mode(render_mode)
        self.render_size = render_size
        options = dict(
            image_size=image_size,
            image_dtype=image_dtype,
            antialias=antialias,
            normalize=normalize,
            bearing_encoding=bearing_encoding,
            world_obs=world_obs,
            num_rays=num_rays,
        )
        self._core = _Core(obs, (), options, env_kwargs)
        self.observation_space = self._core.observation_space
        self.action_space = self._core.action_space

    def _info(self) -> dict:
        info = self._core.info(self._core.state)
        info["mean_localization_error"] = float(info["mean_localization_error"])
        info["episode_step"] = int(info["episode_step"])
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        _check_options(options, ())
        self._core.seed(seed)
        state = self._core.reset()
        return self._core.observe(state), self._info()

    def step(self, action):
        if self._core.state is None:
            raise RuntimeError("call reset() before step()")
        reward, terminated, truncated = self._core.step(action)
        obs = self._core.observe(self._core.state)
        return obs, float(reward), bool(terminated), bool(truncated), self._info()

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; nothing to draw")
            return None
        if self._core.state is None:
            raise RuntimeError("call reset() before render()")
        return self._core.render(None, self.render_size)


class ActiveLocalizationVectorEnv(_CoreAccess, VectorEnv):
    """``num_envs`` envs as one batched TorchRL env (``batch_size=(num_envs,)``); NEXT_STEP reset.

    Takes the keywords of :class:`ActiveLocalizationGymEnv`. ``reset(options={"reset_mask":
    mask})`` resets only the sub-envs where the (num_envs,) bool ``mask`` is True. ``info`` holds
    arrays with a leading ``num_envs`` dim and, as Gymnasium's vector envs do, a ``"_key"`` bool
    mask per key (all True: every sub-env reports every key). ``render()`` returns one frame per
    sub-env.
    """

    metadata = {**_METADATA, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        obs: str = "observation",
        *,
        render_mode: str | None = None,
        image_size=64,
        image_dtype="uint8",
        antialias: bool = True,
        normalize: bool = True,
        bearing_encoding: str = "cossin",
        world_obs: bool | None = None,
        num_rays: int = 8,
        render_size: int = 400,
        **env_kwargs,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        _check_env_keywords(
            type(self).__name__, env_kwargs, "batch_size is set by num_envs; do not pass it"
        )
        self.num_envs = num_envs
        self.render_mode = _check_render_mode(render_mode)
        self.render_size = render_size
        options = dict(
            image_size=image_size,
            image_dtype=image_dtype,
            antialias=antialias,
            normalize=normalize,
            bearing_encoding=bearing_encoding,
            world_obs=world_obs,
            num_rays=num_rays,
        )
        self._core = _Core(obs, (num_envs,), options, env_kwargs)
        self.single_observation_space = self._core.observation_space
        self.single_action_space = self._core.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        # Sub-envs whose episode ended at the last step; the next step resets them (NEXT_STEP).
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def _info(self) -> dict:
        info = self._core.info(self._core.state)
        masks = {f"_{k}": np.ones(self.num_envs, dtype=bool) for k in info}
        return {**info, **masks}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(
                "seed must be None or one integer: the batched env draws every sub-env from one "
                f"generator, so per-sub-env seeds are not supported; got {seed!r}"
            )
        _check_options(options, ("reset_mask",))
        super().reset(seed=seed)
        self._core.seed(seed)
        mask = (options or {}).get("reset_mask")
        if mask is None:
            self._core.reset()
            self._autoreset[:] = False
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"reset_mask must be a bool array of shape ({self.num_envs},), "
                    f"got {mask.dtype} {mask.shape}"
                )
            self._core.reset(torch.as_tensor(mask, device=self._core.env.device))
            self._autoreset[mask] = False
        return self._core.observe(self._core.state), self._info()

    def step(self, actions):
        if self._core.state is None:
            raise RuntimeError("call reset() before step()")
        pending = self._autoreset.copy()
        n = self.num_envs
        if pending.all():  # every episode ended together (always so without terminate_error)
            self._core.reset()
            reward, terminated, truncated = np.zeros(n, np.float32), np.zeros(n, bool), None
        else:
            reward, terminated, truncated = self._core.step(actions)
            if pending.any():
                # The finished sub-envs were stepped along with the rest (one batched call);
                # their stepped state is now replaced by a fresh episode.
                self._core.reset(torch.as_tensor(pending, device=self._core.env.device))
                reward[pending] = 0.0
                terminated[pending] = False
        truncated = np.zeros(n, bool) if truncated is None else truncated
        truncated[pending] = False
        self._autoreset = terminated | truncated
        obs = self._core.observe(self._core.state)
        return obs, reward.astype(np.float64), terminated, truncated, self._info()

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; nothing to draw")
            return None
        if self._core.state is None:
            raise RuntimeError("call reset() before render()")
        return tuple(self._core.render(i, self.render_size) for i in range(self.num_envs))


def _register():
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gymnasium.registry:  # re-imports (importlib.reload) must not warn
            continue
        gymnasium.register(
            id=env_id,
            entry_point="activeloc.gym:ActiveLocalizationGymEnv",
            vector_entry_point="activeloc.gym:ActiveLocalizationVectorEnv",
            kwargs=dict(kwargs),
        )


_register()
