"""FastTanh equals torch's tanh within float32 rounding, forward and backward, and the runner picks it for tanh."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf
from torch import nn
from torchrl.modules import MultiAgentMLP

from torchrl_pmic.activations import FastTanh, fast_tanh
from torchrl_pmic.experiments.config import ModelConfig
from torchrl_pmic.experiments.networks import mlp_kwargs


@pytest.mark.parametrize("scale", [1e-3, 1.0, 5.0, 50.0])
def test_values_and_gradients_match_torch_tanh_within_float32_rounding(scale):
    x = (scale * torch.randn(3060, 256, generator=torch.Generator().manual_seed(0))).requires_grad_()
    grad = torch.randn(3060, 256)
    fast, reference = fast_tanh(x), torch.tanh(x)
    # 2 sigmoid(2x) - 1 rounds sigmoid's value near 1/2 and 1: float32's spacing there, not more
    assert (fast - reference).abs().max() <= 2 * torch.finfo(torch.float32).eps
    (fast_grad,) = torch.autograd.grad(fast, x, grad)
    (reference_grad,) = torch.autograd.grad(reference, x, grad)
    # grad * (1 - y^2) with y off by 2e-7 and |grad| up to ~5: about 2e-6
    torch.testing.assert_close(fast_grad, reference_grad, rtol=0, atol=2e-6)


def test_float64_gradients_and_second_derivatives_are_exact():
    x = torch.randn(6, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(fast_tanh, (x,))
    assert torch.autograd.gradgradcheck(fast_tanh, (x,))
    torch.testing.assert_close(fast_tanh(x), torch.tanh(x), rtol=0, atol=1e-15)


def test_infinities_and_nan_map_as_tanh_does():
    x = torch.tensor([float("-inf"), -1e30, 0.0, 1e30, float("inf"), float("nan")])
    torch.testing.assert_close(fast_tanh(x), torch.tanh(x), equal_nan=True)


def test_inside_vmap_it_is_torch_tanh_and_outside_the_sigmoid_path():
    x = torch.randn(3, 64, 32)
    assert torch.equal(torch.vmap(fast_tanh)(x), torch.tanh(x))
    assert type(fast_tanh(x.requires_grad_()).grad_fn).__name__ == "_SigmoidTanhBackward"


def test_integer_input_falls_back_to_torch_tanh():
    x = torch.arange(-3, 4)
    assert torch.equal(fast_tanh(x), torch.tanh(x))


@pytest.mark.parametrize(
    ("centralized", "share_params"), [(True, True), (False, False)]
)  # a critic; per-agent actors, which MultiAgentMLP runs under torch.vmap
def test_a_network_with_fast_tanh_matches_one_with_nn_tanh_on_a_fixed_batch(centralized, share_params):
    torch.manual_seed(0)
    nets = {
        activation: MultiAgentMLP(
            n_agent_inputs=18,
            n_agent_outputs=2,
            n_agents=3,
            centralized=centralized,
            share_params=share_params,
            depth=2,
            num_cells=256,
            activation_class=activation,
        )
        for activation in (nn.Tanh, FastTanh)
    }
    nets[FastTanh].load_state_dict(nets[nn.Tanh].state_dict())
    batch = torch.randn(1020, 3, 18)
    outputs = {activation: net(batch) for activation, net in nets.items()}
    torch.testing.assert_close(outputs[FastTanh], outputs[nn.Tanh], rtol=1e-5, atol=1e-6)
    for output in outputs.values():
        output.square().mean().backward()
    for (name, fast), reference in zip(nets[FastTanh].named_parameters(), nets[nn.Tanh].parameters()):
        torch.testing.assert_close(fast.grad, reference.grad, rtol=1e-4, atol=1e-6, msg=name)


@pytest.mark.parametrize(
    ("activation", "fast", "expected"),
    [("tanh", True, FastTanh), ("tanh", False, nn.Tanh), ("relu", True, nn.ReLU), ("relu", False, nn.ReLU)],
)
def test_the_runner_builds_fast_tanh_for_tanh_unless_switched_off(activation, fast, expected):
    cfg = OmegaConf.structured(ModelConfig(activation=activation, fast_tanh=fast))
    assert mlp_kwargs(cfg, "cpu")["activation_class"] is expected
