"""Cutting collector batches into finished episodes (or fixed-length segments).

A collector hands out ``[envs, T]`` batches whose episodes start in one batch and
end in a later one. :class:`EpisodeAssembler` keeps the unfinished tail of each
environment's episode between calls and tells which units (episodes, or segments
of ``segment_length`` steps) finished, with their returns. Units are index
ranges into one tensordict, so that routing many units costs a few gathers, not
one tensordict slice per unit. :func:`stream_spans` flattens a batch and says
which runs of it are which environment's (or trajectory's) steps.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import NamedTuple

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey


class Span(NamedTuple):
    """A run ``[start, stop)`` of a flat batch holding one stream's steps in time order."""

    stream: Hashable
    start: int
    stop: int


def stream_spans(
    batch: TensorDictBase,
    *,
    traj_key: NestedKey = ("collector", "traj_ids"),
    env_shape: torch.Size | None = None,
) -> tuple[TensorDictBase, list[Span]]:
    """Flattens ``batch`` to ``[N]`` and says which runs of it belong to which stream.

    A collector batch ``[*envs, T]`` gives one stream per environment, named by
    its flat index. A flat batch ``[N]`` is one stream ``"flat"`` in time order,
    unless it carries ``traj_key``, whose runs of equal ids are then the streams
    ``("traj", id)``.

    Args:
        batch (TensorDictBase): ``[*envs, T]`` or ``[N]``.

    Keyword Args:
        traj_key (NestedKey): trajectory ids that split a flat batch.
            Defaults to ``("collector", "traj_ids")``.
        env_shape (torch.Size, optional): the environment dims earlier batches
            had; a ``[*envs, T]`` batch with other ones is refused, since its
            streams would not continue theirs. ``None`` (default) accepts any.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> flat, spans = stream_spans(TensorDict({"r": torch.zeros(2, 3)}, [2, 3]))
        >>> flat.shape, spans
        (torch.Size([6]), [Span(stream=0, start=0, stop=3), Span(stream=1, start=3, stop=6)])
        >>> traj = torch.tensor([4, 4, 7])
        >>> stream_spans(TensorDict({"collector": {"traj_ids": traj}}, [3]))[1]
        [Span(stream=('traj', 4), start=0, stop=2), Span(stream=('traj', 7), start=2, stop=3)]
    """
    if batch.batch_dims >= 2:
        envs = batch.shape[:-1]
        if env_shape is not None and envs != env_shape:
            raise ValueError(
                f"Collector batches must keep their environment dims: the first batch "
                f"had {tuple(env_shape)}, this one has {tuple(envs)}."
            )
        T = batch.shape[-1]
        flat = batch.reshape(-1)
        return flat, [Span(s, s * T, (s + 1) * T) for s in range(envs.numel())]
    traj = batch.get(traj_key, None)
    if traj is None:
        return batch, [Span("flat", 0, batch.shape[0])]
    traj = traj.reshape(batch.shape[0], -1)[:, 0]
    change = torch.ones_like(traj, dtype=torch.bool)
    change[1:] = traj[1:] != traj[:-1]
    starts = change.nonzero().squeeze(-1).tolist() + [batch.shape[0]]
    ids = traj.tolist()
    return batch, [Span(("traj", ids[a]), a, b) for a, b in zip(starts[:-1], starts[1:])]


class RoutingUnit(NamedTuple):
    """A finished episode or segment, ready to route: index ranges into the plan's data, and its return."""

    ranges: tuple[tuple[int, int], ...]
    episode_return: float

    @property
    def length(self) -> int:
        return sum(stop - start for start, stop in self.ranges)


class _PendingSteps(NamedTuple):
    """A stream's steps whose episode (or segment) has not ended yet."""

    ranges: tuple[tuple[int, int], ...]  # into the data of the plan that made it
    reward_sum: float


class RoutingPlan(NamedTuple):
    """What :meth:`EpisodeAssembler.plan` found: ``data`` holds every step the units use."""

    data: TensorDictBase
    units: list[RoutingUnit]
    tails: TensorDictBase | None
    held: dict[Hashable, _PendingSteps]

    def gather(self, units: list[RoutingUnit]) -> TensorDictBase:
        """The transitions of ``units``, concatenated in order (one gather)."""
        return self.data[_index([r for unit in units for r in unit.ranges])]


def _index(ranges) -> torch.Tensor:
    return torch.cat([torch.arange(start, stop) for start, stop in ranges])


