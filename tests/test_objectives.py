import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_pmic.entries import joint_entry
from torchrl_pmic.estimators import (
    CLUB,
    MINE,
    CategoricalCLUB,
    dv_per_sample,
    marginal_log_mean_exp,
    split_scores,
)
from torchrl_pmic.objectives import CLUBLoss, DualMILoss, MINELoss


def flat_batch(n=32, state_dim=6, action_dim=2):
    data = {"state": torch.randn(n, state_dim), "action": torch.randn(n, action_dim)}
    return TensorDict(data, batch_size=[n])


def agents_batch(n=32, n_agents=3, obs_dim=4, act_dim=2):
    agents = {"observation": torch.randn(n, n_agents, obs_dim), "action": torch.randn(n, n_agents, act_dim)}
    return TensorDict({"agents": agents}, batch_size=[n])


def all_losses(state_dim=6, action_dim=2):
    return [
        MINELoss(MINE(state_dim, action_dim)),
        MINELoss(MINE(state_dim, action_dim, bound="dv")),
        CLUBLoss(CLUB(state_dim, action_dim)),
    ]


# ---------------------------------------------------------------- joint_entry


def test_joint_entry_flattens_agent_dims():
    td = agents_batch(n=5)
    obs = joint_entry(td, ("agents", "observation"))
    assert obs.shape == (5, 12)
    assert torch.equal(obs[:, 4:8], td["agents", "observation"][:, 1])
    td2 = TensorDict({"x": torch.randn(2, 5, 3, 4), "r": torch.randn(2, 5)}, batch_size=[2, 5])
    assert joint_entry(td2, "x").shape == (2, 5, 12)
    assert joint_entry(td2, "r").shape == (2, 5, 1)


def test_joint_entry_errors():
    td = TensorDict({"agents": {"action": torch.zeros(4, 3, dtype=torch.long)}}, batch_size=[4])
    with pytest.raises(KeyError, match=r"'state'.*Available keys: \[\('agents', 'action'\)\]"):
        joint_entry(td, "state")
    with pytest.raises(TypeError, match=r"\('agents', 'action'\).*floating-point.*torch.int64"):
        joint_entry(td, ("agents", "action"))
    assert joint_entry(td, ("agents", "action"), floating=False).dtype == torch.long
    with pytest.raises(TypeError, match="must be a tensor"):
        joint_entry(td, "agents")


# ---------------------------------------------------------------- keys


@pytest.mark.parametrize("index", range(3))
def test_default_keys_and_outputs(index):
    torch.manual_seed(0)
    loss_fn = all_losses()[index]
    assert loss_fn.tensor_keys.state == "state" and loss_fn.tensor_keys.action == "action"
    assert loss_fn.in_keys == ["state", "action"]
    out = loss_fn(flat_batch())
    assert set(out.keys()) == set(loss_fn.out_keys)
    assert out.batch_size == torch.Size([])
    for key, value in out.items():
        assert value.shape == () and torch.isfinite(value)
        assert value.requires_grad == key.startswith("loss_")


@pytest.mark.parametrize("index", range(3))
def test_set_keys_to_multi_agent_entries(index):
    torch.manual_seed(0)
    loss_fn = all_losses(state_dim=12, action_dim=6)[index]
    loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
    td = agents_batch(n=16)
    state, action = td["agents", "observation"].reshape(16, 12), td["agents", "action"].reshape(16, 6)
    flat = TensorDict({"state": state, "action": action}, batch_size=[16])
    loss_fn.eval()  # keep the DV moving average still, so both calls see the same state
    out = loss_fn(td)
    loss_fn.set_keys(state=None, action=None)  # back to the defaults
    assert loss_fn.tensor_keys.state == "state"
    torch.testing.assert_close(out, loss_fn(flat))


def test_set_keys_unknown_name_raises():
    with pytest.raises(ValueError, match="observation is not an accepted tensordict key"):
        MINELoss(MINE(6, 2)).set_keys(observation="obs")


@pytest.mark.parametrize("index", range(3))
def test_missing_key_raises(index):
    loss_fn = all_losses()[index]
    loss_fn.set_keys(action=("agents", "action"))
    with pytest.raises(KeyError, match=r"\('agents', 'action'\) not found"):
        loss_fn(flat_batch())


