"""The PMIC reward: r + alpha * MINE(s, u) - beta * CLUB(s, u), as a TorchRL transform."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

from torchrl_pmic.entries import joint_entry, read_entry


def _strip_next(key: NestedKey) -> NestedKey:
    """``("next", "agents", "reward")`` -> ``("agents", "reward")``: the key inside a step's output."""
    if isinstance(key, tuple) and len(key) > 1 and key[0] == "next":
        return key[1:] if len(key) > 2 else key[1]
    return key


class PMICRewardTransform(Transform):
    """Adds PMIC's mutual-information bonus to the reward.

    For each sample, ``bonus = alpha * MINE(s, u) - beta * CLUB(s, u)`` is computed
    under no-grad with the estimators as they are at that moment, added to the
    reward at ``reward_key`` (the same team bonus for every agent, broadcast
    over the reward's per-sample dims) and written to ``bonus_key`` with shape
    ``[*batch, 1]``. ``s`` and ``u`` are read at ``state_key`` and ``action_key``;
    an entry with per-agent dims such as ``("agents", "observation")`` is
    flattened to the joint vector (see :func:`~torchrl_pmic.entries.joint_entry`).
    MINE and CLUB take the other samples of the batch as marginal samples, so a
    batch needs at least two samples.

    **On a replay buffer** (``rb.append_transform(t)``, the paper's way) it runs at
    sample time on the sampled batch: the bonus always reflects the current
    estimators and the stored data is never modified (the sample is a copy).
    On a :class:`~torchrl_pmic.DualProgressiveReplayBuffer` a warm-up keeps the
    bonus at zero until the positive buffer holds ``warmup`` transitions; on any
    other buffer the bonus applies from the first sample. It also works inside a
    :class:`~torchrl.envs.transforms.Compose`.

    **On an environment** (``TransformedEnv(env, t)``) it runs at collection time
    on each step: ``s``, ``u`` come from the step's input and the reward from its
    output (the leading ``"next"`` of ``reward_key`` and ``bonus_key`` is
    dropped), the batch is the vectorised environments of that step, the
    bonus is frozen into the collected data with the estimators of that time, and
    no warm-up applies.

    Args:
        mine (nn.Module or None): the lower-bound estimator, ``mine(s, u) -> [*batch]``.
            May be ``None`` while ``alpha == 0``.
        club (nn.Module or None): the upper-bound estimator, ``club(s, u) -> [*batch]``.
            May be ``None`` while ``beta == 0``.
        alpha (float): weight of the MINE bonus. Defaults to 0.01.
        beta (float): weight of the CLUB penalty. Defaults to 0.1.

    Keyword Args:
        state_key (NestedKey): the global state. Defaults to ``"state"``.
        action_key (NestedKey): the joint action. Defaults to ``"action"``.
        reward_key (NestedKey): the reward to shape. Defaults to ``("next", "agents", "reward")``.
        bonus_key (NestedKey): where the bonus is written. Defaults to ``("next", "pmic_reward")``.
        warmup (int): D+ transitions needed before the bonus switches on (only on a
            :class:`~torchrl_pmic.DualProgressiveReplayBuffer`). Defaults to 500.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> from torchrl_pmic import CLUB, MINE, PMICRewardTransform
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=16)
        >>> rb.append_transform(PMICRewardTransform(
        ...     MINE(8, 4), CLUB(8, 4), alpha=0.01, beta=0.1,
        ...     state_key=("agents", "observation"), action_key=("agents", "action")))  # doctest: +ELLIPSIS
        TensorDictReplayBuffer(...)
        >>> rb.extend(TensorDict({
        ...     "agents": {"observation": torch.randn(100, 2, 4), "action": torch.randn(100, 2, 2)},
        ...     "next": {"agents": {"reward": torch.zeros(100, 2, 1)}}}, [100]))  # doctest: +ELLIPSIS
        tensor(...)
        >>> sample = rb.sample()
        >>> sample["next", "pmic_reward"].shape, sample["next", "agents", "reward"].shape
        (torch.Size([16, 1]), torch.Size([16, 2, 1]))
        >>> torch.equal(sample["next", "agents", "reward"][:, 0], sample["next", "pmic_reward"])
        True
    """

    def __init__(
        self,
        mine: nn.Module | None,
        club: nn.Module | None,
        alpha: float = 0.01,
        beta: float = 0.1,
        *,
        state_key: NestedKey = "state",
        action_key: NestedKey = "action",
        reward_key: NestedKey = ("next", "agents", "reward"),
        bonus_key: NestedKey = ("next", "pmic_reward"),
        warmup: int = 500,
    ) -> None:
        # in_keys/out_keys follow TorchRL's env-transform convention: the reward and
        # the bonus are named as in a step's output, without the leading "next".
        super().__init__(
            in_keys=[state_key, action_key, _strip_next(reward_key)],
            out_keys=[_strip_next(reward_key), _strip_next(bonus_key)],
        )
        self.mine = mine
        self.club = club
        self.state_key = state_key
        self.action_key = action_key
        self.reward_key = reward_key
        self.bonus_key = bonus_key
        if not isinstance(warmup, int) or warmup < 0:
            raise ValueError(f"warmup must be a non-negative int, got {warmup!r}.")
        self.warmup = warmup
        self._positive = None
        self.alpha = alpha
        self.beta = beta

    # ---------------------------------------------------------- weights
    @property
    def alpha(self) -> float:
        """Weight of the MINE bonus; may be changed during training."""
        return self._alpha

    @alpha.setter
    def alpha(self, value: float) -> None:
        self._alpha = self._check_weight("alpha", value, self.mine, "mine")

    @property
    def beta(self) -> float:
        """Weight of the CLUB penalty; may be changed during training."""
        return self._beta

    @beta.setter
    def beta(self, value: float) -> None:
        self._beta = self._check_weight("beta", value, self.club, "club")

    @staticmethod
    def _check_weight(name, value, estimator, estimator_name) -> float:
        value = float(value)
        if not value >= 0.0:  # also refuses nan
            raise ValueError(f"{name} must be >= 0, got {value}.")
        if value > 0.0 and estimator is None:
            raise ValueError(f"{name}={value} needs an estimator, but {estimator_name} is None.")
        return value

    # ---------------------------------------------------------- warm-up
    def _attach_dual_buffer(self, buffer) -> None:
        """Called by :class:`~torchrl_pmic.DualProgressiveReplayBuffer` on append."""
        self._positive = buffer.positive

    @property
    def active(self) -> bool:
        """Whether the bonus is on (the warm-up is over, or there is none)."""
        return self._positive is None or len(self._positive) >= self.warmup

    # ---------------------------------------------------------- computing
    @torch.no_grad()
    def bonus(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``alpha * MINE(s, u) - beta * CLUB(s, u)`` for every sample: shape ``[*batch]``."""
        state = joint_entry(tensordict, self.state_key, what="the state PMICRewardTransform reads (state_key)")
        action = joint_entry(tensordict, self.action_key, what="the action PMICRewardTransform reads (action_key)")
        bonus = torch.zeros(tensordict.batch_size, device=state.device)
        if self.alpha:
            bonus = bonus + self.alpha * self.mine(state, action)
        if self.beta:
            bonus = bonus - self.beta * self.club(state, action)
        return bonus

    def _shape(self, source, target, reward_key, bonus_key) -> TensorDictBase:
        reward = read_entry(
            target, reward_key, "the reward PMICRewardTransform shapes", hint="Set reward_key=... to the right entry."
        )
        if not reward.is_floating_point():
            raise TypeError(
                f"The reward at {reward_key!r} must be floating point, got {reward.dtype}."
            )
        if self.active and (self.alpha or self.beta):
            bonus = self.bonus(source)
        else:
            bonus = torch.zeros(source.batch_size, device=reward.device)
        bonus = bonus.to(reward.dtype)
        extra_dims = reward.ndim - bonus.ndim
        # set, not add in place: the sample must never write back into storage.
        target.set(reward_key, reward + bonus.reshape(*bonus.shape, *([1] * extra_dims)))
        target.set(bonus_key, bonus.unsqueeze(-1))
        return target

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The replay-buffer path: shape the rewards of a sampled batch."""
        return self._shape(tensordict, tensordict, self.reward_key, self.bonus_key)

    _call = forward

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        """The environment path: state and action at t, reward of the step's output."""
        return self._shape(
            tensordict, next_tensordict, _strip_next(self.reward_key), _strip_next(self.bonus_key)
        )

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # no step yet, no bonus; the entry exists so that every output matches the specs
        bonus = torch.zeros(*tensordict_reset.batch_size, 1, device=tensordict_reset.device)
        tensordict_reset.set(_strip_next(self.bonus_key), bonus)
        return tensordict_reset

    def transform_observation_spec(self, observation_spec):
        observation_spec[_strip_next(self.bonus_key)] = Unbounded(
            shape=(*observation_spec.shape, 1),
            device=observation_spec.device,
            dtype=torch.float32,
        )
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(alpha={self.alpha}, beta={self.beta}, "
            f"state_key={self.state_key!r}, action_key={self.action_key!r}, "
            f"reward_key={self.reward_key!r}, bonus_key={self.bonus_key!r}, warmup={self.warmup})"
        )
