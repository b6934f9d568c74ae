"""Resident memory of a long PMIC-MADDPG run, sampled over time.

Runs ``examples/maddpg_pmic.py`` (VMAS simple_spread, PMIC on) as a subprocess for
``--frames`` frames and reads its resident set size from ``/proc`` every
``--every`` seconds. The replay holds ``--replay-size`` transitions (250k by
default), so that every buffer is full after the first quarter of the run and the
rest shows whether memory stays flat; with the example's 1e6 replay, resident
memory grows for the first million frames as the storage's pages are written. Writes
``benchmarks/results/soak-memory.csv`` (seconds, rss_mib) and ``soak-memory.png``, and prints the
peak and the growth over the second half of the run (once the buffers are full, memory should stay flat).

    python benchmarks/soak.py                     # 1M frames, about 6 minutes here
    python benchmarks/soak.py --frames 200000     # a quick look
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def rss_mib(pid: int) -> float | None:
    """Resident memory of ``pid`` and its children, in MiB (Linux ``/proc``)."""
    total, pids = 0, [pid]
    try:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        pids += [int(child) for child in children]
        for p in pids:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return total / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=1_024_000, help="a multiple of the 3200-frame batch")
    parser.add_argument("--every", type=float, default=2.0, help="seconds between samples")
    parser.add_argument("--replay-size", type=int, default=250_000, help="train.replay_size")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for the example")
    args = parser.parse_args()

    run_dir = Path(tempfile.mkdtemp(prefix="pmic-soak-"))
    command = [
        sys.executable,
        str(ROOT / "examples" / "maddpg_pmic.py"),
        f"total_frames={args.frames}",
        f"train.replay_size={args.replay_size}",
        "progress=false",
        "eval.interval_frames=100000",
        "checkpoint.interval_frames=0",
        f"hydra.run.dir={run_dir}",
        *args.overrides,
    ]
    start = time.monotonic()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    samples = []
    while process.poll() is None:
        value = rss_mib(process.pid)
        if value is not None:
            samples.append((round(time.monotonic() - start, 1), round(value, 1)))
        time.sleep(args.every)
    output = process.stdout.read()
    if process.returncode != 0:
        sys.exit(f"the run failed (exit {process.returncode}); its output:\n{output[-3000:]}")
    summary = next((line for line in output.splitlines() if line.startswith("summary: ")), "")

    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "soak-memory.csv", "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["seconds", "rss_mib"])
        writer.writerows(samples)
    peak = max(rss for _, rss in samples)
    half = samples[len(samples) // 2 :]
    growth = half[-1][1] - half[0][1]
    full_at = args.replay_size / args.frames  # fraction of the run after which D is full
    print(summary)
    print(
        f"{len(samples)} samples over {samples[-1][0]:.0f} s; peak {peak:.0f} MiB; "
        f"second half: {half[0][1]:.0f} -> {half[-1][1]:.0f} MiB ({growth:+.0f} MiB); "
        f"the replay is full after about {100 * min(full_at, 1):.0f}% of the frames"
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    ax.plot([t for t, _ in samples], [m for _, m in samples])
    ax.set_xlabel("seconds")
    ax.set_ylabel("resident memory (MiB)")
    ax.set_title(f"PMIC-MADDPG on VMAS simple_spread: {args.frames} frames, replay {args.replay_size}", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(RESULTS / "soak-memory.png")
    print(f"written: {RESULTS / 'soak-memory.csv'}, {RESULTS / 'soak-memory.png'}")


if __name__ == "__main__":
    main()
