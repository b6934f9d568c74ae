"""PMIC in a training run: the estimators' batches, the bonus and routing records.

The examples (MADDPG, QMIX, MASAC) build the plugin's parts in their own lines (MINE,
CLUB, ``DualProgressiveReplayBuffer``, ``PMICRewardTransform``, ``DualMILoss``, the
estimators' optimiser: each example's ``make_replay_and_pmic``) and hand them to
:class:`PMIC`, which holds them for the training loop and its reports: every
``pmic.estimator_interval`` updates the loop takes :meth:`PMIC.estimator_batch` (D+'s batch
for MINE, D-'s for CLUB) and writes the estimators' step out (``DualMILoss`` -> backward ->
Adam step); it records :meth:`PMIC.bonus_record` of each shaped batch, and
:class:`~torchrl_pmic.experiments.run.Run` logs :meth:`PMIC.routing_stats` and says when the
bonus still waits for D+ (:meth:`PMIC.warmup_shortfall`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import RandomSampler, TensorDictReplayBuffer

from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.objectives import DualMILoss
from torchrl_pmic.transforms import PMICRewardTransform

__all__ = ["PMIC", "draw", "state_key_of"]


def state_key_of(env) -> NestedKey:
    """PMIC's ``s``: the env's global ``"state"`` where it has one, else every agent's observation."""
    return "state" if "state" in env.observation_spec.keys() else ("agents", "observation")


def draw(buffer: TensorDictReplayBuffer) -> TensorDictBase:
    """What ``buffer.sample()`` returns, but for its ``"index"`` entry: for D+ and D-, whose batches the
    estimators draw at every step.

    The storage's rows at the sampler's indices (the same draw from the same generator), without the
    replay buffer's per-call work (its locks, prefetch and transform checks and the sample's metadata),
    which D+ and D- do not use: they have no transforms, no prefetch and a
    :class:`~torchrl.data.replay_buffers.RandomSampler`. A buffer given a transform or another sampler is
    sampled by its own ``sample()``.

    Args:
        buffer (TensorDictReplayBuffer): the buffer, with a batch size.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(10), batch_size=4)
        >>> _ = buffer.extend(TensorDict({"x": torch.arange(10.0)}, [10]))
        >>> _ = torch.manual_seed(0); drawn = draw(buffer)
        >>> _ = torch.manual_seed(0); sampled = buffer.sample()
        >>> torch.equal(drawn["x"], sampled["x"])
        True
    """
    if len(buffer.transform) or type(buffer.sampler) is not RandomSampler:  # one a user changed: as it says
        return buffer.sample()
    storage = buffer.storage
    index, _ = buffer.sampler.sample(storage, buffer.batch_size)
    device = getattr(storage, "device", None)
    if isinstance(device, torch.device) and index.device != device:
        index = index.to(device)
    return storage.get(index)


