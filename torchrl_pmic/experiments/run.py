"""The bookkeeping around an example's training loop: resume, logs, evaluation, checkpoints, summary.

Each example builds its algorithm and writes its own loop (collect, extend, update);
:class:`Run` does what every loop needs around that, the same way for all of them:

- ``resume=PATH``: restores the counters, every module and optimiser, the three buffers,
  the logger and every RNG state, so the run continues bit for bit; ``resume=auto``
  continues from the run directory's own latest checkpoint if it has one (a requeued
  cluster job), else starts afresh. A *compact* checkpoint (no main replay, see
  :mod:`~torchrl_pmic.experiments.checkpoint`) restores all but D, which is refilled by
  collecting with the restored policy before training goes on. Resume state made with
  other code (another commit) is refused unless ``resume_force=true``;
- logging through ``torchrl.record.loggers`` (CSV, wandb, TensorBoard);
- the deterministic evaluation every ``eval.interval_frames`` (with the env's own episode
  metrics, e.g. Wildlife Rescue's joint behaviours) and the random-policy baseline;
- atomic checkpoints every ``checkpoint.interval_frames`` and at the end;
- Ctrl-C (SIGINT) or SIGTERM: the batch's updates finish, then a checkpoint, the curve and the
  summary so far are written and one line says where and which command continues the run; a
  second signal stops at once (the last checkpoint stays intact, as after a SIGKILL);
- the tqdm bar (one rate, its mean over the run; library logging printed above it), the
  learning-curve PNG, ``summary.json`` and the ``summary:`` line;
- a PMIC bonus still waiting for its warm-up after ``pmic.warmup_report_frames``: said on the
  bar, in a note and in the summary (``pmic_inactive``), so that a stalled D+ is never silent.

A resume continues in the folder given to ``resume=`` (:func:`~torchrl_pmic.experiments.checkpoint.run_folder`),
with the options the run was started with, which every checkpoint keeps
(:func:`~torchrl_pmic.experiments.config.resumed_config`).
"""

from __future__ import annotations

import json
import logging as pylogging
import os
import shlex
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import cast

try:
    from omegaconf import OmegaConf
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm
except ModuleNotFoundError as missing:  # the plugin needs neither; the runner does
    raise ModuleNotFoundError(
        'torchrl_pmic.experiments.run needs Hydra and tqdm: pip install "torchrl-pmic[examples]"',
        name=missing.name,
    ) from missing

from torchrl_pmic.buffers import DualProgressiveReplayBuffer
from torchrl_pmic.entries import team_reward
from torchrl_pmic.envs import episode_metrics
from torchrl_pmic.experiments import checkpoint, logging, output
from torchrl_pmic.experiments.config import resume_options
from torchrl_pmic.experiments.evaluation import evaluate, evaluate_episodes
from torchrl_pmic.experiments.output import RunOutput, hydra_weights_line
from torchrl_pmic.experiments.provenance import check_resume_commit, code_commit
from torchrl_pmic.experiments.rng import capture_rng, restore_rng

__all__ = ["Run", "mean_metrics", "set_threads"]


def set_threads(cfg) -> int:
    """``torch.set_num_threads``: ``cfg.threads``, else the Hydra launcher's ``cpus_per_task``
    (``hydra/launcher=local`` gives each job of a sweep one thread), else one thread.

    One thread by default, not torch's one per core: on a small machine that other work shares,
    torch's threads wait for each other on every operation (a 2-core machine with one core
    busy ran the default run 6.5 times slower with two threads than with one), while on an
    idle one a second thread gains less than 1.5x (docs/costs.md). Where more threads are set
    than the cores other work leaves free, one line says so. Returns the number of threads in use.
    """
    import torch

    threads = cfg.threads
    if threads is None:
        from hydra.core.hydra_config import HydraConfig

        if HydraConfig.initialized():
            threads = HydraConfig.get().launcher.get("cpus_per_task")
    torch.set_num_threads(int(threads or 1))
    threads = torch.get_num_threads()
    busy = busy_cores()
    cores = os.cpu_count() or 1
    if threads > 1 and busy is not None and threads > cores - busy + 0.5:
        print(
            f"note: {threads} torch threads, and other work keeps {busy:.1f} of this machine's {cores} cores busy: "
            f"the threads will wait for each other and the run may be several times slower; threads=1 avoids it",
            flush=True,
        )
    return threads


