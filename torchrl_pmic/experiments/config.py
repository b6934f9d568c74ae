"""The examples' structured (dataclass) configs, each node validating itself, registered in Hydra.

Hydra checks every override against these schemas: a mistyped key, a key the example
does not have (QMIX has no ``exploration`` node and no ``train.actor_lr``) or a value of
the wrong type is refused before anything runs. Each node then checks what a type
cannot express (ranges, known names) in its :meth:`Node.check`, and each example's
config checks what ties its nodes together; :func:`check_config` runs them all.

The three examples share :class:`ExperimentConfig` (env, collector, PMIC, evaluation,
logger, checkpoints) and add their algorithm's nodes: :class:`MADDPGExperimentConfig`,
:class:`QMIXExperimentConfig`, :class:`MASACExperimentConfig`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Optional

from hydra.core.config_store import ConfigStore

__all__ = [
    "ActorCriticModelConfig",
    "ActorCriticTrainConfig",
    "CLUBConfig",
    "CheckpointConfig",
    "CollectorConfig",
    "EnvConfig",
    "EvalConfig",
    "ExperimentConfig",
    "ExplorationConfig",
    "LoggerConfig",
    "MADDPGExperimentConfig",
    "MADDPGTrainConfig",
    "MASACConfig",
    "MASACExperimentConfig",
    "MINEConfig",
    "ModelConfig",
    "Node",
    "PMICConfig",
    "QMIXConfig",
    "QMIXExperimentConfig",
    "TrainConfig",
    "check_config",
    "errors_as_one_line",
    "load_run_config",
    "register_configs",
    "smac_weight",
]


def _need(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def _one_of(allowed: tuple[str, ...]) -> str:
    """``("a", "b", "c")`` -> ``"a, b or c"``."""
    return " or ".join([", ".join(allowed[:-1]), allowed[-1]] if len(allowed) > 1 else allowed)


@dataclass
class Node:
    """A config node that validates itself (the base of every config dataclass here).

    The class attributes name its fields by rule; :meth:`check_more` holds the rest.

    Attributes:
        AT_LEAST_ONE: fields that must be >= 1.
        NON_NEGATIVE: fields that must be >= 0.
        CHOICES: ``{field: allowed values}``.
        RENAMED: ``{former field: its new name}``; the former field stays in the schema as
            ``None`` so that setting it gets an error naming the new one.
    """

    AT_LEAST_ONE: ClassVar[tuple[str, ...]] = ()
    NON_NEGATIVE: ClassVar[tuple[str, ...]] = ()
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {}
    RENAMED: ClassVar[dict[str, str]] = {}

    @classmethod
    def check(cls, node, path: str) -> None:
        """Raises ``ValueError`` naming the option (``path.field``), what was expected and what came."""
        name = (lambda key: f"{path}.{key}") if path else (lambda key: key)
        known = {option.name for option in fields(cls)}
        current = sorted(known - set(cls.RENAMED))
        for key in node:  # Hydra's "+key=value" adds what the schema does not have
            _need(
                key in known,
                f"{name(key)}: this example has no such option (its {path or 'config'} "
                f"is {cls.__name__}: {', '.join(current)})",
            )
        for old, new in cls.RENAMED.items():
            _need(node[old] is None, f"{name(old)} is now {name(new)}; set {name(new)}={node[old]} instead")
        for key in cls.AT_LEAST_ONE:
            _need(node[key] >= 1, f"{name(key)} must be >= 1, got {node[key]}")
        for key in cls.NON_NEGATIVE:
            _need(node[key] >= 0, f"{name(key)} must be >= 0, got {node[key]}")
        for key, allowed in cls.CHOICES.items():
            _need(node[key] in allowed, f"{name(key)} must be {_one_of(allowed)}, got {node[key]!r}")
        cls.check_more(node, name)

    @classmethod
    def check_more(cls, node, name) -> None:
        """The node's checks beyond the tables; ``name(field)`` is the option's full name."""


# ---------------------------------------------------------------- shared nodes
@dataclass
class EnvConfig(Node):
    name: str = "vmas_simple_spread"  # a key of torchrl_pmic.envs.ENVS
    num_envs: int = 128  # vectorised training envs (3200-frame batches: one 25-step episode of each)
    max_steps: int = 25  # episode length (a truncation)
    n_agents: int = 3
    map: Optional[str] = None  # SMAC map (env=smacv2 only), e.g. 3s5z
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to the env factory

    AT_LEAST_ONE = ("num_envs", "max_steps", "n_agents")

    @classmethod
    def check_more(cls, node, name) -> None:
        from torchrl_pmic.envs import ENVS

        _need(node.name in ENVS, f"{name('name')} must be one of {sorted(ENVS)}, got {node.name!r}")


@dataclass
class ModelConfig(Node):
    hidden: int = 64  # units per hidden layer
    depth: int = 2
    cells: Optional[list[int]] = None  # per-layer sizes, e.g. [200, 100]; overrides hidden and depth
    activation: str = "relu"  # relu | tanh
    fast_tanh: bool = True  # with tanh, on the CPU as 2 sigmoid(2x) - 1 (torchrl_pmic.activations); false: nn.Tanh

    AT_LEAST_ONE = ("hidden", "depth")
    CHOICES = {"activation": ("relu", "tanh")}

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(
            node.cells is None or (len(node.cells) >= 1 and min(node.cells) >= 1),
            f"{name('cells')} must be a non-empty list of positive sizes or null, got {node.cells}",
        )


@dataclass
class ActorCriticModelConfig(ModelConfig):
    share_actor_params: bool = False  # one actor for all agents


@dataclass
class CollectorConfig(Node):
    frames_per_batch: int = 3200  # a multiple of env.num_envs * env.max_steps and of train.frames_per_update

    AT_LEAST_ONE = ("frames_per_batch",)


@dataclass
class TrainConfig(Node):
    batch_size: int = 1024
    frames_per_update: int = 100  # one gradient step per this many env frames
    replay_size: int = 1_000_000
    warmup_frames: int = 1024  # no update before this many frames
    gamma: float = 0.95
    tau: float = 0.001
    max_grad_norm: float = 0.5

    AT_LEAST_ONE = ("batch_size", "frames_per_update", "replay_size")
    NON_NEGATIVE: ClassVar[tuple[str, ...]] = ("warmup_frames", "max_grad_norm")

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(0 < node.gamma <= 1, f"{name('gamma')} must be in (0, 1], got {node.gamma}")
        _need(0 < node.tau <= 1, f"{name('tau')} must be in (0, 1], got {node.tau}")
        _need(
            node.batch_size <= node.replay_size,
            f"{name('batch_size')} ({node.batch_size}) must not exceed the replay capacity "
            f"{name('replay_size')} ({node.replay_size})",
        )


@dataclass
class ActorCriticTrainConfig(TrainConfig):
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3

    NON_NEGATIVE = TrainConfig.NON_NEGATIVE + ("actor_lr", "critic_lr")


@dataclass
class MADDPGTrainConfig(ActorCriticTrainConfig):
    target_actor: bool = True  # MADDPG's target policies (TorchRL's own script has none)


@dataclass
class MINEConfig(Node):
    bound: str = "jsd"  # jsd (the paper's Eq. 7) | dv
    hidden: int = 64  # the encoders' hidden width; the paper: 64 on MPE, 100 on MA-MuJoCo
    embed_dim: int = 64  # the embeddings' width (the paper sets it to the hidden width)
    activate_embeddings: bool = True  # the authors' Leaky ReLU on the embeddings; false: linear output
    marginals: Optional[int] = None  # None: every other sample of the batch
    fused: bool = True  # all pairs in one autograd node (jsd, marginals=None); false: the plain tensor path
    # the fused forward's row sums: softplus (torch's, the arithmetic of every committed campaign run) |
    # sigmoid_products (relu(T) - log sigmoid(|T|), faster; same values up to float reassociation, but another
    # run bit for bit: an option until the pre-registered campaigns that reuse committed runs have finished)
    row_sums: str = "softplus"

    AT_LEAST_ONE = ("hidden", "embed_dim")
    CHOICES = {"bound": ("jsd", "dv"), "row_sums": ("sigmoid_products", "softplus")}

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(
            node.marginals is None or node.marginals >= 1,
            f"{name('marginals')} must be >= 1 or null, got {node.marginals}",
        )


@dataclass
class CLUBConfig(Node):
    hidden: int = 32
    log_var_bound: float = 1.0  # log-variance in (-b, b); 1.0 is the authors' plain tanh

    AT_LEAST_ONE = ("hidden",)

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(node.log_var_bound > 0, f"{name('log_var_bound')} must be > 0, got {node.log_var_bound}")


@dataclass
class PMICConfig(Node):
    enabled: bool = True  # false: the plain algorithm, everything else identical
    alpha: float = 0.01  # weight of MINE (maximised on D+)
    beta: float = 0.1  # weight of CLUB (minimised on D-)
    dual_buffer: bool = True  # false: the "w/o Du-PCB" ablation, both estimators train on D
    positive_capacity: int = 1000  # transitions
    negative_capacity: int = 1000
    window: int = 1000  # M, episodes in the moving-mean threshold
    segment_length: Optional[int] = None  # route fixed-length segments (the paper's 50 on MA-MuJoCo)
    warmup_transitions: int = 500  # D+ transitions (not frames) before the bonus switches on
    estimator_interval: int = 1  # k: the estimators train every k updates of the algorithm
    lr: float = 1e-4
    batch_size: int = 1024  # estimator batch, drawn with replacement
    scale_free: bool = False  # each MI term over its running RMS (a departure: alpha, beta in reward units)
    scale_momentum: float = 0.99  # the running RMS's decay per sampled batch
    mine: MINEConfig = field(default_factory=MINEConfig)
    club: CLUBConfig = field(default_factory=CLUBConfig)
    warmup: Optional[int] = None  # renamed warmup_transitions
    interval: Optional[int] = None  # renamed estimator_interval

    AT_LEAST_ONE = ("positive_capacity", "negative_capacity", "window", "estimator_interval", "batch_size")
    NON_NEGATIVE = ("alpha", "beta", "warmup_transitions", "lr")
    RENAMED = {"warmup": "warmup_transitions", "interval": "estimator_interval"}

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(
            0 <= node.scale_momentum < 1,
            f"{name('scale_momentum')} must be in [0, 1), got {node.scale_momentum}",
        )
        _need(
            node.segment_length is None or node.segment_length >= 1,
            f"{name('segment_length')} must be >= 1 or null, got {node.segment_length}",
        )


@dataclass
class EvalConfig(Node):
    interval_frames: int = 50_000  # 0 disables evaluation
    episodes: int = 32  # deterministic episodes per evaluation (vectorised)

    AT_LEAST_ONE = ("episodes",)
    NON_NEGATIVE = ("interval_frames",)


@dataclass
class LoggerConfig(Node):
    backend: str = "csv"  # csv | wandb | tensorboard | none
    project: str = "torchrl-pmic"
    mode: str = "offline"  # wandb only: offline | online

    CHOICES = {"backend": ("csv", "wandb", "tensorboard", "none"), "mode": ("offline", "online")}


@dataclass
class CheckpointConfig(Node):
    enabled: bool = True  # false: no checkpoint at all (benchmarks)
    interval_frames: int = 250_000  # 0: only at the end
    keep: int = 2  # checkpoints kept on disk

    AT_LEAST_ONE = ("keep",)
    NON_NEGATIVE = ("interval_frames",)


# ---------------------------------------------------------------- the algorithms' own nodes
@dataclass
class ExplorationConfig(Node):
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

    AT_LEAST_ONE = ("annealing_frames",)
    CHOICES = {"noise": ("ou", "gaussian")}

    @classmethod
    def check_more(cls, node, name) -> None:
        for init, end in (("ou_scale_init", "ou_scale_end"), ("sigma_init", "sigma_end")):
            _need(
                0 <= node[end] <= node[init], f"need 0 <= {name(end)} <= {name(init)}, got {node[end]} and {node[init]}"
            )


@dataclass
class QMIXConfig(Node):
    mixer: str = "qmix"  # qmix | vdn
    mixing_embed_dim: int = 32
    lr: float = 5e-4  # the agents' Q-network and the mixer
    eps_init: float = 1.0  # epsilon-greedy collection, annealed linearly
    eps_end: float = 0.05
    eps_annealing_frames: int = 300_000

    AT_LEAST_ONE = ("mixing_embed_dim", "eps_annealing_frames")
    CHOICES = {"mixer": ("qmix", "vdn")}

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(
            0 <= node.eps_end <= node.eps_init <= 1,
            f"need 0 <= {name('eps_end')} <= {name('eps_init')} <= 1, got {node.eps_end} and {node.eps_init}",
        )
        _need(node.lr > 0, f"{name('lr')} must be > 0, got {node.lr}")


@dataclass
class MASACConfig(Node):
    num_qvalue_nets: int = 2  # 1: single Q, the paper's fix for Wildlife Rescue (its appendix)
    alpha_init: float = 1.0  # SAC's entropy temperature
    fixed_alpha: bool = False
    alpha_lr: float = 3e-4

    AT_LEAST_ONE = ("num_qvalue_nets",)

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(node.alpha_init > 0, f"{name('alpha_init')} must be > 0, got {node.alpha_init}")


# ---------------------------------------------------------------- the examples' configs
@dataclass
class ExperimentConfig(Node):
    """What every example's config holds; its checks tie the nodes together."""

    seed: int = 0
    device: str = "cpu"
    threads: Optional[int] = None  # torch.set_num_threads; default: the launcher's cpus_per_task, else torch's
    keep_freed_memory: bool = True  # glibc's malloc keeps freed blocks up to 32 MiB (experiments/memory.py)
    total_frames: int = 640_000  # at least one collector batch
    resume: Optional[str] = None  # a run directory, a checkpoint directory, or auto (this run's own, if any)
    resume_force: bool = False  # resume state made with other code (another commit): continue anyway, recorded
    progress: bool = True  # the tqdm bar
    env: EnvConfig = field(default_factory=EnvConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    pmic: PMICConfig = field(default_factory=PMICConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)

    AT_LEAST_ONE = ("total_frames",)

    @classmethod
    def check_more(cls, node, name) -> None:
        from torchrl_pmic.experiments.checkpoint import latest_checkpoint

        _need(node.threads is None or node.threads >= 1, f"threads must be >= 1 or null, got {node.threads}")
        fpb, env = node.collector.frames_per_batch, node.env
        _need(
            fpb % env.num_envs == 0,
            f"collector.frames_per_batch ({fpb}) must be a multiple of env.num_envs ({env.num_envs})",
        )
        _need(
            fpb % node.train.frames_per_update == 0,
            f"collector.frames_per_batch ({fpb}) must be a multiple of train.frames_per_update "
            f"({node.train.frames_per_update})",
        )
        episode_frames = env.num_envs * env.max_steps
        _need(
            fpb % episode_frames == 0,
            f"collector.frames_per_batch ({fpb}) must be a multiple of env.num_envs * env.max_steps "
            f"({episode_frames}), so that batches (and checkpoints) end on episode boundaries",
        )
        _need(
            node.total_frames >= fpb,
            f"total_frames ({node.total_frames}) must be at least one collector batch "
            f"(collector.frames_per_batch={fpb}): runs train in whole batches",
        )
        if node.resume is not None and node.resume != "auto":
            try:
                latest_checkpoint(node.resume)
            except FileNotFoundError as err:
                raise ValueError(str(err)) from None


@dataclass
class MADDPGExperimentConfig(ExperimentConfig):
    """examples/maddpg_pmic.py (``conf/config.yaml``)."""

    model: ActorCriticModelConfig = field(default_factory=ActorCriticModelConfig)
    train: MADDPGTrainConfig = field(default_factory=MADDPGTrainConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)


@dataclass
class QMIXExperimentConfig(ExperimentConfig):
    """examples/qmix_pmic.py (``conf/qmix_pmic.yaml``)."""

    total_frames: int = 480_000
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    qmix: QMIXConfig = field(default_factory=QMIXConfig)


@dataclass
class MASACExperimentConfig(ExperimentConfig):
    """examples/masac_pmic.py (``conf/masac_pmic.yaml``)."""

    model: ActorCriticModelConfig = field(default_factory=ActorCriticModelConfig)
    train: ActorCriticTrainConfig = field(default_factory=ActorCriticTrainConfig)
    masac: MASACConfig = field(default_factory=MASACConfig)


# ---------------------------------------------------------------- checking and registering
def check_config(cfg) -> None:
    """Runs every node's :meth:`Node.check`, inner nodes first, then the example's own.

    Args:
        cfg: the composed config (a structured ``DictConfig`` of one of the example configs).

    Raises:
        ValueError: one line naming the option, what was expected and what came.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> cfg = OmegaConf.structured(QMIXExperimentConfig)
        >>> check_config(cfg)
        >>> cfg.qmix.mixer = "qtran"
        >>> check_config(cfg)
        Traceback (most recent call last):
        ...
        ValueError: qmix.mixer must be qmix or vdn, got 'qtran'
    """
    from omegaconf import OmegaConf

    schema = OmegaConf.get_type(cfg)
    if not (isinstance(schema, type) and issubclass(schema, ExperimentConfig)):
        raise TypeError(
            "check_config needs a structured config of an example's config class (e.g. "
            f"OmegaConf.structured(MADDPGExperimentConfig), or what Hydra composes), got one of type {schema!r}"
        )
    for path, node, schema in _nodes(cfg, ""):
        schema.check(node, path)


def _nodes(cfg, path: str) -> Iterator[tuple[str, Any, type[Node]]]:
    from omegaconf import DictConfig, OmegaConf

    for key in cfg:
        child = cfg[key]
        if isinstance(child, DictConfig):
            yield from _nodes(child, f"{path}.{key}" if path else str(key))
    schema = OmegaConf.get_type(cfg)
    if isinstance(schema, type) and issubclass(schema, Node):
        yield path, cfg, schema


@contextmanager
def errors_as_one_line(*errors: type[Exception]) -> Iterator[None]:
    """Turns the given errors (default ``ValueError``) into the examples' one ``error: ...`` line
    and exit status 1, without a traceback."""
    caught = errors or (ValueError,)
    try:
        yield
    except caught as err:
        raise SystemExit(f"error: {err}") from None


def load_run_config(run_dir, schema: type[ExperimentConfig] | None = None):
    """A finished run's config (``<run_dir>/.hydra/config.yaml``) on today's schema.

    Runs made before an option was renamed are read with its new name, runs made before
    ``pmic.mine.embed_dim`` existed get their MINE's embedding width, which was
    ``pmic.mine.hidden``, and options the schema no longer has (those the examples shared
    before each had its own config, such as QMIX's ``exploration``) are left out.

    Args:
        run_dir (str or Path): the run's directory.
        schema (type, optional): the example's config class. Defaults to
            :class:`MADDPGExperimentConfig`.
    """
    from pathlib import Path

    from omegaconf import DictConfig, OmegaConf, open_dict

    path = Path(run_dir) / ".hydra" / "config.yaml"
    saved = OmegaConf.load(path)
    if not isinstance(saved, DictConfig):
        raise ValueError(f"{path}: expected a mapping of options, got a {type(saved).__name__}")
    with open_dict(saved):
        pmic = saved.get("pmic")
        if pmic is not None:
            for old, new in PMICConfig.RENAMED.items():
                if pmic.get(old) is not None:
                    pmic[new] = pmic.pop(old)
            if "mine" in pmic and "embed_dim" not in pmic.mine:
                pmic.mine.embed_dim = pmic.mine.get("hidden", MINEConfig.hidden)
    base = OmegaConf.structured(schema or MADDPGExperimentConfig)
    return OmegaConf.merge(base, _known_only(saved, base))


def _known_only(saved, base):
    """``saved`` without the keys ``base`` lacks (options a former, shared schema had), recursively."""
    from omegaconf import DictConfig, OmegaConf

    kept = {}
    for key, value in saved.items():
        if key not in base:
            continue
        kept[key] = (
            _known_only(value, base[key])
            if isinstance(value, DictConfig) and isinstance(base[key], DictConfig)
            else value
        )
    return OmegaConf.create(kept)


#: The paper's alpha and beta for PMIC on SMAC (its table "Selection of alpha, beta on SMAC").
SMAC_WEIGHTS = {
    "MMM2": (0.0001, 0.0001),
    "MMM": (0.0001, 0.001),
    "2s3z": (0.001, 0.1),
    "3s_vs_5z": (0.001, 0.01),
    "3s5z": (0.001, 0.01),
    "10m_vs_11m": (0.01, 0.01),
}


def smac_weight(map_name: str, which: str) -> float:
    """The paper's ``alpha`` or ``beta`` for a SMAC map (the ``smac_weight`` resolver of conf/env/smacv2.yaml)."""
    if map_name not in SMAC_WEIGHTS:
        raise ValueError(
            f"env.map: the paper gives alpha and beta for {sorted(SMAC_WEIGHTS)}, got {map_name!r}; "
            f"set pmic.alpha and pmic.beta yourself for other maps."
        )
    return SMAC_WEIGHTS[map_name][("alpha", "beta").index(which)]


def register_configs() -> None:
    """Registers the schemas (``maddpg_pmic_schema``, ``qmix_pmic_schema``, ``masac_pmic_schema``,
    the group schemas) and the ``smac_weight`` resolver."""
    from omegaconf import OmegaConf

    cs = ConfigStore.instance()
    cs.store(name="maddpg_pmic_schema", node=MADDPGExperimentConfig)
    cs.store(name="qmix_pmic_schema", node=QMIXExperimentConfig)
    cs.store(name="masac_pmic_schema", node=MASACExperimentConfig)
    if not OmegaConf.has_resolver("smac_weight"):
        OmegaConf.register_new_resolver("smac_weight", smac_weight)
    cs.store(group="env", name="env_schema", node=EnvConfig, package="env")
    cs.store(group="logger", name="logger_schema", node=LoggerConfig, package="logger")
