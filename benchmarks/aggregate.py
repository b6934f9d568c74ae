"""Aggregates a sweep: learning curves with 95 % bootstrap bands and final-performance intervals.

    python benchmarks/aggregate.py multirun/2026-12-12/10-00-00
    python benchmarks/aggregate.py SWEEP [SWEEP ...] --out benchmarks/results/cooperative-navigation --title "..."
    python benchmarks/aggregate.py --replot benchmarks/results/exploration   # curves.png again, from curves.csv

What it writes, and how runs are grouped: :mod:`reproduction.aggregate`.
"""

from reproduction.aggregate import main

if __name__ == "__main__":
    main()
