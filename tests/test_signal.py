"""Learning-signal options: belief statistics and time in the observation, the information-gain
reward, n-step and prioritized replay."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from activeloc import belief as B
from activeloc import training as T
from activeloc.checkpoint import DeployedActor
from activeloc.env import ActiveLocalizationEnv
from activeloc.models import ModelSpec, StateEncoder, make_actor, make_critic, make_value
from activeloc.rewards import InformationGainReward, RewardInputs
from activeloc.transforms import BELIEF_STATS, MultimodalObservation, make_env

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
TINY = dict(num_targets=2, grid_size=16, max_steps=5)
# The image networks' paper state (the position, no vector, no extras), which a test extends
# with the one feature it is about.
PAPER_IMAGE = dict(vector=False, belief_stats=False, time_feature=False)


def with_state(spec: ModelSpec, actor, td: TensorDict) -> TensorDict:
    """``td`` with the image critic's input ``state``: :class:`StateEncoder` on the actor's
    encoder (the next observations are the same ones)."""
    td = td.clone()
    td["next"] = td.select(*spec.obs_keys).clone()
    return StateEncoder(actor, spec)(td)


def _numpy_stats(log_belief: np.ndarray, area: float):
    """Mean, std, corr, entropy of one (G, G) log histogram, written out cell by cell."""
    G = log_belief.shape[-1]
    h = np.exp(log_belief.astype(np.float64))
    p = h / h.sum()
    c = (np.arange(G) + 0.5) * area / G
    X, Y = np.meshgrid(c, c)  # X[r, c] = x of column c, Y[r, c] = y of row r
    mx, my = (p * X).sum(), (p * Y).sum()
    vx, vy = (p * (X - mx) ** 2).sum(), (p * (Y - my) ** 2).sum()
    cov = (p * (X - mx) * (Y - my)).sum()
    nz = p > 0
    ent = -(p[nz] * np.log(p[nz])).sum()
    return np.array([mx, my]), np.sqrt([vx, vy]), cov / np.sqrt(vx * vy), ent


# ------------------------------------------------------------------------- belief statistics
def test_belief_statistics_match_a_numpy_computation():
    g = torch.Generator().manual_seed(0)
    # A tilted Gaussian-like blob plus noise on a 6 x 6 grid, so x and y are correlated.
    G, area = 6, 12.0
    r, c = torch.meshgrid(torch.arange(G), torch.arange(G), indexing="ij")
    blob = -((c - 2.0) ** 2 + (r - 3.0) ** 2 - 1.2 * (c - 2.0) * (r - 3.0)) / 4.0
    lb = B.normalize(blob + 0.3 * torch.randn((3, 2, G, G), generator=g))
    st = B.statistics(lb, area)
    assert st.mean.shape == (3, 2, 2) and st.std.shape == (3, 2, 2)
    assert st.corr.shape == (3, 2) and st.entropy.shape == (3, 2)
    for i in range(3):
        for j in range(2):
            mean, std, corr, ent = _numpy_stats(lb[i, j].numpy(), area)
            np.testing.assert_allclose(st.mean[i, j].numpy(), mean, rtol=1e-5)
            np.testing.assert_allclose(st.std[i, j].numpy(), std, rtol=1e-4)
            np.testing.assert_allclose(st.corr[i, j].item(), corr, rtol=1e-4, atol=1e-6)
            np.testing.assert_allclose(st.entropy[i, j].item(), ent, rtol=1e-5)
    assert (st.corr > 0.2).all()  # the blob's tilt is seen
    shifted = B.statistics(lb - 7.5, area)  # an unnormalized log belief: the same histogram
    torch.testing.assert_close(shifted.entropy, st.entropy, atol=1e-5, rtol=0)
    torch.testing.assert_close(shifted.std, st.std)
    torch.testing.assert_close(B.entropy(lb), st.entropy)
    torch.testing.assert_close(st.mean, B.estimate(lb, area, "mean"))


def test_belief_statistics_of_one_cell_and_of_the_uniform_histogram():
    G, area = 4, 8.0
    one = torch.full((1, G, G), -1e4)
    one[0, 1, 2] = 0.0  # cell row 1 (y), column 2 (x)
    st = B.statistics(one, area)
    torch.testing.assert_close(st.mean, torch.tensor([[2.5 * 2.0, 1.5 * 2.0]]))
    assert st.std.abs().max() == 0 and st.corr.item() == 0 and st.entropy.item() == 0
    st = B.statistics(torch.zeros(1, G, G), area)
    cell = area / G
    torch.testing.assert_close(st.std, torch.full((1, 2), cell * math.sqrt((G * G - 1) / 12)))
    assert abs(st.corr.item()) < 1e-6
    assert st.entropy.item() == pytest.approx(math.log(G * G))


@pytest.mark.parametrize(
    "kw",
    [
        {"belief_stats": True},
        {"time_feature": True},
        {"belief_stats": True, "time_feature": True},
        {"belief_stats": True, "time_feature": True, "normalize": False},
        {"belief_stats": True, "time_feature": True, "sensor": "range"},
        {"belief_stats": True, "bearing_encoding": "angle"},
    ],
)
def test_multimodal_options_layout_sizes_and_specs(kw):
    env = make_env("multimodal", **TINY, batch_size=(3,), seed=1, **kw)
    check_env_specs(env)
    td = env.rollout(7, break_when_any_done=False)  # crosses a reset (max_steps 5)
    obs = td["next", "observation"]
    m = TINY["num_targets"]
    spec = ModelSpec(
        obs="multimodal",
        num_targets=m,
        sensor=kw.get("sensor", "bearing"),
        normalize=kw.get("normalize", True),
        bearing_encoding=kw.get("bearing_encoding", "cossin"),
        belief_stats=kw.get("belief_stats", False),
        time_feature=kw.get("time_feature", False),
        max_steps=TINY["max_steps"],
    )
    assert obs.shape == (3, 7, spec.observation_size())
    assert env.observation_spec["observation"].shape[-1] == spec.observation_size()
    # The paper's part comes first and is unchanged by the options.
    plain = MultimodalObservation(
        spec.sensor, 20.0, normalize=spec.normalize, bearing_encoding=spec.bearing_encoding
    )
    base = plain(td["next"].exclude("observation"))["observation"]
    width = base.shape[-1]
    torch.testing.assert_close(obs[..., :width], base)
    rest = obs[..., width:]
    if spec.time_feature:
        steps = td["next", "episode_step"].float()
        torch.testing.assert_close(rest[..., -1:], (5 - steps) / 5)
        rest = rest[..., :-1]
    if spec.belief_stats:
        st = B.statistics(td["next", "log_belief"], 20.0)
        scale = 20.0 if spec.normalize else 1.0
        ent = st.entropy / (2 * math.log(16)) if spec.normalize else st.entropy
        per = rest.unflatten(-1, (m, len(BELIEF_STATS)))
        torch.testing.assert_close(per[..., 0:2], st.mean / scale)
        torch.testing.assert_close(per[..., 2:4], st.std / scale)
        torch.testing.assert_close(per[..., 4], st.corr)
        torch.testing.assert_close(per[..., 5], ent)
    else:
        assert rest.shape[-1] == 0


def test_image_time_feature_spec_values_and_key():
    env = make_env("image", image_size=8, time_feature=True, **TINY, batch_size=(2,), seed=0)
    check_env_specs(env)
    td = env.rollout(6, break_when_any_done=False)
    assert td["time_left"][0, :, 0].tolist() == pytest.approx([1.0, 0.8, 0.6, 0.4, 0.2, 1.0])
    assert td["next", "time_left"][0, :, 0].tolist()[:5] == pytest.approx([0.8, 0.6, 0.4, 0.2, 0])
    spec = ModelSpec(obs="image", image_size=8, **{**PAPER_IMAGE, "time_feature": True})
    assert spec.obs_keys == [
        "belief_image",
        "robot_position",
        "time_left",
    ]


def test_image_belief_stats_are_the_vectors_statistics_beside_the_image():
    """``make_env("image", belief_stats=True)``: ``belief_stats`` holds the same numbers as the
    multimodal vector's statistics block, and the image actor then has a fixed m."""
    kw = dict(TINY, batch_size=(2,), seed=0)
    env = make_env("image", image_size=8, belief_stats=True, time_feature=True, **kw)
    check_env_specs(env)
    td = env.rollout(4, break_when_any_done=False)
    m, G = TINY["num_targets"], TINY["grid_size"]
    per = td["next", "belief_stats"].unflatten(-1, (m, len(BELIEF_STATS)))  # (2, 4, m, 6)
    lb = td["next", "log_belief"].numpy()
    for b, t, j in np.ndindex(2, 4, m):  # the NumPy reference, normalized as the vector's block
        mean, std, corr, ent = _numpy_stats(lb[b, t, j], 20.0)
        want = np.concatenate([mean / 20, std / 20, [corr, ent / (2 * math.log(G))]])
        np.testing.assert_allclose(per[b, t, j].numpy(), want, rtol=1e-4, atol=1e-5)
    vec = MultimodalObservation(belief_stats=True)(td["next"].clone())["observation"]
    torch.testing.assert_close(td["next", "belief_stats"], vec[..., 2 + 4 * m :])  # same block
    spec = ModelSpec(
        obs="image", image_size=8, num_targets=m, **{**PAPER_IMAGE, "belief_stats": True}
    )
    assert spec.obs_keys == ["belief_image", "robot_position", "belief_stats"]
    assert not spec.any_num_targets and ModelSpec(obs="image", **PAPER_IMAGE).any_num_targets
    torch.manual_seed(0)
    actor = make_actor(spec)
    obs = td["next"].select(*spec.obs_keys).clone()
    a1 = actor(obs.clone())["action"]
    obs["belief_stats"] = obs["belief_stats"].flip(-1)
    assert not torch.allclose(actor(obs)["action"], a1)  # the statistics reach the head


