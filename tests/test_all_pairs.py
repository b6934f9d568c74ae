"""The fused all-pairs Jensen-Shannon bound equals the plain tensor path: values, gradients, losses."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch.nn import functional as F

from torchrl_pmic.all_pairs import ROW_SUMS, jsd_all_pairs, softplus_row_sums
from torchrl_pmic.estimators import MINE, jsd_per_sample
from torchrl_pmic.objectives import MINELoss


def _embeddings(batch, dim, scale, dtype=torch.float32, seed=0):
    generator = torch.Generator().manual_seed(seed)
    state = (scale * torch.randn(batch, dim, generator=generator, dtype=dtype)).requires_grad_()
    action = (scale * torch.randn(batch, dim, generator=generator, dtype=dtype)).requires_grad_()
    return state, action


def _plain(state, action):
    scores = state @ action.T
    return jsd_per_sample(scores.diagonal(), scores, exclude_diagonal=True)


@pytest.mark.parametrize("row_sums", ROW_SUMS)
@pytest.mark.parametrize("batch", [2, 7, 1000, 1024])  # 1000: 15 blocks of 64 and 40 left over
@pytest.mark.parametrize("scale", [0.1, 1.0, 4.0])  # scores of std ~0.1, ~8, ~130: softplus' linear tail too
def test_values_and_gradients_match_the_plain_path(batch, scale, row_sums):
    state, action = _embeddings(batch, 64, scale, dtype=torch.float64)
    weights = torch.randn(batch, dtype=torch.float64)  # a loss that weighs the samples unequally
    fused = jsd_all_pairs(state, action, row_sums=row_sums)
    fused_grads = torch.autograd.grad((weights * fused).sum(), (state, action))
    plain = _plain(state, action)
    plain_grads = torch.autograd.grad((weights * plain).sum(), (state, action))
    torch.testing.assert_close(fused, plain, rtol=1e-10, atol=1e-10)
    # torch's softplus is exactly linear above 20, so its slope there is 1, not sigmoid(T) = 1 - O(e^-20)
    for got, expected in zip(fused_grads, plain_grads):
        torch.testing.assert_close(got, expected, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("row_sums", ROW_SUMS)
def test_float32_at_the_training_batch_matches_within_float_tolerance(row_sums):
    state, action = _embeddings(1024, 64, 1.0)
    fused = jsd_all_pairs(state, action, row_sums=row_sums)
    fused_grads = torch.autograd.grad(fused.mean(), (state, action))
    plain = _plain(state, action)
    plain_grads = torch.autograd.grad(plain.mean(), (state, action))
    torch.testing.assert_close(fused, plain, rtol=1e-5, atol=1e-4)
    for got, expected in zip(fused_grads, plain_grads):
        torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-7)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("scale", [0.3, 1.0, 4.0])
def test_sigmoid_products_sum_as_exactly_as_softplus_and_give_the_same_gradient(scale, dtype):
    state, action = _embeddings(1000, 64, scale, dtype=dtype)
    weights = torch.randn(1000, dtype=dtype)
    reference = F.softplus(state.detach().double() @ action.detach().double().T).sum(-1)
    sums, grads = {}, {}
    for row_sums in ROW_SUMS:
        sums[row_sums] = softplus_row_sums(state, action, row_sums=row_sums)
        grads[row_sums] = torch.autograd.grad((weights * sums[row_sums]).sum(), (state, action))
    errors = {name: ((value.double() - reference).abs() / reference).max().item() for name, value in sums.items()}
    # float32: both within a few roundings of the float64 sum (measured ~2e-7 each); float64: torch's
    # softplus is exactly linear above 20, the products are not, hence the difference of ~e^-20 there
    assert errors["sigmoid_products"] < (1e-6 if dtype == torch.float32 else 1e-10), errors
    assert errors["sigmoid_products"] < 2 * errors["softplus"] + (0 if dtype == torch.float32 else 1e-10), errors
    for got, expected in zip(grads["sigmoid_products"], grads["softplus"]):
        assert torch.equal(got, expected)  # the backward's sigmoid(T) is computed alike


def test_sigmoid_products_of_entries_far_below_zero_lose_only_float_rounding_near_one():
    state = torch.full((4, 1), -1.0)
    action = torch.full((4, 1), 30.0)  # T = -30 everywhere: softplus(T) = e^-30 ~ 9e-14 per entry
    sums = softplus_row_sums(state, action)
    # each sigmoid(30) rounds to 1 in float32: the sum's absolute error is at most float32's spacing near 1 per entry
    assert (sums - F.softplus(state @ action.T).sum(-1)).abs().max() <= 4 * torch.finfo(torch.float32).eps
    assert torch.equal(sums, softplus_row_sums(state, action).detach())


@pytest.mark.parametrize(("dtype", "rtol"), [(torch.float16, 1e-3), (torch.bfloat16, 1e-2), (torch.float32, 1e-6)])
def test_sigmoid_products_do_not_underflow(dtype, rtol):
    # T = 0: every factor is sigmoid(0) = 1/2, the smallest there is; 64 of them multiply to 2^-64, zero in
    # float16, whose blocks are shorter
    state, action = torch.zeros(300, 4, dtype=dtype), torch.ones(300, 4, dtype=dtype)
    sums = softplus_row_sums(state, action)
    assert sums.dtype == dtype
    torch.testing.assert_close(sums.float(), torch.full((300,), 300 * math.log(2.0)), rtol=rtol, atol=0)


def test_row_sums_must_be_a_known_way():
    with pytest.raises(ValueError, match=r"`row_sums` must be one of \('sigmoid_products', 'softplus'\), got 'exp'"):
        softplus_row_sums(torch.zeros(4, 3), torch.zeros(4, 3), row_sums="exp")


def test_row_sums_include_the_diagonal_and_only_one_input_may_need_a_gradient():
    state, action = _embeddings(5, 3, 1.0)
    action = action.detach()
    sums = softplus_row_sums(state, action)
    torch.testing.assert_close(sums, F.softplus(state @ action.T).sum(-1))
    (grad_state,) = torch.autograd.grad(sums.sum(), (state,))
    torch.testing.assert_close(grad_state, torch.sigmoid(state @ action.T) @ action)


def test_no_grad_and_inference_mode_give_the_same_values():
    state, action = _embeddings(16, 8, 1.0)
    expected = jsd_all_pairs(state, action).detach()
    with torch.no_grad():
        torch.testing.assert_close(jsd_all_pairs(state, action), expected)
    with torch.inference_mode():
        torch.testing.assert_close(jsd_all_pairs(state, action), expected)


@pytest.mark.parametrize("function", [softplus_row_sums, jsd_all_pairs])
def test_a_double_backward_raises_rather_than_treat_the_slope_as_constant(function):
    state, action = _embeddings(6, 3, 1.0)
    (grad_state,) = torch.autograd.grad(function(state, action).sum(), (state,), create_graph=True)
    with pytest.raises(RuntimeError, match="differentiate twice a function that was marked with @once_differentiable"):
        grad_state.sum().backward()


def test_under_cpu_autocast_it_computes_in_float32_forward_and_backward():
    state, action = _embeddings(64, 16, 1.0)
    weights = torch.randn(64)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        low = torch.nn.functional.linear(state, torch.eye(16))  # bfloat16, as autocast's layers give it
        assert low.dtype == torch.bfloat16
        sums = softplus_row_sums(low, action)
        bound = jsd_all_pairs(low, action)
    assert sums.dtype == torch.float32
    grads = torch.autograd.grad((weights * sums).sum(), (state, action))
    expected_input = low.detach().float().requires_grad_()  # the same bfloat16 values, in float32 throughout
    expected = softplus_row_sums(expected_input, action)
    expected_grads = torch.autograd.grad((weights * expected).sum(), (expected_input, action))
    torch.testing.assert_close(sums, expected, rtol=1e-6, atol=1e-5)
    torch.testing.assert_close(bound, jsd_all_pairs(expected_input, action), rtol=1e-6, atol=1e-5)
    torch.testing.assert_close(grads[1], expected_grads[1], rtol=1e-6, atol=1e-6)
    # the state's gradient came back through autocast's bfloat16 linear layer
    torch.testing.assert_close(grads[0], expected_grads[0], rtol=2e-2, atol=2e-2)


def test_shape_errors_name_what_came():
    with pytest.raises(ValueError, match=r"\[B, D\], got \(4, 3\) and \(4, 2\)"):
        softplus_row_sums(torch.zeros(4, 3), torch.zeros(4, 2))
    with pytest.raises(ValueError, match="B >= 2"):
        jsd_all_pairs(torch.zeros(1, 3), torch.zeros(1, 3))


def _twin_mines(implementation="fused", **kwargs):
    torch.manual_seed(0)
    fused = MINE(42, 6, implementation=implementation, **kwargs)
    plain = MINE(42, 6, implementation="tensor", **kwargs)
    plain.load_state_dict(fused.state_dict())
    return fused, plain


@pytest.mark.parametrize("implementation", ["fused", "fused_softplus"])
def test_mine_loss_and_parameter_gradients_match_with_and_without_fusing(implementation):
    fused, plain = _twin_mines(implementation)
    batch = TensorDict({"state": torch.randn(1024, 42), "action": torch.randn(1024, 6)}, [1024])
    losses = {}
    for name, mine in (("fused", fused), ("plain", plain)):
        loss_fn = MINELoss(mine)
        loss_fn.set_keys(state="state", action="action")
        out = loss_fn(batch)
        out["loss_mine"].backward()
        losses[name] = out
    torch.testing.assert_close(losses["fused"]["loss_mine"], losses["plain"]["loss_mine"])
    torch.testing.assert_close(losses["fused"]["mi_mine"], losses["plain"]["mi_mine"])
    for (name, p_fused), p_plain in zip(fused.named_parameters(), plain.parameters()):
        torch.testing.assert_close(p_fused.grad, p_plain.grad, rtol=1e-4, atol=1e-6, msg=name)


@pytest.mark.parametrize("implementation", ["fused", "fused_softplus"])
@pytest.mark.parametrize("kwargs", [{"bound": "dv"}, {"marginals": 8}])
def test_fusing_applies_only_to_the_all_pairs_jsd_bound(implementation, kwargs):
    fused, plain = _twin_mines(implementation, **kwargs)
    state, action = torch.randn(64, 42), torch.randn(64, 6)
    assert torch.equal(fused(state, action), plain(state, action))  # the same plain path, bit for bit


@pytest.mark.parametrize("implementation, row_sums", [(None, "sigmoid_products"), ("fused_softplus", "softplus")])
def test_each_fused_implementation_computes_its_row_sums_bit_for_bit(implementation, row_sums):
    torch.manual_seed(0)
    mine = MINE(42, 6) if implementation is None else MINE(42, 6, implementation=implementation)
    state, action = torch.randn(256, 42), torch.randn(256, 6)
    expected = jsd_all_pairs(*mine._embed(state, action), row_sums=row_sums)
    assert torch.equal(mine(state, action), expected)


def test_implementation_must_be_a_known_one():
    expected = r"`implementation` must be one of \('fused', 'fused_softplus', 'tensor'\), got 'plain'"
    with pytest.raises(ValueError, match=expected):
        MINE(4, 2, implementation="plain")
