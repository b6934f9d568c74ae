"""Whether two commits' code trains the same run bit for bit: before an experiment reuses runs made at other code.

    python benchmarks/same_results.py campaign-1 HEAD
    python benchmarks/same_results.py campaign-1 HEAD --frames 40000 -- env=cooperative_navigation
    python benchmarks/same_results.py HEAD HEAD --second-extra pmic.beta=0   # does an override change the run?
    python benchmarks/same_results.py --runs outputs/a outputs/b   # two runs already trained: their logs only
    python benchmarks/same_results.py campaign-6 HEAD --example qmix_pmic   # the QMIX example's run instead
    python benchmarks/same_results.py HEAD HEAD --threads 2   # does a seeded run reproduce itself at 2 threads?

Checks out each commit into a temporary git worktree, trains the same short run of
``examples/maddpg_pmic.py`` (``--example``: another example) there (one torch thread, PMIC on,
checkpoints off; the overrides after ``--`` are added to both, ``--second-extra`` ones to the second only), and compares
every CSV log both runs wrote, byte for byte, but for the timing logs (``perf/``). Prints
each file that differs, and each log only one of the runs wrote (a metric added or removed
between the commits: listed, not compared), and exits 1 if any compared log differs.

The ablations reuse the ``predator_prey`` campaign's runs (tag ``campaign-1``) while their own
runs are made at a later tag: this is the measurement that says the rows set side by side
were trained by the same arithmetic.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


EXAMPLES = ("maddpg_pmic", "qmix_pmic", "masac_pmic")


def train(
    commit: str, workdir: Path, frames: int, overrides: list[str], example: str = "maddpg_pmic", threads: int = 1
) -> Path:
    """Trains the short run at ``commit`` in a worktree under ``workdir`` (itself the run's own
    folder: the same commit may be given twice); returns the run directory."""
    tree, run_dir = workdir / "tree", workdir / "run"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(tree), commit],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": str(threads)}
    try:
        subprocess.run(
            [
                sys.executable,
                f"examples/{example}.py",
                "env=predator_prey",
                "pmic.enabled=true",
                "seed=3",
                f"total_frames={frames}",
                f"eval.interval_frames={max(frames // 4, 1)}",
                "checkpoint.enabled=false",
                "progress=false",
                *overrides,
                # a commit before the threads option's default of one thread read threads=null as torch's
                # default, which OMP_NUM_THREADS sets
                *([f"threads={threads}"] if threads != 1 else []),
                f"hydra.run.dir={run_dir}",
            ],
            cwd=tree,
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=True)
    return run_dir


def compared_logs(first: Path, second: Path) -> tuple[list[str], list[str], dict[str, str]]:
    """``(logs both runs wrote, those of them that differ, {log one run only wrote: "first" or "second"})``,
    the timing logs (``perf/``) left out. A log one commit writes and the other does not (a metric
    added since) is listed apart: it cannot be compared, and it does not say the arithmetic differs."""

    def logs(run: Path) -> set[str]:
        return {
            path.relative_to(run).as_posix()
            for path in (run / "logs").rglob("*.csv")
            if "perf" not in path.relative_to(run).parts
        }

    first_logs, second_logs = logs(first), logs(second)
    both = sorted(first_logs & second_logs)
    differ = [name for name in both if (first / name).read_bytes() != (second / name).read_bytes()]
    one_only = {name: "first" if name in first_logs else "second" for name in sorted(first_logs ^ second_logs)}
    return both, differ, one_only


def report(differ: list[str], one_only: dict[str, str]) -> None:
    for name in differ:
        print(f"differs: {name}")
    for name, side in one_only.items():
        print(f"only in the {side} run (not compared): {name}")


def verdict(differ: list[str], one_only: dict[str, str]) -> str:
    extra = f"; {len(one_only)} written by one run only" if one_only else ""
    return ("identical" if not differ else f"{len(differ)} differ") + extra


def _short(commit: str) -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", f"{commit}^{{commit}}"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", help="a commit, tag or branch (with --runs: a run directory)")
    parser.add_argument("second", help="a commit, tag or branch (with --runs: a run directory)")
    parser.add_argument(
        "--example", default="maddpg_pmic", choices=EXAMPLES, help="the example app to train (default maddpg_pmic)"
    )
    parser.add_argument(
        "--runs", action="store_true", help="compare the logs of two runs already trained (no commits, no training)"
    )
    parser.add_argument("--frames", type=int, default=40_000, help="frames of the short run (default 40000)")
    parser.add_argument(
        "--second-extra", action="append", default=[], metavar="OVERRIDE", help="an override for the second run only"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of both runs (OMP_NUM_THREADS and threads=; default 1): the arithmetic of a reduction "
        "split over threads may differ from one thread's, so each setting is compared with itself",
    )
    parser.add_argument("overrides", nargs="*", help="more overrides for both runs (after --)")
    args = parser.parse_intermixed_args(argv)  # the commits, then options, then -- and the overrides
    if args.runs:
        runs = [Path(args.first), Path(args.second)]
        missing = [str(run) for run in runs if not (run / "logs").is_dir()]
        if missing:
            parser.error(f"--runs: expected run directories holding logs/, got {', '.join(missing)}")
        both, differ, one_only = compared_logs(*runs)
        report(differ, one_only)
        print(f"{args.first} vs {args.second}: {len(both)} CSV logs compared, {verdict(differ, one_only)}")
        return 1 if differ or not both else 0
    with tempfile.TemporaryDirectory(prefix="same-results-") as tmp:
        runs = [
            train(args.first, Path(tmp) / "first", args.frames, args.overrides, args.example, args.threads),
            train(
                args.second,
                Path(tmp) / "second",
                args.frames,
                [*args.overrides, *args.second_extra],
                args.example,
                args.threads,
            ),
        ]
        both, differ, one_only = compared_logs(*runs)
    report(differ, one_only)
    first, second = (f"{name} ({_short(name)})" for name in (args.first, args.second))
    second = " ".join([second, *args.second_extra])
    threads = f", {args.threads} threads" if args.threads != 1 else ""
    print(
        f"{first} vs {second}, {args.frames} frames{threads}: {len(both)} CSV logs compared, "
        f"{verdict(differ, one_only)}"
    )
    return 1 if differ or not both else 0


if __name__ == "__main__":
    sys.exit(main())
