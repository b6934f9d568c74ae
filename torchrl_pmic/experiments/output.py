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
from pathlib import Path
from typing import TextIO

__all__ = ["FINISHED_RUN_DIRS", "PROGRESS_LINES", "RunOutput", "is_terminal", "progress_line", "weights_line"]

#: off a terminal, a progress line every this fraction of the run's frames
PROGRESS_LINES = 10

#: the folders of the runs that finished in this process, in order (:meth:`~torchrl_pmic.experiments.run.Run.finish`
#: adds each): a Ctrl-C after them lost nothing, and the line
#: :func:`~torchrl_pmic.experiments.config.hydra_errors_as_one_line` prints then says so
FINISHED_RUN_DIRS: list[Path] = []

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


def weights_line(cfg, overrides: list[str] | None = None, tuned: str | None = None) -> str:
    """The run's first line with PMIC on: the weights in use and where they came from.

    Args:
        cfg: the run's config (``env.name``, ``pmic.alpha``, ``pmic.beta``).
        overrides (list of str, optional): the command line's overrides (Hydra's ``overrides.task``).
        tuned (str, optional): the task file whose tuned settings were loaded (``conf/tuned/<tuned>.yaml``).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> cfg = OmegaConf.create({"env": {"name": "predator_prey"}, "pmic": {"alpha": 0.01, "beta": 0.1}})
        >>> print(weights_line(cfg, [], "predator_prey"))
        PMIC: alpha=0.01, beta=0.1: the paper's pair for predator_prey (conf/tuned/predator_prey.yaml)
        >>> print(weights_line(cfg, ["pmic.alpha=0.01"], "predator_prey"))
        PMIC: alpha=0.01, beta=0.1: alpha from the command line, beta the paper's for predator_prey
    """
    pmic, name = cfg.pmic, str(cfg.env.name)
    given = {item.lstrip("+").split("=", 1)[0] for item in overrides or []}
    said = [weight for weight in ("alpha", "beta") if f"pmic.{weight}" in given]
    head = f"PMIC: alpha={pmic.alpha}, beta={pmic.beta}: "
    if len(said) == 2:
        return head + "from the command line"
    if ":" in name:  # a factory of the user's: no pair was tuned for it
        source = f"those of env={tuned}'s task file" if tuned else "the transform's defaults"
        rest = "" if not said else f" ({said[0]} from the command line)"
        return (
            head + f"{source}, not tuned for {name}{rest}: set pmic.alpha= and pmic.beta= for your task "
            "(README, 'Choosing alpha and beta')"
        )
    if tuned is None:
        return (
            head
            + f"the defaults (no pair tuned for env={name})"
            + (f", {said[0]} from the command line" if said else "")
        )
    if said:
        other = "beta" if said[0] == "alpha" else "alpha"
        return head + f"{said[0]} from the command line, {other} the paper's for {tuned}"
    return head + f"the paper's pair for {tuned} (conf/tuned/{tuned}.yaml)"


def hydra_weights_line(cfg) -> str | None:
    """:func:`weights_line` from Hydra's record of the run (its overrides, the tuned file it loaded); ``None``
    outside a Hydra app or with PMIC off."""
    if not cfg.pmic.enabled:
        return None
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    from hydra.core.global_hydra import GlobalHydra

    hydra = HydraConfig.get()
    tuned = hydra.runtime.choices.get("tuned")  # named by env=, whether or not such a file exists
    if tuned is not None and GlobalHydra.instance().is_initialized():
        sources = GlobalHydra.instance().config_loader().get_sources()
        tuned = tuned if any(source.is_config(f"tuned/{tuned}") for source in sources) else None
    return weights_line(cfg, list(hydra.overrides.task), tuned)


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
        files: list[logging.Handler] = [h for h in logging.getLogger().handlers if isinstance(h, logging.FileHandler)]
        library = logging.getLogger("torchrl")
        for handler in files:
            for logger in (self.logger, library):
                if handler not in logger.handlers:
                    logger.addHandler(handler)
                    self._stack.callback(logger.removeHandler, handler)
        if not is_terminal(sys.stdout):  # TorchRL's INFO lines without their colour codes
            for stream in library.handlers:
                if stream not in files and isinstance(stream, logging.StreamHandler):
                    self._stack.callback(stream.setFormatter, stream.formatter)  # the former one, given back
                    stream.setFormatter(_PLAIN)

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
