"""The TD3 recipes' update (``recipes/td3_image.py``'s ``make_update``: TorchRL's TD3Loss and
SoftUpdate in the loop): n-step bootstraps, the shared image encoder's gradients, fine-tuning's
anchor term and frozen actor, prioritized weights, checkpoints, and the atan2 heading."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.checkpoint import CheckpointError
from activeloc.models import ModelSpec, make_actor, make_sac_actor

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))
from td3_image import make_update  # noqa: E402

SMALL = ["env.grid_size=16", "model.hidden=[32,32]", "optim.batch_size=16"]
IMAGE = ["model.image_size=16", "model.encoder_hidden=[32,32]", "model.latent_dim=8"]


def config(obs: str, *overrides):
    name = {"multimodal": "config_multimodal", "image": "config_image"}[obs]
    extra = IMAGE if obs == "image" else []
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(name, overrides=[*SMALL, *extra, *overrides])


def build(obs: str, *overrides, anchor_seed=None):
    """The recipe's pieces for a small config: ``(cfg, spec, parts, update)``, ``parts`` the
    networks, loss, target updater and optimizers."""
    cfg = config(obs, *overrides)
    spec = T.make_model_spec(cfg)
    torch.manual_seed(0)
    actor, encoder, policy, critic = T.td3.make_networks(spec)
    anchor = None
    if cfg.optim.bc_coef > 0:
        source = actor
        if anchor_seed is not None:
            torch.manual_seed(anchor_seed)
            source = make_actor(spec)
        anchor = T.td3.make_anchor(cfg, source, None)
    loss, target_updater = T.td3.make_loss(cfg, spec, policy, critic)
    optim = T.td3.make_optimizers(cfg, loss, encoder)
    parts = dict(actor=actor, encoder=encoder, policy=policy, loss=loss, optim=optim)
    parts.update(target_updater=target_updater, anchor=anchor)
    update = make_update(cfg, loss, target_updater, optim, encoder, policy, anchor)
    return cfg, spec, parts, update


def sample(spec, n=16, seed=1) -> TensorDict:
    g = torch.Generator().manual_seed(seed)

    def obs():
        out = {"observation": torch.rand(n, spec.observation_size(), generator=g)}
        if spec.obs == "image":
            s = spec.image_size
            out["belief_image"] = torch.randint(
                0, 256, (n, 1, s, s), generator=g, dtype=torch.uint8
            )
        return out

    terminated = torch.rand(n, 1, generator=g) < 0.2
    nxt = {**obs(), "reward": -torch.rand(n, 1, generator=g), "terminated": terminated}
    nxt.update(done=terminated.clone(), truncated=torch.zeros(n, 1, dtype=torch.bool))
    action = (torch.rand(n, 1, generator=g) * 2 - 1) * math.pi
    return TensorDict({**obs(), "action": action, "next": nxt}, batch_size=[n])


class Env:  # what training_state reads of the env: the base env's generator
    class base_env:
        rng = torch.Generator().manual_seed(0)


class Log:  # and of the logger
    history = {}

    def wandb_id(self):
        return None


def snapshot(module) -> dict:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def changed(before: dict, module) -> set:
    return {k for k, v in module.state_dict().items() if not torch.equal(v, before[k])}


def expected_critic_loss(parts, td, gamma, noise_seed):
    """The twin-critic loss by hand, from the loss's networks before the update: the target
    ``r + gamma ** steps_to_next_obs * (1 - terminated) * min_i Q'_i(s', pi'(s') + noise)``."""
    loss = parts["loss"]
    td = td.clone()
    if parts["encoder"] is not None:
        td = parts["encoder"](td)
    with torch.no_grad():
        torch.manual_seed(noise_seed)
        action = td["action"]
        noise = (torch.randn_like(action) * loss.policy_noise).clamp(
            -loss.noise_clip, loss.noise_clip
        )
        nxt = td["next"].clone()
        with loss.target_actor_network_params.to_module(loss.actor_network):
            nxt = loss.actor_network(nxt)
        nxt["action"] = (nxt["action"] + noise).clamp(loss.min_action, loss.max_action)
        qs = []
        for i in range(2):
            with loss.target_qvalue_network_params[i].to_module(loss.qvalue_network):
                qs.append(loss.qvalue_network(nxt.clone())["state_action_value"])
        next_q = torch.stack(qs).amin(0)
        steps = td.get("steps_to_next_obs", torch.ones_like(next_q)).reshape(next_q.shape)
        not_done = (~td["next", "terminated"]).float()
        target = td["next", "reward"] + gamma**steps * not_done * next_q
        total = 0.0
        for i in range(2):
            with loss.qvalue_network_params[i].to_module(loss.qvalue_network):
                q = loss.qvalue_network(td.clone())["state_action_value"]
            total = total + (q - target).pow(2).mean()
    return total


@pytest.mark.parametrize("obs", ["multimodal", "image"])
def test_critic_step_is_td3s_twin_critic_loss_on_the_smoothed_target(obs):
    cfg, spec, parts, update = build(obs)
    td = sample(spec)
    want = expected_critic_loss(parts, td, cfg.optim.gamma, noise_seed=7)
    torch.manual_seed(7)
    got = update(td.clone(), update_actor=False)
    torch.testing.assert_close(got["train/q_loss"], want, atol=1e-5, rtol=1e-5)
    assert got["td_error"].shape == (2, td.shape[0])


def test_n_step_batch_bootstraps_with_gamma_to_the_steps_taken():
    """A hand-built 3-step batch through the recipe's replay buffer (TorchRL's
    MultiStepTransform): its rewards are the discounted 3-step sums and the update's target
    discounts the bootstrap by gamma ** 3 (gamma ** k where the episode ends first)."""
    cfg, spec, parts, update = build("multimodal", "replay_buffer.n_steps=3")
    gamma, n_envs, steps = cfg.optim.gamma, 2, 8
    g = torch.Generator().manual_seed(3)
    obs = torch.rand(n_envs, steps + 1, spec.observation_size(), generator=g)
    rewards = -torch.rand(n_envs, steps, 1, generator=g)
    done = torch.zeros(n_envs, steps, 1, dtype=torch.bool)
    done[:, 3] = done[:, 7] = True  # two 4-step episodes, cut by the time limit (truncated)
    rollout = TensorDict(
        {
            "observation": obs[:, :-1],
            "action": torch.rand(n_envs, steps, 1, generator=g),
            "next": {
                "observation": obs[:, 1:],
                "reward": rewards,
                "done": done,
                "terminated": torch.zeros_like(done),
                "truncated": done.clone(),
            },
        },
        batch_size=[n_envs, steps],
    )
    buffer = T.make_replay_buffer(cfg, "cpu")
    buffer.extend(rollout)
    stored = buffer[:]  # the last n - 1 steps of each row wait for the next batch
    assert len(stored) == n_envs * (steps - 3)
    first = stored[0]  # env 0, step 0: three rewards, the observation three steps on
    torch.testing.assert_close(
        first["next", "reward"], rewards[0, 0] + gamma * rewards[0, 1] + gamma**2 * rewards[0, 2]
    )
    torch.testing.assert_close(first["next", "observation"], obs[0, 3])
    k = stored["steps_to_next_obs"].flatten()
    assert k.max() == 3 and k.min() == 1  # the windows at the episode's end are shorter

    want = expected_critic_loss(parts, stored, gamma, noise_seed=11)
    one_step = stored.exclude("steps_to_next_obs")
    wrong = expected_critic_loss(parts, one_step, gamma, noise_seed=11)
    torch.manual_seed(11)
    got = update(stored.clone(), update_actor=False)["train/q_loss"]
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
    assert not torch.allclose(got, wrong, atol=1e-4)  # plain gamma would be another loss


def test_shared_encoder_is_trained_by_the_critic_loss_and_never_by_the_actor_loss():
    cfg, spec, parts, _ = build("image")
    loss, encoder = parts["loss"], parts["encoder"]
    td = encoder(sample(spec))
    critic_loss, _ = loss.value_loss(td)
    critic_loss.backward()
    grads = [p.grad for p in encoder.parameters()]
    assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0
    for p in encoder.parameters():
        p.grad = None
    actor_loss, _ = loss.actor_loss(td.detach())
    actor_loss.backward()
    assert all(p.grad is None for p in encoder.parameters())
    head = [p.grad for p in parts["policy"].parameters()]
    assert all(g is not None for g in head) and sum(g.abs().sum() for g in head) > 0


def test_image_update_trains_the_deployed_actor_through_one_encoder():
    """The encoder is the critic optimizer's and the actor head the actor optimizer's; the
    deployed actor (encoder + head) is what changes, with no second copy of the encoder."""
    cfg, spec, parts, update = build("image")
    actor, encoder, optim = parts["actor"], parts["encoder"], parts["optim"]
    enc = {id(p) for p in encoder.parameters()}
    assert enc <= {id(p) for p in actor.parameters()}
    assert enc <= {id(p) for g in optim["critic"].param_groups for p in g["params"]}
    assert not enc & {id(p) for g in optim["actor"].param_groups for p in g["params"]}
    assert not enc & {id(p) for p in parts["loss"].parameters()}  # the loss holds heads only
    before = snapshot(actor)
    td = sample(spec)
    for step in range(2):
        update(td.clone(), update_actor=step == 1)
    moved = changed(before, actor)
    assert any(".encoder." in k for k in moved) and any(".head." in k for k in moved)


def test_frozen_actor_moves_the_critics_and_targets_but_not_the_actor():
    cfg, spec, parts, update = build("multimodal")
    loss = parts["loss"]
    before = snapshot(loss)
    out = update(sample(spec), update_actor=True, train_actor=False)
    assert "train/actor_loss" not in out
    moved = changed(before, loss)
    assert not any(k.startswith("actor_network_params") for k in moved)
    assert any(k.startswith("qvalue_network_params") for k in moved)
    assert any(k.startswith("target_qvalue_network_params") for k in moved)


def test_priority_weights_weight_the_critic_loss():
    cfg, spec, parts, update = build("multimodal")
    td = sample(spec)
    td["priority_weight"] = torch.linspace(0.1, 2.0, td.shape[0])
    torch.manual_seed(7)
    weighted = update(td.clone(), update_actor=False)
    _, _, _, update2 = build("multimodal")
    torch.manual_seed(7)
    plain = update2(td.exclude("priority_weight"), update_actor=False)
    assert not torch.allclose(weighted["train/q_loss"], plain["train/q_loss"])
    torch.testing.assert_close(weighted["td_error"], plain["td_error"])


def test_anchor_at_the_actor_itself_changes_nothing():
    """1 - cos has zero value and zero gradient at the anchor: a first step anchored to the
    actor's own weights is the plain TD3 step."""
    init = ["init_from=" + __file__, "optim.bc_coef=0.8"]
    _, spec, plain_parts, plain = build("multimodal")
    _, _, parts, anchored = build("multimodal", *init)
    td = sample(spec)
    torch.manual_seed(3)
    want = plain(td.clone(), update_actor=True)
    torch.manual_seed(3)
    got = anchored(td.clone(), update_actor=True)
    assert got.pop("train/anchor_loss") == 0
    for key in want:
        torch.testing.assert_close(got[key], want[key], atol=0, rtol=0)
    for (k, a), (_, b) in zip(
        plain_parts["actor"].state_dict().items(), parts["actor"].state_dict().items(), strict=True
    ):
        torch.testing.assert_close(a, b, atol=1e-7, rtol=0, msg=k)


