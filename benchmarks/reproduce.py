"""The paper's experiments, one command each: campaigns of Hydra sweeps on submitit that stop and resume.

    python benchmarks/reproduce.py wildlife_rescue          # MADDPG, PMIC-MADDPG, maximise-only
    python benchmarks/reproduce.py cooperative_navigation   # MADDPG vs PMIC-MADDPG
    python benchmarks/reproduce.py predator_prey            # 3 predators, MADDPG vs PMIC-MADDPG
    python benchmarks/reproduce.py exploration              # MADDPG on predator-prey with Gaussian noise, beside
                                                            # predator_prey's runs (OU noise, the default)
    python benchmarks/reproduce.py ablations                # predator-prey 3: w/o Du-PCB, alpha=0, beta=0
                                                            # (with predator_prey's runs as the full method)
    python benchmarks/reproduce.py qmix_gate --seeds 0,1,2  # QMIX alone on predator-prey 3 (examples/qmix_pmic.py),
    python benchmarks/reproduce.py qmix_predator_prey       # then QMIX vs PMIC-QMIX there
    python benchmarks/reproduce.py EXPERIMENT --seeds 0,1 --frames 48000 --launcher local   # smaller
    python benchmarks/reproduce.py wildlife_rescue --groups maddpg   # some of its groups only (here MADDPG alone)
    python benchmarks/reproduce.py EXPERIMENT --copy-only   # re-copy and re-aggregate runs already made
    python benchmarks/reproduce.py predator_prey --frames 4000000 --minutes 110   # a campaign: 110 min at most,
                                                            # then again (here or in a fresh clone) to go on
    python benchmarks/reproduce.py predator_prey --status   # per configuration and seed: frames done of N
    python benchmarks/reproduce.py predator_prey --add-seeds 5,6,7 --minutes 110   # more seeds for a campaign,
                                                            # its committed runs left as they are

An experiment is a campaign: every run is trained to the next frame milestone
(``--milestone``, every 500k frames, and the run's total), all of them, before any goes
further, by ``examples/maddpg_pmic.py -m ... total_frames=<milestone> resume=auto``, one
sweep per group of configurations (``hydra/launcher=local``: every job at once, one torch
thread each; ``slurm`` sends the same jobs to a cluster), into
``outputs/reproduce/<experiment>/<group>/<overrides>``. A segment that would not fit in
what is left of ``--minutes`` (by the group's last frames/s; for a group's first segment, the
slowest other group's per run, or in an experiment with none timed, the slowest group's per run
of a committed experiment on the same task and machine: estimates) is not started; with the local
launcher one that overruns it is stopped, and its runs keep their last milestone's
checkpoint. Each stop writes every unfinished run's compact resume state into
``benchmarks/results/<experiment>/resume/`` (commit it: a fresh clone continues from it),
and every finished run's config, overrides, summary, evaluation CSVs and training return
and PMIC-bonus CSVs into ``benchmarks/results/<experiment>/runs/`` (the committed run data),
with the aggregate there (``benchmarks/aggregate.py``: curves, final table with intervals)
and the campaign's progress in ``experiment.json``. ``benchmarks/write_results.py`` turns
every aggregate into ``docs/RESULTS.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from reproduction.campaign import (
    NO_END_RECORDED,
    RUN_SUBDIR,
    PlannedRun,
    checkpoint_frames,
    committed_speed_per_run,
    export_compact,
    folder_bytes,
    launch,
    launches,
    next_milestone,
    of_seeds,
    plan_seed_sets,
    resume_frames,
    seed_run_dir,
    stop_on_sigterm,
    this_machine,
)
from reproduction.paper import ENTRIES, EXPERIMENTS, REUSE, example_of
from reproduction.registration import check_registered
from torchrl_pmic.experiments.provenance import code_commit

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
OUTPUTS = ROOT / "outputs" / "reproduce"
DEFAULT_MILESTONE = 500_000
DEFAULT_SEEDS = "0,1,2,3,4"
#: what one campaign's resume states should add to the repository at most
RESUME_BUDGET_BYTES = 100 * 2**20

#: training logs kept besides the evaluation CSVs: the return, PMIC's bonus (the reward's two parts) and its MINE and
#: CLUB terms, the estimates and CLUB's log-variance; and what drives the bonus (torchrl_pmic.experiments.mechanism):
#: the per-sample estimates' quantiles on the sampled batch, D+ and D-, how deterministic the policy is, epsilon
KEPT_TRAIN_LOGS = (
    "return.csv",
    "pmic_bonus.csv",
    "pmic_bonus_per_episode.csv",
    "pmic_bonus_mine_per_episode.csv",
    "pmic_bonus_club_per_episode.csv",
    "mi_mine.csv",
    "mi_club.csv",
    "club_log_var.csv",
    *(
        f"{name}_{where}_q{q}.csv"
        for name, where in (("mine", "batch"), ("club", "batch"), ("mine", "positive"), ("club", "negative"))
        for q in ("05", "50", "95")
    ),
    "action_spread.csv",
    "actor_action_gap.csv",
    "greedy_share.csv",
    "epsilon.csv",
)
#: the options the campaign sets on every run (left out of the runs' directory names)
CAMPAIGN_KEYS = ("total_frames", "eval.interval_frames", "checkpoint.interval_frames", "progress", "resume")


def keep_run_data(run: Path, target: Path) -> None:
    """Copies a run's config, overrides, summary, eval CSVs, routing CSVs and :data:`KEPT_TRAIN_LOGS`."""
    shutil.rmtree(target, ignore_errors=True)
    (target / ".hydra").mkdir(parents=True)
    for name in ("overrides.yaml", "config.yaml"):
        shutil.copy(run / ".hydra" / name, target / ".hydra" / name)
    shutil.copy(run / "summary.json", target / "summary.json")
    kept = [
        *run.glob("logs/*/scalars/eval/*.csv"),
        *(path for name in KEPT_TRAIN_LOGS for path in run.glob(f"logs/*/scalars/train/{name}")),
        *run.glob("logs/*/scalars/pmic/*.csv"),  # D+/D- routing: sizes, threshold, returns
    ]
    for csv_file in kept:
        relative = csv_file.relative_to(run)
        (target / relative.parent).mkdir(parents=True, exist_ok=True)
        shutil.copy(csv_file, target / relative)


