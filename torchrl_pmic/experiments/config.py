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

import difflib
import math
import os
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Optional

try:
    from hydra.core.config_store import ConfigStore
except ModuleNotFoundError as missing:  # the plugin needs no Hydra; the runner does
    raise ModuleNotFoundError(
        'torchrl_pmic.experiments.config needs Hydra: pip install "torchrl-pmic[examples]"',
        name=missing.name,
    ) from missing

from torchrl_pmic.experiments import output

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
    "RESUME_MAY_CHANGE",
    "errors_as_one_line",
    "hydra_errors_as_one_line",
    "load_run_config",
    "register_configs",
    "resume_options",
    "resume_output_subdir",
    "resume_run_dir",
    "resumed_config",
    "smac_weight",
]


def _need(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def _one_of(allowed: tuple[str, ...]) -> str:
    """``("a", "b", "c")`` -> ``"a, b or c"``."""
    return " or ".join([", ".join(allowed[:-1]), allowed[-1]] if len(allowed) > 1 else allowed)


def _closest(word: str, choices) -> list[str]:
    """The (at most two) ``choices`` closest to ``word``: spelled alike, or holding it as a part
    (``warmup`` -> ``warmup_transitions``)."""
    choices = [str(choice) for choice in choices]
    close = difflib.get_close_matches(word, choices, n=2, cutoff=0.6)
    holding = [choice for choice in choices if word and word in choice.split("_") and choice not in close]
    return (close + holding)[:2]


def _did_you_mean(word: str, choices, prefix: str = "") -> str:
    """``"; did you mean pmic.alpha?"`` for the closest of ``choices`` to ``word``, else ``""``.

    Examples:
        >>> _did_you_mean("warmup", ["warmup_transitions", "window"], "pmic.")
        '; did you mean pmic.warmup_transitions?'
    """
    close = _closest(word, choices)
    return f"; did you mean {' or '.join(prefix + choice for choice in close)}?" if close else ""


@dataclass
class Node:
    """A config node that validates itself (the base of every config dataclass here).

    The class attributes name its fields by rule; :meth:`check_more` holds the rest.

    Attributes:
        AT_LEAST_ONE: fields that must be >= 1.
        NON_NEGATIVE: fields that must be >= 0.
        CHOICES: ``{field: allowed values}``.
    """

    AT_LEAST_ONE: ClassVar[tuple[str, ...]] = ()
    NON_NEGATIVE: ClassVar[tuple[str, ...]] = ()
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {}

    @classmethod
    def check(cls, node, path: str) -> None:
        """Raises ``ValueError`` naming the option (``path.field``), what was expected and what came."""
        name = (lambda key: f"{path}.{key}") if path else (lambda key: key)
        known = sorted(option.name for option in fields(cls))
        for key in node:  # Hydra's "+key=value" adds what the schema does not have
            _need(
                key in known,
                f"{name(key)}: this example has no such option{_did_you_mean(str(key), known, name(''))} "
                f"(its {path or 'config'} is {cls.__name__}: {', '.join(known)})",
            )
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
    name: str = "vmas_simple_spread"  # a key of torchrl_pmic.envs.ENVS, or a factory of your own: my_pkg.envs:make_env
    num_envs: int = 128  # vectorised training envs (3200-frame batches: one 25-step episode of each)
    max_steps: int = 25  # episode length (a truncation)
    n_agents: int = 3
    map: Optional[str] = None  # SMAC map (env=smacv2 only), e.g. 3s5z
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to the env factory

    AT_LEAST_ONE = ("num_envs", "max_steps", "n_agents")

    @classmethod
    def check_more(cls, node, name) -> None:
        from torchrl_pmic.envs import env_factory

        try:
            env_factory(node.name)  # a factory of the user's own is imported here, before anything runs
        except ValueError as err:
            raise ValueError(f"{name('name')}: {err}") from None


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
    # how the all-pairs JSD bound is computed (torchrl_pmic.MINE's implementation): fused_softplus (one autograd
    # node, torch's softplus: the arithmetic of every committed campaign run) | fused (MINE's own default: the row
    # sums through sigmoid products, faster; the same values up to float reassociation, but another run bit for
    # bit: the examples' default until the pre-registered campaigns that reuse committed runs have finished) |
    # tensor (plain tensor operations on the [B, B] critic matrix)
    implementation: str = "fused_softplus"

    AT_LEAST_ONE = ("hidden", "embed_dim")
    CHOICES = {"bound": ("jsd", "dv"), "implementation": ("fused", "fused_softplus", "tensor")}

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
    # after this many frames with D+ still short of warmup_transitions, the progress line and summary.json say
    # that PMIC is inactive (a report only: nothing computed changes)
    warmup_report_frames: int = 100_000
    # keep_oldest (the paper): an episode must beat D+'s threshold strictly | replace_oldest (a departure): one
    # that ties it enters, replacing the oldest episode of its return once nothing lower is left
    positive_ties: str = "keep_oldest"
    estimator_interval: int = 1  # k: the estimators train every k updates of the algorithm
    lr: float = 1e-4
    batch_size: int = 1024  # estimator batch, drawn with replacement
    # what alpha and beta are measured in: nats (the paper) | reward_units (each MI term over its running RMS:
    # the weights are the terms' size in reward units) | reward_scale (over its RMS, times the task reward's
    # running mean magnitude: the weights are fractions of the reward's typical size); the last two: departures
    weights: str = "nats"
    scale_momentum: float = 0.99  # the running averages' decay per sampled batch
    estimate_floor: float = 0.1  # reward_scale: the smallest RMS (nats) an MI term is divided by
    # MINE's per-sample value floored at this many nats in the bonus only (not in MINE's training): a departure;
    # null (the paper) adds it as it is
    mine_bonus_floor: Optional[float] = None
    # torch.compile the estimators' step and the bonus (PMIC.compile): the same computation, its values within
    # float32 rounding, not bit for bit, hence off; the first calls pay for compiling (tens of seconds on a CPU)
    compile: bool = False
    mine: MINEConfig = field(default_factory=MINEConfig)
    club: CLUBConfig = field(default_factory=CLUBConfig)

    AT_LEAST_ONE = ("positive_capacity", "negative_capacity", "window", "estimator_interval", "batch_size")
    NON_NEGATIVE = ("alpha", "beta", "warmup_transitions", "warmup_report_frames", "lr")
    CHOICES = {
        "weights": ("nats", "reward_units", "reward_scale"),
        "positive_ties": ("keep_oldest", "replace_oldest"),
    }

    @classmethod
    def check_more(cls, node, name) -> None:
        _need(
            0 <= node.scale_momentum < 1,
            f"{name('scale_momentum')} must be in [0, 1), got {node.scale_momentum}",
        )
        _need(node.estimate_floor > 0, f"{name('estimate_floor')} must be > 0 (nats), got {node.estimate_floor}")
        _need(
            node.mine_bonus_floor is None or math.isfinite(node.mine_bonus_floor),
            f"{name('mine_bonus_floor')} must be a finite number of nats or null, got {node.mine_bonus_floor}",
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
    keep: int = 1  # checkpoints kept on disk (each is written whole before the older one goes)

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
    """examples/maddpg_pmic.py (``conf/maddpg_pmic.yaml``)."""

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
    and exit status 1, without a traceback (a message over several lines, as a library's may be,
    is joined into one).

    A refused command leaves nothing behind: the run directory Hydra made for it is removed
    when it holds only what Hydra wrote there (``.hydra/`` and the job's log), and so are the
    folders above it that this leaves empty (``outputs/<date>/``), up to the working directory.

    Args:
        errors (type): the exceptions to turn into the line.

    Examples:
        >>> with errors_as_one_line():
        ...     raise ValueError("pmic.alpha must be >= 0, got -1.0")
        Traceback (most recent call last):
        ...
        SystemExit: error: pmic.alpha must be >= 0, got -1.0
    """
    caught = errors or (ValueError,)
    try:
        yield
    except caught as err:
        _remove_refused_run_dir()
        lines = [line.strip() for line in str(err).splitlines() if line.strip()]  # a library's message over lines
        raise SystemExit(f"error: {'; '.join(lines)}") from None


def _remove_refused_run_dir() -> None:
    """Removes the directory Hydra made for a refused single run (not a sweep's job), if it holds only Hydra's files."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return
    hydra_cfg = HydraConfig.get()
    if hydra_cfg.mode != RunMode.RUN:
        return
    run_dir, cwd = Path(hydra_cfg.runtime.output_dir), Path(hydra_cfg.runtime.cwd)
    own = {".hydra", f"{hydra_cfg.job.name}.log"}
    if not run_dir.is_dir() or any(path.name not in own for path in run_dir.iterdir()):
        return
    shutil.rmtree(run_dir, ignore_errors=True)
    for parent in run_dir.parents:
        if parent == cwd or not parent.is_relative_to(cwd):
            break
        try:
            parent.rmdir()  # only when empty
        except OSError:
            break


def _interrupted_line() -> str:
    runs = output.FINISHED_RUN_DIRS
    if not runs:
        return "stopped by Ctrl-C before training began: nothing was written to continue from"
    last, count = runs[-1], len(runs)
    if count == 1:
        finished = f"the run in {last} had finished, its curve and summary written"
    else:
        finished = f"{count} runs had finished (the last in {last}), each with its curve and summary written"
    return f"stopped by Ctrl-C after {finished}; no training was under way"


@contextmanager
def hydra_errors_as_one_line() -> Iterator[None]:
    """Hydra's own refusals as one ``error:`` line each, exit status 1: wrap the call of a ``@hydra.main`` app.

    - a misspelled option (``pmic.alpah=0.1``): the option and the closest valid ones;
    - a wrong type (``pmic.alpha=abc``): the option, the value and the type expected;
    - an unknown config choice (``env=simple_tagg``): the choices, and the closest;
    - a malformed override: Hydra's first line;
    - Ctrl-C outside a run's training (where the run's own handler stops it): one line, exit
      status 130, saying nothing was written to continue from, or, after runs of this process
      finished (a sweep's, or one run's as the process exits), which, and that each was written whole.

    Other exceptions pass unchanged. Hydra raises these, instead of printing them over
    several lines, under ``HYDRA_FULL_ERROR=1``, which this sets while the app runs;
    with ``HYDRA_FULL_ERROR=1`` already set, nothing is changed: the user asked for full errors.

    Examples:
        >>> import hydra
        >>> from omegaconf import DictConfig
        >>> @hydra.main(version_base="1.3", config_path=None, config_name=None)
        ... def app(cfg: DictConfig) -> None:
        ...     pass
        >>> import sys
        >>> from hydra.core.global_hydra import GlobalHydra
        >>> argv, sys.argv = sys.argv, ["app.py", "seeed=1"]
        >>> try:
        ...     with hydra_errors_as_one_line():
        ...         app()
        ... except SystemExit as stop:
        ...     print(stop)
        error: seeed: no such option
        >>> sys.argv = argv
        >>> GlobalHydra.instance().clear()
    """
    from hydra.errors import ConfigCompositionException, MissingConfigException, OverrideParseException

    previous = os.environ.get("HYDRA_FULL_ERROR")
    if previous == "1":
        yield
        return
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        yield
    except MissingConfigException as err:  # a ConfigCompositionException too
        raise SystemExit(f"error: {_missing_config_error(err)}") from None
    except ConfigCompositionException as err:
        raise SystemExit(f"error: {_composition_error(err)}") from None
    except OverrideParseException as err:
        raise SystemExit(f"error: {str(err).splitlines()[0]}") from None
    except KeyboardInterrupt:  # before the run's own handler (training) or after it: nothing to save then
        print(_interrupted_line(), file=sys.stderr)
        raise SystemExit(130) from None
    finally:
        if previous is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = previous


#: the words for the type an option expects, by OmegaConf's node class
_EXPECTED = {
    "FloatNode": "a number",
    "IntegerNode": "a whole number",
    "BooleanNode": "true or false",
    "StringNode": "a string",
}


def _composition_error(err: Exception) -> str:
    """One line for Hydra's ``Could not override ...`` (a key the config lacks) and ``Error merging override ...``
    (a value of the wrong type)."""
    from omegaconf import DictConfig
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

    cause = err.__cause__
    message = str(err).splitlines()[0]
    typed = message.split("'")[1] if message.count("'") >= 2 else None  # the option as typed
    if isinstance(cause, (ConfigAttributeError, ConfigKeyError)) and cause.full_key:
        parent = cause.parent_node
        bad = str(cause.full_key)
        known = [str(key) for key in parent if key != "hydra"] if isinstance(parent, DictConfig) else []
        prefix = bad.rsplit(".", 1)[0] + "." if "." in bad else ""
        rest = typed[len(bad) :] if typed and typed.startswith(bad) else ""
        close = _closest(str(cause.key), known)
        hint = f"; did you mean {' or '.join(prefix + key + rest for key in close)}?" if close else ""
        return f"{typed or bad}: no such option{hint}"
    if isinstance(cause, ValidationError) and cause.full_key:
        expected = _EXPECTED.get(type(cause.child_node).__name__)
        if expected is None:
            detail = str(cause.msg).splitlines()[0] if cause.msg else message
            return f"{cause.full_key}={cause.value}: {detail}"
        return f"{cause.full_key}={cause.value}: expected {expected}, got {cause.value!r}"
    return message if cause is None else f"{message}: {str(cause).splitlines()[0]}"


def _missing_config_error(err) -> str:
    """One line for an unknown config choice (``env=simple_tagg``): the choices and the closest."""
    missing = getattr(err, "missing_cfg_file", None)
    options = list(getattr(err, "options", None) or [])
    if not missing or "/" not in missing or not options:
        return str(err).splitlines()[0]
    group, choice = missing.rsplit("/", 1)
    return (
        f"{group}={choice}: no such {group} config{_did_you_mean(choice, options)} "
        f"(the choices: {', '.join(sorted(options))})"
    )


# ---------------------------------------------------------------- resume: the run's own options
#: what a resume may change (an option, or a node ending in "."): what only extends the run
#: (``total_frames``) or observes it (the intervals, logging, the bar, checkpoints, threads, memory);
#: every other option is the run's own, read from its checkpoint
RESUME_MAY_CHANGE = (
    "total_frames",
    "resume",
    "resume_force",
    "progress",
    "threads",
    "keep_freed_memory",
    "eval.interval_frames",
    "pmic.warmup_report_frames",
    "checkpoint.",
    "logger.",
)
#: the leaf that names a config group's choice, for ``group=choice`` overrides
_GROUP_CHOICE = {"env": "env.name", "logger": "logger.backend"}
_ABSENT = object()


def _may_change(name: str) -> bool:
    return any(name == option or (option.endswith(".") and name.startswith(option)) for option in RESUME_MAY_CHANGE)


def _options(cfg, path: str = "") -> Iterator[tuple[str, Any]]:
    """``(dotted name, value)`` of every option of a structured config; a plain dict or list is one option."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    for key in cfg:
        name = f"{path}.{key}" if path else str(key)
        node = cfg._get_node(key)
        schema = OmegaConf.get_type(node) if isinstance(node, DictConfig) else None
        if isinstance(node, DictConfig) and isinstance(schema, type) and issubclass(schema, Node):
            yield from _options(node, name)
        elif isinstance(node, (DictConfig, ListConfig)):
            yield name, OmegaConf.to_container(node, resolve=True)
        else:
            yield name, cfg[key]


def _saved(saved: dict, name: str):
    node: Any = saved
    for part in name.split("."):
        if not isinstance(node, dict) or part not in node:
            return _ABSENT
        node = node[part]
    return node


def resume_options(saved: dict | None, cfg, *, where: str, frames: int, given: set[str] | None = None):
    """The options a resumed run continues with: its own (``saved``), but for what ``cfg`` may change.

    Args:
        saved (dict or None): the options the run was started with (its checkpoint's ``config``);
            ``None`` for a checkpoint made before runs kept them: ``cfg`` is returned as it is.
        cfg: this command's config (structured).
        where (str): what the message names, e.g. ``"resume='outputs/run'"``.
        frames (int): the frames the run has trained (``total_frames`` may not be below them).
        given (set of str, optional): the options this command sets (the others are taken from
            ``saved``); ``None``: every option of ``cfg`` counts as given.

    Returns:
        ``(config, changed)``: the config to run with, and ``{option: [the run's value, this
        command's]}`` for each option that :data:`RESUME_MAY_CHANGE` lets this command change.

    Raises:
        ValueError: one line: the run was made on another environment (both named), or an option
            given would change what the run computes (named with the run's value), or
            ``total_frames`` is below the frames trained.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> saved = OmegaConf.to_container(OmegaConf.structured(QMIXExperimentConfig))
        >>> saved["pmic"]["alpha"] = 0.5
        >>> cfg = OmegaConf.structured(QMIXExperimentConfig)
        >>> cfg.total_frames = 960_000
        >>> resumed, changed = resume_options(saved, cfg, where="resume='run'", frames=3200, given={"total_frames"})
        >>> resumed.pmic.alpha, changed
        (0.5, {'total_frames': [480000, 960000]})
        >>> resume_options(saved, cfg, where="resume='run'", frames=3200)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: resume='run': pmic.alpha=0.01 would change what the run computes (the run has pmic.alpha=0.5); ...
    """
    import copy

    from omegaconf import OmegaConf

    if saved is None:
        return cfg, {}
    resumed = copy.deepcopy(cfg)
    conflicts, changed = [], {}
    for name, value in _options(cfg):
        before = _saved(saved, name)
        if before is _ABSENT or value == before:  # an option the run's code did not have yet, or unchanged
            continue
        if given is not None and name not in given:
            OmegaConf.update(resumed, name, before, merge=False)
        elif _may_change(name):
            if name not in ("resume", "resume_force"):
                changed[name] = [before, value]
        else:
            conflicts.append((name, value, before))
    if any(name == "env.name" for name, _, _ in conflicts):
        before, value = _saved(saved, "env.name"), cfg.env.name
        raise ValueError(
            f"{where}: the checkpoint was made on another environment: the run's is {before} (env.name), and "
            f"this command asks for {value}; resume without env=, or start a new run on {value}"
        )
    if conflicts:
        asked = ", ".join(f"{name}={value}" for name, value, _ in conflicts)
        has = ", ".join(f"{name}={before}" for name, _, before in conflicts)
        them = "it" if len(conflicts) == 1 else "them"
        raise ValueError(
            f"{where}: {asked} would change what the run computes (the run has {has}); leave {them} out "
            f"to continue the run as it was made, or start a new run"
        )
    if resumed.total_frames < frames:
        raise ValueError(
            f"{where}: total_frames={resumed.total_frames} is below the {frames} frames the run has trained; "
            f"give total_frames >= {frames}"
        )
    return resumed, changed


def resumed_config(cfg):
    """With ``resume=``, the options of the run it continues; else ``cfg`` as it is.

    A run keeps its options in its checkpoints. A resume continues with them: an option this
    command does not set is the run's, whatever its default here; one it sets may change only
    if it extends or observes the run (:data:`RESUME_MAY_CHANGE`: ``total_frames``, the
    intervals, logging, ``progress``); any other is refused (:func:`resume_options`). What
    this command sets is read from Hydra (its overrides, and what they change from the
    defaults); outside a Hydra app every option of ``cfg`` counts as set.

    Args:
        cfg: the composed config (structured).

    Raises:
        ValueError: one line: ``resume=`` names no folder or no checkpoint, or one that cannot
            be read, or a refused option (see :func:`resume_options`).

    Examples:
        >>> from omegaconf import OmegaConf
        >>> cfg = OmegaConf.structured(MADDPGExperimentConfig)
        >>> resumed_config(cfg) is cfg  # no resume=
        True
        >>> cfg.resume = "/no/such/run"
        >>> resumed_config(cfg)
        Traceback (most recent call last):
        ...
        ValueError: resume='/no/such/run': no such folder
    """
    from torchrl_pmic.experiments.checkpoint import latest_checkpoint, read_state

    if cfg.resume is None:
        return cfg
    where = f"resume={cfg.resume!r}"
    if cfg.resume == "auto":
        from hydra.core.hydra_config import HydraConfig

        if not HydraConfig.initialized():
            return cfg
        path: str | Path = HydraConfig.get().runtime.output_dir
        try:
            latest_checkpoint(path)
        except FileNotFoundError:
            return cfg  # nothing to resume yet: the run starts afresh
    else:
        path = cfg.resume
    try:
        state = read_state(path)
    except FileNotFoundError as err:
        raise ValueError(str(err)) from None
    except RuntimeError as err:
        raise ValueError(f"{where}: {err}") from None
    resumed, _ = resume_options(state.get("config"), cfg, where=where, frames=state["frames"], given=_given(cfg))
    return resumed


def _given(cfg) -> set[str] | None:
    """The options the running Hydra app's command sets: those its overrides name (every option
    under a node they name; a config group's choice for ``group=choice``) and those that differ
    from the defaults; ``None`` outside a Hydra app."""
    from hydra import compose
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import DictConfig, OmegaConf

    if not HydraConfig.initialized():
        return None
    hydra_cfg = HydraConfig.get()
    overrides = list(hydra_cfg.overrides.task)
    options = dict(_options(cfg))
    given: set[str] = set()
    for override in OverridesParser.create().parse_overrides(overrides):
        key = override.key_or_group
        if "/" in key or key.startswith("hydra"):
            continue
        node = OmegaConf.select(cfg, key, default=None)
        if isinstance(node, DictConfig) and isinstance(override.value(), str):  # env=predator_prey: a group
            if key in _GROUP_CHOICE:
                given.add(_GROUP_CHOICE[key])
        given.update(name for name in options if name == key or name.startswith(key + "."))
    try:
        defaults = compose(config_name=hydra_cfg.job.config_name, overrides=[])
    except Exception:  # no composition here (a launcher's job process without Hydra's global state)
        return None  # every option counts as given: the command's options must be the run's
    default_options = dict(_options(defaults))
    given.update(name for name, value in options.items() if default_options.get(name, _ABSENT) != value)
    return given


def load_run_config(run_dir, schema: type[ExperimentConfig] | None = None):
    """A run's config (``<run_dir>/.hydra/config.yaml``, the options Hydra composed for it) on its example's schema.

    Args:
        run_dir (str or Path): the run's directory.
        schema (type, optional): the example's config class. Defaults to
            :class:`MADDPGExperimentConfig`.

    Raises:
        ValueError: one line naming the file: it is not a mapping of options, or it has an option
            the schema lacks (a run of another example, or one made with other code), or a value of
            the wrong type.

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from omegaconf import OmegaConf
        >>> run = Path(tempfile.mkdtemp())
        >>> (run / ".hydra").mkdir()
        >>> OmegaConf.save(OmegaConf.create({"seed": 3, "qmix": {"mixer": "vdn"}}), run / ".hydra" / "config.yaml")
        >>> cfg = load_run_config(run, QMIXExperimentConfig)
        >>> cfg.seed, cfg.qmix.mixer, cfg.pmic.alpha  # the run's options, the schema's defaults for the rest
        (3, 'vdn', 0.01)
        >>> load_run_config(run)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: .../config.yaml: qmix is not an option of MADDPGExperimentConfig (a run of another example, ...
        >>> import shutil
        >>> shutil.rmtree(run)
    """
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import ConfigKeyError, ValidationError

    path = Path(run_dir) / ".hydra" / "config.yaml"
    saved = OmegaConf.load(path)
    if not isinstance(saved, DictConfig):
        raise ValueError(f"{path}: expected a mapping of options, got a {type(saved).__name__}")
    schema = schema or MADDPGExperimentConfig
    try:
        return OmegaConf.merge(OmegaConf.structured(schema), saved)
    except ConfigKeyError as err:
        raise ValueError(
            f"{path}: {err.full_key} is not an option of {schema.__name__} (a run of another example, whose "
            f"config class to pass as schema, or one made with other code)"
        ) from None
    except ValidationError as err:
        raise ValueError(f"{path}: {err.full_key}: {str(err).splitlines()[0]}") from None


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


def resume_run_dir(resume: str | None, default: str) -> str:
    """``hydra.run.dir``'s resolver: the run's folder that ``resume=`` names, else ``default``.

    A resume goes on in the folder given to ``resume=``, and Hydra's job log with it; ``auto``,
    no resume and a folder in no run (a compact state exported elsewhere) get ``default``.

    Examples:
        >>> resume_run_dir(None, "outputs/now"), resume_run_dir("/no/such/run", "outputs/now")
        ('outputs/now', 'outputs/now')
    """
    from torchrl_pmic.experiments.checkpoint import run_folder

    folder = run_folder(resume) if resume not in (None, "", "auto") else None
    return default if folder is None else str(folder)


def resume_output_subdir(resume: str | None) -> str | None:
    """``hydra.output_subdir``'s resolver: ``None`` (Hydra writes no ``.hydra/``) when ``resume=`` names a run's
    folder, whose ``.hydra/`` keeps the options it was started with; else Hydra's ``.hydra``.

    Examples:
        >>> resume_output_subdir(None)
        '.hydra'
    """
    from torchrl_pmic.experiments.checkpoint import run_folder

    return None if resume not in (None, "", "auto") and run_folder(resume) is not None else ".hydra"


def _register_resolvers() -> None:
    from omegaconf import OmegaConf

    for name, resolver in (
        ("smac_weight", smac_weight),
        ("resume_run_dir", resume_run_dir),
        ("resume_output_subdir", resume_output_subdir),
    ):
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)


def register_configs() -> None:
    """Registers the examples' schemas (``maddpg_pmic_schema``, ``qmix_pmic_schema``, ``masac_pmic_schema``)
    and the resolvers ``smac_weight``, ``resume_run_dir`` and ``resume_output_subdir``.

    The schemas are stored at the top level, where Hydra lists no choices (``--help`` lists
    only the config groups' options), and nowhere in the ``env`` or ``logger`` groups: each
    example's schema types its ``env`` and ``logger`` nodes already, so a group schema would
    only be a choice (``env=env_schema``) that runs the default task with the schema's
    defaults. The resolvers are registered when this module is imported, too: a sweep's job
    process (submitit's) imports it with the example's task function, and resolves
    ``hydra.output_subdir`` before any of the example's code runs.

    Examples:
        >>> from hydra.core.config_store import ConfigStore
        >>> register_configs()
        >>> sorted(name for name in ConfigStore.instance().list("") if name.endswith("_schema.yaml"))
        ['maddpg_pmic_schema.yaml', 'masac_pmic_schema.yaml', 'qmix_pmic_schema.yaml']
    """
    cs = ConfigStore.instance()
    cs.store(name="maddpg_pmic_schema", node=MADDPGExperimentConfig)
    cs.store(name="qmix_pmic_schema", node=QMIXExperimentConfig)
    cs.store(name="masac_pmic_schema", node=MASACExperimentConfig)
    _register_resolvers()


_register_resolvers()
