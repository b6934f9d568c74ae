"""PMIC's parts built from the examples' config: the replay, the estimators, their update.

Every example (MADDPG, QMIX, MASAC) builds PMIC the same way; only the keys differ
(QMIX's team reward sits at ``("next", "reward")`` and its estimators read a one-hot
joint action). The config nodes are those of :mod:`torchrl_pmic.config`.
"""
from __future__ import annotations

import torch
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.estimators import CLUB, MINE, CategoricalCLUB
from torchrl_pmic.objectives import DualMILoss
from torchrl_pmic.transforms import PMICRewardTransform

__all__ = ["build_replay_and_pmic", "estimator_step", "state_key_of", "update_step"]


def state_key_of(env) -> NestedKey:
    """PMIC's ``s``: the env's global ``"state"`` where it has one, else every agent's observation."""
    return "state" if "state" in env.observation_spec.keys() else ("agents", "observation")


def build_replay_and_pmic(env, cfg, *, action_key: NestedKey = ("agents", "action"),
                          reward_key: NestedKey = ("next", "agents", "reward"),
                          action_sizes: list[int] | None = None):
    """The replay buffer D and, with ``cfg.pmic.enabled``, D+/D-, MINE, CLUB and the reward transform.

    Args:
        env (EnvBase): the training env (for the entry sizes).
        cfg: the example's config (``train``, ``pmic`` and ``device`` nodes).
        action_key (NestedKey): the joint action the estimators read (a floating entry).
        reward_key (NestedKey): the reward PMIC routes by and shapes.
        action_sizes (list of int, optional): the number of actions of each agent, for
            discrete actions: CLUB is then :class:`~torchrl_pmic.CategoricalCLUB` and
            ``action_key`` holds the concatenated one-hot actions.

    Returns:
        ``(replay, mi_loss)``; ``mi_loss`` is ``None`` with PMIC off (``replay`` is then a
        plain :class:`~torchrl.data.TensorDictReplayBuffer`).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.config import MADDPGPMICConfig
        >>> from torchrl_pmic.envs import make_env
        >>> cfg = OmegaConf.structured(MADDPGPMICConfig)
        >>> replay, mi_loss = build_replay_and_pmic(make_env("vmas_simple_spread", num_envs=2), cfg)
        >>> type(replay).__name__, type(mi_loss).__name__
        ('DualProgressiveReplayBuffer', 'DualMILoss')
    """
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = cfg.pmic
    if not pmic.enabled:
        return TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size), None
    state_key = state_key_of(env)
    state_dim = env.observation_spec[state_key].shape[env.batch_dims:].numel()
    if action_sizes is None:
        action_dim = env.full_action_spec[action_key].shape[env.batch_dims:].numel()
        club = CLUB(state_dim, action_dim, hidden_dim=pmic.club.hidden, log_var_bound=pmic.club.log_var_bound)
    else:
        action_dim = sum(action_sizes)
        club = CategoricalCLUB(state_dim, list(action_sizes), hidden_dim=pmic.club.hidden)
    mine = MINE(state_dim, action_dim, hidden_dim=pmic.mine.hidden, embed_dim=pmic.mine.hidden,
                bound=pmic.mine.bound, activate_embeddings=pmic.mine.activate_embeddings,
                marginals=pmic.mine.marginals)
    if pmic.dual_buffer:
        replay = DualProgressiveReplayBuffer(
            storage=storage, batch_size=cfg.train.batch_size,
            positive_capacity=pmic.positive_capacity, negative_capacity=pmic.negative_capacity,
            window=pmic.window, segment_length=pmic.segment_length,
            reward_key=reward_key, done_key=("next", "done"),
            positive_batch_size=pmic.batch_size, negative_batch_size=pmic.batch_size,
            estimator_keys=[state_key, action_key],
        )
    else:  # "w/o Du-PCB": one ordinary buffer feeds both estimators
        replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
    transform = PMICRewardTransform(mine, club, alpha=pmic.alpha, beta=pmic.beta, state_key=state_key,
                                    action_key=action_key, reward_key=reward_key, warmup=pmic.warmup)
    replay.append_transform(transform)
    mi_loss = DualMILoss(mine, club)
    mi_loss.set_keys(state=state_key, action=action_key)
    return replay, mi_loss


def estimator_step(replay, mi_loss: DualMILoss, optimizer: torch.optim.Optimizer, pmic_cfg) -> dict:
    """One MINE step on D+ and one CLUB step on D- (both on D itself without Du-PCB).

    A side is skipped when its weight is 0 (the ablations) or its buffer holds fewer
    than two transitions. Returns the detached losses and estimates.
    """
    if pmic_cfg.dual_buffer:
        positive, negative = replay.positive, replay.negative
    else:
        positive = negative = replay
    out = {}
    if pmic_cfg.alpha > 0 and len(positive) >= 2:
        out.update(mi_loss.mine_loss(positive.sample()))
    if pmic_cfg.beta > 0 and len(negative) >= 2:
        out.update(mi_loss.club_loss(negative.sample()))
    if out:
        sum(value for key, value in out.items() if key.startswith("loss_")).backward()
        optimizer.step()
        optimizer.zero_grad()
    return {key: value.detach() for key, value in out.items()}


def update_step(replay, algorithm_step, *, mi_loss: DualMILoss | None, mi_optim, pmic_cfg, update: int) -> dict:
    """One PMIC update: the estimators every ``pmic_cfg.interval`` updates, then the
    algorithm's own step on a sampled batch, whose reward the transform has shaped.

    Args:
        replay: the replay buffer (with :class:`~torchrl_pmic.PMICRewardTransform` when PMIC is on).
        algorithm_step (callable): ``batch -> losses`` (a tensordict), e.g. a DDPG, QMIX or SAC step.
        mi_loss, mi_optim: from :func:`build_replay_and_pmic`, ``None`` with PMIC off.
        pmic_cfg: the ``pmic`` config node.
        update (int): this update's number, counted from 1.

    Returns:
        dict: the algorithm's losses, the estimators' (when they ran) and ``pmic_bonus``, the
        batch's mean bonus.
    """
    record = {}
    if mi_loss is not None and update % pmic_cfg.interval == 0:
        record.update(estimator_step(replay, mi_loss, mi_optim, pmic_cfg))
    batch = replay.sample()
    record.update(algorithm_step(batch).detach())
    if mi_loss is not None:
        record["pmic_bonus"] = batch["next", "pmic_reward"].mean().detach()
    return record
