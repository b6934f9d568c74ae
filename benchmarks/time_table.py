"""The paper's time table: seconds per 1000 frames of PMIC-MADDPG and MADDPG, side by side.

    python benchmarks/time_table.py                  # VMAS simple_spread and MA-MuJoCo HalfCheetah 6x1
    python benchmarks/time_table.py --repeats 3

Runs ``examples/maddpg_pmic.py`` with PMIC on and off, alternating, ``--repeats`` times per
env, at each env's config (``conf/env/<name>.yaml``: HalfCheetah 6x1 makes one update at
batch 100 per frame, 200-100 networks; simple_spread one at batch 1024 per 100 frames), with
no evaluation, checkpoint or logger; each run's own training clock is read from its summary.
Writes ``benchmarks/results/time-table.csv``. The paper (HalfCheetah 6x1): 30.96 s vs 24.43 s
per 1000 steps, 1.27x. Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

import torch

from reproduction.timing import example_seconds

ENVS = {"vmas_simple_spread": 64_000, "halfcheetah_6x1": 10_000}  # env -> frames per run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "time-table.csv")
    args = parser.parse_args()
    rows = []
    for env, frames in ENVS.items():
        seconds = {True: [], False: []}
        for _ in range(args.repeats):
            for pmic in (False, True):
                seconds[pmic].append(example_seconds("maddpg", pmic, frames, args.seed, (f"env={env}",)))
        plain, pmic = (1000 * statistics.median(seconds[key]) / frames for key in (False, True))
        rows.append(
            {
                "env": env,
                "frames_per_run": frames,
                "repeats": args.repeats,
                "torch_threads": torch.get_num_threads(),
                "maddpg_s_per_1000": round(plain, 4),
                "pmic_maddpg_s_per_1000": round(pmic, 4),
                "ratio": round(pmic / plain, 3),
            }
        )
        print(
            f"{env:<20} MADDPG {plain:.3f} s   PMIC-MADDPG {pmic:.3f} s per 1000 frames   {pmic / plain:.3f}x",
            flush=True,
        )
    with args.out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print("(paper, HalfCheetah 6x1: 30.96 s vs 24.43 s per 1000 steps = 1.27x)")


if __name__ == "__main__":
    main()