#: the aggregate's files (benchmarks/aggregate.py), removed with the runs they were made of
AGGREGATE_FILES = ("final.csv", "final.md", "curves.csv", "curves.png")


def is_data_of(data_dir: Path, run: PlannedRun) -> bool:
    """Whether the run data in ``data_dir`` is ``run``'s: its ``.hydra/overrides.yaml`` holds each of the
    run's own overrides (values compared as Hydra writes them, case aside)."""
    overrides_file = data_dir / ".hydra" / "overrides.yaml"
    if not overrides_file.exists():
        return False
    lines = [line.strip()[2:] for line in overrides_file.read_text().splitlines() if line.strip().startswith("- ")]
    given = dict(line.split("=", 1) for line in lines if "=" in line)
    wanted = dict(item.split("=", 1) for item in run.overrides)
    return all(given.get(key, "").lower() == value.lower() for key, value in wanted.items())


class Campaign:
    """One experiment's runs, where each stands, and the commands that take them further.

    A run's progress is the most of: its local checkpoint
    (``outputs/reproduce/<experiment>/<group>/<name>``), its committed compact resume state
    (``benchmarks/results/<experiment>/resume/<group>/<name>``) and its committed finished
    data (``benchmarks/results/<experiment>/runs/<index>``).
    """

    def __init__(self, experiment: str, runs: list[PlannedRun], frames: int, milestone: int, results: Path, outputs):
        self.experiment, self.runs, self.frames, self.milestone = experiment, runs, frames, milestone
        self.results, self.outputs = results, outputs

    def run_dir(self, run: PlannedRun) -> Path:
        return self.outputs / run.group / run.name

    def group_size(self, group: str) -> int:
        return sum(run.group == group for run in self.runs)

    def resume_dir(self, run: PlannedRun) -> Path:
        return self.results / "resume" / run.group / run.name

    def data_dir(self, run: PlannedRun) -> Path:
        return self.results / "runs" / f"{run.index:03d}"

    def finished_frames(self, run: PlannedRun) -> int:
        """The frames of the committed finished data at ``runs/<index>``, if that data is this run's
        (its overrides hold the run's own); 0 otherwise."""
        summary = self.data_dir(run) / "summary.json"
        if not summary.exists() or not is_data_of(self.data_dir(run), run):
            return 0
        return json.loads(summary.read_text())["frames"]

    def frames_done(self, run: PlannedRun) -> int:
        return max(checkpoint_frames(self.run_dir(run)), resume_frames(self.resume_dir(run)), self.finished_frames(run))

    def local_summary_frames(self, run: PlannedRun) -> int:
        summary = self.run_dir(run) / "summary.json"
        return json.loads(summary.read_text())["frames"] if summary.exists() else 0

    def finished(self, run: PlannedRun) -> bool:
        """Trained to the campaign's frames and summarised, here or in the committed run data."""
        return max(self.finished_frames(run), self.local_summary_frames(run)) >= self.frames

    def where(self, run: PlannedRun) -> str:
        if self.finished_frames(run) >= self.frames:
            return "finished (runs/)"
        if self.finished(run):
            return "finished (outputs/)"
        local, committed = checkpoint_frames(self.run_dir(run)), resume_frames(self.resume_dir(run))
        if local and local >= committed:
            return "local checkpoint"
        return "compact resume state (resume/)" if committed else "not started"

    def seed_from_repository(self) -> list[PlannedRun]:
        """Gives each run whose committed compact state is ahead of its local checkpoint that state."""
        seeded = []
        for run in self.runs:
            source = self.resume_dir(run)
            if resume_frames(source) > checkpoint_frames(self.run_dir(run)):
                seed_run_dir(source, self.run_dir(run))
                seeded.append(run)
        return seeded

    def write_back(self) -> tuple[int, int, int]:
        """Finished runs' data into ``runs/`` (their resume state removed), every other started
        run's compact state into ``resume/`` where it has moved on. Returns ``(runs finished,
        bytes of resume state now, bytes of resume state written now)``."""
        written = 0
        for run in self.runs:
            run_dir = self.run_dir(run)
            if self.local_summary_frames(run) >= self.frames:
                keep_run_data(run_dir, self.data_dir(run))
            if self.finished_frames(run) >= self.frames:
                shutil.rmtree(self.resume_dir(run), ignore_errors=True)
            elif checkpoint_frames(run_dir) > resume_frames(self.resume_dir(run)):
                written += export_compact(run_dir, self.resume_dir(run))["bytes"]
        finished = sum(self.finished_frames(run) >= self.frames for run in self.runs)
        resume = self.results / "resume"
        for folder in sorted(resume.glob("*"), reverse=True) if resume.exists() else []:
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()  # a group whose runs all finished
        return finished, folder_bytes(resume) if resume.exists() else 0, written

    def status(self) -> list[str]:
        lines = [f"{self.experiment}: frames done of {self.frames} per run (milestones every {self.milestone})"]
        for run in self.runs:
            lines.append(
                f"  {run.index:3d}  {run.group:<16} {run.name:<40} {self.frames_done(run):>10} / {self.frames}"
                f"  {self.where(run)}"
            )
        finished = sum(self.finished(run) for run in self.runs)
        lines.append(f"  {finished} of {len(self.runs)} runs finished")
        return lines


