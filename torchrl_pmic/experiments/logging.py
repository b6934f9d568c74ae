"""A run's outputs: TorchRL's loggers, ``summary.json`` and the learning-curve PNG."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["flat_hparams", "make_logger", "plot_learning_curve", "write_json"]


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
    frames: list[int],
    returns: list[float],
    path: Path,
    *,
    title: str,
    baseline: float | None = None,
    shaping: tuple[list[int], list[float], list[float]] | None = None,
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
