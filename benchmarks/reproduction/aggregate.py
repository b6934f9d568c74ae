"""Aggregates a sweep: learning curves with 95 % bootstrap bands and final-performance intervals.

The command line is ``benchmarks/aggregate.py``:

    python benchmarks/aggregate.py multirun/2026-12-12/10-00-00
    python benchmarks/aggregate.py SWEEP [SWEEP ...] --out benchmarks/results/cooperative-navigation --title "..."

A sweep folder holds one folder per run (Hydra's multirun layout: ``0/``, ``1/``, ...),
each with ``.hydra/overrides.yaml``, ``summary.json`` and the CSV logs
(``logs/<example>/scalars/eval/return.csv``). Runs are grouped into configurations by
their overrides without ``seed``, the launcher choice and the overrides all runs share;
each seed is one run.

Writes into ``--out`` (default: the sweep folder):

- ``curves.csv`` and ``curves.png``: per configuration and evaluation point, the mean
  evaluation return over seeds and its 95 % percentile-bootstrap interval;
- ``final.csv``: per configuration, the final evaluation return's mean and interquartile
  mean (IQM), each with a 95 % stratified-bootstrap interval (``rliable``), and for every
  other ``final_eval_*`` entry of the summaries (e.g. Wildlife Rescue's joint-behaviour
  fractions) its mean over seeds with a 95 % bootstrap interval;
- ``final.md``: the same table in Markdown, also printed.

The curves' legend names each configuration by its method where it has one
(:func:`reproduction.paper.method_name`: ``pmic.enabled=True`` is PMIC-MADDPG). ``--replot`` draws an
aggregate's ``curves.png`` again from its ``curves.csv`` alone (``python benchmarks/aggregate.py --replot
benchmarks/results/exploration``).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from reproduction.paper import method_name

BOOTSTRAP_SAMPLES = 2000
IGNORED_OVERRIDES = ("seed=", "hydra/launcher=", "hydra.", "progress=", "logger=")


def overrides_of(run_dir: Path) -> list[str]:
    """The run's overrides without the seed and the launcher."""
    overrides_file = run_dir / ".hydra" / "overrides.yaml"
    if not overrides_file.exists():
        raise FileNotFoundError(f"{run_dir}: no .hydra/overrides.yaml; is this a Hydra run folder?")
    overrides = [line.strip()[2:] for line in overrides_file.read_text().splitlines() if line.strip().startswith("- ")]
    return sorted(item for item in overrides if not item.startswith(IGNORED_OVERRIDES))


def read_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(frames, eval returns)`` of one run."""
    files = sorted(run_dir.glob("logs/*/scalars/eval/return.csv"))
    if len(files) != 1:
        raise FileNotFoundError(f"{run_dir}: expected one logs/<example>/scalars/eval/return.csv, found {len(files)}")
    rows = [row for row in csv.reader(files[0].open()) if row]
    frames = np.array([int(float(step)) for step, _ in rows])
    values = np.array([float(value) for _, value in rows])
    return frames, values


def collect(*sweeps: Path) -> dict[str, list[dict]]:
    """``{configuration: [run, ...]}`` over every run under ``sweeps``, a run being
    ``{"dir", "frames", "returns", "summary"}``. A configuration is named by its overrides
    without the seed, the launcher, and the overrides every run shares; one left with no
    name (every run has its overrides: a single configuration, say a campaign's MADDPG
    group alone) is named by its ``pmic.*`` overrides, which say the method."""
    run_dirs = sorted(p.parent for sweep in sweeps for p in Path(sweep).rglob("summary.json"))
    if not run_dirs:
        raise SystemExit(f"error: no run with a summary.json under {', '.join(map(str, sweeps))}")
    overrides = {run_dir: overrides_of(run_dir) for run_dir in run_dirs}
    shared = set.intersection(*(set(items) for items in overrides.values())) if len(run_dirs) > 1 else set()
    runs: dict[str, list[dict]] = {}
    for run_dir in run_dirs:
        frames, returns = read_curve(run_dir)
        summary = json.loads((run_dir / "summary.json").read_text())
        label = (
            " ".join(item for item in overrides[run_dir] if item not in shared)
            or " ".join(item for item in overrides[run_dir] if item.startswith("pmic."))
            or "defaults"
        )
        runs.setdefault(label, []).append({"dir": run_dir, "frames": frames, "returns": returns, "summary": summary})
    return runs


def bootstrap_mean_interval(values: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean of ``values`` (over its first axis)."""
    values = np.asarray(values, dtype=float)
    index = rng.integers(0, len(values), size=(BOOTSTRAP_SAMPLES, len(values)))
    means = values[index].mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def curves(runs: dict[str, list[dict]], rng: np.random.Generator) -> list[dict]:
    """Mean and 95 % band per configuration at every evaluation point all its seeds reached."""
    rows = []
    for config, members in runs.items():
        common = set(members[0]["frames"].tolist())
        for run in members[1:]:
            common &= set(run["frames"].tolist())
        for frame in sorted(common):
            values = np.array([run["returns"][run["frames"].tolist().index(frame)] for run in members])
            low, high = bootstrap_mean_interval(values, rng)
            rows.append(
                {
                    "configuration": config,
                    "frames": frame,
                    "seeds": len(members),
                    "mean": float(values.mean()),
                    "ci_low": low,
                    "ci_high": high,
                }
            )
    return rows


