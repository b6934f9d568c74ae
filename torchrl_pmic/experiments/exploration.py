"""MADDPG's exploration noise: TorchRL's exploration modules built from the config, and annealed
without their per-frame Python loop."""

from __future__ import annotations

import torch
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule

__all__ = ["anneal_noise", "build_exploration"]


def build_exploration(env, cfg, action_key=("agents", "action")):
    """The exploration noise added to the actions (annealed by the training loop, per frame).

    ``exploration.noise=ou`` (default, the authors' schedule): an Ornstein-Uhlenbeck process
    per agent and env (theta 0.15, sigma 0.2, dt 1), reset at every episode start (the env's
    ``InitTracker``), scaled by 0.3 annealed linearly to 0. ``gaussian``: N(0, sigma) per
    action, sigma annealed linearly. Either way the action is then clamped to its bounds.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.envs import make_env
        >>> from torchrl_pmic.experiments.config import MADDPGExperimentConfig
        >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
        >>> type(build_exploration(make_env("vmas_simple_spread", num_envs=2), cfg)).__name__
        'OrnsteinUhlenbeckProcessModule'
    """
    spec, explore = env.full_action_spec_unbatched, cfg.exploration
    if explore.noise == "ou":
        return OrnsteinUhlenbeckProcessModule(  # it adds its own entries to the spec: give it a copy
            spec=spec.clone(),
            action_key=action_key,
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
        action_key=action_key,
        device=cfg.device,
        sigma_init=explore.sigma_init,
        sigma_end=explore.sigma_end,
        annealing_num_steps=explore.annealing_frames,
    )


@torch.no_grad()
def anneal_noise(module, frames: int) -> None:
    """``module.step(frames)`` of an ``AdditiveGaussianModule``, ``OrnsteinUhlenbeckProcessModule`` or
    ``EGreedyModule``, in one tensor operation.

    TorchRL's ``step`` loops in Python once per frame; the linear schedule it walks is
    computed here directly, in one operation per batch.
    """
    name = "sigma" if hasattr(module, "sigma_init") else "eps"
    start, end, value = (getattr(module, f"{name}{suffix}") for suffix in ("_init", "_end", ""))
    decrement = frames * (start - end) / module.annealing_num_steps
    value.copy_(torch.maximum(torch.as_tensor(end, dtype=value.dtype), value - decrement))
