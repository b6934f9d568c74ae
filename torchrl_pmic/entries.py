"""Reading entries of (multi-agent) tensordicts: missing-key errors, joint vectors, team rewards.

Every part of the plugin reads its inputs through these functions, so that a
missing entry always fails the same way (a :class:`KeyError` naming the key,
what it is read for and the keys present), a multi-agent entry always becomes
the same joint vector, and the team reward is defined once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor

__all__ = ["missing_entry_error", "read_entry", "joint_entry", "one_hot_joint", "float_joint_action", "team_reward"]


def missing_entry_error(
    tensordict: TensorDictBase, keys: NestedKey | Sequence[NestedKey], what: str, *, hint: str = ""
) -> KeyError:
    """The :class:`KeyError` for entries that ``tensordict`` lacks (returned, not raised).

    Args:
        tensordict (TensorDictBase): the data that lacks the entries.
        keys (NestedKey or list of NestedKey): the missing key, or a list of them.
        what (str): what the entry is read for, e.g. ``"the state MINELoss reads"``.

    Keyword Args:
        hint (str, optional): a sentence appended to the message, e.g. which
            argument sets the key.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"agents": {"action": torch.zeros(4, 2)}}, [4])
        >>> print(missing_entry_error(td, "state", "the state MINELoss reads").args[0])
        Key 'state' not found in the tensordict: the state MINELoss reads. Available keys: [('agents', 'action')].
    """
    present = sorted(tensordict.keys(include_nested=True, leaves_only=True), key=str)
    if isinstance(keys, list):
        named = f"Keys {keys!r}"
    else:
        named = f"Key {keys!r}"
    message = f"{named} not found in the tensordict: {what}. Available keys: {present}."
    return KeyError(f"{message} {hint}" if hint else message)


def read_entry(tensordict: TensorDictBase, key: NestedKey, what: str, *, hint: str = "") -> Tensor:
    """``tensordict[key]``, a tensor, or an error that says which key and what for.

    Args:
        tensordict (TensorDictBase): the data.
        key (NestedKey): the entry to read.
        what (str): what the entry is read for, named in the error message.

    Keyword Args:
        hint (str, optional): a sentence appended to the missing-key message.

    Raises:
        KeyError: if ``key`` is missing (see :func:`missing_entry_error`).
        TypeError: if the entry is not a tensor (a sub-tensordict, say).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"next": {"done": torch.zeros(3, 1, dtype=torch.bool)}}, [3])
        >>> read_entry(td, ("next", "done"), "the done flag").shape
        torch.Size([3, 1])
    """
    value = tensordict.get(key, None)
    if value is None:
        raise missing_entry_error(tensordict, key, what, hint=hint)
    if not isinstance(value, Tensor):
        raise TypeError(f"Entry {key!r} must be a tensor, got {type(value).__name__}.")
    return value


def joint_entry(tensordict: TensorDictBase, key: NestedKey, *, floating: bool = True, what: str = "an input") -> Tensor:
    """Reads ``key`` and flattens every dimension after the batch dimensions into one.

    A multi-agent entry of shape ``[*batch_size, n_agents, dim]`` becomes the joint
    ``[*batch_size, n_agents * dim]`` vector; an entry without feature dimensions
    gets a trailing feature dimension of size 1.

    Args:
        tensordict (TensorDictBase): the data; its ``batch_size`` tells which
            leading dimensions are batch dimensions.
        key (NestedKey): the entry to read.

    Keyword Args:
        floating (bool, optional): if ``True`` (default), the entry must hold
            floating-point data; pass ``False`` to accept integer action indices.
        what (str, optional): what the entry is read for, named in the
            missing-key error. Defaults to ``"an input"``.

    Raises:
        KeyError: if ``key`` is missing (the message lists the keys present).
        TypeError: if the entry is not a tensor, or not floating point when
            ``floating=True``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"agents": {"observation": torch.zeros(8, 3, 18)}}, batch_size=[8])
        >>> joint_entry(td, ("agents", "observation")).shape
        torch.Size([8, 54])
    """
    value = read_entry(tensordict, key, what)
    if floating and not value.is_floating_point():
        raise TypeError(f"Entry {key!r} must hold floating-point data, got dtype {value.dtype}.")
    if value.ndim == tensordict.batch_dims:
        return value.unsqueeze(-1)
    return value.flatten(start_dim=tensordict.batch_dims)


def one_hot_joint(index: Tensor, action_sizes: Sequence[int], dtype: torch.dtype = torch.float32) -> Tensor:
    """Per-agent action indices ``[*batch, n_agents]`` as the concatenated one-hots ``[*batch, sum(action_sizes)]``.

    Args:
        index (Tensor): integer indices, agent ``a``'s in ``[0, action_sizes[a])``.
        action_sizes (sequence of int): each agent's number of actions.
        dtype (torch.dtype): the encoding's dtype. Defaults to ``torch.float32``.

    Raises:
        ValueError: if the last dim is not ``len(action_sizes)`` or an index is out of range.

    Examples:
        >>> import torch
        >>> one_hot_joint(torch.tensor([[0, 2], [1, 0]]), [2, 3])
        tensor([[1., 0., 0., 0., 1.],
                [0., 1., 1., 0., 0.]])
    """
    sizes = torch.tensor(list(action_sizes), device=index.device)
    if index.ndim == 0 or index.shape[-1] != len(sizes):
        raise ValueError(
            f"Action indices must have shape [*batch, {len(sizes)}] (one per agent, action_sizes="
            f"{list(action_sizes)}), got {tuple(index.shape)}."
        )
    if ((index < 0) | (index >= sizes)).any():
        raise ValueError(
            f"Action indices must lie in [0, size) for action_sizes={list(action_sizes)}, "
            f"got values in [{int(index.min())}, {int(index.max())}]."
        )
    offsets = torch.cat([sizes.new_zeros(1), sizes[:-1].cumsum(0)])
    encoding = torch.zeros(*index.shape[:-1], int(sizes.sum()), dtype=dtype, device=index.device)
    return encoding.scatter_(-1, index.long() + offsets, 1.0)


def float_joint_action(
    action: Tensor,
    *,
    key: NestedKey,
    dtype: torch.dtype,
    action_sizes: Sequence[int] | None = None,
    action_dim: int | None = None,
    reader: str = "the estimator",
) -> Tensor:
    """A joint action, as :func:`joint_entry` reads it, in the floats an estimator reads.

    Floating-point actions are returned as they are. Integer actions are TorchRL's
    discrete actions: a one-hot encoding (its width is ``sum(action_sizes)``, or
    ``action_dim``) is cast to ``dtype``; one index per agent (width ``len(action_sizes)``)
    is one-hot encoded by :func:`one_hot_joint`. Anything else is refused.

    Args:
        action (Tensor): the joint action ``[*batch, width]``.

    Keyword Args:
        key (NestedKey): the entry it was read from, named in errors.
        dtype (torch.dtype): the floating dtype to return.
        action_sizes (sequence of int, optional): each agent's number of actions.
        action_dim (int, optional): the width the estimator reads.
        reader (str): who reads it, named in errors.

    Examples:
        >>> import torch
        >>> index = torch.tensor([[0, 2], [1, 1]])
        >>> float_joint_action(index, key="action", dtype=torch.float32, action_sizes=[2, 3]).shape
        torch.Size([2, 5])
        >>> one_hot = torch.tensor([[1, 0, 0, 0, 1]])
        >>> float_joint_action(one_hot, key="action", dtype=torch.float32, action_dim=5)
        tensor([[1., 0., 0., 0., 1.]])
    """
    if action.is_floating_point():
        return action
    width = action.shape[-1] if action.ndim else 0
    if action_sizes is not None:
        if width == len(action_sizes) and (action_dim is None or action_dim == sum(action_sizes)):
            return one_hot_joint(action, action_sizes, dtype)
        if width == sum(action_sizes):
            return action.to(dtype)
    elif action_dim is not None and width == action_dim:
        return action.to(dtype)
    expected = (
        f"one index per agent ([*batch, {len(action_sizes)}]) or a one-hot ([*batch, {sum(action_sizes)}]) "
        f"for action_sizes={list(action_sizes)}"
        if action_sizes is not None
        else f"a one-hot of width {action_dim}, or indices with action_sizes=[...] given"
    )
    raise TypeError(
        f"The action at {key!r} holds integers (dtype {action.dtype}, joint shape {tuple(action.shape)}): "
        f"{reader} reads floats, so it takes {expected}."
    )


def team_reward(
    source: TensorDictBase | Tensor,
    key: NestedKey = ("next", "agents", "reward"),
    *,
    batch_dims: int | None = None,
    reduction: Literal["mean", "sum"] | Callable[[Tensor], Tensor] = "mean",
    dtype: torch.dtype | None = None,
) -> Tensor:
    """The team reward of every sample: a per-agent reward reduced over its per-sample dims.

    The reward's leading ``batch_dims`` dims are the samples (``[N]``, or
    ``[*envs, T]`` for a rollout); every dim after them (the agents, and the
    reward's own trailing dim) is reduced, by default to the mean. A reward
    without per-sample dims is its own team reward. The time sum of the result
    over the last batch dim of a ``[*envs, T]`` rollout is each trajectory's team
    return; ``team_reward(...).unsqueeze(-1)`` is a ``[*batch, 1]`` team reward
    entry such as QMIX's ``("next", "reward")``.

    Args:
        source (TensorDictBase or Tensor): a tensordict holding the reward at
            ``key`` (its ``batch_size`` gives the samples), or the reward tensor.
        key (NestedKey): the reward entry of a tensordict ``source``.
            Defaults to ``("next", "agents", "reward")``.

    Keyword Args:
        batch_dims (int, optional): how many leading dims are sample dims.
            Defaults to the tensordict's ``batch_dims``; required with a tensor.
        reduction (str or callable): ``"mean"`` (default) or ``"sum"`` over the
            per-sample dims, or a callable mapping the reward to ``[*batch]``
            (it gets the reward as read, uncast).
        dtype (torch.dtype, optional): the dtype the reward is cast to before a
            ``"mean"`` or ``"sum"``; ``None`` (default) keeps it as it is.

    Returns:
        Tensor: shape ``[*batch]``.

    Raises:
        KeyError: if a tensordict ``source`` lacks ``key``.
        ValueError: if ``batch_dims`` is missing for a tensor, or a callable
            ``reduction`` returns another shape.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> reward = torch.tensor([[1.0, 3.0], [0.0, 2.0]]).view(1, 2, 2, 1)  # [envs, T, agents, 1]
        >>> rollout = TensorDict({"next": {"agents": {"reward": reward}}}, [1, 2])
        >>> team_reward(rollout)
        tensor([[2., 1.]])
        >>> team_reward(rollout).sum(-1)  # each trajectory's team return
        tensor([3.])
        >>> team_reward(reward, batch_dims=2, reduction="sum")
        tensor([[4., 2.]])
    """
    if isinstance(source, TensorDictBase):
        reward = read_entry(source, key, "the reward the team reward reduces")
        if batch_dims is None:
            batch_dims = source.batch_dims
    else:
        reward = source
        if batch_dims is None:
            raise ValueError("team_reward of a tensor needs batch_dims, the number of its sample dims.")
    batch_shape = reward.shape[:batch_dims]
    if callable(reduction):
        team = reduction(reward)
    else:
        if dtype is not None:
            reward = reward.to(dtype)
        per_sample = reward.unsqueeze(-1) if reward.ndim == batch_dims else reward.flatten(batch_dims)
        if reduction == "mean":
            team = per_sample.mean(-1)
        elif reduction == "sum":
            team = per_sample.sum(-1)
        else:
            raise ValueError(f"reduction must be 'mean', 'sum' or a callable, got {reduction!r}.")
    if team.shape != batch_shape:
        raise ValueError(
            f"The team reward must have shape {list(batch_shape)}, got {tuple(team.shape)} "
            f"from the reduction {reduction!r}."
        )
    return team