def test_anchor_term_is_td3_bc_with_the_periodic_heading_loss():
    init = ["init_from=" + __file__, "optim.bc_coef=0.8"]
    cfg, spec, parts, update = build("multimodal", *init, anchor_seed=5)
    td = sample(spec)
    obs = td.select("observation")
    with torch.no_grad():
        heading = parts["actor"](obs.clone())["action"]
        anchor_heading = parts["anchor"](obs.clone())["action"]
    away = (1 - torch.cos(heading - anchor_heading)).mean()
    assert away > 0.05  # two random actors disagree, so the term is not trivially zero
    got = update(td.clone(), update_actor=True)
    loss = parts["loss"]
    with torch.no_grad():  # the first critic as the actor step read it (after the critic step)
        scored = obs.clone().set("action", heading)
        with loss.qvalue_network_params[0].to_module(loss.qvalue_network):
            q = loss.qvalue_network(scored)["state_action_value"]
    torch.testing.assert_close(got["train/anchor_loss"], q.abs().mean() * away, rtol=1e-5, atol=0)
    want = -q.mean() + 0.8 * q.abs().mean() * away
    torch.testing.assert_close(got["train/actor_loss"], want, rtol=1e-5, atol=1e-6)


def test_a_strong_anchor_pulls_the_actor_toward_the_anchor_headings():
    init = ["init_from=" + __file__, "optim.bc_coef=50"]
    _, spec, parts, update = build("multimodal", *init, anchor_seed=5)
    obs = sample(spec).select("observation")

    def away():
        with torch.no_grad():
            a = parts["actor"](obs.clone())["action"]
            return (1 - torch.cos(a - parts["anchor"](obs.clone())["action"])).mean()

    first = away()
    for _ in range(40):
        update(sample(spec), update_actor=True)
    assert away() < 0.3 * first


