"""Cutting collector batches into finished episodes (or fixed-length segments).

A collector hands out ``[envs, T]`` batches whose episodes start in one batch and
end in a later one. :class:`EpisodeAssembler` keeps the unfinished tail of each
environment's episode between calls and returns every unit (episode, or
segment of ``segment_length`` steps) that finished, with its return.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable, NamedTuple

import torch
from tensordict import TensorDict, TensorDictBase


class Unit(NamedTuple):
    """A finished episode or segment: its transitions (flat ``[L]``) and its return."""

    data: TensorDictBase
    episode_return: float


@dataclass
class _Pending:
    pieces: list[TensorDictBase] = field(default_factory=list)
    length: int = 0
    reward_sum: float = 0.0


class Span(NamedTuple):
    """A run ``[start, stop)`` of a flat batch holding one stream's steps in time order."""

    stream: Hashable
    start: int
    stop: int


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
        >>> [(len(u.data), u.episode_return) for u in asm.split(batch, [Span(0, 0, 4)], done, torch.ones(4))]
        [(2, 2.0)]
        >>> asm.pending_lengths()  # two steps wait for the episode's end
        {0: 2}
    """

    def __init__(self, segment_length: int | None = None) -> None:
        if segment_length is not None and (
            not isinstance(segment_length, int) or segment_length < 1
        ):
            raise ValueError(
                f"segment_length must be a positive int or None, got {segment_length!r}."
            )
        self.segment_length = segment_length
        self._pending: dict[Hashable, _Pending] = {}

    def pending_lengths(self) -> dict[Hashable, int]:
        """Steps held per stream, waiting for their episode (or segment) to end."""
        return {stream: p.length for stream, p in self._pending.items()}

    def split(
        self,
        flat: TensorDictBase,
        spans: list[Span],
        done: torch.Tensor,
        team_reward: torch.Tensor,
    ) -> list[Unit]:
        """Returns the units that finished in ``flat``, in the order of their last step.

        The unfinished tails are kept for the next call. ``done`` and
        ``team_reward`` are flat ``[N]`` tensors aligned with ``flat``.
        """
        units, pending = self.plan(flat, spans, done, team_reward)
        self.commit(pending)
        return units

    def plan(self, flat, spans, done, team_reward):
        """Like :meth:`split` but changes nothing: returns ``(units, new_pending)``.

        Pass ``new_pending`` to :meth:`commit` once the units were handled, so that
        an error raised in between leaves the assembler as it was.
        """
        done_at = done.nonzero().squeeze(-1).tolist()
        cumulative = torch.cat(
            [torch.zeros(1, dtype=torch.float64), team_reward.to(torch.float64).cumsum(0)]
        ).tolist()
        seg = self.segment_length
        pending = dict(self._pending)
        finished = []  # (local end step, span order, Unit)
        cursor = 0
        for order, (stream, start, stop) in enumerate(spans):
            while cursor < len(done_at) and done_at[cursor] < start:
                cursor += 1
            held = pending.pop(stream, _Pending())
            pos = start
            while pos < stop:
                while cursor < len(done_at) and done_at[cursor] < pos:
                    cursor += 1
                end = done_at[cursor] if cursor < len(done_at) and done_at[cursor] < stop else None
                last = stop - 1 if end is None else end
                if seg is not None and held.length + (last - pos + 1) >= seg:
                    last = pos + seg - held.length - 1
                    end = last
                reward_sum = held.reward_sum + cumulative[last + 1] - cumulative[pos]
                piece = flat[pos : last + 1]
                if end is None:
                    held = _Pending(held.pieces + [piece.clone()], held.length + len(piece), reward_sum)
                else:
                    pieces = held.pieces + [piece]
                    data = pieces[0] if len(pieces) == 1 else torch.cat(pieces)
                    finished.append((last - start, order, Unit(data, reward_sum)))
                    held = _Pending()
                pos = last + 1
            if held.length:
                pending[stream] = held
        finished.sort(key=lambda item: item[:2])
        return [unit for *_, unit in finished], pending

    def commit(self, pending: dict[Hashable, _Pending]) -> None:
        self._pending = pending

    # ---------------------------------------------------------- checkpointing
    def state_dict(self) -> dict:
        return {
            "streams": list(self._pending),
            # plain nested dicts of tensors, so that torch.load(weights_only=True) reads them
            "pieces": [torch.cat(p.pieces).to_dict() for p in self._pending.values()],
            "lengths": [p.length for p in self._pending.values()],
            "reward_sums": [p.reward_sum for p in self._pending.values()],
        }

    def load_state_dict(self, state_dict: dict) -> None:
        self._pending = {
            stream: _Pending([TensorDict(data, batch_size=[length])], length, float(reward_sum))
            for stream, data, length, reward_sum in zip(
                state_dict["streams"],
                state_dict["pieces"],
                state_dict["lengths"],
                state_dict["reward_sums"],
            )
        }
