"""Bad or extreme input to the estimators and the transform (hypothesis): finite outputs or clear errors."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_pmic import CLUB, MINE, CLUBLoss, MINELoss, PMICRewardTransform

pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st

S, A = 5, 3


@settings(max_examples=40, deadline=None)
@given(
    batch=st.integers(2, 48),
    scale=st.sampled_from([1.0, 1e2, 1e4]),
    constant=st.booleans(),
    bound=st.sampled_from(["jsd", "dv"]),
    marginals=st.sampled_from([None, 1]),
    seed=st.integers(0, 2**16),
)
def test_estimators_stay_finite(batch, scale, constant, bound, marginals, seed):
    generator = torch.Generator().manual_seed(seed)
    state = torch.randn(batch, S, generator=generator) * scale
    action = torch.randn(batch, A, generator=generator) * scale
    if constant:
        state, action = state[:1].expand(batch, S).clone(), action[:1].expand(batch, A).clone()
    mine, club = MINE(S, A, bound=bound, marginals=marginals), CLUB(S, A)
    td = TensorDict({"state": state, "action": action}, [batch])
    for loss in (MINELoss(mine)(td), CLUBLoss(club)(td)):
        for value in loss.values():
            assert torch.isfinite(value).all()
    assert torch.isfinite(mine(state, action)).all() and torch.isfinite(club(state, action)).all()
    _, log_var = club.gaussian_params(state)
    assert (log_var.abs() <= club.log_var_bound).all()  # tanh saturates to the bound in float32


def test_a_single_sample_is_an_error_not_a_nan():
    for estimator in (MINE(S, A), CLUB(S, A)):
        with pytest.raises(ValueError, match="at least 2 samples"):
            estimator(torch.randn(1, S), torch.randn(1, A))


def _batch(n=8):
    return TensorDict(
        {"state": torch.randn(n, S), "action": torch.randn(n, A), "next": {"reward": torch.zeros(n, 1)}}, [n]
    )


@settings(max_examples=30, deadline=None)
@given(
    fault=st.sampled_from(
        ["missing_state", "missing_action", "missing_reward", "int_reward", "int_state", "wide_state", "narrow_action"]
    ),
)
def test_transform_refuses_bad_input_by_name(fault):
    transform = PMICRewardTransform(MINE(S, A), CLUB(S, A), reward_key=("next", "reward"))
    td = _batch()
    expected = {
        "missing_state": (KeyError, "state"),
        "missing_action": (KeyError, "action"),
        "missing_reward": (KeyError, "reward"),
        "int_reward": (TypeError, "floating point"),
        "int_state": (TypeError, "state"),
        "wide_state": (ValueError, "state"),
        "narrow_action": (ValueError, "action"),
    }[fault]
    if fault.startswith("missing_"):
        key = {"state": "state", "action": "action", "reward": ("next", "reward")}[fault.split("_")[1]]
        td = td.exclude(key)
    elif fault == "int_reward":
        td["next", "reward"] = torch.zeros(8, 1, dtype=torch.long)
    elif fault == "int_state":
        td["state"] = torch.zeros(8, S, dtype=torch.long)
    elif fault == "wide_state":
        td["state"] = torch.randn(8, S + 1)
    else:
        td["action"] = torch.randn(8, A - 1)
    stored = td.clone()
    with pytest.raises(expected[0], match=expected[1]):
        transform(td)
    assert (td == stored).all()  # nothing half-written