class EpisodeAssembler:
    """Stitches episodes across batches and cuts them where they end.

    Args:
        segment_length (int, optional): when set, a unit also ends after this
            many steps (the paper's 50-step sub-trajectories on MA-MuJoCo); the
            last segment of an episode may be shorter. ``None`` (default) cuts at
            episode ends only.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_pmic.episodes import EpisodeAssembler, Span
        >>> asm = EpisodeAssembler()
        >>> batch = TensorDict({"r": torch.ones(4)}, [4])
        >>> done = torch.tensor([False, True, False, False])
        >>> plan = asm.plan(batch, [Span(0, 0, 4)], done, torch.ones(4))
        >>> [(unit.length, unit.episode_return) for unit in plan.units]
        [(2, 2.0)]
        >>> asm.commit(plan)
        >>> asm.pending_lengths()  # two steps wait for the episode's end
        {0: 2}
    """

    def __init__(self, segment_length: int | None = None) -> None:
        if segment_length is not None and (not isinstance(segment_length, int) or segment_length < 1):
            raise ValueError(f"segment_length must be a positive int or None, got {segment_length!r}.")
        self.segment_length = segment_length
        self._tails: TensorDictBase | None = None  # every held step, concatenated
        self._held: dict[Hashable, _PendingSteps] = {}  # stream -> its ranges in _tails

    def pending_lengths(self) -> dict[Hashable, int]:
        """Steps held per stream, waiting for their episode (or segment) to end."""
        return {stream: sum(b - a for a, b in held.ranges) for stream, held in self._held.items()}

    def plan(
        self,
        flat: TensorDictBase,
        spans: list[Span],
        done: torch.Tensor,
        team_reward: torch.Tensor,
    ) -> RoutingPlan:
        """Finds the units that finish in ``flat``, in the order of their last step.

        Changes nothing: pass the plan to :meth:`commit` once its units were
        handled, so that an error raised in between leaves the assembler as it was.
        ``done`` and ``team_reward`` are flat ``[N]`` tensors aligned with ``flat``.
        """
        offset = 0 if self._tails is None else len(self._tails)
        data = flat if self._tails is None else torch.cat([self._tails, flat])
        done_at = done.nonzero().squeeze(-1).tolist()
        cumulative = torch.cat([torch.zeros(1, dtype=torch.float64), team_reward.to(torch.float64).cumsum(0)]).tolist()
        seg = self.segment_length
        still_held = dict(self._held)
        held_next: dict[Hashable, _PendingSteps] = {}
        finished = []  # (local end step, span order, RoutingUnit)
        cursor = 0
        for order, (stream, start, stop) in enumerate(spans):
            held = still_held.pop(stream, _PendingSteps((), 0.0))
            held_length = sum(b - a for a, b in held.ranges)
            pos = start
            while pos < stop:
                while cursor < len(done_at) and done_at[cursor] < pos:
                    cursor += 1
                ends = cursor < len(done_at) and done_at[cursor] < stop
                last = done_at[cursor] if ends else stop - 1
                if seg is not None and held_length + (last - pos + 1) >= seg:
                    last, ends = pos + seg - held_length - 1, True
                reward_sum = held.reward_sum + cumulative[last + 1] - cumulative[pos]
                ranges = held.ranges + ((offset + pos, offset + last + 1),)
                if ends:
                    finished.append((last - start, order, RoutingUnit(ranges, reward_sum)))
                    held, held_length = _PendingSteps((), 0.0), 0
                else:
                    held, held_length = _PendingSteps(ranges, reward_sum), held_length + last + 1 - pos
                pos = last + 1
            if held.ranges:
                held_next[stream] = held
        held_next.update(still_held)  # streams absent from this batch keep waiting
        finished.sort(key=lambda item: item[:2])
        tails, held_next = self._pack(data, held_next)
        return RoutingPlan(data, [unit for *_, unit in finished], tails, held_next)

    @staticmethod
    def _pack(data: TensorDictBase, held: dict) -> tuple[TensorDictBase | None, dict]:
        """Copies every held step into one tensordict (one gather) and re-points the ranges."""
        if not held:
            return None, {}
        tails = data[_index([r for h in held.values() for r in h.ranges])]
        packed, offset = {}, 0
        for stream, h in held.items():
            length = sum(b - a for a, b in h.ranges)
            packed[stream] = _PendingSteps(((offset, offset + length),), h.reward_sum)
            offset += length
        return tails, packed

    def commit(self, plan: RoutingPlan) -> None:
        self._tails, self._held = plan.tails, plan.held

    # ---------------------------------------------------------- checkpointing
    def state_dict(self) -> dict:
        # plain nested dicts of tensors, so that torch.load(weights_only=True) reads them
        return {
            "tails": None if self._tails is None else self._tails.to_dict(),
            "tails_length": 0 if self._tails is None else len(self._tails),
            "streams": list(self._held),
            "ranges": [list(h.ranges[0]) for h in self._held.values()],
            "reward_sums": [h.reward_sum for h in self._held.values()],
        }

    def load_state_dict(self, state_dict: dict) -> None:
        tails = state_dict["tails"]
        self._tails = None if tails is None else TensorDict(tails, batch_size=[state_dict["tails_length"]])
        self._held = {
            stream: _PendingSteps((tuple(r),), float(s))
            for stream, r, s in zip(state_dict["streams"], state_dict["ranges"], state_dict["reward_sums"])
        }
