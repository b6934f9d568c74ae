"""What drives PMIC's bonus, logged beside it: the estimates' spread per sample, and how deterministic the policy is.

Reports only. Nothing here is read by training; each function runs under ``torch.no_grad()``,
draws no random number (the exploration noise modules are not called) and updates no
running statistic, so a seeded run's other logs are the same with and without them.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs.utils import ExplorationType, set_exploration_type

__all__ = ["QUANTILES", "action_determinism", "estimate_quantiles", "greedy_share"]

#: the quantiles of the per-sample estimates that are logged, as ``q05``, ``q50`` and ``q95``
QUANTILES = (0.05, 0.5, 0.95)


def quantile_record(prefix: str, values: torch.Tensor) -> dict[str, torch.Tensor]:
    """``{f"{prefix}_q05": ..., f"{prefix}_q50": ..., f"{prefix}_q95": ...}`` of ``values`` (every element).

    Examples:
        >>> import torch
        >>> {k: round(float(v), 2) for k, v in quantile_record("mine_batch", torch.arange(101.0)).items()}
        {'mine_batch_q05': 5.0, 'mine_batch_q50': 50.0, 'mine_batch_q95': 95.0}
    """
    flat = values.detach().reshape(-1).float()
    points = torch.quantile(flat, torch.tensor(QUANTILES, device=flat.device))
    return {f"{prefix}_q{round(q * 100):02d}": point for q, point in zip(QUANTILES, points)}


@torch.no_grad()
def estimate_quantiles(pmic, batch: TensorDictBase) -> dict[str, torch.Tensor]:
    """The 5/50/95 % quantiles of MINE's and CLUB's per-sample values (nats) on the batch the update
    sampled (``mine_batch_*``, ``club_batch_*``), and on the estimators' last batches: MINE's of D+
    (``mine_positive_*``) and CLUB's of D- (``club_negative_*``).

    The values are those the bonus is made of before its weights
    (:meth:`~torchrl_pmic.PMICRewardTransform.estimates`); an estimator whose weight is 0 is left out,
    as are D+ and D- before the estimators have drawn from them.

    Args:
        pmic (PMIC): the run's PMIC parts (:class:`~torchrl_pmic.experiments.pmic.PMIC`).
        batch (TensorDictBase): a batch D sampled, with the state and action the transform reads.
    """
    transform = pmic.transform
    weights = {"mine": transform.alpha, "club": transform.beta}
    record: dict[str, torch.Tensor] = {}
    for name, values in transform.estimates(batch).items():
        if weights[name] > 0:
            record.update(quantile_record(f"{name}_batch", values))
    for side, name in (("positive", "mine"), ("negative", "club")):
        drawn = pmic.last_drawn.get(side)
        if drawn is not None and weights[name] > 0:
            record.update(quantile_record(f"{name}_{side}", transform.estimates(drawn)[name]))
    return record


@torch.no_grad()
def action_determinism(
    policy, data: TensorDictBase, action_key: NestedKey = ("agents", "action")
) -> dict[str, torch.Tensor]:
    """How far the executed actions of a collected batch are from the deterministic policy's.

    ``train/action_spread``: each action dimension's standard deviation across the batch (every
    frame of every env), averaged over the agents and dimensions. ``train/actor_action_gap``: the
    mean absolute difference between the executed action and the policy's own action on the same
    observations, computed by ``policy`` alone (its exploration noise not called), so it measures
    the noise that was added, 0 once none is.

    Args:
        policy: the deterministic policy (for MADDPG, the actors without their noise module).
        data (TensorDictBase): a collected batch, before the update changes the policy.
        action_key (NestedKey): the executed action.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> policy = TensorDictModule(lambda obs: obs * 0, in_keys=["obs"], out_keys=["action"])
        >>> data = TensorDict({"obs": torch.ones(4, 2), "action": torch.tensor([[1.0, -1], [-1, 1]] * 2)}, [4])
        >>> {k: round(float(v), 3) for k, v in action_determinism(policy, data, "action").items()}
        {'train/action_spread': 1.155, 'train/actor_action_gap': 1.0}
    """
    executed = data.get(action_key)
    per_dimension = executed.reshape(-1, *executed.shape[data.batch_dims :])
    own = data.select(*policy.in_keys).clone(False)  # the policy writes its action here, not into data
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        own = policy(own)
    return {
        "train/action_spread": per_dimension.float().std(0).mean(),
        "train/actor_action_gap": (own.get(action_key) - executed).abs().float().mean(),
    }


@torch.no_grad()
def greedy_share(
    data: TensorDictBase,
    action_key: NestedKey = ("agents", "action"),
    action_value_key: NestedKey = ("agents", "action_value"),
    action_mask_key: NestedKey = ("agents", "action_mask"),
) -> dict[str, torch.Tensor]:
    """``train/greedy_share``: the share of a collected batch's actions (per agent and frame) that are the
    greedy ones, the argmax of the Q-values the collecting policy wrote (over the allowed actions where
    the batch has an action mask). Epsilon-greedy's random actions count where they hit the greedy one.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> data = TensorDict({"action": torch.tensor([0, 1, 1, 1]),
        ...                    "value": torch.tensor([[1.0, 0.0]] * 4)}, [4])
        >>> round(float(greedy_share(data, "action", "value")["train/greedy_share"]), 2)
        0.25
    """
    values = data.get(action_value_key)
    mask = data.get(action_mask_key, None)
    if mask is not None:
        values = values.masked_fill(~mask.bool(), float("-inf"))
    action = data.get(action_key)
    if action.shape == values.shape:  # a one-hot action
        action = action.argmax(-1)
    return {"train/greedy_share": (action == values.argmax(-1)).float().mean()}
