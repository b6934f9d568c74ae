"""The README's first run, as a new user types it: a short run whose final evaluation beats a random policy.

The command is read from README.md's "A first run" line, so the README and this check cannot drift
apart. It takes about a minute on 2 cores: a learning check, behind the ``slow`` marker.
"""

import re
import shlex

import pytest
from example_runs import ROOT, run_example, summary

README = ROOT / "README.md"


def first_run_command() -> list[str]:
    """The overrides of README's first run (``python examples/maddpg_pmic.py <overrides>``)."""
    line = next(line for line in README.read_text().splitlines() if "A first run" in line)
    command = re.search(r"`python examples/maddpg_pmic\.py ([^`]+)`", line)
    assert command, f"README's first-run line names no `python examples/maddpg_pmic.py ...` command: {line!r}"
    return shlex.split(command.group(1))


def test_the_first_run_is_short():
    overrides = dict(item.split("=", 1) for item in first_run_command())
    assert int(overrides["total_frames"]) <= 64_000  # a minute or two on 2 cores, not the default 640k


@pytest.mark.slow
def test_the_first_run_ends_above_a_random_policy(tmp_path):
    pytest.importorskip("vmas")
    result, _ = run_example(tmp_path, "maddpg_pmic", *first_run_command(), tiny=False)
    assert result.returncode == 0, result.stderr[-3000:]
    figures = summary(result)
    assert float(figures["final_eval_return"]) > float(figures["random_return"]), figures
