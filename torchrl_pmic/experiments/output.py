"""What a run prints, on a terminal and off it (a file, a pipe, a cluster job's log).

On a terminal the run shows tqdm's bar, updated in place. Off a terminal a bar's carriage
returns would pile up in one line of thousands of characters, so the run prints a plain
progress line every tenth of its frames instead, and TorchRL's INFO lines lose their colour
codes. Either way the run's own lines (notes, progress lines, the summary, where a stopped run
continues) also go to the job's log file that Hydra opens (``<name>.log`` in the run folder),
with TorchRL's INFO lines. Nothing here changes what a run computes.
"""

from __future__ import annotations

import logging
import sys
from contextlib import ExitStack
from typing import TextIO

__all__ = ["PROGRESS_LINES", "RunOutput", "is_terminal", "progress_line"]

#: off a terminal, a progress line every this fraction of the run's frames
PROGRESS_LINES = 10

_PLAIN = logging.Formatter("%(asctime)s [%(name)s][%(levelname)s] %(message)s")


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is a terminal (a file, a pipe or a closed stream is not).

    Examples:
        >>> import io
        >>> is_terminal(io.StringIO())
        False
    """
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def progress_line(frames: int, total: int, fps: float, postfix: dict[str, str]) -> str:
    """One plain progress line: frames done of the total, the mean rate and the time left at it.

    Examples:
        >>> progress_line(64_000, 640_000, 2000.0, {"return": "-35.2", "eval": "-40.1"})
        'progress: 64,000 of 640,000 frames (10 %), 2,000 frames/s, about 0:04:48 left; return -35.2, eval -40.1'
    """
    left = max(total - frames, 0) / fps if fps > 0 else float("nan")
    eta = f"{int(left // 3600)}:{int(left % 3600 // 60):02d}:{int(left % 60):02d}" if left == left else "unknown"
    line = f"progress: {frames:,} of {total:,} frames ({100 * frames // max(total, 1)} %), {fps:,.0f} frames/s, "
    line += f"about {eta} left"
    if postfix:
        line += "; " + ", ".join(f"{key} {value}" for key, value in postfix.items())
    return line


class RunOutput:
    """A run's printed lines: to standard output, and to the job's log file.

    Args:
        total_frames (int): the run's frames, for the progress lines.
        progress (bool): show progress at all (the ``progress`` option).

    Attributes:
        terminal (bool): standard error, where tqdm's bar goes, is a terminal: the bar is shown,
            not the progress lines.

    Examples:
        >>> out = RunOutput(total_frames=1000, progress=True)
        >>> out.terminal  # under doctest, standard error is not a terminal
        False
        >>> out.progress(500, 250.0, {})
        progress: 500 of 1,000 frames (50 %), 250 frames/s, about 0:00:02 left
        >>> out.progress(550, 250.0, {})  # the next line comes at 600 frames, a tenth later
        >>> out.close()
    """

    def __init__(self, total_frames: int, progress: bool) -> None:
        self.total_frames, self.show_progress = total_frames, progress
        self.terminal = is_terminal(sys.stderr)
        self._next_line = 0
        self._stack = ExitStack()
        self.logger = logging.getLogger("torchrl_pmic.run")
        self.logger.propagate = False  # the console gets print()'s line; the log file gets the record
        self.logger.setLevel(logging.INFO)
        # the job's log file (Hydra's job logging puts a FileHandler on the root logger)
        files = [handler for handler in logging.getLogger().handlers if isinstance(handler, logging.FileHandler)]
        library = logging.getLogger("torchrl")
        for handler in files:
            for logger in (self.logger, library):
                if handler not in logger.handlers:
                    logger.addHandler(handler)
                    self._stack.callback(logger.removeHandler, handler)
        if not is_terminal(sys.stdout):  # TorchRL's INFO lines without their colour codes
            for handler in library.handlers:
                if handler not in files and isinstance(handler, logging.StreamHandler):
                    former = handler.formatter
                    handler.setFormatter(_PLAIN)
                    self._stack.callback(handler.setFormatter, former)

    def say(self, line: str, write=None) -> None:
        """Prints ``line`` (with ``write``, e.g. ``tqdm.write``, while a bar is shown) and logs it to the file."""
        if write is None:
            print(line, flush=True)
        else:
            write(line, file=sys.stdout)
        self.logger.info(line)

    def progress(self, frames: int, fps: float, postfix: dict[str, str]) -> None:
        """Off a terminal: a progress line once the frames pass the next tenth of the run."""
        if not self.show_progress or self.terminal or frames < self._next_line:
            return
        step = max(self.total_frames // PROGRESS_LINES, 1)
        self._next_line = (frames // step + 1) * step
        self.say(progress_line(frames, self.total_frames, fps, postfix))

    def close(self) -> None:
        """Gives TorchRL's handlers their former formatter back and detaches the log file."""
        self._stack.close()
