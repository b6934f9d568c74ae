"""What the results page reads from ``benchmarks/results/``: the runs' logs, configs and summaries, the
experiments' ``experiment.json`` and aggregates, reduced to the values the page shows.

Every function takes the results folder (or a folder in it) explicitly, so that a page can be written from
any copy of the results (``benchmarks/write_results.py --results``). The statistics over these values are
:mod:`reproduction.results_statistics`'s, the page's words :mod:`reproduction.results_page`'s.
"""

from __future__ import annotations

import csv
import functools
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reproduction.aggregate import collect
from reproduction.paper import REUSE

__all__ = [
    "Arm",
    "arm_runs",
    "arm_shaping",
    "batch_club",
    "club_term_source",
    "curve",
    "current_defaults",
    "entry_commit",
    "entry_commits",
    "first_config",
    "last_value",
    "mean_random_return",
    "nearest",
    "random_mean",
    "read_csv",
    "resume_counts",
    "run_config",
    "run_overrides",
    "run_shaping",
    "same_commit",
    "shaping_means",
    "shaping_rows",
    "warmup_of",
    "window_mean",
]


def read_csv(path: Path) -> list[dict]:
    """A CSV file's rows, as dicts by its header."""
    with path.open() as handle:
        return list(csv.DictReader(handle))


def curve(path: Path) -> list[tuple[int, float]]:
    """A logged scalar's ``frames,value`` rows."""
    return [(int(row[0]), float(row[1])) for row in csv.reader(path.open()) if row]


def run_overrides(run_dir: Path) -> dict[str, str]:
    """A run's Hydra overrides (``.hydra/overrides.yaml``), as ``{key: value}``."""
    lines = (run_dir / ".hydra" / "overrides.yaml").read_text().splitlines()
    return dict(line.strip()[2:].split("=", 1) for line in lines if line.strip().startswith("- ") and "=" in line)


def run_config(run_dir: Path):
    """A run's composed config (``.hydra/config.yaml``); ``None`` without one."""
    from omegaconf import OmegaConf

    path = run_dir / ".hydra" / "config.yaml"
    return OmegaConf.load(path) if path.exists() else None


def first_config(folder: Path):
    """The config of an experiment's first kept run (``None`` without one)."""
    return next((c for c in map(run_config, sorted((folder / "runs").glob("*"))) if c is not None), None)


def window_mean(path: Path, fraction: float = 0.2) -> float | None:
    """Mean of a logged scalar (``frames,value`` rows) over the last ``fraction`` of its frames."""
    if not path.exists():
        return None
    rows = [(float(frames), float(value)) for frames, value in csv.reader(path.open())]
    if not rows:
        return None
    start = (1 - fraction) * rows[-1][0]
    values = [value for frames, value in rows if frames >= start]
    return sum(values) / len(values)


def last_value(path: Path) -> float | None:
    """The last value of a ``frames,value`` CSV; ``None`` where it is missing or empty."""
    rows = [row for row in csv.reader(path.open()) if row] if path.exists() else []
    return float(rows[-1][1]) if rows else None


def nearest(path: Path, frames: int, tolerance: int) -> float | None:
    """The logged value nearest to ``frames`` (within ``tolerance``) of a ``frames,value`` CSV."""
    if not path.exists():
        return None
    rows = [(abs(float(f) - frames), float(v)) for f, v in csv.reader(path.open())]
    near = [row for row in rows if row[0] <= tolerance]
    return min(near)[1] if near else None


def mean_random_return(summaries: list[dict]) -> float | None:
    """The mean of the summaries' ``random_return`` where they have one; ``None`` where none has."""
    values = [summary["random_return"] for summary in summaries if summary.get("random_return") is not None]
    return sum(values) / len(values) if values else None


def random_mean(folder: Path) -> float | None:
    """The random policy's mean return over an experiment's runs (each run measures its own)."""
    return mean_random_return([json.loads(path.read_text()) for path in sorted(folder.glob("runs/*/summary.json"))])


def same_commit(results: Path, name: str, other: str) -> bool:
    """Whether two experiments' runs were made at the same commit (their ``experiment.json``)."""
    commits = [
        json.loads(path.read_text()).get("commit") if path.exists() else None
        for path in (results / name / "experiment.json", results / other / "experiment.json")
    ]
    return commits[0] == commits[1]


