"""Structured (dataclass) configs for the examples, registered in Hydra's ConfigStore.

Hydra checks every override against these schemas: a mistyped key or a value of
the wrong type is refused before anything runs. :func:`check_config` adds the
checks a type cannot express (ranges, divisibility, known names).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore


@dataclass
class EnvConfig:
    name: str = "vmas_simple_spread"  # a key of torchrl_pmic.envs.ENVS
    num_envs: int = 32  # vectorised training envs
    max_steps: int = 25  # episode length (a truncation)
    n_agents: int = 3
    map: Optional[str] = None  # SMAC map (env=smacv2 only), e.g. 3s5z
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to the env factory


@dataclass
class ModelConfig:
    hidden: int = 64  # units per hidden layer (actors and critic)
    depth: int = 2
    cells: Optional[list[int]] = None  # per-layer sizes, e.g. [200, 100]; overrides hidden and depth
    activation: str = "relu"  # relu | tanh
    share_actor_params: bool = False  # one actor for all agents


@dataclass
class CollectorConfig:
    frames_per_batch: int = 3200  # a multiple of env.num_envs and of train.frames_per_update


@dataclass
class TrainConfig:
    batch_size: int = 1024
    frames_per_update: int = 100  # one gradient step per this many env frames
    replay_size: int = 1_000_000
    warmup_frames: int = 1024  # no update before this many frames
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    gamma: float = 0.95
    tau: float = 0.001
    max_grad_norm: float = 0.5
    target_actor: bool = True  # MADDPG's target policies (TorchRL's own script has none)


@dataclass
class ExplorationConfig:
    # ou (the authors' code): an Ornstein-Uhlenbeck process per agent (theta, sigma, dt 1, reset
    # every episode) scaled by ou_scale_init -> ou_scale_end; gaussian: N(0, sigma) per agent,
    # sigma_init -> sigma_end. Both anneal linearly over annealing_frames (625k: the authors'
    # 25,000 episodes of 25 steps).
    noise: str = "ou"  # ou | gaussian
    annealing_frames: int = 625_000
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    ou_scale_init: float = 0.3
    ou_scale_end: float = 0.0
    sigma_init: float = 0.5  # gaussian only
    sigma_end: float = 0.05


@dataclass
class MINEConfig:
    bound: str = "jsd"  # jsd (the paper's Eq. 7) | dv
    hidden: int = 64  # the paper: 64 on MPE, 100 on MA-MuJoCo (hidden and embedding width)
    activate_embeddings: bool = True  # the authors' Leaky ReLU on the embeddings; false: linear output
    marginals: Optional[int] = None  # None: every other sample of the batch


@dataclass
class CLUBConfig:
    hidden: int = 32
    log_var_bound: float = 1.0  # log-variance in (-b, b); 1.0 is the authors' plain tanh


@dataclass
class PMICConfig:
    enabled: bool = True  # false: plain MADDPG, everything else identical
    alpha: float = 0.01  # weight of MINE (maximised on D+)
    beta: float = 0.1  # weight of CLUB (minimised on D-)
    dual_buffer: bool = True  # false: the "w/o Du-PCB" ablation, both estimators train on D
    positive_capacity: int = 1000  # transitions
    negative_capacity: int = 1000
    window: int = 1000  # M, episodes in the moving-mean threshold
    segment_length: Optional[int] = None  # route fixed-length segments (the paper's 50 on MA-MuJoCo)
    warmup: int = 500  # D+ transitions before the bonus switches on
    interval: int = 1  # k: estimator updates every k MADDPG updates
    lr: float = 1e-4
    batch_size: int = 1024  # estimator batch, drawn with replacement
    mine: MINEConfig = field(default_factory=MINEConfig)
    club: CLUBConfig = field(default_factory=CLUBConfig)


@dataclass
class EvalConfig:
    interval_frames: int = 50_000  # 0 disables evaluation
    episodes: int = 32  # deterministic episodes per evaluation (vectorised)


@dataclass
class LoggerConfig:
    backend: str = "csv"  # csv | wandb | tensorboard | none
    project: str = "torchrl-pmic"
    mode: str = "offline"  # wandb only: offline | online


@dataclass
class CheckpointConfig:
    enabled: bool = True  # false: no checkpoint at all (benchmarks)
    interval_frames: int = 250_000  # 0: only at the end
    keep: int = 2  # checkpoints kept on disk


@dataclass
class MADDPGPMICConfig:
    seed: int = 0
    device: str = "cpu"
    threads: Optional[int] = None  # torch.set_num_threads; default: the launcher's cpus_per_task, else torch's
    total_frames: int = 640_000  # 200 batches of 3200: about 4 minutes here with PMIC on
    resume: Optional[str] = None  # a run directory or a checkpoint directory
    progress: bool = True  # the tqdm bar
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    pmic: PMICConfig = field(default_factory=PMICConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)


@dataclass
class QMIXConfig:
    mixer: str = "qmix"  # qmix | vdn
    mixing_embed_dim: int = 32
    lr: float = 5e-4  # the agents' Q-networks and the mixer (train.actor_lr/critic_lr are MADDPG's)
    eps_init: float = 1.0  # epsilon-greedy collection, annealed linearly
    eps_end: float = 0.05
    eps_annealing_frames: int = 300_000


@dataclass
class QMIXPMICConfig(MADDPGPMICConfig):
    """examples/qmix_pmic.py: the MADDPG schema's shared nodes plus ``qmix``."""

    total_frames: int = 480_000
    qmix: QMIXConfig = field(default_factory=QMIXConfig)


