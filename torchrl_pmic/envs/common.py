"""Pieces every environment factory shares."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical
from torchrl.envs.transforms import Transform


class GroupDoneTransform(Transform):
    """Copies the root ``done``/``terminated``/``truncated`` flags into an agent group.

    TorchRL's multi-agent objectives read the done flags next to the per-agent
    rewards (``("agents", "done")`` beside ``("agents", "reward")``); VMAS only
    reports root-level flags. This transform adds the group-level copies, of
    shape ``[*batch, n_agents, 1]``, at reset and at every step, of those of ``keys``
    the env has (a ``VmasEnv`` without a :class:`~torchrl.envs.StepCounter` has no
    ``truncated``).

    Args:
        group (str): the agent group. Defaults to ``"agents"``.
        n_agents (int): the number of agents in the group.
        keys (tuple of str): the root flags to copy. Defaults to
            ``("done", "terminated", "truncated")``.

    Examples:
        >>> from torchrl.envs import StepCounter, TransformedEnv
        >>> from torchrl.envs.libs.vmas import VmasEnv
        >>> env = TransformedEnv(VmasEnv("simple_spread", num_envs=2, n_agents=3), StepCounter(5))
        >>> env.append_transform(GroupDoneTransform("agents", n_agents=3))  # doctest: +ELLIPSIS
        TransformedEnv(...)
        >>> env.rollout(5)["next", "agents", "done"].shape
        torch.Size([2, 5, 3, 1])
        >>> plain = VmasEnv("simple_spread", num_envs=2, n_agents=3)  # done and terminated only
        >>> plain = plain.append_transform(GroupDoneTransform("agents", n_agents=3))
        >>> sorted(plain.rollout(2)["next", "agents"].keys())
        ['done', 'observation', 'reward', 'terminated']
    """

    def __init__(
        self,
        group: str = "agents",
        *,
        n_agents: int,
        keys: tuple[str, ...] = ("done", "terminated", "truncated"),
    ) -> None:
        super().__init__(in_keys=list(keys), out_keys=[(group, key) for key in keys])
        self.group = group
        self.n_agents = n_agents
        self.flags = tuple(keys)

    def _expand(self, tensordict: TensorDictBase) -> TensorDictBase:
        for key, out_key in zip(self.in_keys, self.out_keys):
            flag = tensordict.get(key, None)
            if flag is not None:
                tensordict.set(out_key, flag.unsqueeze(-2).expand(*flag.shape[:-1], self.n_agents, 1))
        return tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._expand(next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._expand(tensordict_reset)

    def transform_done_spec(self, done_spec):
        # only the flags the env has (VMAS without a StepCounter has no truncated): the keys follow the spec
        present = [key for key in self.flags if key in done_spec.keys()]
        self.in_keys, self.out_keys = present, [(self.group, key) for key in present]
        for key, out_key in zip(self.in_keys, self.out_keys):
            if key in done_spec.keys():
                root = done_spec[key]
                done_spec[out_key] = Categorical(
                    2,
                    shape=(*root.shape[:-1], self.n_agents, 1),
                    dtype=torch.bool,
                    device=root.device,
                )
        return done_spec
