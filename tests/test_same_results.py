"""``benchmarks/same_results.py``: two commits (or overrides) compared on one short run's logs."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def same_results(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "same_results.py"), "--frames", "3200", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )


def test_two_commits_train_in_worktrees_and_a_log_that_differs_is_named():
    # that the same code and seed write the same logs is test_reliability's test_same_seed_same_logs; the verdicts on
    # logs that agree are the --runs test's below: here, one call, the worktrees' runs and the docstring's form
    other = same_results("HEAD", "HEAD", "--second-extra", "seed=4", "--", "eval.episodes=4")
    assert other.returncode == 1, other.stderr
    assert "differs: logs/maddpg_pmic/scalars/train/loss_value.csv" in other.stdout
    assert " vs HEAD (" in other.stdout and other.stdout.rstrip().count("seed=4") == 1
    assert "CSV logs compared" in other.stdout and "identical" not in other.stdout


def test_logs_one_run_only_wrote_are_listed_apart_not_counted_as_differences(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    for run, files in (
        (first, {"train/return.csv": "1,2\n", "train/loss.csv": "3\n", "perf/fps.csv": "10\n"}),
        (second, {"train/return.csv": "1,2\n", "train/loss.csv": "4\n", "perf/fps.csv": "11\n", "train/new.csv": ""}),
    ):
        for name, text in files.items():
            path = run / "logs" / "maddpg_pmic" / "scalars" / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    compared = same_results("--runs", str(first), str(second))
    assert compared.returncode == 1, compared.stderr
    prefix = "logs/maddpg_pmic/scalars/"
    assert compared.stdout.splitlines() == [
        f"differs: {prefix}train/loss.csv",
        f"only in the second run (not compared): {prefix}train/new.csv",
        f"{first} vs {second}: 2 CSV logs compared, 1 differ; 1 written by one run only",  # perf/ left out
    ]
    (second / prefix / "train/loss.csv").write_text("3\n")
    agreed = same_results("--runs", str(first), str(second))
    assert agreed.returncode == 0, agreed.stderr  # the new log alone is no difference
    assert agreed.stdout.splitlines()[-1] == (
        f"{first} vs {second}: 2 CSV logs compared, identical; 1 written by one run only"
    )
    refused = same_results("--runs", str(first), str(tmp_path / "nowhere"))
    assert refused.returncode == 2 and "--runs: expected run directories holding logs/, got" in refused.stderr