@dataclass
class MASACConfig:
    num_qvalue_nets: int = 2  # 1: single Q, the paper's fix for Wildlife Rescue (its appendix)
    alpha_init: float = 1.0  # SAC's entropy temperature
    fixed_alpha: bool = False
    alpha_lr: float = 3e-4


@dataclass
class MASACPMICConfig(MADDPGPMICConfig):
    """examples/masac_pmic.py: the MADDPG schema's shared nodes plus ``masac``."""

    masac: MASACConfig = field(default_factory=MASACConfig)


#: The paper's alpha and beta for PMIC on SMAC (its table "Selection of alpha, beta on SMAC").
SMAC_WEIGHTS = {"MMM2": (0.0001, 0.0001), "MMM": (0.0001, 0.001), "2s3z": (0.001, 0.1),
                "3s_vs_5z": (0.001, 0.01), "3s5z": (0.001, 0.01), "10m_vs_11m": (0.01, 0.01)}


def smac_weight(map_name: str, which: str) -> float:
    """The paper's ``alpha`` or ``beta`` for a SMAC map (the ``smac_weight`` resolver of conf/env/smacv2.yaml)."""
    if map_name not in SMAC_WEIGHTS:
        raise ValueError(f"env.map: the paper gives alpha and beta for {sorted(SMAC_WEIGHTS)}, got {map_name!r}; "
                         f"set pmic.alpha and pmic.beta yourself for other maps.")
    return SMAC_WEIGHTS[map_name][("alpha", "beta").index(which)]


def register_configs() -> None:
    """Registers the schemas (``maddpg_pmic_schema``, ``qmix_pmic_schema``, ``masac_pmic_schema``,
    the group schemas) and the ``smac_weight`` resolver."""
    from omegaconf import OmegaConf

    cs = ConfigStore.instance()
    cs.store(name="maddpg_pmic_schema", node=MADDPGPMICConfig)
    cs.store(name="qmix_pmic_schema", node=QMIXPMICConfig)
    cs.store(name="masac_pmic_schema", node=MASACPMICConfig)
    if not OmegaConf.has_resolver("smac_weight"):
        OmegaConf.register_new_resolver("smac_weight", smac_weight)
    cs.store(group="env", name="env_schema", node=EnvConfig, package="env")
    cs.store(group="logger", name="logger_schema", node=LoggerConfig, package="logger")