def test_bc_coef_needs_init_from_and_a_resumed_anchor():
    with pytest.raises(T.ConfigError, match="optim.bc_coef > 0 .* needs init_from"):
        T.td3.validate(config("multimodal", "optim.bc_coef=0.5"))
    cfg = config("multimodal", "init_from=" + __file__, "optim.bc_coef=0.5")
    actor = make_actor(T.make_model_spec(cfg))
    with pytest.raises(CheckpointError, match="no anchor actor"):
        T.td3.make_anchor(cfg, actor, {"actor": {}})
    assert T.td3.make_anchor(config("multimodal"), actor, None) is None


@pytest.mark.parametrize(
    "override, match",
    [
        ("optim.policy_noise=-1", "optim.policy_noise must be a finite number >= 0"),
        ("optim.policy_update_delay=0", "optim.policy_update_delay must be an integer >= 1"),
    ],
)
def test_td3_fields_are_validated(override, match):
    with pytest.raises(T.ConfigError, match=match):
        T.validate_config(config("multimodal", override), obs="multimodal", algorithm="td3")


@pytest.mark.parametrize("obs", ["multimodal", "image"])
def test_training_state_reloads_into_fresh_objects(obs, tmp_path):
    cfg, spec, parts, update = build(obs)
    td = sample(spec)
    for step in range(4):
        update(td.clone(), update_actor=step % 2 == 1)

    state = C.training_state(
        cfg, spec, parts["actor"], parts["loss"], parts["optim"], Env, {"frames": 1}, Log(),
        algorithm="td3",
    )  # fmt: skip
    C.save_checkpoint(state, tmp_path / "last.pt")
    _, _, fresh, _ = build(obs)
    with torch.no_grad():  # make sure the reload is what sets the weights
        for p in fresh["actor"].parameters():
            p.add_(1.0)
    saved = C.load_checkpoint(tmp_path / "last.pt")
    C.restore_training_state(saved, fresh["loss"], fresh["optim"], Env, actor=fresh["actor"])
    for k, v in parts["actor"].state_dict().items():
        torch.testing.assert_close(fresh["actor"].state_dict()[k], v, atol=0, rtol=0, msg=k)
    for k, v in parts["loss"].state_dict().items():
        torch.testing.assert_close(fresh["loss"].state_dict()[k], v, atol=0, rtol=0, msg=k)


