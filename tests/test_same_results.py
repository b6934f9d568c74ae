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


def test_the_same_commit_trains_the_same_run_and_another_seed_does_not():
    same = same_results("HEAD", "HEAD")
    assert same.returncode == 0, same.stderr
    assert "CSV logs compared, identical" in same.stdout and "differs:" not in same.stdout

    other = same_results("HEAD", "HEAD", "--second-extra", "seed=4", "--", "eval.episodes=4")  # the docstring's form
    assert other.returncode == 1, other.stderr
    assert "differs: logs/maddpg_pmic/scalars/train/loss_value.csv" in other.stdout
    assert " vs HEAD (" in other.stdout and other.stdout.rstrip().count("seed=4") == 1
