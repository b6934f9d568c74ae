"""torchrl_pmic.entries: the one missing-key error, joint entries, the one team reward."""

import pytest
import torch
from tensordict import TensorDict

import torchrl_pmic
from torchrl_pmic import objectives
from torchrl_pmic.entries import joint_entry, missing_entry_error, read_entry, team_reward


def agents_td(batch=(4,), n_agents=3):
    reward = torch.randn(*batch, n_agents, 1)
    return TensorDict(
        {"next": {"agents": {"reward": reward}, "done": torch.zeros(*batch, 1, dtype=torch.bool)}}, list(batch)
    )


def test_joint_entry_has_one_home_and_both_old_imports_work():
    assert torchrl_pmic.joint_entry is joint_entry and objectives.joint_entry is joint_entry


def test_missing_entry_names_the_key_the_purpose_and_the_keys_present():
    td = agents_td()
    with pytest.raises(KeyError) as info:
        read_entry(td, ("next", "reward"), "the reward X shapes", hint="Set reward_key=... to the right entry.")
    message = info.value.args[0]
    assert message == (
        "Key ('next', 'reward') not found in the tensordict: the reward X shapes. "
        "Available keys: [('next', 'agents', 'reward'), ('next', 'done')]. Set reward_key=... to the right entry."
    )
    several = missing_entry_error(td, ["state", "action"], "the entries D+ keep").args[0]
    assert several.startswith("Keys ['state', 'action'] not found")
    with pytest.raises(TypeError, match="must be a tensor"):
        read_entry(td, ("next", "agents"), "the reward")


@pytest.mark.parametrize("batch", [(6,), (2, 5)])
def test_team_reward_is_the_runners_formulas(batch):
    # the formulas the runner wrote by hand, which team_reward replaces bit for bit
    td = agents_td(batch)
    reward = td["next", "agents", "reward"]
    per_sample = reward.reshape(*td.batch_size, -1).mean(-1)
    assert torch.equal(team_reward(td), per_sample)
    assert torch.equal(team_reward(reward, batch_dims=len(batch)), per_sample)
    assert torch.equal(team_reward(td).sum(-1), per_sample.sum(-1))  # experiment.team_returns
    assert torch.equal(team_reward(td).unsqueeze(-1), reward.mean(-2))  # the QMIX example's team reward
    summed = team_reward(td, reduction="sum", dtype=torch.float64)
    assert summed.dtype == torch.float64 and torch.equal(summed, reward.double().reshape(*batch, -1).sum(-1))


def test_team_reward_edge_cases():
    reward = torch.arange(4.0)
    assert torch.equal(team_reward(reward, batch_dims=1), reward)  # no per-sample dims: its own team reward
    assert team_reward(torch.zeros(0, 3, 1), batch_dims=1).shape == (0,)
    assert torch.equal(
        team_reward(torch.ones(3, 2, dtype=torch.long), batch_dims=1, dtype=torch.float32), torch.ones(3)
    )
    assert torch.equal(team_reward(torch.ones(3, 2), batch_dims=1, reduction=lambda r: r.amax(-1)), torch.ones(3))
    with pytest.raises(ValueError, match="batch_dims"):
        team_reward(reward)
    with pytest.raises(ValueError, match=r"shape \[3\]"):
        team_reward(torch.ones(3, 2), batch_dims=1, reduction=lambda r: r)
    with pytest.raises(ValueError, match="reduction"):
        team_reward(torch.ones(3, 2), batch_dims=1, reduction="max")
    with pytest.raises(KeyError, match="reward"):
        team_reward(TensorDict({}, [3]))
