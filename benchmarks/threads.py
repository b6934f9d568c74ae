"""The default run's speed at one torch thread and at two, on an idle machine and with one core busy.

    python benchmarks/threads.py                       # 19,200 frames per run, 2 repeats
    python benchmarks/threads.py --frames 64000 --threads 1 2 4 --repeats 3

Each run is ``python examples/maddpg_pmic.py`` with its defaults (VMAS simple_spread, PMIC on)
and ``total_frames``, ``threads`` and evaluation off; "busy" starts ``python -c "while True:
pass"`` beside it first, the other job of a shared machine. The figure is the run's own
``fps`` (frames over training seconds, evaluations left out) from its ``summary.json``; a
setting's figure is the median over the repeats. Prints a Markdown table, each setting against
the best in its condition. Run it with nothing else on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one_run(frames: int, threads: int, busy: bool, folder: Path) -> float:
    """The run's frames/s (``summary.json``'s ``fps``)."""
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        if spinner is not None:
            time.sleep(1.0)  # the spinner holds its core before the run starts
        env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}  # threads= alone decides
        subprocess.run(
            [sys.executable, str(ROOT / "examples" / "maddpg_pmic.py"), f"total_frames={frames}", f"threads={threads}",
             "eval.interval_frames=0", "checkpoint.enabled=false", "progress=false", f"hydra.run.dir={folder}"],
            check=True, capture_output=True, env=env,
        )  # fmt: skip
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    return float(json.loads((folder / "summary.json").read_text())["fps"])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=19_200)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    rates: dict[tuple[str, int], list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="threads-") as tmp:
        for repeat in range(args.repeats):  # the settings interleaved, so that a drift of the machine hits all
            for condition in ("idle", "one core busy"):
                for threads in args.threads:
                    folder = Path(tmp) / f"{condition.replace(' ', '_')}-{threads}-{repeat}"
                    rate = one_run(args.frames, threads, condition != "idle", folder)
                    rates.setdefault((condition, threads), []).append(rate)
                    print(f"# {condition}, threads={threads}, repeat {repeat}: {rate:.1f} frames/s", flush=True)
    print(f"\n{args.frames} frames per run, median of {args.repeats}; x: times slower than the best of its condition\n")
    print("| condition | " + " | ".join(f"threads={t}" for t in args.threads) + " |")
    print("|---|" + "---|" * len(args.threads))
    for condition in ("idle", "one core busy"):
        medians = {t: statistics.median(rates[(condition, t)]) for t in args.threads}
        best = max(medians.values())
        cells = [f"{medians[t]:,.0f} frames/s ({best / medians[t]:.2f}x)" for t in args.threads]
        print(f"| {condition} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
