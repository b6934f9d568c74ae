"""The third campaign's rule: an experiment trains only once its pre-registered entry and run record are on main.

Each experiment of :data:`~reproduction.paper.ENTRIES` runs for an entry of
``docs/preregistration.md``. Before anything trains, ``benchmarks/reproduce.py`` reads that page
as main's history has it (``git show main:docs/preregistration.md``, not the checkout's copy,
which in a campaign's worktree is the tag's) and refuses to start unless the entry is there and
holds a run record: a paragraph beginning ``Run record`` that names the experiment in backticks
and the tag the runs are made at (``tag `<name>```), that tag being the commit checked out. The
record names the tag, so it is committed after it, on main.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

__all__ = ["PAGE", "check_registered", "entry_section", "run_records"]

#: the pre-registration page, relative to the repository's root
PAGE = "docs/preregistration.md"


def entry_section(page: str, entry: str) -> str | None:
    """The text of ``entry``'s section of ``page``: from its heading (``## <entry>.``) to the next ``## `` one.

    Examples:
        >>> page = "# Pre-registration\\n\\n## P4. A test\\n\\nFixed.\\n\\n## P5. Another\\n"
        >>> entry_section(page, "P4")
        '## P4. A test\\n\\nFixed.\\n\\n'
        >>> entry_section(page, "P6") is None
        True
    """
    match = re.search(rf"^## {re.escape(entry)}\. .*?(?=^## |\Z)", page, flags=re.MULTILINE | re.DOTALL)
    return None if match is None else match.group(0)


def run_records(section: str, experiment: str) -> list[str]:
    """The paragraphs of ``section`` that begin ``Run record`` and name ``experiment`` in backticks.

    Examples:
        >>> section = "## P4. A test\\n\\nRun record, 2026-12-25: `p4` runs at tag `campaign-10`.\\n"
        >>> run_records(section, "p4"), run_records(section, "p5")
        (['Run record, 2026-12-25: `p4` runs at tag `campaign-10`.'], [])
    """
    paragraphs = [" ".join(part.split()) for part in re.split(r"\n\s*\n", section)]
    return [text for text in paragraphs if text.startswith("Run record") and f"`{experiment}`" in text]


def _git(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)


def check_registered(experiment: str, entry: str, root: Path, ref: str = "main") -> str:
    """Refuses (``SystemExit`` with one ``error:`` line) to run ``experiment`` unless ``ref``'s committed
    :data:`PAGE` holds ``entry`` with a run record for it that names a tag at the commit checked out in
    ``root``; returns that commit of the page and the tag, for the invocation's record.

    Args:
        experiment (str): the experiment about to train.
        entry (str): its entry's key (``"P4"``).
        root (Path): the checkout that trains (a campaign's worktree).
        ref (str): the branch whose history holds the entries. Defaults to ``"main"``.
    """
    shown = _git(root, "show", f"{ref}:{PAGE}")
    if shown.returncode != 0:
        raise SystemExit(
            f"error: {experiment} runs for {entry} of {PAGE}, and {ref}'s history has no {PAGE} "
            f"({shown.stderr.strip()}): commit the entry on {ref} before its first run"
        )
    section = entry_section(shown.stdout, entry)
    if section is None:
        raise SystemExit(
            f"error: {experiment} runs for {entry} of {PAGE}, which {ref}'s committed page lacks "
            f"(no heading '## {entry}. ...'): commit the entry on {ref} before its first run"
        )
    records = run_records(section, experiment)
    if not records:
        raise SystemExit(
            f"error: {entry} in {ref}'s committed {PAGE} has no run record for `{experiment}`: add a paragraph "
            f"'Run record, <date>: `{experiment}` runs from a worktree at tag `<tag>` ...' to the entry and "
            f"commit it on {ref} before the first run"
        )
    head = _git(root, "rev-parse", "HEAD").stdout.strip()
    named = [tag for record in records for tag in re.findall(r"tag `([^`]+)`", record)]
    for tag in named:
        if _git(root, "rev-parse", "--verify", "--quiet", f"{tag}^{{commit}}").stdout.strip() == head:
            page_commit = _git(root, "log", "-1", "--format=%h", ref, "--", PAGE).stdout.strip()
            return f"{entry}'s run record ({ref}'s {PAGE} at {page_commit}), tag {tag}"
    raise SystemExit(
        f"error: {entry}'s run record for `{experiment}` in {ref}'s {PAGE} names "
        f"{', '.join(f'tag {tag}' for tag in named) if named else 'no tag'}, none at the commit checked out here "
        f"({head[:10]}): run from a worktree of the tag the record names (git worktree add <dir> <tag>)"
    )
