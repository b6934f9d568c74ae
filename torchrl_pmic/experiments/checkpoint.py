"""Atomic checkpoints of a run's state and its replay buffers, and loading them safely.

A checkpoint folder ``frames_<frames>/`` holds ``state.pt`` (the run's state), ``replay/``
(the buffers as ``ReplayBuffer.dumps`` writes them) and ``replay_compact.pt``: every buffer
state except the main replay D's own storage, writer and sampler (D+ and D-, the return
window, the transforms). A folder without ``replay/`` is a *compact* checkpoint: it loads
with D left empty (:func:`load_checkpoint` says so), for the run to refill.
"""

from __future__ import annotations

import os
import pickle
import shutil
from pathlib import Path

import torch

__all__ = [
    "COMPACT_REPLAY",
    "compact_replay_state",
    "compact_storage_checkpoints",
    "latest_checkpoint",
    "load_checkpoint",
    "load_compact_replay_state",
    "read_state",
    "run_folder",
    "save_checkpoint",
]

CHECKPOINT_PREFIX = "frames_"
#: the buffers' state without D's own storage, in every checkpoint folder
COMPACT_REPLAY = "replay_compact.pt"
#: the entries of ``ReplayBuffer.state_dict()`` that belong to D itself (its data and where it writes next)
MAIN_REPLAY_ENTRIES = ("_storage", "_writer", "_sampler", "_prefetch_state")


def save_checkpoint(directory: Path, frames: int, state: dict, buffer, *, keep: int = 2) -> Path:
    """Writes ``state`` (tensors, numbers, lists, dicts) and ``buffer`` atomically.

    Everything goes to a temporary folder first, then one rename makes it
    ``<directory>/frames_<frames>``; the ``latest`` pointer is replaced by a
    rename too. A run killed while saving leaves the previous checkpoint intact.
    Only the newest ``keep`` checkpoints are kept.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    final = directory / f"{CHECKPOINT_PREFIX}{frames:012d}"
    tmp = directory / f".tmp-{final.name}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    torch.save(state, tmp / "state.pt")
    buffer.dumps(tmp / "replay")
    torch.save(compact_replay_state(buffer), tmp / COMPACT_REPLAY)
    _fsync_tree(tmp)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    pointer = directory / ".latest.tmp"
    pointer.write_text(final.name)
    os.replace(pointer, directory / "latest")
    for old in sorted(directory.glob(f"{CHECKPOINT_PREFIX}*"))[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def compact_replay_state(buffer) -> dict:
    """``buffer.state_dict()`` without D's own storage, writer and sampler.

    What stays: D+ and D-, the routing state (return window, episodes routed) of a
    :class:`~torchrl_pmic.DualProgressiveReplayBuffer`, and the transforms' state (PMIC's
    reward transform with its estimators and running scales). No tensor is copied.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(10))
        >>> _ = rb.extend(TensorDict({"x": torch.zeros(4)}, [4]))
        >>> sorted(compact_replay_state(rb))
        ['_batch_size', '_consume_after_n_samples', '_rng', '_transforms']
    """
    return {key: value for key, value in buffer.state_dict().items() if key not in MAIN_REPLAY_ENTRIES}


def load_compact_replay_state(buffer, state: dict) -> None:
    """Loads what :func:`compact_replay_state` gave into ``buffer``, whose D stays as it is (empty when new).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage
        >>> from torchrl_pmic import DualProgressiveReplayBuffer
        >>> def make():
        ...     return DualProgressiveReplayBuffer(storage=LazyTensorStorage(100), positive_capacity=10,
        ...                                        negative_capacity=10, reward_key="r", done_key="d")
        >>> rb, fresh = make(), make()
        >>> _ = rb.extend(TensorDict({"r": torch.ones(10), "d": torch.arange(10) % 5 == 4}, [10]))
        >>> load_compact_replay_state(fresh, compact_replay_state(rb))
        >>> len(fresh), len(fresh.positive) + len(fresh.negative), fresh.routing_stats()["episodes_routed"]
        (0, 10, 2.0)
    """
    full = buffer.state_dict()
    full.update(state)
    buffer.load_state_dict(full)


def compact_storage_checkpoints(buffer) -> None:
    """Makes ``buffer.dumps`` write only the filled part of its storage.

    TorchRL's storage checkpointer writes the whole capacity (a 1e6-transition
    replay is about 0.45 GB however little of it is filled); these hooks cut it to
    ``len(storage)`` on save and write it back into the storage on load.

    A load into a storage not yet initialised (a fresh run resuming) initialises it
    first and fills it in place, so it holds D's capacity once: padding a copy to
    full capacity and letting TorchRL allocate the storage beside it held it twice
    (12 GB at once for Predator-Prey 12's 1e6-transition D, enough to be OOM-killed).

    Examples:
        >>> import tempfile
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> rb, fresh = (TensorDictReplayBuffer(storage=LazyTensorStorage(1000)) for _ in range(2))
        >>> compact_storage_checkpoints(rb); compact_storage_checkpoints(fresh)
        >>> _ = rb.extend(TensorDict({"x": torch.arange(5.0)}, [5]))
        >>> path = tempfile.mkdtemp()
        >>> rb.dumps(path); fresh.loads(path)
        >>> len(fresh), fresh.storage[:5]["x"].tolist()
        (5, [0.0, 1.0, 2.0, 3.0, 4.0])
    """
    storage = buffer.storage

    def save_hook(data, path=None):
        return data[: len(storage)]

    def load_hook(data, out=None):
        if data.shape[0] == storage.max_size:
            return data
        if out is None:
            out = _allocate(storage, data[0])  # TorchRL's copy into the storage is then a copy onto itself
        out[: data.shape[0]] = data
        return out

    buffer.register_save_hook(save_hook)
    buffer.register_load_hook(load_hook)


def _allocate(storage, item):
    """Allocates a storage not yet initialised for items like ``item``; returns the tensordict it holds.

    The one place the runner touches TorchRL internals of a storage: TorchRL has no public way to
    allocate a lazy storage (``_init``, which its first write calls) and reach the tensordict it
    allocated (``_storage``, which its own loads writes into).
    """
    storage._init(item)
    return storage._storage


def _fsync_tree(path: Path) -> None:
    for file in path.rglob("*"):
        if file.is_file():
            with open(file, "rb") as handle:
                os.fsync(handle.fileno())


def latest_checkpoint(path: str | Path) -> Path:
    """``path`` if it is a checkpoint, else the one its ``checkpoints/latest`` names.

    Raises:
        FileNotFoundError: one line: ``path`` does not exist, or holds no checkpoint.

    Examples:
        >>> import tempfile
        >>> latest_checkpoint("/no/such/run")
        Traceback (most recent call last):
        ...
        FileNotFoundError: resume='/no/such/run': no such folder
        >>> latest_checkpoint(tempfile.mkdtemp(prefix="empty-"))  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        FileNotFoundError: resume='.../empty-...' holds no checkpoint (no state.pt, no latest pointer).
    """
    path = Path(path)
    if (path / "state.pt").exists():
        return path
    for pointer in (path / "latest", path / "checkpoints" / "latest"):
        if pointer.exists():
            return pointer.parent / pointer.read_text().strip()
    if not path.exists():
        raise FileNotFoundError(f"resume={str(path)!r}: no such folder")
    raise FileNotFoundError(f"resume={str(path)!r} holds no checkpoint (no state.pt, no latest pointer).")


def run_folder(path: str | Path) -> Path | None:
    """The run directory that ``resume=path`` names, where the resumed run goes on; ``None`` if none.

    That is ``path`` itself when it holds ``checkpoints/latest``, its parent for a
    ``checkpoints/`` folder, and for one checkpoint ``<run>/checkpoints/frames_<N>/``
    the ``<run>`` it sits in. A checkpoint folder that sits in no run (a compact resume
    state exported elsewhere) names none: the run goes on in the directory it is started in.

    Args:
        path (str or Path): what ``resume=`` was given.

    Examples:
        >>> import tempfile
        >>> run = Path(tempfile.mkdtemp())
        >>> (run / "checkpoints" / "frames_000000000800").mkdir(parents=True)
        >>> _ = (run / "checkpoints" / "latest").write_text("frames_000000000800")
        >>> run_folder(run) == run_folder(run / "checkpoints") == run_folder(run / "checkpoints/frames_000000000800")
        True
        >>> run_folder(run) == run, run_folder(run / "elsewhere")
        (True, None)
    """
    path = Path(path)
    if (path / "checkpoints" / "latest").exists():
        return path
    if path.name == "checkpoints" and (path / "latest").exists():
        return path.parent
    if path.parent.name == "checkpoints" and path.name.startswith(CHECKPOINT_PREFIX) and path.is_dir():
        return path.parent.parent
    return None


def read_state(path: str | Path) -> dict:
    """The run state (``state.pt``) of the checkpoint ``resume=path`` names, without its buffers.

    Raises:
        FileNotFoundError: as :func:`latest_checkpoint`.
        RuntimeError: ``state.pt`` cannot be read (truncated, tampered); the message names it.
    """
    file = latest_checkpoint(path) / "state.pt"
    try:
        return torch.load(file, weights_only=True)
    except Exception as err:  # a truncated or tampered file
        raise RuntimeError(f"Cannot read checkpoint {file}: {err}") from err


class _PlainUnpickler(pickle.Unpickler):
    """Reads only plain data (None, numbers, strings, lists, dicts): no class, no function."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}")


