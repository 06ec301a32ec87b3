"""The Gymnasium adapter: API checks, equality with the TorchRL env, autoreset, seeding, SB3,
and TorchRL's own ``GymEnv`` on the registered ids."""

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from torchrl.envs import GymEnv
from torchrl.envs.utils import check_env_specs, step_mdp

import activeloc.gym as agym
from activeloc import make_env

SMALL = {"grid_size": 16, "num_targets": 2, "image_size": 36}
# Warnings check_env may give for this env and why they are expected: headings span [-pi, pi]
# (the task's natural action, rescaled by SB3 itself), ranges are noisy, so unbounded.
EXPECTED_WARNINGS = ("symmetric and normalized space", "infinity")


def _torchrl_env(obs, **kw):
    kind = "multimodal" if obs == "observation" else "image"
    return make_env(kind, kw.pop("image_size", 64), image_dtype="uint8", **kw)


def _torchrl_trajectory(env, key, actions):
    """Observations (T + 1, *B, ...) of ``env`` (already seeded) under ``actions`` (T, *B, 1)."""
    td = env.reset()
    out = [td[key].clone()]
    for a in actions:
        td["action"] = torch.as_tensor(a)
        td = env.step(td)
        out.append(td["next", key].clone())
        td = step_mdp(td)
    return torch.stack(out).numpy()


@pytest.mark.parametrize("env_id", list(agym.ENV_IDS))
def test_check_env_passes_for_every_registered_id(env_id):
    env = gymnasium.make(env_id, **SMALL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    unexpected = [
        str(w.message) for w in caught if not any(e in str(w.message) for e in EXPECTED_WARNINGS)
    ]
    assert unexpected == []
    obs, _ = env.reset(seed=0)
    assert obs.dtype == (np.float32 if "Image" not in env_id else np.uint8)
    env.close()


def test_forest_ids_are_dense_forests_with_a_limited_sensor():
    from activeloc.world import FORESTS

    for sensor in ("bearing", "range"):
        env = gymnasium.make(f"activeloc/{sensor.capitalize()}Forest-v0", **SMALL).unwrapped
        p = env.params
        assert (p.sensor, p.num_obstacles) == (sensor, FORESTS["dense"])
        assert p.max_range == 8.0 and p.line_of_sight
        base = env.torchrl_env.base_env
        assert base.world
        env.reset(seed=0)
        state = env._core.state
        assert state["obstacles"].shape == (FORESTS["dense"], 3)
        # the forest is drawn per episode, from the env's generator
        first = state["obstacles"].clone()
        env.reset()
        assert not torch.equal(env._core.state["obstacles"], first)
        env.reset(seed=0)
        assert torch.equal(env._core.state["obstacles"], first)
        # a far or hidden target is missed: its measurement is 0 and the info reports it anyway
        for _ in range(10):
            *_, info = env.step(np.array([0.3], np.float32))
            td = env._core.state
            assert (td["measurement"][~td["detected"]] == 0).all()
            assert info["localization_error"].shape == (2,)
    # the observation has the world's parts: detections, steps since, 8 range-finder readings
    m = SMALL["num_targets"]
    env = gymnasium.make("activeloc/BearingForest-v0", **SMALL)
    assert env.observation_space.shape == (2 + 4 * m + 2 * m + 8,)
    obs, _ = env.reset(seed=0)
    assert obs in env.observation_space
    state = env.unwrapped._core.state
    np.testing.assert_array_equal(obs[2 + 4 * m : 2 + 5 * m], state["detected"].float())
    env = gymnasium.make("activeloc/RangeForest-v0", num_rays=4, **SMALL)
    assert env.observation_space.shape == (2 + 3 * m + 2 * m + 4,)
    env = gymnasium.make("activeloc/RangeForest-v0", world_obs=False, **SMALL)
    assert env.observation_space.shape == (2 + 3 * m,)
    envs = gymnasium.make_vec("activeloc/BearingForest-v0", num_envs=3, obs="image", **SMALL)
    assert envs.single_observation_space.shape == (2, 36, 36)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 2, 36, 36) and obs in envs.observation_space
    # the frame draws the episode (obstacles included)
    env = gymnasium.make(
        "activeloc/BearingForest-v0", render_mode="rgb_array", render_size=64, **SMALL
    )
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    # a keyword overrides the id's own: fixed discs instead of the forest
    discs = torch.tensor([[5.0, 5.0, 1.0]])
    env = gymnasium.make("activeloc/RangeForest-v0", num_obstacles=0, obstacles=discs, **SMALL)
    env.reset(seed=1)
    assert torch.equal(env.unwrapped._core.state["obstacles"], discs)
    with pytest.raises(ValueError, match="not both"):
        gymnasium.make("activeloc/RangeForest-v0", obstacles=discs, **SMALL)