class PMIC:
    """PMIC's parts in one training run: the estimators' batches, the records and reports of the run.

    Args:
        replay: the replay D: a :class:`~torchrl_pmic.DualProgressiveReplayBuffer` (MINE
            trains on its D+, CLUB on its D-) or, for the "w/o Du-PCB" ablation, an ordinary
            replay buffer both estimators train on.
        transform (PMICRewardTransform): the reward transform on ``replay``; its ``alpha``
            and ``beta`` decide which estimator trains (a weight of 0 stops that side), its
            ``bonus_key`` and its terms' keys are where :meth:`bonus_record` reads.
        mi_loss (DualMILoss): MINE's and CLUB's losses, on the transform's estimators.
        optimizer (torch.optim.Optimizer): the estimators' optimiser.

    Keyword Args:
        estimator_interval (int): the estimators train every this many updates (:meth:`due`). Defaults to 1.
        compile (bool): ``torch.compile`` the estimators' step and the bonus: ``mi_loss`` (its forward, and
            through AOTAutograd its backward) and the transform's MINE and CLUB (the bonus' forward), each in
            place (:meth:`torch.nn.Module.compile`: their parameters, state dicts and checkpoints are
            unchanged). The same computation; its values agree with the eager ones to float32 rounding, not bit
            for bit. The first calls compile. Defaults to ``False``.

    Examples:
        The estimators' step as the examples' loop writes it out (:meth:`estimator_step` is the same in one
        call):

        >>> import torch
        >>> from torchrl.data import LazyTensorStorage
        >>> from torchrl_pmic import CLUB, MINE, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
        >>> from torchrl_pmic.envs import make_env
        >>> env = make_env("vmas_simple_spread", num_envs=16)  # 3 agents: 14 observations and 2 actions each
        >>> keys = {"state": ("agents", "observation"), "action": ("agents", "action")}
        >>> mine, club = MINE(42, 6), CLUB(42, 6)
        >>> replay = DualProgressiveReplayBuffer(storage=LazyTensorStorage(1000), batch_size=32, positive_capacity=50)
        >>> transform = PMICRewardTransform(mine, club, state_key=keys["state"], action_key=keys["action"])
        >>> _ = replay.append_transform(transform)
        >>> mi_loss = DualMILoss(mine, club)
        >>> mi_loss.set_keys(**keys)
        >>> pmic = PMIC(replay, transform, mi_loss, torch.optim.Adam(mi_loss.parameters(), lr=1e-4))
        >>> replay.extend(env.rollout(25, break_when_any_done=False).reshape(-1))  # doctest: +ELLIPSIS
        tensor(...)
        >>> len(replay.positive), len(replay.negative) > 0  # D+ holds the best two episodes
        (50, True)
        >>> pmic.warmup_shortfall()  # D+'s 50 transitions of the 500 the bonus waits for
        (50, 500)
        >>> mi_batch = pmic.estimator_batch()  # D+'s batch for MINE, D-'s for CLUB
        >>> mi_losses = pmic.mi_loss(mi_batch)
        >>> (mi_losses.get("loss_mine", 0) + mi_losses.get("loss_club", 0)).backward()
        >>> pmic.optimizer.step()
        >>> pmic.optimizer.zero_grad()
        >>> sorted(mi_losses.keys())
        ['club_log_var', 'loss_club', 'loss_mine', 'mi_club', 'mi_mine']
        >>> sorted(pmic.bonus_record(replay.sample(32)))
        ['pmic_bonus', 'pmic_bonus_club', 'pmic_bonus_mine']
        >>> pmic.transform.beta = 0.0  # no CLUB term in the reward: CLUB stops training too
        >>> sorted(pmic.estimator_batch().keys()), sorted(pmic.estimator_step())
        (['positive'], ['loss_mine', 'mi_mine'])
    """

    def __init__(
        self,
        replay,
        transform: PMICRewardTransform,
        mi_loss: DualMILoss,
        optimizer: torch.optim.Optimizer,
        *,
        estimator_interval: int = 1,
        compile: bool = False,
    ) -> None:
        self.replay, self.transform, self.mi_loss, self.optimizer = replay, transform, mi_loss, optimizer
        self.estimator_interval = estimator_interval
        #: the batches the last estimator batch drew, ``{"positive": D+'s, "negative": D-'s}`` (a side it
        #: skipped left out): what :func:`~torchrl_pmic.experiments.mechanism.estimate_quantiles` reports on
        self.last_drawn: dict[str, TensorDictBase] = {}
        self.compiled = bool(compile)
        if self.compiled:
            # in place, so that what holds these modules (the transform, the loss, the checkpoints) is unchanged
            for module in (mi_loss, transform.mine, transform.club):
                if module is not None:
                    module.compile()

    def due(self, update: int) -> bool:
        """Whether the estimators train before update number ``update`` (counted from 1)."""
        return update % self.estimator_interval == 0

    def estimator_batch(self) -> TensorDict | None:
        """The estimators' next batch, ``TensorDict({"positive": D+'s batch, "negative": D-'s batch}, [])``:
        what :class:`~torchrl_pmic.DualMILoss` reads, MINE's side from D+ and CLUB's from D- (both from D
        itself without Du-PCB), each drawn by :func:`draw`.

        A side is left out when the transform's weight for it is 0 (the ablations) or its buffer holds
        fewer than two transitions; ``None`` when both are. The batches drawn are kept in
        :attr:`last_drawn`.
        """
        if isinstance(self.replay, DualProgressiveReplayBuffer):
            positive, negative = self.replay.positive, self.replay.negative
        else:  # D itself: it holds the reward transform, so draw() samples it as any sample of it
            positive = negative = self.replay
        batches = {}
        if self.transform.alpha > 0 and len(positive) >= 2:
            batches["positive"] = draw(positive)
        if self.transform.beta > 0 and len(negative) >= 2:
            batches["negative"] = draw(negative)
        self.last_drawn = batches
        return TensorDict(batches, []) if batches else None

    def estimator_step(self) -> dict:
        """One MINE step on D+ and one CLUB step on D- (both on D itself without Du-PCB): the examples'
        loop, written out there, in one call for the scripts that have no example's loop (tests, benchmarks).

        :meth:`estimator_batch`, ``mi_loss`` on it, one backward of the sum of its losses (a side left out
        counts 0), the optimiser's step and ``zero_grad``. Returns the detached losses and estimates (none
        when both sides are left out).
        """
        mi_batch = self.estimator_batch()
        if mi_batch is None:
            return {}
        mi_losses = self.mi_loss(mi_batch)
        (mi_losses.get("loss_mine", 0) + mi_losses.get("loss_club", 0)).backward()
        self.optimizer.step()
        self.optimizer.zero_grad()
        return dict(mi_losses.detach().items())

    def bonus_record(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """The mean bonus of a sampled batch and of its two terms, for the update's record:
        ``pmic_bonus``, ``pmic_bonus_mine`` (``alpha * MINE``) and ``pmic_bonus_club``
        (``-beta * CLUB``), detached; the two terms sum to the bonus. With the transform's
        ``weights="reward_scale"``, also ``pmic_reward_scale``: the task reward's running mean magnitude
        the weights are fractions of (once the bonus has been computed)."""
        keys = {
            "pmic_bonus": self.transform.bonus_key,
            "pmic_bonus_mine": self.transform.mine_bonus_key,
            "pmic_bonus_club": self.transform.club_bonus_key,
        }
        record = {name: batch.get(key).mean().detach() for name, key in keys.items()}
        reward_scale = self.transform.reward_scale
        if reward_scale is not None and int(reward_scale.updates):
            record["pmic_reward_scale"] = reward_scale.value.detach()
        return record

    def warmup_shortfall(self) -> tuple[int, int] | None:
        """``(transitions held, transitions needed)`` while the bonus waits for its warm-up
        (D+ short of ``warmup`` transitions); ``None`` once the bonus is on, or with no warm-up."""
        source = self.transform.warmup_source
        if source is None or self.transform.active:
            return None
        return len(source), self.transform.warmup

    def routing_stats(self) -> dict[str, float]:
        """D+/D-'s routing statistics (:meth:`~torchrl_pmic.DualProgressiveReplayBuffer.routing_stats`),
        without those not defined yet; none without Du-PCB."""
        if not isinstance(self.replay, DualProgressiveReplayBuffer):
            return {}
        return {key: value for key, value in self.replay.routing_stats().items() if value == value}
