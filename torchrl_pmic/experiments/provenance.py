"""Which code a run was made with: the commit of the code it executes, and the check on resume.

The repository is the one given, else the git repository holding the running script
(``sys.argv[0]``: an example, ``benchmarks/reproduce.py``), else the one holding the current
directory (a job a launcher started from the checkout); outside any, the commit is ``"unknown"``.
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
import sys
from pathlib import Path

__all__ = ["CODE_PATHS", "NOT_RUN", "check_resume_commit", "code_commit", "find_repository"]

#: what a run executes: a commit that changes none of these leaves the runs' code as it was
CODE_PATHS = ("torchrl_pmic", "examples", "conf")
#: paths under :data:`CODE_PATHS` that no run executes: where the reproduction side's modules lived
#: until they moved to ``benchmarks/reproduction/``. A commit that changed only them left the runs'
#: code as it was, so commits before the move compare as they did.
NOT_RUN = (
    "torchrl_pmic/experiments/aggregate.py",
    "torchrl_pmic/experiments/campaign.py",
    "torchrl_pmic/experiments/paper.py",
    "torchrl_pmic/experiments/statistics.py",
    "torchrl_pmic/experiments/timing.py",
)


def find_repository(root: str | Path | None = None) -> Path | None:
    """The git repository of the code being run: ``root`` where given, else the one holding the running
    script (``sys.argv[0]``), else the one holding the current directory; ``None`` outside any.

    Args:
        root (str, Path or None): a directory inside the repository, given explicitly (the top of its work
            tree is returned). Defaults to ``None``: found as above.

    Examples:
        >>> repository = find_repository()
        >>> repository is None or (repository / ".git").exists()
        True
    """
    if root is not None:
        candidates = [Path(root)]
    else:
        script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else None
        candidates = [script.resolve().parent] if script is not None and script.is_file() else []
        candidates.append(Path.cwd())
    for candidate in candidates:
        top = _git_out(candidate, "rev-parse", "--show-toplevel")
        if top:
            return Path(top)
    return None


def _pathspec() -> list[str]:
    """:data:`CODE_PATHS` without :data:`NOT_RUN`, as git pathspecs."""
    return [*CODE_PATHS, *(f":(exclude){path}" for path in NOT_RUN)]


def _git(root: str | Path, *argv: str) -> subprocess.CompletedProcess | None:
    """``git argv`` in ``root`` (its output as bytes), or ``None`` where git cannot run."""
    try:
        return subprocess.run(["git", *argv], cwd=root, capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None


def _git_out(root: str | Path, *argv: str) -> str:
    """The output of ``git argv`` in ``root``, stripped; ``""`` where it fails."""
    result = _git(root, *argv)
    return result.stdout.decode(errors="replace").strip() if result is not None and result.returncode == 0 else ""


@functools.cache
def code_commit(root: str | Path | None = None) -> str:
    """The last commit that changed the code the runs execute (:data:`CODE_PATHS` without :data:`NOT_RUN`).

    With uncommitted changes there (tracked files changed, or untracked files that git does
    not ignore), ``+dirty-<hash>`` is appended, the hash (12 hex digits of a SHA-256) of
    those changes and of the untracked files' names and contents: two code states compare
    equal only when they hold the same changes. ``"unknown"`` is returned outside a
    git repository (:func:`find_repository` finds none).

    In a shallow clone (``git clone --depth``) the last commit that changed those paths may
    lie beyond the history it holds; its oldest commit is given then, whose code is the
    same (:func:`check_resume_commit` compares code, not commit names).

    Args:
        root (str, Path or None): the repository. Defaults to ``None``: the repository of the code being run
            (:func:`find_repository`).

    Examples:
        >>> commit = code_commit()
        >>> commit == "unknown" or len(commit.split("+")[0]) == 40
        True
    """
    repository = find_repository(root)
    if repository is None:
        return "unknown"
    spec = _pathspec()
    commit = _git_out(repository, "log", "-1", "--format=%H", "--", *spec)
    if not commit:
        return "unknown"
    diff = _git(repository, "diff", "HEAD", "--binary", "--no-color", "--no-ext-diff", "--", *spec)
    changes = diff.stdout if diff is not None and diff.returncode == 0 else b""
    listed = _git_out(repository, "ls-files", "-z", "--others", "--exclude-standard", "--", *spec)
    untracked = sorted(name for name in listed.split("\0") if name)
    if not changes and not untracked:
        return commit
    digest = hashlib.sha256(changes)
    for name in untracked:
        digest.update(b"\0untracked\0" + name.encode() + b"\0")
        try:
            digest.update((repository / name).read_bytes())
        except OSError:  # e.g. a dangling link: its name is all there is
            pass
    return f"{commit}+dirty-{digest.hexdigest()[:12]}"


def _same_code(saved: str, current: str, root: str | Path) -> bool:
    """Whether two clean commits hold the same code the runs execute (both must be in the history here)."""
    if "+" in saved or "+" in current or saved == "unknown" or current == "unknown":
        return False
    result = _git(root, "diff", "--quiet", saved, current, "--", *_pathspec())
    return result is not None and result.returncode == 0


def check_resume_commit(
    saved: str | None, current: str, *, force: bool, where: str, root: str | Path | None = None
) -> dict | None:
    """Refuses to resume state made with other code, unless forced.

    The code is the same when the two :func:`code_commit` values are equal (for a dirty
    state: the same commit and the same uncommitted changes), or when they are two commits
    whose code the runs execute does not differ (e.g. a shallow clone's oldest commit and
    the commit that last changed that code). A state whose commit a shallow clone's history
    does not hold cannot be compared: the message says to fetch the history
    (``git fetch --unshallow``).

    Args:
        saved (str or None): the commit the resume state records (``None``: none recorded).
        current (str): the commit of the code running now (:func:`code_commit`).
        force (bool): resume anyway (``resume_force=true``).
        where (str): the resume state, for the message.
        root (str, Path or None): the repository the code runs from. Defaults to ``None``: the repository of
            the code being run (:func:`find_repository`).

    Returns:
        ``None`` when the code is the same, else (forced) the record of the forced resume,
        ``{"from_commit": saved, "to_commit": current}``.

    Raises:
        ValueError: the code differs (or cannot be compared) and ``force`` is false; it names both.

    Examples:
        >>> check_resume_commit("a" * 40, "a" * 40, force=False, where="run/")
        >>> check_resume_commit("a" * 40, "b" * 40, force=True, where="run/")["to_commit"] == "b" * 40
        True
    """
    if saved == current:
        return None
    repository = find_repository(root)
    if saved is not None and repository is not None and _same_code(saved, current, repository):
        return None
    if not force:
        hint, base = "", (saved or "").split("+")[0]
        if base and repository is not None and _git_out(repository, "rev-parse", "--is-shallow-repository") == "true":
            present = _git(repository, "cat-file", "-e", f"{base}^{{commit}}")
            if present is None or present.returncode != 0:
                hint = (
                    f"; this is a shallow clone (git clone --depth), whose history does not hold commit {base}: "
                    f"run `git fetch --unshallow` and resume again, so that the code can be compared"
                )
        dirty = " (+dirty: uncommitted changes, compared by their hash)" if "+dirty" in f"{saved}{current}" else ""
        raise ValueError(
            f"resume: {where} was made with the code at commit {saved or '(none recorded)'}, and this is "
            f"commit {current}{dirty}: a resumed run must continue on the code it started with{hint}. Check out "
            f"{base or 'the commit it was made with'}{' with the same changes' if '+' in (saved or '') else ''}, "
            f"or set resume_force=true to continue on this code (recorded in the run's summary.json as "
            f"forced_resumes)"
        )
    return {"from_commit": saved, "to_commit": current}
