"""The all-pairs Jensen-Shannon bound of a separable critic, without autograd's ``[B, B]`` graph.

MINE's critic is ``T_ij = <e_i, f_j>`` (state and action embeddings), and with every other
sample of the batch a marginal sample its Jensen-Shannon bound needs
``sum_j softplus(T_ij)`` for every row ``i``. Written with plain tensor operations, autograd
keeps the ``[B, B]`` matrix, runs softplus' backward over it, builds a second ``[B, B]``
gradient for the diagonal and adds the two. :func:`softplus_row_sums` computes the same
row sums in one autograd node: its forward keeps only ``sigmoid(T)`` (the derivative of
softplus), and its backward is two matrix products,
``dL/de = g * (sigmoid(T) @ f)`` and ``dL/df = sigmoid(T)^T @ (g * e)``.

Its forward has two ways to the row sums (``row_sums``):

* ``"sigmoid_products"`` (default): ``softplus(x) = relu(x) - log sigmoid(|x|)``, and the
  logarithms of each row are taken of products of 64 factors at a time,
  ``sum_j log sigmoid(|T_ij|) = sum_blocks log prod_j sigmoid(|T_ij|)``. Each factor lies
  in ``[1/2, 1)``, so a block's product stays above ``2^-64``, far from float32's
  underflow. On a CPU torch's sigmoid costs less than its softplus (its log1p and exp),
  and one logarithm per 64 entries is nearly free, so MINE's forward is faster than the
  softplus one. The values differ from softplus' by floating-point reassociation, plus
  float32's rounding of each ``sigmoid(|T|)`` near 1 (at most about ``6e-8`` per entry,
  absolute): a row whose entries all lie far below 0 sums to about 0 rather than to its tiny
  true value.
* ``"softplus"``: torch's softplus over the matrix, then the sum.

Both keep the same ``sigmoid(T)``, so their gradients are identical. The results equal the
plain path's up to floating-point reassociation, and the gradient above ``T = 20``, where
torch's softplus turns exactly linear (slope 1, here ``sigmoid(T) = 1 - O(e^-20)``).
:class:`~torchrl_pmic.MINE` picks one of these paths by its ``implementation``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torch.autograd.function import once_differentiable
from torch.nn import functional as F

__all__ = ["ROW_SUMS", "check_row_sums", "jsd_all_pairs", "softplus_row_sums"]

_LOG2 = math.log(2.0)

#: the forward's ways to ``sum_j softplus(T_ij)`` (see the module's docstring)
ROW_SUMS = ("sigmoid_products", "softplus")

_BLOCK = 64  # factors in [1/2, 1) per product: at least 2^-64, far above float32's smallest normal


def _block_size(dtype: torch.dtype) -> int:
    """64, or fewer where ``2^-64`` is below the dtype's smallest normal number (float16: 13)."""
    return min(_BLOCK, int(-math.log2(torch.finfo(dtype).tiny)) - 1)