def test_check_env_passes_for_the_dict_variant_with_float_images():
    env = agym.ActiveLocalizationGymEnv("dict", image_dtype="float32", **SMALL)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized")
        check_env(env, skip_render_check=True)
    space = env.observation_space
    assert space["image"].shape == (1, 36, 36) and space["image"].dtype == np.float32
    assert space["robot_position"].shape == (2,)
    assert float(space["image"].high.max()) == 1.0


def test_make_passes_keywords_through():
    env = gymnasium.make("activeloc/Bearing-v0", grid_size=16)
    base = env.unwrapped
    assert isinstance(base, agym.ActiveLocalizationGymEnv)
    assert base.params.grid_size == 16 and base.params.num_targets == 4
    assert env.observation_space.shape == (2 + 4 * 4,)
    assert env.action_space.shape == (1,) and env.action_space.dtype == np.float32
    np.testing.assert_allclose(env.action_space.high, [np.pi])
    env = gymnasium.make("activeloc.gym:activeloc/RangeImage-v0", num_targets=3, grid_size=16)
    assert env.unwrapped.params.sensor == "range" and env.unwrapped.params.num_targets == 3
    assert env.observation_space.shape == (1, 64, 64)


def _steps(env, key, actions):
    """Observations (T + 1, ...) and rewards (T,) of a TorchRL ``env`` under ``actions``."""
    td = env.reset()
    obs, rewards = [td[key].clone()], []
    for a in actions:
        td = env.step(td.set("action", torch.as_tensor(a)))
        obs.append(td["next", key].clone())
        rewards.append(td["next", "reward"].clone())
        td = step_mdp(td)
    return torch.stack(obs), torch.stack(rewards)


@pytest.mark.parametrize("env_id", list(agym.ENV_IDS))
def test_torchrl_gymenv_round_trip_for_every_registered_id(env_id):
    # Our TorchRL env -> the Gymnasium adapter -> TorchRL's GymEnv: the specs check out and the
    # trajectory is the one of the TorchRL env it started from (same seed, same headings).
    registered = dict(agym.ENV_IDS[env_id])
    obs = registered.pop("obs")
    kw = {"num_targets": 2, "grid_size": 32, **registered}
    if obs == "image":
        kw["image_size"] = 16
    check_env_specs(GymEnv(env_id, **kw), seed=0)  # GymEnv passes frameskip: refused, dropped
    env = GymEnv(env_id, seed=4, **kw)  # seed= reaches the constructor; set_seed would reset
    key = "observation" if obs == "observation" else "belief_image"
    ref_env = _torchrl_env(obs, seed=4, **kw)
    assert env.observation_spec["observation"].dtype == ref_env.observation_spec[key].dtype
    actions = np.linspace(-3.0, 3.0, 4, dtype=np.float32).reshape(4, 1)
    got_obs, got_rewards = _steps(env, "observation", actions)
    ref_obs, ref_rewards = _steps(ref_env, key, actions)
    torch.testing.assert_close(got_obs, ref_obs, rtol=0, atol=0)
    torch.testing.assert_close(got_rewards, ref_rewards, rtol=0, atol=0)


def test_unknown_keywords_are_refused_with_pythons_wording():
    # TorchRL's GymEnv drops its frameskip only on this exact wording.
    for make in (agym.ActiveLocalizationGymEnv, agym.ActiveLocalizationVectorEnv):
        with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
            make(frameskip=1, **SMALL)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'num_target'.*num_targets"):
        gymnasium.make("activeloc/Bearing-v0", num_target=2)
    with pytest.raises(TypeError, match="use the vector env"):
        agym.ActiveLocalizationGymEnv(batch_size=(2,), **SMALL)
    with pytest.raises(TypeError, match="set by num_envs"):
        agym.ActiveLocalizationVectorEnv(2, batch_size=(2,), **SMALL)
    # Refused, frameskip is TorchRL's to apply: one GymEnv step is two env steps.
    env = GymEnv("activeloc/Bearing-v0", frame_skip=2, seed=1, **SMALL)
    assert env.wrapper_frame_skip == 2
    td = env.step(env.reset().set("action", torch.tensor([0.3])))
    ref = _torchrl_env("observation", seed=1, **SMALL)
    ref_obs, _ = _steps(ref, "observation", np.full((2, 1), 0.3, np.float32))
    torch.testing.assert_close(td["next", "observation"], ref_obs[2], rtol=0, atol=0)
    # The env's own keywords all pass (here: the observation ones and a few EnvParams fields).
    env = agym.ActiveLocalizationGymEnv(
        "image", antialias=False, seed=0, max_steps=7, predict=True, device="cpu", **SMALL
    )
    assert env.params.max_steps == 7 and env.params.predict