def current_defaults(results: Path, name: str) -> bool:
    """Whether an experiment's runs were made with the estimator-scale options (CLUB's log-variance
    range, MINE's embedding activation, the exploration noise) in their config."""
    from omegaconf import OmegaConf

    config = first_config(results / name)
    return config is not None and OmegaConf.select(config, "pmic.club.log_var_bound", default=None) is not None


def warmup_of(config) -> int:
    """The D+ warm-up of a run's config, under today's name or the former ``pmic.warmup``."""
    return config.pmic.get("warmup_transitions", config.pmic.get("warmup"))


@dataclass(frozen=True)
class Arm:
    """One side of a pre-registered comparison: the runs of ``folder`` whose overrides hold ``overrides``
    (and, with ``seeds``, whose seed is one of them).

    An override's value is matched as Hydra writes it in a run's ``.hydra/overrides.yaml`` (as given on
    the command line, or as parsed for a swept one: ``true`` becomes ``True``), without regard to case:
    ``pmic.mine_bonus_floor=null`` matches the runs given ``null``, not those given ``0``; an empty value
    matches the runs that do not set the key."""

    name: str
    folder: str
    overrides: tuple[str, ...]
    seeds: tuple[int, ...] | None = None


def arm_runs(results: Path, arm: Arm) -> tuple[dict[int, dict], int]:
    """``({seed: {"dir", "final", "late"}}, runs planned)`` of an arm's finished runs: the run's folder, the
    final evaluation return and the mean of the evaluations in the last fifth of the frames (S2)."""
    folder = results / arm.folder
    meta_file = folder / "experiment.json"
    if not meta_file.exists():
        return {}, 0
    meta = json.loads(meta_file.read_text())
    if "frames_done" not in meta:  # not a campaign: no plan to finish
        return {}, 0
    wanted = dict(item.split("=", 1) for item in arm.overrides)

    def ours(overrides: dict[str, str]) -> bool:
        seed_ok = arm.seeds is None or int(overrides.get("seed", -1)) in arm.seeds
        return seed_ok and all(overrides.get(key, "").lower() == value.lower() for key, value in wanted.items())

    planned = sum(
        ours(dict(item.split("=", 1) for item in key.rsplit("/", 1)[-1].split(",") if "=" in item))
        for key in meta.get("frames_done", {})
    )
    runs = {}
    for summary_file in sorted(folder.glob("runs/*/summary.json")):
        overrides, summary = run_overrides(summary_file.parent), json.loads(summary_file.read_text())
        if not ours(overrides) or summary.get("frames", 0) < meta["frames_per_run"]:
            continue
        curves = list(summary_file.parent.glob("logs/*/scalars/eval/return.csv"))
        late = [value for step, value in curve(curves[0]) if step > 0.8 * meta["frames_per_run"]] if curves else []
        runs[int(overrides["seed"])] = {
            "dir": summary_file.parent,
            "final": float(summary["final_eval_return"]),
            "late": float(np.mean(late)) if late else None,
        }
    return runs, planned


def resume_counts(run_dirs: list[Path]) -> dict:
    """How the runs resumed, from their ``summary.json``: ``runs`` (those with a summary), ``compact`` (those
    resumed from compact state at least once: the main replay refilled), ``compact_frames`` (the frames of
    those resumes, sorted, each once) and ``forced`` (those resumed on other code, ``--force-resume``).

    Examples:
        >>> resume_counts([])
        {'runs': 0, 'compact': 0, 'compact_frames': [], 'forced': 0}
    """
    summaries = [json.loads((run / "summary.json").read_text()) for run in run_dirs if (run / "summary.json").exists()]
    frames = sorted({int(item["frames"]) for summary in summaries for item in summary.get("compact_resumes", [])})
    return {
        "runs": len(summaries),
        "compact": sum(bool(summary.get("compact_resumes")) for summary in summaries),
        "compact_frames": frames,
        "forced": sum(bool(summary.get("forced_resumes")) for summary in summaries),
    }


