"""A run's environments and its collector, built from the config's ``env``, ``eval`` and ``collector`` nodes."""

from __future__ import annotations

__all__ = ["make_collector", "make_envs"]


def make_envs(cfg, **kwargs):
    """The training env (``cfg.env.num_envs`` vectorised, with the agents' episode return
    summed into ``("agents", "episode_reward")``) and the evaluation env (one episode per
    env, ``cfg.eval.episodes`` of them, its own seed).

    Args:
        cfg: the example's config (``seed``, ``device``, ``env``, ``eval`` nodes).
        **kwargs: passed to both factories on top of ``cfg.env`` (e.g. ``continuous_actions``).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.experiments.config import MADDPGExperimentConfig
        >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
        >>> env, eval_env = make_envs(cfg)
        >>> env.batch_size, eval_env.batch_size
        (torch.Size([128]), torch.Size([32]))
    """
    from torchrl.envs import InitTracker, RewardSum

    from torchrl_pmic.envs import make_env

    env_kwargs = dict(
        n_agents=cfg.env.n_agents, max_steps=cfg.env.max_steps, device=cfg.device, **cfg.env.kwargs, **kwargs
    )
    if cfg.env.map is not None:
        env_kwargs["map"] = cfg.env.map
    env = make_env(cfg.env.name, num_envs=cfg.env.num_envs, seed=cfg.seed, **env_kwargs)
    env.append_transform(RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")]))
    env.append_transform(InitTracker())  # "is_init": the OU exploration noise restarts with each episode
    eval_env = make_env(cfg.env.name, num_envs=cfg.eval.episodes, seed=cfg.seed + 10_000, **env_kwargs)
    return env, eval_env


def make_collector(env, policy, cfg):
    """TorchRL's ``Collector`` of ``cfg.collector.frames_per_batch`` frames per batch, without end.

    :meth:`~torchrl_pmic.experiments.run.Run.batches` counts the frames and stops at
    ``total_frames``; it builds the collector anew after each checkpoint, so pass it
    ``lambda: make_collector(env, policy, cfg)``.
    """
    from torchrl.collectors import Collector

    return Collector(
        env,
        policy,
        frames_per_batch=cfg.collector.frames_per_batch,
        total_frames=-1,
        device=cfg.device,
        auto_register_policy_transforms=False,
    )
