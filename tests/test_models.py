"""Networks of the TD3 recipes: shapes for any batch, heading bounds, input conventions."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import TD3Loss

from activeloc.models import (
    ModelSpec,
    StateEncoder,
    TargetSumActorNet,
    heading_spec,
    make_actor,
    make_actor_head,
    make_critic,
    make_sac_actor,
    make_value,
    robot_image,
    state_size,
)
from activeloc.transforms import BeliefImage

F32_PI = float(torch.tensor(math.pi, dtype=torch.float32))


def fake_td(spec: ModelSpec, batch, dtype=torch.uint8, seed=0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    S = spec.image_size
    img = torch.rand((*batch, 1, S, S), generator=g)
    img = (img * 255).round().to(torch.uint8) if dtype == torch.uint8 else img
    return TensorDict(
        {
            "belief_image": img,
            "robot_position": torch.rand((*batch, 2), generator=g) * spec.area_size,
            "observation": torch.rand((*batch, spec.observation_size()), generator=g),
            "action": (torch.rand((*batch, 1), generator=g) * 2 - 1) * math.pi,
        },
        batch_size=batch,
    )


def encode_state(spec: ModelSpec, actor, td: TensorDict) -> TensorDict:
    """``td`` with the image critic's input ``state``: :class:`StateEncoder` on the actor's
    encoder (the next observations are the same ones)."""
    td = td.clone()
    td["next"] = td.select(*spec.obs_keys).clone()
    return StateEncoder(actor, spec)(td)


@pytest.mark.parametrize("obs", ["image", "multimodal"])
@pytest.mark.parametrize("batch", [(), (5,), (3, 4)])
def test_actor_and_critic_shapes(obs, batch):
    spec = ModelSpec(obs=obs, image_size=16, num_targets=3)
    td = fake_td(spec, batch)
    actor, critic = make_actor(spec), make_critic(spec)
    out = actor(td.exclude("action"))
    if obs == "image":  # the critic reads the shared encoder's features
        out = encode_state(spec, actor, out)
        assert out["state"].shape == (*batch, state_size(spec))
    out = critic(out)
    assert out["action"].shape == (*batch, 1)
    assert out["state_action_value"].shape == (*batch, 1)
    assert (out["action"].abs() <= F32_PI).all()


def test_multimodal_input_width_follows_sensor_and_encoding():
    paper = dict(obs="multimodal", num_targets=4, belief_stats=False, time_feature=False)
    assert ModelSpec(**paper).observation_size() == 2 + 4 * 4
    assert ModelSpec(**paper, sensor="range").observation_size() == 14
    spec = ModelSpec(**paper, bearing_encoding="angle")
    assert spec.observation_size() == 14
    # the defaults add per target the 6 belief statistics, and the remaining time
    assert ModelSpec(obs="multimodal", num_targets=4).observation_size() == 2 + 4 * 10 + 1


def _actor_with_preactivation(spec: ModelSpec, u: float):
    """An actor whose pre-tanh output is the constant ``u`` (zero last-layer weights)."""
    actor = make_actor(spec)
    last = actor[0].module.head[-1]  # the MLP's output layer
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(u)
    return actor


def test_paper_actor_is_pi_tanh_and_saturates_at_plus_minus_pi():
    # heading_scale 1: the paper's pi tanh(u)
    spec = ModelSpec(obs="multimodal", num_targets=2, heading="tanh", heading_scale=1.0)
    td = fake_td(spec, (4,)).exclude("action")
    for u, expected in [(1e4, math.pi), (-1e4, -math.pi), (0.3, math.pi * math.tanh(0.3))]:
        a = _actor_with_preactivation(spec, u)(td.clone())["action"]
        torch.testing.assert_close(a, torch.full((4, 1), expected), atol=1e-5, rtol=0)


def test_scaled_actor_wraps_past_the_seam_into_minus_pi_pi():
    spec = ModelSpec(obs="multimodal", num_targets=2, heading="tanh", heading_scale=2.0)
    td = fake_td(spec, (4,)).exclude("action")
    u = math.atanh(0.75)  # 2 pi tanh(u) = 1.5 pi, the same heading as -0.5 pi
    a = _actor_with_preactivation(spec, u)(td.clone())["action"]
    torch.testing.assert_close(a, torch.full((4, 1), -0.5 * math.pi), atol=1e-5, rtol=0)
    actor = make_actor(spec)
    out = actor(fake_td(spec, (512,)).exclude("action"))["action"]
    assert (out > -F32_PI).all() and (out <= F32_PI).all()
    out.sum().backward()  # the wrap passes gradients through
    assert all(p.grad is not None for p in actor.parameters())


def test_uint8_image_is_read_as_value_over_255():
    spec = ModelSpec(obs="image", image_size=16)
    actor = make_actor(spec)
    td = fake_td(spec, (4,))
    as_float = td.clone().set("belief_image", td["belief_image"].float() / 255.0)
    torch.testing.assert_close(actor(td.clone())["action"], actor(as_float)["action"])


def test_critic_sees_headings_pi_and_minus_pi_as_the_same_move():
    spec = ModelSpec(obs="multimodal", num_targets=2)
    critic = make_critic(spec)
    td = fake_td(spec, (6,))
    q_plus = critic(td.clone().set("action", torch.full((6, 1), math.pi)))["state_action_value"]
    q_minus = critic(td.clone().set("action", torch.full((6, 1), -math.pi)))["state_action_value"]
    torch.testing.assert_close(q_plus, q_minus, atol=1e-5, rtol=0)


def test_image_critic_depends_on_the_image_and_the_position():
    # the paper's image state: the position (no vector, no extras) beside the latent
    spec = ModelSpec(
        obs="image", image_size=16, vector=False, belief_stats=False, time_feature=False
    )
    actor, critic = make_actor(spec), make_critic(spec)

    def q_of(td):
        return critic(encode_state(spec, actor, td))["state_action_value"]

    td = fake_td(spec, (3,))
    q = q_of(td)
    moved = td.clone().set("robot_position", td["robot_position"].flip(0))
    other = td.clone().set("belief_image", 255 - td["belief_image"])
    assert not torch.allclose(q, q_of(moved))
    assert not torch.allclose(q, q_of(other))


@pytest.mark.slow
def test_resnet34_encoder_takes_one_channel_and_runs_under_td3_vmap():
    # The twin critics are evaluated with vmap over stacked parameters, which batch norm's
    # in-place running statistics would break: the trunk uses group norm. The encoder is the
    # actor's, shared with the critics through StateEncoder's "state".
    spec = ModelSpec(obs="image", encoder="resnet34", image_size=32)
    actor, critic = make_actor(spec), make_critic(spec)
    encoder = actor[0].module.encoder
    conv1 = encoder.trunk.net.conv1
    assert conv1.in_channels == 1
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in actor.modules())
    loss = TD3Loss(
        make_actor_head(spec, actor), critic, action_spec=heading_spec(), num_qvalue_nets=2
    )
    td = fake_td(spec, (2,))
    td["next"] = (
        fake_td(spec, (2,), seed=1)
        .exclude("action")
        .update(
            {
                "reward": torch.zeros(2, 1),
                "done": torch.zeros(2, 1, dtype=torch.bool),
                "terminated": torch.zeros(2, 1, dtype=torch.bool),
            }
        )
    )
    q_loss, _ = loss.value_loss(StateEncoder(actor, spec)(td))
    q_loss.backward()
    assert torch.isfinite(q_loss)
    assert conv1.weight.grad is not None and conv1.weight.grad.abs().sum() > 0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"encoder": "vgg"}, "model.encoder"),
        ({"obs": "pixels"}, "model.obs"),
        ({"image_size": 4}, "model.image_size"),
        ({"encoder": "resnet34", "image_size": 16}, "model.image_size"),
        ({"hidden": []}, "model.hidden"),
        ({"image_dtype": "float16"}, "model.image_dtype"),
        ({"obs": "multimodal", "robot_channel": True}, "model.robot_channel"),
        ({"robot_channel": 1}, "model.robot_channel"),
        ({"actor_net": "gnn"}, "model.actor_net"),
        ({"actor_net": "target_sum", "heading": "atan2"}, "model.actor_net"),  # image
        ({"obs": "multimodal", "actor_net": "target_sum", "heading": "tanh"}, "model.actor_net"),
        ({"heading_bins": 2}, "model.heading_bins"),
        ({"activation": "gelu"}, "model.activation"),
    ],
)
def test_model_spec_rejects_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ModelSpec(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"obs": "multimodal"},
        {"obs": "multimodal", "heading": "atan2", "actor_net": "target_sum"},
        {"obs": "image", "image_size": 16},
    ],
)
def test_the_heads_use_the_specs_activation_and_tanh_without_the_field(kwargs):
    def head_activations(spec):
        """The activation classes of the actor's, the critic's and the value's MLP heads (the
        image encoder's FC trunk keeps its own ReLUs and final tanh, whatever the heads)."""
        nets = [make_actor(spec)[0].module, make_critic(spec).module, make_value(spec).module]
        heads = [getattr(net, "score", None) or net.head for net in nets]
        return {type(m) for h in heads for m in h.modules() if isinstance(m, (nn.Tanh, nn.ReLU))}

    relu = ModelSpec(**kwargs, activation="relu")
    assert head_activations(relu) == {nn.ReLU}
    old = ModelSpec.from_dict({k: v for k, v in relu.to_dict().items() if k != "activation"})
    assert old.activation == "tanh"  # files written before the field
    assert head_activations(old) == {nn.Tanh}


