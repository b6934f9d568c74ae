"""The work removed from PMIC's update computes what it computed before, bit for bit.

Each reference below is the computation as the package wrote it before the work was removed
(the estimators' losses, one estimator step with its Adam step, the bonus on a sampled batch),
written out here with plain tensor operations; the package's result must be ``torch.equal`` to
it: the losses, the estimates, every parameter's gradient, the parameters and Adam's state
after the step, and the bonus.
"""

from __future__ import annotations

import copy
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_pmic import CLUB, MINE, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic.experiments.pmic import PMIC
from torchrl_pmic.objectives import CLUBLoss, DualMILoss, MINELoss

STATE_DIM, ACTION_DIM, N_AGENTS = 12, 2, 3  # per agent: the joint state is 36 wide, the joint action 6
MINE_VARIANTS = [
    {"implementation": "fused"},
    {"implementation": "fused_softplus"},
    {"implementation": "tensor"},
    {"bound": "dv"},
    {"marginals": 7},
]


def agents_batch(n: int, seed: int, requires_grad: bool = False) -> TensorDict:
    generator = torch.Generator().manual_seed(seed)
    observation = torch.randn(n, N_AGENTS, STATE_DIM, generator=generator, requires_grad=requires_grad)
    action = torch.rand(n, N_AGENTS, ACTION_DIM, generator=generator) * 2 - 1
    reward = torch.randn(n, N_AGENTS, 1, generator=generator)
    return TensorDict(
        {"agents": {"observation": observation, "action": action}, "next": {"agents": {"reward": reward}}}, [n]
    )


def estimators(seed: int = 0, **mine_kwargs) -> tuple[MINE, CLUB]:
    torch.manual_seed(seed)
    joint_state, joint_action = N_AGENTS * STATE_DIM, N_AGENTS * ACTION_DIM
    return MINE(joint_state, joint_action, **mine_kwargs), CLUB(joint_state, joint_action)


