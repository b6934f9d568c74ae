"""MASAC from TorchRL's stock parts: the stochastic actors, the centralised Q critic(s), the update.

One tanh-Gaussian actor per agent (``MultiAgentMLP`` + ``NormalParamExtractor``), one
centralised Q critic on every agent's observation and action, ``SACLoss`` with
``masac.num_qvalue_nets`` critics (1: the paper's single-Q fix for Wildlife Rescue), a
learned or fixed entropy temperature, TD(0) and ``SoftUpdate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.modules.models.multiagent import MultiAgentMLP
from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

from torchrl_pmic.experiments.networks import adam, mlp_kwargs

__all__ = ["MASAC", "build_masac"]

OBSERVATION, ACTION, REWARD = ("agents", "observation"), ("agents", "action"), ("agents", "reward")


@dataclass
class MASAC:
    """MASAC's modules, optimisers and update step, as :func:`build_masac` makes them.

    Attributes:
        policy: the stochastic actors (collection; evaluation takes their mode).
        loss (SACLoss): the actor, Q and temperature losses, with the target critics.
        actor_optim, critic_optim (torch.optim.Adam): one optimiser per side.
        alpha_optim (torch.optim.Adam or None): the temperature's, ``None`` with ``masac.fixed_alpha``.
        target_updater (SoftUpdate): the target critics' Polyak update.
        max_grad_norm (float): the gradient-norm clip, per network.
    """

    policy: ProbabilisticActor
    loss: SACLoss
    actor_optim: torch.optim.Optimizer
    critic_optim: torch.optim.Optimizer
    alpha_optim: torch.optim.Optimizer | None
    target_updater: SoftUpdate
    max_grad_norm: float

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One gradient step of the critics, the actors and the temperature on ``batch``, then the
        target update; returns the detached losses."""
        losses = self.loss(batch)
        (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
        for optim in (self.critic_optim, self.actor_optim):
            torch.nn.utils.clip_grad_norm_(optim.param_groups[0]["params"], self.max_grad_norm)
            optim.step()
            optim.zero_grad()
        if self.alpha_optim is not None:
            self.alpha_optim.step()
            self.alpha_optim.zero_grad()
        self.target_updater.step()
        return losses.detach()

    def checkpoint_entries(self) -> dict:
        """``{checkpoint key: module or optimiser}`` for :class:`~torchrl_pmic.experiments.run.Run`."""
        return {
            "policy": self.policy,
            "loss": self.loss,
            "actor_optim": self.actor_optim,
            "critic_optim": self.critic_optim,
            "alpha_optim": self.alpha_optim,
        }


def build_masac(env, cfg) -> MASAC:
    """MASAC for ``env`` from the config's ``env``, ``model``, ``train`` and ``masac`` nodes.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.envs import make_env
        >>> from torchrl_pmic.experiments.config import MASACExperimentConfig
        >>> cfg = OmegaConf.structured(MASACExperimentConfig)
        >>> masac = build_masac(make_env("vmas_simple_spread", num_envs=2), cfg)
        >>> type(masac.loss).__name__, masac.alpha_optim is not None
        ('SACLoss', True)
    """
    n_agents = cfg.env.n_agents
    obs_dim = env.observation_spec[OBSERVATION].shape[-1]
    action_spec = env.full_action_spec_unbatched[ACTION]
    action_dim = action_spec.shape[-1]
    mlp = mlp_kwargs(cfg.model, cfg.device)
    actor_net = nn.Sequential(
        MultiAgentMLP(
            obs_dim, 2 * action_dim, n_agents, centralized=False, share_params=cfg.model.share_actor_params, **mlp
        ),
        NormalParamExtractor(),
    )
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[OBSERVATION], out_keys=[("agents", "loc"), ("agents", "scale")]),
        spec=env.full_action_spec_unbatched,
        in_keys=[("agents", "loc"), ("agents", "scale")],
        out_keys=[ACTION],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )
    critic_net = MultiAgentMLP(obs_dim + action_dim, 1, n_agents, centralized=True, share_params=True, **mlp)
    critic = ValueOperator(critic_net, in_keys=[OBSERVATION, ACTION], out_keys=[("agents", "state_action_value")])
    loss = SACLoss(
        policy,
        critic,
        num_qvalue_nets=cfg.masac.num_qvalue_nets,
        alpha_init=cfg.masac.alpha_init,
        fixed_alpha=cfg.masac.fixed_alpha,
        action_spec=env.full_action_spec_unbatched,
        delay_qvalue=True,
    )
    loss.set_keys(
        state_action_value=("agents", "state_action_value"),
        action=ACTION,
        reward=REWARD,
        done=("agents", "done"),
        terminated=("agents", "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return MASAC(
        policy=policy,
        loss=loss,
        actor_optim=adam(list(loss.actor_network_params.values(True, True)), cfg.train.actor_lr),
        critic_optim=adam(list(loss.qvalue_network_params.values(True, True)), cfg.train.critic_lr),
        alpha_optim=None if cfg.masac.fixed_alpha else adam([loss.log_alpha], cfg.masac.alpha_lr),
        target_updater=SoftUpdate(loss, tau=cfg.train.tau),
        max_grad_norm=cfg.train.max_grad_norm,
    )