def test_model_spec_round_trips_through_a_plain_dict():
    spec = ModelSpec(obs="multimodal", hidden=(64, 32), num_targets=3, sensor="range")
    assert ModelSpec.from_dict(spec.to_dict()) == spec
    with pytest.raises(ValueError, match="unknown model spec field"):
        ModelSpec.from_dict({**spec.to_dict(), "depth": 3})


def test_robot_image_marks_the_robot_in_the_belief_images_frame():
    """The robot channel's peak lies on the pixel where BeliefImage puts a belief concentrated
    in the robot's cell: rows are y, columns x, row 0 at y = 0."""
    S, L = 16, 20.0
    cell = L / S
    for ix, iy in ((2, 11), (13, 0), (7, 7)):
        log_belief = torch.full((1, 1, S, S), -30.0)
        log_belief[0, 0, iy, ix] = 0.0
        img = BeliefImage(S, antialias=False)._call(TensorDict({"log_belief": log_belief}, [1]))
        belief_peak = img["belief_image"][0, 0].argmax()
        robot = torch.tensor([[(ix + 0.5) * cell, (iy + 0.5) * cell]])
        spot = robot_image(robot, L, S)
        assert spot.shape == (1, 1, S, S)
        assert spot[0, 0].argmax() == belief_peak == iy * S + ix
        torch.testing.assert_close(spot.amax(), torch.tensor(1.0))  # at the pixel centre
    # one pixel away the Gaussian (std one pixel) has fallen to exp(-1/2)
    torch.testing.assert_close(spot[0, 0, 7, 8], torch.tensor(math.exp(-0.5)))


