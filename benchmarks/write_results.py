"""Writes docs/RESULTS.md from the committed results: every number in it comes from a file.

    python benchmarks/write_results.py

Reads ``benchmarks/results/<experiment>/`` (``experiment.json``, ``final.csv``,
``curves.png``, the runs' kept ``train/`` CSVs, and for Wildlife Rescue ``mi_by_behaviour.csv``) as written by
``benchmarks/reproduce.py`` and ``benchmarks/wildlife_mi.py``, and
``benchmarks/results/time-table.csv`` from ``benchmarks/time_table.py``. What the page reads is
:mod:`reproduction.results_data`, its statistics :mod:`reproduction.results_statistics`, its sections
:mod:`reproduction.results_page`. An experiment without results is listed as not yet run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from reproduction.results_page import write_page

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "RESULTS.md")
    args = parser.parse_args(argv)
    print(f"wrote {write_page(args.results, args.out)}")


if __name__ == "__main__":
    main()
