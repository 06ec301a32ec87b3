"""The written-out MLP passes (activeloc.training.mlp_grad) against autograd on the same nets."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torchrl.modules import MLP

from activeloc.training.mlp_grad import mlp_backward, mlp_forward, mlp_layers


def _params(mlp, names):
    return [mlp.get_submodule(n).weight for n in names], [mlp.get_submodule(n).bias for n in names]


@pytest.mark.parametrize("activation", [nn.ReLU, nn.Tanh])
def test_one_net_matches_autograd(activation):
    torch.manual_seed(0)
    mlp = MLP(in_features=7, out_features=3, num_cells=[16, 12], activation_class=activation)
    names, act = mlp_layers(mlp)
    assert act == {nn.ReLU: "relu", nn.Tanh: "tanh"}[activation]
    x = torch.randn(9, 7, requires_grad=True)
    grad_out = torch.randn(9, 3)
    want = mlp(x)
    want.backward(grad_out)
    weights, biases = _params(mlp, names)
    with torch.no_grad():
        out, hidden = mlp_forward(x, weights, biases, act)
        gw, gb, gx = mlp_backward(grad_out, x, hidden, weights, act, input_grad=True)
        _, _, g_last = mlp_backward(
            grad_out,
            x,
            hidden,
            weights,
            act,
            params=False,
            input_grad=True,
            first_columns=slice(-2, None),
        )
    torch.testing.assert_close(out, want.detach())
    for p, g in zip((*weights, *biases), (*gw, *gb), strict=True):
        torch.testing.assert_close(g, p.grad, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(gx, x.grad, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(g_last, x.grad[:, -2:], atol=1e-6, rtol=1e-5)


def test_stacked_nets_match_each_net_alone():
    """K nets as stacked parameters, on one expanded batch: each slice is that net's pass."""
    torch.manual_seed(1)
    nets = [MLP(in_features=5, out_features=1, num_cells=[8, 8]) for _ in range(2)]
    names, act = mlp_layers(nets[0])
    per_net = [_params(n, names) for n in nets]
    weights = [torch.stack([p[0][i] for p in per_net]).detach() for i in range(len(names))]
    biases = [torch.stack([p[1][i] for p in per_net]).detach() for i in range(len(names))]
    x = torch.randn(6, 5)
    grad_out = torch.randn(2, 6, 1)
    for k, net in enumerate(nets):
        net(x).backward(grad_out[k])
    with torch.no_grad():
        xs = x.expand(2, *x.shape)
        out, hidden = mlp_forward(xs, weights, biases, act)
        gw, gb, _ = mlp_backward(grad_out, xs, hidden, weights, act)
    for k, net in enumerate(nets):
        torch.testing.assert_close(out[k], net(x).detach())
        w, b = _params(net, names)
        for i in range(len(names)):
            torch.testing.assert_close(gw[i][k], w[i].grad, atol=1e-6, rtol=1e-5)
            torch.testing.assert_close(gb[i][k], b[i].grad, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize(
    "net",
    [
        nn.Sequential(nn.Linear(3, 4), nn.ELU(), nn.Linear(4, 1)),
        nn.Sequential(nn.Linear(3, 4), nn.ReLU(), nn.Linear(4, 1, bias=False)),
        nn.Sequential(nn.Linear(3, 4), nn.ReLU()),
        nn.Sequential(nn.Linear(3, 4), nn.ReLU(), nn.Linear(4, 4), nn.Tanh(), nn.Linear(4, 1)),
    ],
)
def test_other_nets_are_refused_by_name(net):
    with pytest.raises(ValueError, match="optim.backward=analytic covers MLPs"):
        mlp_layers(net)