def test_a_loss_state_for_other_networks_is_refused_by_name():
    _, _, parts, _ = build("image")
    saved = dict(parts["loss"].state_dict())
    del saved[next(k for k in saved if k.startswith("qvalue_network_params"))]
    with pytest.raises(CheckpointError, match="does not fit these networks: missing"):
        C.load_loss_state(parts["loss"], saved)


def test_atan2_heading_actor_covers_the_circle_without_a_seam():
    spec = ModelSpec(obs="multimodal", num_targets=2, heading="atan2")
    actor = make_actor(spec)
    last = actor[0].module.head[-1]
    headings = torch.linspace(-math.pi + 0.01, math.pi - 0.01, 9)
    td = TensorDict({"observation": torch.zeros(1, spec.observation_size())}, batch_size=[1])
    for h in headings:
        with torch.no_grad():
            last.weight.zero_()
            last.bias.copy_(torch.stack((torch.cos(h), torch.sin(h))) * 5)
        torch.testing.assert_close(actor(td.clone())["action"][0, 0], h, atol=1e-5, rtol=0)
    # the gradient of the heading w.r.t. the output layer is never zero (no saturation)
    td2 = TensorDict({"observation": torch.rand(4, spec.observation_size())}, batch_size=[4])
    actor(td2)["action"].sum().backward()
    assert last.bias.grad.abs().sum() > 0


