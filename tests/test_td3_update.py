"""TD3Update (the recipes' update) against TorchRL's TD3Loss, fused and compiled variants, and
the atan2 heading of the TD3 actor."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.checkpoint import CheckpointError
from activeloc.models import ModelSpec, make_actor, make_critic, make_sac_actor

ROOT = Path(__file__).resolve().parents[1]
BASE = {
    "env": {"num_targets": 2, "sensor": "bearing", "grid_size": 16},
    "optim": {
        "batch_size": 16,
        "lr_actor": 1e-3,
        "lr_critic": 1e-3,
        "weight_decay": 0.0,
        "gamma": 0.95,
        "loss_function": "l2",
        "target_update_polyak": 0.9,
        "policy_update_delay": 2,
        "policy_noise": 0.4,
        "noise_clip": 1.0,
    },
}


def setup(obs, model=(), optim=()):
    cfg = OmegaConf.create(BASE)
    cfg.model = {"obs": obs, "image_size": 16, "hidden": [32, 32], **dict(model)}
    if obs == "image":
        cfg.model.encoder_hidden = [32, 32]
        cfg.model.latent_dim = 16
    cfg.optim.merge_with(dict(optim))
    spec = T.make_model_spec(cfg)
    torch.manual_seed(0)
    actor = make_actor(spec)
    critic = make_critic(spec, actor=actor)  # the actor's encoder with model.shared_encoder
    loss, target_updater = T.td3.make_loss(cfg, spec, actor, critic)
    return cfg, spec, actor, loss, target_updater, T.td3.make_optimizers(cfg, loss)


def sample(spec, n=16) -> TensorDict:
    g = torch.Generator().manual_seed(1)

    def obs():
        if spec.obs == "multimodal":
            return {"observation": torch.rand(n, spec.observation_size(), generator=g)}
        s = spec.image_size
        return {
            "belief_image": torch.randint(0, 256, (n, 1, s, s), generator=g, dtype=torch.uint8),
            "robot_position": torch.rand(n, 2, generator=g) * 20,
        }

    terminated = torch.rand(n, 1, generator=g) < 0.2
    nxt = {**obs(), "reward": -torch.rand(n, 1, generator=g), "terminated": terminated}
    nxt.update(done=terminated.clone(), truncated=torch.zeros(n, 1, dtype=torch.bool))
    action = (torch.rand(n, 1, generator=g) * 2 - 1) * math.pi
    return TensorDict({**obs(), "action": action, "next": nxt}, batch_size=[n])


def assert_states_close(a, b, atol):
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for key in sa:
        torch.testing.assert_close(sa[key], sb[key], atol=atol, rtol=0, msg=key)


@pytest.mark.parametrize(
    "obs, model, optim",
    [
        ("multimodal", {"heading_scale": 1.0}, {}),
        ("multimodal", {"heading_scale": 2.0}, {"loss_function": "smooth_l1"}),
        ("image", {"heading_scale": 2.0}, {"loss_function": "l1"}),
    ],
)
def test_update_matches_torchrl_td3_loss(obs, model, optim):
    """Same seed, same sample: the same losses, parameters and target parameters as TD3Loss."""
    ref = setup(obs, model, optim)
    ours = setup(obs, model, optim)
    update = T.td3.TD3Update(ours[0], ours[1], ours[3], ours[5])
    td = sample(ref[1])
    for step in range(4):
        update_actor = step % 2 == 1
        torch.manual_seed(100 + step)  # the target smoothing noise
        want = T.td3.torchrl_update(ref[3], ref[4], ref[5])(td, update_actor)
        torch.manual_seed(100 + step)
        got = update(td, update_actor)
        got.pop("td_error")
        assert want.keys() == got.keys()
        for key in want:
            torch.testing.assert_close(got[key], want[key], atol=1e-5, rtol=1e-5)
    # the target copies moved (so the comparison below is not of untouched tensors) ...
    key = "target_qvalue_network_params.module.head.0.bias"
    assert not torch.equal(ours[3].state_dict()[key], setup(obs, model, optim)[3].state_dict()[key])
    # ... and every parameter and target agrees with TD3Loss's to float rounding
    assert_states_close(ref[3], ours[3], atol=1e-5)


def test_fused_adam_matches_foreach_adam():
    plain = setup("multimodal", optim={"fused": False})
    fused = setup("multimodal", optim={"fused": True})
    assert fused[5]["critic"].defaults["fused"] and not plain[5]["critic"].defaults["fused"]
    td = sample(plain[1])
    updates = [T.td3.TD3Update(c[0], c[1], c[3], c[5]) for c in (plain, fused)]
    for step in range(4):
        for update in updates:
            torch.manual_seed(step)
            update(td, step % 2 == 1)
    assert_states_close(plain[3], fused[3], atol=1e-5)


# Compiling (inductor's C++ build) takes minutes on a loaded 2-core machine: opt-in.
@pytest.mark.integration
def test_compiled_update_matches_eager(monkeypatch):
    # Inductor draws its own random numbers unless told to use eager's generator; the target
    # smoothing noise must be the same draw for the two updates to agree.
    import torch._inductor.config as inductor_config

    monkeypatch.setattr(inductor_config, "fallback_random", True)
    eager = setup("multimodal", optim={"compile": False})
    compiled = setup("multimodal", optim={"compile": True})
    td = sample(eager[1])
    updates = [T.td3.TD3Update(c[0], c[1], c[3], c[5]) for c in (eager, compiled)]
    assert updates[1]._critic_step is not updates[1].critic_step  # really wrapped
    for step in range(3):
        for update in updates:
            torch.manual_seed(step)
            update(td, step % 2 == 1)
    assert_states_close(eager[3], compiled[3], atol=1e-5)


@pytest.mark.parametrize("key", ["compile", "fused"])
def test_optim_switches_are_validated(key):
    cfg = OmegaConf.load(ROOT / "recipes" / "config_multimodal.yaml")
    cfg.optim[key] = "yes"
    with pytest.raises(T.ConfigError, match=f"optim.{key} must be true or false"):
        T.validate_config(cfg, obs="multimodal", algorithm="td3")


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


def test_old_spec_without_heading_field_builds_the_tanh_actor():
    old = ModelSpec(obs="multimodal", num_targets=2).to_dict()
    del old["heading"]
    spec = ModelSpec.from_dict(old)
    assert spec.heading == "tanh"
    assert make_actor(spec)[0].module.head[-1].out_features == 1
    with pytest.raises(ValueError, match="model.heading must be one of"):
        ModelSpec(obs="multimodal", heading="sin")
    with pytest.raises(ValueError, match="model.heading must be 'tanh'"):
        make_sac_actor(ModelSpec(obs="multimodal", heading="atan2"))


def test_atan2_update_runs_and_learns_toward_the_critic():
    cfg, spec, actor, loss, _, optim = setup("multimodal", model={"heading": "atan2"})
    update = T.td3.TD3Update(cfg, spec, loss, optim)
    td = sample(spec)
    before = {k: v.clone() for k, v in loss.actor_network_params.flatten_keys().items()}
    for step in range(4):
        out = update(td, step % 2 == 1)
    assert torch.isfinite(out["train/actor_loss"])
    after = loss.actor_network_params.flatten_keys()
    assert any(not torch.equal(before[k], after[k]) for k in before)
    assert (actor(td.select("observation"))["action"].abs() <= math.pi + 1e-6).all()


def test_priority_weights_and_td_errors_match_torchrl():
    """With prioritized replay's ``priority_weight`` in the sample, the critic loss is TD3Loss's
    weighted mean, and ``td_error`` is the square root of its per-critic squared error (max)."""
    ref = setup("multimodal")
    ours = setup("multimodal")
    update = T.td3.TD3Update(ours[0], ours[1], ours[3], ours[5])
    td = sample(ref[1])
    td["priority_weight"] = torch.linspace(0.1, 2.0, td.shape[0])
    torch.manual_seed(7)
    want, meta = ref[3].value_loss(td.clone())
    torch.manual_seed(7)
    got = update(td.clone(), update_actor=False)
    torch.testing.assert_close(got["train/q_loss"], want.detach(), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(got["td_error"], meta["td_error"].sqrt().amax(0), atol=1e-5, rtol=0)
    # the weights matter: without them the same sample gives the plain mean, another number
    plain = setup("multimodal")
    torch.manual_seed(7)
    unweighted = T.td3.TD3Update(plain[0], plain[1], plain[3], plain[5])(
        td.exclude("priority_weight"), update_actor=False
    )
    assert not torch.allclose(unweighted["train/q_loss"], got["train/q_loss"])
    torch.testing.assert_close(unweighted["td_error"], got["td_error"])


def test_frozen_actor_moves_the_targets_but_not_the_actor():
    cfg, spec, actor, loss, _, optim = setup("multimodal")
    update = T.td3.TD3Update(cfg, spec, loss, optim)
    before = {k: v.clone() for k, v in loss.state_dict().items()}
    out = update(sample(spec), update_actor=True, train_actor=False)
    assert "train/actor_loss" not in out
    after = loss.state_dict()
    for key, value in before.items():
        changed = not torch.equal(after[key], value)
        if key.startswith("actor_network_params"):
            assert not changed, key  # the actor keeps its weights
        elif key.startswith("qvalue_network_params") and key.endswith("weight"):
            assert changed, key  # the critics learned
    target = "target_qvalue_network_params.module.head.0.bias"
    assert not torch.equal(after[target], before[target])  # ... and the targets followed


def _anchored(bc_coef, anchor_seed=None):
    """A TD3Update with ``optim.bc_coef``, anchored to the actor itself or, with
    ``anchor_seed``, to another randomly initialized actor of the same networks."""
    cfg, spec, actor, loss, _, optim = setup(
        "multimodal", model={"heading": "atan2"}, optim={"bc_coef": bc_coef}
    )
    source = actor
    if anchor_seed is not None:
        torch.manual_seed(anchor_seed)
        source = make_actor(spec)
    anchor = T.td3.make_anchor(cfg, source, None)
    return spec, actor, source, T.td3.TD3Update(cfg, spec, loss, optim, anchor)


def test_anchor_at_the_actor_itself_changes_nothing():
    """1 - cos has zero value and zero gradient at the anchor: a first step anchored to the
    actor's own weights is the plain TD3 step."""
    cfg, spec, _, loss, _, optim = setup("multimodal", model={"heading": "atan2"})
    plain = T.td3.TD3Update(cfg, spec, loss, optim)
    *_, anchored = _anchored(0.8)
    td = sample(spec)
    torch.manual_seed(3)
    want = plain(td, update_actor=True)
    torch.manual_seed(3)
    got = anchored(td, update_actor=True)
    assert got.pop("train/anchor_heading_loss") == 0
    for key in want:
        torch.testing.assert_close(got[key], want[key], atol=0, rtol=0)
    for key, value in plain.actor_params.items():
        torch.testing.assert_close(anchored.actor_params[key], value, atol=1e-7, rtol=0)