#: the bonus's two terms per episode, as the runs log them
BONUS_TERMS = {"mine_term": "pmic_bonus_mine_per_episode.csv", "club_term": "pmic_bonus_club_per_episode.csv"}


def run_shaping(run_dir: Path) -> dict[str, float | None] | None:
    """One PMIC run's reward parts over the last fifth of training: ``bonus`` (the bonus's mean per step on
    the sampled batches times the episode length), ``return`` (the training return per episode), the
    estimators' ``club_log_var``, ``mi_mine`` (on D+) and ``mi_club`` (on D-), and the bonus's terms
    ``mine_term`` and ``club_term`` per episode (``None`` where the run did not log one); ``None`` for a run
    without PMIC or without a logged bonus and return."""
    scalars = next(run_dir.glob("logs/*/scalars/train"), None)
    config = run_config(run_dir)
    if scalars is None or config is None or not config.pmic.enabled:
        return None
    per_step, ret = window_mean(scalars / "pmic_bonus.csv"), window_mean(scalars / "return.csv")
    if per_step is None or ret is None:
        return None
    files = {key: f"{key}.csv" for key in ("club_log_var", "mi_mine", "mi_club")} | BONUS_TERMS
    return {
        "bonus": per_step * config.env.max_steps,
        "return": ret,
        **{key: window_mean(scalars / file) for key, file in files.items()},
    }


def shaping_means(run_dirs: list[Path]) -> dict[str, float | None] | None:
    """:func:`run_shaping`'s figures, mean over the runs that have them, with ``seeds`` (how many runs
    count); the bonus's two terms only where every run counted logged both (so that they sum to the bonus);
    ``None`` where no run counts."""
    runs = [shaping for shaping in map(run_shaping, run_dirs) if shaping is not None]
    if not runs:
        return None
    means: dict[str, float | None] = {"seeds": len(runs)}
    for key in runs[0]:
        values = [run[key] for run in runs if run[key] is not None]
        means[key] = sum(values) / len(values) if values else None
    if any(run[key] is None for run in runs for key in BONUS_TERMS):
        means.update(dict.fromkeys(BONUS_TERMS))
    return means


def arm_shaping(run_dirs: list[Path]) -> dict | None:
    """S5 of docs/preregistration.md for one arm's runs, over the last fifth of training: ``seeds`` (the runs),
    ``return`` (the mean training return per episode, over the runs that logged it, PMIC's or not),
    ``bonus`` (PMIC's bonus per episode, mean over the PMIC runs that logged it; ``None`` for an arm
    without PMIC), and ``mine_term`` and ``club_term`` (alpha x MINE and -beta x CLUB per episode, mean over
    the runs that logged both, named in ``term_runs``: ``[(run folder name, seed)]``). ``None`` where no run
    logged a training return."""
    returns = [value for value in (window_mean(next(run.glob("logs/*/scalars/train"), run) / "return.csv")
                                   for run in run_dirs) if value is not None]  # fmt: skip
    if not returns:
        return None
    pmic = [(run, shaping) for run in run_dirs if (shaping := run_shaping(run)) is not None]
    with_terms = [(run, shaping) for run, shaping in pmic if all(shaping[key] is not None for key in BONUS_TERMS)]

    def mean(values):
        return sum(values) / len(values) if values else None

    return {
        "seeds": len(run_dirs),
        "return": mean(returns),
        "bonus": mean([shaping["bonus"] for _, shaping in pmic]),
        "bonus_runs": len(pmic),
        **{key: mean([shaping[key] for _, shaping in with_terms]) for key in BONUS_TERMS},
        "term_runs": [(run.name, run_overrides(run).get("seed")) for run, _ in with_terms],
    }


def club_term_source(run_dir: Path) -> tuple[Path, float] | None:
    """Where a run's CLUB per sample on its sampled batches can be read back from: ``(its CLUB-term log,
    beta x episode length)``, the log being ``train/pmic_bonus_club_per_episode`` (``-beta x CLUB`` per sample,
    its mean on the batch times the episode length). ``None`` where the run logged no such term, or beta is 0,
    or its weights are not in nats (``pmic.weights``: then the term is divided by running scales, and CLUB's
    mean cannot be read back from it)."""
    config = run_config(run_dir)
    term_file = next(run_dir.glob("logs/*/scalars/train/pmic_bonus_club_per_episode.csv"), None)
    if config is None or term_file is None or not config.pmic.get("beta"):
        return None
    if config.pmic.get("weights", "nats") != "nats":
        return None
    return term_file, float(config.pmic.beta) * config.env.max_steps