@pytest.mark.parametrize("obs", ["observation", "image"])
def test_single_env_matches_the_torchrl_env(obs):
    kw = {"sensor": "range", **SMALL} if obs == "image" else dict(SMALL)
    env = agym.ActiveLocalizationGymEnv(obs, **kw)
    key = "observation" if obs == "observation" else "belief_image"
    actions = np.linspace(-3.0, 3.0, 6, dtype=np.float32).reshape(6, 1)
    ref = _torchrl_trajectory(_torchrl_env(obs, seed=11, **kw), key, actions)
    got = [env.reset(seed=11)[0]]
    got += [env.step(a)[0] for a in actions]
    np.testing.assert_array_equal(np.stack(got), ref)


def test_vector_env_matches_the_batched_torchrl_env():
    envs = agym.ActiveLocalizationVectorEnv(5, **SMALL)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-np.pi, np.pi, (4, 5, 1)).astype(np.float32)
    ref = _torchrl_trajectory(
        _torchrl_env("observation", seed=3, batch_size=(5,), **SMALL), "observation", actions
    )
    got = [envs.reset(seed=3)[0]]
    got += [envs.step(a)[0] for a in actions]
    np.testing.assert_array_equal(np.stack(got), ref)
    assert got[0].dtype == np.float32 and got[0] in envs.observation_space


def test_info_reports_errors_and_observations_never_hold_the_truth():
    env = agym.ActiveLocalizationGymEnv(**SMALL)
    _, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([0.5], np.float32))
    td = env._core.state
    expect = (td["target_estimate"] - td["target_position"]).norm(dim=-1).numpy()
    np.testing.assert_allclose(info["localization_error"], expect, rtol=1e-6)
    assert info["mean_localization_error"] == pytest.approx(float(expect.mean()), rel=1e-6)
    assert reward == pytest.approx(-float(expect.mean()), rel=1e-6)  # the "error" reward
    assert info["episode_step"] == 1 and terminated is False and truncated is False
    L = env.params.area_size
    np.testing.assert_allclose(obs[-4:], td["target_estimate"].flatten().numpy() / L, rtol=1e-6)
    assert not np.allclose(obs[-4:], td["target_position"].flatten().numpy() / L, atol=1e-3)


def test_reset_seed_is_reproducible_and_unseeded_reset_continues():
    a, b = agym.ActiveLocalizationGymEnv(**SMALL), agym.ActiveLocalizationGymEnv(**SMALL)
    first = a.reset(seed=42)[0]
    np.testing.assert_array_equal(first, b.reset(seed=42)[0])
    second = a.reset()[0]
    np.testing.assert_array_equal(second, b.reset()[0])
    assert not np.array_equal(first, second)
    assert not np.array_equal(first, a.reset(seed=43)[0])
    np.testing.assert_array_equal(first, a.reset(seed=42)[0])