def _check_pickles(directory: Path) -> None:
    # TorchRL's ReplayBuffer.loads unpickles <dir>/prefetch.pkl as it is; make sure it is plain data first.
    for file in directory.rglob("*.pkl"):
        try:
            with open(file, "rb") as handle:
                _PlainUnpickler(handle).load()
        except Exception as err:
            raise RuntimeError(f"Refusing checkpoint file {file}: it is not plain data ({err}).") from err


def load_checkpoint(path: str | Path, buffer) -> dict:
    """Loads a checkpoint written by :func:`save_checkpoint` into ``buffer``; returns its state.

    Nothing in it is unpickled as code: ``state.pt`` and ``replay_compact.pt`` load with
    ``torch.load(weights_only=True)``, and the pickle files TorchRL's buffers write
    are checked to hold plain data before the buffer reads them. A truncated or
    tampered file raises an error that names it.

    The returned state's ``"replay_restored"`` is ``"full"``, or ``"compact"`` for a
    folder without ``replay/``: then D+, D-, the routing state and the transforms are
    restored and D itself is left as it was.
    """
    path = latest_checkpoint(path)
    state = read_state(path)
    if not (path / "replay").is_dir():
        if not (path / COMPACT_REPLAY).exists():
            raise RuntimeError(f"Checkpoint {path} holds neither replay/ nor {COMPACT_REPLAY}: it is incomplete")
        try:
            load_compact_replay_state(buffer, torch.load(path / COMPACT_REPLAY, weights_only=True))
        except Exception as err:
            raise RuntimeError(f"Cannot read the compact replay state {path / COMPACT_REPLAY}: {err}") from err
        return {**state, "replay_restored": "compact"}
    _check_pickles(path / "replay")
    try:
        buffer.loads(path / "replay")
    except Exception as err:
        raise RuntimeError(f"Cannot read the replay buffers of checkpoint {path}: {err}") from err
    return {**state, "replay_restored": "full"}
