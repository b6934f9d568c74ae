"""Atomic checkpoints of a run's state and its replay buffers, and loading them safely."""

from __future__ import annotations

import os
import pickle
import shutil
from pathlib import Path

import torch

__all__ = ["compact_storage_checkpoints", "latest_checkpoint", "load_checkpoint", "save_checkpoint"]

CHECKPOINT_PREFIX = "frames_"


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
    _fsync_tree(tmp)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    pointer = directory / ".latest.tmp"
    pointer.write_text(final.name)
    os.replace(pointer, directory / "latest")
    for old in sorted(directory.glob(f"{CHECKPOINT_PREFIX}*"))[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def compact_storage_checkpoints(buffer) -> None:
    """Makes ``buffer.dumps`` write only the filled part of its storage.

    TorchRL's storage checkpointer writes the whole capacity (a 1e6-transition
    replay is about 0.45 GB however little of it is filled); these hooks cut it to
    ``len(storage)`` on save and pad it back on load.
    """
    storage = buffer.storage

    def save_hook(data, path=None):
        return data[: len(storage)]

    def load_hook(data, out=None):
        capacity = storage.max_size
        if data.shape[0] == capacity:
            return data
        full = out if out is not None else data[0].expand(capacity).clone()
        full[: data.shape[0]] = data
        return full

    buffer.register_save_hook(save_hook)
    buffer.register_load_hook(load_hook)


def _fsync_tree(path: Path) -> None:
    for file in path.rglob("*"):
        if file.is_file():
            with open(file, "rb") as handle:
                os.fsync(handle.fileno())


def latest_checkpoint(path: str | Path) -> Path:
    """``path`` if it is a checkpoint, else the one its ``checkpoints/latest`` names."""
    path = Path(path)
    if (path / "state.pt").exists():
        return path
    for pointer in (path / "latest", path / "checkpoints" / "latest"):
        if pointer.exists():
            return pointer.parent / pointer.read_text().strip()
    raise FileNotFoundError(f"resume={str(path)!r} holds no checkpoint (no state.pt, no latest pointer).")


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

    Nothing in it is unpickled as code: ``state.pt`` loads with
    ``torch.load(weights_only=True)``, and the pickle files TorchRL's buffers write
    are checked to hold plain data before the buffer reads them. A truncated or
    tampered file raises an error that names it.
    """
    path = latest_checkpoint(path)
    try:
        state = torch.load(path / "state.pt", weights_only=True)
    except Exception as err:  # a truncated or tampered file
        raise RuntimeError(f"Cannot read checkpoint {path / 'state.pt'}: {err}") from err
    _check_pickles(path / "replay")
    try:
        buffer.loads(path / "replay")
    except Exception as err:
        raise RuntimeError(f"Cannot read the replay buffers of checkpoint {path}: {err}") from err
    return state
