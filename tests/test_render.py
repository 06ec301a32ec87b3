"""Figure-2 style rendering: shapes, content (not blank, path and targets drawn), files."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from activeloc.render import episode_view, render_frame, save_episode_figure
from activeloc.transforms import make_env


def _rollout(batch_size=(), steps=6, seed=3):
    env = make_env(
        "multimodal", num_targets=2, grid_size=32, max_steps=steps, batch_size=batch_size, seed=seed
    )
    return env, env.rollout(steps)


def _count(img, rgb, tol=40):
    return int((np.abs(img.astype(int) - np.array(rgb)).max(-1) <= tol).sum())


def test_render_frame_of_a_rollout():
    _, td = _rollout()
    img = render_frame(td, size=240)
    assert img.shape == (240, 240, 3) and img.dtype == np.uint8
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # not blank
    assert _count(img, (255, 0, 0)) > 20  # red trajectory
    assert _count(img, (0, 0, 255)) > 10  # blue true targets
    hidden = render_frame(td, size=240, show_truth=False)
    assert _count(hidden, (0, 0, 255)) < _count(img, (0, 0, 255))


def test_episode_view_reads_the_right_step_and_env():
    _, td = _rollout(batch_size=(2,), steps=5)
    view = episode_view(td, step=2, env_index=1)
    assert view["path"].shape == (4, 2)  # reset position + 3 steps
    np.testing.assert_allclose(view["path"][0], td[1, 0]["robot_position"].numpy())
    np.testing.assert_allclose(view["path"][-1], td[1, 2]["next", "robot_position"].numpy())
    np.testing.assert_allclose(view["estimates"], td[1, 2]["next", "target_estimate"].numpy())
    assert view["step"] == 3 and view["image"].shape == (32, 32) and view["image"].max() == 1
    with pytest.raises(ValueError, match="env_index"):
        episode_view(td, env_index=(0, 0))


def test_render_frame_of_a_single_state():
    env, _ = _rollout(batch_size=(3,))
    state = env.reset()
    img = render_frame(state, env_index=2, size=160)
    assert img.shape == (160, 160, 3) and img.std() > 10
    assert episode_view(state, env_index=2)["path"].shape == (1, 2)
    with pytest.raises(ValueError, match="size"):
        render_frame(state, size=8)


def test_save_episode_figure(tmp_path):
    _, td = _rollout(steps=8)
    path = tmp_path / "episode.png"
    save_episode_figure(td, path, steps=(0, -1), dpi=60)
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[1] > img.shape[0]  # two panels side by side
    assert img[..., :3].std() > 0.05
    with pytest.raises(ValueError, match="steps"):
        save_episode_figure(td, tmp_path / "bad.png", steps=(8,))
    with pytest.raises(ValueError, match="rollout"):
        save_episode_figure(td[0]["next"], tmp_path / "bad.png")
