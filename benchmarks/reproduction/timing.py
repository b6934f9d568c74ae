"""Timing the examples' training: as a user runs it (a subprocess, and the training seconds its
summary reports), or part by part in one process, setups alternating (``benchmarks/overhead.py``,
``benchmarks/floors.py``)."""

from __future__ import annotations

import math
import runpy
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Iterable
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from types import SimpleNamespace

import torch
from omegaconf import OmegaConf
from torchrl.collectors import Collector
from torchrl.envs import InitTracker

from torchrl_pmic.envs import make_env
from torchrl_pmic.experiments.config import MADDPGExperimentConfig
from torchrl_pmic.experiments.networks import clip_grad_norm_per_agent

__all__ = [
    "EXAMPLE_PMIC",
    "NotMeasured",
    "Timer",
    "Variant",
    "differenced_fps",
    "example",
    "example_seconds",
    "measure_variant",
    "time_alternating",
    "warm_up",
]

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@cache
def example(name: str) -> SimpleNamespace:
    """``examples/<name>.py``'s module-level names: its builders and keys (``make_maddpg``, ``ACTION``, ...).

    The examples are scripts, not a package: the file is run as a module named ``name``, so that its
    ``main()`` does not run. What a script needs of an example's parts it builds with these, the one
    place they are built.
    """
    return SimpleNamespace(**runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name=name))


def example_seconds(example: str, pmic: bool, frames: int, seed: int, overrides: tuple[str, ...] = ()) -> float:
    """One run of ``examples/<example>_pmic.py`` (VMAS simple_spread unless ``overrides`` say
    otherwise) without evaluation, checkpoints or logger; its own training seconds."""
    script = EXAMPLES / f"{example}_pmic.py"
    out = Path("outputs") / "overhead" / f"{example}-{'pmic' if pmic else 'plain'}"
    command = [
        sys.executable,
        str(script),
        f"pmic.enabled={str(pmic).lower()}",
        f"total_frames={frames}",
        f"seed={seed}",
        "eval.interval_frames=0",
        "checkpoint.enabled=false",
        "logger=none",
        "progress=false",
        f"hydra.run.dir={out}",
        *overrides,
    ]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{result.stderr[-2000:]}")
    line = next(line for line in result.stdout.splitlines() if line.startswith("summary: "))
    return float(dict(item.split("=", 1) for item in line.split()[1:])["train_seconds"])


#: the side-by-side setups' agents, episode length, batch and frames per update (the authors' cadence)
N_AGENTS, MAX_STEPS, BATCH, FRAMES_PER_UPDATE = 3, 25, 1024, 100
#: the PMIC options of what examples/maddpg_pmic.py runs by default (:class:`Variant`'s ``pmic``)
EXAMPLE_PMIC = {"marginals": None, "estimator_keys": True, "one_step": True}


class Timer:
    """Accumulates wall-clock seconds and entries per named section.

    Examples:
        >>> timer = Timer()
        >>> for _ in range(3):
        ...     with timer("work"):
        ...         _ = sum(range(1000))
        >>> timer.counts["work"], timer.seconds["work"] > 0
        (3, True)
    """

    def __init__(self) -> None:
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self.counts: defaultdict[str, int] = defaultdict(int)

    @contextmanager
    def __call__(self, name: str):
        start = time.perf_counter()
        yield
        self.seconds[name] += time.perf_counter() - start
        self.counts[name] += 1


