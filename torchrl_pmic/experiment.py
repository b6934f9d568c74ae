"""What every example needs beside its algorithm.

Logger set-up (TorchRL's loggers), the deterministic evaluation rollout, RNG
capture, atomic checkpoints (buffers included) and the learning-curve plot.
"""
from __future__ import annotations

import json
import os
import pickle
import random
import shutil
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

CHECKPOINT_PREFIX = "frames_"


# ---------------------------------------------------------------- logging
def make_logger(backend: str, run_dir: Path, exp_name: str, *, project: str = "torchrl-pmic",
                mode: str = "offline", state: dict | None = None):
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
    return get_logger(backend, logger_name=str(run_dir / "logs"), experiment_name=exp_name,
                      state_dict=state, **kwargs)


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


# ---------------------------------------------------------------- evaluation
@torch.no_grad()
def evaluate(env, policy, max_steps: int, reward_key=("next", "agents", "reward")) -> float:
    """Mean team return of one deterministic episode per vectorised env.

    The team return is the time sum of the reward averaged over its per-sample
    dims (the agents). ``policy=None`` plays random actions. The global RNG state
    is restored afterwards, so evaluating never changes what training draws.
    """
    return evaluate_episodes(env, policy, max_steps, reward_key)["return"]


def evaluate_episodes(env, policy, max_steps: int, reward_key=("next", "agents", "reward"),
                      metrics: Callable[[TensorDictBase], dict] | None = None) -> dict[str, float]:
    """:func:`evaluate`, plus the env's own episode metrics.

    Args:
        env, policy, max_steps, reward_key: as in :func:`evaluate`.
        metrics (callable, optional): ``rollout -> {name: float}``, e.g.
            :func:`torchrl_pmic.envs.episode_metrics` for the env (Wildlife Rescue's
            joint-behaviour fractions).

    Returns:
        dict: ``{"return": mean team return, **metrics(rollout)}``.

    Examples:
        >>> from torchrl_pmic.envs import episode_metrics, make_env
        >>> env = make_env("wildlife_rescue", num_envs=4, max_steps=60)
        >>> sorted(evaluate_episodes(env, None, 60, metrics=episode_metrics("wildlife_rescue")))
        ['cat_cat', 'deer_deer', 'other', 'return', 'tiger_tiger']
    """
    with isolated_rng(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(max_steps, policy=policy, break_when_any_done=False,
                              auto_cast_to_device=True)
    result = {"return": float(team_returns(rollout, reward_key).mean())}
    if metrics is not None:
        result.update({name: float(value) for name, value in metrics(rollout).items()})
    return result


def team_returns(rollout: TensorDictBase, reward_key=("next", "agents", "reward")) -> torch.Tensor:
    """Time sum of the agents' mean reward, per trajectory of a ``[*envs, T]`` rollout."""
    reward = rollout.get(reward_key)
    team = reward.reshape(*rollout.batch_size, -1).mean(-1)
    return team.sum(-1)


# ---------------------------------------------------------------- exploration
@torch.no_grad()
def anneal_noise(module, frames: int) -> None:
    """``module.step(frames)`` of an ``AdditiveGaussianModule`` or ``EGreedyModule``, in one tensor operation.

    TorchRL's ``step`` loops in Python once per frame (about 12 us each: 60 ms per
    5000-frame batch); the linear schedule it walks is computed here directly.
    """
    name = "sigma" if hasattr(module, "sigma_init") else "eps"
    start, end, value = (getattr(module, f"{name}{suffix}") for suffix in ("_init", "_end", ""))
    decrement = frames * (start - end) / module.annealing_num_steps
    value.copy_(torch.maximum(torch.as_tensor(end, dtype=value.dtype), value - decrement))


# ---------------------------------------------------------------- randomness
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


# ---------------------------------------------------------------- checkpoints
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


def write_json(path: Path, payload: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, path)


# ---------------------------------------------------------------- plot
def plot_learning_curve(frames: list[int], returns: list[float], path: Path, *,
                        title: str, baseline: float | None = None,
                        shaping: tuple[list[int], list[float], list[float]] | None = None) -> None:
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