def batch_club(run_dir: Path, frames: int, tolerance: int) -> float | None:
    """The run's mean CLUB per sample, in nats, on the batch D sampled nearest to ``frames`` (within
    ``tolerance``): ``-term / (beta x episode length)`` from CLUB's term of the bonus there
    (:func:`club_term_source`); ``None`` where that cannot be read, or nothing was logged near those frames."""
    source = club_term_source(run_dir)
    if source is None:
        return None
    term = nearest(source[0], frames, tolerance)
    return None if term is None else -term / source[1]


def shaping_rows(results: Path, name: str) -> list[tuple]:
    """``(configuration, seeds, bonus per episode, training return, CLUB log-variance, MINE on D+,
    CLUB on D-, MINE's term per episode, CLUB's term per episode)`` per PMIC configuration, over the
    last fifth of training, mean over seeds: the bonus's mean per step (on the sampled batches) times
    the episode length, the training return per episode, the estimators' logs (``None`` where a run
    did not log them), and the bonus's two terms ``alpha * MINE`` and ``-beta * CLUB`` per episode on
    the same batches (``None`` unless every run counted logged them, so that they sum to the bonus).
    Runs of a reused experiment count only when made at the same commit."""
    reused = [other for other in REUSE.get(name, []) if same_commit(results, name, other)]
    folders = [results / name / "runs"] + [results / other / "runs" for other in reused]
    if not all(folder.exists() for folder in folders):
        return []
    rows = []
    for configuration, runs in collect(*folders).items():
        means = shaping_means([run["dir"] for run in runs])
        if means is not None:
            rows.append(
                (
                    configuration,
                    means["seeds"],
                    means["bonus"],
                    means["return"],
                    means["club_log_var"],
                    means["mi_mine"],
                    means["mi_club"],
                    means["mine_term"],
                    means["club_term"],
                )
            )
    return rows


def entry_commit(root: Path) -> str:
    """The commit that added docs/preregistration.md's entries (from git; "not recorded" without history)."""
    result = subprocess.run(
        ["git", "-C", str(root), "log", "--diff-filter=A", "--format=%h %ad", "--date=short", "--",
         "docs/preregistration.md"],
        capture_output=True, text=True,
    )  # fmt: skip
    lines = result.stdout.split("\n") if result.returncode == 0 else []
    return next((line for line in reversed(lines) if line.strip()), "not recorded")


def _section(page: str, heading: str) -> str | None:
    """The text of the section of ``page`` whose heading line starts with ``heading``, to the next ``## ``."""
    lines = page.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(heading)), None)
    if start is None:
        return None
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return "\n".join(lines[start:end])


@functools.cache
def entry_commits(root: Path, heading: str, page: str = "docs/preregistration.md") -> tuple[str | None, list[tuple]]:
    """The commit that added an entry of ``page`` (its heading line, starting with ``heading``) and each of its
    amendments (its paragraphs that begin ``Amendment``): ``(commit, [(amendment's date, commit)])``, each
    commit the oldest in git's history whose change added the line (``git log -S``), as 7 hex digits. The
    page as committed at ``HEAD`` is read (not the checkout's copy), once per process (cached);
    ``(None, [])`` where it lacks the entry or there is no history.
    """

    def git(*args: str) -> str:
        result = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)
        return result.stdout if result.returncode == 0 else ""

    section = _section(git("show", f"HEAD:{page}"), heading)
    if section is None:
        return None, []

    def added(line: str) -> str | None:
        commits = git("log", "--format=%H", "-S", line, "--", page).split()
        return commits[-1][:7] if commits else None

    paragraphs = [part for part in section.split("\n\n") if part.startswith("Amendment")]
    amendments = []
    for paragraph in paragraphs:
        first = paragraph.splitlines()[0]
        date = first.split(",")[1].strip().split(":")[0] if "," in first else ""
        amendments.append((date, added(first)))
    return added(section.splitlines()[0]), amendments