def sweep_command(
    args, fixed, group_overrides, group: str, run: PlannedRun | None, target: int, frames: int, seeds: str | None = None
):
    """The Hydra multirun that takes the group's runs of ``seeds`` (default: all), or only ``run``, to ``target``."""
    swept = [f"seed={seeds or args.seeds}", *group_overrides] if run is None else list(run.overrides)
    excluded = sorted({item.split("=", 1)[0] for item in [*fixed, *args.extra]} | set(CAMPAIGN_KEYS) | {"resume_force"})
    return [
        sys.executable,
        str(ROOT / "examples" / f"{example_of(args.experiment)}.py"),
        "-m",
        *swept,
        *fixed,
        f"total_frames={target}",
        f"eval.interval_frames={max(frames // 10, 1)}",
        "checkpoint.interval_frames=0",  # checkpoints at the milestones only: every run is cut at the same frames
        "progress=false",
        "resume=auto",
        *(["resume_force=true"] if args.force_resume else []),
        f"hydra/launcher={args.launcher}",
        f"hydra.sweep.dir={(args.outputs / args.experiment / group).resolve()}",
        f"hydra.sweep.subdir={RUN_SUBDIR}",
        f"hydra.job.config.override_dirname.exclude_keys=[{','.join(excluded)}]",
        *args.extra,
    ]