#: Shared options an example does not read, with what it reads instead. The schemas share
#: their nodes (and conf/env/ sets some of these for MADDPG), so they exist in every
#: config; setting one on the command line of the wrong example is refused.
UNUSED_OPTIONS = {
    "qmix": {
        "train.actor_lr": "QMIX's learning rate is qmix.lr",
        "train.critic_lr": "QMIX's learning rate is qmix.lr",
        "train.target_actor": "QMIX has no actor (its target network is always on)",
        "model.share_actor_params": "QMIX's agents always share one Q-network",
        "exploration": "QMIX explores epsilon-greedily: qmix.eps_init, qmix.eps_end, qmix.eps_annealing_frames",
    },
    "masac": {
        "train.target_actor": "SAC has no target actor",
        "exploration": "MASAC explores with its stochastic policy (masac.alpha_init, masac.fixed_alpha)",
    },
}


def check_config(cfg, overrides=()) -> None:
    """Refuses what the schema's types allow but the run cannot use.

    Args:
        cfg: the composed config.
        overrides (list of str, optional): the command line's overrides
            (``HydraConfig.get().overrides.task``); one that sets an option this
            example does not read (:data:`UNUSED_OPTIONS`) is refused.

    Raises:
        ValueError: one line naming the option, what was expected and what came.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> cfg = OmegaConf.structured(QMIXPMICConfig)
        >>> check_config(cfg, overrides=["qmix.lr=0.001"])
        >>> check_config(cfg, overrides=["train.actor_lr=0.001"])
        Traceback (most recent call last):
        ...
        ValueError: train.actor_lr=0.001: this example does not read train.actor_lr (QMIX's learning rate is qmix.lr)
    """
    from torchrl_pmic.envs import ENVS

    def need(ok: bool, message: str) -> None:
        if not ok:
            raise ValueError(message)

    unused = {option: instead for node, options in UNUSED_OPTIONS.items() if node in cfg
              for option, instead in options.items()}
    if unused and overrides:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        for override, parsed in zip(overrides, OverridesParser.create().parse_overrides(list(overrides))):
            key = parsed.key_or_group
            for option, instead in unused.items():
                need(key != option and not key.startswith(option + "."),
                     f"{override}: this example does not read {key} ({instead})")

    need(cfg.env.name in ENVS, f"env.name must be one of {sorted(ENVS)}, got {cfg.env.name!r}")
    for name in ("env.num_envs", "env.max_steps", "env.n_agents", "collector.frames_per_batch",
                 "train.batch_size", "train.frames_per_update", "train.replay_size", "total_frames",
                 "pmic.positive_capacity", "pmic.negative_capacity", "pmic.window", "pmic.interval",
                 "pmic.batch_size", "eval.episodes", "model.hidden", "model.depth"):
        value = _get(cfg, name)
        need(value >= 1, f"{name} must be >= 1, got {value}")
    for name in ("pmic.alpha", "pmic.beta", "pmic.warmup", "train.warmup_frames",
                 "eval.interval_frames", "checkpoint.interval_frames", "pmic.lr",
                 "train.actor_lr", "train.critic_lr", "train.max_grad_norm"):
        value = _get(cfg, name)
        need(value >= 0, f"{name} must be >= 0, got {value}")
    need(cfg.threads is None or cfg.threads >= 1, f"threads must be >= 1 or null, got {cfg.threads}")
    need(0 < cfg.train.gamma <= 1, f"train.gamma must be in (0, 1], got {cfg.train.gamma}")
    need(0 < cfg.train.tau <= 1, f"train.tau must be in (0, 1], got {cfg.train.tau}")
    need(
        cfg.train.batch_size <= cfg.train.replay_size,
        f"train.batch_size ({cfg.train.batch_size}) must not exceed the replay capacity "
        f"train.replay_size ({cfg.train.replay_size})",
    )
    fpb = cfg.collector.frames_per_batch
    need(
        fpb % cfg.env.num_envs == 0,
        f"collector.frames_per_batch ({fpb}) must be a multiple of env.num_envs ({cfg.env.num_envs})",
    )
    need(
        fpb % cfg.train.frames_per_update == 0,
        f"collector.frames_per_batch ({fpb}) must be a multiple of train.frames_per_update "
        f"({cfg.train.frames_per_update})",
    )
    need(cfg.pmic.segment_length is None or cfg.pmic.segment_length >= 1,
         f"pmic.segment_length must be >= 1 or null, got {cfg.pmic.segment_length}")
    need(cfg.model.cells is None or (len(cfg.model.cells) >= 1 and min(cfg.model.cells) >= 1),
         f"model.cells must be a non-empty list of positive sizes or null, got {cfg.model.cells}")
    need(cfg.model.activation in ("relu", "tanh"),
         f"model.activation must be relu or tanh, got {cfg.model.activation!r}")
    need(cfg.pmic.mine.bound in ("jsd", "dv"), f"pmic.mine.bound must be jsd or dv, got {cfg.pmic.mine.bound!r}")
    need(cfg.pmic.club.log_var_bound > 0,
         f"pmic.club.log_var_bound must be > 0, got {cfg.pmic.club.log_var_bound}")
    exploration = cfg.exploration
    need(exploration.noise in ("ou", "gaussian"),
         f"exploration.noise must be ou or gaussian, got {exploration.noise!r}")
    need(exploration.annealing_frames >= 1,
         f"exploration.annealing_frames must be >= 1, got {exploration.annealing_frames}")
    for init, end in (("ou_scale_init", "ou_scale_end"), ("sigma_init", "sigma_end")):
        need(0 <= exploration[end] <= exploration[init],
             f"need 0 <= exploration.{end} <= exploration.{init}, got {exploration[end]} and {exploration[init]}")
    need(cfg.logger.backend in ("csv", "wandb", "tensorboard", "none"),
         f"logger.backend must be csv, wandb, tensorboard or none, got {cfg.logger.backend!r}")
    need(cfg.logger.mode in ("offline", "online"), f"logger.mode must be offline or online, got {cfg.logger.mode!r}")
    episode_frames = cfg.env.num_envs * cfg.env.max_steps
    need(
        fpb % episode_frames == 0,
        f"collector.frames_per_batch ({fpb}) must be a multiple of env.num_envs * env.max_steps "
        f"({episode_frames}), so that batches (and checkpoints) end on episode boundaries",
    )
    if "qmix" in cfg:
        need(cfg.qmix.mixer in ("qmix", "vdn"), f"qmix.mixer must be qmix or vdn, got {cfg.qmix.mixer!r}")
        need(0 <= cfg.qmix.eps_end <= cfg.qmix.eps_init <= 1,
             f"need 0 <= qmix.eps_end <= qmix.eps_init <= 1, got {cfg.qmix.eps_end} and {cfg.qmix.eps_init}")
        need(cfg.qmix.eps_annealing_frames >= 1,
             f"qmix.eps_annealing_frames must be >= 1, got {cfg.qmix.eps_annealing_frames}")
        need(cfg.qmix.lr > 0, f"qmix.lr must be > 0, got {cfg.qmix.lr}")
    if "masac" in cfg:
        need(cfg.masac.num_qvalue_nets >= 1, f"masac.num_qvalue_nets must be >= 1, got {cfg.masac.num_qvalue_nets}")
        need(cfg.masac.alpha_init > 0, f"masac.alpha_init must be > 0, got {cfg.masac.alpha_init}")


def _get(cfg, dotted: str):
    value = cfg
    for part in dotted.split("."):
        value = getattr(value, part)
    return value
