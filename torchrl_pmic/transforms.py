"""The PMIC reward: r + alpha * MINE(s, u) - beta * CLUB(s, u), as a TorchRL transform."""

from __future__ import annotations

from collections.abc import Sequence, Sized
from typing import Literal

import torch
from tensordict import TensorDictBase, unravel_key
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from torchrl_pmic.entries import float_joint_action, joint_entry, read_entry
from torchrl_pmic.estimators import CategoricalCLUB
from torchrl_pmic.scaling import RunningMeanAbs, RunningRMS

__all__ = ["PMICRewardTransform"]

#: the reward PMIC shapes when nothing else says which: TorchRL's multi-agent per-agent reward
DEFAULT_REWARD_KEY: NestedKey = ("next", "agents", "reward")
_DEFAULT_OUT_KEYS: tuple[NestedKey, ...] = (
    ("next", "pmic_reward"),
    ("next", "pmic_reward_mine"),
    ("next", "pmic_reward_club"),
)


def _strip_next(key: NestedKey) -> NestedKey:
    """``("next", "agents", "reward")`` -> ``("agents", "reward")``: the key inside a step's output."""
    key = unravel_key(key)
    if isinstance(key, tuple) and len(key) > 1 and key[0] == "next":
        return key[1:] if len(key) > 2 else key[1]
    return key


