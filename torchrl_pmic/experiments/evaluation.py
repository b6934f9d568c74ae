"""The deterministic evaluation: one episode per vectorised env, its team return and the env's metrics."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_pmic.entries import team_reward
from torchrl_pmic.experiments.rng import isolated_rng

__all__ = ["evaluate", "evaluate_episodes", "team_returns"]


@torch.no_grad()
def evaluate(env, policy, max_steps: int, reward_key=("next", "agents", "reward")) -> float:
    """Mean team return of one deterministic episode per vectorised env.

    The team return is the time sum of the reward averaged over its per-sample
    dims (the agents). ``policy=None`` plays random actions. The global RNG state
    is restored afterwards, so evaluating never changes what training draws.
    """
    return evaluate_episodes(env, policy, max_steps, reward_key)["return"]


def evaluate_episodes(
    env,
    policy,
    max_steps: int,
    reward_key=("next", "agents", "reward"),
    metrics: Callable[[TensorDictBase], dict] | None = None,
) -> dict[str, float]:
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
        rollout = env.rollout(max_steps, policy=policy, break_when_any_done=False, auto_cast_to_device=True)
    result = {"return": float(team_returns(rollout, reward_key).mean())}
    if metrics is not None:
        result.update({name: float(value) for name, value in metrics(rollout).items()})
    return result


def team_returns(rollout: TensorDictBase, reward_key=("next", "agents", "reward")) -> torch.Tensor:
    """Time sum of the agents' mean reward (:func:`~torchrl_pmic.entries.team_reward`), per
    trajectory of a ``[*envs, T]`` rollout."""
    return team_reward(rollout, reward_key).sum(-1)