def test_bad_input_raises():
    loss_fn = MINELoss(MINE(6, 2))
    td = flat_batch()
    td["action"] = torch.zeros(32, 3, dtype=torch.long)  # neither a one-hot of width 2 nor indices with sizes
    with pytest.raises(TypeError, match=r"'action' holds integers.*\(32, 3\).*MINE.*a one-hot of width 2"):
        loss_fn(td)
    with pytest.raises(ValueError, match="reduction must be one of .*'mean', 'sum', 'none'.*got 'max'"):
        MINELoss(MINE(6, 2), reduction="max")
    with pytest.raises(ValueError, match="batch dimension"):
        loss_fn(TensorDict({"state": torch.randn(6), "action": torch.randn(2)}, batch_size=[]))
    with pytest.raises(ValueError, match="at least 2 samples"):
        loss_fn(flat_batch(n=1))
    with pytest.raises(TypeError, match="`mine` must be a MINE"):
        MINELoss(CLUB(6, 2))
    with pytest.raises(TypeError, match="`club` must be a CLUB"):
        CLUBLoss(MINE(6, 2))
    with pytest.raises(ValueError, match="ema_decay"):
        MINELoss(MINE(6, 2), ema_decay=1.0)


# ---------------------------------------------------------------- gradients and values


@pytest.mark.parametrize("index", range(3))
def test_gradients_reach_only_the_estimator(index):
    torch.manual_seed(0)
    loss_fn = all_losses()[index]
    actor = nn.Linear(6, 2)
    encoder = nn.Linear(6, 6)
    state = encoder(torch.randn(32, 6))
    td = TensorDict({"state": state, "action": actor(state)}, batch_size=[32])
    loss_key = loss_fn.out_keys[0]
    loss_fn(td)[loss_key].backward()
    assert all(p.grad is None for p in [*actor.parameters(), *encoder.parameters()])
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in loss_fn.parameters())


def test_jsd_loss_is_minus_the_bound_and_deterministic():
    torch.manual_seed(0)
    mine = MINE(6, 2)
    loss_fn = MINELoss(mine)
    td = flat_batch()
    out = loss_fn(td)
    expected = mine(td["state"], td["action"]).mean()
    torch.testing.assert_close(out["mi_mine"], expected)
    torch.testing.assert_close(out["loss_mine"], -expected)
    torch.testing.assert_close(loss_fn(td), out)


def test_club_loss_is_the_negative_log_likelihood():
    torch.manual_seed(0)
    club = CLUB(6, 2)
    td = flat_batch()
    out = CLUBLoss(club)(td)
    torch.testing.assert_close(out["loss_club"], -club.log_likelihood(td["state"], td["action"]).mean())
    torch.testing.assert_close(out["mi_club"], club(td["state"], td["action"]).mean())


@pytest.mark.parametrize("one_hot", [False, True])
def test_club_loss_with_discrete_agent_actions(one_hot):
    torch.manual_seed(0)
    club = CategoricalCLUB(12, [5, 5, 5])
    index = torch.randint(5, (16, 3))
    action = nn.functional.one_hot(index, 5) if one_hot else index  # integer dtype either way
    td = TensorDict({"agents": {"observation": torch.randn(16, 3, 4), "action": action}}, batch_size=[16])
    loss_fn = CLUBLoss(club)
    loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
    out = loss_fn(td)
    state = td["agents", "observation"].reshape(16, 12)
    torch.testing.assert_close(out["loss_club"], -club.log_likelihood(state, index).mean())
    torch.testing.assert_close(out["mi_club"], club(state, index).mean())
    out["loss_club"].backward()