def run_campaign(args, campaign: Campaign, fixed, groups, meta: dict, on_segment=lambda: None) -> str:
    """Takes the runs milestone by milestone until all are done or ``--minutes`` are spent; returns why it stopped.

    A group's segment is one sweep of its runs side by side, or, where only some of them are
    behind (a fresh clone's), one sweep per run, one after the other. Each is started only
    when its estimate fits in what is left of ``--minutes``: a group's sweep from the
    seconds per frame of its last sweep (``seconds_per_frame``), a run alone from the last
    run of the group launched alone (``seconds_per_frame_alone``), else from one of the
    group's sweeps, which bounds it (a run alone is no slower than beside the ``--parallel``
    others of a sweep): the group's seconds per frame times the part of the group one sweep holds.
    A group with no sweep timed yet (its first segment) is estimated from the slowest group of the
    experiment timed, per run, and where none is, from the slowest group per run of the committed
    experiments on the same task and machine (:func:`committed_speed_per_run`): an estimate, not a
    bound, said as such where it stops the invocation; with neither, the segment is started unchecked.
    ``on_segment`` is called after each sweep that ended (to record how far the invocation got).
    """
    started = time.time()
    deadline = started + 60 * args.minutes if args.minutes else None
    speed = meta.setdefault("seconds_per_frame", {})
    speed_alone = meta.setdefault("seconds_per_frame_alone", {})
    while True:
        done = {run: campaign.frames_done(run) for run in campaign.runs}
        lagging = [run for run in campaign.runs if not campaign.finished(run)]
        for run in lagging:  # one at its frames without the summary (killed at its very end) runs once more, briefly
            done[run] = min(done[run], campaign.frames - 1)
        if not lagging:
            return "every run finished"
        target = next_milestone(min(done[run] for run in lagging), campaign.frames, campaign.milestone)
        for group in groups:
            of_group = [run for run in campaign.runs if run.group == group]
            behind = [run for run in of_group if done[run] < target]
            for seeds, run in launches(of_group, behind, args.parallel):
                items = [run] if run is not None else of_seeds(behind, seeds)
                frames = target - min(done[item] for item in items)
                if run is None:
                    share = len(items) / len(of_group)  # a sweep of some of the group's seeds: that part of its time
                    what = f"{group}{'' if share == 1 else f' seeds {seeds}'} ({frames} frames per run)"
                else:
                    share, what = 1.0, f"{run.key} alone ({frames} frames)"
                measured = speed if run is None else speed_alone
                per_frame, group_speed, basis = measured.get(group), speed.get(group), "its last speed"
                if per_frame is None and group_speed is None:  # no sweep of this group timed yet: estimates
                    # (not bounds: a group's runs may cost more or less per frame than another's, or other code's)
                    if timed := [name for name in groups if name in speed]:  # the slowest group timed, per run
                        other = max(timed, key=lambda name: speed[name] / campaign.group_size(name))
                        group_speed = speed[other] / campaign.group_size(other) * len(of_group)
                        basis = f"{other}'s last speed per run ({group} has no sweep timed yet)"
                    elif committed := committed_speed_per_run(args.results, campaign.experiment, args.extra):
                        # none of this experiment: the slowest per run of another on this task and machine
                        group_speed = committed[0] * len(of_group)
                        basis = (
                            f"{committed[1]}'s speed per run, committed on this task and machine (no group of "
                            f"{campaign.experiment} timed yet)"
                        )
                if per_frame is None and group_speed is not None:
                    # a run alone never timed alone: one of the group's sweeps bounds it (a run alone is no slower
                    # than --parallel runs side by side), the part of the group's time one sweep takes
                    alone = min(args.parallel or len(of_group), len(of_group)) / len(of_group)
                    per_frame = group_speed if run is None else group_speed * alone
                if deadline is not None and per_frame is not None:
                    needed = per_frame * frames * share
                    if time.time() + needed > deadline:
                        if needed > 60 * args.minutes:  # it can never fit: say so rather than retry it forever
                            raise SystemExit(
                                f"error: --minutes {args.minutes:g}: a segment of {what} takes about "
                                f"{needed / 60:.0f} min here at {basis}; give --minutes "
                                f"{needed / 60 * 1.1:.0f} or more, or a smaller --milestone (a new campaign)"
                            )
                        return (
                            f"the next milestone ({target} frames) of {what} needs about {needed / 60:.1f} min "
                            f"at {basis}, more than the {(deadline - time.time()) / 60:.1f} min left"
                        )
                launch_start = time.time()
                command = sweep_command(args, fixed, groups[group], group, run, target, campaign.frames, seeds)
                if not launch(command, deadline if args.launcher == "local" else None, cwd=ROOT):
                    # it needs more than it had: a lower bound of its speed, so that the next invocation knows
                    elapsed = (time.time() - launch_start) / max(frames, 1) / share
                    measured[group] = max(measured.get(group, 0.0), elapsed)
                    return f"--minutes {args.minutes} ran out during the segment of {what} to {target} frames"
                # seconds per frame of the whole group's sweep (a part of its seeds counts for its share)
                measured[group] = (time.time() - launch_start) / max(frames, 1) / share
                on_segment()


