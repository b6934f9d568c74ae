"""The paper's experiments, one command each: a Hydra sweep on submitit, then the aggregate.

    python benchmarks/reproduce.py wildlife_rescue          # MADDPG, PMIC-MADDPG, maximise-only
    python benchmarks/reproduce.py cooperative_navigation   # MADDPG vs PMIC-MADDPG
    python benchmarks/reproduce.py predator_prey            # 3 predators, MADDPG vs PMIC-MADDPG
    python benchmarks/reproduce.py exploration              # MADDPG on predator-prey with Gaussian noise, beside
                                                            # predator_prey's runs (OU noise, the default)
    python benchmarks/reproduce.py ablations                # cooperative navigation: w/o Du-PCB, alpha=0, beta=0
                                                            # (with cooperative_navigation's runs as the full method)
    python benchmarks/reproduce.py EXPERIMENT --seeds 0,1 --frames 48000 --launcher local   # smaller
    python benchmarks/reproduce.py wildlife_rescue --groups maddpg_and_pmic   # some of its groups only
    python benchmarks/reproduce.py EXPERIMENT --copy-only   # re-copy and re-aggregate runs already made

Each experiment runs ``examples/maddpg_pmic.py -m ...`` once per group of configurations
(``hydra/launcher=local`` by default: every job at once, one torch thread each; ``slurm``
sends the same jobs to a cluster), into ``outputs/reproduce/<experiment>/<group>``. It then
copies each run's config, overrides, summary, evaluation CSVs and training return and
PMIC-bonus CSVs into
``benchmarks/results/<experiment>/runs/`` (the committed run data) and writes the
aggregate there with ``benchmarks/aggregate.py`` (curves, final table with intervals).
``benchmarks/write_results.py`` turns every aggregate into ``docs/RESULTS.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

from torchrl_pmic.experiments.paper import EXPERIMENTS, REUSE

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


#: training logs kept besides the evaluation CSVs: the return, PMIC's bonus (the reward's two parts), the estimates
#: and CLUB's log-variance
KEPT_TRAIN_LOGS = (
    "return.csv",
    "pmic_bonus.csv",
    "pmic_bonus_per_episode.csv",
    "mi_mine.csv",
    "mi_club.csv",
    "club_log_var.csv",
)


def keep_run_data(sweep: Path, destination: Path, offset: int) -> int:
    """Copies every run's config, overrides, summary, eval CSVs, routing CSVs and :data:`KEPT_TRAIN_LOGS`;
    returns how many runs it copied."""
    runs = sorted((p.parent for p in sweep.glob("*/summary.json")), key=lambda p: int(p.name))
    for i, run in enumerate(runs):
        target = destination / f"{offset + i:03d}"
        (target / ".hydra").mkdir(parents=True, exist_ok=True)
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
    return len(runs)


#: what a run executes: a commit that changes none of these leaves the runs' code as it was
CODE_PATHS = ("torchrl_pmic", "examples", "conf")


def code_commit() -> str:
    """The last commit that changed the code the runs execute (:data:`CODE_PATHS`), with
    ``+dirty`` when those paths had uncommitted changes."""

    def git(*argv):
        return subprocess.run(["git", *argv], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    commit = git("log", "-1", "--format=%H", "--", *CODE_PATHS) or "unknown"
    return commit + ("+dirty" if git("status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS) else "")


def write_experiment_json(out: Path, args, frames: int, title: str, runs: int, wall: float, commit: str) -> None:
    (out / "experiment.json").write_text(
        json.dumps(
            {
                "experiment": args.experiment,
                "title": title,
                "frames_per_run": frames,
                "seeds": args.seeds,
                "launcher": args.launcher,
                "groups": args.groups.split(",") if args.groups else None,
                "runs": runs,
                "wall_seconds": round(wall, 1),
                "machine": f"{platform.machine()} {platform.system()}, {os.cpu_count()} cores, no GPU used",
                "commit": commit,
                "commands": [
                    f"python benchmarks/reproduce.py {args.experiment} --seeds {args.seeds} --frames {frames}"
                    + (f" --groups {args.groups}" if args.groups else "")
                ],
            },
            indent=2,
        )
        + "\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--frames", type=int, default=None, help="frames per run (default: the experiment's)")
    parser.add_argument("--launcher", default="local", choices=["local", "slurm"])
    parser.add_argument("--extra", nargs="*", default=[], help="more overrides for every run")
    parser.add_argument(
        "--groups", default=None, help="comma-separated groups of the experiment to run (default: all of them)"
    )
    parser.add_argument(
        "--copy-only",
        action="store_true",
        help="run nothing: copy the run data of the sweeps already under outputs/reproduce/ "
        "again and re-aggregate (experiment.json is kept as it is)",
    )
    args = parser.parse_args()
    fixed, groups, default_frames, title = EXPERIMENTS[args.experiment]
    if args.groups is not None:
        chosen = args.groups.split(",")
        unknown = sorted(set(chosen) - set(groups))
        if unknown:
            raise SystemExit(f"error: --groups: {args.experiment} has the groups {sorted(groups)}, got {unknown}")
        groups = {group: groups[group] for group in chosen}
    frames = args.frames or default_frames
    eval_every = frames // 10
    out = RESULTS / args.experiment
    if args.copy_only:
        missing = [group for group in groups if not (ROOT / "outputs" / "reproduce" / args.experiment / group).is_dir()]
        if missing or not (out / "experiment.json").exists():
            raise SystemExit(
                f"error: --copy-only: no earlier run of {args.experiment} to copy (missing: "
                f"{', '.join(missing) or 'experiment.json'}); run the experiment first"
            )
        frames = json.loads((out / "experiment.json").read_text())["frames_per_run"]
    if (out / "runs").exists():
        shutil.rmtree(out / "runs")
    copied = 0
    started, commit = time.time(), code_commit()
    for group, overrides in groups.items():
        sweep = ROOT / "outputs" / "reproduce" / args.experiment / group
        if args.copy_only:
            copied += keep_run_data(sweep, out / "runs", copied)
            continue
        if sweep.exists():
            shutil.rmtree(sweep)
        command = [
            sys.executable,
            str(ROOT / "examples" / "maddpg_pmic.py"),
            "-m",
            f"seed={args.seeds}",
            *fixed,
            *overrides,
            f"total_frames={frames}",
            f"eval.interval_frames={eval_every}",
            "checkpoint.interval_frames=0",
            "progress=false",
            f"hydra/launcher={args.launcher}",
            f"hydra.sweep.dir={sweep}",
            *args.extra,
        ]
        print("$", " ".join(command[1:]), flush=True)
        subprocess.run(command, check=True, cwd=ROOT)
        copied += keep_run_data(sweep, out / "runs", copied)
    wall = time.time() - started
    if args.copy_only:
        print(f"copied the data of {copied} runs into {out / 'runs'}")
    else:
        write_experiment_json(out, args, frames, title, copied, wall, commit)
    reused = [RESULTS / name / "runs" for name in REUSE.get(args.experiment, [])]
    for folder in reused:
        if not folder.exists():
            raise SystemExit(
                f"error: {args.experiment} reuses {folder}: run `python benchmarks/reproduce.py "
                f"{folder.parent.name}` first (same --frames)"
            )
        their_frames = json.loads((folder.parent / "experiment.json").read_text())["frames_per_run"]
        if their_frames != frames:
            raise SystemExit(
                f"error: {args.experiment} reuses {folder.parent.name}'s runs, which have "
                f"{their_frames} frames per run, not {frames}: rerun one of them with the same --frames"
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