def test_image_estimates_sit_beside_the_position_and_reach_both_networks():
    """``model.estimates``: the image networks read ``target_estimate`` (the env's own key)
    as q / L next to the position; such an actor has a fixed m and a deployed one reads it."""
    m = TINY["num_targets"]
    env = make_env("image", image_size=8, time_feature=True, **dict(TINY, batch_size=(2,), seed=0))
    td = env.rollout(3, break_when_any_done=False)["next"]
    spec = ModelSpec(
        obs="image",
        image_size=8,
        num_targets=m,
        **{**PAPER_IMAGE, "time_feature": True},
        estimates=True,
    )
    assert spec.obs_keys == ["belief_image", "robot_position", "time_left", "target_estimate"]
    assert not spec.any_num_targets
    torch.manual_seed(0)
    actor = make_actor(spec)
    critic = make_critic(spec)
    obs = td.select(*spec.obs_keys).clone()
    state = actor.module[0].module.encoder(*(obs[k] for k in spec.obs_keys))
    est = state[..., 3 : 3 + 2 * m]  # after the position and the time, before the latent
    torch.testing.assert_close(est, obs["target_estimate"].flatten(-2) / 20.0)
    a1 = actor(obs.clone())["action"]
    q1 = critic(with_state(spec, actor, actor(obs.clone())))["state_action_value"]
    moved = obs.clone()
    moved["target_estimate"] = 20.0 - moved["target_estimate"]
    assert not torch.allclose(actor(moved.clone())["action"], a1)  # the estimates reach the head
    moved["action"] = a1  # and the critic, through the shared encoder's state
    assert not torch.allclose(critic(with_state(spec, actor, moved))["state_action_value"], q1)
    with pytest.raises(ValueError, match="model.estimates must be false for obs='multimodal'"):
        ModelSpec(obs="multimodal", estimates=True)
    with pytest.raises(ValueError, match="model.estimates must be true or false"):
        ModelSpec(obs="image", estimates=1)
    assert "target_estimate" in DeployedActor(spec, actor).in_keys