def write_experiment_json(out: Path, meta: dict) -> None:
    """Writes ``experiment.json`` whole or not at all (it is rewritten during training: a kill may come any time)."""
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "experiment.json.partial"
    partial.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(partial, out / "experiment.json")


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument(
        "--seeds", default=None, help=f"comma-separated (default: the campaign's, else {DEFAULT_SEEDS})"
    )
    parser.add_argument(
        "--add-seeds",
        default=None,
        metavar="SEEDS",
        help="comma-separated seeds added to the campaign under way or finished, with its settings; its runs so "
        "far are left as they are (given again, the same seeds are a no-op)",
    )
    parser.add_argument(
        "--frames", type=int, default=None, help="frames per run (default: the campaign's, else the experiment's)"
    )
    parser.add_argument(
        "--milestone",
        type=int,
        default=None,
        help=f"runs stop and resume every this many frames (default: the campaign's, else {DEFAULT_MILESTONE})",
    )
    parser.add_argument(
        "--minutes", type=float, default=None, help="wall time of this invocation at most (default: no limit)"
    )
    parser.add_argument("--launcher", default="local", choices=["local", "slurm"])
    parser.add_argument(
        "--parallel",
        type=int,
        default=None,
        help="runs side by side at most (whole seeds per sweep; default: all of a group's runs); below a "
        "group's size, its segment is several sweeps one after the other. For memory: each run holds its "
        "whole main replay",
    )
    parser.add_argument(
        "--extra", nargs="*", default=None, help="more overrides for every run (default: the campaign's)"
    )
    parser.add_argument(
        "--groups", default=None, help="comma-separated groups of the experiment to run (default: all of them)"
    )
    parser.add_argument("--status", action="store_true", help="print per configuration and seed: frames done of N")
    parser.add_argument(
        "--force-resume",
        action="store_true",
        help="resume runs whose state was made at another commit (resume_force=true; recorded in their summaries)",
    )
    parser.add_argument(
        "--restart",
        action="store_true",
        help="begin a new campaign: delete this experiment's local runs, resume state and run data first",
    )
    parser.add_argument(
        "--results", type=Path, default=RESULTS, help="where the committed results go (default: benchmarks/results)"
    )
    parser.add_argument(
        "--outputs", type=Path, default=OUTPUTS, help="where the runs train (default: outputs/reproduce)"
    )
    parser.add_argument(
        "--copy-only",
        action="store_true",
        help="run nothing: copy the data of the runs already under outputs/reproduce/ again and re-aggregate",
    )
    return parser.parse_args(argv)


