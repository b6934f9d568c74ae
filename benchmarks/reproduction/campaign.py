"""A campaign: an experiment's runs trained over several invocations, cut at frame milestones they share.

``benchmarks/reproduce.py`` trains every run of an experiment to the next milestone
(``total_frames`` = the milestone, ``resume=auto``), one Hydra sweep per group of
configurations, and continues from there in its next invocation. Each run's directory is
``<sweep>/<name>``, where ``name`` is Hydra's ``override_dirname`` of the run's own
overrides (its seed and its group's swept values): the same on every invocation and for
a requeued cluster job, so that ``resume=auto`` finds the run's checkpoint.

Between machines a run travels as its *compact* resume state (:func:`export_compact`,
:func:`seed_run_dir`): its checkpoint without the main replay D (D+, D-, the networks and
optimisers, the counters, RNG states and the CSV logs so far stay).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import platform
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from reproduction.paper import EXPERIMENTS, example_of
from torchrl_pmic.experiments.checkpoint import CHECKPOINT_PREFIX, COMPACT_REPLAY, latest_checkpoint
from torchrl_pmic.experiments.logging import truncate_csv_logs

__all__ = [
    "NO_END_RECORDED",
    "RUN_SUBDIR",
    "PlannedRun",
    "checkpoint_frames",
    "committed_speed_per_run",
    "export_compact",
    "folder_bytes",
    "group_alive",
    "group_members",
    "launch",
    "milestones",
    "next_milestone",
    "plan_runs",
    "plan_seed_sets",
    "resume_frames",
    "runs_of_sweep",
    "seed_run_dir",
    "stop_on_sigterm",
    "this_machine",
    "wait_for_group",
]

#: a campaign invocation's ``stopped`` in experiment.json until it ends: what stays there of one killed from
#: outside (benchmarks/reproduce.py writes it, benchmarks/write_results.py counts it)
NO_END_RECORDED = (
    "no end recorded: killed from outside during a segment (its wall_seconds and frames_after are as of the "
    "last sweep that ended; that segment's time is lost)"
)
#: ``hydra.sweep.subdir`` of a campaign's sweeps: each run's directory named by its own overrides
RUN_SUBDIR = "${hydra.job.override_dirname}"
#: the description of a compact resume state (its frames, commit and size), readable without torch
RESUME_INFO = "resume.json"


@dataclass(frozen=True)
class PlannedRun:
    """One run of a campaign.

    Attributes:
        index (int): its place in the experiment's plan (its folder ``runs/<index:03d>``).
        group (str): the experiment's group of configurations it belongs to.
        name (str): its directory in the group's sweep: Hydra's ``override_dirname`` of
            ``overrides``.
        overrides (tuple of str): its own overrides (the seed, its group's values).
    """

    index: int
    group: str
    name: str
    overrides: tuple[str, ...]

    @property
    def key(self) -> str:
        return f"{self.group}/{self.name}"


def _expand(overrides: list[str]) -> list[list[str]]:
    """Each override as the list of per-job overrides Hydra's basic sweeper makes of it
    (``"a=true,false"`` -> ``["a=True", "a=False"]``: Hydra writes the values it parsed)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    expanded = []
    for override in OverridesParser.create().parse_overrides(overrides):
        key = override.get_key_element()
        if override.is_sweep_override():
            expanded.append([f"{key}={value}" for value in override.sweep_string_iterator()])
        else:
            expanded.append([f"{key}={override.get_value_element_as_str()}"])
    return expanded


def plan_runs(groups: dict[str, list[str]], seeds: str, first_index: int = 0) -> list[PlannedRun]:
    """Every run of an experiment: per group, every swept value times every seed.

    Args:
        groups (dict): ``{group: overrides}``, the experiment's groups in order
            (:data:`~reproduction.paper.EXPERIMENTS`); ``"key=a,b"`` sweeps.
        seeds (str): comma-separated seeds.
        first_index (int): the index of the first run (the runs planned before, when seeds are
            added to a campaign: :func:`plan_seed_sets`).

    Examples:
        >>> runs = plan_runs({"maddpg_and_pmic": ["pmic.enabled=true,false"], "maximise_only": ["pmic.beta=0"]}, "0,1")
        >>> [run.key for run in runs][:3]  # doctest: +NORMALIZE_WHITESPACE
        ['maddpg_and_pmic/pmic.enabled=True,seed=0', 'maddpg_and_pmic/pmic.enabled=True,seed=1',
         'maddpg_and_pmic/pmic.enabled=False,seed=0']
        >>> runs[-1].key, runs[-1].index
        ('maximise_only/pmic.beta=0,seed=1', 5)
    """
    runs: list[PlannedRun] = []
    for group, overrides in groups.items():
        for combination in itertools.product(*_expand([*overrides, f"seed={seeds}"])):
            name = ",".join(sorted(combination))  # Hydra's override_dirname: sorted, joined by ","
            runs.append(PlannedRun(first_index + len(runs), group, name, tuple(combination)))
    return runs


def plan_seed_sets(groups: dict[str, list[str]], seed_sets: list[str]) -> list[PlannedRun]:
    """The runs of a campaign whose seeds came in sets: the first set its own, the others added to it later.

    Each set is planned after the runs of the sets before it, so that adding seeds leaves every
    run planned before at its index, and so its committed data at ``runs/<index>``.

    Args:
        groups (dict): as for :func:`plan_runs`.
        seed_sets (list of str): comma-separated seeds per set, in the order they were given;
            no seed in two sets.

    Examples:
        >>> groups = {"maddpg_and_pmic": ["pmic.enabled=true,false"]}
        >>> [(run.index, run.name) for run in plan_seed_sets(groups, ["0", "5,6"])]  # doctest: +NORMALIZE_WHITESPACE
        [(0, 'pmic.enabled=True,seed=0'), (1, 'pmic.enabled=False,seed=0'), (2, 'pmic.enabled=True,seed=5'),
         (3, 'pmic.enabled=True,seed=6'), (4, 'pmic.enabled=False,seed=5'), (5, 'pmic.enabled=False,seed=6')]
    """
    seen: set[str] = set()
    runs: list[PlannedRun] = []
    for seeds in seed_sets:
        chosen = seeds.split(",")
        repeated = sorted(seen & set(chosen)) or sorted({seed for seed in chosen if chosen.count(seed) > 1})
        if repeated:
            raise ValueError(f"seeds {','.join(repeated)} appear twice in the campaign's seed sets {seed_sets}")
        seen.update(chosen)
        runs += plan_runs(groups, seeds, first_index=len(runs))
    return runs


def seed_of(run: PlannedRun) -> str:
    """The seed of ``run``, as its ``seed=`` override gives it.

    Examples:
        >>> seed_of(plan_runs({"g": ["pmic.beta=0"]}, "3")[0])
        '3'
    """
    return next(item.split("=", 1)[1] for item in run.overrides if item.startswith("seed="))


def of_seeds(runs: list[PlannedRun], seeds: str) -> list[PlannedRun]:
    """The runs of ``runs`` whose seed is one of the comma-separated ``seeds``, in their order.

    Examples:
        >>> [run.name for run in of_seeds(plan_runs({"g": ["pmic.beta=0"]}, "0,1,2"), "2,0")]
        ['pmic.beta=0,seed=0', 'pmic.beta=0,seed=2']
    """
    chosen = set(seeds.split(","))
    return [run for run in runs if seed_of(run) in chosen]


def launches(
    of_group: list[PlannedRun], behind: list[PlannedRun], parallel: int | None
) -> list[tuple[str | None, PlannedRun | None]]:
    """How a group's runs that are behind are launched: ``(seeds, None)`` for one sweep of those
    seeds (every run of the group with one of them), ``(None, run)`` for a run alone.

    The seeds all of whose runs are behind go in sweeps of at most ``parallel`` runs side by
    side (``None``: all in one), whole seeds each, in the campaign's order; a seed only some of
    whose runs are behind (a fresh clone's, say) has those runs launched one at a time.

    Examples:
        >>> runs = plan_seed_sets({"g": ["pmic.enabled=true,false"]}, ["0,1,2"])
        >>> launches(runs, runs, 4)
        [('0,1', None), ('2', None)]
        >>> [(seeds, run and run.key) for seeds, run in launches(runs, runs[1:], None)]
        [('1,2', None), (None, 'g/pmic.enabled=False,seed=0')]
    """
    seeds = list(dict.fromkeys(seed_of(run) for run in of_group))
    whole = [seed for seed in seeds if all(run in behind for run in of_group if seed_of(run) == seed)]
    per_seed = len(of_group) // len(seeds)
    if parallel is not None and parallel < per_seed:
        raise SystemExit(
            f"error: --parallel {parallel}: a sweep holds whole seeds, and a seed of {of_group[0].group} has "
            f"{per_seed} runs; give --parallel {per_seed} or more"
        )
    size = max(1, len(whole) if parallel is None else parallel // per_seed)
    sweeps: list[tuple[str | None, PlannedRun | None]] = [
        (",".join(whole[i : i + size]), None) for i in range(0, len(whole), size)
    ]
    return sweeps + [(None, run) for run in behind if seed_of(run) not in whole]


def milestones(total: int, every: int) -> list[int]:
    """The frames a campaign's runs stop at: every ``every`` frames, and ``total``.

    Examples:
        >>> milestones(1_200_000, 500_000)
        [500000, 1000000, 1200000]
    """
    if every < 1:
        raise ValueError(f"--milestone must be >= 1 frame, got {every}")
    return [*range(every, total, every), total]


def next_milestone(frames_done: int, total: int, every: int) -> int:
    """The first milestone past ``frames_done`` (``total`` once past the last).

    Examples:
        >>> next_milestone(0, 1_200_000, 500_000), next_milestone(502_400, 1_200_000, 500_000)
        (500000, 1000000)
    """
    return next((m for m in milestones(total, every) if m > frames_done), total)


def checkpoint_frames(run_dir: Path) -> int:
    """The frames of the run directory's latest checkpoint (0 without one)."""
    try:
        return int(latest_checkpoint(run_dir).name[len(CHECKPOINT_PREFIX) :])
    except (FileNotFoundError, ValueError):
        return 0


def folder_bytes(path: Path) -> int:
    """The size of every file under ``path``."""
    return sum(file.stat().st_size for file in Path(path).rglob("*") if file.is_file())


def export_compact(run_dir: Path, destination: Path, checkpoint: Path | None = None) -> dict:
    """Writes the run's latest checkpoint (or ``checkpoint``) as compact resume state into ``destination``.

    ``destination`` gets ``state.pt`` (the run's state, without the logger's in-memory
    history of every scalar: the CSV logs carry it), ``replay_compact.pt`` (D+, D-, the
    routing state and the transforms; not D), the CSV logs up to the checkpoint's frames
    and ``resume.json`` (frames, commit, bytes). Returns what ``resume.json`` holds.

    The new state is written into a sibling folder first and takes ``destination``'s place
    by renames, so that an export interrupted anywhere leaves ``destination`` holding the
    former complete state or the new one, never a part of either (:func:`resume_frames`
    completes an export stopped between its two renames).

    Args:
        run_dir (Path): a run directory with a checkpoint.
        destination (Path): the resume state's folder (replaced).
        checkpoint (Path, optional): one of the run's checkpoint folders. Defaults to the latest.
    """
    source = Path(checkpoint) if checkpoint is not None else latest_checkpoint(run_dir)
    state = torch.load(source / "state.pt", weights_only=True)
    destination = Path(destination)
    _complete_export(destination)
    new, old = _export_siblings(destination)
    shutil.rmtree(new, ignore_errors=True)  # what an export killed while writing left
    new.mkdir(parents=True)
    logger = state.get("logger")
    if isinstance(logger, dict) and isinstance(logger.get("local"), dict):
        logger["local"]["scalars"] = {}  # the CSV files below hold the same rows
    torch.save(state, new / "state.pt")
    shutil.copy(source / COMPACT_REPLAY, new / COMPACT_REPLAY)
    for csv_file in Path(run_dir).glob("logs/*/scalars/**/*.csv"):
        target = new / csv_file.relative_to(run_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(csv_file, target)
    truncate_csv_logs(new, state["frames"])
    info = {"frames": state["frames"], "commit": state.get("commit"), "bytes": folder_bytes(new)}
    (new / RESUME_INFO).write_text(json.dumps(info, indent=2) + "\n")  # last: the new state is complete
    if destination.exists():
        os.rename(destination, old)
    os.rename(new, destination)
    shutil.rmtree(old, ignore_errors=True)
    return info


def _export_siblings(destination: Path) -> tuple[Path, Path]:
    """The folders beside ``destination`` that :func:`export_compact` writes the new state into and
    moves the former one to."""
    return destination.with_name(f".{destination.name}.new"), destination.with_name(f".{destination.name}.old")


def _complete_export(destination: Path) -> None:
    """Completes an export of ``destination`` that stopped between its two renames (the former state
    moved away, the new one complete beside it); removes the former state an export left behind."""
    new, old = _export_siblings(destination)
    if not destination.exists() and (new / RESUME_INFO).exists():
        os.rename(new, destination)
    if destination.exists():
        shutil.rmtree(old, ignore_errors=True)


def resume_frames(source: Path) -> int:
    """The frames of a compact resume state (0 where there is none), once an interrupted
    :func:`export_compact` to it is completed."""
    _complete_export(Path(source))
    info = Path(source) / RESUME_INFO
    return json.loads(info.read_text())["frames"] if info.exists() else 0


def seed_run_dir(source: Path, run_dir: Path) -> Path:
    """Makes ``run_dir`` hold the compact resume state ``source`` as its latest checkpoint.

    A run started there with ``resume=auto`` then resumes from it (and refills D); its CSV
    logs continue the ones the state carries. Returns the checkpoint folder.
    """
    source, run_dir = Path(source), Path(run_dir)
    checkpoints = run_dir / "checkpoints"
    target = checkpoints / f"{CHECKPOINT_PREFIX}{resume_frames(source):012d}"
    shutil.rmtree(checkpoints, ignore_errors=True)
    shutil.rmtree(run_dir / "logs", ignore_errors=True)
    target.mkdir(parents=True)
    for name in ("state.pt", COMPACT_REPLAY):
        shutil.copy(source / name, target / name)
    if (source / "logs").is_dir():
        shutil.copytree(source / "logs", run_dir / "logs")
    (checkpoints / "latest").write_text(target.name)
    return target


def launch(command: list[str], deadline: float | None, cwd: Path | None = None) -> bool:
    """Runs a sweep in a process group of its own; returns whether it ended before ``deadline``.

    At the deadline the sweep is killed (SIGKILL): its runs keep their last milestone's
    checkpoint. Stopped by Ctrl-C, or by SIGTERM (:func:`stop_on_sigterm`), it passes SIGINT to
    the sweep's runs (:func:`runs_of_sweep`), so that each ends its batch and writes a checkpoint
    (``torchrl_pmic.experiments.run``), waits for all of them, and raises the interrupt again; a
    second Ctrl-C while it waits kills them. The sweep starts with SIGINT's default action, so
    that its runs handle it even where ``reproduce.py`` itself ignores it (started in the
    background).
    """
    print("$", " ".join(command[1:]), flush=True)
    process = subprocess.Popen(command, cwd=cwd, start_new_session=True, preexec_fn=_default_sigint)
    try:
        while process.poll() is None:
            if deadline is not None and time.time() > deadline:
                os.killpg(process.pid, signal.SIGKILL)  # checkpoints are atomic: each run keeps its last one
                wait_for_group(process)
                return False
            time.sleep(1.0)
    except KeyboardInterrupt:
        print("stopping the sweep: each run ends its batch and writes a checkpoint (Ctrl-C again kills them)")
        try:
            for pid in runs_of_sweep(process.pid):
                with contextlib.suppress(ProcessLookupError):  # it ended meanwhile
                    os.kill(pid, signal.SIGINT)
            wait_for_group(process)
        except KeyboardInterrupt:
            os.killpg(process.pid, signal.SIGKILL)
            wait_for_group(process)
        raise
    wait_for_group(process)  # a run whose launcher ended first may still be writing its checkpoint
    if process.returncode != 0:
        raise SystemExit(f"error: the sweep failed (exit status {process.returncode}): {' '.join(command[1:])}")
    return True


def wait_for_group(process: subprocess.Popen, poll_seconds: float = 0.2) -> None:
    """Waits until ``process`` and every other process of its process group have ended.

    The sweep's runs are its launcher's children: one can outlive the launcher while it writes
    its checkpoint, and the campaign must not read its run directory until it has.
    """
    process.wait()
    while group_alive(process.pid):
        time.sleep(poll_seconds)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def group_members(pgid: int) -> list[tuple[int, str]] | None:
    """``(pid, command line)`` of every live process of process group ``pgid`` (zombies left out);
    ``None`` without procfs."""
    proc = Path("/proc")
    if not proc.is_dir():
        return None
    members = []
    for stat in proc.glob("[0-9]*/stat"):
        try:
            # "pid (comm) state ppid pgrp ...": comm may hold spaces and parentheses, so split after its last ")"
            state, _ppid, pgrp = stat.read_text().rsplit(")", 1)[1].split()[:3]
            if int(pgrp) != pgid or state == "Z":
                continue
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError, ValueError):
            continue  # it ended while being read
        members.append((int(stat.parent.name), cmdline))
    return members


def runs_of_sweep(pgid: int) -> list[int]:
    """The processes of a sweep (process group ``pgid``) that a stop signal goes to: the runs.

    With the local launcher these are submitit's task processes (``submitit.core._submit``);
    its controller, in the same group, must not get the signal: it passes it on to its tasks
    and kills those still alive a second later (``kill_tasks``), before a run with a full
    replay has written its checkpoint. Where no such process is found (no procfs, another
    launcher), every process of the group.
    """
    members = group_members(pgid)
    tasks = [pid for pid, cmdline in members or [] if "submitit.core._submit" in cmdline]
    if tasks:
        return tasks
    return [pid for pid, _ in members] if members is not None else [-pgid]


def group_alive(pgid: int) -> bool:
    """Whether a process of process group ``pgid`` still runs (a zombie, ended but not yet reaped, does not)."""
    members = group_members(pgid)
    if members is None:  # no procfs: any member, zombies too
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        return True
    return bool(members)


def stop_on_sigterm() -> None:
    """Makes SIGTERM stop the campaign as Ctrl-C does (the sweep's runs write their checkpoints first)."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt("SIGTERM")

    signal.signal(signal.SIGTERM, interrupt)


def this_machine() -> str:
    """This machine as an invocation records it (``experiment.json``'s ``machine``)."""
    return f"{platform.machine()} {platform.system()}, {os.cpu_count()} cores, no GPU used"


def committed_speed_per_run(results: Path, experiment: str, extra: list[str]) -> tuple[float, str] | None:
    """The slowest seconds per frame per run of the groups timed in the other committed experiments that run
    ``experiment``'s example with its fixed overrides (its task) and ``extra``, every invocation of them on a
    machine described as this one (:func:`this_machine`); with the experiment and group it came from. ``None``
    where there is none.

    Args:
        results (Path): the committed experiments' folder (``benchmarks/results``).
        experiment (str): the experiment whose first group has no sweep timed.
        extra (list of str): the campaign's ``--extra`` overrides, which the other's must equal.
    """
    fixed, best = EXPERIMENTS[experiment][0], None
    for name, (other_fixed, *_) in sorted(EXPERIMENTS.items()):
        meta_file = results / name / "experiment.json"
        same_task = name != experiment and other_fixed == fixed and example_of(name) == example_of(experiment)
        if not same_task or not meta_file.exists():
            continue
        meta = json.loads(meta_file.read_text())
        machines = {invocation.get("machine") for invocation in meta.get("invocations", [])} or {meta.get("machine")}
        if meta.get("extra", []) != extra or machines != {this_machine()}:
            continue
        for group, per_frame in meta.get("seconds_per_frame", {}).items():
            size = sum(key.startswith(f"{group}/") for key in meta.get("frames_done", {}))
            if size and (best is None or per_frame / size > best[0]):
                best = (per_frame / size, f"{name}'s {group}")
    return best
