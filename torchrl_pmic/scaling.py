"""Running averages of a signal's size, for the weights of ``PMICRewardTransform(weights=...)`` (a departure
from the paper): the root-mean-square of the MI estimates, the mean magnitude of the task reward."""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["RunningMeanAbs", "RunningRMS"]


class _RunningAverage(nn.Module):
    """A bias-corrected exponential average of one statistic per batch, ``m``, kept in buffers."""

    updates: Tensor

    #: the buffer that holds the average (part of ``state_dict`` and of a checkpoint)
    _buffer = "m"

    def __init__(self, momentum: float = 0.99) -> None:
        super().__init__()
        momentum = float(momentum)
        if not 0.0 <= momentum < 1.0:
            raise ValueError(f"momentum must be in [0, 1), got {momentum}.")
        self.momentum = momentum
        self.register_buffer(self._buffer, torch.zeros(()))
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    def _statistic(self, values: Tensor) -> Tensor:
        raise NotImplementedError

    def _finish(self, average: Tensor) -> Tensor:
        return average

    @torch.no_grad()
    def update(self, values: Tensor) -> Tensor:
        """Folds in ``values`` (any shape, at least one element); returns the current value, a
        scalar on ``values``' device (the state follows the values there)."""
        name = type(self).__name__
        if values.numel() == 0:
            raise ValueError(f"{name}.update needs at least one value, got an empty tensor.")
        average = getattr(self, self._buffer)
        if average.device != values.device:
            self.to(values.device)
            average = getattr(self, self._buffer)
        statistic = self._statistic(values.detach().float())
        if not torch.isfinite(statistic):
            raise ValueError(f"{name}.update got non-finite values (batch statistic {float(statistic)}).")
        average.mul_(self.momentum).add_((1.0 - self.momentum) * statistic)
        self.updates.add_(1)
        return self.value

    @property
    def value(self) -> Tensor:
        """The current value (``nan`` before the first update)."""
        average = getattr(self, self._buffer)
        if int(self.updates) == 0:
            return torch.tensor(float("nan"), device=average.device)
        return self._finish(average / (1.0 - self.momentum ** int(self.updates)))


class RunningRMS(_RunningAverage):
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
    _buffer = "m2"

    def _statistic(self, values: Tensor) -> Tensor:
        return values.pow(2).mean()

    def _finish(self, average: Tensor) -> Tensor:
        return average.sqrt()


class RunningMeanAbs(_RunningAverage):
    """The mean magnitude of the values seen so far, ``mean(|values|)``, as a bias-corrected
    exponential average.

    Each :meth:`update` folds in one batch's mean magnitude, ``m1 <- momentum * m1 + (1 -
    momentum) * mean(|values|)``, and returns ``m1 / (1 - momentum ** n)`` after ``n`` updates.
    For a sparse signal, paid ``k`` times in ``T`` steps, this is the typical size per step
    (``k / T`` of a payment), where the RMS would be ``sqrt(T / k)`` times larger. The state
    lives in buffers, so it is part of ``state_dict`` and of a checkpoint.

    Args:
        momentum (float): the average's decay per update, in [0, 1). Defaults to 0.99.

    Examples:
        >>> import torch
        >>> size = RunningMeanAbs(momentum=0.5)
        >>> size.update(torch.tensor([3.0, -1.0]))  # the first batch's own mean magnitude
        tensor(2.)
        >>> size.update(torch.tensor([0.0, 0.0, 0.0, 10.0]))  # (0.5 * 0.5 * 2 + 0.5 * 2.5) / (1 - 0.25)
        tensor(2.3333)
    """

    m1: Tensor
    _buffer = "m1"

    def _statistic(self, values: Tensor) -> Tensor:
        return values.abs().mean()
