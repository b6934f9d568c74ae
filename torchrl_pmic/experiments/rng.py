"""Every RNG state a training loop draws from, captured and restored (VMAS's own included)."""

from __future__ import annotations

import random
import sys
from contextlib import contextmanager

import torch

__all__ = ["capture_rng", "isolated_rng", "restore_rng"]


def _numpy_state(state) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, torch.from_numpy(keys.astype("int64")), int(pos), int(has_gauss), float(cached)]


def _numpy_tuple(state: list) -> tuple:
    import numpy as np

    name, keys, pos, has_gauss, cached = state
    return (name, keys.numpy().astype(np.uint32), pos, has_gauss, cached)


def _python_state(state) -> list:
    return [state[0], list(state[1]), state[2]]


def _python_tuple(state: list) -> tuple:
    return (state[0], tuple(state[1]), state[2])


def _vmas_rng():
    """VMAS keeps its own (class-level, shared by every VMAS env) torch/numpy/python RNG states."""
    module = sys.modules.get("vmas.simulator.environment.environment")
    return None if module is None else module.Environment.vmas_random_state


def capture_rng() -> dict:
    """Every RNG state the training loop draws from: torch, numpy, Python, and VMAS's own.

    Returned as tensors, numbers and lists only, so that it loads with
    ``torch.load(weights_only=True)``.
    """
    import numpy as np

    state = {
        "torch": torch.get_rng_state(),
        "numpy": _numpy_state(np.random.get_state()),
        "python": _python_state(random.getstate()),
    }
    vmas = _vmas_rng()
    if vmas is not None:
        state["vmas"] = [vmas[0].clone(), _numpy_state(vmas[1]), _python_state(vmas[2])]
    return state


def restore_rng(state: dict) -> None:
    """Puts back what :func:`capture_rng` captured."""
    import numpy as np

    torch.set_rng_state(state["torch"])
    np.random.set_state(_numpy_tuple(state["numpy"]))
    random.setstate(_python_tuple(state["python"]))
    vmas = _vmas_rng()
    if vmas is not None and "vmas" in state:
        torch_state, numpy_state, python_state = state["vmas"]
        vmas[0] = torch_state.clone()
        vmas[1] = _numpy_tuple(numpy_state)
        vmas[2] = _python_tuple(python_state)


@contextmanager
def isolated_rng():
    """Runs the block and then restores every RNG state, as if it had drawn nothing."""
    state = capture_rng()
    try:
        yield
    finally:
        restore_rng(state)
