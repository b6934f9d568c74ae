"""Running an example as a user does: a subprocess with tiny overrides, and its summary line."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# small enough for seconds per run, large enough that every part (updates, routing, bonus) runs
TINY = [
    "env.num_envs=8",
    "collector.frames_per_batch=400",
    "train.batch_size=64",
    "train.replay_size=10000",
    "train.warmup_frames=0",
    "pmic.warmup_transitions=0",
    "pmic.positive_capacity=100",
    "pmic.negative_capacity=100",
    "pmic.batch_size=64",
    "eval.episodes=2",
    "eval.interval_frames=800",
    "checkpoint.interval_frames=0",
    "progress=false",
]


def run_example(tmp_path, example: str, *overrides, name="run", check=True, tiny=True):
    """Runs ``examples/<example>.py`` into ``tmp_path / name``; returns ``(result, run_dir)``."""
    run_dir = tmp_path / name
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / f"{example}.py"),
            *(TINY if tiny else []),
            *overrides,
            f"hydra.run.dir={run_dir}",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=tmp_path,
    )
    if check:
        assert result.returncode == 0, result.stderr[-3000:]
    return result, run_dir


def summary(result) -> dict:
    """The ``summary: key=value ...`` line an example prints last, as a dict of strings."""
    line = next(line for line in result.stdout.splitlines() if line.startswith("summary: "))
    return dict(item.split("=", 1) for item in line[len("summary: ") :].split(" "))
