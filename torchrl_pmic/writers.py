"""A replay-buffer writer that keeps the highest-return episodes (PMIC's positive buffer)."""

from __future__ import annotations

import heapq
import json
from pathlib import Path
from typing import Any, Literal

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data.replay_buffers.writers import Writer

from torchrl_pmic.entries import read_entry


def _set_storage_length(storage, length: int) -> None:
    """Sets how many of ``storage``'s leading slots hold data, so that samplers draw only those.

    The one place the plugin writes a TorchRL storage internal. TorchRL has no public hook
    for a storage to shrink: ``Storage.set`` only ever raises its length, and ``_empty``
    drops everything. A writer that compacts after evictions (this one) needs the length
    set to the live transitions, which is TorchRL's private ``TensorStorage._len``.
    """
    storage._len = length


class TopReturnWriter(Writer):
    """Keeps the top episodes by return, with the capacity counted in transitions.

    Each call to ``extend`` writes **one episode** (or one segment), a flat
    tensordict of ``L`` transitions that carries its return at ``rank_key``
    (the same value on every transition). While the storage has room the
    episode is appended. When it is full, the lowest-return episodes are evicted
    until the new one fits, but only episodes whose return is strictly lower
    than the new one (with ``ties="replace_oldest"``, also those of the same
    return, oldest first, once every lower one is out): if that frees too
    little room, nothing changes and the episode is rejected: nothing is
    written and every index returned is ``-1``, as
    :class:`~torchrl.data.TensorDictMaxValueWriter` does. The lowest return held
    therefore never decreases once the storage is full.

    Occupied slots are kept compact (``0 .. len(storage) - 1``): evicting an
    episode moves the last transitions into the hole, so the stock
    :class:`~torchrl.data.RandomSampler` samples only live transitions.
    Routing one episode costs ``O(log K)`` heap operations plus ``O(L)`` copies;
    nothing is re-sorted.

    Args:
        rank_key (NestedKey): the entry holding the episode return.
            Defaults to ``"episode_return"``.
        ties (str): what a full storage does with an episode whose return equals
            the lowest it holds (or, more generally, one that only episodes of
            its own return could make room for): ``"keep_oldest"`` (default, the
            paper's and the authors' rule) rejects it, so the episodes held stay;
            ``"replace_oldest"`` (a departure from the paper) evicts the oldest
            episodes of that return until it fits, so that a storage whose
            episodes all tie keeps the latest ones.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> from torchrl_pmic.writers import TopReturnWriter
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(4), writer=TopReturnWriter())
        >>> def episode(ret, length=2):
        ...     return TensorDict({"obs": torch.full((length, 1), ret),
        ...                        "episode_return": torch.full((length,), ret)}, [length])
        >>> for ret in (1.0, 3.0, 2.0):
        ...     _ = rb.extend(episode(ret))
        >>> sorted(rb.writer.returns())
        [2.0, 3.0]
        >>> rb.extend(episode(0.5))  # not better than the worst kept: rejected
        tensor([-1, -1])
        >>> rb.extend(episode(2.0))  # a tie with the worst kept: rejected too
        tensor([-1, -1])
        >>> latest = TensorDictReplayBuffer(storage=LazyTensorStorage(4), writer=TopReturnWriter(ties="replace_oldest"))
        >>> for tag in (1.0, 2.0, 3.0):  # three episodes of return 2.0: the third replaces the first
        ...     _ = latest.extend(episode(2.0).set("obs", torch.full((2, 1), tag)))
        >>> latest.storage[:4]["obs"].squeeze(-1).tolist()
        [2.0, 2.0, 3.0, 3.0]
    """

    TIES = ("keep_oldest", "replace_oldest")

    def __init__(
        self, rank_key: NestedKey = "episode_return", *, ties: Literal["keep_oldest", "replace_oldest"] = "keep_oldest"
    ) -> None:
        super().__init__()
        if ties not in self.TIES:
            raise ValueError(f"ties must be 'keep_oldest' or 'replace_oldest', got {ties!r}.")
        self.rank_key = rank_key
        self.ties = ties
        self._empty()

    # ------------------------------------------------------------------ state
    def _empty(self, empty_write_count: bool = True) -> None:
        self._heap: list[tuple[float, int, int]] = []  # (return, episode id, length)
        self._next_id = 0
        self._size = 0
        # the episode id of every storage slot (-1: free); sized when a storage is registered
        self._slot_owner = torch.full((0,), -1, dtype=torch.long)
        if self._storage is not None:
            self._slot_owner = torch.full((self._storage.max_size,), -1, dtype=torch.long)
            _set_storage_length(self._storage, 0)

    def register_storage(self, storage) -> None:
        if storage.ndim != 1:
            raise ValueError(f"TopReturnWriter needs a one-dimensional storage, got ndim={storage.ndim}.")
        super().register_storage(storage)
        self._slot_owner = torch.full((storage.max_size,), -1, dtype=torch.long)

    @property
    def capacity(self) -> int:
        return self._storage.max_size

    def __len__(self) -> int:
        return self._size

    def returns(self) -> list[float]:
        """The returns of the episodes held, in no particular order."""
        return [entry[0] for entry in self._heap]

    def min_return(self) -> float:
        """The lowest return held (``-inf`` when empty)."""
        return self._heap[0][0] if self._heap else float("-inf")

    # ---------------------------------------------------------------- writing
    def add(self, data: TensorDictBase) -> torch.Tensor:
        return self.extend(data.unsqueeze(0))

    def extend(self, data: TensorDictBase) -> torch.Tensor:
        if data.batch_dims != 1:
            raise ValueError(
                f"TopReturnWriter.extend takes one episode as a flat tensordict [L], "
                f"got batch_size={tuple(data.batch_size)}."
            )
        length = data.shape[0]
        rank = read_entry(
            data,
            self.rank_key,
            "the episode return TopReturnWriter ranks episodes by",
            hint="Set rank_key=... to the right entry.",
        )
        episode_return = float(rank.reshape(-1)[0])
        if length > self.capacity:
            raise ValueError(
                f"An episode of {length} transitions cannot fit in a positive buffer of "
                f"{self.capacity} transitions: raise positive_capacity or set segment_length."
            )
        evicted = self._pop_for_room(length, episode_return)
        if evicted is None:
            return torch.full((length,), -1, dtype=torch.long)
        if evicted:
            self._compact([episode_id for _, episode_id, _ in evicted])
        slots = torch.arange(self._size, self._size + length)
        self._storage.set(slots, data)
        episode_id = self._next_id
        self._next_id += 1
        self._slot_owner[slots] = episode_id
        heapq.heappush(self._heap, (episode_return, episode_id, length))
        self._size += length
        _set_storage_length(self._storage, self._size)
        return slots

    def has_room_for(self, length: int, episode_return: float) -> bool:
        """Whether an episode of this length and return would be kept (changes nothing)."""
        popped = self._pop_for_room(length, episode_return)
        for entry in popped or ():
            heapq.heappush(self._heap, entry)
        return popped is not None

    def _pop_for_room(self, length: int, episode_return: float):
        """Pops the lowest episodes until ``length`` slots are free.

        Only episodes with a strictly lower return are popped, and with
        ``ties="replace_oldest"`` those of the same return after them (the heap orders
        equal returns by episode id: the oldest first). Returns the popped heap
        entries, or ``None`` (with the heap as it was) if room can't be made.
        """
        free = self.capacity - self._size
        popped = []
        replace_ties = self.ties == "replace_oldest"
        while (
            free < length
            and self._heap
            and (self._heap[0][0] < episode_return or (replace_ties and self._heap[0][0] == episode_return))
        ):
            entry = heapq.heappop(self._heap)
            popped.append(entry)
            free += entry[2]
        if free < length:
            for entry in popped:
                heapq.heappush(self._heap, entry)
            return None
        return popped

    def _compact(self, evicted_ids: list[int]) -> None:
        n = self._size
        owner = self._slot_owner
        removed = torch.isin(owner[:n], torch.tensor(evicted_ids))
        new_size = n - int(removed.sum())
        holes = removed[:new_size].nonzero().squeeze(-1)
        movers = (~removed[new_size:n]).nonzero().squeeze(-1) + new_size
        if holes.numel():
            self._storage.set(holes, self._storage.get(movers), set_cursor=False)
            owner[holes] = owner[movers]
        owner[new_size:n] = -1
        self._size = new_size

    # ---------------------------------------------------------- checkpointing
    def state_dict(self) -> dict[str, Any]:
        return {
            "heap": torch.tensor([[r, i, n] for r, i, n in self._heap], dtype=torch.float64).reshape(-1, 3),
            "next_id": self._next_id,
            "size": self._size,
            "slot_owner": self._slot_owner.clone(),
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        heap = [(float(r), int(i), int(n)) for r, i, n in state_dict["heap"].tolist()]
        heapq.heapify(heap)
        self._heap = heap
        self._next_id = int(state_dict["next_id"])
        self._size = int(state_dict["size"])
        self._slot_owner = state_dict["slot_owner"].clone()

    def dumps(self, path) -> None:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        state = self.state_dict()
        torch.save({"heap": state["heap"], "slot_owner": state["slot_owner"]}, path / "writer.pt")
        with open(path / "writer.json", "w") as file:
            json.dump({"next_id": state["next_id"], "size": state["size"]}, file)

    def loads(self, path) -> None:
        path = Path(path)
        tensors = torch.load(path / "writer.pt", weights_only=True)
        with open(path / "writer.json") as file:
            counters = json.load(file)
        self.load_state_dict({**tensors, **counters})

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(rank_key={self.rank_key!r}, episodes={len(self._heap)}, transitions={self._size}"
            + (f", ties={self.ties!r})" if self.ties != "keep_oldest" else ")")
        )
