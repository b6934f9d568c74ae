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

__all__ = ["missing_entry_error", "read_entry", "joint_entry", "team_reward"]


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
