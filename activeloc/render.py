"""Figures in the style of the paper's Figure 2: belief heatmap, robot path, targets, estimates.

Offline plotting for people (evaluation, reports), drawn with matplotlib's Agg canvas directly,
so no display and no pyplot global state are involved. It draws the true targets, which is fine
here (like metrics) and never a policy input; the frames a policy may see are
:class:`activeloc.transforms.RenderPixels`.

A tensordict with a ``"next"`` entry is read as a rollout whose last batch dim is time (what
``env.rollout`` returns); one without is a single state (a reset or ``step_mdp`` output).
Leading env-batch dims are indexed with ``env_index``.
"""

from __future__ import annotations

import numpy as np
import torch
from matplotlib import patheffects
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from tensordict import TensorDictBase

from activeloc import belief as B

__all__ = ["render_frame", "save_episode_figure", "episode_view"]


def _env_slice(td: TensorDictBase, env_index, rollout: bool) -> TensorDictBase:
    env_dims = td.batch_dims - (1 if rollout else 0)
    if env_dims == 0:
        return td
    if env_index is None:
        env_index = (0,) * env_dims
    elif isinstance(env_index, int):
        env_index = (env_index,)
    if len(env_index) != env_dims:
        raise ValueError(
            f"env_index must index the {env_dims} env-batch dim(s) of a tensordict of batch "
            f"size {tuple(td.batch_size)}, got {env_index!r}"
        )
    return td[env_index]


def episode_view(td: TensorDictBase, step: int = -1, env_index=None) -> dict:
    """What one panel shows, as NumPy arrays for one env.

    Returns ``obstacles`` (K, 3) discs (None in the empty world), ``image`` (G, G) in [0, 1]
    (row = y), ``path`` (T + 1, 2) robot positions from the
    reset on (one point for a single state), ``targets`` and ``estimates`` (m, 2), ``error``
    (mean localization error) and ``step`` (the env step shown; for a rollout, ``step`` indexes
    the ``"next"`` states, so -1 is the last one).
    """
    rollout = "next" in td.keys()
    td = _env_slice(td, env_index, rollout)
    if rollout:
        T = td.batch_size[0]
        t = range(T)[step]
        state = td["next"][t]
        path = torch.cat((td["robot_position"][:1], td["next", "robot_position"][: t + 1]), 0)
    else:
        state = td
        path = td["robot_position"].unsqueeze(0)
    obstacles = state["obstacles"].cpu().numpy() if "obstacles" in state.keys() else None
    return {
        "obstacles": obstacles,
        "image": B.belief_image(state["log_belief"]).cpu().numpy(),
        "path": path.cpu().numpy(),
        "targets": state["target_position"].cpu().numpy(),
        "estimates": state["target_estimate"].cpu().numpy(),
        "error": float(state["localization_error"].mean()),
        "step": int(state["episode_step"].reshape(-1)[0])
        if "episode_step" in state.keys()
        else None,
    }


def _draw(ax, view: dict, area_size: float, show_truth: bool):
    L = area_size
    # A dark edge keeps the yellow estimates visible on the bright peaks they sit on.
    edge = [patheffects.withStroke(linewidth=3.5, foreground="black")]
    ax.imshow(view["image"], origin="lower", extent=(0, L, 0, L), cmap="viridis", vmin=0, vmax=1)
    for x, y, r in view.get("obstacles") if view.get("obstacles") is not None else ():
        if r > 0:
            ax.add_patch(Circle((x, y), r, facecolor="0.55", edgecolor="white", lw=0.6))
    path = view["path"]
    ax.plot(path[:, 0], path[:, 1], "-", color="red", lw=1.5)
    ax.plot(path[-1, 0], path[-1, 1], "s", color="red", ms=5)
    if show_truth:
        ax.plot(view["targets"][:, 0], view["targets"][:, 1], "o", color="blue", ms=6, mec="black")
    ax.plot(
        view["estimates"][:, 0],
        view["estimates"][:, 1],
        "x",
        color="yellow",
        ms=7,
        mew=2,
        path_effects=edge,
    )
    ax.set_xlim(0, L)
    ax.set_ylim(0, L)
    ax.set_aspect("equal")
    title = f"step {view['step']}" if view["step"] is not None else "state"
    ax.set_title(f"{title}, mean error {view['error']:.2f}", fontsize=9)
    ax.tick_params(labelsize=7)


def render_frame(
    td: TensorDictBase,
    *,
    step: int = -1,
    env_index=None,
    area_size: float = 20.0,
    size: int = 400,
    show_truth: bool = True,
) -> np.ndarray:
    """One Figure-2 style panel as an RGB array (size, size, 3) uint8.

    ``area_size`` must be the env's L (it is not stored in the tensordict); ``size`` in pixels.
    """
    if not isinstance(size, int) or isinstance(size, bool) or size < 32:
        raise ValueError(f"size must be an integer >= 32 (pixels), got {size!r}")
    dpi = 100
    fig = Figure(figsize=(size / dpi, size / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.1, 0.08, 0.85, 0.82))
    _draw(ax, episode_view(td, step, env_index), area_size, show_truth)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def save_episode_figure(
    rollout_td: TensorDictBase,
    path,
    *,
    steps=None,
    env_index=None,
    area_size: float = 20.0,
    show_truth: bool = True,
    dpi: int = 120,
):
    """Save a row of panels of one episode (default: first, middle and last step) to ``path``.

    ``rollout_td`` is an ``env.rollout`` output; ``steps`` index its ``"next"`` states.
    """
    if "next" not in rollout_td.keys():
        raise ValueError("rollout_td must be a rollout (a tensordict with a 'next' entry)")
    T = rollout_td.batch_size[-1]
    if steps is None:
        steps = sorted({0, T // 2, T - 1})
    steps = list(steps)
    for s in steps:
        if not -T <= s < T:
            raise ValueError(f"steps must index the {T} steps of the rollout, got {s}")
    fig = Figure(figsize=(3.2 * len(steps), 3.4), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(steps), squeeze=False)[0]
    for ax, s in zip(axes, steps, strict=True):
        _draw(ax, episode_view(rollout_td, s, env_index), area_size, show_truth)
    fig.tight_layout()
    fig.savefig(path)
