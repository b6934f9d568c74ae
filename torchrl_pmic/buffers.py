"""Du-PCB: the main replay buffer D with PMIC's positive and negative buffers."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Literal, cast

import torch
from tensordict import TensorDictBase, unravel_key
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.transforms import Compose, Transform

from torchrl_pmic.entries import missing_entry_error, read_entry, team_reward
from torchrl_pmic.episodes import EpisodeAssembler, RoutingPlan, stream_spans
from torchrl_pmic.transforms import PMICRewardTransform
from torchrl_pmic.writers import TopReturnWriter


class DualProgressiveReplayBuffer(TensorDictReplayBuffer):
    """PMIC's Dual Progressive Collaboration Buffer around a TorchRL replay buffer.

    The buffer *is* the main replay buffer D: it takes every storage, sampler,
    writer and transform argument of :class:`~torchrl.data.TensorDictReplayBuffer`
    and :meth:`~torchrl.data.TensorDictReplayBuffer.sample` returns D's transitions. D's storage holds either flat
    transitions (``ndim=1``, any batch is flattened before it is written) or, with
    ``ndim=2`` (e.g. ``LazyTensorStorage(N, ndim=2)`` for a
    :class:`~torchrl.data.SliceSampler`), ``[envs, T]`` collector batches as they come;
    other ``ndim`` are refused. It also owns two TorchRL replay
    buffers that the MI estimators train on, on D's storage device:

    - :attr:`positive` (D+): the best episodes seen so far. A finished episode
      whose return is strictly greater than :attr:`threshold`
      ``= max(R_low, R_bar)`` goes there, where ``R_low`` is the lowest return in
      D+ and ``R_bar`` the mean return of the last ``window`` finished episodes
      (used once ``min_window_episodes`` episodes have finished in all, whatever
      ``window`` is). When D+ is full, the
      lowest-return episodes are evicted (:class:`~torchrl_pmic.writers.TopReturnWriter`),
      so its minimum return never falls. With ``positive_ties="replace_oldest"``
      an episode whose return *equals* the threshold goes there too (see below).
    - :attr:`negative` (D-): every other finished episode, first in first out.

    :meth:`extend` takes collector batches ``[envs, T]`` (or ``[*envs, T]``) or
    flat ``[N]`` batches, writes every transition to D and routes each episode
    that finished, stitching episodes that span several batches. A flat batch is
    read as one environment's steps in time order unless it carries
    ``traj_key`` (the collector's ``("collector", "traj_ids")``), whose runs then
    tell the episodes apart. Episodes finishing within one batch are routed in
    the order of their last step, then of their environment. The moving mean is
    taken over the returns routed *before* the current episode.

    The return is the team return: the time sum of the reward at ``reward_key``,
    reduced over its per-sample dims (the agents) by ``reward_reduction``.
    Episodes routed to D+ and D- carry it at ``return_key``.

    :meth:`add` routes too (one transition, the next step of a flat stream);
    :meth:`empty` empties D, D+ and D- and forgets the return window and the
    unfinished episodes. A :class:`~torchrl_pmic.PMICRewardTransform` that joins D's
    transforms (through ``transform=``, :meth:`append_transform` or
    :meth:`insert_transform`, nested Composes included) warms up on D+ and, given no
    ``reward_key`` of its own, shapes this buffer's ``reward_key``: the buffer hands
    both to it then (:meth:`~torchrl_pmic.PMICRewardTransform.set_buffer_defaults`), and
    the transform holds them, so that a pickled or deep-copied buffer's transform counts
    the copy's D+. TorchRL's ``rb.transform.append(t)`` goes past the buffer: it hands
    over nothing.

    Args:
        storage, sampler, writer, transform, batch_size, ...: D's components, as in
            :class:`~torchrl.data.TensorDictReplayBuffer` (keyword only).

    Keyword Args:
        positive_capacity (int): D+'s size in transitions. Defaults to 1000.
        negative_capacity (int): D-'s size in transitions. Defaults to 1000.
        window (int): M, the number of recent episode returns in the moving mean.
            Defaults to 1000.
        min_window_episodes (int): the moving mean joins the threshold once this
            many episodes finished. Defaults to 10.
        reward_key (NestedKey): the reward entry. Defaults to ``("next", "agents", "reward")``.
        done_key (NestedKey): the entry that ends an episode (any ``True`` over its
            per-sample dims). Defaults to ``("next", "done")``.
        reward_reduction (str or callable): how per-agent rewards become the team
            reward: ``"mean"`` (default) or ``"sum"`` over the reward's per-sample
            dims, or a callable mapping the ``[N, ...]`` reward to ``[N]``.
        segment_length (int, optional): route fixed-length segments of episodes
            (the paper's 50 steps on MA-MuJoCo), each by its own reward sum, instead
            of whole episodes. Defaults to ``None``.
        return_key (NestedKey): where D+ and D- items store their episode return.
            Defaults to ``"episode_return"``.
        traj_key (NestedKey): trajectory ids used to split flat batches.
            Defaults to ``("collector", "traj_ids")``.
        positive_batch_size (int, optional): the default sample size of D+ (drawn
            with replacement). Defaults to ``batch_size``.
        negative_batch_size (int, optional): the default sample size of D- (drawn
            with replacement). Defaults to ``batch_size``.
        estimator_keys (list of NestedKey, optional): the entries D+ and D- keep
            (plus ``return_key``), e.g. the state and action keys the estimators
            read: less to copy when routing and sampling. ``None`` (default) keeps
            every entry.
        positive_ties (str): what happens to an episode that ties the threshold.
            ``"keep_oldest"`` (default; the paper's rule, and the authors' code):
            it must beat ``max(R_low, R_bar)`` strictly, so a tie goes to D-, and
            once D+ is full only episodes of a lower return are evicted: the
            episodes D+ holds stay. ``"replace_oldest"`` (a departure from the
            paper): an episode goes to D+ when its return is ``>= max(R_low,
            R_bar)``, and when D+ is full it evicts the lowest-return episodes and,
            once none lower is left, the oldest of its own return, so that a D+
            whose episodes all tie is renewed by the latest ones instead of
            freezing. It is ``>=`` against both parts of the threshold: ``>=``
            against ``R_low`` lets a tie in, and ``>=`` against ``R_bar`` keeps it
            in once the moving mean has risen to D+'s lowest return (a policy that
            settles on one return: a strict rule there would freeze D+ again).
            An episode below either part still goes to D-, so D+'s lowest return
            still never falls once D+ is full.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage
        >>> from torchrl_pmic import DualProgressiveReplayBuffer
        >>> rb = DualProgressiveReplayBuffer(
        ...     storage=LazyTensorStorage(1000), batch_size=8,
        ...     positive_capacity=20, negative_capacity=20)
        >>> envs, T = 2, 10  # two envs, 5-step episodes, team reward = env index
        >>> done = torch.zeros(envs, T, 1, dtype=torch.bool); done[:, 4::5] = True
        >>> reward = torch.arange(envs).float().view(envs, 1, 1, 1).expand(envs, T, 3, 1)
        >>> batch = TensorDict({"observation": torch.randn(envs, T, 4),
        ...     "next": {"done": done, "agents": {"reward": reward}}}, [envs, T])
        >>> _ = rb.extend(batch)
        >>> len(rb), len(rb.positive), len(rb.negative)  # env 0's second episode ties R_low
        (20, 15, 5)
        >>> rb.threshold  # the lowest return in D+ (fewer than 10 episodes so far)
        0.0
        >>> rb.sample().shape
        torch.Size([8])
    """

    def __init__(
        self,
        *,
        positive_capacity: int = 1000,
        negative_capacity: int = 1000,
        window: int = 1000,
        min_window_episodes: int = 10,
        reward_key: NestedKey = ("next", "agents", "reward"),
        done_key: NestedKey = ("next", "done"),
        reward_reduction: Literal["mean", "sum"] | Callable = "mean",
        segment_length: int | None = None,
        return_key: NestedKey = "episode_return",
        traj_key: NestedKey = ("collector", "traj_ids"),
        positive_batch_size: int | None = None,
        negative_batch_size: int | None = None,
        estimator_keys: list[NestedKey] | None = None,
        positive_ties: Literal["keep_oldest", "replace_oldest"] = "keep_oldest",
        **kwargs,
    ) -> None:
        for name, value in (
            ("positive_capacity", positive_capacity),
            ("negative_capacity", negative_capacity),
            ("window", window),
        ):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}.")
        if not isinstance(min_window_episodes, int) or min_window_episodes < 1:
            raise ValueError(f"min_window_episodes must be a positive int, got {min_window_episodes!r}.")
        if not callable(reward_reduction) and reward_reduction not in ("mean", "sum"):
            raise ValueError(f"reward_reduction must be 'mean', 'sum' or a callable, got {reward_reduction!r}.")
        if positive_ties not in TopReturnWriter.TIES:
            raise ValueError(f"positive_ties must be 'keep_oldest' or 'replace_oldest', got {positive_ties!r}.")
        super().__init__(**kwargs)
        storage_ndim = getattr(self.storage, "ndim", 1)
        if storage_ndim not in (1, 2):
            raise ValueError(
                f"DualProgressiveReplayBuffer writes flat transitions (a storage with ndim=1) or [envs, T] "
                f"batches (ndim=2), got a {type(self.storage).__name__} with ndim={storage_ndim}."
            )
        self._reward_key = unravel_key(reward_key)
        self.done_key = done_key
        self.return_key = return_key
        self.traj_key = traj_key
        self.reward_reduction = reward_reduction
        self.estimator_keys = None if estimator_keys is None else list(estimator_keys)
        self.min_window_episodes = min_window_episodes
        # D+ and D- live where D does: episodes routed from a CUDA D stay on the GPU
        device = getattr(self.storage, "device", None)
        device = "cpu" if device is None else device
        #: D+, a TorchRL replay buffer of the best episodes, each item carrying its return at ``return_key``
        self.positive = TensorDictReplayBuffer(
            storage=LazyTensorStorage(positive_capacity, device=device),
            writer=TopReturnWriter(rank_key=return_key, ties=positive_ties),
            batch_size=positive_batch_size or self.batch_size,
        )
        #: D-, a TorchRL replay buffer of the other finished episodes, first in first out
        self.negative = TensorDictReplayBuffer(
            storage=LazyTensorStorage(negative_capacity, device=device),
            batch_size=negative_batch_size or self.batch_size,
        )
        self._assembler = EpisodeAssembler(segment_length)
        self._returns: deque[float] = deque(maxlen=window)
        self._returns_sum = 0.0  # running, and checkpointed, so that a resume is exact
        self._episodes_routed = 0
        self._stream_shape: torch.Size | None = None
        self._share_with_transforms()  # those given as transform=...

    # ---------------------------------------------------------- transforms
    def append_transform(self, transform, *, invert: bool = False):
        """As :meth:`ReplayBuffer.append_transform <torchrl.data.ReplayBuffer.append_transform>`;
        a :class:`~torchrl_pmic.PMICRewardTransform` in ``transform`` warms up on D+ and, given no
        ``reward_key``, takes this buffer's."""
        out = super().append_transform(transform, invert=invert)
        self._share_with_transforms()
        return out

    def insert_transform(self, index: int, transform, *, invert: bool = False):
        """As :meth:`ReplayBuffer.insert_transform <torchrl.data.ReplayBuffer.insert_transform>`;
        a :class:`~torchrl_pmic.PMICRewardTransform` in ``transform`` warms up on D+ and, given no
        ``reward_key``, takes this buffer's."""
        out = super().insert_transform(index, transform, invert=invert)
        self._share_with_transforms()
        return out

    def _share_with_transforms(self) -> None:
        """Hands D+ (the warm-up source) and the reward key to every PMICRewardTransform among D's transforms."""
        for transform in _pmic_transforms(self.transform):
            transform.set_buffer_defaults(warmup_source=self.positive, reward_key=self._reward_key)

    # ---------------------------------------------------------- properties
    @property
    def reward_key(self) -> NestedKey:
        """The reward entry episodes are routed by; also the reward the PMIC transforms on D shape,
        where they were given none."""
        return self._reward_key

    @reward_key.setter
    def reward_key(self, key: NestedKey) -> None:
        self._reward_key = unravel_key(key)
        self._share_with_transforms()

    @property
    def positive_ties(self) -> str:
        """``"keep_oldest"`` or ``"replace_oldest"``: whether an episode tying the threshold enters D+."""
        return self.positive.writer.ties

    @property
    def segment_length(self) -> int | None:
        return self._assembler.segment_length

    @property
    def window(self) -> int:
        return cast(int, self._returns.maxlen)  # set in __init__, so never None

    @property
    def moving_mean_return(self) -> float:
        """R_bar, the mean of the last ``window`` routed returns (``nan`` if none)."""
        return self._returns_sum / len(self._returns) if self._returns else math.nan

    @property
    def threshold(self) -> float:
        """The bar of D+, ``max(R_low, R_bar)``; an episode must beat it strictly to enter D+
        (reach it, with ``positive_ties="replace_oldest"``).

        ``R_bar`` (the mean of the last ``window`` returns) counts once
        ``min_window_episodes`` episodes were routed in all, also when ``window``
        is smaller than that; with an empty D+ and too few episodes the
        threshold is ``-inf``.
        """
        threshold = self.positive.writer.min_return()
        if self._episodes_routed >= self.min_window_episodes:
            threshold = max(threshold, self.moving_mean_return)
        return threshold

    def routing_stats(self) -> dict[str, float]:
        """Scalars for logging: threshold, D+ returns, sizes, episodes routed."""
        returns = self.positive.writer.returns()
        return {
            "threshold": self.threshold,
            "moving_mean_return": self.moving_mean_return,
            "positive_min_return": min(returns) if returns else math.nan,
            "positive_mean_return": math.fsum(returns) / len(returns) if returns else math.nan,
            "positive_max_return": max(returns) if returns else math.nan,
            "positive_size": float(len(self.positive)),
            "negative_size": float(len(self.negative)),
            "episodes_routed": float(self._episodes_routed),
        }

    # ---------------------------------------------------------- writing
    def extend(self, tensordicts: TensorDictBase, *, update_priority: bool | None = None, route: bool = True):
        """Writes every transition to D and routes the episodes that finished.

        Returns D's write indices, as
        :meth:`TensorDictReplayBuffer.extend <torchrl.data.TensorDictReplayBuffer.extend>` does.

        Keyword Args:
            update_priority (bool, optional): as in TorchRL's ``extend``.
            route (bool): ``False`` writes the transitions to D alone, as TorchRL's ``extend``
                writes them (flattened for a storage with ``ndim=1``): nothing reaches D+ or D-,
                and the return window, the episodes routed and the unfinished episodes stay as
                they are; the reward and done entries are not read. For refilling D after D+,
                D- and the routing state were restored without it. Defaults to ``True``.

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl.data import LazyTensorStorage
            >>> from torchrl_pmic import DualProgressiveReplayBuffer
            >>> rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(100), reward_key="r", done_key="d")
            >>> batch = TensorDict({"r": torch.ones(10), "d": torch.arange(10) % 5 == 4}, [10])
            >>> _ = rb.extend(batch, route=False)
            >>> len(rb), len(rb.positive) + len(rb.negative), rb.routing_stats()["episodes_routed"]
            (10, 0, 0.0)
        """
        if not isinstance(tensordicts, TensorDictBase):
            raise TypeError(f"{type(self).__name__}.extend takes a TensorDict, got {type(tensordicts).__name__}.")
        batch = tensordicts
        if batch.batch_dims == 0:
            raise ValueError(
                "DualProgressiveReplayBuffer.extend needs a batched tensordict ([envs, T] or [N]), got batch_size=[]."
            )
        if batch.batch_size.numel() == 0:
            return torch.zeros(0, dtype=torch.long)
        if not route:
            flat = batch.reshape(-1) if batch.batch_dims >= 2 else batch
            return super().extend(self._as_stored(batch, flat).copy(), update_priority=update_priority)
        flat, spans = stream_spans(batch, traj_key=self.traj_key, env_shape=self._stream_shape)
        if batch.batch_dims >= 2:
            self._stream_shape = batch.shape[:-1]
        done = self._read(flat, self.done_key, "done").reshape(len(flat), -1).any(-1)
        team = self._team_reward(flat)
        plan = self._assembler.plan(self._estimator_view(flat), spans, done, team)
        too_long = [u.length for u in plan.units if u.length > self.positive.writer.capacity]
        if too_long:
            raise ValueError(
                f"An episode of {too_long[0]} transitions cannot fit in the positive buffer "
                f"(positive_capacity={self.positive.writer.capacity}): raise "
                "positive_capacity or set segment_length."
            )
        index = super().extend(self._as_stored(batch, flat).copy(), update_priority=update_priority)
        self._route(plan)
        self._assembler.commit(plan)
        return index

    def add(self, data: TensorDictBase) -> int:
        """Writes one transition to D and routes it, as :meth:`extend` routes a flat batch of one.

        Successive calls are one environment's steps in time order (or, where ``data`` carries
        ``traj_key``, the steps of its trajectory): an episode is routed when its done step arrives.
        Returns D's write index.
        """
        if not isinstance(data, TensorDictBase):
            raise TypeError(f"{type(self).__name__}.add takes a TensorDict, got {type(data).__name__}.")
        if data.batch_dims != 0:
            raise ValueError(
                f"{type(self).__name__}.add takes one transition (batch_size=[]), got "
                f"batch_size={tuple(data.batch_size)}: pass batches to extend."
            )
        if getattr(self.storage, "ndim", 1) != 1:
            raise ValueError(
                f"{type(self).__name__}.add writes one transition, which a storage with "
                f"ndim={self.storage.ndim} cannot hold: pass [envs, T] batches to extend."
            )
        return int(self.extend(data.unsqueeze(0)).reshape(-1)[0])

    def empty(self, empty_write_count: bool = True) -> None:
        """Empties D, D+ and D-, and forgets the return window, the episodes routed and the
        unfinished episodes: the buffer is as new, except for its transforms."""
        super().empty(empty_write_count=empty_write_count)
        self.positive.empty(empty_write_count=empty_write_count)
        self.negative.empty(empty_write_count=empty_write_count)
        self._assembler = EpisodeAssembler(self.segment_length)
        self._returns.clear()
        self._returns_sum = 0.0
        self._episodes_routed = 0
        self._stream_shape = None

    def _as_stored(self, batch: TensorDictBase, flat: TensorDictBase) -> TensorDictBase:
        """What D's storage takes: the flat transitions, or the [envs, T] batch for a 2-dim storage."""
        ndim = getattr(self.storage, "ndim", 1)
        if ndim == 1:
            return flat
        if batch.batch_dims != ndim:
            raise ValueError(
                f"D's storage has ndim={ndim}, so {type(self).__name__}.extend takes [envs, T] batches, "
                f"got batch_size={tuple(batch.batch_size)}."
            )
        return batch

    def _estimator_view(self, flat: TensorDictBase) -> TensorDictBase:
        """The entries that D+ and D- keep."""
        if self.estimator_keys is None:
            return flat
        missing = [key for key in self.estimator_keys if key not in flat.keys(True)]
        if missing:
            raise missing_entry_error(flat, missing, "the entries D+ and D- keep (estimator_keys)")
        return flat.select(*self.estimator_keys)

    def _read(self, td: TensorDictBase, key: NestedKey, what: str) -> torch.Tensor:
        return read_entry(
            td,
            key,
            f"the {what} entry DualProgressiveReplayBuffer routes episodes by",
            hint=f"Set {what}_key=... to the right entry.",
        )

    def _team_reward(self, flat: TensorDictBase) -> torch.Tensor:
        reward = self._read(flat, self.reward_key, "reward")
        # "mean" and "sum" reduce in float32 whatever the reward's dtype, as routing always has
        team = team_reward(reward, batch_dims=1, reduction=self.reward_reduction, dtype=torch.float32)
        bad = ~torch.isfinite(team)
        if bad.any():
            raise ValueError(
                f"Non-finite reward at {self.reward_key!r} in {int(bad.sum())} of {len(flat)} "
                f"transitions (first at flat index {int(bad.nonzero()[0])}): refusing the whole "
                "batch so that it reaches neither D nor D+/D-."
            )
        return team

    def _route(self, plan: RoutingPlan) -> None:
        negatives = []
        writer = self.positive.writer
        for unit in plan.units:
            ret = unit.episode_return
            if self._clears_threshold(ret) and writer.has_room_for(unit.length, ret):
                data = plan.gather([unit])
                self.positive.extend(data.set(self.return_key, torch.full((unit.length,), ret)))
            else:
                negatives.append(unit)
            self._record_return(ret)
        if negatives:
            data = plan.gather(negatives)
            returns = torch.tensor([u.episode_return for u in negatives])
            lengths = torch.tensor([u.length for u in negatives])
            data.set(self.return_key, returns.repeat_interleave(lengths))
            # FIFO: anything beyond the capacity would be overwritten within this write.
            self.negative.extend(data[-self.negative.storage.max_size :])

    def _clears_threshold(self, episode_return: float) -> bool:
        if self.positive_ties == "replace_oldest":
            return episode_return >= self.threshold
        return episode_return > self.threshold

    def _record_return(self, episode_return: float) -> None:
        if len(self._returns) == self._returns.maxlen:
            self._returns_sum -= self._returns[0]
        self._returns.append(episode_return)
        self._returns_sum += episode_return
        self._episodes_routed += 1

    # ---------------------------------------------------------- checkpointing
    def _routing_state(self) -> dict[str, Any]:
        return {
            "returns": torch.tensor(list(self._returns), dtype=torch.float64),
            "returns_sum": self._returns_sum,
            "episodes_routed": self._episodes_routed,
            "stream_shape": None if self._stream_shape is None else list(self._stream_shape),
            "assembler": self._assembler.state_dict(),
        }

    def _load_routing_state(self, state: dict[str, Any]) -> None:
        self._returns.clear()
        self._returns.extend(state["returns"].tolist())
        self._returns_sum = float(state["returns_sum"])
        self._episodes_routed = int(state["episodes_routed"])
        shape = state["stream_shape"]
        self._stream_shape = None if shape is None else torch.Size(shape)
        self._assembler.load_state_dict(state["assembler"])

    def state_dict(self) -> dict[str, Any]:
        """D's state plus D+, D-, the return window and the unfinished episodes."""
        state = super().state_dict()
        state["positive"] = self.positive.state_dict()
        state["negative"] = self.negative.state_dict()
        state["routing"] = self._routing_state()
        return state

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        super().load_state_dict(state_dict)
        self.positive.load_state_dict(state_dict["positive"])
        self.negative.load_state_dict(state_dict["negative"])
        self._load_routing_state(state_dict["routing"])

    def dumps(self, path) -> None:
        """Saves D, D+, D- and the routing state under ``path``, at any moment after D's first write.

        What the folder holds: D as :meth:`ReplayBuffer.dumps <torchrl.data.ReplayBuffer.dumps>`
        writes it (storage, sampler, writer and, in ``transform.t``, the ``state_dict`` of D's
        transforms: with a :class:`~torchrl_pmic.PMICRewardTransform` appended, MINE's and CLUB's
        weights and the running scales), D+ and D- in ``positive/`` and ``negative/`` (a side
        buffer that has received nothing is recorded as empty: TorchRL cannot dump a storage
        that was never written), and ``routing.pt``: the return window, the episodes routed
        and the unfinished episodes. An empty D raises, as TorchRL's buffers do.
        """
        path = Path(path)
        super().dumps(path)
        never_written = []
        for name, side in (("positive", self.positive), ("negative", self.negative)):
            if getattr(side.storage, "initialized", True):
                side.dumps(path / name)
            else:
                never_written.append(name)
        torch.save({**self._routing_state(), "never_written": never_written}, path / "routing.pt")

    def loads(self, path) -> None:
        """Restores what :meth:`dumps` saved under ``path``: D, D+, D-, the routing state, and the
        state of D's transforms.

        The buffer must be built as the saved one was, with the same transforms: TorchRL's
        ``loads`` loads ``transform.t`` into them, so a buffer without the saved
        :class:`~torchrl_pmic.PMICRewardTransform` fails ("Unexpected key(s) ...
        transforms.0.mine..."), and one with it has the estimators' weights (the modules the
        transform shares with the losses training them) overwritten by the saved ones.
        """
        path = Path(path)
        super().loads(path)
        routing = torch.load(path / "routing.pt", weights_only=True)
        never_written = routing.get("never_written", [])
        for name, side in (("positive", self.positive), ("negative", self.negative)):
            if name in never_written:
                side.empty()
            else:
                side.loads(path / name)
        self._load_routing_state(routing)


def _pmic_transforms(transform: Transform) -> Iterator[PMICRewardTransform]:
    """Every :class:`~torchrl_pmic.PMICRewardTransform` in a chain of transforms, nested Composes included."""
    if isinstance(transform, PMICRewardTransform):
        yield transform
    elif isinstance(transform, Compose):
        for inner in transform.transforms:
            yield from _pmic_transforms(inner)