def campaign_settings(args, meta: dict | None, default_frames: int) -> None:
    """Fills ``args``' unset options from the campaign under way; refuses ones that contradict it."""
    ongoing = meta is not None and "milestone_frames" in meta and not args.restart
    settings = {
        "frames": ("frames_per_run", default_frames),
        "seeds": ("seeds", DEFAULT_SEEDS),
        "milestone": ("milestone_frames", DEFAULT_MILESTONE),
        "extra": ("extra", []),
    }
    for option, (key, default) in settings.items():
        given = getattr(args, option)
        if not ongoing:
            setattr(args, option, default if given is None else given)
        elif given is None:
            setattr(args, option, meta[key])
        elif given != meta[key]:
            raise SystemExit(
                f"error: --{option}: the campaign of {args.experiment} under way (benchmarks/results/"
                f"{args.experiment}/experiment.json) has {meta[key]!r}, got {given!r}; pass --restart to begin "
                f"a new campaign (it deletes its resume state and run data)"
                + ("; --add-seeds adds seeds to it" if option == "seeds" else "")
            )
    args.ongoing = ongoing
    args.added_seeds = added_seeds(args, meta if ongoing else None)


def added_seeds(args, meta: dict | None) -> list[str]:
    """The seed sets added to the campaign so far (``experiment.json``'s ``added_seeds``), with
    ``--add-seeds`` appended if it is new; refuses seeds the campaign has already."""
    known = [item["seeds"] for item in (meta or {}).get("added_seeds", [])]
    if args.add_seeds is None:
        return known
    if meta is None:
        raise SystemExit(
            f"error: --add-seeds {args.add_seeds}: {args.experiment} has no campaign to add seeds to "
            f"({'--restart begins a new one' if args.restart else 'none under way or finished'}); give --seeds instead"
        )
    if not all(seed.isdigit() for seed in args.add_seeds.split(",")):
        raise SystemExit(f"error: --add-seeds {args.add_seeds}: expected comma-separated whole numbers, like 5,6,7")
    if args.add_seeds in known:
        return known  # the same command again, on the campaign's next invocation
    taken = {*args.seeds.split(","), *(seed for seeds in known for seed in seeds.split(","))}
    repeated = sorted(taken & set(args.add_seeds.split(",")), key=int)
    if repeated:
        raise SystemExit(
            f"error: --add-seeds {args.add_seeds}: the campaign of {args.experiment} has seeds "
            f"{','.join(sorted(taken, key=int))} already (repeated: {','.join(repeated)})"
        )
    return [*known, args.add_seeds]


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    stop_on_sigterm()
    args.results, args.outputs = args.results.resolve(), args.outputs.resolve()
    fixed, all_groups, default_frames, title = EXPERIMENTS[args.experiment]
    out = args.results / args.experiment
    meta = json.loads((out / "experiment.json").read_text()) if (out / "experiment.json").exists() else None
    campaign_settings(args, meta, default_frames)
    groups = all_groups
    if args.groups is not None:
        chosen = args.groups.split(",")
        unknown = sorted(set(chosen) - set(all_groups))
        if unknown:
            raise SystemExit(f"error: --groups: {args.experiment} has the groups {sorted(all_groups)}, got {unknown}")
        groups = {group: all_groups[group] for group in chosen}
    # indices over every group, stable whatever --groups says; seeds added later are planned after the others
    planned = plan_seed_sets(all_groups, [args.seeds, *args.added_seeds])
    campaign = Campaign(
        args.experiment,
        [run for run in planned if run.group in groups],
        args.frames,
        args.milestone,
        out,
        args.outputs / args.experiment,
    )
    if args.status:
        print("\n".join(campaign.status()))
        invocations = (meta or {}).get("invocations", [])
        if invocations:
            unended = sum(item.get("stopped") == NO_END_RECORDED for item in invocations)
            last = invocations[-1]
            print(
                f"  {len(invocations)} invocation(s), {sum(item['wall_seconds'] for item in invocations) / 60:.1f} "
                f"min recorded, {unended} without a recorded end (killed from outside, or running now); the last "
                f"started {last['started']}: {last['stopped']}"
            )
        return
    check_extra(args)
    if args.copy_only and not args.ongoing:
        raise SystemExit(f"error: --copy-only: no campaign of {args.experiment} to copy; run the experiment first")
    if meta is not None and "milestone_frames" not in meta and not args.restart:
        raise SystemExit(
            f"error: {out} holds a sweep made before campaigns ({meta.get('frames_per_run')} frames per run, "
            f"commit {meta.get('commit')}); pass --restart to replace it with a campaign (git history keeps it)"
        )
    check_reused(args)
    registered = None
    if args.experiment in ENTRIES and not args.copy_only:  # the third campaign: its entry and run record first
        registered = check_registered(args.experiment, ENTRIES[args.experiment], ROOT)
    if not args.ongoing and not args.copy_only:  # a new campaign: nothing of an earlier one may mix in
        for folder in (out / "runs", out / "resume", *(args.outputs / args.experiment / group for group in all_groups)):
            shutil.rmtree(folder, ignore_errors=True)
        for name in AGGREGATE_FILES:  # the former runs' aggregate, whose runs are gone
            (out / name).unlink(missing_ok=True)
        meta = {"groups": []}
    assert meta is not None
    started, commit = time.time(), code_commit()
    recorded = [item["seeds"] for item in meta.get("added_seeds", [])]
    for seeds in args.added_seeds[len(recorded) :]:
        meta.setdefault("added_seeds", []).append(
            {
                "seeds": seeds,
                "added": datetime.fromtimestamp(started, timezone.utc).isoformat(timespec="seconds"),
                "commit": commit,
            }
        )
    reason, failure = "--copy-only", None
    everyone = Campaign(args.experiment, planned, args.frames, args.milestone, out, args.outputs / args.experiment)
    if not args.copy_only:
        seeded = campaign.seed_from_repository()
        if seeded:
            print(f"resuming {len(seeded)} runs from their committed compact state (their main replay is refilled)")
        before = min(campaign.frames_done(run) for run in campaign.runs)
        # recorded before anything trains, and again after each sweep: an invocation killed from outside
        # (a SIGKILL at the end of a lease records nothing itself) is then still in experiment.json
        invocation = {
            "started": datetime.fromtimestamp(started, timezone.utc).isoformat(timespec="seconds"),
            "wall_seconds": 0.0,
            "commit": commit,
            "machine": this_machine(),
            "groups": list(groups),
            "parallel": args.parallel,
            "frames_before": before,
            "frames_after": before,
            "stopped": NO_END_RECORDED,
            **({"registered": registered} if registered else {}),
        }
        meta.setdefault("invocations", []).append(invocation)

        def stamp() -> None:
            invocation["wall_seconds"] = round(time.time() - started, 1)
            invocation["frames_after"] = min(campaign.frames_done(run) for run in campaign.runs)

        def record(stamped: bool = True) -> None:
            if stamped:
                stamp()
            summarise(meta, args, title, all_groups, groups, everyone, commit)
            write_experiment_json(out, meta)

        record(stamped=False)  # no sweep has ended yet: 0 s and the frames before, whatever the set-up took
        try:
            reason = run_campaign(args, campaign, fixed, groups, meta, on_segment=record)
        except (SystemExit, KeyboardInterrupt) as stop:  # still keep what the other runs reached, then stop
            failure, reason = stop, f"stopped by {type(stop).__name__}: {stop}"
        invocation["stopped"] = reason
        stamp()
    finished, resume_bytes, written = campaign.write_back()
    summarise(meta, args, title, all_groups, groups, everyone, commit, resume_bytes, written)
    write_experiment_json(out, meta)
    print(f"stopped: {reason}")
    print("\n".join(campaign.status()))
    print(
        f"compact resume state in {out / 'resume'}: {resume_bytes / 2**20:.1f} MiB (commit it with the run data); "
        f"{meta['resume_bytes_written'] / 2**20:.1f} MiB written by this campaign in all"
    )
    if meta["resume_bytes_written"] > RESUME_BUDGET_BYTES:
        print(
            f"warning: this campaign's compact resume states add up to more than "
            f"{RESUME_BUDGET_BYTES / 2**20:.0f} MiB (before git's compression): fewer, longer invocations add less"
        )
    if finished:
        aggregate(args, out, title)
    if failure is not None:
        raise failure


