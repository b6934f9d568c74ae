"""CLUB's Gaussian log-likelihood in one autograd node, its gradient in closed form.

:class:`~torchrl_pmic.CLUB` trains ``q(u | s) = N(mu(s), exp(v(s)))`` with the squashed
log-variance ``v = b tanh(h / b)`` of its head's output ``h``, by maximising
``log q(u_i | s_i) = -1/2 sum_d [(u_id - mu_id)^2 exp(-v_id) + v_id + log 2 pi]``.
Written with tensor operations, autograd records about a dozen elementwise nodes on
``[B, action_dim]`` and runs their backward one by one. :func:`gaussian_log_likelihood`
computes the same values in one node whose backward is the closed form

``dL/dmu = g (u - mu) exp(-v)``, ``dL/dv = g/2 ((u - mu)^2 exp(-v) - 1)``,
``dL/dh = dL/dv (1 - (v / b)^2)``.

The values are the tensor path's bit for bit; the gradients equal it to float32 rounding
(the tanh's derivative is taken from ``v / b`` rather than from ``tanh`` itself;
``tests/test_gaussian_likelihood.py``). ``CLUB(implementation="fused")`` uses it; the
default, ``"tensor"``, keeps the tensor operations, so that runs made before compute the
same. Its saving is measured by ``python benchmarks/levers.py`` (``docs/costs.md``).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torch.autograd.function import once_differentiable

__all__ = ["gaussian_log_likelihood"]

_LOG_2PI = math.log(2 * math.pi)


class _GaussianLogLikelihood(torch.autograd.Function):
    @staticmethod
    def forward(ctx, action: Tensor, mean: Tensor, raw_log_var: Tensor, bound: float):
        log_var = bound * torch.tanh(raw_log_var / bound)
        diff = action - mean
        joint, inv_var = diff.pow(2), torch.exp(-log_var)
        likelihood = -0.5 * (joint * inv_var + log_var + _LOG_2PI).sum(-1)
        ctx.save_for_backward(diff, joint, inv_var, log_var)
        ctx.bound = bound
        ctx.mark_non_differentiable(joint, inv_var, log_var)
        return likelihood, joint, inv_var, log_var

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: Tensor, *_unused):
        diff, joint, inv_var, log_var = ctx.saved_tensors
        grad = grad.unsqueeze(-1)
        grad_mean = grad * diff * inv_var
        grad_raw = None
        if ctx.needs_input_grad[2]:
            grad_raw = (0.5 * grad) * (joint * inv_var - 1) * (1 - (log_var / ctx.bound).pow(2))
        grad_action = -grad_mean if ctx.needs_input_grad[0] else None
        return grad_action, grad_mean if ctx.needs_input_grad[1] else None, grad_raw, None


def gaussian_log_likelihood(
    action: Tensor, mean: Tensor, raw_log_var: Tensor, log_var_bound: float
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``log N(u; mu, exp(v))`` summed over the last dimension, with ``v = b tanh(h / b)``, in one autograd node.

    Args:
        action (Tensor): ``u``, ``[*batch, action_dim]``.
        mean (Tensor): ``mu``, the same shape.
        raw_log_var (Tensor): ``h``, the log-variance head's output before the squash, the same shape.
        log_var_bound (float): ``b``, the squash's bound (``CLUB``'s ``log_var_bound``).

    Returns ``(likelihood, joint, inv_var, log_var)``: the log-likelihood ``[*batch]`` (differentiable in
    all three tensors), and, outside the graph, ``(u - mu)^2``, ``exp(-v)`` and ``v`` (``[*batch,
    action_dim]``), which CLUB's bound reuses.

    Examples:
        >>> import math, torch
        >>> action, mean = torch.tensor([[1.0, 0.0]]), torch.zeros(1, 2, requires_grad=True)
        >>> raw = torch.zeros(1, 2, requires_grad=True)  # unit variance
        >>> likelihood, *_ = gaussian_log_likelihood(action, mean, raw, 1.0)
        >>> bool(torch.isclose(likelihood, torch.tensor([-0.5 - math.log(2 * math.pi)])))
        True
        >>> likelihood.sum().backward()
        >>> mean.grad, raw.grad  # dL/dmu = u - mu; dL/dh = ((u - mu)^2 - 1) / 2
        (tensor([[1., 0.]]), tensor([[ 0.0000, -0.5000]]))
    """
    bound = float(log_var_bound)
    if not bound > 0:
        raise ValueError(f"`log_var_bound` must be positive, got {log_var_bound}.")
    if not (action.shape == mean.shape == raw_log_var.shape):
        raise ValueError(
            f"gaussian_log_likelihood: action, mean and raw_log_var must have one shape, got "
            f"{tuple(action.shape)}, {tuple(mean.shape)} and {tuple(raw_log_var.shape)}"
        )
    return _GaussianLogLikelihood.apply(action, mean, raw_log_var, bound)
