"""PMIC in a training run: its parts built from the config, held by one owner, and its step.

Every example (MADDPG, QMIX, MASAC) builds PMIC the same way; only the keys differ
(QMIX's team reward sits at ``("next", "reward")`` and its estimators read a one-hot
joint action). :class:`PMIC` holds the replay, the reward transform, the estimators'
loss and optimiser; an example calls :meth:`PMIC.estimator_step` every
``pmic.estimator_interval`` updates and reads :meth:`PMIC.bonus` off each shaped batch;
:func:`update_batches` does both for a run of updates, with ``pmic.overlap`` the estimators'
next step in a second thread while the algorithm updates on the current batch.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.estimators import CLUB, MINE, CategoricalCLUB
from torchrl_pmic.experiments.checkpoint import compact_storage_checkpoints
from torchrl_pmic.experiments.networks import adam
from torchrl_pmic.objectives import DualMILoss
from torchrl_pmic.transforms import PMICRewardTransform

__all__ = ["PMIC", "build_replay_and_pmic", "state_key_of", "update_batches"]


def state_key_of(env) -> NestedKey:
    """PMIC's ``s``: the env's global ``"state"`` where it has one, else every agent's observation."""
    return "state" if "state" in env.observation_spec.keys() else ("agents", "observation")


def build_replay_and_pmic(
    env,
    cfg,
    *,
    action_key: NestedKey = ("agents", "action"),
    reward_key: NestedKey = ("next", "agents", "reward"),
    action_sizes: list[int] | None = None,
):
    """The replay buffer D and, with ``cfg.pmic.enabled``, D+/D-, MINE, CLUB and the reward transform.

    Args:
        env (EnvBase): the training env (for the entry sizes).
        cfg: the example's config (``train``, ``pmic`` and ``device`` nodes): D's storage, the
            estimators, the reward transform and the estimators' loss live on ``cfg.device``.
        action_key (NestedKey): the joint action the estimators read (a floating entry).
        reward_key (NestedKey): the reward PMIC routes by and shapes.
        action_sizes (list of int, optional): the number of actions of each agent, for
            discrete actions: CLUB is then :class:`~torchrl_pmic.CategoricalCLUB` and
            ``action_key`` holds the concatenated one-hot actions.

    Returns:
        ``(replay, pmic)``: D, whose checkpoints hold only its filled part, and a
        :class:`PMIC`; ``pmic`` is ``None`` with PMIC off (``replay`` is then a plain
        :class:`~torchrl.data.TensorDictReplayBuffer`).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.envs import make_env
        >>> from torchrl_pmic.experiments.config import MADDPGExperimentConfig
        >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
        >>> replay, pmic = build_replay_and_pmic(make_env("vmas_simple_spread", num_envs=2), cfg)
        >>> type(replay).__name__, type(pmic.mi_loss).__name__, pmic.replay is replay
        ('DualProgressiveReplayBuffer', 'DualMILoss', True)
    """
    replay, pmic = _build(env, cfg, action_key, reward_key, action_sizes)
    compact_storage_checkpoints(replay)  # checkpoints hold the filled part only
    return replay, pmic


def _build(env, cfg, action_key, reward_key, action_sizes):
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = cfg.pmic
    if not pmic.enabled:
        return TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size), None
    state_key = state_key_of(env)
    state_dim = env.observation_spec[state_key].shape[env.batch_dims :].numel()
    club: CLUB | CategoricalCLUB
    if action_sizes is None:
        action_dim = env.full_action_spec[action_key].shape[env.batch_dims :].numel()
        club = CLUB(state_dim, action_dim, hidden_dim=pmic.club.hidden, log_var_bound=pmic.club.log_var_bound)
    else:
        action_dim = sum(action_sizes)
        club = CategoricalCLUB(state_dim, list(action_sizes), hidden_dim=pmic.club.hidden)
    mine = MINE(
        state_dim,
        action_dim,
        hidden_dim=pmic.mine.hidden,
        embed_dim=pmic.mine.embed_dim,
        bound=pmic.mine.bound,
        activate_embeddings=pmic.mine.activate_embeddings,
        marginals=pmic.mine.marginals,
        fused=pmic.mine.fused,
        row_sums=pmic.mine.row_sums,
    )
    if pmic.dual_buffer:
        replay = DualProgressiveReplayBuffer(
            storage=storage,
            batch_size=cfg.train.batch_size,
            positive_capacity=pmic.positive_capacity,
            negative_capacity=pmic.negative_capacity,
            window=pmic.window,
            segment_length=pmic.segment_length,
            reward_key=reward_key,
            done_key=("next", "done"),
            positive_batch_size=pmic.batch_size,
            negative_batch_size=pmic.batch_size,
            estimator_keys=[state_key, action_key],
        )
    else:  # "w/o Du-PCB": one ordinary buffer feeds both estimators
        replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
    transform = PMICRewardTransform(
        mine,
        club,
        alpha=pmic.alpha,
        beta=pmic.beta,
        state_key=state_key,
        action_key=action_key,
        reward_key=reward_key,
        warmup=pmic.warmup_transitions,
        scale_free=pmic.scale_free,
        scale_momentum=pmic.scale_momentum,
    )
    mi_loss = DualMILoss(mine, club)
    # on the run's device, before the optimiser takes their parameters: the estimators (shared by the
    # transform and the loss), the transform's running scales and the loss' moving average
    transform.to(cfg.device)
    mi_loss.to(cfg.device)
    replay.append_transform(transform)
    mi_loss.set_keys(state=state_key, action=action_key)
    return replay, PMIC(
        replay,
        transform,
        mi_loss,
        adam(mi_loss.parameters(), pmic.lr),
        estimator_interval=pmic.estimator_interval,
        overlap=pmic.overlap,
    )


