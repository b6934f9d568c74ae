"""What a compact resume (no main replay: D refilled by the restored policy) changes, against an uninterrupted run.

    python benchmarks/compact_resume.py                      # 5 seeds, 20k + 20k frames, tiny settings
    python benchmarks/compact_resume.py --seeds 0,1 --frames 40000 --out benchmarks/results/compact-resume.txt

Per seed, PMIC-MADDPG on VMAS simple_spread runs ``--frames`` uninterrupted (with a
checkpoint halfway, which is what an exact resume continues from, bit for bit); a second run
continues that halfway checkpoint as a fresh clone would, from its compact state
(``reproduction.campaign.export_compact`` and ``seed_run_dir``). The table gives
both runs' evaluation returns after the cut, the training return over the last fifth and the
refill's size and time, then the mean difference over seeds with a 95 % bootstrap interval.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from reproduction.campaign import export_compact, seed_run_dir

ROOT = Path(__file__).resolve().parents[1]
#: the tests' tiny settings (tests/example_runs.py), with more evaluation episodes
SETTINGS = [
    "env.num_envs=8",
    "collector.frames_per_batch=400",
    "train.batch_size=64",
    "train.replay_size=10000",
    "train.warmup_frames=0",
    "pmic.warmup_transitions=0",
    "pmic.positive_capacity=100",
    "pmic.negative_capacity=100",
    "pmic.batch_size=64",
    "eval.episodes=16",
    "progress=false",
    "threads=1",
]


def train(run_dir: Path, *overrides: str) -> dict:
    command = [sys.executable, str(ROOT / "examples" / "maddpg_pmic.py"), *SETTINGS, *overrides]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([*command, f"hydra.run.dir={run_dir}"], check=True, env=env, capture_output=True)
    return json.loads((run_dir / "summary.json").read_text())


def eval_after(run_dir: Path, frames: int) -> list[float]:
    rows = csv.reader((run_dir / "logs/maddpg_pmic/scalars/eval/return.csv").open())
    return [float(value) for step, value in rows if int(float(step)) > frames]


def interval(values: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    means = rng.choice(values, (5000, len(values))).mean(-1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--frames", type=int, default=40_000, help="frames per run; the cut is halfway")
    parser.add_argument("--work", type=Path, default=ROOT / "outputs" / "compact_resume")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "compact-resume.txt")
    args = parser.parse_args(argv)
    cut = args.frames // 2
    schedule = [f"total_frames={args.frames}", f"checkpoint.interval_frames={cut}", "checkpoint.keep=2"]
    schedule += [f"eval.interval_frames={args.frames // 10}"]
    lines = [
        f"Compact resume vs uninterrupted: PMIC-MADDPG, vmas_simple_spread, {args.frames} frames, cut at {cut}",
        f"settings: {' '.join(SETTINGS + schedule)}",
        "seed | uninterrupted: final eval, mean eval after the cut, train return last fifth | "
        "compact-resumed: the same | refilled transitions, seconds",
    ]
    diffs = {"final": [], "after": [], "train": []}
    for seed in map(int, args.seeds.split(",")):
        straight_dir, resumed_dir = args.work / f"straight-{seed}", args.work / f"compact-{seed}"
        straight = train(straight_dir, f"seed={seed}", *schedule)
        halfway = sorted((straight_dir / "checkpoints").glob("frames_*"))[0]
        assert halfway.name.endswith(f"{cut:012d}"), halfway
        export_compact(straight_dir, args.work / f"state-{seed}", checkpoint=halfway)
        seed_run_dir(args.work / f"state-{seed}", resumed_dir)
        resumed = train(resumed_dir, f"seed={seed}", *schedule, "resume=auto")
        a, b = eval_after(straight_dir, cut), eval_after(resumed_dir, cut)
        refill = resumed["compact_resumes"][0]
        ta, tb = straight["train_return_per_episode_last_fifth"], resumed["train_return_per_episode_last_fifth"]
        diffs["final"].append(resumed["final_eval_return"] - straight["final_eval_return"])
        diffs["after"].append(np.mean(b) - np.mean(a))
        diffs["train"].append(tb - ta)
        lines.append(
            f"{seed} | {straight['final_eval_return']:.2f}, {np.mean(a):.2f}, {ta:.2f} | "
            f"{resumed['final_eval_return']:.2f}, {np.mean(b):.2f}, {tb:.2f} | "
            f"{refill['refilled_transitions']}, {refill['seconds']}"
        )
        print(lines[-1], flush=True)
    rng = np.random.default_rng(0)
    for name, label in (("final", "final eval"), ("after", "mean eval after the cut"), ("train", "train last fifth")):
        values = np.array(diffs[name])
        low, high = interval(values, rng)
        lines.append(f"compact - uninterrupted, {label}: mean {values.mean():+.2f} [95% CI {low:+.2f}, {high:+.2f}]")
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-3:]))


if __name__ == "__main__":
    main()
