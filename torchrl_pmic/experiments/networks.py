"""What every algorithm of the runner builds alike: its MLPs' arguments and its Adam optimisers."""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import nn

from torchrl_pmic.activations import FastTanh

__all__ = ["ACTIVATIONS", "adam", "mlp_kwargs"]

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


def adam(params: Iterable[torch.Tensor], lr: float) -> torch.optim.Adam:
    """``torch.optim.Adam`` with ``fused=True``: one kernel for all of a network's tensors (on
    the CPU torch otherwise loops over them in Python)."""
    return torch.optim.Adam(params, lr=lr, fused=True)
