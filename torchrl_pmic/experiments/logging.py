"""A run's outputs: TorchRL's loggers, ``summary.json`` and the learning-curve PNG."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["flat_hparams", "make_logger", "plot_learning_curve", "truncate_csv_logs", "write_json"]


def make_logger(
    backend: str,
    run_dir: Path,
    exp_name: str,
    *,
    project: str = "torchrl-pmic",
    mode: str = "offline",
    state: dict | None = None,
):
    """A TorchRL logger writing under ``run_dir`` (``None`` for ``backend="none"``).

    ``csv`` needs no account and no network; ``wandb`` runs offline unless
    ``mode="online"``; ``tensorboard`` needs the ``tensorboard`` package.
    ``state`` is a previous :meth:`Logger.state_dict`, to continue its logs.
    """
    if backend == "none":
        return None
    from torchrl.record.loggers import get_logger

    kwargs = {}
    if backend == "wandb":
        kwargs["wandb_kwargs"] = {"project": project, "mode": mode, "dir": str(run_dir)}
    return get_logger(backend, logger_name=str(run_dir / "logs"), experiment_name=exp_name, state_dict=state, **kwargs)


def truncate_csv_logs(run_dir: Path, frames: int) -> int:
    r"""Drops the rows logged after ``frames`` from every CSV log of the run; returns how many.

    A run killed after a checkpoint has logged rows that its resume logs again; cut back to
    the checkpoint's frames, each curve continues without a seam. A row's first column is
    its step (the run's frames when it was logged).

    Args:
        run_dir (Path): the run's directory (its logs are ``logs/<name>/scalars/**/*.csv``).
        frames (int): the frames of the checkpoint the run resumes from.

    Examples:
        >>> import tempfile
        >>> run_dir = Path(tempfile.mkdtemp())
        >>> (run_dir / "logs/x/scalars/eval").mkdir(parents=True)
        >>> _ = (run_dir / "logs/x/scalars/eval/return.csv").write_text("0,1.0\n800,2.0\n1600,3.0\n")
        >>> truncate_csv_logs(run_dir, 800)
        1
        >>> (run_dir / "logs/x/scalars/eval/return.csv").read_text()
        '0,1.0\n800,2.0\n'
    """
    dropped = 0
    for path in Path(run_dir).glob("logs/*/scalars/**/*.csv"):
        lines = path.read_text().splitlines(keepends=True)
        kept = [line for line in lines if line.strip() and float(line.split(",", 1)[0]) <= frames]
        if len(kept) != len(lines):
            dropped += len(lines) - len(kept)
            tmp = path.with_suffix(".tmp")
            tmp.write_text("".join(kept))
            os.replace(tmp, path)
    return dropped


def flat_hparams(cfg: dict, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``: TensorBoard's ``log_hparams`` takes flat dicts."""
    out = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flat_hparams(value, name + "."))
        else:
            out[name] = value if isinstance(value, (int, float, str, bool)) else str(value)
    return out


def write_json(path: Path, payload: dict) -> None:
    """Writes ``payload`` as JSON through a temporary file and a rename: never half a file."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, path)


def plot_learning_curve(
    frames: list[float],
    returns: list[float],
    path: Path,
    *,
    title: str,
    baseline: float | None = None,
    shaping: tuple[list[float], ...] | None = None,
) -> None:
    """Evaluation return against frames, as a PNG (matplotlib, no display needed).

    ``shaping=(frames, train_returns, bonuses)`` adds a second panel: the training return
    per episode and PMIC's bonus per episode, on one axis, so that their scales compare.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = 2 if shaping is not None else 1
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 4), dpi=120, squeeze=False)
    ax = axes[0, 0]
    ax.plot(frames, returns, marker="o", label="evaluation return")
    if baseline is not None:
        ax.axhline(baseline, color="grey", linestyle="--", label="random policy")
    ax.set_xlabel("environment frames")
    ax.set_ylabel("team return per episode")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    if shaping is not None:
        ax = axes[0, 1]
        shaping_frames, train_returns, bonuses = shaping
        ax.plot(shaping_frames, train_returns, label="training return per episode")
        ax.plot(shaping_frames, bonuses, label="PMIC bonus per episode")
        ax.axhline(0.0, color="grey", linewidth=0.8)
        ax.set_xlabel("environment frames")
        ax.set_ylabel("per episode")
        ax.set_title("the reward's two parts")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