def busy_cores(seconds: float = 0.1) -> float | None:
    """How many of the machine's cores other processes keep busy now, from two readings of ``/proc/stat``
    ``seconds`` apart (Linux; ``None`` elsewhere). Taken before the run starts, it counts other work.

    Examples:
        >>> busy = busy_cores()
        >>> busy is None or 0.0 <= busy <= (os.cpu_count() or 1)
        True
    """

    def reading() -> tuple[int, int] | None:
        try:
            fields = [int(value) for value in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        except (OSError, ValueError):
            return None
        idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle and iowait
        return sum(fields[:8]), idle  # user nice system idle iowait irq softirq steal

    first = reading()
    if first is None:
        return None
    time.sleep(seconds)
    second = reading()
    if second is None or second[0] <= first[0]:
        return None
    total, idle = second[0] - first[0], second[1] - first[1]
    return (os.cpu_count() or 1) * (total - idle) / total


def mean_metrics(records: list[dict], prefix: str = "train/") -> dict[str, float]:
    """The mean of each scalar over the update records that have it, as ``{prefix + name: mean}``."""
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for record in records:
        for key, value in record.items():
            if value.numel() == 1:
                sums[key] = sums.get(key, 0.0) + float(value)
                counts[key] = counts.get(key, 0) + 1
    return {f"{prefix}{key}": sums[key] / counts[key] for key in sums}


class Run:
    """One training run's state and bookkeeping.

    Args:
        cfg: the example's config (``seed``, ``total_frames``, ``resume``, ``progress``,
            ``env``, ``collector``, ``eval``, ``logger``, ``checkpoint`` nodes).
        run_dir (str or Path): where logs, checkpoints and the summary go (Hydra's run directory);
            a run resumed from a run's folder (``resume=<run>``, or one of its checkpoints)
            continues in that folder instead.
        name (str): the experiment name (logs go to ``logs/<name>/``).
        stateful (dict): ``{checkpoint key: object with state_dict/load_state_dict}``:
            policies, losses, optimisers; ``None`` values are skipped.
        replay: the replay buffer (checkpointed with its D+ and D-).
        eval_env (EnvBase): the evaluation env, one episode per vectorised env.
        eval_policy: the deterministic policy to evaluate.
        reward_key (NestedKey): the per-agent reward the returns are summed from.
        title (str): the learning curve's title.
        pmic (PMIC, optional): PMIC's parts (:class:`~torchrl_pmic.experiments.pmic.PMIC`),
            whose routing statistics are logged as ``pmic/*``; ``None`` with PMIC off.
        to_replay (callable, optional): what the loop writes to the replay from a collected
            batch (default: ``data.reshape(-1)``; QMIX adds its team reward first). Used to
            refill D after a compact resume.
        repository (str or Path, optional): a directory in the git repository whose commit the
            run records and checks on resume (:func:`~torchrl_pmic.experiments.provenance.code_commit`).
            Defaults to ``None``: the repository of the running script, else that of the current
            directory (:func:`~torchrl_pmic.experiments.provenance.find_repository`).
        script (str or Path, optional): the script the stopped line's "continue with:" command runs.
            Defaults to ``None``: ``sys.argv[0]``, which in a job a launcher started from its own
            entry point (submitit's ``_submit.py``) is not the user's: the examples give their ``__file__``.

    Raises:
        ValueError: ``resume=`` names a checkpoint that cannot be read, one made with other
            options (``cfg`` differs from the options the checkpoint keeps in an option that
            changes what the run computes; a missing entry, or buffers and transforms of
            another shape), or one made with other code (without ``resume_force=true``).

    Attributes:
        frames, updates (int), train_seconds (float): the counters, restored on resume; :meth:`batches`
            counts the frames, :meth:`count_updates` the updates.
        final_eval (dict): the last evaluation's episode metrics (the summary's ``final_eval_*``),
            restored on resume: a run killed between its last checkpoint and its summary keeps them.
        shaping_history (list): ``[frames, training return per episode, PMIC bonus per
            episode or None]`` per batch that finished episodes (the summary's last fifth).
        commit (str): the code's commit (:func:`~torchrl_pmic.experiments.provenance.code_commit`),
            saved with every checkpoint.
        forced_resumes, compact_resumes (list of dict): the resumes on other code
            (``resume_force``) and from compact state (with the refill), in ``summary.json``.
        resumes (list of dict): the resumes that changed an option a resume may change
            (``{"frames": ..., "changed": {option: [before, after]}}``), in ``summary.json``.
        stopped_by (str or None): ``"SIGINT"`` or ``"SIGTERM"`` once a signal stopped the run
            before its end.
        pmic_inactive (dict or None): once ``pmic.warmup_report_frames`` frames have passed with
            D+ still short of its warm-up, ``{"positive_transitions": 60, "warmup_transitions": 500,
            "frames": 1000000}``: the bar shows ``pmic=inactive 60/500`` and a note says "PMIC
            inactive: D+ holds 60 of its 500 warm-up transitions after 1000000 frames"; the summary
            keeps it (``pmic_inactive``) if it still holds at the end. ``None`` otherwise.

    Examples:
        The examples' loop, in short (``examples/maddpg_pmic.py`` has it whole)::

            run = Run(cfg, run_dir, name="maddpg_pmic", stateful=..., replay=replay, eval_env=eval_env,
                      eval_policy=policy, title="PMIC-MADDPG")
            for data in run.batches(lambda: make_collector(env, policy_explore, cfg)):
                replay.extend(data.reshape(-1))
                for update in run.count_updates(updates_per_batch):
                    ...  # the estimators' step when due, the algorithm's update
                run.end_batch(data, metrics)
            run.finish()
    """

    def __init__(
        self,
        cfg,
        run_dir: str | Path,
        *,
        name: str,
        stateful: dict,
        replay,
        eval_env,
        eval_policy,
        reward_key=("next", "agents", "reward"),
        title: str,
        pmic=None,
        to_replay: Callable | None = None,
        repository: str | Path | None = None,
        script: str | Path | None = None,
    ):
        self.cfg, self.run_dir, self.name, self.title, self.pmic = cfg, Path(run_dir), name, title, pmic
        self.stateful, self.replay = stateful, replay
        self.to_replay = to_replay or (lambda data: data.reshape(-1))
        self.commit = code_commit(repository)
        self.script = str(script) if script is not None else sys.argv[0]
        self.forced_resumes: list[dict] = []
        self.compact_resumes: list[dict] = []
        self.resumes: list[dict] = []
        self.stopped_by: str | None = None
        self._stop_signal: int | None = None
        self._held_signals: dict | None = None  # the handlers the stop handlers replaced
        self._loop_over = False  # batches() has ended: a signal now only finds the run finishing
        self._saved_frames = -1  # the frames of the last checkpoint written or resumed from
        self._last_checkpoint: Path | None = None
        self._config = cast(dict, OmegaConf.to_container(cfg, resolve=True))  # kept in every checkpoint
        self._refill_to = 0
        self.eval_env, self.eval_policy, self.reward_key = eval_env, eval_policy, reward_key
        self.frames = self.updates = 0
        self.train_seconds = 0.0
        self.eval_history: list[list[float]] = []
        self.shaping_history: list[list] = []
        self.final_eval: dict[str, float] = {}
        self.random_return: float | None = None
        self.output = RunOutput(cfg.total_frames, cfg.progress)  # printed, and written to the job's log file
        weights = hydra_weights_line(cfg)  # PMIC's weights and where they came from: the run's first line
        if weights is not None:
            self.output.say(weights)
        logger_state = None
        resume = self._resume_path()
        if resume is not None:
            try:
                state = checkpoint.load_checkpoint(resume, replay)
            except RuntimeError as err:  # unreadable, or made with other options (the buffers differ)
                raise ValueError(f"resume={cfg.resume!r}: {err}") from err
            compact = state["replay_restored"] == "compact"
            folder = checkpoint.run_folder(cfg.resume) if cfg.resume != "auto" else None
            if folder is not None:  # a run resumes in the folder given to resume=, wherever it was made
                self.run_dir = folder
            _, changed = resume_options(
                state.get("config"), cfg, where=f"resume={cfg.resume!r}", frames=state["frames"]
            )
            self.resumes = list(state.get("resumes", []))
            if changed:
                self.resumes.append({"frames": state["frames"], "changed": changed})
            self._last_checkpoint, self._saved_frames = checkpoint.latest_checkpoint(resume), state["frames"]
            self.forced_resumes = list(state.get("forced_resumes", []))
            forced = check_resume_commit(
                state.get("commit"),
                self.commit,
                force=cfg.resume_force,
                where=f"the checkpoint {resume}",
                root=repository,
            )
            if forced is not None:
                self.forced_resumes.append({"frames": state["frames"], **forced})
            self.compact_resumes = list(state.get("compact_resumes", []))
            if compact:  # D is empty: refill it to what it held (the whole run's frames, up to its capacity)
                self._refill_to = min(state["replay_len"], replay.storage.max_size)
            for key, module in stateful.items():
                if module is None:
                    continue
                if state.get(key) is None:
                    raise ValueError(
                        f"resume={cfg.resume!r}: its checkpoint holds no {key!r}, which this run has: it was "
                        f"made with other options (pmic.enabled, pmic.weights, ...); resume with the "
                        f"options it was made with"
                    )
                try:
                    module.load_state_dict(state[key])
                except RuntimeError as err:  # e.g. a size mismatch: networks of another shape
                    raise ValueError(
                        f"resume={cfg.resume!r}: its checkpoint's {key!r} does not fit this run: it was made with "
                        f"other options or on another environment ({str(err).splitlines()[0]})"
                    ) from None
            self.frames, self.updates, self.train_seconds = state["frames"], state["updates"], state["train_seconds"]
            self.eval_history, self.random_return = state["eval_history"], state["random_return"]
            self.shaping_history = state.get("shaping_history", [])
            logger_state = state["logger"] if "logger.backend" not in changed else None  # another backend: anew
            if logger_state is not None:  # the logs continue where the run does (a compact state's came from elsewhere)
                logger_state = {**logger_state, "log_dir": str(self.run_dir / "logs")}
            if compact:  # its logs so far continue in this run's directory
                _continue_logs(checkpoint.latest_checkpoint(resume), self.run_dir)
            restore_rng(state["rng"])
            if "final_eval" in state:
                self.final_eval = dict(state["final_eval"])
            elif self.done and cfg.eval.interval_frames:  # a checkpoint made before it kept them: evaluate again
                self.final_eval = self._metrics(self._evaluate_episodes())
            logging.truncate_csv_logs(self.run_dir, self.frames)  # rows a killed run logged after it
            if changed and cfg.resume != "auto":
                self._record_options(state["config"])
            self.output.say(self._resumed_line(resume))
        self.logger = logging.make_logger(
            cfg.logger.backend, self.run_dir, name, project=cfg.logger.project, mode=cfg.logger.mode, state=logger_state
        )
        if self.logger is not None and logger_state is None:
            self.logger.log_hparams(logging.flat_hparams(cast(dict, OmegaConf.to_container(cfg, resolve=True))))
        if self.random_return is None:
            self.random_return = evaluate(eval_env, None, cfg.env.max_steps, reward_key=reward_key)
            self.log({"eval/random_return": self.random_return}, 0)
            if cfg.eval.interval_frames:
                self.evaluate()
        batch_frames = cfg.collector.frames_per_batch
        if cfg.total_frames % batch_frames:
            batches = -(-cfg.total_frames // batch_frames)
            self.output.say(
                f"note: total_frames={cfg.total_frames} is not a whole number of collector batches "
                f"(collector.frames_per_batch={batch_frames}): the run trains {batches * batch_frames} "
                f"frames ({batches} batches)"
            )
        self._outputs = ExitStack()
        bar = cfg.progress and self.output.terminal  # off a terminal: progress lines instead (RunOutput.progress)
        if bar:  # library logging (TorchRL's INFO lines) printed above the bar, not through it
            self._outputs.enter_context(logging_redirect_tqdm(loggers=[pylogging.root, pylogging.getLogger("torchrl")]))
        self.bar = tqdm(
            total=cfg.total_frames,
            initial=self.frames,
            unit="frames",
            disable=not bar,
            dynamic_ncols=True,
            smoothing=0,  # the rate and the ETA from the mean over the run: they settle instead of swinging
        )
        self._batch_start = 0.0
        self._new_collector = False
        self.pmic_inactive: dict[str, int] | None = None
        self._reported_inactive = False

    def _resume_path(self) -> Path | None:
        """The checkpoint to resume from: ``resume=`` itself, or with ``resume=auto`` the run
        directory's latest checkpoint if it has one."""
        if self.cfg.resume != "auto":
            return None if not self.cfg.resume else Path(self.cfg.resume)
        try:
            return checkpoint.latest_checkpoint(self.run_dir)
        except FileNotFoundError:
            return None

    @property
    def done(self) -> bool:
        return self.frames >= self.cfg.total_frames

    def log(self, values: dict, step: int | None = None) -> None:
        if self.logger is not None:
            for name, value in values.items():
                self.logger.log_scalar(name, float(value), step=self.frames if step is None else step)

    def evaluate(self) -> None:
        """The deterministic evaluation: logged, added to :attr:`eval_history`, its episode metrics
        kept as :attr:`final_eval` (checkpointed, for the summary's ``final_eval_*``)."""
        result = self._evaluate_episodes()
        self.eval_history.append([self.frames, result["return"]])
        self.log({f"eval/{name}": value for name, value in result.items() if value == value})
        self.final_eval = self._metrics(result)

    def _evaluate_episodes(self) -> dict[str, float]:
        return evaluate_episodes(
            self.eval_env,
            self.eval_policy,
            self.cfg.env.max_steps,
            reward_key=self.reward_key,
            metrics=episode_metrics(self.cfg.env.name),
        )

    @staticmethod
    def _metrics(result: dict[str, float]) -> dict[str, float]:
        return {name: value for name, value in result.items() if name != "return"}

    def save_checkpoint(self) -> None:
        state = {
            "run_dir": str(self.run_dir),
            "frames": self.frames,
            "updates": self.updates,
            "train_seconds": self.train_seconds,
            **{key: module.state_dict() if module is not None else None for key, module in self.stateful.items()},
            "eval_history": self.eval_history,
            "final_eval": self.final_eval,
            "shaping_history": self.shaping_history,
            "random_return": self.random_return,
            "logger": self.logger.state_dict() if self.logger is not None else None,
            "rng": capture_rng(),
            "replay_len": len(self.replay),
            "commit": self.commit,
            "forced_resumes": self.forced_resumes,
            "compact_resumes": self.compact_resumes,
            "resumes": self.resumes,
            "config": self._config,
        }
        self._last_checkpoint = checkpoint.save_checkpoint(
            self.run_dir / "checkpoints", self.frames, state, self.replay, keep=self.cfg.checkpoint.keep
        )
        self._saved_frames = self.frames

    def _record_options(self, saved: dict) -> None:
        """Writes the options the run now continues with into its ``.hydra/config.yaml``, if it has one
        (a resume into the run's folder leaves Hydra's record of it as it was otherwise)."""
        record = self.run_dir / ".hydra" / "config.yaml"
        if not record.exists():
            return
        options = OmegaConf.create(
            {**self._config, "resume": saved.get("resume"), "resume_force": saved.get("resume_force", False)}
        )
        tmp = record.with_suffix(".tmp")
        OmegaConf.save(options, tmp)
        os.replace(tmp, record)

    def _hold_stop_signals(self) -> None:
        """SIGINT and SIGTERM set :attr:`stopped_by`'s signal, for the loop to stop at the end of its
        batch; a second one stops at once. Signals another framework handles (submitit's) are left to it.
        Held from :meth:`batches` to the end of :meth:`finish`: a signal between them must not reach
        Python's default handler (a ``KeyboardInterrupt`` then claims nothing was written)."""
        if self._held_signals is not None or threading.current_thread() is not threading.main_thread():
            return
        self._held_signals = {}
        for signum in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(signum)
            if handler in (signal.default_int_handler, signal.SIG_DFL):
                self._held_signals[signum] = handler
                signal.signal(signum, self._on_stop_signal)

    def _release_stop_signals(self) -> None:
        for signum, handler in (self._held_signals or {}).items():
            signal.signal(signum, handler)
        self._held_signals = None

    def _on_stop_signal(self, signum, frame) -> None:
        name = signal.Signals(signum).name
        again = "Ctrl-C" if signum == signal.SIGINT else name
        if self._stop_signal is not None:
            kept = (
                f"the last checkpoint, {self._last_checkpoint}, is intact"
                if self._last_checkpoint is not None
                else "no checkpoint was written"
            )
            os.write(2, f"\n{name} again: stopped at once; {kept}\n".encode())
            os._exit(128 + signum)
        self._stop_signal = signum
        if self._loop_over:
            os.write(
                2,
                f"\n{name}: the run is finishing: writing the curve and the summary "
                f"({again} again stops at once)\n".encode(),
            )
            return
        os.write(
            2,
            f"\n{name}: stopping once this batch's updates finish, then writing a checkpoint, the curve and "
            f"the summary ({again} again stops at once)\n".encode(),
        )

    def batches(self, make_collector):
        """The collected batches until ``total_frames``, counted into :attr:`frames` and timed.

        ``make_collector()`` builds the collector; it is built anew after every checkpoint
        that :meth:`end_batch` writes before the end (its first reset then draws from the
        RNG state the checkpoint saved), so a resumed run collects exactly what this one
        does. On a resume from a compact checkpoint (one without the replay D), it first
        refills D by collecting with the restored policy, before the first batch it yields.
        Bit-for-bit resume rests on both, which is why the examples take their batches from
        here rather than iterating the collector themselves. Call :meth:`end_batch` once per
        batch.

        After SIGINT or SIGTERM the batch under way is collected, trained on and ended
        (:meth:`end_batch`), then a checkpoint is written and no batch follows: call
        :meth:`finish` as after the last one.

        The run holds SIGINT and SIGTERM from here to the end of :meth:`finish` (a loop left
        early by ``break`` or an error gives them back): a script that ends its loop without
        calling :meth:`finish` keeps them held, and its first Ctrl-C then only says the run is
        finishing.
        """
        collector = make_collector()
        self._hold_stop_signals()
        try:
            try:
                iterator = iter(collector)
                if self._refill_to and not self.done:  # nothing to refill for where no training follows
                    self._refill(iterator)
                while not self.done and self._stop_signal is None:
                    self._batch_start = time.perf_counter()
                    data = next(iterator)
                    self.frames += data.numel()
                    yield data  # the loop's updates and end_batch() run here, whatever signal comes
                    if self._new_collector and self._stop_signal is None:
                        self._new_collector = False
                        collector.shutdown()
                        collector = make_collector()
                        iterator = iter(collector)
                if self._stop_signal is not None and not self.done:  # stopped: checkpoint what is trained
                    self.stopped_by = signal.Signals(self._stop_signal).name
                    if self.cfg.checkpoint.enabled and self.frames != self._saved_frames:
                        self.save_checkpoint()
                self._loop_over = True
            finally:
                collector.shutdown()
        finally:
            if not self._loop_over:  # an error or a loop left early: finish() may never come
                self._release_stop_signals()

    def count_updates(self, count: int) -> Iterator[int]:
        """Counts ``count`` updates into :attr:`updates`, yielding each one's number (from 1, over the
        whole run, resumes included) before the update runs.

        Examples:
            The examples' updates of one batch::

                for update in run.count_updates(updates_per_batch):
                    if pmic is not None and pmic.due(update):
                        ...  # the estimators' step
                    ...  # the algorithm's update
        """
        for _ in range(count):
            self.updates += 1
            yield self.updates

    def _refill(self, iterator) -> None:
        """After a compact resume: collects with the restored exploring policy into D alone
        (not D+/D-, not the frame count, not the noise schedule) until D holds what it held."""
        start, target, added = time.perf_counter(), self._refill_to, 0
        while len(self.replay) < target:
            if self._stop_signal is not None:  # stopped while refilling: the checkpoint resumed from stays the last
                return
            data = next(iterator)
            if isinstance(self.replay, DualProgressiveReplayBuffer):  # D+/D- and the return window stay as restored
                self.replay.extend(self.to_replay(data), route=False)
            else:
                self.replay.extend(self.to_replay(data))
            added += data.numel()
        seconds = round(time.perf_counter() - start, 1)
        self.compact_resumes.append({"frames": self.frames, "refilled_transitions": added, "seconds": seconds})
        self._refill_to = 0
        self.output.say(
            f"resume: compact state (no main replay): refilled D with {added} transitions collected by the "
            f"restored policy in {seconds} s; training continues at {self.frames} frames",
            write=tqdm.write if not self.bar.disable else None,
        )

    def end_batch(self, data, metrics: dict, *, episode_reward_key=("next", "agents", "episode_reward")) -> None:
        """Call after a batch's updates, with the batch :meth:`batches` gave and the update metrics.

        Logs the training return, D+/D- routing, frames/s and ``metrics``; evaluates and
        checkpoints when due (the training clock stops first). With PMIC's
        ``train/pmic_bonus`` (the mean bonus per sampled transition) in ``metrics``, it
        also logs ``train/pmic_bonus_per_episode``: that mean times ``env.max_steps``, in
        the units of ``train/return`` (both per agent, summed over an episode); the same
        for the bonus' terms ``train/pmic_bonus_mine`` and ``train/pmic_bonus_club``. With
        ``pmic.weights=reward_scale``, ``train/pmic_reward_scale`` (in ``metrics``) is the task
        reward's running mean magnitude per step that the weights are fractions of. Once
        ``pmic.warmup_report_frames`` have passed with the bonus still waiting for D+, the bar
        says so (see :attr:`pmic_inactive`).
        """
        self.train_seconds += time.perf_counter() - self._batch_start
        metrics = dict(metrics)
        for name in ("train/pmic_bonus", "train/pmic_bonus_mine", "train/pmic_bonus_club"):
            if name in metrics:
                metrics[f"{name}_per_episode"] = float(metrics[name]) * self.cfg.env.max_steps
        done = data["next", "done"].squeeze(-1)
        if done.any():
            metrics["train/return"] = team_reward(data, episode_reward_key)[done].mean()
            self.shaping_history.append(
                [self.frames, float(metrics["train/return"]), metrics.get("train/pmic_bonus_per_episode")]
            )
        if self.pmic is not None:
            metrics.update({f"pmic/{key}": value for key, value in self.pmic.routing_stats().items()})
        metrics["perf/fps"] = self.frames / max(self.train_seconds, 1e-9)
        self.log(metrics)
        self.bar.update(data.numel())
        postfix = {}  # the bar's own rate is the one rate shown
        if "train/return" in metrics:
            postfix["return"] = f"{float(metrics['train/return']):.1f}"
        if self.eval_history:
            postfix["eval"] = f"{self.eval_history[-1][1]:.1f}"
        self._report_warmup(postfix)
        self.bar.set_postfix(postfix)
        self.output.progress(self.frames, metrics["perf/fps"], postfix)

        cfg, last = self.cfg, self.done
        batch_frames = cfg.collector.frames_per_batch
        if cfg.eval.interval_frames and (last or self.frames % cfg.eval.interval_frames < batch_frames):
            self.evaluate()
        due = last or (cfg.checkpoint.interval_frames and self.frames % cfg.checkpoint.interval_frames < batch_frames)
        if cfg.checkpoint.enabled and due:
            self.save_checkpoint()
            self._new_collector = not last

    def _report_warmup(self, postfix: dict) -> None:
        """PMIC's bonus still waiting for D+ after ``pmic.warmup_report_frames``: said on the bar
        (``pmic=inactive 60/500``), in a note printed once (and once more if it switches on later),
        and kept in :attr:`pmic_inactive` for the summary. A report only: nothing the run computes changes."""
        shortfall = self.pmic.warmup_shortfall() if self.pmic is not None else None
        if shortfall is None or self.frames < self.cfg.pmic.warmup_report_frames:
            if self.pmic_inactive is not None:
                self.output.say(f"note: PMIC active from {self.frames} frames: D+ reached its warm-up", tqdm.write)
            self.pmic_inactive = None
            return
        held, needed = shortfall
        self.pmic_inactive = {"positive_transitions": held, "warmup_transitions": needed, "frames": self.frames}
        postfix["pmic"] = f"inactive {held}/{needed}"
        if not self._reported_inactive:
            self._reported_inactive = True
            self.output.say(f"note: {_inactive_line(self.pmic_inactive)}", tqdm.write)

    def finish(self, **extra) -> dict:
        """The learning curve, ``summary.json`` and the ``summary:`` line; returns the summary.

        Every return in the summary is rounded to 4 decimals; ``train_seconds`` to the
        millisecond and ``fps`` to 0.1 frame/s.

        Raises:
            SystemExit: after a stop by a signal (:attr:`stopped_by`), once everything is
                written and a last line has said where and which command continues the run:
                status 128 + the signal's number (130 for Ctrl-C), as a shell reports it.
        """
        self._hold_stop_signals()  # a signal now: the run is finishing anyway (a second one stops at once)
        try:
            summary = self._finish(extra)
        except BaseException:
            self._release_stop_signals()
            raise
        if self.stopped_by is not None:  # the handlers stay: a second signal while the process exits stops at once
            self.output.say(self._stopped_line())
            self.output.close()
            raise SystemExit(128 + signal.Signals[self.stopped_by].value)
        output.FINISHED_RUN_DIRS.append(self.run_dir)
        self.output.close()
        self._release_stop_signals()
        return summary

    def _stopped_line(self) -> str:
        stopped = f"stopped by {self.stopped_by} at {self.frames} of {self.cfg.total_frames} frames"
        if self._last_checkpoint is None:
            return (
                f"{stopped}: the curve and summary so far are in {self.run_dir}; no checkpoint "
                f"(checkpoint.enabled=false), so the run cannot be continued"
            )
        command = f"python {shlex.quote(self.script)} resume={shlex.quote(str(self.run_dir))}"
        where = f"checkpoint {self._last_checkpoint}, curve and summary in {self.run_dir}"
        return f"{stopped}: {where}\ncontinue with: {command}"

    def _resumed_line(self, resume: Path) -> str:
        """Where a resumed run goes on from, or that it has finished already."""
        frames, total = self.frames, self.cfg.total_frames
        if frames >= total:
            return (
                f"resume: the run in {self.run_dir} has finished ({frames:,} of total_frames={total:,}): nothing to "
                f"train; its summary follows (a larger total_frames=... trains it further)"
            )
        return f"resume: resuming from frame {frames:,} of {total:,} ({resume})"

    def _finish(self, extra: dict) -> dict:
        self.bar.close()
        self._outputs.close()
        history = self.eval_history
        shaping = [row for row in self.shaping_history if row[2] is not None]
        if history:
            panel = tuple(map(list, zip(*shaping))) if shaping else None
            logging.plot_learning_curve(
                [f for f, _ in history],
                [r for _, r in history],
                self.run_dir / "learning_curve.png",
                title=self.title,
                baseline=self.random_return,
                shaping=panel,
            )
        last_fifth = [row for row in self.shaping_history if row[0] > 0.8 * self.frames]
        train_return = _mean([row[1] for row in last_fifth])
        bonus = _mean([row[2] for row in last_fifth if row[2] is not None])
        summary = {
            "frames": self.frames,
            "train_seconds": round(self.train_seconds, 3),
            "fps": round(self.frames / max(self.train_seconds, 1e-9), 1),
            "final_eval_return": _round(history[-1][1]) if history else None,
            "best_eval_return": _round(max(r for _, r in history)) if history else None,
            "random_return": _round(self.random_return),
            "train_return_per_episode_last_fifth": train_return,
            **({"pmic_bonus_per_episode_last_fifth": bonus} if bonus is not None else {}),
            **({"pmic_inactive": self.pmic_inactive} if self.pmic_inactive is not None else {}),
            **extra,
            "env": self.cfg.env.name,
            "commit": self.commit,
            **({"forced_resumes": self.forced_resumes} if self.forced_resumes else {}),
            **({"compact_resumes": self.compact_resumes} if self.compact_resumes else {}),
            **({"resumes": self.resumes} if self.resumes else {}),
            **({"stopped_by": self.stopped_by} if self.stopped_by is not None else {}),
            "run_dir": str(self.run_dir),
            **{f"final_eval_{name}": _round(value) for name, value in self.final_eval.items()},
        }
        logging.write_json(self.run_dir / "summary.json", summary)
        if self.logger is not None and hasattr(self.logger.experiment, "finish"):
            self.logger.experiment.finish()  # wandb
        self.output.say("summary: " + " ".join(f"{key}={_one_word(value)}" for key, value in summary.items()))
        if self.pmic_inactive is not None:
            self.output.say(f"note: {_inactive_line(self.pmic_inactive)}")
        if bonus is not None and train_return is not None and abs(bonus) > abs(train_return):
            self.output.say(
                f"note: over the last fifth of training PMIC's bonus per episode ({bonus}) outweighs the "
                f"training return per episode ({train_return}): the shaping is the task, not a nudge; "
                f"pmic.alpha and pmic.beta weigh its two terms (at small budgets this is expected, also "
                f"with the authors' code)."
            )
        return summary


def _continue_logs(folder: Path, run_dir: Path) -> None:
    """Copies the CSV logs that go with the compact checkpoint ``folder`` into ``run_dir/logs``.

    Those are the compact resume state's own ``logs/``
    (``export_compact`` in the checkout's ``benchmarks/reproduction/campaign.py``), else those of the run
    directory the checkpoint folder sits in (``<run>/checkpoints/frames_*``); nothing where
    they already are ``run_dir``'s. Each file replaces the one of the same name in
    ``run_dir``, so that no row is logged twice; the rows after the checkpoint's frames are
    then dropped (:func:`~torchrl_pmic.experiments.logging.truncate_csv_logs`).

    Args:
        folder (Path): the checkpoint folder the run resumes from.
        run_dir (Path): the run's directory.
    """
    candidates = [folder / "logs"]
    if folder.parent.name == "checkpoints":
        candidates.append(folder.parent.parent / "logs")
    source = next((path for path in candidates if path.is_dir()), None)
    target = run_dir / "logs"
    if source is None or (target.exists() and source.resolve() == target.resolve()):
        return
    for csv_file in source.glob("*/scalars/**/*.csv"):
        destination = target / csv_file.relative_to(source)
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(csv_file, destination)


def _inactive_line(inactive: dict[str, int]) -> str:
    """What a run whose bonus still waits for its warm-up says, in words."""
    held, needed = inactive["positive_transitions"], inactive["warmup_transitions"]
    return (
        f"PMIC inactive: D+ holds {held} of its {needed} warm-up transitions after {inactive['frames']} frames: "
        f"the bonus is 0 until D+ holds pmic.warmup_transitions={needed} (D+ takes only the episodes above "
        f"its threshold, logged as pmic/threshold)"
    )


def _one_word(value) -> str:
    """A summary value as one word of the ``summary:`` line (lists and dicts as compact JSON)."""
    return json.dumps(value, separators=(",", ":")) if isinstance(value, (list, dict)) else str(value)


def _round(value: float | None) -> float | None:
    """The summary's one rounding of a return or metric: 4 decimals."""
    return None if value is None else round(value, 4)


def _mean(values: list[float]) -> float | None:
    return _round(sum(values) / len(values)) if values else None
