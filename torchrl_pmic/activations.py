"""``tanh`` as ``2 sigmoid(2x) - 1`` on the CPU: the same values to float32 rounding, in less time.

On a CPU torch's ``tanh`` kernel is several times slower than its ``sigmoid``, while
``tanh(x) = 2 sigmoid(2x) - 1`` exactly. Computed that way, in place after one scaled copy,
the activation is faster; the two differ by float32's rounding near 1, at most about ``2e-7``
absolute. The backward is torch's own ``tanh`` backward on the output, ``grad * (1 - y^2)``.
On other devices (a GPU's ``tanh`` is one fast instruction) and inside ``torch.vmap``
(``MultiAgentMLP(share_params=False)``'s per-agent networks, where the custom function's
dispatch costs more than it saves) :class:`FastTanh` calls ``torch.tanh``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["FastTanh", "fast_tanh"]


class _SigmoidTanh(torch.autograd.Function):
    # forward and setup_context apart, with vmap's rule generated, so that it works under torch.vmap
    # too (fast_tanh itself calls torch.tanh there)
    generate_vmap_rule = True

    @staticmethod
    def forward(x: Tensor) -> Tensor:
        return x.mul(2).sigmoid_().mul_(2).sub_(1)

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        ctx.save_for_backward(output)

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        (out,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, out)  # grad * (1 - out^2), differentiable again


def fast_tanh(x: Tensor) -> Tensor:
    """``tanh(x)``; on the CPU for floating-point ``x`` computed as ``2 sigmoid(2x) - 1``.

    Args:
        x (Tensor): any shape.

    Examples:
        >>> import torch
        >>> x = torch.linspace(-10, 10, 101)
        >>> bool((fast_tanh(x) - torch.tanh(x)).abs().max() < 1e-6)
        True
    """
    if x.device.type != "cpu" or not x.is_floating_point() or _is_batched(x):
        return torch.tanh(x)
    return _SigmoidTanh.apply(x)


def _is_batched(x: Tensor) -> bool:
    """Whether ``x`` is a tensor inside ``torch.vmap``: there the custom function's dispatch costs more than the
    saving (``MultiAgentMLP(share_params=False)``'s per-agent networks).
    """
    is_batched = getattr(torch._C._functorch, "is_batchedtensor", None)  # private: no public test exists
    return bool(is_batched(x)) if is_batched is not None else False


class FastTanh(nn.Module):
    """:func:`fast_tanh` as a module: a drop-in for :class:`torch.nn.Tanh` (``activation_class``).

    Examples:
        >>> import torch
        >>> from torchrl.modules import MLP
        >>> net = MLP(in_features=4, out_features=2, num_cells=[8, 8], activation_class=FastTanh)
        >>> net(torch.randn(3, 4)).shape
        torch.Size([3, 2])
    """

    def forward(self, x: Tensor) -> Tensor:
        return fast_tanh(x)
