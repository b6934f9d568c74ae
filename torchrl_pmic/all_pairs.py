"""The all-pairs Jensen-Shannon bound of a separable critic, without autograd's ``[B, B]`` graph.

MINE's critic is ``T_ij = <e_i, f_j>`` (state and action embeddings), and with every other
sample of the batch a marginal sample its Jensen-Shannon bound needs
``sum_j softplus(T_ij)`` for every row ``i``. Written with plain tensor operations, autograd
keeps the ``[B, B]`` matrix, runs softplus' backward over it, builds a second ``[B, B]``
gradient for the diagonal and adds the two. :func:`softplus_row_sums` computes the same
row sums in one autograd node: its forward keeps only ``sigmoid(T)`` (the derivative of
softplus), and its backward is two matrix products,
``dL/de = g * (sigmoid(T) @ f)`` and ``dL/df = sigmoid(T)^T @ (g * e)``.
The results equal the plain path's up to floating-point reassociation, and the gradient
above ``T = 20``, where torch's softplus turns exactly linear (slope 1, here
``sigmoid(T) = 1 - O(e^-20)``) (``tests/test_all_pairs.py``); at ``B = 1024`` on a CPU the step costs about half as much
(``benchmarks/mine_bound.py``).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torch.autograd.function import once_differentiable
from torch.nn import functional as F

__all__ = ["jsd_all_pairs", "softplus_row_sums"]

_LOG2 = math.log(2.0)


class _SoftplusRowSums(torch.autograd.Function):
    @staticmethod
    def forward(ctx, state_embed: Tensor, action_embed: Tensor) -> Tensor:
        scores = state_embed @ action_embed.T
        sums = F.softplus(scores).sum(-1)
        if any(ctx.needs_input_grad):
            ctx.save_for_backward(state_embed, action_embed, scores.sigmoid_())  # in place: one [B, B] buffer
        return sums

    @staticmethod
    def backward(ctx, grad: Tensor):
        # once_differentiable makes a double backward raise only where the incoming gradient requires grad;
        # with create_graph=True it must also where that gradient is a constant (e.g. a plain sum)
        if torch.is_grad_enabled() and not grad.requires_grad:
            grad = grad.detach().requires_grad_()
        return _row_sums_backward(ctx, grad)


@once_differentiable
def _row_sums_backward(ctx, grad: Tensor):
    """The gradient for a constant ``sigmoid(T)``: differentiating it again would be wrong, so it raises."""
    state_embed, action_embed, slope = ctx.saved_tensors
    grad_state = grad_action = None
    if ctx.needs_input_grad[0]:
        grad_state = grad.unsqueeze(-1) * (slope @ action_embed)
    if ctx.needs_input_grad[1]:
        grad_action = slope.T @ (grad.unsqueeze(-1) * state_embed)
    return grad_state, grad_action


def softplus_row_sums(state_embed: Tensor, action_embed: Tensor) -> Tensor:
    """``sum_j softplus(<e_i, f_j>)`` for every row ``i``, the diagonal included: shape ``[B]``.

    Differentiable once (a double backward raises). Under autocast the inputs are cast to
    float32 and the result is float32: ``B`` terms are summed per row.

    Args:
        state_embed (Tensor): ``[B, D]`` embeddings ``e_i``.
        action_embed (Tensor): ``[B, D]`` embeddings ``f_j``.

    Examples:
        >>> import torch
        >>> from torch.nn import functional as F
        >>> e, f = torch.randn(5, 3), torch.randn(5, 3)
        >>> torch.allclose(softplus_row_sums(e, f), F.softplus(e @ f.T).sum(-1))
        True
    """
    if state_embed.ndim != 2 or state_embed.shape != action_embed.shape:
        raise ValueError(
            "`state_embed` and `action_embed` must both be [B, D], got "
            f"{tuple(state_embed.shape)} and {tuple(action_embed.shape)}."
        )
    device_type = state_embed.device.type
    if torch.is_autocast_enabled(device_type):
        # autocast would run the forward's matmul in low precision and not the backward's (a dtype
        # mismatch there): both run on float32 (or wider) inputs with autocast off, the casts differentiable
        dtype = torch.promote_types(torch.promote_types(state_embed.dtype, action_embed.dtype), torch.float32)
        with torch.autocast(device_type, enabled=False):
            return _SoftplusRowSums.apply(state_embed.to(dtype), action_embed.to(dtype))
    return _SoftplusRowSums.apply(state_embed, action_embed)


def jsd_all_pairs(state_embed: Tensor, action_embed: Tensor) -> Tensor:
    """Per-sample Jensen-Shannon bound with every other sample a marginal sample: shape ``[B]``.

    ``v_i = 2 log 2 - softplus(-T_ii) - mean_{j != i} softplus(T_ij)`` with
    ``T_ij = <e_i, f_j>``: what :func:`~torchrl_pmic.estimators.jsd_per_sample` gives on
    the critic matrix with ``exclude_diagonal=True``, computed by :func:`softplus_row_sums`.

    Args:
        state_embed (Tensor): ``[B, D]`` state embeddings, ``B >= 2``.
        action_embed (Tensor): ``[B, D]`` action embeddings.

    Examples:
        >>> import torch
        >>> from torchrl_pmic.estimators import jsd_per_sample
        >>> e, f = torch.randn(6, 4), torch.randn(6, 4)
        >>> scores = e @ f.T
        >>> torch.allclose(jsd_all_pairs(e, f), jsd_per_sample(scores.diagonal(), scores, exclude_diagonal=True))
        True
    """
    batch = state_embed.shape[0]
    if batch < 2:
        raise ValueError(f"jsd_all_pairs needs at least 2 samples (B >= 2), got B={batch}.")
    joint = (state_embed * action_embed).sum(-1)
    others = softplus_row_sums(state_embed, action_embed) - F.softplus(joint)
    return 2 * _LOG2 - F.softplus(-joint) - others / (batch - 1)
