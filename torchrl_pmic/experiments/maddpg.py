"""MADDPG from TorchRL's stock parts: the actors, their exploration, the centralised critic, the update.

One deterministic tanh actor per agent (``MultiAgentMLP(centralized=False)``), one
centralised critic on every agent's observation and action (``MultiAgentMLP(centralized=True)``),
``DDPGLoss`` with target networks, TD(0) and ``SoftUpdate``; the gradient norm is clipped
per network, as the authors do.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import (
    AdditiveGaussianModule,
    OrnsteinUhlenbeckProcessModule,
    ProbabilisticActor,
    TanhDelta,
    ValueOperator,
)
from torchrl.modules.models.multiagent import MultiAgentMLP
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from torchrl_pmic.experiments.exploration import anneal_noise
from torchrl_pmic.experiments.networks import adam, mlp_kwargs

__all__ = ["MADDPG", "build_exploration", "build_maddpg", "clip_grad_norm_per_agent"]

OBSERVATION, ACTION, REWARD = ("agents", "observation"), ("agents", "action"), ("agents", "reward")


@dataclass
class MADDPG:
    """MADDPG's modules, optimisers and update step, as :func:`build_maddpg` makes them.

    Attributes:
        policy: the deterministic actors (evaluation).
        policy_explore: the actors followed by the exploration noise (collection).
        loss (DDPGLoss): the actor and critic losses, with the target networks.
        actor_optim, critic_optim (torch.optim.Adam): one optimiser per side.
        target_updater (SoftUpdate): the target networks' Polyak update.
        max_grad_norm (float): the gradient-norm clip, per network.
        per_agent_clip (bool): the actors are one network per agent (clipped each on its own).
    """

    policy: ProbabilisticActor
    policy_explore: TensorDictSequential
    loss: DDPGLoss
    actor_optim: torch.optim.Optimizer
    critic_optim: torch.optim.Optimizer
    target_updater: SoftUpdate
    max_grad_norm: float
    per_agent_clip: bool

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One gradient step of the critic and the actors on ``batch``, then the target update;
        returns the detached losses."""
        losses = self.loss(batch)
        # DDPGLoss detaches the critic inside the actor loss: one backward serves both
        (losses["loss_actor"] + losses["loss_value"]).backward()
        critic_params = self.critic_optim.param_groups[0]["params"]
        actor_params = self.actor_optim.param_groups[0]["params"]
        torch.nn.utils.clip_grad_norm_(critic_params, self.max_grad_norm)
        if self.per_agent_clip:  # MultiAgentMLP stacks the agents' actors along the first dim of every parameter
            clip_grad_norm_per_agent(actor_params, self.max_grad_norm)
        else:
            torch.nn.utils.clip_grad_norm_(actor_params, self.max_grad_norm)
        for optim in (self.critic_optim, self.actor_optim):
            optim.step()
            optim.zero_grad()
        self.target_updater.step()
        return losses.detach()

    def anneal_noise(self, frames: int) -> None:
        """Moves the exploration noise's schedule on by ``frames`` collected frames."""
        anneal_noise(self.policy_explore[-1], frames)

    def checkpoint_entries(self) -> dict:
        """``{checkpoint key: module or optimiser}`` for :class:`~torchrl_pmic.experiments.run.Run`."""
        return {
            "policy": self.policy_explore,
            "loss": self.loss,
            "actor_optim": self.actor_optim,
            "critic_optim": self.critic_optim,
        }