def joint(batch: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
    state = batch.get(("agents", "observation"))
    action = batch.get(("agents", "action"))
    return state.flatten(1).detach(), action.flatten(1).detach()


# ---------------------------------------------------------------- the references: the code as it was


def reference_log_likelihood(action, mean, log_var):
    squared = (action - mean).pow(2) * torch.exp(-log_var)
    return -0.5 * (squared + log_var + math.log(2 * math.pi)).sum(-1)


def reference_club_bound(action, mean, log_var):
    batch = action.shape[0]
    joint_term = (action - mean).pow(2)
    action_mean = action.mean(0)
    to_batch = (action - action_mean).pow(2).sum(0) + batch * (action_mean - mean).pow(2)
    others = to_batch - joint_term
    inv_var = torch.exp(-log_var)
    return (0.5 * inv_var * (others / (batch - 1) - joint_term)).sum(-1)


def reference_club_loss(club: CLUB, batch: TensorDict) -> dict[str, torch.Tensor]:
    state, action = joint(batch)
    mean, log_var = club.gaussian_params(state)
    likelihood = reference_log_likelihood(action, mean, log_var)
    bound = reference_club_bound(action, mean.detach(), log_var.detach())
    return {"loss_club": -likelihood.mean(), "mi_club": bound.mean(), "club_log_var": log_var.detach().mean()}


def reference_mine_loss(mine: MINE, batch: TensorDict, log_ema: torch.Tensor) -> dict[str, torch.Tensor]:
    state, action = joint(batch)
    if mine.bound == "jsd":
        bound = mine(state, action).mean()
        return {"loss_mine": -bound, "mi_mine": bound.detach()}
    joint_term, marginal = mine.critic_terms(state, action)
    lme = mine.marginal_log_mean_exp(marginal)
    decay = 0.99
    with torch.no_grad():
        updated = torch.logaddexp(log_ema + math.log(decay), lme + math.log1p(-decay))
        log_ema.copy_(torch.where(torch.isnan(log_ema), lme, updated))
    loss = -(joint_term.mean() - torch.exp(lme - log_ema))
    return {"loss_mine": loss, "mi_mine": (joint_term.mean() - lme).detach()}


def reference_bonus(transform: PMICRewardTransform, batch: TensorDict) -> dict[str, torch.Tensor]:
    state, action = joint(batch)
    with torch.no_grad():
        mine_term = torch.zeros(batch.batch_size)
        club_term = torch.zeros(batch.batch_size)
        if transform.alpha:
            mine_term = transform.alpha * transform.mine(state, action)
        if transform.beta:
            club_term = -transform.beta * transform.club(state, action)
    bonus = mine_term + club_term
    reward = batch.get(("next", "agents", "reward"))
    return {
        "reward": reward + bonus.reshape(-1, 1, 1),
        "bonus": bonus.unsqueeze(-1),
        "mine": mine_term.unsqueeze(-1),
        "club": club_term.unsqueeze(-1),
    }


def gradients(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {name: parameter.grad.clone() for name, parameter in module.named_parameters()}


def assert_equal(got: dict[str, torch.Tensor], want: dict[str, torch.Tensor]) -> None:
    assert got.keys() == want.keys()
    for key, value in want.items():
        assert got[key].dtype == value.dtype and got[key].shape == value.shape, key
        assert torch.equal(got[key], value), key


# ---------------------------------------------------------------- CLUB


def test_club_likelihood_and_bound_is_the_separate_computations_bit_for_bit():
    _, club = estimators()
    state, action = joint(agents_batch(256, seed=1))
    likelihood, bound, log_var = club.likelihood_and_bound(state, action, return_log_var=True)
    assert likelihood.requires_grad and not bound.requires_grad and not log_var.requires_grad
    likelihood.mean().backward()
    got = {"likelihood": likelihood.detach(), "bound": bound, "log_var": log_var, **gradients(club)}
    club.zero_grad(set_to_none=True)
    mean, want_log_var = club.gaussian_params(state)
    want_likelihood = reference_log_likelihood(action, mean, want_log_var)
    want_likelihood.mean().backward()
    want = {
        "likelihood": want_likelihood.detach(),
        "bound": reference_club_bound(action, mean.detach(), want_log_var.detach()),
        "log_var": want_log_var.detach(),
        **gradients(club),
    }
    assert_equal(got, want)
    assert torch.equal(club(state, action), want["bound"])  # the bonus' CLUB, the same function


# ---------------------------------------------------------------- the losses


@pytest.mark.parametrize("mine_kwargs", MINE_VARIANTS, ids=lambda kwargs: "-".join(map(str, kwargs.values())))
def test_dual_mi_loss_values_and_gradients_are_bit_for_bit(mine_kwargs):
    mine, club = estimators(**mine_kwargs)
    loss_fn = DualMILoss(mine, club)
    loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
    reference = copy.deepcopy(loss_fn)
    # inputs that carry gradients (from an actor, say): only the estimators learn from the loss
    positive, negative = agents_batch(128, seed=2, requires_grad=True), agents_batch(128, seed=3)
    for _ in range(2):  # the DV bound's moving average starts on the first call and moves on the second
        out = loss_fn(TensorDict({"positive": positive, "negative": negative}, []))
        assert not any(out[key].requires_grad for key in ("mi_mine", "mi_club", "club_log_var"))
        (out["loss_mine"] + out["loss_club"]).backward()
        got = {**{key: value.detach() for key, value in out.items()}, **gradients(loss_fn)}
        loss_fn.zero_grad(set_to_none=True)
        want = {
            **reference_mine_loss(reference.mine_loss.mine, positive, reference.mine_loss.log_ema),
            **reference_club_loss(reference.club_loss.club, negative),
        }
        sum(value for key, value in want.items() if key.startswith("loss_")).backward()  # as it was: from 0
        want = {key: value.detach() for key, value in want.items()} | gradients(reference)
        reference.zero_grad(set_to_none=True)
        assert_equal(got, want)
        assert list(out.keys()) == loss_fn.out_keys
    assert positive.get(("agents", "observation")).grad is None


def test_each_loss_alone_is_the_reference_bit_for_bit():
    mine, club = estimators()
    batch = agents_batch(64, seed=4)
    mine_loss, club_loss = MINELoss(mine), CLUBLoss(club)
    for loss_fn in (mine_loss, club_loss):
        loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
    got = {key: value.detach() for key, value in (*mine_loss(batch).items(), *club_loss(batch).items())}
    want = {**reference_mine_loss(mine, batch, torch.tensor(float("nan"))), **reference_club_loss(club, batch)}
    assert_equal(got, {key: value.detach() for key, value in want.items()})


# ---------------------------------------------------------------- one estimator step


def filled_pmic(seed: int, alpha: float = 0.01, beta: float = 0.1) -> PMIC:
    """A PMIC on a D whose D+ and D- hold episodes: 8 envs, 5-step episodes of different returns."""
    mine, club = estimators(seed)
    replay = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(1000),
        batch_size=96,
        positive_capacity=60,
        negative_capacity=60,
        estimator_keys=[("agents", "observation"), ("agents", "action")],
    )
    envs, steps = 8, 20
    data = agents_batch(envs * steps, seed=seed + 10).reshape(envs, steps)
    done = torch.zeros(envs, steps, 1, dtype=torch.bool)
    done[:, 4::5] = True
    data.set(("next", "done"), done)
    replay.extend(data)
    transform = PMICRewardTransform(
        mine, club, alpha=alpha, beta=beta, state_key=("agents", "observation"), action_key=("agents", "action")
    )
    replay.append_transform(transform)
    transform.warmup = 2
    loss_fn = DualMILoss(mine, club)
    loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
    return PMIC(replay, transform, loss_fn, torch.optim.Adam(loss_fn.parameters(), lr=1e-3))


def reference_step(pmic: PMIC) -> dict[str, torch.Tensor]:
    """PMIC.estimator_step as it was written before the levers."""
    positive, negative = pmic.replay.positive, pmic.replay.negative
    batches = {}
    if pmic.transform.alpha > 0 and len(positive) >= 2:
        batches["positive"] = positive.sample()
    if pmic.transform.beta > 0 and len(negative) >= 2:
        batches["negative"] = negative.sample()
    loss_fn = pmic.mi_loss
    want = {}
    if "positive" in batches:
        want.update(reference_mine_loss(loss_fn.mine_loss.mine, batches["positive"], loss_fn.mine_loss.log_ema))
    if "negative" in batches:
        want.update(reference_club_loss(loss_fn.club_loss.club, batches["negative"]))
    sum(value for key, value in want.items() if key.startswith("loss_")).backward()
    pmic.optimizer.step()
    pmic.optimizer.zero_grad()
    return {key: value.detach() for key, value in want.items()}


def parameters_and_adam(pmic: PMIC) -> dict[str, torch.Tensor]:
    out = {name: parameter.detach().clone() for name, parameter in pmic.mi_loss.named_parameters()}
    for index, state in pmic.optimizer.state_dict()["state"].items():
        out.update({f"adam/{index}/{key}": value.clone() for key, value in state.items()})
    return out


@pytest.mark.parametrize("weights", [(0.01, 0.1), (0.0, 0.1), (0.01, 0.0)], ids=["both", "club only", "mine only"])
def test_estimator_steps_are_bit_for_bit(weights):
    pmic, reference = filled_pmic(5, *weights), filled_pmic(5, *weights)
    assert len(pmic.replay.positive) >= 2 and len(pmic.replay.negative) >= 2
    for step in range(3):
        torch.manual_seed(100 + step)  # the same D+ and D- samples on both sides
        got = pmic.estimator_step()
        torch.manual_seed(100 + step)
        want = reference_step(reference)
        assert_equal(got, want)
        assert_equal(parameters_and_adam(pmic), parameters_and_adam(reference))
        assert not any(value.requires_grad for value in got.values())


def test_d_plus_and_d_minus_are_drawn_as_their_sample_draws_them_and_as_it_says_once_changed():
    from torchrl.envs import RenameTransform

    from torchrl_pmic.experiments.pmic import draw

    pmic = filled_pmic(5, 0.01, 0.1)
    for side in (pmic.replay.positive, pmic.replay.negative):
        torch.manual_seed(3)
        drawn = draw(side)
        torch.manual_seed(3)
        sampled = side.sample()
        # the sample's "index" entry is its indices; D-'s writer (TorchRL's) also stores the write index
        # under that name, which the draw returns as stored: the estimators read neither
        assert set(sampled.keys(True, True)) - {"index"} == set(drawn.keys(True, True)) - {"index"}
        assert (sampled.exclude("index") == drawn.exclude("index")).all()
    # a transform a user appended to D+ is applied: the draw is then D+'s own sample
    pmic.replay.positive.append_transform(RenameTransform(["episode_return"], ["renamed"]))
    assert "renamed" in draw(pmic.replay.positive).keys()


# ---------------------------------------------------------------- the bonus


@pytest.mark.parametrize("weights", [(0.01, 0.1), (0.0, 0.1), (0.01, 0.0), (0.0, 0.0)])
def test_the_bonus_on_a_sample_is_bit_for_bit(weights):
    pmic = filled_pmic(seed=6, alpha=weights[0], beta=weights[1])
    torch.manual_seed(7)
    sample = pmic.replay.sample()
    torch.manual_seed(7)
    raw = pmic.replay.storage[pmic.replay.sampler.sample(pmic.replay.storage, 96)[0]]
    want = reference_bonus(pmic.transform, raw)
    got = {
        "reward": sample.get(("next", "agents", "reward")),
        "bonus": sample.get(pmic.transform.bonus_key),
        "mine": sample.get(pmic.transform.mine_bonus_key),
        "club": sample.get(pmic.transform.club_bonus_key),
    }
    assert_equal(got, want)
    record = pmic.bonus_record(sample)
    assert torch.equal(record["pmic_bonus"], want["bonus"].mean())