def final_table(runs: dict[str, list[dict]], rng: np.random.Generator, seed: int) -> list[dict]:
    """Final evaluation return (mean, IQM, stratified-bootstrap intervals) and the final metrics."""
    from rliable import library as rly
    from rliable import metrics

    scores = {config: np.array([[run["returns"][-1]] for run in members]) for config, members in runs.items()}

    def aggregates(x):
        return np.array([metrics.aggregate_mean(x), metrics.aggregate_iqm(x)])

    np.random.seed(seed)  # rliable's bootstrap draws from NumPy's global generator
    points, intervals = rly.get_interval_estimates(scores, aggregates, reps=BOOTSTRAP_SAMPLES)
    table = []
    for config, members in runs.items():
        row = {
            "configuration": config,
            "seeds": len(members),
            "final_mean": float(points[config][0]),
            "final_mean_ci_low": float(intervals[config][0, 0]),
            "final_mean_ci_high": float(intervals[config][1, 0]),
            "final_iqm": float(points[config][1]),
            "final_iqm_ci_low": float(intervals[config][0, 1]),
            "final_iqm_ci_high": float(intervals[config][1, 1]),
        }
        extra = sorted(
            {
                key
                for run in members
                for key in run["summary"]
                if key.startswith("final_eval_") and key != "final_eval_return"
            }
        )
        for key in extra:
            values = np.array([run["summary"][key] for run in members], dtype=float)
            low, high = bootstrap_mean_interval(values, rng)
            name = key[len("final_eval_") :]
            row.update({name: float(values.mean()), f"{name}_ci_low": low, f"{name}_ci_high": high})
        table.append(row)
    return table


def write_csv(path: Path, rows: list[dict]) -> None:
    fields = list(dict.fromkeys(key for row in rows for key in row))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def markdown(table: list[dict]) -> str:
    extra = [
        key
        for key in dict.fromkeys(k for row in table for k in row)
        if key not in ("configuration", "seeds")
        and not key.startswith("final_")
        and not key.endswith("_ci_low")
        and not key.endswith("_ci_high")
    ]
    header = ["configuration", "seeds", "final return: mean [95% CI]", "IQM [95% CI]", *extra]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table:
        cells = [
            row["configuration"],
            str(row["seeds"]),
            f"{row['final_mean']:.2f} [{row['final_mean_ci_low']:.2f}, {row['final_mean_ci_high']:.2f}]",
            f"{row['final_iqm']:.2f} [{row['final_iqm_ci_low']:.2f}, {row['final_iqm_ci_high']:.2f}]",
        ]
        cells += [
            f"{row[key]:.2f} [{row[f'{key}_ci_low']:.2f}, {row[f'{key}_ci_high']:.2f}]" if key in row else "-"
            for key in extra
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for config in dict.fromkeys(row["configuration"] for row in rows):
        mine = [row for row in rows if row["configuration"] == config]
        frames = [row["frames"] for row in mine]
        ax.plot(frames, [row["mean"] for row in mine], label=f"{method_name(config)} (n={mine[0]['seeds']})")
        ax.fill_between(frames, [row["ci_low"] for row in mine], [row["ci_high"] for row in mine], alpha=0.25)
    ax.set_xlabel("frames")
    ax.set_ylabel("evaluation return")
    ax.text(0.99, 0.99, "mean over seeds, 95% bootstrap band", transform=ax.transAxes, fontsize=7, ha="right", va="top")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def replot(folder: Path, title: str | None = None) -> Path:
    """Draws an aggregate's ``curves.png`` again from its ``curves.csv``, nothing else rewritten.

    Args:
        folder (Path): an aggregate's folder (``benchmarks/results/<experiment>/``).
        title (str, optional): the plot's title. Defaults to the ``title`` of the folder's
            ``experiment.json``, else the folder's name.

    Returns:
        The picture's path.
    """
    meta = folder / "experiment.json"
    title = title or (json.loads(meta.read_text()).get("title") if meta.exists() else None) or folder.name
    with (folder / "curves.csv").open() as handle:
        rows = [
            {**row, **{key: float(row[key]) for key in ("frames", "mean", "ci_low", "ci_high")}}
            for row in csv.DictReader(handle)
        ]
    plot(rows, folder / "curves.png", title)
    return folder / "curves.png"


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweeps", type=Path, nargs="+", help="multirun folders (one sub-folder per run)")
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: the sweep folder)")
    parser.add_argument("--title", default=None, help="the plot's title (default: the sweep folder's name)")
    parser.add_argument("--seed", type=int, default=0, help="the bootstrap's seed")
    parser.add_argument(
        "--replot",
        action="store_true",
        help="the folders given are aggregates: draw their curves.png again from their curves.csv",
    )
    args = parser.parse_args(argv)
    if args.replot:
        for folder in args.sweeps:
            print(f"wrote {replot(folder, args.title)}")
        return []
    out = args.out or args.sweeps[0]
    out.mkdir(parents=True, exist_ok=True)
    runs = collect(*args.sweeps)
    rng = np.random.default_rng(args.seed)
    curve_rows = curves(runs, rng)
    table = final_table(runs, rng, args.seed)
    write_csv(out / "curves.csv", curve_rows)
    write_csv(out / "final.csv", table)
    text = markdown(table)
    (out / "final.md").write_text(text + "\n")
    plot(curve_rows, out / "curves.png", args.title or args.sweeps[0].name)
    print(text)
    return table


if __name__ == "__main__":
    main()