def test_robot_channel_feeds_the_position_to_the_convolutions():
    # the robot channel reads the raw position: no vector (and here no extras by the position)
    spec = ModelSpec(
        obs="image",
        image_size=16,
        robot_channel=True,
        vector=False,
        belief_stats=False,
        time_feature=False,
    )
    actor, critic = make_actor(spec), make_critic(spec)
    encoder = actor[0].module.encoder  # the critic reads its features ("state")
    assert encoder.trunk.net[0].in_channels == 2
    td = fake_td(spec, (3, 2))
    out = critic(encode_state(spec, actor, actor(td.exclude("action"))))
    assert out["action"].shape == (3, 2, 1) and out["state_action_value"].shape == (3, 2, 1)
    # with the position's direct input cut off, a move still changes the value: through the channel
    x, pos = td["belief_image"][0], td["robot_position"][0]
    with torch.no_grad():
        a = encoder.fc(encoder.trunk(torch.cat((x.float() / 255, robot_image(pos, 20.0, 16)), -3)))
        b = encoder.fc(
            encoder.trunk(torch.cat((x.float() / 255, robot_image(pos.flip(0), 20.0, 16)), -3))
        )
    assert not torch.allclose(a, b)
    encoder(td["belief_image"], td["robot_position"])[..., 2:].sum().backward()
    assert encoder.trunk.net[0].weight.grad[:, 1].abs().sum() > 0  # the channel's weights learn


