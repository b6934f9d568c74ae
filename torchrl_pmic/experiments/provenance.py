"""Which code a run was made with: the commit of the code it executes, and the check on resume."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

__all__ = ["CODE_PATHS", "check_resume_commit", "code_commit"]

#: what a run executes: a commit that changes none of these leaves the runs' code as it was
CODE_PATHS = ("torchrl_pmic", "examples", "conf")
ROOT = Path(__file__).resolve().parents[2]


@functools.cache
def code_commit(root: str | Path = ROOT) -> str:
    """The last commit that changed the code the runs execute (:data:`CODE_PATHS`).

    ``+dirty`` is appended when those paths have uncommitted changes, and ``"unknown"``
    is returned outside a git checkout (e.g. an installed wheel).

    Args:
        root (str or Path): the repository. Defaults to the one this package sits in.

    Examples:
        >>> commit = code_commit()
        >>> commit == "unknown" or len(commit.split("+")[0]) == 40
        True
    """

    def git(*argv: str) -> str:
        try:
            result = subprocess.run(["git", *argv], cwd=root, capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return ""
        return result.stdout.strip() if result.returncode == 0 else ""

    commit = git("log", "-1", "--format=%H", "--", *CODE_PATHS)
    if not commit:
        return "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS)
    return commit + ("+dirty" if dirty else "")


def check_resume_commit(saved: str | None, current: str, *, force: bool, where: str) -> dict | None:
    """Refuses to resume state made with other code, unless forced.

    Args:
        saved (str or None): the commit the resume state records (``None``: none recorded).
        current (str): the commit of the code running now (:func:`code_commit`).
        force (bool): resume anyway (``resume_force=true``).
        where (str): the resume state, for the message.

    Returns:
        ``None`` when the commits agree, else (forced) the record of the forced resume,
        ``{"from_commit": saved, "to_commit": current}``.

    Raises:
        ValueError: the commits differ and ``force`` is false; it names both.

    Examples:
        >>> check_resume_commit("a" * 40, "a" * 40, force=False, where="run/")
        >>> check_resume_commit("a" * 40, "b" * 40, force=True, where="run/")["to_commit"] == "b" * 40
        True
    """
    if saved == current:
        return None
    if not force:
        raise ValueError(
            f"resume: {where} was made with the code at commit {saved or '(none recorded)'}, and this is "
            f"commit {current}: a resumed run must continue on the code it started with. Check out "
            f"{saved or 'the commit it was made with'}, or set resume_force=true to continue on this code "
            f"(recorded in the run's summary.json as forced_resumes)"
        )
    return {"from_commit": saved, "to_commit": current}
