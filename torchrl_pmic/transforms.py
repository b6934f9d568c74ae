"""The PMIC reward: r + alpha * MINE(s, u) - beta * CLUB(s, u), as a TorchRL transform."""

from __future__ import annotations

from collections.abc import Sequence, Sized
from typing import NamedTuple

import torch
from tensordict import TensorDictBase, unravel_key
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Unbounded
from torchrl.envs.transforms import Compose, Transform

from torchrl_pmic.entries import joint_entry, read_entry
from torchrl_pmic.scaling import RunningRMS

__all__ = ["PMICRewardTransform", "set_warmup_source"]

#: the attribute of a Compose that set_warmup_source writes and PMICRewardTransform reads
_WARMUP_SOURCE_ATTR = "pmic_warmup_source"


def _strip_next(key: NestedKey) -> NestedKey:
    """``("next", "agents", "reward")`` -> ``("agents", "reward")``: the key inside a step's output."""
    if isinstance(key, tuple) and len(key) > 1 and key[0] == "next":
        return key[1:] if len(key) > 2 else key[1]
    return key


def _container_of(transform: Transform) -> object:
    """The Compose (or env) that holds ``transform``, or ``None``.

    TorchRL keeps it as a weakref in ``__dict__["_container"]``; the public
    ``container`` property skips Composes to reach an env, which a replay
    buffer's transforms do not have.
    """
    ref = transform.__dict__.get("_container")
    return ref() if ref is not None else None


def _needed(estimator: nn.Module | None, name: str, weight: float, estimator_name: str) -> nn.Module:
    """The estimator a nonzero weight uses (replaced by ``None`` after construction: an error)."""
    if estimator is None:
        raise ValueError(f"{name}={weight} needs an estimator, but {estimator_name} is None.")
    return estimator


def _key_property(name: str, doc: str) -> property:
    """A ``*_key`` attribute that reads and writes one field of ``tensor_keys``."""

    def get(self: PMICRewardTransform) -> NestedKey:
        return getattr(self.tensor_keys, name)

    def set_(self: PMICRewardTransform, key: NestedKey) -> None:
        self.set_keys(**{name: key})

    return property(get, set_, doc=doc)


def set_warmup_source(transforms: Compose, source: Sized) -> None:
    """Marks a chain of transforms: every :class:`PMICRewardTransform` in it warms up on ``source``.

    A :class:`PMICRewardTransform` anywhere inside ``transforms`` (nested
    Composes included, added before or after this call) that was given no
    ``warmup_source`` of its own keeps its bonus at zero until
    ``len(source)`` reaches its ``warmup``. A
    :class:`~torchrl_pmic.DualProgressiveReplayBuffer` marks its own transforms
    with its positive buffer this way, so ``rb.append_transform(t)`` needs nothing more.

    Args:
        transforms (Compose): the chain, e.g. a replay buffer's ``rb.transform``.
        source (Sized): what the warm-up counts, e.g. a replay buffer.

    Examples:
        >>> import torch
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> from torchrl_pmic import CLUB, MINE, PMICRewardTransform
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(10))
        >>> demonstrations = [0] * 3  # anything with a len()
        >>> set_warmup_source(rb.transform, demonstrations)
        >>> t = PMICRewardTransform(MINE(4, 2), CLUB(4, 2), warmup=5)
        >>> _ = rb.append_transform(t)
        >>> t.warmup_source is demonstrations, t.active
        (True, False)
    """
    if not isinstance(transforms, Compose):
        raise TypeError(f"set_warmup_source marks a Compose, got {type(transforms).__name__}.")
    if not hasattr(source, "__len__"):
        raise TypeError(f"The warm-up source must have a len(), got {type(source).__name__}.")
    transforms.__dict__[_WARMUP_SOURCE_ATTR] = source  # not a submodule, even if it is an nn.Module


