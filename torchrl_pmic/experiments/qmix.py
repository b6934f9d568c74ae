"""The QMIX example's two small pieces beside TorchRL's parts: the one-hot joint action the
estimators read, and the team reward ``QMixerLoss`` reads.

``examples/qmix_pmic.py`` builds QMIX itself (``MultiAgentMLP``, ``QValueModule``,
``EGreedyModule``, ``QMixer`` or ``VDNMixer``, ``QMixerLoss``, ``SoftUpdate``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_pmic.entries import team_reward

__all__ = ["ACTION_ONE_HOT", "TEAM_REWARD", "OneHotAction", "with_team_reward"]

#: where the collection policy writes the one-hot joint action (:class:`OneHotAction`), and where
#: :func:`with_team_reward` writes the team reward
ACTION_ONE_HOT, TEAM_REWARD = ("agents", "action_one_hot"), ("next", "reward")


class OneHotAction(nn.Module):
    """The joint action as float one-hots, ``[..., n_agents, n_actions]``: what the estimators read.

    Examples:
        >>> OneHotAction(3)(torch.tensor([[2, 0]]))
        tensor([[[0., 0., 1.],
                 [1., 0., 0.]]])
    """

    def __init__(self, n_actions: int):
        super().__init__()
        self.n_actions = n_actions

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        return nn.functional.one_hot(action.long(), self.n_actions).float()


def with_team_reward(data: TensorDictBase) -> TensorDictBase:
    """``("next", "reward")``: the agents' mean reward, the team reward QMIX's loss reads (in place)."""
    data.set(TEAM_REWARD, team_reward(data, ("next", "agents", "reward")).unsqueeze(-1))
    return data