def test_image_vector_puts_the_multimodal_vector_beside_the_latent():
    """``model.vector``: the image env also writes the multimodal ``observation`` (with the
    statistics and the time inside it), the networks read (vector, latent), m is fixed."""
    m = TINY["num_targets"]
    spec = ModelSpec(
        obs="image",
        image_size=8,
        num_targets=m,
        vector=True,
        belief_stats=True,
        time_feature=True,
        latent_dim=4,
    )
    assert spec.obs_keys == ["belief_image", "observation"] and not spec.any_num_targets
    env = make_env("image", **spec.observation_kwargs(), **dict(TINY, batch_size=(2,), seed=0))
    check_env_specs(env)
    td = env.rollout(3, break_when_any_done=False)["next"]
    assert "time_left" not in td.keys() and "belief_stats" not in td.keys()
    want = MultimodalObservation(belief_stats=True, time_feature=True, max_steps=TINY["max_steps"])
    torch.testing.assert_close(td["observation"], want(td.clone())["observation"])
    assert td["observation"].shape[-1] == spec.observation_size()
    torch.manual_seed(0)
    actor, critic = make_actor(spec), make_critic(spec)
    obs = td.select(*spec.obs_keys).clone()
    state = actor.module[0].module.encoder(obs["belief_image"], obs["observation"])
    assert state.shape[-1] == spec.observation_size() + 4
    torch.testing.assert_close(state[..., : spec.observation_size()], obs["observation"])
    a1 = actor(obs.clone())["action"]
    moved = obs.clone()
    moved["observation"] = 1.0 - moved["observation"]
    assert not torch.allclose(actor(moved.clone())["action"], a1)
    q = critic(with_state(spec, actor, actor(obs.clone())))["state_action_value"]
    assert q.shape == (2, 3, 1)
    assert {"log_belief", "measurement", "target_estimate"} <= set(
        DeployedActor(spec, actor).in_keys
    )
    with pytest.raises(ValueError, match="model.vector must be false for obs='multimodal'"):
        ModelSpec(obs="multimodal", vector=True)
    with pytest.raises(ValueError, match="model.vector must be false with model.estimates"):
        ModelSpec(obs="image", vector=True, estimates=True)
    with pytest.raises(ValueError, match="vector=True adds the multimodal vector"):
        make_env("multimodal", vector=True, **TINY)