def build_maddpg(env, cfg) -> MADDPG:
    """MADDPG for ``env`` from the config's ``env``, ``model``, ``train`` and ``exploration`` nodes.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.envs import make_env
        >>> from torchrl_pmic.experiments.config import MADDPGExperimentConfig
        >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
        >>> maddpg = build_maddpg(make_env("vmas_simple_spread", num_envs=2), cfg)
        >>> type(maddpg.loss).__name__, type(maddpg.policy_explore[-1]).__name__
        ('DDPGLoss', 'OrnsteinUhlenbeckProcessModule')
    """
    n_agents = cfg.env.n_agents
    obs_dim = env.observation_spec[OBSERVATION].shape[-1]
    action_spec = env.full_action_spec_unbatched[ACTION]
    action_dim = action_spec.shape[-1]
    mlp = mlp_kwargs(cfg.model, cfg.device)
    actor_net = MultiAgentMLP(
        obs_dim, action_dim, n_agents, centralized=False, share_params=cfg.model.share_actor_params, **mlp
    )
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[OBSERVATION], out_keys=[("agents", "param")]),
        spec=env.full_action_spec_unbatched,
        in_keys=[("agents", "param")],
        out_keys=[ACTION],
        distribution_class=TanhDelta,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False,
    )
    policy_explore = TensorDictSequential(policy, build_exploration(env, cfg))
    critic_net = MultiAgentMLP(obs_dim + action_dim, 1, n_agents, centralized=True, share_params=True, **mlp)
    critic = ValueOperator(critic_net, in_keys=[OBSERVATION, ACTION], out_keys=[("agents", "state_action_value")])
    loss = DDPGLoss(actor_network=policy, value_network=critic, delay_actor=cfg.train.target_actor, delay_value=True)
    loss.set_keys(
        state_action_value=("agents", "state_action_value"),
        reward=REWARD,
        done=("agents", "done"),
        terminated=("agents", "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return MADDPG(
        policy=policy,
        policy_explore=policy_explore,
        loss=loss,
        actor_optim=adam(list(loss.actor_network_params.values(True, True)), cfg.train.actor_lr),
        critic_optim=adam(list(loss.value_network_params.values(True, True)), cfg.train.critic_lr),
        target_updater=SoftUpdate(loss, tau=cfg.train.tau),
        max_grad_norm=cfg.train.max_grad_norm,
        per_agent_clip=not cfg.model.share_actor_params,
    )


def build_exploration(env, cfg):
    """The exploration noise added to the actions (annealed by the training loop, per frame).

    ``exploration.noise=ou`` (default, the authors' schedule): an Ornstein-Uhlenbeck process
    per agent and env (theta 0.15, sigma 0.2, dt 1), reset at every episode start (the env's
    ``InitTracker``), scaled by 0.3 annealed linearly to 0. ``gaussian``: N(0, sigma) per
    action, sigma annealed linearly. Either way the action is then clamped to its bounds.
    """
    spec, explore = env.full_action_spec_unbatched, cfg.exploration
    if explore.noise == "ou":
        return OrnsteinUhlenbeckProcessModule(  # it adds its own entries to the spec: give it a copy
            spec=spec.clone(),
            action_key=ACTION,
            device=cfg.device,
            eps_init=explore.ou_scale_init,
            eps_end=explore.ou_scale_end,
            annealing_num_steps=explore.annealing_frames,
            theta=explore.ou_theta,
            sigma=explore.ou_sigma,
            dt=1.0,
        )
    return AdditiveGaussianModule(
        spec=spec,
        action_key=ACTION,
        device=cfg.device,
        sigma_init=explore.sigma_init,
        sigma_end=explore.sigma_end,
        annealing_num_steps=explore.annealing_frames,
    )


def clip_grad_norm_per_agent(params, max_norm: float) -> None:
    """Clips the gradient norm of each agent's network on its own, in place.

    ``params`` are the parameters of networks stacked along their first dimension (one
    entry per agent), as ``MultiAgentMLP(share_params=False)`` keeps them: agent ``a``'s
    norm is taken over ``p.grad[a]`` of every parameter ``p``, like
    ``torch.nn.utils.clip_grad_norm_`` applied to each agent's network separately.

    Examples:
        >>> import torch
        >>> weight = torch.zeros(2, 3, requires_grad=True)
        >>> weight.grad = torch.tensor([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0]])
        >>> clip_grad_norm_per_agent([weight], max_norm=1.0)
        >>> weight.grad
        tensor([[0.6000, 0.8000, 0.0000],
                [0.3000, 0.4000, 0.0000]])
    """
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    squared = sum(g.pow(2).reshape(g.shape[0], -1).sum(-1) for g in grads)
    scale = (max_norm / (squared.sqrt() + 1e-6)).clamp(max=1.0)
    for grad in grads:
        grad.mul_(scale.view(-1, *([1] * (grad.ndim - 1))))