def test_dv_moving_average():
    torch.manual_seed(0)
    mine = MINE(6, 2, bound="dv")
    loss_fn = MINELoss(mine, ema_decay=0.9)
    assert "log_ema" in loss_fn.state_dict() and torch.isnan(loss_fn.log_ema)
    first, second = flat_batch(), flat_batch()

    out = loss_fn(first)
    lme_first = marginal_log_mean_exp(split_scores(mine.scores(first["state"], first["action"]))[1]).detach()
    torch.testing.assert_close(loss_fn.log_ema, lme_first)
    # With the average equal to the batch's own term, the surrogate is -(mean T_ii - 1).
    joint = mine.scores(first["state"], first["action"]).diagonal().mean()
    torch.testing.assert_close(out["loss_mine"], -(joint - 1))
    bound = dv_per_sample(*split_scores(mine.scores(first["state"], first["action"]))).mean()
    torch.testing.assert_close(out["mi_mine"], bound)

    loss_fn(second)
    lme_second = marginal_log_mean_exp(split_scores(mine.scores(second["state"], second["action"]))[1]).detach()
    expected = torch.log(0.9 * lme_first.exp() + 0.1 * lme_second.exp())
    torch.testing.assert_close(loss_fn.log_ema, expected)
    torch.testing.assert_close(loss_fn.state_dict()["log_ema"], expected)

    loss_fn.eval()
    loss_fn(first)
    torch.testing.assert_close(loss_fn.log_ema, expected)

    restored = MINELoss(MINE(6, 2, bound="dv"))
    restored.load_state_dict(loss_fn.state_dict())
    torch.testing.assert_close(restored.log_ema, expected)


def test_dv_surrogate_gradient():
    # d/dtheta of the surrogate is -(E_P[grad T] - E_Q[exp(T) grad T] / ema).
    torch.manual_seed(0)
    mine = MINE(6, 2, bound="dv", hidden_dim=8, embed_dim=4)
    loss_fn = MINELoss(mine, ema_decay=0.5)
    loss_fn(flat_batch())  # give the average a history
    td = flat_batch()
    loss_fn.zero_grad()
    loss_fn(td)["loss_mine"].backward()
    grads = [p.grad.clone() for p in mine.parameters()]

    scores = mine.scores(td["state"], td["action"])
    off = ~torch.eye(32, dtype=torch.bool)
    weights = scores.detach().exp() * off / (off.sum() * loss_fn.log_ema.exp())
    manual = -(scores.diagonal().mean() - (weights * scores).sum())
    for grad, expected in zip(grads, torch.autograd.grad(manual, list(mine.parameters()))):
        torch.testing.assert_close(grad, expected)


# ---------------------------------------------------------------- DualMILoss


def dual(positive=None, negative=None):
    """DualMILoss's input: one tensordict, an entry per side given."""
    sides = {"positive": positive, "negative": negative}
    return TensorDict({side: td for side, td in sides.items() if td is not None}, batch_size=[])


def test_dual_loss_returns_all_keys_and_skips_an_absent_entry():
    torch.manual_seed(0)
    loss_fn = DualMILoss(MINE(12, 6, bound="dv"), CLUB(12, 6))
    loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
    for sub in (loss_fn.mine_loss, loss_fn.club_loss):
        assert sub.tensor_keys.state == ("agents", "observation")
    assert loss_fn.in_keys == [
        ("positive", "agents", "observation"),
        ("positive", "agents", "action"),
        ("negative", "agents", "observation"),
        ("negative", "agents", "action"),
    ]
    positive, negative = agents_batch(), agents_batch()
    out = loss_fn(dual(positive, negative))
    assert set(out.keys()) == {"loss_mine", "mi_mine", "loss_club", "mi_club", "club_log_var"}
    assert all(torch.isfinite(value) for value in out.values())
    (out["loss_mine"] + out["loss_club"]).backward()
    assert all(p.grad is not None for p in loss_fn.parameters())

    assert set(loss_fn(dual(negative=negative)).keys()) == {"loss_club", "mi_club", "club_log_var"}
    assert set(loss_fn(dual(positive=positive)).keys()) == {"loss_mine", "mi_mine"}
    with pytest.raises(ValueError, match="at least one"):
        loss_fn(dual())
    with pytest.raises(TypeError, match="one tensordict"):
        loss_fn(None)


def test_dual_loss_takes_one_tensordict_only():
    loss_fn = DualMILoss(MINE(6, 2), CLUB(6, 2))
    with pytest.raises(TypeError):  # the former two-batch call is gone
        loss_fn(flat_batch(), flat_batch())
    with pytest.raises(TypeError):
        loss_fn(positive_td=flat_batch())


