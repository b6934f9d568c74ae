"""Annealing TorchRL's exploration modules, without their per-frame Python loop."""

from __future__ import annotations

import torch

__all__ = ["anneal_noise"]


@torch.no_grad()
def anneal_noise(module, frames: int) -> None:
    """``module.step(frames)`` of an ``AdditiveGaussianModule`` or ``EGreedyModule``, in one tensor operation.

    TorchRL's ``step`` loops in Python once per frame; the linear schedule it walks is
    computed here directly, in one operation per batch.
    """
    name = "sigma" if hasattr(module, "sigma_init") else "eps"
    start, end, value = (getattr(module, f"{name}{suffix}") for suffix in ("_init", "_end", ""))
    decrement = frames * (start - end) / module.annealing_num_steps
    value.copy_(torch.maximum(torch.as_tensor(end, dtype=value.dtype), value - decrement))
