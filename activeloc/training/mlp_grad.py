"""Forward and backward passes of an MLP written out as matmuls, for one net or a stack of them.

TorchRL's ``MLP`` (``Linear``, activation, ..., ``Linear``) is all the vector TD3 networks are.
On a CPU, with 128-sample batches and 256-wide layers, an update of these nets costs little
arithmetic and much bookkeeping: autograd's graph, its engine, one op per layer per critic.
These functions compute the same values and gradients with the matmuls alone (``addmm`` /
``mm`` for one net; for the twin critics' stacked parameters ``baddbmm`` / ``bmm`` forward and
back, and one ``mm`` per net for the weights' gradients) and are what
:class:`~activeloc.training.td3.TD3Update` runs with ``optim.backward=analytic``.

Shapes: one net takes ``x`` (B, in) and weights (out, in); a stack of K nets takes ``x``
(K, B, in) (an ``expand`` of one batch is fine) and weights (K, out, in), biases (K, out).
"""

from __future__ import annotations

import torch
from torch import nn

from activeloc.models import ACTIVATIONS

__all__ = ["mlp_layers", "mlp_forward", "mlp_backward"]


def _relu_backward(grad, h):  # the gradient where the unit was on (relu's own backward)
    return torch.ops.aten.threshold_backward(grad, h, 0.0)


# ModelSpec.activation -> (forward in place, backward from the output): the activations covered
PASSES = {
    "relu": (torch.relu_, _relu_backward),
    "tanh": (torch.tanh_, torch.ops.aten.tanh_backward),
}
_NAMES = {cls: name for name, cls in ACTIVATIONS.items() if name in PASSES}


def mlp_layers(mlp: nn.Sequential) -> tuple[list[str], str]:
    """The names of ``mlp``'s linear layers and its hidden activation ("relu" or "tanh").

    Raises ``ValueError`` unless ``mlp`` is ``Linear`` (activation ``Linear``)*, one activation
    class throughout, every linear layer with a bias: the only nets these functions cover."""
    children = list(mlp.named_children())
    linear = [name for name, m in children[0::2] if isinstance(m, nn.Linear) and m.bias is not None]
    acts = {type(m) for _, m in children[1::2]}
    if (
        len(children) % 2 == 0
        or len(linear) != (len(children) + 1) // 2
        or len(acts) > 1
        or not acts <= set(_NAMES)
    ):
        raise ValueError(
            "optim.backward=analytic covers MLPs of biased Linear layers with one ReLU or Tanh "
            f"activation between them; got {[type(m).__name__ for _, m in children]}"
        )
    return linear, _NAMES[acts.pop()] if acts else "relu"


def _affine(x, w, b):
    if w.dim() == 2:
        return torch.addmm(b, x, w.t())
    return torch.baddbmm(b.unsqueeze(-2), x, w.transpose(-1, -2))


def _weight_grad(g, x):
    """``g^T x`` per net: (out, in), or (K, out, in) for a stack. A stack's is one ``mm`` per
    net into one tensor: ``bmm`` of the transposed gradients ran ~25% slower on a CPU."""
    if g.dim() == 2:
        return torch.mm(g.t(), x)
    out = torch.empty(g.shape[0], g.shape[-1], x.shape[-1], dtype=g.dtype, device=g.device)
    for k in range(g.shape[0]):
        torch.mm(g[k].t(), x[k], out=out[k])
    return out


def _input_grad(g, w):
    """``g w``, the gradient at a layer's input; a one-output layer's is a broadcast product
    (the same numbers: each is one product), ~3x faster than the matmul of inner size 1."""
    if g.shape[-1] == 1:
        return g * w
    return torch.matmul(g, w)


def mlp_forward(x, weights, biases, activation: str) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """The net's output and its hidden activations (which :func:`mlp_backward` reads)."""
    act = PASSES[activation][0]
    hidden = []
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        x = _affine(x, w, b)
        if i < len(weights) - 1:
            x = act(x)  # in place: the layer's output is a fresh tensor
            hidden.append(x)
    return x, hidden


def mlp_backward(
    grad_out,
    x,
    hidden,
    weights,
    activation: str,
    params: bool = True,
    input_grad: bool = False,
    first_columns: slice | None = None,
) -> tuple[list, list, torch.Tensor | None]:
    """Back-propagate ``grad_out`` (the loss's gradient at the net's output).

    Returns the weights' and biases' gradients (lists in layer order; empty unless ``params``)
    and, with ``input_grad``, the gradient at ``x`` (only its ``first_columns`` of the first
    layer's inputs when given: the critic's action features, say)."""
    inputs = [x, *hidden]
    gw, gb = [None] * len(weights), [None] * len(weights)
    g, g_in = grad_out, None
    act_backward = PASSES[activation][1]
    for i in range(len(weights) - 1, -1, -1):
        w = weights[i]
        if params:
            gw[i] = _weight_grad(g, inputs[i])
            gb[i] = g.sum(-2)
        if i > 0:
            g = act_backward(_input_grad(g, w), hidden[i - 1])
        elif input_grad:
            g_in = _input_grad(g, w if first_columns is None else w[..., first_columns])
    return (gw if params else []), (gb if params else []), g_in
