"""QMIX (or VDN) from TorchRL's stock parts: the agents' Q-network, epsilon-greedy collection, the mixer, the update.

One Q-network shared by the agents (``MultiAgentMLP``), greedy actions (``QValueModule``),
epsilon-greedy collection (``EGreedyModule``, which the one-hot joint action the
estimators read follows), a mixer (``QMixer`` on the global state, or ``VDNMixer``) and
``QMixerLoss`` with a target network (TD(0), ``SoftUpdate``) on the team reward
``("next", "reward")``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import EGreedyModule, QValueModule, SafeSequential
from torchrl.modules.models.multiagent import MultiAgentMLP, QMixer, VDNMixer
from torchrl.objectives import SoftUpdate, ValueEstimators
from torchrl.objectives.multiagent.qmixer import QMixerLoss

from torchrl_pmic.entries import team_reward
from torchrl_pmic.experiments.exploration import anneal_noise
from torchrl_pmic.experiments.networks import adam, mlp_kwargs
from torchrl_pmic.experiments.pmic import state_key_of

__all__ = ["ACTION_ONE_HOT", "QMIX", "OneHotAction", "build_qmix", "with_team_reward"]

OBSERVATION, ACTION, ACTION_ONE_HOT = ("agents", "observation"), ("agents", "action"), ("agents", "action_one_hot")


class OneHotAction(nn.Module):
    """The joint action as float one-hots, ``[..., n_agents, n_actions]``: what the estimators read."""

    def __init__(self, n_actions: int):
        super().__init__()
        self.n_actions = n_actions

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        return nn.functional.one_hot(action.long(), self.n_actions).float()


@dataclass
class QMIX:
    """QMIX's modules, optimiser and update step, as :func:`build_qmix` makes them.

    Attributes:
        policy: the greedy Q policy (evaluation).
        policy_explore: epsilon-greedy, then the one-hot action (collection).
        loss (QMixerLoss): the TD loss through the mixer, with the target network.
        optim (torch.optim.Adam): the Q-network's and the mixer's optimiser.
        target_updater (SoftUpdate): the target network's Polyak update.
        max_grad_norm (float): the gradient-norm clip.
        n_actions (int): actions per agent.
    """

    policy: SafeSequential
    policy_explore: TensorDictSequential
    loss: QMixerLoss
    optim: torch.optim.Optimizer
    target_updater: SoftUpdate
    max_grad_norm: float
    n_actions: int

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One gradient step on ``batch``, then the target update; returns the detached losses."""
        losses = self.loss(batch)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.max_grad_norm)
        self.optim.step()
        self.optim.zero_grad()
        self.target_updater.step()
        return losses.detach()

    @property
    def epsilon(self) -> float:
        """The exploration's current epsilon."""
        return float(self.policy_explore[1].eps)

    def anneal_noise(self, frames: int) -> None:
        """Moves epsilon's schedule on by ``frames`` collected frames."""
        anneal_noise(self.policy_explore[1], frames)

    def checkpoint_entries(self) -> dict:
        """``{checkpoint key: module or optimiser}`` for :class:`~torchrl_pmic.experiments.run.Run`."""
        return {"policy": self.policy_explore, "loss": self.loss, "optim": self.optim}


def build_qmix(env, cfg) -> QMIX:
    """QMIX (``qmix.mixer=qmix``) or VDN for ``env`` (Categorical actions) from the config's
    ``env``, ``model``, ``train`` and ``qmix`` nodes.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.envs import make_env
        >>> from torchrl_pmic.experiments.config import QMIXExperimentConfig
        >>> cfg = OmegaConf.structured(QMIXExperimentConfig)
        >>> qmix = build_qmix(make_env("vmas_simple_spread", num_envs=2, continuous_actions=False), cfg)
        >>> type(qmix.loss).__name__, qmix.n_actions
        ('QMixerLoss', 9)
    """
    action_spec = env.full_action_spec_unbatched[ACTION]
    n_actions = action_spec.space.n
    mask = ("agents", "action_mask") if ("agents", "action_mask") in env.observation_spec.keys(True) else None
    q_net = MultiAgentMLP(
        env.observation_spec[OBSERVATION].shape[-1],
        n_actions,
        cfg.env.n_agents,
        centralized=False,
        share_params=True,
        **mlp_kwargs(cfg.model, cfg.device),
    )
    policy = SafeSequential(
        TensorDictModule(q_net, in_keys=[OBSERVATION], out_keys=[("agents", "action_value")]),
        QValueModule(
            action_value_key=("agents", "action_value"),
            action_mask_key=mask,
            out_keys=[ACTION, ("agents", "action_value"), ("agents", "chosen_action_value")],
            spec=env.full_action_spec_unbatched,
            action_space=None,
        ),
    )
    explore = EGreedyModule(
        env.full_action_spec_unbatched,
        eps_init=cfg.qmix.eps_init,
        eps_end=cfg.qmix.eps_end,
        annealing_num_steps=cfg.qmix.eps_annealing_frames,
        action_key=ACTION,
        action_mask_key=mask,
        device=cfg.device,
    )
    one_hot = TensorDictModule(OneHotAction(n_actions), in_keys=[ACTION], out_keys=[ACTION_ONE_HOT])
    policy_explore = TensorDictSequential(policy, explore, one_hot)

    state_key = state_key_of(env)
    if cfg.qmix.mixer == "qmix":
        mixer = TensorDictModule(
            QMixer(
                state_shape=env.observation_spec_unbatched[state_key].shape,
                mixing_embed_dim=cfg.qmix.mixing_embed_dim,
                n_agents=cfg.env.n_agents,
                device=cfg.device,
            ),
            in_keys=[("agents", "chosen_action_value"), state_key],
            out_keys=["chosen_action_value"],
        )
    else:
        mixer = TensorDictModule(
            VDNMixer(n_agents=cfg.env.n_agents, device=cfg.device),
            in_keys=[("agents", "chosen_action_value")],
            out_keys=["chosen_action_value"],
        )
    loss = QMixerLoss(policy, mixer, delay_value=True, action_space=action_spec)
    loss.set_keys(
        action_value=("agents", "action_value"),
        local_value=("agents", "chosen_action_value"),
        global_value="chosen_action_value",
        action=ACTION,
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return QMIX(
        policy=policy,
        policy_explore=policy_explore,
        loss=loss,
        optim=adam(loss.parameters(), cfg.qmix.lr),
        target_updater=SoftUpdate(loss, tau=cfg.train.tau),
        max_grad_norm=cfg.train.max_grad_norm,
        n_actions=n_actions,
    )


def with_team_reward(data: TensorDictBase) -> TensorDictBase:
    """``("next", "reward")``: the agents' mean reward, the team reward QMIX's loss reads."""
    data.set(("next", "reward"), team_reward(data, ("next", "agents", "reward")).unsqueeze(-1))
    return data