def test_old_spec_without_a_field_reads_the_01_default():
    old = ModelSpec(obs="multimodal", num_targets=2).to_dict()
    for key in ("heading", "activation", "vector"):
        del old[key]
    old["shared_encoder"] = True  # a retired field: dropped
    spec = ModelSpec.from_dict(old)
    assert (spec.heading, spec.activation, spec.vector) == ("tanh", "tanh", False)
    assert make_actor(spec)[0].module.head[-1].out_features == 1
    with pytest.raises(ValueError, match="model.heading must be one of"):
        ModelSpec(obs="multimodal", heading="sin")
    with pytest.raises(ValueError, match="model.heading must be 'tanh'"):
        make_sac_actor(ModelSpec(obs="multimodal", heading="atan2"))
    with pytest.raises(ValueError, match="unknown model spec field"):
        ModelSpec.from_dict({**old, "frobnicate": 1})


def test_init_from_takes_a_shipped_actor_by_name():
    from activeloc import pretrained

    name = pretrained.names()[0]
    cfg = config("multimodal", f"init_from=pretrained:{name}", "model.activation=tanh")
    T.td3.validate(cfg)  # the name resolves to the shipped file
    with pytest.raises(T.ConfigError, match="init_from: unknown pretrained actor 'nope'"):
        T.td3.validate(config("multimodal", "init_from=pretrained:nope"))


def test_the_anchor_is_saved_and_resumes_as_the_same_actor(tmp_path):
    init = ["init_from=" + __file__, "optim.bc_coef=0.8"]
    cfg, spec, parts, _ = build("multimodal", *init, anchor_seed=5)

    state = C.training_state(
        cfg, spec, parts["actor"], parts["loss"], parts["optim"], Env, {"frames": 1}, Log(),
        algorithm="td3", anchor=parts["anchor"],
    )  # fmt: skip
    C.save_checkpoint(state, tmp_path / "last.pt")
    saved = C.load_checkpoint(tmp_path / "last.pt")
    again = T.td3.make_anchor(cfg, parts["actor"], saved)  # a resumed run: the saved weights
    obs = sample(spec).select("observation")
    with torch.no_grad():
        want = parts["anchor"](obs.clone())["action"]
        torch.testing.assert_close(again(obs.clone())["action"], want, atol=0, rtol=0)
        assert not torch.allclose(parts["actor"](obs.clone())["action"], want)
