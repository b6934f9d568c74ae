"""TorchRL loss modules that train PMIC's mutual-information estimators (Du-MIE).

:class:`MINELoss` trains a :class:`~torchrl_pmic.estimators.MINE` lower bound
(on positive-buffer batches), :class:`CLUBLoss` trains a
:class:`~torchrl_pmic.estimators.CLUB` or
:class:`~torchrl_pmic.estimators.CategoricalCLUB` upper bound by maximum
likelihood (on negative-buffer batches), and :class:`DualMILoss` does both in
one call. Every loss reads a ``"state"`` and an ``"action"`` entry (configurable
with ``set_keys``); multi-agent entries such as ``("agents", "observation")`` are
flattened into one joint vector per sample by :func:`~torchrl_pmic.entries.joint_entry`.

The losses reduce through TorchRL's ``LossModule._reduce_loss``, as TorchRL's own losses
do. Two things differ from a per-sample loss such as a TD error, because each sample's terms
pair it with every other sample of the batch (its marginal samples):

- a validity mask in the input (:attr:`~torchrl.objectives.LossModule.loss_mask_key`, ``"auto"``
  by default: TorchRL's ``("collector", "mask")`` and ``"shifted_valid"``) leaves the masked
  samples out *before* the estimator reads the batch, so that they serve neither as joint nor
  as marginal samples; with ``reduction="none"`` their entries are zeros, in the batch's shape;
- priority weights are not applied (``use_prioritized_weights = False``): D+ and D- sample
  uniformly, and a per-sample weight would not reweight the pairs the bounds are made of.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase, unravel_key
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.data import ReplayBuffer
from torchrl.objectives.common import LossModule

from torchrl_pmic.entries import float_joint_action, joint_entry
from torchrl_pmic.estimators import CLUB, MINE, CategoricalCLUB

__all__ = ["MINELoss", "CLUBLoss", "DualMILoss"]

#: the reductions every loss here takes, as TorchRL's losses do
REDUCTIONS = ("mean", "sum", "none")


def _check_reduction(reduction: str) -> str:
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}.")
    return reduction


def _detached(tensor: Tensor) -> Tensor:
    """``tensor`` cut from any graph: detached where it requires grad, else as it is (the same values
    and no graph either way; a sample from a replay buffer needs no ``detach`` op)."""
    return tensor.detach() if tensor.requires_grad else tensor


class _EstimatorLoss(LossModule):
    """Shared keys and input reading of the MI-estimator losses."""

    @dataclass
    class _AcceptedKeys:
        """Maintains default values for all configurable tensordict keys.

        Attributes:
            state (NestedKey): the (joint) state ``s``. Defaults to ``"state"``.
            action (NestedKey): the (joint) action ``u``. Defaults to ``"action"``.
        """

        state: NestedKey = "state"
        action: NestedKey = "action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    # every sample's terms pair it with the others: a per-sample priority weight would not reweight them
    use_prioritized_weights = False

    @property
    def in_keys(self):
        return [self.tensor_keys.state, self.tensor_keys.action]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    action_sizes: tuple[int, ...] | None = None

    def _loss_mask(self, tensordict: TensorDictBase) -> Tensor | None:
        """The input's validity masks (:attr:`loss_mask_key`) ANDed, in the batch's shape; ``None`` without one."""
        mask = None
        for key in self._loss_mask_keys():
            entry = tensordict.get(key, None)
            if entry is None:
                continue
            if not isinstance(entry, Tensor) or entry.dtype != torch.bool:
                what = entry.dtype if isinstance(entry, Tensor) else type(entry).__name__
                raise TypeError(f"{type(self).__name__}'s loss mask {key!r} must be a bool tensor, got {what}.")
            while entry.ndim > tensordict.batch_dims and entry.shape[-1] == 1:
                entry = entry.squeeze(-1)  # TorchRL's masks carry a trailing singleton dimension
            if entry.shape != tensordict.batch_size:
                raise ValueError(
                    f"{type(self).__name__}'s loss mask {key!r} must have the batch's shape "
                    f"{tuple(tensordict.batch_size)} (one flag per sample, trailing singleton dimensions allowed), "
                    f"got {tuple(entry.shape)}."
                )
            mask = entry if mask is None else mask & entry
        return mask

    def _in_batch_shape(self, loss: Tensor, mask: Tensor | None) -> Tensor:
        """A ``reduction="none"`` loss of the valid samples set back in the batch's shape, zeros where masked."""
        if mask is None or self.reduction != "none":
            return loss
        return loss.new_zeros(mask.shape).masked_scatter(mask, loss)

    def _read(self, tensordict: TensorDictBase, estimator: nn.Module):
        """The joint state and action of the valid samples, and the validity mask (``None``: all valid)."""
        if tensordict.batch_dims == 0:
            raise ValueError(
                f"{type(self).__name__} needs a tensordict with a batch dimension, "
                f"got batch_size={tuple(tensordict.batch_size)}."
            )
        mask = self._loss_mask(tensordict)
        # The data may come from actors that carry gradients: only the estimator learns here.
        name = type(self).__name__
        state = _detached(
            joint_entry(tensordict, self.tensor_keys.state, what=f"the state {name} reads (set_keys(state=...))")
        )
        action = _detached(
            joint_entry(
                tensordict,
                self.tensor_keys.action,
                floating=False,
                what=f"the action {name} reads (set_keys(action=...))",
            )
        )
        if not action.is_floating_point() and not isinstance(estimator, CategoricalCLUB):
            # TorchRL's discrete actions: a one-hot cast to floats, or indices one-hot encoded
            action = float_joint_action(
                action,
                key=self.tensor_keys.action,
                dtype=state.dtype,
                action_sizes=self.action_sizes,
                action_dim=getattr(estimator, "action_dim", None),
                reader=f"{name}'s {type(estimator).__name__} (pass action_sizes=[...] for indices)",
            )
        if mask is not None:  # the masked samples are neither joint nor marginal samples: left out here
            state, action = state[mask], action[mask]
        return state, action, mask