def _minus_log_sigmoid_row_sums(magnitude_sigmoid: Tensor) -> Tensor:
    """``-sum_j log h_ij`` for ``h`` in ``[1/2, 1)``, one logarithm per block of factors."""
    rows, columns = magnitude_sigmoid.shape
    block = _block_size(magnitude_sigmoid.dtype)
    whole = columns - columns % block
    logs = magnitude_sigmoid[:, :whole].reshape(rows, whole // block, block).prod(-1).log_().sum(-1)
    if whole < columns:
        logs = logs + magnitude_sigmoid[:, whole:].log().sum(-1)
    return logs.neg_()


def _row_sums_and_slope(scores: Tensor, row_sums: str, keep_slope: bool) -> tuple[Tensor, Tensor | None]:
    """``sum_j softplus(scores_ij)`` and, where ``keep_slope``, ``sigmoid(scores)``; overwrites ``scores``."""
    if row_sums == "softplus":
        sums = F.softplus(scores).sum(-1)
        return sums, (scores.sigmoid_() if keep_slope else None)  # in place: one [B, B] buffer
    sums = scores.clamp_min(0).sum(-1)
    if not keep_slope:
        return sums + _minus_log_sigmoid_row_sums(scores.abs_().sigmoid_()), None
    slope = scores.sigmoid_()
    magnitude_sigmoid = torch.rsub(slope, 1)  # sigmoid(|x|) = max(sigmoid(x), 1 - sigmoid(x))
    torch.maximum(magnitude_sigmoid, slope, out=magnitude_sigmoid)
    return sums + _minus_log_sigmoid_row_sums(magnitude_sigmoid), slope


class _SoftplusRowSums(torch.autograd.Function):
    @staticmethod
    def forward(ctx, state_embed: Tensor, action_embed: Tensor, row_sums: str) -> Tensor:
        keep_slope = any(ctx.needs_input_grad[:2])
        sums, slope = _row_sums_and_slope(state_embed @ action_embed.T, row_sums, keep_slope)
        if keep_slope:
            ctx.save_for_backward(state_embed, action_embed, slope)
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
    return grad_state, grad_action, None


def softplus_row_sums(state_embed: Tensor, action_embed: Tensor, *, row_sums: str = "sigmoid_products") -> Tensor:
    """``sum_j softplus(<e_i, f_j>)`` for every row ``i``, the diagonal included: shape ``[B]``.

    Differentiable once (a double backward raises). Under autocast the inputs are cast to
    float32 and the result is float32: ``B`` terms are summed per row.

    Args:
        state_embed (Tensor): ``[B, D]`` embeddings ``e_i``.
        action_embed (Tensor): ``[B, D]`` embeddings ``f_j``.

    Keyword Args:
        row_sums (str, optional): how the forward sums, one of :data:`ROW_SUMS`:
            ``"sigmoid_products"`` (``relu(T) - log sigmoid(|T|)``, one logarithm per 64
            entries) or ``"softplus"`` (torch's softplus, then the sum); the same values up
            to floating-point reassociation (the module's docstring) and the same gradient.
            Defaults to ``"sigmoid_products"``.

    Examples:
        >>> import torch
        >>> from torch.nn import functional as F
        >>> e, f = torch.randn(5, 3), torch.randn(5, 3)
        >>> torch.allclose(softplus_row_sums(e, f), F.softplus(e @ f.T).sum(-1))
        True
        >>> torch.allclose(softplus_row_sums(e, f, row_sums="softplus"), F.softplus(e @ f.T).sum(-1))
        True
    """
    check_row_sums(row_sums)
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
            return _SoftplusRowSums.apply(state_embed.to(dtype), action_embed.to(dtype), row_sums)
    return _SoftplusRowSums.apply(state_embed, action_embed, row_sums)


def check_row_sums(row_sums: str) -> str:
    """``row_sums`` if it is one of :data:`ROW_SUMS`; else a ``ValueError`` naming what came.

    Examples:
        >>> check_row_sums("softplus")
        'softplus'
    """
    if row_sums not in ROW_SUMS:
        raise ValueError(f"`row_sums` must be one of {ROW_SUMS}, got {row_sums!r}.")
    return row_sums


def jsd_all_pairs(state_embed: Tensor, action_embed: Tensor, *, row_sums: str = "sigmoid_products") -> Tensor:
    """Per-sample Jensen-Shannon bound with every other sample a marginal sample: shape ``[B]``.

    ``v_i = 2 log 2 - softplus(-T_ii) - mean_{j != i} softplus(T_ij)`` with
    ``T_ij = <e_i, f_j>``: what :func:`~torchrl_pmic.estimators.jsd_per_sample` gives on
    the critic matrix with ``exclude_diagonal=True``, computed by :func:`softplus_row_sums`.

    Args:
        state_embed (Tensor): ``[B, D]`` state embeddings, ``B >= 2``.
        action_embed (Tensor): ``[B, D]`` action embeddings.

    Keyword Args:
        row_sums (str, optional): the forward's way to the row sums, passed to
            :func:`softplus_row_sums`. Defaults to ``"sigmoid_products"``.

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
    others = softplus_row_sums(state_embed, action_embed, row_sums=row_sums) - F.softplus(joint)
    return 2 * _LOG2 - F.softplus(-joint) - others / (batch - 1)