def summarise(
    meta: dict,
    args,
    title: str,
    all_groups,
    groups,
    everyone: Campaign,
    commit: str,
    resume_bytes: int | None = None,
    written: int = 0,
) -> None:
    """Brings ``experiment.json``'s campaign summary up to date: settings, runs planned and finished,
    frames per run, wall time over the invocations. ``resume_bytes`` (the compact state now) and
    ``written`` (written now) come from a write-back; without one the last recorded size stays."""
    in_campaign = [run for run in everyone.runs if run.group in set(meta.get("groups", [])) | set(groups)]
    invocations = meta.get("invocations", [])
    command = (
        f"python benchmarks/reproduce.py {args.experiment} --seeds {args.seeds} --frames {args.frames}"
        f" --milestone {args.milestone}"
        + "".join(f" --add-seeds {seeds}" for seeds in args.added_seeds)
        + (f" --groups {args.groups}" if args.groups else "")
        + (f" --extra {' '.join(args.extra)}" if args.extra else "")
    )
    meta.update(
        {
            "experiment": args.experiment,
            "title": title,
            "frames_per_run": args.frames,
            "milestone_frames": args.milestone,
            "seeds": args.seeds,
            "extra": args.extra,
            "launcher": args.launcher,
            "groups": [group for group in all_groups if group in {run.group for run in in_campaign}],
            "runs_planned": len(in_campaign),
            "runs_finished": sum(everyone.finished_frames(run) >= args.frames for run in in_campaign),
            "runs": sum(everyone.finished_frames(run) >= args.frames for run in in_campaign),
            "frames_done": {run.key: everyone.frames_done(run) for run in in_campaign},
            "resume_state_bytes": meta.get("resume_state_bytes", 0) if resume_bytes is None else resume_bytes,
            # every compact state this campaign has written: what it has added to the repository's history at most
            "resume_bytes_written": meta.get("resume_bytes_written", 0) + written,
            "wall_seconds": round(sum(item["wall_seconds"] for item in invocations), 1),
            "machine": invocations[-1]["machine"] if invocations else meta.get("machine"),
            "commit": commit if not meta.get("commit") else meta["commit"],
            "commands": list(dict.fromkeys([*meta.get("commands", []), command])),  # each once, in order
        }
    )