def test_model_spec_new_fields_default_to_the_old_layout_and_are_validated():
    old = ModelSpec(obs="multimodal", num_targets=3).to_dict()
    for key in ("belief_stats", "time_feature", "max_steps"):
        old.pop(key)  # a checkpoint written before these fields existed
    spec = ModelSpec.from_dict(old)
    assert spec.observation_size() == 2 + 4 * 3 and spec.obs_keys == ["observation"]
    both = ModelSpec(obs="multimodal", num_targets=3, belief_stats=True, time_feature=True)
    assert both.observation_size() == 2 + 10 * 3 + 1
    with pytest.raises(ValueError, match="model.belief_stats must be true or false"):
        ModelSpec(obs="image", belief_stats=1)
    with pytest.raises(ValueError, match="model.time_feature must be true or false"):
        ModelSpec(obs="multimodal", time_feature="yes")


def test_image_networks_read_the_time_next_to_the_position():
    spec = ModelSpec(
        obs="image", image_size=8, num_targets=2, **{**PAPER_IMAGE, "time_feature": True}
    )
    torch.manual_seed(0)
    actor, critic, value = make_actor(spec), make_critic(spec), make_value(spec)
    td = TensorDict(
        {
            "belief_image": torch.rand(4, 1, 8, 8),
            "robot_position": torch.rand(4, 2) * 20,
            "time_left": torch.ones(4, 1),
        },
        [4],
    )
    a1 = actor(td.clone())["action"]
    assert critic(with_state(spec, actor, actor(td.clone())))["state_action_value"].shape == (4, 1)
    assert value(td.clone())["state_value"].shape == (4, 1)
    td["time_left"] = torch.zeros(4, 1)
    assert not torch.allclose(actor(td.clone())["action"], a1)  # the time reaches the head


@pytest.mark.parametrize(
    "spec_kw, env_kw",
    [
        (
            {"obs": "multimodal", "belief_stats": True, "time_feature": True},
            {"belief_stats": True, "time_feature": True},
        ),
        (
            {"obs": "image", "image_size": 8, "image_dtype": "float32", **PAPER_IMAGE}
            | {"time_feature": True},
            {"image_size": 8, "time_feature": True},
        ),
        (
            {"obs": "image", "image_size": 8, "image_dtype": "float32", **PAPER_IMAGE}
            | {"belief_stats": True},
            {"image_size": 8, "belief_stats": True},
        ),
        (  # the image default: the multimodal vector (with statistics and time) by the latent
            {"obs": "image", "image_size": 8, "image_dtype": "float32"},
            {"image_size": 8, "vector": True, "belief_stats": True, "time_feature": True},
        ),
    ],
)
def test_deployed_actor_rebuilds_the_new_features_from_the_base_keys(spec_kw, env_kw):
    spec = ModelSpec(num_targets=2, max_steps=TINY["max_steps"], **spec_kw)
    torch.manual_seed(0)
    actor = make_actor(spec)
    env = make_env(spec.obs, **TINY, batch_size=(3,), seed=2, **env_kw)
    td = env.rollout(3, break_when_any_done=False)["next"][:, -1]  # mid-episode: step 3
    expected = actor(td.clone())["action"]
    deployed = DeployedActor(spec, actor)
    assert "target_position" not in deployed.in_keys
    base_only = td.exclude("observation", "belief_image", "time_left", "target_position")
    torch.testing.assert_close(deployed(base_only)["action"], expected)