class PMIC:
    """PMIC's parts in one training run, and the estimators' step.

    Args:
        replay: the replay D: a :class:`~torchrl_pmic.DualProgressiveReplayBuffer` (MINE
            trains on its D+, CLUB on its D-) or, for the "w/o Du-PCB" ablation, an ordinary
            replay buffer both estimators train on.
        transform (PMICRewardTransform): the reward transform on ``replay``; its ``alpha``
            and ``beta`` decide which estimator trains (a weight of 0 stops that side), its
            ``bonus_key`` is where :meth:`bonus` reads.
        mi_loss (DualMILoss): MINE's and CLUB's losses, on the transform's estimators.
        optimizer (torch.optim.Optimizer): the estimators' optimiser.

    Keyword Args:
        estimator_interval (int): the estimators train every this many updates. Defaults to 1.
        overlap (bool): in :meth:`update_batches`, the estimators' step due before the next
            update runs in a second thread while the caller updates on the current batch. The
            results are those of the sequential loop as long as the caller's update draws no
            random numbers from torch's global generator (MADDPG's and QMIX's draw none; MASAC's
            does, and would then draw in another order). Defaults to ``False``.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.envs import make_env
        >>> from torchrl_pmic.experiments.config import MADDPGExperimentConfig
        >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
        >>> cfg.pmic.positive_capacity = 50  # two 25-step episodes
        >>> env = make_env("vmas_simple_spread", num_envs=16)
        >>> replay, pmic = build_replay_and_pmic(env, cfg)
        >>> replay.extend(env.rollout(25, break_when_any_done=False).reshape(-1))  # doctest: +ELLIPSIS
        tensor(...)
        >>> len(replay.positive), len(replay.negative) > 0  # D+ holds the best two episodes
        (50, True)
        >>> sorted(pmic.estimator_step())
        ['club_log_var', 'loss_club', 'loss_mine', 'mi_club', 'mi_mine']
        >>> pmic.transform.beta = 0.0  # no CLUB term in the reward: CLUB stops training too
        >>> sorted(pmic.estimator_step())
        ['loss_mine', 'mi_mine']
    """

    def __init__(
        self,
        replay,
        transform: PMICRewardTransform,
        mi_loss: DualMILoss,
        optimizer: torch.optim.Optimizer,
        *,
        estimator_interval: int = 1,
        overlap: bool = False,
    ) -> None:
        self.replay, self.transform, self.mi_loss, self.optimizer = replay, transform, mi_loss, optimizer
        self.estimator_interval = estimator_interval
        self.overlap = overlap
        self._worker: ThreadPoolExecutor | None = None

    def due(self, update: int) -> bool:
        """Whether the estimators train before update number ``update`` (counted from 1)."""
        return update % self.estimator_interval == 0

    def estimator_step(self) -> dict:
        """One MINE step on D+ and one CLUB step on D- (both on D itself without Du-PCB).

        A side is skipped when the transform's weight for it is 0 (the ablations) or its
        buffer holds fewer than two transitions. Returns the detached losses and estimates.
        """
        batches = self._estimator_batches()
        return {} if batches is None else self._train(self.mi_loss(batches))

    def update_batches(self, count: int, *, first_update: int) -> Iterator[tuple[TensorDictBase, dict]]:
        """The batches of ``count`` updates numbered from ``first_update``, each with its PMIC record.

        For each update: the estimators' step when it is due (:meth:`due`), then a batch sampled
        from the replay (its reward shaped by the estimators just trained), yielded as
        ``(batch, record)`` with ``record`` holding the step's losses and estimates and
        ``"pmic_bonus"`` (:meth:`bonus`). The caller updates on ``batch`` before asking for the
        next one: the order of :meth:`estimator_step`, ``replay.sample()``, update.

        With ``overlap``, the step due before the next update starts, in a second thread,
        before a batch is yielded, and runs while the caller updates on it: the two are
        independent (the update reads neither estimator, the step neither the batch nor the
        algorithm), D+ and D- are sampled in the calling thread in the sequential order, and
        the step is awaited before the next batch is sampled. No step runs past the last
        batch, nor past a loop left early (it is awaited there too).

        Examples:
            >>> from omegaconf import OmegaConf
            >>> from torchrl_pmic.envs import make_env
            >>> from torchrl_pmic.experiments.config import MADDPGExperimentConfig
            >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
            >>> cfg.pmic.positive_capacity, cfg.train.batch_size = 50, 64
            >>> env = make_env("vmas_simple_spread", num_envs=16)
            >>> replay, pmic = build_replay_and_pmic(env, cfg)
            >>> replay.extend(env.rollout(25, break_when_any_done=False).reshape(-1))  # doctest: +ELLIPSIS
            tensor(...)
            >>> pmic.overlap
            True
            >>> for batch, record in pmic.update_batches(3, first_update=1):
            ...     pass  # the algorithm's update on batch; the next estimator step trains meanwhile
            >>> batch.batch_size, sorted(record)
            (torch.Size([64]), ['club_log_var', 'loss_club', 'loss_mine', 'mi_club', 'mi_mine', 'pmic_bonus'])
        """
        last = first_update + count - 1
        step: Future | None = None
        try:
            for update in range(first_update, last + 1):
                if step is not None:
                    record, step = step.result(), None
                else:
                    record = self.estimator_step() if self.due(update) else {}
                batch = self.replay.sample()  # the transform shapes its reward with the estimators as they are now
                record["pmic_bonus"] = self.bonus(batch)
                if self.overlap and update < last and self.due(update + 1):
                    step = self._start_estimator_step()
                yield batch, record
        except BaseException as err:
            failure = step.exception() if step is not None else None  # waits for the step
            if failure is not None and isinstance(err, GeneratorExit):  # the loop was left early
                raise failure from None
            raise

    def _estimator_batches(self) -> TensorDict | None:
        """D+'s and D-'s batches, ``{"positive": ..., "negative": ...}`` (a side left out when skipped)."""
        if isinstance(self.replay, DualProgressiveReplayBuffer):
            positive, negative = self.replay.positive, self.replay.negative
        else:
            positive = negative = self.replay
        batches = {}
        if self.transform.alpha > 0 and len(positive) >= 2:
            batches["positive"] = positive.sample()
        if self.transform.beta > 0 and len(negative) >= 2:
            batches["negative"] = negative.sample()
        return TensorDict(batches, []) if batches else None

    def _train(self, out: TensorDictBase) -> dict:
        """The optimiser's step on the sum of ``out``'s losses; the detached entries of ``out``."""
        sum(value for key, value in out.items() if key.startswith("loss_")).backward()
        self.optimizer.step()
        self.optimizer.zero_grad()
        return {key: value.detach() for key, value in out.items()}

    def _start_estimator_step(self) -> Future:
        """:meth:`estimator_step` with its batches sampled here and its training in the worker thread."""
        batches = self._estimator_batches()
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pmic-estimators")
        return self._worker.submit(lambda: {} if batches is None else self._train(self._losses_in_worker(batches)))

    def _losses_in_worker(self, batches: TensorDictBase) -> TensorDict:
        """What ``self.mi_loss(batches)`` returns, without TorchRL's forward wrapper on each loss.

        The wrapper sets the process-wide exploration type and recurrent mode and restores them
        on exit; from this thread, beside the update's own losses in the calling thread, it could
        restore another loss' setting. MINE's and CLUB's losses read neither.
        """
        out = TensorDict(batch_size=[])
        for side, loss in (("positive", self.mi_loss.mine_loss), ("negative", self.mi_loss.club_loss)):
            if side in batches.keys():
                out.update(type(loss).forward.__wrapped__(loss, batches[side]))
        return out

    def bonus(self, batch: TensorDictBase) -> torch.Tensor:
        """The mean bonus the transform added to a sampled batch's reward (detached)."""
        return batch.get(self.transform.bonus_key).mean().detach()

    def routing_stats(self) -> dict[str, float]:
        """D+/D-'s routing statistics (:meth:`~torchrl_pmic.DualProgressiveReplayBuffer.routing_stats`),
        without those not defined yet; none without Du-PCB."""
        if not isinstance(self.replay, DualProgressiveReplayBuffer):
            return {}
        return {key: value for key, value in self.replay.routing_stats().items() if value == value}

    def checkpoint_entries(self) -> dict:
        """``{checkpoint key: module or optimiser}`` for :class:`~torchrl_pmic.experiments.run.Run`."""
        # the transform (its running scales with pmic.scale_free) is saved with the replay it sits on
        return {"mi_loss": self.mi_loss, "mi_optim": self.optimizer}


def update_batches(
    replay, pmic: PMIC | None, count: int, *, first_update: int
) -> Iterator[tuple[TensorDictBase, dict]]:
    """The examples' update loop's batches: :meth:`PMIC.update_batches`, or with PMIC off
    (``pmic=None``) ``count`` batches sampled from ``replay``, each with an empty record.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> replay = TensorDictReplayBuffer(storage=LazyTensorStorage(10), batch_size=4)
        >>> _ = replay.extend(TensorDict({"x": torch.arange(10)}, [10]))
        >>> [(len(batch), record) for batch, record in update_batches(replay, None, 2, first_update=1)]
        [(4, {}), (4, {})]
    """
    if pmic is not None:
        yield from pmic.update_batches(count, first_update=first_update)
        return
    for _ in range(count):
        yield replay.sample(), {}