class PMICRewardTransform(Transform):
    """Adds PMIC's mutual-information bonus to the reward.

    For each sample, ``bonus = alpha * MINE(s, u) - beta * CLUB(s, u)`` is computed
    under no-grad with the estimators as they are at that moment, added to the
    reward at ``reward_key`` (the same team bonus for every agent, broadcast
    over the reward's per-sample dims) and written to ``bonus_key`` with shape
    ``[*batch, 1]``; its two terms, ``alpha * MINE(s, u)`` and ``-beta * CLUB(s, u)``,
    go to ``mine_bonus_key`` and ``club_bonus_key`` (same shape; they sum to the
    bonus), so that each one's size can be logged beside the return.
    ``s`` and ``u`` are read at ``state_key`` and ``action_key``;
    an entry with per-agent dims such as ``("agents", "observation")`` is
    flattened to the joint vector (see :func:`~torchrl_pmic.entries.joint_entry`).
    The six keys are one record, :attr:`tensor_keys` (change them with
    :meth:`set_keys` or the ``*_key`` attributes); ``in_keys`` and ``out_keys``
    are derived from it.
    MINE and CLUB take the other samples of the batch as marginal samples, so a
    batch needs at least two samples.

    **On a replay buffer** (``rb.append_transform(t)``, the paper's way) it runs at
    sample time on the sampled batch: the bonus always reflects the current
    estimators and the stored data is never modified (the sample is a copy).
    On a :class:`~torchrl_pmic.DualProgressiveReplayBuffer` a warm-up keeps the
    bonus at zero until the positive buffer holds ``warmup`` transitions (the
    buffer marks its transforms with :func:`set_warmup_source`, which the
    transform finds through its TorchRL container, also inside a
    :class:`~torchrl.envs.transforms.Compose`); on any other buffer the bonus
    applies from the first sample, unless ``warmup_source`` says what to count.

    **On an environment** (``TransformedEnv(env, t)``) it runs at collection time
    on each step: ``s``, ``u`` come from the step's input and the reward from its
    output (the leading ``"next"`` of ``reward_key`` and ``bonus_key`` is
    dropped), the batch is the vectorised environments of that step, the
    bonus is frozen into the collected data with the estimators of that time, and
    no warm-up applies unless ``warmup_source`` is given.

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
        mine_bonus_key (NestedKey): where MINE's term ``alpha * MINE(s, u)`` is written.
            Defaults to ``("next", "pmic_reward_mine")``.
        club_bonus_key (NestedKey): where CLUB's term ``-beta * CLUB(s, u)`` is written.
            Defaults to ``("next", "pmic_reward_club")``.
        warmup (int): D+ transitions needed before the bonus switches on (only on a
            :class:`~torchrl_pmic.DualProgressiveReplayBuffer`, or with a
            ``warmup_source``). Defaults to 500.
        warmup_source (Sized, optional): what the warm-up counts, wherever the
            transform runs: the bonus stays zero until ``len(warmup_source) >=
            warmup``, e.g. ``rb.positive``. ``None`` (default) uses the source
            of the transform chain it sits in (see :attr:`warmup_source`).
        scale_free (bool): divide each term by the running root-mean-square of its
            per-sample values (:class:`~torchrl_pmic.scaling.RunningRMS`, updated on
            every batch the bonus is computed for), so that ``alpha`` and ``beta`` set
            each term's typical size per step in reward units, whatever the
            estimators' scale: ``alpha * MINE / rms(MINE) - beta * CLUB / rms(CLUB)``.
            A departure from the paper and the authors' code, off by default.
        scale_momentum (float): the running RMS's decay per batch. Defaults to 0.99.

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
        >>> terms = sample["next", "pmic_reward_mine"] + sample["next", "pmic_reward_club"]
        >>> torch.equal(terms, sample["next", "pmic_reward"])
        True
    """

    class _AcceptedKeys(NamedTuple):
        """The entries the transform reads and writes, in their replay-buffer form.

        ``in_keys`` and ``out_keys`` are derived from them (TorchRL's env
        convention, without the leading ``"next"``), so the two cannot disagree.

        Attributes:
            state (NestedKey): the global state. Defaults to ``"state"``.
            action (NestedKey): the joint action. Defaults to ``"action"``.
            reward (NestedKey): the reward to shape. Defaults to ``("next", "agents", "reward")``.
            bonus (NestedKey): where the bonus is written. Defaults to ``("next", "pmic_reward")``.
            mine_bonus (NestedKey): MINE's term of the bonus. Defaults to ``("next", "pmic_reward_mine")``.
            club_bonus (NestedKey): CLUB's term of the bonus. Defaults to ``("next", "pmic_reward_club")``.
        """

        state: NestedKey = "state"
        action: NestedKey = "action"
        reward: NestedKey = ("next", "agents", "reward")
        bonus: NestedKey = ("next", "pmic_reward")
        mine_bonus: NestedKey = ("next", "pmic_reward_mine")
        club_bonus: NestedKey = ("next", "pmic_reward_club")

    _warmup_source: Sized | None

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
        mine_bonus_key: NestedKey = ("next", "pmic_reward_mine"),
        club_bonus_key: NestedKey = ("next", "pmic_reward_club"),
        warmup: int = 500,
        warmup_source: Sized | None = None,
        scale_free: bool = False,
        scale_momentum: float = 0.99,
    ) -> None:
        super().__init__()
        self.tensor_keys = self._AcceptedKeys(
            state_key, action_key, reward_key, bonus_key, mine_bonus_key, club_bonus_key
        )
        self.mine = mine
        self.club = club
        if not isinstance(warmup, int) or warmup < 0:
            raise ValueError(f"warmup must be a non-negative int, got {warmup!r}.")
        self.warmup = warmup
        self.warmup_source = warmup_source
        self.alpha = alpha
        self.beta = beta
        self.scale_free = bool(scale_free)
        # the running scales exist only when used, so that the default's state_dict is as it was
        self.mine_scale = RunningRMS(scale_momentum) if self.scale_free else None
        self.club_scale = RunningRMS(scale_momentum) if self.scale_free else None

    # ---------------------------------------------------------- keys
    def set_keys(self, **kwargs: NestedKey | None) -> None:
        """Sets the entries read and written: ``state``, ``action``, ``reward``, ``bonus``,
        ``mine_bonus``, ``club_bonus``.

        ``None`` restores a key's default, as :meth:`LossModule.set_keys
        <torchrl.objectives.LossModule.set_keys>` does.
        """
        unknown = set(kwargs) - set(self._AcceptedKeys._fields)
        if unknown:
            raise ValueError(f"{sorted(unknown)} not accepted: the keys are {list(self._AcceptedKeys._fields)}.")
        defaults = self._AcceptedKeys()
        changes = {name: getattr(defaults, name) if key is None else key for name, key in kwargs.items()}
        self.tensor_keys = self.tensor_keys._replace(**changes)

    state_key = _key_property("state", "The global state's entry (``tensor_keys.state``).")
    action_key = _key_property("action", "The joint action's entry (``tensor_keys.action``).")
    reward_key = _key_property("reward", "The reward shaped, replay-buffer form (``tensor_keys.reward``).")
    bonus_key = _key_property("bonus", "Where the bonus is written, replay-buffer form (``tensor_keys.bonus``).")
    mine_bonus_key = _key_property(
        "mine_bonus", "MINE's term of the bonus, replay-buffer form (``tensor_keys.mine_bonus``)."
    )
    club_bonus_key = _key_property(
        "club_bonus", "CLUB's term of the bonus, replay-buffer form (``tensor_keys.club_bonus``)."
    )

    @property
    def in_keys(self) -> list[NestedKey]:
        """``[state_key, action_key, reward_key]``, the reward without its leading ``"next"``."""
        keys = self.tensor_keys
        return [unravel_key(keys.state), unravel_key(keys.action), unravel_key(_strip_next(keys.reward))]

    @in_keys.setter
    def in_keys(self, value: Sequence[NestedKey]) -> None:
        raise AttributeError("PMICRewardTransform derives in_keys from its keys: use set_keys(...).")

    @property
    def out_keys(self) -> list[NestedKey]:
        """``[reward_key, bonus_key, mine_bonus_key, club_bonus_key]``, without their leading ``"next"``."""
        keys = self.tensor_keys
        return [unravel_key(_strip_next(key)) for key in (keys.reward, keys.bonus, keys.mine_bonus, keys.club_bonus)]

    @out_keys.setter
    def out_keys(self, value: Sequence[NestedKey]) -> None:
        raise AttributeError("PMICRewardTransform derives out_keys from its keys: use set_keys(...).")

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
    def _check_weight(name: str, value: float, estimator: nn.Module | None, estimator_name: str) -> float:
        value = float(value)
        if not value >= 0.0:  # also refuses nan
            raise ValueError(f"{name} must be >= 0, got {value}.")
        if value > 0.0:
            _needed(estimator, name, value, estimator_name)
        return value

    # ---------------------------------------------------------- warm-up
    @property
    def warmup_source(self) -> Sized | None:
        """What the warm-up counts: ``len(warmup_source)`` transitions switch the bonus on.

        The one given to the constructor (or assigned); otherwise the one that
        :func:`set_warmup_source` marked on a :class:`~torchrl.envs.transforms.Compose`
        holding this transform, as a :class:`~torchrl_pmic.DualProgressiveReplayBuffer`
        marks its transforms with its positive buffer; otherwise ``None`` (no warm-up).
        """
        if self._warmup_source is not None:
            return self._warmup_source
        chain = _container_of(self)
        while isinstance(chain, Compose):
            source = chain.__dict__.get(_WARMUP_SOURCE_ATTR)
            if source is not None:
                return source
            chain = _container_of(chain)
        return None

    @warmup_source.setter
    def warmup_source(self, source: Sized | None) -> None:
        if source is not None and not hasattr(source, "__len__"):
            raise TypeError(f"warmup_source must have a len() (a replay buffer, say), got {type(source).__name__}.")
        self.__dict__["_warmup_source"] = source  # not a submodule, even if it is one

    @property
    def active(self) -> bool:
        """Whether the bonus is on (the warm-up is over, or there is none)."""
        source = self.warmup_source
        return source is None or len(source) >= self.warmup

    # ---------------------------------------------------------- computing
    def bonus(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``alpha * MINE(s, u) - beta * CLUB(s, u)`` for every sample: shape ``[*batch]``
        (each term over its running RMS with ``scale_free``, which this call updates)."""
        mine_term, club_term = self.bonus_terms(tensordict)
        return mine_term + club_term

    @torch.no_grad()
    def bonus_terms(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """``(alpha * MINE(s, u), -beta * CLUB(s, u))`` for every sample, each ``[*batch]``: the
        bonus' two terms (each over its running RMS with ``scale_free``, which this call updates);
        a term whose weight is 0 is zeros, its estimator not called."""
        state = joint_entry(tensordict, self.state_key, what="the state PMICRewardTransform reads (state_key)")
        action = joint_entry(tensordict, self.action_key, what="the action PMICRewardTransform reads (action_key)")
        mine_term = club_term = torch.zeros(tensordict.batch_size, device=state.device)
        if self.alpha:
            mine = _needed(self.mine, "alpha", self.alpha, "mine")(state, action)
            mine_term = self.alpha * self._scaled(mine, self.mine_scale)
        if self.beta:
            club = _needed(self.club, "beta", self.beta, "club")(state, action)
            club_term = -self.beta * self._scaled(club, self.club_scale)
        return mine_term, club_term

    @staticmethod
    def _scaled(values: torch.Tensor, scale: RunningRMS | None) -> torch.Tensor:
        if scale is None:
            return values
        return values / scale.update(values).to(values).clamp_min(1e-8)

    def _written_keys(self, strip_next: bool) -> tuple[NestedKey, ...]:
        """``(bonus_key, mine_bonus_key, club_bonus_key)``, without their leading ``"next"`` if ``strip_next``."""
        keys = self.tensor_keys
        written = (keys.bonus, keys.mine_bonus, keys.club_bonus)
        return tuple(_strip_next(key) for key in written) if strip_next else written

    def _add_bonus(
        self, source: TensorDictBase, target: TensorDictBase, reward_key: NestedKey, written: tuple[NestedKey, ...]
    ) -> TensorDictBase:
        """Adds the bonus of ``source``'s states and actions to ``target``'s reward; writes it and its terms."""
        reward = read_entry(
            target, reward_key, "the reward PMICRewardTransform shapes", hint="Set reward_key=... to the right entry."
        )
        if not reward.is_floating_point():
            raise TypeError(f"The reward at {reward_key!r} must be floating point, got {reward.dtype}.")
        if self.active and (self.alpha or self.beta):
            mine_term, club_term = (term.to(reward.dtype) for term in self.bonus_terms(source))
        else:
            mine_term = club_term = torch.zeros(source.batch_size, device=reward.device, dtype=reward.dtype)
        bonus = mine_term + club_term
        extra_dims = reward.ndim - bonus.ndim
        # set, not add in place: the sample must never write back into storage.
        target.set(reward_key, reward + bonus.reshape(*bonus.shape, *([1] * extra_dims)))
        for key, value in zip(written, (bonus, mine_term, club_term)):
            target.set(key, value.unsqueeze(-1))
        return target

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The replay-buffer path: shape the rewards of a sampled batch."""
        return self._add_bonus(tensordict, tensordict, self.reward_key, self._written_keys(strip_next=False))

    _call = forward

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        """The environment path: state and action at t, reward of the step's output."""
        return self._add_bonus(
            tensordict, next_tensordict, _strip_next(self.reward_key), self._written_keys(strip_next=True)
        )

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # no step yet, no bonus; the entries exist so that every output matches the specs
        for key in self._written_keys(strip_next=True):
            tensordict_reset.set(key, torch.zeros(*tensordict_reset.batch_size, 1, device=tensordict_reset.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec):
        for key in self._written_keys(strip_next=True):
            observation_spec[key] = Unbounded(
                shape=(*observation_spec.shape, 1),
                device=observation_spec.device,
                dtype=torch.float32,
            )
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(alpha={self.alpha}, beta={self.beta}, "
            f"state_key={self.state_key!r}, action_key={self.action_key!r}, "
            f"reward_key={self.reward_key!r}, bonus_key={self.bonus_key!r}, warmup={self.warmup}"
            + (", scale_free=True)" if self.scale_free else ")")
        )