def test_checkpoint_round_trip_with_the_new_features(tmp_path):
    from activeloc.checkpoint import FORMAT, VERSION, CheckpointError, load_actor, save_checkpoint

    spec = ModelSpec(
        obs="multimodal", num_targets=2, belief_stats=True, time_feature=True, max_steps=5
    )
    torch.manual_seed(0)
    actor = make_actor(spec)
    state = {"format": FORMAT, "version": VERSION, "model": spec.to_dict(), "actor": None}
    state["actor"] = actor.state_dict()
    save_checkpoint(state, tmp_path / "a.pt")
    tenv = make_env("multimodal", **TINY, belief_stats=True, time_feature=True, seed=4)
    base = ActiveLocalizationEnv(**TINY, seed=4)
    policy = load_actor(tmp_path / "a.pt", base)
    td_t, td_b = tenv.reset(), base.reset()
    actor.requires_grad_(False)
    for _ in range(3):  # the same episode on both envs, driven by the trained actor
        expected = actor(td_t)["action"]
        got = policy(td_b.exclude("target_position"))["action"]
        torch.testing.assert_close(got, expected)
        td_t, td_b = tenv.step(td_t)["next"], base.step(td_b.set("action", got))["next"]
    with pytest.raises(CheckpointError, match="5-step episode; the env has max_steps=9"):
        load_actor(tmp_path / "a.pt", ActiveLocalizationEnv(**{**TINY, "max_steps": 9}))


# ------------------------------------------------------------------------------ reward
def test_information_gain_on_a_hand_computed_case():
    prev = torch.zeros(1, 2, 2, 2)  # two targets, 2 x 2 grids, both uniform: H = log 4 each
    now = prev.clone()
    now[0, 0, 1] = -60.0  # target 0: the upper row ruled out, H -> log 2; target 1 unchanged
    nan = torch.full((1, 2), float("nan"))  # the truth-based inputs are never read
    r = InformationGainReward()(RewardInputs(nan, now, None, prev))
    torch.testing.assert_close(r, torch.tensor([math.log(4) - math.log(2)]))
    assert not InformationGainReward.uses_truth
    sharper = B.normalize(-((torch.arange(16.0) - 7) ** 2).view(1, 1, 4, 4) / 4)
    sharpest = sharper * 3  # the same bump, narrower
    assert InformationGainReward()(RewardInputs(nan[:, :1], sharpest, None, sharper)).item() > 0


def test_information_gain_reward_in_the_env_telescopes_to_the_entropy_drop():
    env = ActiveLocalizationEnv(**TINY, reward="info_gain", batch_size=(3,), seed=0)
    td = env.rollout(5)
    h_root = B.entropy(td["log_belief"]).sum(-1)  # (3, 5): before each step
    h_next = B.entropy(td["next", "log_belief"]).sum(-1)
    torch.testing.assert_close(td["next", "reward"][..., 0], h_root - h_next)
    total = td["next", "reward"][..., 0].sum(-1)
    torch.testing.assert_close(total, h_root[:, 0] - h_next[:, -1], atol=1e-4, rtol=1e-5)
    assert total.min() > 0  # five bearings of every target always narrow a 16 x 16 belief


# ---------------------------------------------------------------------------- replay buffer
def _cfg(overrides=(), name="config_multimodal"):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(config_name=name, overrides=list(overrides))


def _hand_batch(start: int, length: int = 8, end_at: int = 2, terminated: bool = True):
    """One env, steps start .. start + length - 1; step t has observation t, next t + 0.5 and
    reward t + 1; the episode ends at step ``end_at``."""
    t = torch.arange(start, start + length, dtype=torch.float32).view(1, length, 1)
    end = (t == end_at).bool()
    return TensorDict(
        {
            "observation": t,
            "action": torch.zeros_like(t),
            ("next", "observation"): t + 0.5,
            ("next", "reward"): t + 1,
            ("next", "done"): end,
            ("next", "terminated"): end & terminated,
            ("next", "truncated"): end & (not terminated),
        },
        [1, length],
    )


