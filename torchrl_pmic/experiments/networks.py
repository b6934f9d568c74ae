"""What the examples' networks share: their MLPs' arguments from the config, and the gradient clip
of networks stacked per agent."""

from __future__ import annotations

from torch import nn

from torchrl_pmic.activations import FastTanh

__all__ = ["ACTIVATIONS", "clip_grad_norm_per_agent", "mlp_kwargs"]

#: ``model.activation`` -> the hidden layers' activation
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


def mlp_kwargs(model_cfg, device) -> dict:
    """``MultiAgentMLP``'s layer arguments from the ``model`` node: ``model.cells`` when set,
    else ``model.depth`` layers of ``model.hidden`` units, with ``model.activation``
    (``tanh`` is :class:`~torchrl_pmic.activations.FastTanh` unless ``model.fast_tanh=false``).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.experiments.config import ModelConfig
        >>> kwargs = mlp_kwargs(OmegaConf.structured(ModelConfig(cells=[200, 100])), "cpu")
        >>> kwargs["num_cells"], kwargs["activation_class"].__name__
        ([200, 100], 'ReLU')
    """
    cells = list(model_cfg.cells) if model_cfg.cells else [model_cfg.hidden] * model_cfg.depth
    activation = ACTIVATIONS[model_cfg.activation]
    if activation is nn.Tanh and model_cfg.fast_tanh:
        activation = FastTanh
    return dict(num_cells=cells, activation_class=activation, device=device)


def clip_grad_norm_per_agent(params, max_norm: float) -> None:
    """Clips the gradient norm of each agent's network on its own, in place.

    ``params`` are the parameters of networks stacked along their first dimension (one
    entry per agent), as ``MultiAgentMLP(share_params=False)`` keeps them: agent ``a``'s
    norm is taken over ``p.grad[a]`` of every parameter ``p``, like
    ``torch.nn.utils.clip_grad_norm_`` applied to each agent's network separately.

    Examples:
        >>> import torch
        >>> weight = torch.zeros(2, 3, requires_grad=True)
        >>> weight.grad = torch.tensor([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0]])
        >>> clip_grad_norm_per_agent([weight], max_norm=1.0)
        >>> weight.grad
        tensor([[0.6000, 0.8000, 0.0000],
                [0.3000, 0.4000, 0.0000]])
    """
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    squared = sum(g.pow(2).reshape(g.shape[0], -1).sum(-1) for g in grads)
    scale = (max_norm / (squared.sqrt() + 1e-6)).clamp(max=1.0)
    for grad in grads:
        grad.mul_(scale.view(-1, *([1] * (grad.ndim - 1))))