@pytest.mark.parametrize("club", ["gaussian", "categorical"])
def test_dual_loss_out_keys_are_what_it_writes(club):
    torch.manual_seed(0)
    estimator = CLUB(6, 4) if club == "gaussian" else CategoricalCLUB(6, [2, 2])
    loss_fn = DualMILoss(MINE(6, 4), estimator)
    positive, negative = flat_batch(action_dim=4), flat_batch(action_dim=4)
    if club == "categorical":
        negative["action"] = torch.randint(2, (32, 2))
    out = loss_fn(dual(positive, negative))
    assert list(out.keys()) == loss_fn.out_keys  # every key listed is written, in that order
    assert ("club_log_var" in loss_fn.out_keys) == (club == "gaussian")
    loss_fn.select_out_keys("loss_mine", "loss_club")  # TorchRL's LossModule API over out_keys
    assert set(loss_fn(dual(positive, negative)).keys()) == {"loss_mine", "loss_club"}


# ---------------------------------------------------------------- reduction, as TorchRL's losses take it


def reduced_losses(reduction, bound_or_club):
    torch.manual_seed(0)
    if bound_or_club == "club":
        return CLUBLoss(CLUB(6, 2), reduction=reduction)
    return MINELoss(MINE(6, 2, bound=bound_or_club), reduction=reduction)


@pytest.mark.parametrize("estimator", ["jsd", "dv", "club"])
def test_reduction_none_sum_and_mean(estimator):
    td = TensorDict({"state": torch.randn(4, 8, 6), "action": torch.randn(4, 8, 2)}, [4, 8])
    losses = {reduction: reduced_losses(reduction, estimator)(td) for reduction in ("mean", "sum", "none")}
    key = "loss_club" if estimator == "club" else "loss_mine"
    per_sample = losses["none"][key]
    assert per_sample.shape == (4, 8) and per_sample.requires_grad  # one loss per sample, the batch's shape
    torch.testing.assert_close(per_sample.mean(), losses["mean"][key])
    torch.testing.assert_close(per_sample.sum(), losses["sum"][key])
    mi_key = "mi_club" if estimator == "club" else "mi_mine"
    for reduction in ("sum", "none"):  # the estimate is the batch's, whatever the reduction
        torch.testing.assert_close(losses[reduction][mi_key], losses["mean"][mi_key])
    grads = {}
    for reduction in ("mean", "none"):  # "none" then a mean: the default's gradient
        loss_fn = reduced_losses(reduction, estimator)
        loss_fn(td)[key].mean().backward()
        grads[reduction] = [p.grad for p in loss_fn.parameters()]
    for mean_grad, none_grad in zip(grads["mean"], grads["none"]):
        torch.testing.assert_close(mean_grad, none_grad)


def test_reduction_none_of_the_jsd_bound_is_minus_each_samples_term():
    td = flat_batch()
    loss_fn = reduced_losses("none", "jsd")
    torch.testing.assert_close(loss_fn(td)["loss_mine"], -loss_fn.mine(td["state"], td["action"]))


def test_dual_loss_passes_its_reduction_on():
    loss_fn = DualMILoss(MINE(6, 2), CLUB(6, 2), reduction="none")
    out = loss_fn(dual(flat_batch(), flat_batch(n=16)))
    assert out["loss_mine"].shape == (32,) and out["loss_club"].shape == (16,) and out["mi_mine"].shape == ()


# ---------------------------------------------------------------- discrete actions, as TorchRL stores them


def test_integer_actions_train_as_their_float_one_hot():
    torch.manual_seed(0)
    index = torch.randint(3, (32, 2))
    one_hot = torch.nn.functional.one_hot(index, 3)  # int64, as VMAS stores it
    state = torch.randn(32, 6)
    mine, club = MINE(6, 6), CategoricalCLUB(6, [3, 3])
    floats = TensorDict({"state": state, "action": one_hot.flatten(-2).float()}, [32])
    reference = DualMILoss(mine, club)(dual(floats, floats))
    for action in (index, one_hot):  # DualMILoss takes the sizes of its CategoricalCLUB for MINE
        ints = TensorDict({"state": state, "action": action}, [32])
        out = DualMILoss(mine, club)(dual(ints, ints))
        torch.testing.assert_close(out, reference, rtol=0, atol=0)
    gaussian = CLUBLoss(CLUB(6, 6))(TensorDict({"state": state, "action": one_hot}, [32]))
    assert torch.isfinite(gaussian["loss_club"])  # an integer one-hot is cast for a Gaussian CLUB too
    with pytest.raises(TypeError, match="pass action_sizes"):
        MINELoss(mine)(TensorDict({"state": state, "action": index}, [32]))
    out = MINELoss(mine, action_sizes=[3, 3])(TensorDict({"state": state, "action": index}, [32]))
    torch.testing.assert_close(out["loss_mine"], reference["loss_mine"], rtol=0, atol=0)