class MINELoss(_EstimatorLoss):
    """Trains a :class:`~torchrl_pmic.estimators.MINE` lower bound of :math:`I(s; u)`.

    With ``bound="jsd"`` the loss is minus the Jensen-Shannon bound (PMIC Eq. (7)).
    With ``bound="dv"`` it is the bias-corrected surrogate of Belghazi et al. (2018):
    an exponential moving average of the marginal term ``mean_{j != k} exp(T_jk)``
    is kept in log-space in the ``log_ema`` buffer (NaN until the first batch,
    which initialises it) and the loss is
    ``-(mean_i T_ii - exp(lme - log_ema))`` with ``lme`` the batch's
    log-mean-exp, so that its gradient is
    ``E_P[grad T] - E_Q[exp(T) grad T] / ema``. The EMA only moves in training
    mode. The surrogate's value is not the bound: the bound, detached, is
    reported as ``"mi_mine"`` for both bounds.

    States and actions are detached, so gradients only reach the estimator. Integer
    actions (TorchRL's discrete actions) are read as floats: a one-hot as it is, one index
    per agent one-hot encoded with ``action_sizes``. Samples that the input's validity mask
    (``loss_mask_key``) marks invalid are left out before the estimator reads the batch
    (:mod:`torchrl_pmic.objectives`).

    Args:
        mine (MINE): the estimator to train.

    Keyword Args:
        ema_decay (float, optional): decay of the moving average used with
            ``bound="dv"``, in ``[0, 1)``. Defaults to ``0.99``.
        reduction (str, optional): ``"mean"`` (default), ``"sum"`` or ``"none"``, as in
            TorchRL's losses. With ``bound="jsd"`` ``"none"`` gives minus each sample's
            bound term (:func:`~torchrl_pmic.estimators.jsd_per_sample`), ``[*batch]``.
            The DV surrogate is not a mean of per-sample terms (its marginal term is one
            log-mean-exp over the batch): there ``"none"`` gives
            ``-(T_ii - exp(lme - log_ema))``, each sample's joint term less the batch's
            marginal term, whose mean is the ``"mean"`` loss and whose sum is the ``"sum"``
            one. ``"mi_mine"`` is the batch's bound whatever the reduction.
        action_sizes (sequence of int, optional): each agent's number of actions, to read
            integer action indices.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_pmic.estimators import MINE
        >>> _ = torch.manual_seed(0)
        >>> loss_fn = MINELoss(MINE(state_dim=54, action_dim=6, bound="dv"))
        >>> loss_fn.set_keys(state=("agents", "observation"), action=("agents", "action"))
        >>> batch = TensorDict(
        ...     {"agents": {"observation": torch.randn(64, 3, 18), "action": torch.randn(64, 3, 2)}},
        ...     batch_size=[64],
        ... )
        >>> loss_td = loss_fn(batch)
        >>> sorted(loss_td.keys())
        ['loss_mine', 'mi_mine']
        >>> loss_td["loss_mine"].backward()
        >>> bool(torch.isfinite(loss_fn.log_ema))
        True
    """

    out_keys = ["loss_mine", "mi_mine"]

    def __init__(
        self,
        mine: MINE,
        *,
        ema_decay: float = 0.99,
        reduction: Literal["mean", "sum", "none"] = "mean",
        action_sizes: Sequence[int] | None = None,
    ):
        super().__init__()
        self.reduction = _check_reduction(reduction)
        self.action_sizes = None if action_sizes is None else tuple(int(n) for n in action_sizes)
        if not isinstance(mine, MINE):
            raise TypeError(f"`mine` must be a MINE estimator, got {type(mine).__name__}.")
        if not 0.0 <= ema_decay < 1.0:
            raise ValueError(f"`ema_decay` must be in [0, 1), got {ema_decay}.")
        self.mine = mine
        self.ema_decay = float(ema_decay)
        self.register_buffer("log_ema", torch.tensor(float("nan")))

    @torch.no_grad()
    def _update_log_ema(self, lme: Tensor) -> None:
        log_decay = math.log(self.ema_decay) if self.ema_decay > 0 else -math.inf
        updated = torch.logaddexp(self.log_ema + log_decay, lme + math.log1p(-self.ema_decay))
        self.log_ema.copy_(torch.where(torch.isnan(self.log_ema), lme, updated))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state, action, mask = self._read(tensordict, self.mine)
        if self.mine.bound == "jsd":
            per_sample = self.mine(state, action)  # with the fused implementation, one autograd node over all pairs
            bound = per_sample.mean()
            loss = self._reduce_loss(-per_sample)
        else:
            joint, marginal = self.mine.critic_terms(state, action)
            lme = self.mine.marginal_log_mean_exp(marginal)
            if self.training:
                self._update_log_ema(lme.detach())
            log_ema = torch.where(torch.isnan(self.log_ema), lme.detach(), self.log_ema)
            bound = joint.mean() - lme
            batch_term = torch.exp(lme - log_ema)  # the surrogate's marginal term: one for the whole batch
            if self.reduction == "mean":  # -(mean_i T_ii - batch_term): the joint terms' mean, the batch term once
                loss = batch_term - self._reduce_loss(joint)
            else:
                loss = self._reduce_loss(-(joint - batch_term).reshape(state.shape[:-1]))
        loss = self._in_batch_shape(loss, mask)
        return TensorDict({"loss_mine": loss, "mi_mine": bound.detach()}, batch_size=[])


