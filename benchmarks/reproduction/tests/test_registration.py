"""The third campaign's rule: reproduce.py trains an experiment of ``ENTRIES`` only once main's committed
pre-registration page holds its entry and a run record naming the tag checked out."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from reproduction.paper import ENTRIES, EXPERIMENTS
from reproduction.registration import PAGE, check_registered

ROOT = Path(__file__).resolve().parents[3]

ENTRY = "# Pre-registration\n\n## P5. PMIC-QMIX at the paper's scale\n\nFixed 2026-12-25, before its runs.\n\n"
RECORD = "Run record, 2026-12-25: `qmix_paper_scale` runs from a worktree at tag\n`campaign-10` (abc).\n\n"
LATER = "## P6. Predator-Prey 24\n\nFixed.\n"


def _git(repo: Path, *args: str) -> str:
    done = subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True)
    return done.stdout.strip()


def _repo(tmp_path: Path, page: str) -> Path:
    """A repository whose main holds ``page`` as docs/preregistration.md, its one commit tagged campaign-10."""
    repo = tmp_path / "repo"
    (repo / "docs").mkdir(parents=True)
    (repo / PAGE).write_text(page)
    _git(repo, "init", "-q", "-b", "main")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "entry")
    _git(repo, "tag", "campaign-10")
    return repo


def test_a_committed_entry_with_a_record_naming_the_checked_out_tag_passes(tmp_path):
    repo = _repo(tmp_path, ENTRY + RECORD + LATER)
    said = check_registered("qmix_paper_scale", "P5", repo)
    assert said == f"P5's run record (main's {PAGE} at {_git(repo, 'rev-parse', '--short', 'HEAD')}), tag campaign-10"


@pytest.mark.parametrize(
    ("page", "experiment", "message"),
    [
        (LATER, "qmix_paper_scale", "which main's committed page lacks \\(no heading '## P5. ...'\\)"),
        (ENTRY + LATER, "qmix_paper_scale", "P5 in main's committed .* has no run record for `qmix_paper_scale`"),
        # a record for another of the entry's experiments does not count
        (ENTRY + RECORD + LATER, "qmix_paper_scale_mine_floor", "no run record for `qmix_paper_scale_mine_floor`"),
    ],
)
def test_an_entry_or_record_missing_from_main_is_refused(tmp_path, page, experiment, message):
    repo = _repo(tmp_path, page)
    with pytest.raises(SystemExit, match=f"^error: .*{message}"):
        check_registered(experiment, "P5", repo)


def test_only_mains_committed_page_counts_and_the_tag_must_be_the_code_checked_out(tmp_path):
    repo = _repo(tmp_path, ENTRY + LATER)
    (repo / PAGE).write_text(ENTRY + RECORD + LATER)  # written, not committed
    with pytest.raises(SystemExit, match="has no run record"):
        check_registered("qmix_paper_scale", "P5", repo)
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-am", "record")  # the tag is behind
    with pytest.raises(SystemExit, match=r"names tag campaign-10, none at the commit checked out here"):
        check_registered("qmix_paper_scale", "P5", repo)
    _git(repo, "checkout", "-q", "campaign-10")  # the tag's worktree, whose own page has no record: main's counts
    assert "Run record" not in (repo / PAGE).read_text()
    assert check_registered("qmix_paper_scale", "P5", repo).endswith("tag campaign-10")


def test_every_entry_experiment_exists_and_reproduce_refuses_one_not_registered(tmp_path):
    assert set(ENTRIES) <= set(EXPERIMENTS)
    repo = _repo(tmp_path, ENTRY + LATER)  # P5 without its record
    shutil.copytree(ROOT / "benchmarks" / "reproduction", repo / "benchmarks" / "reproduction",
                    ignore=shutil.ignore_patterns("__pycache__", "tests"))  # fmt: skip
    shutil.copy(ROOT / "benchmarks" / "reproduce.py", repo / "benchmarks" / "reproduce.py")
    done = subprocess.run(
        [sys.executable, str(repo / "benchmarks" / "reproduce.py"), "qmix_paper_scale", "--seeds", "0",
         "--results", str(tmp_path / "results"), "--outputs", str(tmp_path / "outputs")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert (
        done.stderr.strip()
        .splitlines()[-1]
        .startswith("error: P5 in main's committed docs/preregistration.md has no run record for `qmix_paper_scale`")
    )
    assert not (tmp_path / "outputs").exists() and not (tmp_path / "results").exists()  # nothing planned or trained