def test_dual_loss_matches_the_single_losses():
    torch.manual_seed(0)
    mine, club = MINE(6, 2), CLUB(6, 2)
    positive, negative = flat_batch(), flat_batch()
    out = DualMILoss(mine, club)(dual(positive, negative))
    torch.testing.assert_close(out.select("loss_mine", "mi_mine"), MINELoss(mine)(positive))
    torch.testing.assert_close(out.select("loss_club", "mi_club", "club_log_var"), CLUBLoss(club)(negative))


# ---------------------------------------------------------------- learning on correlated Gaussians


def gaussian_batch(n, dim, rho, generator):
    x = torch.randn(n, dim, generator=generator)
    y = rho * x + math.sqrt(1 - rho**2) * torch.randn(n, dim, generator=generator)
    return TensorDict({"state": x, "action": y}, batch_size=[n])


def true_mi(dim, rho):
    return -dim / 2 * math.log(1 - rho**2)


#: a log-variance range wide enough for the ground-truth Gaussians' conditional variances
WIDE = 5.0


def train_and_estimate(loss_fn, dim, rho, *, steps=300, batch=256, lr=1e-3, seed=0):
    """Trains on fresh samples each step; returns the MI estimate on a large fresh batch."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    loss_key, mi_key = loss_fn.out_keys[:2]
    optim = torch.optim.Adam(loss_fn.parameters(), lr=lr)
    for _ in range(steps):
        loss = loss_fn(gaussian_batch(batch, dim, rho, generator))[loss_key]
        optim.zero_grad()
        loss.backward()
        optim.step()
    with torch.no_grad():
        return loss_fn(gaussian_batch(4096, dim, rho, generator))[mi_key].item()


def test_dv_mine_is_close_below_truth_at_small_mi():
    truth = true_mi(2, 0.5)  # 0.288
    estimate = train_and_estimate(MINELoss(MINE(2, 2, bound="dv")), 2, 0.5)
    assert truth - 0.08 < estimate < truth + 0.03


@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_club_is_above_truth(rho):
    # p(u|s) has variance 1 - rho^2 (0.36 at rho = 0.8, below the default floor e^-1): widen the range
    estimate = train_and_estimate(CLUBLoss(CLUB(2, 2, log_var_bound=WIDE)), 2, rho, lr=3e-3)
    assert estimate > true_mi(2, rho) - 0.05
    # With the exact conditional q(u|s) = p(u|s), CLUB equals dim * rho^2 / (1 - rho^2).
    assert estimate == pytest.approx(2 * rho**2 / (1 - rho**2), rel=0.15)


def test_jsd_mine_increases_with_mi():
    estimates = [train_and_estimate(MINELoss(MINE(2, 2)), 2, rho) for rho in (0.2, 0.5, 0.8)]
    assert estimates[0] + 0.05 < estimates[1] < estimates[2] - 0.1
    assert max(estimates) < 2 * math.log(2)


def test_independent_inputs_give_about_zero():
    assert abs(train_and_estimate(MINELoss(MINE(2, 2)), 2, 0.0)) < 0.02
    assert abs(train_and_estimate(CLUBLoss(CLUB(2, 2)), 2, 0.0, lr=3e-3)) < 0.03


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounds_bracket_truth_in_higher_dimension(seed):
    dim, rho = 5, 0.8
    truth = true_mi(dim, rho)  # 2.55
    lower = train_and_estimate(
        MINELoss(MINE(dim, dim, bound="dv")), dim, rho, steps=3000, batch=512, lr=2e-3, seed=seed
    )
    upper = train_and_estimate(CLUBLoss(CLUB(dim, dim, log_var_bound=WIDE)), dim, rho, steps=1000, lr=3e-3, seed=seed)
    assert truth - 0.25 < lower < truth + 0.05
    assert upper > truth - 0.05


# ---------------------------------------------------------------- TorchRL's _reduce_loss: the default's values, masks


def default_reference(loss_fn, td):
    """The default ("mean") loss as it was computed before the losses reduced through ``_reduce_loss``."""
    state, action = td["state"], td["action"]
    if isinstance(loss_fn, CLUBLoss):
        return -loss_fn.club.log_likelihood(state, action).mean()
    if loss_fn.mine.bound == "jsd":
        return -loss_fn.mine(state, action).mean()
    joint, marginal = loss_fn.mine.critic_terms(state, action)
    lme = loss_fn.mine.marginal_log_mean_exp(marginal)
    return -(joint.mean() - torch.exp(lme - lme.detach()))  # a fresh moving average starts at the batch's own term


@pytest.mark.parametrize("estimator", ["jsd_fused", "jsd_tensor", "jsd_marginals", "dv", "club", "categorical_club"])
def test_default_reduction_goes_through_reduce_loss_with_the_same_bits(estimator):
    torch.manual_seed(0)
    loss_fn = {
        "jsd_fused": lambda: MINELoss(MINE(6, 2)),
        "jsd_tensor": lambda: MINELoss(MINE(6, 2, implementation="tensor")),
        "jsd_marginals": lambda: MINELoss(MINE(6, 2, marginals=8)),
        "dv": lambda: MINELoss(MINE(6, 2, bound="dv")),
        "club": lambda: CLUBLoss(CLUB(6, 2)),
        "categorical_club": lambda: CLUBLoss(CategoricalCLUB(6, [3])),
    }[estimator]()
    td = flat_batch(n=256)
    if estimator == "categorical_club":
        td["action"] = torch.randint(3, (256, 1))
    reduced = []
    original = type(loss_fn)._reduce_loss
    object.__setattr__(
        loss_fn, "_reduce_loss", lambda *args, **kwargs: reduced.append(1) or original(loss_fn, *args, **kwargs)
    )
    key = loss_fn.out_keys[0]
    loss = loss_fn(td)[key]
    assert reduced, "the loss was not reduced by LossModule._reduce_loss"
    params = list(loss_fn.parameters())
    grads = torch.autograd.grad(loss, params)
    expected = default_reference(loss_fn, td)
    expected_grads = torch.autograd.grad(expected, params)
    assert torch.equal(loss, expected)  # bit for bit: the runner's logs stay as they were
    assert all(torch.equal(grad, other) for grad, other in zip(grads, expected_grads))


def masked_batch(n=32):
    """A batch whose last quarter is padding: NaN states and actions, marked False by ("collector", "mask")."""
    td = flat_batch(n=n)
    valid = torch.arange(n) < 3 * n // 4
    td["state"][~valid] = float("nan")
    td["action"][~valid] = float("nan")
    td["collector", "mask"] = valid.unsqueeze(-1)  # [n, 1], as TorchRL writes it
    return td, valid


@pytest.mark.parametrize("estimator", ["jsd", "dv", "club"])
def test_a_masked_sample_is_neither_a_joint_nor_a_marginal_sample(estimator):
    td, valid = masked_batch()
    key = "loss_club" if estimator == "club" else "loss_mine"
    loss_fn = reduced_losses("mean", estimator)
    out = loss_fn(td)
    assert torch.isfinite(out[key]) and all(torch.isfinite(value) for value in out.values())
    loss_fn.eval()  # the DV moving average as it is: the same state for both calls
    torch.testing.assert_close(loss_fn(td), loss_fn(td[valid].exclude("collector")), rtol=0, atol=0)
    out[key].backward()
    assert all(torch.isfinite(p.grad).all() for p in loss_fn.parameters())
    # reduction="none": the batch's shape, zeros where masked, the valid samples' losses elsewhere
    per_sample_fn = reduced_losses("none", estimator)
    per_sample_fn.eval()
    per_sample = per_sample_fn(td)[key]
    assert per_sample.shape == (32,) and torch.equal(per_sample[~valid], torch.zeros(8))
    torch.testing.assert_close(per_sample[valid], per_sample_fn(td[valid].exclude("collector"))[key], rtol=0, atol=0)
    # loss_mask_key as TorchRL's losses take it: None reads every sample (NaN here), a key names the one mask
    per_sample_fn.loss_mask_key = None
    assert torch.isnan(per_sample_fn(td)[key]).any()
    td["my_mask"] = td.pop(("collector", "mask"))
    per_sample_fn.loss_mask_key = "my_mask"
    assert torch.equal(per_sample_fn(td)[key][~valid], torch.zeros(8))


def test_dual_loss_mask_key_applies_to_both_losses_and_bad_masks_are_named():
    torch.manual_seed(0)
    loss_fn = DualMILoss(MINE(6, 2), CLUB(6, 2))
    td, _ = masked_batch()
    out = loss_fn(dual(td, td))
    assert torch.isfinite(out["loss_mine"]) and torch.isfinite(out["loss_club"])
    loss_fn.loss_mask_key = None
    assert loss_fn.mine_loss.loss_mask_key is None and loss_fn.club_loss.loss_mask_key is None
    out = loss_fn(dual(td, td))
    assert torch.isnan(out["loss_mine"]) and torch.isnan(out["loss_club"])
    loss_fn.loss_mask_key = "auto"
    td["collector", "mask"] = torch.ones(32, 2, dtype=torch.bool)
    with pytest.raises(
        ValueError, match=r"loss mask \('collector', 'mask'\) must have the batch's shape \(32,\).*got \(32, 2\)"
    ):
        loss_fn(dual(td, td))
    td["collector", "mask"] = torch.ones(32, 1)
    with pytest.raises(TypeError, match=r"loss mask \('collector', 'mask'\) must be a bool tensor, got torch.float32"):
        loss_fn(dual(td, td))


# ---------------------------------------------------------------- DualMILoss.on_replay: the estimator step of a loop


def replay(n, batch_size=16, state_dim=6, action_dim=2):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=batch_size)
    if n:
        buffer.extend(flat_batch(n=n, state_dim=state_dim, action_dim=action_dim))
    return buffer


def test_on_replay_with_both_buffers_is_the_forward_on_their_samples():
    torch.manual_seed(0)
    loss_fn = DualMILoss(MINE(6, 2), CLUB(6, 2))
    positive, negative = replay(40), replay(40)
    torch.manual_seed(1)
    out = loss_fn.on_replay(positive, negative)
    torch.manual_seed(1)
    expected = loss_fn(dual(positive.sample(), negative.sample()))
    assert list(out.keys()) == loss_fn.out_keys
    torch.testing.assert_close(out, expected, rtol=0, atol=0)


@pytest.mark.parametrize("held", [(0, 40), (1, 40), (40, 0), (0, 0)])
def test_on_replay_skips_a_buffer_with_fewer_than_two_transitions(held):
    torch.manual_seed(0)
    mine, club = MINE(6, 2), CLUB(6, 2)
    loss_fn = DualMILoss(mine, club)
    optim = torch.optim.Adam(loss_fn.parameters(), lr=0.1)
    before = {name: p.detach().clone() for name, p in loss_fn.named_parameters()}
    out = loss_fn.on_replay(replay(held[0]), replay(held[1]))  # no RuntimeError: cannot sample from an empty storage
    assert list(out.keys()) == loss_fn.out_keys  # every key, whichever sides ran
    (out["loss_mine"] + out["loss_club"]).backward()  # the loop's line works from the first batch on
    optim.step()
    for side, estimator, keys in (
        (0, mine, ["loss_mine", "mi_mine"]),
        (1, club, ["loss_club", "mi_club", "club_log_var"]),
    ):
        moved = [
            not torch.equal(p, before[name])
            for name, p in loss_fn.named_parameters()
            if p in set(estimator.parameters())
        ]
        if held[side] >= 2:
            assert all(torch.isfinite(out[key]) for key in keys) and any(moved)
        else:  # a zero loss outside any graph, NaN estimates; the optimiser leaves the estimator as it was
            assert out[keys[0]].item() == 0 and all(torch.isnan(out[key]) for key in keys[1:])
            assert all(p.grad is None for p in estimator.parameters()) and not any(moved)


def test_on_replay_takes_none_for_a_side_and_names_what_it_refuses():
    loss_fn = DualMILoss(MINE(6, 2), CLUB(6, 2))
    out = loss_fn.on_replay(replay(40), None)  # maximise only
    assert torch.isfinite(out["loss_mine"]) and torch.isnan(out["mi_club"])
    assert torch.isnan(loss_fn.on_replay(replay(40), replay(40), min_samples=50)["mi_mine"])
    with pytest.raises(ValueError, match=r"min_samples must be an int >= 2 .*got 1"):
        loss_fn.on_replay(replay(40), replay(40), min_samples=1)
    with pytest.raises(TypeError, match=r"negative must be a TorchRL replay buffer .*got TensorDict"):
        loss_fn.on_replay(replay(40), flat_batch())