class CLUBLoss(_EstimatorLoss):
    """Trains a CLUB upper bound of :math:`I(s; u)` by maximum likelihood.

    ``"loss_club"`` is ``-mean_i log q(u_i | s_i)`` and ``"mi_club"`` the detached
    CLUB estimate ``mean_i club(s_i, u_i)``. With a Gaussian
    :class:`~torchrl_pmic.estimators.CLUB`, ``"club_log_var"`` is the mean
    log-variance of ``q(u | s)`` over the batch and the action dimensions (the
    per-sample bound scales as ``exp(-log_var)``: watch it beside ``"mi_club"``). With a
    :class:`~torchrl_pmic.estimators.CategoricalCLUB` the action entry may hold
    integer indices or a one-hot encoding; with a Gaussian ``CLUB`` an integer one-hot is
    cast to floats.

    States and actions are detached, so gradients only reach the estimator. Samples that the
    input's validity mask (``loss_mask_key``) marks invalid are left out before the estimator
    reads the batch (:mod:`torchrl_pmic.objectives`).

    Args:
        club (CLUB or CategoricalCLUB): the estimator to train.

    Keyword Args:
        reduction (str, optional): ``"mean"`` (default), ``"sum"`` or ``"none"``: how
            ``"loss_club"``'s per-sample negative log-likelihoods are reduced (``"none"``:
            ``[*batch]``). ``"mi_club"`` and ``"club_log_var"`` are batch means whatever the
            reduction.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_pmic.estimators import CLUB
        >>> _ = torch.manual_seed(0)
        >>> loss_fn = CLUBLoss(CLUB(state_dim=8, action_dim=2))
        >>> batch = TensorDict(
        ...     {"state": torch.randn(64, 8), "action": torch.randn(64, 2)}, batch_size=[64]
        ... )
        >>> loss_td = loss_fn(batch)
        >>> sorted(loss_td.keys())
        ['club_log_var', 'loss_club', 'mi_club']
        >>> loss_td["loss_club"].backward()
    """

    out_keys = ["loss_club", "mi_club", "club_log_var"]

    def __init__(self, club: CLUB | CategoricalCLUB, *, reduction: Literal["mean", "sum", "none"] = "mean"):
        super().__init__()
        self.reduction = _check_reduction(reduction)
        if not isinstance(club, (CLUB, CategoricalCLUB)):
            raise TypeError(f"`club` must be a CLUB or CategoricalCLUB estimator, got {type(club).__name__}.")
        self.club = club
        if isinstance(club, CategoricalCLUB):  # no variance to report
            self.out_keys = ["loss_club", "mi_club"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        discrete = isinstance(self.club, CategoricalCLUB)  # integer action indices allowed
        state, action, mask = self._read(tensordict, self.club)
        terms = self.club.likelihood_and_bound(state, action, **({} if discrete else {"return_log_var": True}))
        out = {"loss_club": self._in_batch_shape(self._reduce_loss(-terms[0]), mask), "mi_club": terms[1].mean()}
        if not discrete:
            out["club_log_var"] = terms[2].mean()
        return TensorDict(out, batch_size=[])


class DualMILoss(_EstimatorLoss):
    """PMIC's Du-MIE loss: MINE on a positive batch and CLUB on a negative batch.

    Builds a :class:`MINELoss` (``mine_loss``) and a :class:`CLUBLoss`
    (``club_loss``) from the two estimators. :meth:`~torchrl.objectives.LossModule.set_keys` applies to both.
    The forward takes one tensordict, as every TorchRL loss does, holding the
    positive batch at ``"positive"`` and the negative batch at ``"negative"``:
    ``TensorDict({"positive": td_pos, "negative": td_neg}, [])``. It returns
    ``"loss_mine"``/``"mi_mine"`` (positive batch) and
    ``"loss_club"``/``"mi_club"`` (negative batch); an absent entry skips its
    estimator and its keys (e.g. when ``alpha = 0`` or ``beta = 0``).
    Summing the ``"loss_*"`` entries gives the paper's Eq. (11).
    :attr:`~torchrl.objectives.LossModule.out_keys` are the two losses' (no ``"club_log_var"`` with a
    :class:`~torchrl_pmic.estimators.CategoricalCLUB`).

    In a training loop, :meth:`on_replay` draws the two batches from D+ and D- itself and
    skips a side whose buffer is still (nearly) empty, as D+ and D- are until episodes finish.
    :attr:`~torchrl.objectives.LossModule.loss_mask_key` applies to both losses.

    Args:
        mine (MINE): the lower-bound estimator.
        club (CLUB or CategoricalCLUB): the upper-bound estimator.

    Keyword Args:
        ema_decay (float, optional): passed to :class:`MINELoss`. Defaults to ``0.99``.
        reduction (str, optional): passed to both losses. Defaults to ``"mean"``.
        action_sizes (sequence of int, optional): passed to :class:`MINELoss`, to read
            integer action indices. Defaults to the ``action_sizes`` of a ``CategoricalCLUB``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_pmic.estimators import CLUB, MINE
        >>> _ = torch.manual_seed(0)
        >>> loss_fn = DualMILoss(MINE(8, 2), CLUB(8, 2))
        >>> def batch():
        ...     data = {"state": torch.randn(64, 8), "action": torch.randn(64, 2)}
        ...     return TensorDict(data, batch_size=[64])
        >>> loss_td = loss_fn(TensorDict({"positive": batch(), "negative": batch()}, []))
        >>> sorted(loss_td.keys())
        ['club_log_var', 'loss_club', 'loss_mine', 'mi_club', 'mi_mine']
        >>> sum(value for key, value in loss_td.items() if key.startswith("loss_")).backward()
        >>> sorted(loss_fn(TensorDict({"negative": batch()}, [])).keys())
        ['club_log_var', 'loss_club', 'mi_club']
        >>> loss_fn.in_keys[:2]
        [('positive', 'state'), ('positive', 'action')]
    """

    #: the fewest transitions :meth:`on_replay` samples a buffer from: MINE and CLUB pair each sample with the others
    MIN_SAMPLES = 2

    def __init__(
        self,
        mine: MINE,
        club: CLUB | CategoricalCLUB,
        *,
        ema_decay: float = 0.99,
        reduction: Literal["mean", "sum", "none"] = "mean",
        action_sizes: Sequence[int] | None = None,
    ):
        super().__init__()
        if action_sizes is None and isinstance(club, CategoricalCLUB):
            action_sizes = club.action_sizes
        self.mine_loss = MINELoss(mine, ema_decay=ema_decay, reduction=reduction, action_sizes=action_sizes)
        self.club_loss = CLUBLoss(club, reduction=reduction)
        self.reduction = self.mine_loss.reduction
        self.out_keys = [*self.mine_loss.out_keys, *self.club_loss.out_keys]

    @property
    def in_keys(self) -> list[NestedKey]:
        """The state and action keys under ``"positive"``, then under ``"negative"``."""
        keys = (self.tensor_keys.state, self.tensor_keys.action)
        return [unravel_key((side, key)) for side in ("positive", "negative") for key in keys]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self.mine_loss.set_keys(**kwargs)
        self.club_loss.set_keys(**kwargs)

    @property
    def loss_mask_key(self) -> NestedKey | Literal["auto"] | None:
        """The validity mask both losses read in their batches (``"auto"``, a key, or ``None``)."""
        return self.mine_loss.loss_mask_key

    @loss_mask_key.setter
    def loss_mask_key(self, value: NestedKey | Literal["auto"] | None) -> None:
        self.mine_loss.loss_mask_key = value
        self.club_loss.loss_mask_key = value

    def on_replay(
        self, positive: ReplayBuffer | None, negative: ReplayBuffer | None, *, min_samples: int = MIN_SAMPLES
    ) -> TensorDictBase:
        """The estimator step's losses on a batch sampled from ``positive`` (D+) and one from ``negative`` (D-).

        Each buffer is sampled with its own ``sample()`` (its batch size, sampler and transforms), and
        the batches go through the forward: with both sides sampled, the output is
        ``self(TensorDict({"positive": positive.sample(), "negative": negative.sample()}, []))``.
        A buffer that holds fewer than ``min_samples`` transitions, as D+ and D- do until episodes
        finish, is not sampled (nor is a side given as ``None``): its loss is a zero scalar that
        reaches no parameter, so that its estimator's gradients stay ``None`` and an optimiser
        leaves it as it is, and its estimates (``"mi_*"``, ``"club_log_var"``) are NaN. The output
        holds every key of :attr:`~torchrl.objectives.LossModule.out_keys` whichever sides were sampled,
        so ``(out["loss_mine"] + out["loss_club"]).backward()`` works from the first batch on.

        Args:
            positive (torchrl.data.ReplayBuffer or None): D+, the buffer MINE's batch is sampled from.
            negative (torchrl.data.ReplayBuffer or None): D-, the buffer CLUB's batch is sampled from.

        Keyword Args:
            min_samples (int, optional): the fewest transitions a buffer must hold to be sampled,
                at least 2. Defaults to ``2``.

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
            >>> from torchrl_pmic.estimators import CLUB, MINE
            >>> _ = torch.manual_seed(0)
            >>> loss_fn = DualMILoss(MINE(8, 2), CLUB(8, 2))
            >>> def buffer():
            ...     return TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=16)
            >>> positive, negative = buffer(), buffer()
            >>> _ = negative.extend(TensorDict({"state": torch.randn(50, 8), "action": torch.randn(50, 2)}, [50]))
            >>> out = loss_fn.on_replay(positive, negative)  # D+ is empty: MINE's side is skipped
            >>> out["loss_mine"], out["mi_mine"]
            (tensor(0., requires_grad=True), tensor(nan))
            >>> (out["loss_mine"] + out["loss_club"]).backward()
            >>> all(p.grad is None for p in loss_fn.mine_loss.parameters())
            True
        """
        if isinstance(min_samples, bool) or not isinstance(min_samples, int) or min_samples < self.MIN_SAMPLES:
            raise ValueError(
                f"DualMILoss.on_replay's min_samples must be an int >= {self.MIN_SAMPLES} (MINE and CLUB pair "
                f"each sample with the others), got {min_samples!r}."
            )
        batches = {}
        for side, buffer in (("positive", positive), ("negative", negative)):
            if buffer is None:
                continue
            if not (hasattr(buffer, "sample") and hasattr(buffer, "__len__")):
                raise TypeError(
                    f"DualMILoss.on_replay's {side} must be a TorchRL replay buffer (with sample() and len()) "
                    f"or None, got {type(buffer).__name__}."
                )
            if len(buffer) >= min_samples:
                batches[side] = buffer.sample()
        entries = dict(self(TensorDict(batches, [])).items()) if batches else {}
        for side, loss in (("positive", self.mine_loss), ("negative", self.club_loss)):
            if side not in batches:  # a zero loss outside any graph, NaN estimates
                like = next(loss.parameters())
                entries.update(
                    {key: torch.full((), math.nan, dtype=like.dtype, device=like.device) for key in loss.out_keys}
                )
                entries[loss.out_keys[0]] = torch.zeros((), dtype=like.dtype, device=like.device, requires_grad=True)
        return TensorDict({key: entries[key] for key in self.out_keys}, batch_size=[])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """MINE's loss on ``tensordict["positive"]``, CLUB's on ``tensordict["negative"]``."""
        if not isinstance(tensordict, TensorDictBase):
            raise TypeError(
                "DualMILoss takes one tensordict, TensorDict({'positive': td_pos, "
                f"'negative': td_neg}}, []), got {type(tensordict).__name__}."
            )
        positive, negative = tensordict.get("positive", None), tensordict.get("negative", None)
        if positive is None and negative is None:
            raise ValueError(
                "DualMILoss needs at least one of the entries 'positive' and 'negative'; "
                f"keys present: {list(tensordict.keys())}."
            )
        for side, batch in (("positive", positive), ("negative", negative)):
            if batch is not None and not isinstance(batch, TensorDictBase):
                raise TypeError(f"DualMILoss's {side} batch must be a tensordict, got {type(batch).__name__}.")
        # one TensorDict built from the two losses' entries (an empty one updated twice costs more Python)
        entries: dict[str, Tensor] = {}
        if positive is not None:
            entries.update(self.mine_loss(positive).items())
        if negative is not None:
            entries.update(self.club_loss(negative).items())
        return TensorDict(entries, batch_size=[])
