"""A run's environments and its collector, built from the config's ``env``, ``eval`` and ``collector`` nodes."""

from __future__ import annotations

__all__ = ["make_collector", "make_envs"]


def make_envs(cfg, **kwargs):
    """The training env (``cfg.env.num_envs`` vectorised, with the agents' episode return
    summed into ``("agents", "episode_reward")``) and the evaluation env (one episode per
    env, ``cfg.eval.episodes`` of them, its own seed).

    Everything a run would otherwise trip over later is checked first, each refusal one line
    (a ``ValueError``), before the evaluation env is built and before the run writes anything:
    the device (:func:`~torchrl_pmic.envs.check_device`); the factory's keywords, those every
    factory is called with (``num_envs``, ``seed``, ``device``) and those the config passes
    (``env.n_agents``, ``env.max_steps``, ``env.map``, ``env.kwargs``), and what it needs that
    nothing passes; the entries every example reads (:data:`~torchrl_pmic.envs.CONTRACT`) and
    those the example's loss reads (:data:`LOSS_READS`, by the config's schema: the group's
    ``done`` and ``terminated`` for MADDPG and MASAC). ``kwargs`` of the example's own
    (``continuous_actions``) are left to the factory's call: a factory without them raises
    ``TypeError`` there, as QMIX's example expects of an env without a discrete variant.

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
        >>> cfg.env.name = "torchrl.envs.libs.vmas:VmasEnv"  # a plain VmasEnv: no group done flags
        >>> cfg.env.kwargs = {"scenario": "simple_spread"}
        >>> make_envs(cfg)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: 'torchrl.envs.libs.vmas:VmasEnv' returned an env without ('agents', 'done'), ...
    """
    from torchrl.envs import InitTracker, RewardSum

    from torchrl_pmic.envs import check_device, check_env_contract, check_factory_keywords, env_factory, make_env

    check_device(cfg.device)
    factory = env_factory(cfg.env.name)
    check_factory_keywords(cfg.env.name, factory)  # num_envs, seed, device
    env_kwargs = dict(
        n_agents=cfg.env.n_agents, max_steps=cfg.env.max_steps, device=cfg.device, **cfg.env.kwargs, **kwargs
    )
    if cfg.env.map is not None:
        env_kwargs["map"] = cfg.env.map
    _check_config_keywords(cfg, factory, env_kwargs, own=kwargs)  # env.n_agents, env.max_steps, ...
    env = make_env(cfg.env.name, num_envs=cfg.env.num_envs, seed=cfg.seed, **env_kwargs)
    reader, reads = loss_reads(cfg)
    check_env_contract(cfg.env.name, env, reads, reader=reader)
    # a TransformedEnv takes them in place; any other env returns a TransformedEnv around itself
    env = env.append_transform(RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")]))
    env = env.append_transform(InitTracker())  # "is_init": the OU exploration noise restarts with each episode
    eval_env = make_env(cfg.env.name, num_envs=cfg.eval.episodes, seed=cfg.seed + 10_000, **env_kwargs)
    return env, eval_env


def loss_reads(cfg) -> tuple[str, tuple]:
    """``(reader, (spec, key) pairs)``: what the loss of the example ``cfg`` is made for reads of the env beyond
    :data:`~torchrl_pmic.envs.CONTRACT` (:data:`LOSS_READS`, by the config's schema; none for another config).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> from torchrl_pmic.experiments.config import QMIXExperimentConfig
        >>> loss_reads(OmegaConf.structured(QMIXExperimentConfig))
        ("QMIX's QMixerLoss", (('full_done_spec', 'terminated'),))
    """
    from omegaconf import OmegaConf

    schema = OmegaConf.get_type(cfg)
    for name, (reader, reads) in LOSS_READS.items():
        if isinstance(schema, type) and any(cls.__name__ == name for cls in schema.__mro__):
            return reader, reads
    return "the examples", ()


_GROUP_FLAGS = (("full_done_spec", ("agents", "done")), ("full_done_spec", ("agents", "terminated")))
#: what each example's loss reads of the env beyond :data:`~torchrl_pmic.envs.CONTRACT`, by the name of the
#: example's config class: MADDPG's ``DDPGLoss`` and MASAC's ``SACLoss`` read the group's done and terminated
#: flags beside the agents' rewards (``set_keys(done=("agents", "done"), terminated=("agents", "terminated"))``);
#: QMIX's ``QMixerLoss`` the root's terminated flag, beside the team reward (SMACv2 has root flags only); the
#: group's are :data:`torchrl_pmic.envs.GROUP_DONE_FLAGS`
LOSS_READS: dict[str, tuple[str, tuple]] = {
    "MADDPGExperimentConfig": ("MADDPG's DDPGLoss", _GROUP_FLAGS),
    "MASACExperimentConfig": ("MASAC's SACLoss", _GROUP_FLAGS),
    "QMIXExperimentConfig": ("QMIX's QMixerLoss", (("full_done_spec", "terminated"),)),
}


def _check_config_keywords(cfg, factory, passed: dict, *, own: dict) -> None:
    """The factory takes every keyword the config passes (``passed`` less the example's ``own``), and needs none
    that nothing passes; one line naming the option and the fix."""
    from torchrl_pmic.envs import FACTORY_KEYWORDS, refused_keywords, required_keywords, signature_of

    name = cfg.env.name
    options = {"n_agents": "env.n_agents", "max_steps": "env.max_steps", "map": "env.map"}
    from_config = [key for key in passed if key not in own and key not in FACTORY_KEYWORDS]
    for keyword in refused_keywords(factory, from_config):
        option = options.get(keyword, f"+env.kwargs.{keyword}")
        raise ValueError(
            f"{name!r} takes no {keyword} keyword, which the config passes it ({option}={passed[keyword]}): add "
            f"{keyword} to its keywords, or **kwargs to take those it does not use (its signature is "
            f"{signature_of(factory)}; docs/adding-an-environment.md)"
        )
    for keyword in required_keywords(factory):
        if keyword not in passed and keyword not in FACTORY_KEYWORDS:
            raise ValueError(
                f"{name!r} needs a {keyword} keyword, which nothing passes it: set +env.kwargs.{keyword}=<value>, "
                f"or give it a default (its signature is {signature_of(factory)})"
            )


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