class Variant:
    """One training setup: the MADDPG of ``examples/maddpg_pmic.py`` (its ``make_maddpg``), plus PMIC (its
    ``make_replay_and_pmic``) when ``pmic`` is a dict of options.

    :meth:`run` collects and trains as ``examples/maddpg_pmic.py`` does, timing each part
    (collect, extend with the routing, the estimators' step, the sample with the bonus, the
    MADDPG update: :meth:`update`, the example's loop's lines) on a :class:`Timer`. Everything
    not set here is the example's default config (:mod:`torchrl_pmic.experiments.config`).

    Args:
        pmic (dict or None): ``None`` for plain MADDPG; else PMIC's options: ``marginals``
            (MINE's marginal samples per joint sample, ``None`` for every other sample),
            ``estimator_keys`` (whether D+ and D- keep only the state and action entries),
            ``one_step`` (the example's one fused estimator step; else a MINE and a CLUB step
            apart), ``implementation`` (``pmic.mine.implementation``, default ``fused``,
            MINE's own default) and ``compile`` (``pmic.compile``, default ``False``).
            :data:`EXAMPLE_PMIC` is what the example runs.
        num_envs (int): vectorised envs; a collector batch is one episode of each.
        seed (int): the seed of torch and the env.
        env_name (str): a VMAS task of :func:`~torchrl_pmic.envs.make_env`, with
            :data:`N_AGENTS` agents and :data:`MAX_STEPS`-step episodes. Defaults to
            ``"vmas_simple_spread"``.
        model (list of str, optional): options of the config's model node, e.g.
            ``["hidden=256", "activation=tanh"]``.
        batch_size (int): the update's batch. Defaults to the authors' 1024.
        frames_per_update (int): collected frames per update. Defaults to the authors' 100.

    Examples:
        >>> variant = Variant(None, num_envs=8, seed=0, batch_size=32, frames_per_update=50)
        >>> timer = Timer()
        >>> variant.run(2, timer, train=False), len(variant.rb)  # two batches of 8 episodes
        (400, 400)
        >>> variant.run(1, timer), timer.counts["maddpg update"]  # 200 frames, 4 updates
        (200, 4)
        >>> variant.close()
    """

    def __init__(
        self,
        pmic: dict | None,
        num_envs: int,
        seed: int,
        env_name: str = "vmas_simple_spread",
        model: list[str] | None = None,
        batch_size: int = BATCH,
        frames_per_update: int = FRAMES_PER_UPDATE,
    ):
        torch.manual_seed(seed)
        self.pmic = pmic is not None
        cfg = OmegaConf.structured(MADDPGExperimentConfig)
        # the model node's options, e.g. ["hidden=256", "activation=tanh"]; an unknown key is refused
        cfg.model.merge_with_dotlist(list(model or []))
        cfg.seed, cfg.env.num_envs = seed, num_envs
        cfg.collector.frames_per_batch = num_envs * MAX_STEPS
        cfg.train.batch_size, cfg.train.frames_per_update = batch_size, frames_per_update
        cfg.pmic.enabled = self.pmic
        cfg.pmic.alpha, cfg.pmic.beta = 0.01, 0.1
        if pmic is not None:
            cfg.pmic.mine.marginals = pmic["marginals"]
            cfg.pmic.mine.implementation = pmic.get("implementation", "fused")
            cfg.pmic.compile = bool(pmic.get("compile", False))
        self.env = make_env(env_name, num_envs=num_envs, seed=seed, n_agents=N_AGENTS, max_steps=MAX_STEPS)
        self.env.append_transform(InitTracker())  # the example's OU noise restarts with each episode
        builders = example("maddpg_pmic")
        parts = builders.make_maddpg(self.env, cfg)
        self.policy, self.policy_explore, self.loss_module, self.target_updater = parts[:4]
        self.actor_optim, self.critic_optim = parts[4:]
        self.max_grad_norm = cfg.train.max_grad_norm
        self.clip_actors = torch.nn.utils.clip_grad_norm_ if cfg.model.share_actor_params else clip_grad_norm_per_agent
        self.rb, pmic_parts = builders.make_replay_and_pmic(self.env, cfg)
        self.pmic_parts, self.one_step = pmic_parts, bool(pmic and pmic.get("one_step"))
        if pmic is not None:
            self.mi_loss, self.transform = pmic_parts.mi_loss, pmic_parts.transform
            if not pmic["estimator_keys"]:
                self.rb.estimator_keys = None  # D+ and D- keep every entry
            self.mine_optim = torch.optim.Adam(self.mi_loss.mine_loss.parameters(), lr=cfg.pmic.lr)
            self.club_optim = torch.optim.Adam(self.mi_loss.club_loss.parameters(), lr=cfg.pmic.lr)
        self.collector = Collector(
            self.env,
            self.policy_explore,
            frames_per_batch=cfg.collector.frames_per_batch,
            total_frames=-1,
            auto_register_policy_transforms=False,
        )
        self.frames_per_batch = cfg.collector.frames_per_batch
        self.updates_per_batch = self.frames_per_batch // frames_per_update
        self._batches = iter(self.collector)

    def run(self, n_batches: int, timer: Timer, train: bool = True) -> int:
        """Collects ``n_batches`` batches into D, each followed by its updates unless not ``train``;
        returns the frames collected."""
        frames = 0
        for _ in range(n_batches):
            with timer("collect"):
                data = next(self._batches)
            frames += data.numel()
            with timer("extend (pmic: + routing)" if self.pmic else "extend"):
                self.rb.extend(data.reshape(-1))
            if not train:
                continue
            for _ in range(self.updates_per_batch):
                if self.pmic:
                    self._estimator_update(timer)
                with timer("sample (pmic: + transform)" if self.pmic else "sample"):
                    batch = self.rb.sample()
                with timer("maddpg update"):
                    self.update(batch)
        return frames

    def update(self, batch) -> None:
        """MADDPG's update on ``batch``, as the example's loop writes it: ``DDPGLoss``, one backward, the
        critic's and each actor's clip, the optimisers' steps, ``SoftUpdate``."""
        losses = self.loss_module(batch)
        (losses["loss_actor"] + losses["loss_value"]).backward()
        torch.nn.utils.clip_grad_norm_(self.critic_optim.param_groups[0]["params"], self.max_grad_norm)
        self.clip_actors(self.actor_optim.param_groups[0]["params"], self.max_grad_norm)
        self.critic_optim.step()
        self.critic_optim.zero_grad()
        self.actor_optim.step()
        self.actor_optim.zero_grad()
        self.target_updater.step()

    def _estimator_update(self, timer: Timer) -> None:
        if self.one_step:  # what the example runs: one DualMILoss call, one fused Adam step
            with timer("estimators (one step)"):
                self.pmic_parts.estimator_step()
            return
        with timer("mine update on D+"):
            out = self.mi_loss.mine_loss(self.rb.positive.sample())
            out["loss_mine"].backward()
            self.mine_optim.step()
            self.mine_optim.zero_grad()
        with timer("club update on D-"):
            out = self.mi_loss.club_loss(self.rb.negative.sample())
            out["loss_club"].backward()
            self.club_optim.step()
            self.club_optim.zero_grad()

    def close(self) -> None:
        """Shuts the collector down."""
        self.collector.shutdown()