@pytest.mark.parametrize("terminated", [True, False])
def test_n_step_transitions_and_the_bootstrapped_discount(terminated):
    g = 0.5
    cfg = _cfg(["replay_buffer.n_steps=3", "optim.gamma=0.5", "replay_buffer.size=100"])
    buffer = T.make_replay_buffer(cfg, "cpu")
    buffer.extend(_hand_batch(0, terminated=terminated))  # steps 0-4 written (5-7 held back)
    buffer.extend(_hand_batch(8, terminated=terminated))  # steps 5-12
    d = buffer[:]
    assert d["observation"].view(-1).tolist() == list(range(13))
    k = d["steps_to_next_obs"].view(-1).tolist()
    assert k == [3, 2, 1] + [3] * 10  # the window stops at the episode's last step (2)
    nxt = d["next", "observation"].view(-1).tolist()
    assert nxt == [2.5, 2.5, 2.5] + [s + 2.5 for s in range(3, 13)]  # windows cross batches
    r = d["next", "reward"].view(-1)
    by_hand = [1 + g * 2 + g * g * 3, 2 + g * 3, 3] + [
        (s + 1) + g * (s + 2) + g * g * (s + 3) for s in range(3, 13)
    ]
    torch.testing.assert_close(r, torch.tensor(by_hand))
    term = d["next", "terminated"].view(-1).tolist()
    assert term == [terminated] * 3 + [False] * 10  # the window's last step decides

    # TD3 and SAC keep optim.gamma; their TD(0) estimator raises it to the window length.
    spec = T.make_model_spec(cfg)
    actor, critic = make_actor(spec), make_critic(spec)
    q_next = torch.linspace(1.0, 2.0, 13).view(13, 1)
    expected = r + (g ** torch.tensor(k, dtype=torch.float32)) * q_next.view(-1) * (
        1 - torch.tensor(term, dtype=torch.float32)
    )
    from activeloc.models import make_sac_actor

    td3_loss, _ = T.td3.make_loss(cfg, spec, actor, critic)
    sac_cfg = _cfg(["optim.gamma=0.5"], "config_sac_multimodal")
    sac_spec = T.make_model_spec(sac_cfg)  # the TanhNormal actor keeps the tanh heading
    sac_loss, _ = T.sac.make_loss(
        sac_cfg, sac_spec, make_sac_actor(sac_spec), make_critic(sac_spec)
    )
    for loss, key in ((td3_loss, "state_action_value"), (sac_loss, "state_value")):
        sample = d.clone().set(("next", key), q_next)
        target = loss.value_estimator.value_estimate(sample).view(-1)
        torch.testing.assert_close(target, expected)


def test_one_step_buffer_and_the_collected_batch_with_n_steps():
    cfg = _cfg(["env.grid_size=16", "env.num_envs=4", "env.max_steps=4"])
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, "cpu")
    batch = env.rollout(6, break_when_any_done=False)  # (4, 6), one reset inside
    one = T.make_replay_buffer(cfg, "cpu")
    one.extend(T.to_transitions(batch, spec.obs_keys))
    assert len(one) == 24 and "steps_to_next_obs" not in one[:].keys()
    torch.testing.assert_close(one[:]["observation"], batch["observation"].reshape(24, -1))
    cfg3 = _cfg(
        ["env.grid_size=16", "env.num_envs=4", "env.max_steps=4", "replay_buffer.n_steps=3"]
    )
    three = T.make_replay_buffer(cfg3, "cpu")
    three.extend(T.to_transitions(batch, spec.obs_keys))
    assert len(three) == 4 * (6 - 3)
    sample = three.sample(5)
    assert "log_belief" not in sample.keys() and (sample["steps_to_next_obs"] <= 3).all()
    with pytest.raises(ValueError, match="needs the collected batch with its time dimension"):
        three.extend(T.to_transitions(batch, spec.obs_keys).reshape(-1))


def test_prioritized_replay_weights_samples_and_follows_updated_priorities():
    from torchrl.data import TensorDictPrioritizedReplayBuffer, TensorDictReplayBuffer

    cfg = _cfg(["replay_buffer.prioritized=true", "optim.batch_size=64", "replay_buffer.size=100"])
    buffer = T.make_replay_buffer(cfg, "cpu")
    assert isinstance(buffer, TensorDictPrioritizedReplayBuffer)
    buffer.extend(_hand_batch(0, length=16, end_at=99))
    s = buffer.sample()
    assert "priority_weight" in s.keys()
    err = torch.full((2, 64), 1e-6)  # two critics; one transition gets a large error
    hot = s["index"][0].item()
    err[1, 0] = 100.0
    err[0, s["index"] == hot] = 100.0
    T.update_priorities(buffer, s, err)
    again = buffer.sample()
    assert (again["index"] == hot).float().mean() > 0.9
    uniform = T.make_replay_buffer(_cfg(["replay_buffer.size=100"]), "cpu")
    assert type(uniform) is TensorDictReplayBuffer
    uniform.extend(_hand_batch(0))
    T.update_priorities(uniform, uniform.sample(4), torch.ones(4))  # a no-op, no error