def check_extra(args) -> None:
    """Refuses ``--extra`` overrides that a campaign cannot run with, before anything trains."""
    for item in args.extra:
        key, _, value = item.lstrip("+").partition("=")
        if key == "checkpoint.enabled" and value.strip().lower() in ("false", "no", "off", "0"):
            raise SystemExit(
                f"error: --extra {item}: a campaign's runs stop at each milestone and go on from the checkpoint "
                f"they write there; without checkpoints every segment would start again from 0 frames, for "
                f"ever. Leave checkpoint.enabled out of --extra (checkpoints are written at the milestones only)"
            )


def check_reused(args) -> None:
    """Refuses, before any training, an experiment whose reused runs (:data:`REUSE`) are of another budget."""
    for name in REUSE.get(args.experiment, []):
        meta_file = args.results / name / "experiment.json"
        if not meta_file.exists():
            continue  # aggregate() names what is missing once this experiment's runs have finished
        their_frames = json.loads(meta_file.read_text())["frames_per_run"]
        if their_frames != args.frames:
            raise SystemExit(
                f"error: {args.experiment} reuses {name}'s runs, which have {their_frames} frames per run, "
                f"not {args.frames}: give it --frames {their_frames}, or run {name} at {args.frames} first"
            )


def aggregate(args, out: Path, title: str) -> None:
    """The aggregate of the finished runs (and those of the experiments it reuses)."""
    reused = [args.results / name / "runs" for name in REUSE.get(args.experiment, [])]
    for folder in reused:
        if not folder.exists():
            raise SystemExit(
                f"error: {args.experiment} reuses {folder}: run `python benchmarks/reproduce.py "
                f"{folder.parent.name}` first (same --frames)"
            )
        their_frames = json.loads((folder.parent / "experiment.json").read_text())["frames_per_run"]
        if their_frames != args.frames:
            raise SystemExit(
                f"error: {args.experiment} reuses {folder.parent.name}'s runs, which have "
                f"{their_frames} frames per run, not {args.frames}: rerun one of them with the same --frames"
            )
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "aggregate.py"),
            str(out / "runs"),
            *map(str, reused),
            "--out",
            str(out),
            "--title",
            title,
        ],
        check=True,
    )


if __name__ == "__main__":
    main()