def warm_up(variants: Iterable[Variant]) -> None:
    """Collects without training until D holds 4 x 1024 transitions and PMIC's D+ is past its warm-up,
    then until every variant's D is as long as the longest; a PMIC compiled (``pmic.compile``) then
    runs its estimator step and a sample twice, which compile.

    D's length sets what a sample costs (a gather from a larger storage misses the caches
    more often), and PMIC's warm-up can take many more batches than plain MADDPG's: without
    the second phase, plain MADDPG would be timed sampling from a smaller D.
    """
    variants, timer = list(variants), Timer()
    for variant in variants:
        while len(variant.rb) < 4 * BATCH or (variant.pmic and not variant.transform.active):
            variant.run(1, timer, train=False)
    longest = max(len(variant.rb) for variant in variants)
    for variant in variants:
        while len(variant.rb) < longest:
            variant.run(1, timer, train=False)
    for variant in variants:  # with pmic.compile, the first calls compile: not in what is timed
        if variant.pmic and variant.pmic_parts.compiled:
            for _ in range(2):
                variant.pmic_parts.estimator_step()
                variant.rb.sample()


def time_alternating(
    variants: dict[str, Variant], chunks: int, frames: int
) -> tuple[dict[str, Timer], dict[str, int], dict[str, float]]:
    """Runs the variants chunk by chunk in turn, so that the machine's drift hits all alike.

    Each round runs every variant once, the order reversed every other round, so that no
    variant always runs first or always follows the same one (what ran before it warms or
    spoils the caches it starts with).

    Args:
        variants (dict): the setups by name, warmed up (:func:`warm_up`).
        chunks (int): the rounds; each runs every variant once.
        frames (int): frames to time per variant, in whole collector batches (each with its
            updates) spread over the rounds: at least one batch per round.

    Returns ``(timers, frames, elapsed)``, each keyed by the variants' names: the per-section
    :class:`Timer`, the frames collected and the wall-clock seconds of all chunks.
    """
    timers = {name: Timer() for name in variants}
    timed = dict.fromkeys(variants, 0)
    elapsed = dict.fromkeys(variants, 0.0)
    order = list(variants)
    for round_ in range(chunks):
        for name in order if round_ % 2 == 0 else reversed(order):
            variant = variants[name]
            batches = max(1, frames // (variant.frames_per_batch * chunks))
            start = time.perf_counter()
            timed[name] += variant.run(batches, timers[name])
            elapsed[name] += time.perf_counter() - start
    return timers, timed, elapsed


class NotMeasured(RuntimeError):
    """A figure a benchmark could not measure (it prints none rather than ``nan``)."""


def differenced_fps(label: str, a: tuple, b: tuple) -> float:
    (frames_a, wall_a), (frames_b, wall_b) = a[:2], b[:2]
    if frames_b <= frames_a or wall_b <= wall_a:
        print(
            f"  warning: {label}: run b ({frames_b} frames, {wall_b:.2f} s) is not longer than run a "
            f"({frames_a} frames, {wall_a:.2f} s); increase --iters-b",
            flush=True,
        )
        return math.nan
    return (frames_b - frames_a) / (wall_b - wall_a)


def measure_variant(label: str, run, iters_a: int, iters_b: int, retries: int) -> tuple[float, float]:
    """One variant's differenced frames/s and its long run's own fps: ``run(iters)`` trains one subprocess.

    Under load the long run can take no longer than the short one, and the difference is no
    measurement. The pair is then run again with the long run twice as long, up to
    ``retries`` times; a variant still not measured raises :class:`NotMeasured` (no ratio
    of ``nan`` is ever printed).
    """
    for attempt in range(retries + 1):
        short, long = run(iters_a), run(iters_b)
        value = differenced_fps(label, short, long)
        if not math.isnan(value):
            return value, long[2]
        if attempt < retries:
            iters_b *= 2
            print(f"  {label}: again, the long run with {iters_b} collector iterations", flush=True)
    raise NotMeasured(
        f"{label}: frames/s not measured in {retries + 1} tries (the long run, last {iters_b} collector "
        f"iterations, never took longer than the short one's {iters_a}); is the machine loaded? "
        f"Give a larger --iters-b or --retries"
    )