def test_replay_samples_of_a_batch_are_stored_transitions_of_the_batch_size():
    cfg = _cfg(["optim.batch_size=8", "replay_buffer.size=100"])
    buffer = T.make_replay_buffer(cfg, "cpu")
    buffer.extend(_hand_batch(0, length=16, end_at=99))
    calls = []
    sample = buffer.sample
    buffer.sample = lambda *a, **k: calls.append(k.get("batch_size")) or sample(*a, **k)
    samples = list(T.replay_samples(buffer, 5))
    assert len(samples) == 5 and all(s.shape == (8,) for s in samples)
    assert calls == [40]  # one draw for the batch's five updates
    for s in samples:  # each row a stored transition: next observation = observation + 0.5
        torch.testing.assert_close(s["next", "observation"], s["observation"] + 0.5)
        assert ((s["observation"] >= 0) & (s["observation"] < 16)).all()
    # the one draw covers the buffer as separate draws do (uniform, with replacement)
    seen = torch.cat([s["observation"].view(-1) for s in T.replay_samples(buffer, 50)])
    assert seen.unique().numel() == 16


def test_prioritized_replay_samples_each_update_after_the_last_priorities():
    cfg = _cfg(["replay_buffer.prioritized=true", "optim.batch_size=64", "replay_buffer.size=100"])
    buffer = T.make_replay_buffer(cfg, "cpu")
    buffer.extend(_hand_batch(0, length=16, end_at=99))
    samples = T.replay_samples(buffer, 2)  # one draw per update, not one per batch
    first = next(samples)
    hot = first["index"][0].item()
    err = torch.where(first["index"] == hot, 100.0, 1e-6)
    T.update_priorities(buffer, first, err)
    second = next(samples)  # drawn after the priorities changed
    assert (second["index"] == hot).float().mean() > 0.9


@pytest.mark.parametrize(
    "override, message",
    [
        ("replay_buffer.n_steps=0", "replay_buffer.n_steps must be an integer >= 1"),
        ("replay_buffer.prioritized=yes", "replay_buffer.prioritized must be true or false"),
        ("replay_buffer.prioritized=true replay_buffer.beta=2", "replay_buffer.beta must be"),
        ("model.belief_stats=1", "model.belief_stats must be true or false"),
    ],
)
def test_config_rejects_bad_signal_fields(override, message):
    with pytest.raises(T.ConfigError, match=message):
        T.validate_config(_cfg(override.split()), obs="multimodal")


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, cfg_name",
    [("td3_multimodal", "config_multimodal"), ("sac_multimodal", "config_sac_multimodal")],
)
def test_the_recipes_train_on_prioritized_replay_and_write_the_td_errors_back(
    name, cfg_name, tmp_path, monkeypatch
):
    from test_recipes import config, recipe
    from torchrl.data import TensorDictPrioritizedReplayBuffer

    calls = []
    original = T.update_priorities

    def spy(buffer, sample, err):
        calls.append((type(buffer), sample.get("priority_weight"), err))
        original(buffer, sample, err)

    monkeypatch.setattr(T, "update_priorities", spy)
    cfg = config(cfg_name, [f"run_dir={tmp_path}", "replay_buffer.prioritized=true"])
    out = recipe(name).train(cfg)
    assert out["progress"]["updates"] == len(calls) > 0
    for kind, weight, err in calls:
        assert kind is TensorDictPrioritizedReplayBuffer
        assert weight is not None and weight.shape == (cfg.optim.batch_size,)
        # per sample, or per critic and sample (TD3's twins; update_priorities keeps the larger)
        assert err.shape in (weight.shape, (2, *weight.shape))
        assert torch.isfinite(err).all() and (err >= 0).all()
    assert len({round(float(e.sum()), 6) for _, _, e in calls}) > 1  # errors of real updates
