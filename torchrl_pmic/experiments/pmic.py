"""PMIC in a training run: the estimators' step, the bonus and routing records, and one builder.

The examples (MADDPG, QMIX, MASAC) build the plugin's parts in their own lines (MINE,
CLUB, ``DualProgressiveReplayBuffer``, ``PMICRewardTransform``, ``DualMILoss``) and hand
them to :class:`PMIC`, which holds them for the training loop: the loop calls
:meth:`PMIC.estimator_step` every ``pmic.estimator_interval`` updates and
:meth:`PMIC.bonus_record` on each shaped batch, and :class:`~torchrl_pmic.experiments.run.Run`
logs :meth:`PMIC.routing_stats`. :func:`build_replay_and_pmic` builds the same parts from
the config in one call, for scripts that need PMIC's parts without an example's loop
(benchmarks, tests).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer

from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.estimators import CLUB, MINE, CategoricalCLUB
from torchrl_pmic.experiments.checkpoint import compact_storage_checkpoints
from torchrl_pmic.experiments.networks import adam
from torchrl_pmic.objectives import DualMILoss
from torchrl_pmic.transforms import PMICRewardTransform

__all__ = ["PMIC", "build_replay_and_pmic", "draw", "state_key_of"]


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

    What the examples build in their own lines, in the same order (so the same seed gives the
    same networks), in one call: for scripts that need PMIC's parts without an example's loop.

    Args:
        env (EnvBase): the training env (for the entry sizes).
        cfg: the example's config (``train``, ``pmic`` and ``device`` nodes): D's storage, the
            estimators, the reward transform and the estimators' loss live on ``cfg.device``.
        action_key (NestedKey): the joint action the estimators read: floats, or TorchRL's integer
            discrete actions (a one-hot, or one index per agent with ``action_sizes``).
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
        implementation=pmic.mine.implementation,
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
            positive_ties=pmic.positive_ties,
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
        weights=pmic.weights,
        scale_momentum=pmic.scale_momentum,
        estimate_floor=pmic.estimate_floor,
        mine_bonus_floor=pmic.mine_bonus_floor,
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
        compile=pmic.compile,
    )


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
    """PMIC's parts in one training run, and the estimators' step.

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
        estimator_interval (int): the estimators train every this many updates. Defaults to 1.
        compile (bool): ``torch.compile`` the estimators' step and the bonus: ``mi_loss`` (its forward, and
            through AOTAutograd its backward) and the transform's MINE and CLUB (the bonus' forward), each in
            place (:meth:`torch.nn.Module.compile`: their parameters, state dicts and checkpoints are
            unchanged). The same computation; its values agree with the eager ones to float32 rounding, not bit
            for bit. The first calls compile. Defaults to ``False``.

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
        >>> pmic.warmup_shortfall()  # D+'s 50 transitions of the 500 the bonus waits for
        (50, 500)
        >>> sorted(pmic.estimator_step())
        ['club_log_var', 'loss_club', 'loss_mine', 'mi_club', 'mi_mine']
        >>> sorted(pmic.bonus_record(replay.sample(32)))
        ['pmic_bonus', 'pmic_bonus_club', 'pmic_bonus_mine']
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
        compile: bool = False,
    ) -> None:
        self.replay, self.transform, self.mi_loss, self.optimizer = replay, transform, mi_loss, optimizer
        self.estimator_interval = estimator_interval
        #: the batches the last estimator step drew, ``{"positive": D+'s, "negative": D-'s}`` (a side it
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

    def estimator_step(self) -> dict:
        """One MINE step on D+ and one CLUB step on D- (both on D itself without Du-PCB).

        A side is skipped when the transform's weight for it is 0 (the ablations) or its
        buffer holds fewer than two transitions. Returns the detached losses and estimates.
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
        if not batches:
            return {}
        out = self.mi_loss(TensorDict(batches, []))
        record = dict(out.items())
        losses = [value for key, value in record.items() if key.startswith("loss_")]
        # the losses added as they are (sum() would start from 0: one op and one autograd node more)
        total = losses[0]
        for loss in losses[1:]:
            total = total + loss
        total.backward()
        self.optimizer.step()
        self.optimizer.zero_grad()
        # the estimates come detached already: only the losses need it
        return {key: value.detach() if value.requires_grad else value for key, value in record.items()}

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

    def checkpoint_entries(self) -> dict:
        """``{checkpoint key: module or optimiser}`` for :class:`~torchrl_pmic.experiments.run.Run`."""
        # the transform (its running scales with pmic.weights other than nats) is saved with the replay it sits on
        return {"mi_loss": self.mi_loss, "mi_optim": self.optimizer}