def test_anchor_term_is_td3_bc_with_the_periodic_heading_loss():
    spec, actor, anchor_actor, update = _anchored(0.8, anchor_seed=5)
    td = sample(spec)
    obs = td.select("observation")
    with torch.no_grad():
        heading = actor(obs.clone())["action"]
        anchor_heading = anchor_actor(obs.clone())["action"]
    got = update(td, update_actor=True)
    with torch.no_grad():  # the critic the actor step read: after this update's critic step
        q = update._twin_q(update.critic_params, (obs["observation"],), heading)[0]
    away = (1 - torch.cos(heading - anchor_heading)).mean()
    assert away > 0.05  # two random actors disagree, so the term is not trivially zero
    want = -q.mean() + 0.8 * q.abs().mean() * away
    torch.testing.assert_close(got["train/anchor_heading_loss"], away, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(got["train/actor_loss"], want, atol=1e-6, rtol=1e-5)


def test_a_strong_anchor_pulls_the_actor_toward_the_anchor_headings():
    spec, *_, update = _anchored(50.0, anchor_seed=5)
    td = sample(spec)
    first = update(td, update_actor=True)["train/anchor_heading_loss"]
    for _ in range(40):
        last = update(td, update_actor=True)["train/anchor_heading_loss"]
    assert last < 0.3 * first


def test_an_anchor_is_passed_exactly_when_bc_coef_is_set():
    cfg, spec, actor, loss, _, optim = setup("multimodal", optim={"bc_coef": 0.5})
    with pytest.raises(ValueError, match="exactly when optim.bc_coef > 0"):
        T.td3.TD3Update(cfg, spec, loss, optim)
    assert T.td3.make_anchor(OmegaConf.create({"optim": {"bc_coef": 0.0}}), actor, None) is None
    with pytest.raises(CheckpointError, match="no anchor actor"):
        T.td3.make_anchor(cfg, actor, {"actor": {}})


# ---------------------------------------------------------------- model.shared_encoder (image)
SHARED = {"shared_encoder": True, "heading": "atan2", "time_feature": True}


def shared_sample(spec, n=16) -> TensorDict:
    td = sample(spec, n)
    g = torch.Generator().manual_seed(2)
    td["time_left"] = torch.rand(n, 1, generator=g)
    td["next", "time_left"] = torch.rand(n, 1, generator=g)
    return td


def test_shared_encoder_is_one_set_of_parameters_held_by_the_critic_optimizer():
    cfg, spec, actor, loss, _, optim = setup("image", SHARED)
    encoder = dict(actor[0].module.encoder.named_parameters())
    qvalue = loss.qvalue_network_params.flatten_keys(".")
    for name, p in encoder.items():  # both critics read the actor's tensors, no copy of their own
        view = qvalue[f"module.encoder.{name}"]
        assert view.shape == (2, *p.shape) and view.data_ptr() == p.data_ptr(), name
    held = {id(p) for opt in ("critic", "actor") for g in optim[opt].param_groups
            for p in g["params"]}  # fmt: skip
    in_critic = {id(p) for g in optim["critic"].param_groups for p in g["params"]}
    in_actor = {id(p) for g in optim["actor"].param_groups for p in g["params"]}
    assert all(id(p) in in_critic and id(p) not in in_actor for p in encoder.values())
    head = actor[0].module.head.parameters()
    assert all(id(p) in in_actor for p in head) and held == in_critic | in_actor
    # the unshared image critics keep their own encoders
    plain = setup("image", {"heading": "atan2"})
    assert plain[3].qvalue_network_params.flatten_keys(".")["module.encoder.fc.0.0.weight"].shape[
        0
    ] == 2 and all(p.requires_grad for p in plain[3].qvalue_network_params.values(True, True))


def test_shared_encoder_critic_step_matches_the_full_networks_and_trains_the_encoder():
    """The critic loss and its gradients, against the whole actor and critic modules called on
    the loss's parameters (the update itself calls the encoder and the heads apart)."""
    from torch.func import functional_call

    cfg, spec, actor, loss, _, optim = setup("image", SHARED)
    update = T.td3.TD3Update(cfg, spec, loss, optim)
    td = shared_sample(spec)
    obs = [td[k] for k in spec.obs_keys]
    nxt = [td["next", k] for k in spec.obs_keys]
    actor_net, critic_net = loss.actor_network[0].module, loss.qvalue_network.module
    prefix = "module.0.module."

    def named(params, drop):
        return {k[len(drop) :]: v for k, v in params.flatten_keys(".").items()}

    a_params = {k: v.detach().clone().requires_grad_() for k, v in
                named(loss.actor_network_params, prefix).items()}  # fmt: skip
    t_actor = named(loss.target_actor_network_params, prefix)
    c_params = named(loss.qvalue_network_params, "module.")
    t_critic = named(loss.target_qvalue_network_params, "module.")
    heads = {k: v.detach().clone().requires_grad_() for k, v in c_params.items() if "head" in k}
    torch.manual_seed(5)
    noise = (torch.randn_like(td["action"]) * 0.4).clamp(-1.0, 1.0)
    with torch.no_grad():
        out = functional_call(actor_net, t_actor, tuple(nxt))
        next_a = (torch.atan2(out[..., 1:], out[..., :1]) + noise).clamp(-math.pi, math.pi)
        next_q = torch.stack([
            functional_call(critic_net, {k: v[i] for k, v in t_critic.items()}, (*nxt, next_a))
            for i in range(2)
        ]).min(0)[0]  # fmt: skip
        y = td["next", "reward"] + 0.95 * (~td["next", "terminated"]) * next_q
    want = 0.0
    for i in range(2):
        p = {**{k: v[i] for k, v in heads.items()},
             **{f"encoder.{k[len('encoder.'):]}": v for k, v in a_params.items()
                if k.startswith("encoder.")}}  # fmt: skip
        want = want + torch.nn.functional.mse_loss(
            functional_call(critic_net, p, (*obs, td["action"])), y
        )
    want.backward()
    actor_head = {k: v.clone() for k, v in a_params.items() if k.startswith("head.")}
    torch.manual_seed(5)
    got = update(td, update_actor=False)
    torch.testing.assert_close(got["train/q_loss"], want.detach(), atol=1e-5, rtol=1e-5)
    live = dict(actor_net.named_parameters())
    for k, v in a_params.items():
        if k.startswith("encoder."):  # the critic loss's gradient reached the shared encoder
            assert v.grad.abs().sum() > 0, k
            torch.testing.assert_close(live[k].grad, v.grad, atol=1e-5, rtol=1e-4, msg=k)
    for k, v in actor_head.items():  # a critic step leaves the actor's head alone
        assert torch.equal(live[k], v.detach()), k
    critic_live = named(loss.qvalue_network_params, "module.")
    for k, v in heads.items():
        torch.testing.assert_close(critic_live[k].grad, v.grad, atol=1e-5, rtol=1e-4, msg=k)


def test_shared_encoder_actor_step_moves_the_actor_head_only():
    runs = [setup("image", SHARED) for _ in range(2)]
    td = shared_sample(runs[0][1])
    for (cfg, spec, _, loss, _, optim), update_actor in zip(runs, (True, False), strict=True):
        update = T.td3.TD3Update(cfg, spec, loss, optim)
        torch.manual_seed(3)
        out = update(td, update_actor)
        assert ("train/actor_loss" in out) == update_actor
    with_actor, without = (dict(r[2][0].module.named_parameters()) for r in runs)
    for k in with_actor:
        same = torch.equal(with_actor[k], without[k])
        assert same == k.startswith("encoder."), k  # the encoder: the critic step's alone
    critics = [r[3].qvalue_network_params.flatten_keys(".") for r in runs]
    for k in critics[0].keys():
        assert torch.equal(critics[0][k], critics[1][k]), k


def test_shared_encoder_state_reloads_into_fresh_objects_and_stays_shared():
    cfg, spec, actor, loss, _, optim = setup("image", SHARED)
    update = T.td3.TD3Update(cfg, spec, loss, optim)
    td = shared_sample(spec)
    for step in range(3):
        update(td, step % 2 == 1)
    saved = {k: v.clone() for k, v in loss.state_dict().items()}
    saved_optim = copy.deepcopy({k: o.state_dict() for k, o in optim.items()})  # not the live state
    cfg2, spec2, actor2, loss2, _, optim2 = setup("image", SHARED)  # same seed: same init ...
    C.load_loss_state(loss2, saved)  # ... so load the trained state over it
    for k, o in optim2.items():
        o.load_state_dict(saved_optim[k])
    for k, v in loss2.state_dict().items():
        torch.testing.assert_close(v, saved[k], msg=k)
    enc = dict(actor2[0].module.encoder.named_parameters())
    qvalue = loss2.qvalue_network_params.flatten_keys(".")
    assert all(qvalue[f"module.encoder.{k}"].data_ptr() == p.data_ptr() for k, p in enc.items())
    # the next update is the same for the reloaded objects as for the originals
    update2 = T.td3.TD3Update(cfg2, spec2, loss2, optim2)
    for u in (update, update2):
        torch.manual_seed(9)
        u(td, True)
    assert_states_close(loss, loss2, atol=1e-6)


def test_frozen_encoder_keeps_its_initial_weights_while_the_heads_learn():
    cfg, spec, actor, loss, _, optim = setup("image", {**SHARED, "frozen_encoder": True})
    update = T.td3.TD3Update(cfg, spec, loss, optim)
    net = actor[0].module
    start = {k: v.clone() for k, v in net.named_parameters()}
    held = {id(p) for o in optim.values() for g in o.param_groups for p in g["params"]}
    assert not any(id(p) in held for p in net.encoder.parameters())  # in neither Adam
    td = shared_sample(spec)
    for step in range(4):
        update(td, step % 2 == 1)
    for k, v in net.named_parameters():
        assert torch.equal(v, start[k]) == k.startswith("encoder."), k
        assert v.grad is None or not k.startswith("encoder."), k  # no gradient reached it
    target = loss.target_actor_network_params.flatten_keys(".")  # and its target copy equals it
    for k, v in net.encoder.named_parameters():
        assert torch.equal(target[f"module.0.module.encoder.{k}"], v), k
    with pytest.raises(ValueError, match="model.frozen_encoder must be false unless"):
        ModelSpec(obs="image", frozen_encoder=True)


def test_shared_encoder_is_refused_where_it_has_no_meaning():
    with pytest.raises(ValueError, match="model.shared_encoder must be false for obs='multimodal'"):
        ModelSpec(obs="multimodal", shared_encoder=True)
    with pytest.raises(ValueError, match="model.shared_encoder must be true or false"):
        ModelSpec(obs="image", shared_encoder=1)
    with pytest.raises(ValueError, match="pass the actor"):
        make_critic(ModelSpec(obs="image", image_size=16, shared_encoder=True))
    cfg = OmegaConf.load(ROOT / "recipes" / "config_ppo_image.yaml")
    cfg.model.shared_encoder = True
    with pytest.raises(T.ConfigError, match="model.shared_encoder must be false for ppo"):
        T.validate_config(cfg, obs="image", algorithm="ppo")


# ---- optim.backward=analytic: the same update with the gradients written out
ANALYTIC_CASES = [
    ({"heading": "atan2"}, {}),
    ({"heading": "atan2", "activation": "tanh"}, {"loss_function": "smooth_l1"}),
    ({"heading": "tanh", "heading_scale": 1.0}, {"loss_function": "l1"}),
    ({"heading": "tanh", "heading_scale": 2.0, "activation": "relu"}, {}),
]


@pytest.mark.parametrize("model, optim", ANALYTIC_CASES)
def test_analytic_update_matches_the_autograd_update(model, optim):
    """Same seed, same samples: the same losses, td errors, parameters and targets as the
    autograd update (itself equal to TD3Loss, above), over critic and actor steps."""
    runs = [setup("multimodal", model, {**optim, "backward": b}) for b in ("autograd", "analytic")]
    assert_same_updates(runs, sample(runs[0][1]), seed=200)


def assert_same_updates(runs, td, seed: int, steps: int = 6):
    """``runs`` (autograd, analytic) from :func:`setup`: ``steps`` updates on ``td`` give the
    same outputs, parameters, targets and Adam moments (the checkpoint holds them)."""
    updates = [T.td3.TD3Update(c[0], c[1], c[3], c[5]) for c in runs]
    assert not updates[0].analytic and updates[1].analytic
    for step in range(steps):
        outs = []
        for update in updates:
            torch.manual_seed(seed + step)
            outs.append(update(td, step % 2 == 1))
        assert outs[0].keys() == outs[1].keys()
        for key in outs[0]:
            torch.testing.assert_close(outs[1][key], outs[0][key], atol=1e-5, rtol=1e-5)
    assert_states_close(runs[0][3], runs[1][3], atol=1e-5)
    for name in ("actor", "critic"):
        a, b = (r[5][name].state_dict()["state"] for r in runs)
        assert a.keys() == b.keys()
        for i in a:
            for key in ("exp_avg", "exp_avg_sq"):
                torch.testing.assert_close(b[i][key], a[i][key], atol=1e-6, rtol=1e-4)


@pytest.mark.parametrize(
    "model, optim",
    [
        ({}, {}),
        ({"activation": "tanh"}, {"loss_function": "smooth_l1"}),
        ({"frozen_encoder": True}, {}),
    ],
)
def test_analytic_shared_encoder_update_matches_the_autograd_update(model, optim):
    """The image nets on one encoder: the heads written out, the encoder through autograd
    from the critic heads' gradient at its output; the same losses, parameters (encoder
    included) and Adam moments as the autograd update."""
    runs = [
        setup("image", {**SHARED, **model}, {**optim, "backward": b})
        for b in ("autograd", "analytic")
    ]
    assert_same_updates(runs, shared_sample(runs[0][1]), seed=300)


def test_analytic_update_matches_torchrl_td3_loss():
    ref = setup("multimodal", {"heading_scale": 2.0})
    ours = setup("multimodal", {"heading_scale": 2.0}, {"backward": "analytic"})
    update = T.td3.TD3Update(ours[0], ours[1], ours[3], ours[5])
    td = sample(ref[1])
    for step in range(4):
        torch.manual_seed(100 + step)
        want = T.td3.torchrl_update(ref[3], ref[4], ref[5])(td, step % 2 == 1)
        torch.manual_seed(100 + step)
        got = update(td, step % 2 == 1)
        for key in want:
            torch.testing.assert_close(got[key], want[key], atol=1e-5, rtol=1e-5)
    assert_states_close(ref[3], ours[3], atol=1e-5)


def test_analytic_update_with_priority_weights_and_an_anchor():
    """The weighted critic loss and the TD3+BC actor term, against the autograd update."""
    runs, updates = [], []
    for backward in ("autograd", "analytic"):
        cfg, spec, actor, loss, _, optim = setup(
            "multimodal", {"heading": "atan2"}, {"bc_coef": 0.8, "backward": backward}
        )
        torch.manual_seed(5)
        anchor = T.td3.make_anchor(cfg, make_actor(spec), None)
        runs.append(loss)
        updates.append(T.td3.TD3Update(cfg, spec, loss, optim, anchor))
    td = sample(spec)
    td["priority_weight"] = torch.linspace(0.1, 2.0, td.shape[0])
    for step in range(4):
        outs = []
        for update in updates:
            torch.manual_seed(step)
            outs.append(update(td, update_actor=True))
        assert outs[1]["train/anchor_heading_loss"] > 0.05
        for key in outs[0]:
            torch.testing.assert_close(outs[1][key], outs[0][key], atol=1e-5, rtol=1e-5)
    assert_states_close(runs[0], runs[1], atol=1e-5)


def test_analytic_frozen_actor_moves_only_the_critics_and_targets():
    cfg, spec, actor, loss, _, optim = setup("multimodal", optim={"backward": "analytic"})
    update = T.td3.TD3Update(cfg, spec, loss, optim)
    before = {k: v.clone() for k, v in loss.state_dict().items()}
    update(sample(spec), update_actor=True, train_actor=False)
    after = loss.state_dict()
    for key, value in before.items():
        if key.startswith("actor_network_params"):
            assert torch.equal(after[key], value), key
    target = "target_qvalue_network_params.module.head.0.bias"  # the targets followed
    assert not torch.equal(after[target], before[target])


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["optim.backward=manual"], "optim.backward must be one of"),
        (["optim.backward=analytic", "optim.compile=true"], "set optim.compile=false with it"),
        (["optim.backward=analytic", "model.actor_net=target_sum"], "covers the vector networks"),
    ],
)
def test_analytic_backward_is_validated(overrides, match):
    cfg = OmegaConf.load(ROOT / "recipes" / "config_multimodal.yaml")
    cfg.merge_with(OmegaConf.from_dotlist(overrides))
    with pytest.raises(T.ConfigError, match=match):
        T.validate_config(cfg, obs="multimodal", algorithm="td3")