def _needed(estimator: nn.Module | None, name: str, weight: float, estimator_name: str) -> nn.Module:
    """The estimator a nonzero weight uses (replaced by ``None`` after construction: an error)."""
    if estimator is None:
        raise ValueError(f"{name}={weight} needs an estimator, but {estimator_name} is None.")
    return estimator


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
    MINE and CLUB take the other samples of the batch as marginal samples, so a
    batch needs at least two samples.

    **Keys.** The transform's keys are TorchRL's
    :attr:`~torchrl.envs.transforms.Transform.in_keys` and
    :attr:`~torchrl.envs.transforms.Transform.out_keys`, set by
    :class:`~torchrl.envs.transforms.Transform`'s constructor and written as a sampled batch
    holds them:
    ``in_keys = [state_key, action_key, reward_key]`` and
    ``out_keys = [reward_key, bonus_key, mine_bonus_key, club_bonus_key]`` (the reward is
    shaped in place, so it is in both). Pass either the lists or the ``*_key`` arguments;
    the ``*_key`` attributes are read-only names for entries of the lists. To change a key
    after construction, assign both lists (the reward key is ``in_keys[2]`` and
    ``out_keys[0]``), as for any TorchRL transform.

    **Discrete actions.** The action may be floating point, or integers as TorchRL
    stores discrete actions: a one-hot encoding, or one index per agent. A
    :class:`~torchrl_pmic.estimators.CategoricalCLUB` reads either as it is; an estimator
    that reads floats (MINE, CLUB) gets an integer one-hot cast to floats, and indices
    one-hot encoded with ``action_sizes`` (which defaults to a ``CategoricalCLUB``'s).

    **On a replay buffer** (``rb.append_transform(t)``, the paper's way) it runs at
    sample time on the sampled batch: the bonus always reflects the current
    estimators and the stored data is never modified (the sample is a copy).
    On a :class:`~torchrl_pmic.DualProgressiveReplayBuffer` a warm-up keeps the
    bonus at zero until the positive buffer holds ``warmup`` transitions, and a
    transform given no ``reward_key`` shapes the buffer's ``reward_key``: the buffer
    hands both over with :meth:`set_buffer_defaults` when the transform joins it (its
    ``transform=`` argument, :meth:`~torchrl.data.ReplayBuffer.append_transform` or
    :meth:`~torchrl.data.ReplayBuffer.insert_transform`, also inside a
    :class:`~torchrl.envs.transforms.Compose`), and the transform holds them as
    attributes, so that a pickled or deep-copied buffer's transform counts the copy's
    positive buffer. On any other buffer the bonus applies from the first sample, unless
    ``warmup_source`` says what to count.

    **On an environment** (``TransformedEnv(env, t)``) it runs at collection time
    on each step: ``s``, ``u`` come from the step's input and the reward from its
    output (the leading ``"next"`` of ``reward_key`` and of the bonus keys is
    dropped), the batch is the vectorised environments of that step, the
    bonus is frozen into the collected data with the estimators of that time, and
    no warm-up applies unless ``warmup_source`` is given. The specs of the bonus
    entries have the reward's dtype, as :class:`~torchrl.envs.transforms.RewardSum`'s do.

    Args:
        mine (nn.Module or None): the lower-bound estimator, ``mine(s, u) -> [*batch]``.
            May be ``None`` while ``alpha == 0``.
        club (nn.Module or None): the upper-bound estimator, ``club(s, u) -> [*batch]``.
            May be ``None`` while ``beta == 0``.
        alpha (float): weight of the MINE bonus. Defaults to 0.01.
        beta (float): weight of the CLUB penalty. Defaults to 0.1.

    Keyword Args:
        in_keys (list of NestedKey, optional): ``[state_key, action_key, reward_key]``.
        out_keys (list of NestedKey, optional): ``[reward_key, bonus_key, mine_bonus_key,
            club_bonus_key]``.
        state_key (NestedKey): the global state. Defaults to ``"state"``.
        action_key (NestedKey): the joint action. Defaults to ``"action"``.
        reward_key (NestedKey): the reward to shape. Defaults to the ``reward_key`` of the
            :class:`~torchrl_pmic.DualProgressiveReplayBuffer` the transform joins (see
            :meth:`set_buffer_defaults`), else ``("next", "agents", "reward")``.
        bonus_key (NestedKey): where the bonus is written. Defaults to ``("next", "pmic_reward")``.
        mine_bonus_key (NestedKey): where MINE's term ``alpha * MINE(s, u)`` is written.
            Defaults to ``("next", "pmic_reward_mine")``.
        club_bonus_key (NestedKey): where CLUB's term ``-beta * CLUB(s, u)`` is written.
            Defaults to ``("next", "pmic_reward_club")``.
        action_sizes (sequence of int, optional): each agent's number of actions, to one-hot
            encode integer action indices for MINE or CLUB. Defaults to the ``action_sizes``
            of a :class:`~torchrl_pmic.estimators.CategoricalCLUB` ``club``.
        warmup (int): D+ transitions needed before the bonus switches on (only on a
            :class:`~torchrl_pmic.DualProgressiveReplayBuffer`, or with a
            ``warmup_source``). Defaults to 500.
        warmup_source (Sized, optional): what the warm-up counts, wherever the
            transform runs: the bonus stays zero until ``len(warmup_source) >=
            warmup``, e.g. ``rb.positive``. ``None`` (default): the positive buffer of
            the :class:`~torchrl_pmic.DualProgressiveReplayBuffer` the transform joins
            (see :meth:`set_buffer_defaults`), else no warm-up.
        weights (str): what ``alpha`` and ``beta`` are measured in. ``"nats"`` (default;
            the paper's and the authors' bonus): they multiply the estimates as they
            are, ``alpha * MINE - beta * CLUB``. The two others are departures from the
            paper, each dividing a term by the running root-mean-square of its
            per-sample values (:class:`~torchrl_pmic.scaling.RunningRMS`, updated on
            every batch the bonus is computed for), whatever the estimators' scale:

            - ``"reward_units"``: ``alpha * MINE / rms(MINE) - beta * CLUB / rms(CLUB)``:
              the weights are each term's typical size per step, in the reward's units
              (the RMS clamped at ``1e-8`` only).
            - ``"reward_scale"``: ``s_r * (alpha * MINE / max(rms(MINE), f) - beta * CLUB
              / max(rms(CLUB), f))`` with ``f = estimate_floor`` and ``s_r`` the running
              mean magnitude of the task reward at ``reward_key`` (``mean(|r|)`` per
              element, before the bonus, :class:`~torchrl_pmic.scaling.RunningMeanAbs`)
              on the batches shaped: the weights are dimensionless fractions of the
              task reward's typical size per step, so that one pair means the same on
              tasks whose rewards differ by orders of magnitude, and a bonus of weight
              ``alpha`` adds about ``alpha`` of the task's return per episode, also on a
              sparse task (whose reward's RMS would be ``sqrt(T / k)`` times its mean
              magnitude when paid ``k`` times in ``T`` steps). A reward that is still 0
              everywhere (a sparse task before its first payment) gives no bonus.
              Each weight sizes its own term, not the bonus: the terms have opposite
              signs, so with ``alpha == beta`` they cancel where the two normalised
              estimates move alike, and the bonus is then smaller than either weight.
        scale_momentum (float): the running averages' decay per batch. Defaults to 0.99.
        estimate_floor (float): with ``weights="reward_scale"``, the smallest RMS, in nats,
            a term is divided by. Dividing by the RMS makes any estimate a term of full
            size, also one that measures next to nothing: MINE starts near 0 (its JSD
            value is 0 where the critic cannot tell pairs apart) and CLUB near 0 too, so
            early in training ``MINE / rms(MINE)`` would blow up noise of a few
            hundredths of a nat to the full ``alpha * s_r``. The floor caps that gain at
            ``1 / estimate_floor``: a term reaches its full weight once its estimates
            are ``estimate_floor`` nats or more in RMS, and below that it is smaller in
            proportion. The reward scale ``s_r`` gets no floor: it multiplies, so a
            small reward gives a small bonus, never a large one. Defaults to 0.1.
        mine_bonus_floor (float, optional): floors MINE's per-sample value at this many
            nats in the bonus, ``alpha * max(MINE(s, u), mine_bonus_floor)``, before any
            scaling that ``weights`` asks for; MINE's training, on its own batches, is
            unchanged. A departure from the paper and the authors' code, which add the
            value as it is: with ``0``, a sample the critic scores below 0 nats (a pair
            unlike those MINE trained on) gets no MINE term rather than a negative one.
            Defaults to ``None``: the value as it is.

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
        >>> rb.transform[0].in_keys
        [('agents', 'observation'), ('agents', 'action'), ('next', 'agents', 'reward')]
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

    _warmup_source: Sized | None
    _buffer_warmup_source: Sized | None
    _reward_key_given: bool

    #: the values of ``weights``
    WEIGHTS = ("nats", "reward_units", "reward_scale")

    def __init__(
        self,
        mine: nn.Module | None,
        club: nn.Module | None,
        alpha: float = 0.01,
        beta: float = 0.1,
        *,
        in_keys: Sequence[NestedKey] | None = None,
        out_keys: Sequence[NestedKey] | None = None,
        state_key: NestedKey | None = None,
        action_key: NestedKey | None = None,
        reward_key: NestedKey | None = None,
        bonus_key: NestedKey | None = None,
        mine_bonus_key: NestedKey | None = None,
        club_bonus_key: NestedKey | None = None,
        action_sizes: Sequence[int] | None = None,
        warmup: int = 500,
        warmup_source: Sized | None = None,
        weights: Literal["nats", "reward_units", "reward_scale"] = "nats",
        scale_momentum: float = 0.99,
        estimate_floor: float = 0.1,
        mine_bonus_floor: float | None = None,
    ) -> None:
        reward_key_given = reward_key is not None or in_keys is not None
        named_in = {"state_key": state_key, "action_key": action_key, "reward_key": reward_key}
        named_out = {"bonus_key": bonus_key, "mine_bonus_key": mine_bonus_key, "club_bonus_key": club_bonus_key}
        for listed, list_name, named in ((in_keys, "in_keys", named_in), (out_keys, "out_keys", named_out)):
            both = [name for name, key in named.items() if key is not None]
            if listed is not None and both:
                raise TypeError(
                    f"Pass {list_name}=[...] or {' and '.join(both)}, not both: got {list_name}={listed!r}."
                )
        if in_keys is None:
            in_keys = [
                "state" if state_key is None else state_key,
                "action" if action_key is None else action_key,
                DEFAULT_REWARD_KEY if reward_key is None else reward_key,
            ]
        in_keys = _listed_keys("in_keys", in_keys, ("state", "action", "reward"))
        if out_keys is None:
            out_keys = [in_keys[2]] + [
                default if key is None else key for key, default in zip(named_out.values(), _DEFAULT_OUT_KEYS)
            ]
        out_keys = _listed_keys("out_keys", out_keys, ("reward", "bonus", "mine_bonus", "club_bonus"))
        if out_keys[0] != in_keys[2]:
            raise ValueError(
                "The reward is shaped in place: out_keys[0] must be in_keys[2], "
                f"got in_keys[2]={in_keys[2]!r} and out_keys[0]={out_keys[0]!r}."
            )
        super().__init__(in_keys=in_keys, out_keys=out_keys)
        # the reward follows the replay buffer this transform joins, unless it was said
        self._reward_key_given = reward_key_given
        self._buffer_warmup_source = None  # what set_buffer_defaults hands over
        self.mine = mine
        self.club = club
        self.action_sizes = None if action_sizes is None else tuple(int(n) for n in action_sizes)
        if not isinstance(warmup, int) or warmup < 0:
            raise ValueError(f"warmup must be a non-negative int, got {warmup!r}.")
        self.warmup = warmup
        self.warmup_source = warmup_source
        self.alpha = alpha
        self.beta = beta
        if weights not in self.WEIGHTS:
            raise ValueError(f"weights must be 'nats', 'reward_units' or 'reward_scale', got {weights!r}.")
        self.weights = weights
        estimate_floor = float(estimate_floor)
        if not 0.0 < estimate_floor < float("inf"):
            raise ValueError(f"estimate_floor must be a positive number of nats, got {estimate_floor}.")
        self.estimate_floor = estimate_floor
        if mine_bonus_floor is not None:
            mine_bonus_floor = float(mine_bonus_floor)
            if mine_bonus_floor != mine_bonus_floor or abs(mine_bonus_floor) == float("inf"):
                raise ValueError(f"mine_bonus_floor must be a finite number of nats or None, got {mine_bonus_floor}.")
        self.mine_bonus_floor = mine_bonus_floor
        # the running scales exist only when used, so that the default's state_dict is as it was
        scaled = weights != "nats"
        self.mine_scale = RunningRMS(scale_momentum) if scaled else None
        self.club_scale = RunningRMS(scale_momentum) if scaled else None
        self.reward_scale = RunningMeanAbs(scale_momentum) if weights == "reward_scale" else None

    # ---------------------------------------------------------- keys
    @property
    def state_key(self) -> NestedKey:
        """The global state's entry (``in_keys[0]``)."""
        return self.in_keys[0]

    @property
    def action_key(self) -> NestedKey:
        """The joint action's entry (``in_keys[1]``)."""
        return self.in_keys[1]

    @property
    def reward_key(self) -> NestedKey:
        """The reward shaped (``in_keys[2]``, also ``out_keys[0]``)."""
        return self.in_keys[2]

    @property
    def bonus_key(self) -> NestedKey:
        """Where the bonus is written (``out_keys[1]``)."""
        return self.out_keys[1]

    @property
    def mine_bonus_key(self) -> NestedKey:
        """MINE's term of the bonus (``out_keys[2]``)."""
        return self.out_keys[2]

    @property
    def club_bonus_key(self) -> NestedKey:
        """CLUB's term of the bonus (``out_keys[3]``)."""
        return self.out_keys[3]

    def set_buffer_defaults(self, *, warmup_source: Sized | None = None, reward_key: NestedKey | None = None) -> None:
        """Takes what the replay buffer this transform joins offers, where the transform was given none.

        :class:`~torchrl_pmic.DualProgressiveReplayBuffer` calls it with its positive buffer
        and its ``reward_key`` when the transform joins it (its ``transform=`` argument,
        ``append_transform`` or ``insert_transform``, nested Composes included) and again
        when its ``reward_key`` is assigned. TorchRL's own ``rb.transform.append(t)`` goes
        past the buffer, so it hands over nothing. Both are kept as attributes of the
        transform: a pickled or deep-copied buffer's transform refers to the copy's
        positive buffer.

        Keyword Args:
            warmup_source (Sized, optional): what the warm-up counts where no
                ``warmup_source`` was given to the constructor (or assigned).
            reward_key (NestedKey, optional): the reward to shape, replay-buffer form,
                where neither ``reward_key`` nor ``in_keys`` was given to the
                constructor; it becomes ``in_keys[2]`` and ``out_keys[0]``.

        Examples:
            >>> from torchrl_pmic import CLUB, MINE, PMICRewardTransform
            >>> t = PMICRewardTransform(MINE(4, 2), CLUB(4, 2), warmup=5)  # no reward_key of its own
            >>> demonstrations = [0] * 3  # anything with a len()
            >>> t.set_buffer_defaults(warmup_source=demonstrations, reward_key=("next", "reward"))
            >>> t.reward_key, t.out_keys[0], t.warmup_source is demonstrations, t.active
            (('next', 'reward'), ('next', 'reward'), True, False)
            >>> given = PMICRewardTransform(MINE(4, 2), CLUB(4, 2), reward_key=("next", "agents", "reward"))
            >>> given.set_buffer_defaults(reward_key=("next", "reward"))
            >>> given.reward_key  # its own stays
            ('next', 'agents', 'reward')
        """
        if warmup_source is not None:
            _check_sized(warmup_source, "The warm-up source")
            self._buffer_warmup_source = warmup_source
        if reward_key is not None and not self._reward_key_given:
            key = unravel_key(reward_key)
            # TorchRL's own setters; mypy cannot type Transform's key properties
            self.in_keys = [*self.in_keys[:2], key]  # type: ignore[has-type]
            self.out_keys = [key, *self.out_keys[1:]]  # type: ignore[has-type]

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
        """The sized object the warm-up counts (a replay buffer, say); ``len(warmup_source)``
        transitions switch the bonus on.

        The one given to the constructor (or assigned); otherwise the one
        :meth:`set_buffer_defaults` handed over, as a
        :class:`~torchrl_pmic.DualProgressiveReplayBuffer` hands over its positive buffer;
        otherwise ``None`` (no warm-up).
        """
        return self._warmup_source if self._warmup_source is not None else self._buffer_warmup_source

    @warmup_source.setter
    def warmup_source(self, source: Sized | None) -> None:
        if source is not None:
            _check_sized(source, "warmup_source")
        self._warmup_source = source

    @property
    def active(self) -> bool:
        """Whether the bonus is on (the warm-up is over, or there is none)."""
        source = self.warmup_source
        return source is None or len(source) >= self.warmup

    # ---------------------------------------------------------- computing
    def bonus(self, tensordict: TensorDictBase, *, reward: torch.Tensor | None = None) -> torch.Tensor:
        """``alpha * MINE(s, u) - beta * CLUB(s, u)`` for every sample: shape ``[*batch]``
        (in the units ``weights`` says; see :meth:`bonus_terms`)."""
        mine_term, club_term = self.bonus_terms(tensordict, reward=reward)
        return mine_term + club_term

    @torch.no_grad()
    def bonus_terms(
        self, tensordict: TensorDictBase, *, reward: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(alpha * MINE(s, u), -beta * CLUB(s, u))`` for every sample, each ``[*batch]``: the
        bonus' two terms, in the units ``weights`` says (this call updates the running scales it
        uses); a term whose weight is 0 is zeros, its estimator not called.

        With ``weights="reward_scale"`` the reward scale follows ``reward`` (the task reward of
        these samples, before any bonus), read at ``reward_key`` when it is not given.
        """
        state = joint_entry(tensordict, self.state_key, what="the state PMICRewardTransform reads (state_key)")
        action = joint_entry(
            tensordict, self.action_key, floating=False, what="the action PMICRewardTransform reads (action_key)"
        )
        mine_term = club_term = None
        reward_scale = None
        if self.reward_scale is not None and (self.alpha or self.beta):
            if reward is None:
                reward = read_entry(
                    tensordict,
                    self.reward_key,
                    "the task reward whose scale PMICRewardTransform(weights='reward_scale') follows",
                    hint="Set reward_key=... to the right entry.",
                )
            reward_scale = self.reward_scale.update(reward).to(state)
        if self.alpha:
            mine = _needed(self.mine, "alpha", self.alpha, "mine")
            mine_values = mine(state, self._action_for(mine, action, state.dtype))
            if self.mine_bonus_floor is not None:
                mine_values = mine_values.clamp_min(self.mine_bonus_floor)
            mine_term = self.alpha * self._scaled(mine_values, self.mine_scale)
        if self.beta:
            club = _needed(self.club, "beta", self.beta, "club")
            club_values = club(state, self._action_for(club, action, state.dtype))
            club_term = -self.beta * self._scaled(club_values, self.club_scale)
        if mine_term is None or club_term is None:  # a weight of 0: zeros, allocated only then
            zeros = torch.zeros(tensordict.batch_size, device=state.device)
            mine_term = zeros if mine_term is None else mine_term
            club_term = zeros if club_term is None else club_term
        if reward_scale is not None:
            mine_term, club_term = mine_term * reward_scale, club_term * reward_scale
        return mine_term, club_term

    @torch.no_grad()
    def estimates(self, tensordict: TensorDictBase) -> dict[str, torch.Tensor]:
        """MINE's and CLUB's per-sample values on ``tensordict``, in nats, as the bonus reads them
        before its weights, floor and scales: ``{"mine": [*batch], "club": [*batch]}``, an estimator
        that is ``None`` left out. A report: it updates no running scale and draws no random number.

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl_pmic import CLUB, MINE, PMICRewardTransform
            >>> transform = PMICRewardTransform(MINE(6, 2), CLUB(6, 2), state_key="s", action_key="u")
            >>> values = transform.estimates(TensorDict({"s": torch.randn(32, 6), "u": torch.randn(32, 2)}, [32]))
            >>> {name: tuple(value.shape) for name, value in values.items()}
            {'mine': (32,), 'club': (32,)}
        """
        state = joint_entry(tensordict, self.state_key, what="the state PMICRewardTransform reads (state_key)")
        action = joint_entry(
            tensordict, self.action_key, floating=False, what="the action PMICRewardTransform reads (action_key)"
        )
        return {
            name: estimator(state, self._action_for(estimator, action, state.dtype))
            for name, estimator in (("mine", self.mine), ("club", self.club))
            if estimator is not None
        }

    def _action_for(self, estimator: nn.Module, action: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """The action as ``estimator`` reads it: floats as they are, integers for a CategoricalCLUB as
        they are, else a float one-hot (see :func:`~torchrl_pmic.entries.float_joint_action`)."""
        if action.is_floating_point() or isinstance(estimator, CategoricalCLUB):
            return action
        sizes = self.action_sizes
        if sizes is None and isinstance(self.club, CategoricalCLUB):
            sizes = self.club.action_sizes
        return float_joint_action(
            action,
            key=self.action_key,
            dtype=dtype,
            action_sizes=sizes,
            action_dim=getattr(estimator, "action_dim", None),
            reader=f"{type(estimator).__name__} (through PMICRewardTransform; pass action_sizes=[...] for indices)",
        )

    def _scaled(self, values: torch.Tensor, scale: RunningRMS | None) -> torch.Tensor:
        """A term's estimates over their running RMS (as they are with ``weights="nats"``)."""
        if scale is None:
            return values
        floor = self.estimate_floor if self.weights == "reward_scale" else 1e-8
        return values / scale.update(values).to(values).clamp_min(floor)

    def _written_keys(self, strip_next: bool) -> tuple[NestedKey, ...]:
        """``(bonus_key, mine_bonus_key, club_bonus_key)``, without their leading ``"next"`` if ``strip_next``."""
        written = tuple(self.out_keys[1:])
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
            mine_term, club_term = (term.to(reward.dtype) for term in self.bonus_terms(source, reward=reward))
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
        parent = self.parent
        dtype = self._bonus_dtype(parent.full_reward_spec) if parent is not None else torch.get_default_dtype()
        for key in self._written_keys(strip_next=True):
            zeros = torch.zeros(*tensordict_reset.batch_size, 1, device=tensordict_reset.device, dtype=dtype)
            tensordict_reset.set(key, zeros)
        return tensordict_reset

    def _bonus_dtype(self, reward_spec: Composite) -> torch.dtype:
        """The reward's dtype, which the bonus entries take (as RewardSum's entries do)."""
        key = _strip_next(self.reward_key)
        if key not in reward_spec.keys(True, True):
            raise KeyError(
                f"PMICRewardTransform shapes the reward at {key!r} of each step, which the env's reward "
                f"spec lacks: its reward keys are {list(reward_spec.keys(True, True))}. Set reward_key=... "
                "to one of them, with its leading 'next'."
            )
        return reward_spec[key].dtype

    def transform_output_spec(self, output_spec: Composite) -> Composite:
        """Adds the bonus entries, ``[*env batch, 1]`` with the reward's dtype, to the observation spec.

        Written in full rather than through
        :meth:`Transform.transform_output_spec <torchrl.envs.transforms.Transform.transform_output_spec>`,
        whose check reads the ``out_keys`` in the env's form; here they are in the replay-buffer form.
        """
        output_spec = output_spec.clone()
        dtype = self._bonus_dtype(output_spec["full_reward_spec"])
        observation_spec = output_spec["full_observation_spec"]
        for key in self._written_keys(strip_next=True):
            observation_spec[key] = Unbounded(
                shape=(*observation_spec.shape, 1), device=observation_spec.device, dtype=dtype
            )
        return output_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(alpha={self.alpha}, beta={self.beta}, "
            f"state_key={self.state_key!r}, action_key={self.action_key!r}, "
            f"reward_key={self.reward_key!r}, bonus_key={self.bonus_key!r}, warmup={self.warmup}"
            + (f", weights={self.weights!r}" if self.weights != "nats" else "")
            + (f", mine_bonus_floor={self.mine_bonus_floor}" if self.mine_bonus_floor is not None else "")
            + ")"
        )


def _check_sized(source: object, what: str) -> None:
    if not hasattr(source, "__len__"):
        raise TypeError(f"{what} must have a len() (a replay buffer, say), got {type(source).__name__}.")


def _listed_keys(name: str, value: Sequence[NestedKey], entries: tuple[str, ...]) -> list[NestedKey]:
    """``value`` as a list of unravelled keys, one per entry, or an error naming what is expected."""
    if isinstance(value, str) or (isinstance(value, tuple) and all(isinstance(v, str) for v in value)):
        value = [value]  # one key, where a list is expected
    keys = [unravel_key(key) for key in value]
    if len(keys) != len(entries):
        raise ValueError(f"{name} must list {len(entries)} keys, [{', '.join(entries)}], got {list(value)!r}.")
    return keys
