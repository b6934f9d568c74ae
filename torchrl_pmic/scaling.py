"""A running root-mean-square, for the weights of ``PMICRewardTransform(weights=...)`` (a departure from the paper)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["RunningRMS"]


class RunningRMS(nn.Module):
    """The root-mean-square of the values seen so far, as a bias-corrected exponential average.

    Each :meth:`update` folds in one batch's mean square, ``m2 <- momentum * m2 + (1 - momentum)
    * mean(values ** 2)``, and returns ``sqrt(m2 / (1 - momentum ** n))`` after ``n`` updates
    (the bias correction Adam uses, so the first batch gives its own RMS). The state lives in
    buffers, so it is part of ``state_dict`` and of a checkpoint.

    Args:
        momentum (float): the average's decay per update, in [0, 1). Defaults to 0.99.

    Examples:
        >>> import torch
        >>> rms = RunningRMS(momentum=0.5)
        >>> rms.update(torch.tensor([3.0, -3.0]))  # the first batch's own RMS
        tensor(3.)
        >>> rms.update(torch.tensor([1.0, 1.0]))  # sqrt((0.5 * 0.5 * 9 + 0.5 * 1) / (1 - 0.25))
        tensor(1.9149)
    """

    m2: Tensor
    updates: Tensor

    def __init__(self, momentum: float = 0.99) -> None:
        super().__init__()
        momentum = float(momentum)
        if not 0.0 <= momentum < 1.0:
            raise ValueError(f"momentum must be in [0, 1), got {momentum}.")
        self.momentum = momentum
        self.register_buffer("m2", torch.zeros(()))
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    @torch.no_grad()
    def update(self, values: Tensor) -> Tensor:
        """Folds in ``values`` (any shape, at least one element); returns the RMS, a scalar on
        ``values``' device (the state follows the values there)."""
        if values.numel() == 0:
            raise ValueError("RunningRMS.update needs at least one value, got an empty tensor.")
        if self.m2.device != values.device:
            self.to(values.device)
        square = values.detach().float().pow(2).mean()
        if not torch.isfinite(square):
            raise ValueError(f"RunningRMS.update got non-finite values (mean square {float(square)}).")
        self.m2.mul_(self.momentum).add_((1.0 - self.momentum) * square)
        self.updates.add_(1)
        return self.value

    @property
    def value(self) -> Tensor:
        """The current RMS (``nan`` before the first update)."""
        if int(self.updates) == 0:
            return torch.tensor(float("nan"), device=self.m2.device)
        correction = 1.0 - self.momentum ** int(self.updates)
        return (self.m2 / correction).sqrt()