def test_make_vec_uses_the_batched_env_with_next_step_autoreset():
    envs = gymnasium.make_vec("activeloc/Bearing-v0", num_envs=4, max_steps=3, **SMALL)
    assert isinstance(envs, agym.ActiveLocalizationVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.num_envs == 4 and envs.single_action_space.shape == (1,)
    assert envs.observation_space.shape == (4, 10) and envs.action_space.shape == (4, 1)
    ref = _torchrl_env("observation", seed=9, batch_size=(4,), **{**SMALL, "max_steps": 3})
    actions = np.zeros((4, 1), np.float32)
    ref_obs = _torchrl_trajectory(ref, "observation", [actions] * 3)
    ref_reset = ref.reset()["observation"].numpy()  # the same generator, after three steps

    obs, info = envs.reset(seed=9)
    assert info["episode_step"].tolist() == [0] * 4 and info["_episode_step"].all()
    for t in range(1, 4):
        obs, reward, terminated, truncated, info = envs.step(actions)
        np.testing.assert_array_equal(obs, ref_obs[t])
        assert truncated.all() == (t == 3) and not terminated.any()
        assert reward.shape == (4,) and (reward < 0).all()
    obs, reward, terminated, truncated, info = envs.step(actions)  # actions ignored: resets
    np.testing.assert_array_equal(obs, ref_reset)
    assert (reward == 0).all() and not terminated.any() and not truncated.any()
    assert info["episode_step"].tolist() == [0] * 4
    assert info["localization_error"].shape == (4, 2)
    obs, *_, info = envs.step(actions)
    assert info["episode_step"].tolist() == [1] * 4


def test_vector_autoreset_resets_only_the_finished_sub_envs():
    kw = {"num_envs": 6, "max_steps": 3, **SMALL}
    acts = np.full((6, 1), 0.3, np.float32)
    free = agym.ActiveLocalizationVectorEnv(**kw)
    free.reset(seed=5)
    _, _, _, _, info = free.step(acts)
    free_obs2 = free.step(acts)[0]
    errors = info["mean_localization_error"]
    threshold = float(np.median(errors))  # about half of the sub-envs end at step 1
    ends = errors < threshold
    assert 0 < ends.sum() < 6

    envs = agym.ActiveLocalizationVectorEnv(terminate_error=threshold, **kw)
    envs.reset(seed=5)
    _, _, terminated, truncated, _ = envs.step(acts)
    assert terminated.tolist() == ends.tolist() and not truncated.any()
    obs, reward, terminated, truncated, info = envs.step(acts)
    assert info["episode_step"].tolist() == np.where(ends, 0, 2).tolist()
    assert (reward[ends] == 0).all() and (reward[~ends] < 0).all()
    assert not terminated[ends].any() and not truncated.any()
    # The sub-envs that went on saw exactly the step they would have without the others' resets.
    np.testing.assert_array_equal(obs[~ends], free_obs2[~ends])
    assert not np.array_equal(obs[ends], free_obs2[ends])
    # Out of phase from here on. NEXT_STEP invariants over a few more steps: a sub-env that ended
    # restarts (step 0, reward 0, flags down, even though the batched step pushed it on), the
    # others count on.
    prev_done, prev_step, out_of_phase_truncations = terminated | truncated, info["episode_step"], 0
    for _ in range(5):
        _, reward, terminated, truncated, info = envs.step(acts)
        step = info["episode_step"]
        assert step[prev_done].tolist() == [0] * prev_done.sum()
        assert (reward[prev_done] == 0).all()
        assert not (terminated | truncated)[prev_done].any()
        assert (step[~prev_done] == prev_step[~prev_done] + 1).all()
        assert truncated.tolist() == (step == 3).tolist()
        out_of_phase_truncations += int(truncated.any() and not truncated.all())
        prev_done, prev_step = terminated | truncated, step
    assert out_of_phase_truncations > 0  # the case the invariants are about did occur


def test_reset_mask_resets_only_the_masked_sub_envs():
    envs = agym.ActiveLocalizationVectorEnv(3, **SMALL)
    envs.reset(seed=1)
    before = envs.step(np.zeros((3, 1), np.float32))[0]
    mask = np.array([False, True, False])
    obs, info = envs.reset(options={"reset_mask": mask})
    assert info["episode_step"].tolist() == [1, 0, 1]
    np.testing.assert_array_equal(obs[~mask], before[~mask])
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": [1, 0, 1]})
    # A masked reset also clears a pending autoreset: only the others restart at the next step.
    envs = agym.ActiveLocalizationVectorEnv(3, max_steps=1, **SMALL)
    envs.reset(seed=1)
    assert envs.step(np.zeros((3, 1), np.float32))[3].all()
    envs.reset(options={"reset_mask": mask})
    *_, info = envs.step(np.zeros((3, 1), np.float32))
    assert info["episode_step"].tolist() == [0, 1, 0]


def test_render_rgb_array_frames():
    env = gymnasium.make("activeloc/Range-v0", render_mode="rgb_array", render_size=96, **SMALL)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (96, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
    envs = agym.ActiveLocalizationVectorEnv(2, render_mode="rgb_array", render_size=64, **SMALL)
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and all(f.shape == (64, 64, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[1])


def test_bad_input_gives_clear_errors():
    with pytest.raises(ValueError, match="obs must be one of"):
        agym.ActiveLocalizationGymEnv("pixels", **SMALL)
    with pytest.raises(ValueError, match="render_mode"):
        agym.ActiveLocalizationGymEnv(render_mode="human", **SMALL)
    with pytest.raises(ValueError, match="num_envs"):
        agym.ActiveLocalizationVectorEnv(0, **SMALL)
    with pytest.raises(ValueError, match="grid_size"):
        gymnasium.make("activeloc/Bearing-v0", grid_size=1)
    env = agym.ActiveLocalizationGymEnv(**SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan], np.float32))
    envs = agym.ActiveLocalizationVectorEnv(2, **SMALL)
    with pytest.raises(ValueError, match="one integer"):
        envs.reset(seed=[0, 1])
    with pytest.raises(ValueError, match="reset option"):
        envs.reset(options={"seed": 0})


@pytest.mark.slow
def test_stable_baselines3_td3_trains_on_the_vector_observation():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gymnasium.make("activeloc/Bearing-v0", grid_size=16, num_targets=2, max_steps=20)
    sb3_check_env(env.unwrapped, warn=False)
    model = sb3.TD3(
        "MlpPolicy",
        env,
        learning_starts=50,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300
    assert any(not torch.equal(a, b) for a, b in zip(before, model.actor.parameters(), strict=True))
    buffer = model.replay_buffer.observations[: model.replay_buffer.size(), 0]
    assert all(o in env.observation_space for o in buffer)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action in env.action_space