def _target_sum_spec(**kw) -> ModelSpec:
    base = dict(obs="multimodal", heading="atan2", actor_net="target_sum", num_targets=3)
    return ModelSpec(**{**base, "belief_stats": True, "time_feature": True, **kw})


def _targets_of(x: torch.Tensor, m: int, widths) -> list[list[torch.Tensor]]:
    """Per target, its pieces of the vector [pos, block_1 (m x w_1), block_2, ..., time]."""
    at, blocks = 2, []
    for w in widths:
        blocks.append(x[..., at : at + w * m].unflatten(-1, (m, w)))
        at += w * m
    return [[b[..., i, :] for b in blocks] for i in range(m)]


@pytest.mark.parametrize("kw, widths", [({}, (2, 2, 6)), ({"sensor": "range"}, (1, 2, 6))])
def test_target_sum_actor_is_a_sum_of_per_target_heading_scores(kw, widths):
    """The actor equals its definition written target by target: one shared MLP scores the K
    headings from (measurement, estimate, estimate - robot, stats, mean - robot, robot, time),
    the scores add up over targets, and the heading is the softmax-weighted mean direction."""
    spec = _target_sum_spec(**kw)
    torch.manual_seed(0)
    actor = make_actor(spec)
    net = actor[0].module
    assert isinstance(net, TargetSumActorNet)
    m, x = 3, torch.randn(5, spec.observation_size())
    pos, time_left = x[:, :2], x[:, -1:]
    total = torch.zeros(5, spec.heading_bins)
    for meas, est, stats in _targets_of(x, m, widths):
        feats = (meas, est, est - pos, stats, stats[:, :2] - pos, pos, time_left)
        total = total + net.score(torch.cat(feats, -1))
    k = torch.arange(spec.heading_bins) * 2 * math.pi / spec.heading_bins
    w = torch.softmax(total, -1)
    expected = torch.atan2((w * k.sin()).sum(-1), (w * k.cos()).sum(-1)).unsqueeze(-1)
    got = actor(TensorDict(observation=x, batch_size=[5]))["action"]
    torch.testing.assert_close(got, expected)


def test_target_sum_actor_ignores_the_targets_order_and_runs_for_any_number():
    spec = _target_sum_spec()
    torch.manual_seed(1)
    actor = make_actor(spec)
    m, x = 3, torch.randn(4, spec.observation_size())
    order = [2, 0, 1]
    at, parts = 2, [x[:, :2]]
    for w in (2, 2, 6):  # permute the targets inside every per-target block
        parts.append(x[:, at : at + w * m].unflatten(-1, (m, w))[:, order].flatten(-2))
        at += w * m
    shuffled = torch.cat([*parts, x[:, at:]], -1)
    a = actor(TensorDict(observation=x, batch_size=[4]))["action"]
    b = actor(TensorDict(observation=shuffled, batch_size=[4]))["action"]
    torch.testing.assert_close(a, b)
    for other in (1, 8):  # the same weights read m from the vector's width
        width = _target_sum_spec(num_targets=other).observation_size()
        td = TensorDict(observation=torch.randn(2, 3, width), batch_size=[2, 3])
        assert actor(td)["action"].shape == (2, 3, 1)
    with pytest.raises(ValueError, match="observation width 14"):
        actor(TensorDict(observation=torch.randn(2, 14), batch_size=[2]))


def test_target_sum_actor_learns_with_a_td3_critic_and_refuses_a_tanh_normal_head():
    spec = _target_sum_spec()
    actor, critic = make_actor(spec), make_critic(spec)
    td = fake_td(spec, (6,))
    value = critic(actor(td.exclude("action")))["state_action_value"]
    (-value.mean()).backward()  # TD3's actor loss reaches every weight of the scorer
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.parameters())
    assert (td["action"].abs() <= F32_PI).all()
    with pytest.raises(ValueError, match="model.heading must be 'tanh'"):
        make_sac_actor(spec)
