"""The code a run is made with: its repository, its commit, uncommitted changes, untracked files, shallow clones."""

import subprocess
import sys

import pytest

from torchrl_pmic.experiments.provenance import check_resume_commit, code_commit, find_repository

commit_of = code_commit.__wrapped__  # not cached: each test changes its repository between calls


def git(root, *argv) -> str:
    result = subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@example.org", "-c", "init.defaultBranch=main", *argv],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    )
    return result.stdout.strip()


def commit(root, message: str) -> str:
    git(root, "add", "-A")
    git(root, "commit", "-qm", message)
    return git(root, "rev-parse", "HEAD")


@pytest.fixture
def repo(tmp_path):
    """A repository with the runs' code (``torchrl_pmic/``) and a file that is not code."""
    root = tmp_path / "repo"
    (root / "torchrl_pmic" / "experiments").mkdir(parents=True)
    (root / "torchrl_pmic" / "core.py").write_text("x = 1\n")
    (root / "torchrl_pmic" / "experiments" / "aggregate.py").write_text("y = 1\n")
    (root / "README.md").write_text("readme\n")
    (root / ".gitignore").write_text("*.pyc\n")
    git(root, "init", "-q")
    commit(root, "code")
    return root


def refusal(saved, current, root) -> str:
    with pytest.raises(ValueError) as error:
        check_resume_commit(saved, current, force=False, where="the checkpoint c/", root=root)
    return str(error.value)


def test_a_dirty_code_state_matches_only_the_same_changes(repo):
    clean = commit_of(repo)
    (repo / "torchrl_pmic" / "core.py").write_text("x = 2\n")
    first = commit_of(repo)
    assert first.startswith(f"{clean}+dirty-") and first == commit_of(repo)
    assert check_resume_commit(first, commit_of(repo), force=False, where="c/", root=repo) is None
    (repo / "torchrl_pmic" / "core.py").write_text("x = 3\n")
    other = commit_of(repo)
    assert other.startswith(f"{clean}+dirty-") and other != first
    message = refusal(first, other, repo)
    assert f"made with the code at commit {first}, and this is commit {other}" in message
    assert "uncommitted changes" in message and "resume_force=true" in message


def test_untracked_files_under_the_code_paths_are_changes_ignored_ones_are_not(repo):
    clean = commit_of(repo)
    (repo / "torchrl_pmic" / "core.pyc").write_bytes(b"ignored")
    (repo / "notes.txt").write_text("not under the code paths\n")
    assert commit_of(repo) == clean
    (repo / "torchrl_pmic" / "new.py").write_text("z = 1\n")
    added = commit_of(repo)
    assert added.startswith(f"{clean}+dirty-")
    (repo / "torchrl_pmic" / "new.py").write_text("z = 2\n")
    assert commit_of(repo) not in (clean, added)  # its content counts, not only its name


def test_modules_no_run_executes_leave_the_code_as_it_was(repo):
    clean = commit_of(repo)
    (repo / "torchrl_pmic" / "experiments" / "aggregate.py").write_text("y = 2\n")
    assert commit_of(repo) == clean
    commit(repo, "the aggregate only")
    assert commit_of(repo) == clean
    (repo / "torchrl_pmic" / "core.py").write_text("x = 2\n")
    changed = commit(repo, "code")
    assert commit_of(repo) == changed != clean


def test_the_reproduction_modules_moving_out_of_the_package_leaves_the_code_as_it_was(repo):
    clean = commit_of(repo)
    (repo / "benchmarks" / "reproduction").mkdir(parents=True)
    git(repo, "mv", "torchrl_pmic/experiments/aggregate.py", "benchmarks/reproduction/aggregate.py")
    moved = commit(repo, "aggregate.py to the reproduction side")
    assert commit_of(repo) == clean != moved
    assert check_resume_commit(clean, commit_of(repo), force=False, where="c/", root=repo) is None


def test_the_repository_is_the_running_script_s_else_the_current_directory_s(repo, tmp_path, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (repo / "torchrl_pmic" / "run.py").write_text("")
    monkeypatch.chdir(elsewhere)
    monkeypatch.setattr(sys, "argv", [str(repo / "torchrl_pmic" / "run.py")])
    assert find_repository() == repo.resolve()
    assert commit_of().startswith(commit_of(repo).split("+")[0])
    monkeypatch.setattr(sys, "argv", ["-c"])  # python -c, or a launcher's job: no script of ours
    assert find_repository() is None and commit_of() == "unknown"
    monkeypatch.chdir(repo / "torchrl_pmic")
    assert find_repository() == find_repository(repo / "torchrl_pmic" / "experiments") == repo.resolve()


def test_a_shallow_clone_compares_code_and_says_when_its_history_is_too_short(repo, tmp_path):
    made = commit_of(repo)  # the last commit that changed the code
    (repo / "README.md").write_text("more\n")
    commit(repo, "docs only")
    shallow = tmp_path / "shallow"
    git(tmp_path, "clone", "-q", "--depth", "1", f"file://{repo}", str(shallow))
    assert git(shallow, "rev-parse", "--is-shallow-repository") == "true"
    here = commit_of(shallow)
    assert here != made  # its oldest commit, the one it holds: the same code
    message = refusal(made, here, shallow)
    assert f"made with the code at commit {made}, and this is commit {here}" in message
    assert "shallow clone" in message and "git fetch --unshallow" in message
    git(shallow, "fetch", "-q", "--unshallow")
    assert check_resume_commit(made, here, force=False, where="c/", root=shallow) is None
    # state made in a shallow clone resumes in the full one, which holds that commit
    assert check_resume_commit(here, commit_of(repo), force=False, where="c/", root=repo) is None
    (repo / "torchrl_pmic" / "core.py").write_text("x = 2\n")
    changed = commit(repo, "code changed")
    assert "shallow" not in refusal(here, changed, repo)