def test_analytic_backward_refuses_the_image_networks_without_a_shared_encoder():
    cfg = OmegaConf.load(ROOT / "recipes" / "config_image.yaml")
    cfg.optim.backward = "analytic"
    T.validate_config(cfg, obs="image", algorithm="td3")  # the default: one shared encoder
    cfg.model.shared_encoder = False
    with pytest.raises(T.ConfigError, match="use optim.backward=autograd for model.obs=image"):
        T.validate_config(cfg, obs="image", algorithm="td3")
    img = setup("image", optim={"backward": "analytic"})
    with pytest.raises(ValueError, match="needs the vector actor and critic"):
        T.td3.TD3Update(img[0], img[1], img[3], img[5])


@pytest.mark.parametrize("fused", [True, False])
def test_fused_adam_step_is_opt_step_bit_for_bit(fused):
    """The analytic update's Adam call: the same parameters, moments and step counts as
    ``opt.step()``, through a state reload and an lr change; an entry without a gradient is
    left alone in both."""
    g = torch.Generator().manual_seed(0)
    shapes = [(2, 8, 5), (2, 8), (3,)]

    def make():
        gens = [torch.Generator().manual_seed(i) for i in range(len(shapes))]
        pairs = zip(shapes, gens, strict=True)
        ps = [torch.nn.Parameter(torch.randn(s, generator=gi)) for s, gi in pairs]
        return ps, torch.optim.Adam(ps, lr=1e-2, weight_decay=1e-3, fused=fused)

    (ref, ref_opt), (ours, ours_opt) = make(), make()
    step = T.td3.FusedAdamStep(ours_opt, ours[:2])  # the last entry never gets a gradient
    assert step.covered == fused
    for i in range(7):
        grads = [torch.randn(s, generator=g) for s in shapes[:2]]
        for p, gr in zip(ref, grads, strict=False):
            p.grad = gr.clone()
        ref_opt.step()
        step([gr.clone() for gr in grads])
        if i == 3:  # a resume: a new state object, then a scheduler-like lr change
            ours_opt.load_state_dict(ours_opt.state_dict())
            for opt in (ref_opt, ours_opt):
                opt.param_groups[0]["lr"] = 3e-3
        for a, b in zip(ref, ours, strict=True):
            assert torch.equal(a, b)
        for a, b in zip(ref[:2], ours[:2], strict=True):
            for key in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(ref_opt.state[a][key], ours_opt.state[b][key])
    assert ours[2] not in ours_opt.state and (ours[0].grad is None) == fused
