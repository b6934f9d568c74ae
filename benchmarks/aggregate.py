"""Aggregates a sweep: learning curves with 95 % bootstrap bands and final-performance intervals.

    python benchmarks/aggregate.py multirun/2026-12-12/10-00-00
    python benchmarks/aggregate.py SWEEP [SWEEP ...] --out benchmarks/results/cooperative-navigation --title "..."

What it writes, and how runs are grouped: :mod:`torchrl_pmic.experiments.aggregate`.
"""

from torchrl_pmic.experiments.aggregate import main

if __name__ == "__main__":
    main()
