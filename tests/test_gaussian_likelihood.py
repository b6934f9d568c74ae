"""CLUB's fused Gaussian likelihood (``CLUB(implementation="fused")``, ``pmic.club.implementation``): the tensor
path's values bit for bit, its gradients to float32 rounding, and the closed form checked against finite
differences in float64."""

from __future__ import annotations

import copy

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchrl_pmic import CLUB, CLUBLoss
from torchrl_pmic.experiments.config import CLUBConfig, MADDPGExperimentConfig
from torchrl_pmic.gaussian_likelihood import gaussian_log_likelihood

STATE_DIM, ACTION_DIM = 12, 6


def batch(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    state = torch.randn(n, STATE_DIM, generator=generator)
    action = torch.rand(n, ACTION_DIM, generator=generator) * 2 - 1
    return state, action


def club_pair(log_var_bound: float = 1.0) -> tuple[CLUB, CLUB]:
    torch.manual_seed(0)
    tensor = CLUB(STATE_DIM, ACTION_DIM, log_var_bound=log_var_bound)
    fused = copy.deepcopy(tensor)
    fused.implementation = "fused"
    return tensor, fused


@pytest.mark.parametrize("bound", [1.0, 2.5])
def test_the_closed_form_gradient_is_the_derivative(bound):
    generator = torch.Generator().manual_seed(1)
    inputs = [torch.randn(5, 3, generator=generator, dtype=torch.float64, requires_grad=True) for _ in range(3)]
    assert torch.autograd.gradcheck(lambda *args: gaussian_log_likelihood(*args, bound)[0], inputs)


@pytest.mark.parametrize("bound", [1.0, 2.5])
def test_fused_values_are_the_tensor_paths_bit_for_bit_and_gradients_within_rounding(bound):
    tensor, fused = club_pair(bound)
    state, action = batch(1024, seed=2)
    results = {}
    for name, club in (("tensor", tensor), ("fused", fused)):
        likelihood, estimate, log_var = club.likelihood_and_bound(state, action, return_log_var=True)
        (-likelihood.mean()).backward()
        grads = {key: parameter.grad for key, parameter in club.named_parameters()}
        results[name] = (likelihood.detach(), estimate, log_var, grads)
    for got, want in zip(results["fused"][:3], results["tensor"][:3]):
        assert torch.equal(got, want)
    grads, want_grads = results["fused"][3], results["tensor"][3]
    assert grads.keys() == want_grads.keys() and len(grads) == 8  # both heads' two layers, weights and biases
    for key, want in want_grads.items():
        torch.testing.assert_close(grads[key], want, rtol=1e-5, atol=1e-7, msg=key)
    assert any(not torch.equal(grads[key], want) for key, want in want_grads.items())  # another computation


def test_three_adam_steps_of_club_loss_stay_within_rounding():
    tensor, fused = club_pair()
    losses = {name: CLUBLoss(club) for name, club in (("tensor", tensor), ("fused", fused))}
    optims = {name: torch.optim.Adam(loss.parameters(), lr=1e-4) for name, loss in losses.items()}
    for step in range(3):
        state, action = batch(1024, seed=10 + step)
        data = TensorDict({"state": state, "action": action}, [1024])
        outs = {}
        for name, loss in losses.items():
            out = loss(data)
            out["loss_club"].backward()
            optims[name].step()
            optims[name].zero_grad()
            outs[name] = out
        torch.testing.assert_close(outs["fused"]["loss_club"], outs["tensor"]["loss_club"], rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(outs["fused"]["mi_club"], outs["tensor"]["mi_club"], rtol=1e-6, atol=1e-6)
    for (key, got), want in zip(fused.named_parameters(), tensor.parameters()):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-7, msg=key)


def test_an_unknown_implementation_or_mismatched_shapes_are_refused_by_name():
    with pytest.raises(ValueError, match=r"`implementation` must be one of \('tensor', 'fused'\), got 'closed'"):
        CLUB(STATE_DIM, ACTION_DIM, implementation="closed")
    action = torch.zeros(4, 3)
    with pytest.raises(ValueError, match=r"one shape, got \(4, 3\), \(4, 2\) and \(4, 3\)"):
        gaussian_log_likelihood(action, torch.zeros(4, 2), action, 1.0)
    node = OmegaConf.structured(CLUBConfig)
    node.implementation = "closed"
    with pytest.raises(ValueError, match=r"pmic\.club\.implementation must be tensor or fused, got 'closed'"):
        CLUBConfig.check(node, "pmic.club")


def test_the_fused_likelihood_is_refused_for_discrete_actions_by_its_option():
    from torchrl_pmic.envs import make_env
    from torchrl_pmic.experiments.pmic import build_replay_and_pmic

    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.pmic.club.implementation = "fused"
    env = make_env("predator_prey", num_envs=2, seed=0, n_agents=3, max_steps=25)
    with pytest.raises(ValueError, match=r"pmic\.club\.implementation=fused: .* discrete \(CategoricalCLUB\)"):
        build_replay_and_pmic(env, cfg, action_sizes=[5, 5, 5])
    cfg.pmic.club.implementation = "tensor"
    _, pmic = build_replay_and_pmic(env, cfg, action_sizes=[5, 5, 5])
    assert type(pmic.mi_loss.club_loss.club).__name__ == "CategoricalCLUB"
